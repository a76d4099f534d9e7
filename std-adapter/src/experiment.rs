//! Presets that reproduce the papers' tables (`gersho experiment …`).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::global::{global_sites, GlobalSettings};
use crate::local::{minimize_sites, LocalMethod, Tolerances};
use crate::problem::{density_sites, random_sites, DensityKind, DomainSpec};
use crate::progress::{Measure, Progress, Watch};

/// One row of Lu 2012 Table 3 (SPEC §3): the problem and Lu's local-minimiser figures.
#[derive(Debug, Clone)]
pub struct LuRow {
    /// Sites.
    pub n: usize,
    /// Domain name.
    pub domain: &'static str,
    /// Density.
    pub density: DensityKind,
    /// Lu's mean local-minimum energy (F_local).
    pub f_local: f64,
    /// Lu's mean time of one local minimisation, seconds (2012, one core).
    pub t_local: f64,
    /// Lu's perturbation magnitude h.
    pub h: f64,
    /// Lu's mean MCM energy, K = 200, every update fully minimised (F_MCM200).
    pub f_mcm: f64,
    /// Its time, seconds.
    pub t_mcm: f64,
    /// Lu's mean MCM energy, K = 200, updates stopped at ‖∇F‖/‖X‖ ≤ 1e-7 (F_MCM200Fast).
    pub f_fast: f64,
    /// Its time, seconds.
    pub t_fast: f64,
}

/// The seven rows of Lu Table 3 (SPEC §3).
pub const LU_TABLE3: [LuRow; 7] = [
    LuRow {
        n: 100,
        domain: "sq1",
        density: DensityKind::Uniform,
        f_local: 2.6282e-2,
        t_local: 0.20,
        h: 0.8,
        f_mcm: 2.6178e-02,
        t_mcm: 33.27,
        f_fast: 2.6180e-02,
        t_fast: 19.27,
    },
    LuRow {
        n: 500,
        domain: "sq1",
        density: DensityKind::Uniform,
        f_local: 5.2076e-3,
        t_local: 1.14,
        h: 0.8,
        f_mcm: 5.1773e-03,
        t_mcm: 180.81,
        f_fast: 5.1777e-03,
        t_fast: 76.48,
    },
    LuRow {
        n: 2000,
        domain: "oct",
        density: DensityKind::Uniform,
        f_local: 1.0365e-2,
        t_local: 5.10,
        h: 0.8,
        f_mcm: 1.0321e-02,
        t_mcm: 781.58,
        f_fast: 1.0322e-02,
        t_fast: 202.79,
    },
    LuRow {
        n: 444,
        domain: "sq2",
        density: DensityKind::Rho1,
        f_local: 4.0242e-4,
        t_local: 5.95,
        h: 1.2,
        f_mcm: 3.3833e-04,
        t_mcm: 1123.42,
        f_fast: 3.3843e-04,
        t_fast: 280.86,
    },
    LuRow {
        n: 2000,
        domain: "hex",
        density: DensityKind::Rho1,
        f_local: 1.4536e-4,
        t_local: 63.29,
        h: 1.2,
        f_mcm: 1.2113e-04,
        t_mcm: 9198.97,
        f_fast: 1.2147e-04,
        t_fast: 380.06,
    },
    LuRow {
        n: 256,
        domain: "sq1",
        density: DensityKind::Rho2,
        f_local: 2.4242e-4,
        t_local: 1.14,
        h: 0.6,
        f_mcm: 2.4160e-04,
        t_mcm: 133.86,
        f_fast: 2.4162e-04,
        t_fast: 104.01,
    },
    LuRow {
        n: 1024,
        domain: "sq1",
        density: DensityKind::Rho2,
        f_local: 6.1509e-5,
        t_local: 8.89,
        h: 0.6,
        f_mcm: 6.1319e-05,
        t_mcm: 939.59,
        f_fast: 6.1361e-05,
        t_fast: 139.25,
    },
];

/// How random starts are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Uniform in the domain.
    Uniform,
    /// Sampled by the density (uniform for ρ ≡ 1).
    Density,
}

