//! Problem-sized storage, carved from caller slices (the smoltcp way).
//!
//! A [`Workspace`] is built from one `&mut [f64]` and one `&mut [u32]`; [`Workspace::f64_len`]
//! and [`Workspace::u32_len`] are `const fn`s, so an embedded caller can size `static` arrays
//! at compile time, and the std adapter passes `Vec`s:
//!
//! ```
//! use gersho_core::Workspace;
//! const N: usize = 100;
//! let mut f = [0.0f64; Workspace::f64_len(N)];
//! let mut u = [0u32; Workspace::u32_len(N)];
//! let ws = Workspace::new(&mut f, &mut u);
//! assert_eq!(ws.capacity(), N);
//! ```
//!
//! About 234 bytes per site: sorted positions and per-site results (7 f64), grid buckets,
//! order and flags (≈ 3.5 u32), neighbour lists (CSR, 1 + [`NEIGHBOURS_PER_SITE`] u32), and
//! two sets of hints (each [`crate::canonical::MAX_SIDES`] + 2 u32 and a clearance f64) with
//! the maps between two evaluations' slots (2 u32), the sites of the evaluation before (2
//! f64) and a drift per bucket (≈ 1 f64): the neighbours each cell had at the evaluation
//! before, from which most cells of a local search are rebuilt instead of clipped (see
//! [`Workspace::hinted_cells`]), most of them certified by how little the sites around them
//! have moved since ([`Workspace::cleared_cells`], [`crate::clearance`]).

use crate::canonical::MAX_SIDES;
use crate::grid::bucket_capacity;

/// Neighbour-pool entries reserved per site. The Delaunay graph of `n` points has at most
/// `3n − 6` edges, so its mean degree is below 6; 8 per site leaves room for boundary effects
/// and periodic images. Overflow is a typed error, never a panic.
pub const NEIGHBOURS_PER_SITE: usize = 8;

/// Caller-owned storage for the evaluation of up to `capacity()` sites.
#[derive(Debug)]
pub struct Workspace<'a> {
    pub(crate) f: &'a mut [f64],
    pub(crate) u: &'a mut [u32],
    capacity: usize,
    /// Number of sites of the last successful evaluation (0 before any).
    pub(crate) n: usize,
    /// False after an evaluation that skipped the neighbour lists, boundary flags and spokes
    /// ([`crate::energy::evaluate_moments_on`]).
    pub(crate) topology: bool,
    /// The set of hints written last ([`Layout::hints`]) and its number of sites (0: none).
    pub(crate) hint_set: usize,
    pub(crate) hint_n: usize,
    /// Cells of the last evaluation built from hints, and of those, certified by their
    /// clearance bounds.
    pub(crate) hinted_cells: usize,
    pub(crate) cleared_cells: usize,
}

/// Where each array lives in the two buffers, for `cap` sites.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Layout {
    cap: usize,
}

impl Layout {
    // f64 arrays.
    pub const fn positions(&self) -> (usize, usize) {
        (0, 2 * self.cap)
    }
    pub const fn mass(&self) -> (usize, usize) {
        (2 * self.cap, 3 * self.cap)
    }
    pub const fn first(&self) -> (usize, usize) {
        (3 * self.cap, 5 * self.cap)
    }
    pub const fn energy(&self) -> (usize, usize) {
        (5 * self.cap, 6 * self.cap)
    }
    pub const fn spoke(&self) -> (usize, usize) {
        (6 * self.cap, 7 * self.cap)
    }
    /// The sites of the evaluation that wrote the hints read next ([`crate::clearance`]).
    pub const fn snapshot(&self) -> (usize, usize) {
        (7 * self.cap, 9 * self.cap)
    }
    /// The clearance bounds of the two sets of hints ([`Layout::hints`]), one per slot.
    pub const fn clearances(&self, set: usize) -> (usize, usize) {
        let s = self.snapshot().1 + set * self.cap;
        (s, s + self.cap)
    }
    /// The largest displacement since the snapshot of the sites of each bucket's 3×3 block,
    /// and a scratch as long.
    pub const fn block_drift(&self) -> (usize, usize) {
        let s = self.clearances(1).1;
        (s, s + 2 * bucket_capacity(self.cap))
    }
    // u32 arrays.
    pub const fn buckets(&self) -> (usize, usize) {
        (0, bucket_capacity(self.cap) + 1)
    }
    pub const fn order(&self) -> (usize, usize) {
        let s = self.buckets().1;
        (s, s + self.cap)
    }
    pub const fn slot_of_site(&self) -> (usize, usize) {
        let s = self.order().1;
        (s, s + self.cap)
    }
    pub const fn flags(&self) -> (usize, usize) {
        let s = self.slot_of_site().1;
        (s, s + self.cap)
    }
    pub const fn neighbour_start(&self) -> (usize, usize) {
        let s = self.flags().1;
        (s, s + self.cap + 1)
    }
    pub const fn neighbour_pool(&self) -> (usize, usize) {
        let s = self.neighbour_start().1;
        (s, s + NEIGHBOURS_PER_SITE * self.cap + 64)
    }
    /// The two sets of hints (each: [`MAX_SIDES`] labels and a count per slot, and the
    /// slot of each site), one read while the other is written.
    pub const fn hints(&self, set: usize) -> (usize, usize) {
        let s = self.neighbour_pool().1 + set * HINT_SET_PER_SITE * self.cap;
        (s, s + HINT_SET_PER_SITE * self.cap)
    }
    /// The previous slot of each slot, and the current slot of each previous one.
    pub const fn hint_maps(&self) -> (usize, usize) {
        let s = self.hints(1).1;
        (s, s + 2 * self.cap)
    }
}

