//! The constrained CVT energy as an [`Objective`]: sites are kept on the surface by
//! projection after every step (each accepted point of a line search is moved to its nearest
//! point of the mesh, as the constrained CVT literature does; trial points move straight,
//! where the energy is smooth, since along a piecewise flat surface it is kinked at every
//! mesh edge and a line search on the projected path fails on the kinks), and the gradient
//! is the part of
//! `∇_i F = 2 m_i (x_i − c_i)` along the surface (the tangent plane of the site's triangle):
//! the gradient of `F` composed with the projection, which vanishes at a constrained CVT
//! while the normal part (towards the centroid, off a curved surface) does not.

use glam::DVec3;

use super::rvd::{evaluate_surface_on, SurfaceWorkspace};
use super::{SurfaceMesh, VertexDensity};
use crate::energy::Evaluation;
use crate::error::Error;
use crate::executor::{job_count, runs, Executor, Sequential, MAX_JOBS};
use crate::mcm::Perturbable;
use crate::objective::Objective;

/// Fewest sites per job of the per-site passes (nearest points of the mesh, a microsecond
/// or two each).
const MIN_SITES_PER_JOB: usize = 64;

/// A site within this fraction of the mesh's coordinate scale (largest coordinate magnitude
/// plus extent) of its nearest point is on the surface, and [`Objective::retract`] leaves it:
/// projecting a projected point again only rounds it anew (a projection is not idempotent in
/// floating point). That moved MCM's best minimiser by an ulp as its polish began, and the
/// polish ended an ulp above the best energy it was given.
const ON_SURFACE: f64 = 1e-14;

/// The CCVT energy of `n` sites on a mesh under a vertex density.
///
/// The RVD, the gradient's projection and the retraction run as jobs of the executor `E`
/// ([`SurfaceObjective::with_executor`]; by default on the calling thread), with the same
/// bits whatever it is ([`evaluate_surface_on`]; the other two are per site, without sums).
pub struct SurfaceObjective<'w, 'm, E = Sequential> {
    mesh: &'m SurfaceMesh<'m>,
    density: VertexDensity<'m>,
    workspace: SurfaceWorkspace<'w>,
    last: Evaluation,
    n: usize,
    executor: E,
}

impl<'w, 'm> SurfaceObjective<'w, 'm> {
    /// The objective for `n` sites.
    ///
    /// # Errors
    /// [`Error::NoSites`] for `n = 0`, [`Error::TooManySites`] if the workspace is too small.
    pub fn new(
        mesh: &'m SurfaceMesh<'m>,
        density: VertexDensity<'m>,
        workspace: SurfaceWorkspace<'w>,
        n: usize,
    ) -> Result<Self, Error> {
        if n == 0 {
            return Err(Error::NoSites);
        }
        if n > workspace.capacity() {
            return Err(Error::TooManySites {
                n,
                capacity: workspace.capacity(),
            });
        }
        Ok(SurfaceObjective {
            mesh,
            density,
            workspace,
            last: Evaluation::default(),
            n,
            executor: Sequential,
        })
    }
}

impl<'w, 'm, E: Executor> SurfaceObjective<'w, 'm, E> {
    /// The same objective with its work run as jobs of `executor` (threads of the std
    /// adapter; the workspace needs job slots, [`SurfaceWorkspace::with_jobs`], for the RVD's
    /// triangles): same results, same bits.
    pub fn with_executor<F: Executor>(self, executor: F) -> SurfaceObjective<'w, 'm, F> {
        SurfaceObjective {
            mesh: self.mesh,
            density: self.density,
            workspace: self.workspace,
            last: self.last,
            n: self.n,
            executor,
        }
    }

    /// The mesh.
    pub fn mesh(&self) -> &'m SurfaceMesh<'m> {
        self.mesh
    }

    /// The density.
    pub fn density(&self) -> VertexDensity<'m> {
        self.density
    }

    /// The RVD of the last evaluation.
    pub fn workspace(&self) -> &SurfaceWorkspace<'w> {
        &self.workspace
    }

    /// Gives the workspace back.
    pub fn into_workspace(self) -> SurfaceWorkspace<'w> {
        self.workspace
    }
}

impl<E: Executor> SurfaceObjective<'_, '_, E> {
    /// `f` on every site (three values of `x`), as runs of sites on the executor; the
    /// results of the runs, in site order.
    fn per_site<R: Send + Default>(
        &self,
        x: &mut [f64],
        f: impl Fn(usize, &mut [f64]) -> R + Sync,
        results: &mut heapless::Vec<R, MAX_JOBS>,
        combine: impl Fn(&mut R, R) + Sync,
    ) {
        let jobs = job_count(&self.executor, x.len() / 3, MIN_SITES_PER_JOB, 4);
        struct Run<'a, R> {
            start: usize,
            values: &'a mut [f64],
            result: R,
        }
        let mut items: heapless::Vec<Run<'_, R>, MAX_JOBS> = heapless::Vec::new();
        for (start, values) in runs(x, 3, jobs) {
            let run = Run {
                start,
                values,
                result: R::default(),
            };
            if items.push(run).is_err() {
                unreachable!("jobs ≤ MAX_JOBS");
            }
        }
        let work = |run: &mut Run<'_, R>| {
            for (k, p) in run.values.chunks_exact_mut(3).enumerate() {
                let r = f(run.start + k, p);
                combine(&mut run.result, r);
            }
        };
        if jobs <= 1 {
            items.iter_mut().for_each(work);
        } else {
            self.executor.for_each(&mut items, work);
        }
        results.clear();
        for run in items {
            let _ = results.push(run.result);
        }
    }
}

