//! Monte Carlo with Minimization (Lu, Sun, Pan, Wang 2012, §4) and its two baselines.
//!
//! MCM hops between local minimisers: perturb the current minimiser `X` to
//! `x_i + h·w_i·r_i` (`r_i` uniform in `[−1,1]²`, `w_i` the mean length of the segments from
//! site `i` to its Voronoi vertices, §4.4), minimise locally to `X*`, accept `X*` by the
//! Metropolis rule at temperature `T_k` (§4, the update), and keep the best minimiser seen.
//! `T_0 = −ΔF̄ / ln P_0` with `ΔF̄` the mean increase over a few neighbouring minimisers of
//! the start and `P_0 = 0.8` (§4.2); cooling `T_k = T_0 (1 − k/K)^6` or `T_{k+1} = α T_k`
//! (§4.3). The intermediate minimisations may stop early (Lu: ‖∇F‖/‖X‖ ≤ 1e-7) and the best
//! minimiser is polished at the end (1e-12) — Lu's "Fast" variant; giving both stages the
//! same tolerance is the full variant.
//!
//! The baselines of Lu §5.5 share the budget of `K` local minimisations: *descent* is MCM
//! that accepts only decreases ([`Acceptance::Descent`]), *multistart* ([`multistart`])
//! minimises `K` fresh random starts and keeps the best.
//!
//! A perturbed site that would leave Ω is redrawn (up to [`MAX_REDRAWS`] times, then left
//! where it was), so a proposal never stacks sites on the boundary by projection.
//! Beyond Lu: with [`McmConfig::relocation`] `= p > 0`, each update is with probability `p`
//! a relocation instead ([`mod@crate::relocation`]: one site moved from a cell of low energy to
//! the largest hole by a cell of high energy), judged by the same minimisation and Metropolis
//! rule.
//! Every random number comes from the caller's RNG, in a fixed order: same seed, same bits.
//!
//! A run can be saved between two updates and resumed ([`mcm_checkpointed`],
//! [`multistart_checkpointed`]): a [`Checkpoint`] sees the run's [`McmState`], its
//! [`McmMemory`] (current and best minimisers, scales) and the RNG after the start and after
//! every update; a run resumed from them (and from the RNG in the same state) performs the
//! same floating-point operations as the uninterrupted one, so it ends with the same bits.

use core::ops::ControlFlow;

use glam::DVec2;
use rand_core::Rng;

use crate::density::Density;
use crate::error::Error;
use crate::executor::Executor;
use crate::lbfgs::{minimize, LbfgsConfig, LbfgsMemory, Report, Termination};
use crate::newton::{minimize_hybrid, NewtonConfig, NewtonMemory};
use crate::objective::HessianObjective;
use crate::objective::{CvtObjective, Objective};
use crate::observer::{Event, Observer};
use crate::relocation::{choose_relocation, Relocation};
use crate::sampling::unit_f64;

/// Draws of `r_i` for one site before it is left unperturbed (its box mostly outside Ω).
pub const MAX_REDRAWS: usize = 32;

/// How the temperature falls over the `K` updates (Lu §4.3).
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cooling {
    /// `T_k = T_0 (1 − k/K)^r`; Lu's best is `r = 6`.
    Power(f64),
    /// `T_{k+1} = α T_k`, α in (0, 1) (Lu: empirically 0.8–0.9).
    Geometric(f64),
}

impl Cooling {
    /// The temperature of update `k` (from 0) of `total`.
    pub fn temperature(&self, t0: f64, k: usize, total: usize) -> f64 {
        match *self {
            Cooling::Power(r) => {
                let frac = 1.0 - k as f64 / total.max(1) as f64;
                t0 * libm::pow(frac.max(0.0), r)
            }
            Cooling::Geometric(alpha) => t0 * libm::pow(alpha, k as f64),
        }
    }

    fn is_valid(&self) -> bool {
        match *self {
            Cooling::Power(r) => r.is_finite() && r >= 0.0,
            Cooling::Geometric(a) => a.is_finite() && a > 0.0 && a <= 1.0,
        }
    }
}

/// Which proposals replace the current minimiser.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Acceptance {
    /// Decreases always, increases with probability `exp(−ΔF/T_k)` (MCM).
    Metropolis,
    /// Decreases only (Lu's descent baseline).
    Descent,
}

