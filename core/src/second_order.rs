//! Local minimisation to a point with no direction of negative curvature: L-BFGS, then, while
//! Lanczos finds a direction of negative curvature ([`crate::lanczos`]), a step along it and
//! L-BFGS again.
//!
//! A small gradient does not make a minimum: L-BFGS stopped at ε ≤ 1e-4 left 4,000 sites in
//! `unit` on the slope of a saddle in two runs of three (`gersho run --domain unit --n 4000
//! --tol 1e-4`, seeds 1 and 3: lowest curvatures −8.5e-3 and −4.2e-2 relative to the masses;
//! seed 2: +2.2e-4), and 16,000 sites by the multilevel method too (−1.9e-2; `gersho bench
//! lbfgs --n 16000`). Near a saddle the gradient is small in every direction, so
//! a first-order method leaves it slowly, and a loose tolerance stops it there. Along the
//! direction `v` of negative curvature `λ < 0` the quadratic model `F + t gᵀv + ½λt²` falls on
//! both sides; the escape takes the side on which `gᵀv ≤ 0` and backtracks from a step whose
//! largest coordinate change is [`SecondOrderConfig::max_step`] until the energy falls by a
//! fraction of the model's `½|λ|t²` (the negative-curvature line search of Moré & Sorensen,
//! *Math. Programming* 16, 1979, without the gradient term, which is negligible at the
//! tolerance). Every escape lowers the energy, so the loop ends: by a minimum whose lowest
//! curvature is above `−threshold`, by the escape limit, or by a failed escape.

use crate::error::Error;
use crate::lanczos::{
    lowest_curvature_direction, LanczosConfig, LanczosMemory, LowestCurvature, NEGATIVE_CURVATURE,
};
use crate::lbfgs::{minimize, LbfgsConfig, LbfgsMemory, Report, Termination};
use crate::objective::HessianObjective;
use crate::observer::Observer;

/// Settings of [`minimize_second_order`].
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SecondOrderConfig {
    /// The local search (and its tolerances), run first and after every escape.
    pub lbfgs: LbfgsConfig,
    /// The curvature check after every local search.
    pub lanczos: LanczosConfig,
    /// A lowest curvature below `−threshold` is escaped.
    pub threshold: f64,
    /// Most escapes.
    pub max_escapes: usize,
    /// The largest coordinate change of an escape's first trial step (for sites: a fraction
    /// of their spacing, `0.25·√(|Ω|/n)` in the std adapter).
    pub max_step: f64,
    /// Most halvings of an escape step.
    pub max_halvings: usize,
}

impl SecondOrderConfig {
    /// The default L-BFGS and Lanczos settings, threshold [`NEGATIVE_CURVATURE`], 20 escapes of
    /// first step `max_step`, 20 halvings each.
    pub const fn new(max_step: f64) -> Self {
        SecondOrderConfig {
            lbfgs: LbfgsConfig::new(),
            lanczos: LanczosConfig::new(),
            threshold: NEGATIVE_CURVATURE,
            max_escapes: 20,
            max_step,
            max_halvings: 20,
        }
    }
}

/// What [`minimize_second_order`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SecondOrderReport {
    /// The last local search's report, with the iterations and evaluations of all of them
    /// (and of the curvature checks and escape trials) summed.
    pub report: Report,
    /// Escapes taken (steps along a direction of negative curvature).
    pub escapes: usize,
    /// The last curvature check, at the returned point.
    pub curvature: LowestCurvature,
    /// True if the last escape found no lower energy along its direction.
    pub escape_failed: bool,
}

/// Buffers of [`minimize_second_order`] beyond the objective's.
pub struct SecondOrderBuffers<'a> {
    /// L-BFGS storage.
    pub lbfgs: LbfgsMemory<'a>,
    /// Lanczos storage.
    pub lanczos: LanczosMemory<'a>,
    /// The escape direction, one value per variable.
    pub direction: &'a mut [f64],
    /// The escape's trial point, one value per variable.
    pub trial: &'a mut [f64],
    /// A gradient, one value per variable.
    pub grad: &'a mut [f64],
}

