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

use std::collections::VecDeque;

use ndarray::{Array1, Array2, ArrayViewMut1, ArrayViewMut2};

use crate::batch::{Batch, BatchOutputs};
use crate::env::error::{EnvError, MAX_ENVS};
use crate::env::pool;
use crate::env::rules::{flat, Autoreset, Rules};
use crate::env::tally::{one_if, Tallies, Tally};
use crate::isa::avx2_dispatched;
use crate::plant::PlantState;
use crate::protocol::Metrics;
use crate::spec::EnvSpec;

/// From this many sub-envs a step splits over the cores: below, handing work to
/// another thread (a few microseconds) costs more than it saves.
const PARALLEL_FROM: usize = 2048;

/// Sub-envs per chunk of a split step. Chunks are claimed one at a time, so a thread
/// that the machine's other load delays holds up at most one small chunk.
const CHUNK: usize = 512;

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
/// row per sub-env): `VectorEnv::step_into`. The Python binding passes numpy's own.
#[derive(Debug)]
pub struct StepViews<'a> {
    pub observations: ArrayViewMut2<'a, f32>,
    pub rewards: ArrayViewMut1<'a, f64>,
    pub terminated: ArrayViewMut1<'a, bool>,
    pub truncated: ArrayViewMut1<'a, bool>,
    pub elevator_deg: ArrayViewMut1<'a, f64>,
    pub altitude_m: ArrayViewMut1<'a, f64>,
    pub stepped: ArrayViewMut1<'a, bool>,
}

/// What a step ended, beside the arrays of `StepViews`.
#[derive(Debug, Clone, Default)]
pub struct StepEnds {
    /// In sub-env order.
    pub endings: Vec<Ending>,
    /// Sub-envs whose queue of initial states this step emptied.
    pub hungry: Vec<usize>,
}

/// What a chunk steps with: actions (a fraction of the limit, converted by the chunk's
/// own thread) or commands (rad).
#[derive(Clone, Copy)]
enum Input<'a> {
    Actions(&'a [f64]),
    Commands(&'a [f64]),
}

impl<'a> Input<'a> {
    fn range(self, from: usize, to: usize) -> Input<'a> {
        match self {
            Input::Actions(a) => Input::Actions(&a[from..to]),
            Input::Commands(c) => Input::Commands(&c[from..to]),
        }
    }
}

/// A contiguous run of sub-envs, stepped by one thread.
#[derive(Debug, Clone, PartialEq)]
struct Chunk {
    batch: Batch,
    commands: Vec<f64>,
    start_alpha: Vec<f64>,
    quad: BatchOutputs,
    tallies: Tallies,
    /// Env steps of the episode (f64, exact: every lane of the passes a double).
    decisions: Vec<f64>,
    returns: Vec<f64>,
    /// 1: flies this step (0: it resets now, or waits for a reset).
    live: Vec<f64>,
    /// 1: still flying within this step's intervals.
    flying: Vec<f64>,
    /// 1: departed in this step.
    departed: Vec<f64>,
    /// The episode ended: it resets at the next step (NEXT_STEP) or waits (DISABLED).
    ended: Vec<bool>,
    /// Never reset yet.
    fresh: Vec<bool>,
    queues: Vec<VecDeque<PlantState>>,
    empty_queues: usize,
}

/// One chunk's share of a step's outputs.
struct Out<'a> {
    obs: &'a mut [f32],
    reward: &'a mut [f64],
    terminated: &'a mut [bool],
    truncated: &'a mut [bool],
    elevator_deg: &'a mut [f64],
    altitude_m: &'a mut [f64],
    stepped: &'a mut [bool],
}

