//! What the integration tests share: a training run small enough for a test.

#![allow(dead_code)] // each test binary uses its own part

use ac_train::{PolicyFile, TrainConfig, Trainer};
use f8_plant::EnvSpec;

/// A few short trajectories, three cycles: a second or so in a debug build.
pub fn small_config() -> TrainConfig {
    let mut c = TrainConfig::default();
    c.sampling.trajectories = 8;
    c.sampling.rollout_s = 3.0;
    c.sampling.sample_every_steps = 20;
    c.dhp.cycles = 3;
    c.action_fit.lm_iterations = 5;
    c.critic_fit.lm_iterations = 5;
    c.progress.envelope_step_deg = 1.0;
    c
}

pub fn trained(spec: &EnvSpec, seed: u64) -> PolicyFile {
    let mut t = Trainer::new(spec, &small_config(), seed).unwrap();
    t.train(|_, _| {});
    t.to_file()
}
