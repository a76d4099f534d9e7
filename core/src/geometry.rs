//! Plain geometry: the coordinate contract, boxes, and exact polygon moments.

use glam::DVec2;

use crate::error::DomainError;

/// Largest accepted magnitude of any coordinate (sites and domain vertices).
///
/// Why a bound: cells are computed in site-relative coordinates, where a difference of two
/// coordinates of magnitude `M` carries an absolute rounding error of about `M·2⁻⁵³`. Keeping
/// `M ≤ 1e12` keeps squared distances (≤ 1e25) far from overflow and keeps the snapping
/// tolerance of the clipper ([`crate::clip`]) meaningful. Scale your problem into this range.
pub const MAX_COORDINATE: f64 = 1e12;

/// Smallest accepted extent of a domain (the longer side of its bounding box).
///
/// Why a bound: the residual ε and the gradient norms square quantities of the sixth power of
/// a length, which leave the normal range of f64 below about `1e-51`. Measured on the unit
/// square scaled down: at `1e-60` ε is computed as 0 and L-BFGS stops at once, at `1e-100` the
/// energy is NaN, at `1e-160` distinct sites are reported as duplicates. `1e-12` keeps the
/// smallest resolvable cell's sixth powers above `1e-180`, and makes the accepted range
/// symmetric about 1 with [`MAX_COORDINATE`]. Scale your problem into this range.
pub const MIN_EXTENT: f64 = 1e-12;

/// Largest accepted magnitude of a domain's coordinates (and so of its sites'), in units of
/// the domain's extent: every vertex `v` has `max(|v.x|, |v.y|) ≤ MAX_OFFSET_RATIO · extent`.
///
/// Why a bound: coordinates are rounded to `|x|·2⁻⁵³`, and the clipper snaps to
/// `32 ε·(r + |x_i|)` ([`crate::clip::SNAP_TOLERANCE`]), both growing with the distance from
/// the origin while a cell's size does not. The boundary test ([`crate::Domain::contains`])
/// accepts points within `1e-13` of the extent, so a point projected onto the boundary must
/// be rounded less than that: measured on a rotated octagon and an L-shaped polygon of extent
/// 2, every one of 10⁵ projected points is accepted at offsets up to `1e3` extents, 14% are
/// rejected at `1e4`. At `1e3` the cells of 300 sites (a pair `1e-11` apart included) tile
/// the unit square to `1.2e-13`; at `1e10` they miss `1e-6` of it and L-BFGS fails its line
/// search. Translate your problem near the origin.
pub const MAX_OFFSET_RATIO: f64 = 1e3;

/// Checks a domain's vertices against the coordinate contract ([`MIN_EXTENT`],
/// [`MAX_OFFSET_RATIO`]), given their bounding box; `vertices` are numbered as the caller's
/// error indices count them.
pub(crate) fn check_extent(
    bbox: Aabb,
    vertices: impl Iterator<Item = DVec2>,
) -> Result<(), DomainError> {
    let extent = bbox.size().max_element();
    // NaN fails too: callers have checked finiteness, but the test must not rely on it.
    if extent.is_nan() || extent < MIN_EXTENT {
        return Err(DomainError::ExtentTooSmall);
    }
    let limit = MAX_OFFSET_RATIO * extent;
    let far = |v: DVec2| libm::fabs(v.x).max(libm::fabs(v.y)) > limit;
    // The box's corners bound every vertex; only a failing box needs the offending index.
    if !far(bbox.min) && !far(bbox.max) {
        return Ok(());
    }
    match vertices.enumerate().find(|&(_, v)| far(v)) {
        Some((index, _)) => Err(DomainError::FarFromOrigin { index }),
        None => Ok(()),
    }
}

/// True if `v` is finite and within [`MAX_COORDINATE`].
#[inline]
pub fn coordinate_ok(v: f64) -> bool {
    v.is_finite() && libm::fabs(v) <= MAX_COORDINATE
}

