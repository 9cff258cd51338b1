//! The env core: the rules of the Gymnasium env `F8Stall-v0` (reset, step, reward,
//! termination, truncation, autoreset, metrics) for one env and for a vector of them,
//! in pure Rust. The Python binding only converts to and from numpy; the protocol
//! and the envelope search fly through the same code.
//!
//! - [`rules`]: what an action commands, what a step pays, what the agent sees;
//! - [`tally`]: the protocol's running sums, one arithmetic for one env and N;
//! - [`single`]: [`Env`], one episode at a time;
//! - [`vector`]: [`VectorEnv`], N sub-envs in structure-of-arrays, bit for bit N `Env`s,
//!   stepped in chunks (`chunk`: the passes one thread runs) over `pool`'s threads;
//! - [`fly`]: protocol flights of many initial states at once, for any batch policy;
//! - [`state`]: initial states checked against the spec.

mod chunk;
pub mod error;
pub mod fly;
pub(crate) mod pool;
pub mod rules;
pub mod single;
pub mod state;
pub mod tally;
pub mod vector;

pub use error::{EnvError, StateError, MAX_ENVS};
pub use fly::{
    fly_batch, fly_batch_seeded, BatchPolicy, ControllerPolicy, Flight, FlyError, PolicyInput,
};
pub use pool::zero_all;
pub use rules::{Autoreset, Rules};
pub use single::{Env, Transition};
pub use state::initial_state;
pub use vector::{Ending, StepBatch, StepEnds, StepViews, VectorEnv};
