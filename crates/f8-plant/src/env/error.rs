//! What the env core refuses, each case naming the value at fault.

use thiserror::Error;

/// The most sub-envs one vector env holds: beyond it the buffers would take gigabytes
/// (about 400 bytes each) before a single step.
pub const MAX_ENVS: usize = 1 << 20;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum EnvError {
    #[error("step() before reset(): call reset() first")]
    NotReset,
    #[error("step() after the episode ended (terminated or truncated): call reset() first")]
    EpisodeEnded,
    #[error(
        "sub-env {index}'s episode ended and autoreset is disabled: reset it \
         (reset(options={{\"reset_mask\": mask}})) before stepping it"
    )]
    SubEnvEnded { index: usize },
    #[error("action {value} is not a finite number: the elevator command must be finite")]
    NonFiniteAction { value: f64 },
    #[error("action of sub-env {index} is {value}, not a finite number: the elevator command must be finite")]
    NonFiniteSubEnvAction { index: usize, value: f64 },
    #[error("{got} actions for {num_envs} sub-envs: give one per sub-env")]
    ActionCount { got: usize, num_envs: usize },
    #[error("num_envs = {0}: must be at least 1")]
    NoEnvs(usize),
    #[error("num_envs = {0}: at most {MAX_ENVS} sub-envs in one vector env")]
    TooManyEnvs(usize),
    #[error("max_episode_steps = {0}: must be at least 1")]
    ZeroEpisodeSteps(usize),
    #[error("sub-env {index} does not exist (num_envs = {num_envs})")]
    NoSuchEnv { index: usize, num_envs: usize },
    #[error("sub-env {index} has no initial state queued: reset() the vector env first")]
    NoInitialState { index: usize },
    #[error("output arrays must be C-contiguous, ({num_envs}, {obs_dim}) for the observations and ({num_envs},) for the rest")]
    OutputShape { num_envs: usize, obs_dim: usize },
    #[error("{0}")]
    State(#[from] StateError),
}

/// An initial state the spec cannot start from.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StateError {
    #[error("state {values:?} has {len} values: expected {expected} (rad, rad, rad/s)")]
    Length {
        values: Vec<f64>,
        len: usize,
        expected: &'static str,
    },
    #[error("state {values:?}: {bad} is not a finite number")]
    NotFinite { values: Vec<f64>, bad: f64 },
    #[error("state {values:?}: elevator {elevator_rad} rad is past the limit {limit_rad} rad ({limit_deg} deg)")]
    ElevatorPastLimit {
        values: Vec<f64>,
        elevator_rad: f64,
        limit_rad: f64,
        limit_deg: f64,
    },
    #[error(
        "state {values:?} is past the divergence bound of {env_id} (|alpha| <= {alpha_deg} deg, \
         |theta| <= {theta_deg} deg, |q| <= {pitch_rate_deg_s} deg/s)"
    )]
    Diverged {
        values: Vec<f64>,
        env_id: String,
        alpha_deg: f64,
        theta_deg: f64,
        pitch_rate_deg_s: f64,
    },
}
