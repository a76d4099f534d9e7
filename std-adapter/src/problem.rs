//! Named domains and densities, and an evaluator that owns its buffers.

use std::fmt;
use std::sync::Arc;

use gersho_core::energy::MIN_CELLS_PER_JOB;
use gersho_core::{
    evaluate_on, evaluate_with, lowest_curvature, Cell, CvtHessianObjective, CvtObjective, DVec2,
    Density, Domain, Error, Evaluation, Hessian, HexPattern, LanczosConfig, LanczosMemory,
    LowestCurvature, PeriodicDomain, PolygonDomain, PolygonParts, QuadratureRule, Quality, Rho1,
    Rho2, Uniform, Workspace,
};
use rand_core::SeedableRng;

use crate::image::{GreyImage, ImageDensity};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::threads::Threads;

/// A domain or density name that could not be understood.
#[derive(Debug, Clone, PartialEq)]
pub struct SpecError(pub String);

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SpecError {}

/// A domain named on the command line: `unit`, `sq1`, `sq2`, `oct`, `hex`, `hexpat:MxR`,
/// `periodic:WxH` (SPEC §2), or the path of a polygon file.
#[derive(Debug, Clone)]
pub struct DomainSpec {
    name: String,
    kind: SpecKind,
}

#[derive(Debug, Clone)]
enum SpecKind {
    Named(Box<Domain<'static>>),
    /// A validated polygon in buffers this spec owns.
    Polygon {
        vertices: Vec<DVec2>,
        storage: Vec<u32>,
        parts: PolygonParts,
    },
}

impl DomainSpec {
    /// Parses a domain name.
    ///
    /// # Errors
    /// [`SpecError`] naming what is wrong.
    pub fn parse(s: &str) -> Result<Self, SpecError> {
        let path = std::path::Path::new(s);
        if !s.contains(':') && path.is_file() {
            return Self::from_polygon_file(path);
        }
        let domain = match s {
            "unit" => Domain::unit(),
            "sq1" => Domain::sq1(),
            "sq2" => Domain::sq2(),
            "oct" => Domain::oct(),
            "hex" => Domain::hex(),
            _ => {
                if let Some(size) = s.strip_prefix("hexpat:") {
                    let (m, r) = parse_pair::<u32>(size).ok_or_else(|| {
                        SpecError(format!(
                            "bad hexpat size '{size}': expected MxR, e.g. hexpat:20x20"
                        ))
                    })?;
                    Domain::HexPattern(
                        HexPattern::new(m, r)
                            .map_err(|e| SpecError(format!("hexpat:{size}: {e}")))?,
                    )
                } else if let Some(size) = s.strip_prefix("periodic:") {
                    let (w, h) = parse_pair::<f64>(size).ok_or_else(|| {
                        SpecError(format!(
                            "bad periodic size '{size}': expected WxH, e.g. periodic:1x1"
                        ))
                    })?;
                    Domain::Periodic(
                        PeriodicDomain::new(w, h)
                            .map_err(|e| SpecError(format!("periodic:{size}: {e}")))?,
                    )
                } else {
                    return Err(SpecError(format!(
                        "unknown domain '{s}' (expected unit, sq1, sq2, oct, hex, hexpat:MxR, periodic:WxH or a polygon file)"
                    )));
                }
            }
        };
        Ok(DomainSpec {
            name: s.to_string(),
            kind: SpecKind::Named(Box::new(domain)),
        })
    }

