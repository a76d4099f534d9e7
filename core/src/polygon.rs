//! General polygon domains: a simple outer ring, convex or not, with holes, validated at entry
//! and triangulated (holes bridged, then ear clipping) into caller storage.
//!
//! The triangles are the convex pieces of [`crate::domain`]: seams between them are labelled
//! [`INTERNAL`], ring edges [`BOUNDARY`]. Cells that meet no ring edge skip the pieces.
//! Validation is `O(E²)` in the number of edges and each boundary cell tests `O(E)` edges and
//! triangles: meant for domains of up to a few thousand vertices.

use glam::DVec2;

use crate::clip::{Overflow, Polygon, BOUNDARY, INTERNAL};
use crate::domain::nearest_on_ring;
use crate::error::DomainError;
use crate::geometry::{
    check_extent, coordinate_ok, orient, orientation_sign, point_in_ring, segments_intersect,
    signed_area, Aabb,
};

/// Most rings (outer + holes) of a polygon domain.
pub const MAX_RINGS: usize = 256;

/// Where a validated polygon lives in the caller's buffers, so that an owner of the buffers
/// can re-borrow it later without validating again ([`PolygonDomain::from_parts`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolygonParts {
    vertex_count: usize,
    ring_count: usize,
    triangle_capacity: usize,
    triangle_count: usize,
    area: f64,
    bbox: Aabb,
}

/// A validated, triangulated polygon with holes, borrowing caller storage.
#[derive(Clone, Copy, Debug)]
pub struct PolygonDomain<'a> {
    vertices: &'a [DVec2],
    ring_ends: &'a [u32],
    triangles: &'a [u32],
    labels: &'a [u32],
    area: f64,
    bbox: Aabb,
}

impl<'a> PolygonDomain<'a> {
    /// `DVec2` storage needed for `vertex_count` vertices in `holes + 1` rings.
    pub const fn vertex_len(vertex_count: usize) -> usize {
        vertex_count
    }

    /// `u32` storage needed for `vertex_count` vertices in `holes + 1` rings.
    pub const fn u32_len(vertex_count: usize, holes: usize) -> usize {
        let merged = vertex_count + 2 * holes;
        let triangles = merged.saturating_sub(2);
        (holes + 1) + 6 * triangles + 4 * merged
    }

