//! Recovery regions: each cell against the protocol flown alone, the alpha axis against
//! the envelope, the two planes against each other, and the grids refused.

use f8_plant::env::ControllerPolicy;
use f8_plant::protocol::run;
use f8_plant::{
    classical, envelope, region, region_of, Axis, Criterion, EnvSpec, EnvelopeOptions,
    GarrardJordan, Linear, Plane, RegionError, RegionOptions,
};

fn options(plane: Plane, alpha0_deg: Axis, second: Axis) -> RegionOptions {
    let o = RegionOptions {
        plane,
        alpha0_deg,
        second,
    };
    o.validate(&EnvSpec::default()).expect("a valid grid");
    o
}

#[test]
fn every_cell_is_the_protocol_flown_from_its_start() {
    let spec = EnvSpec::default();
    let law = GarrardJordan::third_order();
    for plane in Plane::ALL {
        let o = options(
            plane,
            Axis::new(20.0, 40.0, 2.5),
            Axis::new(-30.0, 30.0, 10.0),
        );
        let map = region(&spec, &law, &o);
        assert_eq!(map.alpha0_deg.len(), 9);
        assert_eq!(map.second.len(), 7);
        assert_eq!(map.outcomes.len(), 63);
        let mut met_any = [false; 2];
        for (r, &s) in map.second.iter().enumerate() {
            for (c, &a) in map.alpha0_deg.iter().enumerate() {
                let m = run(&spec, &law, &plane.state(a, s));
                for criterion in Criterion::ALL {
                    assert_eq!(
                        map.met(criterion, r, c),
                        criterion.met(&m),
                        "{plane:?} alpha0 {a} second {s} {criterion:?}"
                    );
                }
                assert_eq!(map.diverged(r, c), m.diverged);
                met_any[usize::from(m.recovered)] = true;
            }
        }
        // The grid straddles the boundary: some starts recover, some do not.
        assert_eq!(met_any, [true, true], "{plane:?}");
    }
}

#[test]
fn the_alpha_axis_at_trim_agrees_with_the_envelope() {
    let spec = EnvSpec::default();
    for law in classical() {
        let o = options(
            Plane::AlphaPitchRate,
            Axis::new(0.0, 45.0, 0.25),
            Axis::new(0.0, 0.0, 0.25),
        );
        let map = region(&spec, &law, &o);
        assert_eq!(map.second, vec![0.0]);
        for criterion in Criterion::ALL {
            let e = envelope(
                &spec,
                &law,
                &EnvelopeOptions {
                    criterion,
                    ..EnvelopeOptions::default()
                },
            );
            let first_failure = e.first_failure_deg.expect("every law fails below 45 deg");
            for (c, &a) in map.alpha0_deg.iter().enumerate() {
                let met = map.met(criterion, 0, c);
                if a <= e.alpha0_deg {
                    assert!(met, "{} {criterion:?}: {a} deg inside {e:?}", law.name());
                } else if a >= first_failure {
                    let island = e.islands_deg.iter().any(|i| (i - a).abs() < 1e-6);
                    assert_eq!(met, island, "{} {criterion:?}: {a} deg, {e:?}", law.name());
                }
            }
        }
    }
}

#[test]
fn the_two_planes_share_the_row_through_trim() {
    let spec = EnvSpec::default();
    let law = Linear::paper();
    let alpha = Axis::new(10.0, 40.0, 0.5);
    let q = region(
        &spec,
        &law,
        &options(Plane::AlphaPitchRate, alpha, Axis::new(-2.0, 2.0, 1.0)),
    );
    let theta = region(
        &spec,
        &law,
        &options(Plane::AlphaTheta, alpha, Axis::new(-3.0, 3.0, 1.5)),
    );
    let n = q.alpha0_deg.len();
    assert_eq!(q.second[2], 0.0);
    assert_eq!(theta.second[2], 0.0);
    assert_eq!(q.outcomes[2 * n..3 * n], theta.outcomes[2 * n..3 * n]);
}

#[test]
fn the_criteria_nest_and_a_departure_meets_none() {
    let spec = EnvSpec::default();
    let law = GarrardJordan::second_order();
    let o = options(
        Plane::AlphaPitchRate,
        Axis::new(0.0, 45.0, 1.0),
        Axis::new(-25.0, 25.0, 2.5),
    );
    let map = region(&spec, &law, &o);
    let [strict, practical, no_departure] = Criterion::ALL.map(|c| map.mask(c));
    let diverged = map.diverged_mask();
    for i in 0..map.outcomes.len() {
        assert!(!strict[i] || practical[i], "cell {i}");
        assert!(!practical[i] || no_departure[i], "cell {i}");
        assert!(!diverged[i] || !no_departure[i], "cell {i}");
    }
    assert!(map.count(Criterion::Strict) > 0);
    assert!(diverged.iter().any(|&d| d));
}