/// One local minimisation of an experiment.
#[derive(Debug, Clone)]
pub struct LocalRun {
    /// Seed of the start.
    pub seed: u64,
    /// Final energy.
    pub energy: f64,
    /// Final ‖∇F‖/‖X‖.
    pub grad_rel: f64,
    /// Final ε.
    pub eps: f64,
    /// Iterations.
    pub iterations: usize,
    /// Termination name.
    pub termination: &'static str,
    /// Wall time, seconds.
    pub wall_s: f64,
}

/// Applies `f` to every item on `threads` worker threads, taking items in order from a shared
/// counter; the results come back in item order, so they do not depend on the thread count.
///
/// # Errors
/// The first error of `f` (in item order), or a message if a worker panicked.
pub fn parallel_map<T: Sync, U: Send>(
    items: &[T],
    threads: usize,
    f: impl Fn(&T) -> Result<U, String> + Sync,
) -> Result<Vec<U>, String> {
    parallel_runs(items, threads, None, |item| f(item).map(Some))?
        .into_iter()
        // Without a stop flag every item runs, and `f` never cuts one short.
        .map(|r| r.ok_or_else(|| "a run was cut short".to_string()))
        .collect()
}

/// [`parallel_map`] that can be stopped: once `stop` is set no worker takes another item, and
/// `f` returns `None` for a run it cut short (its observer saw the flag). The result has one
/// entry per item, in item order: `None` for the items cut short or never started.
///
/// # Errors
/// The first error of `f` (in item order), or a message if a worker panicked.
pub fn parallel_runs<T: Sync, U: Send>(
    items: &[T],
    threads: usize,
    stop: Option<&AtomicBool>,
    f: impl Fn(&T) -> Result<Option<U>, String> + Sync,
) -> Result<Vec<Option<U>>, String> {
    use std::sync::atomic::AtomicUsize;
    use std::sync::Mutex;
    let next = AtomicUsize::new(0);
    // An item's outcome once its worker has run it.
    type Slot<U> = Option<Result<Option<U>, String>>;
    let slots: Mutex<Vec<Slot<U>>> = Mutex::new((0..items.len()).map(|_| None).collect());
    let stopped = || stop.is_some_and(|s| s.load(Ordering::Relaxed));
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, items.len().max(1)) {
            scope.spawn(|| loop {
                if stopped() {
                    break;
                }
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(item) = items.get(i) else { break };
                let r = f(item);
                if let Ok(mut slots) = slots.lock() {
                    slots[i] = Some(r);
                }
            });
        }
    });
    let slots = slots.into_inner().map_err(|_| "a worker panicked")?;
    // An empty slot is an item never started after a stop, or one whose worker panicked.
    let stopped = stopped();
    slots
        .into_iter()
        .map(|r| match r {
            Some(r) => r,
            None if stopped => Ok(None),
            None => Err("a worker panicked".into()),
        })
        .collect()
}

/// Runs `runs` local minimisations of `row` (seeds `1..=runs`) to Lu's polish
/// ‖∇F‖/‖X‖ ≤ 1e-12, on `threads` threads (each run is independent and seeded by its index,
/// so the results do not depend on the thread count). Once `stop` is set (Ctrl-C) the runs in
/// flight stop at their next iteration and no other starts: the result holds the runs
/// finished before, in seed order.
///
/// # Errors
/// A message if the domain cannot be built or a run fails.
pub fn lu_local_row(
    row: &LuRow,
    runs: usize,
    start: Start,
    threads: usize,
    progress: &Progress,
    stop: Option<&AtomicBool>,
) -> Result<Vec<LocalRun>, String> {
    let spec = DomainSpec::parse(row.domain).map_err(|e| e.to_string())?;
    let seeds: Vec<u64> = (1..=runs as u64).collect();
    progress.begin(&format!("{} sites, {}", row.n, row.domain), runs as u64);
    let result = parallel_runs(&seeds, threads, stop, |&seed| {
        let domain = spec.domain();
        let mut sites = start_sites(&domain, row.density.clone(), row.n, seed, start);
        let tol = Tolerances {
            eps: 0.0,
            grad_rel: 1e-12,
            max_iterations: 100_000,
        };
        let t = Instant::now();
        let mut watch = Watch::stop_only(stop);
        let out = minimize_sites(
            &domain,
            row.density.clone(),
            LocalMethod::Lbfgs,
            tol,
            &mut sites,
            &mut watch,
        )
        .map_err(|e| format!("{} n={} seed {seed}: {e}", row.domain, row.n))?;
        if watch.stopped() {
            return Ok(None);
        }
        let run = LocalRun {
            seed,
            energy: out.evaluation.energy,
            grad_rel: out.evaluation.grad_rel,
            eps: out.evaluation.eps,
            iterations: out.report.iterations,
            termination: out.report.termination.name(),
            wall_s: t.elapsed().as_secs_f64(),
        };
        progress.advance(1);
        Ok(Some(run))
    });
    progress.clear();
    Ok(result?.into_iter().flatten().collect())
}

