//! Local minimisation with owned buffers: L-BFGS or Lloyd from given or random sites.

use std::sync::Arc;
use std::time::Instant;

use gersho_core::{
    lloyd, minimize, minimize_hybrid, minimize_newton, minimize_second_order, CvtHessianObjective,
    CvtObjective, Density, Domain, Error, Evaluation, Hessian, LanczosMemory, LbfgsConfig,
    LbfgsMemory, LloydConfig, NewtonConfig, NewtonMemory, Observer, QuadratureRule, Report,
    SecondOrderBuffers, SecondOrderConfig, SecondOrderReport, Workspace,
};

use crate::problem::{DensityKind, WithDensity};
use crate::threads::Threads;

/// The local methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LocalMethod {
    /// L-BFGS with a strong-Wolfe line search.
    Lbfgs,
    /// Lloyd's centroid iteration.
    Lloyd,
    /// Truncated Newton (Newton–CG) on the exact Hessian.
    Newton,
    /// L-BFGS down to ε ≤ [`HYBRID_SWITCH_EPS`], then truncated Newton.
    Hybrid,
}

impl LocalMethod {
    /// The name used on the command line and in reports.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Lbfgs => "lbfgs",
            Self::Lloyd => "lloyd",
            Self::Newton => "newton",
            Self::Hybrid => "hybrid",
        }
    }
}

/// Where [`LocalMethod::Hybrid`] hands over from L-BFGS to Newton.
pub const HYBRID_SWITCH_EPS: f64 = 1e-3;

/// Stopping rules of a local minimisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// ε tolerance (0 disables).
    pub eps: f64,
    /// ‖∇F‖/‖X‖ tolerance (0 disables).
    pub grad_rel: f64,
    /// Most iterations.
    pub max_iterations: usize,
}

impl Tolerances {
    /// Sets the stopping rules of `config` to these (the evaluation budget at four per
    /// iteration, at least 16); its other settings stay.
    pub fn apply_to(&self, config: &mut LbfgsConfig) {
        config.tol_eps = self.eps;
        config.tol_grad_rel = self.grad_rel;
        config.max_iterations = self.max_iterations;
        config.max_evaluations = self.max_iterations.saturating_mul(4).max(16);
    }
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            eps: 1e-6,
            grad_rel: 0.0,
            max_iterations: 100_000,
        }
    }
}

/// The outcome of [`minimize_sites`].
#[derive(Debug, Clone, Copy)]
pub struct LocalOutcome {
    /// What the optimiser reported.
    pub report: Report,
    /// A fresh evaluation of the final sites (the figures every report carries).
    pub evaluation: Evaluation,
    /// Topology and quality of the final sites.
    pub quality: gersho_core::Quality,
    /// Wall time of the minimisation, seconds.
    pub wall_s: f64,
}

/// Minimises the CVT energy from `sites` (overwritten with the local minimiser, each site in
/// Ω; wrapped on periodic domains), watched by `observer`.
///
/// # Errors
/// The core's [`Error`] (invalid start sites, a failed evaluation).
pub fn minimize_sites<B: Observer>(
    domain: &Domain<'_>,
    density: DensityKind,
    method: LocalMethod,
    tolerances: Tolerances,
    sites: &mut [f64],
    observer: &mut B,
) -> Result<LocalOutcome, Error> {
    // One thread: no pool to move into, so the observer need not be Send.
    let local = Local {
        threads: &Arc::new(Threads::single()),
        domain,
        kind: &density,
        method,
        switch: HYBRID_SWITCH_EPS,
        tol: tolerances,
        sites,
        observer,
    };
    local.start()
}

