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

use glam::DVec3;

use super::grid3::{Buckets, Grid3};
use super::mesh::{SurfaceMesh, MAX_COORDINATE, NO_TRIANGLE};
use super::VertexDensity;
use crate::error::Error;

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

/// A piece is in a bisector when every vertex is within this fraction of the side test's
/// magnitude of it: rounding, not geometry.
const ON_BISECTOR: f64 = 1e-12;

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

/// Where each array lives in the workspace's buffers, for `cap` sites.
#[derive(Clone, Copy, Debug)]
struct Layout {
    cap: usize,
}

impl Layout {
    const fn f64_len(&self) -> usize {
        // mass, first moment (3), energy, area
        6 * self.cap
    }

    const fn u32_len(&self) -> usize {
        let c = self.cap;
        // bucket offsets, bucket items, nearest lists and their lengths, stamps, flood queue,
        // flags, valences, dual records (4 each) and their order
        (site_buckets(c) + 1) + c + NEAREST_SITES * c + c + c + c + c + c + 5 * dual_capacity(c)
    }
}

/// Caller-owned storage for the RVD of up to `capacity()` sites (about 250 bytes per site).
#[derive(Debug)]
pub struct SurfaceWorkspace<'a> {
    f: &'a mut [f64],
    u: &'a mut [u32],
    capacity: usize,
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
        Layout { cap: n }.f64_len()
    }

    /// `u32` elements needed for `n` sites.
    pub const fn u32_len(n: usize) -> usize {
        Layout { cap: n }.u32_len()
    }

    /// A workspace over the caller's buffers; its capacity is the largest `n` both fit.
    pub fn new(f: &'a mut [f64], u: &'a mut [u32]) -> Self {
        let capacity = crate::workspace::largest_fitting(f.len() / 6 + 1, |n| {
            Self::f64_len(n) <= f.len() && Self::u32_len(n) <= u.len()
        });
        SurfaceWorkspace {
            f,
            u,
            capacity,
            n: 0,
            duals: 0,
        }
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
    label: [u32; PIECE_VERTICES],
    len: usize,
    /// The site, relative to the triangle's first corner.
    site: DVec3,
}

impl Piece {
    fn new() -> Self {
        Piece {
            u: [DVec3::ZERO; PIECE_VERTICES],
            label: [0; PIECE_VERTICES],
            len: 0,
            site: DVec3::ZERO,
        }
    }

    /// The triangle `corners`, for the site at `site`.
    fn triangle(&mut self, corners: [DVec3; 3], site: DVec3) {
        for k in 0..3 {
            self.u[k] = corners[k] - corners[0];
            self.label[k] = EDGE_LABEL + k as u32;
        }
        self.len = 3;
        self.site = site - corners[0];
    }

    /// Largest squared distance from the site to a vertex.
    fn radius2(&self) -> f64 {
        self.u[..self.len]
            .iter()
            .fold(0.0, |r, u| r.max((*u - self.site).length_squared()))
    }