/// Thinnest accepted domain, as area over its extent squared (its mean width relative to its
/// extent). Thinner domains are reported as [`crate::DomainError::ZeroArea`]: their width
/// would drown in the clipper's snapping tolerance (about 1e-13 of the extent), so their cells
/// could not be resolved in double precision.
pub const MIN_AREA_RATIO: f64 = 1e-10;

/// True if a domain of this area and bounding box is wide enough to be resolved
/// ([`MIN_AREA_RATIO`]).
pub fn area_resolvable(area: f64, bbox: Aabb) -> bool {
    let extent = bbox.size().max_element();
    area.is_finite() && area > 0.0 && area >= MIN_AREA_RATIO * extent * extent
}

/// 2D cross product `a.x·b.y − a.y·b.x`.
#[inline(always)]
pub fn cross(a: DVec2, b: DVec2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// An axis-aligned bounding box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Lower-left corner.
    pub min: DVec2,
    /// Upper-right corner.
    pub max: DVec2,
}

impl Aabb {
    /// The empty box (contains nothing; grows with [`Aabb::include`]).
    pub const EMPTY: Aabb = Aabb {
        min: DVec2::new(f64::INFINITY, f64::INFINITY),
        max: DVec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
    };

    /// The box spanned by two corners.
    pub const fn new(min: DVec2, max: DVec2) -> Self {
        Aabb { min, max }
    }

    /// Grows the box to contain `p`.
    #[inline]
    pub fn include(&mut self, p: DVec2) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    /// Width and height.
    #[inline]
    pub fn size(&self) -> DVec2 {
        self.max - self.min
    }

    /// True if the two boxes overlap (closed boxes).
    #[inline]
    pub fn overlaps(&self, o: &Aabb) -> bool {
        self.min.x <= o.max.x
            && o.min.x <= self.max.x
            && self.min.y <= o.max.y
            && o.min.y <= self.max.y
    }

    /// Squared distance from `p` to the (closed) box: 0 inside.
    #[inline(always)]
    pub fn distance_squared(&self, p: DVec2) -> f64 {
        let dx = (self.min.x - p.x).max(p.x - self.max.x).max(0.0);
        let dy = (self.min.y - p.y).max(p.y - self.max.y).max(0.0);
        dx * dx + dy * dy
    }

    /// The box moved by `d`.
    #[inline]
    pub fn translated(&self, d: DVec2) -> Aabb {
        Aabb::new(self.min + d, self.max + d)
    }
}

/// Mass, first and second moment of a region under a density, about a reference point.
///
/// `first` is `∫ρ(x)(x − p)dx` and `second` is `∫ρ(x)|x − p|²dx`, where `p` is the reference
/// point (the site, for cells): so the cell's CVT energy is `second` and its centroid is
/// `p + first / mass`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Moments {
    /// `∫ρ`.
    pub mass: f64,
    /// `∫ρ(x)(x − p)`.
    pub first: DVec2,
    /// `∫ρ(x)|x − p|²`.
    pub second: f64,
}

impl Moments {
    /// Adds another region's moments (same reference point).
    #[inline]
    pub fn add(&mut self, o: &Moments) {
        self.mass += o.mass;
        self.first += o.first;
        self.second += o.second;
    }
}

/// Exact moments of a simple polygon under unit density, about the origin of its coordinates.
///
/// Green's theorem edge by edge: for an edge `p → q` with `c = p × q`,
/// `area += c/2`, `first += c(p + q)/6`, `second += c(|p|² + p·q + |q|²)/12`.
/// Counter-clockwise polygons give positive values.
#[inline]
pub fn polygon_moments_exact(vertices: &[DVec2]) -> Moments {
    let Some(&last) = vertices.last() else {
        return Moments::default();
    };
    let (mut a2, mut f6, mut s12) = (0.0, DVec2::ZERO, 0.0);
    let mut edge = |p: DVec2, q: DVec2| {
        let c = cross(p, q);
        a2 += c;
        f6 += (p + q) * c;
        s12 += c * (p.dot(p) + p.dot(q) + q.dot(q));
    };
    // The edges in order from the first vertex, the closing one last (an iterator chained
    // with the first vertex again cost a third of the loop's instructions).
    for pq in vertices.windows(2) {
        edge(pq[0], pq[1]);
    }
    edge(last, vertices[0]);
    Moments {
        mass: a2 * 0.5,
        first: f6 / 6.0,
        second: s12 / 12.0,
    }
}

