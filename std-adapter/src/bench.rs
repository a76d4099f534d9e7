//! Benchmarks that print machine-readable JSON lines (`gersho bench …`).

use std::sync::Arc;
use std::time::Instant;

use gersho_core::Domain;

use crate::problem::{random_sites, DensityKind, Evaluator};
use crate::threads::Threads;

/// One `bench eval` measurement.
#[derive(Debug, Clone)]
pub struct EvalBench {
    /// Sites.
    pub n: usize,
    /// Threads used.
    pub threads: usize,
    /// Density.
    pub density: DensityKind,
    /// Median wall time of one full energy + gradient evaluation, seconds.
    pub median_s: f64,
    /// Repetitions timed.
    pub reps: usize,
    /// The energy (to show the work was done).
    pub energy: f64,
}

impl EvalBench {
    /// Nanoseconds per cell.
    pub fn ns_per_cell(&self) -> f64 {
        self.median_s * 1e9 / self.n as f64
    }

    /// The JSON line; with `baseline` (the same size on other threads, measured in the same
    /// run) also the speed-up over it.
    pub fn json(&self, baseline: Option<&EvalBench>) -> String {
        let mut line = serde_json::json!({
            "bench": "eval",
            "n": self.n,
            "threads": self.threads,
            "density": self.density.name(),
            "ns_per_cell": self.ns_per_cell(),
            "median_s": self.median_s,
            "reps": self.reps,
            "energy": self.energy,
        });
        if let Some(b) = baseline {
            line["speedup"] = (b.median_s / self.median_s).into();
            line["speedup_over_threads"] = b.threads.into();
        }
        line.to_string()
    }
}

/// Median of a non-empty list.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// Times full evaluations of `n` uniform random sites in `unit` (seed 1) on each pool of
/// `pools`: one warm-up each, then rounds of one evaluation per pool in turn (so that a load
/// change on a shared machine hits every pool alike), at least `min_reps` rounds and about one
/// second in all. Every pool must give the same energy bits.
///
/// # Errors
/// An evaluation error, or energies that differ between pools (reported as
/// [`BenchError::Mismatch`]).
pub fn bench_eval(
    n: usize,
    density: DensityKind,
    min_reps: usize,
    pools: &[Arc<Threads>],
) -> Result<Vec<EvalBench>, BenchError> {
    let domain = Domain::unit();
    let sites = random_sites(&domain, n, 1);
    let mut evaluators: Vec<Evaluator> = pools
        .iter()
        .map(|p| Evaluator::new(n).with_threads(Arc::clone(p)))
        .collect();
    let mut energies = Vec::new();
    for ev in &mut evaluators {
        energies.push(ev.evaluate(&domain, density.clone(), &sites)?.energy);
    }
    let mut times = vec![Vec::new(); pools.len()];
    let start = Instant::now();
    while times[0].len() < min_reps
        || (start.elapsed().as_secs_f64() < pools.len() as f64 && times[0].len() < 1000)
    {
        for (k, ev) in evaluators.iter_mut().enumerate() {
            let t = Instant::now();
            let e = ev.evaluate(&domain, density.clone(), &sites)?;
            times[k].push(t.elapsed().as_secs_f64());
            if e.energy.to_bits() != energies[0].to_bits() {
                return Err(BenchError::Mismatch {
                    n,
                    threads: pools[k].count(),
                    energy: e.energy,
                    expected: energies[0],
                });
            }
        }
    }
    Ok(pools
        .iter()
        .zip(times)
        .map(|(p, t)| EvalBench {
            n,
            threads: p.count(),
            density: density.clone(),
            median_s: median(t.clone()),
            reps: t.len(),
            energy: energies[0],
        })
        .collect())
}

/// Why a benchmark stopped.
#[derive(Debug)]
pub enum BenchError {
    /// An evaluation failed.
    Eval(gersho_core::Error),
    /// Two thread counts gave different energies (a determinism bug).
    Mismatch {
        /// Sites.
        n: usize,
        /// The thread count that differed.
        threads: usize,
        /// Its energy.
        energy: f64,
        /// The first pool's energy.
        expected: f64,
    },
}

