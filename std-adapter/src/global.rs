//! Global minimisation with owned buffers: Lu's MCM, descent and multistart
//! ([`mod@gersho_core::mcm`]).
//!
//! Random streams: the start is drawn from `Xoshiro256PlusPlus::seed_from_u64(seed)` (as in
//! `gersho run`); the global method draws from the same generator after one `jump()` (2^128
//! draws further on), so the two streams never overlap and the start does not depend on the
//! method. Independent chains ([`global_chains`]) split that stream further: chain `c` draws
//! after `c` more `long_jump()`s (2^192 draws each), so chain 0 is the single run's stream.

use std::sync::Arc;
use std::time::Instant;

use std::cell::RefCell;
use std::ops::ControlFlow;

use gersho_core::mcm::{
    mcm_checkpointed, multistart_checkpointed, Acceptance, Cooling, HybridSearch, LocalSearch,
    McmConfig, McmMemory, McmReport, McmState, Perturbable,
};
use gersho_core::{
    CvtHessianObjective, CvtObjective, Density, Domain, Error, Evaluation, Event, Hessian,
    LbfgsConfig, LbfgsMemory, NewtonConfig, NewtonMemory, Observer, QuadratureRule, Workspace,
};

use crate::checkpoint::{CountingRng, Resume, Snapshot};
use crate::problem::{DensityKind, WithDensity};
use crate::threads::Threads;

/// The global methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GlobalMethod {
    /// Monte Carlo with Minimization (Lu 2012 §4).
    Mcm,
    /// MCM accepting only decreases.
    Descent,
    /// `K` random restarts (sampled by the density, as `--start density`), keep the best.
    Multistart,
}

impl GlobalMethod {
    /// The name used on the command line and in reports.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Mcm => "mcm",
            Self::Descent => "descent",
            Self::Multistart => "multistart",
        }
    }

    /// Parses a command-line name; `None` if it is not a global method.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "mcm" => Some(Self::Mcm),
            "descent" => Some(Self::Descent),
            "multistart" => Some(Self::Multistart),
            _ => None,
        }
    }
}

/// Lu's perturbation magnitude for each density (SPEC §3): 0.8 for ρ ≡ 1, 1.2 for ρ1, 0.6
/// for ρ2.
pub fn lu_h(density: DensityKind) -> f64 {
    match density {
        DensityKind::Uniform => 0.8,
        DensityKind::Rho1 => 1.2,
        DensityKind::Rho2 => 0.6,
        // A picture has no paper value: the uniform one (ρ spans [ε, 1 + ε]).
        DensityKind::Image(_) => 0.8,
    }
}

/// Parses a cooling schedule: `power6` (`powerR` for any R ≥ 0) or `geometric:α`.
///
/// # Errors
/// A message naming the accepted forms.
pub fn parse_cooling(s: &str) -> Result<Cooling, String> {
    let bad = || {
        format!("unknown cooling '{s}' (expected powerR such as power6, or geometric:ALPHA with 0 < ALPHA ≤ 1)")
    };
    if let Some(r) = s.strip_prefix("power") {
        let r: f64 = r.parse().map_err(|_| bad())?;
        if r.is_finite() && r >= 0.0 {
            return Ok(Cooling::Power(r));
        }
    } else if let Some(a) = s.strip_prefix("geometric:") {
        let a: f64 = a.parse().map_err(|_| bad())?;
        if a.is_finite() && a > 0.0 && a <= 1.0 {
            return Ok(Cooling::Geometric(a));
        }
    }
    Err(bad())
}

/// The local search inside a global method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Search {
    /// Lu's: L-BFGS for every minimisation.
    Lbfgs,
    /// L-BFGS to ε ≤ [`crate::local::HYBRID_SWITCH_EPS`], then Newton with the exact Hessian.
    Hybrid,
}

impl Search {
    /// The name used on the command line and in reports.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Lbfgs => "lbfgs",
            Self::Hybrid => "hybrid",
        }
    }

    /// Parses a command-line name.
    ///
    /// # Errors
    /// A message naming the accepted values.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "lbfgs" => Ok(Self::Lbfgs),
            "hybrid" => Ok(Self::Hybrid),
            other => Err(format!(
                "unknown local search '{other}' (expected lbfgs or hybrid)"
            )),
        }
    }
}

