//! Ye 2019's defect repair on owned buffers: a local minimiser, its defects repaired by local
//! random perturbation ([`gersho_core::repair`]), then a final whole minimisation.

use std::time::Instant;

use gersho_core::{
    repair_in_passes_on, DVec2, Domain, Error, Observer, QuadratureRule, Quality, RegionBuffers,
    RepairBuffers, RepairConfig, RepairReport, Sequential, Uniform, Workspace,
};
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::local::{minimize_sites, LocalMethod, Tolerances};
use crate::problem::{DensityKind, Evaluator};

/// The outcome of [`repair_sites`].
#[derive(Debug, Clone, Copy)]
pub struct RepairOutcome {
    /// The core's report (defects before and after, tries, the hard set).
    pub report: RepairReport,
    /// Quality before the repair and after the final minimisation.
    pub quality_before: Quality,
    /// See `quality_before`.
    pub quality_after: Quality,
    /// Energies of the start and of the final minimiser.
    pub energy_before: f64,
    /// See `energy_before`.
    pub energy_after: f64,
    /// Wall time of the repair and the final minimisation, seconds.
    pub wall_s: f64,
}

/// Region capacity: Ye's regions hold about 150 sites with their context, the benchmark's
/// about 360.
pub const REGION_CAPACITY: usize = 4096;

/// Owned storage for [`gersho_core::minimize_region`] on a problem of `n` sites (regions of up
/// to [`REGION_CAPACITY`] sites, L-BFGS history `m`).
pub struct RegionStorage {
    marks: Vec<u32>,
    index: Vec<u32>,
    workspace: (Vec<f64>, Vec<u32>),
    scratch: Vec<f64>,
}

impl RegionStorage {
    /// Storage for a problem of `n` sites and L-BFGS history `m`.
    pub fn new(n: usize, m: usize) -> Self {
        Self::with_capacity(n, m, REGION_CAPACITY)
    }

    /// Storage for regions of up to `cap` sites.
    pub fn with_capacity(n: usize, m: usize, cap: usize) -> Self {
        RegionStorage {
            marks: vec![0; n],
            index: vec![0; cap],
            workspace: (
                vec![0.0; Workspace::f64_len(cap)],
                vec![0; Workspace::u32_len(cap)],
            ),
            scratch: vec![0.0; RegionBuffers::f64_len(cap, m)],
        }
    }

    /// The core's view of the storage.
    pub fn buffers(&mut self) -> RegionBuffers<'_> {
        RegionBuffers {
            marks: &mut self.marks,
            index: &mut self.index,
            workspace_f64: &mut self.workspace.0,
            workspace_u32: &mut self.workspace.1,
            scratch: &mut self.scratch,
        }
    }
}

/// Owned storage for [`gersho_core::repair_defects`] on `n` sites (regions of up to
/// [`REGION_CAPACITY`] sites, L-BFGS history `m`).
pub struct RepairStorage {
    workspaces: [(Vec<f64>, Vec<u32>); 2],
    grad: Vec<f64>,
    trial: Vec<f64>,
    flags: Vec<u32>,
    region: RegionStorage,
}

impl RepairStorage {
    /// Storage for `n` sites and L-BFGS history `m`.
    pub fn new(n: usize, m: usize) -> Self {
        Self::with_capacity(n, m, REGION_CAPACITY)
    }

    /// Storage with regions of up to `cap` sites.
    pub fn with_capacity(n: usize, m: usize, cap: usize) -> Self {
        let ws = |k: usize| {
            (
                vec![0.0; Workspace::f64_len(k)],
                vec![0; Workspace::u32_len(k)],
            )
        };
        RepairStorage {
            workspaces: [ws(n), ws(n)],
            grad: vec![0.0; 2 * n],
            trial: vec![0.0; 2 * n],
            flags: vec![0; n],
            region: RegionStorage::with_capacity(n, m, cap),
        }
    }

    /// The core's view of the storage.
    pub fn buffers(&mut self) -> RepairBuffers<'_> {
        let [(fa, ua), (fb, ub)] = &mut self.workspaces;
        RepairBuffers {
            workspaces: [(fa, ua), (fb, ub)],
            grad: &mut self.grad,
            trial: &mut self.trial,
            flags: &mut self.flags,
            region: self.region.buffers(),
        }
    }
}

/// The repair's priority centre: the centre of the domain's box, or on a periodic domain (no
/// point of which may be favoured across runs) a point drawn uniformly from `rng`.
pub fn priority_centre<R: rand_core::Rng + ?Sized>(domain: &Domain<'_>, rng: &mut R) -> DVec2 {
    match domain.period() {
        Some(p) => {
            let u = gersho_core::sampling::unit_f64(rng);
            let v = gersho_core::sampling::unit_f64(rng);
            DVec2::new(u * p.x, v * p.y)
        }
        None => {
            let b = domain.bounding_box();
            0.5 * (b.min + b.max)
        }
    }
}

/// Repairs the defects of `sites` (a local minimiser, overwritten), ρ ≡ 1, priorities from
/// `centre` (`None`: the centre of the domain's box, or on a periodic domain a point drawn
/// from the stream), the perturbations from `Xoshiro256PlusPlus::seed_from_u64(seed)` after
/// two `jump()`s, in up to `passes` passes; then L-BFGS on all sites to `final_tol`.
///
/// # Errors
/// The core's [`Error`].
pub fn repair_sites(
    domain: &Domain<'_>,
    config: &RepairConfig,
    centre: Option<DVec2>,
    seed: u64,
    final_tol: Tolerances,
    passes: usize,
    sites: &mut [f64],
) -> Result<RepairOutcome, Error> {
    repair_sites_observed(
        domain,
        config,
        centre,
        seed,
        final_tol,
        passes,
        sites,
        &mut (),
    )
}

/// [`repair_sites`] watched by `observer`: it sees every repair step and every iteration of
/// the final minimisation, and may stop either.
///
/// # Errors
/// The core's [`Error`].
#[allow(clippy::too_many_arguments)]
pub fn repair_sites_observed<B: Observer>(
    domain: &Domain<'_>,
    config: &RepairConfig,
    centre: Option<DVec2>,
    seed: u64,
    final_tol: Tolerances,
    passes: usize,
    sites: &mut [f64],
    observer: &mut B,
) -> Result<RepairOutcome, Error> {
    let n = sites.len() / 2;
    let mut ev = Evaluator::new(n);
    let (e0, quality_before) = ev.evaluate_quality(domain, DensityKind::Uniform, sites)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    rng.jump();
    rng.jump();
    let centre = centre.unwrap_or_else(|| priority_centre(domain, &mut rng));
    let mut storage = RepairStorage::new(n, config.local.memory);
    let start = Instant::now();
    let report = repair_in_passes_on(
        &Sequential,
        domain,
        Uniform,
        &QuadratureRule::default(),
        config,
        centre,
        passes.max(1),
        &mut rng,
        storage.buffers(),
        sites,
        observer,
    )?;
    let last = minimize_sites(
        domain,
        DensityKind::Uniform,
        LocalMethod::Lbfgs,
        final_tol,
        sites,
        observer,
    )?;
    Ok(RepairOutcome {
        report,
        quality_before,
        quality_after: last.quality,
        energy_before: e0.energy,
        energy_after: last.evaluation.energy,
        wall_s: start.elapsed().as_secs_f64(),
    })
}
