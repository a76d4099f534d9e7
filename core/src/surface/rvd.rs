//! The restricted Voronoi diagram (RVD) of sites in space on a triangle mesh: the pieces
//! `Ω_i ∩ T` of every site's Voronoi cell in every triangle `T`, by half-space clipping
//! (Yan, Lévy et al. 2009, the method Lu 2012 §5.4 uses), with each cell's mass, first moment,
//! energy and area, the sites whose cells touch the mesh boundary, and the dual triangles.
//!
//! Triangle by triangle, in index order: the site nearest the triangle's centroid owns a piece
//! of it; every piece found hands on the sites across its bisector edges, until the triangle
//! is tiled (the pieces of a convex region are connected through their shared edges, so the
//! flood finds every site whose cell meets the triangle — also cells in several pieces, as on
//! both sides of a thin plate). A piece is the triangle clipped by the bisector half-spaces of
//! its site's neighbours, nearest first, and is **certified** complete by the security radius:
//! no site not yet used lies closer than twice the piece's farthest vertex from the site
//! (Lévy and Liu 2010). The neighbours come from a list of each site's
//! [`NEAREST_SITES`] nearest, found once per evaluation on a grid; a piece not certified by
//! its list (a coarse mesh, sparse sites) searches the grid beyond it.
//!
//! The density is linear over each triangle ([`VertexDensity`]); the integrand of the energy
//! is then a cubic, and the moments of a piece are exact closed forms over a fan of its
//! triangles (`∫λ_aλ_bλ_c = 2A·a!b!c!/(a+b+c+2)!`): no quadrature error, only rounding.
//! Everything is summed in a fixed order, so the same sites give the same bits.

use glam::{DVec2, DVec3};

use super::grid3::{Buckets, Grid3};
use super::mesh::{SurfaceMesh, MAX_COORDINATE, NO_TRIANGLE};
use super::side;
use super::VertexDensity;
use crate::error::Error;
use crate::executor::{job_count, runs, Executor, Sequential, MAX_JOBS};

/// Nearest sites kept per site for clipping its pieces.
pub const NEAREST_SITES: usize = 24;

/// Most vertices a cell piece may have (a triangle cut by up to 61 bisectors); more is
/// [`Error::CellTooComplex`].
pub const PIECE_VERTICES: usize = 64;

/// Edge labels at or above this are the triangle's own edges (`EDGE_LABEL + k`), below it
/// the site whose bisector made the edge.
const EDGE_LABEL: u32 = u32::MAX - 3;

/// How far from the mesh's bounding box a site may lie, in multiples of the mesh's extent: a
/// bisector of sites at distance `D` is placed to `ε·D`, so farther sites would tile the
/// surface only to rounding noise ([`Error::SiteOutsideDomain`]).
pub const SITE_REACH: f64 = 1e6;

/// Sites closer than this fraction of the mesh's extent are [`Error::DuplicateSites`]: their
/// bisector is placed by rounding, and ties between three such sites (two of them mirrored in
/// a triangle's plane) have no consistent owner.
pub const MIN_SEPARATION: f64 = 1e-9;

/// Flag bit: the cell touches the mesh boundary.
const BOUNDARY: u32 = 1;

/// Dual-triangle records a workspace of `n` sites holds. A closed surface of genus `g` has
/// `2n − 4 + 4g` dual triangles; a Voronoi vertex lying on a mesh edge is found in both
/// triangles (and merged).
pub const fn dual_capacity(n: usize) -> usize {
    4 * n + 64
}

const fn site_buckets(n: usize) -> usize {
    2 * n + 8
}

/// Where each array lives in the workspace's buffers, for `cap` sites and `jobs` job slots
/// (after the arrays of the cells).
#[derive(Clone, Copy, Debug)]
struct Layout {
    cap: usize,
    jobs: usize,
}

impl Layout {
    const fn main_f64_len(&self) -> usize {
        // mass, first moment (3), energy, area
        6 * self.cap
    }

    const fn main_u32_len(&self) -> usize {
        let c = self.cap;
        // bucket offsets, bucket items, nearest lists and their lengths, stamps, flood queue,
        // flags, valences, dual records (4 each) and their order
        (site_buckets(c) + 1) + c + NEAREST_SITES * c + c + c + c + c + c + 5 * dual_capacity(c)
    }

    /// A job slot's piece moments.
    const fn slot_f64_len() -> usize {
        PIECE_F64 * SLOT_PIECES
    }

    /// A job slot's stamps and flood queue (one per site), piece sites and flags, and dual
    /// records.
    const fn slot_u32_len(cap: usize) -> usize {
        2 * cap + 2 * SLOT_PIECES + 4 * SLOT_DUALS
    }

    const fn f64_len(&self) -> usize {
        self.main_f64_len()
            .saturating_add(self.jobs.saturating_mul(Self::slot_f64_len()))
    }

    const fn u32_len(&self) -> usize {
        self.main_u32_len()
            .saturating_add(self.jobs.saturating_mul(Self::slot_u32_len(self.cap)))
    }
}

/// Job slots worth having: no pass uses more than [`MAX_JOBS`].
const fn usable_jobs(jobs: usize) -> usize {
    if jobs < MAX_JOBS {
        jobs
    } else {
        MAX_JOBS
    }
}

/// Caller-owned storage for the RVD of up to `capacity()` sites (about 250 bytes per site).
#[derive(Debug)]
pub struct SurfaceWorkspace<'a> {
    f: &'a mut [f64],
    u: &'a mut [u32],
    capacity: usize,
    /// Job slots for [`evaluate_surface_on`].
    jobs: usize,
    /// Sites of the last successful evaluation (0 before any).
    n: usize,
    /// Distinct dual triangles of the last evaluation.
    duals: usize,
}

/// The whole-surface figures of an RVD evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SurfaceSummary {
    /// Number of sites.
    pub n: usize,
    /// CVT energy `Σ ∫_{Ω_i ∩ S} ρ|x − x_i|²`.
    pub energy: f64,
    /// `Σ m_i`.
    pub mass: f64,
    /// Area of the surface covered by cells (the mesh's area, up to rounding).
    pub area: f64,
    /// Sites whose cell touches the mesh boundary.
    pub boundary_sites: usize,
    /// Sites off the boundary whose valence in the dual mesh is not 6.
    pub interior_irregular: usize,
    /// Distinct dual triangles.
    pub dual_triangles: usize,
}

impl<'a> SurfaceWorkspace<'a> {
    /// `f64` elements needed for `n` sites.
    pub const fn f64_len(n: usize) -> usize {
        Self::f64_len_with_jobs(n, 0)
    }

    /// `u32` elements needed for `n` sites.
    pub const fn u32_len(n: usize) -> usize {
        Self::u32_len_with_jobs(n, 0)
    }

