//! Lloyd's method: move every site to the (ρ-weighted) centroid of its cell, repeat.
//!
//! Each iteration is one evaluation: `c_i = x_i + ∫ρ(x − x_i)/m_i` comes from the same pass
//! as the energy (exact for ρ ≡ 1, by the quadrature otherwise). The energy never increases
//! (Du, Faber & Gunzburger 1999). A cell of zero mass keeps its site.

use core::ops::ControlFlow;

use crate::density::Density;
use crate::error::Error;
use crate::executor::Executor;
use crate::lbfgs::{Report, Termination};
use crate::objective::{CvtObjective, Objective};
use crate::observer::{Event, Observer};

/// Settings of [`lloyd`].
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LloydConfig {
    /// Stop when ε ≤ this (0 disables).
    pub tol_eps: f64,
    /// Stop when ‖∇F‖/‖X‖ ≤ this (0 disables).
    pub tol_grad_rel: f64,
    /// Most iterations.
    pub max_iterations: usize,
}

impl Default for LloydConfig {
    fn default() -> Self {
        Self::new()
    }
}

impl LloydConfig {
    /// ε ≤ 1e-6, no gradient tolerance, 100,000 iterations.
    pub const fn new() -> Self {
        LloydConfig {
            tol_eps: 1e-6,
            tol_grad_rel: 0.0,
            max_iterations: 100_000,
        }
    }
}

/// Runs Lloyd's method from `x` (overwritten); `grad` is scratch of `2n` values.
///
/// Iterates after the first are evaluated by [`Objective::evaluate_trial`]; on return the
/// objective's last evaluation is a complete one at `x`, as after [`crate::lbfgs::minimize`]
/// (one more evaluation, counted, where the last iterate's was not).
///
/// # Errors
/// An error of the evaluation, or `grad` too short.
pub fn lloyd<D: Density, E: Executor, B: Observer>(
    objective: &mut CvtObjective<'_, '_, D, E>,
    x: &mut [f64],
    config: &LloydConfig,
    grad: &mut [f64],
    observer: &mut B,
) -> Result<Report, Error> {
    let dim = objective.dim();
    if grad.len() < dim || x.len() != dim {
        return Err(Error::BufferTooSmall {
            needed: dim,
            got: grad.len().min(x.len()),
        });
    }
    let grad = &mut grad[..dim];
    objective.project(x);
    let mut f = objective.evaluate(x, grad)?;
    let mut iterations = 0;
    let mut stalled = 0;
    let done = |o: &CvtObjective<'_, '_, D, E>| {
        let e = o.last();
        if config.tol_eps > 0.0 && e.eps <= config.tol_eps {
            Some(Termination::EpsTolerance)
        } else if config.tol_grad_rel > 0.0 && e.grad_rel <= config.tol_grad_rel {
            Some(Termination::GradientTolerance)
        } else {
            None
        }
    };
    // A Lloyd step needs the masses and moments only: iterates are evaluated as trials, and
    // the one returned again in full if that skipped the topology.
    let report = |t, it, o: &mut CvtObjective<'_, '_, D, E>, x: &[f64], grad: &mut [f64]| {
        let mut evaluations = it + 1;
        if !o.last_is_complete() {
            o.evaluate(x, grad)?;
            evaluations += 1;
        }
        let e = o.last();
        Ok(Report {
            termination: t,
            iterations: it,
            evaluations,
            energy: e.energy,
            eps: e.eps,
            grad_rel: e.grad_rel,
        })
    };
    loop {
        if let Some(t) = done(objective) {
            return report(t, iterations, objective, x, grad);
        }
        if iterations >= config.max_iterations {
            return report(Termination::MaxIterations, iterations, objective, x, grad);
        }
        let masses = objective.workspace().masses();
        let mut moved = 0.0f64;
        for i in 0..dim / 2 {
            if masses[i] > 0.0 {
                // ∇_i F = −2 ∫ρ(x − x_i), so c_i − x_i = −∇_i F / (2 m_i).
                let (dx, dy) = (
                    -0.5 * grad[2 * i] / masses[i],
                    -0.5 * grad[2 * i + 1] / masses[i],
                );
                x[2 * i] += dx;
                x[2 * i + 1] += dy;
                moved = moved.max(libm::fabs(dx)).max(libm::fabs(dy));
            }
        }
        objective.project(x);
        let previous = f;
        f = objective.evaluate_trial(x, grad)?;
        iterations += 1;
        let e = objective.last();
        let event = Event::Iteration {
            iteration: iterations,
            evaluations: iterations + 1,
            energy: f,
            eps: e.eps,
            grad_rel: e.grad_rel,
            step: moved,
        };
        if let ControlFlow::Break(()) = observer.observe(&event) {
            return report(Termination::Interrupted, iterations, objective, x, grad);
        }
        stalled = if previous - f <= 1e-15 * libm::fabs(f) {
            stalled + 1
        } else {
            0
        };
        if moved == 0.0 || stalled >= 10 {
            return report(Termination::Stalled, iterations, objective, x, grad);
        }
    }
}
