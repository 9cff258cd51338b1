//! The trained files are pinned bit for bit: the fixed-size kernels (and the blocked
//! normal equations) must compute exactly what the general, allocating code of
//! 06eb570 computed, operation for operation. The hashes were taken from that commit's
//! files; a change of any bit of any weight, residual or envelope changes them.

mod common;

use ac_train::{TrainConfig, Trainer};
use common::small_config;
use f8_plant::EnvSpec;

/// FNV-1a, 64 bits: stable across Rust versions (unlike `DefaultHasher`).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn file_hash(id: &str, config: &TrainConfig) -> u64 {
    let spec = EnvSpec::builtin(id).unwrap();
    let mut t = Trainer::new(&spec, config, 3).unwrap();
    t.train(|_, _| {});
    fnv1a(t.to_file().to_json().as_bytes())
}

#[test]
fn trained_files_are_bit_for_bit_those_of_the_general_code() {
    let paper = small_config();
    let mut other_sizes = small_config();
    other_sizes.network.action_hidden = [5, 3];
    other_sizes.network.critic_hidden = [6, 7];
    let cases = [
        ("F8Stall-v0", &paper, 0x972c_4fc6_6c91_d633u64),
        ("F8StallFull-v0", &paper, 0x7d69_9656_f355_8bc2),
        ("F8StallLag-v0", &paper, 0x4482_1039_fe04_195c),
        ("F8Stall-v0", &other_sizes, 0x6b81_6104_df37_9635),
        ("F8StallLag-v0", &other_sizes, 0xefcc_baba_3f19_325a),
    ];
    let found: Vec<u64> = cases.iter().map(|(id, c, _)| file_hash(id, c)).collect();
    for ((id, c, want), got) in cases.iter().zip(&found) {
        assert_eq!(got, want, "{id} {:?}: {got:#018x}", c.network);
    }
}
