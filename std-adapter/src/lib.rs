//! # gersho
//!
//! The std adapter of [`gersho_core`]: owned buffers, named domains and densities, file I/O,
//! benchmarks and the `gersho` command line. The core stays `no_std`; everything here wraps
//! the same calls.
//!
//! Start with [`Problem`] (domain, density and start sites in owned buffers), solved by a
//! [`Method`] into a [`Solution`]; see [`mod@solve`]. Below it, the modules offer the
//! pieces one by one:
//!
//! ```
//! use gersho::{DensityKind, DomainSpec, Evaluator};
//! let domain = DomainSpec::parse("unit")?;
//! let sites = gersho::random_sites(&domain.domain(), 100, 7);
//! let mut eval = Evaluator::new(100);
//! let e = eval.evaluate(&domain.domain(), DensityKind::Uniform, &sites)?;
//! assert!((e.mass - 1.0).abs() < 1e-12);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod bench;
pub mod checkpoint;
pub mod experiment;
pub mod global;
pub mod hybrid;
pub mod image;
pub mod local;
pub mod mesh;
pub mod output;
pub mod pictures;
pub mod presets;
pub mod problem;
pub mod progress;
pub mod remesh;
pub mod repair;
pub mod sites_io;
pub mod solve;
pub mod surface_io;
pub mod svg;
pub mod tessellation;
pub mod threads;

pub use gersho_core as core;
pub use global::{global_sites, GlobalMethod, GlobalOutcome, GlobalSettings};
pub use local::{minimize_sites, LocalMethod, LocalOutcome, Tolerances};
pub use problem::{density_sites, random_sites, DensityKind, DomainSpec, Evaluator, SpecError};
pub use solve::{Method, Problem, Solution, SolveError, Stats};
pub use threads::Threads;