    /// `f64` elements needed for `n` sites and `jobs` job slots ([`SurfaceWorkspace::with_jobs`]).
    pub const fn f64_len_with_jobs(n: usize, jobs: usize) -> usize {
        Layout {
            cap: n,
            jobs: usable_jobs(jobs),
        }
        .f64_len()
    }

    /// `u32` elements needed for `n` sites and `jobs` job slots ([`SurfaceWorkspace::with_jobs`]).
    pub const fn u32_len_with_jobs(n: usize, jobs: usize) -> usize {
        Layout {
            cap: n,
            jobs: usable_jobs(jobs),
        }
        .u32_len()
    }

    /// A workspace over the caller's buffers for [`evaluate_surface`]; its capacity is the
    /// largest `n` both fit.
    pub fn new(f: &'a mut [f64], u: &'a mut [u32]) -> Self {
        Self::with_jobs(f, u, 0)
    }

    /// A workspace with `jobs` job slots (at most 64 are used)
    /// for [`evaluate_surface_on`]: each holds the pieces of a run of triangles computed at
    /// the same time as the others' (about 8 bytes per site and 590 kB). Its capacity is the
    /// largest `n` both buffers fit with the slots (0 if they do not hold the slots: every
    /// evaluation is then [`Error::TooManySites`]).
    pub fn with_jobs(f: &'a mut [f64], u: &'a mut [u32], jobs: usize) -> Self {
        let jobs = usable_jobs(jobs);
        let (fl, ul) = (f.len(), u.len());
        let fits =
            |n| Self::f64_len_with_jobs(n, jobs) <= fl && Self::u32_len_with_jobs(n, jobs) <= ul;
        let capacity = crate::workspace::largest_fitting(fl / 6 + 1, fits);
        SurfaceWorkspace {
            f,
            u,
            capacity,
            jobs: if fits(capacity) { jobs } else { 0 },
            n: 0,
            duals: 0,
        }
    }

    /// Job slots of [`evaluate_surface_on`] (0 for a workspace from [`SurfaceWorkspace::new`]).
    pub fn jobs(&self) -> usize {
        self.jobs
    }

    /// Most sites this workspace holds.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Sites of the last evaluation (0 before any, or after a failed one).
    pub fn len(&self) -> usize {
        self.n
    }

    /// True before the first successful evaluation.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    fn f_array(&self, k: usize) -> &[f64] {
        &self.f[k * self.capacity..k * self.capacity + self.n]
    }

    /// Mass `m_i = ∫_{Ω_i ∩ S} ρ` of each cell.
    pub fn masses(&self) -> &[f64] {
        self.f_array(0)
    }

    /// `∫_{Ω_i ∩ S} ρ(x − x_i)` of cell `i` (so its centroid is `x_i + first/m_i`).
    pub fn first_moment(&self, i: usize) -> DVec3 {
        let c = self.capacity;
        DVec3::new(
            self.f[c + 3 * i],
            self.f[c + 3 * i + 1],
            self.f[c + 3 * i + 2],
        )
    }

    /// Energy `∫_{Ω_i ∩ S} ρ|x − x_i|²` of each cell.
    pub fn cell_energies(&self) -> &[f64] {
        self.f_array(4)
    }

    /// Area of each cell (Lu 2012 §5.4 perturbs site `i` by `h·√area_i`).
    pub fn areas(&self) -> &[f64] {
        self.f_array(5)
    }

    fn u_offsets(&self) -> UOffsets {
        UOffsets::new(self.capacity)
    }

    /// True if cell `i` touches the mesh boundary.
    pub fn touches_boundary(&self, i: usize) -> bool {
        self.u[self.u_offsets().flags + i] & BOUNDARY != 0
    }

    /// Number of distinct dual triangles at site `i` (its valence, for a site off the
    /// boundary of a manifold dual mesh).
    pub fn valence(&self, i: usize) -> usize {
        self.u[self.u_offsets().valence + i] as usize
    }

    /// Distinct dual triangles of the last evaluation.
    pub fn dual_triangle_count(&self) -> usize {
        self.duals
    }

    /// Dual triangle `k` (of [`SurfaceWorkspace::dual_triangle_count`]) as its sites in
    /// increasing order, and the mesh triangle its Voronoi vertex lies on.
    pub fn dual_triangle(&self, k: usize) -> ([u32; 3], u32) {
        let o = self.u_offsets();
        let r = self.u[o.order + k] as usize;
        let rec = &self.u[o.duals + 4 * r..o.duals + 4 * r + 4];
        ([rec[0], rec[1], rec[2]], rec[3])
    }
}

/// Offsets of the `u32` arrays.
struct UOffsets {
    start: usize,
    items: usize,
    nearest: usize,
    nearest_len: usize,
    stamp: usize,
    queue: usize,
    flags: usize,
    valence: usize,
    duals: usize,
    order: usize,
}

impl UOffsets {
    fn new(c: usize) -> Self {
        let start = 0;
        let items = start + site_buckets(c) + 1;
        let nearest = items + c;
        let nearest_len = nearest + NEAREST_SITES * c;
        let stamp = nearest_len + c;
        let queue = stamp + c;
        let flags = queue + c;
        let valence = flags + c;
        let duals = valence + c;
        let order = duals + 4 * dual_capacity(c);
        UOffsets {
            start,
            items,
            nearest,
            nearest_len,
            stamp,
            queue,
            flags,
            valence,
            duals,
            order,
        }
    }
}

/// A convex polygon in a triangle's plane, with the label of the edge that starts at each
/// vertex. Coordinates are relative to the triangle's first corner, not to the site: a site
/// far from the surface would otherwise make the vertices' differences (and the piece's
/// area) rounding noise.
#[derive(Clone)]
struct Piece {
    u: [DVec3; PIECE_VERTICES],
    /// Each vertex's barycentric coordinates on the triangle's second and third corners:
    /// the side tests are interpolated from the corners' (see [`Piece::clip`]).
    bary: [DVec2; PIECE_VERTICES],
    label: [u32; PIECE_VERTICES],
    len: usize,
    /// The site, relative to the triangle's first corner.
    site: DVec3,
    /// The site itself.
    position: DVec3,
    /// The triangle's corners themselves.
    corners: [DVec3; 3],
    /// The triangle's corners, relative to its first: the side values are taken at them,
    /// which both sites of a bisector share (see [`Piece::clip`]).
    triangle: [DVec3; 3],
}

impl Piece {
    fn new() -> Self {
        Piece {
            u: [DVec3::ZERO; PIECE_VERTICES],
            bary: [DVec2::ZERO; PIECE_VERTICES],
            label: [0; PIECE_VERTICES],
            len: 0,
            site: DVec3::ZERO,
            position: DVec3::ZERO,
            corners: [DVec3::ZERO; 3],
            triangle: [DVec3::ZERO; 3],
        }
    }

