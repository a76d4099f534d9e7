//! Surface remeshing (Lu 2012 §5.4): a constrained CVT of `n` sites on a triangle mesh,
//! minimised by L-BFGS or improved by MCM, and its dual triangle mesh as the new mesh.
//!
//! The random start is drawn from `Xoshiro256PlusPlus::seed_from_u64(seed)` by
//! [`gersho_core::surface::random_surface_sites`] (triangles by `area·ρ^½`); MCM draws from
//! the same generator after one `jump()`, as `gersho run` does in the plane.
//!
//! Every evaluation runs on [`RemeshSettings::threads`] ([`evaluate_surface_on`]): the same
//! sites, meshes and reports, to the bit, for every thread count.

use std::ops::ControlFlow;
use std::sync::Arc;
use std::time::Instant;

use gersho_core::surface::{
    curvature_density, evaluate_surface_on, for_each_surface_triangle, gaussian_curvature,
    random_surface_sites, surface_quality, SurfaceMesh, SurfaceObjective, SurfaceWorkspace,
    VertexDensity,
};
use gersho_core::{
    mcm, minimize, DVec3, Event, LbfgsConfig, LbfgsMemory, McmConfig, McmMemory, McmReport,
    Observer, Quality, Report,
};
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::surface_io::TriangleMesh;
use crate::threads::Threads;

/// Lu 2012 Fig. 17's density exponent: `ρ = K³`.
pub const CURVATURE_EXPONENT: f64 = 3.0;

/// Floor of the curvature density, relative to its largest value: where the surface is flat a
/// cell would otherwise have no mass (and no centroid).
pub const CURVATURE_FLOOR: f64 = 1e-6;

/// The density on the surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SurfaceDensity {
    /// ρ ≡ 1.
    Uniform,
    /// `ρ = |K|³` with `K` the Gaussian curvature at the vertices — exact where the surface
    /// is known (the generated ellipsoid), else discrete (angle deficit over a third of the
    /// incident area: within 0.6 % of the ellipsoid's at its valence-6 vertices for 20,480
    /// triangles, but 15 % off at the icosahedron's 12 valence-5 vertices, however fine the
    /// mesh) — floored at [`CURVATURE_FLOOR`] of its maximum.
    Curvature3,
}

impl SurfaceDensity {
    /// Parses `uniform` or `curvature3`.
    ///
    /// # Errors
    /// A message naming the accepted values.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "uniform" => Ok(Self::Uniform),
            "curvature3" => Ok(Self::Curvature3),
            _ => Err(format!(
                "unknown surface density {s:?} (use uniform or curvature3)"
            )),
        }
    }

    /// The name `parse` accepts.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Uniform => "uniform",
            Self::Curvature3 => "curvature3",
        }
    }

    /// The per-vertex values (`None` for ρ ≡ 1), from `exact` curvatures if given (one per
    /// vertex), else the discrete ones.
    ///
    /// # Errors
    /// The core's, for a mesh it rejects, or a wrong count of `exact` values.
    pub fn values(
        &self,
        mesh: &SurfaceMesh<'_>,
        exact: Option<&[f64]>,
    ) -> Result<Option<Vec<f64>>, gersho_core::MeshError> {
        match self {
            Self::Uniform => Ok(None),
            Self::Curvature3 => {
                let nv = mesh.vertices().len();
                let (mut k, mut scratch) = (vec![0.0; nv], vec![0.0; nv]);
                match exact {
                    Some(e) if e.len() != nv => {
                        return Err(gersho_core::MeshError::DensityLength {
                            expected: nv,
                            got: e.len(),
                        })
                    }
                    Some(e) => k.copy_from_slice(e),
                    None => gaussian_curvature(mesh, &mut k, &mut scratch)?,
                }
                curvature_density(&mut k, CURVATURE_EXPONENT, CURVATURE_FLOOR);
                Ok(Some(k))
            }
        }
    }
}

