//! L-BFGS (Liu & Nocedal 1989) with a strong-Wolfe line search, in caller storage.
//!
//! Lu 2012 §4 and Ye 2019 use L-BFGS (Liu et al. 2009 for CVT) as the local search. Here:
//! history length `m` (default 7), the two-loop recursion with the scaling
//! preconditioned initial matrix `H0 = γP` ([`Objective::precondition`], `γ = sᵀy / yᵀPy`),
//! and the bracket-and-zoom line search of Nocedal & Wright (Algorithms 3.5
//! and 3.6) with safeguarded cubic interpolation, on the projected path
//! `x(α) = P(x + α d)` (see [`crate::objective`]). Every sum runs in index order, so a run
//! is bit-for-bit repeatable.
//!
//! Accepted steps satisfy the sufficient-decrease condition — or, where the energy's change is
//! at rounding level, Hager & Zhang's approximate Wolfe conditions — so the energy never
//! increases by more than its own rounding error ([`ROUNDING`], relative).
//! A line search that finds no decrease is retried once along the steepest descent with the
//! history cleared; if that fails too the run ends with [`Termination::LineSearchFailed`]:
//! a reported reason, never a panic or a NaN.

use core::ops::ControlFlow;

use crate::error::Error;
use crate::objective::Objective;
use crate::observer::{Event, Observer};
use crate::vector::{axpy_dot, axpy_dot_from, axpy_negate_dot, dot, scale_dot};

/// Why a local minimisation stopped.
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Termination {
    /// ε ≤ the ε tolerance (SPEC §5).
    EpsTolerance,
    /// Lu's ‖∇F‖/‖X‖ ≤ its tolerance.
    GradientTolerance,
    /// The iteration limit was reached.
    MaxIterations,
    /// The evaluation limit was reached.
    MaxEvaluations,
    /// Neither the energy (relative decrease 1e-15) nor the best gradient norm (by 0.1%)
    /// improved for [`STALL_WINDOW`] iterations.
    Stalled,
    /// No step along the steepest descent decreased the energy.
    LineSearchFailed,
    /// The observer asked to stop.
    Interrupted,
}

impl Termination {
    /// A short lower-case name for reports.
    pub fn name(&self) -> &'static str {
        match self {
            Self::EpsTolerance => "eps_tolerance",
            Self::GradientTolerance => "gradient_tolerance",
            Self::MaxIterations => "max_iterations",
            Self::MaxEvaluations => "max_evaluations",
            Self::Stalled => "stalled",
            Self::LineSearchFailed => "line_search_failed",
            Self::Interrupted => "interrupted",
        }
    }

    /// True if a tolerance was met.
    pub fn converged(&self) -> bool {
        matches!(self, Self::EpsTolerance | Self::GradientTolerance)
    }
}

/// What a local minimisation did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Report {
    /// Why it stopped.
    pub termination: Termination,
    /// Accepted iterations.
    pub iterations: usize,
    /// Objective evaluations.
    pub evaluations: usize,
    /// The final energy.
    pub energy: f64,
    /// The final ε.
    pub eps: f64,
    /// The final ‖∇F‖/‖X‖.
    pub grad_rel: f64,
}

/// Settings of [`minimize`].
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LbfgsConfig {
    /// History length `m`.
    pub memory: usize,
    /// Stop when ε ≤ this (0 disables).
    pub tol_eps: f64,
    /// Stop when ‖∇F‖/‖X‖ ≤ this (0 disables); Lu's criterion.
    pub tol_grad_rel: f64,
    /// Most iterations.
    pub max_iterations: usize,
    /// Most objective evaluations.
    pub max_evaluations: usize,
    /// Sufficient-decrease constant of the Wolfe conditions.
    pub c1: f64,
    /// Curvature constant of the strong Wolfe conditions.
    pub c2: f64,
    /// Most evaluations in one line search.
    pub max_line_search: usize,
}

impl Default for LbfgsConfig {
    fn default() -> Self {
        Self::new()
    }
}

impl LbfgsConfig {
    /// m = 7, ε ≤ 1e-6, no gradient tolerance, 100,000 iterations and 200,000 evaluations,
    /// c1 = 1e-4, c2 = 0.9, 30 evaluations per line search.
    pub const fn new() -> Self {
        LbfgsConfig {
            memory: 7,
            tol_eps: 1e-6,
            tol_grad_rel: 0.0,
            max_iterations: 100_000,
            max_evaluations: 200_000,
            c1: 1e-4,
            c2: 0.9,
            max_line_search: 30,
        }
    }
}

