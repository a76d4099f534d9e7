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
    /// Benchmarks printing JSON lines.
    Bench {
        #[command(subcommand)]
        which: BenchCommand,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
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
        Command::Bench { which } => match which {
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
