//! The protocol's running sums over one episode, written once: the scalar
//! `protocol::Recorder` and the vector env's structure-of-arrays tallies call the same
//! `#[inline(always)]` arithmetic, so sub-env i and a single env agree bit for bit.

use serde::{Deserialize, Serialize};

use crate::protocol::{Metrics, STALL_ALPHA_DEG};
use crate::spec::EnvSpec;

/// The constants the tally compares against, from the spec.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TallyRules {
    pub dt_s: f64,
    pub stall_rad: f64,
    /// At the limit from here on (to rounding).
    pub at_limit_rad: f64,
    pub band_rad: f64,
    pub tolerance_rad: f64,
    /// The elevator position counts in the band and tolerance (the lag actuator).
    pub full_state: bool,
}

/// Running sums of one episode (the plant state they end in is kept by the caller).
/// Counts and the flag are f64 (exact to 2^53): every lane of the vector env's pass is
/// then a double, and the pass vectorises.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tally {
    /// Control intervals flown.
    pub steps: f64,
    pub cost: f64,
    pub altitude_m: f64,
    pub min_altitude_m: f64,
    pub peak_alpha_rad: f64,
    pub steps_above_stall: f64,
    pub steps_at_limit: f64,
    pub peak_elevator_rad: f64,
    /// k + 1 for the last sample k outside the band (0 = the initial state), 0 when
    /// every sample so far was inside.
    pub outside_until: f64,
    /// 1 once the state has left the divergence bounds, else 0.
    pub diverged: f64,
}

/// 1 or 0.
#[inline(always)]
pub(crate) fn one_if(b: bool) -> f64 {
    if b {
        1.0
    } else {
        0.0
    }
}

/// Some component past `bound`, or not a number; the elevator counts with
/// `full_state`. Branch-free: the vector env tallies thousands of sub-envs per step.
#[inline(always)]
pub(crate) fn outside(state: &[f64; 4], bound: f64, full_state: bool) -> bool {
    let inside = (state[0].abs() <= bound)
        & (state[1].abs() <= bound)
        & (state[2].abs() <= bound)
        & (!full_state | (state[3].abs() <= bound));
    !inside
}

impl TallyRules {
    pub fn new(spec: &EnvSpec) -> TallyRules {
        TallyRules {
            dt_s: spec.dt_s,
            stall_rad: STALL_ALPHA_DEG.to_radians(),
            at_limit_rad: spec.elevator_limit_deg.to_radians() * (1.0 - 1e-9),
            band_rad: spec.recovery.band_deg.to_radians(),
            tolerance_rad: spec.recovery.tolerance_deg.to_radians(),
            full_state: spec.actuator != crate::elevator::Actuator::Ideal,
        }
    }

    /// The tally of an episode that starts at `initial`.
    #[inline(always)]
    pub fn start(&self, initial: &[f64; 4]) -> Tally {
        Tally {
            steps: 0.0,
            cost: 0.0,
            altitude_m: 0.0,
            min_altitude_m: 0.0,
            peak_alpha_rad: initial[0],
            steps_above_stall: 0.0,
            steps_at_limit: 0.0,
            peak_elevator_rad: 0.0,
            // The initial sample is judged on the aircraft's state alone.
            outside_until: one_if(outside(initial, self.band_rad, false)),
            diverged: 0.0,
        }
    }

    /// One control interval: the angle of attack it started from, the elevator the
    /// tail took (the saturated command, or the lagged position at the interval's
    /// end), the state it ended in, the cost and altitude change integrated over it.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub fn record(
        &self,
        t: &Tally,
        start_alpha_rad: f64,
        applied_elevator_rad: f64,
        end: &[f64; 4],
        cost: f64,
        altitude_change_m: f64,
        diverged: bool,
    ) -> Tally {
        let steps = t.steps + 1.0;
        let altitude_m = t.altitude_m + altitude_change_m;
        let e = applied_elevator_rad.abs();
        let out = outside(end, self.band_rad, self.full_state);
        Tally {
            steps,
            cost: t.cost + cost,
            altitude_m,
            min_altitude_m: t.min_altitude_m.min(altitude_m),
            peak_alpha_rad: t.peak_alpha_rad.max(end[0]),
            steps_above_stall: t.steps_above_stall + one_if(start_alpha_rad > self.stall_rad),
            steps_at_limit: t.steps_at_limit + one_if(e >= self.at_limit_rad),
            peak_elevator_rad: t.peak_elevator_rad.max(e),
            outside_until: if out { steps + 1.0 } else { t.outside_until },
            diverged: if diverged { 1.0 } else { t.diverged },
        }
    }

    /// The metrics of an episode with tally `t` that ended (so far) at `last`.
    pub fn finish(&self, t: &Tally, last: &[f64; 4]) -> Metrics {
        let diverged = t.diverged != 0.0;
        let recovered = !diverged && !outside(last, self.tolerance_rad, self.full_state);
        let in_band = !diverged && !outside(last, self.band_rad, self.full_state);
        let recovery_time_s = in_band.then_some(if t.outside_until == 0.0 {
            0.0
        } else {
            t.outside_until * self.dt_s
        });
        Metrics {
            recovered,
            diverged,
            cost: t.cost,
            recovery_time_s,
            peak_alpha_deg: t.peak_alpha_rad.to_degrees(),
            time_above_stall_s: t.steps_above_stall * self.dt_s,
            altitude_loss_m: -t.min_altitude_m,
            peak_elevator_deg: t.peak_elevator_rad.to_degrees(),
            time_at_elevator_limit_s: t.steps_at_limit * self.dt_s,
            steps: t.steps as usize,
            final_alpha_deg: last[0].to_degrees(),
        }
    }
}