/// L-BFGS storage for `dim` variables and history `m`, from a caller slice.
pub struct LbfgsMemory<'a> {
    buf: &'a mut [f64],
    dim: usize,
    m: usize,
}

impl<'a> LbfgsMemory<'a> {
    /// `f64` elements needed.
    pub const fn f64_len(dim: usize, m: usize) -> usize {
        4 * dim + 2 * m * dim + 2 * m
    }

    /// Storage over `buf`.
    ///
    /// # Errors
    /// [`Error::BufferTooSmall`] if `buf` is shorter than [`LbfgsMemory::f64_len`], and also
    /// for `m = 0`.
    pub fn new(buf: &'a mut [f64], dim: usize, m: usize) -> Result<Self, Error> {
        let needed = Self::f64_len(dim, m.max(1));
        if buf.len() < needed || m == 0 {
            return Err(Error::BufferTooSmall {
                needed,
                got: buf.len(),
            });
        }
        Ok(LbfgsMemory { buf, dim, m })
    }
}

/// How far an accepted step may raise the energy: its own rounding (a few ulps of a sum of
/// `n` cell energies), below which F cannot tell a decrease from an increase. Near a minimum
/// the line search then goes by the gradient alone (approximate Wolfe), as CG_DESCENT does.
pub const ROUNDING: f64 = 8.0 * f64::EPSILON;

/// Iterations without progress after which a run is [`Termination::Stalled`].
pub const STALL_WINDOW: usize = 50;

/// One point of the line search: step, value and directional derivative.
#[derive(Clone, Copy)]
struct Sample {
    alpha: f64,
    f: f64,
    df: f64,
}