impl<'a> Out<'a> {
    fn split_at(self, m: usize, obs_dim: usize) -> (Out<'a>, Out<'a>) {
        let (obs, obs_rest) = self.obs.split_at_mut(m * obs_dim);
        let (reward, reward_rest) = self.reward.split_at_mut(m);
        let (terminated, terminated_rest) = self.terminated.split_at_mut(m);
        let (truncated, truncated_rest) = self.truncated.split_at_mut(m);
        let (elevator_deg, elevator_rest) = self.elevator_deg.split_at_mut(m);
        let (altitude_m, altitude_rest) = self.altitude_m.split_at_mut(m);
        let (stepped, stepped_rest) = self.stepped.split_at_mut(m);
        let head = Out {
            obs,
            reward,
            terminated,
            truncated,
            elevator_deg,
            altitude_m,
            stepped,
        };
        let tail = Out {
            obs: obs_rest,
            reward: reward_rest,
            terminated: terminated_rest,
            truncated: truncated_rest,
            elevator_deg: elevator_rest,
            altitude_m: altitude_rest,
            stepped: stepped_rest,
        };
        (head, tail)
    }
}

/// What a chunk's step ended, indices in the whole vector.
#[derive(Default)]
struct ChunkEnds {
    endings: Vec<Ending>,
    hungry: Vec<usize>,
}

impl Chunk {
    fn new(rules: &Rules, m: usize) -> Chunk {
        let zero = PlantState::zeros();
        Chunk {
            batch: Batch::new(rules.plant, m),
            commands: vec![0.0; m],
            start_alpha: vec![0.0; m],
            quad: BatchOutputs {
                cost: vec![0.0; m],
                altitude_change_m: vec![0.0; m],
            },
            tallies: Tallies::new(m, &rules.tally.start(&flat(&zero))),
            decisions: vec![0.0; m],
            returns: vec![0.0; m],
            live: vec![0.0; m],
            flying: vec![0.0; m],
            departed: vec![0.0; m],
            ended: vec![true; m],
            fresh: vec![true; m],
            queues: vec![VecDeque::new(); m],
            empty_queues: m,
        }
    }

    fn len(&self) -> usize {
        self.decisions.len()
    }

    fn reset_to(&mut self, rules: &Rules, j: usize, state: &PlantState) {
        self.batch.set(j, state);
        self.tallies.set(j, &rules.tally.start(&flat(state)));
        self.decisions[j] = 0.0;
        self.returns[j] = 0.0;
        self.ended[j] = false;
        self.fresh[j] = false;
    }

    /// Reset sub-env `j` to the next state of its queue (the caller checked it is
    /// not empty); true when that emptied the queue.
    fn reset_from_queue(&mut self, rules: &Rules, j: usize) -> bool {
        let state = self.queues[j]
            .pop_front()
            .expect("the step checked the queues");
        self.reset_to(rules, j, &state);
        let emptied = self.queues[j].is_empty();
        self.empty_queues += emptied as usize;
        emptied
    }

    fn push(&mut self, j: usize, states: &[PlantState]) {
        if states.is_empty() {
            return;
        }
        self.empty_queues -= self.queues[j].is_empty() as usize;
        self.queues[j].extend(states.iter().copied());
    }

    fn clear_queue(&mut self, j: usize) {
        self.empty_queues += !self.queues[j].is_empty() as usize;
        self.queues[j].clear();
    }

    avx2_dispatched! {
        /// Tallies one control interval of every sub-env still flying (those that stop
        /// flying in it get 0 in `flying`).
        pub fn tally_interval(&mut self, rules: &Rules, all: bool, first: bool, reward: &mut [f64])
            = tally_interval_kernel, tally_interval_avx2;
    }

