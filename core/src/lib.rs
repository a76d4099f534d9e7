//! # gersho-core
//!
//! Centroidal Voronoi tessellations without `std` and without allocation: restricted Voronoi
//! cells by certified half-plane clipping, exact moments for ρ ≡ 1 and fixed-step quadrature
//! for any density, and the CVT energy `F(X) = Σ_i ∫_{Ω_i} ρ|x − x_i|²` with its gradient
//! `2 m_i (x_i − c_i)`.
//!
//! The data flows one way through the modules:
//! [`domain`] + sites → [`grid`] (spatial index) → [`cell`] (clipped polygon with the
//! neighbour behind each edge, [`clip`]) → moments ([`geometry`] exact, [`quadrature`]) →
//! [`energy`] (energy, gradient, residuals; [`hessian`] the exact sparse Hessian) →
//! [`objective`] → [`lbfgs`] / [`newton`] (truncated Newton) / [`mod@lloyd`] (checked for
//! negative curvature by [`lanczos`], escaped by [`second_order`]) → the global search
//! [`mod@mcm`], all in
//! caller storage ([`workspace`]), watched through [`observer`].
//!
//! A workspace remembers each cell's neighbours: the next evaluation builds an interior cell
//! of a convex domain from them where they still bound it, certified without clipping, and
//! every interior cell is rebuilt from its neighbours alone whichever way they were found, so
//! the bits never depend on what the workspace evaluated before
//! ([`Workspace::hinted_cells`]).
//!
//! Every buffer comes from the caller, every random number from the caller's RNG
//! ([`sampling`]); the same input gives the same bits on every machine (f64, `libm`, sums in
//! site-index order).
//!
//! ```
//! use gersho_core::{evaluate, Domain, QuadratureRule, Rho1, Workspace};
//! let sites = [0.1, 0.2, -0.5, 0.4, 0.3, -0.6];
//! let mut f = [0.0; Workspace::f64_len(3)];
//! let mut u = [0u32; Workspace::u32_len(3)];
//! let mut ws = Workspace::new(&mut f, &mut u);
//! let mut grad = [0.0; 6];
//! let e = evaluate(&Domain::sq1(), &Rho1, &QuadratureRule::default(), &sites, &mut ws, &mut grad)?;
//! assert!(e.energy > 0.0 && ws.neighbours(0).len() == 2);
//! # Ok::<(), gersho_core::Error>(())
//! ```
//!
//! # Input contract
//!
//! Input is checked once, where it enters (domain constructors, [`validate_sites`] at the start
//! of every evaluation), and rejected with a typed error; inside the contract every evaluation
//! tiles Ω, and nothing panics.
//!
//! - **Finite coordinates of magnitude ≤ 1e12** ([`geometry::MAX_COORDINATE`]; else
//!   [`DomainError::NonFiniteVertex`], [`Error::NonFiniteSite`]): squared distances and second
//!   moments stay far from overflow.
//! - **A domain's extent `E` (the longer side of its box) ≥ 1e-12** ([`geometry::MIN_EXTENT`];
//!   else [`DomainError::ExtentTooSmall`]): ε and the gradient norms square sixth powers of
//!   lengths, which leave f64's normal range below about 1e-51 (measured on the unit square
//!   scaled down: at 1e-60 ε reads 0 and L-BFGS stops at once, at 1e-100 the energy is NaN).
//! - **Every vertex within `1e3·E` of the origin** along each axis
//!   ([`geometry::MAX_OFFSET_RATIO`]; else [`DomainError::FarFromOrigin`]): coordinates round
//!   to `|x|·2⁻⁵³` and the clipper snaps to 32 ulps of `|x|`, while a cell's size and the
//!   boundary test's tolerance (`1e-13·E`) do not grow with `|x|`. Measured: beyond `1e3·E` a
//!   point projected onto the boundary may test as outside (14% of them at `1e4·E`, none at
//!   `1e3·E`), and at `1e10·E` the cells miss 1e-6 of the unit square. Translate a problem
//!   near the origin, and scale it into `[1e-12, 1e12]`.
//! - **No thinner than `1e-10` of its extent** ([`geometry::MIN_AREA_RATIO`], area over `E²`;
//!   else [`DomainError::ZeroArea`]), tori included: a thinner one drowns in the snapping.
//! - **Sites in the closed domain** (within `1e-13·E` of its boundary; on a torus in
//!   `[0, W) × [0, H)`; else [`Error::SiteOutsideDomain`]), so within about `1e3·E` of the
//!   origin too.
//! - **No minimum separation** is required: sites closer than the clipper can separate (its
//!   snapping distance, at most about `2e-11·E` inside the contract) are
//!   [`Error::DuplicateSites`], and sites `1e-10·E` apart at `1e3·E` from the origin still
//!   tile Ω. But Voronoi edges shorter than `1e-10·E` are rounding debris, not neighbour
//!   relations, so the topology (valences, the dual mesh, the rings of a [`region`]) of sites
//!   that much closer than their spacing is that of a coarser diagram.
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]
// Geometry loops index several parallel arrays by the same vertex or site number; iterator
// zips would hide that the indices are the same.
#![allow(clippy::needless_range_loop)]