/// Minimises `objective` from `x` (overwritten with the result).
///
/// Trial points of the line search are evaluated by [`Objective::evaluate_trial`]; the
/// objective's last evaluation on return is a complete one ([`Objective::evaluate`]) at the
/// returned `x`, so its state (a [`crate::CvtObjective`]'s workspace) describes the result.
/// That costs one more evaluation where the accepted trial was not complete, counted in
/// [`Report::evaluations`].
///
/// # Errors
/// A buffer too small, or an error of the objective at an accepted point (at a trial point a
/// [`Error::DuplicateSites`], from two sites projected onto one boundary point, only shortens
/// the step).
pub fn minimize<O: Objective, B: Observer>(
    objective: &mut O,
    x: &mut [f64],
    config: &LbfgsConfig,
    memory: &mut LbfgsMemory<'_>,
    observer: &mut B,
) -> Result<Report, Error> {
    let dim = objective.dim();
    if x.len() != dim || memory.dim != dim {
        return Err(Error::BufferTooSmall {
            needed: dim,
            got: x.len().min(memory.dim),
        });
    }
    let m = memory.m.min(config.memory.max(1));
    let (g, rest) = memory.buf.split_at_mut(dim);
    let (d, rest) = rest.split_at_mut(dim);
    let (xt, rest) = rest.split_at_mut(dim);
    let (gt, rest) = rest.split_at_mut(dim);
    let (s_hist, rest) = rest.split_at_mut(memory.m * dim);
    let (y_hist, rest) = rest.split_at_mut(memory.m * dim);
    let (rho, alpha_hist) = rest.split_at_mut(memory.m);

    objective.project(x);
    objective.retract(x);
    let mut f = objective.evaluate(x, g)?;
    let mut evaluations = 1usize;
    let mut iterations = 0usize;
    let mut history = 0usize; // pairs stored
    let mut newest = 0usize; // slot of the newest pair
                             // The gradient norm of L-BFGS is not monotone, so the stall window is long.
    let mut progress = Progress::new(STALL_WINDOW);
    let mut steepest_retry = false;
    let report = |t: Termination, it: usize, ev: usize, o: &O| {
        let e = o.last();
        Report {
            termination: t,
            iterations: it,
            evaluations: ev,
            energy: e.energy,
            eps: e.eps,
            grad_rel: e.grad_rel,
        }
    };
    // False while the objective's last evaluation is a rejected trial rather than `x` (after
    // a failed line search that is retried along the steepest descent): a report must then
    // re-evaluate `x`, so that its figures are those of the point returned.
    let mut last_at_x = true;
    if let Some(t) = converged(objective, config) {
        return Ok(report(t, 0, evaluations, objective));
    }
    loop {
        if iterations >= config.max_iterations {
            settle(objective, x, g, last_at_x, &mut evaluations)?;
            return Ok(report(
                Termination::MaxIterations,
                iterations,
                evaluations,
                objective,
            ));
        }
        // Direction by the two-loop recursion (newest pair first, then oldest first), from
        // d = g. Each update is fused with the next pair's dot product, the first with the
        // copy of g, the last with the sign and the slope (the same bits, fewer passes).
        let pair = |j: usize| {
            let slot = (newest + m - j) % m;
            (slot, slot * dim..(slot + 1) * dim)
        };
        if history > 0 {
            let mut sd = dot(&s_hist[pair(0).1], g);
            for j in 0..history {
                let (slot, r) = pair(j);
                let a = rho[slot] * sd;
                alpha_hist[slot] = a;
                let y = &y_hist[r];
                let next = &s_hist[pair((j + 1) % history).1];
                if j == 0 {
                    sd = axpy_dot_from(d, g, a, y, next);
                } else {
                    sd = axpy_dot(d, a, y, next);
                }
            }
        } else {
            d.copy_from_slice(g);
        }
        // Initial inverse Hessian H0 = γ·P, with the objective's preconditioner P (for the CVT
        // energy the Lloyd scaling 1/(2 m_i), SPEC §6) and γ = sᵀy / yᵀPy.
        objective.precondition(d);
        let mut yd = 0.0;
        if history > 0 {
            let s = &s_hist[newest * dim..(newest + 1) * dim];
            let y = &y_hist[newest * dim..(newest + 1) * dim];
            gt.copy_from_slice(y);
            objective.precondition(gt);
            let gamma = dot(s, y) / dot(y, gt);
            // d += s·(a − b) is d − (b − a)·s, bit for bit.
            yd = scale_dot(d, gamma, &y_hist[pair(history - 1).1]);
            for j in (1..history).rev() {
                let (slot, r) = pair(j);
                let (a, b) = (alpha_hist[slot], rho[slot] * yd);
                yd = axpy_dot(d, b - a, &s_hist[r], &y_hist[pair(j - 1).1]);
            }
        }
        let mut df0 = if history > 0 {
            let (slot, r) = pair(0);
            let (a, b) = (alpha_hist[slot], rho[slot] * yd);
            axpy_negate_dot(d, a - b, &s_hist[r], g)
        } else {
            for v in d.iter_mut() {
                *v = -*v;
            }
            dot(g, d)
        };
        if df0.is_nan() || df0 >= 0.0 || !df0.is_finite() {
            // Not a descent direction (rounding, or a stale history): preconditioned steepest
            // descent.
            history = 0;
            d.copy_from_slice(g);
            objective.precondition(d);
            for v in d.iter_mut() {
                *v = -*v;
            }
            df0 = dot(g, d);
            if df0.is_nan() || df0 >= 0.0 {
                settle(objective, x, g, last_at_x, &mut evaluations)?;
                return Ok(report(
                    Termination::Stalled,
                    iterations,
                    evaluations,
                    objective,
                ));
            }
        }
        let alpha0 = if history == 0 {
            objective.initial_step()
        } else {
            1.0
        };
        let budget = config.max_evaluations.saturating_sub(evaluations);
        if budget == 0 {
            // Over the budget by one if `x` must be re-evaluated for its figures.
            settle(objective, x, g, last_at_x, &mut evaluations)?;
            return Ok(report(
                Termination::MaxEvaluations,
                iterations,
                evaluations,
                objective,
            ));
        }
        let search = line_search(
            objective,
            x,
            d,
            xt,
            gt,
            Sample {
                alpha: 0.0,
                f,
                df: df0,
            },
            alpha0,
            config,
            budget.min(config.max_line_search),
        )?;
        evaluations += search.evaluations;
        let Some(step) = search.step else {
            if history > 0 && !steepest_retry {
                history = 0;
                steepest_retry = true;
                last_at_x = search.evaluations == 0;
                continue;
            }
            let t = if evaluations >= config.max_evaluations {
                Termination::MaxEvaluations
            } else {
                Termination::LineSearchFailed
            };
            // The line search evaluated trials (its budget is at least one): re-evaluate `x`.
            settle(objective, x, g, false, &mut evaluations)?;
            return Ok(report(t, iterations, evaluations, objective));
        };
        steepest_retry = false;
        last_at_x = true;
        let mut f_new = step.f;
        if objective.retract(xt) {
            let (retracted, spent) = retracted_step(objective, x, d, step.alpha, f, xt, gt)?;
            evaluations += spent;
            let Some(value) = retracted else {
                settle(objective, x, g, false, &mut evaluations)?;
                return Ok(report(
                    Termination::Stalled,
                    iterations,
                    evaluations,
                    objective,
                ));
            };
            f_new = value;
        }
        // The new pair (s, y), kept only if it has positive curvature.
        let slot = if history == 0 { 0 } else { (newest + 1) % m };
        let (mut sy, mut yy) = (0.0, 0.0);
        {
            let s = &mut s_hist[slot * dim..(slot + 1) * dim];
            let y = &mut y_hist[slot * dim..(slot + 1) * dim];
            // (x, g) ← (xt, gt) in the same pass.
            for k in 0..dim {
                s[k] = xt[k] - x[k];
                y[k] = gt[k] - g[k];
                sy += s[k] * y[k];
                yy += y[k] * y[k];
                (x[k], g[k]) = (xt[k], gt[k]);
            }
        }
        if sy > 1e-300 && yy > 0.0 && sy.is_finite() {
            rho[slot] = 1.0 / sy;
            newest = slot;
            history = (history + 1).min(m);
        }
        let decrease = f - f_new;
        f = f_new;
        iterations += 1;
        let stop = progress.after_step(
            objective,
            observer,
            decrease,
            (iterations, evaluations),
            step.alpha,
            (config.tol_eps, config.tol_grad_rel, config.max_evaluations),
        );
        if let Some(t) = stop {
            settle(objective, x, g, true, &mut evaluations)?;
            return Ok(report(t, iterations, evaluations, objective));
        }
    }
}