/// A quadrature rule chosen on the command line (`--quadrature ORDER[:REACH]`): the rule of
/// order `ORDER` on pieces up to `REACH` length scales of the density (`inf`: never split, the
/// rule once per fan triangle), see [`QuadratureRule::with_reach`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuleChoice {
    /// Order (1..=16; up to 6 the symmetric rule of degree `2·order − 2`).
    pub order: usize,
    /// Largest piece in length scales of the density (may be infinite).
    pub reach: f64,
}

impl RuleChoice {
    /// Parses `ORDER` or `ORDER:REACH` (`REACH` a positive number or `inf`).
    ///
    /// # Errors
    /// A message naming what is wrong.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (order, reach) = s.split_once(':').unwrap_or((s, "1"));
        let order: usize = order
            .parse()
            .map_err(|_| format!("--quadrature '{s}': the order must be a whole number"))?;
        let reach: f64 = reach
            .parse()
            .map_err(|_| format!("--quadrature '{s}': the reach must be a number or inf"))?;
        let choice = RuleChoice { order, reach };
        choice
            .rule()
            .map_err(|e| format!("--quadrature '{s}': {e}"))?;
        Ok(choice)
    }

    /// The rule.
    ///
    /// # Errors
    /// A message if the order or the reach is out of range.
    pub fn rule(&self) -> Result<QuadratureRule, String> {
        QuadratureRule::new(self.order, 0)
            .map_err(|e| e.to_string())?
            .with_reach(self.reach)
            .map_err(|e| e.to_string())
    }

    /// `ORDER:REACH`, as parsed.
    pub fn name(&self) -> String {
        format!("{}:{}", self.order, self.reach)
    }
}

/// Settings of a global run.
#[derive(Debug, Clone)]
pub struct GlobalSettings {
    /// The method.
    pub method: GlobalMethod,
    /// The local search of every update.
    pub search: Search,
    /// The core's settings (K, h, cooling, tolerances…); `acceptance` is set from `method`.
    pub config: McmConfig,
    /// Seed of the method's stream (see the module documentation).
    pub seed: u64,
    /// Threads computing the cells of each evaluation (same bits whatever their number).
    pub threads: Arc<Threads>,
    /// The chain's stream: `chain` `long_jump()`s after the method's (0: a single run).
    pub chain: u64,
    /// The quadrature rule of every evaluation of the run (intermediate minimisations and
    /// polish alike), instead of the default rule and [`intermediate_quadrature_rule`]: for
    /// comparisons with codes of another rule. `None`: the default rule. (Under ρ ≡ 1 no rule
    /// is used: the moments are exact.)
    pub quadrature: Option<RuleChoice>,
}

impl GlobalSettings {
    /// Lu's settings for `density` (K = 200, Lu's h, power-6 cooling, "Fast" tolerances).
    pub fn lu(method: GlobalMethod, density: DensityKind, seed: u64) -> Self {
        let mut config = McmConfig::new();
        config.h = lu_h(density);
        GlobalSettings {
            method,
            search: Search::Lbfgs,
            config,
            seed,
            threads: Arc::new(Threads::single()),
            chain: 0,
            quadrature: None,
        }
    }
}

/// One update as the trace records it (Lu Figs. 11–13 plot `energy` and `best`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateRecord {
    /// Update number, from 1.
    pub update: usize,
    /// Temperature.
    pub temperature: f64,
    /// Energy of the proposal's local minimiser.
    pub energy: f64,
    /// Whether it was accepted.
    pub accepted: bool,
    /// Current energy after the update.
    pub current: f64,
    /// Best energy so far.
    pub best: f64,
}

/// The outcome of [`global_sites`].
#[derive(Debug, Clone)]
pub struct GlobalOutcome {
    /// What the core reported.
    pub report: McmReport,
    /// A fresh evaluation of the final sites.
    pub evaluation: Evaluation,
    /// Topology and quality of the final sites.
    pub quality: gersho_core::Quality,
    /// Every update.
    pub trace: Vec<UpdateRecord>,
    /// Wall time, seconds.
    pub wall_s: f64,
}

