//! The default training run, end to end, and the trained policy's command beside the
//! classical laws'.
//!
//! `cargo bench -p ac-train --bench train`. `train_default` is what
//! `ac-train train --out p.json` does (LQR pre-training and every cycle, checkpoint
//! writes aside), on the paper's spec with seed 0.

use std::hint::black_box;
use std::time::Duration;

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
    group.finish();

    // One flown protocol run (30 s from alpha0 = 30 deg, the report's cost quadratures).
    let mut group = c.benchmark_group("protocol");
    group.bench_function("adaptive_critic", |b| {
        b.iter(|| run_from_alpha(&spec, &policy, black_box(30.0)))
    });
    group.bench_function("third_order", |b| {
        b.iter(|| run_from_alpha(&spec, &third, black_box(30.0)))
    });
    group.finish();
}

criterion_group!(benches, train, command);
criterion_main!(benches);
