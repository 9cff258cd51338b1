//! `tanh` in lanes, each lane the C library's `tanh` bit for bit: four values in an
//! AVX2 register ([`ymm`], or [`ymm_vl`] with AVX-512VL's masks) or eight in an
//! AVX-512 one ([`zmm`]), for the action network's commands (`crate::fixed`).
//!
//! Why: an envelope scan, a region map or a robust score flies thousands of flights in
//! lockstep, and there the scalar command is bound by the throughput of libm's `tanh`
//! (eight calls a command), and a single command does a quarter of the work with a
//! layer's units in the lanes of one register (one vector `tanh` a layer, about the
//! latency of one call). The lanes' `tanh` is the C library's own arithmetic
//! (fdlibm's algorithm as glibc 2.36 evaluates it, with the products its FMA build of
//! `expm1` fuses), every branch computed and the lane's own selected, so nothing
//! changes but the time. The arithmetic is written once ([`tanh_in_lanes`]) over each
//! register width's operations, so the widths cannot differ.
//!
//! Used only on a CPU with FMA and AVX2 (where glibc takes that FMA build itself), and
//! AVX-512F, DQ and VL for `zmm` and `ymm_vl`, and where the lanes' `tanh` gives the platform's
//! bits at probes over every branch ([`available`], [`available_x8`]); the scalar code
//! serves everywhere else. Pinned against the scalar command (libm's `tanh`) by the
//! tests here and by the callers' tests.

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
/// Below this `|x|`, `k = trunc(2 invln2 |x| + 0.5)` is at most 19 (19.26 at the bound).
const COMMON_BELOW: f64 = 6.5;

/// Whether the AVX2 lanes serve here: the CPU has AVX2 and FMA (where glibc takes its
/// FMA build of `expm1`), and the lanes' `tanh` gives the platform's `f64::tanh` bits
/// at probes over every branch (checked once), so that a batch of commands is the
/// commands one by one on any libm; elsewhere the scalar code serves.
pub(crate) fn available() -> bool {
    static AVAILABLE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        std::arch::is_x86_feature_detected!("fma")
            && std::arch::is_x86_feature_detected!("avx2")
            // SAFETY: the features were just checked.
            && probes_agree(|x| unsafe { ymm::tanh_x4(x) })
            && probes_agree(|x| unsafe { ymm::tanh_mostly_common_x4(x) })
    })
}

/// Whether the AVX-512 lanes ([`zmm`], [`ymm_vl`]) serve here: [`available`], the CPU
/// has AVX-512F, DQ and VL, and their `tanh` passes the same probes.
pub(crate) fn available_x8() -> bool {
    static AVAILABLE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        available()
            && std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && std::arch::is_x86_feature_detected!("avx512vl")
            // SAFETY: the features were just checked.
            && probes_agree(|x| unsafe { zmm::tanh_x8(x) })
            && probes_agree(|x| unsafe { ymm_vl::tanh_x4(x) })
            && probes_agree(|x| unsafe { zmm::tanh_mostly_common_x8(x) })
            && probes_agree(|x| unsafe { ymm_vl::tanh_mostly_common_x4(x) })
    })
}

/// A lanes' `tanh` against `f64::tanh` at 4096 probes: -25 to 25 evenly (every
/// reduction branch of `expm1`), and magnitudes 1e-20 to 30 log-evenly of both signs.
fn probes_agree<const W: usize>(tanh: impl Fn([f64; W]) -> [f64; W]) -> bool {
    let probes: Vec<f64> = (0..1024)
        .flat_map(|i| {
            let f = f64::from(i) / 1023.0;
            let m = 10f64.powf(-20.0 + 21.5 * f);
            [-25.0 + 50.0 * f, m, -m, 0.37 * m]
        })
        .collect();
    probes.chunks_exact(W).all(|x| {
        let x: [f64; W] = std::array::from_fn(|i| x[i]);
        tanh(x)
            .iter()
            .zip(x)
            .all(|(y, x)| y.to_bits() == x.tanh().to_bits())
    })
}

