//! A uniform grid of buckets in space, in caller buffers: boxes (a site is a box of one
//! point, a triangle its bounding box) counting-sorted into every cube they meet, and the
//! ring-by-ring search that finds what is nearest a query with a certified lower bound on
//! everything not yet visited.

use glam::DVec3;

/// Grid geometry: `dims` cubes of side `cell` from `origin`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Grid3 {
    origin: DVec3,
    cell: f64,
    inv_cell: f64,
    dims: [usize; 3],
}

/// Buckets a grid sized by [`Grid3::fit`] for `items` may use (room for two per bucket).
pub(crate) const fn bucket_capacity(items: usize) -> usize {
    items / 2 + 8
}

impl Grid3 {
    /// A grid over the box `[lo, hi]` with cubes of side about `target_cell`, grown until it
    /// has at most `max_buckets` buckets.
    pub(crate) fn fit(lo: DVec3, hi: DVec3, target_cell: f64, max_buckets: usize) -> Self {
        let extent = (hi - lo).max(DVec3::ZERO);
        let longest = extent.max_element();
        let mut cell = if target_cell.is_finite() && target_cell > 0.0 {
            target_cell
        } else {
            longest
        };
        if cell.partial_cmp(&0.0) != Some(core::cmp::Ordering::Greater) {
            cell = 1.0;
        }
        // Never finer than a millionth of the box, so the counts below cannot overflow.
        cell = cell.max(longest * 1e-6);
        loop {
            // Enough cubes to cover the box: a point's cube is then where it lies, which
            // the distance bounds of the searches rely on.
            let dims = [0, 1, 2].map(|a| (libm::ceil(extent[a] / cell) as usize).max(1));
            if dims[0].saturating_mul(dims[1]).saturating_mul(dims[2]) <= max_buckets.max(1) {
                return Grid3 {
                    origin: lo,
                    cell,
                    inv_cell: 1.0 / cell,
                    dims,
                };
            }
            cell *= 1.25;
        }
    }