    /// Validates `rings` (the first is the outer ring, the others holes; either orientation)
    /// and triangulates it into the caller's buffers.
    ///
    /// # Errors
    /// [`DomainError::TooFewVertices`], [`DomainError::NonFiniteVertex`] (indices count through
    /// all rings in order), [`DomainError::DuplicateVertex`], [`DomainError::ExtentTooSmall`],
    /// [`DomainError::FarFromOrigin`] (the coordinate contract), [`DomainError::ZeroArea`],
    /// [`DomainError::SelfIntersection`], [`DomainError::HoleOutsideOuter`],
    /// [`DomainError::BufferTooSmall`].
    pub fn new(
        rings: &[&[DVec2]],
        vertex_buf: &'a mut [DVec2],
        u32_buf: &'a mut [u32],
    ) -> Result<Self, DomainError> {
        if rings.is_empty() {
            return Err(DomainError::TooFewVertices { ring: 0 });
        }
        if rings.len() > MAX_RINGS {
            return Err(DomainError::BufferTooSmall {
                needed: rings.len(),
                got: MAX_RINGS,
            });
        }
        let total: usize = rings.iter().map(|r| r.len()).sum();
        let holes = rings.len() - 1;
        if vertex_buf.len() < total {
            return Err(DomainError::BufferTooSmall {
                needed: total,
                got: vertex_buf.len(),
            });
        }
        let needed_u = Self::u32_len(total, holes);
        if u32_buf.len() < needed_u {
            return Err(DomainError::BufferTooSmall {
                needed: needed_u,
                got: u32_buf.len(),
            });
        }
        // Copy rings, validate vertices, normalise orientation (outer CCW, holes CW).
        let mut base = 0;
        let (ring_ends, rest) = u32_buf.split_at_mut(rings.len());
        for (r, ring) in rings.iter().enumerate() {
            if ring.len() < 3 {
                return Err(DomainError::TooFewVertices { ring: r });
            }
            for (k, p) in ring.iter().enumerate() {
                if !coordinate_ok(p.x) || !coordinate_ok(p.y) {
                    return Err(DomainError::NonFiniteVertex { index: base + k });
                }
                if *p == ring[(k + ring.len() - 1) % ring.len()] {
                    return Err(DomainError::DuplicateVertex { index: base + k });
                }
            }
            vertex_buf[base..base + ring.len()].copy_from_slice(ring);
            base += ring.len();
            ring_ends[r] = base as u32;
        }
        {
            let mut bbox = Aabb::EMPTY;
            for v in &vertex_buf[..total] {
                bbox.include(*v);
            }
            check_extent(bbox, vertex_buf[..total].iter().copied())?;
        }
        let ring_range = |r: usize| {
            let s = if r == 0 { 0 } else { ring_ends[r - 1] as usize };
            s..ring_ends[r] as usize
        };
        // Simplicity: no two non-adjacent edges of any rings touch.
        {
            let vertices = &vertex_buf[..total];
            let next = |i: usize| -> usize {
                let r = (0..rings.len())
                    .find(|&r| ring_range(r).contains(&i))
                    .unwrap_or(0);
                let rr = ring_range(r);
                if i + 1 == rr.end {
                    rr.start
                } else {
                    i + 1
                }
            };
            let mut extent_box = Aabb::EMPTY;
            for v in vertices {
                extent_box.include(*v);
            }
            let extent = extent_box.size().max_element();
            let touch2 = (1e-12 * extent) * (1e-12 * extent);
            for i in 0..total {
                let (a, b) = (vertices[i], vertices[next(i)]);
                for j in (i + 1)..total {
                    let (c, d) = (vertices[j], vertices[next(j)]);
                    let adjacent = next(i) == j || next(j) == i;
                    if adjacent {
                        // Adjacent edges may only share their common vertex: reject folding back.
                        let (shared, other_i, other_j) =
                            if next(i) == j { (b, a, d) } else { (a, b, c) };
                        if orientation_sign(shared, other_i, other_j) == 0.0
                            && (other_i - shared).dot(other_j - shared) > 0.0
                        {
                            return Err(DomainError::SelfIntersection {
                                edge_a: i,
                                edge_b: j,
                            });
                        }
                        continue;
                    }
                    // Non-adjacent edges must keep a resolvable distance: edges a rounding
                    // error apart (a ring through one point twice, to 1e-294) triangulate into
                    // overlapping triangles.
                    if segments_intersect(a, b, c, d) || segment_distance2(a, b, c, d) <= touch2 {
                        return Err(DomainError::SelfIntersection {
                            edge_a: i,
                            edge_b: j,
                        });
                    }
                }
            }
        }
        // Orientation (outer counter-clockwise, holes clockwise), once the rings are known to
        // be simple: a self-intersecting ring is reported as such, not as a zero area.
        for r in 0..rings.len() {
            let ring = &mut vertex_buf[ring_range(r)];
            let a = signed_area(ring);
            if a == 0.0 || !a.is_finite() {
                return Err(DomainError::ZeroArea);
            }
            if (r == 0) != (a > 0.0) {
                ring.reverse();
            }
        }
        let vertices = &vertex_buf[..total];
        // Holes inside the outer ring and not inside each other (edges do not cross, so one
        // vertex decides).
        let outer = &vertices[ring_range(0)];
        for h in 1..rings.len() {
            let p = vertices[ring_range(h).start];
            if !point_in_ring(outer, p) {
                return Err(DomainError::HoleOutsideOuter { ring: h });
            }
            for g in 1..rings.len() {
                if g != h && point_in_ring(&vertices[ring_range(g)], p) {
                    return Err(DomainError::HoleOutsideOuter { ring: h });
                }
            }
        }
        let mut area = 0.0;
        let mut bbox = Aabb::EMPTY;
        for r in 0..rings.len() {
            area += signed_area(&vertices[ring_range(r)]);
        }
        for v in &vertices[ring_range(0)] {
            bbox.include(*v);
        }
        if !crate::geometry::area_resolvable(area, bbox) {
            return Err(DomainError::ZeroArea);
        }

        // Triangulate: bridge the holes into one ring, then clip ears.
        let merged_cap = total + 2 * holes;
        let tri_cap = merged_cap - 2;
        let (triangles, rest) = rest.split_at_mut(3 * tri_cap);
        let (labels, rest) = rest.split_at_mut(3 * tri_cap);
        let (ring, rest) = rest.split_at_mut(merged_cap);
        let (ring_label, rest) = rest.split_at_mut(merged_cap);
        let (prev_of, next_of) = rest.split_at_mut(merged_cap);
        let mut len = 0;
        for i in ring_range(0) {
            ring[len] = i as u32;
            ring_label[len] = BOUNDARY;
            len += 1;
        }
        bridge_holes(
            vertices,
            rings.len(),
            &ring_range,
            ring,
            ring_label,
            &mut len,
        );
        let count = ear_clip(
            vertices,
            &ring[..len],
            &mut ring_label[..len],
            prev_of,
            next_of,
            triangles,
            labels,
        )?;
        // The triangulation must tile the polygon with positive triangles; anything else means
        // the ring was not simple in floating point after all: an error, not a wrong domain.
        let mut tiled = 0.0;
        for t in 0..count {
            let tri = [0, 1, 2].map(|k| vertices[triangles[3 * t + k] as usize]);
            let a = signed_area(&tri);
            if a.is_nan() || a < 0.0 {
                return Err(DomainError::SelfIntersection {
                    edge_a: triangles[3 * t] as usize,
                    edge_b: triangles[3 * t + 1] as usize,
                });
            }
            tiled += a;
        }
        if libm::fabs(tiled - area) > 1e-9 * area {
            return Err(DomainError::SelfIntersection {
                edge_a: 0,
                edge_b: 0,
            });
        }
        Ok(PolygonDomain {
            vertices,
            ring_ends,
            triangles: &triangles[..3 * count],
            labels: &labels[..3 * count],
            area,
            bbox,
        })
    }