/// Re-evaluates `x` unless the objective's last evaluation is already at it and complete
/// (not a trial's, [`Objective::last_is_complete`]), so that a report's figures and the
/// objective's state are those of the point returned; counts the evaluation.
fn settle<O: Objective>(
    objective: &mut O,
    x: &[f64],
    g: &mut [f64],
    last_at_x: bool,
    evaluations: &mut usize,
) -> Result<(), Error> {
    if !last_at_x || !objective.last_is_complete() {
        objective.evaluate(x, g)?;
        *evaluations += 1;
    }
    Ok(())
}

/// Progress of a local minimiser between accepted steps: the stall counter and the best
/// gradient norm so far. Shared by L-BFGS and Newton ([`crate::newton`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Progress {
    stalled: usize,
    best_grad: f64,
    /// Steps without improvement after which the run is stalled.
    window: usize,
}

impl Progress {
    pub(crate) fn new(window: usize) -> Self {
        Progress {
            stalled: 0,
            best_grad: f64::INFINITY,
            window,
        }
    }

    /// After an accepted step that lowered the energy by `decrease` (the objective's last
    /// evaluation is at the new point): tells the observer, then returns why to stop, if at
    /// all — interrupted, a tolerance (`tol_eps`, `tol_grad_rel`) met, stalled (neither the
    /// energy by 1e-15 relative nor the best gradient norm by 0.1% improved for `window`
    /// steps), or the evaluation budget spent.
    pub(crate) fn after_step<O: Objective, B: Observer>(
        &mut self,
        objective: &O,
        observer: &mut B,
        decrease: f64,
        (iterations, evaluations): (usize, usize),
        step: f64,
        (tol_eps, tol_grad_rel, max_evaluations): (f64, f64, usize),
    ) -> Option<Termination> {
        let e = objective.last();
        let improved =
            decrease > 1e-15 * libm::fabs(e.energy) || e.grad_norm < 0.999 * self.best_grad;
        self.best_grad = self.best_grad.min(e.grad_norm);
        self.stalled = if improved { 0 } else { self.stalled + 1 };
        let event = Event::Iteration {
            iteration: iterations,
            evaluations,
            energy: e.energy,
            eps: e.eps,
            grad_rel: e.grad_rel,
            step,
        };
        if let ControlFlow::Break(()) = observer.observe(&event) {
            return Some(Termination::Interrupted);
        }
        if let Some(t) = converged_by(objective, tol_eps, tol_grad_rel) {
            return Some(t);
        }
        if self.stalled >= self.window {
            return Some(Termination::Stalled);
        }
        if evaluations >= max_evaluations {
            return Some(Termination::MaxEvaluations);
        }
        None
    }
}

