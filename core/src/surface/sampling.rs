//! Seeded random sites on a mesh.

use rand_core::Rng;

use super::{SurfaceMesh, VertexDensity};
use crate::error::Error;
use crate::sampling::unit_f64;

/// Most triangle draws [`random_surface_sites`] makes per site before giving up.
pub const MAX_DRAWS_PER_SITE: usize = 100_000;

/// Writes `out.len() / 3` random sites on `mesh` into `out` (x, y, z triples), each drawn
/// as a triangle chosen with probability proportional to `area·ρ̄^½` (`ρ̄` the mean of its
/// corners' densities; `ρ^½` is the point density of an optimal quantizer in two
/// dimensions, `ρ^{d/(d+2)}`, so a start is already near the right spacing), by rejection
/// from uniformly drawn triangle indices, then a uniform point in it. The stream of `rng`
/// is consumed in a fixed way: per draw one number for the triangle and one for the
/// acceptance, per site two for the point.
///
/// # Errors
/// [`Error::SurfaceCoordinateCount`] if `out` is not whole triples; [`Error::InvalidParameter`]
/// if no triangle was accepted within [`MAX_DRAWS_PER_SITE`] draws (a density zero almost
/// everywhere).
pub fn random_surface_sites<R: Rng + ?Sized>(
    mesh: &SurfaceMesh<'_>,
    density: &VertexDensity<'_>,
    rng: &mut R,
    out: &mut [f64],
) -> Result<usize, Error> {
    if out.len() % 3 != 0 {
        return Err(Error::SurfaceCoordinateCount);
    }
    let nt = mesh.triangles().len();
    let weight = |t: usize| {
        let [a, b, c] = mesh.corners(t);
        let [ra, rb, rc] = density.corners(mesh, t);
        0.5 * (b - a).cross(c - a).length() * libm::sqrt((ra + rb + rc) / 3.0)
    };
    let top = (0..nt).fold(0.0f64, |m, t| m.max(weight(t)));
    for p in out.chunks_exact_mut(3) {
        let mut chosen = None;
        for _ in 0..MAX_DRAWS_PER_SITE {
            let t = ((unit_f64(rng) * nt as f64) as usize).min(nt - 1);
            if unit_f64(rng) * top < weight(t) {
                chosen = Some(t);
                break;
            }
        }
        let Some(t) = chosen else {
            return Err(Error::InvalidParameter {
                name: "density (no triangle accepted)",
            });
        };
        let [a, b, c] = mesh.corners(t);
        let r = libm::sqrt(unit_f64(rng));
        let s = unit_f64(rng);
        let q = a * (1.0 - r) + b * (r * (1.0 - s)) + c * (r * s);
        p.copy_from_slice(&[q.x, q.y, q.z]);
    }
    Ok(out.len() / 3)
}