    /// Where this polygon lives in the buffers given to [`PolygonDomain::new`].
    pub fn parts(&self) -> PolygonParts {
        let holes = self.ring_ends.len() - 1;
        PolygonParts {
            vertex_count: self.vertices.len(),
            ring_count: self.ring_ends.len(),
            triangle_capacity: (self.vertices.len() + 2 * holes).saturating_sub(2),
            triangle_count: self.triangles.len() / 3,
            area: self.area,
            bbox: self.bbox,
        }
    }

    /// Re-borrows a polygon that [`PolygonDomain::new`] validated into these same buffers,
    /// unchanged since; `None` if the buffers are too short for `parts`.
    ///
    /// Buffers changed since validation give a wrong domain (never a panic): keep them
    /// private to the owner, as `gersho::DomainSpec` does.
    pub fn from_parts(
        parts: PolygonParts,
        vertex_buf: &'a [DVec2],
        u32_buf: &'a [u32],
    ) -> Option<Self> {
        let r = parts.ring_count;
        let tc = parts.triangle_capacity;
        let vertices = vertex_buf.get(..parts.vertex_count)?;
        let ring_ends = u32_buf.get(..r)?;
        let triangles = u32_buf.get(r..r + 3 * parts.triangle_count)?;
        let labels = u32_buf.get(r + 3 * tc..r + 3 * tc + 3 * parts.triangle_count)?;
        let all_valid = ring_ends.iter().all(|&e| (e as usize) <= vertices.len())
            && triangles.iter().all(|&t| (t as usize) < vertices.len());
        all_valid.then_some(PolygonDomain {
            vertices,
            ring_ends,
            triangles,
            labels,
            area: parts.area,
            bbox: parts.bbox,
        })
    }

    /// Area.
    pub fn area(&self) -> f64 {
        self.area
    }

    /// Bounding box of the outer ring.
    pub fn bounding_box(&self) -> Aabb {
        self.bbox
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len() / 3
    }

    /// The corners of triangle `t` of the triangulation, counter-clockwise.
    pub fn triangle(&self, t: usize) -> [DVec2; 3] {
        [0, 1, 2].map(|k| self.vertices[self.triangles[3 * t + k] as usize])
    }

    /// Number of rings.
    pub fn ring_count(&self) -> usize {
        self.ring_ends.len()
    }

    /// Ring `r` (0 outer, counter-clockwise; holes clockwise).
    pub fn ring(&self, r: usize) -> &[DVec2] {
        let s = if r == 0 {
            0
        } else {
            self.ring_ends[r - 1] as usize
        };
        &self.vertices[s..self.ring_ends[r] as usize]
    }

