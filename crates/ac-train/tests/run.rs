//! A training run on disk: the checkpoint beside the policy, the policy only when
//! complete, the lock, and a write that fails (a full disk) stopping the run at once
//! with nothing lost.

mod common;

use ac_train::store::LockError;
use ac_train::{PolicyError, PolicyFile, Run, RunError};
use common::{filling_disk, names_in, small_config, trained, ENOSPC};
use f8_plant::EnvSpec;

#[test]
fn the_checkpoint_sits_beside_the_policy_until_the_policy_is_complete() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("runs/ac/p.json");
    let mut run = Run::open(&out).unwrap();
    let files = run.files().clone();
    assert_eq!(files.checkpoint, dir.path().join("runs/ac/p.json.ckpt"));
    assert_eq!(files.lock, dir.path().join("runs/ac/p.json.lock"));
    let mut trainer = run.start(&EnvSpec::default(), &small_config(), 9).unwrap();
    let mut seen = vec![];
    run.train(&mut trainer, |_, r| {
        // The checkpoint on disk is the state before this cycle; no policy file yet.
        let ckpt = PolicyFile::load(&files.checkpoint).unwrap();
        seen.push((r.cycle, ckpt.training.cycles_done, files.policy.exists()));
    })
    .unwrap();
    // Seed 9 runs all three cycles (no early convergence).
    assert_eq!(seen, [(1, 0, false), (2, 1, false), (3, 2, false)]);
    assert_eq!(
        std::fs::read_to_string(&files.policy).unwrap(),
        trained(&EnvSpec::default(), 9).to_json()
    );
    assert_eq!(names_in(out.parent().unwrap()), ["p.json", "p.json.lock"]);
}

#[test]
fn a_failed_write_stops_the_run_at_once_and_a_resume_loses_nothing() {
    let spec = EnvSpec::default();
    let expected = trained(&spec, 9).to_json();
    // Writes: 1 the checkpoint after pre-training, 2 and 3 after cycles 1 and 2, 4 the
    // policy after cycle 3.
    for (fail_from, cycles_on_disk) in [(2, 0), (3, 1), (4, 2)] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("p.json");
        let (writer, calls) = filling_disk(fail_from);
        let mut run = Run::open(&out).unwrap().with_writer(writer);
        let mut trainer = run.start(&spec, &small_config(), 9).unwrap();
        let e = run.train(&mut trainer, |_, _| {}).unwrap_err();
        let target = if fail_from == 4 {
            &run.files().policy
        } else {
            &run.files().checkpoint
        };
        match &e {
            RunError::Policy(PolicyError::Write { path, source }) => {
                assert_eq!(path, target);
                assert_eq!(source.raw_os_error(), Some(ENOSPC));
            }
            other => panic!("expected a write error, got {other:?}"),
        }
        assert!(e.to_string().contains("No space left on device"), "{e}");
        // Stopped at the failing write: not one cycle more.
        assert_eq!(calls.get(), fail_from);
        assert_eq!(trainer.training.cycles_done, fail_from - 1);
        // The last good checkpoint is whole; no policy, no temporary file.
        let ckpt = PolicyFile::load(&run.files().checkpoint).unwrap();
        assert_eq!(ckpt.training.cycles_done, cycles_on_disk);
        assert_eq!(names_in(dir.path()), ["p.json.ckpt", "p.json.lock"]);
        drop(run);

        // Space again: the resumed run ends bit for bit where an uninterrupted one does.
        let mut run = Run::open(&out).unwrap();
        let (_, mut trainer) = run.resume().unwrap();
        run.train(&mut trainer, |_, _| {}).unwrap();
        assert_eq!(
            std::fs::read_to_string(&out).unwrap(),
            expected,
            "fail_from {fail_from}"
        );
        assert_eq!(names_in(dir.path()), ["p.json", "p.json.lock"]);
    }
}

#[test]
fn a_second_run_on_the_same_out_is_refused_while_the_first_holds_the_lock() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p.json");
    let first = Run::open(&out).unwrap();
    match Run::open(&out) {
        Err(RunError::Lock(LockError::Held { path, holder })) => {
            assert_eq!(path, first.files().lock);
            assert_eq!(holder, Some(std::process::id()));
        }
        Err(e) => panic!("expected the lock to be held, got {e:?}"),
        Ok(_) => panic!("expected the lock to be held"),
    }
    // Another --out is another run.
    Run::open(&dir.path().join("q.json")).unwrap();
    drop(first);
    Run::open(&out).unwrap();
}

