//! Random sites from the caller's RNG.

use glam::DVec2;
use rand_core::Rng;

use crate::domain::Domain;

/// A uniform random number in `[0, 1)` from the top 53 bits of one `u64` draw.
#[inline]
pub fn unit_f64<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Fills `out` (x, y pairs) with points uniform in `domain`.
///
/// Domains that fill at least a quarter of their bounding box (every named domain, most
/// polygons) are sampled by rejection from the box: each candidate takes two draws, x then
/// y. Thinner ones — where rejection would take forever — are sampled exactly: a triangle of
/// a fan (convex) or of the triangulation (polygon) chosen with probability proportional to
/// its area (one draw), then a uniform point in it (two draws). Either way the stream is
/// fully determined by the RNG's state. Returns the number of draws of points.
pub fn uniform_sites<R: Rng + ?Sized>(domain: &Domain<'_>, rng: &mut R, out: &mut [f64]) -> usize {
    let mut drawn = 0;
    for pair in out.chunks_exact_mut(2) {
        let p = if rejection_ok(domain) {
            loop {
                drawn += 1;
                let p = candidate(domain, rng);
                if domain.contains(p) {
                    break p;
                }
            }
        } else {
            drawn += 1;
            by_triangles(domain, rng)
        };
        pair[0] = p.x;
        pair[1] = p.y;
    }
    drawn
}

/// True if rejection from the bounding box accepts at least a quarter of the candidates.
fn rejection_ok(domain: &Domain<'_>) -> bool {
    let size = domain.bounding_box().size();
    matches!(domain, Domain::Periodic(_) | Domain::HexPattern(_))
        || domain.area() >= 0.25 * size.x * size.y
}

/// A uniform point of a convex or polygon domain through its triangles.
fn by_triangles<R: Rng + ?Sized>(domain: &Domain<'_>, rng: &mut R) -> DVec2 {
    let triangle_area = |t: &[DVec2; 3]| 0.5 * crate::geometry::cross(t[1] - t[0], t[2] - t[0]);
    let (count, triangle): (usize, &dyn Fn(usize) -> [DVec2; 3]) = match domain {
        Domain::Convex(c) => {
            let v = c.vertices();
            (v.len() - 2, &move |k| [v[0], v[k + 1], v[k + 2]])
        }
        Domain::Polygon(p) => (p.triangle_count(), &move |k| p.triangle(k)),
        // Not reached: these always sample by rejection.
        _ => return domain.project(candidate(domain, rng)),
    };
    let total: f64 = (0..count).map(|k| triangle_area(&triangle(k))).sum();
    let mut target = unit_f64(rng) * total;
    let mut chosen = count - 1;
    for k in 0..count {
        let a = triangle_area(&triangle(k));
        if target < a {
            chosen = k;
            break;
        }
        target -= a;
    }
    let t = triangle(chosen);
    let (mut r1, mut r2) = (unit_f64(rng), unit_f64(rng));
    if r1 + r2 > 1.0 {
        r1 = 1.0 - r1;
        r2 = 1.0 - r2;
    }
    // Rounding may put the point a hair outside a boundary edge: project it back.
    domain.project(t[0] + (t[1] - t[0]) * r1 + (t[2] - t[0]) * r2)
}

/// Most candidates [`density_sites`] draws for one point before it gives up.
pub const MAX_DENSITY_DRAWS: usize = 10_000_000;

/// Fills `out` with points distributed by `density` in `domain`: uniform candidates (as in
/// [`uniform_sites`]) accepted with probability `ρ(p)/rho_max` (one more draw each).
///
/// `rho_max` must bound ρ on the domain; a point where `ρ > rho_max` is always accepted.
/// Returns the number of candidates drawn, or `None` if `rho_max` is not positive and finite,
/// a candidate's density is not finite, or [`MAX_DENSITY_DRAWS`] candidates in a row were
/// rejected (ρ vanishing on the domain, or `rho_max` far too large): never an endless loop.
pub fn density_sites<R: Rng + ?Sized, D: crate::density::Density>(
    domain: &Domain<'_>,
    density: &D,
    rho_max: f64,
    rng: &mut R,
    out: &mut [f64],
) -> Option<usize> {
    if !(rho_max > 0.0 && rho_max.is_finite()) {
        return None;
    }
    let mut drawn = 0;
    let mut point = [0.0; 2];
    for pair in out.chunks_exact_mut(2) {
        let mut tries = 0usize;
        loop {
            tries += 1;
            if tries > MAX_DENSITY_DRAWS {
                return None;
            }
            drawn += uniform_sites(domain, rng, &mut point);
            let p = DVec2::new(point[0], point[1]);
            let rho = density.value(p);
            if !rho.is_finite() {
                return None;
            }
            if unit_f64(rng) * rho_max < rho {
                pair[0] = p.x;
                pair[1] = p.y;
                break;
            }
        }
    }
    Some(drawn)
}

/// A uniform point of the domain's bounding box: two draws, x then y.
fn candidate<R: Rng + ?Sized>(domain: &Domain<'_>, rng: &mut R) -> DVec2 {
    let b = domain.bounding_box();
    let size = b.size();
    b.min + DVec2::new(unit_f64(rng) * size.x, unit_f64(rng) * size.y)
}
