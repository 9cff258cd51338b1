//! The env core's vector step against the plant kernel it wraps.
//!
//! `cargo bench -p f8-plant --bench env`: `VectorEnv::step` of 64 and 4096 sub-envs
//! (the paper's spec, NEXT_STEP autoreset, fixed actions), in wall time since a step
//! of 4096 splits over the cores; compare with `batch4096/step_with_quadratures` of
//! `--bench step`, the kernel alone on one core (thread CPU time).
//!
//! Side by side, the robustness suite's ids: `F8StallRobust-v0` (drawn coefficients,
//! Dryden turbulence, sensor noise) and `F8StallFault-v0` (an effectiveness loss), at
//! 1024 sub-envs (one chunk, one core) beside the nominal spec at 1024: the cost of the
//! stochastic parts per plant step.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use f8_plant::env::{Autoreset, VectorEnv};
use f8_plant::{EnvSpec, PlantState};

fn vector_env(spec: &EnvSpec, n: usize) -> VectorEnv {
    let mut v = VectorEnv::new(spec, n, None, Autoreset::NextStep).expect("a valid size");
    for i in 0..n {
        let f = i as f64 / n as f64;
        let starts = vec![PlantState::new(0.1 + 0.4 * f, -0.05 + 0.1 * f, 0.05 - 0.1 * f, 0.0); 64];
        let seeds: Vec<u64> = (0..64).map(|k| (i * 64 + k) as u64).collect();
        v.push_initial_draws(i, &starts, &seeds)
            .expect("sub-env exists");
        v.reset_env(i, None).expect("a queued state");
    }
    v
}

fn step(c: &mut Criterion) {
    let mut g = c.benchmark_group("vector_env");
    let cases = [
        ("F8Stall-v0", 64usize),
        ("F8Stall-v0", 1024),
        ("F8StallRobust-v0", 1024),
        ("F8StallFault-v0", 1024),
        ("F8Stall-v0", 4096),
    ];
    for (id, n) in cases {
        let spec = EnvSpec::builtin(id).expect("a built-in id");
        let mut v = vector_env(&spec, n);
        let actions = vec![0.05; n];
        g.throughput(Throughput::Elements(n as u64));
        let name = if id == "F8Stall-v0" {
            format!("step/{n}")
        } else {
            format!("step/{n}/{id}")
        };
        g.bench_function(name, |b| {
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
