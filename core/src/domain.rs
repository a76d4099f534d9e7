//! Domains Ω: convex polygons, periodic rectangles, Lu's hexagon patterns and general polygons
//! with holes (the latter in [`crate::polygon`]).
//!
//! A non-convex domain is handled as a set of disjoint convex *pieces* (SPEC §2): a restricted
//! cell is the plane Voronoi cell intersected with each piece it overlaps. Seams between pieces
//! are labelled [`crate::clip::INTERNAL`] and are not edges of the tessellation.

use glam::DVec2;

use crate::clip::{Overflow, Polygon, BOUNDARY, INTERNAL};
use crate::error::DomainError;
use crate::geometry::{area_resolvable, check_extent, coordinate_ok, cross, Aabb};
use crate::polygon::PolygonDomain;

/// Vertex capacity of a [`ConvexDomain`].
pub const CONVEX_CAPACITY: usize = 32;

const SQRT3: f64 = 1.732_050_807_568_877_2;

/// A domain Ω in which sites live.
///
/// The convex variant holds its vertices inline (no allocation), so it is the largest; pass
/// domains by reference where size matters.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug)]
pub enum Domain<'a> {
    /// A convex polygon.
    Convex(ConvexDomain),
    /// A rectangle `[0, W) × [0, H)` with opposite sides identified (a flat torus).
    Periodic(PeriodicDomain),
    /// Lu's union of M×R regular hexagons (non-convex, zig-zag border).
    HexPattern(HexPattern),
    /// A general simple polygon, convex or not, with holes, triangulated in caller storage.
    Polygon(PolygonDomain<'a>),
}