    /// Reads a polygon file: one `x y` (or `x,y`) vertex a line, rings separated by a blank
    /// line, the first ring outer, the others holes; `#` lines are comments.
    ///
    /// # Errors
    /// [`SpecError`] naming the file and the malformed line or the domain error.
    pub fn from_polygon_file(path: &std::path::Path) -> Result<Self, SpecError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SpecError(format!("{}: {e}", path.display())))?;
        let rings =
            parse_polygon(&text).map_err(|e| SpecError(format!("{}: {e}", path.display())))?;
        Self::from_rings(&path.display().to_string(), &rings)
    }

    /// A polygon domain from rings (the first outer, the others holes).
    ///
    /// # Errors
    /// [`SpecError`] with the domain error.
    pub fn from_rings(name: &str, rings: &[Vec<DVec2>]) -> Result<Self, SpecError> {
        let total: usize = rings.iter().map(|r| r.len()).sum();
        let mut vertices = vec![DVec2::ZERO; PolygonDomain::vertex_len(total)];
        let mut storage = vec![0u32; PolygonDomain::u32_len(total, rings.len().saturating_sub(1))];
        let refs: Vec<&[DVec2]> = rings.iter().map(|r| r.as_slice()).collect();
        let parts = PolygonDomain::new(&refs, &mut vertices, &mut storage)
            .map_err(|e| SpecError(format!("{name}: invalid polygon: {e}")))?
            .parts();
        Ok(DomainSpec {
            name: name.to_string(),
            kind: SpecKind::Polygon {
                vertices,
                storage,
                parts,
            },
        })
    }

    /// The name it was parsed from.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The core domain.
    pub fn domain(&self) -> Domain<'_> {
        match &self.kind {
            SpecKind::Named(d) => **d,
            SpecKind::Polygon {
                vertices,
                storage,
                parts,
            } => Domain::Polygon(
                PolygonDomain::from_parts(*parts, vertices, storage)
                    .expect("a spec's own buffers hold the polygon validated into them"),
            ),
        }
    }
}

/// Parses polygon text into rings (see [`DomainSpec::from_polygon_file`]).
///
/// # Errors
/// A message naming the first malformed line.
pub fn parse_polygon(text: &str) -> Result<Vec<Vec<DVec2>>, String> {
    let mut rings = vec![Vec::new()];
    for (k, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.starts_with('#') {
            continue;
        }
        if line.is_empty() {
            if !rings.last().is_some_and(|r| r.is_empty()) {
                rings.push(Vec::new());
            }
            continue;
        }
        let nums: Vec<&str> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .collect();
        let parsed = match nums.as_slice() {
            [a, b] => a.parse::<f64>().ok().zip(b.parse::<f64>().ok()),
            _ => None,
        };
        match parsed {
            Some((x, y)) if x.is_finite() && y.is_finite() => rings
                .last_mut()
                .unwrap_or_else(|| unreachable!())
                .push(DVec2::new(x, y)),
            _ => {
                return Err(format!(
                    "line {}: expected 'x y' with two finite numbers, got '{raw}'",
                    k + 1
                ))
            }
        }
    }
    if rings.last().is_some_and(|r| r.is_empty()) {
        rings.pop();
    }
    if rings.is_empty() {
        return Err("no vertices".to_string());
    }
    Ok(rings)
}

fn parse_pair<T: std::str::FromStr>(s: &str) -> Option<(T, T)> {
    let (a, b) = s.split_once('x')?;
    Some((a.trim().parse().ok()?, b.trim().parse().ok()?))
}

/// The densities of SPEC §2.
///
/// Cloning is cheap (a picture's pixels are shared, not copied).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DensityKind {
    /// ρ ≡ 1 (exact moments).
    Uniform,
    /// ρ1 = e^{−20(x²+y²)} + 0.05 sin²(πx) sin²(πy).
    Rho1,
    /// ρ2 = e^{−10(x²+y²)}.
    Rho2,
    /// A picture, darker denser, stretched over the domain's bounding box
    /// ([`crate::image`]).
    Image(ImageHandle),
}

/// A picture read for [`DensityKind::Image`], with the name it was read under.
///
/// The picture is shared (`Arc`): cloning the handle, or the [`DensityKind`] holding it,
/// copies no pixels, and the picture is freed with its last clone.
#[derive(Clone)]
pub struct ImageHandle(Arc<LoadedImage>);