#[cfg(test)]
extern crate std;

pub mod canonical;
pub mod cell;
pub mod clearance;
pub mod clip;
pub mod density;
pub mod domain;
mod elementary;
pub mod energy;
pub mod error;
pub mod executor;
pub mod geometry;
pub mod grid;
pub mod hessian;
pub mod hierarchy;
pub mod hybrid_cvt;
pub mod lanczos;
pub mod lbfgs;
pub mod lloyd;
pub mod mcm;
pub mod newton;
pub mod objective;
pub mod observer;
pub mod polygon;
pub mod quadrature;
pub mod region;
pub mod relocation;
pub mod repair;
pub mod sampling;
pub mod second_order;
pub mod surface;
pub mod topology;
mod triangle_rules;
mod vector;
pub mod workspace;

pub use cell::{Cell, CellBuilder};
pub use density::{Density, Rho1, Rho2, Uniform};
pub use domain::{ConvexDomain, Domain, HexPattern, PeriodicDomain};
pub use energy::{
    evaluate, evaluate_moments_on, evaluate_on, evaluate_with, hexagonal_ratio, validate_sites,
    Evaluation, TWO_G,
};
pub use error::{DomainError, Error, MeshError};
pub use executor::{Executor, Sequential};
pub use geometry::{Aabb, Moments};
pub use hessian::{evaluate_hessian, Hessian};
pub use hybrid_cvt::{
    border_mcm_on, border_updates_for, hybrid_cvt_on, hybrid_levels_on, HybridCvtBuffers,
    HybridCvtConfig, HybridCvtReport, LevelsReport,
};
pub use lanczos::{
    lowest_curvature, lowest_curvature_direction, LanczosConfig, LanczosMemory, LowestCurvature,
};
pub use lbfgs::{minimize, LbfgsConfig, LbfgsMemory, Report, Termination};
pub use lloyd::{lloyd, LloydConfig};
pub use mcm::{
    mcm, multistart, Acceptance, Cooling, HybridSearch, LocalSearch, McmConfig, McmMemory,
    McmReport, Perturbable,
};
pub use newton::{minimize_hybrid, minimize_newton, Globalization, NewtonConfig, NewtonMemory};
pub use objective::{CvtHessianObjective, CvtObjective, HessianObjective, Objective};
pub use observer::{Event, Observer};
pub use polygon::{PolygonDomain, PolygonParts};
pub use quadrature::QuadratureRule;
pub use region::{
    minimize_region, select_band, select_region, PreparedRegion, RegionBuffers, RegionCounts,
    RegionObjective, RegionRadii, RegionReport,
};
pub use repair::{
    repair_defects, repair_defects_on, repair_in_passes_on, RepairBuffers, RepairConfig,
    RepairReport,
};
pub use second_order::{
    minimize_second_order, SecondOrderBuffers, SecondOrderConfig, SecondOrderReport,
};
pub use topology::{quality, Quality};
pub use workspace::Workspace;

/// Re-exported so callers use the same vector type.
pub use glam::{DVec2, DVec3};
