//! Ye 2019's hybrid CVT ([`gersho_core::hybrid_cvt`]) on owned buffers, with the wall time of
//! each stage (Ye's time share `β` of the border MCM is reported, not imposed: a seeded run
//! must not depend on the machine's speed).

use std::sync::Arc;
use std::time::Instant;

use gersho_core::hierarchy::HierarchyBuffers;
use gersho_core::{
    border_mcm_on, hybrid_levels_on, CvtObjective, Density, Domain, Error, HybridCvtConfig,
    LbfgsMemory, LevelsReport, McmMemory, McmReport, Observer, QuadratureRule, Workspace,
};
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::local::{minimize_sites_on, LocalMethod, LocalOutcome, Tolerances};
use crate::problem::{DensityKind, WithDensity};
use crate::repair::{priority_centre, RepairStorage};
use crate::threads::Threads;

/// What [`hybrid_sites_on`] did.
#[derive(Debug, Clone, Copy)]
pub struct HybridOutcome {
    /// The levels and their repair.
    pub levels: LevelsReport,
    /// The MCM on the border band (`None` on a periodic domain or with no update asked).
    pub border: Option<McmReport>,
    /// Free sites of the border band.
    pub band_sites: usize,
    /// The final L-BFGS of all sites to the run's tolerances, and the quality of the result.
    pub local: LocalOutcome,
    /// Wall time of the levels with their repair, seconds.
    pub levels_s: f64,
    /// Wall time of the border MCM, seconds (its share of the total is Ye's `β`).
    pub border_s: f64,
    /// Wall time of the whole run, seconds.
    pub wall_s: f64,
}

impl HybridOutcome {
    /// The border MCM's share of the wall time (Ye's `β`).
    pub fn border_share(&self) -> f64 {
        if self.wall_s > 0.0 {
            self.border_s / self.wall_s
        } else {
            0.0
        }
    }
}

/// Builds a CVT of `n` sites by Ye's hybrid method: the levels from
/// `Xoshiro256PlusPlus::seed_from_u64(seed)` (the same stream, so the same coarsest start, as
/// the multilevel method), repaired around the priority centre — the centre of the domain's
/// box, or on a periodic domain a point drawn from a copy of that stream after one `jump()` —
/// then MCM on the border band from the same stream, then L-BFGS on all sites to
/// `tolerances`. `config`'s finest-level tolerances are replaced by `tolerances`.
///
/// It all runs on one of `threads`' pool ([`Threads::install`]), so the observer must be
/// `Send`.
///
/// # Errors
/// The core's [`Error`].
#[allow(clippy::too_many_arguments)]
pub fn hybrid_sites_on<B: Observer + Send>(
    threads: &Arc<Threads>,
    domain: &Domain<'_>,
    density: DensityKind,
    n: usize,
    seed: u64,
    tolerances: Tolerances,
    config: &HybridCvtConfig,
    observer: &mut B,
) -> Result<(Vec<f64>, HybridOutcome), Error> {
    let work = Hybrid {
        threads,
        domain,
        kind: &density,
        n,
        seed,
        tol: tolerances,
        config,
        observer,
    };
    threads.install(|| density.with_density(domain, work))
}

/// A hybrid CVT waiting for its density ([`WithDensity`]).
struct Hybrid<'a, 'd, B> {
    threads: &'a Arc<Threads>,
    domain: &'a Domain<'d>,
    kind: &'a DensityKind,
    n: usize,
    seed: u64,
    tol: Tolerances,
    config: &'a HybridCvtConfig,
    observer: &'a mut B,
}

impl<B: Observer + Send> WithDensity for Hybrid<'_, '_, B> {
    type Output = Result<(Vec<f64>, HybridOutcome), Error>;

    fn run<D: Density + Copy>(self, density: D) -> Self::Output {
        let s = self;
        hybrid(
            s.threads, s.domain, density, s.kind, s.n, s.seed, s.tol, s.config, s.observer,
        )
    }
}

