//! The recovery envelope: the largest alpha0 (theta0 = q0 = 0) up to which a
//! controller meets a criterion (recovers, by default) from every alpha0.
//!
//! The set of alpha0 that meet it need not be an interval, so every grid point from 0
//! up is flown (all at once, through the vector env): the envelope is the top of the
//! interval that starts at trim, found to the resolution by bisection above the last
//! grid point that meets it; grid points above the first failure that meet it again
//! are reported as islands. The one search of the project: the Python package calls
//! it for native and Python policies alike.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::controller::Controller;
use crate::env::fly::{fly_batch, BatchPolicy, ControllerPolicy, FlyError};
use crate::protocol::{alpha_state, Metrics, STALL_ALPHA_DEG};
use crate::spec::EnvSpec;

/// What counts as a good flight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Criterion {
    /// Never diverged, and inside the recovery tolerance (0.1 deg, deg, deg/s) at the
    /// end: the paper's test, `Metrics::recovered`.
    #[default]
    Strict,
    /// Never diverged, and inside the recovery band (1 deg, deg, deg/s) at the end.
    Practical,
    /// Never diverged, and the angle of attack below the stall angle at the end.
    NoDeparture,
}

impl Criterion {
    pub const ALL: [Criterion; 3] = [
        Criterion::Strict,
        Criterion::Practical,
        Criterion::NoDeparture,
    ];

    pub fn met(self, m: &Metrics) -> bool {
        match self {
            Criterion::Strict => m.recovered,
            Criterion::Practical => m.recovery_time_s.is_some(),
            Criterion::NoDeparture => !m.diverged && m.final_alpha_deg < STALL_ALPHA_DEG,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Criterion::Strict => "strict",
            Criterion::Practical => "practical",
            Criterion::NoDeparture => "no_departure",
        }
    }

    pub fn from_name(name: &str) -> Result<Criterion, EnvelopeError> {
        Criterion::ALL
            .into_iter()
            .find(|c| c.name() == name)
            .ok_or_else(|| EnvelopeError::UnknownCriterion(crate::spec::cut(name).into_owned()))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EnvelopeOptions {
    /// Highest alpha0 flown, deg.
    pub max_alpha0_deg: f64,
    /// Grid spacing of the scan, deg.
    pub scan_step_deg: f64,
    /// Bisection stops when the bracket is this narrow, deg.
    pub resolution_deg: f64,
    #[serde(default)]
    pub criterion: Criterion,
}

impl Default for EnvelopeOptions {
    fn default() -> Self {
        EnvelopeOptions {
            max_alpha0_deg: 45.0,
            scan_step_deg: 0.05,
            resolution_deg: 0.01,
            criterion: Criterion::Strict,
        }
    }
}

/// The most grid points one scan flies (45 deg at 0.05 deg is 901).
pub const MAX_GRID_POINTS: usize = 1_000_000;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum EnvelopeError {
    #[error("{key} = {value}: must be a positive finite number")]
    NotPositive { key: &'static str, value: f64 },
    #[error(
        "max_alpha0_deg = {max_alpha0_deg}: reaches the divergence bound |alpha| < {bound_deg} deg \
         of {env_id}"
    )]
    PastDivergence {
        max_alpha0_deg: f64,
        bound_deg: f64,
        env_id: String,
    },
    #[error("max_alpha0_deg / scan_step_deg = {points} grid points: at most {MAX_GRID_POINTS}")]
    TooManyPoints { points: f64 },
    #[error("criterion {0:?}: expected \"strict\", \"practical\" or \"no_departure\"")]
    UnknownCriterion(String),
}

impl EnvelopeOptions {
    pub fn validate(&self, spec: &EnvSpec) -> Result<(), EnvelopeError> {
        for (key, value) in [
            ("max_alpha0_deg", self.max_alpha0_deg),
            ("scan_step_deg", self.scan_step_deg),
            ("resolution_deg", self.resolution_deg),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(EnvelopeError::NotPositive { key, value });
            }
        }
        if self.max_alpha0_deg >= spec.divergence.alpha_deg {
            return Err(EnvelopeError::PastDivergence {
                max_alpha0_deg: self.max_alpha0_deg,
                bound_deg: spec.divergence.alpha_deg,
                env_id: spec.id.clone(),
            });
        }
        let points = (self.max_alpha0_deg / self.scan_step_deg).round();
        if points > MAX_GRID_POINTS as f64 {
            return Err(EnvelopeError::TooManyPoints { points });
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    /// Every alpha0 in [0, this] meets the criterion (to the scan's grid), deg.
    pub alpha0_deg: f64,
    /// The smallest alpha0 found not to meet it, deg (`None`: all up to the scan's
    /// top do).
    pub first_failure_deg: Option<f64>,
    /// Grid points above the first failure that meet it again, deg.
    pub islands_deg: Vec<f64>,
    #[serde(default)]
    pub criterion: Criterion,
}

/// The envelope of a native controller (the options are the caller's to check:
/// see `EnvelopeOptions::validate`).
pub fn envelope(
    spec: &EnvSpec,
    controller: &dyn Controller,
    options: &EnvelopeOptions,
) -> Envelope {
    match envelope_of(spec, &mut ControllerPolicy(controller), options) {
        Ok(e) => e,
        Err(FlyError::Policy(never)) => match never {},
        Err(FlyError::Env(e)) => panic!("the scan's initial states are valid: {e}"),
    }
}

/// The grid points above the first failure (grid index `fail`) that meet the criterion
/// again, deg: `met` holds the criterion at every grid point.
pub(crate) fn islands_above(met: &[bool], fail: usize, grid: impl Fn(usize) -> f64) -> Vec<f64> {
    (fail + 1..met.len())
        .filter(|&i| met[i])
        .map(grid)
        .collect()
}

/// The envelope of any batch policy: the grid is flown as one batch, each bisection
/// point alone.
pub fn envelope_of<P: BatchPolicy>(
    spec: &EnvSpec,
    policy: &mut P,
    options: &EnvelopeOptions,
) -> Result<Envelope, FlyError<P::Error>> {
    let criterion = options.criterion;
    let n = (options.max_alpha0_deg / options.scan_step_deg).round() as usize;
    let grid = |i: usize| i as f64 * options.scan_step_deg;
    let starts: Vec<_> = (0..=n).map(|i| alpha_state(grid(i))).collect();
    let met: Vec<bool> = fly_batch(spec, &starts, policy)?
        .iter()
        .map(|f| criterion.met(&f.metrics))
        .collect();
    let Some(fail) = met.iter().position(|&ok| !ok) else {
        return Ok(Envelope {
            alpha0_deg: options.max_alpha0_deg,
            first_failure_deg: None,
            islands_deg: vec![],
            criterion,
        });
    };
    // Trim's failure too hides none of them.
    let islands_deg = islands_above(&met, fail, grid);
    if fail == 0 {
        return Ok(Envelope {
            alpha0_deg: 0.0,
            first_failure_deg: Some(0.0),
            islands_deg,
            criterion,
        });
    }
    let (mut lo, mut hi) = (grid(fail - 1), grid(fail));
    while hi - lo > options.resolution_deg * 0.5 {
        let mid = 0.5 * (lo + hi);
        let flight = fly_batch(spec, &[alpha_state(mid)], policy)?;
        if criterion.met(&flight[0].metrics) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(Envelope {
        // Divided, not multiplied, by the grid count: 27.15, not 27.150000000000002.
        alpha0_deg: (lo / options.resolution_deg).floor() / options.resolution_deg.recip(),
        first_failure_deg: Some(hi),
        islands_deg,
        criterion,
    })
}