#[test]
fn near_trim_the_linear_law_recovers_from_mirrored_starts_alike() {
    // The linearisation holds near trim: (alpha0, q0) and (-alpha0, -q0) both recover.
    let spec = EnvSpec::default();
    let law = Linear::paper();
    let o = options(
        Plane::AlphaPitchRate,
        Axis::new(-5.0, 5.0, 0.5),
        Axis::new(-5.0, 5.0, 0.5),
    );
    let map = region(&spec, &law, &o);
    let (rows, columns) = (map.second.len(), map.alpha0_deg.len());
    for r in 0..rows {
        for c in 0..columns {
            assert_eq!(
                map.outcome(r, c),
                map.outcome(rows - 1 - r, columns - 1 - c)
            );
            assert!(map.met(Criterion::Strict, r, c));
        }
    }
    // Far from it the plant is not symmetric: the law recovers from -30 deg, not 30.
    let far = region(
        &spec,
        &law,
        &options(
            Plane::AlphaPitchRate,
            Axis::new(-30.0, 30.0, 60.0),
            Axis::new(0.0, 0.0, 1.0),
        ),
    );
    assert_ne!(far.outcome(0, 0), far.outcome(0, 1));
}

#[test]
fn bad_grids_are_refused_naming_the_value() {
    let spec = EnvSpec::default();
    let ok = RegionOptions::default_for(Plane::AlphaPitchRate);
    ok.validate(&spec).unwrap();
    RegionOptions::default_for(Plane::AlphaTheta)
        .validate(&spec)
        .unwrap();
    let cases = [
        (
            RegionOptions {
                alpha0_deg: Axis::new(f64::NAN, 10.0, 0.25),
                ..ok
            },
            "alpha0_deg start = NaN",
        ),
        (
            RegionOptions {
                alpha0_deg: Axis::new(0.0, 10.0, 0.0),
                ..ok
            },
            "alpha0_deg step = 0",
        ),
        (
            RegionOptions {
                second: Axis::new(5.0, -5.0, 0.25),
                ..ok
            },
            "q0_deg_s: stop = -5 is below start = 5",
        ),
        (
            RegionOptions {
                alpha0_deg: Axis::new(0.0, 60.0, 0.25),
                ..ok
            },
            "alpha0_deg stop = 60",
        ),
        (
            RegionOptions {
                second: Axis::new(-250.0, 0.0, 0.25),
                ..ok
            },
            "q0_deg_s start = -250",
        ),
        (
            RegionOptions {
                plane: Plane::AlphaTheta,
                second: Axis::new(0.0, 91.0, 1.0),
                ..ok
            },
            "theta0_deg stop = 91",
        ),
        (
            RegionOptions {
                alpha0_deg: Axis::new(0.0, 45.0, 1e-3),
                ..ok
            },
            "at most 1000000",
        ),
        (
            RegionOptions {
                alpha0_deg: Axis::new(0.0, 45.0, f64::INFINITY),
                ..ok
            },
            "alpha0_deg step = inf",
        ),
    ];
    for (options, expected) in cases {
        let e = options.validate(&spec).unwrap_err().to_string();
        assert!(e.contains(expected), "{e:?} lacks {expected:?}");
    }
    assert_eq!(
        Plane::from_name("alpha_r"),
        Err(RegionError::UnknownPlane("alpha_r".into()))
    );
    for plane in Plane::ALL {
        assert_eq!(Plane::from_name(plane.name()), Ok(plane));
    }
}

#[test]
fn commands_split_over_the_threads_are_the_serial_ones() {
    let spec = EnvSpec::default();
    let law = GarrardJordan::third_order();
    // 2,601 starts: three chunks of commands.
    let o = options(
        Plane::AlphaTheta,
        Axis::new(15.0, 45.0, 0.6),
        Axis::new(-40.0, 40.0, 1.6),
    );
    assert_eq!(o.alpha0_deg.points() * o.second.points(), 2601);
    let serial = region_of(&spec, &mut ControllerPolicy(&law), &o).unwrap();
    assert_eq!(region(&spec, &law, &o), serial);
    assert!(serial.count(Criterion::Strict) > 0);
}
