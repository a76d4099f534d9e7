//! Ye 2019's hybrid CVT (SPEC §4): hierarchical levels, the defects of every level repaired
//! by local optimisation, then MCM on the border band.
//!
//! 1. **Levels** ([`crate::hierarchy`], Wang et al. 2016): `n_i = 4·n_{i−1} + c_i` from a
//!    coarsest level of at most [`HierarchyConfig::coarsest`] sites, each level inserted
//!    into the last one's Delaunay edges and minimised.
//! 2. **Local optimisation** ([`crate::repair`]) on every level of at least
//!    [`HybridCvtConfig::repair_from`] sites: Ye's driver pushes the defects outward from the
//!    priority centre, in [`HybridCvtConfig::passes`] passes, and the level is minimised
//!    again before it is refined; a level that then has a higher energy than before its
//!    repair gets its sites back ([`hybrid_levels_on`]). The repair leaves the sites within
//!    [`RepairConfig::border_band`] of ∂Ω alone.
//! 3. **MCM on the border band** ([`mod@crate::mcm`] on a [`crate::region`] whose free sites are
//!    those within [`HybridCvtConfig::border_band`] of ∂Ω, the rest fixed): Lu's moves where
//!    the repair pushed the defects. Ye gives this stage a share `β ∈ [0.2, 0.8]` of the
//!    wall time; a time share would make a seeded run depend on the machine, so here it is a
//!    number of updates ([`McmConfig::updates`] of [`HybridCvtConfig::border`]; sized to `n`
//!    by [`border_updates_for`]), and the adapter reports the share it took. A band of half
//!    the sites or more frees them all. A periodic domain has no border: the stage is
//!    skipped.
//! 4. A final L-BFGS of all sites to the finest level's tolerances.
//!
//! Every random number comes from the caller's RNG, in a fixed order; every buffer from the
//! caller; the full evaluations run on the caller's executor (same bits on any thread count).

use glam::DVec2;
use rand_core::Rng;

use crate::density::Density;
use crate::domain::Domain;
use crate::energy::evaluate_on;
use crate::error::Error;
use crate::executor::Executor;
use crate::hierarchy::{hierarchical_levels, HierarchyBuffers, HierarchyConfig};
use crate::lbfgs::{minimize, LbfgsConfig, LbfgsMemory, Report};
use crate::mcm::{mcm, McmConfig, McmMemory, McmReport};
use crate::objective::CvtObjective;
use crate::observer::Observer;
use crate::quadrature::QuadratureRule;
use crate::region::{select_band, PreparedRegion, RegionBuffers, RegionRadii};
use crate::repair::{repair_in_passes_on, RepairBuffers, RepairConfig, RepairReport};
use crate::workspace::Workspace;

/// Settings of [`hybrid_cvt_on`].
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HybridCvtConfig {
    /// The levels and their minimisations (the finest level's tolerances are the run's).
    pub hierarchy: HierarchyConfig,
    /// The local optimisation of every level.
    pub repair: RepairConfig,
    /// Levels of fewer sites are only minimised (Ye's regions would cover most of them).
    pub repair_from: usize,
    /// Repair passes per level, each with an empty hard set, while the last kept a try.
    pub passes: usize,
    /// The border band of the final MCM: sites within this many `r` of ∂Ω (half the
    /// hexagonal spacing, [`RegionRadii::spacing`]).
    pub border_band: f64,
    /// The MCM on the border band (its `updates` are the stage's budget).
    pub border: McmConfig,
}

impl Default for HybridCvtConfig {
    fn default() -> Self {
        Self::new()
    }
}