struct LoadedImage {
    name: String,
    image: Arc<GreyImage>,
}

impl ImageHandle {
    /// The densities.
    pub fn image(&self) -> &Arc<GreyImage> {
        &self.0.image
    }

    /// `image:FILE`, as given.
    pub fn name(&self) -> &str {
        &self.0.name
    }
}

impl PartialEq for ImageHandle {
    /// The same reading of a file (two readings of one file are different densities only
    /// in name; comparing pixels here would cost a pass over the picture).
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

impl Eq for ImageHandle {}

impl fmt::Debug for ImageHandle {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let img = &self.0.image;
        write!(f, "{} ({}×{})", self.0.name, img.width(), img.height())
    }
}

impl DensityKind {
    /// Parses `uniform`, `rho1` or `rho2`.
    ///
    /// # Errors
    /// [`SpecError`] for any other name.
    pub fn parse(s: &str) -> Result<Self, SpecError> {
        match s {
            "uniform" | "1" => Ok(Self::Uniform),
            "rho1" => Ok(Self::Rho1),
            "rho2" => Ok(Self::Rho2),
            _ => Err(SpecError(format!(
                "unknown density '{s}' (expected uniform, rho1, rho2 or image:FILE)"
            ))),
        }
    }

    /// Parses a command-line density: the names of [`DensityKind::parse`], or `image:FILE`
    /// (a PGM or PNG file, read now).
    ///
    /// # Errors
    /// [`SpecError`] naming the file and its [`crate::image::ImageError`], or an unknown
    /// name.
    pub fn from_arg(s: &str) -> Result<Self, SpecError> {
        match s.strip_prefix("image:") {
            Some(path) => {
                let image = GreyImage::load(std::path::Path::new(path))
                    .map_err(|e| SpecError(format!("{s}: {e}")))?;
                Ok(Self::Image(ImageHandle(Arc::new(LoadedImage {
                    name: s.to_string(),
                    image: Arc::new(image),
                }))))
            }
            None => Self::parse(s),
        }
    }

    /// The name used in reports.
    pub fn name(&self) -> &str {
        match self {
            Self::Uniform => "uniform",
            Self::Rho1 => "rho1",
            Self::Rho2 => "rho2",
            Self::Image(h) => h.name(),
        }
    }

    /// An image density stretched over `domain`'s bounding box (`None` for the others).
    pub fn image_on(&self, domain: &Domain<'_>) -> Option<ImageDensity> {
        match self {
            Self::Image(h) => Some(ImageDensity::new(h.image().clone(), domain.bounding_box())),
            _ => None,
        }
    }

    /// Runs `work` with the core density this names on `domain` (a picture stretched over
    /// the domain's bounding box): the one place where a name becomes a [`Density`], so that
    /// every run and evaluation is generic over the density and compiled for each.
    pub fn with_density<W: WithDensity>(&self, domain: &Domain<'_>, work: W) -> W::Output {
        match self {
            Self::Uniform => work.run(Uniform),
            Self::Rho1 => work.run(Rho1),
            Self::Rho2 => work.run(Rho2),
            Self::Image(h) => {
                let d = ImageDensity::new(h.image().clone(), domain.bounding_box());
                work.run(&d)
            }
        }
    }
}

/// Work generic over the core density ([`DensityKind::with_density`]): a closure cannot be
/// generic over its argument's type, so each caller packs its arguments into a value of its
/// own type with this `run`.
pub trait WithDensity {
    /// What the work returns.
    type Output;

    /// Does the work with `density` (`Copy`: a picture is passed by reference).
    fn run<D: Density + Copy>(self, density: D) -> Self::Output;
}

