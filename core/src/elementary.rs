//! `exp(x)` and `sin(πx)` for the built-in densities, in plain `f64` arithmetic.
//!
//! Quadrature evaluates ρ at every point of every cell: for Lu's ρ1 and ρ2 that was half the
//! time of a whole MCM run in `libm`'s `exp` and a third in its `sin` (most of it the general
//! argument reduction `rem_pio2`, which `sin(πx)` does not need). These are branch-free and
//! inline into the quadrature loop, so the points of a rule overlap in the pipeline.
//!
//! Both are deterministic (fixed operation order, no fused multiply-add, the same bits on every
//! machine) and within a few ulps of the true value (tested against `libm`); arguments outside
//! the ranges below fall back to `libm`.

/// `e^x`, within 2 ulps for `|x| < 708` (and `libm::exp` beyond, NaN included).
///
/// `x = k·ln 2 + r` with `|r| ≤ ln(2)/2` (Cody–Waite: `ln 2` in two parts, the first with
/// trailing zeros so `k·LN2_HI` is exact), then `e^r` by its Taylor polynomial of degree 13
/// (truncation below 1e-17 relative), evaluated by Estrin's scheme (a shallow tree instead of
/// Horner's chain of 13 dependent steps), and `2^k` put into the exponent bits.
#[inline(always)]
pub(crate) fn exp(x: f64) -> f64 {
    if !(x > -EXP_RANGE && x < EXP_RANGE) {
        return libm::exp(x);
    }
    exp_unchecked(x)
}

/// Bound of [`exp`]'s own range: `|x| < EXP_RANGE`.
pub(crate) const EXP_RANGE: f64 = 708.0;

/// [`exp`] without the range test: the bits of [`exp`] for `|x| < EXP_RANGE`, garbage beyond.
/// Straight-line code (no branch, no float-to-integer conversion), so that a loop of it runs
/// in SIMD lanes.
#[inline(always)]
pub(crate) fn exp_unchecked(x: f64) -> f64 {
    // ln 2 = LN2_HI + LN2_LO, LN2_HI with its low 32 bits zero.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    const LOG2_E: f64 = core::f64::consts::LOG2_E;
    let shifted = x * LOG2_E + SHIFT;
    let kf = shifted - SHIFT;
    let r = (x - kf * LN2_HI) - kf * LN2_LO;
    let c = &EXP_TAYLOR;
    let (r2, a0, a1, a2, a3, a4, a5, a6) = (
        r * r,
        c[0] + c[1] * r,
        c[2] + c[3] * r,
        c[4] + c[5] * r,
        c[6] + c[7] * r,
        c[8] + c[9] * r,
        c[10] + c[11] * r,
        c[12] + c[13] * r,
    );
    let r4 = r2 * r2;
    let (b0, b1, b2) = (a0 + a1 * r2, a2 + a3 * r2, a4 + a5 * r2);
    let (d0, d1) = (b0 + b1 * r4, b2 + a6 * r4);
    let poly = d0 + d1 * (r4 * r4);
    // |k| ≤ 1022 here, so 2^k is a normal number. `shifted` is SHIFT + k exactly, so its low
    // bits minus SHIFT's are k in two's complement.
    let k = shifted.to_bits().wrapping_sub(SHIFT.to_bits());
    poly * f64::from_bits(k.wrapping_add(1023) << 52)
}

/// `sin(πx)`, within a few ulps for `|x| < 2^50` (and `libm::sin(π·x)` beyond).
///
/// `x = n + r` with `n` the nearest integer and `|r| ≤ 1/2` (exact), `sin(πx) = (−1)^n
/// sin(πr)`, and `sin(πr)` by its Taylor polynomial in `r` of degree 23 (truncation below
/// 1e-20), by Estrin's scheme in `r²`.
#[inline(always)]
pub(crate) fn sin_pi(x: f64) -> f64 {
    // NaN and ±∞ fail the test too.
    let in_range = libm::fabs(x) < SIN_PI_RANGE;
    if !in_range {
        return libm::sin(core::f64::consts::PI * x);
    }
    sin_pi_unchecked(x)
}

/// Bound of [`sin_pi`]'s own range, 2^50: `x − n` is exact and `n`'s parity is the last bit of
/// `x + SHIFT`.
pub(crate) const SIN_PI_RANGE: f64 = 1.125_899_906_842_624e15;