impl HybridCvtConfig {
    /// Levels as [`HierarchyConfig::new`]; Ye's repair ([`RepairConfig::new`]) in 3 passes on
    /// levels of at least 200 sites; then 20 MCM updates (Lu's `h = 0.8`, `T_k = T_0(1 −
    /// k/K)^6`, `T_0` from 4 neighbouring minimisers) on the band of `8r` — two `r` more than
    /// the repair leaves alone — with the updates minimised to ε ≤ 1e-5 and the best to
    /// ε ≤ 1e-6.
    ///
    /// [`HybridCvtConfig::for_sites`] sizes the border budget to `n` instead.
    pub fn new() -> Self {
        let mut border = McmConfig::new();
        border.updates = 20;
        border.calibration_samples = 4;
        border.intermediate = LbfgsConfig::new();
        border.intermediate.tol_eps = 1e-5;
        border.intermediate.max_iterations = 1000;
        border.polish = LbfgsConfig::new();
        border.polish.max_iterations = 2000;
        HybridCvtConfig {
            hierarchy: HierarchyConfig::new(),
            repair: RepairConfig::new(),
            repair_from: 200,
            passes: 3,
            border_band: 8.0,
            border,
        }
    }

    /// [`HybridCvtConfig::new`] with the border MCM's updates sized to `n` sites:
    /// [`border_updates_for`]`(n)`.
    pub fn for_sites(n: usize) -> Self {
        let mut config = Self::new();
        config.border.updates = border_updates_for(n);
        config
    }
}

/// The border MCM's default budget for `n` sites: `10⁵/n` updates, at least 20 and at most
/// 200 (Lu's `K`).
///
/// One update minimises the whole band, whose cells grow like `√n` (all sites at small `n`),
/// so this keeps the stage's work within a small multiple of the levels' at every size: it
/// is Ye's time share `β`, made a count. Measured with `gersho experiment ye-table1 --runs 4
/// --border-updates K` at 1000 sites, improvement over the traditional column: 20 updates
/// 0.40 %, 60 0.445 %, 200 0.452 %; at 16,000 the band's 20 updates already take about as
/// long as the levels.
pub fn border_updates_for(n: usize) -> usize {
    (100_000 / n.max(1)).clamp(20, 200)
}

/// What [`hybrid_cvt_on`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HybridCvtReport {
    /// Levels built.
    pub levels: usize,
    /// The repair of every level, added up ([`RepairReport::then`]): its defects and
    /// energies are the first repaired level's start and the finest level's end.
    pub repair: RepairReport,
    /// The finest level's repair alone.
    pub finest_repair: RepairReport,
    /// The MCM on the border band (`None` on a periodic domain, or with no update asked).
    pub border: Option<McmReport>,
    /// Free sites of the border band.
    pub band_sites: usize,
    /// The last local search of all sites (the finest level's, or the final polish).
    pub polish: Report,
}

/// Caller storage of [`hybrid_cvt_on`] for `n` sites.
pub struct HybridCvtBuffers<'a> {
    /// The levels' storage (for `n` sites).
    pub hierarchy: HierarchyBuffers<'a>,
    /// The repair's storage (for `n` sites); its region buffers also hold the border band,
    /// so their capacity must fit it (at most `n`).
    pub repair: RepairBuffers<'a>,
    /// [`McmMemory::f64_len`]`(2 · capacity)` values, `capacity` that of the region buffers.
    pub mcm: &'a mut [f64],
    /// `2n` values: a level's sites before its repair, restored if the level minimised
    /// again after the repair has a higher energy ([`hybrid_levels_on`]).
    pub backup: &'a mut [f64],
}

