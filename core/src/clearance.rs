//! Hinted cells certified by how little the sites around them have moved, without counting
//! their neighbourhood again (the skin of a Verlet neighbour list, for Voronoi cells).
//!
//! A hinted cell ([`crate::cell`]'s hinted build) is certified by a count of the sites within
//! its reach `2(R + margin)`: if they are its hinted neighbours alone, no other site cuts it.
//! That count reads the 3×3 block of buckets, about two dozen sites, and took more than a
//! quarter of a hinted evaluation's time. Between two steps of a local search most sites move
//! by a small part of their spacing, so it finds what it found before. This module lets a
//! cell skip it while a bound from an earlier evaluation still holds.
//!
//! **The bound.** With its hint, each cell keeps its *clearance* `B`: at the evaluation
//! before, every site other than the cell's own and its hinted neighbours was at least `B`
//! from the cell's site. The workspace keeps those sites (the *snapshot*). Now let `δ` be the
//! largest displacement since then among the sites in the cell's 3×3 block of buckets, and
//! `g` the distance from the site to the outside of that block. A site other than the hinted
//! ones that is now within reach of the cell is either in the block — then it and the cell's
//! site moved by at most `δ` each, so it is at least `B − 2δ` away — or outside it, at least
//! `g` away. So if `min(B − 2δ, g)` exceeds the reach, the count would find the hinted
//! neighbours alone: the cell is certified (`Drift::clears`), and `min(B − 2δ, g)` is its
//! clearance now, which it keeps for the next evaluation (`Drift::carried`).
//!
//! **Where `B` comes from.** A count that certifies a cell also finds the nearest site of the
//! block beyond the reach: with the block's gap `g` (infinite where the block ends at the
//! grid's edge, beyond which there are no sites), that is a lower bound of the distance to
//! the nearest site other than the hinted ones (`Drift::counted`). A clipped cell has no
//! bound (`−∞`), so its next hinted build counts.
//!
//! **Storage.** The bounds are kept per grid slot with the hints, in the two hint sets, and
//! each hinted evaluation that succeeds makes its sites the snapshot as it makes its hints
//! the ones read next, so bounds and snapshot always belong together. The displacements are
//! measured once per evaluation, as the largest in each bucket's block (`block_drift`).
//!
//! **Rounding.** Distances and displacements are computed in f64 from coordinates, each to a
//! few ulps of the coordinates' magnitude; every bound is lowered, and the test made
//! stricter, by [`ROUNDING_PAD`] of the domain's coordinate scale — far more than those ulps,
//! far less than a site spacing.
//!
//! The bound only decides whether a cell needs the count: a cell it certifies is the one the
//! count, or clipping, certifies, with the same bits ([`crate::canonical`]).

use crate::grid::SiteGrid;

/// Bounds are lowered, and the test made stricter, by this much of the domain's coordinate
/// scale (its bounding box's largest coordinate magnitude plus its extent).
pub const ROUNDING_PAD: f64 = 1e-12;

/// For each bucket of `grid`, the largest displacement since `snapshot` (the sites of the
/// evaluation before) of the sites in its 3×3 block, into `out`; `bucket_of` holds each
/// site's bucket, `scratch` is as long as `out`. Both `sites` and `snapshot` are `x, y`
/// interleaved in site order.
pub(crate) fn block_drift(
    grid: &SiteGrid<'_>,
    sites: &[f64],
    snapshot: &[f64],
    bucket_of: &[u32],
    scratch: &mut [f64],
    out: &mut [f64],
) {
    let (gx, gy) = (grid.dims.0 as usize, grid.dims.1 as usize);
    // Each bucket's own largest into `out`, the row maxima into `scratch`, the column maxima
    // of those into `out`.
    let (own, rows) = (&mut out[..gx * gy], &mut scratch[..gx * gy]);
    own.fill(0.0);
    for ((p, q), &b) in sites
        .chunks_exact(2)
        .zip(snapshot.chunks_exact(2))
        .zip(bucket_of)
    {
        let (dx, dy) = (p[0] - q[0], p[1] - q[1]);
        let d2 = dx * dx + dy * dy;
        let m = &mut own[b as usize];
        *m = if d2 > *m { d2 } else { *m };
    }
    // The 3×3 maximum as a row maximum, then a column maximum of those (squared until then).
    let max = |a: f64, b: f64| if a > b { a } else { b };
    for (row, own) in rows.chunks_exact_mut(gx).zip(own.chunks_exact(gx)) {
        for x in 0..gx {
            let left = own[x.saturating_sub(1)];
            let right = own[(x + 1).min(gx - 1)];
            row[x] = max(max(left, own[x]), right);
        }
    }
    for y in 0..gy {
        let (below, above) = (y.saturating_sub(1), (y + 1).min(gy - 1));
        let (b, r, a) = (
            &rows[below * gx..][..gx],
            &rows[y * gx..][..gx],
            &rows[above * gx..][..gx],
        );
        for (x, o) in own[y * gx..][..gx].iter_mut().enumerate() {
            *o = libm::sqrt(max(max(b[x], r[x]), a[x]));
        }
    }
}

/// One evaluation's displacements since the snapshot, per bucket of its grid: how they
/// certify cells and what bounds the cells leave for the next evaluation.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Drift<'a> {
    /// The largest displacement of the sites of each bucket's 3×3 block ([`block_drift`]);
    /// empty if there is no snapshot (no hints), when no cell is certified by a bound.
    buckets: &'a [f64],
    /// The rounding pad, absolute.
    pad: f64,
}