/// Minimises `objective` from `x` (in place) to the tolerances of `config.lbfgs`, then escapes
/// directions of negative curvature and minimises again until there is none (module docs).
///
/// # Errors
/// [`Error::InvalidParameter`] (`"threshold"`, `"max_step"`) for a threshold that is not
/// finite and non-negative or a step that is not finite and positive; the errors of
/// [`minimize`] and [`crate::lanczos::lowest_curvature`]; [`Error::BufferTooSmall`] if a
/// buffer does not match the objective's dimension.
pub fn minimize_second_order<O: HessianObjective, B: Observer>(
    objective: &mut O,
    x: &mut [f64],
    config: &SecondOrderConfig,
    buffers: SecondOrderBuffers<'_>,
    observer: &mut B,
) -> Result<SecondOrderReport, Error> {
    if !(config.threshold >= 0.0 && config.threshold.is_finite()) {
        return Err(Error::InvalidParameter { name: "threshold" });
    }
    if !(config.max_step > 0.0 && config.max_step.is_finite()) {
        return Err(Error::InvalidParameter { name: "max_step" });
    }
    let dim = objective.dim();
    let SecondOrderBuffers {
        mut lbfgs,
        mut lanczos,
        direction,
        trial,
        grad,
    } = buffers;
    if trial.len() != dim || direction.len() != dim || grad.len() != dim {
        return Err(Error::BufferTooSmall {
            needed: dim,
            got: trial.len().min(direction.len()).min(grad.len()),
        });
    }
    let mut report = minimize(objective, x, &config.lbfgs, &mut lbfgs, observer)?;
    let (mut iterations, mut evaluations) = (report.iterations, report.evaluations);
    let mut escapes = 0;
    let (curvature, escape_failed) = loop {
        let curvature = lowest_curvature_direction(
            objective,
            x,
            grad,
            &config.lanczos,
            &mut lanczos,
            direction,
            -config.threshold,
        )?;
        evaluations += 1;
        let converged = matches!(
            report.termination,
            Termination::EpsTolerance | Termination::GradientTolerance
        );
        if !converged || curvature.value >= -config.threshold || escapes == config.max_escapes {
            break (curvature, false);
        }
        // The downhill side of the direction, scaled to the first trial step.
        let slope: f64 = grad.iter().zip(direction.iter()).map(|(g, d)| g * d).sum();
        let largest = direction.iter().fold(0.0f64, |m, d| m.max(libm::fabs(*d)));
        if !(largest > 0.0 && largest.is_finite()) {
            break (curvature, true);
        }
        let sign = if slope > 0.0 { -1.0 } else { 1.0 };
        let mut t = config.max_step / largest;
        let mut accepted = false;
        for _ in 0..=config.max_halvings {
            for ((p, xi), d) in trial.iter_mut().zip(x.iter()).zip(direction.iter()) {
                *p = xi + sign * t * d;
            }
            objective.project(trial);
            let f = objective.evaluate(trial, grad);
            evaluations += 1;
            // Sufficient decrease against the model's ½|λ|t² (a trial the evaluation rejects,
            // e.g. sites made to coincide, is shortened like one that does not decrease).
            if f.is_ok_and(|f| f < report.energy - 1e-4 * 0.5 * -curvature.value * t * t) {
                accepted = true;
                break;
            }
            t *= 0.5;
        }
        if !accepted {
            break (curvature, true);
        }
        x.copy_from_slice(trial);
        escapes += 1;
        report = minimize(objective, x, &config.lbfgs, &mut lbfgs, observer)?;
        iterations += report.iterations;
        evaluations += report.evaluations;
    };
    Ok(SecondOrderReport {
        report: Report {
            iterations,
            evaluations,
            ..report
        },
        escapes,
        curvature,
        escape_failed,
    })
}