/// [`minimize_sites`] with the cells computed on `threads` (same bits whatever their number),
/// [`LocalMethod::Hybrid`] handing over to Newton at ε ≤ `switch`. The whole minimisation
/// runs on one of the pool's threads ([`Threads::install`]), so the observer must be `Send`.
///
/// # Errors
/// The core's [`Error`].
#[allow(clippy::too_many_arguments)]
pub fn minimize_sites_on<B: Observer + Send>(
    threads: &Arc<Threads>,
    domain: &Domain<'_>,
    density: DensityKind,
    method: LocalMethod,
    switch: f64,
    tolerances: Tolerances,
    sites: &mut [f64],
    observer: &mut B,
) -> Result<LocalOutcome, Error> {
    let local = Local {
        threads,
        domain,
        kind: &density,
        method,
        switch,
        tol: tolerances,
        sites,
        observer,
    };
    threads.install(|| local.start())
}

/// A local minimisation waiting for its density ([`WithDensity`]).
struct Local<'a, 'd, B> {
    threads: &'a Arc<Threads>,
    domain: &'a Domain<'d>,
    kind: &'a DensityKind,
    method: LocalMethod,
    switch: f64,
    tol: Tolerances,
    sites: &'a mut [f64],
    observer: &'a mut B,
}

impl<B: Observer> Local<'_, '_, B> {
    /// Checks the start and minimises.
    fn start(self) -> Result<LocalOutcome, Error> {
        gersho_core::validate_sites(self.domain, self.sites)?;
        let (kind, domain) = (self.kind, self.domain);
        kind.with_density(domain, self)
    }
}

impl<B: Observer> WithDensity for Local<'_, '_, B> {
    type Output = Result<LocalOutcome, Error>;

    fn run<D: Density + Copy>(self, density: D) -> Self::Output {
        let s = self;
        local(
            s.threads, s.domain, density, s.kind, s.method, s.switch, s.tol, s.sites, s.observer,
        )
    }
}

#[allow(clippy::too_many_arguments)]
fn local<D: Density, B: Observer>(
    threads: &Arc<Threads>,
    domain: &Domain<'_>,
    density: D,
    kind: &DensityKind,
    method: LocalMethod,
    switch: f64,
    tol: Tolerances,
    sites: &mut [f64],
    observer: &mut B,
) -> Result<LocalOutcome, Error> {
    let n = sites.len() / 2;
    let mut f = vec![0.0; Workspace::f64_len(n)];
    let mut u = vec![0; Workspace::u32_len(n)];
    let mut scratch = vec![0.0; CvtObjective::<D>::scratch_len(n)];
    let rule = QuadratureRule::default();
    let ws = Workspace::new(&mut f, &mut u);
    let mut objective = CvtObjective::new(*domain, density, rule.clone(), ws, &mut scratch, n)?
        .with_executor(&**threads);
    let start = Instant::now();
    let report = match method {
        LocalMethod::Lbfgs => {
            let mut config = LbfgsConfig::new();
            tol.apply_to(&mut config);
            let mut buf = vec![0.0; LbfgsMemory::f64_len(2 * n, config.memory)];
            let mut memory = LbfgsMemory::new(&mut buf, 2 * n, config.memory)?;
            minimize(&mut objective, sites, &config, &mut memory, observer)?
        }
        LocalMethod::Lloyd => {
            let mut config = LloydConfig::new();
            config.tol_eps = tol.eps;
            config.tol_grad_rel = tol.grad_rel;
            config.max_iterations = tol.max_iterations;
            let mut grad = vec![0.0; 2 * n];
            lloyd(&mut objective, sites, &config, &mut grad, observer)?
        }
        LocalMethod::Newton | LocalMethod::Hybrid => {
            let mut hf = vec![0.0; Hessian::f64_len(n)];
            let mut hu = vec![0; Hessian::u32_len(n)];
            let mut second = CvtHessianObjective::new(objective, Hessian::new(&mut hf, &mut hu))?;
            let config = newton_config(tol);
            let mut buf = vec![0.0; NewtonMemory::f64_len(2 * n)];
            let mut memory = NewtonMemory::new(&mut buf, 2 * n)?;
            let report = match method {
                LocalMethod::Hybrid => {
                    let mut lb = LbfgsConfig::new();
                    lb.memory = 7;
                    let mut lbuf = vec![0.0; LbfgsMemory::f64_len(2 * n, lb.memory)];
                    let mut lmem = LbfgsMemory::new(&mut lbuf, 2 * n, lb.memory)?;
                    minimize_hybrid(
                        &mut second,
                        sites,
                        &lb,
                        &config,
                        switch,
                        &mut lmem,
                        &mut memory,
                        observer,
                    )?
                }
                _ => minimize_newton(&mut second, sites, &config, &mut memory, observer)?,
            };
            second.canonical(sites);
            let wall_s = start.elapsed().as_secs_f64();
            let (evaluation, quality) = crate::problem::Evaluator::new(n)
                .with_threads(Arc::clone(threads))
                .evaluate_quality(domain, kind.clone(), sites)?;
            return Ok(LocalOutcome {
                report,
                evaluation,
                quality,
                wall_s,
            });
        }
    };
    let wall_s = start.elapsed().as_secs_f64();
    objective.canonical(sites);
    // A fresh evaluation of exactly the sites that are returned (and written).
    let (evaluation, quality) = crate::problem::Evaluator::new(n)
        .with_threads(Arc::clone(threads))
        .evaluate_quality(domain, kind.clone(), sites)?;
    Ok(LocalOutcome {
        report,
        evaluation,
        quality,
        wall_s,
    })
}

