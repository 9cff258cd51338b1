//! The default training run, end to end, and the trained policy's command beside the
//! classical laws'.
//!
//! `cargo bench -p ac-train --bench train`. `train_default` is what
//! `ac-train train --out p.json` does (LQR pre-training and every cycle, checkpoint
//! writes aside), on the paper's spec with seed 0.
//!
//! Beside another build, in the same run: `AC_TRAIN_BASELINE=/path/to/its/ac-train
//! cargo bench -p ac-train --bench train -- binary` times `ac-train train --out p.json`
//! of that binary (`binary/baseline`) and of this build's (`binary/this`), and checks
//! that the two policy files are the same bytes.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use ac_train::dhp::ActionLaw;
use ac_train::laws::ActionNet;
use ac_train::{TrainConfig, Trainer};
use criterion::{criterion_group, criterion_main, Criterion};
use f8_plant::protocol::run_from_alpha;
use f8_plant::{Controller, EnvSpec, GarrardJordan, PlantState};

fn train(c: &mut Criterion) {
    let spec = EnvSpec::default();
    let config = TrainConfig::default();
    let mut group = c.benchmark_group("train");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(60));
    group.bench_function("train_default", |b| {
        b.iter(|| {
            let mut t = Trainer::new(&spec, &config, 0).unwrap();
            t.train(|_, _| {});
            black_box(t.training.cycles_done)
        })
    });
    group.finish();
}

/// `ac-train train --out DIR/p.json` of `binary`: the file's bytes.
fn train_with(binary: &Path, dir: &Path) -> Vec<u8> {
    let out = dir.join("p.json");
    let _ = std::fs::remove_file(&out);
    let status = Command::new(binary)
        .args(["train", "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .expect("the ac-train binary runs");
    assert!(status.success(), "{}: {status}", binary.display());
    std::fs::read(&out).expect("a finished run writes its policy")
}

fn binary(c: &mut Criterion) {
    let Some(baseline) = std::env::var_os("AC_TRAIN_BASELINE").map(PathBuf::from) else {
        return;
    };
    let this = PathBuf::from(env!("CARGO_BIN_EXE_ac-train"));
    let dir = tempfile::tempdir().unwrap();
    assert_eq!(
        train_with(&baseline, dir.path()),
        train_with(&this, dir.path()),
        "the baseline and this build train different policies"
    );
    let mut group = c.benchmark_group("binary");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(60));
    for (name, path) in [("baseline", &baseline), ("this", &this)] {
        group.bench_function(name, |b| b.iter(|| train_with(path, dir.path())));
    }
    group.finish();
}

fn command(c: &mut Criterion) {
    let spec = EnvSpec::default();
    let mut small = TrainConfig::default();
    small.dhp.cycles = 1;
    small.sampling.trajectories = 8;
    let mut t = Trainer::new(&spec, &small, 0).unwrap();
    t.train(|_, _| {});
    let policy = t.policy();
    let limit_rad = spec.elevator_limit_deg.to_radians();
    // The command as the general (allocating) code computes it: same bits.
    let general = ActionNet::general(&policy.file().action);
    let third = GarrardJordan::third_order();
    let x = PlantState::new(0.5, -0.1, -0.4, 0.0);
    let mut group = c.benchmark_group("command");
    group.bench_function("adaptive_critic", |b| {
        b.iter(|| policy.command(black_box(&x)))
    });
    group.bench_function("adaptive_critic_general", |b| {
        b.iter(|| general.preclip(black_box(&x)).clamp(-limit_rad, limit_rad))
    });
    group.bench_function("third_order", |b| b.iter(|| third.command(black_box(&x))));
    // The floor of the same bits: the action network's 8 hidden units are 8 calls of the
    // platform's tanh (libm), whatever else the command saves.
    let z = [0.1, -0.4, 0.7, -1.2, 0.3, -0.05, 0.9, -0.6];
    group.bench_function("tanh_x8", |b| {
        b.iter(|| black_box(z).map(f64::tanh).iter().sum::<f64>())
    });
    // The floor of the same bits in flight: layer 2's units wait for layer 1's and the
    // next state for the command, so a flown command costs at least two tanh latencies
    // one after the other (`tanh_x8` and the command above overlap successive
    // iterations; a protocol cannot). Each call here waits for the one before.
    group.bench_function("tanh_latency", |b| {
        b.iter_custom(|iters| {
            let start = Instant::now();
            let mut z = 0.37_f64;
            for _ in 0..iters {
                z = (z * 0.9 + 0.5).tanh();
            }
            black_box(z);
            start.elapsed()
        })
    });
    group.finish();

    // One flown protocol run from alpha0 = 20 deg, which both recover from
    // (30 s of 0.01 s steps with the report's cost quadratures).
    for controller in [&policy as &dyn Controller, &third] {
        assert!(run_from_alpha(&spec, controller, 20.0).recovered);
    }
    // A step's commands for 1024 flights at once (what the batch flights ask for), in
    // lanes against one by one.
    let states: Vec<PlantState> = (0..1024)
        .map(|i| {
            let f = i as f64 / 1024.0;
            PlantState::new(0.7 * f - 0.1, 0.3 - 0.5 * f, 0.4 * f - 0.2, 0.0)
        })
        .collect();
    let mut out = vec![0.0; states.len()];
    let mut group = c.benchmark_group("command_many");
    group.bench_function("adaptive_critic_1024", |b| {
        b.iter(|| policy.command_many(black_box(&states), &mut out))
    });
    group.bench_function("adaptive_critic_1024_one_by_one", |b| {
        b.iter(|| {
            for (c, s) in out.iter_mut().zip(black_box(&states)) {
                *c = policy.command(s);
            }
        })
    });
    group.finish();

    // The envelope scan (901 starts flown in lockstep, then the bisection): where the
    // critic's commands are asked for a step's flights at once (`command_many`).
    let options = f8_plant::envelope::EnvelopeOptions::default();
    let mut group = c.benchmark_group("envelope");
    group.sample_size(10);
    group.bench_function("adaptive_critic", |b| {
        b.iter(|| f8_plant::envelope::envelope(&spec, &policy, black_box(&options)))
    });
    group.bench_function("third_order", |b| {
        b.iter(|| f8_plant::envelope::envelope(&spec, &third, black_box(&options)))
    });
    group.finish();

    let mut group = c.benchmark_group("protocol");
    group.bench_function("adaptive_critic", |b| {
        b.iter(|| run_from_alpha(&spec, &policy, black_box(20.0)))
    });
    group.bench_function("third_order", |b| {
        b.iter(|| run_from_alpha(&spec, &third, black_box(20.0)))
    });
    group.finish();
}

criterion_group!(benches, binary, train, command);
criterion_main!(benches);
