//! `gersho remesh` and `gersho experiment lu-fig17`: surface remeshing on the command line.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use gersho::progress::{steps, Measure, Progress, Watch};
use gersho::remesh::{
    dual_mesh, format_sites3, remesh, report_json, RemeshSettings, Remeshed, SurfaceDensity,
};
use gersho::surface_io::{self, TriangleMesh};

/// Lu 2012 Fig. 17's counts of regular vertices of the 1000-site ellipsoid: the local
/// minimiser's and MCM's.
const LU_FIG17_REGULAR: (usize, usize) = (878, 942);

/// The semi-axes of the generated ellipsoid of `lu-fig17`.
const FIG17_AXES: [f64; 3] = [1.0, 0.6, 0.4];

/// Options of `gersho remesh`.
pub struct RemeshArgs {
    pub mesh: Option<PathBuf>,
    pub ellipsoid: String,
    pub n: usize,
    pub density: String,
    pub method: String,
    pub k: usize,
    pub h: f64,
    pub seed: u64,
    pub tol: f64,
    pub polish_tol: f64,
    pub threads: usize,
    pub out: PathBuf,
}

/// Parses `A,B,C:S` (semi-axes and subdivisions).
fn parse_ellipsoid(s: &str) -> Result<([f64; 3], u32), String> {
    let bad = || format!("--ellipsoid {s:?}: expected A,B,C:S, e.g. 1,0.6,0.4:5");
    let (axes, sub) = s.split_once(':').ok_or_else(bad)?;
    let axes: Vec<f64> = axes
        .split(',')
        .map(|a| a.trim().parse::<f64>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    let [a, b, c] = axes[..] else {
        return Err(bad());
    };
    let sub = sub.trim().parse::<u32>().map_err(|_| bad())?;
    Ok(([a, b, c], sub))
}

fn ellipsoid_mesh(axes: [f64; 3], subdivisions: u32) -> Result<TriangleMesh, String> {
    surface_io::ellipsoid(axes[0], axes[1], axes[2], subdivisions).map_err(|e| e.to_string())
}

/// The exact Gaussian curvature of the ellipsoid `axes` at the vertices of `mesh`.
fn ellipsoid_curvature(axes: [f64; 3], mesh: &TriangleMesh) -> Arc<Vec<f64>> {
    let [a, b, c] = axes;
    Arc::new(
        mesh.vertices
            .iter()
            .map(|&p| surface_io::ellipsoid_gaussian_curvature(a, b, c, p))
            .collect(),
    )
}

/// The input mesh, a name for it and its exact curvature if known.
type Loaded = (TriangleMesh, String, Option<Arc<Vec<f64>>>);

fn load_mesh(args: &RemeshArgs) -> Result<Loaded, String> {
    match &args.mesh {
        Some(path) => Ok((
            surface_io::read_obj_file(path).map_err(|e| e.to_string())?,
            path.display().to_string(),
            None,
        )),
        None => {
            let (axes, sub) = parse_ellipsoid(&args.ellipsoid)?;
            let mesh = ellipsoid_mesh(axes, sub)?;
            let curvature = ellipsoid_curvature(axes, &mesh);
            let name = format!(
                "ellipsoid {},{},{} (icosphere, {sub} subdivisions)",
                axes[0], axes[1], axes[2]
            );
            Ok((mesh, name, Some(curvature)))
        }
    }
}

/// Writes the files of a remesh into `out` (created if needed); returns their names.
fn write_remesh(
    out: &Path,
    r: &Remeshed,
    settings: &RemeshSettings,
    source: &str,
) -> Result<(), Box<dyn std::error::Error>> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let caption = format!(
        "{} sites on {source}, {} density, {}: F = {:.8e}, {} regular vertices",
        settings.n,
        settings.density.name(),
        if settings.updates > 0 {
            format!("MCM K = {}", settings.updates)
        } else {
            "L-BFGS".to_string()
        },
        r.energy,
        r.quality.regular
    );
    let write = |name: &str, text: &str| {
        gersho::output::write_atomic(&out.join(name), text.as_bytes())
            .map_err(|e| format!("{}: {e}", out.join(name).display()))
    };
    write("sites.csv", &format_sites3(&r.sites))?;
    write(
        "remesh.obj",
        &surface_io::write_obj(&dual_mesh(r), &caption),
    )?;
    write(
        "angles.svg",
        &gersho::pictures::quality_angles_svg(&r.quality, &caption),
    )?;
    let vertices: Vec<[f64; 3]> = r
        .sites
        .chunks_exact(3)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    let colours: Vec<_> = r
        .valences
        .iter()
        .map(|&v| surface_io::valence_colour(v))
        .collect();
    write(
        "remesh.svg",
        &surface_io::surface_svg(
            &vertices,
            &r.triangles,
            &colours,
            surface_io::View::default(),
        ),
    )?;
    let mut report = report_json(r, settings, source);
    if let serde_json::Value::Object(m) = &mut report {
        m.insert(
            "files".into(),
            serde_json::json!([
                "sites.csv",
                "remesh.obj",
                "angles.svg",
                "remesh.svg",
                "report.json"
            ]),
        );
    }
    let mut text = serde_json::to_string_pretty(&report)?;
    text.push('\n');
    write("report.json", &text)?;
    Ok(())
}

