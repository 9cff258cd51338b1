//! Env specs: round trips, every malformed spec rejected with the key named,
//! overrides, and what a spec builds.

use f8_plant::spec::{cut, limits, Interval, QUOTE_MAX_CHARS};
use f8_plant::spec::{Divergence, InitialState, Recovery, Reward, BUILTIN_SPEC_SOURCES};
use f8_plant::{Actuator, EnvSpec, Model, SpecError};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const PAPER: &str = BUILTIN_SPEC_SOURCES[0].1;

#[test]
fn builtin_specs_parse_and_round_trip() {
    let ids: Vec<_> = EnvSpec::builtin_all().into_iter().map(|s| s.id).collect();
    assert_eq!(
        ids,
        [
            "F8Stall-v0",
            "F8StallFull-v0",
            "F8StallLag-v0",
            "F8StallRobust-v0",
            "F8StallFault-v0"
        ]
    );
    for (id, text) in BUILTIN_SPEC_SOURCES {
        let spec = EnvSpec::from_toml_str(text).unwrap();
        assert_eq!(spec.id, id);
        assert_eq!(spec, EnvSpec::builtin(id).unwrap());
        let again = EnvSpec::from_toml_str(&spec.to_toml_string()).unwrap();
        assert_eq!(again, spec, "{id}");
        // The file on disk is the one compiled in.
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../envs")
            .join(format!("{id}.toml"));
        assert_eq!(EnvSpec::from_path(&path).unwrap(), spec);
    }
}

#[test]
fn the_paper_spec_is_the_papers_setting() {
    let s = EnvSpec::default();
    assert_eq!(s.id, "F8Stall-v0");
    assert_eq!(s.model, Model::Affine);
    assert_eq!((s.dt_s, s.substeps, s.horizon_s), (0.01, 1, 30.0));
    assert_eq!(s.elevator_limit_deg, 25.0);
    assert_eq!(s.actuator, Actuator::Ideal);
    assert_eq!(s.max_episode_steps(), 3000);
    let p = s.plant();
    assert_eq!(p.elevator.limit_rad, 25f64.to_radians());
    assert_eq!(p.state_dim(), 3);
    assert_eq!(
        EnvSpec::builtin("F8StallLag-v0")
            .unwrap()
            .plant()
            .state_dim(),
        4
    );
    assert_eq!(
        EnvSpec::builtin("F8StallFull-v0").unwrap().model,
        Model::Full
    );
}

#[test]
fn unknown_builtin_id_lists_the_known_ones() {
    let e = EnvSpec::builtin("F8Stall-v9").unwrap_err().to_string();
    assert!(
        e.contains("F8Stall-v9") && e.contains("F8StallLag-v0"),
        "{e}"
    );
}

#[test]
fn defaults_fill_omitted_keys() {
    let s = EnvSpec::from_toml_str("id = \"minimal\"").unwrap();
    let paper = EnvSpec::default();
    assert_eq!(
        EnvSpec {
            id: paper.id.clone(),
            description: paper.description.clone(),
            ..s
        },
        paper
    );
}

/// `key` appears in `message` as a word of its own (so "id" is not found in "invalid").
fn names(message: &str, key: &str) -> bool {
    let ident = |c: char| c.is_ascii_alphanumeric() || c == '_';
    message.match_indices(key).any(|(i, _)| {
        !message[..i].chars().next_back().is_some_and(ident)
            && !message[i + key.len()..].chars().next().is_some_and(ident)
    })
}

