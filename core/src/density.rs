//! Densities ρ > 0 over the domain: a trait the caller implements, and SPEC §2's built-ins.

use glam::DVec2;

use crate::elementary::{exp, exp_unchecked, sin_pi, sin_pi_unchecked, EXP_RANGE, SIN_PI_RANGE};

/// A density ρ(x) ≥ 0.
///
/// Implementations must be deterministic and return finite, non-negative values on the domain
/// (a negative or non-finite value is reported as [`crate::Error::BadDensity`]). A density is
/// a pure function of position, shared by the jobs of a parallel evaluation
/// ([`crate::executor`]), hence `Sync`.
pub trait Density: Sync {
    /// True only for ρ ≡ 1: cells then use exact polygon moments and no quadrature.
    const UNIFORM: bool = false;

    /// ρ at `p`.
    fn value(&self, p: DVec2) -> f64;

    /// ρ at `(xs[k], ys[k])` into `out[k]` for every `k` (the three slices have one length, at
    /// most [`crate::quadrature::BATCH`]). The quadrature asks for a triangle's points at once
    /// through this, so that a density can evaluate them in SIMD lanes; an override must give
    /// exactly the bits of [`Density::value`]. The default calls `value` point by point.
    #[inline]
    fn values(&self, xs: &[f64], ys: &[f64], out: &mut [f64]) {
        for ((o, &x), &y) in out.iter_mut().zip(xs).zip(ys) {
            *o = self.value(DVec2::new(x, y));
        }
    }

    /// A length over which ρ changes by a factor of order one (infinite if ρ is a low-degree
    /// polynomial). The quadrature splits every triangle until it is no larger than this, so
    /// large cells (few sites, or low-density regions) are integrated as accurately as small
    /// ones. The split depends only on the triangle's geometry: still a fixed-step rule.
    fn length_scale(&self) -> f64 {
        f64::INFINITY
    }
}

/// ρ ≡ 1.
#[derive(Clone, Copy, Debug, Default)]
pub struct Uniform;

impl Density for Uniform {
    const UNIFORM: bool = true;

    #[inline(always)]
    fn value(&self, _p: DVec2) -> f64 {
        1.0
    }
}

/// Lu's ρ1(x, y) = e^{−20(x²+y²)} + 0.05 sin²(πx) sin²(πy).
#[derive(Clone, Copy, Debug, Default)]
pub struct Rho1;

impl Density for Rho1 {
    /// The Gaussian's width 1/√40.
    fn length_scale(&self) -> f64 {
        0.158_113_883_008_418_97
    }

    #[inline]
    fn value(&self, p: DVec2) -> f64 {
        let s = sin_pi(p.x) * sin_pi(p.y);
        exp(-20.0 * (p.x * p.x + p.y * p.y)) + 0.05 * s * s
    }

    /// Branch-free lanes (the same formulas as [`Rho1::value`]); a batch with any argument
    /// outside the fast range is recomputed point by point.
    #[inline]
    fn values(&self, xs: &[f64], ys: &[f64], out: &mut [f64]) {
        in_lanes(
            xs,
            ys,
            out,
            |p| self.value(p),
            |x, y| {
                let a = -20.0 * (x * x + y * y);
                let s = sin_pi_unchecked(x) * sin_pi_unchecked(y);
                let fast = (a > -EXP_RANGE)
                    & (libm::fabs(x) < SIN_PI_RANGE)
                    & (libm::fabs(y) < SIN_PI_RANGE);
                (exp_unchecked(a) + 0.05 * s * s, fast)
            },
        );
    }
}

/// Lu's ρ2(x, y) = e^{−10(x²+y²)}.
#[derive(Clone, Copy, Debug, Default)]
pub struct Rho2;

impl Density for Rho2 {
    /// The Gaussian's width 1/√20.
    fn length_scale(&self) -> f64 {
        0.223_606_797_749_979
    }

    #[inline]
    fn value(&self, p: DVec2) -> f64 {
        exp(-10.0 * (p.x * p.x + p.y * p.y))
    }

    /// Branch-free lanes (the same formula as [`Rho2::value`]); a batch with any argument
    /// outside the fast range is recomputed point by point.
    #[inline]
    fn values(&self, xs: &[f64], ys: &[f64], out: &mut [f64]) {
        in_lanes(
            xs,
            ys,
            out,
            |p| self.value(p),
            |x, y| {
                let a = -10.0 * (x * x + y * y);
                (exp_unchecked(a), a > -EXP_RANGE)
            },
        );
    }
}

/// [`Density::values`] by a branch-free `lane` that returns ρ and whether its arguments were in
/// its fast range: if any lane was not, the whole batch is recomputed point by point by
/// `value` (the same formulas with their range tests), so the bits are `value`'s either way.
#[inline(always)]
fn in_lanes(
    xs: &[f64],
    ys: &[f64],
    out: &mut [f64],
    value: impl Fn(DVec2) -> f64,
    lane: impl Fn(f64, f64) -> (f64, bool),
) {
    let mut fast = true;
    for ((o, &x), &y) in out.iter_mut().zip(xs).zip(ys) {
        let (rho, in_range) = lane(x, y);
        *o = rho;
        fast &= in_range;
    }
    if !fast {
        for ((o, &x), &y) in out.iter_mut().zip(xs).zip(ys) {
            *o = value(DVec2::new(x, y));
        }
    }
}

impl<D: Density> Density for &D {
    const UNIFORM: bool = D::UNIFORM;

    #[inline(always)]
    fn value(&self, p: DVec2) -> f64 {
        (**self).value(p)
    }

    #[inline(always)]
    fn values(&self, xs: &[f64], ys: &[f64], out: &mut [f64]) {
        (**self).values(xs, ys, out)
    }

    fn length_scale(&self) -> f64 {
        (**self).length_scale()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points of `[−3, 3]²` from a fixed sequence, with non-finite and out-of-range coordinates
    /// at `specials`.
    fn batch(len: usize, seed: u64, specials: &[(usize, f64)]) -> ([f64; 32], [f64; 32]) {
        let (mut xs, mut ys) = ([0.0; 32], [0.0; 32]);
        let mut state = seed;
        let mut next = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 6.0 - 3.0
        };
        for k in 0..len {
            (xs[k], ys[k]) = (next(), next());
        }
        for &(k, v) in specials {
            xs[k] = v;
        }
        (xs, ys)
    }

    fn same_bits_as_value<D: Density>(density: &D) {
        let specials: [&[(usize, f64)]; 5] = [
            &[],
            &[(3, f64::NAN)],
            &[(0, f64::INFINITY)],
            &[(7, 1e300)],
            &[(1, -2e15), (4, 40.0)],
        ];
        for (seed, special) in specials.iter().enumerate() {
            for len in [1, 7, 25, 32] {
                let special: heapless::Vec<(usize, f64), 2> =
                    special.iter().copied().filter(|&(k, _)| k < len).collect();
                let (xs, ys) = batch(len, seed as u64, &special);
                let mut out = [0.0; 32];
                density.values(&xs[..len], &ys[..len], &mut out[..len]);
                for k in 0..len {
                    let one = density.value(DVec2::new(xs[k], ys[k]));
                    assert_eq!(
                        out[k].to_bits(),
                        one.to_bits(),
                        "({}, {}): {} against {one}",
                        xs[k],
                        ys[k],
                        out[k]
                    );
                }
            }
        }
    }

    #[test]
    fn batches_have_the_bits_of_single_points() {
        same_bits_as_value(&Rho1);
        same_bits_as_value(&Rho2);
        same_bits_as_value(&&Rho1);
    }
}