impl From<gersho_core::Error> for BenchError {
    fn from(e: gersho_core::Error) -> Self {
        BenchError::Eval(e)
    }
}

impl std::fmt::Display for BenchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BenchError::Eval(e) => write!(f, "{e}"),
            BenchError::Mismatch {
                n,
                threads,
                energy,
                expected,
            } => write!(
                f,
                "n = {n}: {threads} threads gave energy {energy:e}, the first pool {expected:e}"
            ),
        }
    }
}

impl std::error::Error for BenchError {}

/// One `bench lbfgs` measurement: a local method from uniform random sites in `unit` (seed 1)
/// to a residual tolerance, checked by a fresh evaluation of the result.
#[derive(Debug, Clone)]
pub struct LocalBench {
    /// Method name.
    pub method: &'static str,
    /// Sites.
    pub n: usize,
    /// The ε tolerance asked for.
    pub tol: f64,
    /// Iterations.
    pub iterations: usize,
    /// Evaluations.
    pub evaluations: usize,
    /// Wall time, seconds.
    pub wall_s: f64,
    /// R of the result.
    pub ratio: f64,
    /// ε of the result, by a fresh evaluation.
    pub eps: f64,
    /// Termination name.
    pub termination: &'static str,
    /// The result's lowest curvature ([`gersho_core::lanczos`], not timed): negative where
    /// the method stopped on the slope of a saddle rather than at a minimum.
    pub min_curvature: f64,
}

impl LocalBench {
    /// The row of `method` for its outcome `out` at `sites`, with the curvature check of the
    /// result (outside the timing).
    fn of(
        method: &'static str,
        n: usize,
        tol: f64,
        out: &crate::local::LocalOutcome,
        sites: &[f64],
    ) -> Result<Self, gersho_core::Error> {
        let curvature = crate::problem::Evaluator::new(n).lowest_curvature(
            &Domain::unit(),
            DensityKind::Uniform,
            sites,
            &gersho_core::LanczosConfig::new(),
        )?;
        Ok(LocalBench {
            method,
            n,
            tol,
            iterations: out.report.iterations,
            evaluations: out.report.evaluations,
            wall_s: out.wall_s,
            ratio: out.evaluation.ratio(),
            eps: out.evaluation.eps,
            termination: out.report.termination.name(),
            min_curvature: curvature.value,
        })
    }

    /// The JSON line.
    pub fn json(&self) -> String {
        serde_json::json!({
            "bench": "local",
            "method": self.method,
            "n": self.n,
            "tol_eps": self.tol,
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "wall_s": self.wall_s,
            "ratio": self.ratio,
            "eps": self.eps,
            "termination": self.termination,
            "min_curvature": self.min_curvature,
            "threads": 1,
        })
        .to_string()
    }
}

/// Runs `method` (`None`: multilevel, coarse to fine from seed 1) on `n` uniform random sites
/// in `unit` (seed 1) to ε ≤ `tol`, at most `max_iterations` iterations.
///
/// # Errors
/// The core's error.
pub fn bench_local(
    method: Option<crate::local::LocalMethod>,
    n: usize,
    tol: f64,
    max_iterations: usize,
) -> Result<LocalBench, gersho_core::Error> {
    let domain = Domain::unit();
    let tol_s = crate::local::Tolerances {
        eps: tol,
        grad_rel: 0.0,
        max_iterations,
    };
    let (sites, out) = match method {
        Some(method) => {
            let mut sites = random_sites(&domain, n, 1);
            let out = crate::local::minimize_sites(
                &domain,
                DensityKind::Uniform,
                method,
                tol_s,
                &mut sites,
                &mut (),
            )?;
            (sites, out)
        }
        None => {
            crate::local::multilevel_sites(&domain, DensityKind::Uniform, n, 1, tol_s, &mut ())?
        }
    };
    LocalBench::of(
        method.map_or("multilevel", |m| m.name()),
        n,
        tol,
        &out,
        &sites,
    )
}