/// One chain of [`global_chains`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainSummary {
    /// The chain's index (its stream, see the module documentation).
    pub chain: u64,
    /// Its final (polished) energy.
    pub energy: f64,
    /// The update its best minimiser came from.
    pub best_update: usize,
    /// Its wall time, seconds.
    pub wall_s: f64,
}

/// `chains` independent runs of the global method from the same `sites` (overwritten with the
/// best chain's result), chain `c` on stream `c`, on up to `threads` threads (each chain's
/// evaluations on one); the best is the lowest energy, the lowest chain index on a tie, so the
/// result has the same bits for every thread count. Returns the best chain's outcome (its
/// `wall_s` the wall time of all the chains) and a summary of every chain.
///
/// # Errors
/// The first chain's error, in chain order.
pub fn global_chains(
    domain: &Domain<'_>,
    density: DensityKind,
    settings: &GlobalSettings,
    sites: &mut [f64],
    chains: usize,
    threads: usize,
) -> Result<(GlobalOutcome, Vec<ChainSummary>), Error> {
    let ids: Vec<u64> = (0..chains.max(1) as u64).collect();
    let start: &[f64] = sites;
    let clock = Instant::now();
    let runs = crate::experiment::parallel_map(&ids, threads, |&chain| {
        let mut s = settings.clone();
        s.chain = chain;
        s.threads = Arc::new(Threads::single());
        let mut mine = start.to_vec();
        Ok(global_sites(domain, density.clone(), &s, &mut mine, &mut ()).map(|o| (o, mine)))
    })
    // Only a panicking worker is an error of the map itself.
    .map_err(|_| Error::InvalidParameter {
        name: "chains (a worker panicked)",
    })?
    .into_iter()
    .collect::<Result<Vec<_>, Error>>()?;
    let summaries = runs
        .iter()
        .zip(&ids)
        .map(|((o, _), &chain)| ChainSummary {
            chain,
            energy: o.evaluation.energy,
            best_update: o.report.best_update,
            wall_s: o.wall_s,
        })
        .collect();
    let mut best = 0;
    for (k, (o, _)) in runs.iter().enumerate() {
        if o.evaluation.energy < runs[best].0.evaluation.energy {
            best = k;
        }
    }
    let (mut outcome, best_sites) = runs.into_iter().nth(best).ok_or(Error::NoSites)?;
    sites.copy_from_slice(&best_sites);
    outcome.wall_s = clock.elapsed().as_secs_f64();
    Ok((outcome, summaries))
}

/// Writes a trace as CSV: `update,temperature,energy,accepted,current,best`.
pub fn format_trace(trace: &[UpdateRecord]) -> String {
    let mut s = String::from("update,temperature,energy,accepted,current,best\n");
    for r in trace {
        s.push_str(&format!(
            "{},{:e},{:e},{},{:e},{:e}\n",
            r.update, r.temperature, r.energy, r.accepted as u8, r.current, r.best
        ));
    }
    s
}

/// Runs a global method from `sites` (overwritten with the best minimiser found, each site in
/// Ω); `observer` sees every L-BFGS iteration and every update.
///
/// # Errors
/// The core's [`Error`] (invalid sites or settings, a failed evaluation).
pub fn global_sites<B: Observer>(
    domain: &Domain<'_>,
    density: DensityKind,
    settings: &GlobalSettings,
    sites: &mut [f64],
    observer: &mut B,
) -> Result<GlobalOutcome, Error> {
    global_sites_checkpointed(
        domain,
        density,
        settings,
        sites,
        observer,
        None,
        &mut |_| {},
    )
}

