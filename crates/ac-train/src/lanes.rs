//! Four commands at once: the action network of the paper's sizes for four plant states
//! in AVX2 lanes, each lane bit for bit the scalar command.
//!
//! Why: an envelope scan, a region map or a robust score flies thousands of flights in
//! lockstep, and there the scalar command is bound by the throughput of libm's `tanh`
//! (eight calls a command). In lanes the dot products are the scalar code's, operation
//! for operation, and `tanh` is the C library's own arithmetic (fdlibm's algorithm as
//! glibc 2.36 evaluates it, with the products its FMA build of `expm1` fuses), every
//! branch computed and the lane's own selected, so nothing changes but the time.
//!
//! Used only on a CPU with FMA and AVX2 (where glibc takes that FMA build itself) and
//! where the lanes' `tanh` gives the platform's bits at probes over every branch
//! ([`available`]); the scalar code serves everywhere else. Pinned against the scalar
//! command (libm's `tanh`) by the tests here and by the callers' tests.

use core::arch::x86_64::*;

/// `ln 2` split so that `k * LN2_HI` is exact for the `k` that occur.
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
const INV_LN2: f64 = f64::from_bits(0x3ff7_1547_652b_82fe);
/// fdlibm's scaled coefficients of `expm1` on `[-0.5 ln 2, 0.5 ln 2]`.
const Q1: f64 = f64::from_bits(0xbfa1_1111_1111_10f4);
const Q2: f64 = f64::from_bits(0x3f5a_01a0_19fe_5585);
const Q3: f64 = f64::from_bits(0xbf14_ce19_9eaa_dbb7);
const Q4: f64 = f64::from_bits(0x3ed0_cfca_86e6_5239);
const Q5: f64 = f64::from_bits(0xbe8a_fdb7_6e09_c32d);
/// fdlibm compares high words; these are the same thresholds as doubles (their low
/// words are zero, so `high(|x|) < H` is `|x| < H << 32`).
const REDUCE_FROM: f64 = f64::from_bits(0x3fd6_2e43_0000_0000); // high word > 0x3fd62e42
const NEAR_BELOW: f64 = f64::from_bits(0x3ff0_a2b2_0000_0000);
const TINY_BELOW: f64 = f64::from_bits(0x3c80_0000_0000_0000); // 2^-55
const SATURATED_FROM: f64 = 22.0;

/// Whether the lanes serve here: the CPU has AVX2 and FMA (where glibc takes its FMA
/// build of `expm1`), and the lanes' `tanh` gives the platform's `f64::tanh` bits at
/// probes over every branch (checked once), so that a batch of commands is the
/// commands one by one on any libm; elsewhere the scalar code serves.
pub(crate) fn available() -> bool {
    static AVAILABLE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        std::arch::is_x86_feature_detected!("fma")
            && std::arch::is_x86_feature_detected!("avx2")
            // SAFETY: the features were just checked.
            && unsafe { agrees_with_libm() }
    })
}

/// The lanes' `tanh` against `f64::tanh` at 4096 probes: -25 to 25 evenly (every
/// reduction branch of `expm1`), and magnitudes 1e-20 to 30 log-evenly of both signs.
#[target_feature(enable = "avx2,fma")]
fn agrees_with_libm() -> bool {
    (0..1024).all(|i| {
        let f = f64::from(i) / 1023.0;
        let m = 10f64.powf(-20.0 + 21.5 * f);
        let x = [-25.0 + 50.0 * f, m, -m, 0.37 * m];
        tanh_x4(x)
            .iter()
            .zip(x)
            .all(|(y, x)| y.to_bits() == x.tanh().to_bits())
    })
}

/// `tanh` of four values in lanes.
#[target_feature(enable = "avx2,fma")]
pub(crate) fn tanh_x4(x: [f64; 4]) -> [f64; 4] {
    let mut out = [0.0; 4];
    // SAFETY: `x` and `out` hold four f64 each.
    unsafe { _mm256_storeu_pd(out.as_mut_ptr(), tanh(_mm256_loadu_pd(x.as_ptr()))) };
    out
}

#[inline]
#[target_feature(enable = "avx2,fma")]
pub(crate) fn splat(v: f64) -> __m256d {
    _mm256_set1_pd(v)
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn select(mask: __m256d, then: __m256d, otherwise: __m256d) -> __m256d {
    _mm256_blendv_pd(otherwise, then, mask)
}

/// `2^k` for integer-valued `k` in the normal range.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn pow2(k: __m256d) -> __m256d {
    let k64 = _mm256_cvtepi32_epi64(_mm256_cvtpd_epi32(k));
    _mm256_castsi256_pd(_mm256_slli_epi64::<52>(_mm256_add_epi64(
        k64,
        _mm256_set1_epi64x(1023),
    )))
}

