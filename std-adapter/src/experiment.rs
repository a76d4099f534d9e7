//! Presets that reproduce the papers' tables (`gersho experiment …`).

use std::time::Instant;

use crate::local::{minimize_sites, LocalMethod, Tolerances};
use crate::problem::{density_sites, random_sites, DensityKind, DomainSpec};

/// One row of Lu 2012 Table 3 (SPEC §3): the problem and Lu's local-minimiser figures.
#[derive(Debug, Clone, Copy)]
pub struct LuRow {
    /// Sites.
    pub n: usize,
    /// Domain name.
    pub domain: &'static str,
    /// Density.
    pub density: DensityKind,
    /// Lu's mean local-minimum energy (F_local).
    pub f_local: f64,
    /// Lu's mean time of one local minimisation, seconds (2012, one core).
    pub t_local: f64,
}

/// The seven rows of Lu Table 3.
pub const LU_TABLE3: [LuRow; 7] = [
    LuRow {
        n: 100,
        domain: "sq1",
        density: DensityKind::Uniform,
        f_local: 2.6282e-2,
        t_local: 0.20,
    },
    LuRow {
        n: 500,
        domain: "sq1",
        density: DensityKind::Uniform,
        f_local: 5.2076e-3,
        t_local: 1.14,
    },
    LuRow {
        n: 2000,
        domain: "oct",
        density: DensityKind::Uniform,
        f_local: 1.0365e-2,
        t_local: 5.10,
    },
    LuRow {
        n: 444,
        domain: "sq2",
        density: DensityKind::Rho1,
        f_local: 4.0242e-4,
        t_local: 5.95,
    },
    LuRow {
        n: 2000,
        domain: "hex",
        density: DensityKind::Rho1,
        f_local: 1.4536e-4,
        t_local: 63.29,
    },
    LuRow {
        n: 256,
        domain: "sq1",
        density: DensityKind::Rho2,
        f_local: 2.4242e-4,
        t_local: 1.14,
    },
    LuRow {
        n: 1024,
        domain: "sq1",
        density: DensityKind::Rho2,
        f_local: 6.1509e-5,
        t_local: 8.89,
    },
];

/// How random starts are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Uniform in the domain.
    Uniform,
    /// Sampled by the density (uniform for ρ ≡ 1).
    Density,
}

/// One local minimisation of an experiment.
#[derive(Debug, Clone)]
pub struct LocalRun {
    /// Seed of the start.
    pub seed: u64,
    /// Final energy.
    pub energy: f64,
    /// Final ‖∇F‖/‖X‖.
    pub grad_rel: f64,
    /// Final ε.
    pub eps: f64,
    /// Iterations.
    pub iterations: usize,
    /// Termination name.
    pub termination: &'static str,
    /// Wall time, seconds.
    pub wall_s: f64,
}

/// Runs `runs` local minimisations of `row` (seeds `1..=runs`) to Lu's polish
/// ‖∇F‖/‖X‖ ≤ 1e-12, on `threads` threads (each run is independent and seeded by its index,
/// so the results do not depend on the thread count).
///
/// # Errors
/// A message if the domain cannot be built or a run fails.
pub fn lu_local_row(
    row: &LuRow,
    runs: usize,
    start: Start,
    threads: usize,
) -> Result<Vec<LocalRun>, String> {
    let spec = DomainSpec::parse(row.domain).map_err(|e| e.to_string())?;
    let seeds: Vec<u64> = (1..=runs as u64).collect();
    let chunks: Vec<&[u64]> = seeds.chunks(runs.div_ceil(threads.max(1)).max(1)).collect();
    let results: Vec<Result<Vec<LocalRun>, String>> = std::thread::scope(|scope| {
        let handles: Vec<_> = chunks
            .iter()
            .map(|chunk| {
                let spec = &spec;
                scope.spawn(move || {
                    chunk
                        .iter()
                        .map(|&seed| {
                            let domain = spec.domain();
                            let mut sites = match start {
                                Start::Uniform => random_sites(&domain, row.n, seed),
                                Start::Density => density_sites(&domain, row.density, row.n, seed),
                            };
                            let tol = Tolerances {
                                eps: 0.0,
                                grad_rel: 1e-12,
                                max_iterations: 100_000,
                            };
                            let t = Instant::now();
                            let out = minimize_sites(
                                &domain,
                                row.density,
                                LocalMethod::Lbfgs,
                                tol,
                                &mut sites,
                                &mut (),
                            )
                            .map_err(|e| format!("{} n={} seed {seed}: {e}", row.domain, row.n))?;
                            Ok(LocalRun {
                                seed,
                                energy: out.evaluation.energy,
                                grad_rel: out.evaluation.grad_rel,
                                eps: out.evaluation.eps,
                                iterations: out.report.iterations,
                                termination: out.report.termination.name(),
                                wall_s: t.elapsed().as_secs_f64(),
                            })
                        })
                        .collect()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|_| Err("a worker panicked".into())))
            .collect()
    });
    let mut all = Vec::with_capacity(runs);
    for r in results {
        all.extend(r?);
    }
    Ok(all)
}
