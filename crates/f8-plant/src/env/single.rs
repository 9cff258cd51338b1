//! `Env`: one F-8 stall-recovery episode at a time, with the rules of the Gymnasium
//! env (reset, step, termination, truncation, reward, metrics). The protocol flies
//! its controllers through it too.

use serde::{Deserialize, Serialize};

use crate::env::error::EnvError;
use crate::env::rules::{flat, Rules};
use crate::env::tally::Tally;
use crate::plant::PlantState;
use crate::protocol::{Metrics, Recorder};
use crate::robust::{PlantDraw, World};
use crate::spec::EnvSpec;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
enum Phase {
    Unstarted,
    Running,
    Ended,
}

/// What one env step gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// The sum of the step's intervals' rewards (see `Rules::reward`).
    pub reward: f64,
    /// The aircraft departed (left the divergence bounds).
    pub terminated: bool,
    /// The horizon, or the step limit, came first.
    pub truncated: bool,
    /// The deflection the tail had over the step's last interval, rad.
    pub elevator_rad: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Snapshot", into = "Snapshot")]
pub struct Env {
    rules: Rules,
    recorder: Recorder,
    episode: Episode,
}

/// Where the episode is, besides the recorder's sums.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Episode {
    state: PlantState,
    decisions: usize,
    max_decisions: Option<usize>,
    phase: Phase,
    elevator_rad: f64,
    episode_return: f64,
    /// The drawn plant, its air and sensors (a spec with robustness tables only).
    #[serde(default)]
    world: Option<World>,
}

/// What an `Env` is, as data: the rules (the recorder's too) follow from the spec.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Snapshot {
    spec: EnvSpec,
    tally: Tally,
    episode: Episode,
}

impl TryFrom<Snapshot> for Env {
    type Error = String;
    /// Checked as a spec file is, and the counters against the horizon, so that a
    /// tampered snapshot is an error, not a broken env.
    fn try_from(s: Snapshot) -> Result<Env, String> {
        s.spec.validate().map_err(|e| e.to_string())?;
        let rules = Rules::new(&s.spec);
        let flown = s.tally.steps;
        let counts_ok = flown >= 0.0 && flown.fract() == 0.0;
        if !counts_ok
            || flown > rules.horizon_intervals as f64
            || s.episode.max_decisions == Some(0)
        {
            return Err(format!(
                "{flown} intervals flown, max_steps {:?}: not an episode of {}",
                s.episode.max_decisions, s.spec.id
            ));
        }
        let started = s.episode.phase != Phase::Unstarted;
        if started && rules.robust.is_some() != s.episode.world.is_some() {
            return Err(format!(
                "an episode of {} {} a drawn plant",
                s.spec.id,
                if rules.robust.is_some() {
                    "without"
                } else {
                    "with"
                }
            ));
        }
        Ok(Env {
            recorder: Recorder::from_parts(rules.tally, s.tally, s.episode.state),
            rules,
            episode: s.episode,
        })
    }
}

impl From<Env> for Snapshot {
    fn from(e: Env) -> Snapshot {
        Snapshot {
            tally: *e.recorder.tally(),
            spec: e.rules.spec,
            episode: e.episode,
        }
    }
}

impl Env {
    pub fn new(spec: &EnvSpec) -> Env {
        let rules = Rules::new(spec);
        let state = PlantState::zeros();
        Env {
            recorder: Recorder::with_rules(rules.tally, &state),
            rules,
            episode: Episode {
                state,
                decisions: 0,
                max_decisions: None,
                phase: Phase::Unstarted,
                elevator_rad: 0.0,
                episode_return: 0.0,
                world: None,
            },
        }
    }

    pub fn rules(&self) -> &Rules {
        &self.rules
    }

    pub fn spec(&self) -> &EnvSpec {
        &self.rules.spec
    }

    /// Truncate after this many steps too (Gymnasium's `max_episode_steps`), from the
    /// next reset on; `None`: at the horizon only.
    pub fn set_max_steps(&mut self, max_steps: Option<usize>) -> Result<(), EnvError> {
        if max_steps == Some(0) {
            return Err(EnvError::ZeroEpisodeSteps(0));
        }
        self.episode.max_decisions = max_steps;
        Ok(())
    }

    pub fn max_steps(&self) -> Option<usize> {
        self.episode.max_decisions
    }

    /// Start an episode at `state` (checked by `env::initial_state`); with
    /// robustness tables, the plant of episode seed 0.
    pub fn reset(&mut self, state: PlantState) {
        self.reset_seeded(state, 0);
    }

    /// Start an episode at `state`; with robustness tables its plant, gusts and
    /// sensor noise are those of `episode_seed` (ignored without them).
    pub fn reset_seeded(&mut self, state: PlantState, episode_seed: u64) {
        self.episode.world = self
            .rules
            .robust
            .as_ref()
            .map(|r| World::new(r, episode_seed, &state));
        self.episode.state = state;
        self.recorder = Recorder::with_rules(self.rules.tally, &state);
        self.episode.decisions = 0;
        self.episode.phase = Phase::Running;
        self.episode.elevator_rad = state[3];
        self.episode.episode_return = 0.0;
    }

