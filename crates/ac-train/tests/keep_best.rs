//! `dhp.keep = "best"`: the finished run returns the networks of the cycle with the
//! highest progress envelope (the later on a tie), the training itself is the same as
//! with the default, a resumed run ends where an uninterrupted one does, and files
//! whose record of the kept cycle does not fit are refused by name.

mod common;

use ac_train::config::Keep;
use ac_train::{FormatError, PolicyFile, TrainConfig, Trainer};
use common::small_config;
use f8_plant::EnvSpec;

fn keep_best() -> TrainConfig {
    let mut c = small_config();
    c.dhp.cycles = 5;
    c.dhp.keep = Keep::Best;
    c
}

/// The networks after every cycle of the default (`keep = "last"`) run.
fn every_cycle(spec: &EnvSpec, seed: u64) -> (Trainer, Vec<PolicyFile>) {
    let mut config = keep_best();
    config.dhp.keep = Keep::Last;
    let mut t = Trainer::new(spec, &config, seed).unwrap();
    let mut files = vec![];
    while !t.is_complete() {
        t.run_cycle();
        files.push(t.to_file());
    }
    (t, files)
}

#[test]
fn the_best_cycle_is_returned_and_the_training_is_unchanged() {
    // Per case: an earlier cycle than the last kept, a tie at the top.
    let mut exercised = vec![];
    for (id, seed) in [
        ("F8Stall-v0", 3),
        ("F8StallFull-v0", 5),
        ("F8StallLag-v0", 3),
    ] {
        let spec = EnvSpec::builtin(id).unwrap();
        let (last, files) = every_cycle(&spec, seed);
        let mut t = Trainer::new(&spec, &keep_best(), seed).unwrap();
        t.train(|_, _| {});
        // Keeping is selection only: the same cycles, residuals and envelopes.
        assert_eq!(t.training.history, last.training.history, "{id}");
        let envelopes: Vec<f64> = files
            .iter()
            .map(|f| f.training.history.last().unwrap().envelope_deg.unwrap())
            .collect();
        let top = envelopes.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let cycle = 1 + envelopes.iter().rposition(|&e| e == top).unwrap();
        let best = t.training.best.as_ref().unwrap();
        let tied = envelopes.iter().filter(|&&e| e == top).count() > 1;
        exercised.push((cycle < envelopes.len(), tied));
        assert_eq!(
            (best.cycle, best.envelope_deg),
            (cycle, top),
            "{id} {envelopes:?}"
        );
        assert!(
            best.networks.is_none(),
            "{id}: the file's own are the kept ones"
        );
        let kept = &files[cycle - 1];
        assert_eq!((&t.action, &t.critic), (&kept.action, &kept.critic), "{id}");
        // Its file parses back to the same bits.
        let text = t.to_file().to_json();
        assert_eq!(PolicyFile::from_json(&text).unwrap().to_json(), text);
    }
    assert!(
        exercised.iter().any(|e| e.0) && exercised.iter().any(|e| e.1),
        "these seeds should keep an earlier cycle and break a tie: {exercised:?}"
    );
}

#[test]
fn the_default_writes_neither_the_key_nor_the_record() {
    let text = common::trained(&EnvSpec::default(), 3).to_json();
    assert!(
        !text.contains("\"keep\""),
        "the default's file keeps its bytes"
    );
    assert!(!text.contains("\"best\""));
    let mut t = Trainer::new(&EnvSpec::default(), &keep_best(), 3).unwrap();
    t.run_cycle();
    let text = t.to_file().to_json();
    assert!(text.contains("\"keep\": \"best\""), "{}", &text[..200]);
    assert!(
        text.contains("\"networks\""),
        "a checkpoint carries the kept networks"
    );
}

#[test]
fn a_resumed_run_ends_where_an_uninterrupted_one_does() {
    let spec = EnvSpec::builtin("F8StallFull-v0").unwrap();
    let mut full = Trainer::new(&spec, &keep_best(), 5).unwrap();
    full.train(|_, _| {});
    let want = full.to_file().to_json();
    for stop_after in [1, 3] {
        let resumed = common::resumed_after(&spec, &keep_best(), 5, stop_after);
        assert_eq!(resumed, want, "stopped after {stop_after}");
    }
}

#[test]
fn a_record_that_does_not_fit_is_named() {
    let spec = EnvSpec::default();
    let mut t = Trainer::new(&spec, &keep_best(), 3).unwrap();
    t.run_cycle();
    t.run_cycle();
    let checkpoint = t.to_file();
    t.train(|_, _| {});
    let finished = t.to_file();
    let refused = |file: &PolicyFile, needle: &str| {
        let e = PolicyFile::from_json(&file.to_json()).unwrap_err();
        assert!(matches!(e, FormatError::Best { .. }), "{e:?}");
        let message = e.to_string();
        assert!(
            message.starts_with("training.best: ") && message.contains(needle),
            "{needle:?} not in {message:?}"
        );
    };
    let mut f = checkpoint.clone();
    f.training.best = None;
    refused(&f, "missing: dhp.keep = \"best\" and 2 cycles done");
    let mut f = checkpoint.clone();
    f.config.dhp.keep = Keep::Last;
    refused(
        &f,
        "present (cycle 2) but dhp.keep = \"last\" with 2 cycles done",
    );
    let mut f = checkpoint.clone();
    f.training.best.as_mut().unwrap().cycle = 3;
    refused(&f, "cycle = 3: not among the 2 cycles done");
    let mut f = checkpoint.clone();
    f.training.best.as_mut().unwrap().cycle = 0;
    refused(&f, "cycle = 0");
    let mut f = checkpoint.clone();
    f.training.best.as_mut().unwrap().envelope_deg += 1.0;
    refused(&f, "envelope_deg = ");
    let mut f = checkpoint.clone();
    f.training.best.as_mut().unwrap().networks = None;
    refused(&f, "no networks in an unfinished file");
    let mut f = checkpoint.clone();
    let kept = f.training.best.as_mut().unwrap().networks.as_mut().unwrap();
    kept.critic = checkpoint.action.clone();
    refused(&f, "networks: critic network sizes");
    let mut f = finished.clone();
    f.training.best.as_mut().unwrap().networks = checkpoint.training.best.unwrap().networks;
    refused(&f, "networks in a complete file");
    // An unknown key inside the record is refused by the part's parser.
    let text = finished.to_json();
    let with_extra = text.replace("\"best\": {", "\"best\": {\n      \"extra\": 1,");
    assert_ne!(with_extra, text);
    let e = PolicyFile::from_json(&with_extra).unwrap_err().to_string();
    assert!(e.contains("unknown field `extra`"), "{e}");
}