impl<'a> Domain<'a> {
    /// `[0,1]²` (Ye 2019).
    pub fn unit() -> Domain<'static> {
        Domain::Convex(ConvexDomain::from_corners(DVec2::ZERO, DVec2::ONE))
    }

    /// `[−1,1]²` (Lu 2012).
    pub fn sq1() -> Domain<'static> {
        Domain::Convex(ConvexDomain::from_corners(DVec2::splat(-1.0), DVec2::ONE))
    }

    /// `[−2,2]²` (Lu 2012, the 444-site ρ1 example).
    pub fn sq2() -> Domain<'static> {
        Domain::Convex(ConvexDomain::from_corners(
            DVec2::splat(-2.0),
            DVec2::splat(2.0),
        ))
    }

    /// Regular octagon of circumradius 2 centred at 0, with vertices at angles `k·45°`.
    pub fn oct() -> Domain<'static> {
        let h = core::f64::consts::FRAC_1_SQRT_2 * 2.0;
        let v = [
            (2.0, 0.0),
            (h, h),
            (0.0, 2.0),
            (-h, h),
            (-2.0, 0.0),
            (-h, -h),
            (0.0, -2.0),
            (h, -h),
        ];
        Domain::Convex(ConvexDomain::from_fixed(&v))
    }

    /// Regular hexagon with vertices `(±2, 0)`, `(±1, ±√3)` (Lu Fig. 5).
    pub fn hex() -> Domain<'static> {
        let v = [
            (2.0, 0.0),
            (1.0, SQRT3),
            (-1.0, SQRT3),
            (-2.0, 0.0),
            (-1.0, -SQRT3),
            (1.0, -SQRT3),
        ];
        Domain::Convex(ConvexDomain::from_fixed(&v))
    }

    /// Area |Ω|.
    pub fn area(&self) -> f64 {
        match self {
            Domain::Convex(c) => c.area,
            Domain::Periodic(p) => p.size.x * p.size.y,
            Domain::HexPattern(h) => h.area(),
            Domain::Polygon(p) => p.area(),
        }
    }

    /// Bounding box (for periodic domains, the fundamental rectangle).
    pub fn bounding_box(&self) -> Aabb {
        match self {
            Domain::Convex(c) => c.bbox,
            Domain::Periodic(p) => Aabb::new(DVec2::ZERO, p.size),
            Domain::HexPattern(h) => h.bounding_box(),
            Domain::Polygon(p) => p.bounding_box(),
        }
    }

    /// The period, for periodic domains.
    pub fn period(&self) -> Option<DVec2> {
        match self {
            Domain::Periodic(p) => Some(p.size),
            _ => None,
        }
    }

    /// True if `p` lies in the closed domain (for periodic domains: in `[0,W) × [0,H)`).
    ///
    /// Points within a rounding tolerance of the boundary count as inside, so sites placed on
    /// an edge or a vertex by a computation are accepted.
    #[inline]
    pub fn contains(&self, p: DVec2) -> bool {
        // Rectangles, the usual case, inline (the optimisers ask for every site of every trial).
        if let Domain::Convex(c) = self {
            if c.is_box {
                return c.box_contains(p);
            }
        }
        self.contains_in_general(p)
    }

    #[inline(never)]
    fn contains_in_general(&self, p: DVec2) -> bool {
        match self {
            Domain::Convex(c) => c.contains(p),
            Domain::Periodic(d) => p.x >= 0.0 && p.x < d.size.x && p.y >= 0.0 && p.y < d.size.y,
            Domain::HexPattern(h) => h.contains(p),
            Domain::Polygon(poly) => poly.contains(p),
        }
    }

    /// The point of the closed domain nearest to `p` (`p` itself if inside); for periodic
    /// domains, `p` wrapped into `[0,W) × [0,H)`.
    ///
    /// The optimisers use it to keep sites in Ω: a trial step is projected site by site.
    pub fn project(&self, p: DVec2) -> DVec2 {
        if let Domain::Periodic(d) = self {
            return DVec2::new(wrap(p.x, d.size.x), wrap(p.y, d.size.y));
        }
        if self.contains(p) {
            return p;
        }
        // From outside, the nearest point of Ω is the nearest point of its boundary.
        match self {
            Domain::HexPattern(h) => h.nearest(p),
            _ => self.nearest_boundary_point(p).unwrap_or(p),
        }
    }

    /// [`Domain::project`] of every site of `x` (`x, y` interleaved), with the same bits; a
    /// rectangle's test of the sites inside is one loop of four comparisons.
    pub fn project_sites(&self, x: &mut [f64]) {
        if let Some((lo, hi)) = self.box_bounds() {
            for p in x.chunks_exact_mut(2) {
                if !in_box(DVec2::new(p[0], p[1]), lo, hi) {
                    (p[0], p[1]) = self.project(DVec2::new(p[0], p[1])).into();
                }
            }
            return;
        }
        for p in x.chunks_exact_mut(2) {
            (p[0], p[1]) = self.project(DVec2::new(p[0], p[1])).into();
        }
    }

    /// The corners of the box that [`Domain::contains`] tests, if the domain is an
    /// axis-aligned rectangle: a point is in the domain exactly if it is in that box (so it is
    /// also finite and within the coordinate contract).
    #[inline]
    pub(crate) fn box_bounds(&self) -> Option<(DVec2, DVec2)> {
        match self {
            Domain::Convex(c) if c.is_box => Some(c.box_bounds()),
            _ => None,
        }
    }

    /// The point of the domain's boundary nearest to `p` (`None` on a periodic domain, which
    /// has no boundary).
    pub fn nearest_boundary_point(&self, p: DVec2) -> Option<DVec2> {
        match self {
            Domain::Periodic(_) => None,
            Domain::Convex(c) => Some(nearest_on_ring(c.vertices(), p)),
            Domain::HexPattern(h) => Some(h.nearest_boundary_point(p)),
            Domain::Polygon(poly) => {
                let mut best = nearest_on_ring(poly.ring(0), p);
                for r in 1..poly.ring_count() {
                    let q = nearest_on_ring(poly.ring(r), p);
                    if (q - p).length_squared() < (best - p).length_squared() {
                        best = q;
                    }
                }
                Some(best)
            }
        }
    }

    /// A length scale of the domain (the larger side of its bounding box).
    pub fn extent(&self) -> f64 {
        let s = self.bounding_box().size();
        s.x.max(s.y)
    }
}

