//! `VectorEnv`: N independent episodes of `Env`'s rules stepped together.
//!
//! The plants step as `batch::Batch`es (bit for bit `Plant::step` per plant) and the
//! rest of each step runs as passes over structure-of-arrays (`env::tally`, the same
//! arithmetic as the single env's recorder), so sub-env i is bit for bit an `Env`
//! given the same initial states and actions. Large vectors split into one chunk per
//! core, stepped on a persistent pool (`env::pool`).
//!
//! Initial states come from per-sub-env queues that the caller fills (the Python
//! package draws them from each sub-env's `np_random`, as the single env does).

use std::mem::MaybeUninit;

use ndarray::{Array1, Array2, ArrayViewMut1, ArrayViewMut2};

use crate::env::chunk::{Chunk, ChunkEnds, Input, RawOut};
use crate::env::error::{EnvError, MAX_ENVS};
use crate::env::pool;
use crate::env::rules::{flat, Autoreset, Rules};
use crate::plant::PlantState;
use crate::protocol::Metrics;
use crate::spec::EnvSpec;

/// From this many sub-envs a step splits over the cores: below, handing work to
/// another thread (a few microseconds) costs more than it saves.
const PARALLEL_FROM: usize = 2048;

/// Sub-envs per chunk. A chunk's arrays (about thirty columns of `f64`) then stay
/// within a core's L2 cache, and its kernel's state within L1, from one pass of the
/// step to the next: at 4096 sub-envs on two cores, chunks of 256 step in 0.73 of
/// the time of chunks of 512 (best of eight alternating rounds of
/// `vector_env/step/4096`). Chunks are claimed one at a time, so a thread that the
/// machine's other load delays holds up at most one small chunk.
const CHUNK: usize = 256;

/// An episode that ended in a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ending {
    pub index: usize,
    pub metrics: Metrics,
    pub episode_return: f64,
    /// Env steps the episode took.
    pub steps: usize,
    /// The episode's last observation (the first `obs_dim` values).
    pub final_observation: [f32; 4],
}

/// Everything one step gives, as owned arrays (handed to numpy without a copy).
#[derive(Debug, Clone)]
pub struct StepBatch {
    pub observations: Array2<f32>,
    pub rewards: Array1<f64>,
    pub terminated: Array1<bool>,
    pub truncated: Array1<bool>,
    /// The deflection the tail had over the step's last interval (0 where it did not
    /// step).
    pub elevator_deg: Array1<f64>,
    /// Altitude change since the episode's start (0 where it did not step).
    pub altitude_m: Array1<f64>,
    /// The sub-envs that flew this step (false: they reset, or wait for a reset).
    pub stepped: Array1<bool>,
    /// In sub-env order.
    pub endings: Vec<Ending>,
    /// Sub-envs whose queue of initial states this step emptied.
    pub hungry: Vec<usize>,
}

/// The step's outputs, written into arrays the caller provides (C-contiguous, one
/// row per sub-env): `VectorEnv::step_into`. The Python binding passes numpy's own,
/// made uninitialised: the step writes every element (each chunk its share, on its
/// own core), so they need no zeroing.
#[derive(Debug)]
pub struct StepViews<'a> {
    pub observations: ArrayViewMut2<'a, MaybeUninit<f32>>,
    pub rewards: ArrayViewMut1<'a, MaybeUninit<f64>>,
    pub terminated: ArrayViewMut1<'a, MaybeUninit<bool>>,
    pub truncated: ArrayViewMut1<'a, MaybeUninit<bool>>,
    pub elevator_deg: ArrayViewMut1<'a, MaybeUninit<f64>>,
    pub altitude_m: ArrayViewMut1<'a, MaybeUninit<f64>>,
    pub stepped: ArrayViewMut1<'a, MaybeUninit<bool>>,
}

