//! The three parsers a user's file reaches, fed random bytes and mutated valid files:
//! the policy file (`PolicyFile::from_json`), the training config
//! (`TrainConfig::from_toml_str`) and the env spec (`EnvSpec::from_toml_str`). None may
//! panic; a rejection is a message of bounded length; an accepted file is consistent
//! (it round-trips, and a policy flies within its limit).
//!
//! A stable-toolchain stand-in for `cargo fuzz`: `AC_TRAIN_FUZZ_CASES` sets the inputs
//! per strategy (256 by default, as `cargo test` runs it; `make fuzz` runs a long
//! campaign). Each test prints how many inputs it fed.

mod common;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{Config, TestRunner};

use ac_train::{FormatError, Policy, PolicyFile, TrainConfig, Trainer};
use f8_plant::{Controller, EnvSpec, PlantState};

fn cases() -> u32 {
    std::env::var("AC_TRAIN_FUZZ_CASES").map_or(256, |v| {
        v.parse()
            .unwrap_or_else(|_| panic!("AC_TRAIN_FUZZ_CASES = {v:?}: not a whole number"))
    })
}

/// A rejection longer than this would repeat the input rather than name the problem.
const MAX_MESSAGE_CHARS: usize = 2000;

/// Values that sit on the edges of what the parsers accept, as JSON and TOML text.
const EDGE_TOKENS: &[&str] = &[
    "0",
    "-0",
    "-0.0",
    "-1",
    "1e309",
    "-1e309",
    "1e-320",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "18446744073709551615",
    "18446744073709551616",
    "9223372036854775808",
    "4294967296",
    "1.5",
    "3",
    "\"\"",
    "\"x\"",
    "null",
    "true",
    "[]",
    "[0, 4]",
    "[1, 2, 3]",
    "{}",
    "1979-05-27T07:32:00Z",
    "\"levenberg-marquardt\"",
    "\"adam\"",
    "\"F8StallLag-v0\"",
];

#[derive(Debug, Clone)]
enum Mutation {
    /// XOR one byte.
    Flip(Index, u8),
    Insert(Index, Vec<u8>),
    Delete(Index, usize),
    Truncate(Index),
    /// A copy of a range inserted elsewhere.
    Duplicate(Index, usize, Index),
    /// Up to `usize` bytes at a place replaced by an edge value.
    Token(Index, usize, Index),
    /// The value of one line (after `": "` or `" = "`, or the whole line: an array
    /// element) replaced by an edge value: past the syntax, into the checks.
    Value(Index, Index),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        1 => (any::<Index>(), 1..=255u8).prop_map(|(i, x)| Mutation::Flip(i, x)),
        1 => (
            any::<Index>(),
            proptest::collection::vec(any::<u8>(), 1..16)
        )
            .prop_map(|(i, b)| Mutation::Insert(i, b)),
        1 => (any::<Index>(), 1..64usize).prop_map(|(i, n)| Mutation::Delete(i, n)),
        1 => any::<Index>().prop_map(Mutation::Truncate),
        1 => (any::<Index>(), 1..256usize, any::<Index>())
            .prop_map(|(i, n, j)| Mutation::Duplicate(i, n, j)),
        1 => (any::<Index>(), 0..24usize, any::<Index>())
            .prop_map(|(i, n, t)| Mutation::Token(i, n, t)),
        4 => (any::<Index>(), any::<Index>()).prop_map(|(l, t)| Mutation::Value(l, t)),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    let at = |i: &Index, len: usize| if len == 0 { 0 } else { i.index(len + 1) };
    match m {
        Mutation::Flip(i, x) => {
            if !bytes.is_empty() {
                let k = i.index(bytes.len());
                bytes[k] ^= x;
            }
        }
        Mutation::Insert(i, b) => {
            let k = at(i, bytes.len());
            bytes.splice(k..k, b.iter().copied());
        }
        Mutation::Delete(i, n) => {
            let k = at(i, bytes.len()).min(bytes.len());
            let end = (k + n).min(bytes.len());
            bytes.drain(k..end);
        }
        Mutation::Truncate(i) => {
            let k = at(i, bytes.len()).min(bytes.len());
            bytes.truncate(k);
        }
        Mutation::Duplicate(i, n, j) => {
            let k = at(i, bytes.len()).min(bytes.len());
            let copy = bytes[k..(k + n).min(bytes.len())].to_vec();
            let to = at(j, bytes.len()).min(bytes.len());
            bytes.splice(to..to, copy);
        }
        Mutation::Token(i, n, t) => {
            let k = at(i, bytes.len()).min(bytes.len());
            let end = (k + n).min(bytes.len());
            let token = EDGE_TOKENS[t.index(EDGE_TOKENS.len())];
            bytes.splice(k..end, token.bytes());
        }
        Mutation::Value(l, t) => {
            let text = String::from_utf8_lossy(bytes).into_owned();
            let lines: Vec<&str> = text.split_inclusive('\n').collect();
            if lines.is_empty() {
                return;
            }
            let k = l.index(lines.len());
            let line = lines[k];
            let body = line.trim_end_matches(['\n', '\r', ',']);
            let start = [": ", " = "]
                .iter()
                .find_map(|sep| body.find(sep).map(|p| p + sep.len()))
                .unwrap_or(body.len() - body.trim_start().len());
            let token = EDGE_TOKENS[t.index(EDGE_TOKENS.len())];
            let new_line = format!("{}{token}{}", &line[..start], &line[body.len()..]);
            let mut out = lines[..k].concat();
            out.push_str(&new_line);
            out.push_str(&lines[k + 1..].concat());
            *bytes = out.into_bytes();
        }
    }
}