    /// Number of buckets.
    pub(crate) fn buckets(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// The cube holding `p` (points outside the box go to the nearest cube).
    pub(crate) fn cube_of(&self, p: DVec3) -> [usize; 3] {
        let q = (p - self.origin) * self.inv_cell;
        [0, 1, 2].map(|a| {
            let c = q[a];
            if c >= 0.0 {
                (c as usize).min(self.dims[a] - 1)
            } else {
                0
            }
        })
    }

    /// Index of a cube's bucket.
    pub(crate) fn bucket(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// Largest ring around `home` that still holds a cube of the grid.
    pub(crate) fn last_ring(&self, home: [usize; 3]) -> usize {
        (0..3)
            .map(|a| home[a].max(self.dims[a] - 1 - home[a]))
            .max()
            .unwrap_or(0)
    }

    /// A lower bound on the distance from `q` to any point of a bucket in ring `k` or beyond
    /// of `home` (= `cube_of(q)`): the distance from `q` to the outside of the cubes of
    /// rings `< k`, combined with the distance from `q` to the grid's box (a query outside
    /// the box is nearer to its projection onto the box than to any point inside, by the
    /// projection's obtuse angle: `|q − p|² ≥ |q − q'|² + |q' − p|²`).
    pub(crate) fn ring_bound(&self, q: DVec3, home: [usize; 3], k: usize) -> f64 {
        if k == 0 {
            return 0.0;
        }
        let hi = self.origin
            + DVec3::new(
                self.dims[0] as f64,
                self.dims[1] as f64,
                self.dims[2] as f64,
            ) * self.cell;
        let clamped = q.clamp(self.origin, hi);
        let mut inner = f64::INFINITY;
        for a in 0..3 {
            // Faces of the block of rings < k along axis a; a face on the grid's edge bounds
            // nothing (no bucket lies beyond it).
            let lo_cube = home[a] as isize - (k as isize - 1);
            let hi_cube = home[a] + k; // first cube past the block
            if lo_cube > 0 {
                let face = self.origin[a] + lo_cube as f64 * self.cell;
                inner = inner.min(clamped[a] - face);
            }
            if hi_cube < self.dims[a] {
                let face = self.origin[a] + hi_cube as f64 * self.cell;
                inner = inner.min(face - clamped[a]);
            }
        }
        let inner = inner.max(0.0);
        let outside = (q - clamped).length_squared();
        libm::sqrt(outside + inner * inner)
    }

    /// Calls `f` with the bucket of every cube in ring `k` around `home` (the cubes at
    /// Chebyshev distance exactly `k`), in a fixed order.
    pub(crate) fn for_each_bucket_in_ring(
        &self,
        home: [usize; 3],
        k: usize,
        mut f: impl FnMut(usize),
    ) {
        let range = |a: usize| {
            let lo = home[a].saturating_sub(k);
            let hi = (home[a] + k).min(self.dims[a] - 1);
            (lo, hi)
        };
        let (x0, x1) = range(0);
        let (y0, y1) = range(1);
        let (z0, z1) = range(2);
        let ring = |c: usize, h: usize| c.abs_diff(h) == k;
        for z in z0..=z1 {
            let zr = ring(z, home[2]);
            for y in y0..=y1 {
                let yr = zr || ring(y, home[1]);
                if yr {
                    for x in x0..=x1 {
                        f(self.bucket([x, y, z]));
                    }
                } else {
                    // Only the two ends of the row are in the ring.
                    if home[0] >= k {
                        f(self.bucket([home[0] - k, y, z]));
                    }
                    if home[0] + k < self.dims[0] {
                        f(self.bucket([home[0] + k, y, z]));
                    }
                }
            }
        }
    }
}

/// Points counting-sorted into the buckets of a [`Grid3`].
#[derive(Debug)]
pub(crate) struct Buckets<'a> {
    /// `buckets + 1` offsets into `items`.
    start: &'a [u32],
    /// Item indices, bucket by bucket, ascending within a bucket.
    items: &'a [u32],
}

impl<'a> Buckets<'a> {
    /// Sorts the `count` boxes `bounds(i)` into every bucket whose cube they overlap. `start`
    /// needs `grid.buckets() + 1` entries; returns `None` if the entries outnumber `items`.
    pub(crate) fn build_boxes(
        grid: &Grid3,
        count: usize,
        bounds: impl Fn(usize) -> (DVec3, DVec3),
        start: &'a mut [u32],
        items: &'a mut [u32],
    ) -> Option<Self> {
        let b = grid.buckets();
        let start = &mut start[..b + 1];
        start.fill(0);
        let each = |i: usize, f: &mut dyn FnMut(usize)| {
            let (lo, hi) = bounds(i);
            let (c0, c1) = (grid.cube_of(lo), grid.cube_of(hi));
            for z in c0[2]..=c1[2] {
                for y in c0[1]..=c1[1] {
                    for x in c0[0]..=c1[0] {
                        f(grid.bucket([x, y, z]));
                    }
                }
            }
        };
        let mut total = 0usize;
        for i in 0..count {
            each(i, &mut |k| {
                start[k + 1] += 1;
                total += 1;
            });
        }
        if total > items.len() {
            return None;
        }
        for k in 0..b {
            start[k + 1] += start[k];
        }
        for i in 0..count {
            each(i, &mut |k| {
                items[start[k] as usize] = i as u32;
                start[k] += 1;
            });
        }
        for k in (1..=b).rev() {
            start[k] = start[k - 1];
        }
        start[0] = 0;
        Some(Buckets {
            start,
            items: &items[..total],
        })
    }

    /// The items of bucket `k`.
    pub(crate) fn bucket(&self, k: usize) -> &'a [u32] {
        &self.items[self.start[k] as usize..self.start[k + 1] as usize]
    }
}