    /// The triangle `corners`, for the site at `site`.
    fn triangle(&mut self, corners: [DVec3; 3], site: DVec3) {
        for k in 0..3 {
            self.u[k] = corners[k] - corners[0];
            self.label[k] = EDGE_LABEL + k as u32;
        }
        self.bary[..3].copy_from_slice(&[DVec2::ZERO, DVec2::X, DVec2::Y]);
        self.len = 3;
        self.site = site - corners[0];
        self.position = site;
        self.corners = corners;
        self.triangle = [self.u[0], self.u[1], self.u[2]];
    }

    /// Makes this piece `from` (its live vertices only: a whole piece is some 3.6 kB).
    fn copy_from(&mut self, from: &Piece) {
        let n = from.len;
        self.u[..n].copy_from_slice(&from.u[..n]);
        self.bary[..n].copy_from_slice(&from.bary[..n]);
        self.label[..n].copy_from_slice(&from.label[..n]);
        self.len = n;
        self.same_site_and_triangle(from);
    }

    /// Takes the site and triangle of `from` (not its vertices).
    fn same_site_and_triangle(&mut self, from: &Piece) {
        self.site = from.site;
        self.position = from.position;
        self.corners = from.corners;
        self.triangle = from.triangle;
    }

    /// Largest squared distance from the site to a vertex.
    fn radius2(&self) -> f64 {
        self.u[..self.len]
            .iter()
            .fold(0.0, |r, u| r.max((*u - self.site).length_squared()))
    }

    /// Keeps the part nearer the site (number `i`) than the site `j` at `xj`, writing it to
    /// `out`; false (and `out` untouched) if the bisector cuts nothing. A triangle lying in
    /// the bisector (two sites mirrored in its plane, equally near all of it) goes wholly to
    /// the lower-numbered site, so that the two do not both keep it.
    fn clip(&self, i: usize, xj: DVec3, j: u32, out: &mut Piece) -> Result<bool, ()> {
        // `(x − m)·d` with `m` the sites' midpoint and `d = x_j − x_i`, the signed distance
        // past the bisector times |d|, is affine along the triangle: it is taken at the
        // triangle's corners and interpolated to the piece's vertices by their barycentric
        // coordinates. Site `j`'s pieces of the same triangle compute the same midpoint (a
        // sum is symmetric) and `−d` (a difference is antisymmetric), so their corner values
        // are exactly the negated ones, and any point gets exactly opposite values from the
        // two, whatever other bisectors cut their pieces. (Found by fuzzing, each: evaluated
        // at each piece's own vertices, the two sites' values for a bisector almost along a
        // triangle disagreed by their rounding and the cells overlapped by 9e-8;
        // `u·d − (x_i·d + |d|²/2)` rounded its two terms at the sites' magnitude, and cells
        // overlapped by 1.1e-7; `d` from the sites' rounded offsets to the corner turned a
        // grazing bisector and moved its cut by 7e-7.)
        let other = xj - self.corners[0];
        let d = xj - self.position;
        let m = (self.site + other) * 0.5;
        let mut corner_sides = self.triangle.map(|c| (c - m).dot(d));
        // Where the fast values cannot place the line across the triangle to 1e-10 of its
        // spread, they are recomputed to the last bit from the sites and corners themselves
        // ([`super::side`]): three pairs' decisions are consistent only where the values
        // carry their sign, and a pair within rounding of a tie made three sites' decisions
        // cyclic, leaving part of the triangle to no cell (found by fuzzing). The test and
        // the bound are the same for both sites of the pair.
        // The fast values' rounding: the offsets to the corner, their midpoint and the
        // corners' own offsets are each rounded, then multiplied by d (max norms, each within
        // √3 of the length, so no square roots).
        let norm = |v: DVec3| v.abs().max_element();
        let corners = self.triangle.iter().fold(0.0f64, |r, &c| r.max(norm(c)));
        let magnitude = corners + norm(self.site) + norm(other) + norm(m);
        let bound = 24.0 * f64::EPSILON * magnitude * norm(d);
        let lo = corner_sides[0].min(corner_sides[1]).min(corner_sides[2]);
        let hi = corner_sides[0].max(corner_sides[1]).max(corner_sides[2]);
        if lo <= bound && hi >= -bound && hi - lo <= 1e10 * bound {
            let (first, second) = if (j as usize) < i {
                (xj, self.position)
            } else {
                (self.position, xj)
            };
            corner_sides = self
                .corners
                .map(|c| side::corner_side(c, self.position, xj, first, second));
        }
        let along = DVec2::new(
            corner_sides[1] - corner_sides[0],
            corner_sides[2] - corner_sides[0],
        );
        let mut s = [0.0f64; PIECE_VERTICES];
        let mut cuts = false;
        for k in 0..self.len {
            s[k] = corner_sides[0] + self.bary[k].dot(along);
            cuts |= s[k] > 0.0;
        }
        // A tie is the triangle exactly in the bisector, all three corner values zero (then
        // every vertex's is): decided on the corners, which both sites share. Near ties are
        // split by the values above. Ties within 1e-12 of the scale instead were not
        // transitive: sites a, b within it of a triangle and b, c too, but a and c not, gave
        // a triangle's part nearer c to no cell (half a flat mesh, found by fuzzing); and
        // decided on the pieces' own vertices, one site could drop its piece while the
        // other kept or split its own (found in review).
        if corner_sides.iter().all(|&side| side == 0.0) {
            if (j as usize) < i {
                out.len = 0;
                out.same_site_and_triangle(self);
                return Ok(true);
            }
            return Ok(false);
        }
        if !cuts {
            return Ok(false);
        }
        let mut len = 0;
        // Vertex `a`, or the point at `t` along the edge from vertex `a` to `b`.
        let at = |a: usize, b: usize, t: f64| {
            (
                self.u[a] + (self.u[b] - self.u[a]) * t,
                self.bary[a] + (self.bary[b] - self.bary[a]) * t,
            )
        };
        let mut push = |(u, bary): (DVec3, DVec2), label: u32, len: &mut usize| {
            if *len == PIECE_VERTICES {
                return Err(());
            }
            out.u[*len] = u;
            out.bary[*len] = bary;
            out.label[*len] = label;
            *len += 1;
            Ok(())
        };
        for a in 0..self.len {
            let b = if a + 1 == self.len { 0 } else { a + 1 };
            let (sa, sb) = (s[a], s[b]);
            let vertex = (self.u[a], self.bary[a]);
            if sa <= 0.0 {
                if sb > 0.0 {
                    if sa < 0.0 {
                        push(vertex, self.label[a], &mut len)?;
                        push(at(a, b, sa / (sa - sb)), j, &mut len)?;
                    } else {
                        // The vertex is the exit point itself.
                        push(vertex, j, &mut len)?;
                    }
                } else {
                    push(vertex, self.label[a], &mut len)?;
                }
            } else if sb < 0.0 {
                // Entry: the new vertex lies on edge a → b and starts what is left of it.
                push(at(a, b, sa / (sa - sb)), self.label[a], &mut len)?;
            }
        }
        out.len = if len >= 3 { len } else { 0 };
        out.same_site_and_triangle(self);
        Ok(true)
    }
}

