//! Constrained CVTs on triangle meshes (Du, Gunzburger and Ju 2002; Lu 2012 §5.4): sites on
//! a surface, their restricted Voronoi cells, the CCVT energy and its gradient along the
//! surface, and the dual triangle mesh that remeshes the surface.
//!
//! - [`SurfaceMesh`]: a validated triangle mesh (adjacency, nearest-point queries).
//! - [`VertexDensity`]: a density given per vertex, linear over each triangle;
//!   [`gaussian_curvature`] gives Lu's `ρ = K³` of Fig. 17.
//! - [`evaluate_surface`]: the restricted Voronoi diagram by half-space clipping of each
//!   triangle, certified by the security radius, with exact moments;
//!   [`evaluate_surface_on`] the same bits with the work split into jobs of an
//!   [`Executor`](crate::Executor).
//! - [`SurfaceObjective`]: the energy of sites kept on the surface, for [`crate::lbfgs`]
//!   and [`mod@crate::mcm`] unchanged (three coordinates per site).
//! - [`surface_quality`], [`for_each_surface_triangle`]: the dual mesh and its figures.
//! - [`random_surface_sites`]: a seeded random start on the mesh.

mod curvature;
mod density;
mod dual;
mod grid3;
mod mesh;
mod objective;
mod rvd;
mod sampling;
mod side;

pub use curvature::{curvature_density, gaussian_curvature};
pub use density::VertexDensity;
pub use dual::{for_each_surface_triangle, surface_quality, surface_triangle_angle};
pub use mesh::{
    closest_point_on_triangle, SurfaceMesh, SurfacePoint, DEGENERATE_TRIANGLE, MAX_COORDINATE,
    NO_TRIANGLE,
};
pub use objective::SurfaceObjective;
pub use rvd::{
    dual_capacity, evaluate_surface, evaluate_surface_on, validate_surface_sites, SurfaceSummary,
    SurfaceWorkspace, CHUNK_TRIANGLES, MIN_SEPARATION, NEAREST_SITES, PIECE_VERTICES, SITE_REACH,
    SLOT_DUALS, SLOT_PIECES,
};
pub use sampling::{random_surface_sites, MAX_DRAWS_PER_SITE};