/// The hexagon across each edge of hexagon `(c, r)` (edge k from corner k to k + 1): E, NE,
/// NW, W, SW, SE in odd-r offset coordinates.
fn across_edges(c: i64, r: i64) -> [(i64, i64); 6] {
    let odd = r & 1;
    [
        (c + 1, r),
        (c + odd, r + 1),
        (c + odd - 1, r + 1),
        (c - 1, r),
        (c + odd - 1, r - 1),
        (c + odd, r - 1),
    ]
}

/// The vector from `a` to `b`, by the minimum image on a periodic domain of period `period`
/// (plainly `b − a` otherwise).
pub(crate) fn offset(period: Option<DVec2>, a: DVec2, b: DVec2) -> DVec2 {
    let mut d = b - a;
    if let Some(p) = period {
        d.x -= p.x * libm::round(d.x / p.x);
        d.y -= p.y * libm::round(d.y / p.y);
    }
    d
}

/// `x` wrapped into `[0, w)`.
pub(crate) fn wrap(x: f64, w: f64) -> f64 {
    let r = x - libm::floor(x / w) * w;
    if r >= w || r < 0.0 {
        0.0
    } else {
        r
    }
}

/// The point of the closed ring's boundary nearest to `p`.
pub(crate) fn nearest_on_ring(ring: &[DVec2], p: DVec2) -> DVec2 {
    let mut best = ring[0];
    let mut best_d2 = f64::INFINITY;
    for k in 0..ring.len() {
        let a = ring[k];
        let e = ring[(k + 1) % ring.len()] - a;
        let t = ((p - a).dot(e) / e.length_squared()).clamp(0.0, 1.0);
        let q = a + e * t;
        let d2 = (q - p).length_squared();
        if d2 < best_d2 {
            best_d2 = d2;
            best = q;
        }
    }
    best
}

/// A convex polygon domain, counter-clockwise, at most [`CONVEX_CAPACITY`] vertices.
#[derive(Clone, Copy, Debug)]
pub struct ConvexDomain {
    /// The vertices, counter-clockwise, then the first again (so that edge `k` runs
    /// `vertices[k] → vertices[k + 1]` for every `k < len`, without a wrap).
    vertices: [DVec2; CONVEX_CAPACITY + 1],
    /// How far outside edge `k` (`v_k → v_{k+1}`) a point may lie and count as inside, as a
    /// cross product: `1e-13` of the extent times the edge's length (kept, not recomputed,
    /// because every site's validation and projection asks, at every evaluation).
    edge_tolerance: [f64; CONVEX_CAPACITY],
    len: usize,
    area: f64,
    bbox: Aabb,
    /// Whether the domain is an axis-aligned rectangle (its bounding box).
    is_box: bool,
}

/// True if `p` lies in the closed box `[lo, hi]`: four comparisons and no branch (NaN is
/// outside), so that loops over many sites vectorise.
#[inline(always)]
pub(crate) fn in_box(p: DVec2, lo: DVec2, hi: DVec2) -> bool {
    (p.x >= lo.x) & (p.y >= lo.y) & (p.x <= hi.x) & (p.y <= hi.y)
}

impl ConvexDomain {
    /// The axis-aligned rectangle with corners `min`, `max` (`min < max` on both axes).
    ///
    /// # Errors
    /// Those of [`ConvexDomain::new`] for its four corners: non-finite or out-of-range
    /// coordinates, a degenerate or too thin rectangle, one beyond the coordinate contract
    /// ([`DomainError::ExtentTooSmall`], [`DomainError::FarFromOrigin`]).
    pub fn rectangle(min: DVec2, max: DVec2) -> Result<Self, DomainError> {
        Self::new(&[min, DVec2::new(max.x, min.y), max, DVec2::new(min.x, max.y)])
    }

