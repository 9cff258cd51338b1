//! Protocol flights of many initial states at once, through the vector env, for any
//! policy that maps a batch of states (or observations) to elevator commands: the
//! classical laws and the adaptive critic natively, Python policies through the
//! binding. A flight's metrics are bit for bit those of `protocol::run`.

use std::convert::Infallible;

use crate::controller::Controller;
use crate::env::error::EnvError;
use crate::env::rules::{Autoreset, Rules};
use crate::env::vector::VectorEnv;
use crate::plant::PlantState;
use crate::protocol::Metrics;
use crate::spec::EnvSpec;

/// Flights at a time: a longer list is flown in blocks of this many.
pub const FLIGHT_BLOCK: usize = 4096;

/// What a batch policy sees at each step.
#[derive(Debug, Clone, Copy)]
pub struct PolicyInput<'a> {
    /// The plant states `[alpha, theta, q, elevator]` (f64) as the agent measures
    /// them (the true ones without a `[sensor]` table).
    pub states: &'a [PlantState],
    /// The observations the env shows, `states.len()` rows of `obs_dim` (f32).
    pub observations: &'a [f32],
    pub obs_dim: usize,
    /// True at the first step of each flight.
    pub episode_start: &'a [bool],
    /// False for flights that already ended (their commands are ignored).
    pub flying: &'a [bool],
    /// The rules of the env, for a policy that speaks in actions
    /// (`Rules::command`).
    pub rules: &'a Rules,
}

/// A policy flown in batches: one elevator command (rad) per flight.
pub trait BatchPolicy {
    type Error;
    fn commands(
        &mut self,
        input: &PolicyInput<'_>,
        commands_rad: &mut [f64],
    ) -> Result<(), Self::Error>;
}

/// A `Controller` as a batch policy: its command from each plant state (f64), as the
/// protocol flies it.
#[derive(Clone, Copy)]
pub struct ControllerPolicy<'a>(pub &'a dyn Controller);

impl BatchPolicy for ControllerPolicy<'_> {
    type Error = Infallible;
    fn commands(&mut self, input: &PolicyInput<'_>, out: &mut [f64]) -> Result<(), Infallible> {
        commands_of_flying(self.0, input.states, input.flying, out);
        Ok(())
    }
}

/// The controller's commands for the flying states, 0 for the others.
pub(crate) fn commands_of_flying(
    controller: &dyn Controller,
    states: &[PlantState],
    flying: &[bool],
    out: &mut [f64],
) {
    controller.command_many(states, out);
    for (c, &f) in out.iter_mut().zip(flying) {
        if !f {
            *c = 0.0;
        }
    }
}

/// One protocol flight's outcome.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flight {
    pub metrics: Metrics,
    /// The undiscounted return of the episode (minus J, minus the penalty if it
    /// departed).
    pub episode_return: f64,
}

/// Why a batch of flights failed: the policy's own error, or a bad input.
#[derive(Debug)]
pub enum FlyError<E> {
    Policy(E),
    Env(EnvError),
}

impl<E> From<EnvError> for FlyError<E> {
    fn from(e: EnvError) -> Self {
        FlyError::Env(e)
    }
}

/// Fly `policy` from each of `initial` (checked states) over the spec's horizon
/// (with robustness tables, each on the plant of episode seed 0).
pub fn fly_batch<P: BatchPolicy>(
    spec: &EnvSpec,
    initial: &[PlantState],
    policy: &mut P,
) -> Result<Vec<Flight>, FlyError<P::Error>> {
    fly_batch_seeded(spec, initial, &[], policy)
}

/// `fly_batch`, flight k on the plant (gusts, sensor noise) of episode seed
/// `seeds[k]` (0 where `seeds` is shorter).
pub fn fly_batch_seeded<P: BatchPolicy>(
    spec: &EnvSpec,
    initial: &[PlantState],
    seeds: &[u64],
    policy: &mut P,
) -> Result<Vec<Flight>, FlyError<P::Error>> {
    let mut flights = Vec::with_capacity(initial.len());
    for (b, block) in initial.chunks(FLIGHT_BLOCK).enumerate() {
        let from = (b * FLIGHT_BLOCK).min(seeds.len());
        let to = (from + block.len()).min(seeds.len());
        flights.extend(fly_block(spec, block, &seeds[from..to], policy)?);
    }
    Ok(flights)
}

fn fly_block<P: BatchPolicy>(
    spec: &EnvSpec,
    initial: &[PlantState],
    seeds: &[u64],
    policy: &mut P,
) -> Result<Vec<Flight>, FlyError<P::Error>> {
    let n = initial.len();
    if n == 0 {
        return Ok(Vec::new());
    }
    let mut env = VectorEnv::new(spec, n, None, Autoreset::Disabled)?;
    for (i, s) in initial.iter().enumerate() {
        env.reset_env_seeded(i, *s, seeds.get(i).copied().unwrap_or(0))?;
    }
    let d = env.rules().obs_dim;
    let mut states = Vec::with_capacity(n);
    let mut observations = env.observations().into_raw_vec_and_offset().0;
    let mut episode_start = vec![true; n];
    let mut flying = vec![true; n];
    let mut commands = vec![0.0; n];
    let mut outcome: Vec<Option<Flight>> = vec![None; n];
    let mut left = n;
    while left > 0 {
        env.observed_states_into(&mut states);
        let input = PolicyInput {
            states: &states,
            observations: &observations,
            obs_dim: d,
            episode_start: &episode_start,
            flying: &flying,
            rules: env.rules(),
        };
        policy
            .commands(&input, &mut commands)
            .map_err(FlyError::Policy)?;
        let step = env.step_commands_frozen(&commands)?;
        for e in &step.endings {
            outcome[e.index] = Some(Flight {
                metrics: e.metrics,
                episode_return: e.episode_return,
            });
            flying[e.index] = false;
            left -= 1;
        }
        observations = step.observations.into_raw_vec_and_offset().0;
        episode_start.fill(false);
    }
    Ok(outcome
        .into_iter()
        .map(|f| f.expect("every flight ends at the horizon"))
        .collect())
}
