//! A triangle mesh as the domain of a constrained CVT: validated once, with the triangle
//! across every edge and a grid of triangles for nearest-point queries (the projection that
//! keeps sites on the surface).

use glam::DVec3;

use super::grid3::{bucket_capacity, Buckets, Grid3};
use crate::error::MeshError;

/// Marks an edge with no triangle across (the mesh's boundary).
pub const NO_TRIANGLE: u32 = u32::MAX;

/// Largest accepted coordinate magnitude, of vertices and sites: fourth powers must not
/// overflow (a triangle's area is the length of a cross product, found from its square, and
/// the energy integrates squared distances over areas). At 1e100, a mesh of one triangle
/// with corners 3e95 apart was accepted with an infinite area (found by fuzzing).
pub const MAX_COORDINATE: f64 = 1e70;

/// A triangle is degenerate when twice its area is below this fraction of its longest edge
/// squared (its smallest angle is then below about 1e-12 rad): its plane, normal and
/// barycentric coordinates would be rounding noise.
pub const DEGENERATE_TRIANGLE: f64 = 1e-12;

/// A validated triangle mesh, counter-clockwise seen from its outside: vertices and triangles
/// are the caller's; adjacency and the triangle grid live in the caller's `u32` buffer.
#[derive(Debug)]
pub struct SurfaceMesh<'a> {
    vertices: &'a [DVec3],
    triangles: &'a [[u32; 3]],
    /// `3t + k`: the triangle across edge `k` (corner `k` to corner `k + 1`) of triangle `t`.
    across: &'a [u32],
    grid: Grid3,
    buckets: Buckets<'a>,
    area: f64,
    lo: DVec3,
    hi: DVec3,
}

/// The point of a mesh nearest a query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// The point.
    pub point: DVec3,
    /// The triangle it lies on (the lowest index among equally near ones).
    pub triangle: u32,
}

impl<'a> SurfaceMesh<'a> {
    /// `u32` elements [`SurfaceMesh::new`] needs for a mesh of `triangles` triangles.
    pub const fn u32_len(triangles: usize) -> usize {
        // Adjacency, the half-edge sort (construction only), the grid's bucket offsets and
        // its items (a triangle is in every cube its bounding box meets: at most 8, the cubes
        // being at least as wide as any triangle's box).
        3 * triangles + 3 * triangles + bucket_capacity(triangles) + 1 + 8 * triangles
    }

    /// Validates the mesh and builds its adjacency and triangle grid in `buf`.
    ///
    /// # Errors
    /// [`MeshError`]: no triangles, too many, a non-finite vertex, an index out of range, a
    /// degenerate triangle, an edge shared by more than two triangles, two triangles that
    /// share an edge in the same direction (inconsistent orientation), a buffer too small.
    pub fn new(
        vertices: &'a [DVec3],
        triangles: &'a [[u32; 3]],
        buf: &'a mut [u32],
    ) -> Result<Self, MeshError> {
        let t = triangles.len();
        if t == 0 {
            return Err(MeshError::NoTriangles);
        }
        if t >= (u32::MAX / 4) as usize || vertices.len() >= u32::MAX as usize {
            return Err(MeshError::TooLarge);
        }
        let needed = Self::u32_len(t);
        let buf_len = buf.len();
        if buf.len() < needed {
            return Err(MeshError::BufferTooSmall {
                needed,
                got: buf.len(),
            });
        }
        for (i, v) in vertices.iter().enumerate() {
            if !v.is_finite() || v.abs().max_element() > MAX_COORDINATE {
                return Err(MeshError::NonFiniteVertex { vertex: i });
            }
        }
        let mut area = 0.0;
        let mut lo = DVec3::INFINITY;
        let mut hi = DVec3::NEG_INFINITY;
        for (ti, tri) in triangles.iter().enumerate() {
            for &v in tri {
                if v as usize >= vertices.len() {
                    return Err(MeshError::IndexOutOfRange {
                        triangle: ti,
                        index: v,
                    });
                }
            }
            let [a, b, c] = tri.map(|v| vertices[v as usize]);
            let twice_area = (b - a).cross(c - a).length();
            let longest = (b - a)
                .length_squared()
                .max((c - b).length_squared())
                .max((a - c).length_squared());
            if tri[0] == tri[1]
                || tri[1] == tri[2]
                || tri[0] == tri[2]
                || twice_area.partial_cmp(&(DEGENERATE_TRIANGLE * longest))
                    != Some(core::cmp::Ordering::Greater)
            {
                return Err(MeshError::DegenerateTriangle { triangle: ti });
            }
            area += 0.5 * twice_area;
            for p in [a, b, c] {
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        let (across, rest) = buf.split_at_mut(3 * t);
        let (half_edges, rest) = rest.split_at_mut(3 * t);
        link_edges(triangles, across, half_edges)?;

        let bounds = |i: usize| {
            let [a, b, c] = triangles[i].map(|v| vertices[v as usize]);
            (a.min(b).min(c), a.max(b).max(c))
        };
        let widest = (0..t).fold(0.0f64, |w, i| {
            let (lo, hi) = bounds(i);
            w.max((hi - lo).max_element())
        });
        // Cubes a little wider than the widest triangle: each triangle meets at most 8, and a
        // query on the surface finds its point in its own cube.
        let grid = Grid3::fit(lo, hi, 1.01 * widest, bucket_capacity(t));
        let (start, rest) = rest.split_at_mut(bucket_capacity(t) + 1);
        let items = &mut rest[..8 * t];
        let buckets = Buckets::build_boxes(&grid, t, bounds, start, items).ok_or(
            MeshError::BufferTooSmall {
                needed: needed + 1,
                got: buf_len,
            },
        )?;
        Ok(SurfaceMesh {
            vertices,
            triangles,
            across,
            grid,
            buckets,
            area,
            lo,
            hi,
        })
    }

    /// The vertices.
    pub fn vertices(&self) -> &'a [DVec3] {
        self.vertices
    }

    /// The triangles (vertex indices, counter-clockwise seen from outside).
    pub fn triangles(&self) -> &'a [[u32; 3]] {
        self.triangles
    }

