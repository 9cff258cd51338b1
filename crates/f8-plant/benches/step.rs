//! One control step of the plant and a batch of 4096 plants stepped together.
//!
//! `cargo bench -p f8-plant --bench step`. The paper's setting: affine model, ideal
//! elevator, dt 0.01 s, no substeps; the state is a typical stall-recovery state.
//!
//! Timed in the benchmark thread's CPU time, not wall time: the figures are then the
//! plant's own cost even on a machine shared with other jobs (a descheduled thread
//! accrues none; cache sharing still shows).

use std::hint::black_box;
use std::time::Duration;

use criterion::measurement::WallTime;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use f8_plant::batch::{Batch, BatchOutputs};
use f8_plant::{Actuator, Elevator, EnvSpec, Model, Plant, PlantState};

#[path = "common/cpu_time.rs"]
mod cpu_time;
use cpu_time::ThreadCpuTime;

const BATCH: usize = 4096;

fn plants() -> [(&'static str, Plant); 3] {
    let paper = EnvSpec::default().plant();
    [
        ("affine", paper),
        (
            "full",
            Plant {
                model: Model::Full,
                ..paper
            },
        ),
        (
            "lag",
            Plant {
                elevator: Elevator {
                    actuator: Actuator::Lag {
                        tau_s: 0.05,
                        rate_limit_deg_s: Some(60.0),
                    },
                    ..paper.elevator
                },
                ..paper
            },
        ),
    ]
}

fn single(c: &mut Criterion<ThreadCpuTime>) {
    let state = PlantState::new(0.45, -0.05, 0.1, 0.02);
    let command = -0.08;
    let mut g = c.benchmark_group("single");
    g.throughput(Throughput::Elements(1));
    for (name, plant) in plants() {
        g.bench_function(format!("next_state/{name}"), |b| {
            b.iter(|| black_box(&plant).next_state(black_box(&state), black_box(command)))
        });
    }
    let plant = EnvSpec::default().plant();
    g.bench_function("step/affine", |b| {
        b.iter(|| black_box(&plant).step(black_box(&state), black_box(command)))
    });
    g.bench_function("step_with_sensitivities/affine", |b| {
        b.iter(|| black_box(&plant).step_with_sensitivities(black_box(&state), black_box(command)))
    });
    g.finish();
}

fn batch_of(plant: Plant) -> (Batch, Vec<f64>) {
    let mut batch = Batch::new(plant, BATCH);
    for i in 0..BATCH {
        let f = i as f64 / BATCH as f64;
        batch.set(
            i,
            &PlantState::new(0.1 + 0.4 * f, -0.05 + 0.1 * f, 0.05 - 0.1 * f, 0.0),
        );
    }
    let commands = (0..BATCH).map(|i| -0.5 + i as f64 / BATCH as f64).collect();
    (batch, commands)
}

fn batch(c: &mut Criterion<ThreadCpuTime>) {
    let mut g = c.benchmark_group("batch4096");
    g.throughput(Throughput::Elements(BATCH as u64));
    for (name, plant) in plants() {
        let (mut batch, commands) = batch_of(plant);
        let fresh = batch.clone();
        // Held commands drive some plants away: restart every half second of flight
        // so that the figures are for ordinary (finite, in-range) states.
        let mut k = 0u32;
        g.bench_function(format!("step/{name}"), |b| {
            b.iter(|| {
                batch.step(black_box(&commands));
                k += 1;
                if k == 50 {
                    k = 0;
                    batch.clone_from(&fresh);
                }
            })
        });
        let (mut batch, commands) = batch_of(plant);
        let mut out = BatchOutputs::default();
        g.bench_function(format!("step_with_quadratures/{name}"), |b| {
            b.iter(|| {
                batch.step_with_quadratures(black_box(&commands), &mut out);
                k += 1;
                if k == 50 {
                    k = 0;
                    batch.clone_from(&fresh);
                }
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .with_measurement(ThreadCpuTime(WallTime))
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    targets = single, batch
}
criterion_main!(benches);