/// Sites distributed by the density (rejection against ρ's maximum on SPEC §2's domains:
/// 1.05 for ρ1, 1 for ρ2), from `Xoshiro256PlusPlus::seed_from_u64(seed)`; uniform for ρ ≡ 1.
pub fn density_sites(domain: &Domain<'_>, density: DensityKind, n: usize, seed: u64) -> Vec<f64> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut out = vec![0.0; 2 * n];
    sample_by_density(domain, &density, &mut rng, &mut out);
    out
}

/// Fills `out` with sites distributed by the density (as [`density_sites`]) from `rng`.
pub fn sample_by_density<R: rand_core::Rng + ?Sized>(
    domain: &Domain<'_>,
    density: &DensityKind,
    rng: &mut R,
    out: &mut [f64],
) {
    let drawn = match density {
        DensityKind::Uniform => Some(gersho_core::sampling::uniform_sites(domain, rng, out)),
        DensityKind::Rho1 => gersho_core::sampling::density_sites(domain, &Rho1, 1.05, rng, out),
        DensityKind::Rho2 => gersho_core::sampling::density_sites(domain, &Rho2, 1.0, rng, out),
        DensityKind::Image(h) => {
            let d = ImageDensity::new(h.image().clone(), domain.bounding_box());
            let max = h.image().max_density();
            gersho_core::sampling::density_sites(domain, &d, max, rng, out)
        }
    };
    debug_assert!(
        drawn.is_some(),
        "the built-in densities are finite with these bounds"
    );
}

/// Uniform random sites in `domain` from `Xoshiro256PlusPlus::seed_from_u64(seed)`.
pub fn random_sites(domain: &Domain<'_>, n: usize, seed: u64) -> Vec<f64> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut out = vec![0.0; 2 * n];
    gersho_core::sampling::uniform_sites(domain, &mut rng, &mut out);
    out
}

/// Owns a workspace, a gradient buffer and a quadrature rule; evaluates site sets.
pub struct Evaluator {
    f: Vec<f64>,
    u: Vec<u32>,
    grad: Vec<f64>,
    rule: QuadratureRule,
    threads: Arc<Threads>,
}

impl Evaluator {
    /// Buffers for up to `n` sites (grown automatically for larger inputs).
    pub fn new(n: usize) -> Self {
        Evaluator {
            f: vec![0.0; Workspace::f64_len(n)],
            u: vec![0; Workspace::u32_len(n)],
            grad: vec![0.0; 2 * n],
            rule: QuadratureRule::default(),
            threads: Arc::new(Threads::single()),
        }
    }

    /// The same evaluator computing cells on `threads` (same bits, see [`crate::threads`]);
    /// evaluations that visit every cell still run on the caller's thread.
    pub fn with_threads(mut self, threads: Arc<Threads>) -> Self {
        self.threads = threads;
        self
    }

    fn reserve(&mut self, n: usize) {
        if self.f.len() < Workspace::f64_len(n) {
            self.f.resize(Workspace::f64_len(n), 0.0);
        }
        if self.u.len() < Workspace::u32_len(n) {
            self.u.resize(Workspace::u32_len(n), 0);
        }
        if self.grad.len() < 2 * n {
            self.grad.resize(2 * n, 0.0);
        }
    }

    /// Energy, gradient and figures of `sites` (x, y pairs).
    ///
    /// # Errors
    /// The core's [`Error`].
    pub fn evaluate(
        &mut self,
        domain: &Domain<'_>,
        density: DensityKind,
        sites: &[f64],
    ) -> Result<Evaluation, Error> {
        self.run(domain, &density, sites, false, None, |_| {})
            .map(|(e, _)| e)
    }