/// What to run.
#[derive(Clone, Debug)]
pub struct RemeshSettings {
    /// Sites.
    pub n: usize,
    /// Density.
    pub density: SurfaceDensity,
    /// MCM updates `K` (0: the local minimiser only).
    pub updates: usize,
    /// MCM perturbation magnitude (Lu §5.4: 0.8, with `w_i = √area_i`).
    pub h: f64,
    /// Seed of the start (and, after a jump, of MCM).
    pub seed: u64,
    /// ε tolerance of the local minimiser and of MCM's intermediate minimisations.
    pub tol_eps: f64,
    /// ε tolerance of MCM's final polish.
    pub polish_eps: f64,
    /// Iteration limit of each local minimisation.
    pub max_iterations: usize,
    /// The Gaussian curvature at every vertex, if known exactly (the generated ellipsoid),
    /// for [`SurfaceDensity::Curvature3`] instead of the discrete one.
    pub exact_curvature: Option<Arc<Vec<f64>>>,
    /// Threads of every evaluation (the results do not depend on them).
    pub threads: Arc<Threads>,
}

impl RemeshSettings {
    /// Lu 2012 Fig. 17: `K = 100`, `h = 0.8`, ε ≤ 1e-5 per minimisation, 1e-6 to finish.
    pub fn lu(n: usize, density: SurfaceDensity, updates: usize, seed: u64) -> Self {
        RemeshSettings {
            n,
            density,
            updates,
            h: 0.8,
            seed,
            tol_eps: 1e-5,
            polish_eps: 1e-6,
            max_iterations: 5000,
            exact_curvature: None,
            threads: Arc::new(Threads::single()),
        }
    }
}

/// A remeshed surface.
#[derive(Clone, Debug)]
pub struct Remeshed {
    /// The sites (x, y, z triples): the new mesh's vertices.
    pub sites: Vec<f64>,
    /// The dual triangles, counter-clockwise seen from outside: the new mesh's faces.
    pub triangles: Vec<[u32; 3]>,
    /// Valence of each site in the dual mesh.
    pub valences: Vec<usize>,
    /// Figures of merit of the dual mesh and the cells.
    pub quality: Quality,
    /// CCVT energy.
    pub energy: f64,
    /// Scale-free residual along the surface.
    pub eps: f64,
    /// Energy of the random start.
    pub start_energy: f64,
    /// The local minimiser's report (of the start, for MCM).
    pub local: Report,
    /// Energy and regular vertices of the local minimiser of the start (before MCM).
    pub local_energy: f64,
    /// Regular vertices of the local minimiser of the start.
    pub local_regular: usize,
    /// The dual mesh of the local minimiser of the start (the figures before MCM).
    pub local_quality: Quality,
    /// MCM's report, if it ran.
    pub mcm: Option<McmReport>,
    /// Wall time, seconds.
    pub wall_s: f64,
    /// The mesh's area.
    pub area: f64,
}

/// Why a remesh failed.
#[derive(Debug)]
pub enum RemeshError {
    /// The mesh or its density was rejected.
    Mesh(gersho_core::MeshError),
    /// The minimisation failed (bad settings, an evaluation error).
    Core(gersho_core::Error),
    /// Bad settings.
    Settings(String),
}

impl std::fmt::Display for RemeshError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Mesh(e) => write!(f, "invalid mesh: {e}"),
            Self::Core(e) => write!(f, "{e}"),
            Self::Settings(s) => write!(f, "{s}"),
        }
    }
}

impl std::error::Error for RemeshError {}

impl From<gersho_core::MeshError> for RemeshError {
    fn from(e: gersho_core::MeshError) -> Self {
        Self::Mesh(e)
    }
}

impl From<gersho_core::Error> for RemeshError {
    fn from(e: gersho_core::Error) -> Self {
        Self::Core(e)
    }
}

/// The mesh as the core takes it.
pub fn core_vertices(mesh: &TriangleMesh) -> Vec<DVec3> {
    mesh.vertices
        .iter()
        .map(|p| DVec3::new(p[0], p[1], p[2]))
        .collect()
}

fn lbfgs_stage(eps: f64, max_iterations: usize) -> LbfgsConfig {
    let mut c = LbfgsConfig::default();
    c.tol_eps = eps;
    c.tol_grad_rel = 0.0;
    c.max_iterations = max_iterations;
    c
}

/// Job slots of a workspace evaluated on `threads`: four per thread, as many as the core uses
/// (none on one thread).
pub fn surface_jobs(threads: &Threads) -> usize {
    match threads.count() {
        0 | 1 => 0,
        t => 4 * t,
    }
}