/// A random start of `n` sites from `seed`.
pub fn start_sites(
    domain: &gersho_core::Domain<'_>,
    density: DensityKind,
    n: usize,
    seed: u64,
    start: Start,
) -> Vec<f64> {
    match start {
        Start::Uniform => random_sites(domain, n, seed),
        Start::Density => density_sites(domain, density, n, seed),
    }
}

/// One global run of an experiment.
#[derive(Debug, Clone)]
pub struct GlobalRun {
    /// Seed of the start and of the method's stream.
    pub seed: u64,
    /// Energy of the start's local minimiser.
    pub start_energy: f64,
    /// Final (polished) energy, evaluated afresh with the default quadrature rule.
    pub energy: f64,
    /// With a chosen quadrature rule ([`GlobalSettings::quadrature`]): the final energy in
    /// that rule (the run's own arithmetic, as its start energy is).
    pub rule_energy: Option<f64>,
    /// Final ‖∇F‖/‖X‖.
    pub grad_rel: f64,
    /// Accepted proposals.
    pub accepted: usize,
    /// Updates that proposed a relocation ([`gersho_core::McmConfig::relocation`]).
    pub relocations: usize,
    /// Update that found the best.
    pub best_update: usize,
    /// Initial temperature.
    pub initial_temperature: f64,
    /// Objective evaluations.
    pub evaluations: usize,
    /// Wall time, seconds.
    pub wall_s: f64,
    /// Topology and quality at the end.
    pub quality: gersho_core::Quality,
    /// The best energy after each update.
    pub best_trace: Vec<f64>,
    /// The final sites.
    pub sites: Vec<f64>,
}

impl GlobalRun {
    /// The run as JSON (with its sites, so that any energy can be re-checked).
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "seed": self.seed,
            "start_energy": self.start_energy,
            "energy": self.energy,
            "energy_in_rule": self.rule_energy,
            "grad_rel": self.grad_rel,
            "accepted": self.accepted,
            "relocations": self.relocations,
            "best_update": self.best_update,
            "initial_temperature": self.initial_temperature,
            "evaluations": self.evaluations,
            "wall_s": self.wall_s,
            "quality": crate::output::quality_json(&self.quality),
            "best_trace": self.best_trace,
            "sites": self.sites,
        })
    }
}

/// Where the runs of a global experiment start.
#[derive(Debug, Clone, Copy)]
pub enum GlobalStart<'a> {
    /// A random start per seed (minimised first).
    Random(Start),
    /// The same sites for every seed (Lu Fig. 11: one local minimiser).
    Given(&'a [f64]),
}