/// `e^a - 1` for the arguments `tanh` passes: `a` in `(-2, -2^-54]` or `[2, 44)`, so
/// `k` is 0, -1, -2, -3 or 3 to 63 (fdlibm's branches for `k` = 1 and 2 never occur).
#[inline]
#[target_feature(enable = "avx2,fma")]
fn expm1(a: __m256d) -> __m256d {
    let sign = splat(-0.0);
    let abs = _mm256_andnot_pd(sign, a);
    let negative = _mm256_cmp_pd::<_CMP_LT_OQ>(a, splat(0.0));
    // The reduction a = k ln 2 + r: k = 0 below 0.5 ln 2, +-1 below 1.5 ln 2, else
    // rounded (fdlibm's `(int)(invln2 * x +- 0.5)`, a truncation).
    let half = select(negative, splat(-0.5), splat(0.5));
    let k_rounded = _mm256_round_pd::<{ _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC }>(_mm256_add_pd(
        _mm256_mul_pd(splat(INV_LN2), a),
        half,
    ));
    let k_near = select(negative, splat(-1.0), splat(1.0));
    let near = _mm256_cmp_pd::<_CMP_LT_OQ>(abs, splat(NEAR_BELOW));
    let reduce = _mm256_cmp_pd::<_CMP_GE_OQ>(abs, splat(REDUCE_FROM));
    let k = _mm256_and_pd(reduce, select(near, k_near, k_rounded));
    // hi = a - k ln2_hi (exact for these k; a itself at k = 0), lo = k ln2_lo.
    let hi = _mm256_fnmadd_pd(k, splat(LN2_HI), a);
    let lo = _mm256_mul_pd(k, splat(LN2_LO));
    let r = _mm256_sub_pd(hi, lo);
    let c = _mm256_sub_pd(_mm256_sub_pd(hi, r), lo);
    let hfx = _mm256_mul_pd(splat(0.5), r);
    let hxs = _mm256_mul_pd(r, hfx);
    let h2 = _mm256_mul_pd(hxs, hxs);
    let h4 = _mm256_mul_pd(h2, h2);
    let r1 = _mm256_fmadd_pd(
        h4,
        _mm256_fmadd_pd(hxs, splat(Q5), splat(Q4)),
        _mm256_fmadd_pd(
            h2,
            _mm256_fmadd_pd(hxs, splat(Q3), splat(Q2)),
            _mm256_fmadd_pd(hxs, splat(Q1), splat(1.0)),
        ),
    );
    let t = _mm256_fnmadd_pd(r1, hfx, splat(3.0));
    let e = _mm256_mul_pd(
        hxs,
        _mm256_div_pd(_mm256_sub_pd(r1, t), _mm256_fnmadd_pd(r, t, splat(6.0))),
    );
    let one = splat(1.0);
    // k = 0: x - (x e - hxs).
    let y_zero = _mm256_sub_pd(r, _mm256_fmsub_pd(r, e, hxs));
    let e = _mm256_sub_pd(_mm256_fmsub_pd(r, _mm256_sub_pd(e, c), c), hxs);
    // k = -1: 0.5 (x - e) - 0.5.
    let y_minus_one = _mm256_fmadd_pd(splat(0.5), _mm256_sub_pd(r, e), splat(-0.5));
    let scale = pow2(k);
    let inv_scale = pow2(_mm256_sub_pd(splat(0.0), k));
    let e_minus_r = _mm256_sub_pd(e, r);
    // k <= -2 or k > 56: (1 - (e - x)) 2^k - 1.
    let y_far = _mm256_sub_pd(_mm256_mul_pd(_mm256_sub_pd(one, e_minus_r), scale), one);
    // 2 <= k < 20: ((1 - 2^-k) - (e - x)) 2^k.
    let y_mid = _mm256_mul_pd(
        _mm256_sub_pd(_mm256_sub_pd(one, inv_scale), e_minus_r),
        scale,
    );
    // 20 <= k <= 56: ((x - (e + 2^-k)) + 1) 2^k.
    let y_high = _mm256_mul_pd(
        _mm256_add_pd(_mm256_sub_pd(r, _mm256_add_pd(e, inv_scale)), one),
        scale,
    );
    let far = _mm256_or_pd(
        _mm256_cmp_pd::<_CMP_LE_OQ>(k, splat(-2.0)),
        _mm256_cmp_pd::<_CMP_GT_OQ>(k, splat(56.0)),
    );
    let mid = _mm256_cmp_pd::<_CMP_LT_OQ>(k, splat(20.0));
    let mut y = select(mid, y_mid, y_high);
    y = select(far, y_far, y);
    y = select(_mm256_cmp_pd::<_CMP_EQ_OQ>(k, splat(-1.0)), y_minus_one, y);
    select(_mm256_cmp_pd::<_CMP_EQ_OQ>(k, splat(0.0)), y_zero, y)
}

