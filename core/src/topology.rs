//! Topology and quality of a tessellation, from the neighbour lists of an evaluation: the dual
//! triangle mesh, valences, regular sites (interior, six neighbours), the smallest angle of
//! every dual triangle and the spread of the cell energies (SPEC §5; Lu 2012 Fig. 1 counts
//! regular vertices, Ye 2019 defects).
//!
//! A dual triangle is a triple of sites that are pairwise neighbours and consecutive around
//! the first one's cell: the Delaunay triangle of a Voronoi vertex. Where four or more sites
//! are co-circular (a square lattice) the neighbour relation has no diagonal, so that vertex
//! gives no triangle: the mesh has a hole there rather than an arbitrary diagonal. On a
//! periodic domain angles use the minimum-image vectors.

use glam::DVec2;

use crate::domain::{offset, Domain};
use crate::workspace::Workspace;

/// Bins of the smallest-angle histogram: 5° wide from 0° to 60° (no triangle has a smallest
/// angle above 60°).
pub const ANGLE_BINS: usize = 12;

/// Width of a histogram bin, degrees.
pub const ANGLE_BIN_DEGREES: f64 = 5.0;

/// The figures of merit of a tessellation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Quality {
    /// Sites whose cell does not touch ∂Ω.
    pub interior: usize,
    /// Interior sites with exactly six neighbours.
    pub regular: usize,
    /// Dual triangles.
    pub triangles: usize,
    /// Smallest angle over all dual triangles, degrees (0 if there are none).
    pub min_angle: f64,
    /// Mean over the dual triangles of their smallest angle, degrees.
    pub mean_min_angle: f64,
    /// Dual triangles by smallest angle, [`ANGLE_BINS`] bins of [`ANGLE_BIN_DEGREES`].
    pub angle_histogram: [usize; ANGLE_BINS],
    /// Standard deviation of the cell energies over their mean.
    pub energy_spread: f64,
}

impl Quality {
    /// Interior sites whose valence is not 6.
    pub fn irregular(&self) -> usize {
        self.interior - self.regular
    }
}

fn site(sites: &[f64], i: u32) -> DVec2 {
    let i = i as usize;
    DVec2::new(sites[2 * i], sites[2 * i + 1])
}

/// Calls `visit([i, j, k])` once for every dual triangle, counter-clockwise, `i` its smallest
/// index, in increasing order of `i`. `sites` and `ws` must be those of one evaluation.
pub fn for_each_dual_triangle(
    domain: &Domain<'_>,
    sites: &[f64],
    ws: &Workspace<'_>,
    mut visit: impl FnMut([u32; 3]),
) {
    let period = domain.period();
    let n = ws.len().min(sites.len() / 2);
    for i in 0..n {
        let around = ws.neighbours(i);
        let k = around.len();
        if k < 2 {
            continue;
        }
        let pairs = if k == 2 { 1 } else { k };
        for e in 0..pairs {
            let (a, b) = (around[e], around[(e + 1) % k]);
            if (a as usize) <= i || (b as usize) <= i || a == b {
                continue;
            }
            if !ws.neighbours(a as usize).contains(&b) {
                continue;
            }
            let p = site(sites, i as u32);
            let u = offset(period, p, site(sites, a));
            let v = offset(period, p, site(sites, b));
            if u.perp_dot(v) >= 0.0 {
                visit([i as u32, a, b]);
            } else {
                visit([i as u32, b, a]);
            }
        }
    }
}

/// The smallest angle of the triangle `t`, degrees.
pub fn smallest_angle(domain: &Domain<'_>, sites: &[f64], t: [u32; 3]) -> f64 {
    let period = domain.period();
    let p = [site(sites, t[0]), site(sites, t[1]), site(sites, t[2])];
    let mut smallest = f64::INFINITY;
    for c in 0..3 {
        let u = offset(period, p[c], p[(c + 1) % 3]);
        let v = offset(period, p[c], p[(c + 2) % 3]);
        let angle = libm::atan2(libm::fabs(u.perp_dot(v)), u.dot(v));
        smallest = smallest.min(angle);
    }
    smallest.to_degrees()
}

/// The figures of merit of the evaluation held by `ws` (of `sites` in `domain`).
pub fn quality(domain: &Domain<'_>, sites: &[f64], ws: &Workspace<'_>) -> Quality {
    let mut q = Quality::default();
    let n = ws.len().min(sites.len() / 2);
    for i in 0..n {
        if !ws.touches_boundary(i) {
            q.interior += 1;
            q.regular += (ws.neighbours(i).len() == 6) as usize;
        }
    }
    let mut angles = AngleTally::default();
    for_each_dual_triangle(domain, sites, ws, |t| {
        angles.add(&mut q, smallest_angle(domain, sites, t))
    });
    angles.finish(&mut q);
    q.energy_spread = energy_spread(&ws.cell_energies()[..n]);
    q
}

/// The smallest-angle figures of a [`Quality`], a triangle at a time.
pub(crate) struct AngleTally {
    sum: f64,
    min: f64,
}

impl Default for AngleTally {
    fn default() -> Self {
        AngleTally {
            sum: 0.0,
            min: f64::INFINITY,
        }
    }
}

impl AngleTally {
    /// Counts a triangle of smallest angle `a` (degrees) into `q`.
    pub(crate) fn add(&mut self, q: &mut Quality, a: f64) {
        q.triangles += 1;
        self.sum += a;
        self.min = self.min.min(a);
        let bin = ((a / ANGLE_BIN_DEGREES) as usize).min(ANGLE_BINS - 1);
        q.angle_histogram[bin] += 1;
    }

    /// Writes the minimum and the mean into `q`.
    pub(crate) fn finish(&self, q: &mut Quality) {
        if q.triangles > 0 {
            q.min_angle = self.min;
            q.mean_min_angle = self.sum / q.triangles as f64;
        }
    }
}

/// Standard deviation of the cell energies over their mean (0 for none, or a zero mean).
pub(crate) fn energy_spread(energies: &[f64]) -> f64 {
    let n = energies.len();
    if n == 0 {
        return 0.0;
    }
    let mean = energies.iter().sum::<f64>() / n as f64;
    let var = energies
        .iter()
        .map(|e| (e - mean) * (e - mean))
        .sum::<f64>()
        / n as f64;
    if mean > 0.0 {
        libm::sqrt(var) / mean
    } else {
        0.0
    }
}
