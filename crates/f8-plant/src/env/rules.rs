//! The env's rules, resolved once from a spec: what an action commands, what the tail
//! takes, when the aircraft has departed, what a step pays, what the agent sees.

use std::mem::MaybeUninit;

use serde::{Deserialize, Serialize};

use crate::env::tally::{outside, TallyRules};
use crate::plant::{Plant, PlantState};
use crate::robust::RobustRules;
use crate::spec::EnvSpec;

#[derive(Debug, Clone, PartialEq)]
pub struct Rules {
    pub spec: EnvSpec,
    pub plant: Plant,
    pub limit_rad: f64,
    pub lag: bool,
    /// 3 (`[alpha, theta, q]`), or 4 with the lag (the elevator position appended).
    pub obs_dim: usize,
    /// The observation Box's bound per component (float32, as the Box has it).
    pub obs_high: [f32; 4],
    pub penalty: f64,
    /// |alpha|, |theta| (rad) and |q| (rad/s) past which the aircraft has departed.
    pub bounds_rad: [f64; 3],
    pub tally: TallyRules,
    /// Control intervals of `dt_s` per env step.
    pub action_repeat: usize,
    /// Control intervals in the horizon.
    pub horizon_intervals: usize,
    /// The reward variant's L1 weight times `dt_s` (0 for the paper's reward).
    pub l1_per_interval: f64,
    /// The reward variant's bonus times `dt_s` (0: none), paid inside the recovery
    /// tolerance (the tally's: the lag's deflection too).
    pub bonus_per_interval: f64,
    /// The robustness tables (`None`: the nominal plant, stepped by the nominal
    /// kernels; decided here once, not per step).
    pub robust: Option<RobustRules>,
}

impl Rules {
    pub fn new(spec: &EnvSpec) -> Rules {
        let plant = spec.plant();
        let b = spec.divergence.bounds_rad();
        let limit_rad = spec.elevator_limit_deg.to_radians();
        Rules {
            spec: spec.clone(),
            plant,
            limit_rad,
            lag: plant.elevator.has_lag(),
            obs_dim: plant.state_dim(),
            obs_high: [b[0] as f32, b[1] as f32, b[2] as f32, limit_rad as f32],
            penalty: spec.divergence_penalty,
            bounds_rad: [b[0], b[1], b[2]],
            tally: TallyRules::new(spec),
            action_repeat: spec.action_repeat as usize,
            horizon_intervals: spec.max_episode_steps(),
            l1_per_interval: spec.reward.l1_weight * spec.dt_s,
            bonus_per_interval: spec.reward.tolerance_bonus_per_s * spec.dt_s,
            robust: RobustRules::new(spec),
        }
    }

    /// Env steps in the horizon (`EnvSpec::horizon_steps`).
    pub fn horizon_steps(&self) -> usize {
        self.spec.horizon_steps()
    }

    /// The elevator command (rad) of an action (a fraction of the limit, finite).
    #[inline(always)]
    pub fn command(&self, action: f64) -> f64 {
        action.clamp(-1.0, 1.0) * self.limit_rad
    }

    /// The deflection the tail had over an interval flown with `command_rad` that
    /// ended with the elevator component `end_elevator_rad`.
    #[inline(always)]
    pub fn applied(&self, command_rad: f64, end_elevator_rad: f64) -> f64 {
        if self.lag {
            end_elevator_rad
        } else {
            self.plant.elevator.saturate(command_rad)
        }
    }

    /// Past a divergence bound, or not a number (branch-free).
    #[inline(always)]
    pub fn diverged(&self, state: &[f64; 4]) -> bool {
        let b = &self.bounds_rad;
        !((state[0].abs() <= b[0]) & (state[1].abs() <= b[1]) & (state[2].abs() <= b[2]))
    }

    /// What one interval that ended in `state` pays: minus its cost, minus the
    /// reward variant's L1 term, minus the penalty when it departs, plus the variant's
    /// bonus when it ends inside the tolerance. An interval that blows up still pays
    /// the penalty with a finite reward.
    #[inline(always)]
    pub fn reward(&self, cost: f64, state: &[f64; 4], diverged: bool) -> f64 {
        let cost = if cost.is_finite() { cost } else { 0.0 };
        // Without the variant nothing is added, so the paper's reward keeps its bits.
        let l1 = if self.l1_per_interval == 0.0 {
            0.0
        } else {
            let l1 = self.l1_per_interval * (state[0].abs() + state[1].abs() + state[2].abs());
            if l1.is_finite() {
                l1
            } else {
                0.0
            }
        };
        let paid = -cost - l1 - if diverged { self.penalty } else { 0.0 };
        // Added only when earned (`+ 0.0` would turn a reward of -0.0 into +0.0), and
        // with `&`, not `&&`: a select, which keeps the interval loop vectorised.
        let t = &self.tally;
        if (self.bonus_per_interval != 0.0) & !outside(state, t.tolerance_rad, t.full_state) {
            paid + self.bonus_per_interval
        } else {
            paid
        }
    }

    /// The observation: the state as float32, clipped into the Box (a diverged state
    /// lies outside it; a non-number becomes 0).
    #[inline(always)]
    pub fn observe(&self, state: &[f64; 4], obs: &mut [f32]) {
        for (i, o) in obs.iter_mut().enumerate().take(self.obs_dim) {
            *o = self.shown(state, i);
        }
    }

    /// [`Rules::observe`] into memory not yet written (a step's output array).
    #[inline(always)]
    pub(crate) fn observe_into(&self, state: &[f64; 4], obs: &mut [MaybeUninit<f32>]) {
        for (i, o) in obs.iter_mut().enumerate().take(self.obs_dim) {
            o.write(self.shown(state, i));
        }
    }

    #[inline(always)]
    fn shown(&self, state: &[f64; 4], i: usize) -> f32 {
        let v = state[i] as f32;
        let h = self.obs_high[i];
        if v.is_nan() {
            0.0
        } else {
            v.max(-h).min(h)
        }
    }
}

/// A plant state as the flat array the kernels use.
#[inline(always)]
pub fn flat(s: &PlantState) -> [f64; 4] {
    [s[0], s[1], s[2], s[3]]
}

/// How a vector env starts a sub-env's next episode after one ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Autoreset {
    /// The step after the end resets it, ignoring its action (Gymnasium's default).
    NextStep,
    /// The ending step resets it and returns the new episode's first observation.
    SameStep,
    /// The caller resets it; stepping it before is an error.
    Disabled,
}
