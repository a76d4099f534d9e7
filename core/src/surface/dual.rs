//! The dual triangle mesh of a surface RVD (the remeshed surface, Lu 2012 §5.4): one triangle
//! per Voronoi vertex where three cells meet, the sites as its vertices, oriented by the
//! mesh triangle the Voronoi vertex lies on; and its figures of merit, as in the plane
//! ([`crate::topology::Quality`]: regular vertices, smallest angles, cell-energy spread).
//!
//! Where four or more sites are co-spherical their Voronoi vertex is split by rounding into
//! vertices of three, so the dual has a triangulation of that polygon; on random and
//! optimised sites that does not arise.

use glam::DVec3;

use super::rvd::SurfaceWorkspace;
use super::SurfaceMesh;
use crate::topology::{energy_spread, AngleTally, Quality};

fn site(sites: &[f64], i: u32) -> DVec3 {
    let i = i as usize;
    DVec3::new(sites[3 * i], sites[3 * i + 1], sites[3 * i + 2])
}

/// Calls `f` with every distinct dual triangle of the evaluation held by `ws` (of `sites` on
/// `mesh`), counter-clockwise seen from the outside of the mesh, in a fixed order.
pub fn for_each_surface_triangle(
    mesh: &SurfaceMesh<'_>,
    sites: &[f64],
    ws: &SurfaceWorkspace<'_>,
    mut f: impl FnMut([u32; 3]),
) {
    for k in 0..ws.dual_triangle_count() {
        let ([a, b, c], t) = ws.dual_triangle(k);
        let (pa, pb, pc) = (site(sites, a), site(sites, b), site(sites, c));
        let facing = (pb - pa).cross(pc - pa).dot(mesh.normal(t as usize));
        f(if facing >= 0.0 { [a, b, c] } else { [a, c, b] });
    }
}

/// The smallest angle of the triangle of sites `t`, degrees.
pub fn surface_triangle_angle(sites: &[f64], t: [u32; 3]) -> f64 {
    let p = t.map(|i| site(sites, i));
    let mut smallest = f64::INFINITY;
    for k in 0..3 {
        let u = p[(k + 1) % 3] - p[k];
        let v = p[(k + 2) % 3] - p[k];
        let angle = libm::atan2(u.cross(v).length(), u.dot(v));
        smallest = smallest.min(angle);
    }
    smallest.to_degrees()
}

/// The figures of merit of the evaluation held by `ws` (of `sites` on `mesh`): sites off the
/// mesh boundary, those of valence 6 among them (regular vertices of the remeshed surface),
/// the dual triangles' smallest angles, the spread of the cell energies.
pub fn surface_quality(
    mesh: &SurfaceMesh<'_>,
    sites: &[f64],
    ws: &SurfaceWorkspace<'_>,
) -> Quality {
    let mut q = Quality::default();
    let n = ws.len().min(sites.len() / 3);
    for i in 0..n {
        if !ws.touches_boundary(i) {
            q.interior += 1;
            q.regular += (ws.valence(i) == 6) as usize;
        }
    }
    let mut angles = AngleTally::default();
    for_each_surface_triangle(mesh, sites, ws, |t| {
        angles.add(&mut q, surface_triangle_angle(sites, t))
    });
    angles.finish(&mut q);
    q.energy_spread = energy_spread(&ws.cell_energies()[..n]);
    q
}
