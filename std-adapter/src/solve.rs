//! One entry point for Rust users: a [`Problem`] (domain, density, start sites) that owns its
//! buffers, solved by a [`Method`] into a [`Solution`] (sites, energy, statistics).
//!
//! It wraps [`crate::local::minimize_sites`], [`crate::local::multilevel_sites`] and
//! [`crate::global::global_sites`], so it gives the same bits as `gersho run` with the same
//! settings: the random start of `seed` is the command line's, and a global method's stream
//! is the seed's after one `jump()`.
//!
//! ```
//! use gersho::{DensityKind, Method, Problem};
//! let problem = Problem::new("sq1", DensityKind::Uniform)?.with_random_sites(50, 7)?;
//! let local = problem.solve(&Method::lbfgs(1e-6), &mut ())?;
//! assert!(local.evaluation.eps <= 1e-6);
//! let global = problem.solve(&Method::mcm(DensityKind::Uniform, 5, 7), &mut ())?;
//! assert!(global.energy <= local.energy * (1.0 + 1e-9));
//! assert_eq!(global.stats.updates, Some(5));
//! # Ok::<(), gersho::SolveError>(())
//! ```

use std::fmt;

use gersho_core::{Evaluation, Event, Observer, Quality};

use crate::global::{GlobalMethod, GlobalSettings, UpdateRecord};
use crate::local::{LocalMethod, Tolerances};
use crate::problem::{density_sites, random_sites, DensityKind, DomainSpec, SpecError};

/// Why a problem could not be built or solved.
#[non_exhaustive]
#[derive(Debug, Clone, PartialEq)]
pub enum SolveError {
    /// A domain or density that could not be understood.
    Spec(SpecError),
    /// The core rejected the sites, the settings or an evaluation.
    Core(gersho_core::Error),
    /// The problem has no sites (give them, or draw a random start).
    NoSites,
}

impl fmt::Display for SolveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Spec(e) => write!(f, "{e}"),
            Self::Core(e) => write!(f, "{e}"),
            Self::NoSites => f.write_str("the problem has no sites"),
        }
    }
}

impl std::error::Error for SolveError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Spec(e) => Some(e),
            Self::Core(e) => Some(e),
            Self::NoSites => None,
        }
    }
}

impl From<SpecError> for SolveError {
    fn from(e: SpecError) -> Self {
        Self::Spec(e)
    }
}

impl From<gersho_core::Error> for SolveError {
    fn from(e: gersho_core::Error) -> Self {
        Self::Core(e)
    }
}

/// How to minimise.
#[derive(Debug, Clone)]
pub enum Method {
    /// A local method from the problem's sites.
    Local(LocalMethod, Tolerances),
    /// The coarse-to-fine CVT of the problem's site count, built from `seed` (the problem's
    /// sites are not used).
    Multilevel {
        /// Tolerances of the finest level.
        tolerances: Tolerances,
        /// Seed of the coarsest level's random start.
        seed: u64,
    },
    /// MCM, descent or multistart from the problem's sites.
    Global(Box<GlobalSettings>),
}

impl Method {
    /// L-BFGS to ε ≤ `eps`.
    pub fn lbfgs(eps: f64) -> Self {
        Method::Local(
            LocalMethod::Lbfgs,
            Tolerances {
                eps,
                ..Tolerances::default()
            },
        )
    }

    /// Lu's MCM for `density` (h, power-6 cooling, "Fast" tolerances, final polish to
    /// ‖∇F‖/‖X‖ ≤ 1e-12) with `updates` updates from the stream of `seed`.
    pub fn mcm(density: DensityKind, updates: usize, seed: u64) -> Self {
        let mut settings = GlobalSettings::lu(GlobalMethod::Mcm, density, seed);
        settings.config.updates = updates;
        Method::Global(Box::new(settings))
    }
}

