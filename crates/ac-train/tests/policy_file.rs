//! Policy files: round trip, same seed same bytes, resume ends where an uninterrupted
//! run does, and every corrupted, truncated or mismatched file is rejected by name.

mod common;

use ac_train::{FormatError, Policy, PolicyError, PolicyFile, Trainer};
use common::{small_config, trained};
use f8_plant::{Controller, EnvSpec, PlantState};

#[test]
fn round_trip_and_same_seed_same_bytes() {
    let spec = EnvSpec::default();
    let a = trained(&spec, 3);
    let text = a.to_json();
    let back = PolicyFile::from_json(&text).unwrap();
    assert_eq!(back, a);
    assert_eq!(
        back.to_json(),
        text,
        "a file parses back to the very bits written"
    );
    assert_eq!(trained(&spec, 3).to_json(), text, "same seed, same bytes");
    assert_ne!(trained(&spec, 4).to_json(), text, "the seed matters");
    // Save and load through the disk: the policy commands what the trainer's does.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.json");
    a.save(&path).unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
    let policy = Policy::load(&path).unwrap();
    assert_eq!(policy.spec(), &spec);
    let x = PlantState::new(0.5, -0.1, -0.3, 0.0);
    let limit = spec.elevator_limit_deg.to_radians();
    assert_eq!(policy.command(&x), policy.preclip(&x).clamp(-limit, limit));
    assert_eq!(
        policy.command(&PlantState::zeros()),
        0.0,
        "trim is the policy's equilibrium"
    );
    // No temporary file is left beside it.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    // Folders that do not exist yet are made.
    let nested = dir.path().join("runs/ac/p.json");
    a.save(&nested).unwrap();
    assert_eq!(std::fs::read_to_string(&nested).unwrap(), text);
}

#[test]
fn resumed_run_ends_where_an_uninterrupted_one_does() {
    let spec = EnvSpec::default();
    let config = small_config();
    let full = trained(&spec, 11);
    for stop_after in [0, 1, 2] {
        // Interrupted: only the checkpoint file survives.
        let resumed = common::resumed_after(&spec, &config, 11, stop_after);
        assert_eq!(resumed, full.to_json(), "resumed after {stop_after} cycles");
    }
}

fn rejected(text: &str, needle: &str) -> FormatError {
    let e = PolicyFile::from_json(text).unwrap_err();
    let message = e.to_string();
    assert!(
        message.contains(needle),
        "expected {needle:?} in {message:?}"
    );
    e
}

