//! The CVT energy as an objective for the local optimisers.
//!
//! The variables are the site coordinates `x = (x_0, y_0, x_1, y_1, …)`. F is defined for
//! sites in Ω only, so every trial point an optimiser makes is first passed through
//! [`Objective::project`]: sites that a step would carry out of Ω are put on the nearest point
//! of Ω (a projected line search); on a periodic domain the optimiser works on unwrapped
//! coordinates and sites are wrapped into `[0,W) × [0,H)` only to be evaluated, so a site
//! crossing the seam moves continuously.

use glam::DVec2;

use crate::density::Density;
use crate::domain::Domain;
use crate::energy::{evaluate_moments_on, evaluate_on, Evaluation};
use crate::error::Error;
use crate::executor::{Executor, Sequential};
use crate::hessian::{evaluate_hessian, Hessian};
use crate::quadrature::QuadratureRule;
use crate::workspace::Workspace;

/// A smooth function of `dim()` variables with a feasible set.
pub trait Objective {
    /// Number of variables.
    fn dim(&self) -> usize;

    /// Maps a point into the feasible set, in place.
    fn project(&self, x: &mut [f64]);

    /// Moves an accepted point back onto a constraint manifold the line search may leave
    /// (sites on a surface, [`crate::surface::SurfaceObjective`]: the energy is smooth in
    /// space but kinked along a piecewise flat surface, so trial points move straight and
    /// only accepted ones are projected). Returns true if `x` moved; the optimiser then
    /// evaluates it afresh. Nothing to do by default.
    fn retract(&self, _x: &mut [f64]) -> bool {
        false
    }

    /// `f(x)`, writing `∇f(x)` into `grad`.
    ///
    /// # Errors
    /// Whatever the evaluation reports; the optimisers stop with it.
    fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error>;

    /// [`Objective::evaluate`] at a trial point of a line search, where only `f`, `∇f` and
    /// [`Objective::last`]'s residuals are needed: an objective may skip whatever else it
    /// computes for the point returned ([`CvtObjective`]: the topology of its workspace) and
    /// then reports [`Objective::last_is_complete`] false. By default `evaluate`.
    ///
    /// # Errors
    /// As [`Objective::evaluate`].
    fn evaluate_trial(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        self.evaluate(x, grad)
    }

    /// False if the last evaluation was an [`Objective::evaluate_trial`] that skipped
    /// something: an optimiser evaluates the point it returns again with
    /// [`Objective::evaluate`] (the same value and gradient, and the rest). True by default.
    fn last_is_complete(&self) -> bool {
        true
    }

    /// Figures of the last evaluation (the optimisers test convergence on them).
    fn last(&self) -> Evaluation;

    /// A first step length along the preconditioned `−P∇f` that is of the right scale.
    fn initial_step(&self) -> f64 {
        1.0
    }

    /// Applies a symmetric positive definite approximation `P` of the inverse Hessian at the
    /// last evaluated point to `v`, in place (the identity by default).
    fn precondition(&self, _v: &mut [f64]) {}

    /// Global methods ([`mod@crate::mcm`]) call this with `true` before their intermediate
    /// minimisations and with `false` before the final polish: an objective may evaluate
    /// more cheaply in between ([`CvtObjective::with_intermediate_rule`]). Nothing changes
    /// by default.
    fn set_intermediate(&mut self, _intermediate: bool) {}
}

/// The CVT energy of sites in a domain under a density.
///
/// Cells are computed by the executor `E` ([`CvtObjective::with_executor`]; by default on the
/// calling thread), with the same bits whatever it is.
pub struct CvtObjective<'w, 'd, D, E = Sequential> {
    domain: Domain<'d>,
    density: D,
    rule: QuadratureRule,
    /// The rule of intermediate minimisations, if cheaper ([`Objective::set_intermediate`]).
    intermediate_rule: Option<QuadratureRule>,
    intermediate: bool,
    workspace: Workspace<'w>,
    /// Wrapped copy of the sites (periodic domains), `2n` values.
    scratch: &'w mut [f64],
    last: Evaluation,
    n: usize,
    executor: E,
}

