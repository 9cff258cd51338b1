//! The trained policy adapting online (`ac_train::adapt`): deterministic, reset to the
//! trained networks, flown alike alone and in a batch, and on the nominal plant about
//! as good as the frozen policy.

mod common;

use ac_train::{AdaptConfig, AdaptError, AdaptingPolicy, Policy};
use f8_plant::env::{fly_batch_seeded, ControllerPolicy};
use f8_plant::protocol::alpha_state;
use f8_plant::{fly_stateful, Criterion, EnvSpec, StatefulController, StatefulPolicy};

/// The defaults with a lower excitation threshold: the small test policy's flights
/// (to about 25 deg) move less per interval than the deep stalls the default is set for.
fn config() -> AdaptConfig {
    AdaptConfig {
        excitation: 2e-3,
        ..AdaptConfig::default()
    }
}

fn policy() -> Policy {
    let spec = EnvSpec::builtin("F8Stall-v0").unwrap();
    Policy::from_file(common::trained(&spec, 0)).unwrap()
}

#[test]
fn same_seed_same_flight_and_reset_forgets_the_episode() {
    let policy = policy();
    let spec = EnvSpec::builtin("F8StallFault-v0").unwrap();
    let mut online = AdaptingPolicy::new(&policy, config()).unwrap();
    let start = alpha_state(22.0);
    let first = fly_stateful(&spec, &mut online, &start, 7);
    assert!(online.steps() > 0, "the networks never moved");
    assert_ne!(
        online.action_weights(),
        &policy.file().action.weights[..],
        "the action network never moved"
    );
    // Flown again after the first flight changed it: the reset takes it back.
    let second = fly_stateful(&spec, &mut online, &start, 7);
    assert_eq!(first, second);
    online.reset();
    assert_eq!(online.steps(), 0);
    assert_eq!(online.action_weights(), &policy.file().action.weights[..]);
    // Another plant flies otherwise.
    assert_ne!(fly_stateful(&spec, &mut online, &start, 8), first);
    // In a batch with other flights, each of its own: the same flights bit for bit.
    let starts = [alpha_state(18.0), start, start];
    let seeds = [3, 7, 8];
    let mut batch = StatefulPolicy::new(AdaptingPolicy::new(&policy, config()).unwrap());
    let flights = fly_batch_seeded(&spec, &starts, &seeds, &mut batch).unwrap();
    assert_eq!(flights[1], first);
    for (k, f) in flights.iter().enumerate() {
        assert_eq!(*f, fly_stateful(&spec, &mut online, &starts[k], seeds[k]));
    }
}

#[test]
fn without_steps_it_is_the_frozen_policy() {
    let policy = policy();
    let spec = EnvSpec::builtin("F8StallRobust-v0").unwrap();
    let config = AdaptConfig {
        actor_rate: 0.0,
        critic_rate: 0.0,
        ..config()
    };
    let mut online = AdaptingPolicy::new(&policy, config).unwrap();
    let starts = [alpha_state(20.0), alpha_state(30.0)];
    let frozen = fly_batch_seeded(&spec, &starts, &[1, 2], &mut ControllerPolicy(&policy)).unwrap();
    for (k, f) in frozen.iter().enumerate() {
        assert_eq!(
            fly_stateful(&spec, &mut online, &starts[k], k as u64 + 1),
            *f
        );
    }
}

#[test]
fn on_the_nominal_plant_online_is_about_as_good_as_frozen() {
    let policy = policy();
    let spec = EnvSpec::builtin("F8Stall-v0").unwrap();
    let mut online = AdaptingPolicy::new(&policy, config()).unwrap();
    // The small test policy recovers to about 25 deg.
    let mut steps = 0;
    for alpha0 in [15.0, 20.0, 24.0] {
        let start = alpha_state(alpha0);
        let frozen = f8_plant::protocol::fly_one(&spec, &policy, &start);
        let adapted = fly_stateful(&spec, &mut online, &start, 0);
        steps += online.steps();
        assert_eq!(
            Criterion::Practical.met(&adapted.metrics),
            Criterion::Practical.met(&frozen.metrics),
            "{alpha0} deg"
        );
        assert!(
            adapted.metrics.cost <= 1.01 * frozen.metrics.cost,
            "{alpha0} deg: J {} online against {} frozen",
            adapted.metrics.cost,
            frozen.metrics.cost
        );
    }
    assert!(steps > 0, "no adaptation step");
}

#[test]
fn bad_parameters_are_named() {
    let e = AdaptConfig::from_json(r#"{"forgetting": 1.5}"#).unwrap_err();
    assert!(
        matches!(
            e,
            AdaptError::OutOfRange {
                key: "forgetting",
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("1.5"), "{e}");
    let e = AdaptConfig::from_json(r#"{"learning_rate": 0.1}"#).unwrap_err();
    assert!(e.to_string().contains("learning_rate"), "{e}");
    let c = AdaptConfig::from_json(r#"{"actor_rate": 0.0}"#).unwrap();
    assert_eq!(c.actor_rate, 0.0);
    assert_eq!(c.forgetting, AdaptConfig::default().forgetting);
}

mod property {
    use super::*;
    use proptest::prelude::*;
    use std::sync::OnceLock;

    fn shared() -> &'static Policy {
        static POLICY: OnceLock<Policy> = OnceLock::new();
        POLICY.get_or_init(policy)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(12))]
        /// Any start, plant and id: the same flight twice, and the same flight as
        /// flight 1 of a batch beside another.
        #[test]
        fn same_seed_same_flight_anywhere(
            alpha0 in 5.0f64..24.0,
            seed in any::<u64>(),
            robust in any::<bool>(),
        ) {
            let id = if robust { "F8StallRobust-v0" } else { "F8StallFault-v0" };
            let spec = EnvSpec::builtin(id).unwrap();
            let mut online = AdaptingPolicy::new(shared(), config()).unwrap();
            let start = alpha_state(alpha0);
            let alone = fly_stateful(&spec, &mut online, &start, seed);
            prop_assert_eq!(fly_stateful(&spec, &mut online, &start, seed), alone);
            let mut batch = StatefulPolicy::new(AdaptingPolicy::new(shared(), config()).unwrap());
            let starts = [alpha_state(20.0), start];
            let flights = fly_batch_seeded(&spec, &starts, &[seed ^ 1, seed], &mut batch).unwrap();
            prop_assert_eq!(flights[1], alone);
        }
    }
}