    /// [`ConvexDomain::rectangle`] for boxes known to be valid (the named domains, the box a
    /// periodic region is unwrapped into).
    pub(crate) fn from_corners(min: DVec2, max: DVec2) -> Self {
        let v = [
            (min.x, min.y),
            (max.x, min.y),
            (max.x, max.y),
            (min.x, max.y),
        ];
        Self::from_fixed(&v)
    }

    fn from_fixed(v: &[(f64, f64)]) -> Self {
        let mut vertices = [DVec2::ZERO; CONVEX_CAPACITY];
        for (k, &(x, y)) in v.iter().enumerate() {
            vertices[k] = DVec2::new(x, y);
        }
        Self::finish(vertices, v.len())
    }

    fn finish(vertices: [DVec2; CONVEX_CAPACITY], len: usize) -> Self {
        let mut bbox = Aabb::EMPTY;
        for v in &vertices[..len] {
            bbox.include(*v);
        }
        let area = crate::geometry::signed_area(&vertices[..len]);
        let scale = bbox.size().max_element();
        let mut closed = [DVec2::ZERO; CONVEX_CAPACITY + 1];
        closed[..len].copy_from_slice(&vertices[..len]);
        closed[len] = vertices[0];
        let mut edge_tolerance = [0.0; CONVEX_CAPACITY];
        for (k, t) in edge_tolerance[..len].iter_mut().enumerate() {
            *t = -1e-13 * scale * (closed[k + 1] - closed[k]).length();
        }
        let is_box = len == 4
            && (0..4).all(|k| {
                let e = closed[k + 1] - closed[k];
                e.x == 0.0 || e.y == 0.0
            });
        ConvexDomain {
            vertices: closed,
            edge_tolerance,
            len,
            area,
            bbox,
            is_box,
        }
    }

    /// A convex polygon from its vertices (either orientation; normalised to counter-clockwise).
    ///
    /// # Errors
    /// Fewer than 3 or more than [`CONVEX_CAPACITY`] vertices, non-finite vertices, repeated
    /// consecutive vertices, a polygon outside the coordinate contract
    /// ([`DomainError::ExtentTooSmall`], [`DomainError::FarFromOrigin`]), zero area, or a
    /// polygon that is not convex ([`DomainError::SelfIntersection`] names a reflex corner's
    /// edges).
    pub fn new(points: &[DVec2]) -> Result<Self, DomainError> {
        let n = points.len();
        if n < 3 {
            return Err(DomainError::TooFewVertices { ring: 0 });
        }
        if n > CONVEX_CAPACITY {
            return Err(DomainError::BufferTooSmall {
                needed: n,
                got: CONVEX_CAPACITY,
            });
        }
        for (k, p) in points.iter().enumerate() {
            if !coordinate_ok(p.x) || !coordinate_ok(p.y) {
                return Err(DomainError::NonFiniteVertex { index: k });
            }
            if *p == points[(k + n - 1) % n] {
                return Err(DomainError::DuplicateVertex { index: k });
            }
        }
        let mut vertices = [DVec2::ZERO; CONVEX_CAPACITY];
        vertices[..n].copy_from_slice(points);
        let area = crate::geometry::signed_area(&vertices[..n]);
        let mut bbox = Aabb::EMPTY;
        for v in &vertices[..n] {
            bbox.include(*v);
        }
        check_extent(bbox, points.iter().copied())?;
        if !area_resolvable(libm::fabs(area), bbox) {
            return Err(DomainError::ZeroArea);
        }
        if area < 0.0 {
            vertices[..n].reverse();
        }
        // Convexity: every corner turns left, and the boundary winds once.
        let mut turning = 0.0;
        for k in 0..n {
            let a = vertices[k];
            let b = vertices[(k + 1) % n];
            let c = vertices[(k + 2) % n];
            if cross(b - a, c - b) < 0.0 {
                return Err(DomainError::SelfIntersection {
                    edge_a: k,
                    edge_b: (k + 1) % n,
                });
            }
            let (e1, e2) = (b - a, c - b);
            turning += libm::atan2(cross(e1, e2), e1.dot(e2));
        }
        if turning > 1.5 * core::f64::consts::TAU {
            return Err(DomainError::SelfIntersection {
                edge_a: 0,
                edge_b: n - 1,
            });
        }
        Ok(Self::finish(vertices, n))
    }

