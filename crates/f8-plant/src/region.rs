//! Recovery regions: which starts off the alpha axis a controller recovers from.
//!
//! The envelope (`envelope`) scores starts at theta0 = q0 = 0 only. A region map flies
//! every start of a grid over one of two planes, (alpha0, q0) at theta0 = 0 or
//! (alpha0, theta0) at q0 = 0, all as one batch through the vector env (so it splits
//! over the cores as the envelope's scan does), and records for each start which of the
//! envelope's criteria it meets. Native controllers and Python policies share it, as
//! they share the envelope.

use std::convert::Infallible;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::controller::Controller;
use crate::env::fly::{commands_of_flying, fly_batch, BatchPolicy, FlyError, PolicyInput};
use crate::env::pool;
use crate::envelope::Criterion;
use crate::plant::PlantState;
use crate::protocol::Metrics;
use crate::spec::EnvSpec;

/// The plane a region map spans: alpha0 against one other initial state, the third
/// at zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Plane {
    /// (alpha0, q0) at theta0 = 0.
    #[default]
    #[serde(rename = "alpha_q")]
    AlphaPitchRate,
    /// (alpha0, theta0) at q0 = 0.
    #[serde(rename = "alpha_theta")]
    AlphaTheta,
}

impl Plane {
    pub const ALL: [Plane; 2] = [Plane::AlphaPitchRate, Plane::AlphaTheta];

    pub fn name(self) -> &'static str {
        match self {
            Plane::AlphaPitchRate => "alpha_q",
            Plane::AlphaTheta => "alpha_theta",
        }
    }

    pub fn from_name(name: &str) -> Result<Plane, RegionError> {
        Plane::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .ok_or_else(|| RegionError::UnknownPlane(crate::spec::cut(name).into_owned()))
    }

    /// The name of the second axis, with its unit.
    pub fn second_axis_key(self) -> &'static str {
        match self {
            Plane::AlphaPitchRate => "q0_deg_s",
            Plane::AlphaTheta => "theta0_deg",
        }
    }

    /// The start at `alpha0_deg` and the second axis' value (deg or deg/s), elevator
    /// at neutral.
    pub fn state(self, alpha0_deg: f64, second: f64) -> PlantState {
        let (theta, q) = match self {
            Plane::AlphaPitchRate => (0.0, second.to_radians()),
            Plane::AlphaTheta => (second.to_radians(), 0.0),
        };
        PlantState::new(alpha0_deg.to_radians(), theta, q, 0.0)
    }

    /// The divergence bound of the second axis, deg or deg/s.
    fn bound(self, spec: &EnvSpec) -> f64 {
        match self {
            Plane::AlphaPitchRate => spec.divergence.pitch_rate_deg_s,
            Plane::AlphaTheta => spec.divergence.theta_deg,
        }
    }
}

/// A grid axis: `start, start + step, ...` up to `stop` (included when on the grid).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Axis {
    pub start: f64,
    pub stop: f64,
    pub step: f64,
}

impl Axis {
    pub fn new(start: f64, stop: f64, step: f64) -> Axis {
        Axis { start, stop, step }
    }

    /// Grid points (the axis is the caller's to check: `RegionOptions::validate`).
    pub fn points(&self) -> usize {
        // The 1e-9 keeps `stop` on a grid that lands on it up to rounding.
        ((self.stop - self.start) / self.step + 1e-9).floor() as usize + 1
    }

    pub fn values(&self) -> Vec<f64> {
        // Rounded to 1e-9 so that 0.1-steps read 0.3, not 0.30000000000000004.
        (0..self.points())
            .map(|i| ((self.start + i as f64 * self.step) * 1e9).round() / 1e9)
            .collect()
    }

    fn validate(&self, key: &'static str, bound: f64, spec: &EnvSpec) -> Result<(), RegionError> {
        for (part, value) in [("start", self.start), ("stop", self.stop)] {
            if !value.is_finite() {
                return Err(RegionError::NotFinite { key, part, value });
            }
            if value.abs() >= bound {
                return Err(RegionError::PastDivergence {
                    key,
                    part,
                    value,
                    bound,
                    env_id: spec.id.clone(),
                });
            }
        }
        if !(self.step.is_finite() && self.step > 0.0) {
            return Err(RegionError::NotPositiveStep {
                key,
                step: self.step,
            });
        }
        if self.stop < self.start {
            return Err(RegionError::Reversed {
                key,
                start: self.start,
                stop: self.stop,
            });
        }
        Ok(())
    }
}

