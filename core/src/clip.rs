//! Convex polygons with a label on every edge, clipped by half-planes (Sutherland–Hodgman).
//!
//! A cell starts as a convex region (the domain, a convex piece of it, or the periodic box around
//! the site) and is cut by the bisector half-plane of each nearby site. Every edge remembers
//! what made it: a site index, [`BOUNDARY`] (the domain's boundary) or [`INTERNAL`] (a seam
//! between two convex pieces of a non-convex domain).
//!
//! **Degenerate input is exact.** A vertex whose signed distance to the clipping line is within
//! a rounding tolerance counts as *on* the line: it is kept, and no sliver edge is made through
//! it. So four co-circular sites (square lattice) give a single Voronoi vertex, not two vertices
//! `1e-17` apart with a spurious diagonal neighbour. The tolerance is 32 ulps of the
//! cell's coordinates, far below any real geometric feature (sites `1e-12` apart, relative,
//! still get their own edge).

use glam::DVec2;

/// Edge label: the edge lies on the domain boundary.
pub const BOUNDARY: u32 = u32::MAX;
/// Edge label: the edge is a seam between two convex pieces of the domain (not a real edge).
pub const INTERNAL: u32 = u32::MAX - 1;
/// Largest label that names a site.
pub const MAX_SITE_LABEL: u32 = u32::MAX - 2;

/// Vertex capacity of one polygon (and of all fragments of one cell).
/// (A power of two: the clipper masks indices with `POLYGON_CAPACITY − 1`.)
pub const POLYGON_CAPACITY: usize = 128;
const _: () = assert!(POLYGON_CAPACITY.is_power_of_two());

/// Relative rounding tolerance used to snap vertices onto clipping lines.
pub const SNAP_TOLERANCE: f64 = 32.0 * f64::EPSILON;

/// A convex polygon (counter-clockwise) with one label per edge; edge `k` runs from vertex `k`
/// to vertex `k + 1`.
#[derive(Clone)]
pub struct Polygon {
    vertices: [DVec2; POLYGON_CAPACITY],
    labels: [u32; POLYGON_CAPACITY],
    len: usize,
    /// Largest squared vertex norm, kept up to date by `push`.
    max_norm2: f64,
    /// Scratch for the signed distances of the polygon being clipped *into* this one.
    distance: [f64; POLYGON_CAPACITY],
}

/// What a clip did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClipOutcome {
    /// No vertex was outside: the polygon is unchanged (and was not copied).
    Unchanged,
    /// The polygon was cut; the result is in the output polygon.
    Cut,
    /// Nothing (of positive area) is left.
    Empty,
}

/// The polygon needed more than [`POLYGON_CAPACITY`] vertices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Overflow;

impl Default for Polygon {
    fn default() -> Self {
        Self::new()
    }
}

impl Polygon {
    /// An empty polygon.
    pub const fn new() -> Self {
        Polygon {
            vertices: [DVec2::ZERO; POLYGON_CAPACITY],
            labels: [0; POLYGON_CAPACITY],
            len: 0,
            max_norm2: 0.0,
            distance: [0.0; POLYGON_CAPACITY],
        }
    }

    /// Makes `self` a copy of `other` (only the used part is copied).
    #[inline]
    pub fn copy_from(&mut self, other: &Polygon) {
        let n = other.len;
        self.vertices[..n].copy_from_slice(&other.vertices[..n]);
        self.labels[..n].copy_from_slice(&other.labels[..n]);
        self.len = n;
        self.max_norm2 = other.max_norm2;
    }