#[test]
fn resume_takes_the_checkpoint_then_an_old_style_policy_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p.json");
    let run = Run::open(&out).unwrap();
    assert!(matches!(
        run.resume(),
        Err(RunError::NothingToResume { .. })
    ));
    // A build before the checkpoint file kept an unfinished run in the policy file.
    let mut t = ac_train::Trainer::new(&EnvSpec::default(), &small_config(), 4).unwrap();
    t.run_cycle();
    t.to_file().save(&out).unwrap();
    let (from, resumed) = run.resume().unwrap();
    assert_eq!(from, out);
    assert_eq!(resumed.training.cycles_done, 1);
    // The checkpoint wins over the policy file.
    t.run_cycle();
    t.to_file().save(&run.files().checkpoint).unwrap();
    let (from, resumed) = run.resume().unwrap();
    assert_eq!(
        (from, resumed.training.cycles_done),
        (run.files().checkpoint.clone(), 2)
    );
    // A corrupted checkpoint is named, not skipped.
    std::fs::write(&run.files().checkpoint, "{\"schema\": ").unwrap();
    let e = run.resume().err().unwrap();
    assert!(
        matches!(e, RunError::Policy(PolicyError::Invalid { .. })),
        "{e:?}"
    );
    assert!(e.to_string().contains("p.json.ckpt"), "{e}");
}

#[test]
fn stale_temporaries_of_a_killed_run_are_cleared_when_the_next_one_starts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p.json");
    std::fs::write(dir.path().join(".p.json.ckpt.Zq81xA.tmp"), "half").unwrap();
    std::fs::write(dir.path().join(".p.json.Zq81xA.tmp"), "half").unwrap();
    std::fs::write(dir.path().join("other.json"), "{}").unwrap();
    let _run = Run::open(&out).unwrap();
    assert_eq!(names_in(dir.path()), ["other.json", "p.json.lock"]);
}

#[test]
fn a_name_too_long_for_its_checkpoint_is_refused_before_training() {
    let dir = tempfile::tempdir().unwrap();
    let e = Run::open(&dir.path().join("n".repeat(251))).err().unwrap();
    assert!(matches!(e, RunError::NameTooLong { .. }), "{e:?}");
    assert!(e.to_string().contains("at most 250 bytes"), "{e}");
    Run::open(&dir.path().join("n".repeat(250))).unwrap();
}

#[test]
fn an_out_under_a_file_is_named() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("runs"), "").unwrap();
    let e = Run::open(&dir.path().join("runs/ac/p.json")).err().unwrap();
    assert!(e.to_string().contains("runs is a file"), "{e}");
}

#[test]
fn sizes_that_would_not_fit_in_memory_are_refused_before_allocating() {
    let spec = EnvSpec::default();
    let mut config = small_config();
    config.sampling.trajectories = 10_000;
    config.sampling.sample_every_steps = 1;
    config.sampling.rollout_s = 600.0;
    config.sampling.sample_until_s = 600.0;
    let e = ac_train::Trainer::new(&spec, &config, 0).err().unwrap();
    assert!(
        matches!(e, ac_train::TrainError::TooLarge { what, .. } if what.contains("samples")),
        "{e:?}"
    );
    assert!(e.to_string().contains("at most 33554432"), "{e}");
    // 600 s at 10 us: 60 M steps in one trajectory (f8-plant may come to refuse such a
    // step itself, which is as good).
    let mut fine_steps = spec.clone();
    fine_steps.dt_s = 1e-5;
    config.sampling.trajectories = 1;
    config.sampling.sample_every_steps = 100_000;
    let e = ac_train::Trainer::new(&fine_steps, &config, 0)
        .err()
        .unwrap();
    assert!(
        matches!(
            e,
            ac_train::TrainError::TooLarge {
                what: "sampling.rollout_s / dt_s",
                value: 60_000_000,
                ..
            } | ac_train::TrainError::Spec(_)
        ),
        "{e:?}"
    );
}
