//! The recovery envelope: the largest alpha0 (theta0 = q0 = 0) from which a
//! controller recovers.
//!
//! The recoverable set need not be an interval, so every grid point from 0 up is
//! flown: the envelope is the top of the recoverable interval that starts at trim,
//! found to the resolution by bisection above the last grid point that recovers;
//! any recoverable islands above it are reported beside it.

use serde::{Deserialize, Serialize};

use crate::controller::Controller;
use crate::protocol::run_from_alpha;
use crate::spec::EnvSpec;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EnvelopeOptions {
    /// Highest alpha0 flown, deg.
    pub max_alpha0_deg: f64,
    /// Grid spacing of the scan, deg.
    pub scan_step_deg: f64,
    /// Bisection stops when the bracket is this narrow, deg.
    pub resolution_deg: f64,
}

impl Default for EnvelopeOptions {
    fn default() -> Self {
        EnvelopeOptions {
            max_alpha0_deg: 45.0,
            scan_step_deg: 0.05,
            resolution_deg: 0.01,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    /// Every alpha0 in [0, this] recovers (to the scan's grid), deg.
    pub alpha0_deg: f64,
    /// The smallest alpha0 found not to recover, deg (`None`: all up to the scan's top
    /// recover).
    pub first_failure_deg: Option<f64>,
    /// Grid points above the first failure that recover again, deg.
    pub islands_deg: Vec<f64>,
}

pub fn envelope(
    spec: &EnvSpec,
    controller: &dyn Controller,
    options: &EnvelopeOptions,
) -> Envelope {
    let recovers = |a: f64| run_from_alpha(spec, controller, a).recovered;
    let n = (options.max_alpha0_deg / options.scan_step_deg).round() as usize;
    let grid = |i: usize| i as f64 * options.scan_step_deg;
    let Some(fail) = (0..=n).find(|&i| !recovers(grid(i))) else {
        return Envelope {
            alpha0_deg: options.max_alpha0_deg,
            first_failure_deg: None,
            islands_deg: vec![],
        };
    };
    if fail == 0 {
        return Envelope {
            alpha0_deg: 0.0,
            first_failure_deg: Some(0.0),
            islands_deg: vec![],
        };
    }
    let (mut lo, mut hi) = (grid(fail - 1), grid(fail));
    while hi - lo > options.resolution_deg * 0.5 {
        let mid = 0.5 * (lo + hi);
        if recovers(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let islands_deg = (fail + 1..=n).map(grid).filter(|&a| recovers(a)).collect();
    Envelope {
        // Divided, not multiplied, by the grid count: 27.15, not 27.150000000000002.
        alpha0_deg: (lo / options.resolution_deg).floor() / options.resolution_deg.recip(),
        first_failure_deg: Some(hi),
        islands_deg,
    }
}
