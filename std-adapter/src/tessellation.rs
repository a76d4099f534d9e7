//! The geometry of one evaluation kept in owned memory: every cell's polygon pieces in absolute
//! coordinates, its energy, valence and boundary flag, and the dual triangles — what the
//! pictures ([`crate::pictures`]) and the mesh ([`crate::mesh`]) are drawn from.
//!
//! The core hands each cell to a visitor while it is computed and forgets it; the neighbour
//! lists it keeps are symmetrised only after the last cell, so valences and the dual mesh are
//! read from the workspace at the end, not from the visited cells.

use gersho_core::cell::is_site_label;
use gersho_core::clip::BOUNDARY;
use gersho_core::topology::{for_each_dual_triangle, quality, smallest_angle};
use gersho_core::{Aabb, Cell, DVec2, Domain, Error, Evaluation, Quality};

use crate::problem::{DensityKind, Evaluator};

/// One cell as drawn.
#[derive(Debug, Clone, Default)]
pub struct CellShape {
    /// Its site.
    pub site: DVec2,
    /// Convex pieces (one except in non-convex domains), absolute coordinates, counter-
    /// clockwise. On a periodic domain the piece may reach past the rectangle.
    pub rings: Vec<Vec<DVec2>>,
    /// Voronoi edges shared with a neighbour of higher index (or with the site's own periodic
    /// image), so that each edge is drawn once.
    pub edges: Vec<[DVec2; 2]>,
    /// The cell's energy `∫ρ|x − x_i|²`.
    pub energy: f64,
    /// True if the cell does not touch ∂Ω.
    pub interior: bool,
    /// Number of neighbours (the workspace's symmetric lists).
    pub valence: usize,
}

impl CellShape {
    /// True for the cells the pictures grey out: interior and not hexagonal.
    pub fn is_defect(&self) -> bool {
        self.interior && self.valence != 6
    }
}

/// Everything the pictures and the mesh need from one evaluation.
#[derive(Debug, Clone)]
pub struct Tessellation {
    /// The cells, by site index.
    pub cells: Vec<CellShape>,
    /// Edges on ∂Ω (absent on periodic domains).
    pub boundary: Vec<[DVec2; 2]>,
    /// The domain's bounding box (the periodic rectangle on a periodic domain).
    pub bounding_box: Aabb,
    /// The period of a periodic domain.
    pub period: Option<DVec2>,
    /// Dual triangles, counter-clockwise by the minimum image on a periodic domain.
    pub triangles: Vec<[u32; 3]>,
    /// The smallest angle of each triangle, degrees.
    pub smallest_angles: Vec<f64>,
    /// The figures of merit of the evaluation.
    pub quality: Quality,
    /// The evaluation itself.
    pub evaluation: Evaluation,
}

impl Tessellation {
    /// Evaluates `sites` (x, y pairs) and keeps the geometry.
    ///
    /// # Errors
    /// The core's [`Error`] (invalid sites, a failed evaluation).
    pub fn capture(
        domain: &Domain<'_>,
        density: DensityKind,
        sites: &[f64],
    ) -> Result<Self, Error> {
        let n = sites.len() / 2;
        let mut cells = vec![CellShape::default(); n];
        let mut boundary = Vec::new();
        let visit = |cell: &Cell<'_>, _: &DensityKind| {
            let p = cell.position;
            let shape = &mut cells[cell.site];
            shape.site = p;
            shape.energy = cell.moments.second;
            for k in 0..cell.fragment_count() {
                let (v, _) = cell.fragment(k);
                shape.rings.push(v.iter().map(|&q| q + p).collect());
            }
            let i = cell.site as u32;
            cell.for_each_edge(|a, b, label| {
                let e = [a + p, b + p];
                if label == BOUNDARY {
                    boundary.push(e);
                } else if is_site_label(label) && label >= i {
                    shape.edges.push(e);
                }
            });
        };
        let mut triangles = Vec::new();
        let mut smallest_angles = Vec::new();
        let mut q = Quality::default();
        let mut flags = Vec::with_capacity(n);
        let inspect = |ws: &gersho_core::Workspace<'_>| {
            for i in 0..ws.len() {
                flags.push((!ws.touches_boundary(i), ws.neighbours(i).len()));
            }
            for_each_dual_triangle(domain, sites, ws, |t| {
                triangles.push(t);
                smallest_angles.push(smallest_angle(domain, sites, t));
            });
            q = quality(domain, sites, ws);
        };
        let evaluation =
            Evaluator::new(n).evaluate_inspect(domain, density, sites, visit, inspect)?;
        for (cell, (interior, valence)) in cells.iter_mut().zip(flags) {
            cell.interior = interior;
            cell.valence = valence;
        }
        let bounding_box = match domain.period() {
            Some(p) => Aabb::new(DVec2::ZERO, p),
            None => domain.bounding_box(),
        };
        Ok(Tessellation {
            cells,
            boundary,
            bounding_box,
            period: domain.period(),
            triangles,
            smallest_angles,
            quality: q,
            evaluation,
        })
    }

    /// The lowest and highest cell energy (`(0, 0)` without cells).
    pub fn energy_range(&self) -> (f64, f64) {
        let mut r = (f64::INFINITY, f64::NEG_INFINITY);
        for c in &self.cells {
            r = (r.0.min(c.energy), r.1.max(c.energy));
        }
        if self.cells.is_empty() {
            (0.0, 0.0)
        } else {
            r
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_squares_of_the_unit_square() {
        let sites = [0.25, 0.25, 0.75, 0.25, 0.25, 0.75, 0.75, 0.75];
        let t = Tessellation::capture(&Domain::unit(), DensityKind::Uniform, &sites).unwrap();
        assert_eq!(t.cells.len(), 4);
        for c in &t.cells {
            assert_eq!(c.rings.len(), 1);
            assert_eq!(c.rings[0].len(), 4);
            assert!((c.energy - 1.0 / 96.0).abs() < 1e-15, "{}", c.energy);
            assert!(!c.interior && !c.is_defect());
        }
        // Four internal edges, each kept once; the boundary is 8 half-sides.
        let edges: usize = t.cells.iter().map(|c| c.edges.len()).sum();
        assert_eq!(edges, 4);
        assert_eq!(t.boundary.len(), 8);
        let perimeter: f64 = t.boundary.iter().map(|e| (e[1] - e[0]).length()).sum();
        assert!((perimeter - 4.0).abs() < 1e-12);
    }

    #[test]
    fn an_interior_cell_with_four_neighbours_is_a_defect() {
        // A 3×3 square lattice: the middle cell is interior, with 4 neighbours.
        let mut sites = Vec::new();
        for j in 0..3 {
            for i in 0..3 {
                sites.extend([(i as f64 + 0.5) / 3.0, (j as f64 + 0.5) / 3.0]);
            }
        }
        let t = Tessellation::capture(&Domain::unit(), DensityKind::Uniform, &sites).unwrap();
        let defects: Vec<usize> = (0..9).filter(|&i| t.cells[i].is_defect()).collect();
        assert_eq!(defects, vec![4]);
        assert_eq!(t.cells[4].valence, 4);
    }
}