impl<E: Executor> Objective for SurfaceObjective<'_, '_, E> {
    fn dim(&self) -> usize {
        3 * self.n
    }

    /// Nothing: trial points of a line search move straight through space, where the
    /// energy is smooth (its RVD is defined for any sites); [`Objective::retract`] puts
    /// accepted points back on the surface.
    fn project(&self, _x: &mut [f64]) {}

    /// Moves every finite site to its nearest point of the mesh unless it is on it already
    /// (within 1e-14 of the mesh's coordinate scale; non-finite ones are left for the
    /// evaluation to reject).
    fn retract(&self, x: &mut [f64]) -> bool {
        let (lo, hi) = self.mesh.bounds();
        let scale = lo.abs().max(hi.abs()).max_element() + (hi - lo).max_element();
        let on_surface2 = (ON_SURFACE * scale) * (ON_SURFACE * scale);
        let mut moved = heapless::Vec::new();
        self.per_site(
            x,
            |_, p| {
                let q = DVec3::new(p[0], p[1], p[2]);
                if !q.is_finite() {
                    return false;
                }
                let s = self.mesh.nearest_point(q).point;
                if (s - q).length_squared() <= on_surface2 {
                    return false;
                }
                p.copy_from_slice(&[s.x, s.y, s.z]);
                true
            },
            &mut moved,
            |a, b| *a |= b,
        );
        moved.iter().any(|&m| m)
    }

    fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        if x.len() != 3 * self.n || grad.len() != 3 * self.n {
            return Err(Error::BufferTooSmall {
                needed: 3 * self.n,
                got: x.len().min(grad.len()),
            });
        }
        let summary = evaluate_surface_on(
            &self.executor,
            self.mesh,
            &self.density,
            x,
            &mut self.workspace,
        )?;
        // The gradient along each site's nearest triangle (a query of the mesh per site, on
        // the executor); the sums below run in site order.
        self.per_site(
            grad,
            |i, g| {
                let xi = DVec3::new(x[3 * i], x[3 * i + 1], x[3 * i + 2]);
                let normal = self
                    .mesh
                    .normal(self.mesh.nearest_point(xi).triangle as usize);
                let full = self.workspace.first_moment(i) * -2.0;
                let p = full - normal * full.dot(normal);
                g.copy_from_slice(&[p.x, p.y, p.z]);
            },
            &mut heapless::Vec::new(),
            |_, ()| {},
        );
        let ws = &self.workspace;
        let (mut g2, mut x2, mut residual) = (0.0, 0.0, 0.0);
        for i in 0..self.n {
            let xi = DVec3::new(x[3 * i], x[3 * i + 1], x[3 * i + 2]);
            let g = DVec3::from_slice(&grad[3 * i..3 * i + 3]);
            g2 += g.length_squared();
            x2 += xi.length_squared();
            let m = ws.masses()[i];
            if m > 0.0 {
                // m_i |x_i − c_i|² along the surface = |g_i|² / (4 m_i).
                residual += g.length_squared() / (4.0 * m);
            }
        }
        let grad_norm = libm::sqrt(g2);
        let spacing = libm::sqrt(self.mesh.area() / self.n as f64);
        self.last = Evaluation {
            n: self.n,
            energy: summary.energy,
            mass: summary.mass,
            area: self.mesh.area(),
            eps: libm::sqrt(residual / summary.mass) / spacing,
            grad_norm,
            grad_rel: if x2 > 0.0 {
                grad_norm / libm::sqrt(x2)
            } else {
                grad_norm
            },
            boundary_sites: summary.boundary_sites,
            interior_irregular: summary.interior_irregular,
        };
        Ok(summary.energy)
    }

    fn last(&self) -> Evaluation {
        self.last
    }

    /// The Lloyd scaling `1/(2 m_i)` of SPEC §6 (a cell of zero mass, where the density
    /// vanishes, takes the mean mass).
    fn precondition(&self, v: &mut [f64]) {
        let masses = self.workspace.masses();
        let mean = self.last.mass / self.n as f64;
        for (i, vi) in v.chunks_exact_mut(3).enumerate() {
            let m = masses.get(i).copied().filter(|m| *m > 0.0).unwrap_or(mean);
            if m > 0.0 {
                for c in vi {
                    *c /= 2.0 * m;
                }
            }
        }
    }
}

impl<E: Executor> Perturbable for SurfaceObjective<'_, '_, E> {
    fn site_dim(&self) -> usize {
        3
    }

    /// Lu 2012 §5.4: the square root of the area of the site's restricted cell.
    fn perturbation_scales(&self, w: &mut [f64]) {
        let areas = self.workspace.areas();
        for (i, wi) in w.iter_mut().enumerate() {
            *wi = areas.get(i).map_or(0.0, |a| libm::sqrt(*a));
        }
    }

    /// Any point: the local search projects it onto the surface first.
    fn admits(&self, p: &[f64]) -> bool {
        p.iter().all(|c| c.is_finite())
    }
}