/// Signed area of a polygon (positive when counter-clockwise).
///
/// Computed relative to the first vertex: a small polygon far from the origin would otherwise
/// lose its area to the cancellation of products of large coordinates.
pub fn signed_area(vertices: &[DVec2]) -> f64 {
    let n = vertices.len();
    if n < 3 {
        return 0.0;
    }
    let o = vertices[0];
    let mut a2 = 0.0;
    for k in 1..n - 1 {
        a2 += cross(vertices[k] - o, vertices[k + 1] - o);
    }
    a2 * 0.5
}

/// True if the closed segments `a–b` and `c–d` intersect (touching counts). The signs are
/// [`orientation_sign`]'s, so that denormal coordinates do not make a crossing look collinear.
pub fn segments_intersect(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let d1 = orientation_sign(c, d, a);
    let d2 = orientation_sign(c, d, b);
    let d3 = orientation_sign(a, b, c);
    let d4 = orientation_sign(a, b, d);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on_segment(c, d, a))
        || (d2 == 0.0 && on_segment(c, d, b))
        || (d3 == 0.0 && on_segment(a, b, c))
        || (d4 == 0.0 && on_segment(a, b, d))
}

/// Orientation of `c` relative to the directed line `a → b` (positive: left).
#[inline]
pub fn orient(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    cross(b - a, c - a)
}

/// [`orient`], but where its two products are so small that they underflow (differences of
/// 1e-300 or less, as a vertex at y = 5e-324 next to one at y = 0 makes them), taken from the
/// differences scaled by powers of two, which is exact and keeps the sign. The magnitude is
/// then not `orient`'s: use it for the sign only. (Without it, a point on the line y = 0 came
/// out outside a polygon with such vertices, found by fuzzing.)
pub fn orientation_sign(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    // Above this, both products are normal or the smaller one's absolute error (2⁻¹⁰⁷⁵) is
    // far below the result: the sign is as good as for any other `orient`.
    const SAFE: f64 = 1e-280;
    let (u, v) = (b - a, c - a);
    let o = cross(u, v);
    if libm::fabs(o) >= SAFE {
        return o;
    }
    let sx = up_scale(libm::fabs(u.x).max(libm::fabs(v.x)));
    let sy = up_scale(libm::fabs(u.y).max(libm::fabs(v.y)));
    cross(
        DVec2::new(u.x * sx, u.y * sy),
        DVec2::new(v.x * sx, v.y * sy),
    )
}

/// A power of two that brings `m ≥ 0` to at least 2⁻⁵⁰⁰ (1 if it is there already, or 0).
fn up_scale(mut m: f64) -> f64 {
    const STEP: f64 = 3.273390607896142e150; // 2⁵⁰⁰
    let mut s = 1.0;
    while m > 0.0 && m < 1.0 / STEP {
        m *= STEP;
        s *= STEP;
    }
    s
}

/// `q + shift − p`: the offset from the site at `p` of the periodic image of the site at `q`.
///
/// Without a shift it is `q − p`. With one, `q + shift` rounded at the period's magnitude:
/// for an image 3e-9 from the site, near the seam, that error (1e-15) turned its bisector by
/// 5e-7 and lost 7e-7 of a cell's area (found by fuzzing). So `q − p` is taken with its
/// rounding error (Knuth's two-sum), the shift added to the rounded part (exact when it
/// nearly cancels it, as it does for an image near the site) and the error after.
#[inline(always)]
pub(crate) fn image_offset(q: DVec2, shift: DVec2, p: DVec2) -> DVec2 {
    if shift == DVec2::ZERO {
        return q - p;
    }
    let ((dx, ex), (dy, ey)) = (two_sum(q.x, -p.x), two_sum(q.y, -p.y));
    (DVec2::new(dx, dy) + shift) + DVec2::new(ex, ey)
}

