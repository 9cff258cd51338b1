//! Normal draws addressed by a counter: the pair number `counter` of the stream
//! `key` is a pure function of the two, computed without a branch, so that the draws
//! of a thousand sub-envs for one interval are one vectorised loop (AVX-512 or AVX2
//! where the CPU has it; AVX-512DQ's 64-bit multiply serves SplitMix64, which AVX2
//! builds from three 32-bit ones) and a sub-env's k-th pair is the single env's k-th
//! pair, bit for bit.
//!
//! The bits are SplitMix64's output number `counter` from the state `key` (its state
//! after n outputs is `key + n * GOLDEN`, so any output is reachable directly). The
//! pair is Box and Muller's transform, `sqrt(-2 ln u1) (cos a, sin a)` with `a` uniform
//! on the circle, in `f32`: the logarithm and the sine and cosine are short polynomials
//! (below), exact to a few `f32` ulps, which is far finer than any noise this serves.
//! The radius comes from 31 bits (`u1 >= 2^-32`, so the pair's norm is at most 6.7:
//! the standard normal's mass beyond that is 1e-11), the angle from 32.
//!
//! Polar rejection, which the episode streams used before, draws an unknown number of
//! uniforms per normal and cannot run in lanes; glibc's `log` cannot either.

use super::rng::GOLDEN;
use crate::isa::{self, Isa};

/// SplitMix64's finaliser.
#[inline(always)]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The key of the stream an episode seeded `seed` draws for `purpose`.
pub fn key(seed: u64, purpose: u64) -> u64 {
    mix(seed ^ purpose.wrapping_mul(0xD1B5_4A32_D192_ED03))
}

/// `ln x` for `x` in `(0, 1]`: `x = m 2^e` with `m` in `[sqrt(1/2), sqrt(2))`, then
/// `ln m = 2 atanh(s)`, `s = (m - 1) / (m + 1)`, `|s| <= 0.172`, to `s^9` (the first
/// term left out is below 1e-9 of `ln m`'s scale).
#[inline(always)]
fn ln(x: f32) -> f32 {
    let bits = x.to_bits() as i32;
    // The exponent, and the mantissa scaled into [1, 2).
    let mut e = ((bits >> 23) & 0xff) - 127;
    let mut m = f32::from_bits(((bits & 0x007f_ffff) | 0x3f80_0000) as u32);
    let high = m > std::f32::consts::SQRT_2;
    m = if high { m * 0.5 } else { m };
    e += high as i32;
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let series = 1.0 + s2 * (1.0 / 3.0 + s2 * (1.0 / 5.0 + s2 * (1.0 / 7.0 + s2 * (1.0 / 9.0))));
    2.0 * s * series + e as f32 * std::f32::consts::LN_2
}

/// `(cos b, sin b)` for `b` in `[-pi/4, pi/4]` (Taylor to the 8th and 9th power:
/// the terms left out are below 3e-8).
#[inline(always)]
fn cos_sin(b: f32) -> (f32, f32) {
    let b2 = b * b;
    let cos = 1.0 - b2 * (0.5 - b2 * (1.0 / 24.0 - b2 * (1.0 / 720.0 - b2 * (1.0 / 40_320.0))));
    let sin = b
        * (1.0
            - b2 * (1.0 / 6.0 - b2 * (1.0 / 120.0 - b2 * (1.0 / 5040.0 - b2 * (1.0 / 362_880.0)))));
    (cos, sin)
}

/// Two independent standard normals from 64 random bits: 31 of `high` for the radius,
/// `low` for the angle.
#[inline(always)]
fn pair_from_halves(high: u32, low: u32) -> [f32; 2] {
    // The radius: u1 in [2^-32, 1], never 0.
    let u1 = ((high >> 1) as i32 as f32 + 0.5) * (1.0 / (1u32 << 31) as f32);
    let r = (-2.0 * ln(u1)).sqrt();
    // The angle: a quadrant from 2 bits, then b uniform in [-pi/4, pi/4) from 30.
    let quadrant = low >> 30;
    let b = ((low & 0x3fff_ffff) as i32 as f32 * (1.0 / (1u32 << 30) as f32) - 0.5)
        * std::f32::consts::FRAC_PI_2;
    let (c, s) = cos_sin(b);
    // Turning (c, s) by quadrant * pi/2: swaps and sign flips, as selects.
    let odd = quadrant & 1 == 1;
    let (x, y) = if odd { (-s, c) } else { (c, s) };
    let (x, y) = if quadrant & 2 == 2 { (-x, -y) } else { (x, y) };
    [r * x, r * y]
}