/// What a step ended, beside the arrays of `StepViews`.
#[derive(Debug, Clone, Default)]
pub struct StepEnds {
    /// In sub-env order.
    pub endings: Vec<Ending>,
    /// Sub-envs whose queue of initial states this step emptied.
    pub hungry: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct VectorEnv {
    rules: Rules,
    n: usize,
    chunk_len: usize,
    /// The chunks step on the pool's threads (else one after the other, here).
    parallel: bool,
    max_decisions: Option<usize>,
    autoreset: Autoreset,
    chunks: Vec<Chunk>,
}

impl VectorEnv {
    /// `num_envs` sub-envs of `spec`, truncated after `max_steps` steps too (or at the
    /// horizon only).
    pub fn new(
        spec: &EnvSpec,
        num_envs: usize,
        max_steps: Option<usize>,
        autoreset: Autoreset,
    ) -> Result<VectorEnv, EnvError> {
        if num_envs == 0 {
            return Err(EnvError::NoEnvs(num_envs));
        }
        if num_envs > MAX_ENVS {
            return Err(EnvError::TooManyEnvs(num_envs));
        }
        if max_steps == Some(0) {
            return Err(EnvError::ZeroEpisodeSteps(0));
        }
        let rules = Rules::new(spec);
        let n_chunks = (num_envs / CHUNK).max(1);
        let parallel = num_envs >= PARALLEL_FROM && pool::threads() > 1;
        let chunk_len = num_envs.div_ceil(n_chunks);
        let chunks = (0..num_envs)
            .step_by(chunk_len)
            .map(|first| Chunk::new(&rules, chunk_len.min(num_envs - first)))
            .collect();
        Ok(VectorEnv {
            rules,
            n: num_envs,
            chunk_len,
            parallel,
            max_decisions: max_steps,
            autoreset,
            chunks,
        })
    }

    pub fn rules(&self) -> &Rules {
        &self.rules
    }

    pub fn num_envs(&self) -> usize {
        self.n
    }

    pub fn autoreset(&self) -> Autoreset {
        self.autoreset
    }

    pub fn max_steps(&self) -> Option<usize> {
        self.max_decisions
    }

    fn locate(&self, i: usize) -> Result<(usize, usize), EnvError> {
        if i >= self.n {
            return Err(EnvError::NoSuchEnv {
                index: i,
                num_envs: self.n,
            });
        }
        Ok((i / self.chunk_len, i % self.chunk_len))
    }

    /// Append initial states to sub-env `i`'s queue (episode seed 0 each).
    pub fn push_initial_states(&mut self, i: usize, states: &[PlantState]) -> Result<(), EnvError> {
        let (k, j) = self.locate(i)?;
        self.chunks[k].push(j, states, &[]);
        Ok(())
    }

    /// Append initial states with their episode seeds (see `Env::reset_seeded`) to
    /// sub-env `i`'s queue; a missing seed is 0.
    pub fn push_initial_draws(
        &mut self,
        i: usize,
        states: &[PlantState],
        seeds: &[u64],
    ) -> Result<(), EnvError> {
        let (k, j) = self.locate(i)?;
        self.chunks[k].push(j, states, seeds);
        Ok(())
    }

    /// Forget sub-env `i`'s queued initial states (it was seeded anew).
    pub fn clear_queue(&mut self, i: usize) -> Result<(), EnvError> {
        let (k, j) = self.locate(i)?;
        self.chunks[k].clear_queue(j);
        Ok(())
    }

    pub fn queue_len(&self, i: usize) -> Result<usize, EnvError> {
        let (k, j) = self.locate(i)?;
        Ok(self.chunks[k].queues[j].len())
    }

    /// Whether sub-env `i` has been reset at least once (else a step fails).
    pub fn started(&self, i: usize) -> Result<bool, EnvError> {
        let (k, j) = self.locate(i)?;
        Ok(!self.chunks[k].fresh[j])
    }