/// The tolerance the objective's last evaluation meets, if any (0 disables a tolerance).
pub(crate) fn converged_by<O: Objective>(
    o: &O,
    tol_eps: f64,
    tol_grad_rel: f64,
) -> Option<Termination> {
    let e = o.last();
    if tol_eps > 0.0 && e.eps <= tol_eps {
        Some(Termination::EpsTolerance)
    } else if tol_grad_rel > 0.0 && e.grad_rel <= tol_grad_rel {
        Some(Termination::GradientTolerance)
    } else {
        None
    }
}

fn converged<O: Objective>(o: &O, c: &LbfgsConfig) -> Option<Termination> {
    converged_by(o, c.tol_eps, c.tol_grad_rel)
}

struct SearchResult {
    /// The accepted step (its point and gradient are in `xt`, `gt`), if any.
    step: Option<Sample>,
    evaluations: usize,
}

/// Most halvings of an accepted step whose retraction raised the energy.
const RETRACT_HALVINGS: usize = 30;

/// After a line search accepted `x + α d` off the constraint manifold: the retracted point
/// (already in `xt`) if it lowers `f`, else the retraction of `x + (α/2^k) d` for the first
/// `k` that does (a retraction costs `O(|αd|²)` while the step gains `O(|αd|)`, so a short
/// enough step always pays, unless `x` is a minimum to rounding). Returns the energy of the
/// point left in `xt`, `gt` (`None` if no step paid) and the evaluations spent.
fn retracted_step<O: Objective>(
    o: &mut O,
    x: &[f64],
    d: &[f64],
    alpha: f64,
    f: f64,
    xt: &mut [f64],
    gt: &mut [f64],
) -> Result<(Option<f64>, usize), Error> {
    let mut alpha = alpha;
    let mut spent = 0;
    for halving in 0..=RETRACT_HALVINGS {
        if halving > 0 {
            alpha *= 0.5;
            for k in 0..x.len() {
                xt[k] = x[k] + alpha * d[k];
            }
            o.project(xt);
            o.retract(xt);
        }
        spent += 1;
        match o.evaluate(xt, gt) {
            Ok(value) if value < f => return Ok((Some(value), spent)),
            Ok(_) | Err(Error::DuplicateSites { .. }) => {}
            Err(e) => return Err(e),
        }
    }
    Ok((None, spent))
}

/// φ(α) = f(P(x + α d)) and φ'(α) ≈ ∇f·d, written into `xt`, `gt`. A trial point where two
/// sites were projected onto one counts as +∞ (the step is too long).
fn trial<O: Objective>(
    o: &mut O,
    x: &[f64],
    d: &[f64],
    alpha: f64,
    xt: &mut [f64],
    gt: &mut [f64],
) -> Result<Sample, Error> {
    for k in 0..x.len() {
        xt[k] = x[k] + alpha * d[k];
    }
    o.project(xt);
    match o.evaluate_trial(xt, gt) {
        Ok(f) if f.is_finite() => Ok(Sample {
            alpha,
            f,
            df: dot(gt, d),
        }),
        // A trial that makes two sites coincide, or carries a site of a region beyond its
        // frame, is a step too long: the line search backs off.
        Ok(_) | Err(Error::DuplicateSites { .. } | Error::RegionFrameBreached { .. }) => {
            Ok(Sample {
                alpha,
                f: f64::INFINITY,
                df: f64::NAN,
            })
        }
        Err(e) => Err(e),
    }
}