    /// Number of vertices.
    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }

    /// True if there are no vertices.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The vertices.
    #[inline]
    pub fn vertices(&self) -> &[DVec2] {
        &self.vertices[..self.len]
    }

    /// The edge labels (`labels()[k]` labels the edge from vertex `k` to vertex `k + 1`).
    #[inline]
    pub fn labels(&self) -> &[u32] {
        &self.labels[..self.len]
    }

    /// The edge labels, for rewriting in place.
    #[inline]
    pub(crate) fn labels_mut(&mut self) -> &mut [u32] {
        &mut self.labels[..self.len]
    }

    /// The labels of the first eight edges (those past the end unspecified), as a fixed copy.
    #[inline(always)]
    pub(crate) fn first_labels(&self) -> [u32; 8] {
        let mut out = [0; 8];
        out.copy_from_slice(&self.labels[..8]);
        out
    }

    /// Sets the label of edge `k` (no-op past the end).
    #[inline]
    pub fn set_label(&mut self, k: usize, label: u32) {
        if k < self.len {
            self.labels[k] = label;
        }
    }

    /// Removes all vertices.
    #[inline]
    pub fn clear(&mut self) {
        self.len = 0;
        self.max_norm2 = 0.0;
    }

    /// Makes `self` the polygon `vertices − shift` with every edge labelled `label`.
    ///
    /// # Errors
    /// [`Overflow`] past [`POLYGON_CAPACITY`] vertices (`self` is then empty).
    #[inline]
    pub(crate) fn set_translated(
        &mut self,
        vertices: &[DVec2],
        shift: DVec2,
        label: u32,
    ) -> Result<(), Overflow> {
        let n = vertices.len();
        self.clear();
        if n > POLYGON_CAPACITY {
            return Err(Overflow);
        }
        // One pass without the per-vertex checks of `push` (a cell starts this way every time).
        let mut r2 = 0.0f64;
        for (v, &w) in self.vertices[..n].iter_mut().zip(vertices) {
            *v = w - shift;
            r2 = r2.max(v.length_squared());
        }
        self.labels[..n].fill(label);
        self.len = n;
        self.max_norm2 = r2;
        Ok(())
    }

    /// Replaces the polygon by the first `len` of eight vertices and labels (and the largest
    /// squared vertex norm), as fixed copies of all eight (two `memcpy` calls per rebuilt
    /// cell before).
    #[inline(always)]
    pub(crate) fn set_first(
        &mut self,
        vertices: &[DVec2; 8],
        labels: &[u32; 8],
        len: usize,
        max_norm2: f64,
    ) {
        self.vertices[..8].copy_from_slice(vertices);
        self.labels[..8].copy_from_slice(labels);
        self.len = len.min(8);
        self.max_norm2 = max_norm2;
    }

    /// Appends a vertex whose outgoing edge has `label`.
    #[inline]
    pub fn push(&mut self, v: DVec2, label: u32) -> Result<(), Overflow> {
        if self.len == POLYGON_CAPACITY {
            return Err(Overflow);
        }
        self.vertices[self.len] = v;
        self.labels[self.len] = label;
        self.len += 1;
        self.max_norm2 = self.max_norm2.max(v.length_squared());
        Ok(())
    }

    /// Largest squared distance of a vertex from the origin (kept up to date by every writer).
    #[inline]
    pub fn max_norm_squared(&self) -> f64 {
        self.max_norm2
    }

    /// Clips to the half-plane `normal·v ≤ offset` into `out`; new edges get `label`.
    ///
    /// `tolerance` is the snapping distance times `|normal|`: vertices with
    /// `|normal·v − offset| ≤ tolerance` count as on the line. On [`ClipOutcome::Unchanged`]
    /// `out` is not written.
    #[inline]
    pub fn clip(
        &self,
        out: &mut Polygon,
        normal: DVec2,
        offset: f64,
        tolerance: f64,
        label: u32,
    ) -> Result<ClipOutcome, Overflow> {
        self.clip_inlined(out, normal, offset, tolerance, label)
    }

    /// [`Polygon::clip`], inlined into the cell builder's clipping loop (a call cost a
    /// register save and restore on each of the dozen clips of a cell).
    #[inline(always)]
    fn clip_inlined(
        &self,
        out: &mut Polygon,
        normal: DVec2,
        offset: f64,
        tolerance: f64,
        label: u32,
    ) -> Result<ClipOutcome, Overflow> {
        let n = self.len;
        if n > 64 {
            return self.clip_general(out, normal, offset, tolerance, label);
        }
        // Bit k of `outside` / `inside`: vertex k is strictly outside / strictly inside.
        let (mut outside, mut inside) = (0u64, 0u64);
        if n <= 8 {
            // Cells have about six vertices: eight fixed lanes have no loop exit to mispredict,
            // and written as whole-array steps and pairwise trees they compile to packed
            // compares, maxima and sums (per-lane bit shifts compiled to a compare and set per
            // lane and mask). Lanes past `n` hold stale but finite vertices; `DEAD[n]` sends
            // their distances to −∞, so they are never outside (their inside bits are masked).
            let dead = &DEAD[n];
            let d: [f64; 8] =
                core::array::from_fn(|k| normal.dot(self.vertices[k]) - offset - dead[k]);
            out.distance[..8].copy_from_slice(&d);
            // About half the clips that get here change nothing: the max alone decides those.
            if max8(d) <= tolerance {
                return Ok(ClipOutcome::Unchanged);
            }
            // Both masks at once, as a sum of powers of two (exact): bit k outside, bit 8 + k
            // inside.
            let bits: [f64; 8] = core::array::from_fn(|k| {
                let o = if d[k] > tolerance { BIT[k] } else { 0.0 };
                let i = if d[k] < -tolerance {
                    BIT[k] * 256.0
                } else {
                    0.0
                };
                o + i
            });
            // Adding 2⁵² puts the integer sum (< 2¹⁶) in the low mantissa bits.
            let bits = (sum8(bits) + 4_503_599_627_370_496.0).to_bits() as u32;
            outside = u64::from(bits & 0xff);
            inside = u64::from((bits >> 8) & ((1u32 << n) - 1));
        } else {
            for k in 0..n {
                let d = normal.dot(self.vertices[k]) - offset;
                out.distance[k] = d;
                outside |= ((d > tolerance) as u64) << k;
                inside |= ((d < -tolerance) as u64) << k;
            }
        }
        if outside == 0 {
            return Ok(ClipOutcome::Unchanged);
        }
        out.clear();
        if inside == 0 {
            return Ok(ClipOutcome::Empty);
        }
        // Vertices k with k − 1 not outside: the starts of runs of outside vertices. A convex
        // polygon has one run; several (only possible for rounding-level slivers) take the
        // general vertex-by-vertex loop.
        let full = if n == 64 { !0 } else { (1u64 << n) - 1 };
        let prev_out = ((outside << 1) | (outside >> (n - 1))) & full;
        let starts = outside & !prev_out;
        if starts & (starts - 1) != 0 {
            return Ok(self.emit_general(out, tolerance, label));
        }
        let next_out = ((outside >> 1) | (outside << (n - 1))) & full;
        // The outside run is s..=e (cyclically); p and q are the kept vertices around it.
        let s = starts.trailing_zeros() as usize;
        let e = (outside & !next_out).trailing_zeros() as usize;
        let p = if s == 0 { n - 1 } else { s - 1 };
        let q = if e + 1 == n { 0 } else { e + 1 };
        let p_in = inside >> p & 1 != 0;
        let q_in = inside >> q & 1 != 0;
        // The same vertices, labels and order as `emit_general` (which starts at vertex 0):
        // the kept run q..=p, then the crossing on edge p→s if p is strictly inside (new
        // edge), then the crossing on edge e→q if q is strictly inside (rest of edge e).
        // An "on" vertex p starts the new edge itself.
        let d = &out.distance;
        let x_p = intersection(self.vertices[p], self.vertices[s], d[p], d[s]);
        let x_e = intersection(self.vertices[e], self.vertices[q], d[e], d[q]);
        let short = n <= 8;
        let mut m;
        let p_slot;
        if outside & 1 == 0 {
            // Vertex 0 is kept: 0..=p, crossings, then q..n (empty if q = 0).
            m = self.copy_run(out, 0, 0, p + 1, short);
            p_slot = p;
            out.vertices[m] = x_p;
            out.labels[m] = label;
            m += p_in as usize;
            out.vertices[m] = x_e;
            out.labels[m] = self.labels[e];
            m += q_in as usize;
            if q != 0 {
                m = self.copy_run(out, m, q, n, short);
            }
        } else {
            // Vertex 0 is outside, so the kept run q..=p does not wrap.
            out.vertices[0] = x_e;
            out.labels[0] = self.labels[e];
            let base = q_in as usize;
            m = self.copy_run(out, base, q, p + 1, short);
            p_slot = base + p - q;
            out.vertices[m] = x_p;
            out.labels[m] = label;
            m += p_in as usize;
        }
        if !p_in {
            out.labels[p_slot] = label;
        }
        out.len = m;
        out.max_norm2 = if m <= 8 {
            let dead = &DEAD[m];
            max8(core::array::from_fn(|k| {
                out.vertices[k].length_squared() - dead[k]
            }))
        } else {
            out.vertices[..m]
                .iter()
                .fold(0.0f64, |r, v| r.max(v.length_squared()))
        };
        if m < 3 {
            out.clear();
            return Ok(ClipOutcome::Empty);
        }
        Ok(ClipOutcome::Cut)
    }

    /// Copies vertices and labels `from..to` of `self` to `out` at `at`; returns the end.
    ///
    /// `short` (`self.len ≤ 8`): copies a fixed eight slots instead, the ones past the run
    /// being junk that later writes overwrite or that lies past the end, because a fixed-size
    /// copy has no length-dependent branch to mispredict (as `memcpy` of a few bytes does).
    #[inline(always)]
    fn copy_run(&self, out: &mut Polygon, at: usize, from: usize, to: usize, short: bool) -> usize {
        if short {
            // `at ≤ 9` and `from ≤ 8`, so both eight-slot windows lie inside the buffers: one
            // bounds check each, then straight-line moves.
            out.vertices[at..at + 8].copy_from_slice(&self.vertices[from..from + 8]);
            out.labels[at..at + 8].copy_from_slice(&self.labels[from..from + 8]);
        } else {
            out.vertices[at..at + to - from].copy_from_slice(&self.vertices[from..to]);
            out.labels[at..at + to - from].copy_from_slice(&self.labels[from..to]);
        }
        at + to - from
    }

    /// [`Polygon::clip`] for any vertex count.
    fn clip_general(
        &self,
        out: &mut Polygon,
        normal: DVec2,
        offset: f64,
        tolerance: f64,
        label: u32,
    ) -> Result<ClipOutcome, Overflow> {
        let n = self.len;
        let mut any_out = false;
        let mut any_in = false;
        for k in 0..n {
            let d = normal.dot(self.vertices[k]) - offset;
            out.distance[k] = d;
            any_out |= d > tolerance;
            any_in |= d < -tolerance;
        }
        if !any_out {
            return Ok(ClipOutcome::Unchanged);
        }
        out.clear();
        if !any_in {
            return Ok(ClipOutcome::Empty);
        }
        // A convex polygon cut by a line gains at most one vertex.
        if n + 1 > POLYGON_CAPACITY {
            return Err(Overflow);
        }
        Ok(self.emit_general(out, tolerance, label))
    }

    /// The output pass of the clip, vertex by vertex, from the distances in `out.distance`
    /// (some vertex strictly outside, some strictly inside, `len + 1 ≤ POLYGON_CAPACITY`).
    fn emit_general(&self, out: &mut Polygon, tolerance: f64, label: u32) -> ClipOutcome {
        let n = self.len;
        const MASK: usize = POLYGON_CAPACITY - 1;
        let mut m = 0;
        let mut r2 = 0.0f64;
        let mut emit = |out: &mut Polygon, v: DVec2, l: u32| {
            out.vertices[m & MASK] = v;
            out.labels[m & MASK] = l;
            r2 = r2.max(v.length_squared());
            m += 1;
        };
        let mut da = out.distance[0];
        for k in 0..n {
            let kn = if k + 1 == n { 0 } else { k + 1 };
            let db = out.distance[kn];
            let a = self.vertices[k];
            let a_out = da > tolerance;
            let b_out = db > tolerance;
            if !a_out {
                let a_on = da >= -tolerance;
                emit(out, a, if b_out && a_on { label } else { self.labels[k] });
                if b_out && !a_on {
                    emit(out, intersection(a, self.vertices[kn], da, db), label);
                }
            } else if db < -tolerance {
                emit(
                    out,
                    intersection(a, self.vertices[kn], da, db),
                    self.labels[k],
                );
            }
            da = db;
        }
        out.len = m;
        out.max_norm2 = r2;
        if m < 3 {
            out.clear();
            return ClipOutcome::Empty;
        }
        ClipOutcome::Cut
    }
}