impl<'w, 'd, D: Density> CvtObjective<'w, 'd, D> {
    /// `f64` scratch the objective needs beyond the workspace, for `n` sites.
    pub const fn scratch_len(n: usize) -> usize {
        2 * n
    }

    /// The objective for `n` sites.
    ///
    /// # Errors
    /// [`Error::TooManySites`] if the workspace is too small, [`Error::BufferTooSmall`] if
    /// `scratch` is shorter than [`CvtObjective::scratch_len`].
    pub fn new(
        domain: Domain<'d>,
        density: D,
        rule: QuadratureRule,
        workspace: Workspace<'w>,
        scratch: &'w mut [f64],
        n: usize,
    ) -> Result<Self, Error> {
        if n > workspace.capacity() {
            return Err(Error::TooManySites {
                n,
                capacity: workspace.capacity(),
            });
        }
        if scratch.len() < 2 * n {
            return Err(Error::BufferTooSmall {
                needed: 2 * n,
                got: scratch.len(),
            });
        }
        Ok(CvtObjective {
            domain,
            density,
            rule,
            intermediate_rule: None,
            intermediate: false,
            workspace,
            scratch,
            last: Evaluation::default(),
            n,
            executor: Sequential,
        })
    }
}

impl<'w, 'd, D: Density, E: Executor> CvtObjective<'w, 'd, D, E> {
    /// The same objective with its cells computed as jobs of `executor` (threads of the std
    /// adapter): same results, same bits ([`crate::energy::evaluate_on`]).
    pub fn with_executor<F: Executor>(self, executor: F) -> CvtObjective<'w, 'd, D, F> {
        CvtObjective {
            domain: self.domain,
            density: self.density,
            rule: self.rule,
            intermediate_rule: self.intermediate_rule,
            intermediate: self.intermediate,
            workspace: self.workspace,
            scratch: self.scratch,
            last: self.last,
            n: self.n,
            executor,
        }
    }

    /// The same objective evaluating with `rule` between [`Objective::set_intermediate`]`(true)`
    /// and `(false)`: the intermediate minimisations of MCM and its baselines, whose energies
    /// only decide acceptance, while the final polish uses the objective's own rule.
    ///
    /// A coarser rule must still be accurate well past the intermediate tolerance: for Lu's
    /// "Fast" runs (updates to ‖∇F‖/‖X‖ ≤ 1e-7) the adapter uses the default rule on pieces
    /// of three length scales under ρ1 and two under ρ2 ([`QuadratureRule::with_reach`]),
    /// whose gradient error on the minimisers of Lu's ρ1 and ρ2 examples is at most 1.5e-11
    /// of ‖X‖ and energy error at most 1e-7, for 0.24 to 0.86 times the density points of
    /// the default rule.
    pub fn with_intermediate_rule(mut self, rule: QuadratureRule) -> Self {
        self.intermediate_rule = Some(rule);
        self
    }

    /// The workspace, holding the per-cell results of the last evaluation.
    pub fn workspace(&self) -> &Workspace<'w> {
        &self.workspace
    }

    /// The domain.
    pub fn domain(&self) -> &Domain<'d> {
        &self.domain
    }

    /// Writes the feasible representative of `x` (sites wrapped on periodic domains).
    pub fn canonical(&self, x: &mut [f64]) {
        self.domain.project_sites(x);
    }

    /// Evaluates at `x` (wrapped into the periodic box first, if any), assembling the Hessian
    /// into `hessian` if given.
    fn evaluate_into(
        &mut self,
        x: &[f64],
        grad: &mut [f64],
        hessian: Option<&mut Hessian<'_>>,
        topology: bool,
    ) -> Result<f64, Error> {
        let sites = if self.domain.period().is_some() {
            let s = &mut self.scratch[..x.len()];
            s.copy_from_slice(x);
            for p in s.chunks_exact_mut(2) {
                let q = self.domain.project(DVec2::new(p[0], p[1]));
                p[0] = q.x;
                p[1] = q.y;
            }
            &*s
        } else {
            x
        };
        let rule = match (&self.intermediate_rule, self.intermediate) {
            (Some(coarse), true) => coarse,
            _ => &self.rule,
        };
        let (domain, density) = (&self.domain, &self.density);
        let e = match hessian {
            Some(h) => {
                evaluate_hessian(domain, density, rule, sites, &mut self.workspace, grad, h)?
            }
            None if !topology => evaluate_moments_on(
                &self.executor,
                domain,
                density,
                rule,
                sites,
                &mut self.workspace,
                grad,
            )?,
            None => evaluate_on(
                &self.executor,
                domain,
                density,
                rule,
                sites,
                &mut self.workspace,
                grad,
            )?,
        };
        self.last = e;
        Ok(e.energy)
    }
}

