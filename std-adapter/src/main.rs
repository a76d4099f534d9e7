//! The `gersho` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use gersho::{bench, sites_io, DensityKind, DomainSpec, Evaluator};

/// Centroidal Voronoi tessellations with low energy.
#[derive(Parser)]
#[command(name = "gersho", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Minimise the CVT energy locally (L-BFGS or Lloyd) from a random or given start; writes
    /// OUT/sites.csv and OUT/report.json and prints a summary.
    Run {
        /// Domain: unit, sq1, sq2, oct, hex, hexpat:MxR, periodic:WxH or a polygon file.
        #[arg(long, default_value = "unit")]
        domain: String,
        /// Number of sites (ignored with --init).
        #[arg(long, default_value_t = 1000)]
        n: usize,
        /// Density: uniform, rho1, rho2.
        #[arg(long, default_value = "uniform")]
        density: String,
        /// Local method: lbfgs, lloyd, or multilevel (coarse to fine from ~n/4^k sites,
        /// refined at Delaunay-edge midpoints; its own start from the seed).
        #[arg(long, default_value = "lbfgs")]
        method: String,
        /// Seed of the random start: Xoshiro256PlusPlus::seed_from_u64(SEED), each site drawn
        /// as (x, y) uniform in the bounding box, rejected until inside the domain.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Stop when the scale-free residual ε ≤ EPS (0 disables).
        #[arg(long, default_value_t = 1e-6)]
        tol: f64,
        /// Stop when Lu's ‖∇F‖/‖X‖ ≤ G (0 disables).
        #[arg(long, default_value_t = 0.0)]
        tol_grad: f64,
        /// Most iterations.
        #[arg(long, default_value_t = 100_000)]
        max_iter: usize,
        /// Random start: `uniform` in the domain, or `density` (sampled by ρ by rejection).
        #[arg(long, default_value = "uniform")]
        start: String,
        /// Start from these sites (x,y a line) instead of a random start.
        #[arg(long, value_name = "SITES.csv")]
        init: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "gersho-out")]
        out: PathBuf,
    },
    /// Evaluate the CVT energy, gradient and topology of a site set; prints one JSON line.
    Eval {
        /// Domain: unit, sq1, sq2, oct, hex, hexpat:MxR, periodic:WxH.
        #[arg(long, default_value = "unit")]
        domain: String,
        /// Density: uniform, rho1, rho2.
        #[arg(long, default_value = "uniform")]
        density: String,
        /// Use N uniform random sites instead of a file.
        #[arg(long, value_name = "N", conflicts_with = "sites")]
        random: Option<usize>,
        /// Seed of the random sites (Xoshiro256PlusPlus::seed_from_u64).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Site file: `x,y` a line, optional header.
        #[arg(required_unless_present = "random")]
        sites: Option<PathBuf>,
    },
    /// Presets reproducing the papers' tables; each prints our figures beside the paper's.
    Experiment {
        #[command(subcommand)]
        which: ExperimentCommand,
    },
    /// Benchmarks printing JSON lines.
    Bench {
        #[command(subcommand)]
        which: BenchCommand,
    },
}

