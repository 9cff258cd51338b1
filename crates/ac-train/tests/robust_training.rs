//! Robust training (`ac_train::drawn`): on a spec with `[uncertainty]` each training
//! trajectory flies its own drawn plant, with that plant's sensitivities; a nominal
//! spec trains exactly as before.

mod common;

use ac_train::dhp::{Dynamics, PlantDynamics};
use ac_train::drawn::{nominal_spec, untrained_tables, TrainingPlants};
use ac_train::{PolicyFile, Trainer};
use common::small_config;
use f8_plant::model::Coefficients;
use f8_plant::robust::{RobustRules, World};
use f8_plant::spec::Uncertainty;
use f8_plant::{EnvSpec, PlantState};
use nalgebra::{Matrix4, Vector4};

fn robust() -> EnvSpec {
    EnvSpec::builtin("F8StallRobust-v0").unwrap()
}

/// Train until complete, each cycle on `plants`.
fn train_with(mut t: Trainer, plants: Option<&TrainingPlants>) -> String {
    while !t.is_complete() {
        t.run_cycle_with(plants);
    }
    t.to_file().to_json()
}

fn trained(spec: &EnvSpec, seed: u64) -> String {
    let mut t = Trainer::new(spec, &small_config(), seed).unwrap();
    t.train(|_, _| {});
    t.to_file().to_json()
}

#[test]
fn each_trajectory_draws_its_own_plant_within_the_spec_fractions() {
    let spec = robust();
    let u = spec.uncertainty.unwrap();
    let plants = TrainingPlants::of(&spec, 0).unwrap();
    let cycle = plants.cycle(1, 8);
    let fractions = [
        u.damping,
        u.control,
        u.nonlinear,
        u.nonlinear,
        u.nonlinear,
        u.nonlinear,
        u.static_stability,
        u.damping,
        u.control,
        u.nonlinear,
        u.nonlinear,
        u.control,
        u.control,
        u.control,
        u.control,
        u.control,
        u.control,
    ];
    for (i, c) in cycle.iter().enumerate() {
        assert_ne!(*c, Coefficients::NOMINAL);
        for (j, other) in cycle.iter().enumerate().skip(i + 1) {
            assert_ne!(c, other, "trajectories {i} and {j} fly the same plant");
        }
        let named = c.named();
        for (k, ((name, value), f)) in named.iter().zip(fractions).enumerate() {
            let ratio = value / Coefficients::NOMINAL.named()[k].1;
            assert!((ratio - 1.0).abs() <= f + 1e-12, "{name}: {ratio}");
        }
    }
    // Another cycle, another seed: other plants; the same cycle and seed: the same.
    assert_ne!(plants.cycle(2, 8), cycle);
    assert_ne!(TrainingPlants::of(&spec, 1).unwrap().cycle(1, 8), cycle);
    assert_eq!(plants.cycle(1, 8), cycle);
    // The env's own draw for the same plant seed.
    let rules = RobustRules::new(&spec).unwrap();
    let seeds = plants.seeds(1, 8);
    assert_eq!(rules.draw(seeds[3]).coefficients, cycle[3]);
}

#[test]
fn a_spec_without_uncertainty_draws_nothing() {
    for id in [
        "F8Stall-v0",
        "F8StallFull-v0",
        "F8StallLag-v0",
        "F8StallFault-v0",
    ] {
        assert!(TrainingPlants::of(&EnvSpec::builtin(id).unwrap(), 0).is_none());
    }
    assert_eq!(untrained_tables(&robust()), ["turbulence", "sensor"]);
    assert_eq!(
        untrained_tables(&EnvSpec::builtin("F8StallFault-v0").unwrap()),
        ["fault"]
    );
    let nominal = EnvSpec::builtin("F8Stall-v0").unwrap();
    assert_eq!(nominal_spec(&nominal), nominal);
    assert!(!nominal_spec(&robust()).is_stochastic());
}