    /// True if `p` is in the closed domain (within rounding of the boundary).
    pub fn contains(&self, p: DVec2) -> bool {
        let scale = self.bbox.size().max_element();
        let tol = 1e-13 * scale;
        if self.near_boundary(p, tol) {
            return true;
        }
        if !point_in_ring(self.ring(0), p) {
            return false;
        }
        (1..self.ring_count()).all(|h| !point_in_ring(self.ring(h), p))
    }

    fn near_boundary(&self, p: DVec2, tol: f64) -> bool {
        (0..self.ring_count())
            .any(|r| (nearest_on_ring(self.ring(r), p) - p).length_squared() <= tol * tol)
    }

    /// True if no ring edge meets the box (so a box around a point inside lies inside).
    pub(crate) fn box_inside(&self, b: &Aabb) -> bool {
        for r in 0..self.ring_count() {
            let ring = self.ring(r);
            for k in 0..ring.len() {
                let (a, c) = (ring[k], ring[(k + 1) % ring.len()]);
                let mut eb = Aabb::EMPTY;
                eb.include(a);
                eb.include(c);
                if eb.overlaps(b) {
                    return false;
                }
            }
        }
        true
    }

    /// Calls `f` with each triangle whose bounding box meets `b`, relative to `origin`.
    pub(crate) fn for_each_piece<E: Copy>(
        &self,
        b: &Aabb,
        origin: DVec2,
        scratch: &mut Polygon,
        overflow: E,
        mut f: impl FnMut(&Polygon) -> Result<(), E>,
    ) -> Result<(), E> {
        for t in 0..self.triangle_count() {
            let mut tb = Aabb::EMPTY;
            for k in 0..3 {
                tb.include(self.vertices[self.triangles[3 * t + k] as usize]);
            }
            if !tb.overlaps(b) {
                continue;
            }
            scratch.clear();
            for k in 0..3 {
                let v = self.vertices[self.triangles[3 * t + k] as usize] - origin;
                scratch
                    .push(v, self.labels[3 * t + k])
                    .map_err(|_: Overflow| overflow)?;
            }
            f(scratch)?;
        }
        Ok(())
    }
}