/// The Newton settings for `tol`.
pub fn newton_config(tol: Tolerances) -> NewtonConfig {
    let mut config = NewtonConfig::new();
    config.tol_eps = tol.eps;
    config.tol_grad_rel = tol.grad_rel;
    config.max_iterations = tol.max_iterations;
    config.max_evaluations = tol.max_iterations.saturating_mul(4).max(16);
    config
}

/// Builds a CVT of `n` sites coarse to fine ([`gersho_core::hierarchy`]) from
/// `Xoshiro256PlusPlus::seed_from_u64(seed)`; returns the sites and the outcome.
///
/// # Errors
/// The core's [`Error`].
pub fn multilevel_sites<B: Observer>(
    domain: &Domain<'_>,
    density: DensityKind,
    n: usize,
    seed: u64,
    tolerances: Tolerances,
    observer: &mut B,
) -> Result<(Vec<f64>, LocalOutcome), Error> {
    // One thread: no pool to move into, so the observer need not be Send.
    density.with_density(
        domain,
        Multilevel {
            threads: &Arc::new(Threads::single()),
            domain,
            kind: &density,
            n,
            seed,
            tol: tolerances,
            newton_from: None,
            observer,
        },
    )
}

/// [`multilevel_sites`] with the cells computed on `threads` (same bits), all of it on one of
/// the pool's threads ([`Threads::install`]), so the observer must be `Send`.
///
/// # Errors
/// The core's [`Error`].
pub fn multilevel_sites_on<B: Observer + Send>(
    threads: &Arc<Threads>,
    domain: &Domain<'_>,
    density: DensityKind,
    n: usize,
    seed: u64,
    tolerances: Tolerances,
    observer: &mut B,
) -> Result<(Vec<f64>, LocalOutcome), Error> {
    let work = Multilevel {
        threads,
        domain,
        kind: &density,
        n,
        seed,
        tol: tolerances,
        newton_from: None,
        observer,
    };
    threads.install(|| density.with_density(domain, work))
}

/// [`multilevel_sites`] whose finest level runs L-BFGS only down to ε ≤ `switch_eps`, then
/// truncated Newton to the tolerances (`switch_eps` ≥ 1 starts Newton from the refined
/// sites). The report sums the finest level's L-BFGS and Newton iterations and evaluations.
///
/// # Errors
/// The core's [`Error`].
pub fn multilevel_newton_sites<B: Observer>(
    domain: &Domain<'_>,
    density: DensityKind,
    n: usize,
    seed: u64,
    tolerances: Tolerances,
    switch_eps: f64,
    observer: &mut B,
) -> Result<(Vec<f64>, LocalOutcome), Error> {
    density.with_density(
        domain,
        Multilevel {
            threads: &Arc::new(Threads::single()),
            domain,
            kind: &density,
            n,
            seed,
            tol: tolerances,
            newton_from: Some(switch_eps),
            observer,
        },
    )
}