/// `a + b` and its rounding error, exactly: `s + e = a + b` (Knuth's two-sum).
#[inline(always)]
pub(crate) fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let back = s - a;
    (s, (a - (s - back)) + (b - back))
}

fn on_segment(a: DVec2, b: DVec2, p: DVec2) -> bool {
    p.x >= a.x.min(b.x) && p.x <= a.x.max(b.x) && p.y >= a.y.min(b.y) && p.y <= a.y.max(b.y)
}

/// Winding-number point-in-ring test; points exactly on an edge count as inside.
pub fn point_in_ring(ring: &[DVec2], p: DVec2) -> bool {
    let n = ring.len();
    let mut winding = 0i32;
    for k in 0..n {
        let a = ring[k];
        let b = ring[(k + 1) % n];
        let o = orientation_sign(a, b, p);
        if o == 0.0 && on_segment(a, b, p) {
            return true;
        }
        if a.y <= p.y {
            if b.y > p.y && o > 0.0 {
                winding += 1;
            }
        } else if b.y <= p.y && o < 0.0 {
            winding -= 1;
        }
    }
    winding != 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_square_moments() {
        let sq = [
            DVec2::new(0.0, 0.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.0, 1.0),
        ];
        let m = polygon_moments_exact(&sq);
        assert_eq!(m.mass, 1.0);
        assert_eq!(m.first, DVec2::new(0.5, 0.5));
        assert!((m.second - 2.0 / 3.0).abs() < 1e-15);
    }

    /// Found by fuzzing: with vertices at y = 5e-324 and y = 0, the edge between them crosses
    /// the line y = 0 left of the point, and `orient`'s products of denormal differences
    /// rounded its sign away.
    #[test]
    fn point_in_ring_with_denormal_vertices() {
        let ring = [
            DVec2::new(-2.7763485160601205, -4.0),
            DVec2::new(-1.0, -1e-300),
            DVec2::new(-4.0, 2.0),
            DVec2::new(5.76e-10, 2.5),
            DVec2::new(4.0, 5e-324),
            DVec2::new(2.27e-322, 0.0),
        ];
        let p = DVec2::new(-0.49436422806411184, 0.0);
        assert!(orientation_sign(ring[4], ring[5], p) < 0.0);
        assert!(point_in_ring(&ring, p));
        assert!(!point_in_ring(&ring, DVec2::new(3.0, 1.0)));
        // Away from underflow it is `orient` itself.
        let (a, b, c) = (DVec2::ZERO, DVec2::X, DVec2::new(0.3, 0.7));
        assert_eq!(orientation_sign(a, b, c), orient(a, b, c));
    }

    /// Two segments 1e-163 across crossing in an X: every orientation (a product of two such
    /// differences) underflows to zero, no end lies in the other segment's box, and read as
    /// zero the orientations made them collinear segments that miss each other.
    #[test]
    fn segments_crossing_below_the_orientations_underflow() {
        let t = 1e-163;
        let (a, b) = (DVec2::ZERO, DVec2::new(4.0 * t, t));
        let (c, d) = (DVec2::new(2.0 * t, -t), DVec2::new(2.0 * t, 2.0 * t));
        assert_eq!(orient(c, d, a), 0.0);
        assert!(segments_intersect(a, b, c, d) && segments_intersect(c, d, b, a));
        // Moved apart by more than their length, they miss.
        let far = DVec2::new(10.0 * t, 0.0);
        assert!(!segments_intersect(a, b, c + far, d + far));
    }

    #[test]
    fn point_in_ring_edges_and_outside() {
        let sq = [
            DVec2::new(0.0, 0.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.0, 1.0),
        ];
        assert!(point_in_ring(&sq, DVec2::new(0.5, 0.5)));
        assert!(point_in_ring(&sq, DVec2::new(1.0, 0.5)));
        assert!(point_in_ring(&sq, DVec2::new(0.0, 0.0)));
        assert!(!point_in_ring(&sq, DVec2::new(1.5, 0.5)));
    }
}
