//! The F-8 Crusader stall-recovery plant (Garrard and Jordan 1977; Roncero and
//! Balakrishnan): dynamics, RK4 steps with exact sensitivities, the elevator, the
//! classical controllers, the stall-recovery protocol, its envelope search, the
//! recovery regions off the alpha axis, and the robustness suite (`robust`: drawn
//! plants, turbulence, sensors, faults).
//!
//! Pure Rust: the Python binding lives in its own crate.

pub mod batch;
pub mod controller;
pub mod cost;
pub mod elevator;
pub mod env;
pub mod envelope;
pub mod isa;
pub mod lqr;
pub mod model;
pub mod plant;
pub mod protocol;
pub mod region;
pub mod report;
mod rk4;
pub mod robust;
mod sine;
pub mod spec;
pub mod stateful;

pub use controller::{classical, Controller, GarrardJordan, Linear};
pub use elevator::{Actuator, Elevator};
pub use env::{Autoreset, Env, EnvError, VectorEnv};
pub use envelope::{envelope, envelope_of, Criterion, Envelope, EnvelopeError, EnvelopeOptions};
pub use model::Model;
pub use plant::{Plant, PlantState, Sensitivities, StepOutput};
pub use protocol::{run, run_from_alpha, simulate, Metrics, Recorder, STALL_ALPHA_DEG};
pub use region::{region, region_of, Axis, Plane, RegionError, RegionMap, RegionOptions};
pub use spec::{EnvSpec, SpecError};
pub use stateful::{fly_stateful, StatefulController, StatefulPolicy};