/// A multilevel CVT waiting for its density ([`WithDensity`]).
struct Multilevel<'a, 'd, B> {
    threads: &'a Arc<Threads>,
    domain: &'a Domain<'d>,
    kind: &'a DensityKind,
    n: usize,
    seed: u64,
    tol: Tolerances,
    /// Where the finest level hands over to truncated Newton (`None`: L-BFGS throughout).
    newton_from: Option<f64>,
    observer: &'a mut B,
}

impl<B: Observer> WithDensity for Multilevel<'_, '_, B> {
    type Output = Result<(Vec<f64>, LocalOutcome), Error>;

    fn run<D: Density + Copy>(self, density: D) -> Self::Output {
        let s = self;
        multilevel(
            s.threads,
            s.domain,
            density,
            s.kind,
            s.n,
            s.seed,
            s.tol,
            s.newton_from,
            s.observer,
        )
    }
}

#[allow(clippy::too_many_arguments)]
fn multilevel<D: Density + Copy, B: Observer>(
    threads: &Arc<Threads>,
    domain: &Domain<'_>,
    density: D,
    kind: &DensityKind,
    n: usize,
    seed: u64,
    tol: Tolerances,
    newton_from: Option<f64>,
    observer: &mut B,
) -> Result<(Vec<f64>, LocalOutcome), Error> {
    use gersho_core::hierarchy::{hierarchical_on, HierarchyBuffers, HierarchyConfig};
    use rand_core::SeedableRng;
    let mut config = HierarchyConfig::new();
    tol.apply_to(&mut config.finest);
    if let Some(switch) = newton_from {
        config.finest.tol_eps = switch.max(tol.eps);
        config.finest.tol_grad_rel = 0.0;
    }
    let mut f = vec![0.0; Workspace::f64_len(n)];
    let mut u = vec![0; Workspace::u32_len(n)];
    let mut scratch = vec![0.0; CvtObjective::<D>::scratch_len(n)];
    let mut lbfgs = vec![0.0; LbfgsMemory::f64_len(2 * n, config.finest.memory)];
    let mut sites = vec![0.0; 2 * n];
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let buffers = HierarchyBuffers {
        workspace_f64: &mut f,
        workspace_u32: &mut u,
        scratch: &mut scratch,
        lbfgs: &mut lbfgs,
    };
    let start = Instant::now();
    let mut report = hierarchical_on(
        &**threads,
        domain,
        density,
        &QuadratureRule::default(),
        &config,
        &mut rng,
        buffers,
        &mut sites,
        observer,
    )?;
    if newton_from.is_some() {
        let ws = Workspace::new(&mut f, &mut u);
        let rule = QuadratureRule::default();
        let objective = CvtObjective::new(*domain, density, rule, ws, &mut scratch, n)?
            .with_executor(&**threads);
        let mut hf = vec![0.0; Hessian::f64_len(n)];
        let mut hu = vec![0; Hessian::u32_len(n)];
        let mut second = CvtHessianObjective::new(objective, Hessian::new(&mut hf, &mut hu))?;
        let mut buf = vec![0.0; NewtonMemory::f64_len(2 * n)];
        let mut memory = NewtonMemory::new(&mut buf, 2 * n)?;
        let r = minimize_newton(
            &mut second,
            &mut sites,
            &newton_config(tol),
            &mut memory,
            observer,
        )?;
        second.canonical(&mut sites);
        report = Report {
            iterations: report.iterations + r.iterations,
            evaluations: report.evaluations + r.evaluations,
            ..r
        };
    }
    let wall_s = start.elapsed().as_secs_f64();
    let (evaluation, quality) = crate::problem::Evaluator::new(n)
        .with_threads(Arc::clone(threads))
        .evaluate_quality(domain, kind.clone(), &sites)?;
    Ok((
        sites,
        LocalOutcome {
            report,
            evaluation,
            quality,
            wall_s,
        },
    ))
}

