//! The env core's vector step against the plant kernel it wraps.
//!
//! `cargo bench -p f8-plant --bench env`: `VectorEnv::step` of 64 and 4096 sub-envs
//! (the paper's spec, NEXT_STEP autoreset, fixed actions), in wall time since a step
//! of 4096 splits over the cores; compare with `batch4096/step_with_quadratures` of
//! `--bench step`, the kernel alone on one core (thread CPU time).

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use f8_plant::env::{Autoreset, VectorEnv};
use f8_plant::{EnvSpec, PlantState};

fn vector_env(n: usize) -> VectorEnv {
    let spec = EnvSpec::default();
    let mut v = VectorEnv::new(&spec, n, None, Autoreset::NextStep).expect("a valid size");
    for i in 0..n {
        let f = i as f64 / n as f64;
        let starts = vec![PlantState::new(0.1 + 0.4 * f, -0.05 + 0.1 * f, 0.05 - 0.1 * f, 0.0); 64];
        v.push_initial_states(i, &starts).expect("sub-env exists");
        v.reset_env(i, None).expect("a queued state");
    }
    v
}

fn step(c: &mut Criterion) {
    let mut g = c.benchmark_group("vector_env");
    for n in [64usize, 4096] {
        let mut v = vector_env(n);
        let actions = vec![0.05; n];
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(format!("step/{n}"), |b| {
            b.iter(|| {
                let out = v.step(black_box(&actions)).expect("queues are deep");
                for &i in &out.hungry {
                    v.push_initial_states(i, &[PlantState::new(0.3, 0.0, 0.0, 0.0); 64])
                        .expect("sub-env exists");
                }
                out
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    targets = step
}
criterion_main!(benches);