#[test]
fn robust_training_trains_on_the_drawn_plants_and_repeats_bit_for_bit() {
    let spec = robust();
    let file = trained(&spec, 5);
    assert_eq!(trained(&spec, 5), file, "same seed, same file");
    assert_ne!(trained(&spec, 6), file);
    // The nominal plant's cycles from the same start give another policy.
    let nominal = train_with(Trainer::new(&spec, &small_config(), 5).unwrap(), None);
    assert_ne!(nominal, file);

    // Interrupted after a cycle and resumed from its file: the same end.
    let mut t = Trainer::new(&spec, &small_config(), 5).unwrap();
    t.run_cycle();
    let checkpoint = t.to_file().to_json();
    let mut resumed = Trainer::from_file(PolicyFile::from_json(&checkpoint).unwrap()).unwrap();
    resumed.train(|_, _| {});
    assert_eq!(resumed.to_file().to_json(), file);
}

#[test]
fn the_pretraining_and_the_progress_envelope_are_the_nominal_plants() {
    // The Robust id is F8Stall-v0 with the tables: its pre-training fits the nominal
    // LQR solution on nominal trajectories, the same networks to the bit.
    let nominal =
        Trainer::new(&EnvSpec::builtin("F8Stall-v0").unwrap(), &small_config(), 2).unwrap();
    let t = Trainer::new(&robust(), &small_config(), 2).unwrap();
    assert_eq!(t.action, nominal.action);
    assert_eq!(t.critic, nominal.critic);
    assert_eq!(t.training.pretrain, nominal.training.pretrain);
    assert!(t.training.pretrain.envelope_deg > 25.0);
}

#[test]
fn nominal_draws_train_exactly_as_the_nominal_plant() {
    // Every fraction zero: every plant drawn is the nominal one, and the drawn path
    // (its own kernels and sensitivities) trains the nominal path's file to the bit.
    let spec = EnvSpec {
        uncertainty: Some(Uncertainty::default()),
        ..EnvSpec::builtin("F8Stall-v0").unwrap()
    };
    let plants = TrainingPlants::of(&spec, 4).unwrap();
    assert!(plants
        .cycle(1, 8)
        .iter()
        .all(|c| *c == Coefficients::NOMINAL));
    let drawn = trained(&spec, 4);
    let nominal = train_with(Trainer::new(&spec, &small_config(), 4).unwrap(), None);
    assert_eq!(drawn, nominal);
}

#[test]
fn the_targets_use_the_drawn_plants_step_and_sensitivities() {
    // Only the uncertainty: the env's drawn plant in still air, seen exactly.
    let spec = EnvSpec {
        turbulence: None,
        sensor: None,
        ..robust()
    };
    let rules = RobustRules::new(&spec).unwrap();
    let plants = TrainingPlants::of(&spec, 0).unwrap();
    let seed = plants.seeds(1, 4)[2];
    let coefficients = plants.cycle(1, 4)[2];
    let nominal = Trainer::new(&spec, &small_config(), 0)
        .unwrap()
        .problem
        .dynamics;
    let dynamics = PlantDynamics {
        coefficients: Some(coefficients),
        ..nominal
    };
    for i in 0..20 {
        let f = i as f64 / 20.0;
        let x = PlantState::new(0.6 * f, 0.2 - 0.4 * f, (4.0 * f).sin(), 0.0);
        let u = 0.3 * (7.0 * f).cos();
        let t = dynamics.transition(&x, u);
        let mut world = World::new(&rules, seed, &x);
        assert_eq!(t.next, world.interval(&rules, &x, u).0.state);
        let h = 1e-6;
        let next = |x: &PlantState, u: f64| dynamics.transition(x, u).next;
        let mut fd = Matrix4::zeros();
        for j in 0..3 {
            let mut e = Vector4::zeros();
            e[j] = h;
            fd.set_column(j, &((next(&(x + e), u) - next(&(x - e), u)) / (2.0 * h)));
        }
        let fd_u = (next(&x, u + h) - next(&x, u - h)) / (2.0 * h);
        let top = |m: Matrix4<f64>| m.fixed_view::<3, 3>(0, 0).into_owned();
        assert!((top(t.dfdx) - top(fd)).amax() < 1e-7);
        assert!((t.dfdu.fixed_rows::<3>(0) - fd_u.fixed_rows::<3>(0)).amax() < 1e-7);
        // Not the nominal plant's.
        let n = nominal.transition(&x, u);
        assert!((n.dfdu - t.dfdu).amax() > 1e-4);
        assert_ne!(n.next, t.next);
    }
}
