//! The stall-recovery protocol: fly a controller from an initial state over the
//! spec's horizon and measure what the paper and the comparison report need.

use serde::{Deserialize, Serialize};

use crate::controller::Controller;
use crate::env::fly::Flight;
use crate::env::rules::flat;
use crate::env::single::Env;
use crate::env::tally::{Tally, TallyRules};
use crate::plant::{PlantState, StepOutput};
use crate::spec::EnvSpec;

/// The F-8 stalls above this angle of attack at Mach 0.85, 30,000 ft.
pub const STALL_ALPHA_DEG: f64 = 23.5;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Inside the recovery tolerance at the end of the horizon, never diverged.
    pub recovered: bool,
    pub diverged: bool,
    /// `J = 1/2 integral (x^T Q x + R u^2) dt` over the flown part of the horizon.
    pub cost: f64,
    /// From when on the state stays in the recovery band; `None` if it does not end
    /// there.
    pub recovery_time_s: Option<f64>,
    pub peak_alpha_deg: f64,
    pub time_above_stall_s: f64,
    /// `h(0) - min h(t)`, m.
    pub altitude_loss_m: f64,
    pub peak_elevator_deg: f64,
    pub time_at_elevator_limit_s: f64,
    /// Control intervals flown.
    pub steps: usize,
    /// The angle of attack the flight ended at (the no-departure criterion's).
    pub final_alpha_deg: f64,
}

/// Accumulates the metrics step by step, so that the Gymnasium env and the native
/// protocol compute them with the same code (`env::tally`, which the vector env's
/// arrays of tallies run too).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Recorder {
    rules: TallyRules,
    tally: Tally,
    last: PlantState,
}

impl Recorder {
    pub fn new(spec: &EnvSpec, initial: &PlantState) -> Recorder {
        Recorder::with_rules(TallyRules::new(spec), initial)
    }

    /// A recorder that goes on from `tally` at `last` (an env's snapshot).
    pub(crate) fn from_parts(rules: TallyRules, tally: Tally, last: PlantState) -> Recorder {
        Recorder { rules, tally, last }
    }

    pub(crate) fn tally(&self) -> &Tally {
        &self.tally
    }

    pub(crate) fn with_rules(rules: TallyRules, initial: &PlantState) -> Recorder {
        Recorder {
            tally: rules.start(&flat(initial)),
            rules,
            last: *initial,
        }
    }

    /// One control interval: the angle of attack it started from, the elevator the
    /// tail took (rad; the saturated command, or the lagged position at the
    /// interval's end), and what the plant returned.
    #[inline]
    pub fn record(
        &mut self,
        start_alpha_rad: f64,
        applied_elevator_rad: f64,
        out: &StepOutput,
        diverged: bool,
    ) {
        self.tally = self.rules.record(
            &self.tally,
            start_alpha_rad,
            applied_elevator_rad,
            &flat(&out.state),
            out.cost,
            out.altitude_change_m,
            diverged,
        );
        self.last = out.state;
    }

    pub fn cost(&self) -> f64 {
        self.tally.cost
    }

    pub fn altitude_m(&self) -> f64 {
        self.tally.altitude_m
    }

    pub fn steps(&self) -> usize {
        self.tally.steps as usize
    }

    pub fn diverged(&self) -> bool {
        self.tally.diverged != 0.0
    }

    pub fn finish(&self) -> Metrics {
        self.rules.finish(&self.tally, &flat(&self.last))
    }
}

/// One sample of a flown trajectory, at the start of a control interval (the last
/// sample is the final state, with the elevator of the last interval).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    pub t_s: f64,
    pub state: PlantState,
    pub elevator_rad: f64,
    pub altitude_m: f64,
    pub cost: f64,
}

/// Fly `controller` from `initial` through the env core, optionally keeping the
/// time history: the controller decides every `action_repeat` intervals.
fn fly(
    spec: &EnvSpec,
    controller: &dyn Controller,
    initial: &PlantState,
    episode_seed: u64,
    keep: bool,
) -> (Flight, Vec<Sample>) {
    let mut env = Env::new(spec);
    env.reset_seeded(*initial, episode_seed);
    let mut history = Vec::new();
    loop {
        let state = *env.state();
        let before = (env.intervals(), env.altitude_m(), env.cost());
        let t = env
            .step_command(controller.command(&env.observed_state()))
            .expect("the episode runs until it ends");
        if keep {
            history.push(Sample {
                t_s: before.0 as f64 * spec.dt_s,
                state,
                elevator_rad: t.elevator_rad,
                altitude_m: before.1,
                cost: before.2,
            });
        }
        if t.terminated || t.truncated {
            break;
        }
    }
    let metrics = env.metrics().expect("the env was reset");
    if keep {
        history.push(Sample {
            t_s: metrics.steps as f64 * spec.dt_s,
            state: *env.state(),
            elevator_rad: env.elevator_rad(),
            altitude_m: env.altitude_m(),
            cost: env.cost(),
        });
    }
    let flight = Flight {
        metrics,
        episode_return: env.episode_return(),
    };
    (flight, history)
}

/// The protocol's metrics and return for `controller` from `initial`.
pub fn fly_one(spec: &EnvSpec, controller: &dyn Controller, initial: &PlantState) -> Flight {
    fly(spec, controller, initial, 0, false).0
}

/// `fly_one` on the plant (gusts, sensor noise) of episode seed `episode_seed`: the
/// same as seed 0 for a spec without robustness tables.
pub fn fly_seeded(
    spec: &EnvSpec,
    controller: &dyn Controller,
    initial: &PlantState,
    episode_seed: u64,
) -> Flight {
    fly(spec, controller, initial, episode_seed, false).0
}

/// The protocol's metrics for `controller` from `initial`.
pub fn run(spec: &EnvSpec, controller: &dyn Controller, initial: &PlantState) -> Metrics {
    fly_one(spec, controller, initial).metrics
}

/// The metrics and the time history.
pub fn simulate(
    spec: &EnvSpec,
    controller: &dyn Controller,
    initial: &PlantState,
) -> (Metrics, Vec<Sample>) {
    let (flight, history) = fly(spec, controller, initial, 0, true);
    (flight.metrics, history)
}

/// The protocol from `alpha0_deg` with theta = q = 0 and the elevator at neutral.
pub fn run_from_alpha(spec: &EnvSpec, controller: &dyn Controller, alpha0_deg: f64) -> Metrics {
    run(spec, controller, &alpha_state(alpha0_deg))
}

pub fn alpha_state(alpha0_deg: f64) -> PlantState {
    PlantState::new(alpha0_deg.to_radians(), 0.0, 0.0, 0.0)
}
