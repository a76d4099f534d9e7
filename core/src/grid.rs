//! The spatial index: a uniform bucket grid over the domain's bounding box, in caller buffers,
//! or an implicit k-d tree where no single bucket size suits the sites.
//!
//! Sites are counting-sorted into buckets (about two per bucket where they are spread evenly,
//! four where they are not, decided by the counts); the sorted order is
//! the order cells are computed in, so consecutive cells touch the same memory, and the
//! buckets of one grid row are consecutive slots, so a row of buckets is one contiguous range
//! ([`crate::cell`] visits rings of buckets row by row).
//!
//! CVTs of strongly varying densities (Lu's ρ2 on `sq1`: cells 150 times wider at the corners
//! than in the middle) defeat any one bucket size: the 3×3 blocks of dense buckets hold more
//! than a hundred candidates and sparse cells search rings of empty buckets. For sites whose
//! counts at four per bucket are very uneven (non-periodic domains only), the slots are
//! instead the sites in the order of an implicit k-d tree (median splits on the longer side
//! of each box, leaves of at most eight sites; nothing stored but the order), which
//! [`crate::cell`] searches nearest-first. On a ρ2 CVT of 1024 sites that is a third fewer
//! instructions per cell than the grid and 1.3–1.5 times less time; on uniform random sites
//! the grid is faster (the tree took 1.85 times its instructions at 1e5), so it stays the
//! default.

use glam::DVec2;

use crate::executor::{job_count, runs, Executor};
use crate::geometry::Aabb;

/// Fewest sites worth a job of their own when finding buckets (a few nanoseconds each).
const MIN_SITES_PER_JOB: usize = 8192;

/// Buckets the grid uses for `n` sites (at most; a `const fn` so buffers can be sized statically):
/// room for two sites per bucket, the finest grid the build chooses.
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

/// True if the bucket counts of `n` sites are uneven: the mean count a site sees,
/// `Σc²/n`, exceeds the mean count of an occupied bucket by more than ½. Sites spread
/// evenly (a CVT of a uniform density) give about 0.2–0.3 at two per bucket, uniform random
/// ones 0.7–0.9 (Poisson: `λ + 1` against `λ/(1 − e^{−λ})`), CVTs of Lu's densities 1.3–3.
fn uneven(counts: &[u32], n: usize) -> bool {
    unevenness_above(counts, n, 1, 2)
}

/// True if `Σc²/n − n/occupied > num/den` for the bucket counts `c` of `n` sites, multiplied
/// out by `den·n·occupied`: exact integer arithmetic, so the choice depends on the sites
/// alone, never on rounding or on the executor.
fn unevenness_above(counts: &[u32], n: usize, num: u128, den: u128) -> bool {
    let (mut squares, mut occupied) = (0u128, 0u128);
    for &c in counts {
        squares += u128::from(c) * u128::from(c);
        occupied += u128::from(c > 0);
    }
    let n = n as u128;
    den * squares * occupied > den * n * n + num * n * occupied
}

/// Most sites in a leaf of the k-d tree.
pub(crate) const LEAF: usize = 8;

/// Deepest k-d tree path: the tree halves its ranges, so 64 levels hold any `usize` count.
pub(crate) const TREE_DEPTH: usize = 64;