/// `DEAD[n][k]` is 0 for the live lanes `k < n` of an eight-lane step and +∞ for the others.
const DEAD: [[f64; 8]; 9] = {
    let mut t = [[f64::INFINITY; 8]; 9];
    let mut n = 0;
    while n < 9 {
        let mut k = 0;
        while k < n {
            t[n][k] = 0.0;
            k += 1;
        }
        n += 1;
    }
    t
};

/// `BIT[k] = 2^k`.
const BIT: [f64; 8] = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0];

/// The largest of eight values (none NaN), as a pairwise tree that compiles to packed maxima.
#[inline(always)]
fn max8(a: [f64; 8]) -> f64 {
    #[inline(always)]
    fn mx(a: f64, b: f64) -> f64 {
        if a > b {
            a
        } else {
            b
        }
    }
    let b = [
        mx(a[0], a[4]),
        mx(a[1], a[5]),
        mx(a[2], a[6]),
        mx(a[3], a[7]),
    ];
    let c = [mx(b[0], b[2]), mx(b[1], b[3])];
    mx(c[0], c[1])
}

/// The sum of eight values as a pairwise tree (exact for the small integers it is used on).
#[inline(always)]
fn sum8(a: [f64; 8]) -> f64 {
    let b = [a[0] + a[4], a[1] + a[5], a[2] + a[6], a[3] + a[7]];
    let c = [b[0] + b[2], b[1] + b[3]];
    c[0] + c[1]
}