    #[inline(always)]
    fn tally_interval_kernel(&mut self, rules: &Rules, all: bool, first: bool, reward: &mut [f64]) {
        let m = self.len();
        let b = &self.batch;
        let t = self.tallies.slices(m);
        // Two direct calls, not a function pointer: each is inlined into this
        // AVX2-compiled body.
        macro_rules! pass {
            ($all:literal) => {
                tally_pass::<$all>(
                    rules,
                    first,
                    &b.alpha[..m],
                    &b.theta[..m],
                    &b.pitch_rate[..m],
                    &b.elevator[..m],
                    &self.quad.cost[..m],
                    &self.quad.altitude_change_m[..m],
                    &self.commands[..m],
                    &self.start_alpha[..m],
                    &mut self.flying[..m],
                    &mut self.departed[..m],
                    &mut reward[..m],
                    t.steps,
                    t.cost,
                    t.altitude_m,
                    t.min_altitude_m,
                    t.peak_alpha_rad,
                    t.steps_above_stall,
                    t.steps_at_limit,
                    t.peak_elevator_rad,
                    t.outside_until,
                    t.diverged,
                )
            };
        }
        if all {
            pass!(true)
        } else {
            pass!(false)
        }
    }

    avx2_dispatched! {
        /// Who flies this step (1 in `live` and `flying`); returns how many do not.
        pub fn start_step(&mut self, reward: &mut [f64]) -> usize
            = start_step_kernel, start_step_avx2;
    }

    #[inline(always)]
    fn start_step_kernel(&mut self, reward: &mut [f64]) -> usize {
        let m = self.len();
        let (ended, live, flying) = (&self.ended[..m], &mut self.live[..m], &mut self.flying[..m]);
        let (departed, reward) = (&mut self.departed[..m], &mut reward[..m]);
        let mut idle = 0usize;
        for j in 0..m {
            let l = one_if(!ended[j]);
            live[j] = l;
            flying[j] = l;
            departed[j] = 0.0;
            reward[j] = 0.0;
            idle += ended[j] as usize;
        }
        idle
    }