/// Moments of a piece: area, mass, first moment about the site, energy.
#[derive(Clone, Copy, Default)]
struct PieceMoments {
    area: f64,
    mass: f64,
    first: DVec3,
    energy: f64,
}

/// The exact moments of `piece` about its site under the linear density `rho0 + g·u` (`u`
/// relative to the triangle's first corner), over the fan of triangles from the piece's
/// first vertex `p`, in coordinates `w = u − p` (small for a piece however far its site or
/// its triangle's corner), then moved to the site. With `R = Σr`, `U = Σw`, `W = Σ r w`,
/// `S = Σ|w|²`, `Q = Σ r|w|²` over a fan triangle's corners: `∫ρ = A·R/3`,
/// `∫ρw = A(R·U + W)/12`, `∫ρ|w|² = A(R|U|² + 2W·U + R·S + 2Q)/60`; about the site `x`
/// at `s = x − p`: `∫ρ(w − s) = ∫ρw − s·m`, `∫ρ|w − s|² = ∫ρ|w|² − 2s·∫ρw + |s|²m`.
fn piece_moments(piece: &Piece, rho0: f64, g: DVec3) -> PieceMoments {
    let p = piece.u[0];
    let r0 = rho0 + g.dot(p);
    let (mut area, mut mass, mut first, mut second) = (0.0, 0.0, DVec3::ZERO, 0.0);
    for k in 1..piece.len - 1 {
        let (w1, w2) = (piece.u[k] - p, piece.u[k + 1] - p);
        let a = 0.5 * w1.cross(w2).length();
        let (r1, r2) = (r0 + g.dot(w1), r0 + g.dot(w2));
        let r = r0 + r1 + r2;
        let u = w1 + w2;
        let w = w1 * r1 + w2 * r2;
        let s = w1.length_squared() + w2.length_squared();
        let q = r1 * w1.length_squared() + r2 * w2.length_squared();
        area += a;
        mass += a * r / 3.0;
        first += (u * r + w) * (a / 12.0);
        second += a * (r * u.length_squared() + 2.0 * w.dot(u) + r * s + 2.0 * q) / 60.0;
    }
    let s = piece.site - p;
    PieceMoments {
        area,
        mass,
        first: first - s * mass,
        energy: second - 2.0 * s.dot(first) + s.length_squared() * mass,
    }
}

/// The gradient of the linear interpolation of `rho` over the triangle `c`, in its plane.
fn density_gradient(c: [DVec3; 3], rho: [f64; 3]) -> DVec3 {
    let e1 = c[1] - c[0];
    let e2 = c[2] - c[0];
    let normal = e1.cross(e2);
    let n2 = normal.length_squared();
    (e2.cross(normal) * (rho[1] - rho[0]) + normal.cross(e1) * (rho[2] - rho[0])) / n2
}

/// The sites, as points.
#[derive(Clone, Copy)]
struct Sites<'s>(&'s [f64]);

impl Sites<'_> {
    fn at(&self, i: usize) -> DVec3 {
        DVec3::new(self.0[3 * i], self.0[3 * i + 1], self.0[3 * i + 2])
    }
}

/// Checks that `sites` holds finite x, y, z triples in range, at least one.
///
/// # Errors
/// [`Error::SurfaceCoordinateCount`], [`Error::NoSites`], [`Error::NonFiniteSite`].
pub fn validate_surface_sites(sites: &[f64]) -> Result<usize, Error> {
    if sites.len() % 3 != 0 {
        return Err(Error::SurfaceCoordinateCount);
    }
    let n = sites.len() / 3;
    if n == 0 {
        return Err(Error::NoSites);
    }
    if n >= EDGE_LABEL as usize {
        return Err(Error::TooManySites {
            n,
            capacity: EDGE_LABEL as usize - 1,
        });
    }
    for i in 0..n {
        let p = Sites(sites).at(i);
        if !p.is_finite() || p.abs().max_element() > MAX_COORDINATE {
            return Err(Error::NonFiniteSite { index: i });
        }
    }
    Ok(n)
}

/// Triangles per chunk of the triangle loop. The loop runs chunk by chunk, each chunk's
/// flood seeded afresh (the site nearest its first triangle's centroid) and its pieces summed
/// into the cells in triangle order, on one thread or as jobs of an executor alike: the
/// chunks are the same for every thread count, so the bits are too.
pub const CHUNK_TRIANGLES: usize = 64;

/// Pieces a job slot of [`SurfaceWorkspace::with_jobs`] holds before its chunks are summed
/// (about 60 chunks of 64 triangles at two pieces a triangle: a 20,480-triangle mesh in two
/// rounds of eight slots, each round ending in a wait for the slowest slot); a chunk that
/// does not fit in what is left is computed again on the calling thread, with the same bits.
pub const SLOT_PIECES: usize = 8192;

/// Dual-triangle records a job slot holds (a triangle has fewer Voronoi vertices than pieces
/// but the records of a chunk must not run out before its pieces do).
pub const SLOT_DUALS: usize = SLOT_PIECES;

/// `f64`s of a piece record: area, mass, first moment (3), energy.
const PIECE_F64: usize = 6;

/// Fewest sites per job of the nearest-site lists (each list is a few microseconds).
const MIN_SITES_PER_JOB: usize = 64;

/// Computes the RVD of `sites` (x, y, z triples, anywhere in space; sites on the surface
/// for a constrained CVT) on `mesh` under `density`, into `ws`, on the calling thread
/// ([`evaluate_surface_on`] with [`Sequential`]).
///
/// # Errors
/// Those of [`validate_surface_sites`]; [`Error::DuplicateSites`] for two sites closer than
/// [`MIN_SEPARATION`] times the mesh's extent; [`Error::SiteOutsideDomain`] for a site farther than
/// [`SITE_REACH`] times the mesh's extent from its bounding box; [`Error::TooManySites`] if
/// `ws` is too small;
/// [`Error::DuplicateSites`]; [`Error::CellTooComplex`] if a piece needs more than
/// [`PIECE_VERTICES`] vertices; [`Error::NeighbourPoolFull`] if there are more dual triangles
/// than [`dual_capacity`]. After an error `ws` holds no evaluation.
pub fn evaluate_surface(
    mesh: &SurfaceMesh<'_>,
    density: &VertexDensity<'_>,
    sites: &[f64],
    ws: &mut SurfaceWorkspace<'_>,
) -> Result<SurfaceSummary, Error> {
    evaluate_surface_on(&Sequential, mesh, density, sites, ws)
}

