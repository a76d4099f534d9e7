//! Truncated Newton (Newton–CG) on the exact Hessian, in caller storage.
//!
//! Each iteration solves `H p = −g` inexactly by preconditioned conjugate gradients
//! (Nocedal & Wright, *Numerical Optimization*, 2nd ed., Algorithms 7.1 and 7.2): CG stops when
//! the residual, in the preconditioner's norm `√(rᵀM⁻¹r)`, has fallen by the forcing term
//! `η_k = min(η_max, √ε_k)` (N&W eq. 7.3 with the scale-free residual ε of SPEC §5 in place
//! of ‖∇f‖, which depends on the domain's scale), giving superlinear convergence; `η_k` is never
//! smaller than needed to land a tenth below the requested tolerance (solving more exactly than
//! the run's stopping rule asks only costs CG steps). The preconditioner is the objective's
//! ([`HessianObjective::hessian_precondition`]; for the CVT energy the inverse 2×2 diagonal
//! blocks of H).
//!
//! Far from a minimum the CVT Hessian is indefinite: at a refined multilevel start, and still
//! at ε ≈ 3e-4, CG meets negative curvature within a few steps, in modes localised on a few
//! sites around a defect (measured: lowest eigenvalue of `M⁻¹H` ≈ −0.1, spread over ~5–10
//! sites). Two ways to keep steps where the quadratic model holds ([`Globalization`]):
//! - [`Globalization::TrustRegion`] (default): Steihaug–Toint CG inside `‖p‖_M ≤ Δ`, following
//!   a negative-curvature direction to the boundary; Δ starts unbounded (the first step is
//!   Newton's, cut by the line search), then follows the model's agreement ρ at the full step
//!   or shrinks to the step the line search took (Nocedal & Yuan 1998).
//! - [`Globalization::LineSearch`]: N&W Algorithm 7.1 — CG stops at the first non-positive
//!   curvature with the iterate so far (or `−M⁻¹g` on the first CG step).
//!
//! Either way `gᵀp < 0` (every CG direction has `gᵀd_j = −r_jᵀM⁻¹r_j`), and a backtracking line
//! search from `α = 1` on the projected path `P(x + αp)` ([`crate::objective`]) with safeguarded
//! quadratic interpolation accepts sufficient decrease — or, where the energy's change is at
//! rounding level, the approximate Wolfe conditions, as [`crate::lbfgs`] does — so the energy
//! never increases by more than its rounding ([`ROUNDING`]). The line search's trial points
//! assemble the Hessian, so the accepted (last evaluated) point has its Hessian ready. A failed
//! search is retried once along `−M⁻¹g`; then the run ends with
//! [`Termination::LineSearchFailed`]. Every sum runs in index order: runs are bit-for-bit
//! repeatable.
//!
//! Measured (`gersho bench lbfgs --method newton|mcm`): from far
//! away the global radius is set by the worst of many concurrent defects, so Newton's iteration
//! count still grows with n; [`minimize_hybrid`] (L-BFGS to ε ≤ 1e-3, then Newton) is the
//! fastest to Lu's tight tolerances.

use crate::error::Error;
use crate::lbfgs::{minimize, LbfgsConfig, LbfgsMemory, Report, Termination, ROUNDING};
use crate::objective::HessianObjective;
use crate::observer::{Event, Observer};
use crate::vector::dot;

/// Settings of [`minimize_newton`].
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonConfig {
    /// Stop when ε ≤ this (0 disables).
    pub tol_eps: f64,
    /// Stop when ‖∇F‖/‖X‖ ≤ this (0 disables); Lu's criterion.
    pub tol_grad_rel: f64,
    /// Most (outer) iterations.
    pub max_iterations: usize,
    /// Most objective evaluations (each assembles the Hessian).
    pub max_evaluations: usize,
    /// Sufficient-decrease constant.
    pub c1: f64,
    /// Most evaluations in one line search.
    pub max_line_search: usize,
    /// Most CG iterations per Newton step.
    pub max_cg_iterations: usize,
    /// Largest forcing term η_max (N&W use 0.5).
    pub forcing_max: f64,
    /// How steps far from a minimum are kept in the region where the quadratic model holds.
    pub globalization: Globalization,
}

