//! Interior cells rebuilt from their neighbours, so that their bits do not depend on how the
//! neighbours were found.
//!
//! A cell clipped nearest-first has vertices whose last bits depend on the order of the cuts,
//! transient ones included. A cell found from the neighbours of the previous evaluation (see
//! [`crate::cell::CellBuilder`]'s hinted build) would differ from it there. So every interior
//! cell of a convex domain whose outline is well conditioned is rebuilt from its cyclic
//! sequence of neighbours alone: vertex `k` is the intersection of the bisectors of neighbours
//! `k − 1` and `k`, by one fixed formula, from the neighbour in the lowest grid slot on. Its
//! bits then depend only on the sites and the sequence.
//!
//! **Why the sequence is the same both ways.** The rebuild accepts a sequence only if every
//! turn of the outline is at least [`MIN_SINE`] and every edge is longer than
//! [`MARGIN`]` · (R + |x_i|)` (`R` the largest vertex distance, `|x_i|` the site's coordinate
//! magnitude). The hinted build also asks that every other site's bisector miss the cell by that
//! margin, and the cell lie inside the domain by it. The clipper's vertices are within a few
//! hundred ulps of `R + |x_i|` of the true ones at such turns (its snapping tolerance is 32
//! ulps), far below the margin, so it keeps exactly these edges, in this order, and nothing
//! else: both ways give the same sequence, hence the same rebuilt cell, bit for bit.

use glam::DVec2;

use crate::cell::is_site_label;
use crate::clip::Polygon;

/// Most edges of a rebuilt cell (more go without: the clipped polygon is kept as it is).
pub const MAX_SIDES: usize = 8;

/// Smallest sine of a turn of a rebuilt outline (`1e-3`, about 0.06°): at a flatter one
/// the vertex, the intersection of two nearly parallel lines, is ill conditioned.
pub const MIN_SINE: f64 = 1e-3;

/// Shortest edge of a rebuilt cell, and the least clearance of every other site's bisector
/// and of the domain's boundary, relative to `R + |x_i|`.
pub const MARGIN: f64 = 1e-8;

/// The bisectors of a cell's neighbours: offset `u_k` from the site, `c_k = |u_k|²/2`, so
/// that the half-plane of neighbour `k` is `u_k · x ≤ c_k`.
#[derive(Clone, Copy)]
pub(crate) struct Sides {
    pub(crate) u: [DVec2; MAX_SIDES],
    pub(crate) c: [f64; MAX_SIDES],
    pub(crate) labels: [u32; MAX_SIDES],
    pub(crate) len: usize,
}

impl Sides {
    /// The sides of the neighbours `labels` (grid slots, in edge order) in canonical
    /// rotation, from the lowest slot on; `offset` gives a slot's offset from the site.
    /// `None` if there are fewer than three, more than [`MAX_SIDES`], or a label is not a
    /// site (a boundary or seam edge).
    #[inline(always)]
    pub(crate) fn new(labels: &[u32], offset: impl Fn(u32) -> DVec2) -> Option<Sides> {
        let m = labels.len();
        if !(3..=MAX_SIDES).contains(&m) {
            return None;
        }
        let (mut start, mut lowest) = (0, labels[0]);
        let mut all_sites = true;
        for (k, &l) in labels.iter().enumerate() {
            let lower = l < lowest;
            (start, lowest) = if lower { (k, l) } else { (start, lowest) };
            all_sites &= is_site_label(l);
        }
        if !all_sites {
            return None;
        }
        let mut sides = Sides {
            u: [DVec2::ZERO; MAX_SIDES],
            c: [0.0; MAX_SIDES],
            labels: [0; MAX_SIDES],
            len: m,
        };
        for k in 0..m {
            let l = labels[if start + k >= m {
                start + k - m
            } else {
                start + k
            }];
            let u = offset(l);
            sides.u[k] = u;
            sides.c[k] = 0.5 * u.length_squared();
            sides.labels[k] = l;
        }
        Some(sides)
    }
}

