//! A chunk of a vector env: a contiguous run of sub-envs that one thread steps, as
//! passes over structure-of-arrays (the plant kernel, the tally, the outputs), each
//! branch-free and AVX2-compiled; ends of episodes and autoreset after them.

use std::collections::VecDeque;
use std::mem::MaybeUninit;

use crate::batch::{Batch, BatchOutputs};
use crate::env::rules::{flat, Autoreset, Rules};
use crate::env::tally::{one_if, Tallies, Tally};
use crate::env::vector::Ending;
use crate::isa::dispatched;
use crate::plant::PlantState;
use crate::robust::air::AirLanes;
use crate::robust::lanes::DrawnLanes;
use crate::robust::World;

/// What a chunk steps with: actions (a fraction of the limit, converted by the chunk's
/// own thread) or commands (rad).
#[derive(Clone, Copy)]
pub(crate) enum Input<'a> {
    Actions(&'a [f64]),
    Commands(&'a [f64]),
}

impl<'a> Input<'a> {
    pub(crate) fn range(self, from: usize, to: usize) -> Input<'a> {
        match self {
            Input::Actions(a) => Input::Actions(&a[from..to]),
            Input::Commands(c) => Input::Commands(&c[from..to]),
        }
    }
}

/// A contiguous run of sub-envs, stepped by one thread.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Chunk {
    pub(crate) batch: Batch,
    pub(crate) commands: Vec<f64>,
    pub(crate) start_alpha: Vec<f64>,
    pub(crate) quad: BatchOutputs,
    pub(crate) tallies: Tallies,
    /// Env steps of the episode (f64, exact: every lane of the passes a double).
    pub(crate) decisions: Vec<f64>,
    pub(crate) returns: Vec<f64>,
    /// 1: flies this step (0: it resets now, or waits for a reset).
    pub(crate) live: Vec<f64>,
    /// 1: still flying within this step's intervals.
    pub(crate) flying: Vec<f64>,
    /// 1: departed in this step.
    pub(crate) departed: Vec<f64>,
    /// The episode ended: it resets at the next step (NEXT_STEP) or waits (DISABLED).
    pub(crate) ended: Vec<bool>,
    /// Never reset yet.
    pub(crate) fresh: Vec<bool>,
    /// Initial states with their episode seeds.
    pub(crate) queues: Vec<VecDeque<(PlantState, u64)>>,
    pub(crate) empty_queues: usize,
    /// Each sub-env's drawn plant, air and sensors: empty without robustness tables.
    pub(crate) worlds: Vec<World>,
    /// The worlds' plants and air as the vectorised pass reads them (no lanes
    /// without robustness tables).
    pub(crate) lanes: DrawnLanes,
    /// The worlds' per-interval draws as lanes, where `AirLanes::serves` the tables
    /// (then the `worlds` hold only each episode's draw).
    pub(crate) air: Option<Box<AirLanes>>,
}

/// What the end of a chunk's step reads of its outputs, once written.
struct Out<'a> {
    obs: &'a mut [f32],
    terminated: &'a [bool],
    truncated: &'a [bool],
    stepped: &'a [bool],
}

/// The step's outputs before they are written: memory the caller may have left
/// uninitialised (numpy's `empty`), split into chunks on the stepping thread. Each
/// chunk's job writes every element on its own core: the rewards first
/// ([`Chunk::start_step`]), the rest at the end ([`Chunk::finish_step`]); only then
/// are they read, as [`Out`].
pub(crate) struct RawOut<'a> {
    pub(crate) obs: &'a mut [MaybeUninit<f32>],
    pub(crate) reward: &'a mut [MaybeUninit<f64>],
    pub(crate) terminated: &'a mut [MaybeUninit<bool>],
    pub(crate) truncated: &'a mut [MaybeUninit<bool>],
    pub(crate) elevator_deg: &'a mut [MaybeUninit<f64>],
    pub(crate) altitude_m: &'a mut [MaybeUninit<f64>],
    pub(crate) stepped: &'a mut [MaybeUninit<bool>],
}