    /// Reset sub-env `i` now: to `state`, or to the next of its queue when `None`.
    /// With robustness tables a given state still takes the next entry's episode
    /// seed, as the single env draws one at every reset.
    pub fn reset_env(&mut self, i: usize, state: Option<PlantState>) -> Result<(), EnvError> {
        let (k, j) = self.locate(i)?;
        let chunk = &mut self.chunks[k];
        match state {
            Some(s) if self.rules.robust.is_some() => {
                if chunk.queues[j].is_empty() {
                    return Err(EnvError::NoInitialState { index: i });
                }
                chunk.reset_from_queue(&self.rules, j);
                let seed = chunk.worlds[j].draw.seed;
                chunk.reset_to(&self.rules, j, &s, seed);
            }
            Some(s) => chunk.reset_to(&self.rules, j, &s, 0),
            None => {
                if chunk.queues[j].is_empty() {
                    return Err(EnvError::NoInitialState { index: i });
                }
                chunk.reset_from_queue(&self.rules, j);
            }
        }
        Ok(())
    }

    /// Reset sub-env `i` now to `state` on the plant of `episode_seed`.
    pub fn reset_env_seeded(
        &mut self,
        i: usize,
        state: PlantState,
        episode_seed: u64,
    ) -> Result<(), EnvError> {
        let (k, j) = self.locate(i)?;
        self.chunks[k].reset_to(&self.rules, j, &state, episode_seed);
        Ok(())
    }

    /// The plant sub-env `i` drew (a spec with robustness tables).
    pub fn plant_draw(&self, i: usize) -> Result<Option<crate::robust::PlantDraw>, EnvError> {
        let (k, j) = self.locate(i)?;
        Ok(self.chunks[k].worlds.get(j).map(|w| w.draw))
    }

    pub fn state(&self, i: usize) -> Result<PlantState, EnvError> {
        let (k, j) = self.locate(i)?;
        Ok(self.chunks[k].batch.get(j))
    }

    /// The protocol metrics of sub-env `i`'s episode so far.
    pub fn metrics(&self, i: usize) -> Result<Metrics, EnvError> {
        let (k, j) = self.locate(i)?;
        let chunk = &self.chunks[k];
        if chunk.fresh[j] {
            return Err(EnvError::NotReset);
        }
        Ok(self
            .rules
            .tally
            .finish(&chunk.tallies.get(j), &flat(&chunk.batch.get(j))))
    }

    fn states_iter(&self) -> impl Iterator<Item = PlantState> + '_ {
        self.chunks
            .iter()
            .flat_map(|c| (0..c.len()).map(move |j| c.batch.get(j)))
    }