/// The polygon bounded by `sides` in their order, into `out`, if it is well conditioned (see
/// the module docs): every turn counter-clockwise with sine at least [`MIN_SINE`], one turn
/// in all, and every edge longer than [`MARGIN`]` · (R + scale)`. Then the polygon is the
/// intersection of the sides' half-planes. Returns false (with `out` unspecified) otherwise.
///
/// Vertex `k` is the intersection of the lines of sides `k − 1` and `k`. The tests are
/// combined without branches: they nearly always pass, and a branch per test cost more than
/// the test.
#[inline(always)]
pub(crate) fn rebuild(sides: &Sides, scale: f64, out: &mut Polygon) -> bool {
    // (At most MAX_SIDES, as `Sides::new` made it: said so, the indexing below needs no checks.)
    let m = sides.len.min(MAX_SIDES);
    let (u, c) = (&sides.u, &sides.c);
    let mut v = [DVec2::ZERO; MAX_SIDES];
    let mut r2 = 0.0f64;
    // Bit k: whether u_k points into the upper half-plane.
    let mut up = 0u32;
    let mut ok = true;
    for k in 0..m {
        let a = if k == 0 { m - 1 } else { k - 1 };
        let (ua, ub) = (u[a], u[k]);
        let det = ua.x * ub.y - ua.y * ub.x;
        // det = |u_a||u_b| sin θ, and |u|² = 2c.
        ok &= (det > 0.0) & (det * det >= MIN_SINE * MIN_SINE * 4.0 * c[a] * c[k]);
        let inv = 1.0 / det;
        v[k] = DVec2::new(
            (c[a] * ub.y - c[k] * ua.y) * inv,
            (ua.x * c[k] - ub.x * c[a]) * inv,
        );
        let n2 = v[k].length_squared();
        r2 = if n2 > r2 { n2 } else { r2 };
        up |= u32::from(upper(ub)) << k;
    }
    // With every turn in (0, π), the normals wind once round exactly when one step crosses
    // from the lower half-plane to the upper one: bit k of `up` set, bit k − 1 (cyclically)
    // clear.
    let before = ((up << 1) | (up >> m.saturating_sub(1))) & ((1u32 << m) - 1);
    let wraps = (up & !before).count_ones();
    let delta2 = margin_squared(r2, scale);
    for k in 0..m {
        let next = if k + 1 == m { 0 } else { k + 1 };
        // Edge k runs along its line counter-clockwise: direction (−u_y, u_x), of length |u|.
        let along = DVec2::new(-u[k].y, u[k].x).dot(v[next] - v[k]);
        ok &= (along > 0.0) & (along * along > delta2 * 2.0 * c[k]);
    }
    if !ok || wraps != 1 {
        return false;
    }
    out.set_first(&v, &sides.labels, m, r2);
    true
}

/// `(MARGIN · (R + scale))²`, bounded above by `2·MARGIN²·(R² + scale²)`: the margin squared,
/// without a square root.
#[inline(always)]
pub(crate) fn margin_squared(r2: f64, scale: f64) -> f64 {
    2.0 * MARGIN * MARGIN * (r2 + scale * scale)
}

/// True for directions in the upper half-plane, the positive x axis included.
#[inline(always)]
fn upper(u: DVec2) -> bool {
    (u.y > 0.0) | ((u.y == 0.0) & (u.x > 0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hexagon_sides(scale: f64) -> Sides {
        let labels = [5, 9, 2, 7, 3, 8];
        let offsets: [DVec2; 6] = core::array::from_fn(|k| {
            let a = core::f64::consts::FRAC_PI_3 * k as f64;
            DVec2::new(libm::cos(a), libm::sin(a)) * scale
        });
        Sides::new(&labels, |l| {
            offsets[labels.iter().position(|&x| x == l).unwrap()]
        })
        .unwrap()
    }

    #[test]
    fn a_regular_hexagon_is_rebuilt_from_its_lowest_label() {
        let sides = hexagon_sides(1.0);
        assert_eq!(sides.labels[..6], [2, 7, 3, 8, 5, 9]);
        let mut out = Polygon::new();
        assert!(rebuild(&sides, 0.0, &mut out));
        assert_eq!(out.len(), 6);
        let r = 1.0 / libm::sqrt(3.0);
        for v in out.vertices() {
            assert!((v.length() - r).abs() < 1e-15);
        }
        assert!(
            (crate::geometry::signed_area(out.vertices()) - 0.5 * libm::sqrt(3.0)).abs() < 1e-15
        );
    }

    #[test]
    fn clockwise_doubly_wound_or_flat_outlines_are_refused() {
        let mut out = Polygon::new();
        let sides = hexagon_sides(1.0);
        let mut reversed = sides;
        reversed.u[..6].reverse();
        reversed.c[..6].reverse();
        assert!(!rebuild(&reversed, 0.0, &mut out));
        // Twice round: the normals of a five-pointed star, turning 144° at each corner.
        let star_labels = [0, 1, 2, 3, 4];
        let star = Sides::new(&star_labels, |l| {
            let a = 2.0 * core::f64::consts::TAU / 5.0 * l as f64;
            DVec2::new(libm::cos(a), libm::sin(a))
        })
        .unwrap();
        assert!(!rebuild(&star, 0.0, &mut out));
        // A near-straight turn: a fourth site almost on the line of another's bisector.
        let flat_labels = [0, 1, 2, 3];
        let dirs = [0.0, 1e-5, 2.0, 4.0];
        let flat = Sides::new(&flat_labels, |l| {
            let a = dirs[l as usize];
            DVec2::new(libm::cos(a), libm::sin(a))
        })
        .unwrap();
        assert!(!rebuild(&flat, 0.0, &mut out));
    }

    #[test]
    fn boundary_labels_and_short_lists_are_not_rebuilt() {
        assert!(Sides::new(&[1, 2], |_| DVec2::X).is_none());
        assert!(Sides::new(&[1, 2, crate::clip::BOUNDARY], |_| DVec2::X).is_none());
        assert!(Sides::new(&[0; MAX_SIDES + 1], |_| DVec2::X).is_none());
    }
}