/// The SplitMix64 state whose output is the bits of pair `counter` of the stream
/// `key`. The next pair's state is this one plus [`STRIDE`] (wrapping): lanes that
/// draw their pairs in turn keep the state and add to it, which spares a 64-bit
/// multiply per pair (AVX2 has none; it takes three 32-bit ones and five more
/// instructions).
#[inline(always)]
pub fn state(key: u64, counter: u64) -> u64 {
    key.wrapping_add(counter.wrapping_add(1).wrapping_mul(GOLDEN))
}

/// What the state moves by from one pair of a stream to the next.
pub const STRIDE: u64 = GOLDEN;

/// The pair number `counter` of the stream `key`.
#[inline(always)]
pub fn pair(key: u64, counter: u64) -> [f32; 2] {
    pair_at(state(key, counter))
}

/// The pair whose [`state`] is `state`.
#[inline(always)]
pub fn pair_at(state: u64) -> [f32; 2] {
    let b = mix(state);
    pair_from_halves((b >> 32) as u32, b as u32)
}

/// `first[i], second[i] = pair_at(states[i] + offset)` (wrapping) for every `i`: the
/// lanes' scratch, which they select from. Plain loops over plain arrays, in blocks:
/// the integer part runs four 64-bit lanes wide, the `f32` part eight.
/// `offset` is a multiple of [`STRIDE`]: the pair that many after each lane's.
#[inline(always)]
pub fn fill_states(states: &[u64], offset: u64, first: &mut [f32], second: &mut [f32]) {
    const BLOCK: usize = 64;
    let n = states.len();
    let (first, second) = (&mut first[..n], &mut second[..n]);
    let (mut high, mut low) = ([0u32; BLOCK], [0u32; BLOCK]);
    for start in (0..n).step_by(BLOCK) {
        let m = BLOCK.min(n - start);
        for (i, &s) in states[start..start + m].iter().enumerate() {
            let b = mix(s.wrapping_add(offset));
            high[i] = (b >> 32) as u32;
            low[i] = b as u32;
        }
        let (x, y) = (&mut first[start..start + m], &mut second[start..start + m]);
        for i in 0..m {
            [x[i], y[i]] = pair_from_halves(high[i], low[i]);
        }
    }
}

/// `fill_states`, compiled for the widest instruction set `crate::isa` allows (the lanes
/// call `fill_states` from their own wide-compiled passes).
pub fn fill_states_dispatched(states: &[u64], offset: u64, first: &mut [f32], second: &mut [f32]) {
    fill_states_on(isa::chosen(), states, offset, first, second)
}