/// `gersho remesh`.
pub fn remesh_command(
    args: RemeshArgs,
    progress: &Progress,
) -> Result<(), Box<dyn std::error::Error>> {
    let density = SurfaceDensity::parse(&args.density)?;
    let updates = match args.method.as_str() {
        "lbfgs" => 0,
        "mcm" if args.k > 0 => args.k,
        "mcm" => return Err("--method mcm needs --k of at least 1".into()),
        other => return Err(format!("unknown remesh method {other:?} (use lbfgs or mcm)").into()),
    };
    let (mesh, source, curvature) = load_mesh(&args)?;
    let mut settings = RemeshSettings::lu(args.n, density, updates, args.seed);
    settings.exact_curvature = curvature;
    settings.h = args.h;
    settings.tol_eps = args.tol;
    settings.polish_eps = args.polish_tol;
    settings.threads = Arc::new(gersho::Threads::new(args.threads)?);
    let measure = if updates > 0 {
        Measure::Updates
    } else {
        Measure::Local {
            eps: args.tol,
            grad_rel: 0.0,
        }
    };
    progress.begin(
        &format!("remesh, {} sites", args.n),
        steps(measure, updates),
    );
    let mut watch = Watch::new(progress, None, measure);
    let result = remesh(&mesh, &settings, &mut watch);
    progress.clear();
    let r = result?;
    write_remesh(&args.out, &r, &settings, &source)?;
    let mcm = match &r.mcm {
        Some(m) => format!(
            "; MCM K = {}: {} accepted, local minimiser F = {:.8e} with {} regular",
            m.updates, m.accepted, r.local_energy, r.local_regular
        ),
        None => String::new(),
    };
    println!(
        "remesh of {source}: {} sites, {}: F = {:.8e}, eps = {:.2e}, {} regular vertices, {} triangles, smallest angle min {:.1}° mean {:.1}°{mcm}, {:.1} s -> {}",
        args.n,
        density.name(),
        r.energy,
        r.eps,
        r.quality.regular,
        r.quality.triangles,
        r.quality.min_angle,
        r.quality.mean_min_angle,
        r.wall_s,
        args.out.display()
    );
    Ok(())
}