/// [`evaluate_surface`] with the nearest-site lists and the triangle loop run as jobs of
/// `executor` (the std adapter's threads), with the same bits and the same errors whatever
/// the executor.
///
/// The lists are split into runs of sites (each list depends on the sites alone). The
/// triangles are cut into chunks of [`CHUNK_TRIANGLES`]; every job slot of `ws`
/// ([`SurfaceWorkspace::with_jobs`]) computes a run of chunks into records of its own, and
/// the records are then added into the cells on the calling thread in triangle order: each
/// cell has at most one piece in a triangle (a convex cell meets a triangle in a convex
/// piece), so every cell's sums are added in the order of the sequential loop. A chunk whose
/// records overflow its slot, or that fails, is computed again at its turn in that loop on
/// the calling thread, which then meets the sequential loop's first error. With fewer than
/// two job slots (a workspace from [`SurfaceWorkspace::new`]) or a single-threaded executor
/// the triangles run on the calling thread.
///
/// # Errors
/// As [`evaluate_surface`].
pub fn evaluate_surface_on<E: Executor>(
    executor: &E,
    mesh: &SurfaceMesh<'_>,
    density: &VertexDensity<'_>,
    sites: &[f64],
    ws: &mut SurfaceWorkspace<'_>,
) -> Result<SurfaceSummary, Error> {
    ws.n = 0;
    ws.duals = 0;
    let n = validate_surface_sites(sites)?;
    if n > ws.capacity {
        return Err(Error::TooManySites {
            n,
            capacity: ws.capacity,
        });
    }
    let sites = Sites(sites);
    let (mesh_lo, mesh_hi) = mesh.bounds();
    let reach = SITE_REACH * (mesh_hi - mesh_lo).max_element();
    for i in 0..n {
        let p = sites.at(i);
        if p.cmplt(mesh_lo - reach).any() || p.cmpgt(mesh_hi + reach).any() {
            return Err(Error::SiteOutsideDomain { index: i });
        }
    }
    let coincident2 = {
        let c = MIN_SEPARATION * (mesh_hi - mesh_lo).max_element();
        c * c
    };
    let cap = ws.capacity;
    let layout = Layout { cap, jobs: ws.jobs };
    let o = UOffsets::new(cap);

    let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
    for i in 0..n {
        lo = lo.min(sites.at(i));
        hi = hi.max(sites.at(i));
    }
    // Cubes about two site spacings wide: a few sites in each cube the surface crosses.
    let grid = Grid3::fit(
        lo,
        hi,
        2.0 * libm::sqrt(mesh.area() / n as f64),
        site_buckets(n),
    );
    let (main_u, slots_u) = ws.u.split_at_mut(layout.main_u32_len());
    let (main_f, slots_f) = ws.f.split_at_mut(layout.main_f64_len());
    let (start, rest) = main_u[o.start..].split_at_mut(o.items - o.start);
    let (items, rest) = rest.split_at_mut(o.nearest - o.items);
    let (nearest, rest) = rest.split_at_mut(o.nearest_len - o.nearest);
    let (nearest_len, rest) = rest.split_at_mut(o.stamp - o.nearest_len);
    let (stamp, rest) = rest.split_at_mut(o.queue - o.stamp);
    let (queue, rest) = rest.split_at_mut(o.flags - o.queue);
    let (flags, rest) = rest.split_at_mut(o.valence - o.flags);
    let (valence, rest) = rest.split_at_mut(o.duals - o.valence);
    let (duals, order) = rest.split_at_mut(o.order - o.duals);
    let items_len = items.len();
    let buckets = Buckets::build_boxes(&grid, n, |i| (sites.at(i), sites.at(i)), start, items)
        .ok_or(Error::BufferTooSmall {
            needed: n,
            got: items_len,
        })?;
    let index = SiteIndex {
        grid,
        buckets: &buckets,
        sites,
    };
    nearest_lists(
        executor,
        &index,
        &mut nearest[..NEAREST_SITES * n],
        &mut nearest_len[..n],
        coincident2,
    )?;
    let (nearest, nearest_len) = (&*nearest, &*nearest_len);

    let (mass, rest) = main_f.split_at_mut(cap);
    let (first, rest) = rest.split_at_mut(3 * cap);
    let (energy, area) = rest.split_at_mut(cap);
    mass[..n].fill(0.0);
    first[..3 * n].fill(0.0);
    energy[..n].fill(0.0);
    area[..n].fill(0.0);
    stamp[..n].fill(u32::MAX);
    flags[..n].fill(0);
    valence[..n].fill(0);

    let flood = Flood {
        mesh,
        density,
        index: &index,
        nearest,
        nearest_len,
        n,
    };
    let mut totals = Totals {
        mass,
        first,
        energy,
        area,
        flags,
        duals,
        records: 0,
        cap,
    };
    let chunks = mesh.triangles().len().div_ceil(CHUNK_TRIANGLES);
    let slots = match executor.parallelism() {
        0 | 1 => 0,
        // Several slots a thread, so that one whose chunks run long holds no thread idle.
        p => (4 * p).min(ws.jobs).min(MAX_JOBS).min(chunks),
    };
    if slots < 2 {
        for c in 0..chunks {
            flood.chunk(c, stamp, queue, &mut totals)?;
        }
    } else {
        let mut jobs: heapless::Vec<Job<'_>, MAX_JOBS> = heapless::Vec::new();
        let (mut su, mut sf) = (slots_u, slots_f);
        for _ in 0..slots {
            let (u, rest_u) = core::mem::take(&mut su).split_at_mut(Layout::slot_u32_len(cap));
            let (f, rest_f) = core::mem::take(&mut sf).split_at_mut(Layout::slot_f64_len());
            (su, sf) = (rest_u, rest_f);
            let (slot_stamp, u) = u.split_at_mut(cap);
            let (slot_queue, u) = u.split_at_mut(cap);
            let (piece_sites, slot_duals) = u.split_at_mut(2 * SLOT_PIECES);
            slot_stamp[..n].fill(u32::MAX);
            let job = Job {
                stamp: slot_stamp,
                queue: slot_queue,
                sink: SlotSink {
                    sites: piece_sites,
                    moments: f,
                    duals: slot_duals,
                    pieces: 0,
                    records: 0,
                },
                chunks: 0..0,
                done: 0,
                most: (1, 1),
            };
            if jobs.push(job).is_err() {
                unreachable!("slots ≤ MAX_JOBS");
            }
        }
        // Chunks per slot in a round: one to begin with, then as many as the fullest chunk
        // seen so far leaves room for twice over.
        let mut per_slot = 1usize;
        let mut next = 0usize;
        while next < chunks {
            for job in jobs.iter_mut() {
                let end = (next + per_slot).min(chunks);
                job.chunks = next..end;
                next = end;
                job.done = 0;
                job.sink.pieces = 0;
                job.sink.records = 0;
            }
            executor.for_each(&mut jobs, |job| job.run(&flood));
            for job in jobs.iter_mut() {
                job.sink.replay(&mut totals)?;
                for c in job.chunks.start + job.done..job.chunks.end {
                    flood.chunk(c, stamp, queue, &mut totals)?;
                }
            }
            let (most_pieces, most_duals) = jobs
                .iter()
                .fold((1, 1), |(p, d), j| (p.max(j.most.0), d.max(j.most.1)));
            let fit = (SLOT_PIECES / (2 * most_pieces)).min(SLOT_DUALS / (2 * most_duals));
            per_slot = fit.clamp(1, (chunks - next).div_ceil(slots).max(1));
        }
    }
    let Totals {
        mass,
        energy,
        area,
        flags,
        duals,
        records,
        ..
    } = totals;

    // Distinct dual triangles: records sorted by (sites, mesh triangle), the first of each
    // triple kept.
    let order = &mut order[..records];
    for (k, r) in order.iter_mut().enumerate() {
        *r = k as u32;
    }
    let key = |r: u32| {
        let r = &duals[4 * r as usize..4 * r as usize + 4];
        (r[0], r[1], r[2], r[3])
    };
    order.sort_unstable_by_key(|&r| key(r));
    let mut distinct = 0usize;
    for k in 0..records {
        let (a, b, c, _) = key(order[k]);
        if distinct > 0 {
            let (pa, pb, pc, _) = key(order[distinct - 1]);
            if (pa, pb, pc) == (a, b, c) {
                continue;
            }
        }
        order[distinct] = order[k];
        distinct += 1;
        for s in [a, b, c] {
            valence[s as usize] += 1;
        }
    }

    let mut summary = SurfaceSummary {
        n,
        dual_triangles: distinct,
        ..SurfaceSummary::default()
    };
    for i in 0..n {
        summary.energy += energy[i];
        summary.mass += mass[i];
        summary.area += area[i];
        if flags[i] & BOUNDARY != 0 {
            summary.boundary_sites += 1;
        } else if valence[i] != 6 {
            summary.interior_irregular += 1;
        }
    }
    ws.n = n;
    ws.duals = distinct;
    Ok(summary)
}