/// Remeshes `mesh` by a CCVT of `settings.n` sites; `observer` sees every L-BFGS iteration
/// and MCM update (breaking stops the run; the best so far is still returned). The run is
/// on one of `settings.threads` ([`Threads::install`]), so the observer must be `Send`.
///
/// # Errors
/// A mesh the core rejects, bad settings, or an evaluation error.
pub fn remesh<B: Observer + Send>(
    mesh: &TriangleMesh,
    settings: &RemeshSettings,
    observer: &mut B,
) -> Result<Remeshed, RemeshError> {
    settings
        .threads
        .install(|| remesh_here(mesh, settings, observer))
}

fn remesh_here<B: Observer>(
    mesh: &TriangleMesh,
    settings: &RemeshSettings,
    observer: &mut B,
) -> Result<Remeshed, RemeshError> {
    let n = settings.n;
    if n < 4 {
        return Err(RemeshError::Settings(format!(
            "n = {n}: a surface needs at least 4 sites"
        )));
    }
    if !(settings.h > 0.0 && settings.h.is_finite()) {
        return Err(RemeshError::Settings(format!(
            "h = {} must be positive",
            settings.h
        )));
    }
    for (name, v) in [
        ("tol", settings.tol_eps),
        ("polish tol", settings.polish_eps),
    ] {
        if !(v >= 0.0 && v.is_finite()) {
            return Err(RemeshError::Settings(format!(
                "{name} = {v} must be non-negative"
            )));
        }
    }
    let started = Instant::now();
    let vertices = core_vertices(mesh);
    let mut buf = vec![0u32; SurfaceMesh::u32_len(mesh.triangles.len())];
    let surface = SurfaceMesh::new(&vertices, &mesh.triangles, &mut buf)?;
    let values = settings.density.values(
        &surface,
        settings.exact_curvature.as_deref().map(|v| &v[..]),
    )?;
    let density = match &values {
        Some(v) => VertexDensity::new(&surface, v)?,
        None => VertexDensity::UNIFORM,
    };

    let mut rng = Xoshiro256PlusPlus::seed_from_u64(settings.seed);
    let mut sites = vec![0.0; 3 * n];
    random_surface_sites(&surface, &density, &mut rng, &mut sites)?;
    let threads = &*settings.threads;
    let jobs = surface_jobs(threads);
    let mut f = vec![0.0; SurfaceWorkspace::f64_len_with_jobs(n, jobs)];
    let mut u = vec![0u32; SurfaceWorkspace::u32_len_with_jobs(n, jobs)];
    let workspace = SurfaceWorkspace::with_jobs(&mut f, &mut u, jobs);
    let mut objective =
        SurfaceObjective::new(&surface, density, workspace, n)?.with_executor(threads);
    let mut grad = vec![0.0; 3 * n];
    let mut start = sites.clone();
    use gersho_core::Objective;
    objective.retract(&mut start);
    let start_energy = objective.evaluate(&start, &mut grad)?;

    let mut memory_buf = vec![0.0; LbfgsMemory::f64_len(3 * n, 7)];
    let mut memory = LbfgsMemory::new(&mut memory_buf, 3 * n, 7)?;
    let stage = lbfgs_stage(settings.tol_eps, settings.max_iterations);
    let local = minimize(&mut objective, &mut sites, &stage, &mut memory, observer)?;
    let local_quality = surface_quality(&surface, &sites, objective.workspace());
    let local_energy = local.energy;

    let mcm_report = if settings.updates > 0 {
        let mut config = McmConfig::default();
        config.updates = settings.updates;
        config.h = settings.h;
        config.intermediate = stage;
        config.polish = lbfgs_stage(settings.polish_eps, settings.max_iterations);
        let mut mcm_buf = vec![0.0; McmMemory::f64_len(3 * n)];
        let mut mcm_memory = McmMemory::new(&mut mcm_buf, 3 * n)?;
        rng.jump();
        Some(mcm(
            &mut objective,
            &mut sites,
            &config,
            &mut rng,
            &mut memory,
            &mut mcm_memory,
            observer,
        )?)
    } else {
        None
    };

    // A fresh evaluation of the sites returned: the figures are theirs.
    let energy = objective.evaluate(&sites, &mut grad)?;
    let eps = objective.last().eps;
    let ws = objective.workspace();
    let quality = surface_quality(&surface, &sites, ws);
    let mut triangles = Vec::with_capacity(ws.dual_triangle_count());
    for_each_surface_triangle(&surface, &sites, ws, |t| triangles.push(t));
    let valences = (0..n).map(|i| ws.valence(i)).collect();
    Ok(Remeshed {
        sites,
        triangles,
        valences,
        quality,
        energy,
        eps,
        start_energy,
        local,
        local_energy,
        local_regular: local_quality.regular,
        local_quality,
        mcm: mcm_report,
        wall_s: started.elapsed().as_secs_f64(),
        area: surface.area(),
    })
}

