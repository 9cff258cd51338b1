//! A recovery-region map of a native law.
//!
//! `cargo bench -p f8-plant --bench region`: the 100 x 100 map of the 3rd-order law
//! (alpha0 20 to 44.75 deg, q0 -12.5 to 12.25 deg/s, 0.25 apart; 10,000 protocol
//! flights of 30 s at 0.01 s), in wall time since the flights split over the cores.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use f8_plant::{region, Axis, EnvSpec, GarrardJordan, Plane, RegionOptions};

fn map(c: &mut Criterion) {
    let spec = EnvSpec::default();
    let law = GarrardJordan::third_order();
    let options = RegionOptions {
        plane: Plane::AlphaPitchRate,
        alpha0_deg: Axis::new(20.0, 44.75, 0.25),
        second: Axis::new(-12.5, 12.25, 0.25),
    };
    options.validate(&spec).expect("a valid grid");
    assert_eq!(
        options.alpha0_deg.points() * options.second.points(),
        10_000
    );
    let mut g = c.benchmark_group("region");
    g.sample_size(10);
    g.bench_function("map_100x100/gj3", |b| {
        b.iter(|| region(&spec, &law, black_box(&options)))
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(10));
    targets = map
}
criterion_main!(benches);