impl<D: Density, E: Executor> Objective for CvtObjective<'_, '_, D, E> {
    fn dim(&self) -> usize {
        2 * self.n
    }

    fn project(&self, x: &mut [f64]) {
        if self.domain.period().is_some() {
            return;
        }
        self.canonical(x);
    }

    fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        self.evaluate_into(x, grad, None, true)
    }

    /// Without the topology under ρ ≡ 1, where it is about a fifth of an evaluation; the
    /// optimiser then evaluates the point it returns once more in full, one evaluation more
    /// per local search (Lu's MCM updates take about 14). Under a quadrature density the
    /// topology is about 5 % of an evaluation, less than that extra one costs such a search,
    /// so trials are evaluated in full.
    fn evaluate_trial(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        self.evaluate_into(x, grad, None, !D::UNIFORM)
    }

    fn last_is_complete(&self) -> bool {
        self.workspace.has_topology()
    }

    fn last(&self) -> Evaluation {
        self.last
    }

    fn set_intermediate(&mut self, intermediate: bool) {
        self.intermediate = intermediate;
    }

    /// The Lloyd scaling `P = diag(1/(2 m_i))`: `−P∇F` moves every site to its centroid, so
    /// step 1 along it is a Lloyd step, and cells of very different mass (Lu's densities) are
    /// balanced. Masses are floored at `1e-9` of the mean, so empty cells cannot blow it up.
    fn precondition(&self, v: &mut [f64]) {
        let masses = self.workspace.masses();
        if masses.len() * 2 != v.len() || self.last.mass <= 0.0 {
            return;
        }
        let floor = 1e-9 * self.last.mass / self.n as f64;
        for (i, p) in v.chunks_exact_mut(2).enumerate() {
            let scale = 0.5 / masses[i].max(floor);
            p[0] *= scale;
            p[1] *= scale;
        }
    }
}

/// An [`Objective`] with second derivatives: the Hessian at each point evaluated by
/// [`HessianObjective::evaluate_hessian`], applied to vectors.
pub trait HessianObjective: Objective {
    /// `f(x)` and `∇f(x)` as [`Objective::evaluate`], keeping the Hessian at `x` for
    /// [`HessianObjective::hessian_product`].
    ///
    /// # Errors
    /// Whatever the evaluation reports.
    fn evaluate_hessian(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error>;

    /// `out = H v` with the Hessian of the last [`HessianObjective::evaluate_hessian`].
    fn hessian_product(&self, v: &[f64], out: &mut [f64]);

    /// Applies a symmetric positive definite approximation of `H⁻¹` to `v`, in place (by
    /// default [`Objective::precondition`]).
    fn hessian_precondition(&self, v: &mut [f64]) {
        self.precondition(v);
    }
}

/// Relaxation of the SSOR preconditioner of [`CvtHessianObjective`].
pub const SSOR_OMEGA: f64 = 1.2;

/// [`CvtHessianObjective`] preconditions by SSOR only at ε ≤ this (and with every diagonal
/// block positive definite); block Jacobi elsewhere.
pub const SSOR_EPS: f64 = 1e-4;

/// The CVT energy with its exact sparse Hessian ([`crate::hessian`]).
pub struct CvtHessianObjective<'w, 'd, D, E = Sequential> {
    inner: CvtObjective<'w, 'd, D, E>,
    hessian: Hessian<'w>,
}

impl<'w, 'd, D: Density, E: Executor> CvtHessianObjective<'w, 'd, D, E> {
    /// `objective`, with Hessian storage `hessian`.
    ///
    /// # Errors
    /// [`Error::TooManySites`] if `hessian` holds fewer sites than the objective has.
    pub fn new(objective: CvtObjective<'w, 'd, D, E>, hessian: Hessian<'w>) -> Result<Self, Error> {
        if objective.n > hessian.capacity() {
            return Err(Error::TooManySites {
                n: objective.n,
                capacity: hessian.capacity(),
            });
        }
        Ok(CvtHessianObjective {
            inner: objective,
            hessian,
        })
    }

