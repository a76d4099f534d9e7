//! Random sites from the caller's RNG.

use glam::DVec2;
use rand_core::Rng;

use crate::domain::Domain;

/// A uniform random number in `[0, 1)` from the top 53 bits of one `u64` draw.
#[inline]
pub fn unit_f64<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Fills `out` (x, y pairs) with points uniform in `domain`, by rejection from its bounding box.
///
/// Each candidate takes two draws (x then y); the stream is therefore fully determined by the
/// RNG's state. Returns the number of candidates drawn.
pub fn uniform_sites<R: Rng + ?Sized>(domain: &Domain<'_>, rng: &mut R, out: &mut [f64]) -> usize {
    let mut drawn = 0;
    for pair in out.chunks_exact_mut(2) {
        loop {
            drawn += 1;
            let p = candidate(domain, rng);
            if domain.contains(p) {
                pair[0] = p.x;
                pair[1] = p.y;
                break;
            }
        }
    }
    drawn
}

/// Fills `out` with points distributed by `density` in `domain`: uniform candidates (as in
/// [`uniform_sites`]) accepted with probability `ρ(p)/rho_max` (one more draw each).
///
/// `rho_max` must bound ρ on the domain; a point where `ρ > rho_max` is always accepted.
/// Returns the number of candidates drawn, or `None` if `rho_max` is not positive and finite
/// or a candidate's density is not finite (which would make the loop endless or meaningless).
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
    for pair in out.chunks_exact_mut(2) {
        loop {
            drawn += 1;
            let p = candidate(domain, rng);
            if !domain.contains(p) {
                continue;
            }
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