/// What [`second_order_sites_on`] did.
#[derive(Debug, Clone, Copy)]
pub struct SecondOrderOutcome {
    /// The L-BFGS searches and curvature checks (summed), and the final sites' figures.
    pub local: LocalOutcome,
    /// The core's report: escapes, the last curvature check.
    pub second_order: SecondOrderReport,
}

/// Minimises from `sites` by L-BFGS to `tolerances`, then escapes every direction of negative
/// curvature and minimises again ([`gersho_core::second_order`]), the first escape step moving
/// no site by more than a quarter of the mean spacing `√(|Ω|/n)`; cells on `threads`.
///
/// # Errors
/// The core's [`Error`].
pub fn second_order_sites_on<B: Observer + Send>(
    threads: &Arc<Threads>,
    domain: &Domain<'_>,
    density: DensityKind,
    tolerances: Tolerances,
    sites: &mut [f64],
    observer: &mut B,
) -> Result<SecondOrderOutcome, Error> {
    gersho_core::validate_sites(domain, sites)?;
    let work = SecondOrder {
        threads,
        domain,
        kind: &density,
        tol: tolerances,
        sites,
        observer,
    };
    threads.install(|| density.with_density(domain, work))
}

/// A second-order minimisation waiting for its density ([`WithDensity`]).
struct SecondOrder<'a, 'd, B> {
    threads: &'a Arc<Threads>,
    domain: &'a Domain<'d>,
    kind: &'a DensityKind,
    tol: Tolerances,
    sites: &'a mut [f64],
    observer: &'a mut B,
}

impl<B: Observer> WithDensity for SecondOrder<'_, '_, B> {
    type Output = Result<SecondOrderOutcome, Error>;

    fn run<D: Density + Copy>(self, density: D) -> Self::Output {
        let SecondOrder {
            threads,
            domain,
            kind,
            tol,
            sites,
            observer,
        } = self;
        let n = sites.len() / 2;
        let dim = 2 * n;
        let mut f = vec![0.0; Workspace::f64_len(n)];
        let mut u = vec![0; Workspace::u32_len(n)];
        let mut scratch = vec![0.0; CvtObjective::<D>::scratch_len(n)];
        let ws = Workspace::new(&mut f, &mut u);
        let objective = CvtObjective::new(
            *domain,
            density,
            QuadratureRule::default(),
            ws,
            &mut scratch,
            n,
        )?
        .with_executor(&**threads);
        let (mut hf, mut hu) = (vec![0.0; Hessian::f64_len(n)], vec![0; Hessian::u32_len(n)]);
        let mut objective = CvtHessianObjective::new(objective, Hessian::new(&mut hf, &mut hu))?;
        let spacing = (domain.area() / n as f64).sqrt();
        let mut config = SecondOrderConfig::new(0.25 * spacing);
        tol.apply_to(&mut config.lbfgs);
        let steps = config.lanczos.max_steps;
        let mut lbuf = vec![0.0; LbfgsMemory::f64_len(dim, config.lbfgs.memory)];
        let mut kbuf = vec![0.0; LanczosMemory::f64_len(dim, steps)];
        let (mut direction, mut trial, mut grad) = (vec![0.0; dim], vec![0.0; dim], vec![0.0; dim]);
        let buffers = SecondOrderBuffers {
            lbfgs: LbfgsMemory::new(&mut lbuf, dim, config.lbfgs.memory)?,
            lanczos: LanczosMemory::new(&mut kbuf, dim, steps)?,
            direction: &mut direction,
            trial: &mut trial,
            grad: &mut grad,
        };
        let start = Instant::now();
        let second_order =
            minimize_second_order(&mut objective, sites, &config, buffers, observer)?;
        let wall_s = start.elapsed().as_secs_f64();
        objective.canonical(sites);
        let (evaluation, quality) = crate::problem::Evaluator::new(n)
            .with_threads(Arc::clone(threads))
            .evaluate_quality(domain, kind.clone(), sites)?;
        Ok(SecondOrderOutcome {
            local: LocalOutcome {
                report: second_order.report,
                evaluation,
                quality,
                wall_s,
            },
            second_order,
        })
    }
}