/// `fill_states` compiled for `isa` (the portable build where the CPU lacks it).
pub fn fill_states_on(
    isa: Isa,
    states: &[u64],
    offset: u64,
    first: &mut [f32],
    second: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if isa == Isa::Avx512 && isa::runs(Isa::Avx512) {
            // SAFETY: the CPU has AVX-512F, DQ and VL, as just checked.
            return unsafe { fill_states_avx512(states, offset, first, second) };
        }
        if isa == Isa::Avx2 && isa::runs(Isa::Avx2) {
            // SAFETY: the CPU has AVX2, as just checked.
            return unsafe { fill_states_avx2(states, offset, first, second) };
        }
    }
    let _ = isa;
    fill_states(states, offset, first, second)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn fill_states_avx2(states: &[u64], offset: u64, first: &mut [f32], second: &mut [f32]) {
    fill_states(states, offset, first, second)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl")]
fn fill_states_avx512(states: &[u64], offset: u64, first: &mut [f32], second: &mut [f32]) {
    fill_states(states, offset, first, second)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_and_cos_sin_match_the_library_to_f32_precision() {
        let mut worst: f64 = 0.0;
        for k in 1..=100_000u32 {
            let x = k as f32 / 100_000.0;
            worst = worst.max(((ln(x) as f64) - (x as f64).ln()).abs());
        }
        for k in [1e-9f32, 1e-20, 2.0f32.powi(-32), 0.5, 0.999_999] {
            worst = worst
                .max(((ln(k) as f64) - (k as f64).ln()).abs() / (k as f64).ln().abs().max(1.0));
        }
        assert!(worst < 2e-6, "ln off by {worst}");
        let mut worst: f64 = 0.0;
        for k in -1000..=1000 {
            let b = k as f32 / 1000.0 * std::f32::consts::FRAC_PI_4;
            let (c, s) = cos_sin(b);
            worst = worst.max((c as f64 - (b as f64).cos()).abs());
            worst = worst.max((s as f64 - (b as f64).sin()).abs());
        }
        assert!(worst < 3e-7, "cos/sin off by {worst}");
    }

    #[test]
    fn pairs_are_standard_normal_and_uncorrelated() {
        let key = key(11, 3);
        let n = 400_000u64;
        let (mut s1, mut s2, mut s4, mut cross, mut lag) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let mut beyond_2 = 0u64;
        let mut previous = 0.0;
        let mut count = 0.0;
        for c in 0..n {
            for z in pair(key, c) {
                let z = z as f64;
                s1 += z;
                s2 += z * z;
                s4 += z.powi(4);
                lag += z * previous;
                previous = z;
                beyond_2 += (z.abs() > 2.0) as u64;
                count += 1.0;
            }
            let [a, b] = pair(key, c);
            cross += a as f64 * b as f64;
        }
        let mean = s1 / count;
        let var = s2 / count - mean * mean;
        // Sampling errors at 800,000 draws: mean 0.0011, variance 0.0016, kurtosis 0.0027
        // (as a fraction of 3), P(|z| > 2) 0.00023; five of them is the bound.
        assert!(mean.abs() < 0.006, "mean {mean}");
        assert!((var - 1.0).abs() < 0.008, "variance {var}");
        let kurtosis = s4 / count / (var * var);
        assert!((kurtosis / 3.0 - 1.0).abs() < 0.014, "kurtosis {kurtosis}");
        let tail = beyond_2 as f64 / count;
        assert!((tail - 0.045_500).abs() < 0.0012, "P(|z| > 2) = {tail}");
        assert!((cross / n as f64).abs() < 0.008, "the pair's correlation");
        assert!((lag / count).abs() < 0.006, "successive draws' correlation");
    }

    /// The lanes' fill over states, at the state and one stride on, is the scalar
    /// pair of the counter and of the next one, bit for bit, on every instruction
    /// set this CPU runs (AVX-512, AVX2, portable) and through the dispatch.
    #[test]
    fn the_fill_over_states_is_the_scalar_pair_bit_for_bit() {
        let n = 1031;
        let keys: Vec<u64> = (0..n as u64).map(|i| key(i, 3)).collect();
        let counters: Vec<u64> = (0..n as u64).map(|i| i * 11 % 17 + (i << 40)).collect();
        let states: Vec<u64> = keys
            .iter()
            .zip(&counters)
            .map(|(&k, &c)| state(k, c))
            .collect();
        let paths = isa::available();
        for (step, offset) in [(0, 0), (1, STRIDE)] {
            let want: Vec<(u32, u32)> = (0..n)
                .map(|i| {
                    let [x, y] = pair(keys[i], counters[i] + step);
                    (x.to_bits(), y.to_bits())
                })
                .collect();
            for isa in paths.iter().map(Some).chain([None]) {
                let (mut a, mut b) = (vec![9.0f32; n], vec![9.0f32; n]);
                match isa {
                    Some(&isa) => fill_states_on(isa, &states, offset, &mut a, &mut b),
                    None => fill_states_dispatched(&states, offset, &mut a, &mut b),
                }
                for i in 0..n {
                    assert_eq!((a[i].to_bits(), b[i].to_bits()), want[i], "{isa:?} {i}");
                }
            }
        }
    }

    #[test]
    fn streams_and_counters_differ() {
        assert_ne!(pair(key(1, 3), 0), pair(key(1, 4), 0));
        assert_ne!(pair(key(1, 3), 0), pair(key(2, 3), 0));
        assert_ne!(pair(key(1, 3), 0), pair(key(1, 3), 1));
    }
}
