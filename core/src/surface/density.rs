//! A density on a surface: one value per mesh vertex, linear over each triangle (so the
//! moments of every cell piece are exact closed forms, see [`crate::surface::rvd`]).

use crate::error::MeshError;
use crate::surface::SurfaceMesh;

/// Per-vertex density values, or the constant density 1.
#[derive(Clone, Copy, Debug)]
pub struct VertexDensity<'a> {
    values: Option<&'a [f64]>,
}

impl<'a> VertexDensity<'a> {
    /// ρ ≡ 1.
    pub const UNIFORM: VertexDensity<'static> = VertexDensity { values: None };

    /// The density with `values[v]` at vertex `v` of `mesh`, interpolated linearly over each
    /// triangle.
    ///
    /// # Errors
    /// [`MeshError::DensityLength`] if there is not one value per vertex,
    /// [`MeshError::BadDensity`] for a negative, NaN or infinite value,
    /// [`MeshError::ZeroMass`] if the density integrates to zero.
    pub fn new(mesh: &SurfaceMesh<'_>, values: &'a [f64]) -> Result<Self, MeshError> {
        let expected = mesh.vertices().len();
        if values.len() != expected {
            return Err(MeshError::DensityLength {
                expected,
                got: values.len(),
            });
        }
        if let Some(vertex) = values.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(MeshError::BadDensity { vertex });
        }
        let density = VertexDensity {
            values: Some(values),
        };
        if density.mass(mesh).partial_cmp(&0.0) != Some(core::cmp::Ordering::Greater) {
            return Err(MeshError::ZeroMass);
        }
        Ok(density)
    }

    /// True for ρ ≡ 1.
    pub fn is_uniform(&self) -> bool {
        self.values.is_none()
    }

    /// ρ at vertex `v`.
    pub fn at(&self, v: u32) -> f64 {
        self.values.map_or(1.0, |d| d[v as usize])
    }

    /// The values at the corners of triangle `t`.
    pub fn corners(&self, mesh: &SurfaceMesh<'_>, t: usize) -> [f64; 3] {
        mesh.triangles()[t].map(|v| self.at(v))
    }

    /// `∫ρ` over the mesh.
    pub fn mass(&self, mesh: &SurfaceMesh<'_>) -> f64 {
        let mut mass = 0.0;
        for t in 0..mesh.triangles().len() {
            let [a, b, c] = mesh.corners(t);
            let [ra, rb, rc] = self.corners(mesh, t);
            mass += 0.5 * (b - a).cross(c - a).length() * (ra + rb + rc) / 3.0;
        }
        mass
    }
}