/// How [`minimize_newton`] keeps its steps where the quadratic model is good.
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Globalization {
    /// N&W Algorithm 7.1 and the backtracking line search alone.
    LineSearch,
    /// Steihaug–Toint CG inside a trust region `‖p‖_M ≤ Δ`, Δ adapted from the model's
    /// agreement, with backtracking on failure (Nocedal & Yuan 1998).
    TrustRegion,
}

impl Default for NewtonConfig {
    fn default() -> Self {
        Self::new()
    }
}

impl NewtonConfig {
    /// ε ≤ 1e-6, no gradient tolerance, 10,000 iterations and 20,000 evaluations, c1 = 1e-4,
    /// 30 evaluations per line search, 1,000 CG iterations per step, η_max = 0.5, trust region.
    pub const fn new() -> Self {
        NewtonConfig {
            tol_eps: 1e-6,
            tol_grad_rel: 0.0,
            max_iterations: 10_000,
            max_evaluations: 20_000,
            c1: 1e-4,
            max_line_search: 30,
            max_cg_iterations: 1000,
            forcing_max: 0.5,
            globalization: Globalization::TrustRegion,
        }
    }
}

/// Newton–CG storage for `dim` variables, from a caller slice; it also counts the CG work of
/// the last run.
pub struct NewtonMemory<'a> {
    buf: &'a mut [f64],
    dim: usize,
    cg_iterations: usize,
    negative_curvature: usize,
}

impl<'a> NewtonMemory<'a> {
    /// `f64` elements needed.
    pub const fn f64_len(dim: usize) -> usize {
        8 * dim
    }

    /// Storage over `buf`.
    ///
    /// # Errors
    /// [`Error::BufferTooSmall`] if `buf` is shorter than [`NewtonMemory::f64_len`].
    pub fn new(buf: &'a mut [f64], dim: usize) -> Result<Self, Error> {
        let needed = Self::f64_len(dim);
        if buf.len() < needed {
            return Err(Error::BufferTooSmall {
                needed,
                got: buf.len(),
            });
        }
        Ok(NewtonMemory {
            buf,
            dim,
            cg_iterations: 0,
            negative_curvature: 0,
        })
    }

    /// CG iterations (Hessian–vector products) of the last run.
    pub fn cg_iterations(&self) -> usize {
        self.cg_iterations
    }

    /// Newton steps of the last run whose CG met non-positive curvature.
    pub fn negative_curvature_steps(&self) -> usize {
        self.negative_curvature
    }
}

/// Iterations without progress after which a run is [`Termination::Stalled`]: Newton steps
/// either make progress or fail the line search, so the window is short.
pub const NEWTON_STALL_WINDOW: usize = 5;

