//! The `ac-train` binary: resume, the files of a run, exit statuses, a full disk.

mod common;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use ac_train::store::RunLock;
use ac_train::{PolicyFile, Run, RunError, Trainer};
use common::{filling_disk, names_in, small_config, trained, ENOSPC};
use f8_plant::EnvSpec;

fn ac_train(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ac-train"))
        .args(args)
        .output()
        .unwrap()
}

fn succeeds(args: &[&str]) -> Output {
    let out = ac_train(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The standard error of a run that must exit with `code`.
fn fails(args: &[&str], code: i32) -> String {
    let out = ac_train(args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(code), "{args:?}: {stderr}");
    stderr
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn simulate_from_20_deg(policy: &Path, csv: &Path) -> Output {
    ac_train(&[
        "simulate",
        "--policy",
        s(policy),
        "--alpha0-deg",
        "20",
        "--csv",
        s(csv),
    ])
}

/// The small configuration as a file, for `--config`.
fn small_config_file(dir: &Path) -> PathBuf {
    let path = dir.join("small.toml");
    std::fs::write(&path, toml::to_string(&small_config()).unwrap()).unwrap();
    path
}

/// `train` on the configuration `cfg`, seed 5.
fn train_small<'a>(cfg: &'a Path, out: &'a Path) -> [&'a str; 7] {
    ["train", "--config", s(cfg), "--seed", "5", "--out", s(out)]
}

/// A checkpoint as an interrupted run leaves it, after `cycles` cycles.
fn checkpoint_after(cycles: usize, seed: u64, path: &Path) {
    let mut t = Trainer::new(&EnvSpec::default(), &small_config(), seed).unwrap();
    for _ in 0..cycles {
        t.run_cycle();
    }
    t.to_file().save(path).unwrap();
}

#[test]
fn the_binary_resumes_a_checkpoint_bit_identically() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = small_config_file(dir.path());
    let full = dir.path().join("full.json");
    succeeds(&train_small(&cfg, &full));
    // Finished: the policy and the lock, no checkpoint.
    assert_eq!(
        names_in(dir.path()),
        ["full.json", "full.json.lock", "small.toml"]
    );
    assert!(PolicyFile::load(&full).unwrap().training.complete);
    let part = dir.path().join("part.json");
    checkpoint_after(1, 5, &dir.path().join("part.json.ckpt"));
    succeeds(&["train", "--resume", "--out", s(&part)]);
    assert_eq!(std::fs::read(&part).unwrap(), std::fs::read(&full).unwrap());
    assert!(!dir.path().join("part.json.ckpt").exists());
    let out = succeeds(&["train", "--resume", "--out", s(&part)]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("already complete"));
    // A resume that contradicts the run is refused, naming the conflict.
    let e = fails(&["train", "--resume", "--seed", "6", "--out", s(&part)], 2);
    assert!(e.contains("--seed 6") && e.contains("seed 5"), "{e}");
    // A fresh run over an interrupted one says what it discards.
    checkpoint_after(1, 5, &dir.path().join("part.json.ckpt"));
    let out = succeeds(&train_small(&cfg, &part));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("discarding the checkpoint"), "{stderr}");
    assert_eq!(std::fs::read(&part).unwrap(), std::fs::read(&full).unwrap());
}

#[test]
fn eval_and_simulate_fly_the_policy() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full.json");
    trained(&EnvSpec::default(), 5).save(&full).unwrap();
    let out = succeeds(&["eval", "--policy", s(&full), "--alpha0-deg", "20", "--json"]);
    let table: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<_> = table["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["controller"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(
        names,
        ["linear", "2nd order", "3rd order", "adaptive critic"]
    );
    let csv = dir.path().join("h.csv");
    let out = simulate_from_20_deg(&full, &csv);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t_s,alpha_deg,theta_deg,pitch_rate_deg_s,elevator_deg,altitude_m,cost"
    );
    let first: Vec<f64> = lines
        .next()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(first[0], 0.0);
    assert!((first[1] - 20.0).abs() < 1e-9);
    assert_eq!(text.lines().count(), 2 + 3000);
}