    /// The first-order objective inside (its workspace holds the last evaluation's cells).
    pub fn first_order(&self) -> &CvtObjective<'w, 'd, D, E> {
        &self.inner
    }

    /// The first-order objective inside, mutably (to run L-BFGS on the same storage).
    pub fn first_order_mut(&mut self) -> &mut CvtObjective<'w, 'd, D, E> {
        &mut self.inner
    }

    /// The Hessian of the last [`HessianObjective::evaluate_hessian`].
    pub fn hessian(&self) -> &Hessian<'w> {
        &self.hessian
    }

    /// The workspace, holding the per-cell results of the last evaluation.
    pub fn workspace(&self) -> &Workspace<'w> {
        self.inner.workspace()
    }

    /// Writes the feasible representative of `x` (sites wrapped on periodic domains).
    pub fn canonical(&self, x: &mut [f64]) {
        self.inner.canonical(x);
    }
}

impl<D: Density, E: Executor> Objective for CvtHessianObjective<'_, '_, D, E> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    fn project(&self, x: &mut [f64]) {
        self.inner.project(x);
    }

    fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        self.inner.evaluate(x, grad)
    }

    fn evaluate_trial(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        self.inner.evaluate_trial(x, grad)
    }

    fn last_is_complete(&self) -> bool {
        self.inner.last_is_complete()
    }

    fn last(&self) -> Evaluation {
        self.inner.last()
    }

    fn initial_step(&self) -> f64 {
        self.inner.initial_step()
    }

    fn precondition(&self, v: &mut [f64]) {
        self.inner.precondition(v);
    }

    fn set_intermediate(&mut self, intermediate: bool) {
        self.inner.set_intermediate(intermediate);
    }
}

impl<D: Density, E: Executor> HessianObjective for CvtHessianObjective<'_, '_, D, E> {
    fn evaluate_hessian(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        self.inner
            .evaluate_into(x, grad, Some(&mut self.hessian), true)
    }

    fn hessian_product(&self, v: &[f64], out: &mut [f64]) {
        self.hessian.apply(v, out);
    }

    /// Near a minimum (ε ≤ [`SSOR_EPS`], every diagonal block positive definite) block SSOR
    /// ([`Hessian::precondition_ssor`], ω = [`SSOR_OMEGA`]): measured on Lu's 2000 sites in
    /// `oct`, polishing to ‖g‖/‖X‖ ≤ 1e-12 after L-BFGS to ε ≤ 1e-3 took 0.20 s instead of
    /// 0.32 s with block Jacobi (CG dominates there). Elsewhere block Jacobi, the inverse 2×2
    /// diagonal blocks (the Lloyd scaling where a block is not positive definite): SSOR built
    /// on an indefinite H makes a poor trust-region norm (pure Newton from Lu's perturbed starts
    /// needed 20× the iterations with it, and 1.8× at 16,000 sites with the block-PD rule alone).
    fn hessian_precondition(&self, v: &mut [f64]) {
        if self.hessian.indefinite_blocks() == 0 && self.inner.last.eps <= SSOR_EPS {
            self.hessian.precondition_ssor(v, SSOR_OMEGA);
        } else {
            self.hessian.precondition(v);
        }
    }
}
