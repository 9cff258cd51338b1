//! A trained policy's commands for a batch of states (`Controller::command_many`,
//! sixteen at a time in AVX-512 lanes or eight in AVX2 lanes where the CPU takes them)
//! are its one-by-one commands (a layer's units in lanes there) to the bit, and both
//! are the general code's (libm's `tanh`, no lanes), on the 3-state plant and on the
//! lag's 4 states, for every batch length.

mod common;

use ac_train::dhp::ActionLaw;
use ac_train::laws::ActionNet;
use ac_train::Policy;
use f8_plant::{Controller, EnvSpec, PlantState};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn states(rng: &mut ChaCha8Rng, n: usize) -> Vec<PlantState> {
    (0..n)
        .map(|i| {
            // Trim, the stall region, far past it (saturated units and clipped commands).
            let spread = [0.0, 0.05, 0.7, 3.0, 40.0][i % 5];
            let mut v = || spread * rng.random_range(-1.0..1.0);
            PlantState::new(v(), v(), v(), v())
        })
        .collect()
}

#[test]
fn a_batch_of_commands_is_the_commands_one_by_one() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for id in ["F8Stall-v0", "F8StallLag-v0"] {
        let spec = EnvSpec::builtin(id).unwrap();
        let policy = Policy::from_file(common::trained(&spec, 4)).unwrap();
        let general = ActionNet::general(&policy.file().action);
        let limit_rad = spec.elevator_limit_deg.to_radians();
        for n in (0..40).chain([1000]) {
            let batch = states(&mut rng, n);
            let mut many = vec![f64::NAN; n];
            policy.command_many(&batch, &mut many);
            for (s, u) in batch.iter().zip(&many) {
                assert_eq!(
                    u.to_bits(),
                    policy.command(s).to_bits(),
                    "{id}, {n} states: {s:?}"
                );
                assert_eq!(
                    u.to_bits(),
                    general.preclip(s).clamp(-limit_rad, limit_rad).to_bits(),
                    "{id}, {n} states, against the general code: {s:?}"
                );
            }
        }
    }
}