/// Minimises `objective` from `x` (overwritten with the result) by truncated Newton.
///
/// # Errors
/// A buffer too small, or an error of the objective at an accepted point (at a trial point a
/// [`Error::DuplicateSites`], from two sites projected onto one boundary point, only shortens
/// the step).
///
/// # Examples
/// ```
/// use gersho_core::{
///     minimize_newton, CvtHessianObjective, CvtObjective, Domain, Hessian, NewtonConfig,
///     NewtonMemory, QuadratureRule, Uniform, Workspace,
/// };
/// let n = 3;
/// let mut x = vec![0.1, 0.2, 0.6, 0.3, 0.4, 0.8];
/// let (mut f, mut u) = (vec![0.0; Workspace::f64_len(n)], vec![0; Workspace::u32_len(n)]);
/// let (mut hf, mut hu) = (vec![0.0; Hessian::f64_len(n)], vec![0; Hessian::u32_len(n)]);
/// let mut scratch = vec![0.0; CvtObjective::<Uniform>::scratch_len(n)];
/// let ws = Workspace::new(&mut f, &mut u);
/// let cvt = CvtObjective::new(Domain::unit(), Uniform, QuadratureRule::default(), ws, &mut scratch, n)?;
/// let mut objective = CvtHessianObjective::new(cvt, Hessian::new(&mut hf, &mut hu))?;
/// let mut buf = vec![0.0; NewtonMemory::f64_len(2 * n)];
/// let mut memory = NewtonMemory::new(&mut buf, 2 * n)?;
/// let mut config = NewtonConfig::new();
/// config.tol_eps = 0.0;
/// config.tol_grad_rel = 1e-12;
/// let report = minimize_newton(&mut objective, &mut x, &config, &mut memory, &mut ())?;
/// assert!(report.termination.converged() && report.grad_rel <= 1e-12);
/// # Ok::<(), gersho_core::Error>(())
/// ```
pub fn minimize_newton<O: HessianObjective, B: Observer>(
    objective: &mut O,
    x: &mut [f64],
    config: &NewtonConfig,
    memory: &mut NewtonMemory<'_>,
    observer: &mut B,
) -> Result<Report, Error> {
    let dim = objective.dim();
    if x.len() != dim || memory.dim != dim {
        return Err(Error::BufferTooSmall {
            needed: dim,
            got: x.len().min(memory.dim),
        });
    }
    memory.cg_iterations = 0;
    memory.negative_curvature = 0;
    let (g, rest) = memory.buf.split_at_mut(dim);
    let (p, rest) = rest.split_at_mut(dim);
    let (xt, rest) = rest.split_at_mut(dim);
    let (gt, rest) = rest.split_at_mut(dim);
    let (r, rest) = rest.split_at_mut(dim);
    let (y, rest) = rest.split_at_mut(dim);
    let (d, rest) = rest.split_at_mut(dim);
    let hd = &mut rest[..dim];

    objective.project(x);
    let mut f = objective.evaluate_hessian(x, g)?;
    let mut evaluations = 1usize;
    let mut iterations = 0usize;
    let mut progress = crate::lbfgs::Progress::new(NEWTON_STALL_WINDOW);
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
    if let Some(t) = converged(objective, config) {
        return Ok(report(t, 0, evaluations, objective));
    }
    // The first trust radius: the length of the preconditioned gradient step, ‖M⁻¹g‖_M.
    let trust = config.globalization == Globalization::TrustRegion;
    let mut delta = f64::INFINITY;
    loop {
        if iterations >= config.max_iterations {
            return Ok(report(
                Termination::MaxIterations,
                iterations,
                evaluations,
                objective,
            ));
        }
        let eta = forcing(objective, config);
        let sol = solve(
            objective,
            g,
            eta,
            delta,
            config.max_cg_iterations,
            [&mut *p, &mut *r, &mut *y, &mut *d, &mut *hd],
        );
        memory.cg_iterations += sol.iterations;
        memory.negative_curvature += sol.negative as usize;
        // The model's decrease −(gᵀp + ½pᵀHp), for the trust-region ratio.
        objective.hessian_product(p, hd);
        let predicted = -(dot(g, p) + 0.5 * dot(p, hd));
        let mut df0 = dot(g, p);
        let mut fallback = false;
        if !(df0 < 0.0 && df0.is_finite()) {
            steepest(objective, g, p);
            df0 = dot(g, p);
            fallback = true;
        }
        let step = loop {
            if !(df0 < 0.0 && df0.is_finite()) {
                return Ok(report(
                    Termination::Stalled,
                    iterations,
                    evaluations,
                    objective,
                ));
            }
            let budget = config.max_evaluations.saturating_sub(evaluations);
            if budget == 0 {
                return Ok(report(
                    Termination::MaxEvaluations,
                    iterations,
                    evaluations,
                    objective,
                ));
            }
            let (step, used) = line_search(
                objective,
                x,
                p,
                xt,
                gt,
                f,
                df0,
                config,
                budget.min(config.max_line_search),
            )?;
            evaluations += used;
            if let Some(step) = step {
                break step;
            }
            if fallback {
                let t = if evaluations >= config.max_evaluations {
                    Termination::MaxEvaluations
                } else {
                    Termination::LineSearchFailed
                };
                // The objective's last evaluation is a rejected trial: re-evaluate the best.
                objective.evaluate_hessian(x, g)?;
                return Ok(report(t, iterations, evaluations + 1, objective));
            }
            steepest(objective, g, p);
            df0 = dot(g, p);
            fallback = true;
        };
        if trust && !fallback {
            // Nocedal & Yuan 1998 (trust region + backtracking): the radius follows the model's
            // agreement ρ at the full step, or shrinks to the step the line search took.
            if step.alpha < 1.0 {
                delta = step.alpha * sol.norm;
            } else {
                let ratio = (f - step.f) / predicted;
                if ratio < 0.25 {
                    delta = 0.5 * sol.norm;
                } else if ratio > 0.75 && sol.boundary {
                    delta *= 2.0;
                }
            }
            if !(delta > 0.0 && delta.is_finite()) {
                delta = sol.norm.max(f64::MIN_POSITIVE);
            }
        }
        x.copy_from_slice(xt);
        g.copy_from_slice(gt);
        let decrease = f - step.f;
        f = step.f;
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
            return Ok(report(t, iterations, evaluations, objective));
        }
    }
}