    /// One step with `action`, the elevator command as a fraction of its limit
    /// (clipped to [-1, 1]).
    pub fn step(&mut self, action: f64) -> Result<Transition, EnvError> {
        if !action.is_finite() {
            return Err(EnvError::NonFiniteAction { value: action });
        }
        self.step_command(self.rules.command(action))
    }

    /// One step with the elevator commanded to `command_rad` (saturated by the
    /// plant), held over `action_repeat` intervals or up to the horizon.
    pub fn step_command(&mut self, command_rad: f64) -> Result<Transition, EnvError> {
        match self.episode.phase {
            Phase::Unstarted => return Err(EnvError::NotReset),
            Phase::Ended => return Err(EnvError::EpisodeEnded),
            Phase::Running => {}
        }
        let r = &self.rules;
        let repeat = r
            .action_repeat
            .min(r.horizon_intervals - self.recorder.steps());
        let (mut reward, mut diverged) = (0.0, false);
        for k in 0..repeat {
            let (out, command_rad) = match (self.episode.world.as_mut(), r.robust.as_ref()) {
                (Some(world), Some(robust)) => {
                    world.interval(robust, &self.episode.state, command_rad)
                }
                _ => (r.plant.step(&self.episode.state, command_rad), command_rad),
            };
            let end = flat(&out.state);
            self.episode.elevator_rad = r.applied(command_rad, end[3]);
            diverged = r.diverged(&end);
            self.recorder.record(
                self.episode.state[0],
                self.episode.elevator_rad,
                &out,
                diverged,
            );
            let pay = r.reward(out.cost, &end, diverged);
            reward = if k == 0 { pay } else { reward + pay };
            self.episode.state = out.state;
            if diverged {
                break;
            }
        }
        if let (Some(world), Some(robust)) = (self.episode.world.as_mut(), r.robust.as_ref()) {
            world.measure(robust);
        }
        self.episode.decisions += 1;
        self.episode.episode_return += reward;
        let truncated = !diverged
            && (self.recorder.steps() >= r.horizon_intervals
                || self
                    .episode
                    .max_decisions
                    .is_some_and(|m| self.episode.decisions >= m));
        if diverged || truncated {
            self.episode.phase = Phase::Ended;
        }
        Ok(Transition {
            reward,
            terminated: diverged,
            truncated,
            elevator_rad: self.episode.elevator_rad,
        })
    }

    /// The plant state `[alpha, theta, q, elevator]` (with the ideal actuator the last
    /// is the last applied command).
    pub fn state(&self) -> &PlantState {
        &self.episode.state
    }

    /// What the agent sees (the measured state with sensor noise, else the state),
    /// as the observation.
    pub fn observe(&self, obs: &mut [f32]) {
        self.rules.observe(&flat(&self.observed_state()), obs);
    }

    /// The state as the agent measures it: the plant state without a `[sensor]`
    /// table. Reward, metrics and termination use `state()`.
    pub fn observed_state(&self) -> PlantState {
        match &self.episode.world {
            Some(w) => w.observed(&self.episode.state),
            None => self.episode.state,
        }
    }

    /// The plant this episode drew (a spec with robustness tables, after a reset).
    pub fn plant_draw(&self) -> Option<&PlantDraw> {
        self.episode.world.as_ref().map(|w| &w.draw)
    }

    pub fn started(&self) -> bool {
        self.episode.phase != Phase::Unstarted
    }

    pub fn ended(&self) -> bool {
        self.episode.phase == Phase::Ended
    }

    /// The protocol metrics of the episode so far.
    pub fn metrics(&self) -> Result<Metrics, EnvError> {
        if self.episode.phase == Phase::Unstarted {
            return Err(EnvError::NotReset);
        }
        Ok(self.recorder.finish())
    }

    /// The undiscounted return of the episode so far.
    pub fn episode_return(&self) -> f64 {
        self.episode.episode_return
    }

    /// Env steps taken in this episode.
    pub fn steps(&self) -> usize {
        self.episode.decisions
    }

    /// Steps in the horizon (a `max_steps` may end the episode sooner).
    pub fn horizon_steps(&self) -> usize {
        self.rules.horizon_steps()
    }

    pub fn elevator_rad(&self) -> f64 {
        self.episode.elevator_rad
    }

    pub fn altitude_m(&self) -> f64 {
        self.recorder.altitude_m()
    }

    pub fn cost(&self) -> f64 {
        self.recorder.cost()
    }

    /// Control intervals flown in this episode.
    pub fn intervals(&self) -> usize {
        self.recorder.steps()
    }
}
