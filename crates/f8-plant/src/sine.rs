//! A branch-free `sin` for the altitude rate `V sin(theta - alpha)`, so that the
//! batch loop with quadratures still vectorises (a call to libm's `sin` does not).
//!
//! fdlibm's kernels on [-pi/4, pi/4] after a Cody-Waite reduction by pi/2, the
//! quadrant picked by selects. Within 2 ulp of `f64::sin` for |x| < 1e5 rad (where
//! |sin x| > 1e-4; to 1e-20 absolute below), and the plant never sees more than a few
//! rad before a flight diverges; NaN and +-inf give NaN. It is the crate's only sine,
//! so `Plant` and `Batch` agree bit for bit.

// The constants are quoted digit for digit as fdlibm publishes them.
#![allow(clippy::excessive_precision)]

/// 1.5 * 2^52: adding and subtracting it rounds to the nearest integer (|y| < 2^51),
/// and the integer's low bits are then the low bits of the sum's mantissa.
const ROUND: f64 = 6_755_399_441_055_744.0;
/// pi/2 as its first 33 bits plus the rest, so that k * PIO2_HI is exact.
const PIO2_HI: f64 = 1.570_796_326_734_125_614_17;
const PIO2_LO: f64 = 6.077_100_506_506_192_249_32e-11;

const S1: f64 = -1.666_666_666_666_663_243_48e-01;
const S2: f64 = 8.333_333_333_322_489_461_24e-03;
const S3: f64 = -1.984_126_982_985_794_931_34e-04;
const S4: f64 = 2.755_731_370_707_006_767_89e-06;
const S5: f64 = -2.505_076_025_340_686_341_95e-08;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-02;
const C2: f64 = -1.388_888_888_887_410_957_49e-03;
const C3: f64 = 2.480_158_728_947_672_941_78e-05;
const C4: f64 = -2.755_731_435_139_066_330_35e-07;
const C5: f64 = 2.087_572_321_298_174_827_90e-09;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

#[inline(always)]
pub(crate) fn sin(x: f64) -> f64 {
    let shifted = x * std::f64::consts::FRAC_2_PI + ROUND;
    let quadrant = shifted.to_bits();
    let k = shifted - ROUND;
    let r = (x - k * PIO2_HI) - k * PIO2_LO;
    let z = r * r;
    let sin_r = r + (r * z) * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    let cos_r =
        (1.0 - 0.5 * z) + (z * z) * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
    // Quadrant k mod 4: sin, cos, -sin, -cos.
    let v = if quadrant & 1 == 0 { sin_r } else { cos_r };
    let sign = (quadrant & 2) << 62;
    f64::from_bits(v.to_bits() ^ sign)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn exact_where_it_must_be() {
        assert_eq!(sin(0.0), 0.0);
        assert!(sin(f64::NAN).is_nan() && sin(f64::INFINITY).is_nan());
        assert!(sin(f64::NEG_INFINITY).is_nan());
        for k in -8..=8 {
            let x = k as f64 * std::f64::consts::FRAC_PI_2;
            assert!((sin(x) - x.sin()).abs() < 1e-15, "{x}");
        }
    }

    proptest! {
        #[test]
        fn matches_libm(x in prop_oneof![-4.0..4.0f64, -1e5..1e5f64, -1e-3..1e-3f64]) {
            let (got, want) = (sin(x), x.sin());
            // 2 ulp, counted in ulps of at least 1e-4: the reduction by an
            // 118-bit pi/2 leaves ~1e-21 absolute near the zeros of large arguments.
            let tol = 2.0 * f64::EPSILON * want.abs().max(1e-4);
            prop_assert!((got - want).abs() <= tol, "sin({x}) = {got}, libm {want}");
            prop_assert!(got.abs() <= 1.0);
        }
    }
}