/// [`sin_pi`] without the range test: its bits for `|x| < SIN_PI_RANGE`, garbage beyond.
/// Straight-line code, as [`exp_unchecked`].
#[inline(always)]
pub(crate) fn sin_pi_unchecked(x: f64) -> f64 {
    let shifted = x + SHIFT;
    let nf = shifted - SHIFT;
    let r = x - nf;
    let z = r * r;
    let c = &SIN_PI_TAYLOR;
    let (a0, a1, a2, a3, a4, a5) = (
        c[0] + c[1] * z,
        c[2] + c[3] * z,
        c[4] + c[5] * z,
        c[6] + c[7] * z,
        c[8] + c[9] * z,
        c[10] + c[11] * z,
    );
    let z2 = z * z;
    let z4 = z2 * z2;
    let (b0, b1, b2) = (a0 + a1 * z2, a2 + a3 * z2, a4 + a5 * z2);
    let poly = (b0 + b1 * z4) + b2 * (z4 * z4);
    let s = r * poly;
    // (−1)^n by the parity of n (SHIFT's last bit is 0), without a branch.
    let odd = shifted.to_bits() & 1;
    f64::from_bits(s.to_bits() ^ (odd << 63))
}

/// `1.5·2^52`: for `|x| < 2^51`, `x + SHIFT` has no fraction bits, so it is `SHIFT` plus `x`
/// rounded to the nearest integer (ties to even), and subtracting `SHIFT` again gives that
/// integer exactly.
const SHIFT: f64 = 6_755_399_441_055_744.0;

/// `1/k!` for `k = 0..14`.
const EXP_TAYLOR: [f64; 14] = {
    let mut c = [1.0; 14];
    let mut k = 1;
    while k < 14 {
        c[k] = c[k - 1] / k as f64;
        k += 1;
    }
    c
};

/// `(−1)^k π^(2k+1)/(2k+1)!` for `k = 0..12`: `sin(πr) = r·Σ c_k r^(2k)`.
const SIN_PI_TAYLOR: [f64; 12] = {
    let pi = core::f64::consts::PI;
    let mut c = [pi; 12];
    let mut k = 1;
    while k < 12 {
        c[k] = -c[k - 1] * pi * pi / ((2 * k) as f64 * (2 * k + 1) as f64);
        k += 1;
    }
    c
};

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in ulps between two finite doubles of the same sign.
    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn exp_is_within_two_ulps_of_libm() {
        let mut worst = 0;
        let mut x = -707.999;
        while x < 707.999 {
            for dx in [0.0, 1e-9, 0.346_573_590_279_972_65, 0.5] {
                let y = x + dx;
                worst = worst.max(ulps(exp(y), libm::exp(y)));
            }
            x += 0.013_7;
        }
        for y in [
            0.0, -0.0, 1e-300, -1e-300, 0.5, -0.5, 1.0, -1.0, 700.0, -700.0,
        ] {
            worst = worst.max(ulps(exp(y), libm::exp(y)));
        }
        assert!(worst <= 2, "{worst} ulps");
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-1000.0), 0.0);
        assert_eq!(exp(f64::NEG_INFINITY), 0.0);
        assert!(exp(f64::NAN).is_nan());
        assert_eq!(exp(710.0), f64::INFINITY);
    }

    #[test]
    fn sin_pi_is_within_a_few_ulps_of_the_true_value() {
        // Against libm's sin(πx) where πx rounds well (|x| small), and exact values.
        let mut worst = 0.0f64;
        let mut x = -8.0;
        while x < 8.0 {
            let (a, b) = (sin_pi(x), libm::sin(core::f64::consts::PI * x));
            // libm's argument π·x is itself rounded: up to |π x|·2^-53 of absolute error.
            let slack = libm::fabs(core::f64::consts::PI * x) * f64::EPSILON
                + 4.0 * f64::EPSILON * libm::fabs(b);
            worst = worst.max(libm::fabs(a - b) / slack.max(f64::MIN_POSITIVE));
            x += 0.000_731;
        }
        assert!(worst <= 1.0, "error {worst} of the bound");
        for k in -6..=6 {
            assert_eq!(sin_pi(k as f64), 0.0);
            assert_eq!(sin_pi(k as f64 + 0.5), if k % 2 == 0 { 1.0 } else { -1.0 });
        }
        assert!((sin_pi(1.0 / 6.0) - 0.5).abs() <= 2.0 * f64::EPSILON);
        assert!(sin_pi(f64::NAN).is_nan());
        assert!(sin_pi(f64::INFINITY).is_nan());
    }
}