    /// The vertices, counter-clockwise.
    pub fn vertices(&self) -> &[DVec2] {
        &self.vertices[..self.len]
    }

    /// True if `p` lies inside every edge, within its tolerance. Every site's validation and
    /// every projection asks, at every evaluation: the edges are all tested, without an early
    /// exit (inside points, the usual answer, test them all anyway) or a wrap at the last.
    fn contains(&self, p: DVec2) -> bool {
        if self.is_box {
            return self.box_contains(p);
        }
        let n = self.len;
        let (v, next) = (&self.vertices[..n], &self.vertices[1..=n]);
        let mut inside = true;
        for ((a, b), t) in v.iter().zip(next).zip(&self.edge_tolerance[..n]) {
            inside &= cross(*b - *a, p - *a) >= *t;
        }
        inside
    }

    /// [`ConvexDomain::contains`] of an axis-aligned rectangle: the edges' test,
    /// `cross(e, p − a) ≥ −1e-13·extent·|e|`, is for axis-aligned edges a distance inside
    /// each side of at least −1e-13 of the extent.
    #[inline(always)]
    fn box_contains(&self, p: DVec2) -> bool {
        let (lo, hi) = self.box_bounds();
        in_box(p, lo, hi)
    }

    /// The corners of the box [`ConvexDomain::box_contains`] tests (the rectangle with its
    /// edge tolerance).
    #[inline(always)]
    fn box_bounds(&self) -> (DVec2, DVec2) {
        let slack = DVec2::splat(1e-13 * self.bbox.size().max_element());
        (self.bbox.min - slack, self.bbox.max + slack)
    }

    /// True if every point `origin + v` (`v` in `points`, all within `radius` of the origin)
    /// lies inside every edge by more than `margin`. A rectangle tests the disc of `radius`,
    /// other domains the points' bounding box: one test per edge either way.
    pub(crate) fn holds_inside(
        &self,
        origin: DVec2,
        points: &[DVec2],
        radius: f64,
        margin: f64,
    ) -> bool {
        if self.is_box {
            let reach = DVec2::splat(radius + margin);
            let (lo, hi) = (origin - reach, origin + reach);
            return (lo.x > self.bbox.min.x)
                & (lo.y > self.bbox.min.y)
                & (hi.x < self.bbox.max.x)
                & (hi.y < self.bbox.max.y);
        }
        let mut b = Aabb::EMPTY;
        for v in points {
            b.include(*v);
        }
        let centre = origin + (b.min + b.max) * 0.5;
        let half = (b.max - b.min) * 0.5;
        let n = self.len;
        let (v, next) = (&self.vertices[..n], &self.vertices[1..=n]);
        let mut inside = true;
        for (a, b) in v.iter().zip(next) {
            let e = *b - *a;
            // The box's lowest point against the edge, as a cross product (|e| times the
            // distance inside).
            let low = cross(e, centre - *a) - libm::fabs(e.x) * half.y - libm::fabs(e.y) * half.x;
            inside &= low > 0.0 && low * low > margin * margin * e.length_squared();
        }
        inside
    }

    /// Writes the domain, relative to `origin`, into `out` with every edge labelled boundary.
    pub(crate) fn start_polygon(&self, origin: DVec2, out: &mut Polygon) -> Result<(), Overflow> {
        out.set_translated(self.vertices(), origin, BOUNDARY)
    }
}

/// The rectangle `[0, W) × [0, H)` with opposite sides identified.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeriodicDomain {
    /// `(W, H)`, private so that every torus went through [`PeriodicDomain::new`].
    size: DVec2,
}