/// Joins every hole to the merged ring by a pair of seam edges (Eberly's bridge: from the
/// hole's rightmost vertex to a visible vertex to its right), rightmost hole first.
fn bridge_holes(
    v: &[DVec2],
    rings: usize,
    ring_range: &dyn Fn(usize) -> core::ops::Range<usize>,
    ring: &mut [u32],
    ring_label: &mut [u32],
    len: &mut usize,
) {
    let mut done = [false; MAX_RINGS];
    for _ in 1..rings {
        // The unbridged hole with the rightmost vertex.
        let mut best: Option<(usize, usize)> = None;
        for h in 1..rings {
            if done[h] {
                continue;
            }
            for i in ring_range(h) {
                if best
                    .is_none_or(|(_, b)| v[i].x > v[b].x || (v[i].x == v[b].x && v[i].y < v[b].y))
                {
                    best = Some((h, i));
                }
            }
        }
        let Some((h, m)) = best else { break };
        done[h] = true;
        let mp = v[m];
        // Nearest crossing of the ray from M to +x with the merged ring's edges.
        let mut hit: Option<(f64, usize, f64)> = None;
        for k in 0..*len {
            let a = v[ring[k] as usize];
            let b = v[ring[(k + 1) % *len] as usize];
            if (a.y > mp.y) == (b.y > mp.y) && !(a.y == mp.y || b.y == mp.y) {
                continue;
            }
            if a.y == b.y {
                continue;
            }
            let t = (mp.y - a.y) / (b.y - a.y);
            if !(0.0..=1.0).contains(&t) {
                continue;
            }
            let x = a.x + t * (b.x - a.x);
            if x >= mp.x && hit.is_none_or(|(hx, _, _)| x < hx) {
                hit = Some((x, k, t));
            }
        }
        let Some((hx, k, t)) = hit else { continue };
        let ip = DVec2::new(hx, mp.y);
        let (ka, kb) = (k, (k + 1) % *len);
        // Candidate P: the edge's endpoint where the ray crosses at it (to rounding: M sees a
        // vertex the ray meets), else the endpoint with the larger x; then any ring vertex
        // inside the triangle M, I, P with the smallest angle to the ray wins (it blocks the
        // view of P). Where the ray meets a vertex, two edges cross it there and rounding
        // picks the nearer; taking the far end of the edge it picked let the other edge run
        // through the triangle from that vertex unseen, and the bridge left the polygon (a
        // hole 1e-214 across beside a spike 1e-10 wide, found by fuzzing).
        let mut p = if t <= AT_ENDPOINT {
            ka
        } else if t >= 1.0 - AT_ENDPOINT {
            kb
        } else if v[ring[ka] as usize].x > v[ring[kb] as usize].x {
            ka
        } else {
            kb
        };
        let pp = v[ring[p] as usize];
        let (tri_a, tri_b, tri_c) = if orientation_sign(mp, ip, pp) >= 0.0 {
            (mp, ip, pp)
        } else {
            (mp, pp, ip)
        };
        let mut best_angle = f64::INFINITY;
        for q in 0..*len {
            let qp = v[ring[q] as usize];
            if q == p || qp == pp {
                continue;
            }
            let inside = orientation_sign(tri_a, tri_b, qp) >= 0.0
                && orientation_sign(tri_b, tri_c, qp) >= 0.0
                && orientation_sign(tri_c, tri_a, qp) >= 0.0;
            if inside && qp.x >= mp.x {
                let d = qp - mp;
                let angle = libm::atan2(libm::fabs(d.y), d.x);
                if angle < best_angle
                    || (angle == best_angle
                        && d.length_squared() < (v[ring[p] as usize] - mp).length_squared())
                {
                    best_angle = angle;
                    p = q;
                }
            }
        }
        // Splice: ..., P, M, hole..., M, P, ... (the hole is clockwise, as the ring needs).
        let hr = ring_range(h);
        let hole_len = hr.len();
        let insert = hole_len + 2;
        let at = p + 1;
        for k in (at..*len).rev() {
            ring[k + insert] = ring[k];
            ring_label[k + insert] = ring_label[k];
        }
        let start = m - hr.start;
        // P → M is a seam; the copy P' takes over P's original outgoing edge.
        let p_label = ring_label[p];
        ring_label[p] = INTERNAL;
        for j in 0..=hole_len {
            let idx = hr.start + (start + j) % hole_len;
            ring[at + j] = idx as u32;
            ring_label[at + j] = if j == hole_len { INTERNAL } else { BOUNDARY };
        }
        ring[at + hole_len + 1] = ring[p];
        ring_label[at + hole_len + 1] = p_label;
        *len += insert;
    }
}

/// A ray crossing an edge this close to an end (as a fraction of the edge) crosses at that
/// end, for choosing a hole's bridge.
const AT_ENDPOINT: f64 = 1e-12;

/// Relative rounding bound of [`orient`]: its two products and their difference, each within
/// half an ulp of operands that are themselves differences (with a margin).
const ORIENT_ROUNDING: f64 = 8.0 * f64::EPSILON;

