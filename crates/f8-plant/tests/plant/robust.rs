//! The robustness tables: each checked (a bad value named, unknown keys refused),
//! off by default and bit for bit the nominal plant when off or zero, every draw
//! decided by the episode seed, the Dryden gusts with the filter's statistics, the
//! sensors moving what the agent sees and not the state, and sub-env i of the vector
//! env bit for bit the single env seeded alike.

use f8_plant::env::{Autoreset, Env};
use f8_plant::isa;
use f8_plant::robust::dryden::Dryden;
use f8_plant::robust::gauss;
use f8_plant::spec::{Drawn, Fault, FaultKind, Sensor, Turbulence, Uncertainty};
use f8_plant::{EnvSpec, Model, PlantState};
use proptest::prelude::*;

use crate::env::{spec_with, state, vector_matches_seeded_singles};

fn with_tables(base: &str, tables: &str) -> Result<EnvSpec, f8_plant::SpecError> {
    let text = EnvSpec::builtin(base).unwrap().to_toml_string();
    EnvSpec::from_toml_str(&format!("{text}\n{tables}"))
}

fn err(base: &str, tables: &str) -> String {
    with_tables(base, tables).unwrap_err().to_string()
}

#[test]
fn every_table_names_its_bad_value_and_refuses_unknown_keys() {
    let v0 = "F8Stall-v0";
    assert!(err(v0, "[uncertainty]\ndamping = 0.7").contains("uncertainty.damping = 0.7"));
    assert!(err(v0, "[uncertainty]\nstatic_stability = -0.1")
        .contains("uncertainty.static_stability = -0.1"));
    assert!(err(v0, "[uncertainty]\ndampin = 0.1").contains("dampin"));
    assert!(err(v0, "[turbulence]\nsigma_w_m_s = -1.0").contains("turbulence.sigma_w_m_s = -1"));
    assert!(err(v0, "[turbulence]\nscale_length_m = 0.0").contains("turbulence.scale_length_m = 0"));
    assert!(err(v0, "[turbulence]\ngust_amplitude_m_s = 40.0")
        .contains("turbulence.gust_amplitude_m_s = 40"));
    assert!(err(v0, "[turbulence]\nsigma = 1.0").contains("sigma"));
    assert!(err(v0, "[sensor]\nnoise_std_deg = [0.1, 0.1]").contains("three numbers"));
    assert!(err(v0, "[sensor]\nnoise_std_deg = [0.1, -0.1, 0.2]")
        .contains("sensor.noise_std_deg[theta] = -0.1"));
    assert!(err(v0, "[sensor]\ndelay_intervals = 500").contains("sensor.delay_intervals = 500"));
    assert!(err(v0, "[sensor]\nlag = 1").contains("lag"));
    assert!(err(v0, "[fault]\nkind = \"effectiveness\"\ntime_s = 1.0")
        .contains("fault.effectiveness = missing"));
    assert!(err(
        v0,
        "[fault]\nkind = \"effectiveness\"\ntime_s = 1.0\neffectiveness = 1.5"
    )
    .contains("fault.effectiveness = 1.5"));
    assert!(err(
        v0,
        "[fault]\nkind = \"effectiveness\"\ntime_s = [3.0, 1.0]\neffectiveness = 0.5"
    )
    .contains("fault.time_s = [3, 1]"));
    assert!(err(
        v0,
        "[fault]\nkind = \"rate_limit\"\ntime_s = 1.0\nrate_limit_deg_s = 10.0"
    )
    .contains("fault.kind = \"rate_limit\": needs the lag actuator"));
    assert!(err(v0, "[fault]\nkind = \"jammed\"\ntime_s = 1.0").contains("jammed"));
    assert!(err(
        v0,
        "[fault]\nkind = \"stuck\"\ntime_s = 1.0\neffectiveness = 0.5"
    )
    .contains("fault.effectiveness = 0.5"));
    assert!(err(v0, "[fault]\nkind = \"stuck\"\ntime_s = 1.0\nwhen = 2").contains("when"));
    let lag = with_tables(
        "F8StallLag-v0",
        "[fault]\nkind = \"rate_limit\"\ntime_s = [1.0, 2.0]\nrate_limit_deg_s = 10.0",
    )
    .unwrap();
    assert!(lag.is_stochastic());
    // The overrides path (gym.make keywords) names the option and turns a table off.
    let v = EnvSpec::builtin(v0).unwrap();
    let e = v
        .with_overrides_json(r#"{"uncertainty": {"control": 0.9}}"#)
        .unwrap_err()
        .to_string();
    assert!(e.contains("uncertainty.control = 0.9"), "{e}");
    let on = v
        .with_overrides_json(r#"{"turbulence": {"sigma_w_m_s": 2.0}}"#)
        .unwrap();
    assert_eq!(on.turbulence.unwrap().scale_length_m, 266.7);
    let off = on.with_overrides_json(r#"{"turbulence": null}"#).unwrap();
    assert_eq!(off, v);
}

#[test]
fn the_nominal_ids_have_no_tables_and_serialise_as_before() {
    for spec in EnvSpec::builtin_all() {
        if spec.id.starts_with("F8StallRobust") || spec.id.starts_with("F8StallFault") {
            continue;
        }
        assert!(!spec.is_stochastic(), "{}", spec.id);
        let text = spec.to_toml_string();
        for table in f8_plant::spec::ROBUST_TABLES {
            assert!(!text.contains(&format!("[{table}]")), "{}", spec.id);
        }
    }
}

/// Tables at zero (no spread, no gust, no noise, a fault that leaves the tail whole)
/// fly the drawn-plant kernel; it must be the nominal plant to the bit.
#[test]
fn tables_at_zero_fly_bit_for_bit_the_nominal_plant() {
    for (model, lag) in [
        (Model::Affine, false),
        (Model::Full, false),
        (Model::Affine, true),
    ] {
        let nominal = spec_with(model, lag, 0.01, 2, 3.0);
        let zero = EnvSpec {
            uncertainty: Some(Uncertainty::default()),
            turbulence: Some(Turbulence {
                sigma_w_m_s: 0.0,
                scale_length_m: 266.7,
                gust_amplitude_m_s: 0.0,
                gust_length_m: 100.0,
                gust_start_s: 0.0,
            }),
            sensor: Some(Sensor::default()),
            fault: Some(Fault {
                kind: FaultKind::Effectiveness,
                time_s: Drawn::Fixed(0.5),
                effectiveness: Some(Drawn::Fixed(1.0)),
                rate_limit_deg_s: None,
            }),
            ..nominal.clone()
        };
        zero.validate().unwrap();
        let (mut a, mut b) = (Env::new(&nominal), Env::new(&zero));
        a.reset(state(30.0, 1.0, -2.0));
        b.reset_seeded(state(30.0, 1.0, -2.0), 12345);
        loop {
            let action = (a.steps() as f64 * 0.3).sin();
            let (ta, tb) = (a.step(action).unwrap(), b.step(action).unwrap());
            assert_eq!(ta, tb);
            assert_eq!(a.state(), b.state());
            let (mut oa, mut ob) = ([0f32; 4], [0f32; 4]);
            a.observe(&mut oa);
            b.observe(&mut ob);
            assert_eq!(oa, ob);
            if ta.truncated || ta.terminated {
                break;
            }
        }
        assert_eq!(a.metrics().unwrap(), b.metrics().unwrap());
    }
}

/// `robust_spec` over 0.3 s on the given model, actuator and action repeat.
fn short_robust_spec(model: Model, lag: bool, repeat: u32) -> EnvSpec {
    let mut spec = robust_spec();
    let base = spec_with(model, lag, 0.01, repeat, 0.3);
    spec.model = base.model;
    spec.actuator = base.actuator;
    spec.action_repeat = repeat;
    spec.horizon_s = 0.3;
    spec
}

/// `vector_matches_seeded_singles` over 4 sub-envs, 40 initial states each.
fn vector_matches_singles_from_starts(
    spec: &EnvSpec,
    autoreset: Autoreset,
    seeds: &[Vec<u64>],
    actions: &[Vec<f64>],
) {
    let starts: Vec<Vec<PlantState>> = (0..4)
        .map(|i| {
            (0..40)
                .map(|k| state(10.0 + ((i * 7 + k * 3) % 30) as f64, 1.0, -2.0))
                .collect()
        })
        .collect();
    vector_matches_seeded_singles(spec, 4, Some(20), autoreset, &starts, seeds, actions);
}

fn robust_spec() -> EnvSpec {
    let spec = EnvSpec {
        uncertainty: Some(Uncertainty {
            damping: 0.2,
            static_stability: 0.2,
            control: 0.2,
            nonlinear: 0.3,
        }),
        turbulence: Some(Turbulence {
            sigma_w_m_s: 3.0,
            scale_length_m: 266.7,
            gust_amplitude_m_s: 5.0,
            gust_length_m: 120.0,
            gust_start_s: 0.5,
        }),
        sensor: Some(Sensor {
            noise_std_deg: [0.2, 0.1, 0.5],
            bias_deg: [0.1, 0.0, -0.1],
            delay_intervals: 2,
        }),
        fault: Some(Fault {
            kind: FaultKind::Effectiveness,
            time_s: Drawn::Range([0.3, 1.0]),
            effectiveness: Some(Drawn::Range([0.4, 0.9])),
            rate_limit_deg_s: None,
        }),
        horizon_s: 2.0,
        ..EnvSpec::default()
    };
    spec.validate().unwrap();
    spec
}

/// The states and observations of an episode flown with fixed actions.
fn fly(spec: &EnvSpec, seed: u64) -> (Vec<PlantState>, Vec<[f32; 4]>) {
    let mut env = Env::new(spec);
    env.reset_seeded(state(28.0, 0.0, 0.0), seed);
    let (mut states, mut obs) = (vec![], vec![]);
    loop {
        let t = env
            .step(-0.2 + 0.1 * (env.steps() as f64 * 0.05).cos())
            .unwrap();
        let mut o = [0f32; 4];
        env.observe(&mut o);
        states.push(*env.state());
        obs.push(o);
        if t.terminated || t.truncated {
            return (states, obs);
        }
    }
}

#[test]
fn the_episode_seed_decides_every_draw() {
    let spec = robust_spec();
    let a = fly(&spec, 7);
    assert_eq!(a, fly(&spec, 7));
    let b = fly(&spec, 8);
    assert_ne!(a.0, b.0);
    assert_ne!(a.1, b.1);
    let mut env = Env::new(&spec);
    env.reset_seeded(state(20.0, 0.0, 0.0), 7);
    let d7 = *env.plant_draw().unwrap();
    env.reset_seeded(state(25.0, 0.0, 0.0), 7);
    assert_eq!(
        *env.plant_draw().unwrap(),
        d7,
        "the draw is the seed's, not the state's"
    );
    env.reset_seeded(state(20.0, 0.0, 0.0), 8);
    let d8 = *env.plant_draw().unwrap();
    assert_ne!(d7.coefficients, d8.coefficients);
    assert_ne!(d7.fault, d8.fault);
    let f = d7.fault.unwrap();
    assert!((0.3..=1.0).contains(&f.time_s));
    assert!((0.4..=0.9).contains(&f.value.unwrap()));
    // Each coefficient within its group's fraction of the published value.
    let nominal = f8_plant::model::Coefficients::NOMINAL.named();
    for ((name, v), (_, v0)) in d7.coefficients.named().iter().zip(nominal) {
        assert!((v / v0 - 1.0).abs() <= 0.3 + 1e-12, "{name}: {v} vs {v0}");
        assert_ne!(*v, v0, "{name} drew nothing");
    }
    // Switching the sensors off keeps the plant and the air: the states agree.
    let quiet = EnvSpec {
        sensor: None,
        ..spec.clone()
    };
    assert_eq!(fly(&quiet, 7).0, a.0);
}

#[test]
fn sensor_noise_moves_the_observations_and_not_the_state() {
    let plain = spec_with(Model::Affine, false, 0.01, 1, 1.0);
    let noisy = EnvSpec {
        sensor: Some(Sensor {
            noise_std_deg: [0.5, 0.5, 1.0],
            bias_deg: [0.0; 3],
            delay_intervals: 0,
        }),
        ..plain.clone()
    };
    let (s0, o0) = fly(&plain, 3);
    let (s1, o1) = fly(&noisy, 3);
    assert_eq!(
        s0, s1,
        "the plant flies the actions, not what the agent sees"
    );
    let moved = o0.iter().zip(&o1).filter(|(a, b)| a != b).count();
    assert_eq!(moved, o0.len());
    // The noise has the stated spread (about 100 samples: within 30 %).
    let spread: f64 = (o0.iter().zip(&o1))
        .map(|(a, b)| (f64::from(b[0]) - f64::from(a[0])).to_degrees().powi(2))
        .sum::<f64>()
        / o0.len() as f64;
    assert!((spread.sqrt() - 0.5).abs() < 0.15, "{}", spread.sqrt());
    // A delay shows the state of that many intervals back, a bias shifts it.
    let late = EnvSpec {
        sensor: Some(Sensor {
            noise_std_deg: [0.0; 3],
            bias_deg: [1.0, 0.0, 0.0],
            delay_intervals: 3,
        }),
        ..plain.clone()
    };
    let (s2, o2) = fly(&late, 3);
    assert_eq!(s2, s0);
    for k in 3..s2.len() {
        let expected = (s2[k - 3][0] + 1f64.to_radians()) as f32;
        assert_eq!(o2[k][0], expected, "step {k}");
    }
}

/// The gust sequence matches the Dryden filter's variance and autocorrelation at
/// the sample times, within sampling error.
#[test]
fn dryden_gusts_have_the_filters_variance_and_correlation() {
    let (sigma, length, v, dt) = (2.0, 266.7, 257.7, 0.01);
    let d = Dryden::new(sigma, length, v, dt);
    let key = gauss::key(11, 3);
    let normals = |k: u64| gauss::pair(key, k).map(f64::from);
    let mut x = d.start(normals(0));
    let n = 2_000_000;
    let w: Vec<f64> = (1..=n as u64)
        .map(|k| {
            let out = d.output(x);
            x = d.next(x, normals(k));
            out
        })
        .collect();
    let mean = w.iter().sum::<f64>() / n as f64;
    let var = w.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
    // T = 1.03 s is 103 samples: about n / (2 T / dt) = 9700 independent ones, so the
    // variance is known to about sqrt(2 / 9700) = 1.4 %; 5 % is 3.5 of those.
    assert!((var / (sigma * sigma) - 1.0).abs() < 0.05, "variance {var}");
    for lag_s in [0.1, 0.5, 1.0, 2.0, 4.0] {
        let k = (lag_s / dt) as usize;
        let cov = (0..n - k)
            .map(|i| (w[i] - mean) * (w[i + k] - mean))
            .sum::<f64>()
            / (n - k) as f64;
        let expected = d.correlation(lag_s);
        let tau = lag_s * v / length;
        assert!(((1.0 - 0.5 * tau) * (-tau).exp() - expected).abs() < 1e-12);
        assert!(
            (cov / var - expected).abs() < 0.04,
            "lag {lag_s}: {} vs {expected}",
            cov / var
        );
    }
}

#[test]
fn faults_act_from_their_time_on() {
    let base = EnvSpec {
        horizon_s: 2.0,
        ..EnvSpec::default()
    };
    let stuck = EnvSpec {
        fault: Some(Fault {
            kind: FaultKind::Stuck,
            time_s: Drawn::Fixed(0.5),
            effectiveness: None,
            rate_limit_deg_s: None,
        }),
        ..base.clone()
    };
    let mut env = Env::new(&stuck);
    env.reset_seeded(state(20.0, 0.0, 0.0), 1);
    let mut elevator = vec![];
    for k in 0..100 {
        let t = env.step((k as f64 * 0.2).sin()).unwrap();
        elevator.push(t.elevator_rad);
    }
    // Intervals from 0.5 s on (the 51st) hold the deflection of the 50th.
    assert!(elevator[..50].windows(2).any(|w| w[0] != w[1]));
    assert!(elevator[50..].iter().all(|&e| e == elevator[49]));
    let lost = EnvSpec {
        fault: Some(Fault {
            kind: FaultKind::Effectiveness,
            time_s: Drawn::Fixed(0.5),
            effectiveness: Some(Drawn::Fixed(0.0)),
            rate_limit_deg_s: None,
        }),
        ..base.clone()
    };
    // With no effectiveness the commands no longer move the aircraft after the fault
    // (the tail still deflects: the state's elevator component is the command).
    let run = |spec: &EnvSpec, flip: f64| {
        let mut env = Env::new(spec);
        env.reset_seeded(state(20.0, 0.0, 0.0), 1);
        for k in 0..80 {
            let a = if k < 50 { 0.3 } else { flip };
            env.step(a).unwrap();
        }
        let s = env.state();
        [s[0], s[1], s[2]]
    };
    assert_eq!(run(&lost, 0.4), run(&lost, -0.4));
    assert_ne!(run(&base, 0.4), run(&base, -0.4));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Sub-env i of the vector env is bit for bit the single env given the same
    /// initial states and episode seeds, stochastic parts included.
    #[test]
    fn sub_env_i_is_bit_for_bit_the_single_env_seeded_alike(
        model in prop_oneof![Just(Model::Affine), Just(Model::Full)],
        lag in any::<bool>(),
        repeat in 1u32..4,
        delay in 0u32..4,
        stuck in any::<bool>(),
        seeds in prop::collection::vec(prop::collection::vec(any::<u64>(), 40), 4),
        actions in prop::collection::vec(prop::collection::vec(-1.5f64..1.5, 4), 1..80),
        autoreset in prop_oneof![
            Just(Autoreset::NextStep),
            Just(Autoreset::SameStep),
            Just(Autoreset::Disabled)
        ],
    ) {
        let mut spec = short_robust_spec(model, lag, repeat);
        spec.sensor.as_mut().unwrap().delay_intervals = delay;
        spec.fault = Some(Fault {
            kind: if stuck { FaultKind::Stuck } else { FaultKind::Effectiveness },
            time_s: Drawn::Range([0.0, 0.3]),
            effectiveness: (!stuck).then_some(Drawn::Range([0.2, 0.8])),
            rate_limit_deg_s: None,
        });
        spec.turbulence.as_mut().unwrap().gust_start_s = 0.1;
        vector_matches_singles_from_starts(&spec, autoreset, &seeds, &actions);
    }

    /// The same with the tables the built-in ids use (Dryden turbulence, an
    /// effectiveness or rate-limit fault, sensors without delay), each on or off: the
    /// vector env then steps them as lanes (`robust::air`), not per sub-env.
    #[test]
    fn sub_env_i_is_the_single_env_with_the_lanes_tables(
        model in prop_oneof![Just(Model::Affine), Just(Model::Full)],
        lag in any::<bool>(),
        repeat in 1u32..4,
        turbulence in any::<bool>(),
        sensor in any::<bool>(),
        fault in 0u8..3,
        seeds in prop::collection::vec(prop::collection::vec(any::<u64>(), 40), 4),
        actions in prop::collection::vec(prop::collection::vec(-1.5f64..1.5, 4), 1..80),
        autoreset in prop_oneof![
            Just(Autoreset::NextStep),
            Just(Autoreset::SameStep),
            Just(Autoreset::Disabled)
        ],
    ) {
        let mut spec = short_robust_spec(model, lag, repeat);
        spec.turbulence = turbulence.then_some(Turbulence {
            gust_amplitude_m_s: 0.0,
            ..spec.turbulence.unwrap()
        });
        if let Some(s) = spec.sensor.as_mut() {
            s.delay_intervals = 0;
        }
        if !sensor {
            spec.sensor = None;
        }
        spec.fault = match fault {
            0 => None,
            1 => Some(Fault {
                kind: FaultKind::Effectiveness,
                time_s: Drawn::Range([0.0, 0.3]),
                effectiveness: Some(Drawn::Range([0.2, 0.8])),
                rate_limit_deg_s: None,
            }),
            // A rate limit needs the lag actuator.
            _ if !lag => None,
            _ => Some(Fault {
                kind: FaultKind::RateLimit,
                time_s: Drawn::Range([0.0, 0.3]),
                effectiveness: None,
                rate_limit_deg_s: Some(Drawn::Range([5.0, 20.0])),
            }),
        };
        spec.validate().unwrap();
        vector_matches_singles_from_starts(&spec, autoreset, &seeds, &actions);
    }
}

/// Sub-env i is bit for bit the single env seeded alike, on the built-in ids (the
/// nominal kernels and the Robust and Fault ids' tables), over enough sub-envs that
/// the lanes' vector bodies run (not only their remainders), on every instruction set
/// this CPU runs (`isa::cap`; the single env's plant step and draws are at most AVX2
/// and scalar).
#[test]
fn sub_env_i_is_the_single_env_on_every_instruction_set() {
    let n = 67;
    let starts: Vec<Vec<PlantState>> = (0..n)
        .map(|i| {
            (0..8)
                .map(|k| state(10.0 + ((i * 7 + k * 3) % 30) as f64, 1.0, -2.0))
                .collect()
        })
        .collect();
    let seeds: Vec<Vec<u64>> = (0..n as u64)
        .map(|i| (0..8).map(|k| i * 1000 + k).collect())
        .collect();
    let actions: Vec<Vec<f64>> = (0..45)
        .map(|t| {
            (0..n)
                .map(|i| (0.37 * t as f64 + 1.3 * i as f64).sin())
                .collect()
        })
        .collect();
    for id in [
        "F8StallRobust-v0",
        "F8StallFault-v0",
        "F8Stall-v0",
        "F8StallFull-v0",
        "F8StallLag-v0",
    ] {
        let spec = EnvSpec::builtin(id).unwrap();
        for isa in isa::available() {
            let before = isa::cap(isa);
            vector_matches_seeded_singles(
                &spec,
                n,
                Some(20),
                Autoreset::NextStep,
                &starts,
                &seeds,
                &actions,
            );
            isa::cap(before);
        }
    }
}

/// The drawn plants, gusts and sensor noise of a vector split into chunks (600
/// sub-envs: two, stepped one after the other; 2101: eight, over the pool's threads)
/// are each sub-env's single env's, bit for bit.
#[test]
fn drawn_sub_envs_split_into_chunks_are_the_single_env() {
    for n in [600usize, 2101] {
        let starts: Vec<Vec<PlantState>> = (0..n)
            .map(|i| {
                (0..4)
                    .map(|k| state(12.0 + ((i * 5 + k * 7) % 26) as f64, 0.5, -1.0))
                    .collect()
            })
            .collect();
        let seeds: Vec<Vec<u64>> = (0..n as u64)
            .map(|i| (0..4).map(|k| 7 * i + 100_000 * k).collect())
            .collect();
        let actions: Vec<Vec<f64>> = (0..30)
            .map(|t| {
                (0..n)
                    .map(|i| (0.41 * t as f64 - 0.7 * i as f64).cos())
                    .collect()
            })
            .collect();
        for id in ["F8StallRobust-v0", "F8StallFault-v0"] {
            let spec = EnvSpec::builtin(id).unwrap();
            vector_matches_seeded_singles(
                &spec,
                n,
                Some(12),
                Autoreset::SameStep,
                &starts,
                &seeds,
                &actions,
            );
        }
    }
}

/// The robust search reports, per plant, the islands above a failure at trim, as the
/// nominal one does.
#[test]
fn a_plant_that_fails_at_trim_still_reports_its_islands() {
    use f8_plant::envelope::EnvelopeOptions;
    use f8_plant::robust::envelope::robust_envelope_of;
    let opts = EnvelopeOptions {
        max_alpha0_deg: 3.0,
        ..EnvelopeOptions::default()
    };
    let mut c = crate::protocol::Holed::new(|a| a > 0.01 && a < 2.0);
    let r = robust_envelope_of(&EnvSpec::default(), &mut c, &[4, 9], &opts).expect("valid");
    let expected: Vec<f64> = (1..40).map(|i| i as f64 * 0.05).collect();
    for p in &r.plants {
        let e = &p.envelope;
        assert_eq!((e.alpha0_deg, e.first_failure_deg), (0.0, Some(0.0)));
        crate::protocol::assert_islands(&e.islands_deg, &expected);
    }
}