impl PeriodicDomain {
    /// A periodic rectangle of width `w` and height `h`.
    ///
    /// # Errors
    /// [`DomainError::BadParameters`] unless both sides are positive, finite and within
    /// [`crate::geometry::MAX_COORDINATE`]; [`DomainError::ExtentTooSmall`] if the longer side
    /// is below [`crate::geometry::MIN_EXTENT`]; [`DomainError::ZeroArea`] if the shorter side
    /// is below [`crate::geometry::MIN_AREA_RATIO`] of the longer.
    pub fn new(w: f64, h: f64) -> Result<Self, DomainError> {
        if !(coordinate_ok(w) && coordinate_ok(h) && w > 0.0 && h > 0.0) {
            return Err(DomainError::BadParameters);
        }
        let size = DVec2::new(w, h);
        let bbox = Aabb::new(DVec2::ZERO, size);
        // The fundamental rectangle starts at the origin: never far from it.
        check_extent(bbox, [DVec2::ZERO, size].into_iter())?;
        if !area_resolvable(w * h, bbox) {
            return Err(DomainError::ZeroArea);
        }
        Ok(PeriodicDomain { size })
    }

    /// `(W, H)`.
    pub fn size(&self) -> DVec2 {
        self.size
    }
}

/// Lu's hexagon pattern: R rows of M pointy-top regular hexagons of side 1, odd rows shifted
/// right by √3/2, centred at the origin (SPEC §2). Its global CVT minimum puts one site at each
/// hexagon centre, with F* = n·5√3/8.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HexPattern {
    cols: u32,
    rows: u32,
    offset: DVec2,
}

impl HexPattern {
    /// The pattern of `rows` rows of `cols` hexagons.
    ///
    /// # Errors
    /// [`DomainError::BadParameters`] if either count is zero or above 100,000.
    pub fn new(cols: u32, rows: u32) -> Result<Self, DomainError> {
        if cols == 0 || rows == 0 || cols > 100_000 || rows > 100_000 {
            return Err(DomainError::BadParameters);
        }
        let half = SQRT3 * 0.5;
        let min_x = -half;
        let max_x = (cols as f64 - 1.0) * SQRT3 + half + if rows > 1 { half } else { 0.0 };
        let min_y = -1.0;
        let max_y = (rows as f64 - 1.0) * 1.5 + 1.0;
        Ok(HexPattern {
            cols,
            rows,
            offset: DVec2::new((min_x + max_x) * 0.5, (min_y + max_y) * 0.5),
        })
    }

    /// Number of hexagons (the site count of the known optimum).
    pub fn count(&self) -> usize {
        self.cols as usize * self.rows as usize
    }

    /// Centre of the hexagon in column `col`, row `row` (lattice coordinates may lie outside
    /// the pattern).
    pub fn centre(&self, col: i64, row: i64) -> DVec2 {
        let shift = if row & 1 == 1 { SQRT3 * 0.5 } else { 0.0 };
        DVec2::new(col as f64 * SQRT3 + shift, row as f64 * 1.5) - self.offset
    }

    fn exists(&self, col: i64, row: i64) -> bool {
        col >= 0 && row >= 0 && col < self.cols as i64 && row < self.rows as i64
    }

    fn area(&self) -> f64 {
        self.count() as f64 * 1.5 * SQRT3
    }

    fn bounding_box(&self) -> Aabb {
        let b = Aabb::new(
            DVec2::new(-SQRT3 * 0.5, -1.0),
            DVec2::new(
                (self.cols as f64 - 1.0) * SQRT3
                    + SQRT3 * 0.5
                    + if self.rows > 1 { SQRT3 * 0.5 } else { 0.0 },
                (self.rows as f64 - 1.0) * 1.5 + 1.0,
            ),
        );
        b.translated(-self.offset)
    }