    /// What every sub-env shows: measured states with sensors, else the states.
    fn observed_iter(&self) -> impl Iterator<Item = PlantState> + '_ {
        self.chunks
            .iter()
            .flat_map(|c| (0..c.len()).map(move |j| c.observed(j)))
    }

    /// The states as the agents measure them into `out` (the plant states without a
    /// `[sensor]` table).
    pub fn observed_states_into(&self, out: &mut Vec<PlantState>) {
        out.clear();
        out.extend(self.observed_iter());
    }

    /// The observations of every sub-env, `(N, obs_dim)`.
    pub fn observations(&self) -> Array2<f32> {
        let d = self.rules.obs_dim;
        let mut obs = Array2::<f32>::zeros((self.n, d));
        let flat_obs = obs.as_slice_mut().expect("a new array is contiguous");
        for (i, s) in self.observed_iter().enumerate() {
            self.rules
                .observe(&flat(&s), &mut flat_obs[i * d..(i + 1) * d]);
        }
        obs
    }

    /// The plant states, `(N, 4)`.
    pub fn states(&self) -> Array2<f64> {
        let mut states = Array2::<f64>::zeros((self.n, 4));
        for (mut row, s) in states.rows_mut().into_iter().zip(self.states_iter()) {
            row.assign(&ndarray::ArrayView1::from(s.as_slice()));
        }
        states
    }

    /// The plant states into `out` (one per sub-env), without allocating.
    pub fn states_into(&self, out: &mut Vec<PlantState>) {
        out.clear();
        out.extend(self.states_iter());
    }

    /// One step of every sub-env, the actions a fraction of the elevator limit each
    /// (clipped to [-1, 1]).
    pub fn step(&mut self, actions: &[f64]) -> Result<StepBatch, EnvError> {
        self.check_actions(actions)?;
        self.step_owned(Input::Actions(actions), false)
    }

    /// `step`, its outputs written into `out`.
    pub fn step_into(&mut self, actions: &[f64], out: StepViews<'_>) -> Result<StepEnds, EnvError> {
        self.check_actions(actions)?;
        self.step_inner(Input::Actions(actions), false, out)
    }

    /// One step with the elevator commanded to `commands_rad` (saturated by the
    /// plant), as `step`.
    pub fn step_commands(&mut self, commands_rad: &[f64]) -> Result<StepBatch, EnvError> {
        self.check_count(commands_rad.len())?;
        self.step_owned(Input::Commands(commands_rad), false)
    }

    fn check_actions(&self, actions: &[f64]) -> Result<(), EnvError> {
        self.check_count(actions.len())?;
        // All of them first, branch-free; the one at fault only when there is one.
        if !actions.iter().fold(true, |ok, a| ok & a.is_finite()) {
            let (index, &value) = actions
                .iter()
                .enumerate()
                .find(|(_, a)| !a.is_finite())
                .expect("one is not finite");
            return Err(EnvError::NonFiniteSubEnvAction { index, value });
        }
        Ok(())
    }

    fn check_count(&self, got: usize) -> Result<(), EnvError> {
        if got != self.n {
            return Err(EnvError::ActionCount {
                got,
                num_envs: self.n,
            });
        }
        Ok(())
    }

    /// The batched protocol flights: commands in rad, and sub-envs whose episode ended
    /// wait without error, whatever the autoreset mode.
    pub(crate) fn step_commands_frozen(
        &mut self,
        commands_rad: &[f64],
    ) -> Result<StepBatch, EnvError> {
        self.check_count(commands_rad.len())?;
        self.step_owned(Input::Commands(commands_rad), true)
    }

    fn step_owned(&mut self, input: Input<'_>, frozen: bool) -> Result<StepBatch, EnvError> {
        let (n, d) = (self.n, self.rules.obs_dim);
        let mut observations = Array2::uninit((n, d));
        let mut rewards = Array1::uninit(n);
        let mut terminated = Array1::uninit(n);
        let mut truncated = Array1::uninit(n);
        let mut elevator_deg = Array1::uninit(n);
        let mut altitude_m = Array1::uninit(n);
        let mut stepped = Array1::uninit(n);
        let views = StepViews {
            observations: observations.view_mut(),
            rewards: rewards.view_mut(),
            terminated: terminated.view_mut(),
            truncated: truncated.view_mut(),
            elevator_deg: elevator_deg.view_mut(),
            altitude_m: altitude_m.view_mut(),
            stepped: stepped.view_mut(),
        };
        let ends = self.step_inner(input, frozen, views)?;
        // SAFETY: a step that returns Ok has written every element of every output
        // (each chunk writes its share: `chunk::RawOut`).
        let (observations, rewards, terminated, truncated, elevator_deg, altitude_m, stepped) = unsafe {
            (
                observations.assume_init(),
                rewards.assume_init(),
                terminated.assume_init(),
                truncated.assume_init(),
                elevator_deg.assume_init(),
                altitude_m.assume_init(),
                stepped.assume_init(),
            )
        };
        Ok(StepBatch {
            observations,
            rewards,
            terminated,
            truncated,
            elevator_deg,
            altitude_m,
            stepped,
            endings: ends.endings,
            hungry: ends.hungry,
        })
    }

    /// `frozen`: sub-envs whose episode ended wait without error, whatever the
    /// autoreset mode (the batched protocol flights).
    fn step_inner(
        &mut self,
        input: Input<'_>,
        frozen: bool,
        views: StepViews<'_>,
    ) -> Result<StepEnds, EnvError> {
        let (n, d) = (self.n, self.rules.obs_dim);
        let shapes_ok = views.observations.dim() == (n, d)
            && [
                views.rewards.len(),
                views.terminated.len(),
                views.truncated.len(),
                views.elevator_deg.len(),
                views.altitude_m.len(),
                views.stepped.len(),
            ]
            .iter()
            .all(|&len| len == n);
        if !shapes_ok {
            return Err(EnvError::OutputShape {
                num_envs: n,
                obs_dim: d,
            });
        }
        let StepViews {
            mut observations,
            mut rewards,
            mut terminated,
            mut truncated,
            mut elevator_deg,
            mut altitude_m,
            mut stepped,
        } = views;
        let slices = (
            observations.as_slice_mut(),
            rewards.as_slice_mut(),
            terminated.as_slice_mut(),
            truncated.as_slice_mut(),
            elevator_deg.as_slice_mut(),
            altitude_m.as_slice_mut(),
            stepped.as_slice_mut(),
        );
        let (
            Some(obs),
            Some(reward),
            Some(terminated),
            Some(truncated),
            Some(elevator_deg),
            Some(altitude_m),
            Some(stepped),
        ) = slices
        else {
            return Err(EnvError::OutputShape {
                num_envs: n,
                obs_dim: d,
            });
        };
        let out = RawOut {
            obs,
            reward,
            terminated,
            truncated,
            elevator_deg,
            altitude_m,
            stepped,
        };
        for (k, chunk) in self.chunks.iter().enumerate() {
            // A fold first, which vectorises (`position` scans a byte at a time, a
            // few percent of a 4096-env step); the one at fault only when there is one.
            if chunk.fresh.iter().fold(false, |any, &f| any | f) {
                let j = chunk.fresh.iter().position(|&f| f).unwrap_or(0);
                return Err(EnvError::NoInitialState {
                    index: k * self.chunk_len + j,
                });
            }
            let needs_queue = matches!(self.autoreset, Autoreset::NextStep | Autoreset::SameStep);
            if needs_queue && !frozen && chunk.empty_queues > 0 {
                let j = chunk.queues.iter().position(|q| q.is_empty()).unwrap_or(0);
                return Err(EnvError::NoInitialState {
                    index: k * self.chunk_len + j,
                });
            }
            if self.autoreset == Autoreset::Disabled && !frozen {
                if let Some(j) = chunk.ended.iter().position(|&e| e) {
                    return Err(EnvError::SubEnvEnded {
                        index: k * self.chunk_len + j,
                    });
                }
            }
        }
        let autoreset = if frozen {
            Autoreset::Disabled
        } else {
            self.autoreset
        };
        let rules = &self.rules;
        let max_decisions = self.max_decisions.unwrap_or(usize::MAX);
        let chunk_len = self.chunk_len;
        // Each chunk with its inputs and its share of the outputs, in order.
        let mut rest = out;
        let jobs = self.chunks.iter_mut().enumerate().map(move |(k, chunk)| {
            let m = chunk.len();
            let (part, tail) = std::mem::replace(&mut rest, RawOut::empty()).split_at(m, d);
            rest = tail;
            let offset = k * chunk_len;
            (chunk, input.range(offset, offset + m), offset, part)
        });
        let run = |(chunk, input, offset, part): (&mut Chunk, Input<'_>, usize, RawOut<'_>)| {
            chunk.run(rules, input, max_decisions, autoreset, offset, part)
        };
        let mut ends = StepEnds::default();
        let mut gather = |r: ChunkEnds| {
            ends.endings.extend(r.endings);
            ends.hungry.extend(r.hungry);
        };
        if self.parallel {
            pool::run_all(jobs.collect(), run)
                .into_iter()
                .for_each(&mut gather);
        } else {
            // One after the other, with no list of jobs or of results to allocate.
            jobs.map(run).for_each(&mut gather);
        }
        Ok(ends)
    }
}