/// What a solve did, beyond the final figures.
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    /// The method's name (`lbfgs`, `mcm`, …).
    pub method: &'static str,
    /// Iterations of the local searches, in all.
    pub iterations: usize,
    /// Objective evaluations, in all.
    pub evaluations: usize,
    /// Why the (last) local search stopped (`eps_tolerance`, `interrupted`, …).
    pub termination: &'static str,
    /// True if the observer stopped the run (a global method still polished its best).
    pub interrupted: bool,
    /// Global methods: updates done.
    pub updates: Option<usize>,
    /// Global methods: proposals accepted.
    pub accepted: Option<usize>,
    /// Global methods: the energy of the start's local minimiser.
    pub start_energy: Option<f64>,
    /// Global methods: every update.
    pub trace: Vec<UpdateRecord>,
    /// Wall time, seconds.
    pub wall_s: f64,
}

/// The result of [`Problem::solve`].
#[derive(Debug, Clone)]
pub struct Solution {
    /// The minimiser, `x, y` per site (in Ω; wrapped on periodic domains).
    pub sites: Vec<f64>,
    /// Its energy (= `evaluation.energy`).
    pub energy: f64,
    /// A fresh evaluation of `sites`.
    pub evaluation: Evaluation,
    /// Topology and quality of `sites`.
    pub quality: Quality,
    /// What the method did.
    pub stats: Stats,
}

/// A CVT problem: a domain, a density and start sites, in owned buffers.
#[derive(Debug, Clone)]
pub struct Problem {
    domain: DomainSpec,
    density: DensityKind,
    sites: Vec<f64>,
}

impl Problem {
    /// A problem on a named domain (see [`DomainSpec::parse`]) with no sites yet.
    ///
    /// # Errors
    /// [`SolveError::Spec`] if the domain is not understood.
    pub fn new(domain: &str, density: DensityKind) -> Result<Self, SolveError> {
        Ok(Self::on(DomainSpec::parse(domain)?, density))
    }

    /// A problem on `domain` with no sites yet.
    pub fn on(domain: DomainSpec, density: DensityKind) -> Self {
        Problem {
            domain,
            density,
            sites: Vec::new(),
        }
    }

    /// Starts from `n` sites uniform in Ω, drawn from `seed` as `gersho run` draws them.
    ///
    /// # Errors
    /// [`SolveError::NoSites`] if `n` is 0.
    pub fn with_random_sites(self, n: usize, seed: u64) -> Result<Self, SolveError> {
        let sites = random_sites(&self.domain.domain(), n, seed);
        self.with_sites(sites)
    }

    /// Starts from `n` sites sampled by the density (`gersho run --start density`).
    ///
    /// # Errors
    /// [`SolveError::NoSites`] if `n` is 0.
    pub fn with_density_sites(self, n: usize, seed: u64) -> Result<Self, SolveError> {
        let sites = density_sites(&self.domain.domain(), self.density.clone(), n, seed);
        self.with_sites(sites)
    }

    /// Starts from `sites` (`x, y` per site).
    ///
    /// # Errors
    /// [`SolveError::NoSites`] if empty; [`SolveError::Core`] if a site is not finite,
    /// outside Ω, or two coincide, or the length is odd.
    pub fn with_sites(mut self, sites: Vec<f64>) -> Result<Self, SolveError> {
        if sites.is_empty() {
            return Err(SolveError::NoSites);
        }
        gersho_core::validate_sites(&self.domain.domain(), &sites)?;
        self.sites = sites;
        Ok(self)
    }

    /// The domain.
    pub fn domain(&self) -> &DomainSpec {
        &self.domain
    }

    /// The density.
    pub fn density(&self) -> &DensityKind {
        &self.density
    }

    /// The start sites.
    pub fn sites(&self) -> &[f64] {
        &self.sites
    }

    /// Evaluates the start sites (energy, ε, ‖∇F‖/‖X‖, …).
    ///
    /// # Errors
    /// [`SolveError::NoSites`], or the core's error.
    pub fn evaluate(&self) -> Result<Evaluation, SolveError> {
        if self.sites.is_empty() {
            return Err(SolveError::NoSites);
        }
        let mut evaluator = crate::Evaluator::new(self.sites.len() / 2);
        Ok(evaluator.evaluate(&self.domain.domain(), self.density.clone(), &self.sites)?)
    }