/// The multilevel method of [`bench_local`], then the escape from every direction of negative
/// curvature and L-BFGS again ([`crate::local::second_order_sites_on`]): the cost of a
/// minimum that the curvature check certifies. Iterations, evaluations and time are both
/// stages'.
///
/// # Errors
/// The core's error.
pub fn bench_second_order(n: usize, tol: f64) -> Result<LocalBench, gersho_core::Error> {
    let domain = Domain::unit();
    let tol_s = crate::local::Tolerances {
        eps: tol,
        grad_rel: 0.0,
        max_iterations: 100_000,
    };
    let (mut sites, first) =
        crate::local::multilevel_sites(&domain, DensityKind::Uniform, n, 1, tol_s, &mut ())?;
    let single = std::sync::Arc::new(crate::threads::Threads::single());
    let second = crate::local::second_order_sites_on(
        &single,
        &domain,
        DensityKind::Uniform,
        tol_s,
        &mut sites,
        &mut (),
    )?;
    let mut out = second.local;
    out.report.iterations += first.report.iterations;
    out.report.evaluations += first.report.evaluations;
    out.wall_s += first.wall_s;
    LocalBench::of("multilevel+second-order", n, tol, &out, &sites)
}

/// Truncated Newton on the same problem as [`bench_local`]: from the uniform random sites
/// (`switch_eps = None`, method `newton`), or multilevel with the finest level's L-BFGS run
/// down to ε ≤ `switch_eps` and Newton from there (method `multilevel+newton`).
///
/// # Errors
/// The core's error.
pub fn bench_newton(
    switch_eps: Option<f64>,
    n: usize,
    tol: f64,
    max_iterations: usize,
) -> Result<LocalBench, gersho_core::Error> {
    let domain = Domain::unit();
    let tol_s = crate::local::Tolerances {
        eps: tol,
        grad_rel: 0.0,
        max_iterations,
    };
    let (method, sites, out) = match switch_eps {
        None => {
            let mut sites = random_sites(&domain, n, 1);
            let out = crate::local::minimize_sites(
                &domain,
                DensityKind::Uniform,
                crate::local::LocalMethod::Newton,
                tol_s,
                &mut sites,
                &mut (),
            )?;
            ("newton", sites, out)
        }
        Some(switch) => {
            let (sites, out) = crate::local::multilevel_newton_sites(
                &domain,
                DensityKind::Uniform,
                n,
                1,
                tol_s,
                switch,
                &mut (),
            )?;
            ("multilevel+newton", sites, out)
        }
    };
    LocalBench::of(method, n, tol, &out, &sites)
}

/// Which rows `bench lbfgs --method` asks for: (first-order rows, Newton rows, MCM-style
/// re-minimisation rows).
///
/// # Errors
/// An unknown name.
pub fn methods(name: &str) -> Result<(bool, bool, bool), String> {
    match name {
        "lbfgs" => Ok((true, false, false)),
        "newton" => Ok((false, true, false)),
        "all" => Ok((true, true, false)),
        "mcm" => Ok((false, false, true)),
        other => Err(format!(
            "bench lbfgs: unknown --method '{other}' (expected lbfgs, newton, all or mcm)"
        )),
    }
}

/// Prints the Newton rows of `bench lbfgs` for `n` sites to ε ≤ `tol`: Newton and the hybrid
/// (L-BFGS to ε ≤ [`crate::local::HYBRID_SWITCH_EPS`], then Newton) from the random start,
/// and after the multilevel start: Newton from the refined finest level, and the hybrid.
///
/// # Errors
/// The core's error.
pub fn print_newton_rows(n: usize, tol: f64) -> Result<(), gersho_core::Error> {
    println!("{}", bench_newton(None, n, tol, 100_000)?.json());
    let hybrid = bench_local(Some(crate::local::LocalMethod::Hybrid), n, tol, 100_000)?;
    println!("{}", hybrid.json());
    for switch in [1.0, crate::local::HYBRID_SWITCH_EPS] {
        let mut b = bench_newton(Some(switch), n, tol, 100_000)?;
        b.method = if switch >= 1.0 {
            "multilevel+newton"
        } else {
            "multilevel+hybrid"
        };
        println!("{}", b.json());
    }
    Ok(())
}