/// Ear clipping of a counter-clockwise ring (simple, or weakly simple after bridging).
///
/// `ring_label[k]` is the label of the edge leaving ring position `k`; when an ear is cut off,
/// the diagonal that replaces the two ear edges becomes a seam.
fn ear_clip(
    v: &[DVec2],
    ring: &[u32],
    ring_label: &mut [u32],
    prev_of: &mut [u32],
    next_of: &mut [u32],
    triangles: &mut [u32],
    labels: &mut [u32],
) -> Result<usize, DomainError> {
    let n = ring.len();
    for k in 0..n {
        prev_of[k] = ((k + n - 1) % n) as u32;
        next_of[k] = ((k + 1) % n) as u32;
    }
    let at = |k: usize| v[ring[k] as usize];
    let mut remaining = n;
    let mut count = 0;
    let mut cur = 0usize;
    let mut stall = 0usize;
    while remaining > 3 {
        let p = prev_of[cur] as usize;
        let q = next_of[cur] as usize;
        let (a, b, c) = (at(p), at(cur), at(q));
        let mut ear = orientation_sign(a, b, c) > 0.0;
        if ear {
            // A vertex on an edge of the candidate blocks it, also one that rounding puts a
            // hair outside: the L-shape rotated by atan(1/3) has its reflex corner on a
            // candidate's edge in exact arithmetic, computed 1e-16 outside, and that ear
            // cut off part of the outside (found while measuring the coordinate contract).
            let near_left = |s: DVec2, t: DVec2, x: DVec2| {
                let (e, f) = (t - s, x - s);
                let bound = ORIENT_ROUNDING * (e.x.abs() + e.y.abs()) * (f.x.abs() + f.y.abs());
                orient(s, t, x) >= -bound
            };
            let mut k = next_of[q] as usize;
            while k != p {
                let x = at(k);
                if x != a
                    && x != b
                    && x != c
                    && near_left(a, b, x)
                    && near_left(b, c, x)
                    && near_left(c, a, x)
                {
                    ear = false;
                    break;
                }
                k = next_of[k] as usize;
            }
        }
        if ear {
            triangles[3 * count..3 * count + 3].copy_from_slice(&[ring[p], ring[cur], ring[q]]);
            labels[3 * count..3 * count + 3].copy_from_slice(&[
                ring_label[p],
                ring_label[cur],
                INTERNAL,
            ]);
            count += 1;
            ring_label[p] = INTERNAL;
            next_of[p] = q as u32;
            prev_of[q] = p as u32;
            remaining -= 1;
            cur = p;
            stall = 0;
            continue;
        }
        cur = q;
        stall += 1;
        if stall > remaining {
            // A full turn without an ear: only collinear corners can be left. Drop one (its
            // two edges merge; the merged edge is boundary only if both were), else the ring
            // was not simple after all.
            let mut k = cur;
            let mut dropped = false;
            let corners = remaining;
            for _ in 0..corners {
                let (kp, kq) = (prev_of[k] as usize, next_of[k] as usize);
                if orientation_sign(at(kp), at(k), at(kq)) == 0.0 {
                    if ring_label[k] != BOUNDARY {
                        ring_label[kp] = INTERNAL;
                    }
                    next_of[kp] = kq as u32;
                    prev_of[kq] = kp as u32;
                    remaining -= 1;
                    cur = kq;
                    dropped = true;
                    break;
                }
                k = kq;
            }
            if !dropped {
                return Err(DomainError::SelfIntersection {
                    edge_a: cur,
                    edge_b: next_of[cur] as usize,
                });
            }
            stall = 0;
        }
    }
    let p = prev_of[cur] as usize;
    let q = next_of[cur] as usize;
    if orientation_sign(at(p), at(cur), at(q)) != 0.0 {
        triangles[3 * count..3 * count + 3].copy_from_slice(&[ring[p], ring[cur], ring[q]]);
        labels[3 * count..3 * count + 3].copy_from_slice(&[
            ring_label[p],
            ring_label[cur],
            ring_label[q],
        ]);
        count += 1;
    }
    Ok(count)
}