#[test]
fn an_unfinished_policy_is_flown_only_when_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("p.json.ckpt");
    checkpoint_after(1, 2, &ckpt);
    for cmd in [
        &["eval", "--policy", s(&ckpt), "--alpha0-deg", "20"][..],
        &[
            "simulate",
            "--policy",
            s(&ckpt),
            "--alpha0-deg",
            "20",
            "--csv",
            "-",
        ][..],
    ] {
        let e = fails(cmd, 2);
        assert!(
            e.contains("p.json.ckpt") && e.contains("not complete"),
            "{e}"
        );
    }
    let out = succeeds(&[
        "eval",
        "--policy",
        s(&ckpt),
        "--alpha0-deg",
        "20",
        "--allow-incomplete",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("warning") && stderr.contains("not complete"),
        "{stderr}"
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("adaptive critic"));
}

#[test]
fn exit_statuses_tell_input_write_and_lock_failures_apart() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // 2: a flag or an input file is wrong.
    let bad = d.join("bad.toml");
    std::fs::write(&bad, "[dhp]\ntrace_decay = 1.5\n").unwrap();
    let e = fails(
        &["train", "--config", s(&bad), "--out", s(&d.join("a.json"))],
        2,
    );
    assert!(
        e.contains("bad.toml") && e.contains("dhp.trace_decay = 1.5"),
        "{e}"
    );
    let e = fails(&["eval", "--policy", s(&d.join("none.json"))], 2);
    assert!(e.contains("none.json"), "{e}");
    let e = fails(&["train", "--resume", "--out", s(&d.join("none.json"))], 2);
    assert!(
        e.contains("nothing to resume") && e.contains("none.json.ckpt"),
        "{e}"
    );
    fails(&["train", "--no-such-flag"], 2);
    // Files that never end are read up to a bound, not until memory runs out.
    let a = d.join("a.json");
    for args in [
        &["eval", "--policy", "/dev/zero"][..],
        &["train", "--env", "/dev/zero", "--out", s(&a)][..],
        &["train", "--config", "/dev/zero", "--out", s(&a)][..],
    ] {
        let e = fails(args, 2);
        assert!(e.contains("/dev/zero") && e.contains("larger than"), "{e}");
    }
    // A target that is not a regular file is named and left alone, before training.
    let victim = d.join("victim");
    std::fs::write(&victim, "precious").unwrap();
    let link = d.join("link.json");
    std::os::unix::fs::symlink(&victim, &link).unwrap();
    let e = fails(&["train", "--out", s(&link)], 1);
    assert!(e.contains("link.json exists and is a symbolic link"), "{e}");
    assert_eq!(std::fs::read(&victim).unwrap(), b"precious");
    assert!(!d.join("link.json.ckpt").exists() && !d.join("link.json.lock").exists());
    // 3: another run holds the lock of this --out; it is left alone.
    let out = d.join("locked.json");
    let lock = RunLock::acquire(&d.join("locked.json.lock")).unwrap();
    let e = fails(&["train", "--out", s(&out)], 3);
    assert!(e.contains("locked.json.lock"), "{e}");
    assert!(
        e.contains(&format!("process {}", std::process::id())),
        "{e}"
    );
    assert!(!d.join("locked.json.ckpt").exists());
    drop(lock);
    let e = fails(&["eval", "--policy", "x", "--alpha0-deg", "20"], 2);
    assert!(e.contains("cannot read policy file x"), "{e}");
    // 1: a file cannot be written (here: the CSV's folder is a file; a full disk is
    // the test below).
    std::fs::write(d.join("file"), "").unwrap();
    let full = d.join("full.json");
    trained(&EnvSpec::default(), 5).save(&full).unwrap();
    let csv = d.join("file/h.csv");
    let out = simulate_from_20_deg(&full, &csv);
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{e}");
    assert!(e.contains("cannot write") && e.contains("h.csv"), "{e}");
    let out = simulate_from_20_deg(&full, Path::new("/dev/full"));
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{e}");
    assert!(e.contains("/dev/full exists and is a device"), "{e}");
}

