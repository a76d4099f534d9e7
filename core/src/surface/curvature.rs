//! Discrete Gaussian curvature of a mesh at its vertices, and Lu 2012 Fig. 17's density
//! `ρ = K³` from it.
//!
//! `K(v) = (2π − Σθ) / (A/3)`: the angle deficit at `v` over a third of the area of its
//! triangles (Meyer et al. 2003's barycentric area). Its integral over a closed mesh is
//! exactly `2πχ` (Gauss–Bonnet), and on a fine, regular tessellation of a smooth surface it
//! approaches the smooth curvature. A vertex on the mesh boundary has no angle deficit in
//! this sense and gets `K = 0`.

use core::f64::consts::PI;

use super::SurfaceMesh;
use crate::error::MeshError;

/// Writes the discrete Gaussian curvature of every vertex into `out` (one per vertex; a
/// vertex in no triangle gets 0). `area` is scratch of the same length.
///
/// # Errors
/// [`MeshError::BufferTooSmall`] if `out` or `area` is shorter than the vertex count.
pub fn gaussian_curvature(
    mesh: &SurfaceMesh<'_>,
    out: &mut [f64],
    area: &mut [f64],
) -> Result<(), MeshError> {
    let nv = mesh.vertices().len();
    if out.len() < nv || area.len() < nv {
        return Err(MeshError::BufferTooSmall {
            needed: nv,
            got: out.len().min(area.len()),
        });
    }
    let (out, area) = (&mut out[..nv], &mut area[..nv]);
    out.fill(2.0 * PI);
    area.fill(0.0);
    for (t, tri) in mesh.triangles().iter().enumerate() {
        let p = mesh.corners(t);
        let third = (p[1] - p[0]).cross(p[2] - p[0]).length() / 6.0;
        for k in 0..3 {
            let u = p[(k + 1) % 3] - p[k];
            let v = p[(k + 2) % 3] - p[k];
            out[tri[k] as usize] -= libm::atan2(u.cross(v).length(), u.dot(v));
            area[tri[k] as usize] += third;
        }
    }
    // Boundary vertices: no deficit.
    for (t, tri) in mesh.triangles().iter().enumerate() {
        for k in 0..3 {
            if mesh.across(t, k) == super::NO_TRIANGLE {
                out[tri[k] as usize] = 0.0;
                out[tri[(k + 1) % 3] as usize] = 0.0;
            }
        }
    }
    for v in 0..nv {
        out[v] = if area[v] > 0.0 { out[v] / area[v] } else { 0.0 };
    }
    Ok(())
}

/// Lu 2012 Fig. 17's density from a curvature per vertex: `ρ = |K|^exponent` (`|K|`: a
/// saddle is as curved as a dome), floored at `floor` times the largest value so that no cell
/// has zero mass where the surface is flat (a zero-mass cell has no centroid). In place.
pub fn curvature_density(curvature: &mut [f64], exponent: f64, floor: f64) {
    let mut top = 0.0f64;
    for k in curvature.iter_mut() {
        *k = libm::pow(libm::fabs(*k), exponent);
        top = top.max(*k);
    }
    let least = floor * top;
    for k in curvature.iter_mut() {
        *k = k.max(least);
    }
}