    avx2_dispatched! {
        /// The step's outputs of every sub-env.
        pub fn finish_step(&mut self, rules: &Rules, all: bool, max_decisions: f64, out: &mut Out<'_>)
            = finish_step_kernel, finish_step_avx2;
    }

    #[inline(always)]
    fn finish_step_kernel(
        &mut self,
        rules: &Rules,
        all: bool,
        max_decisions: f64,
        out: &mut Out<'_>,
    ) {
        match (rules.obs_dim, all) {
            (3, true) => self.finish_step_dim::<3, true>(rules, max_decisions, out),
            (3, false) => self.finish_step_dim::<3, false>(rules, max_decisions, out),
            (_, true) => self.finish_step_dim::<4, true>(rules, max_decisions, out),
            (_, false) => self.finish_step_dim::<4, false>(rules, max_decisions, out),
        }
    }

    /// Branch-free over the sub-envs; `D` the observation's width, so that its
    /// rows are fixed-size writes; `ALL`: every sub-env flew this step.
    #[inline(always)]
    fn finish_step_dim<const D: usize, const ALL: bool>(
        &mut self,
        rules: &Rules,
        max_decisions: f64,
        out: &mut Out<'_>,
    ) {
        let m = self.len();
        let b = &self.batch;
        let (alpha, theta, q, elev) = (
            &b.alpha[..m],
            &b.theta[..m],
            &b.pitch_rate[..m],
            &b.elevator[..m],
        );
        let (live, departed, commands) =
            (&self.live[..m], &self.departed[..m], &self.commands[..m]);
        let (decisions, returns) = (&mut self.decisions[..m], &mut self.returns[..m]);
        let (steps, altitude) = (&self.tallies.steps[..m], &self.tallies.altitude_m[..m]);
        let (reward, terminated, truncated) = (
            &out.reward[..m],
            &mut out.terminated[..m],
            &mut out.truncated[..m],
        );
        let (stepped_out, elevator_deg, altitude_m) = (
            &mut out.stepped[..m],
            &mut out.elevator_deg[..m],
            &mut out.altitude_m[..m],
        );
        let obs = &mut out.obs[..m * D];
        let horizon = rules.horizon_intervals as f64;
        for j in 0..m {
            let stepped = ALL || live[j] != 0.0;
            decisions[j] += if ALL { 1.0 } else { live[j] };
            let s = [alpha[j], theta[j], q[j], elev[j]];
            returns[j] = if stepped {
                returns[j] + reward[j]
            } else {
                returns[j]
            };
            let dep = departed[j] != 0.0;
            let at_end = (steps[j] >= horizon) | (decisions[j] >= max_decisions);
            let trunc = stepped & !dep & at_end;
            terminated[j] = dep;
            truncated[j] = trunc;
            stepped_out[j] = stepped;
            rules.observe(&s, &mut obs[j * D..(j + 1) * D]);
            let applied_deg = rules.applied(commands[j], s[3]).to_degrees();
            elevator_deg[j] = if stepped { applied_deg } else { 0.0 };
            altitude_m[j] = if stepped { altitude[j] } else { 0.0 };
        }
    }

    /// One env step of every sub-env of the chunk; `offset` is the index of its first.
    fn run(
        &mut self,
        rules: &Rules,
        input: Input<'_>,
        max_decisions: usize,
        autoreset: Autoreset,
        offset: usize,
        mut out: Out<'_>,
    ) -> ChunkEnds {
        let m = self.len();
        let d = rules.obs_dim;
        match input {
            Input::Commands(c) => self.commands.copy_from_slice(c),
            Input::Actions(a) => {
                for (c, &a) in self.commands.iter_mut().zip(a) {
                    *c = rules.command(a);
                }
            }
        }
        // Who flies: the kernel steps every plant, so those that do not (resetting,
        // waiting, or stopped within the step) get their state back afterwards.
        let mut held: Vec<(usize, PlantState)> = Vec::new();
        let idle = self.start_step(out.reward);
        if idle > 0 {
            for j in 0..m {
                if self.live[j] == 0.0 {
                    held.push((j, self.batch.get(j)));
                }
            }
        }
        for r in 0..rules.action_repeat {
            self.start_alpha.copy_from_slice(&self.batch.alpha);
            self.batch
                .step_with_quadratures(&self.commands, &mut self.quad);
            // Every sub-env flies through the first interval when none is idle.
            self.tally_interval(rules, idle == 0 && r == 0, r == 0, out.reward);
            if r + 1 == rules.action_repeat {
                break;
            }
            for j in 0..m {
                let stopped_now = self.live[j] != 0.0 && self.flying[j] == 0.0;
                if stopped_now && !held.iter().any(|&(h, _)| h == j) {
                    held.push((j, self.batch.get(j)));
                }
            }
            if !self.flying.iter().any(|&f| f != 0.0) {
                break;
            }
        }
        for (j, state) in &held {
            self.batch.set(*j, state);
        }
        self.finish_step(rules, idle == 0, max_decisions as f64, &mut out);
        let ends = out
            .terminated
            .iter()
            .zip(out.truncated.iter())
            .any(|(&a, &b)| a | b);
        let mut result = ChunkEnds::default();
        if ends {
            for j in 0..m {
                if !(out.terminated[j] | out.truncated[j]) {
                    continue;
                }
                let s = flat(&self.batch.get(j));
                let mut final_observation = [0f32; 4];
                final_observation[..d].copy_from_slice(&out.obs[j * d..(j + 1) * d]);
                result.endings.push(Ending {
                    index: offset + j,
                    metrics: rules.tally.finish(&self.tallies.get(j), &s),
                    episode_return: self.returns[j],
                    steps: self.decisions[j] as usize,
                    final_observation,
                });
                if autoreset == Autoreset::SameStep {
                    if self.reset_from_queue(rules, j) {
                        result.hungry.push(offset + j);
                    }
                    rules.observe(&flat(&self.batch.get(j)), &mut out.obs[j * d..(j + 1) * d]);
                } else {
                    self.ended[j] = true;
                }
            }
        }
        if autoreset == Autoreset::NextStep {
            for &(j, _) in &held {
                if self.live[j] != 0.0 {
                    continue;
                }
                if self.reset_from_queue(rules, j) {
                    result.hungry.push(offset + j);
                }
                rules.observe(&flat(&self.batch.get(j)), &mut out.obs[j * d..(j + 1) * d]);
            }
        }
        result.hungry.sort_unstable();
        result
    }
}

/// One control interval's tally of every sub-env still flying, branch-free. Every
/// array is its own argument: the compiler then knows that none aliases another and
/// vectorises the loop (through struct fields it would have to check at run time).
///
/// `ALL`: every sub-env flies (the common step: no resets, no waiting, no departure
/// earlier in the step), so the selects on `flying` fold away.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn tally_pass<const ALL: bool>(
    rules: &Rules,
    first: bool,
    alpha: &[f64],
    theta: &[f64],
    q: &[f64],
    elev: &[f64],
    cost: &[f64],
    dh: &[f64],
    commands: &[f64],
    start_alpha: &[f64],
    flying: &mut [f64],
    departed: &mut [f64],
    reward: &mut [f64],
    steps: &mut [f64],
    total_cost: &mut [f64],
    altitude_m: &mut [f64],
    min_altitude_m: &mut [f64],
    peak_alpha_rad: &mut [f64],
    steps_above_stall: &mut [f64],
    steps_at_limit: &mut [f64],
    peak_elevator_rad: &mut [f64],
    outside_until: &mut [f64],
    diverged_once: &mut [f64],
) {
    let m = alpha.len();
    let horizon = rules.horizon_intervals as f64;
    let (theta, q, elev, cost, dh) = (&theta[..m], &q[..m], &elev[..m], &cost[..m], &dh[..m]);
    let (commands, start_alpha) = (&commands[..m], &start_alpha[..m]);
    let (flying, departed, reward) = (&mut flying[..m], &mut departed[..m], &mut reward[..m]);
    let (steps, total_cost, altitude_m) =
        (&mut steps[..m], &mut total_cost[..m], &mut altitude_m[..m]);
    let (min_altitude_m, peak_alpha_rad) = (&mut min_altitude_m[..m], &mut peak_alpha_rad[..m]);
    let (steps_above_stall, steps_at_limit) =
        (&mut steps_above_stall[..m], &mut steps_at_limit[..m]);
    let (peak_elevator_rad, outside_until) = (&mut peak_elevator_rad[..m], &mut outside_until[..m]);
    let diverged_once = &mut diverged_once[..m];
    // No count of those that stop here: a floating-point sum is a reduction the
    // compiler may not reorder, so it would keep the loop scalar.
    for j in 0..m {
        let f = ALL || flying[j] != 0.0;
        let s = [alpha[j], theta[j], q[j], elev[j]];
        let applied = rules.applied(commands[j], s[3]);
        let diverged = rules.diverged(&s);
        let t = Tally {
            steps: steps[j],
            cost: total_cost[j],
            altitude_m: altitude_m[j],
            min_altitude_m: min_altitude_m[j],
            peak_alpha_rad: peak_alpha_rad[j],
            steps_above_stall: steps_above_stall[j],
            steps_at_limit: steps_at_limit[j],
            peak_elevator_rad: peak_elevator_rad[j],
            outside_until: outside_until[j],
            diverged: diverged_once[j],
        };
        let n = rules
            .tally
            .record(&t, start_alpha[j], applied, &s, cost[j], dh[j], diverged);
        let pick = |new: f64, old: f64| if f { new } else { old };
        steps[j] = pick(n.steps, t.steps);
        total_cost[j] = pick(n.cost, t.cost);
        altitude_m[j] = pick(n.altitude_m, t.altitude_m);
        min_altitude_m[j] = pick(n.min_altitude_m, t.min_altitude_m);
        peak_alpha_rad[j] = pick(n.peak_alpha_rad, t.peak_alpha_rad);
        steps_above_stall[j] = pick(n.steps_above_stall, t.steps_above_stall);
        steps_at_limit[j] = pick(n.steps_at_limit, t.steps_at_limit);
        peak_elevator_rad[j] = pick(n.peak_elevator_rad, t.peak_elevator_rad);
        outside_until[j] = pick(n.outside_until, t.outside_until);
        diverged_once[j] = pick(n.diverged, t.diverged);
        let pay = rules.reward(cost[j], diverged);
        let sum = if first { pay } else { reward[j] + pay };
        reward[j] = pick(sum, reward[j]);
        departed[j] = if f & diverged { 1.0 } else { departed[j] };
        let stop = f & (diverged | (n.steps >= horizon));
        flying[j] = if stop { 0.0 } else { flying[j] };
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct VectorEnv {
    rules: Rules,
    n: usize,
    chunk_len: usize,
    max_decisions: Option<usize>,
    autoreset: Autoreset,
    chunks: Vec<Chunk>,
    commands: Vec<f64>,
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
        let n_chunks = if num_envs >= PARALLEL_FROM && pool::threads() > 1 {
            num_envs / CHUNK
        } else {
            1
        };
        let chunk_len = num_envs.div_ceil(n_chunks);
        let chunks = (0..num_envs)
            .step_by(chunk_len)
            .map(|first| Chunk::new(&rules, chunk_len.min(num_envs - first)))
            .collect();
        Ok(VectorEnv {
            rules,
            n: num_envs,
            chunk_len,
            max_decisions: max_steps,
            autoreset,
            chunks,
            commands: vec![0.0; num_envs],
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

    /// Append initial states to sub-env `i`'s queue.
    pub fn push_initial_states(&mut self, i: usize, states: &[PlantState]) -> Result<(), EnvError> {
        let (k, j) = self.locate(i)?;
        self.chunks[k].push(j, states);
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

    /// Reset sub-env `i` now: to `state`, or to the next of its queue when `None`.
    pub fn reset_env(&mut self, i: usize, state: Option<PlantState>) -> Result<(), EnvError> {
        let (k, j) = self.locate(i)?;
        let chunk = &mut self.chunks[k];
        match state {
            Some(s) => chunk.reset_to(&self.rules, j, &s),
            None => {
                if chunk.queues[j].is_empty() {
                    return Err(EnvError::NoInitialState { index: i });
                }
                chunk.reset_from_queue(&self.rules, j);
            }
        }
        Ok(())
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

    /// The observations of every sub-env, `(N, obs_dim)`.
    pub fn observations(&self) -> Array2<f32> {
        let d = self.rules.obs_dim;
        let mut obs = Array2::<f32>::zeros((self.n, d));
        let flat_obs = obs.as_slice_mut().expect("a new array is contiguous");
        for (i, s) in self.states_iter().enumerate() {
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
        let mut observations = Array2::zeros((n, d));
        let mut rewards = Array1::zeros(n);
        let mut terminated = Array1::from_elem(n, false);
        let mut truncated = Array1::from_elem(n, false);
        let mut elevator_deg = Array1::zeros(n);
        let mut altitude_m = Array1::zeros(n);
        let mut stepped = Array1::from_elem(n, false);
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
        let out = Out {
            obs,
            reward,
            terminated,
            truncated,
            elevator_deg,
            altitude_m,
            stepped,
        };
        for (k, chunk) in self.chunks.iter().enumerate() {
            if let Some(j) = chunk.fresh.iter().position(|&f| f) {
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
        let mut jobs = Vec::with_capacity(self.chunks.len());
        let mut rest = out;
        for (k, chunk) in self.chunks.iter_mut().enumerate() {
            let m = chunk.len();
            let (part, tail) = rest.split_at(m, d);
            rest = tail;
            let offset = k * chunk_len;
            jobs.push((chunk, input.range(offset, offset + m), offset, part));
        }
        let run = |(chunk, input, offset, part): (&mut Chunk, Input<'_>, usize, Out<'_>)| {
            chunk.run(rules, input, max_decisions, autoreset, offset, part)
        };
        let mut ends = StepEnds::default();
        for r in pool::run_all(jobs, run) {
            ends.endings.extend(r.endings);
            ends.hungry.extend(r.hungry);
        }
        Ok(ends)
    }
}