/// True if the counts at four per bucket are so uneven (Σc²/n − n/occupied above 4) that a
/// k-d tree indexes the sites better than any one bucket size.
fn very_uneven(counts: &[u32], n: usize) -> bool {
    unevenness_above(counts, n, 4, 1)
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
    /// `Some(root box)` when the slots are in k-d tree order instead of bucket order.
    pub(crate) tree: Option<Aabb>,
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
        // About two sites per bucket where the sites are spread evenly, four where they are
        // not. Near a CVT of a uniform density — where the optimisers spend nearly all their
        // evaluations — the 3×3 block then holds the six neighbours among about 18
        // candidates and certifies every cell on its own (the security radius 2R ≈ 1.15
        // spacings is less than the bucket side, √2 spacings): 6,118 instead of 7,368
        // instructions per cell (cachegrind, 20,000 sites in `unit` minimised to ε ≤ 1e-3),
        // about 10 % less time per evaluation at 1e5, 20 % less for a whole MCM run on 2000
        // sites in `oct` and 15 % less per L-BFGS evaluation at 16,000.
        // Uneven sites (uniform random ones, or a CVT of a varying density) reach farther
        // from sparse buckets: with two per bucket three random cells in four also visited
        // the next ring, whose scattered candidates cost more in mispredicted branches (45
        // instead of 36 per cell) than sorting the larger block saves, 9 % more time at 1e5.
        // So the buckets are counted at two per bucket first and, if the counts are uneven,
        // counted again at four.
        let bucket_of = &mut bucket_of[..n];
        let mut per_bucket = 2;
        let (gx, gy, cell, inv_cell) = loop {
            let mut target = (n / per_bucket).max(1);
            if let Some(a) = site_area {
                let at_density = size.x * size.y / (per_bucket as f64 * a);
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
            // The buckets are found once, in parallel: the count and the scatter below read
            // them (finding each twice was a third of the sort's time, all on one thread).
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
            let counts = &mut bucket_start[1..nb + 1];
            counts.fill(0);
            for &b in &*bucket_of {
                counts[b as usize] += 1;
            }
            if per_bucket == 2 && uneven(counts, n) {
                per_bucket = 4;
                continue;
            }
            break (gx, gy, cell, inv_cell);
        };
        let nb = (gx * gy) as usize;
        let tree = (period.is_none() && very_uneven(&bucket_start[1..nb + 1], n)).then_some(bbox);
        let order = &mut order[..n];
        let bucket_start = &mut bucket_start[..nb + 1];
        if tree.is_some() {
            for (k, o) in order.iter_mut().enumerate() {
                *o = k as u32;
            }
            build_tree(sites, order, bbox);
        } else {
            bucket_start[0] = 0;
            for b in 0..nb {
                bucket_start[b + 1] += bucket_start[b];
            }
            for (i, &b) in bucket_of.iter().enumerate() {
                let slot = bucket_start[b as usize] as usize;
                bucket_start[b as usize] += 1;
                order[slot] = i as u32;
            }
        }
        let order = &*order;
        let positions = gather_positions(executor, sites, order, positions);
        if tree.is_none() {
            for b in (1..=nb).rev() {
                bucket_start[b] = bucket_start[b - 1];
            }
            bucket_start[0] = 0;
        }

        SiteGrid {
            origin: bbox.min,
            cell,
            inv_cell,
            dims: (gx, gy),
            period,
            bucket_start,
            order,
            positions,
            tree,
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
    #[inline(always)]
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
        Aabb::new(lo, lo + self.cell).distance_squared(p)
    }
}

/// Writes the sites' positions in slot order (`order[slot]` = site) into `positions`, in
/// parallel: scattered with the order instead, they were most of the sort's time on one thread.
fn gather_positions<'a, E: Executor>(
    executor: &E,
    sites: &[f64],
    order: &[u32],
    positions: &'a mut [f64],
) -> &'a [f64] {
    let n = order.len();
    let positions = &mut positions[..2 * n];
    executor.for_each(
        &mut runs(positions, 2, job_count(executor, n, MIN_SITES_PER_JOB, 2)),
        |(first, positions)| {
            for (p, &i) in positions.chunks_exact_mut(2).zip(&order[*first..]) {
                p.copy_from_slice(&sites[2 * i as usize..2 * i as usize + 2]);
            }
        },
    );
    positions
}

/// The axis a k-d node with box `b` splits: its longer side (the same in the build and the
/// queries, so the tree stores nothing but the order).
#[inline(always)]
pub(crate) fn split_axis(b: &Aabb) -> usize {
    usize::from(b.max.y - b.min.y > b.max.x - b.min.x)
}