    /// Minimises by `method` from the start sites, watched by `observer` (every local
    /// iteration and every global update; breaking stops the run, and what was found so far
    /// is returned). The problem is left as it was: solve it again with another method.
    ///
    /// ```
    /// use std::ops::ControlFlow;
    /// use gersho::{DensityKind, Method, Problem};
    /// use gersho::core::Event;
    /// let problem = Problem::new("unit", DensityKind::Rho1)?.with_density_sites(40, 3)?;
    /// // Stop after three iterations.
    /// let mut stop = |e: &Event| match e {
    ///     Event::Iteration { iteration: 3, .. } => ControlFlow::Break(()),
    ///     _ => ControlFlow::Continue(()),
    /// };
    /// let s = problem.solve(&Method::lbfgs(1e-9), &mut stop)?;
    /// assert!(s.stats.interrupted);
    /// assert_eq!(s.stats.iterations, 3);
    /// assert!(s.energy < problem.evaluate()?.energy);
    /// # Ok::<(), gersho::SolveError>(())
    /// ```
    ///
    /// # Errors
    /// [`SolveError::NoSites`] (except for [`Method::Multilevel`]), or the core's error.
    pub fn solve<B: Observer>(
        &self,
        method: &Method,
        observer: &mut B,
    ) -> Result<Solution, SolveError> {
        if self.sites.is_empty() {
            return Err(SolveError::NoSites);
        }
        let domain = self.domain.domain();
        let n = self.sites.len() / 2;
        // Watches for a break, whichever method reports it.
        let mut broke = false;
        let mut watch = |e: &Event| {
            let flow = observer.observe(e);
            broke |= flow.is_break();
            flow
        };
        let (sites, outcome, stats) = match method.clone() {
            Method::Local(m, tolerances) => {
                let mut sites = self.sites.clone();
                let r = crate::local::minimize_sites(
                    &domain,
                    self.density.clone(),
                    m,
                    tolerances,
                    &mut sites,
                    &mut watch,
                )?;
                let stats = local_stats(m.name(), &r);
                (sites, (r.evaluation, r.quality), stats)
            }
            Method::Multilevel { tolerances, seed } => {
                let (sites, r) = crate::local::multilevel_sites(
                    &domain,
                    self.density.clone(),
                    n,
                    seed,
                    tolerances,
                    &mut watch,
                )?;
                let stats = local_stats("multilevel", &r);
                (sites, (r.evaluation, r.quality), stats)
            }
            Method::Global(settings) => {
                let mut sites = self.sites.clone();
                let r = crate::global::global_sites(
                    &domain,
                    self.density.clone(),
                    &settings,
                    &mut sites,
                    &mut watch,
                )?;
                let rep = &r.report;
                let stats = Stats {
                    method: settings.method.name(),
                    iterations: rep.iterations,
                    evaluations: rep.evaluations,
                    termination: rep.polish.termination.name(),
                    interrupted: rep.interrupted,
                    updates: Some(rep.updates),
                    accepted: Some(rep.accepted),
                    start_energy: Some(rep.start_energy),
                    trace: r.trace,
                    wall_s: r.wall_s,
                };
                (sites, (r.evaluation, r.quality), stats)
            }
        };
        let stats = Stats {
            interrupted: stats.interrupted || broke,
            ..stats
        };
        let (evaluation, quality) = outcome;
        Ok(Solution {
            sites,
            energy: evaluation.energy,
            evaluation,
            quality,
            stats,
        })
    }
}

fn local_stats(method: &'static str, r: &crate::local::LocalOutcome) -> Stats {
    Stats {
        method,
        iterations: r.report.iterations,
        evaluations: r.report.evaluations,
        termination: r.report.termination.name(),
        interrupted: r.report.termination == gersho_core::Termination::Interrupted,
        updates: None,
        accepted: None,
        start_energy: None,
        trace: Vec::new(),
        wall_s: r.wall_s,
    }
}
