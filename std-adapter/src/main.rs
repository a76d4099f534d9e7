//! The `gersho` command line.

mod surface_cli;

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use clap::{Parser, Subcommand};
use gersho::progress::{Measure, Progress, Watch};
use gersho::{bench, sites_io, DensityKind, DomainSpec, Evaluator};

/// Centroidal Voronoi tessellations with low energy.
#[derive(Parser)]
#[command(name = "gersho", version, about, long_about = None)]
struct Cli {
    /// Draw no progress bar (by default one is drawn on stderr when stderr is a terminal).
    #[arg(long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

// Parsed once per process: the size of the `run` variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// Minimise the CVT energy from a random or given start, locally (L-BFGS, Lloyd,
    /// multilevel) or globally (MCM, descent, multistart); writes OUT/sites.csv,
    /// OUT/report.json (global methods also OUT/energy.csv), the dual mesh OUT/dual.obj and the
    /// pictures OUT/cells.svg, OUT/angles.svg and OUT/energy.svg, and prints a summary.
    Run {
        /// Domain: unit, sq1, sq2, oct, hex, hexpat:MxR, periodic:WxH or a polygon file.
        #[arg(long, default_value = "unit")]
        domain: String,
        /// Number of sites (ignored with --init).
        #[arg(long, default_value_t = 1000)]
        n: usize,
        /// Density: uniform, rho1, rho2, or image:FILE (a PGM or PNG picture stretched over the
        /// domain's bounding box, darker denser: ρ = 0.01 + 1 − grey/maxval, bilinear).
        #[arg(long, default_value = "uniform")]
        density: String,
        /// Method: lbfgs, lloyd, hierarchical (Wang 2016: coarse to fine from ~n/4^k sites,
        /// refined at Delaunay-edge midpoints, its own start from the seed; also called
        /// multilevel), hybrid (Ye 2019: hierarchical levels, each level's defects repaired
        /// by local optimisation, then MCM on the border band), or a global method from the
        /// random start's local minimiser: mcm (Lu 2012), descent or multistart.
        #[arg(long, default_value = "lbfgs")]
        method: String,
        /// Seed: the random start is drawn from Xoshiro256PlusPlus::seed_from_u64(SEED), each
        /// site (x, y) uniform in the bounding box, rejected until inside the domain; the
        /// global methods draw from the same generator after one jump().
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Stop when the scale-free residual ε ≤ EPS (0 disables; default 1e-6 for the local
        /// methods, 0 for the final polish of the global ones).
        #[arg(long)]
        tol: Option<f64>,
        /// Stop when Lu's ‖∇F‖/‖X‖ ≤ G (0 disables; default 0 for the local methods, Lu's 1e-12
        /// for the final polish of the global ones).
        #[arg(long)]
        tol_grad: Option<f64>,
        /// Most iterations (of each local minimisation).
        #[arg(long, default_value_t = 100_000)]
        max_iter: usize,
        /// Global methods: updates K (local minimisations after the start).
        #[arg(long, default_value_t = 200)]
        k: usize,
        /// Global methods: perturbation magnitude h (default Lu's: 0.8 for uniform, 1.2 for
        /// rho1, 0.6 for rho2).
        #[arg(long)]
        h: Option<f64>,
        /// MCM cooling: power6 (T_k = T0 (1 - k/K)^6; any powerR) or geometric:ALPHA.
        #[arg(long, default_value = "power6")]
        cooling: String,
        /// Global methods: minimise every update to the final tolerances (Lu's F_MCM200
        /// columns) instead of stopping updates early (the default, Lu's "Fast").
        #[arg(long)]
        full: bool,
        /// Global methods, "Fast": stop each update at ‖∇F‖/‖X‖ ≤ G (default Lu's 1e-7).
        #[arg(long)]
        update_tol_grad: Option<f64>,
        /// Global methods, "Fast": stop each update at ε ≤ EPS, the scale-free alternative for
        /// large n (default 0: off).
        #[arg(long)]
        update_tol: Option<f64>,
        /// Global methods: local search of every update, lbfgs (Lu's) or hybrid (L-BFGS, then
        /// Newton with the exact Hessian near the minimum).
        #[arg(long, default_value = "lbfgs")]
        search: String,
        /// MCM: neighbouring minimisers of the start sampled to calibrate T0 (Lu §4.2).
        #[arg(long, default_value_t = 10)]
        calibration: usize,
        /// MCM: the initial temperature T0 itself instead of the calibration (default: none,
        /// T0 is calibrated).
        #[arg(long)]
        t0: Option<f64>,
        /// MCM and descent: probability P that an update relocates one site (from a cell of
        /// low energy to the largest hole by a cell of high energy, ELBG's shift) instead of
        /// Lu's perturbation of all sites; 0 is Lu's MCM.
        #[arg(long, default_value_t = 0.0)]
        relocation: f64,
        /// Random start: `uniform` in the domain, or `density` (sampled by ρ by rejection).
        #[arg(long, default_value = "uniform")]
        start: String,
        /// Start from these sites (x,y a line) instead of a random start (default: none, the
        /// random start of --seed and --start).
        #[arg(long, value_name = "SITES.csv")]
        init: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "gersho-out")]
        out: PathBuf,
        /// Threads computing the cells of each evaluation (0 = every core). The results are
        /// the same bits for every thread count.
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Lanczos steps of the curvature check of the result: report.json's
        /// `min_curvature` is the lowest eigenvalue of the Hessian relative to the cells'
        /// masses, negative where the sites are not at a local minimum whatever their ε (1 is
        /// a site's curvature in its own fixed cell); 0 skips the check.
        #[arg(long, default_value_t = gersho::core::LanczosConfig::new().max_steps)]
        curvature_steps: usize,
        /// Local methods: after the method, escape every direction of negative curvature (a
        /// step along it, found by Lanczos) and minimise again by L-BFGS to the same
        /// tolerances, until none is left (report.json's second_order). A small ε alone does not
        /// make a minimum: stopped at ε ≤ 1e-4, L-BFGS can end on the slope of a saddle.
        #[arg(long)]
        second_order: bool,
        /// Skip the SVG pictures (cells.svg, angles.svg, energy.svg), e.g. for big runs;
        /// dual.obj is still written.
        #[arg(long)]
        no_pictures: bool,
        /// Global methods: write OUT/checkpoint.json at most every SECONDS (between two
        /// updates; 0: after every update), for `gersho resume OUT` (default: none).
        #[arg(long, value_name = "SECONDS")]
        checkpoint_every: Option<f64>,
        /// Global methods: independent chains from the same start, chain c on the stream after
        /// c long_jump()s (chain 0 is the single run's), spread over --threads; the best is
        /// kept, the same bits for every thread count (default 1; not with checkpoints).
        #[arg(long, default_value_t = 1)]
        chains: usize,
        /// Hybrid: MCM updates on the border band after the levels (Ye's last stage; a count,
        /// not Ye's time share β, so that seeded runs do not depend on the machine — the
        /// report gives the share it took). Default: 100000/n, at least 20 and at most 200.
        #[arg(long)]
        border_updates: Option<usize>,
        /// Hybrid: defect-repair passes per level (each with an empty hard set, while the
        /// last changed something).
        #[arg(long, default_value_t = 3)]
        repair_passes: usize,
        /// Hybrid: the border band of the MCM, sites within this many r of the boundary (r
        /// half the hexagonal spacing; the repair leaves 6r alone).
        #[arg(long, default_value_t = 8.0)]
        border_band: f64,
        /// Hybrid: stop each border MCM update at ε ≤ EPS.
        #[arg(long, default_value_t = 1e-5)]
        border_tol: f64,
    },
    /// Continue a global run from the checkpoint in DIR (written by `run --checkpoint-every`):
    /// it ends with the same sites.csv, energy.csv and energies in report.json as the run
    /// would have uninterrupted, and keeps checkpointing as it did.
    Resume {
        /// The output directory of the run, holding checkpoint.json.
        dir: PathBuf,
    },
    /// Evaluate the CVT energy, gradient and topology of a site set; prints one JSON line.
    Eval {
        /// Domain: unit, sq1, sq2, oct, hex, hexpat:MxR, periodic:WxH or a polygon file.
        #[arg(long, default_value = "unit")]
        domain: String,
        /// Density: uniform, rho1, rho2, or image:FILE (a PGM or PNG picture stretched over the
        /// domain's bounding box, darker denser: ρ = 0.01 + 1 − grey/maxval, bilinear).
        #[arg(long, default_value = "uniform")]
        density: String,
        /// Use N uniform random sites instead of a file (default: none, read SITES).
        #[arg(long, value_name = "N", conflicts_with = "sites")]
        random: Option<usize>,
        /// Seed of the random sites (Xoshiro256PlusPlus::seed_from_u64).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Site file: `x,y` a line, optional header.
        #[arg(required_unless_present = "random")]
        sites: Option<PathBuf>,
        /// Lanczos steps of the curvature check of the sites: `min_curvature` is the lowest
        /// eigenvalue of the Hessian relative to the cells' masses, negative where the sites
        /// are not at a local minimum whatever their ε (1 is a site's curvature in its own
        /// fixed cell); 0 skips the check.
        #[arg(long, default_value_t = gersho::core::LanczosConfig::new().max_steps)]
        curvature_steps: usize,
        /// Also write the dual mesh and the pictures (dual.obj, cells.svg, angles.svg) into
        /// this directory (default: none, only the JSON line).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// With --out: skip the SVG pictures.
        #[arg(long, requires = "out")]
        no_pictures: bool,
    },
    /// Remesh a surface (Lu 2012 §5.4): a constrained CVT of N sites on a triangle mesh
    /// (L-BFGS, or MCM from its local minimiser), whose dual triangle mesh is the new mesh;
    /// writes OUT/remesh.obj, OUT/sites.csv (x,y,z), OUT/report.json (energy, regular
    /// vertices, smallest-angle statistics, before and after MCM), OUT/angles.svg (the
    /// smallest-angle histogram) and OUT/remesh.svg (a picture, irregular vertices marked).
    Remesh {
        /// Input mesh (Wavefront OBJ; polygons are fan-triangulated). Default: the generated
        /// ellipsoid of --ellipsoid.
        #[arg(long, value_name = "IN.obj")]
        mesh: Option<PathBuf>,
        /// Without --mesh: the ellipsoid A,B,C (semi-axes) as an icosphere subdivided S times
        /// (20·4^S triangles) and scaled to it.
        #[arg(long, default_value = "1,0.6,0.4:5", value_name = "A,B,C:S")]
        ellipsoid: String,
        /// Number of sites.
        #[arg(long, default_value_t = 1000)]
        n: usize,
        /// Density: uniform, or curvature3 (Lu Fig. 17: ρ = |K|³, K the Gaussian curvature —
        /// exact on the generated ellipsoid, else discrete — floored at 1e-6 of its maximum).
        #[arg(long, default_value = "uniform")]
        density: String,
        /// Method: lbfgs (the local minimiser of a random start) or mcm (Lu 2012 from it).
        #[arg(long, default_value = "lbfgs")]
        method: String,
        /// MCM updates K (Lu §5.4: 100).
        #[arg(long, default_value_t = 100)]
        k: usize,
        /// MCM perturbation h, times √(cell area) (Lu §5.4: 0.8).
        #[arg(long, default_value_t = 0.8)]
        h: f64,
        /// Seed: the start is drawn from Xoshiro256PlusPlus::seed_from_u64(SEED), triangles by
        /// area·ρ^½, a uniform point in each; MCM draws after one jump().
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// ε tolerance of the local minimisations (scale-free residual along the surface).
        #[arg(long, default_value_t = 1e-5)]
        tol: f64,
        /// ε tolerance of MCM's final polish.
        #[arg(long, default_value_t = 1e-6)]
        polish_tol: f64,
        /// Threads of each evaluation (0 = every core). The results are the same bits for
        /// every thread count.
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Output directory.
        #[arg(long, default_value = "gersho-out/remesh")]
        out: PathBuf,
    },
    /// Presets reproducing the papers' tables and figures; each prints our figures beside the
    /// paper's (`gersho experiment list` names them all with their commands).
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
    /// List every preset: the table or figure it reproduces and the exact command it runs.
    List,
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
    /// Lu 2012 Table 3, MCM columns: K = 200 from random starts (seeds 1..=R), Lu's h and
    /// cooling, "Fast" (updates to ‖∇F‖/‖X‖ ≤ 1e-7, polish to 1e-12) or --full.
    LuTable3 {
        #[command(flatten)]
        common: GlobalCommon,
        /// Rows to run (1-based, comma-separated; default all 7).
        #[arg(long, value_delimiter = ',')]
        rows: Vec<usize>,
        /// Fully minimise every update (Lu's F_MCM200 column).
        #[arg(long)]
        full: bool,
        /// JSON file of every run (with its sites).
        #[arg(long, default_value = "lu-table3.json")]
        json: PathBuf,
    },
    /// Lu 2012 Table 2: MCM energy against K for 100/sq1, 444/sq2/rho1, 256/sq1/rho2.
    LuTable2 {
        #[command(flatten)]
        common: GlobalCommon,
        /// Cases (sq1, sq2rho1, sq1rho2; default all three).
        #[arg(long, value_delimiter = ',')]
        cases: Vec<String>,
        /// K values (default Lu's 100, 200, 1000, 3000).
        #[arg(long, value_delimiter = ',')]
        k: Vec<usize>,
        /// JSON file of every run.
        #[arg(long, default_value = "lu-table2.json")]
        json: PathBuf,
    },
    /// Lu 2012 Figs. 11–13: multistart, descent and MCM with K = 200 from one local minimiser
    /// (Fig. 11's protocol; --random-starts for Figs. 12–13's, a new one per run).
    LuFig11 {
        #[command(flatten)]
        common: GlobalCommon,
        /// Case: oct (Fig. 11), sq2rho1 (Fig. 12), sq1rho2 (Fig. 13).
        #[arg(long, default_value = "oct")]
        case: String,
        /// Start every run from its own random local minimiser.
        #[arg(long)]
        random_starts: bool,
        /// Updates K of every method.
        #[arg(long, default_value_t = 200)]
        k: usize,
        /// JSON file of every run.
        #[arg(long, default_value = "lu-fig11.json")]
        json: PathBuf,
    },
    /// Lu 2012 Fig. 1: 2000 sites in oct, regular (valence 6) interior sites of the local
    /// minimiser and after MCM (K = 200), beside Lu's 1631 and 1767 of 1849.
    LuFig1 {
        #[command(flatten)]
        common: GlobalCommon,
        /// Updates K.
        #[arg(long, default_value_t = 200)]
        k: usize,
        /// JSON file of every run.
        #[arg(long, default_value = "lu-fig1.json")]
        json: PathBuf,
    },
    /// Ye 2019 Fig. 7: defects of a local minimiser repaired by local random perturbation, and
    /// of Ye's whole hybrid method from the same seed (periodic unit square, 2000 sites; also
    /// any domain, e.g. oct for Lu's Fig. 1 count).
    YeFig7 {
        /// Domain.
        #[arg(long, default_value = "periodic:1x1")]
        domain: String,
        /// Sites.
        #[arg(long, default_value_t = 2000)]
        n: usize,
        /// Runs (seeds 1..=R).
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Tries per defect before it joins the hard set (Ye's m_rd).
        #[arg(long, default_value_t = 4)]
        tries: usize,
        /// Largest relative energy rise of a kept try (default inf: Ye's rules judge defects
        /// only; the final minimisation lowers the energy).
        #[arg(long, default_value_t = f64::INFINITY)]
        max_energy_rise: f64,
        /// Repair passes (each with an empty hard set, while the last changed something).
        #[arg(long, default_value_t = 6)]
        passes: usize,
        /// JSON file of every run.
        #[arg(long, default_value = "ye-fig7.json")]
        json: PathBuf,
    },
    /// Ye 2019 Tables 1–2 on unit: traditional (random start, L-BFGS to ε ≤ 1e-4), MCM,
    /// hierarchical and hybrid energies and times, as improvements over our own traditional
    /// column beside Ye's (Ye's energy scale is ≈ 12× ours).
    YeTable1 {
        /// Site counts (comma-separated; default Ye's 100, 250, 500, 1000, 2000, 4000, 8000,
        /// 16000).
        #[arg(long, value_delimiter = ',')]
        sizes: Vec<usize>,
        /// Runs (seeds 1..=R) per size.
        #[arg(long, default_value_t = 1)]
        runs: usize,
        /// MCM updates K (Ye: 200).
        #[arg(long, default_value_t = 200)]
        mcm_k: usize,
        /// The MCM column only up to this many sites (its K full minimisations take Ye
        /// 1914 s at 16000; 0: no MCM column).
        #[arg(long, default_value_t = 1000)]
        mcm_up_to: usize,
        /// Hybrid: MCM updates on the border band (default: 100000/n, at least 20 and at
        /// most 200).
        #[arg(long)]
        border_updates: Option<usize>,
        /// Threads (0 = every core; the results are the same bits for every count).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// JSON file of every run.
        #[arg(long, default_value = "ye-table1.json")]
        json: PathBuf,
    },
    /// Lu 2012 Fig. 17: an ellipsoid (semi-axes 1, 0.6, 0.4; an icosphere subdivided S times)
    /// with ρ = |K|³, 1000 sites: regular vertices and smallest angles of the dual mesh of the
    /// local minimiser and after MCM (K = 100, h = 0.8), beside Lu's 878 and 942.
    LuFig17 {
        /// Runs (seeds 1..=R).
        #[arg(long, default_value_t = 1)]
        runs: usize,
        /// Sites.
        #[arg(long, default_value_t = 1000)]
        n: usize,
        /// MCM updates K.
        #[arg(long, default_value_t = 100)]
        k: usize,
        /// Subdivisions of the icosphere (20·4^S triangles).
        #[arg(long, default_value_t = 5)]
        subdivisions: u32,
        /// Threads for independent runs (results do not depend on it).
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Threads of each evaluation inside a run, on top of --threads (results do not
        /// depend on it; 0 = every core).
        #[arg(long, default_value_t = 1)]
        eval_threads: usize,
        /// JSON file of every run.
        #[arg(long, default_value = "lu-fig17.json")]
        json: PathBuf,
    },
    /// Lu 2012 Figs. 9–10: MCM on hexpat:MxR from random starts against the known optimum
    /// F* = n·5√3/8.
    Hexpat {
        #[command(flatten)]
        common: GlobalCommon,
        /// Pattern size MxR.
        #[arg(long, default_value = "20x20")]
        size: String,
        /// Updates K.
        #[arg(long, default_value_t = 200)]
        k: usize,
        /// JSON file of every run.
        #[arg(long, default_value = "hexpat.json")]
        json: PathBuf,
    },
}

/// Options every global experiment takes.
#[derive(clap::Args)]
struct GlobalCommon {
    /// Runs (seeds 1..=R).
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Worker threads for independent runs (results do not depend on it).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Local search of every update: lbfgs (Lu's) or hybrid (L-BFGS, then Newton).
    #[arg(long, default_value = "lbfgs")]
    search: String,
    /// Quadrature rule of every evaluation, ORDER[:REACH] (pieces up to REACH length scales of
    /// the density; inf: never split, the rule once per fan triangle, as fixed-rule CVT codes
    /// do). The tables then show energies in that rule, and the default rule's beside them.
    /// Default: order 6, reach 1 (for the updates of "Fast" runs reach 3 under rho1, 2 under
    /// rho2). No effect under ρ ≡ 1, whose moments are exact.
    #[arg(long)]
    quadrature: Option<String>,
    /// MCM and descent: probability that an update relocates one site (ELBG's shift, from a
    /// cell of low energy to the largest hole by a cell of high energy) instead of Lu's
    /// perturbation; 0 is Lu's MCM.
    #[arg(long, default_value_t = 0.0)]
    relocation: f64,
}

impl GlobalCommon {
    /// Lu's settings for `density` with this experiment's local search and quadrature rule.
    fn settings(
        &self,
        method: gersho::GlobalMethod,
        density: DensityKind,
    ) -> Result<gersho::GlobalSettings, String> {
        let mut settings = gersho::GlobalSettings::lu(method, density, 0);
        settings.search = gersho::global::Search::parse(&self.search)?;
        settings.quadrature = self
            .quadrature
            .as_deref()
            .map(gersho::global::RuleChoice::parse)
            .transpose()?;
        if !(0.0..=1.0).contains(&self.relocation) {
            return Err("--relocation must be a probability, in [0, 1]".into());
        }
        settings.config.relocation = self.relocation;
        Ok(settings)
    }
}

#[derive(Subcommand)]
enum BenchCommand {
    /// L-BFGS and Lloyd from uniform random sites in `unit`, and the multilevel method (also
    /// followed by the escape from negative curvature, multilevel+second-order), to ε ≤ 1e-4
    /// and 1e-6: iterations, evaluations, wall time, R and the result's lowest curvature
    /// (untimed; negative: not a minimum) (Lloyd is capped at --lloyd-max-iter iterations).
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
        /// lbfgs (L-BFGS, multilevel, multilevel+second-order, Lloyd), newton (truncated
        /// Newton and the hybrid, from the random and the multilevel start), all, or mcm (Lu's
        /// re-minimisations).
        #[arg(long, default_value = "lbfgs")]
        method: String,
    },
    /// Independent MCM chains on one thread and on several: wall times and speed-up (the
    /// results must agree to the bit).
    Chains {
        /// Sites (in sq1).
        #[arg(long, default_value_t = 100)]
        n: usize,
        /// Updates per chain.
        #[arg(long, default_value_t = 40)]
        k: usize,
        /// Chains.
        #[arg(long, default_value_t = 4)]
        chains: usize,
        /// Threads of the parallel run (default 2).
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Timed repetitions of each run, interleaved (the medians are reported).
        #[arg(long, default_value_t = 5)]
        reps: usize,
    },
    /// Region-restricted minimisation (about 100 free sites) inside ever larger problems: the
    /// time per region should not grow with n.
    Region {
        /// Site counts of the whole problem (default 1e4, 1e5, 1e6).
        #[arg(long, value_delimiter = ',')]
        n: Vec<usize>,
        /// Regions minimised per size.
        #[arg(long, default_value_t = 10)]
        centres: usize,
        /// Radius of the free sites in units of r (half the spacing; Ye's R_inner is 7).
        #[arg(long, default_value_t = 11.0)]
        inner: f64,
    },
    /// Full energy + gradient evaluations of uniform random sites in `unit`.
    Eval {
        /// Site counts (default 1e3, 1e4, 1e5, 1e6).
        #[arg(long, value_delimiter = ',')]
        n: Vec<usize>,
        /// Density: uniform, rho1, rho2, or image:FILE (a PGM or PNG picture stretched over the
        /// unit square, darker denser).
        #[arg(long, default_value = "uniform")]
        density: String,
        /// Thread counts to time, comma-separated (0 = all cores); every count must give the
        /// same energy bits, and each line after the first count's carries the speed-up.
        #[arg(long, value_delimiter = ',', default_values_t = [1usize])]
        threads: Vec<usize>,
        /// Minimum repetitions per size.
        #[arg(long, default_value_t = 5)]
        reps: usize,
    },
    /// Surface CCVT evaluations (the RVD and the gradient along the surface) of N random
    /// sites on the ellipsoid 1,0.6,0.4 (as `gersho remesh` starts) on one thread and on
    /// several: median wall times, speed-up, and whether every thread count gives the first
    /// one's bits (the command fails if not).
    Surface {
        /// Site counts (default 1000, 10000).
        #[arg(long, value_delimiter = ',')]
        n: Vec<usize>,
        /// Subdivisions of the icosphere (20·4^S triangles; 5: 20,480).
        #[arg(long, default_value_t = 5)]
        subdivisions: u32,
        /// Thread counts to time, comma-separated (0 = all cores); each line after the first
        /// count's carries the speed-up.
        #[arg(long, value_delimiter = ',', default_values_t = [1usize, 2])]
        threads: Vec<usize>,
        /// Minimum repetitions per size (at least 5).
        #[arg(long, default_value_t = 5)]
        reps: usize,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        // The shells' status of a run ended by SIGINT (128 + 2); its outputs are written.
        Ok(()) if gersho::progress::interrupted() => ExitCode::from(130),
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gersho: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<(), Box<dyn std::error::Error>> {
    let progress = Progress::on_stderr(cli.quiet);
    dispatch(cli.command, &progress, None)
}

/// Runs `command`; `resume` is the saved run a `gersho resume` continues.
fn dispatch(
    command: Command,
    progress: &Progress,
    resume: Option<gersho::checkpoint::Saved>,
) -> Result<(), Box<dyn std::error::Error>> {
    match command {
        Command::Run {
            domain,
            n,
            density,
            method,
            seed,
            tol,
            tol_grad,
            max_iter,
            k,
            h,
            cooling,
            full,
            update_tol_grad,
            update_tol,
            search,
            calibration,
            t0,
            relocation,
            start,
            init,
            out,
            threads,
            curvature_steps,
            second_order,
            no_pictures,
            checkpoint_every,
            chains,
            border_updates,
            repair_passes,
            border_band,
            border_tol,
        } => {
            let global = GlobalArgs {
                checkpoint_every,
                chains,
                border_updates,
                repair_passes,
                border_band,
                border_tol,
                k,
                h,
                cooling,
                full,
                update_tol_grad,
                update_tol,
                search,
                calibration,
                t0,
                relocation,
            };
            run_method(
                &domain,
                n,
                &density,
                &method,
                seed,
                tol,
                tol_grad,
                max_iter,
                &global,
                &start,
                init,
                &out,
                threads,
                curvature_steps,
                second_order,
                !no_pictures,
                progress,
                resume,
            )
        }
        Command::Eval {
            domain,
            density,
            random,
            seed,
            sites,
            curvature_steps,
            out,
            no_pictures,
        } => {
            let spec = DomainSpec::parse(&domain)?;
            let density = DensityKind::from_arg(&density)?;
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
            let (e, quality) = ev.evaluate_quality(&spec.domain(), density.clone(), &sites)?;
            let curvature =
                curvature_check(&mut ev, &spec.domain(), &density, &sites, curvature_steps)?;
            let ratio = if density == DensityKind::Uniform {
                serde_json::json!(e.ratio())
            } else {
                serde_json::Value::Null
            };
            let mut line = serde_json::json!({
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
                "quality": gersho::output::quality_json(&quality),
            });
            if let serde_json::Value::Object(m) = &mut line {
                m.extend(gersho::output::curvature_json(curvature.as_ref()));
            }
            if let Some(dir) = &out {
                std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
                let t = gersho::tessellation::Tessellation::capture(
                    &spec.domain(),
                    density.clone(),
                    &sites,
                )?;
                let caption = caption("eval", spec.name(), &density, &t.evaluation);
                gersho::pictures::write_all(dir, &t, &caption, None, !no_pictures)
                    .map_err(|e| format!("{}: {e}", dir.display()))?;
            }
            println!("{line}");
            Ok(())
        }
        Command::Remesh {
            mesh,
            ellipsoid,
            n,
            density,
            method,
            k,
            h,
            seed,
            tol,
            polish_tol,
            threads,
            out,
        } => surface_cli::remesh_command(
            surface_cli::RemeshArgs {
                mesh,
                ellipsoid,
                n,
                density,
                method,
                k,
                h,
                seed,
                tol,
                polish_tol,
                threads,
                out,
            },
            progress,
        ),
        Command::Resume { dir } => {
            let saved = gersho::checkpoint::load(&dir)?;
            // The saved command's relative paths are relative to the directory it ran in.
            let dir = std::fs::canonicalize(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
            let args = std::iter::once("gersho".to_string()).chain(saved.args.iter().cloned());
            let mut stored = Cli::try_parse_from(args)
                .map_err(|e| format!("{}: the saved command does not parse: {e}", dir.display()))?;
            match &mut stored.command {
                Command::Run { out, .. } => *out = dir.clone(),
                _ => {
                    return Err(format!("{}: the saved command is not a run", dir.display()).into())
                }
            }
            std::env::set_current_dir(&saved.cwd)
                .map_err(|e| format!("{}: {e}", saved.cwd.display()))?;
            dispatch(stored.command, progress, Some(saved))
        }
        Command::Experiment { which } => {
            // Ctrl-C stops the runs in flight at their next event; the finished ones are
            // printed and written with "interrupted": true. Without a handler (it cannot be
            // installed twice) the experiment is only not interruptible.
            let stop = match which {
                ExperimentCommand::List => None,
                _ => gersho::progress::interrupt_flag().ok(),
            };
            experiment(which, progress, stop)
        }
        Command::Bench { which } => match which {
            BenchCommand::Lbfgs {
                n,
                tol,
                lloyd_max_iter,
                no_lloyd,
                method,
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
                let (first, second, mcm) = bench::methods(&method)?;
                if mcm {
                    return Ok(bench::print_reminimize_rows(20)?);
                }
                for &n in &sizes {
                    for &t in &tols {
                        if second {
                            bench::print_newton_rows(n, t)?;
                        }
                        if !first {
                            continue;
                        }
                        println!(
                            "{}",
                            bench::bench_local(Some(gersho::LocalMethod::Lbfgs), n, t, 100_000)?
                                .json()
                        );
                        println!("{}", bench::bench_local(None, n, t, 100_000)?.json());
                        println!("{}", bench::bench_second_order(n, t)?.json());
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
            BenchCommand::Chains {
                n,
                k,
                chains,
                threads,
                reps,
            } => {
                if n < 3 || k == 0 || chains == 0 || threads == 0 || reps == 0 {
                    return Err(
                        "bench chains: --n ≥ 3, --k, --chains, --threads and --reps ≥ 1".into(),
                    );
                }
                println!(
                    "{}",
                    bench::bench_chains(n, k, chains, threads, reps)?.json()
                );
                Ok(())
            }
            BenchCommand::Region { n, centres, inner } => {
                let sizes = if n.is_empty() {
                    vec![10_000, 100_000, 1_000_000]
                } else {
                    n
                };
                if centres == 0 || !(inner > 0.0 && inner.is_finite()) {
                    return Err("bench region: --centres and --inner must be positive".into());
                }
                for n in sizes {
                    if n < 100 {
                        return Err("bench region: n must be at least 100".into());
                    }
                    println!("{}", bench::bench_region(n, centres, inner)?.json());
                }
                Ok(())
            }
            BenchCommand::Eval {
                n,
                density,
                threads,
                reps,
            } => {
                let pools = threads
                    .iter()
                    .map(|&t| gersho::Threads::new(t).map(std::sync::Arc::new))
                    .collect::<Result<Vec<_>, _>>()?;
                let density = DensityKind::from_arg(&density)?;
                let sizes = if n.is_empty() {
                    vec![1_000, 10_000, 100_000, 1_000_000]
                } else {
                    n
                };
                for n in sizes {
                    if n == 0 {
                        return Err("bench eval: n must be positive".into());
                    }
                    let results = bench::bench_eval(n, density.clone(), reps.max(5), &pools)?;
                    for b in &results {
                        let baseline = (!std::ptr::eq(b, &results[0])).then(|| &results[0]);
                        println!("{}", b.json(baseline));
                    }
                }
                Ok(())
            }
            BenchCommand::Surface {
                n,
                subdivisions,
                threads,
                reps,
            } => {
                if threads.is_empty() {
                    return Err("bench surface: --threads needs at least one count".into());
                }
                let pools = threads
                    .iter()
                    .map(|&t| gersho::Threads::new(t).map(std::sync::Arc::new))
                    .collect::<Result<Vec<_>, _>>()?;
                let sizes = if n.is_empty() { vec![1_000, 10_000] } else { n };
                let mut differ = Vec::new();
                for n in sizes {
                    if n < 4 {
                        return Err("bench surface: n must be at least 4".into());
                    }
                    let results = bench::bench_surface(n, subdivisions, reps.max(5), &pools)?;
                    for b in &results {
                        let baseline = (!std::ptr::eq(b, &results[0])).then(|| &results[0]);
                        println!("{}", b.json(baseline));
                        if !b.same_bits {
                            differ.push(format!("n = {n}, {} threads", b.threads));
                        }
                    }
                }
                if differ.is_empty() {
                    Ok(())
                } else {
                    Err(format!("bench surface: different bits for {}", differ.join("; ")).into())
                }
            }
        },
    }
}

/// Runs an experiment preset; `stop` is the Ctrl-C flag.
fn experiment(
    which: ExperimentCommand,
    progress: &Progress,
    stop: Option<&AtomicBool>,
) -> Result<(), Box<dyn std::error::Error>> {
    match which {
        ExperimentCommand::List => {
            print!("{}", gersho::presets::listing());
            Ok(())
        }
        ExperimentCommand::LuLocal {
            runs,
            rows,
            start,
            threads,
            json,
        } => lu_local(runs, &rows, &start, threads, &json, progress, stop),
        ExperimentCommand::LuTable3 {
            common,
            rows,
            full,
            json,
        } => lu_table3(&common, &rows, full, &json, progress, stop),
        ExperimentCommand::LuTable2 {
            common,
            cases,
            k,
            json,
        } => lu_table2(&common, &cases, &k, &json, progress, stop),
        ExperimentCommand::LuFig11 {
            common,
            case,
            random_starts,
            k,
            json,
        } => lu_fig11(&common, &case, random_starts, k, &json, progress, stop),
        ExperimentCommand::LuFig1 { common, k, json } => lu_fig1(&common, k, &json, progress, stop),
        ExperimentCommand::LuFig17 {
            runs,
            n,
            k,
            subdivisions,
            threads,
            eval_threads,
            json,
        } => surface_cli::lu_fig17(
            runs,
            n,
            k,
            subdivisions,
            (threads, eval_threads),
            &json,
            progress,
            stop,
        ),
        ExperimentCommand::YeFig7 {
            domain,
            n,
            runs,
            tries,
            max_energy_rise,
            passes,
            json,
        } => ye_fig7(
            &domain,
            n,
            runs,
            tries,
            max_energy_rise,
            passes,
            &json,
            stop,
        ),
        ExperimentCommand::Hexpat {
            common,
            size,
            k,
            json,
        } => hexpat(&common, &size, k, &json, progress, stop),
        ExperimentCommand::YeTable1 {
            sizes,
            runs,
            mcm_k,
            mcm_up_to,
            border_updates,
            threads,
            json,
        } => ye_table1(
            &gersho::experiment::YeTable1 {
                sizes: if sizes.is_empty() {
                    gersho::experiment::YE_TABLE1_SIZES.to_vec()
                } else {
                    sizes
                },
                runs,
                mcm_k,
                mcm_up_to,
                border_updates,
                threads,
            },
            &json,
            stop,
        ),
    }
}

/// True once Ctrl-C stopped the experiment: no further run starts.
fn stopped(stop: Option<&AtomicBool>) -> bool {
    stop.is_some_and(|s| s.load(std::sync::atomic::Ordering::SeqCst))
}

/// The options of `gersho run` that only the global and hybrid methods use.
struct GlobalArgs {
    checkpoint_every: Option<f64>,
    chains: usize,
    border_updates: Option<usize>,
    repair_passes: usize,
    border_band: f64,
    border_tol: f64,
    k: usize,
    h: Option<f64>,
    cooling: String,
    full: bool,
    update_tol_grad: Option<f64>,
    update_tol: Option<f64>,
    search: String,
    calibration: usize,
    t0: Option<f64>,
    relocation: f64,
}

/// The method `gersho run` was asked for.
enum Method {
    Local(gersho::LocalMethod),
    Hierarchical,
    Hybrid(Box<gersho::core::HybridCvtConfig>),
    Global(Box<gersho::GlobalSettings>),
}

fn non_negative(name: &str, v: Option<f64>) -> Result<(), String> {
    match v {
        Some(x) if !(x >= 0.0 && x.is_finite()) => {
            Err(format!("{name} must be a non-negative number"))
        }
        _ => Ok(()),
    }
}

#[allow(clippy::too_many_arguments)]
fn run_method(
    domain: &str,
    n: usize,
    density: &str,
    method: &str,
    seed: u64,
    tol: Option<f64>,
    tol_grad: Option<f64>,
    max_iter: usize,
    global: &GlobalArgs,
    start: &str,
    init: Option<PathBuf>,
    out: &std::path::Path,
    threads: usize,
    curvature_steps: usize,
    second_order: bool,
    pictures: bool,
    progress: &Progress,
    resume: Option<gersho::checkpoint::Saved>,
) -> Result<(), Box<dyn std::error::Error>> {
    // Everything is checked before the output directory is touched.
    let spec = DomainSpec::parse(domain)?;
    let density = DensityKind::from_arg(density)?;
    non_negative("--tol", tol)?;
    non_negative("--tol-grad", tol_grad)?;
    non_negative("--update-tol", global.update_tol)?;
    non_negative("--update-tol-grad", global.update_tol_grad)?;
    non_negative("--h", global.h)?;
    non_negative("--t0", global.t0)?;
    let pool = std::sync::Arc::new(gersho::Threads::new(threads)?);
    non_negative("--checkpoint-every", global.checkpoint_every)?;
    if global.chains == 0 {
        return Err("--chains must be at least 1".into());
    }
    if global.chains > 1 && (global.checkpoint_every.is_some() || resume.is_some()) {
        return Err("--chains > 1 cannot be checkpointed (run the chains one by one)".into());
    }
    if global.relocation != 0.0 && !matches!(method, "mcm" | "descent") {
        return Err("--relocation is a proposal of mcm and descent only".into());
    }
    if second_order && matches!(method, "mcm" | "descent" | "multistart") {
        return Err(
            "--second-order follows a local method (lbfgs, lloyd, hierarchical, hybrid)".into(),
        );
    }
    let method = match method {
        "lbfgs" => Method::Local(gersho::LocalMethod::Lbfgs),
        "lloyd" => Method::Local(gersho::LocalMethod::Lloyd),
        "hierarchical" | "multilevel" => Method::Hierarchical,
        "hybrid" => {
            if global.repair_passes == 0 {
                return Err("--repair-passes must be at least 1".into());
            }
            let mut config = gersho::core::HybridCvtConfig::for_sites(n);
            if let Some(k) = global.border_updates {
                config.border.updates = k;
            }
            config.passes = global.repair_passes;
            if !(global.border_band > 0.0 && global.border_band.is_finite()) {
                return Err("--border-band must be a positive number".into());
            }
            config.border_band = global.border_band;
            if !(global.border_tol > 0.0 && global.border_tol.is_finite()) {
                return Err("--border-tol must be a positive number".into());
            }
            config.border.intermediate.tol_eps = global.border_tol;
            Method::Hybrid(Box::new(config))
        }
        other => match gersho::GlobalMethod::parse(other) {
            Some(g) => {
                let mut settings = gersho::GlobalSettings::lu(g, density.clone(), seed);
                settings.search = gersho::global::Search::parse(&global.search)?;
                settings.threads = std::sync::Arc::clone(&pool);
                let c = &mut settings.config;
                c.updates = global.k;
                if let Some(h) = global.h {
                    c.h = h;
                }
                c.cooling = gersho::global::parse_cooling(&global.cooling)?;
                c.calibration_samples = global.calibration;
                c.initial_temperature = global.t0;
                if !(0.0..=1.0).contains(&global.relocation) {
                    return Err("--relocation must be a probability, in [0, 1]".into());
                }
                c.relocation = global.relocation;
                let polish = (tol.unwrap_or(0.0), tol_grad.unwrap_or(1e-12));
                let updates = if global.full {
                    polish
                } else {
                    (
                        global.update_tol.unwrap_or(0.0),
                        global.update_tol_grad.unwrap_or(1e-7),
                    )
                };
                if polish == (0.0, 0.0) || updates == (0.0, 0.0) {
                    return Err("nothing would stop the local searches: give a tolerance".into());
                }
                gersho::global::set_tolerances(c, updates, polish);
                for stage in [&mut c.intermediate, &mut c.polish] {
                    stage.max_iterations = max_iter;
                    stage.max_evaluations = max_iter.saturating_mul(4).max(16);
                }
                Method::Global(Box::new(settings))
            }
            None => return Err(format!(
                "unknown method '{other}' (expected lbfgs, lloyd, hierarchical, hybrid, mcm, descent or multistart)"
            )
            .into()),
        },
    };
    if resume.is_some() && !matches!(method, Method::Global(_)) {
        return Err("the saved command is not a global run: nothing to resume".into());
    }
    if global.checkpoint_every.is_some() && !matches!(method, Method::Global(_)) {
        return Err(
            "--checkpoint-every applies to the global methods (mcm, descent, multistart)".into(),
        );
    }
    if matches!(method, Method::Hierarchical | Method::Hybrid(_)) && init.is_some() {
        return Err(
            "--method hierarchical and hybrid build their own start: they take no --init".into(),
        );
    }
    let tol = tol.unwrap_or(if matches!(method, Method::Global(_)) {
        0.0
    } else {
        1e-6
    });
    let tol_grad = tol_grad.unwrap_or(0.0);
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
                "density" => gersho::density_sites(&spec.domain(), density.clone(), n, seed),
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
    let mut extra = serde_json::Map::new();
    let mut trace = None;
    // Without a handler (it cannot be installed twice) the run is only not interruptible.
    let stop = gersho::progress::interrupt_flag().ok();
    let (measure, steps) = match &method {
        Method::Global(s) => (Measure::Updates, s.config.updates),
        _ => (
            Measure::Local {
                eps: tol,
                grad_rel: tol_grad,
            },
            0,
        ),
    };
    let done = resume.as_ref().map_or(0, |s| s.run.state.updates as u64);
    progress.begin_at(
        &format!("{n} sites"),
        gersho::progress::steps(measure, steps),
        done,
    );
    let mut watch = Watch::new(progress, stop, measure);
    // The energy after each iteration of a local method (of the finest level of multilevel,
    // whose iteration count restarts at every level), for energy.svg; then the progress bar.
    let mut energies: Vec<f64> = Vec::new();
    let mut observe = |event: &gersho::core::Event| {
        if let gersho::core::Event::Iteration {
            iteration, energy, ..
        } = *event
        {
            if iteration <= energies.len() {
                energies.clear();
            }
            energies.push(energy);
        }
        gersho::core::Observer::observe(&mut watch, event)
    };
    let mut energy_plot = None;
    let mut chains_json: Option<serde_json::Value> = None;
    let (
        method_name,
        mut e,
        mut quality,
        mut iterations,
        mut evaluations,
        mut termination,
        mut wall_s,
    ) = match &method {
        Method::Local(m) => {
            let r = gersho::local::minimize_sites_on(
                &pool,
                &spec.domain(),
                density.clone(),
                *m,
                gersho::local::HYBRID_SWITCH_EPS,
                tolerances,
                &mut sites,
                &mut observe,
            )?;
            (
                m.name(),
                r.evaluation,
                r.quality,
                r.report.iterations,
                r.report.evaluations,
                r.report.termination.name(),
                r.wall_s,
            )
        }
        Method::Hierarchical => {
            let (built, r) = gersho::local::multilevel_sites_on(
                &pool,
                &spec.domain(),
                density.clone(),
                n,
                seed,
                tolerances,
                &mut observe,
            )?;
            sites = built;
            (
                "hierarchical",
                r.evaluation,
                r.quality,
                r.report.iterations,
                r.report.evaluations,
                r.report.termination.name(),
                r.wall_s,
            )
        }
        Method::Hybrid(config) => {
            let (built, r) = gersho::hybrid::hybrid_sites_on(
                &pool,
                &spec.domain(),
                density.clone(),
                n,
                seed,
                tolerances,
                config,
                &mut observe,
            )?;
            sites = built;
            extra = gersho::hybrid::report_fields(&r);
            // The iterations are the final minimisation's; the report has every stage's.
            let local = r.local;
            (
                "hybrid",
                local.evaluation,
                local.quality,
                local.report.iterations,
                local.report.evaluations,
                local.report.termination.name(),
                r.wall_s,
            )
        }
        Method::Global(settings) => {
            let r = if global.chains > 1 {
                let (r, summaries) = gersho::global::global_chains(
                    &spec.domain(),
                    density.clone(),
                    settings,
                    &mut sites,
                    global.chains,
                    pool.count(),
                )?;
                let best = summaries
                    .iter()
                    .find(|c| c.energy.to_bits() == r.evaluation.energy.to_bits())
                    .map(|c| c.chain);
                chains_json = Some(serde_json::json!({
                    "chains": summaries.iter().map(|c| serde_json::json!({
                        "chain": c.chain, "energy": c.energy, "best_update": c.best_update, "wall_s": c.wall_s,
                    })).collect::<Vec<_>>(),
                    "best_chain": best,
                }));
                r
            } else {
                gersho::checkpoint::run_global(
                    &spec.domain(),
                    density.clone(),
                    settings,
                    &mut sites,
                    &mut observe,
                    out,
                    global.checkpoint_every,
                    resume.as_ref(),
                )?
            };
            let c = &settings.config;
            let rep = &r.report;
            let update_rule =
                gersho::global::intermediate_quadrature_rule(c, &density).unwrap_or_default();
            let fields = serde_json::json!({
                "k": c.updates,
                "h": c.h,
                "cooling": global.cooling,
                "variant": if global.full { "full" } else { "fast" },
                "search": settings.search.name(),
                "update_tol": c.intermediate.tol_eps,
                "update_tol_grad": c.intermediate.tol_grad_rel,
                "update_quadrature_order": update_rule.order(),
                "update_quadrature_reach": update_rule.reach(),
                "updates": rep.updates,
                "accepted": rep.accepted,
                "best_update": rep.best_update,
                "start_energy": rep.start_energy,
                "best_energy_before_polish": rep.best_energy,
                "initial_temperature": rep.initial_temperature,
                "calibration_samples": c.calibration_samples,
                "relocation": c.relocation,
                "relocations": rep.relocations,
                "failed_proposals": rep.failed,
                "interrupted": rep.interrupted,
                "trace": "energy.csv",
            });
            if let serde_json::Value::Object(m) = fields {
                extra = m;
            }
            if let Some(serde_json::Value::Object(m)) = chains_json.take() {
                extra.extend(m);
            }
            trace = Some(gersho::global::format_trace(&r.trace));
            energy_plot = Some(gersho::pictures::global_energy_plot(
                &r.trace,
                rep.start_energy,
                &format!(
                    "{} on {} ({}), n = {n}, K = {}: energy per update",
                    settings.method.name(),
                    spec.name(),
                    density.name(),
                    c.updates
                ),
            ));
            (
                settings.method.name(),
                r.evaluation,
                r.quality,
                rep.iterations,
                rep.evaluations,
                rep.polish.termination.name(),
                r.wall_s,
            )
        }
    };
    if second_order && !gersho::progress::interrupted() {
        let s = gersho::local::second_order_sites_on(
            &pool,
            &spec.domain(),
            density.clone(),
            tolerances,
            &mut sites,
            &mut observe,
        )?;
        let (local, so) = (s.local, s.second_order);
        extra.insert(
            "second_order".into(),
            serde_json::json!({
                "escapes": so.escapes,
                "escape_failed": so.escape_failed,
                "iterations": local.report.iterations,
                "evaluations": local.report.evaluations,
                "termination": local.report.termination.name(),
                "wall_s": local.wall_s,
                "method_energy": e.energy,
            }),
        );
        (e, quality) = (local.evaluation, local.quality);
        iterations += local.report.iterations;
        evaluations += local.report.evaluations;
        termination = local.report.termination.name();
        wall_s += local.wall_s;
    }
    progress.clear();
    let ratio = if density == DensityKind::Uniform {
        serde_json::json!(e.ratio())
    } else {
        serde_json::Value::Null
    };
    let mut report = serde_json::json!({
        "method": method_name,
        "domain": spec.name(),
        "density": density.name(),
        "n": n,
        "seed": if init.is_some() && !matches!(method, Method::Global(_)) { serde_json::Value::Null } else { serde_json::json!(seed) },
        "init": init.as_ref().map(|p| p.display().to_string()),
        "start": if init.is_some() { "file" } else { start },
        "energy": e.energy,
        "ratio": ratio,
        "mass": e.mass,
        "eps": e.eps,
        "grad_rel": e.grad_rel,
        "iterations": iterations,
        "evaluations": evaluations,
        "termination": termination,
        // Stopped by Ctrl-C (the global methods say so in their own field below).
        "interrupted": termination == "interrupted",
        "interior_irregular": e.interior_irregular,
        "boundary_sites": e.boundary_sites,
        "wall_s": wall_s,
        "threads": pool.count(),
        "tol": tol,
        "tol_grad": tol_grad,
        "quality": gersho::output::quality_json(&quality),
    });
    // Of the written sites afresh, like the other figures, so that `gersho eval` of sites.csv
    // repeats its bits (--second-order's last check saw the sites before their wrapping on a
    // torus). Not after Ctrl-C: the best so far is written at once.
    let interrupted = gersho::progress::interrupted();
    let curvature = curvature_check(
        &mut Evaluator::new(n),
        &spec.domain(),
        &density,
        &sites,
        if interrupted { 0 } else { curvature_steps },
    )?;
    extra.extend(gersho::output::curvature_json(curvature.as_ref()));
    if let DensityKind::Image(h) = &density {
        extra.insert(
            "density_image".into(),
            serde_json::json!({
                "width": h.image().width(),
                "height": h.image().height(),
                "epsilon": gersho::image::IMAGE_EPSILON,
                "mapping": "rho = epsilon + 1 - grey/maxval, bilinear between pixel centres, stretched over the domain's bounding box",
            }),
        );
    }
    if let serde_json::Value::Object(m) = &mut report {
        m.extend(extra);
    }
    if energy_plot.is_none() && !energies.is_empty() {
        let level = if matches!(method, Method::Hierarchical) {
            " (finest level)"
        } else {
            ""
        };
        energy_plot = Some(gersho::pictures::local_energy_plot(
            &energies,
            &format!(
                "{method_name} on {} ({}), n = {n}: energy per iteration{level}",
                spec.name(),
                density.name()
            ),
        ));
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    gersho::output::write_atomic(
        &out.join("sites.csv"),
        sites_io::format_sites(&sites).as_bytes(),
    )?;
    if let Some(trace) = &trace {
        gersho::output::write_atomic(&out.join("energy.csv"), trace.as_bytes())?;
    }
    let t = gersho::tessellation::Tessellation::capture(&spec.domain(), density.clone(), &sites)?;
    let files = gersho::pictures::write_all(
        out,
        &t,
        &caption(method_name, spec.name(), &density, &e),
        energy_plot.as_ref(),
        pictures,
    )
    .map_err(|err| format!("{}: {err}", out.display()))?;
    let mut listed = vec!["sites.csv", "report.json"];
    if trace.is_some() {
        listed.push("energy.csv");
    }
    listed.extend(files);
    if let serde_json::Value::Object(m) = &mut report {
        m.insert("files".into(), serde_json::json!(listed));
    }
    let mut text = serde_json::to_string_pretty(&report)?;
    text.push('\n');
    gersho::output::write_atomic(&out.join("report.json"), text.as_bytes())?;
    gersho::checkpoint::finish(out, gersho::progress::interrupted())?;
    let r = if density == DensityKind::Uniform {
        format!(" R = {:.6}", e.ratio())
    } else {
        String::new()
    };
    let curvature = match curvature {
        Some(c) if c.value < -gersho::core::lanczos::NEGATIVE_CURVATURE => {
            format!(", min curvature {:.2e} (not a local minimum)", c.value)
        }
        Some(c) => format!(", min curvature {:.2e}", c.value),
        None => String::new(),
    };
    println!(
        "{} on {} ({}), n = {n}: F = {:.10e}{r}, eps = {:.2e}{curvature}, {} iterations, {} evaluations, {} in {:.3} s -> {}",
        method_name,
        spec.name(),
        density.name(),
        e.energy,
        e.eps,
        iterations,
        evaluations,
        termination,
        wall_s,
        out.display()
    );
    Ok(())
}

/// The curvature check of `sites` with `steps` Lanczos steps (`None` for 0 steps).
fn curvature_check(
    evaluator: &mut Evaluator,
    domain: &gersho::core::Domain<'_>,
    density: &DensityKind,
    sites: &[f64],
    steps: usize,
) -> Result<Option<gersho::core::LowestCurvature>, gersho::core::Error> {
    if steps == 0 {
        return Ok(None);
    }
    let mut config = gersho::core::LanczosConfig::new();
    config.max_steps = steps;
    evaluator
        .lowest_curvature(domain, density.clone(), sites, &config)
        .map(Some)
}

/// The caption of the pictures: what was run and its energy.
fn caption(
    what: &str,
    domain: &str,
    density: &DensityKind,
    e: &gersho::core::Evaluation,
) -> String {
    let r = if *density == DensityKind::Uniform {
        format!(", R = {:.6}", e.ratio())
    } else {
        String::new()
    };
    format!(
        "{what} on {domain} ({}), n = {}: F = {:.6e}{r}",
        density.name(),
        e.n,
        e.energy
    )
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
    progress: &Progress,
    stop: Option<&AtomicBool>,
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
        if stopped(stop) {
            break;
        }
        let row = &LU_TABLE3[r - 1];
        let runs_out = lu_local_row(row, runs, start, threads, progress, stop)?;
        if runs_out.is_empty() {
            continue;
        }
        // Fewer than `runs` only after Ctrl-C: the means are of the runs finished.
        let done = runs_out.len() as f64;
        let mean = runs_out.iter().map(|x| x.energy).sum::<f64>() / done;
        let best = runs_out
            .iter()
            .map(|x| x.energy)
            .fold(f64::INFINITY, f64::min);
        let t = runs_out.iter().map(|x| x.wall_s).sum::<f64>() / done;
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
    write_json_as(
        json,
        serde_json::json!({ "experiment": "lu-local", "start": format!("{start:?}"), "rows": report }),
        true,
    )
}

fn seeds(common: &GlobalCommon) -> Result<Vec<u64>, String> {
    if common.runs == 0 {
        return Err("--runs must be at least 1".into());
    }
    Ok((1..=common.runs as u64).collect())
}

/// Writes an experiment's JSON file (with `"interrupted"`: whether Ctrl-C cut it short, so
/// that it holds only the runs finished before) and says where it is.
fn write_json(
    path: &std::path::Path,
    value: serde_json::Value,
) -> Result<(), Box<dyn std::error::Error>> {
    write_json_as(path, value, false)
}

/// [`write_json`], indented if `pretty`.
fn write_json_as(
    path: &std::path::Path,
    mut value: serde_json::Value,
    pretty: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let interrupted = gersho::progress::interrupted();
    if let serde_json::Value::Object(m) = &mut value {
        m.insert("interrupted".into(), serde_json::json!(interrupted));
    }
    let mut text = if pretty {
        serde_json::to_string_pretty(&value)?
    } else {
        serde_json::to_string(&value)?
    };
    text.push('\n');
    gersho::output::write_atomic(path, text.as_bytes())?;
    if interrupted {
        println!("(interrupted by Ctrl-C: only the runs finished before it are shown and written)");
    }
    println!("every run: {}", path.display());
    Ok(())
}

fn lu_table3(
    common: &GlobalCommon,
    rows: &[usize],
    full: bool,
    json: &std::path::Path,
    progress: &Progress,
    stop: Option<&AtomicBool>,
) -> Result<(), Box<dyn std::error::Error>> {
    use gersho::experiment::{energy_summary, global_runs, summary, GlobalStart, Start, LU_TABLE3};
    let seeds = seeds(common)?;
    let chosen: Vec<usize> = if rows.is_empty() {
        (1..=7).collect()
    } else {
        rows.to_vec()
    };
    if let Some(bad) = chosen.iter().find(|&&r| r == 0 || r > 7) {
        return Err(format!("--rows: row {bad} does not exist (1..=7)").into());
    }
    let variant = if full { "full" } else { "Fast" };
    println!(
        "Lu 2012 Table 3, MCM K = 200 ({variant}): {} runs per row from random starts (sampled by rho)",
        seeds.len()
    );
    println!(
        "{:>5} {:>4} {:>8} | {:>11} {:>11} {:>8} {:>11} | {:>8} {:>8} {:>7}",
        "n",
        "dom",
        "rho",
        "ours mean",
        "Lu F_MCM",
        "ratio",
        "ours best",
        "ours t s",
        "Lu t s",
        "Lu/ours"
    );
    print_rule_note(common);
    let mut out = Vec::new();
    for &r in &chosen {
        if stopped(stop) {
            break;
        }
        let row = &LU_TABLE3[r - 1];
        let mut settings = common.settings(gersho::GlobalMethod::Mcm, row.density.clone())?;
        settings.config.h = row.h;
        if full {
            settings.config.intermediate = settings.config.polish;
        }
        let runs = global_runs(
            row.domain,
            row.density.clone(),
            row.n,
            &settings,
            GlobalStart::Random(Start::Density),
            &seeds,
            common.threads,
            progress,
            stop,
        )?;
        if runs.is_empty() {
            continue;
        }
        let (mean, best, t) = summary(&runs);
        let (lu_f, lu_t) = if full {
            (row.f_mcm, row.t_mcm)
        } else {
            (row.f_fast, row.t_fast)
        };
        println!(
            "{:>5} {:>4} {:>8} | {:>11.4e} {:>11.4e} {:>8.5} {:>11.4e} | {:>8.2} {:>8.2} {:>7.1}",
            row.n,
            row.domain,
            row.density.name(),
            mean,
            lu_f,
            mean / lu_f,
            best,
            t,
            lu_t,
            lu_t / t
        );
        let in_default_rule = print_default_rule(&settings, &runs);
        if settings.quadrature.is_some() {
            let (local, _) = energy_summary(&runs, |x| x.start_energy);
            println!(
                "{:>20} | start minima mean {local:.4e} (Lu F_local {:.4e}, ratio {:.5})",
                "",
                row.f_local,
                local / row.f_local
            );
        }
        out.push(serde_json::json!({
            "row": r, "n": row.n, "domain": row.domain, "density": row.density.name(), "h": row.h,
            "lu_f": lu_f, "lu_t": lu_t, "mean": mean, "best": best, "mean_wall_s": t,
            "quadrature": settings.quadrature.map(|q| q.name()),
            "mean_default_rule": in_default_rule,
            "runs": runs.iter().map(|x| x.json()).collect::<Vec<_>>(),
        }));
    }
    write_json(
        json,
        serde_json::json!({"experiment": "lu-table3", "variant": variant, "k": 200, "relocation": common.relocation, "rows": out}),
    )
}

/// With `--quadrature`, says that the tables' energies are in that rule.
/// Says under a global experiment's header how its settings differ from Lu's: the quadrature
/// rule and the relocations.
fn print_rule_note(common: &GlobalCommon) {
    if let Some(q) = &common.quadrature {
        println!(
            "quadrature {q}: energies in that rule (the runs' own arithmetic); under each row the \
             same sites in the default rule"
        );
    }
    if common.relocation > 0.0 {
        println!(
            "relocation {}: MCM updates relocate one site with that probability (ELBG's shift) \
             instead of Lu's perturbation; the counts are in the JSON file",
            common.relocation
        );
    }
}

/// With a chosen quadrature rule, prints the runs' mean and best in the default rule (the same
/// sites) and returns that mean.
fn print_default_rule(
    settings: &gersho::GlobalSettings,
    runs: &[gersho::experiment::GlobalRun],
) -> Option<f64> {
    settings.quadrature?;
    let (mean, best) = gersho::experiment::energy_summary(runs, |x| x.energy);
    println!(
        "{:>20} | default rule: mean {mean:.4e}, best {best:.4e}",
        ""
    );
    Some(mean)
}

fn find_case(name: &str) -> Result<&'static gersho::experiment::LuCase, String> {
    gersho::experiment::LU_CASES
        .iter()
        .find(|c| c.name == name)
        .ok_or_else(|| format!("unknown case '{name}' (expected sq1, oct, sq2rho1 or sq1rho2)"))
}

fn lu_table2(
    common: &GlobalCommon,
    cases: &[String],
    ks: &[usize],
    json: &std::path::Path,
    progress: &Progress,
    stop: Option<&AtomicBool>,
) -> Result<(), Box<dyn std::error::Error>> {
    use gersho::experiment::{global_runs, summary, GlobalStart, Start, LU_TABLE2_K};
    let seeds = seeds(common)?;
    let names: Vec<String> = if cases.is_empty() {
        vec!["sq1".into(), "sq2rho1".into(), "sq1rho2".into()]
    } else {
        cases.to_vec()
    };
    let ks: Vec<usize> = if ks.is_empty() {
        LU_TABLE2_K.to_vec()
    } else {
        ks.to_vec()
    };
    if ks.contains(&0) {
        return Err("--k values must be positive".into());
    }
    println!(
        "Lu 2012 Table 2: MCM (Fast) energy against K, {} runs each from random starts",
        seeds.len()
    );
    println!(
        "{:>8} {:>5} | {:>11} {:>11} {:>8} {:>11} | {:>8}",
        "case", "K", "ours mean", "Lu", "ratio", "ours best", "ours t s"
    );
    print_rule_note(common);
    let mut out = Vec::new();
    for name in &names {
        let case = find_case(name)?;
        if case.table2[0] == 0.0 {
            return Err(format!("case '{name}' is not in Lu Table 2").into());
        }
        for &k in &ks {
            if stopped(stop) {
                break;
            }
            let mut settings = common.settings(gersho::GlobalMethod::Mcm, case.density.clone())?;
            settings.config.h = case.h;
            settings.config.updates = k;
            let runs = global_runs(
                case.domain,
                case.density.clone(),
                case.n,
                &settings,
                GlobalStart::Random(Start::Density),
                &seeds,
                common.threads,
                progress,
                stop,
            )?;
            if runs.is_empty() {
                continue;
            }
            let (mean, best, t) = summary(&runs);
            let lu = LU_TABLE2_K
                .iter()
                .position(|&x| x == k)
                .map(|i| case.table2[i]);
            let (lu_s, ratio_s) = match lu {
                Some(v) => (format!("{v:.4e}"), format!("{:.5}", mean / v)),
                None => ("-".into(), "-".into()),
            };
            println!(
                "{:>8} {:>5} | {:>11.4e} {:>11} {:>8} {:>11.4e} | {:>8.2}",
                name, k, mean, lu_s, ratio_s, best, t
            );
            let in_default_rule = print_default_rule(&settings, &runs);
            out.push(serde_json::json!({
                "case": name, "k": k, "lu": lu, "mean": mean, "best": best, "mean_wall_s": t,
                "quadrature": settings.quadrature.map(|q| q.name()),
                "mean_default_rule": in_default_rule,
                "runs": runs.iter().map(|x| x.json()).collect::<Vec<_>>(),
            }));
        }
    }
    write_json(
        json,
        serde_json::json!({"experiment": "lu-table2", "relocation": common.relocation, "rows": out}),
    )
}

fn lu_fig11(
    common: &GlobalCommon,
    case: &str,
    random_starts: bool,
    k: usize,
    json: &std::path::Path,
    progress: &Progress,
    stop: Option<&AtomicBool>,
) -> Result<(), Box<dyn std::error::Error>> {
    use gersho::experiment::{global_runs, start_sites, summary, GlobalStart, Start};
    let seeds = seeds(common)?;
    let case = find_case(case)?;
    if case.figure == 0 {
        return Err(format!("case '{}' is not in Lu Figs. 11–13", case.name).into());
    }
    let spec = DomainSpec::parse(case.domain)?;
    // Fig. 11's protocol: every run starts from one local minimiser (of the seed-0 start).
    let fixed = if random_starts {
        None
    } else {
        let mut sites = start_sites(
            &spec.domain(),
            case.density.clone(),
            case.n,
            0,
            Start::Density,
        );
        let tol = gersho::Tolerances {
            eps: 0.0,
            grad_rel: 1e-7,
            max_iterations: 100_000,
        };
        let mut watch = Watch::stop_only(stop);
        gersho::minimize_sites(
            &spec.domain(),
            case.density.clone(),
            gersho::LocalMethod::Lbfgs,
            tol,
            &mut sites,
            &mut watch,
        )?;
        // If Ctrl-C stopped this, the flag is set and the loop below starts no run from it.
        Some(sites)
    };
    let start = match &fixed {
        Some(x) => GlobalStart::Given(x),
        None => GlobalStart::Random(Start::Density),
    };
    println!(
        "Lu 2012 Fig. {}: {} sites, {}, {}, K = {k}, {} runs {}",
        case.figure,
        case.n,
        case.domain,
        case.density.name(),
        seeds.len(),
        if random_starts {
            "each from its own random local minimiser"
        } else {
            "from one local minimiser"
        }
    );
    println!(
        "{:>10} | {:>11} {:>11} {:>8} {:>11} | {:>8}",
        "method", "ours mean", "Lu mean", "ratio", "ours best", "ours t s"
    );
    print_rule_note(common);
    let mut out = Vec::new();
    for (i, method) in [
        gersho::GlobalMethod::Multistart,
        gersho::GlobalMethod::Descent,
        gersho::GlobalMethod::Mcm,
    ]
    .into_iter()
    .enumerate()
    {
        if stopped(stop) {
            break;
        }
        let mut settings = common.settings(method, case.density.clone())?;
        settings.config.h = case.h;
        settings.config.updates = k;
        let runs = global_runs(
            case.domain,
            case.density.clone(),
            case.n,
            &settings,
            start,
            &seeds,
            common.threads,
            progress,
            stop,
        )?;
        if runs.is_empty() {
            continue;
        }
        let (mean, best, t) = summary(&runs);
        let lu = case.methods[i];
        println!(
            "{:>10} | {:>11.4e} {:>11.4e} {:>8.5} {:>11.4e} | {:>8.2}",
            method.name(),
            mean,
            lu,
            mean / lu,
            best,
            t
        );
        let in_default_rule = print_default_rule(&settings, &runs);
        out.push(serde_json::json!({
            "method": method.name(), "lu": lu, "mean": mean, "best": best, "mean_wall_s": t,
            "quadrature": settings.quadrature.map(|q| q.name()),
            "mean_default_rule": in_default_rule,
            "runs": runs.iter().map(|x| x.json()).collect::<Vec<_>>(),
        }));
    }
    write_json(
        json,
        serde_json::json!({"experiment": "lu-fig11", "case": case.name, "k": k, "random_starts": random_starts, "relocation": common.relocation, "methods": out}),
    )
}

/// `gersho experiment ye-table1`: per size, each method's mean energy as an improvement over
/// our traditional column, beside Ye's, and the mean times.
fn ye_table1(
    settings: &gersho::experiment::YeTable1,
    json: &std::path::Path,
    stop: Option<&AtomicBool>,
) -> Result<(), Box<dyn std::error::Error>> {
    use gersho::experiment::{ye_runs, YE_METHODS, YE_TABLE1, YE_TABLE2};
    if settings.runs == 0
        || settings
            .sizes
            .iter()
            .any(|&n| !(10..=MAX_SITES).contains(&n))
    {
        return Err(format!("ye-table1: --runs ≥ 1 and every size in 10..={MAX_SITES}").into());
    }
    let pool = std::sync::Arc::new(gersho::Threads::new(settings.threads)?);
    println!(
        "Ye 2019 Tables 1–2 on unit, {} run(s) per size, {} thread(s): improvement over our traditional column (random start, L-BFGS to ε ≤ 1e-4), ours / Ye's; R of the traditional column; seconds, ours / Ye's",
        settings.runs,
        pool.count()
    );
    println!(
        "{:>6} | {:>9} | {:>15} {:>15} {:>15} | {:>12} {:>13} {:>13} {:>13} | {:>8}",
        "n",
        "R trad",
        "MCM %",
        "hier. %",
        "hybrid %",
        "t trad",
        "t MCM",
        "t hier.",
        "t hybrid",
        "defects"
    );
    let mut all = Vec::new();
    for &n in &settings.sizes {
        if stopped(stop) {
            break;
        }
        let mut energy = [0.0f64; 4];
        let mut time = [0.0f64; 4];
        let mut count = [0usize; 4];
        let mut defects = 0usize;
        for seed in 1..=settings.runs as u64 {
            if stopped(stop) {
                break;
            }
            for run in ye_runs(settings, &pool, n, seed, stop)? {
                let m = YE_METHODS
                    .iter()
                    .position(|&x| x == run.method)
                    .unwrap_or(0);
                energy[m] += run.energy;
                time[m] += run.wall_s;
                count[m] += 1;
                if run.method == "hybrid" {
                    defects += run.defects;
                }
                all.push(serde_json::json!({
                    "method": run.method, "n": run.n, "seed": run.seed, "energy": run.energy,
                    "ratio": gersho::core::hexagonal_ratio(run.energy, 1.0, n),
                    "defects": run.defects, "wall_s": run.wall_s, "sites": run.sites,
                }));
            }
        }
        // Every method of a seed starts after the traditional one: no traditional run (Ctrl-C
        // during the first), nothing to show.
        if count[0] == 0 {
            continue;
        }
        let mean = |m: usize| (count[m] > 0).then(|| energy[m] / count[m] as f64);
        let trad = mean(0).unwrap_or(f64::NAN);
        let ye = YE_TABLE1.iter().find(|r| r.0 == n).map(|r| r.1);
        let ye_t = YE_TABLE2.iter().find(|r| r.0 == n).map(|r| r.1);
        let gain = |m: usize| match (mean(m), ye) {
            (Some(e), Some(y)) => format!(
                "{:.3} / {:.3}",
                100.0 * (trad - e) / trad,
                100.0 * (y[0] - y[m]) / y[0]
            ),
            (Some(e), None) => format!("{:.3} / -", 100.0 * (trad - e) / trad),
            (None, Some(y)) => format!("- / {:.3}", 100.0 * (y[0] - y[m]) / y[0]),
            (None, None) => "-".into(),
        };
        let secs = |m: usize| {
            let ours = if count[m] > 0 {
                format!("{:.2}", time[m] / count[m] as f64)
            } else {
                "-".into()
            };
            match ye_t {
                Some(y) => format!("{ours} / {}", y[m]),
                None => ours,
            }
        };
        let defects = if count[3] > 0 {
            format!("{:.1}", defects as f64 / count[3] as f64)
        } else {
            "-".into()
        };
        println!(
            "{:>6} | {:>9.6} | {:>15} {:>15} {:>15} | {:>12} {:>13} {:>13} {:>13} | {:>8}",
            n,
            gersho::core::hexagonal_ratio(trad, 1.0, n),
            gain(1),
            gain(2),
            gain(3),
            secs(0),
            secs(1),
            secs(2),
            secs(3),
            defects
        );
    }
    println!("(defects: interior sites of valence ≠ 6 after the hybrid, mean; Ye's traditional energies are ≈ 12× ours, so only the ratios compare)");
    write_json(
        json,
        serde_json::json!({"experiment": "ye-table1", "runs": settings.runs, "mcm_k": settings.mcm_k, "mcm_up_to": settings.mcm_up_to, "border_updates": settings.border_updates, "threads": pool.count(), "results": all}),
    )
}

#[allow(clippy::too_many_arguments)]
fn ye_fig7(
    domain: &str,
    n: usize,
    runs: usize,
    tries: usize,
    max_energy_rise: f64,
    passes: usize,
    json: &std::path::Path,
    stop: Option<&AtomicBool>,
) -> Result<(), Box<dyn std::error::Error>> {
    let spec = DomainSpec::parse(domain)?;
    if n < 10 || runs == 0 || tries == 0 {
        return Err("ye-fig7: --n ≥ 10, --runs and --tries ≥ 1".into());
    }
    // ∞ is allowed (Ye's rules); NaN and negative numbers are not.
    if max_energy_rise.is_nan() || max_energy_rise < 0.0 {
        return Err("--max-energy-rise must be a non-negative number (or inf)".into());
    }
    let mut config = gersho::core::RepairConfig::new();
    config.tries = tries;
    config.max_energy_rise = max_energy_rise;
    let tol = gersho::Tolerances {
        eps: 1e-6,
        ..Default::default()
    };
    println!("Ye 2019 Fig. 7: {domain}, {n} sites: L-BFGS to ε ≤ 1e-6 from a random start, then defect repair (local generation, then up to m_rd = {tries} local random perturbations per defect; {passes} passes), then L-BFGS again; and Ye's whole hybrid method (hierarchical levels, each repaired, MCM on the border band, L-BFGS) from the same seed");
    println!(
        "{:>5} | {:>9} {:>9} | {:>9} {:>9} | {:>11} {:>11} | {:>6} {:>6} {:>6} | {:>7} | {:>9} {:>9} {:>11} {:>7}",
        "seed",
        "defects",
        "regular",
        "defects",
        "regular",
        "R before",
        "R after",
        "steps",
        "kept",
        "hard",
        "t s",
        "hybrid",
        "regular",
        "R hybrid",
        "t s"
    );
    let mut rows = Vec::new();
    for seed in 1..=runs as u64 {
        if stopped(stop) {
            break;
        }
        let mut sites = gersho::random_sites(&spec.domain(), n, seed);
        let mut watch = Watch::stop_only(stop);
        gersho::minimize_sites(
            &spec.domain(),
            DensityKind::Uniform,
            gersho::LocalMethod::Lbfgs,
            tol,
            &mut sites,
            &mut watch,
        )?;
        if watch.stopped() {
            break;
        }
        let out = gersho::repair::repair_sites_observed(
            &spec.domain(),
            &config,
            None,
            seed,
            tol,
            passes,
            &mut sites,
            &mut watch,
        )?;
        if watch.stopped() {
            break;
        }
        let (_, hybrid) = gersho::hybrid::hybrid_sites_on(
            &std::sync::Arc::new(gersho::Threads::single()),
            &spec.domain(),
            DensityKind::Uniform,
            n,
            seed,
            tol,
            &gersho::core::HybridCvtConfig::for_sites(n),
            &mut watch,
        )?;
        if watch.stopped() {
            break;
        }
        let area = spec.domain().area();
        let ratio = |f: f64| gersho::core::hexagonal_ratio(f, area, n);
        let (qb, qa, qh) = (out.quality_before, out.quality_after, &hybrid.local.quality);
        let hybrid_energy = hybrid.local.evaluation.energy;
        println!(
            "{:>5} | {:>9} {:>9} | {:>9} {:>9} | {:>11.7} {:>11.7} | {:>6} {:>6} {:>6} | {:>7.2} | {:>9} {:>9} {:>11.7} {:>7.2}",
            seed,
            qb.irregular(),
            qb.regular,
            qa.irregular(),
            qa.regular,
            ratio(out.energy_before),
            ratio(out.energy_after),
            out.report.steps,
            out.report.accepted,
            out.report.hard,
            out.wall_s,
            qh.irregular(),
            qh.regular,
            ratio(hybrid_energy),
            hybrid.wall_s
        );
        rows.push(serde_json::json!({
            "seed": seed,
            "defects_before": qb.irregular(), "regular_before": qb.regular, "interior_before": qb.interior,
            "defects_after": qa.irregular(), "regular_after": qa.regular, "interior_after": qa.interior,
            "energy_before": out.energy_before, "energy_after": out.energy_after,
            "steps": out.report.steps, "tries": out.report.tries, "accepted": out.report.accepted,
            "hard": out.report.hard, "wall_s": out.wall_s,
            "sites": sites,
            "hybrid": {
                "defects": qh.irregular(), "regular": qh.regular, "interior": qh.interior,
                "energy": hybrid_energy, "wall_s": hybrid.wall_s,
                "report": gersho::hybrid::report_fields(&hybrid),
            },
        }));
    }
    println!("(Ye: almost no non-hexagonal cells left on the periodic square; defects = interior sites of valence ≠ 6)");
    write_json(
        json,
        serde_json::json!({"experiment": "ye-fig7", "domain": domain, "n": n, "tries": tries, "max_energy_rise": max_energy_rise, "runs": rows}),
    )
}

fn hexpat(
    common: &GlobalCommon,
    size: &str,
    k: usize,
    json: &std::path::Path,
    progress: &Progress,
    stop: Option<&AtomicBool>,
) -> Result<(), Box<dyn std::error::Error>> {
    use gersho::experiment::{global_runs, summary, GlobalStart, Start};
    let seeds = seeds(common)?;
    let name = format!("hexpat:{size}");
    let spec = DomainSpec::parse(&name)?;
    let area = spec.domain().area();
    // Every hexagon has area 3√3/2, so the pattern's area gives the site count.
    let n = (area / (1.5 * 3f64.sqrt())).round() as usize;
    let optimum = n as f64 * 5.0 * 3f64.sqrt() / 8.0;
    let mut settings = common.settings(gersho::GlobalMethod::Mcm, DensityKind::Uniform)?;
    settings.config.updates = k;
    let runs = global_runs(
        &name,
        DensityKind::Uniform,
        n,
        &settings,
        GlobalStart::Random(Start::Uniform),
        &seeds,
        common.threads,
        progress,
        stop,
    )?;
    let (mean, best, t) = summary(&runs);
    println!("Lu 2012 Figs. 9–10: {name}, {n} sites, MCM K = {k}, {} random starts; F* = n·5√3/8 = {optimum:.6}", seeds.len());
    print_rule_note(common);
    println!(
        "{:>5} | {:>12} {:>12} {:>10} {:>8} | {:>8}",
        "seed", "start F", "final F", "(F-F*)/F*", "at F*", "t s"
    );
    let mut reached = 0;
    for r in &runs {
        let gap = (r.energy - optimum) / optimum;
        let hit = gap <= 1e-9;
        reached += hit as usize;
        println!(
            "{:>5} | {:>12.6} {:>12.6} {:>10.2e} {:>8} | {:>8.2}",
            r.seed, r.start_energy, r.energy, gap, hit, r.wall_s
        );
    }
    println!("reached F* (to 1e-9 relative) in {reached} of {} runs; mean F = {mean:.6}, best {best:.6}, mean time {t:.2} s", runs.len());
    write_json(
        json,
        serde_json::json!({
            "experiment": "hexpat", "domain": name, "n": n, "k": k, "optimum": optimum,
            "relocation": common.relocation,
            "reached": reached, "mean": mean, "best": best,
            "runs": runs.iter().map(|x| x.json()).collect::<Vec<_>>(),
        }),
    )
}

fn lu_fig1(
    common: &GlobalCommon,
    k: usize,
    json: &std::path::Path,
    progress: &Progress,
    stop: Option<&AtomicBool>,
) -> Result<(), Box<dyn std::error::Error>> {
    use gersho::experiment::{global_runs, parallel_runs, start_sites, GlobalStart, Start};
    let seeds = seeds(common)?;
    let (n, domain, density) = (2000, "oct", DensityKind::Uniform);
    let spec = DomainSpec::parse(domain)?;
    // The local minimisers (Lu's local search, to ‖g‖/‖X‖ ≤ 1e-12) of the same starts MCM uses.
    // After Ctrl-C every stage keeps the runs it finished (`None` in seed order for the
    // others) and the later stages start none.
    progress.begin("local minimisers", seeds.len() as u64);
    let local = parallel_runs(&seeds, common.threads, stop, |&seed| {
        let mut sites = start_sites(&spec.domain(), density.clone(), n, seed, Start::Density);
        let tol = gersho::Tolerances {
            eps: 0.0,
            grad_rel: 1e-12,
            max_iterations: 100_000,
        };
        let mut watch = Watch::stop_only(stop);
        let o = gersho::minimize_sites(
            &spec.domain(),
            density.clone(),
            gersho::LocalMethod::Lbfgs,
            tol,
            &mut sites,
            &mut watch,
        )
        .map_err(|e| e.to_string())?;
        if watch.stopped() {
            return Ok(None);
        }
        progress.advance(1);
        Ok(Some((o.evaluation.energy, o.quality)))
    });
    progress.clear();
    let local = local?;
    let mut settings = common.settings(gersho::GlobalMethod::Mcm, density.clone())?;
    settings.config.updates = k;
    let runs = global_runs(
        domain,
        density.clone(),
        n,
        &settings,
        GlobalStart::Random(Start::Density),
        &seeds,
        common.threads,
        progress,
        stop,
    )?;
    // Ye's hybrid from the same seeds (its own hierarchical start), one thread per run.
    progress.begin("hybrid", seeds.len() as u64);
    let single = std::sync::Arc::new(gersho::Threads::single());
    let hybrid = parallel_runs(&seeds, common.threads, stop, |&seed| {
        let tol = gersho::Tolerances {
            eps: 1e-6,
            ..Default::default()
        };
        let config = gersho::core::HybridCvtConfig::for_sites(n);
        let mut watch = Watch::stop_only(stop);
        let (_, o) = gersho::hybrid::hybrid_sites_on(
            &single,
            &spec.domain(),
            density.clone(),
            n,
            seed,
            tol,
            &config,
            &mut watch,
        )
        .map_err(|e| e.to_string())?;
        if watch.stopped() {
            return Ok(None);
        }
        progress.advance(1);
        Ok(Some(o))
    });
    progress.clear();
    let hybrid = hybrid?;
    println!("Lu 2012 Fig. 1: {n} sites in {domain}, regular = interior sites of valence 6 (Lu: 1631 after local search, 1767 after MCM, of 1849 interior)");
    print_rule_note(common);
    println!(
        "{:>5} | {:>12} {:>9} {:>8} | {:>12} {:>9} {:>8} {:>7} | {:>12} {:>9} {:>8} {:>7}",
        "seed",
        "local F",
        "interior",
        "regular",
        "MCM F",
        "interior",
        "regular",
        "t s",
        "hybrid F",
        "interior",
        "regular",
        "t s"
    );
    // The columns of a row, dashes where Ctrl-C left a stage unfinished.
    let cells = |x: Option<(f64, &gersho::core::Quality)>| match x {
        Some((e, q)) => format!("{e:>12.6e} {:>9} {:>8}", q.interior, q.regular),
        None => format!("{:>12} {:>9} {:>8}", "-", "-", "-"),
    };
    let time = |t: Option<f64>| t.map_or(format!("{:>7}", "-"), |t| format!("{t:>7.1}"));
    let mut out = Vec::new();
    for ((seed, l), h) in seeds.iter().zip(&local).zip(&hybrid) {
        // A seed without its local minimiser (stopped, or never started) has nothing to show.
        let Some((f_local, q_local)) = l else {
            continue;
        };
        let r = runs.iter().find(|r| r.seed == *seed);
        println!(
            "{seed:>5} | {} | {} {} | {} {}",
            cells(Some((*f_local, q_local))),
            cells(r.map(|r| (r.energy, &r.quality))),
            time(r.map(|r| r.wall_s)),
            cells(
                h.as_ref()
                    .map(|h| (h.local.evaluation.energy, &h.local.quality))
            ),
            time(h.as_ref().map(|h| h.wall_s)),
        );
        let hybrid_json = h.as_ref().map(|h| {
            let mut m = serde_json::Map::from_iter([
                (
                    "energy".to_string(),
                    serde_json::json!(h.local.evaluation.energy),
                ),
                (
                    "quality".to_string(),
                    gersho::output::quality_json(&h.local.quality),
                ),
                ("wall_s".to_string(), serde_json::json!(h.wall_s)),
            ]);
            m.extend(gersho::hybrid::report_fields(h));
            m
        });
        out.push(serde_json::json!({
            "seed": seed, "local_energy": f_local, "local_quality": gersho::output::quality_json(q_local),
            "mcm": r.map(|r| r.json()), "hybrid": hybrid_json,
        }));
    }
    let mean = |v: Vec<usize>| v.iter().sum::<usize>() as f64 / v.len().max(1) as f64;
    let (local, hybrid): (Vec<_>, Vec<_>) = (
        local.iter().flatten().collect(),
        hybrid.iter().flatten().collect(),
    );
    println!(
        "mean regular: local {:.1} of {:.1} interior, MCM {:.1} of {:.1}, hybrid {:.1} of {:.1} (Lu: 1631 and 1767 of 1849)",
        mean(local.iter().map(|x| x.1.regular).collect()),
        mean(local.iter().map(|x| x.1.interior).collect()),
        mean(runs.iter().map(|x| x.quality.regular).collect()),
        mean(runs.iter().map(|x| x.quality.interior).collect()),
        mean(hybrid.iter().map(|x| x.local.quality.regular).collect()),
        mean(hybrid.iter().map(|x| x.local.quality.interior).collect()),
    );
    write_json(
        json,
        serde_json::json!({"experiment": "lu-fig1", "k": k, "relocation": common.relocation, "runs": out}),
    )
}