/// u32 entries of one set of hints per site: the labels, their count, the site's slot.
const HINT_SET_PER_SITE: usize = MAX_SIDES + 2;

impl<'a> Workspace<'a> {
    /// f64 elements needed for `n` sites.
    pub const fn f64_len(n: usize) -> usize {
        Layout { cap: n }.block_drift().1
    }

    /// u32 elements needed for `n` sites.
    pub const fn u32_len(n: usize) -> usize {
        Layout { cap: n }.hint_maps().1
    }

    /// Bytes needed for `n` sites.
    pub const fn bytes(n: usize) -> usize {
        8 * Self::f64_len(n) + 4 * Self::u32_len(n)
    }

    /// A workspace over the caller's buffers; its capacity is the largest `n` both fit.
    pub fn new(f: &'a mut [f64], u: &'a mut [u32]) -> Self {
        let cap = largest_fitting(f.len() / 11 + 1, |n| {
            Self::f64_len(n) <= f.len() && Self::u32_len(n) <= u.len()
        });
        Workspace {
            f,
            u,
            capacity: cap,
            n: 0,
            topology: false,
            hint_set: 0,
            hint_n: 0,
            hinted_cells: 0,
            cleared_cells: 0,
        }
    }

    /// Most sites this workspace holds.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    pub(crate) fn layout(&self) -> Layout {
        Layout { cap: self.capacity }
    }

    /// Number of sites of the last evaluation.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True before the first evaluation.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// How many cells of the last evaluation were built from the neighbours their sites had at
    /// the evaluation before, instead of by clipping. Interior cells of convex domains are, when
    /// those neighbours still bound them (most cells between two steps of a local search); the
    /// result has the same bits either way, so this is only a figure of speed.
    pub fn hinted_cells(&self) -> usize {
        self.hinted_cells
    }

    /// How many of [`Workspace::hinted_cells`] were certified without a count of the sites
    /// around them, because no site had moved far enough since their last count to reach them
    /// ([`crate::clearance`]). Also only a figure of speed.
    pub fn cleared_cells(&self) -> usize {
        self.cleared_cells
    }

    /// Drops the hints: the next evaluation clips every cell, as in a fresh workspace (the
    /// result is the same either way; for timing the clipping itself).
    pub fn forget_hints(&mut self) {
        self.hint_n = 0;
    }

    /// True if the last evaluation computed the topology ([`Workspace::neighbours`],
    /// [`Workspace::touches_boundary`], [`Workspace::mean_spoke`]): every evaluation does
    /// except [`crate::energy::evaluate_moments_on`]'s, after which they mean nothing (the
    /// neighbour lists are empty).
    pub fn has_topology(&self) -> bool {
        self.topology
    }

    fn f_range(&self, r: (usize, usize)) -> &[f64] {
        &self.f[r.0..r.1]
    }

    fn u_range(&self, r: (usize, usize)) -> &[u32] {
        &self.u[r.0..r.1]
    }

    /// Mass `m_i = ∫_{Ω_i} ρ` of each cell of the last evaluation.
    pub fn masses(&self) -> &[f64] {
        &self.f_range(self.layout().mass())[..self.n]
    }

    /// Energy `∫_{Ω_i} ρ|x − x_i|²` of each cell.
    pub fn cell_energies(&self) -> &[f64] {
        &self.f_range(self.layout().energy())[..self.n]
    }

    /// `∫_{Ω_i} ρ(x − x_i)` of cell `i` (so `c_i = x_i + first/m_i`).
    pub fn first_moment(&self, i: usize) -> (f64, f64) {
        let f = self.f_range(self.layout().first());
        (f[2 * i], f[2 * i + 1])
    }

    /// Mean distance from site `i` to the vertices of its cell (Lu 2012 §4's `w_i`).
    pub fn mean_spoke(&self, i: usize) -> f64 {
        debug_assert!(
            self.topology,
            "mean_spoke after an evaluation without topology"
        );
        self.f_range(self.layout().spoke())[i]
    }

    /// The neighbours of site `i` (sites sharing an edge with its cell), in edge order.
    pub fn neighbours(&self, i: usize) -> &[u32] {
        debug_assert!(
            self.topology,
            "neighbours after an evaluation without topology"
        );
        let slot = self.u_range(self.layout().slot_of_site())[i] as usize;
        let start = self.u_range(self.layout().neighbour_start());
        let pool = self.u_range(self.layout().neighbour_pool());
        &pool[start[slot] as usize..start[slot + 1] as usize]
    }

    /// True if the cell of site `i` has an edge on the domain boundary.
    pub fn touches_boundary(&self, i: usize) -> bool {
        debug_assert!(
            self.topology,
            "touches_boundary after an evaluation without topology"
        );
        self.u_range(self.layout().flags())[i] & 1 != 0
    }
}

/// The largest `n < upper` with `fits(n)`, for buffer lengths that grow with `n` (by
/// bisection); 0 if none.
pub(crate) fn largest_fitting(upper: usize, fits: impl Fn(usize) -> bool) -> usize {
    let (mut lo, mut hi) = (0usize, upper);
    while lo + 1 < hi {
        let mid = lo + (hi - lo) / 2;
        if fits(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    if fits(lo) {
        lo
    } else {
        0
    }
}