/// The boxes of the two children of a k-d node with box `b`, split at `at` on `axis`.
#[inline(always)]
pub(crate) fn split_box(b: &Aabb, axis: usize, at: f64) -> (Aabb, Aabb) {
    let (mut low, mut high) = (*b, *b);
    if axis == 0 {
        low.max.x = at;
        high.min.x = at;
    } else {
        low.max.y = at;
        high.min.y = at;
    }
    (low, high)
}

/// Orders `order` (site indices) as an implicit k-d tree over `bbox`: a range of more than
/// [`LEAF`] slots `lo..hi` has its median `m = lo + (hi − lo)/2` on the longer side of its box,
/// the lower sites in `lo..m` and the higher in `m + 1..hi`, each with its half of the box.
/// Ties are broken by site index and every leaf is sorted by site index, so the order
/// depends on the sites alone, not on how the selection permutes.
fn build_tree(sites: &[f64], order: &mut [u32], bbox: Aabb) {
    let mut stack: heapless::Vec<(usize, usize, Aabb), TREE_DEPTH> = heapless::Vec::new();
    let _ = stack.push((0, order.len(), bbox));
    while let Some((lo, hi, b)) = stack.pop() {
        let range = &mut order[lo..hi];
        if range.len() <= LEAF {
            range.sort_unstable();
            continue;
        }
        let axis = split_axis(&b);
        let key = |i: u32| sites[2 * i as usize + axis];
        let m = range.len() / 2;
        range.select_nth_unstable_by(m, |&a, &c| key(a).total_cmp(&key(c)).then(a.cmp(&c)));
        let (low, high) = split_box(&b, axis, key(range[m]));
        // Pushed high first so the low half is ordered first (the stack stays shallow: each
        // pop pushes two halves of it).
        let _ = stack.push((lo + m + 1, hi, high));
        let _ = stack.push((lo, lo + m, low));
    }
}

#[cfg(test)]
mod tests {
    use super::{uneven, very_uneven};

    #[test]
    fn only_clustered_counts_take_the_tree() {
        // Poisson(4) frequencies per thousand buckets (uniform random sites at four per
        // bucket): Σc²/n − n/occupied ≈ 0.9.
        let per_thousand = [18, 73, 147, 195, 195, 156, 104, 60, 30, 13, 5, 2, 1];
        let mut counts = Vec::new();
        for (c, &f) in per_thousand.iter().enumerate() {
            counts.extend(core::iter::repeat_n(c as u32, f));
        }
        let n: u32 = counts.iter().sum();
        assert!(!very_uneven(&counts, n as usize));
        // A cluster: 10 buckets of 60 sites among 990 of one.
        let mut clustered = vec![60u32; 10];
        clustered.extend(core::iter::repeat_n(1, 990));
        assert!(very_uneven(&clustered, 1590));
    }

    use std::vec;
    use std::vec::Vec;

    #[test]
    fn even_counts_keep_two_per_bucket() {
        assert!(!uneven(&[2; 100], 200));
        // Empty buckets (outside a non-rectangular domain) do not count against evenness.
        let half_empty: Vec<u32> = (0..100).map(|k| if k % 2 == 0 { 0 } else { 2 }).collect();
        assert!(!uneven(&half_empty, 100));
        // Counts of one and three, a spread of ±1 about two: exactly at the bound.
        let ones_and_threes: Vec<u32> = (0..100).map(|k| 1 + 2 * (k % 2)).collect();
        assert!(!uneven(&ones_and_threes, 200));
    }

    #[test]
    fn poisson_counts_take_four_per_bucket() {
        // Bucket counts of uniform random sites at two per bucket: Poisson(2) frequencies
        // per thousand buckets.
        let per_thousand = [135, 271, 271, 180, 90, 36, 12, 3];
        let counts: Vec<u32> = per_thousand
            .iter()
            .enumerate()
            .flat_map(|(c, &k)| core::iter::repeat_n(c as u32, k))
            .collect();
        let n = counts.iter().sum::<u32>() as usize;
        assert!(uneven(&counts, n));
    }
}