/// Random bytes, random text, or a valid seed file with a few mutations.
fn input(seeds: &'static [String]) -> impl Strategy<Value = String> {
    let mutated = (any::<Index>(), proptest::collection::vec(mutation(), 1..5)).prop_map(
        move |(seed, ms)| {
            let mut bytes = seeds[seed.index(seeds.len())].clone().into_bytes();
            for m in &ms {
                apply(&mut bytes, m);
            }
            String::from_utf8_lossy(&bytes).into_owned()
        },
    );
    prop_oneof![
        1 => proptest::collection::vec(any::<u8>(), 0..2048)
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
        1 => "\\PC{0,512}",
        6 => mutated,
    ]
}

/// Feeds `check` (true: the input was accepted) the inputs of `strategy`, and says how
/// many it fed and how many were accepted.
fn campaign(name: &str, strategy: impl Strategy<Value = String>, check: impl Fn(&str) -> bool) {
    let fed = AtomicUsize::new(0);
    let accepted = AtomicUsize::new(0);
    let mut runner = TestRunner::new(Config {
        cases: cases(),
        failure_persistence: None,
        ..Config::default()
    });
    let result = runner.run(&strategy, |text| {
        fed.fetch_add(1, Ordering::Relaxed);
        if check(&text) {
            accepted.fetch_add(1, Ordering::Relaxed);
        }
        Ok(())
    });
    eprintln!(
        "fuzz {name}: {} inputs (shrinking included), {} accepted",
        fed.load(Ordering::Relaxed),
        accepted.load(Ordering::Relaxed)
    );
    if let Err(e) = result {
        panic!("fuzz {name}: {e}");
    }
}

/// A rejection says something, and (`bounded`) names the problem without repeating the
/// input.
fn check_message(message: &str, bounded: bool) {
    assert!(!message.is_empty());
    let chars = message.chars().count();
    assert!(
        !bounded || chars <= MAX_MESSAGE_CHARS,
        "{chars} chars: {message:.300}"
    );
}