/// Builds a CVT of `sites.len() / 2` sites by Ye's hybrid method; `sites` receives it.
/// `centre` is the repair's priority centre (the domain's centre for Ye's square; on a
/// periodic domain the caller draws it, so that no point is favoured across runs).
///
/// # Errors
/// Bad settings ([`Error::InvalidParameter`]), short buffers, or an evaluation error of a
/// level's start. Failed repair tries and MCM proposals are only rejected.
#[allow(clippy::too_many_arguments)]
pub fn hybrid_cvt_on<D, E, R, B>(
    executor: &E,
    domain: &Domain<'_>,
    density: D,
    rule: &QuadratureRule,
    config: &HybridCvtConfig,
    centre: DVec2,
    rng: &mut R,
    buffers: HybridCvtBuffers<'_>,
    sites: &mut [f64],
    observer: &mut B,
) -> Result<HybridCvtReport, Error>
where
    D: Density + Copy,
    E: Executor,
    R: Rng + ?Sized,
    B: Observer,
{
    let HybridCvtBuffers {
        mut hierarchy,
        mut repair,
        mcm: mcm_buffer,
        backup,
    } = buffers;
    let levels = hybrid_levels_on(
        executor,
        domain,
        density,
        rule,
        config,
        centre,
        rng,
        hierarchy.reborrow(),
        repair.reborrow(),
        backup,
        sites,
        observer,
    )?;
    let mut polish = levels.polish;
    let n = sites.len() / 2;
    let mut border = None;
    let mut band_sites = 0;
    if domain.period().is_none() && config.border.updates > 0 {
        let (report, free) = border_mcm_on(
            executor,
            domain,
            density,
            rule,
            config.border_band,
            &config.border,
            rng,
            repair.reborrow(),
            mcm_buffer,
            sites,
            observer,
        )?;
        band_sites = free;
        border = Some(report);
        let finest = config.hierarchy.finest;
        let HierarchyBuffers {
            workspace_f64,
            workspace_u32,
            scratch,
            lbfgs,
        } = hierarchy;
        let ws = Workspace::new(workspace_f64, workspace_u32);
        let mut objective = CvtObjective::new(*domain, density, rule.clone(), ws, scratch, n)?
            .with_executor(executor);
        let mut memory = LbfgsMemory::new(lbfgs, 2 * n, finest.memory)?;
        polish = minimize(&mut objective, sites, &finest, &mut memory, observer)?;
        objective.canonical(sites);
    }
    Ok(HybridCvtReport {
        levels: levels.levels,
        repair: levels.repair,
        finest_repair: levels.finest_repair,
        border,
        band_sites,
        polish,
    })
}

/// What [`hybrid_levels_on`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelsReport {
    /// Levels built.
    pub levels: usize,
    /// As [`HybridCvtReport::repair`].
    pub repair: RepairReport,
    /// As [`HybridCvtReport::finest_repair`].
    pub finest_repair: RepairReport,
    /// The finest level's last local search.
    pub polish: Report,
}

/// Stages 1 and 2 of [`hybrid_cvt_on`]: the levels, each repaired and minimised again.
///
/// Ye's acceptance rules judge a try by the defect front alone, so a level can end its repair
/// and the minimisation after it at a higher energy than it had before (on the torus, where
/// defects pushed outward from the centre meet again on the far side, the finest level did in
/// two of three seeds at 2000 sites; seed 3 kept 14 defects instead of 10). Such a repair is
/// undone: the level's minimised sites are kept in `backup` (`2n` values) and restored
/// ([`RepairReport::undone`]).
///
/// # Errors
/// As [`hybrid_cvt_on`]; [`Error::BufferTooSmall`] if `backup` is shorter than `2n`.
#[allow(clippy::too_many_arguments)]
pub fn hybrid_levels_on<D, E, R, B>(
    executor: &E,
    domain: &Domain<'_>,
    density: D,
    rule: &QuadratureRule,
    config: &HybridCvtConfig,
    centre: DVec2,
    rng: &mut R,
    hierarchy: HierarchyBuffers<'_>,
    mut repair: RepairBuffers<'_>,
    backup: &mut [f64],
    sites: &mut [f64],
    observer: &mut B,
) -> Result<LevelsReport, Error>
where
    D: Density + Copy,
    E: Executor,
    R: Rng + ?Sized,
    B: Observer,
{
    if config.passes == 0 {
        return Err(Error::InvalidParameter {
            name: "hybrid repair passes",
        });
    }
    let mut levels = 0;
    let mut total: Option<RepairReport> = None;
    let mut finest_repair = RepairReport::default();
    let mut repair_level = |x: &mut [f64], finest: bool, rng: &mut R, observer: &mut B| {
        levels += 1;
        if x.len() / 2 < config.repair_from {
            return Ok(false);
        }
        let level = repair_in_passes_on(
            executor,
            domain,
            density,
            rule,
            &config.repair,
            centre,
            config.passes,
            rng,
            repair.reborrow(),
            x,
            observer,
        )?;
        match &mut total {
            Some(t) => t.then(&level),
            None => total = Some(level),
        }
        if finest {
            finest_repair = level;
        }
        Ok(level.accepted > 0)
    };
    let outcome = hierarchical_levels(
        executor,
        domain,
        density,
        rule,
        &config.hierarchy,
        rng,
        hierarchy,
        sites,
        observer,
        &mut repair_level,
        Some(backup),
    )?;
    let mut repair = total.unwrap_or_default();
    repair.undone = outcome.undone;
    finest_repair.undone = outcome.finest_undone as usize;
    Ok(LevelsReport {
        levels,
        repair,
        finest_repair,
        polish: outcome.report,
    })
}

