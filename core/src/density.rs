//! Densities ρ > 0 over the domain: a trait the caller implements, and SPEC §2's built-ins.

use glam::DVec2;

use crate::elementary::{exp, sin_pi};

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
}

impl<D: Density> Density for &D {
    const UNIFORM: bool = D::UNIFORM;

    #[inline(always)]
    fn value(&self, p: DVec2) -> f64 {
        (**self).value(p)
    }

    fn length_scale(&self) -> f64 {
        (**self).length_scale()
    }
}