/// A tmpfs of `size` mounted on `dir` (needs root), unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, size: &str) -> Option<Tmpfs> {
        let status = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .stderr(std::process::Stdio::null())
            .status()
            .ok()?;
        status.success().then(|| Tmpfs(dir.to_path_buf()))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// Writes to `path` until the filesystem is full, and checks that it is.
fn fill(path: &Path) {
    let mut f = std::fs::File::create(path).unwrap();
    let chunk = [0u8; 4096];
    loop {
        if let Err(e) = f.write_all(&chunk).and_then(|()| f.sync_all()) {
            assert_eq!(e.raw_os_error(), Some(ENOSPC), "{e}");
            return;
        }
    }
}

#[test]
fn a_full_disk_stops_training_with_status_1_and_the_checkpoint_whole() {
    let dir = tempfile::tempdir().unwrap();
    let disk = dir.path().join("disk");
    std::fs::create_dir(&disk).unwrap();
    let expected = trained(&EnvSpec::default(), 5).to_json();
    let Some(_tmpfs) = Tmpfs::mount(&disk, "64k") else {
        // Not root: the binary cannot be given a small disk, so the run it drives gets
        // a writer that fails as a full disk does.
        eprintln!("no tmpfs (needs root): a writer failing with ENOSPC instead");
        let out = disk.join("p.json");
        let (writer, _) = filling_disk(1);
        checkpoint_after(1, 5, &disk.join("p.json.ckpt"));
        let before = std::fs::read(disk.join("p.json.ckpt")).unwrap();
        let mut run = Run::open(&out).unwrap().with_writer(writer);
        let (_, mut trainer) = run.resume().unwrap();
        let e = run.train(&mut trainer, |_, _| {}).unwrap_err();
        assert!(matches!(e, RunError::Policy(_)), "{e:?}");
        assert!(e.to_string().contains("No space left on device"), "{e}");
        assert_eq!(
            trainer.training.cycles_done, 2,
            "stopped at the failed write"
        );
        assert_eq!(std::fs::read(disk.join("p.json.ckpt")).unwrap(), before);
        drop(run);
        let mut run = Run::open(&out).unwrap();
        let (_, mut trainer) = run.resume().unwrap();
        run.train(&mut trainer, |_, _| {}).unwrap();
        assert_eq!(std::fs::read_to_string(&out).unwrap(), expected);
        return;
    };
    let out = disk.join("p.json");
    let ckpt = disk.join("p.json.ckpt");
    checkpoint_after(1, 5, &ckpt);
    let before = std::fs::read(&ckpt).unwrap();
    fill(&disk.join("filler"));
    let e = fails(&["train", "--resume", "--out", s(&out)], 1);
    assert!(
        e.contains("No space left on device") && e.contains("p.json.ckpt"),
        "{e}"
    );
    assert!(!e.contains("cycles, last action residual"), "{e}");
    // The checkpoint before the failure is whole; no policy, no temporary file.
    assert_eq!(std::fs::read(&ckpt).unwrap(), before);
    assert_eq!(names_in(&disk), ["filler", "p.json.ckpt", "p.json.lock"]);
    // Space again: the resumed run ends bit for bit where an uninterrupted one does.
    std::fs::remove_file(disk.join("filler")).unwrap();
    succeeds(&["train", "--resume", "--out", s(&out)]);
    assert_eq!(std::fs::read_to_string(&out).unwrap(), expected);
    assert_eq!(names_in(&disk), ["p.json", "p.json.lock"]);
}