fn converged<O: HessianObjective>(o: &O, c: &NewtonConfig) -> Option<Termination> {
    crate::lbfgs::converged_by(o, c.tol_eps, c.tol_grad_rel)
}

/// The relative CG tolerance η_k: `min(η_max, √ε)` (N&W eq. 7.3, scale-free), but no smaller
/// than what brings the residual a tenth below the run's own tolerance (the looser of the two
/// when both are set, since either stops the run).
fn forcing<O: HessianObjective>(o: &O, c: &NewtonConfig) -> f64 {
    let e = o.last();
    let mut eta = c.forcing_max.min(libm::sqrt(e.eps.max(0.0)));
    let mut floor = 0.0f64;
    if c.tol_eps > 0.0 && e.eps > 0.0 {
        floor = floor.max(0.1 * c.tol_eps / e.eps);
    }
    if c.tol_grad_rel > 0.0 && e.grad_rel > 0.0 {
        floor = floor.max(0.1 * c.tol_grad_rel / e.grad_rel);
    }
    eta = eta.max(floor).min(c.forcing_max);
    if eta.is_finite() {
        eta
    } else {
        c.forcing_max
    }
}

/// `p = −M⁻¹g`.
fn steepest<O: HessianObjective>(o: &O, g: &[f64], p: &mut [f64]) {
    p.copy_from_slice(g);
    o.hessian_precondition(p);
    for v in p.iter_mut() {
        *v = -*v;
    }
}

/// What one CG solve produced.
#[derive(Clone, Copy)]
struct Solve {
    /// CG iterations (Hessian–vector products).
    iterations: usize,
    /// Non-positive curvature was met.
    negative: bool,
    /// The step ended on the trust-region boundary.
    boundary: bool,
    /// `‖p‖_M`.
    norm: f64,
}