/// Each site's nearest-site list, as runs of sites on `executor`; the error of the first
/// site (in index order) that has one, as the sequential loop would meet it.
fn nearest_lists<E: Executor>(
    executor: &E,
    index: &SiteIndex<'_, '_>,
    nearest: &mut [u32],
    nearest_len: &mut [u32],
    coincident2: f64,
) -> Result<(), Error> {
    let n = nearest_len.len();
    let fill = |start: usize, lists: &mut [u32], lens: &mut [u32]| -> Result<(), Error> {
        for (k, len) in lens.iter_mut().enumerate() {
            let list = &mut lists[NEAREST_SITES * k..NEAREST_SITES * (k + 1)];
            *len = index.nearest_k(start + k, list, coincident2)? as u32;
        }
        Ok(())
    };
    let jobs = job_count(executor, n, MIN_SITES_PER_JOB, 4);
    if jobs <= 1 {
        return fill(0, nearest, nearest_len);
    }
    struct ListJob<'a> {
        start: usize,
        lists: &'a mut [u32],
        lens: &'a mut [u32],
        result: Result<(), Error>,
    }
    let mut items: heapless::Vec<ListJob<'_>, MAX_JOBS> = heapless::Vec::new();
    for ((start, lists), (_, lens)) in
        runs(nearest, NEAREST_SITES, jobs)
            .into_iter()
            .zip(runs(nearest_len, 1, jobs))
    {
        let job = ListJob {
            start,
            lists,
            lens,
            result: Ok(()),
        };
        if items.push(job).is_err() {
            unreachable!("jobs ≤ MAX_JOBS");
        }
    }
    executor.for_each(&mut items, |job| {
        job.result = fill(job.start, job.lists, job.lens);
    });
    items.into_iter().try_for_each(|job| job.result)
}

/// Why a job slot stopped before the end of its run: its records are full, or the chunk
/// failed (the calling thread computes it again and meets the error itself).
enum SlotStop {
    Full,
    Failed,
}

impl From<Error> for SlotStop {
    fn from(_: Error) -> Self {
        SlotStop::Failed
    }
}

/// Where the pieces of a flood go: into the cells' sums, or into a job slot's records.
trait PieceSink {
    /// Why the sink stops a flood (an evaluation error among others).
    type Stop: From<Error>;
    /// The piece of site `i`, touching the mesh boundary or not.
    fn piece(&mut self, i: usize, m: &PieceMoments, boundary: bool) -> Result<(), Self::Stop>;
    /// A dual record: its three sites (the lowest first) and its mesh triangle.
    fn dual(&mut self, record: [u32; 4]) -> Result<(), Self::Stop>;
}

/// The cells' sums and the dual records of the workspace.
struct Totals<'a> {
    mass: &'a mut [f64],
    first: &'a mut [f64],
    energy: &'a mut [f64],
    area: &'a mut [f64],
    flags: &'a mut [u32],
    duals: &'a mut [u32],
    records: usize,
    cap: usize,
}

impl PieceSink for Totals<'_> {
    type Stop = Error;

    fn piece(&mut self, i: usize, m: &PieceMoments, boundary: bool) -> Result<(), Error> {
        self.area[i] += m.area;
        self.mass[i] += m.mass;
        self.first[3 * i] += m.first.x;
        self.first[3 * i + 1] += m.first.y;
        self.first[3 * i + 2] += m.first.z;
        self.energy[i] += m.energy;
        if boundary {
            self.flags[i] |= BOUNDARY;
        }
        Ok(())
    }

    fn dual(&mut self, record: [u32; 4]) -> Result<(), Error> {
        if self.records == dual_capacity(self.cap) {
            return Err(Error::NeighbourPoolFull {
                site: record[0] as usize,
            });
        }
        self.duals[4 * self.records..4 * self.records + 4].copy_from_slice(&record);
        self.records += 1;
        Ok(())
    }
}

/// A job slot's records: pieces (site and boundary flag; moments) and dual records, in the
/// order the sequential loop would have added them.
struct SlotSink<'a> {
    sites: &'a mut [u32],
    moments: &'a mut [f64],
    duals: &'a mut [u32],
    pieces: usize,
    records: usize,
}

impl PieceSink for SlotSink<'_> {
    type Stop = SlotStop;

    fn piece(&mut self, i: usize, m: &PieceMoments, boundary: bool) -> Result<(), SlotStop> {
        let k = self.pieces;
        if k == SLOT_PIECES {
            return Err(SlotStop::Full);
        }
        self.sites[2 * k] = i as u32;
        self.sites[2 * k + 1] = boundary as u32;
        self.moments[PIECE_F64 * k..PIECE_F64 * (k + 1)]
            .copy_from_slice(&[m.area, m.mass, m.first.x, m.first.y, m.first.z, m.energy]);
        self.pieces += 1;
        Ok(())
    }

    fn dual(&mut self, record: [u32; 4]) -> Result<(), SlotStop> {
        let k = self.records;
        if k == SLOT_DUALS {
            return Err(SlotStop::Full);
        }
        self.duals[4 * k..4 * k + 4].copy_from_slice(&record);
        self.records += 1;
        Ok(())
    }
}