#[allow(clippy::too_many_arguments)]
fn hybrid<D: Density + Copy, B: Observer + Send>(
    threads: &Arc<Threads>,
    domain: &Domain<'_>,
    density: D,
    kind: &DensityKind,
    n: usize,
    seed: u64,
    tol: Tolerances,
    config: &HybridCvtConfig,
    observer: &mut B,
) -> Result<(Vec<f64>, HybridOutcome), Error> {
    if n == 0 {
        return Err(Error::NoSites);
    }
    let mut config = *config;
    tol.apply_to(&mut config.hierarchy.finest);
    let m = config.hierarchy.finest.memory;
    let mut f = vec![0.0; Workspace::f64_len(n)];
    let mut u = vec![0; Workspace::u32_len(n)];
    let mut scratch = vec![0.0; CvtObjective::<D>::scratch_len(n)];
    let mut lbfgs = vec![0.0; LbfgsMemory::f64_len(2 * n, m)];
    // The border band's region can hold any share of the sites at small n.
    let capacity = n.max(1);
    let mut repair = RepairStorage::with_capacity(n, m, capacity);
    let mut mcm = vec![0.0; McmMemory::f64_len(2 * capacity)];
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut other = rng.clone();
    other.jump();
    let centre = priority_centre(domain, &mut other);
    let rule = QuadratureRule::default();
    let mut sites = vec![0.0; 2 * n];
    let mut backup = vec![0.0; 2 * n];
    let start = Instant::now();
    let levels = hybrid_levels_on(
        &**threads,
        domain,
        density,
        &rule,
        &config,
        centre,
        &mut rng,
        HierarchyBuffers {
            workspace_f64: &mut f,
            workspace_u32: &mut u,
            scratch: &mut scratch,
            lbfgs: &mut lbfgs,
        },
        repair.buffers(),
        &mut backup,
        &mut sites,
        observer,
    )?;
    let levels_s = start.elapsed().as_secs_f64();
    let (mut border, mut band_sites) = (None, 0);
    if domain.period().is_none() && config.border.updates > 0 {
        let (report, free) = border_mcm_on(
            &**threads,
            domain,
            density,
            &rule,
            config.border_band,
            &config.border,
            &mut rng,
            repair.buffers(),
            &mut mcm,
            &mut sites,
            observer,
        )?;
        border = Some(report);
        band_sites = free;
    }
    let border_s = start.elapsed().as_secs_f64() - levels_s;
    let local = minimize_sites_on(
        threads,
        domain,
        kind.clone(),
        LocalMethod::Lbfgs,
        crate::local::HYBRID_SWITCH_EPS,
        tol,
        &mut sites,
        observer,
    )?;
    Ok((
        sites,
        HybridOutcome {
            levels,
            border,
            band_sites,
            local,
            levels_s,
            border_s,
            wall_s: start.elapsed().as_secs_f64(),
        },
    ))
}

/// The fields `report.json` gains for a hybrid run: every stage's figures and wall time.
pub fn report_fields(outcome: &HybridOutcome) -> serde_json::Map<String, serde_json::Value> {
    let repair = |r: &gersho_core::RepairReport| {
        serde_json::json!({
            "steps": r.steps, "tries": r.tries, "accepted": r.accepted, "hard": r.hard,
            "defects_before": r.defects_before, "defects_after": r.defects_after,
            "energy_before": r.energy_before, "energy_after": r.energy_after,
            "undone": r.undone,
        })
    };
    let levels = &outcome.levels;
    let border = outcome.border.map(|b| {
        serde_json::json!({
            "updates": b.updates, "accepted": b.accepted, "best_update": b.best_update,
            "start_energy": b.start_energy, "best_energy": b.best_energy,
            "initial_temperature": b.initial_temperature, "failed_proposals": b.failed,
            "iterations": b.iterations, "evaluations": b.evaluations,
            "band_sites": outcome.band_sites,
        })
    });
    let fields = [
        ("levels", serde_json::json!(levels.levels)),
        ("repair", repair(&levels.repair)),
        ("finest_repair", repair(&levels.finest_repair)),
        ("border_mcm", serde_json::json!(border)),
        ("levels_s", serde_json::json!(outcome.levels_s)),
        ("border_s", serde_json::json!(outcome.border_s)),
        ("polish_s", serde_json::json!(outcome.local.wall_s)),
        ("border_share", serde_json::json!(outcome.border_share())),
    ];
    fields
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
}