/// The most starts one map flies (the default grid is 181 x 201).
pub const MAX_REGION_POINTS: usize = 1_000_000;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RegionOptions {
    pub plane: Plane,
    /// alpha0, deg.
    pub alpha0_deg: Axis,
    /// q0 (deg/s) or theta0 (deg), as `plane` says.
    pub second: Axis,
}

impl RegionOptions {
    /// The default grid of `plane` at 0.25 deg (deg/s): alpha0 from 0 to 45 deg, q0
    /// from -25 to 25 deg/s or theta0 from -45 to 45 deg.
    pub fn default_for(plane: Plane) -> RegionOptions {
        let second = match plane {
            Plane::AlphaPitchRate => Axis::new(-25.0, 25.0, 0.25),
            Plane::AlphaTheta => Axis::new(-45.0, 45.0, 0.25),
        };
        RegionOptions {
            plane,
            alpha0_deg: Axis::new(0.0, 45.0, 0.25),
            second,
        }
    }

    pub fn validate(&self, spec: &EnvSpec) -> Result<(), RegionError> {
        self.alpha0_deg
            .validate("alpha0_deg", spec.divergence.alpha_deg, spec)?;
        self.second
            .validate(self.plane.second_axis_key(), self.plane.bound(spec), spec)?;
        // In floats: a tiny step would overflow the count.
        let cells = ((self.alpha0_deg.stop - self.alpha0_deg.start) / self.alpha0_deg.step + 1.0)
            * ((self.second.stop - self.second.start) / self.second.step + 1.0);
        if cells > MAX_REGION_POINTS as f64 {
            return Err(RegionError::TooManyPoints {
                cells: cells.floor(),
            });
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum RegionError {
    #[error("{key} {part} = {value}: must be a finite number")]
    NotFinite {
        key: &'static str,
        part: &'static str,
        value: f64,
    },
    #[error("{key} step = {step}: must be a positive finite number")]
    NotPositiveStep { key: &'static str, step: f64 },
    #[error("{key}: stop = {stop} is below start = {start}")]
    Reversed {
        key: &'static str,
        start: f64,
        stop: f64,
    },
    #[error(
        "{key} {part} = {value}: reaches the divergence bound (|{key}| < {bound}) of {env_id}"
    )]
    PastDivergence {
        key: &'static str,
        part: &'static str,
        value: f64,
        bound: f64,
        env_id: String,
    },
    #[error("the grid has {cells} starts: at most {MAX_REGION_POINTS}")]
    TooManyPoints { cells: f64 },
    #[error("plane {0:?}: expected \"alpha_q\" or \"alpha_theta\"")]
    UnknownPlane(String),
}

/// What one start did, as bits: one per criterion (`Criterion::ALL`'s order), then
/// whether it diverged.
pub type Outcome = u8;

const DIVERGED_BIT: Outcome = 1 << Criterion::ALL.len();

fn bit(criterion: Criterion) -> Outcome {
    1 << Criterion::ALL
        .iter()
        .position(|&c| c == criterion)
        .expect("a criterion of ALL")
}

fn outcome(m: &Metrics) -> Outcome {
    let met = Criterion::ALL
        .into_iter()
        .filter(|c| c.met(m))
        .fold(0, |bits, c| bits | bit(c));
    if m.diverged {
        met | DIVERGED_BIT
    } else {
        met
    }
}

/// A region map: the outcome of every start of the grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegionMap {
    pub plane: Plane,
    /// The grid's alpha0, deg (the columns).
    pub alpha0_deg: Vec<f64>,
    /// The grid's q0 (deg/s) or theta0 (deg) (the rows).
    pub second: Vec<f64>,
    /// Row-major, `second.len()` rows of `alpha0_deg.len()`.
    pub outcomes: Vec<Outcome>,
}

impl RegionMap {
    pub fn outcome(&self, row: usize, column: usize) -> Outcome {
        self.outcomes[row * self.alpha0_deg.len() + column]
    }

    pub fn met(&self, criterion: Criterion, row: usize, column: usize) -> bool {
        self.outcome(row, column) & bit(criterion) != 0
    }