impl<'a> Drift<'a> {
    /// No snapshot: no cell is certified by a bound.
    pub(crate) const NONE: Drift<'static> = Drift {
        buckets: &[],
        pad: 0.0,
    };

    /// The drift of [`block_drift`]'s `buckets`, for a domain of coordinate scale `scale`.
    pub(crate) fn new(buckets: &'a [f64], scale: f64) -> Self {
        Drift {
            buckets,
            pad: ROUNDING_PAD * scale,
        }
    }

    /// The clearance now of a cell of a site in bucket `(bx, by)` whose clearance was `bound`
    /// and whose 3×3 block's gap is `gap`: `min(B − 2δ, g)`, lowered by the pad (`−∞` without
    /// a snapshot).
    #[inline(always)]
    pub(crate) fn carried(
        &self,
        grid: &SiteGrid<'_>,
        (bx, by): (i32, i32),
        bound: f64,
        gap: f64,
    ) -> f64 {
        if self.buckets.is_empty() {
            return f64::NEG_INFINITY;
        }
        let delta = self.buckets[(by * grid.dims.0 + bx) as usize];
        let moved = bound - 2.0 * delta;
        (if moved < gap { moved } else { gap }) - self.pad
    }

    /// True if a cell whose clearance now ([`Drift::carried`]) is `clearance` is certified for
    /// `reach`: every site other than its hinted neighbours is farther than that.
    #[inline(always)]
    pub(crate) fn clears(&self, clearance: f64, reach: f64) -> bool {
        clearance > reach + self.pad
    }

    /// The clearance of a cell whose nearest site other than its hinted neighbours is
    /// `nearest` away now (as computed).
    #[inline(always)]
    pub(crate) fn counted(&self, nearest: f64) -> f64 {
        nearest - self.pad
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::executor::Sequential;
    use crate::geometry::Aabb;
    use crate::grid::{bucket_capacity, GridBuffers};
    use glam::DVec2;

    /// `f` on the grid of 64 sites on an 8×8 lattice of the unit square, site 0 moved by
    /// `by`, and each bucket's block drift since the lattice.
    fn with_drift(by: DVec2, f: impl FnOnce(&SiteGrid<'_>, &[f64])) {
        let n = 64;
        let sites: [f64; 128] = core::array::from_fn(|k| {
            let (i, axis) = (k / 2, k % 2);
            let c = if axis == 0 { i % 8 } else { i / 8 };
            (c as f64 + 0.5) / 8.0
        });
        let mut moved = sites;
        moved[0] += by.x;
        moved[1] += by.y;
        let mut bucket_start = [0u32; bucket_capacity(64) + 1];
        let (mut order, mut bucket_of, mut positions) = ([0u32; 64], [0u32; 64], [0.0; 128]);
        let grid = SiteGrid::build(
            &Sequential,
            Aabb::new(DVec2::ZERO, DVec2::ONE),
            None,
            None,
            &moved,
            GridBuffers {
                bucket_start: &mut bucket_start,
                order: &mut order,
                positions: &mut positions,
                bucket_of: &mut bucket_of[..n],
            },
        );
        let (mut scratch, mut out) = ([0.0; bucket_capacity(64)], [0.0; bucket_capacity(64)]);
        block_drift(&grid, &moved, &sites, &bucket_of, &mut scratch, &mut out);
        f(&grid, &out);
    }

    #[test]
    fn a_move_is_felt_in_the_blocks_around_its_bucket_only() {
        with_drift(DVec2::new(0.01, 0.0), |grid, drift| {
            let (gx, gy) = grid.dims;
            let own = grid.bucket_coords(DVec2::new(0.0725, 0.0625));
            for by in 0..gy {
                for bx in 0..gx {
                    let near = (bx - own.0).abs() <= 1 && (by - own.1).abs() <= 1;
                    let d = drift[(by * gx + bx) as usize];
                    assert!(
                        if near {
                            (d - 0.01).abs() < 1e-15
                        } else {
                            d == 0.0
                        },
                        "bucket ({bx}, {by}): {d}"
                    );
                }
            }
        });
    }

    #[test]
    fn a_bound_clears_while_the_sites_near_it_stay() {
        with_drift(DVec2::new(0.01, 0.0), |grid, drift| {
            let d = Drift::new(drift, 2.0);
            let far = grid.bucket_coords(DVec2::new(0.9, 0.9));
            let near = grid.bucket_coords(DVec2::new(0.1, 0.1));
            // Far from the move the bound stands (less the pad); near it, it loses 2δ.
            let c = d.carried(grid, far, 0.3, f64::INFINITY);
            assert!(c < 0.3 && c > 0.3 - 1e-11);
            assert!(d.clears(c, 0.29) && !d.clears(c, 0.3));
            let c = d.carried(grid, near, 0.3, f64::INFINITY);
            assert!(c < 0.28 && c > 0.28 - 1e-11);
            assert!(!d.clears(c, 0.29));
            // The block's gap bounds it too, and a counted bound is the distance.
            assert!(d.carried(grid, far, 0.3, 0.1) < 0.1);
            assert!(d.counted(0.2) < 0.2 && d.counted(0.2) > 0.2 - 1e-11);
        });
    }

    #[test]
    fn without_a_snapshot_nothing_clears() {
        with_drift(DVec2::ZERO, |grid, _| {
            let c = Drift::NONE.carried(grid, (0, 0), f64::MAX, f64::INFINITY);
            assert!(!Drift::NONE.clears(c, 0.0));
        });
    }
}
