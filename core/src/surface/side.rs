//! Which side of two sites' bisector a triangle's corner lies on, to the last bit where the
//! fast value cannot tell: `(c − m)·d` for `m` the sites' midpoint and `d = x_b − x_a`, that
//! is `(|c − x_a|² − |c − x_b|²)/2`, summed from error-free products and sums (Dekker's
//! split, Knuth's two-sum) and rounded once (Ogita, Rump and Oishi's `Sum2`: as if in twice
//! the working precision, then rounded).
//!
//! The restricted Voronoi diagram decides each pair of sites on each triangle from these
//! corner values ([`super::rvd`]). Three sites' pairwise decisions are consistent (no point
//! is nearer a than b, b than c and c than a) only where the values carry their sign: a
//! pair within rounding of a tie on a triangle (a site and its mirror in the triangle's
//! plane, or two sites closer together than rounding resolves at their distance from the
//! mesh) made the three decisions cyclic and left part of the triangle to no cell.

use glam::DVec3;

use crate::geometry::two_sum;

/// `a` split into halves of 26 bits, `hi + lo = a` (Dekker; for `|a| < 1e300`).
#[inline]
fn split(a: f64) -> (f64, f64) {
    let c = 134_217_729.0 * a; // 2^27 + 1
    let hi = c - (c - a);
    (hi, a - hi)
}

/// `a · b` and its rounding error, exactly for products of normal magnitude (Dekker).
#[inline]
fn two_product(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    let ((ah, al), (bh, bl)) = (split(a), split(b));
    (p, al * bl - (((p - ah * bh) - al * bh) - ah * bl))
}

/// The terms of `(x_b − x_a)·(2c − x_a − x_b)`: at most 36 (six products per axis).
struct Terms {
    t: [f64; 36],
    len: usize,
}

impl Terms {
    fn push_product(&mut self, a: f64, b: f64) {
        let (p, e) = two_product(a, b);
        self.t[self.len] = p;
        self.t[self.len + 1] = e;
        self.len += 2;
    }

    /// The sum, as if in twice the working precision and then rounded (`Sum2`).
    fn sum(&self) -> f64 {
        let (mut s, mut err) = (0.0, 0.0);
        for &t in &self.t[..self.len] {
            let (s2, e) = two_sum(s, t);
            s = s2;
            err += e;
        }
        s + err
    }
}

/// `(|c − x_a|² − |c − x_b|²)/2`, to about the last bit (see the module docs): exactly the
/// negated bits with `a` and `b` swapped, as long as `first` (`x_a` or `x_b`, the same for
/// both orders) says which of the two is subtracted first in `2c − x_a − x_b`.
pub(crate) fn corner_side(c: DVec3, xa: DVec3, xb: DVec3, first: DVec3, second: DVec3) -> f64 {
    let mut terms = Terms {
        t: [0.0; 36],
        len: 0,
    };
    for k in 0..3 {
        // d = x_b − x_a as two terms; w = 2c − first − second as three.
        let (d, de) = two_sum(xb[k], -xa[k]);
        let (w1, e1) = two_sum(2.0 * c[k], -first[k]);
        let (w, e2) = two_sum(w1, -second[k]);
        for x in [d, de] {
            for y in [w, e1, e2] {
                terms.push_product(x, y);
            }
        }
    }
    0.5 * terms.sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_sum_and_two_product_are_exact() {
        let (s, e) = two_sum(1.0, 1e-20);
        assert_eq!((s, e), (1.0, 1e-20));
        let a = 1.0 + f64::EPSILON;
        let (p, e) = two_product(a, a);
        // (1 + ε)² = 1 + 2ε + ε²: the product rounds the ε² away, the error keeps it.
        assert_eq!(
            (p, e),
            (1.0 + 2.0 * f64::EPSILON, f64::EPSILON * f64::EPSILON)
        );
    }

    #[test]
    fn the_side_is_exact_for_sites_far_from_the_corner() {
        // Sites 2^17 from the corner and 2^-27 apart: the side is (2δ − δ²)/2, exactly
        // representable, while |c − x|² alone rounds at 2^-18.
        let (y, delta) = (131_072.0, 2f64.powi(-27));
        let (xa, xb) = (DVec3::new(0.0, y, 0.0), DVec3::new(delta, y, 0.0));
        let c = DVec3::new(1.0, 0.0, 0.0);
        let s = corner_side(c, xa, xb, xa, xb);
        assert_eq!(s, delta - 0.5 * delta * delta);
        let naive = 0.5 * ((c - xa).length_squared() - (c - xb).length_squared());
        assert_ne!(
            naive, s,
            "the naive difference should lose the low bits here"
        );
        // Swapping the sites (with the same order of subtraction) negates the bits.
        assert_eq!(corner_side(c, xb, xa, xa, xb).to_bits(), (-s).to_bits());
    }
}