    /// [`Evaluator::evaluate`], calling `visit` with every cell as it is computed.
    ///
    /// # Errors
    /// The core's [`Error`].
    pub fn evaluate_with(
        &mut self,
        domain: &Domain<'_>,
        density: DensityKind,
        sites: &[f64],
        mut visit: impl FnMut(&Cell<'_>, &DensityKind),
    ) -> Result<Evaluation, Error> {
        let mut v = |c: &Cell<'_>| visit(c, &density);
        self.run(domain, &density, sites, false, Some(&mut v), |_| {})
            .map(|(e, _)| e)
    }

    /// [`Evaluator::evaluate`] and the topology and quality figures
    /// ([`gersho_core::topology::quality`]).
    ///
    /// # Errors
    /// The core's [`Error`].
    pub fn evaluate_quality(
        &mut self,
        domain: &Domain<'_>,
        density: DensityKind,
        sites: &[f64],
    ) -> Result<(Evaluation, Quality), Error> {
        self.run(domain, &density, sites, true, None, |_| {})
    }

    /// [`Evaluator::evaluate_with`], then `inspect` with the workspace of the evaluation (its
    /// symmetric neighbour lists, cell energies and boundary flags: what
    /// [`gersho_core::topology`] reads).
    ///
    /// # Errors
    /// The core's [`Error`].
    pub fn evaluate_inspect(
        &mut self,
        domain: &Domain<'_>,
        density: DensityKind,
        sites: &[f64],
        mut visit: impl FnMut(&Cell<'_>, &DensityKind),
        inspect: impl FnOnce(&Workspace<'_>),
    ) -> Result<Evaluation, Error> {
        let mut v = |c: &Cell<'_>| visit(c, &density);
        self.run(domain, &density, sites, false, Some(&mut v), inspect)
            .map(|(e, _)| e)
    }

    fn run(
        &mut self,
        domain: &Domain<'_>,
        density: &DensityKind,
        sites: &[f64],
        with_quality: bool,
        visit: Option<&mut dyn FnMut(&Cell<'_>)>,
        inspect: impl FnOnce(&Workspace<'_>),
    ) -> Result<(Evaluation, Quality), Error> {
        self.reserve(sites.len() / 2);
        density.with_density(
            domain,
            Evaluate {
                evaluator: self,
                domain,
                sites,
                with_quality,
                visit,
                inspect,
            },
        )
    }

    /// The gradient of the last evaluation (`2n` values).
    pub fn gradient(&self, n: usize) -> &[f64] {
        &self.grad[..2 * n]
    }

    /// The lowest curvature of the energy at `sites` relative to the cells' masses
    /// ([`gersho_core::lanczos`]): negative where the sites are not at a local minimum,
    /// whatever their ε. The Hessian and Lanczos storage are allocated for the call.
    ///
    /// # Errors
    /// The core's [`Error`] (of the evaluation, or a setting out of range).
    pub fn lowest_curvature(
        &mut self,
        domain: &Domain<'_>,
        density: DensityKind,
        sites: &[f64],
        config: &LanczosConfig,
    ) -> Result<LowestCurvature, Error> {
        self.reserve(sites.len() / 2);
        density.with_density(
            domain,
            Curvature {
                evaluator: self,
                domain,
                sites,
                config,
            },
        )
    }
}

/// A curvature computation waiting for its density ([`WithDensity`]).
struct Curvature<'a, 'd> {
    evaluator: &'a mut Evaluator,
    domain: &'a Domain<'d>,
    sites: &'a [f64],
    config: &'a LanczosConfig,
}

impl WithDensity for Curvature<'_, '_> {
    type Output = Result<LowestCurvature, Error>;

    fn run<D: Density + Copy>(self, d: D) -> Self::Output {
        let Curvature {
            evaluator: s,
            domain,
            sites,
            config,
        } = self;
        let n = sites.len() / 2;
        let mut scratch = vec![0.0; CvtObjective::<D>::scratch_len(n)];
        let ws = Workspace::new(&mut s.f, &mut s.u);
        let objective = CvtObjective::new(*domain, d, s.rule.clone(), ws, &mut scratch, n)?;
        let (mut hf, mut hu) = (vec![0.0; Hessian::f64_len(n)], vec![0; Hessian::u32_len(n)]);
        let mut objective = CvtHessianObjective::new(objective, Hessian::new(&mut hf, &mut hu))?;
        let mut buf = vec![0.0; LanczosMemory::f64_len(2 * n, config.max_steps)];
        let mut memory = LanczosMemory::new(&mut buf, 2 * n, config.max_steps)?;
        lowest_curvature(
            &mut objective,
            sites,
            &mut s.grad[..2 * n],
            config,
            &mut memory,
        )
    }
}

/// An evaluation waiting for its density ([`WithDensity`]).
struct Evaluate<'a, 'd, 'v, I> {
    evaluator: &'a mut Evaluator,
    domain: &'a Domain<'d>,
    sites: &'a [f64],
    with_quality: bool,
    visit: Option<&'a mut (dyn FnMut(&Cell<'_>) + 'v)>,
    inspect: I,
}

impl<I: FnOnce(&Workspace<'_>)> WithDensity for Evaluate<'_, '_, '_, I> {
    type Output = Result<(Evaluation, Quality), Error>;

    fn run<D: Density + Copy>(self, d: D) -> Self::Output {
        let Evaluate {
            evaluator: s,
            domain,
            sites,
            with_quality,
            visit,
            inspect,
        } = self;
        let mut ws = Workspace::new(&mut s.f, &mut s.u);
        let (rule, grad) = (&s.rule, &mut s.grad);
        let e = match visit {
            Some(visit) => evaluate_with(domain, &d, rule, sites, &mut ws, grad, visit)?,
            // Too few cells to split (see evaluate_on): no need to move to the pool.
            None if sites.len() / 2 < 2 * MIN_CELLS_PER_JOB => {
                evaluate_on(&*s.threads, domain, &d, rule, sites, &mut ws, grad)?
            }
            None => s
                .threads
                .install(|| evaluate_on(&*s.threads, domain, &d, rule, sites, &mut ws, grad))?,
        };
        let q = if with_quality {
            gersho_core::topology::quality(domain, sites, &ws)
        } else {
            Quality::default()
        };
        inspect(&ws);
        Ok((e, q))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_picture_is_shared_by_its_clones_and_freed_with_the_last() {
        let path = std::env::temp_dir().join(format!("gersho-arc-{}.pgm", std::process::id()));
        std::fs::write(&path, b"P2\n2 1\n255\n0 255\n").unwrap();
        let density = DensityKind::from_arg(&format!("image:{}", path.display())).unwrap();
        std::fs::remove_file(&path).ok();
        let DensityKind::Image(h) = &density else {
            panic!("not an image: {density:?}");
        };
        let weak = Arc::downgrade(&h.0);
        let copy = density.clone();
        assert_eq!(copy, density, "a clone is the same reading");
        assert_eq!(Arc::strong_count(&h.0), 2);
        drop(density);
        assert!(
            weak.upgrade().is_some(),
            "the clone still holds the picture"
        );
        drop(copy);
        assert!(
            weak.upgrade().is_none(),
            "the picture outlived its last handle"
        );
    }

    #[test]
    fn with_density_hands_over_the_density_named() {
        struct Uniformity;
        impl WithDensity for Uniformity {
            type Output = (bool, f64);
            fn run<D: Density + Copy>(self, d: D) -> (bool, f64) {
                (D::UNIFORM, d.value(DVec2::new(0.25, 0.5)))
            }
        }
        let unit = Domain::unit();
        assert_eq!(
            DensityKind::Uniform.with_density(&unit, Uniformity),
            (true, 1.0)
        );
        let p = DVec2::new(0.25, 0.5);
        assert_eq!(
            DensityKind::Rho1.with_density(&unit, Uniformity),
            (false, Rho1.value(p))
        );
        assert_eq!(
            DensityKind::Rho2.with_density(&unit, Uniformity),
            (false, Rho2.value(p))
        );
    }
}