/// `tanh` of four values, each lane the C library's `tanh` bit for bit.
#[inline]
#[target_feature(enable = "avx2,fma")]
pub(crate) fn tanh(x: __m256d) -> __m256d {
    let sign = splat(-0.0);
    let abs = _mm256_andnot_pd(sign, x);
    let x_sign = _mm256_and_pd(sign, x);
    let one = splat(1.0);
    let two = splat(2.0);
    // |x| >= 1: 1 - 2 / (expm1(2|x|) + 2); below: -t / (t + 2), t = expm1(-2|x|).
    let large = _mm256_cmp_pd::<_CMP_GE_OQ>(abs, one);
    let twice = _mm256_mul_pd(two, abs);
    let t = expm1(select(large, twice, _mm256_xor_pd(twice, sign)));
    let q = _mm256_div_pd(
        select(large, two, _mm256_xor_pd(t, sign)),
        _mm256_add_pd(t, two),
    );
    let z = select(large, _mm256_sub_pd(one, q), q);
    // 1 from 22 on (fdlibm's 1 - tiny), then the sign of x.
    let z = select(
        _mm256_cmp_pd::<_CMP_GE_OQ>(abs, splat(SATURATED_FROM)),
        one,
        z,
    );
    let mut y = _mm256_xor_pd(z, x_sign);
    // Below 2^-55: x (1 + x); zero: x itself; infinities: +-1; NaN: NaN.
    let tiny = _mm256_cmp_pd::<_CMP_LT_OQ>(abs, splat(TINY_BELOW));
    y = select(tiny, _mm256_mul_pd(x, _mm256_add_pd(one, x)), y);
    y = select(_mm256_cmp_pd::<_CMP_EQ_OQ>(x, splat(0.0)), x, y);
    // (fdlibm's 1/x +- 1 there, without its division: +-1 at +-inf, NaN at NaN.)
    let not_finite = _mm256_cmp_pd::<_CMP_NLT_UQ>(abs, splat(f64::INFINITY));
    let nan = _mm256_cmp_pd::<_CMP_UNORD_Q>(x, x);
    let special = select(nan, x, _mm256_or_pd(one, x_sign));
    select(not_finite, special, y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn check(xs: &[f64]) {
        for chunk in xs.chunks_exact(4) {
            let x = [chunk[0], chunk[1], chunk[2], chunk[3]];
            // SAFETY: called only where `available` says the CPU has the features.
            let got = unsafe { tanh_x4(x) };
            for (x, y) in x.iter().zip(got) {
                assert!(
                    y.to_bits() == x.tanh().to_bits() || (y.is_nan() && x.is_nan()),
                    "tanh({x:e}): lanes {y:e}, libm {:e}",
                    x.tanh()
                );
            }
        }
    }

    /// Every lane is libm's `tanh` to the bit (on this machine's glibc, which the
    /// committed policies were computed with): at the branch edges and their
    /// neighbours, and at two million draws on the scales a hidden unit sees.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[test]
    fn every_lane_is_libms_tanh() {
        if !(is_x86_feature_detected!("fma") && is_x86_feature_detected!("avx2")) {
            return; // no lanes on this CPU: the scalar code is libm itself
        }
        // glibc on an FMA CPU: the probes agree, so the lanes serve.
        assert!(available());
        let ln2 = std::f64::consts::LN_2;
        let mut edges = vec![
            0.0,
            5e-324,
            f64::MIN_POSITIVE,
            2f64.powi(-56),
            2f64.powi(-55),
            2f64.powi(-54),
            0.25 * ln2,
            0.5 * ln2,
            0.75 * ln2,
            0.125,
            0.5,
            1.0,
            22.0,
            30.0,
            1e300,
            f64::MAX,
            f64::INFINITY,
            f64::NAN,
        ];
        for k in 1..128 {
            edges.push(f64::from(k) * ln2 / 4.0);
        }
        let mut xs = Vec::new();
        for x in edges {
            for d in -2i64..=2 {
                let y = f64::from_bits((x.to_bits() as i64 + d).max(0) as u64);
                xs.extend([y, -y]);
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for i in 0..2_000_000 {
            xs.push(if i % 2 == 0 {
                rng.random_range(-25.0..25.0)
            } else {
                let m = 10f64.powf(rng.random_range(-20.0..1.5));
                if rng.random_bool(0.5) {
                    -m
                } else {
                    m
                }
            });
        }
        xs.truncate(xs.len() / 4 * 4);
        check(&xs);
    }
}