/// What [`Chunk::finish_step`] writes, beside the rewards it reads.
pub(crate) struct Finish<'a, 'r> {
    obs: &'a mut [MaybeUninit<f32>],
    reward: &'r [f64],
    terminated: &'a mut [MaybeUninit<bool>],
    truncated: &'a mut [MaybeUninit<bool>],
    elevator_deg: &'a mut [MaybeUninit<f64>],
    altitude_m: &'a mut [MaybeUninit<f64>],
    stepped: &'a mut [MaybeUninit<bool>],
}

/// `slots` as the values written into them.
///
/// # Safety
/// Every element of `slots` has been written.
unsafe fn written<T>(slots: &mut [MaybeUninit<T>]) -> &mut [T] {
    // SAFETY: the caller wrote every element, and `MaybeUninit<T>` has `T`'s layout.
    unsafe { &mut *(slots as *mut [MaybeUninit<T>] as *mut [T]) }
}

impl<'a> RawOut<'a> {
    /// No outputs (what is left once every chunk has taken its share).
    pub(crate) fn empty() -> RawOut<'a> {
        RawOut {
            obs: &mut [],
            reward: &mut [],
            terminated: &mut [],
            truncated: &mut [],
            elevator_deg: &mut [],
            altitude_m: &mut [],
            stepped: &mut [],
        }
    }

    /// The first `m` sub-envs' outputs, and the rest.
    pub(crate) fn split_at(self, m: usize, obs_dim: usize) -> (RawOut<'a>, RawOut<'a>) {
        let (obs, obs_rest) = self.obs.split_at_mut(m * obs_dim);
        let (reward, reward_rest) = self.reward.split_at_mut(m);
        let (terminated, terminated_rest) = self.terminated.split_at_mut(m);
        let (truncated, truncated_rest) = self.truncated.split_at_mut(m);
        let (elevator_deg, elevator_rest) = self.elevator_deg.split_at_mut(m);
        let (altitude_m, altitude_rest) = self.altitude_m.split_at_mut(m);
        let (stepped, stepped_rest) = self.stepped.split_at_mut(m);
        let head = RawOut {
            obs,
            reward,
            terminated,
            truncated,
            elevator_deg,
            altitude_m,
            stepped,
        };
        let tail = RawOut {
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
pub(crate) struct ChunkEnds {
    pub(crate) endings: Vec<Ending>,
    pub(crate) hungry: Vec<usize>,
}

impl Chunk {
    pub(crate) fn new(rules: &Rules, m: usize) -> Chunk {
        let zero = PlantState::zeros();
        let mut chunk = Chunk {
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
            worlds: match &rules.robust {
                Some(r) => vec![World::new(r, 0, &zero); m],
                None => Vec::new(),
            },
            lanes: {
                let n = if rules.robust.is_some() { m } else { 0 };
                let mut lanes = DrawnLanes::new(&rules.plant, n);
                if let Some(r) = &rules.robust {
                    let coefficients = r.draw(0).coefficients;
                    for j in 0..m {
                        lanes.set_coefficients(j, &coefficients);
                    }
                }
                lanes
            },
            air: None,
        };
        if let Some(r) = rules.robust.as_ref().filter(|r| AirLanes::serves(r)) {
            let mut air = AirLanes::new(r, m);
            for (j, w) in chunk.worlds.iter().enumerate() {
                air.reset(r, j, w);
            }
            chunk.air = Some(Box::new(air));
        }
        chunk
    }

    pub(crate) fn len(&self) -> usize {
        self.decisions.len()
    }

    pub(crate) fn reset_to(&mut self, rules: &Rules, j: usize, state: &PlantState, seed: u64) {
        if let Some(r) = &rules.robust {
            self.worlds[j] = World::new(r, seed, state);
            self.lanes
                .set_coefficients(j, &self.worlds[j].draw.coefficients);
            if let Some(air) = &mut self.air {
                air.reset(r, j, &self.worlds[j]);
            }
        }
        self.batch.set(j, state);
        self.tallies.set(j, &rules.tally.start(&flat(state)));
        self.decisions[j] = 0.0;
        self.returns[j] = 0.0;
        self.ended[j] = false;
        self.fresh[j] = false;
    }

    /// Reset sub-env `j` to the next state of its queue (the caller checked it is
    /// not empty); true when that emptied the queue.
    pub(crate) fn reset_from_queue(&mut self, rules: &Rules, j: usize) -> bool {
        let (state, seed) = self.queues[j]
            .pop_front()
            .expect("the step checked the queues");
        self.reset_to(rules, j, &state, seed);
        let emptied = self.queues[j].is_empty();
        self.empty_queues += emptied as usize;
        emptied
    }

    pub(crate) fn push(&mut self, j: usize, states: &[PlantState], seeds: &[u64]) {
        if states.is_empty() {
            return;
        }
        self.empty_queues -= self.queues[j].is_empty() as usize;
        let seed = |k: usize| seeds.get(k).copied().unwrap_or(0);
        self.queues[j].extend(states.iter().enumerate().map(|(k, s)| (*s, seed(k))));
    }

    /// What sub-env `j` shows: its measured state with sensors, else its state.
    pub(crate) fn observed(&self, j: usize) -> PlantState {
        let s = self.batch.get(j);
        match (&self.air, self.worlds.get(j)) {
            (Some(air), _) => air.observed(j, &s),
            (None, Some(w)) => w.observed(&s),
            (None, None) => s,
        }
    }

    /// One control interval of the drawn plants still flying: per sub-env its fault
    /// and gust (`World::prepare`, the random draws, in the single env's order), the
    /// tail's command written back (a stuck elevator overrides it); then one
    /// vectorised pass over all plants (those not flying are stepped too and given
    /// their state back by the caller, as with the nominal kernel); then per sub-env
    /// `World::record`.
    fn step_worlds(&mut self, rules: &Rules) {
        let robust = rules.robust.as_ref().expect("a chunk with worlds");
        if let Some(air) = &mut self.air {
            air.prepare(robust, &self.flying, &mut self.lanes);
            self.lanes
                .step(&mut self.batch, &self.commands, &mut self.quad);
            return;
        }
        for j in 0..self.len() {
            if self.flying[j] == 0.0 {
                continue;
            }
            let air = self.worlds[j].prepare(robust, self.batch.elevator[j], self.commands[j]);
            self.lanes.set_air(j, &air);
            self.commands[j] = air.command_rad;
        }
        self.lanes
            .step(&mut self.batch, &self.commands, &mut self.quad);
        for j in 0..self.len() {
            if self.flying[j] == 0.0 {
                continue;
            }
            self.worlds[j].record(robust, &self.batch.get(j));
        }
    }

    pub(crate) fn clear_queue(&mut self, j: usize) {
        self.empty_queues += !self.queues[j].is_empty() as usize;
        self.queues[j].clear();
    }

    dispatched! {
        /// Tallies one control interval of every sub-env still flying (those that stop
        /// flying in it get 0 in `flying`).
        pub fn tally_interval(&mut self, rules: &Rules, all: bool, first: bool, reward: &mut [f64])
            = tally_interval_kernel, tally_interval_avx2, tally_interval_avx512;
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

    dispatched! {
        /// Who flies this step (1 in `live` and `flying`), every reward written (0);
        /// returns how many do not fly.
        pub fn start_step(&mut self, reward: &mut [MaybeUninit<f64>]) -> usize
            = start_step_kernel, start_step_avx2, start_step_avx512;
    }

    #[inline(always)]
    fn start_step_kernel(&mut self, reward: &mut [MaybeUninit<f64>]) -> usize {
        let m = self.len();
        let (ended, live, flying) = (&self.ended[..m], &mut self.live[..m], &mut self.flying[..m]);
        let (departed, reward) = (&mut self.departed[..m], &mut reward[..m]);
        let mut idle = 0usize;
        for j in 0..m {
            let l = one_if(!ended[j]);
            live[j] = l;
            flying[j] = l;
            departed[j] = 0.0;
            reward[j].write(0.0);
            idle += ended[j] as usize;
        }
        idle
    }

    dispatched! {
        /// The step's outputs of every sub-env, each element written.
        pub fn finish_step(&mut self, rules: &Rules, all: bool, max_decisions: f64, out: &mut Finish<'_, '_>)
            = finish_step_kernel, finish_step_avx2, finish_step_avx512;
    }

    #[inline(always)]
    fn finish_step_kernel(
        &mut self,
        rules: &Rules,
        all: bool,
        max_decisions: f64,
        out: &mut Finish<'_, '_>,
    ) {
        let sensed = self.air.as_ref().is_some_and(|a| a.sensed());
        match (rules.obs_dim, all, sensed) {
            (3, true, false) => self.finish_step_dim::<3, true, false>(rules, max_decisions, out),
            (3, false, false) => self.finish_step_dim::<3, false, false>(rules, max_decisions, out),
            (_, true, false) => self.finish_step_dim::<4, true, false>(rules, max_decisions, out),
            (_, false, false) => self.finish_step_dim::<4, false, false>(rules, max_decisions, out),
            (3, true, true) => self.finish_step_dim::<3, true, true>(rules, max_decisions, out),
            (3, false, true) => self.finish_step_dim::<3, false, true>(rules, max_decisions, out),
            (_, true, true) => self.finish_step_dim::<4, true, true>(rules, max_decisions, out),
            (_, false, true) => self.finish_step_dim::<4, false, true>(rules, max_decisions, out),
        }
    }

    /// Branch-free over the sub-envs; `D` the observation's width, so that its
    /// rows are fixed-size writes; `ALL`: every sub-env flew this step; `SENSED`:
    /// the sub-envs that stepped show the air lanes' new measurement (already
    /// taken), the others their state, as the single env's `observe` of `observed`.
    #[inline(always)]
    fn finish_step_dim<const D: usize, const ALL: bool, const SENSED: bool>(
        &mut self,
        rules: &Rules,
        max_decisions: f64,
        out: &mut Finish<'_, '_>,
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
        // The columns, the flags and the observations' rows in passes of their own: in
        // one loop the byte and row stores kept the compiler from vectorising any of it.
        for j in 0..m {
            let stepped = ALL || live[j] != 0.0;
            decisions[j] += if ALL { 1.0 } else { live[j] };
            returns[j] = if stepped {
                returns[j] + reward[j]
            } else {
                returns[j]
            };
            let applied_deg = rules.applied(commands[j], elev[j]).to_degrees();
            elevator_deg[j].write(if stepped { applied_deg } else { 0.0 });
            altitude_m[j].write(if stepped { altitude[j] } else { 0.0 });
        }
        let decisions = &self.decisions[..m];
        for j in 0..m {
            let stepped = ALL || live[j] != 0.0;
            let dep = departed[j] != 0.0;
            let at_end = (steps[j] >= horizon) | (decisions[j] >= max_decisions);
            terminated[j].write(dep);
            truncated[j].write(stepped & !dep & at_end);
            stepped_out[j].write(stepped);
        }
        if let Some(air) = self.air.as_ref().filter(|_| SENSED) {
            let [ma, mt, mq] = air.measured();
            let measured = [&ma[..m], &mt[..m], &mq[..m]];
            observe_measured::<D, ALL>(rules, live, measured, [alpha, theta, q, elev], obs);
        } else {
            observe_states::<D>(rules, [alpha, theta, q, elev], obs);
        }
    }

    /// One env step of every sub-env of the chunk; `offset` is the index of its first.
    pub(crate) fn run(
        &mut self,
        rules: &Rules,
        input: Input<'_>,
        max_decisions: usize,
        autoreset: Autoreset,
        offset: usize,
        raw: RawOut<'_>,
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
        let idle = self.start_step(&mut raw.reward[..m]);
        // SAFETY: `start_step` wrote every reward.
        let reward = unsafe { written(&mut raw.reward[..m]) };
        if idle > 0 {
            for j in 0..m {
                if self.live[j] == 0.0 {
                    held.push((j, self.batch.get(j)));
                }
            }
        }
        // With a repeated command, which flying sub-envs stopped (and were held) already.
        let mut stopped = if rules.action_repeat > 1 {
            vec![false; m]
        } else {
            Vec::new()
        };
        for r in 0..rules.action_repeat {
            self.start_alpha.copy_from_slice(&self.batch.alpha);
            if self.worlds.is_empty() {
                self.batch
                    .step_with_quadratures(&self.commands, &mut self.quad);
            } else {
                self.step_worlds(rules);
            }
            // Every sub-env flies through the first interval when none is idle.
            self.tally_interval(rules, idle == 0 && r == 0, r == 0, reward);
            if r + 1 == rules.action_repeat {
                break;
            }
            for (j, done) in stopped.iter_mut().enumerate() {
                if self.live[j] != 0.0 && self.flying[j] == 0.0 && !*done {
                    *done = true;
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
        // A new measurement for each sub-env that steps (`live`), as the single env
        // takes one after each of its steps: by the air lanes before the outputs,
        // which show it; by each world after them.
        if let (Some(robust), Some(air)) = (&rules.robust, &mut self.air) {
            air.measure(robust, &self.live, &self.batch);
        }
        let mut finish = Finish {
            obs: &mut raw.obs[..m * d],
            reward,
            terminated: &mut raw.terminated[..m],
            truncated: &mut raw.truncated[..m],
            elevator_deg: &mut raw.elevator_deg[..m],
            altitude_m: &mut raw.altitude_m[..m],
            stepped: &mut raw.stepped[..m],
        };
        self.finish_step(rules, idle == 0, max_decisions as f64, &mut finish);
        let Finish {
            obs,
            terminated,
            truncated,
            stepped,
            ..
        } = finish;
        // SAFETY: `finish_step` wrote every element of these.
        let out = unsafe {
            Out {
                obs: written(obs),
                terminated: written(terminated),
                truncated: written(truncated),
                stepped: written(stepped),
            }
        };
        if let Some(robust) = rules.robust.as_ref().filter(|r| r.sensor.is_some()) {
            if self.air.is_none() {
                for j in 0..m {
                    if out.stepped[j] {
                        self.worlds[j].measure(robust);
                        let seen = flat(&self.observed(j));
                        rules.observe(&seen, &mut out.obs[j * d..(j + 1) * d]);
                    }
                }
            }
        }
        // A fold, which vectorises (`any` stops early, so it reads a byte at a time).
        let ends = out
            .terminated
            .iter()
            .zip(out.truncated.iter())
            .fold(false, |any, (&a, &b)| any | a | b);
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
                    rules.observe(&flat(&self.observed(j)), &mut out.obs[j * d..(j + 1) * d]);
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
                rules.observe(&flat(&self.observed(j)), &mut out.obs[j * d..(j + 1) * d]);
            }
        }
        result.hungry.sort_unstable();
        result
    }
}

/// The observations of a step without sensors: each sub-env's state, as
/// `Rules::observe`. Its own function for the reason `observe_measured` is.
#[inline(always)]
fn observe_states<const D: usize>(rules: &Rules, state: [&[f64]; 4], obs: &mut [MaybeUninit<f32>]) {
    let m = state[0].len();
    let [alpha, theta, q, elev] = state.map(|c| &c[..m]);
    let obs = &mut obs[..m * D];
    for j in 0..m {
        let s = [alpha[j], theta[j], q[j], elev[j]];
        rules.observe_into(&s, &mut obs[j * D..(j + 1) * D]);
    }
}

/// The observations of a step with sensors: of a sub-env that stepped (`live`) its
/// measurement (alpha, theta, q) and true elevator, of the others their state, as
/// the single env's `Rules::observe` of `World::observed`. Its own function, every
/// array an argument, so that the compiler knows none aliases `obs` and vectorises.
#[inline(always)]
fn observe_measured<const D: usize, const ALL: bool>(
    rules: &Rules,
    live: &[f64],
    measured: [&[f64]; 3],
    state: [&[f64]; 4],
    obs: &mut [MaybeUninit<f32>],
) {
    let m = live.len();
    let [ma, mt, mq] = measured.map(|c| &c[..m]);
    let [alpha, theta, q, elev] = state.map(|c| &c[..m]);
    let obs = &mut obs[..m * D];
    for j in 0..m {
        let stepped = ALL || live[j] != 0.0;
        let shown = if stepped {
            [ma[j], mt[j], mq[j], elev[j]]
        } else {
            [alpha[j], theta[j], q[j], elev[j]]
        };
        rules.observe_into(&shown, &mut obs[j * D..(j + 1) * D]);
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
        let pay = rules.reward(cost[j], &s, diverged);
        let sum = if first { pay } else { reward[j] + pay };
        reward[j] = pick(sum, reward[j]);
        departed[j] = if f & diverged { 1.0 } else { departed[j] };
        let stop = f & (diverged | (n.steps >= horizon));
        flying[j] = if stop { 0.0 } else { flying[j] };
    }
}