/// fdlibm's `tanh` (glibc 2.36, FMA build of `expm1`) over the operations of one
/// register width: `V` the register, `M` a comparison's mask, and the operations
/// below, each the one instruction of its name. Expanded in [`ymm`] and [`zmm`].
///
/// A single command waits for these, one layer after the other, so the values are
/// formed in the order that shortens the chain from `x` (the reduction from `|x|`
/// beside the argument of `expm1`, `0.5 r` beside `r`, fdlibm's early returns from `x`
/// alone, the branches' selections as their values come); every value is the one
/// fdlibm computes, by the same operations on the same operands or on exact halves or
/// negations of them.
macro_rules! tanh_in_lanes {
    ($features:literal) => {
        /// `e^a - 1` for the arguments `tanh` passes, `a = s 2|x|` (`|x|` in `abs`,
        /// `s` -1 in the lanes where `flip` is -0.0, else 1): `a` in `(-2, -2^-54]` or
        /// `[2, 44)`, so `k` is 0, -1, -2, -3 or 3 to 63 (fdlibm's branches for `k` = 1
        /// and 2 never occur).
        ///
        /// `BELOW_20`: the caller knows that `k < 20` (`|x| <` [`COMMON_BELOW`]), so
        /// fdlibm's branch for `20 <= k <= 56` and for `k > 56` is not computed.
        #[inline]
        #[target_feature(enable = $features)]
        fn expm1_of_twice<const BELOW_20: bool>(abs: V, flip: V) -> V {
            let twice = mul(splat(2.0), abs);
            let a = xor(twice, flip);
            // The reduction a = k ln 2 + r: k = 0 below 0.5 ln 2, +-1 below 1.5 ln 2,
            // else rounded (fdlibm's `(int)(invln2 * a +- 0.5)`, a truncation, which
            // is s trunc(2 invln2 |x| + 0.5): the same product, rounded symmetrically).
            let k_rounded = round_to_zero(add(mul(splat(2.0 * INV_LN2), abs), splat(0.5)));
            let near = lt(twice, splat(NEAR_BELOW));
            let reduce = ge(twice, splat(REDUCE_FROM));
            let k = keep(reduce, xor(select(near, splat(1.0), k_rounded), flip));
            // hi = a - k ln2_hi (exact for these k; a itself at k = 0), lo = k ln2_lo,
            // and hfx = 0.5 r from their exact halves (a / 2 = s |x|).
            let hi = fnmadd(k, splat(LN2_HI), a);
            let lo = mul(k, splat(LN2_LO));
            let r = sub(hi, lo);
            let c = sub(sub(hi, r), lo);
            let hfx = sub(
                fnmadd(k, splat(0.5 * LN2_HI), xor(abs, flip)),
                mul(k, splat(0.5 * LN2_LO)),
            );
            let hxs = mul(r, hfx);
            let h2 = mul(hxs, hxs);
            let h4 = mul(h2, h2);
            let r1 = fmadd(
                h4,
                fmadd(hxs, splat(Q5), splat(Q4)),
                fmadd(
                    h2,
                    fmadd(hxs, splat(Q3), splat(Q2)),
                    fmadd(hxs, splat(Q1), splat(1.0)),
                ),
            );
            let t = fnmadd(r1, hfx, splat(3.0));
            let e = mul(hxs, div(sub(r1, t), fnmadd(r, t, splat(6.0))));
            let one = splat(1.0);
            // k = 0: x - (x e - hxs).
            let y_zero = sub(r, fmsub(r, e, hxs));
            let e = sub(fmsub(r, sub(e, c), c), hxs);
            // k = -1: 0.5 (x - e) - 0.5.
            let y_minus_one = fmadd(splat(0.5), sub(r, e), splat(-0.5));
            let scale = pow2(k);
            let inv_scale = pow2(sub(splat(0.0), k));
            let e_minus_r = sub(e, r);
            // k <= -2 or k > 56: (1 - (e - x)) 2^k - 1.
            let y_far = sub(mul(sub(one, e_minus_r), scale), one);
            // 2 <= k < 20: ((1 - 2^-k) - (e - x)) 2^k.
            let y_mid = mul(sub(sub(one, inv_scale), e_minus_r), scale);
            let (k_zero, k_minus_one) = (eq(k, splat(0.0)), eq(k, splat(-1.0)));
            let y_small = select(k_zero, y_zero, y_minus_one);
            let y = if BELOW_20 {
                select(le(k, splat(-2.0)), y_far, y_mid)
            } else {
                // 20 <= k <= 56: ((x - (e + 2^-k)) + 1) 2^k.
                let y_high = mul(add(sub(r, add(e, inv_scale)), one), scale);
                let far = either(le(k, splat(-2.0)), gt(k, splat(56.0)));
                let mid = lt(k, splat(20.0));
                select(far, y_far, select(mid, y_mid, y_high))
            };
            select(either(k_zero, k_minus_one), y_small, y)
        }

        /// `tanh` in every lane, each the C library's `tanh` bit for bit.
        #[inline]
        #[target_feature(enable = $features)]
        pub(crate) fn tanh(x: V) -> V {
            tanh_of::<false>(x)
        }

        /// [`tanh`], with fewer operations where every lane is of the common range
        /// (`2^-55 <= |x| <` [`COMMON_BELOW`]), which a hidden unit's input nearly
        /// always is: there none of fdlibm's early returns and neither of `expm1`'s
        /// branches from `k = 20` on are taken, so they are not computed. The same
        /// bits in every lane, since every value computed is [`tanh`]'s.
        #[inline]
        #[target_feature(enable = $features)]
        pub(crate) fn tanh_mostly_common(x: V) -> V {
            let abs = abs(x);
            if all(and_mask(
                ge(abs, splat(TINY_BELOW)),
                lt(abs, splat(COMMON_BELOW)),
            )) {
                tanh_of::<true>(x)
            } else {
                tanh_of::<false>(x)
            }
        }

        /// `COMMON`: every lane is of the common range (see [`tanh_mostly_common`]).
        #[inline]
        #[target_feature(enable = $features)]
        fn tanh_of<const COMMON: bool>(x: V) -> V {
            let sign = splat(-0.0);
            let abs = abs(x);
            let x_sign = and(sign, x);
            let one = splat(1.0);
            let two = splat(2.0);
            // |x| >= 1: 1 - 2 / (expm1(2|x|) + 2); below: -t / (t + 2), t = expm1(-2|x|).
            let large = ge(abs, one);
            let t = expm1_of_twice::<COMMON>(abs, select(large, splat(0.0), sign));
            let q = div(select(large, two, xor(t, sign)), add(t, two));
            let z = xor(select(large, sub(one, q), q), x_sign);
            if COMMON {
                return z;
            }
            // Where fdlibm returns early, known from x alone: +-1 from 22 on (fdlibm's
            // 1 - tiny, signed), below 2^-55 x (1 + x), zero x itself, infinities +-1,
            // NaN NaN (fdlibm's 1/x +- 1 there, without its division).
            let saturated = ge(abs, splat(SATURATED_FROM));
            let tiny = lt(abs, splat(TINY_BELOW));
            let zero = eq(x, splat(0.0));
            let not_finite = not_lt(abs, splat(f64::INFINITY));
            let early = select(tiny, mul(x, add(one, x)), or(one, x_sign));
            let early = select(either(zero, unordered(x, x)), x, early);
            select(
                either(either(saturated, tiny), either(zero, not_finite)),
                early,
                z,
            )
        }
    };
}