    /// Keeps the part nearer the site (number `i`) than the site `j` at offset `d`
    /// (`d2 = |d|²`), writing it to `out`; false (and `out` untouched) if the bisector cuts
    /// nothing. A piece lying in the bisector to rounding (two sites mirrored in its plane,
    /// equally near all of it) goes to the lower-numbered site, so that the two do not both
    /// keep it, nor split it by rounding noise.
    fn clip(&self, i: usize, d: DVec3, d2: f64, j: u32, out: &mut Piece) -> Result<bool, ()> {
        // (u − site)·d − |d|²/2, the signed distance past the bisector times |d|.
        let offset = self.site.dot(d) + 0.5 * d2;
        let mut s = [0.0f64; PIECE_VERTICES];
        let mut cuts = false;
        let (mut largest, mut reach) = (0.0f64, 0.0f64);
        for k in 0..self.len {
            s[k] = self.u[k].dot(d) - offset;
            cuts |= s[k] > 0.0;
            largest = largest.max(libm::fabs(s[k]));
            reach = reach.max(self.u[k].length_squared());
        }
        let scale = libm::sqrt(reach * d2) + libm::fabs(self.site.dot(d)) + d2;
        if largest <= ON_BISECTOR * scale {
            if (j as usize) < i {
                out.len = 0;
                out.site = self.site;
                return Ok(true);
            }
            return Ok(false);
        }
        if !cuts {
            return Ok(false);
        }
        let mut len = 0;
        let mut push = |u: DVec3, label: u32, len: &mut usize| {
            if *len == PIECE_VERTICES {
                return Err(());
            }
            out.u[*len] = u;
            out.label[*len] = label;
            *len += 1;
            Ok(())
        };
        for a in 0..self.len {
            let b = if a + 1 == self.len { 0 } else { a + 1 };
            let (sa, sb) = (s[a], s[b]);
            if sa <= 0.0 {
                if sb > 0.0 {
                    if sa < 0.0 {
                        push(self.u[a], self.label[a], &mut len)?;
                        let t = sa / (sa - sb);
                        push(self.u[a] + (self.u[b] - self.u[a]) * t, j, &mut len)?;
                    } else {
                        // The vertex is the exit point itself.
                        push(self.u[a], j, &mut len)?;
                    }
                } else {
                    push(self.u[a], self.label[a], &mut len)?;
                }
            } else if sb < 0.0 {
                // Entry: the new vertex lies on edge a → b and starts what is left of it.
                let t = sa / (sa - sb);
                push(
                    self.u[a] + (self.u[b] - self.u[a]) * t,
                    self.label[a],
                    &mut len,
                )?;
            }
        }
        out.len = if len >= 3 { len } else { 0 };
        out.site = self.site;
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

/// Computes the RVD of `sites` (x, y, z triples, anywhere in space; sites on the surface
/// for a constrained CVT) on `mesh` under `density`, into `ws`.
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
    let (start, rest) = ws.u[o.start..].split_at_mut(o.items - o.start);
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
    for i in 0..n {
        let list = &mut nearest[NEAREST_SITES * i..NEAREST_SITES * (i + 1)];
        nearest_len[i] = index.nearest_k(i, list, coincident2)? as u32;
    }

    let (mass, rest) = ws.f.split_at_mut(cap);
    let (first, rest) = rest.split_at_mut(3 * cap);
    let (energy, area) = rest.split_at_mut(cap);
    mass[..n].fill(0.0);
    first[..3 * n].fill(0.0);
    energy[..n].fill(0.0);
    area[..n].fill(0.0);
    stamp[..n].fill(u32::MAX);
    flags[..n].fill(0);
    valence[..n].fill(0);

    let mut piece = Piece::new();
    let mut clipped = Piece::new();
    let mut records = 0usize;
    let mut last_seed = None;
    for t in 0..mesh.triangles().len() {
        let corners = mesh.corners(t);
        let rho = density.corners(mesh, t);
        let g = if density.is_uniform() {
            DVec3::ZERO
        } else {
            density_gradient(corners, rho)
        };
        let centroid = (corners[0] + corners[1] + corners[2]) / 3.0;
        // Any site whose cell meets the triangle seeds its flood. Consecutive triangles are
        // mostly near each other, so a walk from the last seed through the nearest-site lists
        // usually finds one. If its piece is empty, the next candidates are the site nearest
        // the centroid (whose cell holds the centroid, up to rounding: two sites 1e-10 apart
        // off a flat mesh tie in distance and not in their bisector), its nearest sites, and
        // at last every site.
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
            let xi = sites.at(i);
            piece.triangle(corners, xi);
            let list = &nearest[NEAREST_SITES * i..NEAREST_SITES * i + nearest_len[i] as usize];
            let cutters = index
                .clip_certified(i, list, &mut piece, &mut clipped)
                .map_err(|()| Error::CellTooComplex { site: i })?;
            if piece.len < 3 {
                // The region across the edge that brought this site here belongs to the
                // sites that cut its piece away: they carry the flood on. (Two sites closer
                // than rounding share one bisector with a third, so that third's piece
                // names only one of them, maybe the one with nothing.)
                for c in cutters.iter() {
                    if stamp[c as usize] != t as u32 {
                        stamp[c as usize] = t as u32;
                        queue[tail] = c;
                        tail += 1;
                    }
                }
                if !found {
                    while let Some(c) = candidates.next(&index, nearest, nearest_len, n) {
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
            area[i] += m.area;
            mass[i] += m.mass;
            first[3 * i] += m.first.x;
            first[3 * i + 1] += m.first.y;
            first[3 * i + 2] += m.first.z;
            energy[i] += m.energy;
            for k in 0..piece.len {
                let label = piece.label[k];
                if label >= EDGE_LABEL {
                    if mesh.across(t, (label - EDGE_LABEL) as usize) == NO_TRIANGLE {
                        flags[i] |= BOUNDARY;
                    }
                    continue;
                }
                if stamp[label as usize] != t as u32 {
                    stamp[label as usize] = t as u32;
                    queue[tail] = label;
                    tail += 1;
                }
                // The vertex where the previous edge ends and this one starts: a Voronoi
                // vertex of three sites when both are bisectors; the lowest site records it.
                let prev = piece.label[(k + piece.len - 1) % piece.len];
                if prev < EDGE_LABEL && prev != label && i < prev as usize && i < label as usize {
                    if records == dual_capacity(cap) {
                        return Err(Error::NeighbourPoolFull { site: i });
                    }
                    let r = &mut duals[4 * records..4 * records + 4];
                    r[0] = i as u32;
                    r[1] = prev.min(label);
                    r[2] = prev.max(label);
                    r[3] = t as u32;
                    records += 1;
                }
            }
        }
    }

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
            if piece.clip(i, d, d2, j, scratch)? {
                core::mem::swap(piece, scratch);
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