/// Preconditioned CG on `H p = −g`, truncated à la Steihaug–Toint (N&W Algorithm 7.2 in the
/// preconditioner's norm `‖p‖_M`, Conn–Gould–Toint §7.5.1 for the recurrences of `‖·‖_M`
/// without applying `M`): stops at relative residual `eta` in the `M⁻¹` norm; at the
/// trust-region boundary `‖p‖_M = delta`; and at non-positive curvature, following that
/// direction to the boundary (for an infinite `delta`: returning the iterate so far, or
/// `−M⁻¹g` on the first step, N&W Algorithm 7.1). Every CG iterate and every boundary point
/// along a CG direction has `gᵀp < 0` (`gᵀd_j = −r_jᵀM⁻¹r_j`).
#[allow(clippy::too_many_arguments)]
fn solve<O: HessianObjective>(
    o: &O,
    g: &[f64],
    eta: f64,
    delta: f64,
    max_iter: usize,
    buffers: [&mut [f64]; 5],
) -> Solve {
    let [p, r, y, d, hd] = buffers;
    p.fill(0.0);
    r.copy_from_slice(g);
    y.copy_from_slice(g);
    o.hessian_precondition(y);
    for k in 0..d.len() {
        d[k] = -y[k];
    }
    let mut ry = dot(r, y);
    let target = eta * eta * ry;
    let mut out = Solve {
        iterations: 0,
        negative: false,
        boundary: false,
        norm: 0.0,
    };
    if !(ry > 0.0 && ry.is_finite()) {
        return out;
    }
    // ‖p‖²_M, pᵀMd, dᵀMd.
    let (mut pmp, mut pmd, mut dmd) = (0.0, 0.0, ry);
    // τ ≥ 0 with ‖p + τd‖_M = delta.
    let to_boundary = |pmp: f64, pmd: f64, dmd: f64| {
        let disc = pmd * pmd + dmd * (delta * delta - pmp);
        (-pmd + libm::sqrt(disc.max(0.0))) / dmd
    };
    for it in 0..max_iter.max(1) {
        out.iterations = it + 1;
        o.hessian_product(d, hd);
        let curvature = dot(d, hd);
        if !(curvature > 0.0 && curvature.is_finite()) {
            out.negative = true;
            if delta.is_finite() {
                let tau = to_boundary(pmp, pmd, dmd);
                for k in 0..p.len() {
                    p[k] += tau * d[k];
                }
                out.boundary = true;
                out.norm = delta;
            } else if it == 0 {
                p.copy_from_slice(d);
                out.norm = libm::sqrt(dmd);
            } else {
                out.norm = libm::sqrt(pmp);
            }
            return out;
        }
        let alpha = ry / curvature;
        let next = pmp + 2.0 * alpha * pmd + alpha * alpha * dmd;
        if next >= delta * delta {
            let tau = to_boundary(pmp, pmd, dmd);
            for k in 0..p.len() {
                p[k] += tau * d[k];
            }
            out.boundary = true;
            out.norm = delta;
            return out;
        }
        for k in 0..p.len() {
            p[k] += alpha * d[k];
            r[k] += alpha * hd[k];
        }
        pmp = next;
        y.copy_from_slice(r);
        o.hessian_precondition(y);
        let ry_new = dot(r, y);
        if ry_new.is_nan() || ry_new <= target {
            out.norm = libm::sqrt(pmp);
            return out;
        }
        let beta = ry_new / ry;
        for k in 0..d.len() {
            d[k] = -y[k] + beta * d[k];
        }
        pmd = beta * (pmd + alpha * dmd);
        dmd = ry_new + beta * beta * dmd;
        ry = ry_new;
    }
    out.norm = libm::sqrt(pmp);
    out
}

/// An accepted step.
#[derive(Clone, Copy)]
struct Step {
    alpha: f64,
    f: f64,
}