/// One operation of a register width, as a function of its name.
macro_rules! ops {
    ($features:literal, $($name:ident($($a:ident: $t:ty),*) -> $r:ty = $body:expr;)*) => {
        $(
            #[inline]
            #[target_feature(enable = $features)]
            pub(crate) fn $name($($a: $t),*) -> $r {
                $body
            }
        )*
    };
}

/// Four lanes in an AVX2 register; a comparison's mask is a register of all-ones or
/// zero lanes.
pub(crate) mod ymm {
    use super::*;

    pub(crate) type V = __m256d;
    type M = __m256d;
    pub(crate) const WIDTH: usize = 4;

    ops! {"avx2,fma",
        splat(v: f64) -> V = _mm256_set1_pd(v);
        add(a: V, b: V) -> V = _mm256_add_pd(a, b);
        sub(a: V, b: V) -> V = _mm256_sub_pd(a, b);
        mul(a: V, b: V) -> V = _mm256_mul_pd(a, b);
        div(a: V, b: V) -> V = _mm256_div_pd(a, b);
        fmadd(a: V, b: V, c: V) -> V = _mm256_fmadd_pd(a, b, c);
        fnmadd(a: V, b: V, c: V) -> V = _mm256_fnmadd_pd(a, b, c);
        fmsub(a: V, b: V, c: V) -> V = _mm256_fmsub_pd(a, b, c);
        and(a: V, b: V) -> V = _mm256_and_pd(a, b);
        or(a: V, b: V) -> V = _mm256_or_pd(a, b);
        xor(a: V, b: V) -> V = _mm256_xor_pd(a, b);
        abs(a: V) -> V = _mm256_andnot_pd(splat(-0.0), a);
        lt(a: V, b: V) -> M = _mm256_cmp_pd::<_CMP_LT_OQ>(a, b);
        le(a: V, b: V) -> M = _mm256_cmp_pd::<_CMP_LE_OQ>(a, b);
        gt(a: V, b: V) -> M = _mm256_cmp_pd::<_CMP_GT_OQ>(a, b);
        ge(a: V, b: V) -> M = _mm256_cmp_pd::<_CMP_GE_OQ>(a, b);
        eq(a: V, b: V) -> M = _mm256_cmp_pd::<_CMP_EQ_OQ>(a, b);
        not_lt(a: V, b: V) -> M = _mm256_cmp_pd::<_CMP_NLT_UQ>(a, b);
        unordered(a: V, b: V) -> M = _mm256_cmp_pd::<_CMP_UNORD_Q>(a, b);
        either(a: M, b: M) -> M = _mm256_or_pd(a, b);
        and_mask(a: M, b: M) -> M = _mm256_and_pd(a, b);
        all(mask: M) -> bool = _mm256_movemask_pd(mask) == 0xf;
        select(mask: M, then: V, otherwise: V) -> V = _mm256_blendv_pd(otherwise, then, mask);
        keep(mask: M, v: V) -> V = _mm256_and_pd(mask, v);
        round_to_zero(a: V) -> V =
            _mm256_round_pd::<{ _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC }>(a);
        // `2^k` for integer-valued `k` in the normal range.
        pow2(k: V) -> V = {
            let k64 = _mm256_cvtepi32_epi64(_mm256_cvtpd_epi32(k));
            _mm256_castsi256_pd(_mm256_slli_epi64::<52>(_mm256_add_epi64(
                k64,
                _mm256_set1_epi64x(1023),
            )))
        };
        load(v: &[f64; WIDTH]) -> V = {
            // SAFETY: `v` holds four f64.
            unsafe { _mm256_loadu_pd(v.as_ptr()) }
        };
        store(v: V) -> [f64; WIDTH] = {
            let mut out = [0.0; WIDTH];
            // SAFETY: `out` holds four f64.
            unsafe { _mm256_storeu_pd(out.as_mut_ptr(), v) };
            out
        };
        // Every lane of `v` across a register each.
        lanes_of(v: V) -> [V; WIDTH] = [
            _mm256_permute4x64_pd::<0x00>(v),
            _mm256_permute4x64_pd::<0x55>(v),
            _mm256_permute4x64_pd::<0xaa>(v),
            _mm256_permute4x64_pd::<0xff>(v),
        ];
        tanh_x4(x: [f64; WIDTH]) -> [f64; WIDTH] = store(tanh(load(&x)));
        tanh_mostly_common_x4(x: [f64; WIDTH]) -> [f64; WIDTH] = store(tanh_mostly_common(load(&x)));
    }