/// Evaluates given sites on `mesh` (for a check of written results): energy and quality,
/// on `threads` (the same bits for every count).
///
/// # Errors
/// A mesh or sites the core rejects.
pub fn evaluate_sites(
    mesh: &TriangleMesh,
    density: SurfaceDensity,
    exact_curvature: Option<&[f64]>,
    sites: &[f64],
    threads: &Threads,
) -> Result<(f64, Quality), RemeshError> {
    let vertices = core_vertices(mesh);
    let mut buf = vec![0u32; SurfaceMesh::u32_len(mesh.triangles.len())];
    let surface = SurfaceMesh::new(&vertices, &mesh.triangles, &mut buf)?;
    let values = density.values(&surface, exact_curvature)?;
    let density = match &values {
        Some(v) => VertexDensity::new(&surface, v)?,
        None => VertexDensity::UNIFORM,
    };
    let n = sites.len() / 3;
    let jobs = surface_jobs(threads);
    let mut f = vec![0.0; SurfaceWorkspace::f64_len_with_jobs(n, jobs)];
    let mut u = vec![0u32; SurfaceWorkspace::u32_len_with_jobs(n, jobs)];
    let mut ws = SurfaceWorkspace::with_jobs(&mut f, &mut u, jobs);
    let s = threads.install(|| evaluate_surface_on(threads, &surface, &density, sites, &mut ws))?;
    Ok((s.energy, surface_quality(&surface, sites, &ws)))
}

/// `x,y,z` lines, full precision (round-trips exactly).
pub fn format_sites3(sites: &[f64]) -> String {
    use std::fmt::Write;
    let mut s = String::with_capacity(sites.len() * 20 + 8);
    s.push_str("x,y,z\n");
    for p in sites.chunks_exact(3) {
        let _ = writeln!(s, "{:?},{:?},{:?}", p[0], p[1], p[2]);
    }
    s
}

/// The remeshed surface as a mesh (the sites and their dual triangles).
pub fn dual_mesh(r: &Remeshed) -> TriangleMesh {
    TriangleMesh {
        vertices: r
            .sites
            .chunks_exact(3)
            .map(|p| [p[0], p[1], p[2]])
            .collect(),
        triangles: r.triangles.clone(),
    }
}

/// The report of a remesh as JSON.
pub fn report_json(r: &Remeshed, settings: &RemeshSettings, source: &str) -> serde_json::Value {
    let mut v = serde_json::json!({
        "mesh": source,
        "n": settings.n,
        "density": settings.density.name(),
        "method": if settings.updates > 0 { "mcm" } else { "lbfgs" },
        "seed": settings.seed,
        "k": settings.updates,
        "h": settings.h,
        "tol": settings.tol_eps,
        "polish_tol": settings.polish_eps,
        "area": r.area,
        "start_energy": r.start_energy,
        "local_energy": r.local_energy,
        "local_regular_vertices": r.local_regular,
        "local_termination": r.local.termination.name(),
        "local_iterations": r.local.iterations,
        "local_evaluations": r.local.evaluations,
        "local_quality": crate::output::quality_json(&r.local_quality),
        "energy": r.energy,
        "eps": r.eps,
        "regular_vertices": r.quality.regular,
        "quality": crate::output::quality_json(&r.quality),
        "wall_s": r.wall_s,
    });
    if let (Some(m), serde_json::Value::Object(map)) = (&r.mcm, &mut v) {
        map.insert(
            "mcm".into(),
            serde_json::json!({
                "updates": m.updates, "accepted": m.accepted, "best_update": m.best_update,
                "best_energy": m.best_energy, "initial_temperature": m.initial_temperature,
                "failed": m.failed, "iterations": m.iterations, "evaluations": m.evaluations,
                "polish_termination": m.polish.termination.name(), "interrupted": m.interrupted,
            }),
        );
    }
    v
}

/// An observer that breaks when `stop` is set, else does nothing.
pub fn stop_observer(stop: Option<&std::sync::atomic::AtomicBool>) -> impl Observer + '_ {
    move |_: &Event| {
        if stop.is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed)) {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}