/// Prints the MCM-style rows (`bench lbfgs --method mcm`): 100 sites in `sq1` and 2000 in
/// `oct`, ρ ≡ 1, h = 0.8 (Lu 2012 Table 3), `runs` perturbed starts re-minimised to
/// ‖g‖/‖X‖ ≤ 1e-7 and 1e-12 by L-BFGS, Newton and the hybrid.
///
/// # Errors
/// The core's error.
pub fn print_reminimize_rows(runs: usize) -> Result<(), gersho_core::Error> {
    use crate::local::{LocalMethod, HYBRID_SWITCH_EPS};
    let methods = [
        ("lbfgs", LocalMethod::Lbfgs, 0.0),
        ("newton", LocalMethod::Newton, 0.0),
        ("hybrid", LocalMethod::Hybrid, HYBRID_SWITCH_EPS),
    ];
    for (name, domain, n) in [("sq1", Domain::sq1(), 100), ("oct", Domain::oct(), 2000)] {
        for tol in [1e-7, 1e-12] {
            let u = DensityKind::Uniform;
            let rows = bench_reminimize(name, &domain, u, n, 0.8, tol, runs, &methods)?;
            for r in rows {
                println!("{}", r.json());
            }
        }
    }
    Ok(())
}

/// One row of the MCM-style re-minimisation benchmark ([`bench_reminimize`]).
#[derive(Debug, Clone)]
pub struct ReminimizeBench {
    /// Method name.
    pub method: &'static str,
    /// Domain name.
    pub domain: String,
    /// Density.
    pub density: DensityKind,
    /// Sites.
    pub n: usize,
    /// Perturbation size h (Lu 2012 §4: x_i + h·w_i·r_i).
    pub h: f64,
    /// The ‖g‖/‖X‖ tolerance.
    pub tol_grad_rel: f64,
    /// Perturbed starts.
    pub runs: usize,
    /// Runs that met the tolerance.
    pub converged: usize,
    /// Median evaluations per run.
    pub median_evaluations: f64,
    /// Median iterations per run.
    pub median_iterations: f64,
    /// Median wall time per run, seconds.
    pub median_wall_s: f64,
    /// Mean final energy.
    pub mean_energy: f64,
}

impl ReminimizeBench {
    /// The JSON line.
    pub fn json(&self) -> String {
        serde_json::json!({
            "bench": "reminimize",
            "method": self.method,
            "domain": self.domain,
            "density": self.density.name(),
            "n": self.n,
            "h": self.h,
            "tol_grad_rel": self.tol_grad_rel,
            "runs": self.runs,
            "converged": self.converged,
            "median_evaluations": self.median_evaluations,
            "median_iterations": self.median_iterations,
            "median_wall_s": self.median_wall_s,
            "mean_energy": self.mean_energy,
            "threads": 1,
        })
        .to_string()
    }
}

/// Per-method samples of [`bench_reminimize`].
#[derive(Clone, Default)]
struct Samples {
    evaluations: Vec<f64>,
    iterations: Vec<f64>,
    wall_s: Vec<f64>,
    energy: f64,
    converged: usize,
}