/// Settings of [`mcm`] and [`multistart`].
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct McmConfig {
    /// Updates `K` (local minimisations after the start).
    pub updates: usize,
    /// Perturbation magnitude `h` (Lu: 0.8 for ρ ≡ 1, 1.2 for ρ1, 0.6 for ρ2).
    pub h: f64,
    /// Cooling schedule.
    pub cooling: Cooling,
    /// Metropolis (MCM) or descent.
    pub acceptance: Acceptance,
    /// Probability `P_0` of accepting the mean increase at `T_0`.
    pub p0: f64,
    /// Neighbouring minimisers of the start sampled to calibrate `T_0`.
    pub calibration_samples: usize,
    /// A given `T_0` instead of the calibration.
    pub initial_temperature: Option<f64>,
    /// Local search of the start and of every update.
    pub intermediate: LbfgsConfig,
    /// Local search polishing the best minimiser at the end.
    pub polish: LbfgsConfig,
    /// Probability that an update proposes a relocation ([`mod@crate::relocation`]: the
    /// site of a low-energy cell moved to the largest hole by a high-energy cell) instead of
    /// Lu's perturbation; 0 (the default) is Lu's MCM and draws nothing for it. The
    /// calibration of `T_0` always uses Lu's perturbation.
    pub relocation: f64,
}

impl Default for McmConfig {
    fn default() -> Self {
        Self::new()
    }
}

impl McmConfig {
    /// Lu's settings for ρ ≡ 1: `K = 200`, `h = 0.8`, `T_k = T_0(1 − k/K)^6`, `P_0 = 0.8`,
    /// `T_0` from 10 neighbouring minimisers, L-BFGS to ‖∇F‖/‖X‖ ≤ 1e-7 per update and 1e-12
    /// for the final polish (the "Fast" columns of Lu Table 3).
    pub const fn new() -> Self {
        let mut intermediate = LbfgsConfig::new();
        intermediate.tol_eps = 0.0;
        intermediate.tol_grad_rel = 1e-7;
        let mut polish = intermediate;
        polish.tol_grad_rel = 1e-12;
        McmConfig {
            updates: 200,
            h: 0.8,
            cooling: Cooling::Power(6.0),
            acceptance: Acceptance::Metropolis,
            p0: 0.8,
            calibration_samples: 10,
            initial_temperature: None,
            intermediate,
            polish,
            relocation: 0.0,
        }
    }

    fn validate(&self) -> Result<(), Error> {
        let bad = |name| Err(Error::InvalidParameter { name });
        if !(self.h.is_finite() && self.h >= 0.0) {
            return bad("h");
        }
        if !self.cooling.is_valid() {
            return bad("cooling");
        }
        if !(self.relocation >= 0.0 && self.relocation <= 1.0) {
            return bad("relocation");
        }
        if !(self.p0 > 0.0 && self.p0 < 1.0) {
            return bad("p0");
        }
        if let Some(t) = self.initial_temperature {
            if !(t.is_finite() && t >= 0.0) {
                return bad("initial_temperature");
            }
        }
        Ok(())
    }
}

/// An objective whose variables are sites that MCM can perturb.
pub trait Perturbable: Objective {
    /// Coordinates per site (2 in the plane).
    fn site_dim(&self) -> usize {
        2
    }

    /// Writes each site's perturbation scale `w_i` at the last evaluated point.
    fn perturbation_scales(&self, w: &mut [f64]);

    /// True if a perturbed site may stand at `p` (inside Ω).
    fn admits(&self, p: &[f64]) -> bool;

    /// The relocation ([`mod@crate::relocation`]) that `draws` choose for `x`, the last
    /// evaluated point: which site moves and where to. `None` if there is none (then MCM
    /// proposes Lu's perturbation); objectives that cannot relocate (sites on a surface, a
    /// region) keep this default.
    fn relocation(&self, _x: &[f64], _draws: [f64; 2]) -> Option<Relocation> {
        None
    }
}

impl<D: Density, E: Executor> Perturbable for crate::objective::CvtHessianObjective<'_, '_, D, E> {
    fn perturbation_scales(&self, w: &mut [f64]) {
        self.first_order().perturbation_scales(w)
    }

    fn admits(&self, p: &[f64]) -> bool {
        self.first_order().admits(p)
    }

    fn relocation(&self, x: &[f64], draws: [f64; 2]) -> Option<Relocation> {
        self.first_order().relocation(x, draws)
    }
}

impl<D: Density, E: Executor> Perturbable for CvtObjective<'_, '_, D, E> {
    /// Lu §4.4: the mean length of the segments from the site to its cell's vertices.
    fn perturbation_scales(&self, w: &mut [f64]) {
        for (i, wi) in w.iter_mut().enumerate() {
            *wi = self.workspace().mean_spoke(i);
        }
    }