/// Runs a global method once per seed on `threads` threads; each run's start and stream are
/// set by its seed alone, so the results do not depend on the thread count. `progress`
/// counts the updates of all runs. Once `stop` is set (Ctrl-C) the runs in flight stop at
/// their next iteration or update and no other starts: the result holds the runs finished
/// before, in seed order.
///
/// # Errors
/// A message naming the failed run.
#[allow(clippy::too_many_arguments)]
pub fn global_runs(
    domain: &str,
    density: DensityKind,
    n: usize,
    settings: &GlobalSettings,
    start: GlobalStart<'_>,
    seeds: &[u64],
    threads: usize,
    progress: &Progress,
    stop: Option<&AtomicBool>,
) -> Result<Vec<GlobalRun>, String> {
    let spec = DomainSpec::parse(domain).map_err(|e| e.to_string())?;
    progress.begin(
        &format!("{} sites, {domain}, {} runs", n, seeds.len()),
        (seeds.len() * settings.config.updates) as u64,
    );
    let result = parallel_runs(seeds, threads, stop, |&seed| {
        let domain_ref = spec.domain();
        let mut sites = match start {
            GlobalStart::Random(s) => start_sites(&domain_ref, density.clone(), n, seed, s),
            GlobalStart::Given(x) => x.to_vec(),
        };
        let mut run_settings = settings.clone();
        run_settings.seed = seed;
        let t = Instant::now();
        let mut watch = Watch::new(progress, stop, Measure::Shared);
        let out = global_sites(
            &domain_ref,
            density.clone(),
            &run_settings,
            &mut sites,
            &mut watch,
        )
        .map_err(|e| format!("{domain} n={n} seed {seed}: {e}"))?;
        // A run stopped early still returns its best so far, polished: not a finished run.
        if watch.stopped() {
            return Ok(None);
        }
        Ok(Some(GlobalRun {
            seed,
            start_energy: out.report.start_energy,
            energy: out.evaluation.energy,
            rule_energy: run_settings.quadrature.map(|_| out.report.polish.energy),
            grad_rel: out.evaluation.grad_rel,
            accepted: out.report.accepted,
            relocations: out.report.relocations,
            best_update: out.report.best_update,
            initial_temperature: out.report.initial_temperature,
            evaluations: out.report.evaluations,
            wall_s: t.elapsed().as_secs_f64(),
            quality: out.quality,
            best_trace: out.trace.iter().map(|r| r.best).collect(),
            sites,
        }))
    });
    progress.clear();
    Ok(result?.into_iter().flatten().collect())
}

/// Mean, best and mean wall time of a set of runs (NaN for none: Ctrl-C before the first
/// run ended). The energies are in the runs' own quadrature rule if one was chosen
/// ([`GlobalRun::rule_energy`]).
pub fn summary(runs: &[GlobalRun]) -> (f64, f64, f64) {
    let (mean, best) = energy_summary(runs, |r| r.rule_energy.unwrap_or(r.energy));
    if runs.is_empty() {
        return (mean, best, f64::NAN);
    }
    let t = runs.iter().map(|r| r.wall_s).sum::<f64>() / runs.len() as f64;
    (mean, best, t)
}

/// Mean and best of `energy` over a set of runs (NaN for none).
pub fn energy_summary(runs: &[GlobalRun], energy: impl Fn(&GlobalRun) -> f64) -> (f64, f64) {
    if runs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mean = runs.iter().map(&energy).sum::<f64>() / runs.len() as f64;
    let best = runs.iter().map(&energy).fold(f64::INFINITY, f64::min);
    (mean, best)
}

/// One example of Lu Table 2 (K sweep) and Figs. 11–13 (methods compared), SPEC §3.
#[derive(Debug, Clone)]
pub struct LuCase {
    /// Short name used on the command line.
    pub name: &'static str,
    /// Sites.
    pub n: usize,
    /// Domain name.
    pub domain: &'static str,
    /// Density.
    pub density: DensityKind,
    /// Lu's h.
    pub h: f64,
    /// Lu Table 2: mean energy at K = 100, 200, 1000, 3000 (0 where the case is not in it).
    pub table2: [f64; 4],
    /// Lu Figs. 11–13: mean energy of multistart, descent, MCM at K = 200.
    pub methods: [f64; 3],
    /// Lu's figure number for the methods comparison.
    pub figure: u32,
}

/// The K values of Lu Table 2.
pub const LU_TABLE2_K: [usize; 4] = [100, 200, 1000, 3000];

