//! What the integration tests share: a training run small enough for a test.

#![allow(dead_code)] // each test binary uses its own part

use std::cell::Cell;
use std::io::{self, Write};
use std::path::Path;
use std::rc::Rc;

use ac_train::run::Writer;
use ac_train::store::write_atomically_with;
use ac_train::{PolicyFile, TrainConfig, Trainer};
use f8_plant::EnvSpec;

pub const ENOSPC: i32 = 28;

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

/// The names in a folder, sorted.
pub fn names_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    names
}

/// `write_atomically` whose writes fail with ENOSPC, half-way through the file, from
/// the `fail_from`-th call on: a disk that fills up.
pub fn filling_disk(fail_from: usize) -> (Writer, Rc<Cell<usize>>) {
    let calls = Rc::new(Cell::new(0));
    let counter = calls.clone();
    let writer: Writer = Box::new(move |path, bytes| {
        counter.set(counter.get() + 1);
        let full = counter.get() >= fail_from;
        write_atomically_with(path, |f| {
            if full {
                f.write_all(&bytes[..bytes.len() / 2])?;
                return Err(io::Error::from_raw_os_error(ENOSPC));
            }
            f.write_all(bytes)
        })
    });
    (writer, calls)
}

/// The finished file of a run stopped after `cycles` cycles (only its checkpoint kept,
/// the trainer dropped) and resumed from that checkpoint.
pub fn resumed_after(spec: &EnvSpec, config: &TrainConfig, seed: u64, cycles: usize) -> String {
    let mut t = Trainer::new(spec, config, seed).unwrap();
    for _ in 0..cycles {
        t.run_cycle();
    }
    let checkpoint = t.to_file().to_json();
    drop(t);
    let mut resumed = Trainer::from_file(PolicyFile::from_json(&checkpoint).unwrap()).unwrap();
    resumed.train(|_, _| {});
    resumed.to_file().to_json()
}
