//! Robust training: the plants the training trajectories fly on a spec with an
//! `[uncertainty]` table.
//!
//! Trajectory i of cycle k flies the plant that `robust::RobustRules::draw` gives for
//! a plant seed drawn from the training's own ChaCha8 stream `seed`, stream
//! `PLANT_STREAMS + k` (one seed per trajectory, in order): the same distribution over
//! coefficients as the env's episodes, decided by the training seed alone, and a
//! resumed run draws what an uninterrupted one does. Both passes of a cycle (action
//! targets, then critic targets) fly trajectory i on the same plant, as from the same
//! initial state: the plant is part of the trajectory's sample. The targets use that
//! plant's exact step sensitivities (`Plant::step_with_sensitivities_of`).
//!
//! Turbulence, sensor noise and faults are not flown in training: the DHP targets are
//! the gradient of a deterministic step `x+ = F(x, u)` with respect to the state the
//! networks see, and a gust (with the Dryden filter's own state), a measurement error
//! or a fault's clock are inputs outside that state (see docs/adaptive-critic.md).

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

use f8_plant::model::Coefficients;
use f8_plant::robust::RobustRules;
use f8_plant::EnvSpec;

/// The ChaCha8 streams of the plant seeds start here, clear of the cycles' own
/// streams (0 to at most 10000).
pub const PLANT_STREAMS: u64 = 1 << 32;

/// The plants of a robust training: `None` for a spec without `[uncertainty]`.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainingPlants {
    rules: RobustRules,
    seed: u64,
}

impl TrainingPlants {
    pub fn of(spec: &EnvSpec, seed: u64) -> Option<TrainingPlants> {
        spec.uncertainty?;
        Some(TrainingPlants {
            rules: RobustRules::new(spec)?,
            seed,
        })
    }

    /// The plant seeds of cycle `cycle`'s `count` trajectories.
    pub fn seeds(&self, cycle: usize, count: usize) -> Vec<u64> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(PLANT_STREAMS + cycle as u64);
        (0..count).map(|_| rng.next_u64()).collect()
    }

    /// The coefficients of cycle `cycle`'s `count` trajectories.
    pub fn cycle(&self, cycle: usize, count: usize) -> Vec<Coefficients> {
        self.seeds(cycle, count)
            .into_iter()
            .map(|s| self.rules.draw(s).coefficients)
            .collect()
    }
}

/// The robustness tables of `spec` that training does not fly (for a notice).
pub fn untrained_tables(spec: &EnvSpec) -> Vec<&'static str> {
    [
        ("turbulence", spec.turbulence.is_some()),
        ("sensor", spec.sensor.is_some()),
        ("fault", spec.fault.is_some()),
    ]
    .into_iter()
    .filter_map(|(name, present)| present.then_some(name))
    .collect()
}

/// `spec` without its robustness tables: the nominal plant, on which the training's
/// progress envelope (and with it the continuation of the training domain) is found.
/// Under sensor noise and turbulence the strict criterion it uses fails everywhere.
pub fn nominal_spec(spec: &EnvSpec) -> EnvSpec {
    EnvSpec {
        uncertainty: None,
        turbulence: None,
        sensor: None,
        fault: None,
        ..spec.clone()
    }
}