    pub fn diverged(&self, row: usize, column: usize) -> bool {
        self.outcome(row, column) & DIVERGED_BIT != 0
    }

    /// Row-major, one per start: whether it meets `criterion`.
    pub fn mask(&self, criterion: Criterion) -> Vec<bool> {
        self.outcomes
            .iter()
            .map(|o| o & bit(criterion) != 0)
            .collect()
    }

    /// Row-major, one per start: whether it diverged.
    pub fn diverged_mask(&self) -> Vec<bool> {
        self.outcomes
            .iter()
            .map(|o| o & DIVERGED_BIT != 0)
            .collect()
    }

    /// How many starts meet `criterion`.
    pub fn count(&self, criterion: Criterion) -> usize {
        self.outcomes
            .iter()
            .filter(|o| *o & bit(criterion) != 0)
            .count()
    }
}

/// Commands computed at a time by one thread: a batch of starts splits over the cores
/// for the controller's commands as it does for the plant's steps (the adaptive
/// critic's network costs more per command than a plant step).
const COMMAND_CHUNK: usize = 1024;

/// A `Controller` as a batch policy whose commands split over the env's threads:
/// command for command `env::ControllerPolicy`'s.
#[derive(Clone, Copy)]
pub struct ParallelControllerPolicy<'a>(pub &'a dyn Controller);

impl BatchPolicy for ParallelControllerPolicy<'_> {
    type Error = Infallible;
    fn commands(&mut self, input: &PolicyInput<'_>, out: &mut [f64]) -> Result<(), Infallible> {
        let controller = self.0;
        let jobs: Vec<_> = out
            .chunks_mut(COMMAND_CHUNK)
            .zip(input.states.chunks(COMMAND_CHUNK))
            .zip(input.flying.chunks(COMMAND_CHUNK))
            .collect();
        pool::run_all(jobs, |((out, states), flying)| {
            commands_of_flying(controller, states, flying, out);
        });
        Ok(())
    }
}

/// The region map of a native controller (the options are the caller's to check:
/// see `RegionOptions::validate`).
pub fn region(spec: &EnvSpec, controller: &dyn Controller, options: &RegionOptions) -> RegionMap {
    match region_of(spec, &mut ParallelControllerPolicy(controller), options) {
        Ok(m) => m,
        Err(FlyError::Policy(never)) => match never {},
        Err(FlyError::Env(e)) => panic!("the grid's starts are inside the box: {e}"),
    }
}

/// The region map of any batch policy, every start flown in one batch.
pub fn region_of<P: BatchPolicy>(
    spec: &EnvSpec,
    policy: &mut P,
    options: &RegionOptions,
) -> Result<RegionMap, FlyError<P::Error>> {
    let alpha0_deg = options.alpha0_deg.values();
    let second = options.second.values();
    let starts: Vec<PlantState> = second
        .iter()
        .flat_map(|&s| alpha0_deg.iter().map(move |&a| options.plane.state(a, s)))
        .collect();
    let outcomes = fly_batch(spec, &starts, policy)?
        .iter()
        .map(|f| outcome(&f.metrics))
        .collect();
    Ok(RegionMap {
        plane: options.plane,
        alpha0_deg,
        second,
        outcomes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_axis_includes_a_stop_on_its_grid_and_reads_round_values() {
        let a = Axis::new(-1.0, 1.0, 0.1);
        assert_eq!(a.points(), 21);
        let v = a.values();
        assert_eq!(v[13], 0.3);
        assert_eq!(*v.last().unwrap(), 1.0);
        assert_eq!(
            Axis::new(0.0, 0.9, 0.25).values(),
            vec![0.0, 0.25, 0.5, 0.75]
        );
        assert_eq!(Axis::new(2.0, 2.0, 0.25).values(), vec![2.0]);
    }

    #[test]
    fn the_outcome_bits_follow_the_criteria() {
        for c in Criterion::ALL {
            assert_eq!(bit(c).count_ones(), 1);
            assert_eq!(bit(c) & DIVERGED_BIT, 0);
        }
        let all: Outcome = Criterion::ALL.iter().map(|&c| bit(c)).sum();
        assert_eq!(all, DIVERGED_BIT - 1);
    }
}