/// Stage 3 of [`hybrid_cvt_on`]: MCM (`mcm_config`) on the free sites within `band · r` of ∂Ω
/// (the others fixed), written back into `sites`; `buffers` as for the repair, with region
/// buffers that fit the band. Returns the MCM report and the band's free-site count.
///
/// A band that holds at least half the sites frees them all: the few fixed ones left in the
/// middle only stop the chain from moving the whole pattern (at 250 sites in `unit`, 200
/// updates gained 0.34 % over the traditional run on the `8r` band and 0.43 % on all sites,
/// `gersho run --method hybrid --n 250 --border-band 16 --border-updates 200`, seeds 1–4).
///
/// # Errors
/// [`Error::InvalidParameter`] on a periodic domain, for bad MCM settings or different
/// history lengths of its two stages; short buffers; an evaluation error of the start.
#[allow(clippy::too_many_arguments)]
pub fn border_mcm_on<D, E, R, B>(
    executor: &E,
    domain: &Domain<'_>,
    density: D,
    rule: &QuadratureRule,
    band: f64,
    mcm_config: &McmConfig,
    rng: &mut R,
    buffers: RepairBuffers<'_>,
    mcm_buffer: &mut [f64],
    sites: &mut [f64],
    observer: &mut B,
) -> Result<(McmReport, usize), Error>
where
    D: Density + Copy,
    E: Executor,
    R: Rng + ?Sized,
    B: Observer,
{
    let n = sites.len() / 2;
    let RepairBuffers {
        workspaces: [(f, u), _],
        grad,
        region:
            RegionBuffers {
                marks,
                index,
                workspace_f64,
                workspace_u32,
                scratch,
            },
        ..
    } = buffers;
    if grad.len() < 2 * n {
        return Err(Error::BufferTooSmall {
            needed: 2 * n,
            got: grad.len(),
        });
    }
    // The neighbour graph of the sites as they stand.
    let mut graph = Workspace::new(f, u);
    evaluate_on(
        executor,
        domain,
        &density,
        rule,
        sites,
        &mut graph,
        &mut grad[..2 * n],
    )?;
    let r = 0.5 * RegionRadii::spacing(domain.area(), n);
    let mut counts = select_band(domain, sites, &graph, band * r, marks, index)?;
    if 2 * counts.free >= n {
        // Every site lies within twice the extent of ∂Ω.
        counts = select_band(domain, sites, &graph, 2.0 * domain.extent(), marks, index)?;
    }
    let memory = mcm_config.intermediate.memory;
    if mcm_config.polish.memory != memory {
        return Err(Error::InvalidParameter {
            name: "border MCM history lengths (intermediate and polish must match)",
        });
    }
    let mut band = PreparedRegion::new(
        domain,
        density,
        rule,
        sites,
        index,
        counts,
        memory,
        workspace_f64,
        workspace_u32,
        scratch,
    )?
    .with_executor(executor);
    let (objective, x, history) = band.parts();
    let dim = x.len();
    let mut search = LbfgsMemory::new(history, dim, memory)?;
    let mut state = McmMemory::new(mcm_buffer, dim)?;
    let report = mcm(
        objective,
        x,
        mcm_config,
        rng,
        &mut search,
        &mut state,
        observer,
    )?;
    band.write_back(index, sites);
    Ok((report, counts.free))
}