/// `(replace this, with this, key the error must name)` on the paper's spec.
const MALFORMED: &[(&str, &str, &str)] = &[
    // Unknown keys, at the top and in every table.
    (
        "id = \"F8Stall-v0\"",
        "id = \"F8Stall-v0\"\nbogus_key = 1",
        "bogus_key",
    ),
    ("[recovery]", "[recovry]", "recovry"),
    (
        "kind = \"ideal\"",
        "kind = \"ideal\"\nstiffness = 3.0",
        "stiffness",
    ),
    (
        "kind = \"ideal\"",
        "kind = \"ideal\"\ntau_s = 0.05",
        "actuator.tau_s",
    ),
    (
        "kind = \"ideal\"",
        "kind = \"lag\"\ntau_s = 0.05\nbandwidth = 2",
        "bandwidth",
    ),
    (
        "alpha_deg = [10.0, 35.0]",
        "alpha_deg = [10.0, 35.0]\nspeed = [0, 1]",
        "speed",
    ),
    (
        "alpha_deg = 60.0",
        "alpha_deg = 60.0\naltitude_m = 5",
        "altitude_m",
    ),
    ("band_deg = 1.0", "band_deg = 1.0\nwhat = 2", "what"),
    // Wrong types.
    ("dt_s = 0.01", "dt_s = \"fast\"", "dt_s"),
    ("substeps = 1", "substeps = 1.5", "substeps"),
    ("substeps = 1", "substeps = -1", "substeps"),
    ("horizon_s = 30.0", "horizon_s = true", "horizon_s"),
    ("id = \"F8Stall-v0\"", "id = 8", "id"),
    ("model = \"affine\"", "model = \"turbo\"", "model"),
    ("model = \"affine\"", "model = 1", "model"),
    ("kind = \"ideal\"", "kind = \"hydraulic\"", "actuator.kind"),
    ("kind = \"ideal\"", "kind = \"lag\"", "actuator.tau_s"),
    (
        "kind = \"ideal\"",
        "kind = \"lag\"\ntau_s = \"slow\"",
        "tau_s",
    ),
    (
        "alpha_deg = [10.0, 35.0]",
        "alpha_deg = [10.0]",
        "alpha_deg",
    ),
    ("alpha_deg = [10.0, 35.0]", "alpha_deg = \"x\"", "alpha_deg"),
    (
        "tolerance_deg = 0.1",
        "tolerance_deg = [0.1]",
        "tolerance_deg",
    ),
    // Values out of range, every validated one.
    ("id = \"F8Stall-v0\"", "id = \"  \"", "id"),
    ("dt_s = 0.01", "dt_s = 0.0", "dt_s"),
    ("dt_s = 0.01", "dt_s = -0.01", "dt_s"),
    ("dt_s = 0.01", "dt_s = nan", "dt_s"),
    ("dt_s = 0.01", "dt_s = inf", "dt_s"),
    ("substeps = 1", "substeps = 0", "substeps"),
    ("horizon_s = 30.0", "horizon_s = 0.0", "horizon_s"),
    ("horizon_s = 30.0", "horizon_s = 0.001", "horizon_s"),
    (
        "elevator_limit_deg = 25.0",
        "elevator_limit_deg = 0.0",
        "elevator_limit_deg",
    ),
    (
        "elevator_limit_deg = 25.0",
        "elevator_limit_deg = -25.0",
        "elevator_limit_deg",
    ),
    (
        "elevator_limit_deg = 25.0",
        "elevator_limit_deg = 90.0",
        "elevator_limit_deg",
    ),
    (
        "divergence_penalty = 100.0",
        "divergence_penalty = -1.0",
        "divergence_penalty",
    ),
    (
        "divergence_penalty = 100.0",
        "divergence_penalty = inf",
        "divergence_penalty",
    ),
    (
        "kind = \"ideal\"",
        "kind = \"lag\"\ntau_s = 0.0",
        "actuator.tau_s",
    ),
    (
        "kind = \"ideal\"",
        "kind = \"lag\"\ntau_s = -1.0",
        "actuator.tau_s",
    ),
    (
        "kind = \"ideal\"",
        "kind = \"lag\"\ntau_s = 0.001",
        "actuator.tau_s",
    ),
    (
        "kind = \"ideal\"",
        "kind = \"lag\"\ntau_s = 0.05\nrate_limit_deg_s = 0.0",
        "actuator.rate_limit_deg_s",
    ),
    (
        "alpha_deg = [10.0, 35.0]",
        "alpha_deg = [35.0, 10.0]",
        "initial_state.alpha_deg",
    ),
    (
        "alpha_deg = [10.0, 35.0]",
        "alpha_deg = [10.0, 70.0]",
        "initial_state.alpha_deg",
    ),
    (
        "theta_deg = [-5.0, 5.0]",
        "theta_deg = [-inf, 5.0]",
        "initial_state.theta_deg",
    ),
    (
        "pitch_rate_deg_s = [-5.0, 5.0]",
        "pitch_rate_deg_s = [-5.0, nan]",
        "initial_state.pitch_rate_deg_s",
    ),
    (
        "alpha_deg = 60.0",
        "alpha_deg = 0.0",
        "divergence.alpha_deg",
    ),
    (
        "theta_deg = 90.0",
        "theta_deg = -90.0",
        "divergence.theta_deg",
    ),
    (
        "pitch_rate_deg_s = 200.0",
        "pitch_rate_deg_s = 1.0",
        "initial_state.pitch_rate_deg_s",
    ),
    (
        "pitch_rate_deg_s = 200.0",
        "pitch_rate_deg_s = nan",
        "divergence.pitch_rate_deg_s",
    ),
    (
        "tolerance_deg = 0.1",
        "tolerance_deg = 0.0",
        "recovery.tolerance_deg",
    ),
    ("band_deg = 1.0", "band_deg = -1.0", "recovery.band_deg"),
];