    /// Any point on a periodic domain (sites are wrapped), else a point of Ω.
    fn admits(&self, p: &[f64]) -> bool {
        self.domain().period().is_some() || self.domain().contains(DVec2::new(p[0], p[1]))
    }

    fn relocation(&self, x: &[f64], draws: [f64; 2]) -> Option<Relocation> {
        choose_relocation(self.domain(), x, self.workspace(), draws)
    }
}

/// The local search of a global method: minimises to the tolerances and limits of one stage
/// (`intermediate` or `polish` of [`McmConfig`]). Implemented by [`LbfgsMemory`] (Lu's
/// L-BFGS) and by [`HybridSearch`] (L-BFGS, then Newton near the minimum). After it returns,
/// the objective's last evaluation must be at the returned point (MCM reads `w_i` from it).
pub trait LocalSearch<O: Objective> {
    /// Minimises `objective` from `x` (overwritten with the result).
    ///
    /// # Errors
    /// Those of the minimiser.
    fn minimize_stage<B: Observer>(
        &mut self,
        objective: &mut O,
        x: &mut [f64],
        stage: &LbfgsConfig,
        observer: &mut B,
    ) -> Result<Report, Error>;
}

impl<O: Objective> LocalSearch<O> for LbfgsMemory<'_> {
    fn minimize_stage<B: Observer>(
        &mut self,
        objective: &mut O,
        x: &mut [f64],
        stage: &LbfgsConfig,
        observer: &mut B,
    ) -> Result<Report, Error> {
        minimize(objective, x, stage, self, observer)
    }
}

/// L-BFGS until ε ≤ `switch_eps`, then truncated Newton with the exact Hessian
/// ([`minimize_hybrid`]): the same minima as L-BFGS in a fraction of the evaluations at Lu's
/// tolerances (‖∇F‖/‖X‖ ≤ 1e-7, 1e-12).
pub struct HybridSearch<'a, 'b> {
    /// L-BFGS storage.
    pub lbfgs: LbfgsMemory<'a>,
    /// Newton storage.
    pub newton: NewtonMemory<'b>,
    /// Newton settings; tolerances and limits come from each stage.
    pub newton_config: NewtonConfig,
    /// ε at which L-BFGS hands over to Newton.
    pub switch_eps: f64,
}

impl<O: HessianObjective> LocalSearch<O> for HybridSearch<'_, '_> {
    fn minimize_stage<B: Observer>(
        &mut self,
        objective: &mut O,
        x: &mut [f64],
        stage: &LbfgsConfig,
        observer: &mut B,
    ) -> Result<Report, Error> {
        let mut newton = self.newton_config;
        newton.tol_eps = stage.tol_eps;
        newton.tol_grad_rel = stage.tol_grad_rel;
        newton.max_iterations = stage.max_iterations;
        newton.max_evaluations = stage.max_evaluations;
        minimize_hybrid(
            objective,
            x,
            stage,
            &newton,
            self.switch_eps,
            &mut self.lbfgs,
            &mut self.newton,
            observer,
        )
    }
}

/// Storage of [`mcm`] and [`multistart`]: the current and best minimisers and the current
/// perturbation scales, from a caller slice.
pub struct McmMemory<'a> {
    buf: &'a mut [f64],
    dim: usize,
}

impl<'a> McmMemory<'a> {
    /// `f64` elements needed for `dim` variables (`dim / 2` sites in the plane, `dim / 3` on
    /// a surface: the `dim / 2` scales cover both).
    pub const fn f64_len(dim: usize) -> usize {
        2 * dim + dim / 2
    }

    /// Storage over `buf`.
    ///
    /// # Errors
    /// [`Error::BufferTooSmall`] if `buf` is shorter than [`McmMemory::f64_len`].
    pub fn new(buf: &'a mut [f64], dim: usize) -> Result<Self, Error> {
        let needed = Self::f64_len(dim);
        if buf.len() < needed {
            return Err(Error::BufferTooSmall {
                needed,
                got: buf.len(),
            });
        }
        Ok(McmMemory { buf, dim })
    }

    fn split(&mut self) -> (&mut [f64], &mut [f64], &mut [f64]) {
        let (current, rest) = self.buf.split_at_mut(self.dim);
        let (best, rest) = rest.split_at_mut(self.dim);
        (current, best, &mut rest[..self.dim / 2])
    }