/// [`global_sites`] with checkpoints: `checkpoint` sees a [`Snapshot`] after the start and
/// after every update (see [`crate::checkpoint`]). With `resume`, the run goes on from a saved
/// one instead of from `sites` (which need only be valid sites of the same count): it ends
/// with the same bits as the run that was saved would have, uninterrupted. The trace of the
/// outcome includes the saved updates; its wall time is this call's only.
///
/// # Errors
/// As [`global_sites`]; a saved run whose sizes or seed do not match the problem is an
/// [`Error::InvalidParameter`] named `resume`.
pub fn global_sites_checkpointed<B: Observer, C: FnMut(&Snapshot<'_>)>(
    domain: &Domain<'_>,
    density: DensityKind,
    settings: &GlobalSettings,
    sites: &mut [f64],
    observer: &mut B,
    resume: Option<&Resume>,
    checkpoint: &mut C,
) -> Result<GlobalOutcome, Error> {
    gersho_core::validate_sites(domain, sites)?;
    if let Some(r) = resume {
        if r.current.len() != sites.len() || r.seed != settings.seed || settings.chain != 0 {
            return Err(Error::InvalidParameter { name: "resume" });
        }
    }
    density.with_density(
        domain,
        Global {
            domain,
            kind: &density,
            settings,
            sites,
            observer,
            resume,
            checkpoint,
        },
    )
}

/// A global run waiting for its density ([`WithDensity`]).
struct Global<'a, 'd, B, C> {
    domain: &'a Domain<'d>,
    kind: &'a DensityKind,
    settings: &'a GlobalSettings,
    sites: &'a mut [f64],
    observer: &'a mut B,
    resume: Option<&'a Resume>,
    checkpoint: &'a mut C,
}

impl<B: Observer, C: FnMut(&Snapshot<'_>)> WithDensity for Global<'_, '_, B, C> {
    type Output = Result<GlobalOutcome, Error>;

    fn run<D: Density + Copy>(self, density: D) -> Self::Output {
        let s = self;
        run(
            s.domain,
            density,
            s.kind,
            s.settings,
            s.sites,
            s.observer,
            s.resume,
            s.checkpoint,
        )
    }
}

/// Reach of MCM's intermediate quadrature rule: the default rule (degree 10) on pieces up to
/// two length scales of the density long instead of one ([`QuadratureRule::with_reach`]).
pub const INTERMEDIATE_QUADRATURE_REACH: f64 = 2.0;

/// The reach of the intermediate rule under ρ1 ([`DensityKind::Rho1`]), whose cells far from
/// its peak are several length scales wide: on the minimiser of Lu's row 4 (444 sites in
/// `sq2`) it takes 53 points a cell against 76 at reach 2 (energy error 4.1e-8, gradient error
/// 1.5e-11 of ‖X‖, against 2.2e-9 and 6.1e-13), and on row 5 (2000 sites in `hex`) 1.0e-7
/// and 7.9e-13. Under ρ2 reach 3 saves little (row 6: 49 points against 54) and its energy
/// error is 20 times reach 2's (2.0e-6), so ρ2 and pictures keep
/// [`INTERMEDIATE_QUADRATURE_REACH`].
pub const RHO1_INTERMEDIATE_QUADRATURE_REACH: f64 = 3.0;

/// The quadrature rule the intermediate minimisations of `config` use under `density`, if
/// not the default: the default rule with a longer reach ([`INTERMEDIATE_QUADRATURE_REACH`],
/// [`RHO1_INTERMEDIATE_QUADRATURE_REACH`]) under a density other than ρ ≡ 1 when they stop at
/// ‖∇F‖/‖X‖ or ε of 1e-9 or more (Lu's "Fast": 1e-7). On the minimisers of Lu's ρ1 and ρ2
/// rows (Table 3, rows 4–7) its gradient error is 2e-14 to 1.5e-11 of ‖X‖, far below that
/// tolerance, and its energy error 4e-9 to 1e-7, for 0.24 to 0.86 times the density points of
/// the default rule (row 4: 53 points a cell against 220); the final polish uses the default
/// rule ([`gersho_core::CvtObjective::with_intermediate_rule`]).
pub fn intermediate_quadrature_rule(
    config: &McmConfig,
    density: &DensityKind,
) -> Option<QuadratureRule> {
    let stage = &config.intermediate;
    let loose = stage.tol_grad_rel >= 1e-9 || stage.tol_eps >= 1e-9;
    let reach = match density {
        DensityKind::Uniform => return None,
        DensityKind::Rho1 => RHO1_INTERMEDIATE_QUADRATURE_REACH,
        DensityKind::Rho2 | DensityKind::Image(_) => INTERMEDIATE_QUADRATURE_REACH,
    };
    loose.then(|| {
        QuadratureRule::default()
            .with_reach(reach)
            .unwrap_or_else(|_| unreachable!("the reach is finite and positive"))
    })
}