    /// The corners of triangle `t`.
    pub fn corners(&self, t: usize) -> [DVec3; 3] {
        self.triangles[t].map(|v| self.vertices[v as usize])
    }

    /// The triangle across edge `k` (corner `k` to corner `k + 1`) of triangle `t`, or
    /// [`NO_TRIANGLE`] on the boundary.
    pub fn across(&self, t: usize, k: usize) -> u32 {
        self.across[3 * t + k]
    }

    /// True if the mesh has boundary edges (an open surface).
    pub fn has_boundary(&self) -> bool {
        self.across.contains(&NO_TRIANGLE)
    }

    /// Unit normal of triangle `t` (by its orientation).
    pub fn normal(&self, t: usize) -> DVec3 {
        let [a, b, c] = self.corners(t);
        (b - a).cross(c - a).normalize()
    }

    /// Total area.
    pub fn area(&self) -> f64 {
        self.area
    }

    /// The bounding box `(lo, hi)`.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        (self.lo, self.hi)
    }

    /// The point of the mesh nearest `q` (which must be finite), and its triangle: the
    /// lowest-numbered of equally near triangles, so the answer does not depend on the grid.
    pub fn nearest_point(&self, q: DVec3) -> SurfacePoint {
        let home = self.grid.cube_of(q);
        let mut best = SurfacePoint {
            point: q,
            triangle: NO_TRIANGLE,
        };
        let mut best_d2 = f64::INFINITY;
        for k in 0..=self.grid.last_ring(home) {
            let bound = self.grid.ring_bound(q, home, k);
            if bound * bound > best_d2 {
                break;
            }
            self.grid.for_each_bucket_in_ring(home, k, |b| {
                for &t in self.buckets.bucket(b) {
                    let p = closest_point_on_triangle(q, self.corners(t as usize));
                    let d2 = (p - q).length_squared();
                    if d2 < best_d2 || (d2 == best_d2 && t < best.triangle) {
                        best_d2 = d2;
                        best = SurfacePoint {
                            point: p,
                            triangle: t,
                        };
                    }
                }
            });
        }
        best
    }
}

/// Fills `across` from the triangles' edges, sorting half-edges (in `half_edges`) by their
/// undirected edge.
fn link_edges(
    triangles: &[[u32; 3]],
    across: &mut [u32],
    half_edges: &mut [u32],
) -> Result<(), MeshError> {
    let ends = |h: u32| {
        let (t, k) = ((h / 3) as usize, (h % 3) as usize);
        (triangles[t][k], triangles[t][(k + 1) % 3])
    };
    let key = |h: u32| {
        let (a, b) = ends(h);
        (a.min(b), a.max(b), h)
    };
    for (i, h) in half_edges.iter_mut().enumerate() {
        *h = i as u32;
    }
    half_edges.sort_unstable_by_key(|&h| key(h));
    across.fill(NO_TRIANGLE);
    let mut i = 0;
    while i < half_edges.len() {
        let (a, b, _) = key(half_edges[i]);
        let mut j = i + 1;
        while j < half_edges.len() && key(half_edges[j]).0 == a && key(half_edges[j]).1 == b {
            j += 1;
        }
        let first = half_edges[i];
        match j - i {
            1 => {}
            2 => {
                let second = half_edges[i + 1];
                if ends(first) == ends(second) {
                    return Err(MeshError::InconsistentOrientation {
                        triangle: (second / 3) as usize,
                        edge: (second % 3) as usize,
                    });
                }
                across[first as usize] = second / 3;
                across[second as usize] = first / 3;
            }
            _ => {
                return Err(MeshError::NonManifoldEdge {
                    triangle: (first / 3) as usize,
                    edge: (first % 3) as usize,
                })
            }
        }
        i = j;
    }
    Ok(())
}

/// The point of triangle `[a, b, c]` nearest `p`, by the region of the triangle's Voronoi
/// diagram of features that `p` lies in (vertex, edge or face).
pub fn closest_point_on_triangle(p: DVec3, [a, b, c]: [DVec3; 3]) -> DVec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}
