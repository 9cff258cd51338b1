//! A trained policy's commands for a batch of states (`Controller::command_many`, four
//! at a time in AVX2 lanes where the CPU takes them) are its one-by-one commands to the
//! bit, on the 3-state plant and on the lag's 4 states, for every batch length.

mod common;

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
        for n in (0..12).chain([1000]) {
            let batch = states(&mut rng, n);
            let mut many = vec![f64::NAN; n];
            policy.command_many(&batch, &mut many);
            for (s, u) in batch.iter().zip(&many) {
                assert_eq!(
                    u.to_bits(),
                    policy.command(s).to_bits(),
                    "{id}, {n} states: {s:?}"
                );
            }
        }
    }
}
