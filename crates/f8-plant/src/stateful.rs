//! Controllers with per-episode state (the adaptive critic adapting online): what
//! they are given is the measured state alone, what they keep between control
//! intervals is theirs, and `reset` forgets it at the start of each episode.
//!
//! Every stateless [`Controller`] is one (its `reset` does nothing), so one flying
//! code serves both; the stateless hot paths (`protocol::run`, `ControllerPolicy`)
//! are untouched and keep their speed.

use std::convert::Infallible;

use crate::controller::Controller;
use crate::env::fly::{BatchPolicy, Flight, PolicyInput};
use crate::env::single::Env;
use crate::plant::PlantState;
use crate::spec::EnvSpec;

/// A state-feedback law with memory: the elevator command (rad, before the elevator's
/// saturation) for the next control interval from the measured state
/// `[alpha, theta, pitch_rate, elevator]`.
pub trait StatefulController: Send {
    fn name(&self) -> &str;
    /// Forget the episode: the next command is the first of a new one.
    fn reset(&mut self);
    fn command(&mut self, measured: &PlantState) -> f64;
}

impl<C: Controller + ?Sized> StatefulController for C {
    fn name(&self) -> &str {
        Controller::name(self)
    }
    fn reset(&mut self) {}
    fn command(&mut self, measured: &PlantState) -> f64 {
        Controller::command(self, measured)
    }
}

/// One stateful controller per flight of a batch: each a copy of `prototype`, reset
/// at its flight's first step, so that flight k of a batch is the single flight of a
/// freshly reset controller (whatever the batch's other flights do).
#[derive(Debug, Clone)]
pub struct StatefulPolicy<C> {
    prototype: C,
    flights: Vec<C>,
}

impl<C: StatefulController + Clone> StatefulPolicy<C> {
    pub fn new(prototype: C) -> StatefulPolicy<C> {
        StatefulPolicy {
            prototype,
            flights: Vec::new(),
        }
    }

    /// Flight k's controller as the last batch left it.
    pub fn flight(&self, k: usize) -> Option<&C> {
        self.flights.get(k)
    }
}

impl<C: StatefulController + Clone> BatchPolicy for StatefulPolicy<C> {
    type Error = Infallible;

    fn commands(&mut self, input: &PolicyInput<'_>, out: &mut [f64]) -> Result<(), Infallible> {
        let n = input.states.len();
        if self.flights.len() != n {
            self.flights.resize(n, self.prototype.clone());
        }
        for (k, c) in self.flights.iter_mut().enumerate() {
            if input.episode_start[k] {
                c.reset();
            }
            out[k] = if input.flying[k] {
                c.command(&input.states[k])
            } else {
                0.0
            };
        }
        Ok(())
    }
}

/// One protocol flight of `controller` (reset first) from `initial` on the plant of
/// episode seed `episode_seed`, through the single env: bit for bit the batch's
/// flight of the same start and seed.
pub fn fly_stateful(
    spec: &EnvSpec,
    controller: &mut dyn StatefulController,
    initial: &PlantState,
    episode_seed: u64,
) -> Flight {
    let mut env = Env::new(spec);
    env.reset_seeded(*initial, episode_seed);
    controller.reset();
    loop {
        let t = env
            .step_command(controller.command(&env.observed_state()))
            .expect("the episode runs until it ends");
        if t.terminated || t.truncated {
            break;
        }
    }
    Flight {
        metrics: env.metrics().expect("the env was reset"),
        episode_return: env.episode_return(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::GarrardJordan;
    use crate::env::fly::{fly_batch_seeded, ControllerPolicy};
    use crate::protocol::{alpha_state, fly_seeded};

    /// A controller with memory: the law's command plus a term that grows each
    /// interval, so a missed reset shows in the flight.
    #[derive(Clone)]
    struct Drifting {
        law: GarrardJordan,
        intervals: u32,
    }

    impl StatefulController for Drifting {
        fn name(&self) -> &str {
            "drifting"
        }
        fn reset(&mut self) {
            self.intervals = 0;
        }
        fn command(&mut self, measured: &PlantState) -> f64 {
            self.intervals += 1;
            Controller::command(&self.law, measured) + 1e-5 * f64::from(self.intervals)
        }
    }

    #[test]
    fn a_stateless_controller_flies_as_before() {
        let spec = EnvSpec::builtin("F8StallRobust-v0").unwrap();
        let law = GarrardJordan::third_order();
        let starts = [alpha_state(20.0), alpha_state(26.0)];
        let seeds = [4, 9];
        let before = fly_batch_seeded(&spec, &starts, &seeds, &mut ControllerPolicy(&law)).unwrap();
        let now = fly_batch_seeded(
            &spec,
            &starts,
            &seeds,
            &mut StatefulPolicy::new(law.clone()),
        )
        .unwrap();
        assert_eq!(before, now);
        for (k, f) in before.iter().enumerate() {
            let mut c = law.clone();
            assert_eq!(fly_stateful(&spec, &mut c, &starts[k], seeds[k]), *f);
            assert_eq!(fly_seeded(&spec, &law, &starts[k], seeds[k]), *f);
        }
    }

    #[test]
    fn each_flight_starts_from_a_reset_controller() {
        let spec = EnvSpec::builtin("F8StallFault-v0").unwrap();
        let mut c = Drifting {
            law: GarrardJordan::third_order(),
            intervals: 0,
        };
        let start = alpha_state(22.0);
        let alone = fly_stateful(&spec, &mut c, &start, 5);
        assert_eq!(fly_stateful(&spec, &mut c, &start, 5), alone);
        let mut batch = StatefulPolicy::new(c.clone());
        let starts = [alpha_state(15.0), start];
        for _ in 0..2 {
            let flights = fly_batch_seeded(&spec, &starts, &[1, 5], &mut batch).unwrap();
            assert_eq!(flights[1], alone);
        }
        assert!(batch.flight(1).is_some_and(|c| c.intervals > 0));
    }
}
