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
//!
//! `vector_env_cpu/...`: the same 1024 cases in the benchmark thread's CPU time (one
//! chunk steps on the calling thread), which the machine's other jobs do not inflate:
//! `--bench 'step/1024'` runs both groups.
//!
//! `normals/...` (CPU time): the counter-addressed normal pairs alone (`robust::gauss`), 1024 a
//! call as one interval of a chunk draws them: by key and counter (`fill`, masked, as
//! before the lanes kept their states) and by state (`fill_states`, as the lanes
//! draw now); per pair, the time over 1024.

use std::hint::black_box;
use std::time::Duration;

use criterion::measurement::{Measurement, WallTime};
use criterion::{criterion_group, criterion_main, BenchmarkGroup, Criterion, Throughput};
use f8_plant::env::{Autoreset, VectorEnv};
use f8_plant::isa;
use f8_plant::robust::gauss;
use f8_plant::{EnvSpec, PlantState};

#[path = "common/cpu_time.rs"]
mod cpu_time;
use cpu_time::ThreadCpuTime;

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
    let cases = [
        ("F8Stall-v0", 64usize),
        ("F8Stall-v0", 1024),
        ("F8StallRobust-v0", 1024),
        ("F8StallFault-v0", 1024),
        ("F8Stall-v0", 4096),
    ];
    step_cases(c, "vector_env", &cases);
}

fn step_cpu(c: &mut Criterion<ThreadCpuTime>) {
    let cases = [
        ("F8Stall-v0", 1024),
        ("F8StallRobust-v0", 1024),
        ("F8StallFault-v0", 1024),
    ];
    step_cases(c, "vector_env_cpu", &cases);
    // The Robust id with its lanes capped at each narrower instruction set this CPU
    // runs (the same bits, `f8_plant::isa`), against the case above in one binary.
    let paths = isa::available();
    for &isa in paths.iter().rev().skip(1) {
        let before = isa::cap(isa);
        let mut g = c.benchmark_group("vector_env_cpu");
        step_case(&mut g, "F8StallRobust-v0", 1024, &format!("/{isa:?}"));
        g.finish();
        isa::cap(before);
    }
}

fn step_cases<M: Measurement>(c: &mut Criterion<M>, group: &str, cases: &[(&str, usize)]) {
    let mut g = c.benchmark_group(group);
    for &(id, n) in cases {
        step_case(&mut g, id, n, "");
    }
    g.finish();
}

fn step_case<M: Measurement>(g: &mut BenchmarkGroup<'_, M>, id: &str, n: usize, suffix: &str) {
    let spec = EnvSpec::builtin(id).expect("a built-in id");
    let mut v = vector_env(&spec, n);
    let actions = vec![0.05; n];
    g.throughput(Throughput::Elements(n as u64));
    let name = if id == "F8Stall-v0" {
        format!("step/{n}{suffix}")
    } else {
        format!("step/{n}/{id}{suffix}")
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

fn normals(c: &mut Criterion<ThreadCpuTime>) {
    let n = 1024;
    let mut g = c.benchmark_group("normals");
    g.throughput(Throughput::Elements(n as u64));
    let keys: Vec<u64> = (0..n as u64).map(|i| gauss::key(i, 3)).collect();
    let counters: Vec<u64> = (0..n as u64).map(|i| 100 + i % 7).collect();
    let states: Vec<u64> = keys
        .iter()
        .zip(&counters)
        .map(|(&k, &c)| gauss::state(k, c))
        .collect();
    let (mut x, mut y) = (vec![0f32; n], vec![0f32; n]);
    g.bench_function("fill_states/1024", |bench| {
        bench.iter(|| {
            gauss::fill_states_dispatched(black_box(&states), 0, &mut x, &mut y);
            x[0]
        })
    });
    for isa in isa::available() {
        g.bench_function(format!("fill_states/1024/{isa:?}"), |bench| {
            bench.iter(|| {
                gauss::fill_states_on(isa, black_box(&states), 0, &mut x, &mut y);
                x[0]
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

criterion_group! {
    name = cpu_benches;
    config = Criterion::default()
        .with_measurement(ThreadCpuTime(WallTime))
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    targets = step_cpu, normals
}
criterion_main!(benches, cpu_benches);