    /// Calls `f(col, row)` for every lattice hexagon whose bounding box meets `b`, row by row.
    /// Returns false early if `f` does.
    fn for_each_lattice_hex(&self, b: &Aabb, mut f: impl FnMut(i64, i64) -> bool) -> bool {
        let b = b.translated(self.offset);
        let r0 = libm::ceil((b.min.y - 1.0) / 1.5) as i64;
        let r1 = libm::floor((b.max.y + 1.0) / 1.5) as i64;
        for row in r0..=r1 {
            let shift = if row & 1 == 1 { SQRT3 * 0.5 } else { 0.0 };
            let c0 = libm::ceil((b.min.x - shift - SQRT3 * 0.5) / SQRT3) as i64;
            let c1 = libm::floor((b.max.x - shift + SQRT3 * 0.5) / SQRT3) as i64;
            for col in c0..=c1 {
                if !f(col, row) {
                    return false;
                }
            }
        }
        true
    }

    fn contains(&self, p: DVec2) -> bool {
        let tol = 1e-13 * (1.0 + self.offset.length());
        // Widened by the tolerance, so that hexagons a rounding error away are candidates too.
        let tiny = Aabb::new(p - DVec2::splat(tol), p + DVec2::splat(tol));
        !self.for_each_lattice_hex(&tiny, |c, r| {
            if !self.exists(c, r) {
                return true;
            }
            let q = (p - self.centre(c, r)).abs();
            let inside =
                q.x <= SQRT3 * 0.5 + tol && 0.5 * q.x + SQRT3 * 0.5 * q.y <= SQRT3 * 0.5 + tol;
            !inside
        })
    }

    /// The corners of hexagon `(col, row)`, counter-clockwise from the lower right.
    fn corners(&self, col: i64, row: i64) -> [DVec2; 6] {
        let c = self.centre(col, row);
        let h = SQRT3 * 0.5;
        [
            (h, -0.5),
            (h, 0.5),
            (0.0, 1.0),
            (-h, 0.5),
            (-h, -0.5),
            (0.0, -1.0),
        ]
        .map(|(x, y)| c + DVec2::new(x, y))
    }

    /// The nearest point of the pattern's boundary (edges between a pattern hexagon and a
    /// missing one) to `p`: rings of lattice hexagons around `p` are searched outward until
    /// no closer boundary edge can exist.
    fn nearest_boundary_point(&self, p: DVec2) -> DVec2 {
        let mut best = p;
        let mut best_d2 = f64::INFINITY;
        let mut reach = 2.0;
        let bb = self.bounding_box();
        loop {
            // Cut to the pattern's box: every boundary edge lies in it.
            let search = Aabb::new(
                (p - DVec2::splat(reach)).max(bb.min),
                (p + DVec2::splat(reach)).min(bb.max),
            );
            self.for_each_lattice_hex(&search, |c, r| {
                if !self.exists(c, r) {
                    return true;
                }
                let corners = self.corners(c, r);
                let across = across_edges(c, r);
                for k in 0..6 {
                    if self.exists(across[k].0, across[k].1) {
                        continue;
                    }
                    let q = nearest_on_ring(&[corners[k], corners[(k + 1) % 6]], p);
                    let d2 = (q - p).length_squared();
                    if d2 < best_d2 {
                        best_d2 = d2;
                        best = q;
                    }
                }
                true
            });
            // Every edge within `reach` of p was seen: a point found that close is the nearest.
            if best_d2 <= reach * reach {
                return best;
            }
            reach *= 2.0;
        }
    }