/// Squared distance between the closed segments `a–b` and `c–d` (assumed not crossing).
fn segment_distance2(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> f64 {
    let point_segment = |p: DVec2, s: DVec2, t: DVec2| {
        let e = t - s;
        let len2 = e.length_squared();
        let u = if len2 > 0.0 {
            ((p - s).dot(e) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (s + e * u - p).length_squared()
    };
    point_segment(a, c, d)
        .min(point_segment(b, c, d))
        .min(point_segment(c, a, b))
        .min(point_segment(d, a, b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::polygon_moments_exact;
    use std::vec;
    use std::vec::Vec;

    fn build<'a>(
        rings: &[&[DVec2]],
        vb: &'a mut Vec<DVec2>,
        ub: &'a mut Vec<u32>,
    ) -> Result<PolygonDomain<'a>, DomainError> {
        let total: usize = rings.iter().map(|r| r.len()).sum();
        *vb = vec![DVec2::ZERO; PolygonDomain::vertex_len(total)];
        *ub = vec![0; PolygonDomain::u32_len(total, rings.len() - 1)];
        PolygonDomain::new(rings, vb, ub)
    }

    fn pts(v: &[(f64, f64)]) -> Vec<DVec2> {
        v.iter().map(|&(x, y)| DVec2::new(x, y)).collect()
    }

    fn triangle_area_sum(d: &PolygonDomain<'_>) -> f64 {
        (0..d.triangle_count())
            .map(|t| {
                let tri: Vec<DVec2> = (0..3)
                    .map(|k| d.vertices[d.triangles[3 * t + k] as usize])
                    .collect();
                let a = polygon_moments_exact(&tri).mass;
                assert!(a > 0.0, "triangle {t} has area {a}");
                a
            })
            .sum()
    }

    #[test]
    fn square_with_square_hole() {
        let outer = pts(&[(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0)]);
        let hole = pts(&[(1.0, 1.0), (1.0, 3.0), (3.0, 3.0), (3.0, 1.0)]);
        let (mut vb, mut ub) = (Vec::new(), Vec::new());
        let d = build(&[&outer, &hole], &mut vb, &mut ub).unwrap();
        assert_eq!(d.area(), 12.0);
        assert!((triangle_area_sum(&d) - 12.0).abs() < 1e-12);
        let boundary_edges = d.labels.iter().filter(|&&l| l == BOUNDARY).count();
        assert_eq!(boundary_edges, 8);
        assert!(d.contains(DVec2::new(0.5, 0.5)));
        assert!(!d.contains(DVec2::new(2.0, 2.0)));
        assert!(d.contains(DVec2::new(1.0, 2.0)));
    }

    #[test]
    fn non_convex_comb_and_two_holes() {
        let outer = pts(&[
            (0.0, 0.0),
            (5.0, 0.0),
            (5.0, 3.0),
            (4.0, 3.0),
            (4.0, 1.0),
            (3.0, 1.0),
            (3.0, 3.0),
            (0.0, 3.0),
        ]);
        let h1 = pts(&[(0.5, 0.5), (1.0, 0.5), (1.0, 1.0), (0.5, 1.0)]);
        let h2 = pts(&[(1.5, 1.5), (2.5, 1.5), (2.0, 2.5)]);
        let (mut vb, mut ub) = (Vec::new(), Vec::new());
        let d = build(&[&outer, &h1, &h2], &mut vb, &mut ub).unwrap();
        let expected = 15.0 - 2.0 - 0.25 - 0.5;
        assert!((d.area() - expected).abs() < 1e-12);
        assert!((triangle_area_sum(&d) - expected).abs() < 1e-12);
        let boundary_edges = d.labels.iter().filter(|&&l| l == BOUNDARY).count();
        assert_eq!(boundary_edges, 8 + 4 + 3);
    }

    #[test]
    fn typed_errors() {
        let (mut vb, mut ub) = (Vec::new(), Vec::new());
        let bowtie = pts(&[(0.0, 0.0), (2.0, 2.0), (2.0, 0.0), (0.0, 1.0)]);
        assert!(matches!(
            build(&[&bowtie], &mut vb, &mut ub),
            Err(DomainError::SelfIntersection { .. })
        ));
        let outer = pts(&[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]);
        let far = pts(&[(2.0, 2.0), (3.0, 2.0), (3.0, 3.0)]);
        assert!(matches!(
            build(&[&outer, &far], &mut vb, &mut ub),
            Err(DomainError::HoleOutsideOuter { ring: 1 })
        ));
        let crossing = pts(&[(0.5, 0.5), (1.5, 0.5), (0.5, 0.8)]);
        assert!(matches!(
            build(&[&outer, &crossing], &mut vb, &mut ub),
            Err(DomainError::SelfIntersection { .. })
        ));
        let flat = pts(&[(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)]);
        assert!(matches!(
            build(&[&flat], &mut vb, &mut ub),
            Err(DomainError::ZeroArea | DomainError::SelfIntersection { .. })
        ));
        let dup = pts(&[(0.0, 0.0), (1.0, 0.0), (1.0, 0.0), (0.0, 1.0)]);
        assert_eq!(
            build(&[&dup], &mut vb, &mut ub).unwrap_err(),
            DomainError::DuplicateVertex { index: 2 }
        );
        let nan = pts(&[(0.0, 0.0), (f64::NAN, 0.0), (0.0, 1.0)]);
        assert_eq!(
            build(&[&nan], &mut vb, &mut ub).unwrap_err(),
            DomainError::NonFiniteVertex { index: 1 }
        );
        let two = pts(&[(0.0, 0.0), (1.0, 0.0)]);
        assert_eq!(
            build(&[&two], &mut vb, &mut ub).unwrap_err(),
            DomainError::TooFewVertices { ring: 0 }
        );
        let mut small = vec![0u32; 3];
        let mut vbuf = vec![DVec2::ZERO; 4];
        assert!(matches!(
            PolygonDomain::new(&[&outer], &mut vbuf, &mut small),
            Err(DomainError::BufferTooSmall { .. })
        ));
    }
}
