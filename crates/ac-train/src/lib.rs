//! The adaptive critic of Roncero and Balakrishnan (dual heuristic programming),
//! trained natively on the `f8-plant` F-8 model.
//!
//! - [`net`]: the feed-forward networks with weight and input Jacobians;
//! - [`fit`]: Levenberg-Marquardt and Adam fits;
//! - [`dhp`]: the action and critic targets from the plant's exact step sensitivities;
//! - [`train`]: LQR pre-training and the training cycle;
//! - [`drawn`]: robust training, each trajectory on a plant drawn from the spec's
//!   `[uncertainty]`;
//! - [`policy`]: the policy file and [`Policy`], an `f8_plant::Controller`;
//! - [`adapt`]: [`AdaptingPolicy`], the policy adapting online (incremental DHP on
//!   the [`rls`] model), an `f8_plant::StatefulController`;
//! - [`run`]: a training run on disk: the policy, its checkpoint and its lock;
//! - [`store`]: whole-or-nothing writes and the advisory lock.
//!
//! The `cli` feature (on by default) builds the `ac-train` binary; without it the
//! library needs neither `clap` nor `indicatif`.
//!
//! ```no_run
//! use f8_plant::{protocol::run_from_alpha, Controller};
//! let policy = ac_train::Policy::load("policy.json").unwrap();
//! let metrics = run_from_alpha(policy.spec(), &policy, 35.0);
//! # let _ = metrics;
//! ```

pub mod adapt;
pub mod config;
pub mod dhp;
pub mod drawn;
pub mod fit;
mod fixed;
mod gram;
#[cfg(target_arch = "x86_64")]
mod lanes;
pub mod laws;
pub mod net;
pub mod policy;
mod quote;
pub mod rls;
pub mod run;
pub mod store;
pub mod train;

pub use adapt::{AdaptConfig, AdaptError, AdaptingPolicy};
pub use config::{ConfigError, TrainConfig};
pub use policy::{FormatError, Policy, PolicyError, PolicyFile};
pub use run::{Run, RunError, RunFiles};
pub use train::{TrainError, Trainer};
