//! The spatial index: a uniform bucket grid over the domain's bounding box, in caller buffers.
//!
//! Sites are counting-sorted into buckets (about four per bucket); the sorted order is
//! the order cells are computed in, so consecutive cells touch the same memory, and the
//! buckets of one grid row are consecutive slots, so a row of buckets is one contiguous range
//! ([`crate::cell`] visits rings of buckets row by row).

use glam::DVec2;

use crate::executor::{job_count, runs, Executor};
use crate::geometry::Aabb;

/// Fewest sites worth a job of their own when finding buckets (a few nanoseconds each).
const MIN_SITES_PER_JOB: usize = 8192;

/// Buckets the grid uses for `n` sites (at most; a `const fn` so buffers can be sized statically).
/// (Room for two sites per bucket, more than the grid uses, so workspace sizes stay as they
/// were.)
pub const fn bucket_capacity(n: usize) -> usize {
    n / 2 + 1
}

/// The caller's buffers a [`SiteGrid`] of `n` sites is built in (the caller checks the
/// lengths).
pub(crate) struct GridBuffers<'a, 's> {
    /// `bucket_capacity(n) + 1` entries.
    pub bucket_start: &'a mut [u32],
    /// `n` entries.
    pub order: &'a mut [u32],
    /// `2n` entries.
    pub positions: &'a mut [f64],
    /// `n` entries of scratch, for the build only.
    pub bucket_of: &'s mut [u32],
}

/// Sites sorted into a uniform grid of buckets.
#[derive(Debug)]
pub struct SiteGrid<'a> {
    pub(crate) origin: DVec2,
    pub(crate) cell: DVec2,
    inv_cell: DVec2,
    pub(crate) dims: (i32, i32),
    pub(crate) period: Option<DVec2>,
    bucket_start: &'a [u32],
    order: &'a [u32],
    positions: &'a [f64],
}

impl<'a> SiteGrid<'a> {
    /// Sorts `sites` (x, y pairs, already validated) into buckets over `bbox`, in `buffers`,
    /// finding each site's bucket and gathering the sorted positions in jobs of `executor`
    /// (the sort itself is one stable pass, so the order does not depend on the executor).
    ///
    /// `site_area` is the area per site where the sites lie, if they fill only part of
    /// `bbox` (a band along ∂Ω, a disc): the buckets are then sized to it, up to
    /// [`bucket_capacity`] of them. Sized to `bbox` instead, the buckets of a band holding
    /// a third of the box's sites were three times too full, past what the nearest-first
    /// sorter of [`crate::cell`] holds.
    pub(crate) fn build<E: Executor>(
        executor: &E,
        bbox: Aabb,
        site_area: Option<f64>,
        period: Option<DVec2>,
        sites: &[f64],
        buffers: GridBuffers<'a, '_>,
    ) -> SiteGrid<'a> {
        let GridBuffers {
            bucket_start,
            order,
            positions,
            bucket_of,
        } = buffers;
        let n = sites.len() / 2;
        let size = bbox.size();
        // About four sites per bucket: the 3×3 block around a site (about 36 candidates, sorted
        // nearest-first) then certifies most cells on its own. With two per bucket, three
        // cells in four also visited the next ring, whose scattered candidates cost more in
        // mispredicted branches than sorting the larger block (measured at 1e4 to 1e6 sites).
        let mut target = (n / 4).max(1);
        if let Some(a) = site_area {
            let at_density = size.x * size.y / (4.0 * a);
            if at_density.is_finite() && at_density > target as f64 {
                target = (at_density as usize).min(bucket_capacity(n));
            }
        }
        let aspect = if size.y > 0.0 { size.x / size.y } else { 1.0 };
        let mut gx = libm::round(libm::sqrt(target as f64 * aspect)) as i64;
        gx = gx.clamp(1, target as i64);
        let gy = (target as i64 / gx).max(1);
        let (gx, gy) = (gx as i32, gy as i32);
        let cell = DVec2::new(size.x / gx as f64, size.y / gy as f64);
        let inv_cell = DVec2::new(1.0 / cell.x, 1.0 / cell.y);
        let nb = (gx * gy) as usize;
        // The buckets are found once, in parallel: the count and the scatter below read them
        // (finding each twice was a third of the sort's time, all on one thread).
        let bucket_of = &mut bucket_of[..n];
        executor.for_each(
            &mut runs(bucket_of, 1, job_count(executor, n, MIN_SITES_PER_JOB, 2)),
            |(first, buckets)| {
                let sites = &sites[2 * *first..];
                for (b, p) in buckets.iter_mut().zip(sites.chunks_exact(2)) {
                    let bx = (((p[0] - bbox.min.x) * inv_cell.x) as i32).clamp(0, gx - 1);
                    let by = (((p[1] - bbox.min.y) * inv_cell.y) as i32).clamp(0, gy - 1);
                    *b = (by * gx + bx) as u32;
                }
            },
        );
        let bucket_of = &*bucket_of;
        let bucket_start = &mut bucket_start[..nb + 1];
        bucket_start.fill(0);
        for &b in bucket_of {
            bucket_start[b as usize + 1] += 1;
        }
        for b in 0..nb {
            bucket_start[b + 1] += bucket_start[b];
        }
        let order = &mut order[..n];
        for (i, &b) in bucket_of.iter().enumerate() {
            let slot = bucket_start[b as usize] as usize;
            bucket_start[b as usize] += 1;
            order[slot] = i as u32;
        }
        // The positions are gathered by slot, in parallel: scattered with the order, they
        // were most of the sort's time on one thread.
        let positions = &mut positions[..2 * n];
        let order = &*order;
        executor.for_each(
            &mut runs(positions, 2, job_count(executor, n, MIN_SITES_PER_JOB, 2)),
            |(first, positions)| {
                for (p, &i) in positions.chunks_exact_mut(2).zip(&order[*first..]) {
                    p.copy_from_slice(&sites[2 * i as usize..2 * i as usize + 2]);
                }
            },
        );
        for b in (1..=nb).rev() {
            bucket_start[b] = bucket_start[b - 1];
        }
        bucket_start[0] = 0;