/// Strong-Wolfe line search (Nocedal & Wright, Algorithms 3.5 and 3.6).
#[allow(clippy::too_many_arguments)]
fn line_search<O: Objective>(
    o: &mut O,
    x: &[f64],
    d: &[f64],
    xt: &mut [f64],
    gt: &mut [f64],
    s0: Sample,
    alpha0: f64,
    c: &LbfgsConfig,
    budget: usize,
) -> Result<SearchResult, Error> {
    let mut evaluations = 0;
    let armijo = |s: &Sample| s.f <= s0.f + c.c1 * s.alpha * s0.df;
    // Strong Wolfe, or Hager & Zhang's approximate Wolfe conditions where the energy's change
    // is at rounding level (near a minimum F stops resolving the decrease that the gradient
    // still sees): no increase beyond rounding, and the slope between σφ'(0) and
    // (2δ − 1)φ'(0), δ = 0.1.
    let curvature = |s: &Sample| {
        let strong = armijo(s) && libm::fabs(s.df) <= -c.c2 * s0.df;
        let flat =
            s.f <= s0.f + ROUNDING * libm::fabs(s0.f) && s0.f - s.f <= 1e-12 * libm::fabs(s0.f);
        let approximate = flat && s.df >= c.c2 * s0.df && s.df <= -0.8 * s0.df;
        strong || approximate
    };
    let mut prev = s0;
    let mut alpha = alpha0;
    let (mut lo, mut hi);
    loop {
        if evaluations == budget {
            return finish(o, x, d, xt, gt, None, evaluations, s0);
        }
        let s = trial(o, x, d, alpha, xt, gt)?;
        evaluations += 1;
        if curvature(&s) {
            return Ok(SearchResult {
                step: Some(s),
                evaluations,
            });
        }
        if !armijo(&s) || (evaluations > 1 && s.f >= prev.f) {
            lo = prev;
            hi = s;
            break;
        }
        if s.df >= 0.0 {
            lo = s;
            hi = prev;
            break;
        }
        prev = s;
        alpha *= 4.0;
    }
    // Zoom: `lo` satisfies sufficient decrease and has the lowest value seen.
    loop {
        if evaluations == budget {
            return finish(o, x, d, xt, gt, Some(lo), evaluations, s0);
        }
        let alpha = interpolate(&lo, &hi);
        let width = libm::fabs(hi.alpha - lo.alpha);
        if width.is_nan() || width <= 1e-16 * libm::fabs(lo.alpha).max(1e-300) {
            return finish(o, x, d, xt, gt, Some(lo), evaluations, s0);
        }
        let s = trial(o, x, d, alpha, xt, gt)?;
        evaluations += 1;
        if curvature(&s) {
            return Ok(SearchResult {
                step: Some(s),
                evaluations,
            });
        }
        if !armijo(&s) || s.f >= lo.f {
            hi = s;
        } else {
            if s.df * (hi.alpha - lo.alpha) >= 0.0 {
                hi = lo;
            }
            lo = s;
        }
    }
}

/// Ends a line search that ran out of budget: the best decreasing step, if any, is accepted
/// (it satisfies sufficient decrease, not curvature), after re-evaluating it into `xt`, `gt`.
#[allow(clippy::too_many_arguments)]
fn finish<O: Objective>(
    o: &mut O,
    x: &[f64],
    d: &[f64],
    xt: &mut [f64],
    gt: &mut [f64],
    lo: Option<Sample>,
    evaluations: usize,
    s0: Sample,
) -> Result<SearchResult, Error> {
    match lo {
        Some(lo) if lo.alpha > 0.0 && lo.f < s0.f => {
            let s = trial(o, x, d, lo.alpha, xt, gt)?;
            Ok(SearchResult {
                step: Some(s),
                evaluations: evaluations + 1,
            })
        }
        _ => Ok(SearchResult {
            step: None,
            evaluations,
        }),
    }
}

/// The minimiser of the cubic through two samples, kept inside the middle 80% of the bracket;
/// bisection when the samples are not finite or the cubic has no minimiser there.
fn interpolate(lo: &Sample, hi: &Sample) -> f64 {
    let (a, b) = (lo.alpha, hi.alpha);
    let (left, right) = (a.min(b), a.max(b));
    let margin = 0.1 * (right - left);
    let mid = 0.5 * (a + b);
    if !(lo.f.is_finite() && hi.f.is_finite() && lo.df.is_finite() && hi.df.is_finite()) {
        return mid;
    }
    let d1 = lo.df + hi.df - 3.0 * (lo.f - hi.f) / (a - b);
    let disc = d1 * d1 - lo.df * hi.df;
    if disc.is_nan() || disc < 0.0 {
        return mid;
    }
    let d2 = libm::copysign(libm::sqrt(disc), b - a);
    let t = b - (b - a) * (hi.df + d2 - d1) / (hi.df - lo.df + 2.0 * d2);
    if t.is_finite() && t >= left + margin && t <= right - margin {
        t
    } else {
        mid
    }
}