#[derive(Subcommand)]
enum ExperimentCommand {
    /// Lu 2012 Table 3, column F_local: mean local-minimum energy over random starts (L-BFGS
    /// to Lu's ‖∇F‖/‖X‖ ≤ 1e-12) for the 7 rows, beside Lu's values and times.
    LuLocal {
        /// Random starts per row (seeds 1..=R).
        #[arg(long, default_value_t = 20)]
        runs: usize,
        /// Rows to run (1-based, comma-separated; default all 7).
        #[arg(long, value_delimiter = ',')]
        rows: Vec<usize>,
        /// Random starts: `density` (sampled by ρ) or `uniform`.
        #[arg(long, default_value = "density")]
        start: String,
        /// Worker threads for independent runs (results do not depend on it).
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// JSON file of every run.
        #[arg(long, default_value = "lu-local.json")]
        json: PathBuf,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// L-BFGS and Lloyd from uniform random sites in `unit`, and the multilevel method, to
    /// ε ≤ 1e-4 and 1e-6: iterations, evaluations, wall time and R (Lloyd is capped at
    /// --lloyd-max-iter iterations).
    Lbfgs {
        /// Site counts (default 1000, 4000, 16000).
        #[arg(long, value_delimiter = ',')]
        n: Vec<usize>,
        /// ε tolerances (default 1e-4, 1e-6).
        #[arg(long, value_delimiter = ',')]
        tol: Vec<f64>,
        /// Iteration cap of Lloyd (it converges far more slowly).
        #[arg(long, default_value_t = 2000)]
        lloyd_max_iter: usize,
        /// Skip Lloyd.
        #[arg(long)]
        no_lloyd: bool,
    },
    /// Full energy + gradient evaluations of uniform random sites in `unit`.
    Eval {
        /// Site counts (default 1e3, 1e4, 1e5, 1e6).
        #[arg(long, value_delimiter = ',')]
        n: Vec<usize>,
        /// Density: uniform, rho1, rho2.
        #[arg(long, default_value = "uniform")]
        density: String,
        /// Threads (the core evaluation is single-threaded in this version).
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Minimum repetitions per size.
        #[arg(long, default_value_t = 5)]
        reps: usize,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gersho: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<(), Box<dyn std::error::Error>> {
    match cli.command {
        Command::Run {
            domain,
            n,
            density,
            method,
            seed,
            tol,
            tol_grad,
            max_iter,
            start,
            init,
            out,
        } => run_local(
            &domain, n, &density, &method, seed, tol, tol_grad, max_iter, &start, init, &out,
        ),
        Command::Eval {
            domain,
            density,
            random,
            seed,
            sites,
        } => {
            let spec = DomainSpec::parse(&domain)?;
            let density = DensityKind::parse(&density)?;
            let sites = match (random, sites) {
                (Some(n), _) => {
                    if n == 0 {
                        return Err("--random needs at least one site".into());
                    }
                    gersho::random_sites(&spec.domain(), n, seed)
                }
                (None, Some(path)) => {
                    sites_io::read_sites(&path).map_err(|e| format!("{}: {e}", path.display()))?
                }
                (None, None) => unreachable!("clap requires one of them"),
            };
            let n = sites.len() / 2;
            let mut ev = Evaluator::new(n);
            let e = ev.evaluate(&spec.domain(), density, &sites)?;
            let ratio = if density == DensityKind::Uniform {
                serde_json::json!(e.ratio())
            } else {
                serde_json::Value::Null
            };
            let line = serde_json::json!({
                "domain": spec.name(),
                "density": density.name(),
                "n": e.n,
                "energy": e.energy,
                "ratio": ratio,
                "mass": e.mass,
                "area": e.area,
                "eps": e.eps,
                "grad_rel": e.grad_rel,
                "grad_norm": e.grad_norm,
                "interior_irregular": e.interior_irregular,
                "boundary_sites": e.boundary_sites,
            });
            println!("{line}");
            Ok(())
        }
        Command::Experiment { which } => match which {
            ExperimentCommand::LuLocal {
                runs,
                rows,
                start,
                threads,
                json,
            } => lu_local(runs, &rows, &start, threads, &json),
        },
        Command::Bench { which } => match which {
            BenchCommand::Lbfgs {
                n,
                tol,
                lloyd_max_iter,
                no_lloyd,
            } => {
                let sizes = if n.is_empty() {
                    vec![1000, 4000, 16000]
                } else {
                    n
                };
                let tols = if tol.is_empty() {
                    vec![1e-4, 1e-6]
                } else {
                    tol
                };
                if sizes.contains(&0) || tols.iter().any(|t| t.is_nan() || *t <= 0.0) {
                    return Err("bench lbfgs: n and tol must be positive".into());
                }
                for &n in &sizes {
                    for &t in &tols {
                        println!(
                            "{}",
                            bench::bench_local(Some(gersho::LocalMethod::Lbfgs), n, t, 100_000)?
                                .json()
                        );
                        println!("{}", bench::bench_local(None, n, t, 100_000)?.json());
                        if !no_lloyd {
                            println!(
                                "{}",
                                bench::bench_local(
                                    Some(gersho::LocalMethod::Lloyd),
                                    n,
                                    t,
                                    lloyd_max_iter
                                )?
                                .json()
                            );
                        }
                    }
                }
                Ok(())
            }
            BenchCommand::Eval {
                n,
                density,
                threads,
                reps,
            } => {
                if threads != 1 {
                    return Err("bench eval: only --threads 1 exists in this version (parallel evaluation comes with the std-adapter threads work)".into());
                }
                let density = DensityKind::parse(&density)?;
                let sizes = if n.is_empty() {
                    vec![1_000, 10_000, 100_000, 1_000_000]
                } else {
                    n
                };
                for n in sizes {
                    if n == 0 {
                        return Err("bench eval: n must be positive".into());
                    }
                    let b = bench::bench_eval(n, density, reps.max(5))?;
                    println!("{}", b.json());
                }
                Ok(())
            }
        },
    }
}

#[allow(clippy::too_many_arguments)]
fn run_local(
    domain: &str,
    n: usize,
    density: &str,
    method: &str,
    seed: u64,
    tol: f64,
    tol_grad: f64,
    max_iter: usize,
    start: &str,
    init: Option<PathBuf>,
    out: &std::path::Path,
) -> Result<(), Box<dyn std::error::Error>> {
    // Everything is checked before the output directory is touched.
    let spec = DomainSpec::parse(domain)?;
    let density = DensityKind::parse(density)?;
    let method = match method {
        "lbfgs" => Some(gersho::LocalMethod::Lbfgs),
        "lloyd" => Some(gersho::LocalMethod::Lloyd),
        "multilevel" => None,
        other => {
            return Err(
                format!("unknown method '{other}' (expected lbfgs, lloyd or multilevel)").into(),
            )
        }
    };
    if method.is_none() && init.is_some() {
        return Err("--method multilevel builds its own start: it takes no --init".into());
    }
    if !(tol >= 0.0 && tol_grad >= 0.0) {
        return Err("--tol and --tol-grad must be non-negative numbers".into());
    }
    if tol == 0.0 && tol_grad == 0.0 && max_iter == 0 {
        return Err("nothing would stop the run: give --tol, --tol-grad or --max-iter".into());
    }
    let mut sites = match &init {
        Some(path) => sites_io::read_sites(path).map_err(|e| format!("{}: {e}", path.display()))?,
        None => {
            if n == 0 {
                return Err("--n must be at least 1".into());
            }
            if n > MAX_SITES {
                return Err(format!(
                    "--n {n} exceeds the largest supported problem ({MAX_SITES} sites)"
                )
                .into());
            }
            match start {
                "uniform" => gersho::random_sites(&spec.domain(), n, seed),
                "density" => gersho::density_sites(&spec.domain(), density, n, seed),
                other => {
                    return Err(
                        format!("unknown --start '{other}' (expected uniform or density)").into(),
                    )
                }
            }
        }
    };
    gersho::core::validate_sites(&spec.domain(), &sites).map_err(|e| match &init {
        Some(p) => format!("{}: {e}", p.display()),
        None => e.to_string(),
    })?;
    let n = sites.len() / 2;
    let tolerances = gersho::Tolerances {
        eps: tol,
        grad_rel: tol_grad,
        max_iterations: max_iter,
    };
    let result = match method {
        Some(method) => gersho::minimize_sites(
            &spec.domain(),
            density,
            method,
            tolerances,
            &mut sites,
            &mut (),
        )?,
        None => {
            let (built, outcome) = gersho::local::multilevel_sites(
                &spec.domain(),
                density,
                n,
                seed,
                tolerances,
                &mut (),
            )?;
            sites = built;
            outcome
        }
    };
    let method_name = method.map_or("multilevel", |m| m.name());
    let e = result.evaluation;
    let ratio = if density == DensityKind::Uniform {
        serde_json::json!(e.ratio())
    } else {
        serde_json::Value::Null
    };
    let report = serde_json::json!({
        "method": method_name,
        "domain": spec.name(),
        "density": density.name(),
        "n": n,
        "seed": if init.is_some() { serde_json::Value::Null } else { serde_json::json!(seed) },
        "init": init.as_ref().map(|p| p.display().to_string()),
        "start": if init.is_some() { "file" } else { start },
        "energy": e.energy,
        "ratio": ratio,
        "mass": e.mass,
        "eps": e.eps,
        "grad_rel": e.grad_rel,
        "iterations": result.report.iterations,
        "evaluations": result.report.evaluations,
        "termination": result.report.termination.name(),
        "interior_irregular": e.interior_irregular,
        "boundary_sites": e.boundary_sites,
        "wall_s": result.wall_s,
        "threads": 1,
        "tol": tol,
        "tol_grad": tol_grad,
    });
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    gersho::output::write_atomic(
        &out.join("sites.csv"),
        sites_io::format_sites(&sites).as_bytes(),
    )?;
    let mut text = serde_json::to_string_pretty(&report)?;
    text.push('\n');
    gersho::output::write_atomic(&out.join("report.json"), text.as_bytes())?;
    let r = if density == DensityKind::Uniform {
        format!(" R = {:.6}", e.ratio())
    } else {
        String::new()
    };
    println!(
        "{} on {} ({}), n = {n}: F = {:.10e}{r}, eps = {:.2e}, {} iterations, {} evaluations, {} in {:.3} s -> {}",
        method_name,
        spec.name(),
        density.name(),
        e.energy,
        e.eps,
        result.report.iterations,
        result.report.evaluations,
        result.report.termination.name(),
        result.wall_s,
        out.display()
    );
    Ok(())
}

/// The largest site count the command line accepts (site indices are u32 in the core; the
/// buffers of 1e8 sites already take ≈ 11 GB).
const MAX_SITES: usize = 100_000_000;

fn lu_local(
    runs: usize,
    rows: &[usize],
    start: &str,
    threads: usize,
    json: &std::path::Path,
) -> Result<(), Box<dyn std::error::Error>> {
    use gersho::experiment::{lu_local_row, Start, LU_TABLE3};
    let start = match start {
        "density" => Start::Density,
        "uniform" => Start::Uniform,
        other => {
            return Err(format!("unknown --start '{other}' (expected density or uniform)").into())
        }
    };
    if runs == 0 {
        return Err("--runs must be at least 1".into());
    }
    let chosen: Vec<usize> = if rows.is_empty() {
        (1..=7).collect()
    } else {
        rows.to_vec()
    };
    if let Some(bad) = chosen.iter().find(|&&r| r == 0 || r > 7) {
        return Err(format!("--rows: row {bad} does not exist (1..=7)").into());
    }
    println!("Lu 2012 Table 3, F_local: {runs} random starts per row ({start:?} starts), L-BFGS to ‖g‖/‖X‖ ≤ 1e-12");
    println!(
        "{:>5} {:>4} {:>8} | {:>11} {:>11} {:>8} {:>11} | {:>9} {:>9}",
        "n", "dom", "rho", "ours mean", "Lu F_local", "ratio", "ours best", "ours t s", "Lu t s"
    );
    let mut report = Vec::new();
    for &r in &chosen {
        let row = &LU_TABLE3[r - 1];
        let runs_out = lu_local_row(row, runs, start, threads)?;
        let mean = runs_out.iter().map(|x| x.energy).sum::<f64>() / runs as f64;
        let best = runs_out
            .iter()
            .map(|x| x.energy)
            .fold(f64::INFINITY, f64::min);
        let t = runs_out.iter().map(|x| x.wall_s).sum::<f64>() / runs as f64;
        println!(
            "{:>5} {:>4} {:>8} | {:>11.4e} {:>11.4e} {:>8.4} {:>11.4e} | {:>9.3} {:>9.2}",
            row.n,
            row.domain,
            row.density.name(),
            mean,
            row.f_local,
            mean / row.f_local,
            best,
            t,
            row.t_local
        );
        report.push(serde_json::json!({
            "row": r, "n": row.n, "domain": row.domain, "density": row.density.name(),
            "lu_f_local": row.f_local, "lu_t_local": row.t_local, "mean": mean, "best": best, "mean_wall_s": t,
            "runs": runs_out.iter().map(|x| serde_json::json!({
                "seed": x.seed, "energy": x.energy, "grad_rel": x.grad_rel, "eps": x.eps,
                "iterations": x.iterations, "termination": x.termination, "wall_s": x.wall_s,
            })).collect::<Vec<_>>(),
        }));
    }
    let text = serde_json::to_string_pretty(
        &serde_json::json!({ "experiment": "lu-local", "start": format!("{start:?}"), "rows": report }),
    )?;
    gersho::output::write_atomic(json, text.as_bytes())?;
    println!("every run: {}", json.display());
    Ok(())
}