/// `gersho experiment lu-fig17`: `threads` runs side by side (workers, each evaluation on
/// `eval_threads` of its own).
#[allow(clippy::too_many_arguments)]
pub fn lu_fig17(
    runs: usize,
    n: usize,
    k: usize,
    subdivisions: u32,
    (threads, eval_threads): (usize, usize),
    json: &Path,
    progress: &Progress,
    stop: Option<&AtomicBool>,
) -> Result<(), Box<dyn std::error::Error>> {
    if runs == 0 || k == 0 {
        return Err("--runs and --k must be at least 1".into());
    }
    let mesh = ellipsoid_mesh(FIG17_AXES, subdivisions)?;
    let curvature = ellipsoid_curvature(FIG17_AXES, &mesh);
    let seeds: Vec<u64> = (1..=runs as u64).collect();
    progress.begin(
        &format!("lu-fig17: {n} sites, {runs} runs"),
        (runs * k) as u64,
    );
    let settings_for = |seed: u64| {
        let mut settings = RemeshSettings::lu(n, SurfaceDensity::Curvature3, k, seed);
        settings.exact_curvature = Some(curvature.clone());
        settings
    };
    // Checked once here, so that a refused thread count is one message, not one per run.
    gersho::Threads::new(eval_threads)?;
    let results = gersho::experiment::parallel_runs(&seeds, threads, stop, |&seed| {
        let mut settings = settings_for(seed);
        // A pool of each run's own: runs side by side do not wait on each other's jobs.
        settings.threads =
            Arc::new(gersho::Threads::new(eval_threads).map_err(|e| format!("seed {seed}: {e}"))?);
        let mut watch = Watch::new(progress, stop, Measure::Shared);
        let r = remesh(&mesh, &settings, &mut watch).map_err(|e| format!("seed {seed}: {e}"))?;
        Ok((!watch.stopped()).then_some((seed, r)))
    });
    progress.clear();
    let results: Vec<(u64, Remeshed)> = results?.into_iter().flatten().collect();
    println!(
        "Lu 2012 Fig. 17: ellipsoid {:?} ({} triangles), ρ = |K|³, {n} sites, MCM K = {k}, h = 0.8; Lu: {} regular vertices after L-BFGS, {} after MCM",
        FIG17_AXES,
        mesh.triangles.len(),
        LU_FIG17_REGULAR.0,
        LU_FIG17_REGULAR.1
    );
    println!(
        "{:>5} | {:>14} {:>8} {:>7} {:>7} | {:>14} {:>8} {:>7} {:>7} | {:>7}",
        "seed", "F local", "regular", "min°", "mean°", "F MCM", "regular", "min°", "mean°", "t s"
    );
    let mut rows = Vec::new();
    for (seed, r) in &results {
        println!(
            "{:>5} | {:>14.8e} {:>8} {:>7.2} {:>7.2} | {:>14.8e} {:>8} {:>7.2} {:>7.2} | {:>7.1}",
            seed,
            r.local_energy,
            r.local_quality.regular,
            r.local_quality.min_angle,
            r.local_quality.mean_min_angle,
            r.energy,
            r.quality.regular,
            r.quality.min_angle,
            r.quality.mean_min_angle,
            r.wall_s
        );
        rows.push(report_json(r, &settings_for(*seed), "lu-fig17 ellipsoid"));
    }
    if !results.is_empty() {
        let m = results.len() as f64;
        let mean =
            |f: &dyn Fn(&Remeshed) -> f64| results.iter().map(|(_, r)| f(r)).sum::<f64>() / m;
        println!(
            " mean | {:>14.8e} {:>8.1} {:>7} {:>7.2} | {:>14.8e} {:>8.1} {:>7} {:>7.2} |   (Lu: {} -> {})",
            mean(&|r| r.local_energy),
            mean(&|r| r.local_quality.regular as f64),
            "",
            mean(&|r| r.local_quality.mean_min_angle),
            mean(&|r| r.energy),
            mean(&|r| r.quality.regular as f64),
            "",
            mean(&|r| r.quality.mean_min_angle),
            LU_FIG17_REGULAR.0,
            LU_FIG17_REGULAR.1
        );
    }
    let interrupted = stop.is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed));
    let text = serde_json::to_string(&serde_json::json!({
        "experiment": "lu-fig17", "axes": FIG17_AXES, "subdivisions": subdivisions,
        "triangles": mesh.triangles.len(), "n": n, "k": k,
        "lu_regular": [LU_FIG17_REGULAR.0, LU_FIG17_REGULAR.1],
        "interrupted": interrupted, "runs": rows,
    }))?;
    gersho::output::write_atomic(json, (text + "\n").as_bytes())
        .map_err(|e| format!("{}: {e}", json.display()))?;
    Ok(())
}