impl SlotSink<'_> {
    /// Adds the records into `totals`, in their order.
    fn replay(&self, totals: &mut Totals<'_>) -> Result<(), Error> {
        for k in 0..self.pieces {
            let f = &self.moments[PIECE_F64 * k..PIECE_F64 * (k + 1)];
            let m = PieceMoments {
                area: f[0],
                mass: f[1],
                first: DVec3::new(f[2], f[3], f[4]),
                energy: f[5],
            };
            totals.piece(self.sites[2 * k] as usize, &m, self.sites[2 * k + 1] != 0)?;
        }
        for k in 0..self.records {
            let r = &self.duals[4 * k..4 * k + 4];
            totals.dual([r[0], r[1], r[2], r[3]])?;
        }
        Ok(())
    }
}

/// A job slot: its flood scratch, its records and the run of chunks of this round.
struct Job<'a> {
    stamp: &'a mut [u32],
    queue: &'a mut [u32],
    sink: SlotSink<'a>,
    chunks: core::ops::Range<usize>,
    /// Chunks of the run recorded in full.
    done: usize,
    /// Most pieces and dual records of one chunk so far (for the next round's runs).
    most: (usize, usize),
}

impl Job<'_> {
    /// Floods the run's chunks into the records until one does not fit or fails; its
    /// partial records are dropped, and it and the rest are left to the calling thread.
    fn run(&mut self, flood: &Flood<'_, '_, '_>) {
        for c in self.chunks.clone() {
            let (pieces, records) = (self.sink.pieces, self.sink.records);
            if flood
                .chunk(c, self.stamp, self.queue, &mut self.sink)
                .is_err()
            {
                self.sink.pieces = pieces;
                self.sink.records = records;
                return;
            }
            self.done += 1;
            self.most.0 = self.most.0.max(self.sink.pieces - pieces);
            self.most.1 = self.most.1.max(self.sink.records - records);
        }
    }
}

/// What the flood of a triangle reads.
struct Flood<'a, 'i, 's> {
    mesh: &'a SurfaceMesh<'a>,
    density: &'a VertexDensity<'a>,
    index: &'a SiteIndex<'i, 's>,
    nearest: &'a [u32],
    nearest_len: &'a [u32],
    n: usize,
}

impl Flood<'_, '_, '_> {
    /// The pieces of the triangles of chunk `c`, into `sink`, each triangle's in the order
    /// its flood finds them. `stamp` (one per site) must hold no triangle index of the
    /// chunk; `queue` holds one per site.
    fn chunk<S: PieceSink>(
        &self,
        c: usize,
        stamp: &mut [u32],
        queue: &mut [u32],
        sink: &mut S,
    ) -> Result<(), S::Stop> {
        let (mesh, index, nearest, nearest_len) =
            (self.mesh, self.index, self.nearest, self.nearest_len);
        let triangles =
            c * CHUNK_TRIANGLES..((c + 1) * CHUNK_TRIANGLES).min(mesh.triangles().len());
        let mut piece = Piece::new();
        let mut clipped = Piece::new();
        let mut last_seed = None;
        for t in triangles {
            let corners = mesh.corners(t);
            let rho = self.density.corners(mesh, t);
            let g = if self.density.is_uniform() {
                DVec3::ZERO
            } else {
                density_gradient(corners, rho)
            };
            let centroid = (corners[0] + corners[1] + corners[2]) / 3.0;
            // Any site whose cell meets the triangle seeds its flood. Consecutive triangles
            // are mostly near each other, so a walk from the last seed through the
            // nearest-site lists usually finds one. If its piece is empty, the next
            // candidates are the site nearest the centroid (whose cell holds the centroid, up
            // to rounding: two sites 1e-10 apart off a flat mesh tie in distance and not in
            // their bisector), its nearest sites, and at last every site.
            let seed = match last_seed {
                Some(s) => index.walk_towards(s, centroid, nearest, nearest_len),
                None => index.nearest(centroid),
            };
            let mut candidates = SeedCandidates {
                centroid,
                nearest: None,
                next: 0,
            };
            let mut found = false;
            stamp[seed as usize] = t as u32;
            queue[0] = seed;
            let (mut head, mut tail) = (0usize, 1usize);
            while head < tail {
                let i = queue[head] as usize;
                head += 1;
                let xi = index.sites.at(i);
                piece.triangle(corners, xi);
                let list = &nearest[NEAREST_SITES * i..NEAREST_SITES * i + nearest_len[i] as usize];
                let cutters = index
                    .clip_certified(i, list, &mut piece, &mut clipped)
                    .map_err(|()| Error::CellTooComplex { site: i })?;
                if piece.len < 3 {
                    // The region across the edge that brought this site here belongs to the
                    // sites that cut its piece away: they carry the flood on. (Two sites
                    // closer than rounding share one bisector with a third, so that third's
                    // piece names only one of them, maybe the one with nothing.)
                    for c in cutters.iter() {
                        if stamp[c as usize] != t as u32 {
                            stamp[c as usize] = t as u32;
                            queue[tail] = c;
                            tail += 1;
                        }
                    }
                    if !found {
                        while let Some(c) = candidates.next(index, nearest, nearest_len, self.n) {
                            if stamp[c as usize] != t as u32 {
                                stamp[c as usize] = t as u32;
                                queue[tail] = c;
                                tail += 1;
                                break;
                            }
                        }
                    }
                    continue;
                }
                if !found {
                    found = true;
                    last_seed = Some(i as u32);
                }
                let m = piece_moments(&piece, rho[0], g);
                let mut boundary = false;
                for k in 0..piece.len {
                    let label = piece.label[k];
                    if label >= EDGE_LABEL {
                        boundary |= mesh.across(t, (label - EDGE_LABEL) as usize) == NO_TRIANGLE;
                        continue;
                    }
                    if stamp[label as usize] != t as u32 {
                        stamp[label as usize] = t as u32;
                        queue[tail] = label;
                        tail += 1;
                    }
                    // The vertex where the previous edge ends and this one starts: a Voronoi
                    // vertex of three sites when both are bisectors; the lowest site records
                    // it.
                    let prev = piece.label[(k + piece.len - 1) % piece.len];
                    if prev < EDGE_LABEL && prev != label && i < prev as usize && i < label as usize
                    {
                        sink.dual([i as u32, prev.min(label), prev.max(label), t as u32])?;
                    }
                }
                sink.piece(i, &m, boundary)?;
            }
        }
        Ok(())
    }
}

/// The sites tried in turn to seed a triangle's flood when the first has an empty piece.
struct SeedCandidates {
    centroid: DVec3,
    /// The site nearest the centroid, once found.
    nearest: Option<u32>,
    next: usize,
}