#[test]
fn every_malformed_spec_is_rejected_naming_the_key() {
    for &(from, to, key) in MALFORMED {
        assert!(PAPER.contains(from), "{from:?} is not in the paper's spec");
        let text = PAPER.replacen(from, to, 1);
        match EnvSpec::from_toml_str(&text) {
            Ok(_) => panic!("accepted {to:?}"),
            Err(e) => assert!(
                names(&e.to_string(), key),
                "{to:?}: error does not name {key:?}: {e}"
            ),
        }
    }
}

#[test]
fn a_bad_file_is_named_with_its_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, PAPER.replacen("dt_s = 0.01", "dt_s = -1.0", 1)).unwrap();
    let e = EnvSpec::from_path(&path).unwrap_err().to_string();
    assert!(e.contains("bad.toml") && e.contains("dt_s"), "{e}");
    let missing = dir.path().join("missing.toml");
    let e = EnvSpec::from_path(&missing).unwrap_err().to_string();
    assert!(e.contains("missing.toml"), "{e}");
}

#[test]
fn overrides_replace_keys_and_reject_unknown_ones_by_name() {
    let paper = EnvSpec::default();
    let s = paper
        .with_overrides_json(r#"{"dt_s": 0.02, "model": "full", "recovery": {"band_deg": 2.0}}"#)
        .unwrap();
    assert_eq!((s.dt_s, s.model), (0.02, Model::Full));
    assert_eq!(
        s.recovery,
        Recovery {
            band_deg: 2.0,
            ..paper.recovery
        }
    );
    let lag = paper
        .with_overrides_json(r#"{"actuator": {"kind": "lag", "tau_s": 0.1}}"#)
        .unwrap();
    assert_eq!(
        lag.actuator,
        Actuator::Lag {
            tau_s: 0.1,
            rate_limit_deg_s: None
        }
    );
    assert_eq!(paper.with_overrides_json("{}").unwrap(), paper);
    for (overrides, key) in [
        (r#"{"dt": 0.02}"#, "dt"),
        (r#"{"dt_s": 0.02, "horizon": 5}"#, "horizon"),
        (r#"{"recovery": {"bogus": 1}}"#, "bogus"),
        (r#"{"actuator": {"kind": "ideal", "tau_s": 1}}"#, "tau_s"),
        (r#"{"dt_s": "x"}"#, "dt_s"),
        (r#"{"substeps": -2}"#, "substeps"),
        (r#"{"initial_state": {"alpha_deg": [1]}}"#, "initial_state"),
        (r#"{"dt_s": -0.5}"#, "dt_s"),
        (r#"{"horizon_s": 0.001}"#, "horizon_s"),
        (r#"{"elevator_limit_deg": 95}"#, "elevator_limit_deg"),
    ] {
        let e = paper
            .with_overrides_json(overrides)
            .unwrap_err()
            .to_string();
        assert!(
            names(&e, key),
            "{overrides}: error does not name {key:?}: {e}"
        );
    }
    for bad in ["[1, 2]", "{", "3", ""] {
        assert!(paper.with_overrides_json(bad).is_err(), "{bad:?}");
    }
}

#[test]
fn initial_states_are_drawn_from_the_ranges_reproducibly() {
    let spec = EnvSpec::default();
    let draw = |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..200)
            .map(|_| spec.sample_initial_state(&mut rng))
            .collect::<Vec<_>>()
    };
    let a = draw(7);
    assert_eq!(a, draw(7));
    assert_ne!(a, draw(8));
    for s in &a {
        assert!((10f64.to_radians()..=35f64.to_radians()).contains(&s[0]));
        assert!(s[1].abs() <= 5f64.to_radians() && s[2].abs() <= 5f64.to_radians());
        assert_eq!(s[3], 0.0);
    }
}

#[test]
fn divergence_is_any_bound_crossed_or_not_a_number() {
    let d = Divergence::default();
    let s = |a: f64, t: f64, q: f64| {
        f8_plant::PlantState::new(a.to_radians(), t.to_radians(), q.to_radians(), 0.0)
    };
    assert!(!d.diverged(&s(59.0, 89.0, 199.0)));
    assert!(d.diverged(&s(61.0, 0.0, 0.0)));
    assert!(d.diverged(&s(0.0, -91.0, 0.0)));
    assert!(d.diverged(&s(0.0, 0.0, 201.0)));
    assert!(d.diverged(&s(f64::NAN, 0.0, 0.0)));
}

fn valid_specs() -> impl Strategy<Value = EnvSpec> {
    let range = |lo: f64, hi: f64| {
        (lo..hi, 0.0..(hi - lo)).prop_map(move |(a, w): (f64, f64)| [a, (a + w).min(hi)])
    };
    (
        (
            "[a-zA-Z][a-zA-Z0-9_-]{0,20}",
            ".{0,40}",
            prop_oneof![Just(Model::Affine), Just(Model::Full)],
        ),
        (
            1e-4..0.1f64,
            1..5u32,
            1..5u32,
            1.0..100.0f64,
            1.0..89.0f64,
            0.0..1e3f64,
        ),
        prop_oneof![
            Just(Actuator::Ideal),
            (0.06..1.0f64, prop::option::of(1.0..500.0f64)).prop_map(
                |(tau_s, rate_limit_deg_s)| Actuator::Lag {
                    tau_s,
                    rate_limit_deg_s
                }
            ),
        ],
        (range(-49.0, 49.0), range(-79.0, 79.0), range(-149.0, 149.0)),
        (
            50.0..80.0f64,
            80.0..180.0f64,
            150.0..400.0f64,
            1e-3..1.0f64,
            0.5..5.0f64,
        ),
    )
        .prop_map(
            |(
                (id, description, model),
                (dt_s, substeps, action_repeat, horizon_s, limit, penalty),
                actuator,
                (a, t, q),
                (da, dth, dq, tol, band),
            )| EnvSpec {
                id,
                description,
                model,
                dt_s,
                substeps,
                action_repeat,
                horizon_s,
                elevator_limit_deg: limit,
                divergence_penalty: penalty,
                actuator,
                initial_state: InitialState {
                    alpha_deg: a,
                    theta_deg: t,
                    pitch_rate_deg_s: q,
                },
                divergence: Divergence {
                    alpha_deg: da,
                    theta_deg: dth,
                    pitch_rate_deg_s: dq,
                },
                recovery: Recovery {
                    tolerance_deg: tol,
                    band_deg: band,
                },
                reward: Reward {
                    l1_weight: band * 10.0,
                    tolerance_bonus_per_s: tol,
                },
                uncertainty: None,
                turbulence: None,
                sensor: None,
                fault: None,
            },
        )
}

proptest! {
    #[test]
    fn random_valid_specs_round_trip(spec in valid_specs()) {
        prop_assert!(spec.validate().is_ok(), "{:?}", spec.validate());
        let text = spec.to_toml_string();
        let back = EnvSpec::from_toml_str(&text).map_err(|e| e.to_string());
        prop_assert_eq!(back.as_ref(), Ok(&spec), "{}", text);
        // And through the JSON the Python binding uses.
        let json = serde_json::to_string(&spec).unwrap();
        let from_json = EnvSpec::default().with_overrides_json(&json).unwrap();
        prop_assert_eq!(from_json, spec);
    }
}

#[test]
fn errors_are_typed_and_name_the_key_and_the_value() {
    let e = EnvSpec::from_toml_str(&PAPER.replacen("dt_s = 0.01", "dt_s = -0.5", 1)).unwrap_err();
    assert!(
        matches!(e, SpecError::OutOfRange { key: "dt_s", value, range }
            if value == -0.5 && range == limits::DT_S),
        "{e:?}"
    );
    assert_eq!(e.key(), Some("dt_s"));
    assert_eq!(e.to_string(), "dt_s = -0.5: must be in (0, 0.1]");

    // Extreme numbers in exponent form, not hundreds of digits.
    let e = EnvSpec::from_toml_str(&PAPER.replacen(
        "elevator_limit_deg = 25.0",
        "elevator_limit_deg = 1e300",
        1,
    ))
    .unwrap_err();
    assert!(
        matches!(e, SpecError::OutOfRange { key: "elevator_limit_deg", value, range }
            if value == 1e300 && range == Interval::open(0.0, 90.0)),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "elevator_limit_deg = 1e300: must be in (0, 90)"
    );

    let e = EnvSpec::builtin("F8Stall-v9").unwrap_err();
    let SpecError::UnknownId { id, known } = &e else {
        panic!("{e:?}")
    };
    assert_eq!(id, "F8Stall-v9");
    assert_eq!(known.len(), BUILTIN_SPEC_SOURCES.len());

    let e = EnvSpec::from_toml_str(&PAPER.replacen("[recovery]", "[recovry]", 1)).unwrap_err();
    assert!(matches!(e, SpecError::Malformed { .. }), "{e:?}");
    assert_eq!(e.key(), None);
}

#[test]
fn a_file_error_wraps_the_spec_error_as_its_source() {
    use std::error::Error;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, PAPER.replacen("substeps = 1", "substeps = 0", 1)).unwrap();
    let e = EnvSpec::from_path(&path).unwrap_err();
    let SpecError::InFile { path: at, source } = &e else {
        panic!("{e:?}")
    };
    assert_eq!(at, &path);
    assert_eq!(e.key(), Some("substeps"));
    assert_eq!(e.source().unwrap().to_string(), source.to_string());
    assert_eq!(e.to_string(), format!("{}: {source}", path.display()));

    let e = EnvSpec::from_path(&dir.path().join("missing.toml")).unwrap_err();
    let SpecError::Read { source, .. } = &e else {
        panic!("{e:?}")
    };
    assert_eq!(source.kind(), std::io::ErrorKind::NotFound);
}

#[test]
fn long_quoted_values_are_cut() {
    let long = "x".repeat(500);
    assert_eq!(cut(&long).chars().count(), QUOTE_MAX_CHARS);
    assert!(cut(&long).ends_with("..."));
    assert_eq!(cut("short"), "short");
    // On a character boundary, whatever the characters.
    let wide = "\u{00e9}".repeat(200);
    assert_eq!(cut(&wide).chars().count(), QUOTE_MAX_CHARS);

    let e = EnvSpec::builtin(&long).unwrap_err().to_string();
    assert!(e.len() < 300 && e.contains("xxx..."), "{e}");
    let paper = EnvSpec::default();
    let e = paper
        .with_overrides_json(&format!(r#"{{"{long}": 1}}"#))
        .unwrap_err()
        .to_string();
    assert!(e.len() < 400, "{e}");
    let e = paper
        .with_overrides_json(&format!(r#"{{"model": "{long}"}}"#))
        .unwrap_err();
    assert!(
        matches!(&e, SpecError::BadOption { key, value, .. } if key == "model" && value.len() > 500),
        "{e:?}"
    );
    assert!(e.to_string().starts_with("option model = \"xxx"), "{e}");
}

#[test]
fn non_finite_numbers_in_overrides_name_the_option() {
    // What Python's json.dumps writes for float("nan") and the infinities.
    let paper = EnvSpec::default();
    for (json, key, token) in [
        (r#"{"dt_s": NaN}"#, "dt_s", "NaN"),
        (
            r#"{"substeps": 2, "horizon_s": -Infinity}"#,
            "horizon_s",
            "-Infinity",
        ),
        (
            r#"{"recovery": {"band_deg": Infinity}}"#,
            "band_deg",
            "Infinity",
        ),
    ] {
        let e = paper.with_overrides_json(json).unwrap_err();
        assert!(
            matches!(&e, SpecError::MalformedOverrides { near_key: Some(k), token: Some(t), .. }
                if k == key && t == token),
            "{json}: {e:?}"
        );
        let message = e.to_string();
        assert!(
            message.starts_with(&format!("option {key} = {token}: not a finite number")),
            "{message}"
        );
    }
    // Any other syntax error names the option it was in.
    let e = paper
        .with_overrides_json(r#"{"dt_s": 0.01, "substeps": ]}"#)
        .unwrap_err();
    assert_eq!(e.key(), Some("substeps"), "{e:?}");
    assert!(e.to_string().contains("\"substeps\""), "{e}");
    let e = paper.with_overrides_json("{").unwrap_err();
    assert!(
        matches!(
            &e,
            SpecError::MalformedOverrides {
                near_key: None,
                token: None,
                ..
            }
        ),
        "{e:?}"
    );
}

/// Sets one spec number.
type Set = fn(&mut EnvSpec, f64);

fn lag(spec: &mut EnvSpec, tau_s: f64, rate_limit_deg_s: Option<f64>) {
    spec.actuator = Actuator::Lag {
        tau_s,
        rate_limit_deg_s,
    };
}

/// One bounded spec number: its key, how to set it, its bound, and the largest and
/// smallest values allowed (`None` where the end is open).
struct Bounded {
    key: &'static str,
    set: Set,
    range: Interval,
    max: Option<f64>,
    min: Option<f64>,
}

const BOUNDS: &[Bounded] = &[
    Bounded {
        key: "dt_s",
        set: |s, v| s.dt_s = v,
        range: limits::DT_S,
        max: Some(0.1),
        min: None,
    },
    Bounded {
        key: "substeps",
        set: |s, v| s.substeps = v as u32,
        range: limits::SUBSTEPS,
        max: Some(1000.0),
        min: Some(1.0),
    },
    Bounded {
        key: "action_repeat",
        set: |s, v| s.action_repeat = v as u32,
        range: limits::ACTION_REPEAT,
        max: Some(1000.0),
        min: Some(1.0),
    },
    Bounded {
        key: "horizon_s",
        set: |s, v| s.horizon_s = v,
        range: limits::HORIZON_S,
        max: Some(3600.0),
        min: None,
    },
    Bounded {
        key: "elevator_limit_deg",
        set: |s, v| s.elevator_limit_deg = v,
        range: limits::ELEVATOR_LIMIT_DEG,
        max: None,
        min: None,
    },
    Bounded {
        key: "divergence_penalty",
        set: |s, v| s.divergence_penalty = v,
        range: limits::DIVERGENCE_PENALTY,
        max: Some(1e6),
        min: Some(0.0),
    },
    Bounded {
        key: "reward.l1_weight",
        set: |s, v| s.reward.l1_weight = v,
        range: limits::REWARD_L1_WEIGHT,
        max: Some(100.0),
        min: Some(0.0),
    },
    Bounded {
        key: "reward.tolerance_bonus_per_s",
        set: |s, v| s.reward.tolerance_bonus_per_s = v,
        range: limits::REWARD_TOLERANCE_BONUS_PER_S,
        max: Some(100.0),
        min: Some(0.0),
    },
    Bounded {
        key: "actuator.tau_s",
        set: |s, v| lag(s, v, None),
        range: limits::TAU_S,
        max: Some(10.0),
        min: None,
    },
    Bounded {
        key: "actuator.rate_limit_deg_s",
        set: |s, v| lag(s, 0.05, Some(v)),
        range: limits::RATE_LIMIT_DEG_S,
        max: Some(1e4),
        min: None,
    },
    Bounded {
        key: "recovery.tolerance_deg",
        set: |s, v| s.recovery.tolerance_deg = v,
        range: limits::RECOVERY_DEG,
        max: Some(45.0),
        min: None,
    },
    Bounded {
        key: "recovery.band_deg",
        set: |s, v| s.recovery.band_deg = v,
        range: limits::RECOVERY_DEG,
        max: Some(45.0),
        min: None,
    },
    Bounded {
        key: "divergence.alpha_deg",
        set: |s, v| s.divergence.alpha_deg = v,
        range: limits::DIVERGENCE_ANGLE_DEG,
        max: Some(180.0),
        min: None,
    },
    Bounded {
        key: "divergence.theta_deg",
        set: |s, v| s.divergence.theta_deg = v,
        range: limits::DIVERGENCE_ANGLE_DEG,
        max: Some(180.0),
        min: None,
    },
    Bounded {
        key: "divergence.pitch_rate_deg_s",
        set: |s, v| s.divergence.pitch_rate_deg_s = v,
        range: limits::DIVERGENCE_PITCH_RATE_DEG_S,
        max: Some(3600.0),
        min: None,
    },
];

#[test]
fn every_spec_number_is_bounded_and_the_error_names_key_value_and_range() {
    let paper = EnvSpec::default();
    let check = |key: &str, set: Set, range: Interval, value: f64, inside: bool| {
        let mut spec = paper.clone();
        set(&mut spec, value);
        match (spec.validate(), inside) {
            (Ok(()), true) => {}
            (
                Err(SpecError::OutOfRange {
                    key: k,
                    value: v,
                    range: r,
                }),
                false,
            ) => {
                assert_eq!((k, r), (key, range), "{key} = {value}");
                assert_eq!(v.to_bits(), value.to_bits(), "{key}");
                let message = spec.validate().unwrap_err().to_string();
                assert!(
                    names(&message, key) && message.ends_with(&format!("must be in {range}")),
                    "{message}"
                );
            }
            (got, _) => panic!("{key} = {value}: {got:?}, expected inside = {inside}"),
        }
    };
    for &Bounded {
        key,
        set,
        range,
        max,
        min,
    } in BOUNDS
    {
        // Each end: the value on it (or just inside an open end) passes, the next
        // float beyond it fails.
        let integer = matches!(key, "substeps" | "action_repeat");
        let (hi_in, hi_out) = match max {
            Some(m) if integer => (m, m + 1.0),
            Some(m) => (m, m.next_up()),
            None => (range.max.next_down(), range.max),
        };
        check(key, set, range, hi_in, true);
        check(key, set, range, hi_out, false);
        if let Some(m) = min {
            check(key, set, range, m, true);
            check(key, set, range, m - 1.0, false);
        } else {
            check(key, set, range, range.min, false);
        }
        if !integer {
            check(key, set, range, f64::NAN, false);
        }
    }
    assert_eq!(limits::ELEVATOR_LIMIT_DEG, Interval::open(0.0, 90.0));
}

#[test]
fn an_episode_has_at_most_ten_million_control_intervals() {
    let mut spec = EnvSpec {
        dt_s: 1e-4,
        horizon_s: 1000.0,
        ..EnvSpec::default()
    };
    spec.validate().unwrap();
    assert_eq!(spec.max_episode_steps(), limits::MAX_EPISODE_STEPS);
    spec.horizon_s = 1000.0001;
    let e = spec.validate().unwrap_err();
    assert!(matches!(e, SpecError::TooManySteps { .. }), "{e:?}");
    assert_eq!(
        e.to_string(),
        "horizon_s = 1000.0001: 10000001 control intervals of dt_s = 0.0001, more than \
         the 10000000 allowed"
    );
    // However small the interval: no overflow into a wrapped count.
    spec.dt_s = 1e-300;
    assert!(matches!(
        spec.validate(),
        Err(SpecError::TooManySteps { .. })
    ));
}

/// The messages the Python tests (tests/test_env.py) read: the Python side shows
/// `str(err)` of these.
#[test]
fn the_messages_python_users_read() {
    let paper = EnvSpec::default();
    for (overrides, expected) in [
        (r#"{"dt_s": -0.01}"#, "dt_s = -0.01"),
        (r#"{"dt_s": 1.0, "horizon_s": 0.5}"#, "horizon_s = 0.5"),
        (r#"{"elevator_limit_deg": 95.0}"#, "elevator_limit_deg = 95"),
        (r#"{"substeps": 0}"#, "substeps = 0"),
        (
            r#"{"actuator": {"kind": "lag", "tau_s": -1.0}}"#,
            "actuator.tau_s = -1",
        ),
        (
            r#"{"initial_state": {"alpha_deg": [10.0, 70.0]}}"#,
            "initial_state.alpha_deg",
        ),
        (r#"{"model": "linear"}"#, "linear"),
        (r#"{"actuator": {"kind": "hydraulic"}}"#, "hydraulic"),
    ] {
        let e = paper
            .with_overrides_json(overrides)
            .unwrap_err()
            .to_string();
        assert!(e.contains(expected), "{overrides}: {e}");
    }
}

/// Why `dt_s` stops at 0.1 s: the 3rd-order law still recovers the aircraft from a
/// small and a 25 deg upset there, and a step from anywhere inside the widest
/// divergence bounds, with any elevator, stays finite.
#[test]
fn at_the_largest_dt_the_plant_still_flies() {
    use f8_plant::{run_from_alpha, GarrardJordan, PlantState};
    let law = GarrardJordan::third_order();
    // The drawn plants' own recovery is the robust envelope's business.
    for spec in EnvSpec::builtin_all()
        .into_iter()
        .filter(|s| !s.is_stochastic())
    {
        let spec = EnvSpec {
            dt_s: limits::DT_S.max,
            ..spec
        };
        spec.validate().unwrap();
        for alpha0_deg in [1.0, 25.0] {
            let m = run_from_alpha(&spec, &law, alpha0_deg);
            assert!(m.recovered, "{} from {alpha0_deg} deg: {m:?}", spec.id);
        }
        let mut plant = spec.plant();
        plant.elevator.limit_rad = limits::ELEVATOR_LIMIT_DEG.max.to_radians();
        let (a, t, q) = (
            limits::DIVERGENCE_ANGLE_DEG.max.to_radians(),
            limits::DIVERGENCE_ANGLE_DEG.max.to_radians(),
            limits::DIVERGENCE_PITCH_RATE_DEG_S.max.to_radians(),
        );
        for sa in [-1.0, -0.5, 0.0, 0.5, 1.0] {
            for st in [-1.0, 0.0, 1.0] {
                for sq in [-1.0, -0.3, 0.0, 0.3, 1.0] {
                    for su in [-1.0, 0.0, 1.0] {
                        let x = PlantState::new(sa * a, st * t, sq * q, 0.0);
                        let out = plant.step(&x, su * plant.elevator.limit_rad);
                        assert!(
                            out.state.iter().all(|v| v.is_finite()) && out.cost.is_finite(),
                            "{}: {x} -> {}",
                            spec.id,
                            out.state
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn action_repeat_defaults_to_one_and_the_horizon_holds_a_decision() {
    for spec in EnvSpec::builtin_all() {
        assert_eq!(spec.action_repeat, 1, "{}", spec.id);
        assert_eq!(spec.decision_interval_s(), spec.dt_s);
    }
    let s = EnvSpec::from_toml_str(&PAPER.replacen(
        "substeps = 1",
        "substeps = 1\naction_repeat = 4",
        1,
    ))
    .unwrap();
    assert_eq!(s.action_repeat, 4);
    assert_eq!(s.decision_interval_s(), 0.04);
    // It does not change the control interval or the episode's count of them.
    assert_eq!((s.dt_s, s.max_episode_steps()), (0.01, 3000));
    assert_eq!(EnvSpec::from_toml_str(&s.to_toml_string()).unwrap(), s);
    let o = EnvSpec::default()
        .with_overrides_json(r#"{"action_repeat": 10}"#)
        .unwrap();
    assert_eq!(o.decision_interval_s(), 0.1);

    let one_decision = EnvSpec {
        action_repeat: 100,
        horizon_s: 1.0,
        ..EnvSpec::default()
    };
    one_decision.validate().unwrap();
    let e = EnvSpec {
        horizon_s: 0.99,
        ..one_decision
    }
    .validate()
    .unwrap_err();
    assert!(
        matches!(
            e,
            SpecError::HorizonTooShort {
                action_repeat: 100,
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "horizon_s = 0.99: shorter than one decision (action_repeat * dt_s = 100 * 0.01 = 1 s)"
    );
    for (overrides, message) in [
        (
            r#"{"action_repeat": 0}"#,
            "action_repeat = 0: must be in [1, 1000]",
        ),
        (r#"{"action_repeat": -1}"#, "action_repeat"),
        (r#"{"action_repeat": 1.5}"#, "action_repeat"),
    ] {
        let e = EnvSpec::default()
            .with_overrides_json(overrides)
            .unwrap_err()
            .to_string();
        assert!(e.contains(message), "{overrides}: {e}");
    }
}

#[test]
fn a_range_with_more_or_fewer_than_two_numbers_is_an_error_not_truncated() {
    let base = EnvSpec::default().to_toml_string();
    for bad in ["[10.0, 20.0, 30.0]", "[10.0]", "[]"] {
        let text = base.replacen("alpha_deg = [10.0, 35.0]", &format!("alpha_deg = {bad}"), 1);
        assert_ne!(text, base, "the spec's text has the range");
        let err = EnvSpec::from_toml_str(&text).unwrap_err().to_string();
        assert!(
            err.contains("alpha_deg") && err.contains("[low, high] pair"),
            "{err}"
        );
    }
}