/// The tallies of many episodes, one array per field, so that the vector env's
/// pass over its sub-envs vectorises.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Tallies {
    pub steps: Vec<f64>,
    pub cost: Vec<f64>,
    pub altitude_m: Vec<f64>,
    pub min_altitude_m: Vec<f64>,
    pub peak_alpha_rad: Vec<f64>,
    pub steps_above_stall: Vec<f64>,
    pub steps_at_limit: Vec<f64>,
    pub peak_elevator_rad: Vec<f64>,
    pub outside_until: Vec<f64>,
    pub diverged: Vec<f64>,
}

/// Sub-env `i`'s tally out of arrays of tallies (`Tallies` or its slices).
macro_rules! tally_at {
    ($t:expr, $i:expr) => {
        Tally {
            steps: $t.steps[$i],
            cost: $t.cost[$i],
            altitude_m: $t.altitude_m[$i],
            min_altitude_m: $t.min_altitude_m[$i],
            peak_alpha_rad: $t.peak_alpha_rad[$i],
            steps_above_stall: $t.steps_above_stall[$i],
            steps_at_limit: $t.steps_at_limit[$i],
            peak_elevator_rad: $t.peak_elevator_rad[$i],
            outside_until: $t.outside_until[$i],
            diverged: $t.diverged[$i],
        }
    };
}

impl Tallies {
    pub fn new(n: usize, fill: &Tally) -> Tallies {
        Tallies {
            steps: vec![fill.steps; n],
            cost: vec![fill.cost; n],
            altitude_m: vec![fill.altitude_m; n],
            min_altitude_m: vec![fill.min_altitude_m; n],
            peak_alpha_rad: vec![fill.peak_alpha_rad; n],
            steps_above_stall: vec![fill.steps_above_stall; n],
            steps_at_limit: vec![fill.steps_at_limit; n],
            peak_elevator_rad: vec![fill.peak_elevator_rad; n],
            outside_until: vec![fill.outside_until; n],
            diverged: vec![fill.diverged; n],
        }
    }

    /// Every field's first `m` values, as slices of one length: indexing them in a
    /// loop to `m` needs no bounds checks, so the loop vectorises.
    #[inline(always)]
    pub fn slices(&mut self, m: usize) -> TallySlices<'_> {
        TallySlices {
            steps: &mut self.steps[..m],
            cost: &mut self.cost[..m],
            altitude_m: &mut self.altitude_m[..m],
            min_altitude_m: &mut self.min_altitude_m[..m],
            peak_alpha_rad: &mut self.peak_alpha_rad[..m],
            steps_above_stall: &mut self.steps_above_stall[..m],
            steps_at_limit: &mut self.steps_at_limit[..m],
            peak_elevator_rad: &mut self.peak_elevator_rad[..m],
            outside_until: &mut self.outside_until[..m],
            diverged: &mut self.diverged[..m],
        }
    }

    #[inline(always)]
    pub fn get(&self, i: usize) -> Tally {
        tally_at!(self, i)
    }

    #[inline(always)]
    pub fn set(&mut self, i: usize, t: &Tally) {
        self.slices(self.steps.len()).set(i, t);
    }
}

/// `Tallies::slices`.
pub struct TallySlices<'a> {
    pub steps: &'a mut [f64],
    pub cost: &'a mut [f64],
    pub altitude_m: &'a mut [f64],
    pub min_altitude_m: &'a mut [f64],
    pub peak_alpha_rad: &'a mut [f64],
    pub steps_above_stall: &'a mut [f64],
    pub steps_at_limit: &'a mut [f64],
    pub peak_elevator_rad: &'a mut [f64],
    pub outside_until: &'a mut [f64],
    pub diverged: &'a mut [f64],
}

impl TallySlices<'_> {
    #[inline(always)]
    pub fn get(&self, i: usize) -> Tally {
        tally_at!(self, i)
    }

    #[inline(always)]
    pub fn set(&mut self, i: usize, t: &Tally) {
        self.steps[i] = t.steps;
        self.cost[i] = t.cost;
        self.altitude_m[i] = t.altitude_m;
        self.min_altitude_m[i] = t.min_altitude_m;
        self.peak_alpha_rad[i] = t.peak_alpha_rad;
        self.steps_above_stall[i] = t.steps_above_stall;
        self.steps_at_limit[i] = t.steps_at_limit;
        self.peak_elevator_rad[i] = t.peak_elevator_rad;
        self.outside_until[i] = t.outside_until;
        self.diverged[i] = t.diverged;
    }

    /// `t` where `keep`, the old tally elsewhere (a select per field, which the
    /// compiler vectorises).
    #[inline(always)]
    pub fn set_if(&mut self, i: usize, keep: bool, t: &Tally) {
        let old = self.get(i);
        let pick = Tally {
            steps: if keep { t.steps } else { old.steps },
            cost: if keep { t.cost } else { old.cost },
            altitude_m: if keep { t.altitude_m } else { old.altitude_m },
            min_altitude_m: if keep {
                t.min_altitude_m
            } else {
                old.min_altitude_m
            },
            peak_alpha_rad: if keep {
                t.peak_alpha_rad
            } else {
                old.peak_alpha_rad
            },
            steps_above_stall: if keep {
                t.steps_above_stall
            } else {
                old.steps_above_stall
            },
            steps_at_limit: if keep {
                t.steps_at_limit
            } else {
                old.steps_at_limit
            },
            peak_elevator_rad: if keep {
                t.peak_elevator_rad
            } else {
                old.peak_elevator_rad
            },
            outside_until: if keep {
                t.outside_until
            } else {
                old.outside_until
            },
            diverged: if keep { t.diverged } else { old.diverged },
        };
        self.set(i, &pick);
    }
}