/// Lu's cases of Table 2 and Figs. 11–13.
pub const LU_CASES: [LuCase; 4] = [
    LuCase {
        name: "sq1",
        n: 100,
        domain: "sq1",
        density: DensityKind::Uniform,
        h: 0.8,
        table2: [2.6182e-2, 2.6178e-2, 2.6172e-2, 2.6171e-2],
        methods: [0.0; 3],
        figure: 0,
    },
    LuCase {
        name: "oct",
        n: 2000,
        domain: "oct",
        density: DensityKind::Uniform,
        h: 0.8,
        table2: [0.0; 4],
        methods: [1.0348e-2, 1.0322e-2, 1.0320e-2],
        figure: 11,
    },
    LuCase {
        name: "sq2rho1",
        n: 444,
        domain: "sq2",
        density: DensityKind::Rho1,
        h: 1.2,
        table2: [3.3850e-4, 3.3833e-4, 3.3811e-4, 3.3804e-4],
        methods: [3.7168e-4, 3.3845e-4, 3.3833e-4],
        figure: 12,
    },
    LuCase {
        name: "sq1rho2",
        n: 256,
        domain: "sq1",
        density: DensityKind::Rho2,
        h: 0.6,
        table2: [2.4169e-4, 2.4160e-4, 2.4151e-4, 2.4145e-4],
        methods: [2.4190e-4, 2.4166e-4, 2.4160e-4],
        figure: 13,
    },
];

/// Ye 2019 Table 1's site counts.
pub const YE_TABLE1_SIZES: [usize; 8] = [100, 250, 500, 1000, 2000, 4000, 8000, 16000];

/// Ye 2019 Table 1 (SPEC §4): `n` and the energies of the traditional, MCM (K = 200),
/// hierarchical and hybrid columns, at Ye's scale (≈ 12× ours: compare ratios).
pub const YE_TABLE1: [(usize, [f64; 4]); 8] = [
    (100, [0.019782, 0.019660, 0.019683, 0.019674]),
    (250, [0.007830, 0.007799, 0.007824, 0.007808]),
    (500, [0.003901, 0.003886, 0.003897, 0.003891]),
    (1000, [0.0019472, 0.0019389, 0.0019443, 0.0019405]),
    (2000, [0.0009723, 0.0009677, 0.0009707, 0.0009680]),
    (4000, [0.0004858, 0.0004835, 0.0004845, 0.0004832]),
    (8000, [0.00024270, 0.00024157, 0.00024201, 0.00024134]),
    (16000, [0.00012134, 0.00012075, 0.00012091, 0.00012059]),
];

/// Ye 2019 Table 2's seconds where SPEC gives them, same columns as [`YE_TABLE1`].
pub const YE_TABLE2: [(usize, [f64; 4]); 3] = [
    (100, [0.205, 24.9, 0.261, 1.74]),
    (1000, [1.230, 178.1, 2.045, 15.84]),
    (16000, [9.475, 1913.8, 15.893, 761.0]),
];

/// The methods of Ye's Tables 1–2, in their column order.
pub const YE_METHODS: [&str; 4] = ["traditional", "mcm", "hierarchical", "hybrid"];

/// Settings of `gersho experiment ye-table1`.
#[derive(Debug, Clone)]
pub struct YeTable1 {
    /// Site counts.
    pub sizes: Vec<usize>,
    /// Seeds 1..=runs per size.
    pub runs: usize,
    /// MCM updates.
    pub mcm_k: usize,
    /// The MCM column only up to this many sites (0: none).
    pub mcm_up_to: usize,
    /// The hybrid's border MCM updates (`None`: [`gersho_core::border_updates_for`] n).
    pub border_updates: Option<usize>,
    /// Threads (0: every core).
    pub threads: usize,
}