/// The point where the edge `a → b` crosses the line, from the signed distances `da < 0 < db`.
#[inline(always)]
fn intersection(a: DVec2, b: DVec2, da: f64, db: f64) -> DVec2 {
    let t = da / (da - db);
    a + (b - a) * t
}

/// Clips `bufs[*current]` into the other buffer and makes that the current one if it was cut.
#[inline(always)]
pub fn clip_step(
    bufs: &mut [Polygon; 2],
    current: &mut usize,
    normal: DVec2,
    offset: f64,
    tolerance: f64,
    label: u32,
) -> Result<ClipOutcome, Overflow> {
    let (first, second) = bufs.split_at_mut(1);
    let (src, dst) = if *current == 0 {
        (&first[0], &mut second[0])
    } else {
        (&second[0], &mut first[0])
    };
    let r = src.clip_inlined(dst, normal, offset, tolerance, label)?;
    if r == ClipOutcome::Cut {
        *current ^= 1;
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Polygon {
        let mut p = Polygon::new();
        for v in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            p.push(DVec2::new(v.0, v.1), BOUNDARY).unwrap();
        }
        p
    }

    #[test]
    fn clip_halves_square_and_labels_new_edge() {
        let sq = square();
        let mut out = Polygon::new();
        let r = sq
            .clip(&mut out, DVec2::new(1.0, 0.0), 0.0, 1e-15, 7)
            .unwrap();
        assert_eq!(r, ClipOutcome::Cut);
        assert_eq!(out.len(), 4);
        assert_eq!(out.labels().iter().filter(|&&l| l == 7).count(), 1);
        let m = crate::geometry::polygon_moments_exact(out.vertices());
        assert!((m.mass - 2.0).abs() < 1e-15);
    }

    #[test]
    fn line_through_vertex_makes_no_sliver() {
        let sq = square();
        let mut out = Polygon::new();
        // The line x + y = 2 touches the corner (1, 1) only.
        let r = sq
            .clip(&mut out, DVec2::new(1.0, 1.0), 2.0 + 1e-16, 1e-13, 7)
            .unwrap();
        assert_eq!(r, ClipOutcome::Unchanged);
        // The diagonal x + y = 0 passes through two corners: exactly one new edge, a triangle.
        let r = sq
            .clip(&mut out, DVec2::new(1.0, 1.0), 0.0, 1e-13, 7)
            .unwrap();
        assert_eq!(r, ClipOutcome::Cut);
        assert_eq!(out.len(), 3);
        assert_eq!(out.labels().iter().filter(|&&l| l == 7).count(), 1);
    }

    #[test]
    fn clip_everything_is_empty() {
        let sq = square();
        let mut out = Polygon::new();
        let r = sq
            .clip(&mut out, DVec2::new(1.0, 0.0), -5.0, 1e-15, 7)
            .unwrap();
        assert_eq!(r, ClipOutcome::Empty);
    }
}