/// Lu's MCM local search, measured: a local minimiser of `n` random sites (seed 1; L-BFGS to
/// ‖g‖/‖X‖ ≤ 1e-12), perturbed `runs` times by `h·w_i·r_i` (w_i the mean spoke, r_i uniform in
/// [−1,1]², seeds 1000 + k) and re-minimised by each of `methods` (name, method, hybrid
/// switch ε) from the same start to ‖g‖/‖X‖ ≤ `tol_grad_rel`.
///
/// # Errors
/// The core's error.
#[allow(clippy::too_many_arguments)]
pub fn bench_reminimize(
    name: &str,
    domain: &Domain<'_>,
    density: DensityKind,
    n: usize,
    h: f64,
    tol_grad_rel: f64,
    runs: usize,
    methods: &[(&'static str, crate::local::LocalMethod, f64)],
) -> Result<Vec<ReminimizeBench>, gersho_core::Error> {
    use rand_core::{Rng, SeedableRng};
    let domain = *domain;
    let tight = crate::local::Tolerances {
        eps: 0.0,
        grad_rel: 1e-12,
        max_iterations: 100_000,
    };
    let mut start = random_sites(&domain, n, 1);
    crate::local::minimize_sites(
        &domain,
        density.clone(),
        crate::local::LocalMethod::Lbfgs,
        tight,
        &mut start,
        &mut (),
    )?;
    let mut spokes = vec![0.0; n];
    Evaluator::new(n).evaluate_with(&domain, density.clone(), &start, |c, _| {
        spokes[c.site] = c.mean_spoke;
    })?;
    let tol = crate::local::Tolerances {
        eps: 0.0,
        grad_rel: tol_grad_rel,
        max_iterations: 100_000,
    };
    let mut samples = vec![Samples::default(); methods.len()];
    for k in 0..runs {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1000 + k as u64);
        let mut perturbed = start.clone();
        for i in 0..n {
            let u = |r: &mut rand_xoshiro::Xoshiro256PlusPlus| {
                2.0 * (r.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 1.0
            };
            let (rx, ry) = (u(&mut rng), u(&mut rng));
            let p = gersho_core::DVec2::new(
                perturbed[2 * i] + h * spokes[i] * rx,
                perturbed[2 * i + 1] + h * spokes[i] * ry,
            );
            let q = domain.project(p);
            perturbed[2 * i] = q.x;
            perturbed[2 * i + 1] = q.y;
        }
        for (m, &(_, method, switch)) in methods.iter().enumerate() {
            let mut sites = perturbed.clone();
            let out = crate::local::minimize_sites_on(
                &Arc::new(Threads::single()),
                &domain,
                density.clone(),
                method,
                switch,
                tol,
                &mut sites,
                &mut (),
            )?;
            let s = &mut samples[m];
            s.evaluations.push(out.report.evaluations as f64);
            s.iterations.push(out.report.iterations as f64);
            s.wall_s.push(out.wall_s);
            s.energy += out.evaluation.energy / runs as f64;
            s.converged += out.report.termination.converged() as usize;
        }
    }
    Ok(methods
        .iter()
        .zip(samples)
        .map(|(m, s)| ReminimizeBench {
            method: m.0,
            domain: name.to_string(),
            density: density.clone(),
            n,
            h,
            tol_grad_rel,
            runs,
            converged: s.converged,
            median_evaluations: median(s.evaluations),
            median_iterations: median(s.iterations),
            median_wall_s: median(s.wall_s),
            mean_energy: s.energy,
        })
        .collect())
}

/// One `bench region` measurement: region-restricted L-BFGS around several centres of a
/// perturbed hexagonal lattice in `unit`.
#[derive(Debug, Clone)]
pub struct RegionBench {
    /// Sites of the whole problem.
    pub n: usize,
    /// Regions minimised.
    pub centres: usize,
    /// Median free sites per region.
    pub free: usize,
    /// Median evaluated (free + frame) sites.
    pub evaluated: usize,
    /// Median sites of the region (with the context).
    pub len: usize,
    /// Median L-BFGS iterations.
    pub iterations: usize,
    /// Median wall time of one region minimisation (selection, L-BFGS, write-back), seconds.
    pub median_s: f64,
    /// Median of the whole energy's decrease over the region's own figure, minus one (0 when
    /// the region's energy accounts for the whole change; checked on the first centre).
    pub accounting_error: f64,
}

impl RegionBench {
    /// The JSON line.
    pub fn json(&self) -> String {
        serde_json::json!({
            "bench": "region",
            "n": self.n,
            "centres": self.centres,
            "free": self.free,
            "evaluated": self.evaluated,
            "region": self.len,
            "iterations": self.iterations,
            "median_s": self.median_s,
            "accounting_error": self.accounting_error,
            "threads": 1,
        })
        .to_string()
    }
}

/// A hexagonal lattice of about `n` sites filling `unit`, each site moved by up to `jitter`
/// lattice spacings in x and y (from `seed`), as a repaired configuration's neighbourhood looks
/// before a local minimisation.
pub fn jittered_lattice(n: usize, jitter: f64, seed: u64) -> Vec<f64> {
    use rand_core::{Rng, SeedableRng};
    let d = gersho_core::RegionRadii::spacing(1.0, n);
    let dy = d * 3f64.sqrt() / 2.0;
    let (cols, rows) = ((1.0 / d) as usize, (1.0 / dy) as usize);
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut u = || (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
    let mut sites = Vec::with_capacity(2 * cols * rows);
    for r in 0..rows {
        for c in 0..cols {
            let x = (c as f64 + 0.25 + 0.5 * (r % 2) as f64) / cols as f64;
            let y = (r as f64 + 0.5) / rows as f64;
            let jx = jitter * d * (2.0 * u() - 1.0);
            let jy = jitter * d * (2.0 * u() - 1.0);
            sites.push((x + jx).clamp(0.0, 1.0 - 1e-12));
            sites.push((y + jy).clamp(0.0, 1.0 - 1e-12));
        }
    }
    sites
}

/// Minimises `centres` regions of a jittered lattice (0.3 spacings) of about `n` sites in
/// `unit`, free sites within `inner_r`·r of each centre (r = half the spacing; Ye's `R_inner` is
/// 7r), the frame 3r beyond, to region ε ≤ 1e-6; each from the same configuration (the graph
/// of one full evaluation, not timed).
///
/// # Errors
/// The core's error.
pub fn bench_region(
    n: usize,
    centres: usize,
    inner_r: f64,
) -> Result<RegionBench, gersho_core::Error> {
    use gersho_core::{
        minimize_region, LbfgsConfig, QuadratureRule, RegionRadii, Uniform, Workspace,
    };
    let domain = Domain::unit();
    let sites = jittered_lattice(n, 0.3, 1);
    let n = sites.len() / 2;
    let mut ev = Evaluator::new(n);
    let f0 = ev.evaluate(&domain, DensityKind::Uniform, &sites)?.energy;
    let mut f = vec![0.0; Workspace::f64_len(n)];
    let mut u = vec![0; Workspace::u32_len(n)];
    let mut grad = vec![0.0; 2 * n];
    let mut graph = Workspace::new(&mut f, &mut u);
    let rule = QuadratureRule::default();
    gersho_core::evaluate(&domain, &Uniform, &rule, &sites, &mut graph, &mut grad)?;
    let spacing = RegionRadii::spacing(1.0, n);
    let r = 0.5 * spacing;
    let radii = RegionRadii {
        inner: inner_r * r,
        outer: (inner_r + 3.0) * r,
        context: (inner_r + 3.0) * r + 3.0 * spacing,
    };
    let mut config = LbfgsConfig::new();
    config.tol_eps = 1e-6;
    let mut storage = crate::repair::RegionStorage::new(n, config.memory);
    let (mut times, mut free, mut evaluated, mut len, mut iterations) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut accounting_error = f64::NAN;
    for k in 0..centres {
        // Centres spread over the middle of the square (away from its sides).
        let t = (k as f64 + 0.5) / centres as f64;
        let target = (0.25 + 0.5 * t, 0.25 + 0.5 * ((7.0 * t) % 1.0));
        let centre = (0..n)
            .min_by(|&a, &b| {
                let d = |i: usize| {
                    (sites[2 * i] - target.0).powi(2) + (sites[2 * i + 1] - target.1).powi(2)
                };
                d(a).total_cmp(&d(b))
            })
            .unwrap_or(0);
        let mut moved = sites.clone();
        let start = Instant::now();
        let report = minimize_region(
            &domain,
            Uniform,
            &rule,
            &mut moved,
            &graph,
            centre,
            radii,
            &config,
            storage.buffers(),
            &mut (),
        )?;
        times.push(start.elapsed().as_secs_f64());
        free.push(report.counts.free as f64);
        evaluated.push(report.counts.evaluated as f64);
        len.push(report.counts.len as f64);
        iterations.push(report.lbfgs.iterations as f64);
        if k == 0 {
            let f1 = ev.evaluate(&domain, DensityKind::Uniform, &moved)?.energy;
            accounting_error = (f1 - f0) / (report.lbfgs.energy - report.energy_before) - 1.0;
        }
    }
    Ok(RegionBench {
        n,
        centres,
        free: median(free) as usize,
        evaluated: median(evaluated) as usize,
        len: median(len) as usize,
        iterations: median(iterations) as usize,
        median_s: median(times),
        accounting_error,
    })
}

/// One `bench chains` measurement: the same independent MCM chains on one thread and on
/// `threads`, their wall times and whether the results agree to the bit.
#[derive(Debug, Clone)]
pub struct ChainsBench {
    /// Sites.
    pub n: usize,
    /// Updates per chain.
    pub k: usize,
    /// Chains.
    pub chains: usize,
    /// Threads of the parallel run.
    pub threads: usize,
    /// Timed repetitions of each run.
    pub reps: usize,
    /// Median wall time on one thread, seconds.
    pub one_s: f64,
    /// Median wall time on `threads`, seconds.
    pub many_s: f64,
    /// The best energy (the same on both).
    pub energy: f64,
}

impl ChainsBench {
    /// The JSON line.
    pub fn json(&self) -> String {
        serde_json::json!({
            "bench": "chains",
            "n": self.n,
            "k": self.k,
            "chains": self.chains,
            "threads": self.threads,
            "reps": self.reps,
            "one_thread_s": self.one_s,
            "threads_s": self.many_s,
            "speedup": self.one_s / self.many_s,
            "energy": self.energy,
        })
        .to_string()
    }
}

/// Runs `chains` MCM chains of `k` updates on `n` random sites in `sq1` (seed 1, each from
/// its local minimiser) on one thread and on `threads`, Lu's "Fast" settings, `reps` times
/// each, interleaved; the medians are reported (one run each swung by 2× on a shared machine).
///
/// # Errors
/// An evaluation error, or results that differ between the thread counts.
pub fn bench_chains(
    n: usize,
    k: usize,
    chains: usize,
    threads: usize,
    reps: usize,
) -> Result<ChainsBench, BenchError> {
    use crate::global::{global_chains, GlobalMethod, GlobalSettings};
    let domain = Domain::sq1();
    let mut start = random_sites(&domain, n, 1);
    let tol = crate::local::Tolerances {
        eps: 0.0,
        grad_rel: 1e-12,
        ..Default::default()
    };
    crate::local::minimize_sites(
        &domain,
        DensityKind::Uniform,
        crate::local::LocalMethod::Lbfgs,
        tol,
        &mut start,
        &mut (),
    )?;
    let mut settings = GlobalSettings::lu(GlobalMethod::Mcm, DensityKind::Uniform, 1);
    settings.config.updates = k;
    let run = |t: usize| -> Result<(f64, Vec<f64>, f64), BenchError> {
        let mut sites = start.clone();
        let clock = Instant::now();
        let (o, _) = global_chains(
            &domain,
            DensityKind::Uniform,
            &settings,
            &mut sites,
            chains,
            t,
        )?;
        Ok((clock.elapsed().as_secs_f64(), sites, o.evaluation.energy))
    };
    let (mut one, mut many) = (Vec::new(), Vec::new());
    let mut energy = 0.0;
    for _ in 0..reps.max(1) {
        let (one_s, one_sites, e) = run(1)?;
        let (many_s, many_sites, many_energy) = run(threads)?;
        if one_sites
            .iter()
            .zip(&many_sites)
            .any(|(a, b)| a.to_bits() != b.to_bits())
        {
            return Err(BenchError::Mismatch {
                n,
                threads,
                energy: many_energy,
                expected: e,
            });
        }
        one.push(one_s);
        many.push(many_s);
        energy = e;
    }
    let (one_s, many_s) = (median(one), median(many));
    Ok(ChainsBench {
        n,
        k,
        chains,
        threads,
        reps: reps.max(1),
        one_s,
        many_s,
        energy,
    })
}

/// One `bench surface` measurement.
#[derive(Debug, Clone)]
pub struct SurfaceBench {
    /// Sites.
    pub n: usize,
    /// Triangles of the mesh.
    pub triangles: usize,
    /// Threads used.
    pub threads: usize,
    /// Median wall time of one surface energy + gradient evaluation (the RVD, the gradient
    /// along the surface), seconds.
    pub median_s: f64,
    /// Repetitions timed.
    pub reps: usize,
    /// The energy.
    pub energy: f64,
    /// The energy and the gradient have the bits of the first thread count's.
    pub same_bits: bool,
}

impl SurfaceBench {
    /// The JSON line; with `baseline` (the first thread count, measured in the same run) also
    /// the speed-up over it.
    pub fn json(&self, baseline: Option<&SurfaceBench>) -> String {
        let mut line = serde_json::json!({
            "bench": "surface",
            "n": self.n,
            "triangles": self.triangles,
            "threads": self.threads,
            "median_s": self.median_s,
            "reps": self.reps,
            "energy": self.energy,
            "same_bits": self.same_bits,
        });
        if let Some(b) = baseline {
            line["speedup"] = (b.median_s / self.median_s).into();
            line["speedup_over_threads"] = b.threads.into();
        }
        line.to_string()
    }
}

/// Times surface CCVT evaluations (energy and gradient, [`gersho_core::surface::SurfaceObjective`])
/// of `n` sites drawn on the ellipsoid 1, 0.6, 0.4 subdivided `subdivisions` times (ρ ≡ 1,
/// seed 1, as `gersho remesh` starts) on each pool of `pools`, as [`bench_eval`] does: one
/// warm-up each, then rounds of one evaluation per pool in turn, at least `min_reps` rounds
/// and about one second per pool. Each result says whether its energy and gradient have the
/// first pool's bits.
///
/// # Errors
/// A mesh or evaluation error.
pub fn bench_surface(
    n: usize,
    subdivisions: u32,
    min_reps: usize,
    pools: &[Arc<Threads>],
) -> Result<Vec<SurfaceBench>, Box<dyn std::error::Error>> {
    use gersho_core::surface::{
        random_surface_sites, SurfaceMesh, SurfaceObjective, SurfaceWorkspace, VertexDensity,
    };
    use gersho_core::Objective;
    use rand_core::SeedableRng;

    let mesh = crate::surface_io::ellipsoid(1.0, 0.6, 0.4, subdivisions)?;
    let vertices = crate::remesh::core_vertices(&mesh);
    let mut buf = vec![0u32; SurfaceMesh::u32_len(mesh.triangles.len())];
    let surface = SurfaceMesh::new(&vertices, &mesh.triangles, &mut buf)?;
    let density = VertexDensity::UNIFORM;
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
    let mut sites = vec![0.0; 3 * n];
    random_surface_sites(&surface, &density, &mut rng, &mut sites)?;
    let mut buffers: Vec<(Vec<f64>, Vec<u32>)> = pools
        .iter()
        .map(|p| {
            let jobs = crate::remesh::surface_jobs(p);
            (
                vec![0.0; SurfaceWorkspace::f64_len_with_jobs(n, jobs)],
                vec![0u32; SurfaceWorkspace::u32_len_with_jobs(n, jobs)],
            )
        })
        .collect();
    let mut objectives = Vec::new();
    for ((f, u), p) in buffers.iter_mut().zip(pools) {
        let ws = SurfaceWorkspace::with_jobs(f, u, crate::remesh::surface_jobs(p));
        objectives.push(SurfaceObjective::new(&surface, density, ws, n)?.with_executor(&**p));
    }
    let mut grads = vec![vec![0.0; 3 * n]; pools.len()];
    let mut energies = Vec::new();
    for ((objective, grad), p) in objectives.iter_mut().zip(&mut grads).zip(pools) {
        energies.push(p.install(|| objective.evaluate(&sites, grad))?);
    }
    let same: Vec<bool> = (0..pools.len())
        .map(|k| {
            energies[k].to_bits() == energies[0].to_bits()
                && grads[k]
                    .iter()
                    .zip(&grads[0])
                    .all(|(a, b)| a.to_bits() == b.to_bits())
        })
        .collect();
    let mut times = vec![Vec::new(); pools.len()];
    let start = Instant::now();
    while times[0].len() < min_reps
        || (start.elapsed().as_secs_f64() < pools.len() as f64 && times[0].len() < 1000)
    {
        for (k, (objective, p)) in objectives.iter_mut().zip(pools).enumerate() {
            let grad = &mut grads[k];
            let t = Instant::now();
            p.install(|| objective.evaluate(&sites, grad))?;
            times[k].push(t.elapsed().as_secs_f64());
        }
    }
    Ok(pools
        .iter()
        .zip(times)
        .zip(same)
        .map(|((p, t), same_bits)| SurfaceBench {
            n,
            triangles: mesh.triangles.len(),
            threads: p.count(),
            median_s: median(t.clone()),
            reps: t.len(),
            energy: energies[0],
            same_bits,
        })
        .collect())
}