#[allow(clippy::too_many_arguments)]
fn run<D: Density, B: Observer, C: FnMut(&Snapshot<'_>)>(
    domain: &Domain<'_>,
    density: D,
    kind: &DensityKind,
    settings: &GlobalSettings,
    sites: &mut [f64],
    observer: &mut B,
    resume: Option<&Resume>,
    checkpoint: &mut C,
) -> Result<GlobalOutcome, Error> {
    let n = sites.len() / 2;
    let mut f = vec![0.0; Workspace::f64_len(n)];
    let mut u = vec![0; Workspace::u32_len(n)];
    let mut scratch = vec![0.0; CvtObjective::<D>::scratch_len(n)];
    let ws = Workspace::new(&mut f, &mut u);
    let rule = match settings.quadrature {
        Some(choice) => choice
            .rule()
            .map_err(|_| Error::InvalidParameter { name: "quadrature" })?,
        None => QuadratureRule::default(),
    };
    let mut objective = CvtObjective::new(*domain, density, rule, ws, &mut scratch, n)?;
    if let Some(rule) = intermediate_quadrature_rule(&settings.config, kind)
        .filter(|_| settings.quadrature.is_none())
    {
        objective = objective.with_intermediate_rule(rule);
    }
    let objective = objective.with_executor(&*settings.threads);
    let mut config = settings.config;
    config.acceptance = match settings.method {
        GlobalMethod::Descent => Acceptance::Descent,
        _ => Acceptance::Metropolis,
    };
    let m = config.intermediate.memory.max(config.polish.memory);
    let mut lbfgs_buf = vec![0.0; LbfgsMemory::f64_len(2 * n, m)];
    let lbfgs = LbfgsMemory::new(&mut lbfgs_buf, 2 * n, m)?;
    let mut mcm_buf = vec![0.0; McmMemory::f64_len(2 * n)];
    let mut memory = McmMemory::new(&mut mcm_buf, 2 * n)?;
    let (mut rng, trace) = match resume {
        Some(r) => {
            let (current, best, scales) = memory.parts_mut();
            current.copy_from_slice(&r.current);
            best.copy_from_slice(&r.best);
            scales.copy_from_slice(&r.scales);
            (CountingRng::resume(r.seed, r.draws), r.trace.clone())
        }
        None => (
            CountingRng::for_chain(settings.seed, settings.chain),
            Vec::with_capacity(config.updates),
        ),
    };
    // Shared by the observer, which records every update, and the checkpoints, which save them.
    let trace = RefCell::new(trace);
    let mut save = |state: &McmState, m: &McmMemory<'_>, rng: &CountingRng| {
        let trace = trace.borrow();
        checkpoint(&Snapshot {
            state,
            current: m.current(),
            best: m.best(),
            scales: m.scales(),
            rng,
            trace: &trace,
        });
        ControlFlow::Continue(())
    };
    let state = resume.map(|r| &r.state);
    let mut watch = |event: &Event| {
        if let Event::Update {
            update,
            temperature,
            energy,
            accepted,
            current,
            best,
        } = *event
        {
            trace.borrow_mut().push(UpdateRecord {
                update,
                temperature,
                energy,
                accepted,
                current,
                best,
            });
        }
        observer.observe(event)
    };
    let start = Instant::now();
    let report = match settings.search {
        Search::Lbfgs => {
            let mut objective = objective;
            let mut search = lbfgs;
            let r = drive(
                settings.method,
                kind,
                domain,
                &mut objective,
                sites,
                &config,
                &mut rng,
                &mut search,
                &mut memory,
                state,
                &mut watch,
                &mut save,
            )?;
            objective.canonical(sites);
            r
        }
        Search::Hybrid => {
            let mut hf = vec![0.0; Hessian::f64_len(n)];
            let mut hu = vec![0; Hessian::u32_len(n)];
            let mut objective =
                CvtHessianObjective::new(objective, Hessian::new(&mut hf, &mut hu))?;
            let mut nbuf = vec![0.0; NewtonMemory::f64_len(2 * n)];
            let mut search = HybridSearch {
                lbfgs,
                newton: NewtonMemory::new(&mut nbuf, 2 * n)?,
                newton_config: NewtonConfig::new(),
                switch_eps: crate::local::HYBRID_SWITCH_EPS,
            };
            let r = drive(
                settings.method,
                kind,
                domain,
                &mut objective,
                sites,
                &config,
                &mut rng,
                &mut search,
                &mut memory,
                state,
                &mut watch,
                &mut save,
            )?;
            objective.canonical(sites);
            r
        }
    };
    let wall_s = start.elapsed().as_secs_f64();
    let (evaluation, quality) = crate::problem::Evaluator::new(n)
        .with_threads(Arc::clone(&settings.threads))
        .evaluate_quality(domain, kind.clone(), sites)?;
    Ok(GlobalOutcome {
        report,
        evaluation,
        quality,
        trace: trace.into_inner(),
        wall_s,
    })
}