    /// The current minimiser (`dim` values).
    pub fn current(&self) -> &[f64] {
        &self.buf[..self.dim]
    }

    /// The best minimiser seen (`dim` values).
    pub fn best(&self) -> &[f64] {
        &self.buf[self.dim..2 * self.dim]
    }

    /// The perturbation scales `w_i` of the current minimiser (`dim / 2` values).
    pub fn scales(&self) -> &[f64] {
        &self.buf[2 * self.dim..2 * self.dim + self.dim / 2]
    }

    /// The current minimiser, the best one and the scales, to restore a saved run before
    /// [`mcm_checkpointed`] resumes it.
    pub fn parts_mut(&mut self) -> (&mut [f64], &mut [f64], &mut [f64]) {
        self.split()
    }
}

/// Where a run of [`mcm_checkpointed`] or [`multistart_checkpointed`] stands between two
/// updates: with the [`McmMemory`] and the RNG, everything needed to resume it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct McmState {
    /// Updates done.
    pub updates: usize,
    /// Proposals accepted so far.
    pub accepted: usize,
    /// The update that found the best minimiser (0: the start's).
    pub best_update: usize,
    /// Energy of the start's local minimiser.
    pub start_energy: f64,
    /// Energy of the current minimiser.
    pub current_energy: f64,
    /// Lowest energy seen.
    pub best_energy: f64,
    /// `T_0` (0 for descent and multistart).
    pub initial_temperature: f64,
    /// L-BFGS iterations so far.
    pub iterations: usize,
    /// Objective evaluations so far.
    pub evaluations: usize,
    /// Proposals that could not be evaluated so far.
    pub failed: usize,
    /// Updates that proposed a relocation so far ([`McmConfig::relocation`]).
    pub relocations: usize,
}