#[test]
fn initial_states_are_bounded_by_the_policy_spec() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full.json");
    trained(&EnvSpec::default(), 5).save(&full).unwrap();
    let csv = dir.path().join("h.csv");
    // F8Stall-v0 diverges at |alpha| 60 deg, |theta| 90 deg, |q| 200 deg/s.
    let e = fails(&["eval", "--policy", s(&full), "--alpha0-deg", "70"], 2);
    assert!(e.contains("--alpha0-deg 70: must be in [0, 60)"), "{e}");
    for (flag, value, bound) in [
        ("--alpha0-deg", "-61", "60"),
        ("--theta0-deg", "95", "90"),
        ("--q0-deg-s", "250", "200"),
        ("--pitch-rate0-deg-s", "NaN", "200"),
    ] {
        let given = format!("{flag}={value}");
        let mut args = vec!["simulate", "--policy", s(&full), "--csv", s(&csv), &given];
        if flag != "--alpha0-deg" {
            args.extend(["--alpha0-deg", "20"]);
        }
        let e = fails(&args, 2);
        assert!(e.contains(&format!("magnitude below {bound}")), "{e}");
    }
    // q0 = 150 deg/s is inside the bound: flown (it departs, and says so).
    let out = succeeds(&[
        "simulate",
        "--policy",
        s(&full),
        "--alpha0-deg",
        "20",
        "--q0-deg-s",
        "150",
        "--csv",
        s(&csv),
    ]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("recovered"));
}

#[test]
fn a_full_or_closed_stdout_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full.json");
    trained(&EnvSpec::default(), 5).save(&full).unwrap();
    let csv = dir.path().join("h.csv");
    for args in [
        &["eval", "--policy", s(&full), "--alpha0-deg", "20"][..],
        &["eval", "--policy", s(&full), "--alpha0-deg", "20", "--json"][..],
        &[
            "simulate",
            "--policy",
            s(&full),
            "--alpha0-deg",
            "20",
            "--csv",
            s(&csv),
        ][..],
        &["train", "--resume", "--out", s(&full)][..],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_ac-train"))
            .args(args)
            .stdout(std::fs::File::create("/dev/full").unwrap())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(
            stderr.contains("cannot write to standard output"),
            "{stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    // A closed pipe (`ac-train eval | head -0`): the reader is gone before the table.
    let mut child = Command::new(env!("CARGO_BIN_EXE_ac-train"))
        .args(["eval", "--policy", s(&full), "--alpha0-deg", "20"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("Broken pipe"), "{stderr}");
}

#[test]
fn every_flag_is_described_in_help() {
    for cmd in ["train", "eval", "simulate"] {
        let out = succeeds(&[cmd, "--help"]);
        let help = String::from_utf8_lossy(&out.stdout);
        // clap puts a description after its flag on the same line, or (when any is
        // long) on the next, indented; a flag without one has neither.
        let lines: Vec<&str> = help.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            if !line.trim_start().starts_with('-') {
                continue;
            }
            let same_line = line.trim().split("  ").filter(|p| !p.is_empty()).count() >= 2;
            let next_line = lines
                .get(i + 1)
                .is_some_and(|n| !n.trim().is_empty() && !n.trim_start().starts_with('-'));
            assert!(
                same_line || next_line,
                "{cmd} --help: {line:?} has no description"
            );
        }
    }
}

#[test]
fn a_killed_plain_train_leaves_the_previous_policy_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p.json");
    trained(&EnvSpec::default(), 5).save(&out).unwrap();
    let before = std::fs::read(&out).unwrap();
    // Long enough not to finish before the last kill (no early convergence).
    let mut config = small_config();
    config.dhp.cycles = 200;
    config.dhp.action_tolerance_deg = 1e-12;
    config.dhp.critic_tolerance = 1e-12;
    let cfg = dir.path().join("long.toml");
    std::fs::write(&cfg, toml::to_string(&config).unwrap()).unwrap();
    // Kills during pre-training, at its first checkpoint and during the cycles.
    for delay_ms in [20, 150, 400, 900, 1600, 2500] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_ac-train"))
            .args([
                "train",
                "--config",
                s(&cfg),
                "--seed",
                "6",
                "--out",
                s(&out),
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        assert_eq!(
            std::fs::read(&out).unwrap(),
            before,
            "killed after {delay_ms} ms"
        );
    }
    // What the kills left is a checkpoint at most; the next run clears any temporary.
    drop(Run::open(&out).unwrap());
    let left = names_in(dir.path());
    assert!(
        left.iter()
            .all(|n| ["long.toml", "p.json", "p.json.ckpt", "p.json.lock"].contains(&n.as_str())),
        "{left:?}"
    );
}