        SiteGrid {
            origin: bbox.min,
            cell,
            inv_cell,
            dims: (gx, gy),
            period,
            bucket_start,
            order,
            positions,
        }
    }

    /// Number of sites.
    #[inline]
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// True if there are no sites.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// Site index stored in `slot` (slots are the sites in bucket order).
    #[inline]
    pub fn site_of_slot(&self, slot: usize) -> usize {
        self.order[slot] as usize
    }

    /// Position of the site in `slot`.
    #[inline]
    pub fn position(&self, slot: usize) -> DVec2 {
        DVec2::new(self.positions[2 * slot], self.positions[2 * slot + 1])
    }

    /// Positions (x, y pairs) of the sites in `slots`.
    #[inline(always)]
    pub(crate) fn positions(&self, slots: core::ops::Range<usize>) -> &[f64] {
        &self.positions[2 * slots.start..2 * slots.end]
    }

    /// Bucket coordinates of a point (clamped into the grid).
    #[inline]
    pub(crate) fn bucket_coords(&self, p: DVec2) -> (i32, i32) {
        let bx = (((p.x - self.origin.x) * self.inv_cell.x) as i32).clamp(0, self.dims.0 - 1);
        let by = (((p.y - self.origin.y) * self.inv_cell.y) as i32).clamp(0, self.dims.1 - 1);
        (bx, by)
    }

    /// The slots of bucket `(bx, by)` (which must be inside the grid).
    #[inline(always)]
    pub(crate) fn bucket_slots(&self, bx: i32, by: i32) -> core::ops::Range<usize> {
        let b = (by * self.dims.0 + bx) as usize;
        self.bucket_start[b] as usize..self.bucket_start[b + 1] as usize
    }

    /// The slots of buckets `bx0..=bx1` of row `by` (all inside the grid): one range, since
    /// the buckets of a row are consecutive.
    #[inline(always)]
    pub(crate) fn row_slots(&self, by: i32, bx0: i32, bx1: i32) -> core::ops::Range<usize> {
        let b0 = (by * self.dims.0 + bx0) as usize;
        let b1 = (by * self.dims.0 + bx1) as usize;
        self.bucket_start[b0] as usize..self.bucket_start[b1 + 1] as usize
    }

    /// The bucket inside the grid that unwrapped bucket `(bx, by)` stands for, and the shift of
    /// its sites' positions (periodic images); `None` outside a non-periodic grid.
    #[inline(always)]
    pub(crate) fn wrap(&self, bx: i32, by: i32) -> Option<(i32, i32, DVec2)> {
        let (gx, gy) = self.dims;
        match self.period {
            None => {
                if bx < 0 || by < 0 || bx >= gx || by >= gy {
                    None
                } else {
                    Some((bx, by, DVec2::ZERO))
                }
            }
            Some(period) => Some((
                bx.rem_euclid(gx),
                by.rem_euclid(gy),
                DVec2::new(
                    bx.div_euclid(gx) as f64 * period.x,
                    by.div_euclid(gy) as f64 * period.y,
                ),
            )),
        }
    }

    /// Squared distance from `p` to the (unwrapped) bucket `(bx, by)`, which may lie outside
    /// the grid.
    #[inline(always)]
    pub(crate) fn distance2_to_bucket(&self, p: DVec2, bx: i32, by: i32) -> f64 {
        let lo = self.origin + DVec2::new(bx as f64 * self.cell.x, by as f64 * self.cell.y);
        let hi = lo + self.cell;
        let dx = (lo.x - p.x).max(p.x - hi.x).max(0.0);
        let dy = (lo.y - p.y).max(p.y - hi.y).max(0.0);
        dx * dx + dy * dy
    }
}