/// Saves a run between two updates (see [`mcm_checkpointed`]); returning
/// `ControlFlow::Break(())` stops the run there (the best so far is still polished).
/// Implemented for `()` (saves nothing) and for closures.
pub trait Checkpoint<R: ?Sized> {
    /// Called after the start's minimisation and `T_0`'s calibration, and after every update
    /// that was not interrupted, with the state, the memory and the RNG as a resumed run must
    /// find them.
    fn save(&mut self, _state: &McmState, _memory: &McmMemory<'_>, _rng: &R) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

impl<R: ?Sized> Checkpoint<R> for () {}

impl<R: ?Sized, F: FnMut(&McmState, &McmMemory<'_>, &R) -> ControlFlow<()>> Checkpoint<R> for F {
    fn save(&mut self, state: &McmState, memory: &McmMemory<'_>, rng: &R) -> ControlFlow<()> {
        self(state, memory, rng)
    }
}

/// What a run of [`mcm`] or [`multistart`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct McmReport {
    /// Updates done (`K`, fewer if interrupted).
    pub updates: usize,
    /// Proposals that replaced the current minimiser.
    pub accepted: usize,
    /// The update (from 1) that found the best minimiser; 0 if it is the start's.
    pub best_update: usize,
    /// Energy of the start's local minimiser.
    pub start_energy: f64,
    /// Best energy before the polish.
    pub best_energy: f64,
    /// Initial temperature `T_0` (0 for descent and multistart).
    pub initial_temperature: f64,
    /// Proposals whose minimisation could not be evaluated (two sites met) and were rejected.
    pub failed: usize,
    /// Updates that proposed a relocation instead of Lu's perturbation.
    pub relocations: usize,
    /// L-BFGS iterations in all.
    pub iterations: usize,
    /// Objective evaluations in all (calibration included).
    pub evaluations: usize,
    /// The polish of the best minimiser: the final energy, ε and ‖∇F‖/‖X‖.
    pub polish: Report,
    /// True if the observer stopped the run (the best so far was still polished).
    pub interrupted: bool,
}

/// How the drivers make proposals: `propose(objective, current, scales, rng, x)` writes one
/// into `x` from the current minimiser; before it, `relocate(objective, current, rng, x,
/// tally)` may write a relocation there instead (true if it did); `rescale` refreshes the
/// scales of an accepted minimiser (the objective's last evaluation is at it).
struct Proposals<P, Q, S> {
    propose: P,
    relocate: Q,
    rescale: S,
}

/// Writes into `x` the relocation of `current` that two draws of `rng` choose, if there is
/// one ([`Perturbable::relocation`]). The objective's last evaluation may be that of a
/// rejected proposal, so `current` is evaluated first (one evaluation, `x` its gradient's
/// scratch).
fn relocate<O: Perturbable, R: Rng + ?Sized>(
    objective: &mut O,
    current: &[f64],
    rng: &mut R,
    x: &mut [f64],
    tally: &mut Tally,
) -> Result<bool, Error> {
    objective.evaluate(current, x)?;
    tally.evaluations += 1;
    let draws = [unit_f64(rng), unit_f64(rng)];
    let Some(r) = objective.relocation(current, draws) else {
        return Ok(false);
    };
    let sd = objective.site_dim();
    x.copy_from_slice(current);
    x[sd * r.site] = r.to.x;
    x[sd * r.site + 1] = r.to.y;
    Ok(true)
}

/// Running totals shared by the drivers.
struct Tally {
    iterations: usize,
    evaluations: usize,
    failed: usize,
}

impl Tally {
    fn add(&mut self, r: &Report) {
        self.iterations += r.iterations;
        self.evaluations += r.evaluations;
    }
}

/// One local minimisation of a proposal; `None` if two sites met (a rejected proposal).
fn local<O: Objective, L: LocalSearch<O>, B: Observer>(
    objective: &mut O,
    x: &mut [f64],
    config: &LbfgsConfig,
    search: &mut L,
    observer: &mut B,
    tally: &mut Tally,
) -> Result<Option<Report>, Error> {
    match search.minimize_stage(objective, x, config, observer) {
        Ok(r) => {
            tally.add(&r);
            Ok(Some(r))
        }
        Err(Error::DuplicateSites { .. }) => {
            tally.failed += 1;
            Ok(None)
        }
        Err(e) => Err(e),
    }
}

/// Writes `current` perturbed by `h·w_i·r_i` into `x` (Lu §4.4), redrawing sites that leave Ω.
fn perturb<O: Perturbable, R: Rng + ?Sized>(
    objective: &O,
    current: &[f64],
    scales: &[f64],
    h: f64,
    rng: &mut R,
    x: &mut [f64],
) {
    let sd = objective.site_dim();
    let mut trial = [0.0f64; 3];
    for (i, (site, out)) in current
        .chunks_exact(sd)
        .zip(x.chunks_exact_mut(sd))
        .enumerate()
    {
        out.copy_from_slice(site);
        let radius = h * scales[i];
        if !(radius > 0.0 && radius.is_finite()) {
            continue;
        }
        for _ in 0..MAX_REDRAWS {
            for c in 0..sd {
                trial[c] = site[c] + radius * (2.0 * unit_f64(rng) - 1.0);
            }
            if objective.admits(&trial[..sd]) {
                out.copy_from_slice(&trial[..sd]);
                break;
            }
        }
    }
}

/// Minimises `x` (the start, projected into Ω first as [`minimize`] does) with
/// `config.intermediate`, then runs Lu's MCM (or descent) for
/// `config.updates` updates; `x` ends as the best minimiser seen, polished with
/// `config.polish`. The observer sees every L-BFGS iteration and an [`Event::Update`] after
/// every update; breaking stops the run (the best so far is still polished and returned).
///
/// # Errors
/// Invalid settings ([`Error::InvalidParameter`]), buffers too small, or an evaluation error
/// of the start (a proposal that cannot be evaluated is only rejected).
pub fn mcm<O: Perturbable, L: LocalSearch<O>, R: Rng + ?Sized, B: Observer>(
    objective: &mut O,
    x: &mut [f64],
    config: &McmConfig,
    rng: &mut R,
    search: &mut L,
    memory: &mut McmMemory<'_>,
    observer: &mut B,
) -> Result<McmReport, Error> {
    mcm_checkpointed(
        objective,
        x,
        config,
        rng,
        search,
        memory,
        None,
        observer,
        &mut (),
    )
}

/// [`mcm`] with checkpoints: `checkpoint` is offered the run's state after the start (and
/// the calibration of `T_0`) and after every update. With `resume` = a saved state, the start
/// and the calibration are skipped and the updates go on from that state: `memory` must then
/// hold the saved current and best minimisers and scales ([`McmMemory::parts_mut`]), `rng`
/// must be in the saved state, and `config` the same as the saved run's; `x` need only have
/// the right length. The resumed run ends with the same bits as the uninterrupted one.
///
/// # Errors
/// As [`mcm`].
#[allow(clippy::too_many_arguments)]
pub fn mcm_checkpointed<O, L, R, B, C>(
    objective: &mut O,
    x: &mut [f64],
    config: &McmConfig,
    rng: &mut R,
    search: &mut L,
    memory: &mut McmMemory<'_>,
    resume: Option<&McmState>,
    observer: &mut B,
    checkpoint: &mut C,
) -> Result<McmReport, Error>
where
    O: Perturbable,
    L: LocalSearch<O>,
    R: Rng + ?Sized,
    B: Observer,
    C: Checkpoint<R>,
{
    let (h, p_relocation) = (config.h, config.relocation);
    let proposals = Proposals {
        propose: |o: &O, current: &[f64], scales: &[f64], rng: &mut R, x: &mut [f64]| {
            perturb(o, current, scales, h, rng, x)
        },
        relocate: |o: &mut O, current: &[f64], rng: &mut R, x: &mut [f64], tally: &mut Tally| {
            // Lu's MCM (probability 0) draws nothing here: its stream is unchanged.
            if p_relocation > 0.0 && unit_f64(rng) < p_relocation {
                relocate(o, current, rng, x, tally)
            } else {
                Ok(false)
            }
        },
        rescale: |o: &O, scales: &mut [f64]| o.perturbation_scales(scales),
    };
    drive(
        objective,
        x,
        config,
        config.acceptance,
        rng,
        proposals,
        search,
        memory,
        resume,
        observer,
        checkpoint,
    )
}

/// Lu's multistart baseline: minimises `x` (the start) and `config.updates` fresh starts
/// drawn by `sample(rng, x)`, each with `config.intermediate`, and returns the best in `x`,
/// polished with `config.polish`. The observer sees the same events as in [`mcm`]
/// (`accepted` = the start improved the best; temperature 0). It is descent whose proposals
/// ignore the current minimiser.
///
/// # Errors
/// As [`mcm`]; a start that cannot be evaluated is skipped.
#[allow(clippy::too_many_arguments)]
pub fn multistart<O: Objective, L: LocalSearch<O>, R: Rng + ?Sized, S, B: Observer>(
    objective: &mut O,
    x: &mut [f64],
    config: &McmConfig,
    rng: &mut R,
    sample: S,
    search: &mut L,
    memory: &mut McmMemory<'_>,
    observer: &mut B,
) -> Result<McmReport, Error>
where
    S: FnMut(&mut R, &mut [f64]),
{
    multistart_checkpointed(
        objective,
        x,
        config,
        rng,
        sample,
        search,
        memory,
        None,
        observer,
        &mut (),
    )
}

/// [`multistart`] with checkpoints and resumption, as [`mcm_checkpointed`].
///
/// # Errors
/// As [`multistart`].
#[allow(clippy::too_many_arguments)]
pub fn multistart_checkpointed<O, L, R, S, B, C>(
    objective: &mut O,
    x: &mut [f64],
    config: &McmConfig,
    rng: &mut R,
    mut sample: S,
    search: &mut L,
    memory: &mut McmMemory<'_>,
    resume: Option<&McmState>,
    observer: &mut B,
    checkpoint: &mut C,
) -> Result<McmReport, Error>
where
    O: Objective,
    L: LocalSearch<O>,
    R: Rng + ?Sized,
    S: FnMut(&mut R, &mut [f64]),
    B: Observer,
    C: Checkpoint<R>,
{
    drive(
        objective,
        x,
        config,
        Acceptance::Descent,
        rng,
        Proposals {
            propose: |_: &O, _: &[f64], _: &[f64], rng: &mut R, x: &mut [f64]| sample(rng, x),
            relocate: |_: &mut O, _: &[f64], _: &mut R, _: &mut [f64], _: &mut Tally| Ok(false),
            rescale: |_: &O, _: &mut [f64]| {},
        },
        search,
        memory,
        resume,
        observer,
        checkpoint,
    )
}

/// The start of a run: minimises the start `x` and calibrates `T_0`. Returns the state after
/// it and whether the observer interrupted it.
#[allow(clippy::too_many_arguments)]
fn begin<O, L, R, P, S, B>(
    objective: &mut O,
    x: &mut [f64],
    config: &McmConfig,
    acceptance: Acceptance,
    rng: &mut R,
    propose: &mut P,
    rescale: &S,
    search: &mut L,
    memory: &mut McmMemory<'_>,
    observer: &mut B,
) -> Result<(McmState, bool), Error>
where
    O: Objective,
    L: LocalSearch<O>,
    R: Rng + ?Sized,
    P: FnMut(&O, &[f64], &[f64], &mut R, &mut [f64]),
    S: Fn(&O, &mut [f64]),
    B: Observer,
{
    let (current, best, scales) = memory.split();
    let mut tally = Tally {
        iterations: 0,
        evaluations: 0,
        failed: 0,
    };
    let start = search.minimize_stage(objective, x, &config.intermediate, observer)?;
    tally.add(&start);
    let mut interrupted = start.termination == Termination::Interrupted;
    current.copy_from_slice(x);
    best.copy_from_slice(x);
    rescale(objective, scales);
    let f_current = start.energy;
    let mut f_best = start.energy;

    let t0 = match (acceptance, config.initial_temperature) {
        (Acceptance::Descent, _) => 0.0,
        (Acceptance::Metropolis, Some(t)) => t,
        (Acceptance::Metropolis, None) if interrupted => 0.0,
        (Acceptance::Metropolis, None) => {
            // Lu §4.2: the mean increase over neighbouring minimisers of the start. Those that
            // happen to be lower still count as minimisers seen.
            let (mut rise, mut rises, mut change) = (0.0, 0usize, 0.0);
            for _ in 0..config.calibration_samples {
                propose(objective, current, scales, rng, x);
                let outcome = local(
                    objective,
                    x,
                    &config.intermediate,
                    search,
                    observer,
                    &mut tally,
                )?;
                let Some(r) = outcome else { continue };
                if r.termination == Termination::Interrupted {
                    interrupted = true;
                    break;
                }
                let df = r.energy - f_current;
                change += libm::fabs(df);
                if df > 0.0 {
                    rise += df;
                    rises += 1;
                }
                if r.energy < f_best {
                    f_best = r.energy;
                    best.copy_from_slice(x);
                }
            }
            let mean = if rises > 0 {
                rise / rises as f64
            } else {
                change / config.calibration_samples.max(1) as f64
            };
            -mean / libm::log(config.p0)
        }
    };
    let state = McmState {
        updates: 0,
        accepted: 0,
        best_update: 0,
        start_energy: start.energy,
        current_energy: f_current,
        best_energy: f_best,
        initial_temperature: t0,
        iterations: tally.iterations,
        evaluations: tally.evaluations,
        failed: tally.failed,
        relocations: 0,
    };
    Ok((state, interrupted))
}

/// The update loop shared by MCM, descent and multistart, with their [`Proposals`]. It
/// starts with [`begin`], or from `resume`.
///
/// The objective evaluates as for intermediate minimisations until the polish
/// ([`Objective::set_intermediate`]), and as usual again afterwards, errors included.
#[allow(clippy::too_many_arguments)]
fn drive<O, L, R, P, Q, S, B, C>(
    objective: &mut O,
    x: &mut [f64],
    config: &McmConfig,
    acceptance: Acceptance,
    rng: &mut R,
    proposals: Proposals<P, Q, S>,
    search: &mut L,
    memory: &mut McmMemory<'_>,
    resume: Option<&McmState>,
    observer: &mut B,
    checkpoint: &mut C,
) -> Result<McmReport, Error>
where
    O: Objective,
    L: LocalSearch<O>,
    R: Rng + ?Sized,
    P: FnMut(&O, &[f64], &[f64], &mut R, &mut [f64]),
    Q: FnMut(&mut O, &[f64], &mut R, &mut [f64], &mut Tally) -> Result<bool, Error>,
    S: Fn(&O, &mut [f64]),
    B: Observer,
    C: Checkpoint<R>,
{
    objective.set_intermediate(true);
    let report = drive_stages(
        objective, x, config, acceptance, rng, proposals, search, memory, resume, observer,
        checkpoint,
    );
    objective.set_intermediate(false);
    report
}

/// [`drive`] itself.
#[allow(clippy::too_many_arguments)]
fn drive_stages<O, L, R, P, Q, S, B, C>(
    objective: &mut O,
    x: &mut [f64],
    config: &McmConfig,
    acceptance: Acceptance,
    rng: &mut R,
    proposals: Proposals<P, Q, S>,
    search: &mut L,
    memory: &mut McmMemory<'_>,
    resume: Option<&McmState>,
    observer: &mut B,
    checkpoint: &mut C,
) -> Result<McmReport, Error>
where
    O: Objective,
    L: LocalSearch<O>,
    R: Rng + ?Sized,
    P: FnMut(&O, &[f64], &[f64], &mut R, &mut [f64]),
    Q: FnMut(&mut O, &[f64], &mut R, &mut [f64], &mut Tally) -> Result<bool, Error>,
    S: Fn(&O, &mut [f64]),
    B: Observer,
    C: Checkpoint<R>,
{
    let Proposals {
        mut propose,
        mut relocate,
        rescale,
    } = proposals;
    config.validate()?;
    check_sizes(objective, x, memory)?;
    let (mut state, mut interrupted) = match resume {
        Some(saved) => {
            if saved.updates > config.updates {
                return Err(Error::InvalidParameter { name: "resume" });
            }
            (*saved, false)
        }
        None => {
            let (state, interrupted) = begin(
                objective,
                x,
                config,
                acceptance,
                rng,
                &mut propose,
                &rescale,
                search,
                memory,
                observer,
            )?;
            if !interrupted && checkpoint.save(&state, memory, rng).is_break() {
                (state, true)
            } else {
                (state, interrupted)
            }
        }
    };
    let t0 = state.initial_temperature;
    let mut tally = Tally {
        iterations: state.iterations,
        evaluations: state.evaluations,
        failed: state.failed,
    };
    while state.updates < config.updates && !interrupted {
        let (current, best, scales) = memory.split();
        let temperature = config
            .cooling
            .temperature(t0, state.updates, config.updates);
        if relocate(objective, current, rng, x, &mut tally)? {
            state.relocations += 1;
        } else {
            propose(objective, current, scales, rng, x);
        }
        let outcome = local(
            objective,
            x,
            &config.intermediate,
            search,
            observer,
            &mut tally,
        )?;
        state.updates += 1;
        let energy = match outcome {
            Some(r) if r.termination == Termination::Interrupted => {
                interrupted = true;
                f64::INFINITY
            }
            Some(r) => r.energy,
            None => f64::INFINITY,
        };
        // Lu §4: decreases always; increases with probability exp(−ΔF/T_k).
        let df = energy - state.current_energy;
        let take = df < 0.0
            || (acceptance == Acceptance::Metropolis
                && energy.is_finite()
                && temperature > 0.0
                && libm::exp(-df / temperature) > unit_f64(rng));
        if take {
            state.accepted += 1;
            current.copy_from_slice(x);
            state.current_energy = energy;
            rescale(objective, scales);
        }
        if energy < state.best_energy {
            state.best_energy = energy;
            best.copy_from_slice(x);
            state.best_update = state.updates;
        }
        let event = Event::Update {
            update: state.updates,
            temperature,
            energy,
            accepted: take,
            current: state.current_energy,
            best: state.best_energy,
        };
        if observer.observe(&event).is_break() {
            interrupted = true;
        }
        state.iterations = tally.iterations;
        state.evaluations = tally.evaluations;
        state.failed = tally.failed;
        // An update cut short by the observer is no state to resume from.
        if !interrupted && checkpoint.save(&state, memory, rng).is_break() {
            interrupted = true;
        }
    }
    x.copy_from_slice(memory.best());
    finish(
        objective,
        x,
        config,
        search,
        &mut tally,
        &state,
        interrupted,
    )
}

fn check_sizes<O: Objective>(
    objective: &O,
    x: &[f64],
    memory: &McmMemory<'_>,
) -> Result<(), Error> {
    let dim = objective.dim();
    if x.len() != dim || memory.dim != dim {
        return Err(Error::BufferTooSmall {
            needed: dim,
            got: x.len().min(memory.dim),
        });
    }
    Ok(())
}

/// Polishes the best minimiser (in `x`) and completes the report. The polish is not watched
/// (it is short, and must run even after an interruption).
fn finish<O: Objective, L: LocalSearch<O>>(
    objective: &mut O,
    x: &mut [f64],
    config: &McmConfig,
    search: &mut L,
    tally: &mut Tally,
    state: &McmState,
    interrupted: bool,
) -> Result<McmReport, Error> {
    objective.set_intermediate(false);
    let polish = search.minimize_stage(objective, x, &config.polish, &mut |_: &Event| {
        ControlFlow::Continue(())
    })?;
    tally.add(&polish);
    Ok(McmReport {
        updates: state.updates,
        accepted: state.accepted,
        best_update: state.best_update,
        start_energy: state.start_energy,
        best_energy: state.best_energy,
        initial_temperature: state.initial_temperature,
        failed: tally.failed,
        relocations: state.relocations,
        iterations: tally.iterations,
        evaluations: tally.evaluations,
        polish,
        interrupted,
    })
}
