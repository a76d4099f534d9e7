//! Benchmarks that print machine-readable JSON lines (`gersho bench …`).

use std::time::Instant;

use gersho_core::Domain;

use crate::problem::{random_sites, DensityKind, Evaluator};

/// One `bench eval` measurement.
#[derive(Debug, Clone, Copy)]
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

    /// The JSON line.
    pub fn json(&self) -> String {
        serde_json::json!({
            "bench": "eval",
            "n": self.n,
            "threads": self.threads,
            "density": self.density.name(),
            "ns_per_cell": self.ns_per_cell(),
            "median_s": self.median_s,
            "reps": self.reps,
            "energy": self.energy,
        })
        .to_string()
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

/// Times full evaluations of `n` uniform random sites in `unit` (seed 1): one warm-up, then
/// at least `min_reps` repetitions and at least about one second in all.
///
/// # Panics
/// Never on valid `n > 0`; an evaluation error is returned as `Err`.
pub fn bench_eval(
    n: usize,
    density: DensityKind,
    min_reps: usize,
) -> Result<EvalBench, gersho_core::Error> {
    let domain = Domain::unit();
    let sites = random_sites(&domain, n, 1);
    let mut ev = Evaluator::new(n);
    let e = ev.evaluate(&domain, density, &sites)?;
    let mut times = Vec::new();
    let start = Instant::now();
    while times.len() < min_reps || (start.elapsed().as_secs_f64() < 1.0 && times.len() < 1000) {
        let t = Instant::now();
        let e2 = ev.evaluate(&domain, density, &sites)?;
        times.push(t.elapsed().as_secs_f64());
        debug_assert_eq!(e2.energy.to_bits(), e.energy.to_bits());
    }
    Ok(EvalBench {
        n,
        threads: 1,
        density,
        median_s: median(times.clone()),
        reps: times.len(),
        energy: e.energy,
    })
}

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
}

impl LocalBench {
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
    let out = match method {
        Some(method) => {
            let mut sites = random_sites(&domain, n, 1);
            crate::local::minimize_sites(
                &domain,
                DensityKind::Uniform,
                method,
                tol_s,
                &mut sites,
                &mut (),
            )?
        }
        None => {
            crate::local::multilevel_sites(&domain, DensityKind::Uniform, n, 1, tol_s, &mut ())?.1
        }
    };
    Ok(LocalBench {
        method: method.map_or("multilevel", |m| m.name()),
        n,
        tol,
        iterations: out.report.iterations,
        evaluations: out.report.evaluations,
        wall_s: out.wall_s,
        ratio: out.evaluation.ratio(),
        eps: out.evaluation.eps,
        termination: out.report.termination.name(),
    })
}