impl SeedCandidates {
    /// The next candidate: the site nearest the centroid, its nearest sites, then every site.
    fn next(
        &mut self,
        index: &SiteIndex<'_, '_>,
        nearest: &[u32],
        nearest_len: &[u32],
        n: usize,
    ) -> Option<u32> {
        let k = self.next;
        self.next += 1;
        let first = *self
            .nearest
            .get_or_insert_with(|| index.nearest(self.centroid));
        if k == 0 {
            return Some(first);
        }
        let f = first as usize;
        let len = nearest_len[f] as usize;
        if k <= len {
            return Some(nearest[NEAREST_SITES * f + k - 1]);
        }
        let all = k - 1 - len;
        (all < n).then_some(all as u32)
    }
}

/// The sites on their grid.
struct SiteIndex<'a, 's> {
    grid: Grid3,
    buckets: &'a Buckets<'a>,
    sites: Sites<'s>,
}

impl SiteIndex<'_, '_> {
    /// The site nearest `q` (the lowest index among equally near ones).
    fn nearest(&self, q: DVec3) -> u32 {
        let home = self.grid.cube_of(q);
        let (mut best, mut best_d2) = (u32::MAX, f64::INFINITY);
        for k in 0..=self.grid.last_ring(home) {
            let bound = self.grid.ring_bound(q, home, k);
            if bound * bound > best_d2 {
                break;
            }
            self.grid.for_each_bucket_in_ring(home, k, |b| {
                for &j in self.buckets.bucket(b) {
                    let d2 = (self.sites.at(j as usize) - q).length_squared();
                    if d2 < best_d2 || (d2 == best_d2 && j < best) {
                        best = j;
                        best_d2 = d2;
                    }
                }
            });
        }
        best
    }

    /// From site `start`, steps to the site of its nearest-site list nearest `q` while that
    /// is nearer `q`, and returns where it stops (a local minimum of the distance to `q`).
    fn walk_towards(&self, start: u32, q: DVec3, nearest: &[u32], nearest_len: &[u32]) -> u32 {
        let mut at = start as usize;
        let mut d2 = (self.sites.at(at) - q).length_squared();
        loop {
            let list = &nearest[NEAREST_SITES * at..NEAREST_SITES * at + nearest_len[at] as usize];
            let mut next = at;
            for &j in list {
                let dj = (self.sites.at(j as usize) - q).length_squared();
                if dj < d2 {
                    d2 = dj;
                    next = j as usize;
                }
            }
            if next == at {
                return at as u32;
            }
            at = next;
        }
    }

    /// Writes the (up to) [`NEAREST_SITES`] sites nearest site `i`, by increasing
    /// (distance, index), into `out`; returns how many.
    fn nearest_k(&self, i: usize, out: &mut [u32], coincident2: f64) -> Result<usize, Error> {
        let p = self.sites.at(i);
        let home = self.grid.cube_of(p);
        let mut d2s = [0.0f64; NEAREST_SITES];
        let mut len = 0usize;
        for k in 0..=self.grid.last_ring(home) {
            if len == NEAREST_SITES {
                let bound = self.grid.ring_bound(p, home, k);
                if bound * bound > d2s[NEAREST_SITES - 1] {
                    break;
                }
            }
            let mut duplicate = None;
            self.grid.for_each_bucket_in_ring(home, k, |b| {
                for &j in self.buckets.bucket(b) {
                    if j as usize == i {
                        continue;
                    }
                    let d2 = (self.sites.at(j as usize) - p).length_squared();
                    if d2 <= coincident2 {
                        duplicate = Some(j as usize);
                    }
                    let key = (d2, j);
                    if len == NEAREST_SITES && key >= (d2s[len - 1], out[len - 1]) {
                        continue;
                    }
                    let mut at = len.min(NEAREST_SITES - 1);
                    while at > 0 && key < (d2s[at - 1], out[at - 1]) {
                        d2s[at] = d2s[at - 1];
                        out[at] = out[at - 1];
                        at -= 1;
                    }
                    d2s[at] = d2;
                    out[at] = j;
                    len = (len + 1).min(NEAREST_SITES);
                }
            });
            if let Some(j) = duplicate {
                return Err(Error::DuplicateSites {
                    a: i.min(j),
                    b: i.max(j),
                });
            }
        }
        Ok(len)
    }

    /// Clips `piece` (of site `i`) by the bisectors of its nearest sites `list` until
    /// certified, then, if the list ran out first, by the sites beyond it on the grid.
    fn clip_certified(
        &self,
        i: usize,
        list: &[u32],
        piece: &mut Piece,
        scratch: &mut Piece,
    ) -> Result<Cutters, ()> {
        let xi = self.sites.at(i);
        let mut r2 = piece.radius2();
        let mut cutters = Cutters {
            sites: [0; CUTTERS],
            count: 0,
        };
        let mut clip = |j: u32, piece: &mut Piece, r2: &mut f64| -> Result<bool, ()> {
            let d = self.sites.at(j as usize) - xi;
            let d2 = d.length_squared();
            if d2 >= 4.0 * *r2 {
                return Ok(false);
            }
            if piece.clip(i, self.sites.at(j as usize), j, scratch)? {
                piece.copy_from(scratch);
                *r2 = piece.radius2();
                cutters.sites[cutters.count % CUTTERS] = j;
                cutters.count += 1;
            }
            Ok(true)
        };
        for &j in list {
            let d2 = (self.sites.at(j as usize) - xi).length_squared();
            // Sorted by distance: the first site past the security radius certifies.
            if d2 >= 4.0 * r2 || piece.len == 0 {
                return Ok(cutters);
            }
            clip(j, piece, &mut r2)?;
        }
        if list.len() < NEAREST_SITES || piece.len == 0 {
            return Ok(cutters); // every other site is in the list
        }
        // Beyond the list: sites after its last by (distance, index), ring by ring.
        let last = list[NEAREST_SITES - 1];
        let last_key = ((self.sites.at(last as usize) - xi).length_squared(), last);
        let home = self.grid.cube_of(xi);
        let mut failed = false;
        for k in 0..=self.grid.last_ring(home) {
            let bound = self.grid.ring_bound(xi, home, k);
            if bound * bound >= 4.0 * r2 || piece.len == 0 || failed {
                break;
            }
            self.grid.for_each_bucket_in_ring(home, k, |b| {
                for &j in self.buckets.bucket(b) {
                    if failed || j as usize == i {
                        continue;
                    }
                    let d2 = (self.sites.at(j as usize) - xi).length_squared();
                    if (d2, j) <= last_key {
                        continue;
                    }
                    failed |= clip(j, piece, &mut r2).is_err();
                }
            });
        }
        if failed {
            Err(())
        } else {
            Ok(cutters)
        }
    }
}

/// Sites whose bisectors cut a piece (the last [`CUTTERS`] of them).
struct Cutters {
    sites: [u32; CUTTERS],
    count: usize,
}

impl Cutters {
    fn iter(&self) -> impl Iterator<Item = u32> + '_ {
        self.sites[..self.count.min(CUTTERS)].iter().copied()
    }
}

/// Cutters remembered per piece.
const CUTTERS: usize = 16;