    /// The nearest point of the pattern to a point outside it.
    fn nearest(&self, p: DVec2) -> DVec2 {
        // A first candidate: the hexagon at the lattice position clamped into the pattern;
        // then every pattern hexagon within that distance.
        let q = p + self.offset;
        let row = libm::round(q.y / 1.5).clamp(0.0, self.rows as f64 - 1.0) as i64;
        let shift = if row & 1 == 1 { SQRT3 * 0.5 } else { 0.0 };
        let col = libm::round((q.x - shift) / SQRT3).clamp(0.0, self.cols as f64 - 1.0) as i64;
        let mut best = nearest_on_ring(&self.corners(col, row), p);
        let reach = (best - p).length();
        // Only pattern hexagons matter: the search box is cut to the pattern's box, so a point
        // far away (a long trial step) costs no more than the pattern has hexagons.
        let bb = self.bounding_box();
        let search = Aabb::new(
            (p - DVec2::splat(reach)).max(bb.min),
            (p + DVec2::splat(reach)).min(bb.max),
        );
        self.for_each_lattice_hex(&search, |c, r| {
            if self.exists(c, r) {
                let cand = nearest_on_ring(&self.corners(c, r), p);
                if (cand - p).length_squared() < (best - p).length_squared() {
                    best = cand;
                }
            }
            true
        });
        best
    }

    /// True if the box lies inside the pattern (conservative: false may still be inside).
    pub(crate) fn box_inside(&self, b: &Aabb) -> bool {
        self.for_each_lattice_hex(b, |c, r| self.exists(c, r))
    }

    /// Calls `f` with each pattern hexagon whose bounding box meets `b`, written relative to
    /// `origin` into `scratch`, edges labelled boundary or internal.
    pub(crate) fn for_each_piece<E>(
        &self,
        b: &Aabb,
        origin: DVec2,
        scratch: &mut Polygon,
        overflow: E,
        mut f: impl FnMut(&Polygon) -> Result<(), E>,
    ) -> Result<(), E>
    where
        E: Copy,
    {
        let mut result = Ok(());
        self.for_each_lattice_hex(b, |c, r| {
            if !self.exists(c, r) {
                return true;
            }
            // Edge k runs from corner k to corner k + 1; the neighbour hexagon across it.
            let corners = self.corners(c, r);
            let neighbours = across_edges(c, r);
            scratch.clear();
            for k in 0..6 {
                let (nc, nr) = neighbours[k];
                let label = if self.exists(nc, nr) {
                    INTERNAL
                } else {
                    BOUNDARY
                };
                if scratch.push(corners[k] - origin, label).is_err() {
                    result = Err(overflow);
                    return false;
                }
            }
            match f(scratch) {
                Ok(()) => true,
                Err(e) => {
                    result = Err(e);
                    false
                }
            }
        });
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_areas() {
        assert_eq!(Domain::unit().area(), 1.0);
        assert_eq!(Domain::sq2().area(), 16.0);
        assert!((Domain::oct().area() - 8.0 * core::f64::consts::SQRT_2).abs() < 1e-12);
        assert!((Domain::hex().area() - 6.0 * SQRT3).abs() < 1e-12);
    }

    #[test]
    fn hexpat_box_matches_spec() {
        let h = HexPattern::new(20, 20).unwrap();
        let b = h.bounding_box();
        assert!((b.max.x - 17.754).abs() < 1e-3 && (b.min.x + 17.754).abs() < 1e-3);
        assert!((b.max.y - 15.25).abs() < 1e-12 && (b.min.y + 15.25).abs() < 1e-12);
        assert!(h.contains(h.centre(0, 0)));
        assert!(h.contains(h.centre(19, 19)));
        assert!(!h.contains(h.centre(20, 0)));
        assert!(!h.contains(h.centre(-1, 3)));
    }

    #[test]
    fn convex_rejects_reflex_and_normalises_orientation() {
        let cw = [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.0, 1.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(1.0, 0.0),
        ];
        let d = ConvexDomain::new(&cw).unwrap();
        assert!(d.area > 0.0);
        let dart = [
            DVec2::new(0.0, 0.0),
            DVec2::new(2.0, 0.0),
            DVec2::new(1.0, 0.5),
            DVec2::new(1.0, 2.0),
        ];
        assert!(matches!(
            ConvexDomain::new(&dart),
            Err(DomainError::SelfIntersection { .. })
        ));
    }
}