#[test]
fn corrupted_truncated_and_mismatched_files_are_rejected_by_name() {
    let good = trained(&EnvSpec::default(), 1);
    let text = good.to_json();
    assert!(matches!(
        rejected(&text[..text.len() / 2], "truncated"),
        FormatError::Json(_)
    ));
    rejected("", "truncated");
    assert!(matches!(
        rejected("[1, 2]", "schema"),
        FormatError::NoSchema
    ));
    rejected(
        &text.replace("\"ac-train/policy\"", "\"something-else\""),
        "something-else",
    );
    assert!(matches!(
        rejected(
            &text.replace("\"schema_version\": 1", "\"schema_version\": 7"),
            "schema_version = 7",
        ),
        FormatError::SchemaVersion { found: 7 }
    ));
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        f(&mut v);
        serde_json::to_string(&v).unwrap()
    };
    rejected(
        &edit(&|v| {
            v["action"]["weights"].as_array_mut().unwrap().pop();
        }),
        "weights for sizes",
    );
    rejected(
        &edit(&|v| v["critic"]["weights"][3] = serde_json::json!("x")),
        "critic",
    );
    rejected(
        &edit(&|v| v["action"]["sizes"] = serde_json::json!([4, 4, 4, 1])),
        "sizes",
    );
    rejected(
        &edit(&|v| v["spec"]["dt_s"] = serde_json::json!(-1.0)),
        "dt_s = -1",
    );
    rejected(
        &edit(&|v| v["config"]["dhp"]["trace_decay"] = serde_json::json!(3.0)),
        "trace_decay = 3",
    );
    assert!(matches!(
        rejected(&edit(&|v| v["extra"] = serde_json::json!(1)), "extra"),
        FormatError::UnknownKey { key } if key == "\"extra\""
    ));
    // A key twice, at the top or deep down, is an error naming it (not the last one
    // silently).
    let seed_line = text.lines().find(|l| l.contains("\"seed\":")).unwrap();
    rejected(
        &text.replacen(seed_line, &format!("{seed_line}\n{seed_line}"), 1),
        "duplicate key \"seed\"",
    );
    rejected(
        &text.replacen(
            "\"cycles_done\":",
            "\"cycles_done\": 0, \"cycles_done\":",
            1,
        ),
        "duplicate key \"cycles_done\"",
    );
    // A fixed-size array takes exactly its size.
    rejected(
        &edit(&|v| v["action"]["sizes"] = serde_json::json!([3, 4, 4, 1, 7])),
        "action: invalid length 5",
    );
    // A value of megabytes is named, not repeated.
    let long = "k".repeat(1 << 20);
    let e = rejected(
        &edit(&|v| v[long.as_str()] = serde_json::json!(1)),
        &"k".repeat(80),
    );
    assert!(e.to_string().len() < 400, "{e}");
    let e = rejected(
        &edit(&|v| v["config"]["action_fit"]["optimizer"] = serde_json::json!(long)),
        "config: unknown variant",
    );
    assert!(e.to_string().len() < 400, "{e}");
    rejected(
        &edit(&|v| v["schema"] = serde_json::json!(long)),
        "not an ac-train policy",
    );
    rejected(
        &edit(&|v| v["training"]["cycles_done"] = serde_json::json!(9)),
        "cycles_done = 9",
    );
    // A policy of the ideal-actuator spec relabelled as the lag spec: 3 inputs for a
    // 4-dimensional state.
    let lag = EnvSpec::builtin("F8StallLag-v0").unwrap();
    rejected(
        &edit(&|v| v["spec"] = serde_json::to_value(&lag).unwrap()),
        "state dimension 4",
    );
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("none.json");
    let e = Policy::load(&missing).unwrap_err();
    assert!(
        matches!(&e, PolicyError::Read { source, .. } if source.kind() == std::io::ErrorKind::NotFound)
    );
    assert!(e.to_string().contains("none.json"), "{e}");
}

#[test]
fn an_unfinished_policy_is_refused_unless_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.json.ckpt");
    let mut t = Trainer::new(&EnvSpec::default(), &small_config(), 1).unwrap();
    t.run_cycle();
    t.to_file().save(&path).unwrap();
    let e = Policy::load(&path).unwrap_err();
    assert!(
        matches!(
            e,
            PolicyError::Incomplete {
                cycles_done: 1,
                cycles: 3,
                ..
            }
        ),
        "{e:?}"
    );
    let message = e.to_string();
    assert!(
        message.contains("p.json.ckpt") && message.contains("1 of at most 3"),
        "{message}"
    );
    let policy = Policy::load_with(&path, true).unwrap();
    assert_eq!(policy.file(), &t.to_file());
    // A finished one loads either way.
    t.train(|_, _| {});
    t.to_file().save(&path).unwrap();
    assert_eq!(Policy::load(&path).unwrap().file(), &t.to_file());
}

#[test]
fn every_builtin_spec_trains_with_the_right_network_sizes() {
    for spec in EnvSpec::builtin_all() {
        let file = trained(&spec, 2);
        let n = spec.plant().state_dim();
        assert_eq!(file.action.sizes, [n, 4, 4, 1], "{}", spec.id);
        assert_eq!(file.critic.sizes, [n, 8, 8, n], "{}", spec.id);
        let policy = Policy::from_file(file).unwrap();
        // |u| never above the limit, however far the state.
        let limit = spec.elevator_limit_deg.to_radians();
        for i in 0..50 {
            let s = i as f64 / 10.0 - 2.5;
            let x = PlantState::new(s, -s, 3.0 * s, 0.3 * s);
            assert!(policy.command(&x).abs() <= limit);
        }
    }
}