    tanh_in_lanes!("avx2,fma");
}

/// Four lanes in an AVX2 register with AVX-512VL's comparisons into mask registers and
/// masked blends (one cycle each, where `ymm`'s blend takes two): for the single
/// command, which waits for every operation.
pub(crate) mod ymm_vl {
    use super::*;

    pub(crate) use super::ymm::{
        abs, add, and, div, fmadd, fmsub, fnmadd, lanes_of, load, mul, or, pow2, splat, store, sub,
        xor, V, WIDTH,
    };
    type M = __mmask8;

    ops! {"avx512f,avx512dq,avx512vl",
        lt(a: V, b: V) -> M = _mm256_cmp_pd_mask::<_CMP_LT_OQ>(a, b);
        le(a: V, b: V) -> M = _mm256_cmp_pd_mask::<_CMP_LE_OQ>(a, b);
        gt(a: V, b: V) -> M = _mm256_cmp_pd_mask::<_CMP_GT_OQ>(a, b);
        ge(a: V, b: V) -> M = _mm256_cmp_pd_mask::<_CMP_GE_OQ>(a, b);
        eq(a: V, b: V) -> M = _mm256_cmp_pd_mask::<_CMP_EQ_OQ>(a, b);
        not_lt(a: V, b: V) -> M = _mm256_cmp_pd_mask::<_CMP_NLT_UQ>(a, b);
        unordered(a: V, b: V) -> M = _mm256_cmp_pd_mask::<_CMP_UNORD_Q>(a, b);
        either(a: M, b: M) -> M = a | b;
        and_mask(a: M, b: M) -> M = a & b;
        all(mask: M) -> bool = mask & 0xf == 0xf;
        select(mask: M, then: V, otherwise: V) -> V = _mm256_mask_blend_pd(mask, otherwise, then);
        keep(mask: M, v: V) -> V = _mm256_maskz_mov_pd(mask, v);
        round_to_zero(a: V) -> V =
            _mm256_roundscale_pd::<{ _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC }>(a);
        tanh_x4(x: [f64; WIDTH]) -> [f64; WIDTH] = store(tanh(load(&x)));
        tanh_mostly_common_x4(x: [f64; WIDTH]) -> [f64; WIDTH] = store(tanh_mostly_common(load(&x)));
    }