/// Runs `method` with the local search `search`.
#[allow(clippy::too_many_arguments)]
fn drive<O, L, B, C>(
    method: GlobalMethod,
    kind: &DensityKind,
    domain: &Domain<'_>,
    objective: &mut O,
    sites: &mut [f64],
    config: &McmConfig,
    rng: &mut CountingRng,
    search: &mut L,
    memory: &mut McmMemory<'_>,
    resume: Option<&McmState>,
    observer: &mut B,
    checkpoint: &mut C,
) -> Result<McmReport, Error>
where
    O: Perturbable,
    L: LocalSearch<O>,
    B: Observer,
    C: gersho_core::mcm::Checkpoint<CountingRng>,
{
    match method {
        GlobalMethod::Mcm | GlobalMethod::Descent => mcm_checkpointed(
            objective, sites, config, rng, search, memory, resume, observer, checkpoint,
        ),
        GlobalMethod::Multistart => multistart_checkpointed(
            objective,
            sites,
            config,
            rng,
            |rng: &mut CountingRng, x: &mut [f64]| {
                crate::problem::sample_by_density(domain, kind, rng, x)
            },
            search,
            memory,
            resume,
            observer,
            checkpoint,
        ),
    }
}

/// Intermediate and polish tolerances: `updates` for every update (Lu "Fast": ‖∇F‖/‖X‖ ≤
/// 1e-7), `polish` for the best minimiser.
pub fn set_tolerances(config: &mut McmConfig, updates: (f64, f64), polish: (f64, f64)) {
    fn apply(c: &mut LbfgsConfig, (eps, grad_rel): (f64, f64)) {
        c.tol_eps = eps;
        c.tol_grad_rel = grad_rel;
    }
    apply(&mut config.intermediate, updates);
    apply(&mut config.polish, polish);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intermediate_rule_lengthens_the_reach_by_density_only_for_loose_updates() {
        let fast = McmConfig::new();
        let reach = |density: &DensityKind| {
            intermediate_quadrature_rule(&fast, density).map(|rule| (rule.order(), rule.reach()))
        };
        let order = QuadratureRule::default().order();
        assert_eq!(reach(&DensityKind::Uniform), None);
        assert_eq!(
            reach(&DensityKind::Rho1),
            Some((order, RHO1_INTERMEDIATE_QUADRATURE_REACH))
        );
        assert_eq!(
            reach(&DensityKind::Rho2),
            Some((order, INTERMEDIATE_QUADRATURE_REACH))
        );
        // Updates minimised to Lu's final tolerance ("Full") keep the default rule.
        let mut full = fast;
        full.intermediate = full.polish;
        assert!(intermediate_quadrature_rule(&full, &DensityKind::Rho1).is_none());
    }
}