/// One method's run of `ye-table1`.
#[derive(Debug, Clone)]
pub struct YeRun {
    /// One of [`YE_METHODS`].
    pub method: &'static str,
    /// Sites.
    pub n: usize,
    /// Seed.
    pub seed: u64,
    /// Energy.
    pub energy: f64,
    /// Interior sites of valence ≠ 6.
    pub defects: usize,
    /// Wall time, seconds.
    pub wall_s: f64,
    /// The sites.
    pub sites: Vec<f64>,
}

/// The runs of `ye-table1` for `n` sites on `unit` from `seed`: traditional (uniform random
/// start of the seed, L-BFGS to ε ≤ 1e-4), MCM from that local minimiser (Lu's settings,
/// `mcm_k` updates minimised to ε ≤ 1e-5 and the best to 1e-6; only if `n ≤ mcm_up_to`),
/// hierarchical and hybrid (their own starts from the seed, to ε ≤ 1e-6). Once `stop` is set
/// (Ctrl-C) the method running stops at its next event and no other starts: the result holds
/// the methods finished before, in this order.
///
/// # Errors
/// The core's errors.
pub fn ye_runs(
    settings: &YeTable1,
    threads: &std::sync::Arc<crate::Threads>,
    n: usize,
    seed: u64,
    stop: Option<&AtomicBool>,
) -> Result<Vec<YeRun>, gersho_core::Error> {
    let domain = gersho_core::Domain::unit();
    let fine = Tolerances {
        eps: 1e-6,
        ..Default::default()
    };
    let mut runs = Vec::new();
    let mut record = |method, sites: Vec<f64>, e: f64, q: &gersho_core::Quality, wall_s| {
        runs.push(YeRun {
            method,
            n,
            seed,
            energy: e,
            defects: q.irregular(),
            wall_s,
            sites,
        })
    };
    let mut sites = random_sites(&domain, n, seed);
    let mut watch = Watch::stop_only(stop);
    let trad = crate::local::minimize_sites_on(
        threads,
        &domain,
        DensityKind::Uniform,
        LocalMethod::Lbfgs,
        crate::local::HYBRID_SWITCH_EPS,
        Tolerances {
            eps: 1e-4,
            ..Default::default()
        },
        &mut sites,
        &mut watch,
    )?;
    if watch.stopped() {
        return Ok(runs);
    }
    let t = trad.wall_s;
    record(
        "traditional",
        sites.clone(),
        trad.evaluation.energy,
        &trad.quality,
        t,
    );
    if n <= settings.mcm_up_to && settings.mcm_k > 0 {
        let mut s = GlobalSettings::lu(crate::GlobalMethod::Mcm, DensityKind::Uniform, seed);
        s.threads = std::sync::Arc::clone(threads);
        s.config.updates = settings.mcm_k;
        crate::global::set_tolerances(&mut s.config, (1e-5, 0.0), (1e-6, 0.0));
        let out = global_sites(&domain, DensityKind::Uniform, &s, &mut sites, &mut watch)?;
        if watch.stopped() {
            return Ok(runs);
        }
        // The MCM starts from the traditional minimiser: its time includes that one's.
        let w = t + out.wall_s;
        record("mcm", sites, out.evaluation.energy, &out.quality, w);
    }
    let (built, hier) = crate::local::multilevel_sites_on(
        threads,
        &domain,
        DensityKind::Uniform,
        n,
        seed,
        fine,
        &mut watch,
    )?;
    if watch.stopped() {
        return Ok(runs);
    }
    let (e, w) = (hier.evaluation.energy, hier.wall_s);
    record("hierarchical", built, e, &hier.quality, w);
    let mut config = gersho_core::HybridCvtConfig::for_sites(n);
    if let Some(k) = settings.border_updates {
        config.border.updates = k;
    }
    let (built, hybrid) = crate::hybrid::hybrid_sites_on(
        threads,
        &domain,
        DensityKind::Uniform,
        n,
        seed,
        fine,
        &config,
        &mut watch,
    )?;
    if watch.stopped() {
        return Ok(runs);
    }
    let (e, w) = (hybrid.local.evaluation.energy, hybrid.wall_s);
    record("hybrid", built, e, &hybrid.local.quality, w);
    Ok(runs)
}