    tanh_in_lanes!("avx512f,avx512dq,avx512vl");
}

/// Eight lanes in an AVX-512 register; a comparison's mask is a mask register.
pub(crate) mod zmm {
    use super::*;

    pub(crate) type V = __m512d;
    type M = __mmask8;
    pub(crate) const WIDTH: usize = 8;

    ops! {"avx512f,avx512dq",
        splat(v: f64) -> V = _mm512_set1_pd(v);
        add(a: V, b: V) -> V = _mm512_add_pd(a, b);
        sub(a: V, b: V) -> V = _mm512_sub_pd(a, b);
        mul(a: V, b: V) -> V = _mm512_mul_pd(a, b);
        div(a: V, b: V) -> V = _mm512_div_pd(a, b);
        fmadd(a: V, b: V, c: V) -> V = _mm512_fmadd_pd(a, b, c);
        fnmadd(a: V, b: V, c: V) -> V = _mm512_fnmadd_pd(a, b, c);
        fmsub(a: V, b: V, c: V) -> V = _mm512_fmsub_pd(a, b, c);
        and(a: V, b: V) -> V = _mm512_and_pd(a, b);
        or(a: V, b: V) -> V = _mm512_or_pd(a, b);
        xor(a: V, b: V) -> V = _mm512_xor_pd(a, b);
        abs(a: V) -> V = _mm512_andnot_pd(splat(-0.0), a);
        lt(a: V, b: V) -> M = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(a, b);
        le(a: V, b: V) -> M = _mm512_cmp_pd_mask::<_CMP_LE_OQ>(a, b);
        gt(a: V, b: V) -> M = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(a, b);
        ge(a: V, b: V) -> M = _mm512_cmp_pd_mask::<_CMP_GE_OQ>(a, b);
        eq(a: V, b: V) -> M = _mm512_cmp_pd_mask::<_CMP_EQ_OQ>(a, b);
        not_lt(a: V, b: V) -> M = _mm512_cmp_pd_mask::<_CMP_NLT_UQ>(a, b);
        unordered(a: V, b: V) -> M = _mm512_cmp_pd_mask::<_CMP_UNORD_Q>(a, b);
        either(a: M, b: M) -> M = a | b;
        and_mask(a: M, b: M) -> M = a & b;
        all(mask: M) -> bool = mask == 0xff;
        select(mask: M, then: V, otherwise: V) -> V = _mm512_mask_blend_pd(mask, otherwise, then);
        keep(mask: M, v: V) -> V = _mm512_maskz_mov_pd(mask, v);
        round_to_zero(a: V) -> V =
            _mm512_roundscale_pd::<{ _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC }>(a);
        // `2^k` for integer-valued `k` in the normal range.
        pow2(k: V) -> V = {
            let k64 = _mm512_cvtepi32_epi64(_mm512_cvtpd_epi32(k));
            _mm512_castsi512_pd(_mm512_slli_epi64::<52>(_mm512_add_epi64(
                k64,
                _mm512_set1_epi64(1023),
            )))
        };
        load(v: &[f64; WIDTH]) -> V = {
            // SAFETY: `v` holds eight f64.
            unsafe { _mm512_loadu_pd(v.as_ptr()) }
        };
        store(v: V) -> [f64; WIDTH] = {
            let mut out = [0.0; WIDTH];
            // SAFETY: `out` holds eight f64.
            unsafe { _mm512_storeu_pd(out.as_mut_ptr(), v) };
            out
        };
        tanh_x8(x: [f64; WIDTH]) -> [f64; WIDTH] = store(tanh(load(&x)));
        tanh_mostly_common_x8(x: [f64; WIDTH]) -> [f64; WIDTH] = store(tanh_mostly_common(load(&x)));
    }