fn policy_seeds() -> &'static [String] {
    static SEEDS: OnceLock<Vec<String>> = OnceLock::new();
    SEEDS.get_or_init(|| {
        // A pre-trained file and one with a cycle of history; the lag spec's 4-input
        // networks beside the 3-input ones.
        let mut config = common::small_config();
        config.sampling.trajectories = 4;
        let mut t = Trainer::new(&EnvSpec::default(), &config, 1).unwrap();
        let fresh = t.to_file().to_json();
        t.run_cycle();
        let cycled = t.to_file().to_json();
        let lag = EnvSpec::builtin("F8StallLag-v0").unwrap();
        let lagged = Trainer::new(&lag, &config, 2).unwrap().to_file().to_json();
        vec![fresh, cycled, lagged]
    })
}

fn check_policy(text: &str) -> bool {
    match PolicyFile::from_json(text) {
        Err(e) => {
            // The spec's messages are f8-plant's to bound.
            let bounded = !matches!(e, FormatError::Spec(_));
            check_message(&e.to_string(), bounded);
            false
        }
        Ok(file) => {
            let again =
                PolicyFile::from_json(&file.to_json()).expect("an accepted file round-trips");
            assert_eq!(again, file);
            let policy = Policy::from_file(file).expect("an accepted file is consistent");
            let limit = policy.spec().elevator_limit_deg.to_radians();
            for x in [
                PlantState::zeros(),
                PlantState::new(0.6, -0.2, 0.5, 0.1),
                PlantState::new(-3.0, 3.0, -9.0, -0.4),
            ] {
                let u = policy.command(&x);
                assert!(u.is_nan() || u.abs() <= limit, "u = {u} beyond {limit}");
            }
            true
        }
    }
}

fn config_seeds() -> &'static [String] {
    static SEEDS: OnceLock<Vec<String>> = OnceLock::new();
    SEEDS.get_or_init(|| {
        vec![
            include_str!("../../../configs/ac-train.toml").to_string(),
            include_str!("../../../tests/data/ac-tiny.toml").to_string(),
            toml::to_string(&common::small_config()).unwrap(),
        ]
    })
}

fn check_config(text: &str) -> bool {
    match TrainConfig::from_toml_str(text) {
        Err(e) => {
            check_message(&e.to_string(), true);
            false
        }
        Ok(config) => {
            config.validate().expect("an accepted config is valid");
            let again = TrainConfig::from_toml_str(&toml::to_string(&config).unwrap())
                .expect("an accepted config round-trips");
            assert_eq!(again, config);
            true
        }
    }
}

fn spec_seeds() -> &'static [String] {
    static SEEDS: OnceLock<Vec<String>> = OnceLock::new();
    SEEDS.get_or_init(|| {
        vec![
            include_str!("../../../envs/F8Stall-v0.toml").to_string(),
            include_str!("../../../envs/F8StallFull-v0.toml").to_string(),
            include_str!("../../../envs/F8StallLag-v0.toml").to_string(),
        ]
    })
}

fn check_spec(text: &str) -> bool {
    match EnvSpec::from_toml_str(text) {
        Err(e) => {
            check_message(&e.to_string(), false);
            false
        }
        Ok(spec) => {
            spec.validate().expect("an accepted spec is valid");
            true
        }
    }
}

#[test]
fn the_seeds_are_accepted() {
    // Else the mutations would start from rejected files and test little.
    for s in policy_seeds() {
        PolicyFile::from_json(s).unwrap();
    }
    for s in config_seeds() {
        TrainConfig::from_toml_str(s).unwrap();
    }
    for s in spec_seeds() {
        EnvSpec::from_toml_str(s).unwrap();
    }
}

#[test]
fn fuzz_the_policy_parser() {
    campaign("policy", input(policy_seeds()), check_policy);
}

#[test]
fn fuzz_the_config_parser() {
    campaign("config", input(config_seeds()), check_config);
}

#[test]
fn fuzz_the_spec_parser() {
    campaign("spec", input(spec_seeds()), check_spec);
}
