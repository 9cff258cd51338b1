//! The `f8-protocol` binary: its table, its JSON and its errors.

use std::process::{Command, Output};

fn f8_protocol(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_f8-protocol"))
        .args(args)
        .output()
        .expect("f8-protocol runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn json_is_valid_and_holds_the_table() {
    let o = f8_protocol(&["--json", "--alpha0-deg", "20,30"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("valid JSON");
    assert_eq!(v["env"], "F8Stall-v0");
    let rows = v["rows"].as_array().unwrap();
    let names: Vec<_> = rows
        .iter()
        .map(|r| r["controller"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["linear", "2nd order", "3rd order"]);
    for r in rows {
        let cells = r["cells"].as_array().unwrap();
        assert_eq!(cells.len(), 2);
        assert_eq!(cells[0]["alpha0_deg"], 20.0);
        assert_eq!(cells[0]["recovered"], true);
        assert!(cells[0]["recovery_time_s"].as_f64().unwrap() > 0.0);
        assert_eq!(cells[1]["diverged"], true);
        assert!(cells[1]["recovery_time_s"].is_null());
        let envelope = r["envelope"]["alpha0_deg"].as_f64().unwrap();
        assert!((25.5..27.3).contains(&envelope), "{envelope}");
    }
}

#[test]
fn the_default_table_has_the_papers_rows_and_envelopes() {
    let o = f8_protocol(&[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    for alpha0 in ["25.69", "25.99", "27.00", "30.00", "35.00"] {
        assert!(text.contains(&format!("alpha0 = {alpha0} deg")), "{text}");
    }
    for header in [
        "recovered",
        "J",
        "recovery [s]",
        "peak alpha [deg]",
        "altitude loss [m]",
        "peak elevator [deg]",
    ] {
        assert!(text.contains(header), "{header}");
    }
    let envelope_line = |name: &str| {
        let block = text.split("recovery envelope").nth(1).unwrap();
        let line = block
            .lines()
            .find(|l| l.trim_start().starts_with(name))
            .unwrap();
        line.split_whitespace()
            .rev()
            .nth(1)
            .unwrap()
            .parse::<f64>()
            .unwrap()
    };
    assert!((envelope_line("linear") - 25.69).abs() <= 0.1);
    assert!((envelope_line("2nd order") - 25.99).abs() <= 0.1);
    assert!((envelope_line("3rd order") - 27.0).abs() <= 0.15);
    assert!(text.contains("diverged") && text.contains("yes"));
}

#[test]
fn built_in_ids_and_files_are_both_accepted() {
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/../../envs/F8StallLag-v0.toml");
    let by_file = f8_protocol(&["--env", spec, "--json", "--alpha0-deg", "20"]);
    let by_id = f8_protocol(&["--env", "F8StallLag-v0", "--json", "--alpha0-deg", "20"]);
    assert!(
        by_file.status.success() && by_id.status.success(),
        "{}",
        stderr(&by_file)
    );
    assert_eq!(by_file.stdout, by_id.stdout);
    assert!(String::from_utf8_lossy(&by_id.stdout).contains("F8StallLag-v0"));
}

#[test]
fn a_missing_env_file_is_named() {
    let o = f8_protocol(&["--env", "/no/such/spec.toml"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("/no/such/spec.toml") && e.contains("F8Stall-v0"),
        "{e}"
    );
    assert!(o.stdout.is_empty());
}

#[test]
fn a_malformed_env_file_is_named_with_its_key() {
    let dir = tempfile::tempdir().unwrap();
    for (text, key) in [
        ("id = \"x\"\ndt_s = -1.0\n", "dt_s"),
        ("id = \"x\"\nhorizon = 30\n", "horizon"),
        ("id = \"x\"\n[actuator]\nkind = \"lag\"\n", "actuator.tau_s"),
        ("id = \"x\"\ndt_s = [\n", "dt_s"),
    ] {
        let path = dir.path().join("spec.toml");
        std::fs::write(&path, text).unwrap();
        let o = f8_protocol(&["--env", path.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{text}");
        let e = stderr(&o);
        assert!(e.contains("spec.toml") && e.contains(key), "{text:?}: {e}");
    }
}

#[test]
fn bad_alpha0_is_rejected_with_its_value() {
    for (arg, shown) in [
        ("-5", "-5"),
        ("95", "95"),
        ("60", "60"),
        ("nan", "NaN"),
        ("inf", "inf"),
        ("abc", "abc"),
        ("20,,30", ""),
    ] {
        let o = f8_protocol(&["--alpha0-deg", arg]);
        assert_eq!(o.status.code(), Some(2), "{arg}");
        let e = stderr(&o);
        assert!(e.contains("alpha0") && e.contains(shown), "{arg}: {e}");
        assert!(o.stdout.is_empty());
    }
}

#[test]
fn unknown_flags_are_refused() {
    let o = f8_protocol(&["--jsn"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--jsn"));
}