/// Backtracking from `α = 1`: returns the accepted step (point and gradient in `xt`, `gt`,
/// the objective's Hessian assembled there) and the evaluations used.
#[allow(clippy::too_many_arguments)]
fn line_search<O: HessianObjective>(
    o: &mut O,
    x: &[f64],
    p: &[f64],
    xt: &mut [f64],
    gt: &mut [f64],
    f0: f64,
    df0: f64,
    c: &NewtonConfig,
    budget: usize,
) -> Result<(Option<Step>, usize), Error> {
    let mut alpha = 1.0;
    for used in 0..budget {
        for k in 0..x.len() {
            xt[k] = x[k] + alpha * p[k];
        }
        o.project(xt);
        let (f, df) = match o.evaluate_hessian(xt, gt) {
            Ok(f) if f.is_finite() => (f, dot(gt, p)),
            Ok(_) | Err(Error::DuplicateSites { .. }) => (f64::INFINITY, f64::NAN),
            Err(e) => return Err(e),
        };
        let armijo = f <= f0 + c.c1 * alpha * df0;
        // Hager & Zhang's approximate Wolfe conditions where F's change is at rounding level
        // (as in `lbfgs`): no increase beyond rounding, the slope reduced to within
        // [0.9·φ'(0), −0.8·φ'(0)].
        let flat = f <= f0 + ROUNDING * libm::fabs(f0) && f0 - f <= 1e-12 * libm::fabs(f0);
        let approximate = flat && df >= 0.9 * df0 && df <= -0.8 * df0;
        if armijo || approximate {
            return Ok((Some(Step { alpha, f }), used + 1));
        }
        // The minimiser of the quadratic through φ(0), φ'(0), φ(α), kept in [0.1α, 0.5α].
        let next = if f.is_finite() {
            let denom = 2.0 * (f - f0 - df0 * alpha);
            let q = -df0 * alpha * alpha / denom;
            if q.is_finite() && denom > 0.0 {
                q.clamp(0.1 * alpha, 0.5 * alpha)
            } else {
                0.5 * alpha
            }
        } else {
            0.25 * alpha
        };
        if next.is_nan() || next <= 1e-20 {
            return Ok((None, used + 1));
        }
        alpha = next;
    }
    Ok((None, budget))
}

/// L-BFGS until ε ≤ `switch_eps`, then truncated Newton to `newton`'s tolerances.
///
/// Far from a minimum the CVT Hessian is indefinite at many localised, saddle-like defects, and
/// the trust region that keeps Newton's steps where its model holds is global, so it is set by
/// the worst of them; L-BFGS's steps are not held back that way. Near the minimum H is positive
/// definite and Newton converges superlinearly where L-BFGS needs hundreds of iterations to
/// Lu's tight tolerances. The report sums both phases; the observer sees their iterations
/// numbered on.
///
/// # Errors
/// As [`minimize_newton`] and [`crate::lbfgs::minimize`].
#[allow(clippy::too_many_arguments)]
pub fn minimize_hybrid<O: HessianObjective, B: Observer>(
    objective: &mut O,
    x: &mut [f64],
    lbfgs: &LbfgsConfig,
    newton: &NewtonConfig,
    switch_eps: f64,
    lbfgs_memory: &mut LbfgsMemory<'_>,
    newton_memory: &mut NewtonMemory<'_>,
    observer: &mut B,
) -> Result<Report, Error> {
    let mut first = *lbfgs;
    first.tol_eps = switch_eps.max(newton.tol_eps);
    first.tol_grad_rel = newton.tol_grad_rel;
    first.max_iterations = newton.max_iterations;
    first.max_evaluations = newton.max_evaluations;
    let r1 = minimize(objective, x, &first, lbfgs_memory, observer)?;
    let done = match r1.termination {
        Termination::GradientTolerance => true,
        Termination::EpsTolerance => newton.tol_eps > 0.0 && r1.eps <= newton.tol_eps,
        Termination::MaxIterations | Termination::MaxEvaluations | Termination::Interrupted => true,
        _ => false,
    };
    if done {
        return Ok(r1);
    }
    let mut second = *newton;
    second.max_iterations = newton.max_iterations.saturating_sub(r1.iterations);
    second.max_evaluations = newton.max_evaluations.saturating_sub(r1.evaluations);
    let (it0, ev0) = (r1.iterations, r1.evaluations);
    let mut renumber = |e: &Event| match *e {
        Event::Iteration {
            iteration,
            evaluations,
            energy,
            eps,
            grad_rel,
            step,
        } => observer.observe(&Event::Iteration {
            iteration: iteration + it0,
            evaluations: evaluations + ev0,
            energy,
            eps,
            grad_rel,
            step,
        }),
        // Other events (a global search's) pass through unchanged.
        _ => observer.observe(e),
    };
    let r2 = minimize_newton(objective, x, &second, newton_memory, &mut renumber)?;
    Ok(Report {
        iterations: r1.iterations + r2.iterations,
        evaluations: r1.evaluations + r2.evaluations,
        ..r2
    })
}