    tanh_in_lanes!("avx512f,avx512dq");
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn check<const W: usize>(xs: &[f64], tanh: impl Fn([f64; W]) -> [f64; W]) {
        for chunk in xs.chunks_exact(W) {
            let x: [f64; W] = std::array::from_fn(|i| chunk[i]);
            for (x, y) in x.iter().zip(tanh(x)) {
                assert!(
                    y.to_bits() == x.tanh().to_bits() || (y.is_nan() && x.is_nan()),
                    "tanh({x:e}): {W} lanes {y:e}, libm {:e}",
                    x.tanh()
                );
            }
        }
    }

    /// Every lane, of both widths, is libm's `tanh` to the bit (on this machine's glibc,
    /// which the committed policies were computed with): at the branch edges and their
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
            COMMON_BELOW,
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
        // The common range of `tanh_mostly_common`'s shorter path, where every lane of
        // a register is of it far more often than among the draws above.
        for i in 0..2_000_000 {
            let x = if i % 2 == 0 {
                rng.random_range(-COMMON_BELOW..COMMON_BELOW)
            } else {
                2f64.powf(rng.random_range(-55.0..COMMON_BELOW.log2()))
            };
            xs.push(if rng.random_bool(0.5) { -x } else { x });
        }
        xs.truncate(xs.len() / 8 * 8);
        // SAFETY: `available` has checked the CPU's features.
        check(&xs, |x| unsafe { ymm::tanh_x4(x) });
        check(&xs, |x| unsafe { ymm::tanh_mostly_common_x4(x) });
        if is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx512dq")
            && is_x86_feature_detected!("avx512vl")
        {
            // The wide lanes on every input the narrow ones take, and shifted by four
            // so that every input meets every lane.
            assert!(available_x8());
            // SAFETY: `available_x8` has checked the CPU's features.
            check(&xs, |x| unsafe { zmm::tanh_x8(x) });
            check(&xs[4..xs.len() - 4], |x| unsafe { zmm::tanh_x8(x) });
            check(&xs, |x| unsafe { ymm_vl::tanh_x4(x) });
            check(&xs, |x| unsafe { zmm::tanh_mostly_common_x8(x) });
            check(&xs[4..xs.len() - 4], |x| unsafe {
                zmm::tanh_mostly_common_x8(x)
            });
            check(&xs, |x| unsafe { ymm_vl::tanh_mostly_common_x4(x) });
        }
    }
}
