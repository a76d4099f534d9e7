//! Region-restricted minimisation: a few sites move, a frame of fixed sites around them, and
//! only the cells that can change are computed (Ye 2019's local optimisation; SPEC §4, §6).
//!
//! A region around a centre site is three rings of sites, gathered by walking the neighbour
//! graph of the last full evaluation outward from the centre ([`select_region`]):
//! - **free** sites, within `R_inner` of the centre: the variables;
//! - the **frame**: two rings of neighbours around the free sites and the sites within
//!   `R_outer`: fixed, but their cells are evaluated, since they share edges with free cells;
//! - the **context**: two rings of neighbours around the frame and the sites within
//!   `R_context`: fixed and not evaluated; they only shape the frame cells, so that those are
//!   the cells of the whole diagram (a cell is that of its Delaunay neighbours).
//!
//! [`RegionObjective`] is the energy of the free and frame cells as a function of the free
//! sites, computed from the region's sites alone on a spatial grid over the region's box: its
//! cost depends on the region, not on `n`. Its gradient is `2 m_i (x_i − c_i)` for each free
//! site as long as every neighbour of a free cell is evaluated (free or frame); a free site
//! that reaches a context or outside site is reported as [`Error::RegionFrameBreached`] rather
//! than given a wrong gradient (on a torus also a free cell that reaches the rectangle the
//! region is unwrapped into). Cells beyond the frame do not change while that holds, so a
//! decrease of the region's energy is the same decrease of the whole energy (the `region`
//! tests check it against full evaluations).
//!
//! On a periodic domain the region is unwrapped around its centre into a rectangle of the
//! plane and wrapped back when written; a region whose frame cells reach that rectangle
//! (one that wraps around the torus) is [`Error::RegionSpansPeriod`]. Unwrapping adds a
//! period to the coordinates of the sites across the seam, which rounds them to the period's
//! ulps: two distinct sites closer than that (`(0, 0)` and `(1e-76, 0)` on the unit torus,
//! found by fuzzing) become one, and the region reports [`Error::DuplicateSites`] where the
//! whole evaluation did not.
//!
//! Site indices in the errors of [`RegionObjective`] are positions in the region (the order
//! of the `index` it was made from), as for [`Error::RegionFrameBreached`].

use glam::DVec2;

use crate::density::Density;
use crate::domain::{offset, wrap, ConvexDomain, Domain};
use crate::energy::{evaluate_in_box, Evaluation};
use crate::error::Error;
use crate::executor::{Executor, Sequential};
use crate::geometry::Aabb;
use crate::lbfgs::{minimize, LbfgsConfig, LbfgsMemory, Report};
use crate::mcm::Perturbable;
use crate::objective::Objective;
use crate::observer::Observer;
use crate::quadrature::QuadratureRule;
use crate::workspace::Workspace;

/// The radii of a region, from its centre site.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegionRadii {
    /// Sites within this distance move.
    pub inner: f64,
    /// Sites within this distance (and beyond `inner`) are the fixed, evaluated frame.
    pub outer: f64,
    /// Sites within this distance (and beyond `outer`) shape the frame cells.
    pub context: f64,
}

impl RegionRadii {
    /// Ye's radii for mean nearest-site spacing `2r`: `R_inner = 7r`, `R_outer = 10r`, and a
    /// context of three spacings beyond the frame (a frame cell reaches about one spacing out,
    /// its certifying disc about two).
    pub fn ye(spacing: f64) -> Self {
        let r = 0.5 * spacing;
        RegionRadii {
            inner: 7.0 * r,
            outer: 10.0 * r,
            context: 10.0 * r + 3.0 * spacing,
        }
    }

    /// The nearest-site spacing `2r` of `n` sites in area `area` on the hexagonal lattice
    /// (each cell a regular hexagon of area `A/n`): `√(2A/(√3 n))`.
    pub fn spacing(area: f64, n: usize) -> f64 {
        libm::sqrt(2.0 * area / (libm::sqrt(3.0) * n as f64))
    }

    fn check(&self) -> Result<(), Error> {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if !(ok(self.inner) && ok(self.outer) && ok(self.context)) {
            return Err(Error::InvalidParameter {
                name: "region radii",
            });
        }
        if !(self.inner <= self.outer && self.outer <= self.context) {
            return Err(Error::InvalidParameter {
                name: "region radii order (inner ≤ outer ≤ context)",
            });
        }
        Ok(())
    }
}

/// How many sites of each ring [`select_region`] found: `index[..free]` are free,
/// `index[free..evaluated]` the frame, `index[evaluated..len]` the context.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RegionCounts {
    /// Free sites (the centre first).
    pub free: usize,
    /// Free and frame sites.
    pub evaluated: usize,
    /// All sites of the region.
    pub len: usize,
}

fn site(sites: &[f64], i: usize) -> DVec2 {
    DVec2::new(sites[2 * i], sites[2 * i + 1])
}

/// Gathers the region of radii `radii` around site `centre` into `index` (site indices, free
/// first, then frame, then context; each in breadth-first order from the centre).
///
/// Free sites are those connected to the centre within `R_inner`; the frame holds two rings
/// of neighbours around them and the sites within `R_outer`; the context two rings of
/// neighbours beyond the frame and the sites within `R_context`. (Radii alone are not enough
/// on irregular input: a long free cell can reach past `R_outer`.)
///
/// `graph` holds the evaluation of exactly `sites` (its neighbour lists are walked); `marks`
/// is `n` zeros, used as visit marks and zero again on return. Only sites connected to the
/// centre through sites within `R_context` are found, so the work is the region's, not `n`'s.
/// (The graph omits edges below 1e-10 of the extent: sites that much closer than the
/// spacing may miss a ring. Free and frame cells small enough to have such edges get the sites
/// that may share them by a scan, see `Walk::debris_neighbours`.)
///
/// # Errors
/// [`Error::InvalidParameter`] for bad radii or a centre out of range,
/// [`Error::BufferTooSmall`] if `marks` is shorter than `n` or `graph` is not an evaluation
/// of `n` sites, [`Error::TooManySites`] if the region has more sites than `index` holds.
pub fn select_region(
    domain: &Domain<'_>,
    sites: &[f64],
    graph: &Workspace<'_>,
    centre: usize,
    radii: RegionRadii,
    marks: &mut [u32],
    index: &mut [u32],
) -> Result<RegionCounts, Error> {
    radii.check()?;
    let n = sites.len() / 2;
    if centre >= n {
        return Err(Error::InvalidParameter {
            name: "region centre",
        });
    }
    if graph.len() != n || marks.len() < n {
        return Err(Error::BufferTooSmall {
            needed: n,
            got: graph.len().min(marks.len()),
        });
    }
    if index.is_empty() {
        return Err(Error::TooManySites { n: 1, capacity: 0 });
    }
    let period = domain.period();
    let c = site(sites, centre);
    let within = |j: usize, r: f64| offset(period, c, site(sites, j)).length_squared() <= r * r;
    let mut walk = Walk {
        graph,
        marks,
        index,
        len: 1,
        overflow: false,
    };
    walk.index[0] = centre as u32;
    walk.marks[centre] = 1;
    // Free: connected to the centre within R_inner.
    walk.spread(0, |j| within(j, radii.inner));
    let free = walk.len;
    // Frame: two rings of neighbours of the free sites (every free cell's edges are evaluated
    // at the start, and stay so while free sites move less than about a spacing), and what
    // those connect to within R_outer.
    walk.hop(0..free);
    let h1 = walk.len;
    walk.hop(free..h1);
    // What small free cells may share an edge with that the graph omits.
    walk.debris_neighbours(domain, sites, 0..free);
    walk.spread(free, |j| within(j, radii.outer));
    let evaluated = walk.len;
    // (and what frame cells that small may share an omitted edge with, as context).
    walk.debris_neighbours(domain, sites, free..evaluated);
    // Context: two rings of neighbours around the frame (a frame cell's cell is that of its
    // Delaunay neighbours, and those change only where free sites move), and what they connect
    // to within R_context.
    walk.hop(free..evaluated);
    let first_ring = walk.len;
    walk.hop(evaluated..first_ring);
    walk.spread(evaluated, |j| within(j, radii.context));
    let (len, overflow) = (walk.len, walk.overflow);
    for &j in &index[..len] {
        marks[j as usize] = 0;
    }
    if overflow {
        return Err(Error::TooManySites {
            n: len + 1,
            capacity: index.len(),
        });
    }
    Ok(RegionCounts {
        free,
        evaluated,
        len,
    })
}

/// Gathers the border band of `sites` into `index`: free are the sites within `band` of ∂Ω
/// (in site order), the frame two rings of neighbours around them, the context two more
/// (Ye 2019's MCM on the border, SPEC §4). Buffers as in [`select_region`]; the scan for the
/// band sites is over all `n`, the rest is the region's work.
///
/// # Errors
/// [`Error::InvalidParameter`] for a periodic domain (it has no border), a bad `band` or no
/// site in the band; the buffer errors of [`select_region`].
pub fn select_band(
    domain: &Domain<'_>,
    sites: &[f64],
    graph: &Workspace<'_>,
    band: f64,
    marks: &mut [u32],
    index: &mut [u32],
) -> Result<RegionCounts, Error> {
    let n = sites.len() / 2;
    if domain.period().is_some() {
        return Err(Error::InvalidParameter {
            name: "border band of a periodic domain",
        });
    }
    if !(band.is_finite() && band > 0.0) {
        return Err(Error::InvalidParameter {
            name: "border band",
        });
    }
    if graph.len() != n || marks.len() < n {
        return Err(Error::BufferTooSmall {
            needed: n,
            got: graph.len().min(marks.len()),
        });
    }
    let mut walk = Walk {
        graph,
        marks,
        index,
        len: 0,
        overflow: false,
    };
    for j in 0..n {
        let p = site(sites, j);
        if domain
            .nearest_boundary_point(p)
            .is_some_and(|q| (q - p).length() < band)
        {
            walk.push(j);
        }
    }
    let free = walk.len;
    walk.hop(0..free);
    let h1 = walk.len;
    walk.hop(free..h1);
    let evaluated = walk.len;
    walk.hop(free..evaluated);
    let h3 = walk.len;
    walk.hop(evaluated..h3);
    let (len, overflow) = (walk.len, walk.overflow);
    for &j in &index[..len] {
        marks[j as usize] = 0;
    }
    if overflow {
        return Err(Error::TooManySites {
            n: len + 1,
            capacity: index.len(),
        });
    }
    if free == 0 {
        return Err(Error::InvalidParameter {
            name: "border band (no site in it)",
        });
    }
    Ok(RegionCounts {
        free,
        evaluated,
        len,
    })
}

/// A breadth-first walk of the neighbour graph, appending to `index` and marking in `marks`.
struct Walk<'a, 'g> {
    graph: &'a Workspace<'g>,
    marks: &'a mut [u32],
    index: &'a mut [u32],
    len: usize,
    overflow: bool,
}

impl Walk<'_, '_> {
    fn push(&mut self, j: usize) {
        if self.marks[j] != 0 {
            return;
        }
        if self.len == self.index.len() {
            self.overflow = true;
            return;
        }
        self.index[self.len] = j as u32;
        self.len += 1;
        self.marks[j] = 1;
    }

    /// Appends the unmarked neighbours of `index[from]`, one hop.
    fn hop(&mut self, from: core::ops::Range<usize>) {
        for h in from {
            let graph = self.graph;
            for &j in graph.neighbours(self.index[h] as usize) {
                self.push(j as usize);
            }
        }
    }

    /// Appends the sites that may share an edge the graph omits (no longer than `1e-10` of the
    /// extent) with a small cell among `index[from]`: for a cell whose mean spoke `w` is below
    /// `1e-7` of the extent, or that has no neighbour in the graph, every site within `2·k·w`,
    /// `k` = [`crate::cell::FRAGMENT_CAPACITY`] (`k` bounds its vertex count, so `k·w` bounds
    /// its radius `r`, and only sites within `2r` can cut it). Without them such a cell is cut
    /// by none of its neighbours in the region's evaluation (found by fuzzing: a site at a
    /// corner of the hexagon and one 3e-11 from it, whose cells share a 6e-11 edge, gave the
    /// region the whole hexagon as the free cell). Larger cells lose at most slivers of about
    /// an omitted edge's length squared. The scan over all sites runs only for such cells.
    fn debris_neighbours(
        &mut self,
        domain: &Domain<'_>,
        sites: &[f64],
        from: core::ops::Range<usize>,
    ) {
        let n = sites.len() / 2;
        let period = domain.period();
        let small = 1e-7 * domain.extent();
        for h in from {
            let i = self.index[h] as usize;
            let w = self.graph.mean_spoke(i);
            let isolated = self.graph.neighbours(i).iter().all(|&j| j as usize == i);
            if n < 2 || !(w < small || isolated) {
                continue;
            }
            let reach = 2.0 * crate::cell::FRAGMENT_CAPACITY as f64 * w;
            let p = site(sites, i);
            for j in 0..n {
                if j != i && offset(period, p, site(sites, j)).length_squared() <= reach * reach {
                    self.push(j);
                }
            }
        }
    }

    /// Breadth-first from `index[head..]` (and what it appends), through sites that pass
    /// `keep`.
    fn spread(&mut self, mut head: usize, keep: impl Fn(usize) -> bool) {
        while head < self.len && !self.overflow {
            let graph = self.graph;
            for &j in graph.neighbours(self.index[head] as usize) {
                if keep(j as usize) {
                    self.push(j as usize);
                }
            }
            head += 1;
        }
    }
}

/// The energy of a region's free and frame cells as a function of its free sites
/// (`x = (x_0, y_0, …)` of `index[..free]`, in that order).
pub struct RegionObjective<'w, 'd, D, E = Sequential> {
    /// The domain the region's cells are clipped to: Ω, or the unwrapped box of a periodic
    /// region.
    domain: Domain<'d>,
    /// The period of the original domain (to wrap free sites back).
    period: Option<DVec2>,
    grid_box: Aabb,
    density: D,
    rule: QuadratureRule,
    workspace: Workspace<'w>,
    /// The region's sites (`2 len`), free first; unwrapped on a periodic domain.
    local: &'w mut [f64],
    /// The gradient of all of the region's cells (`2 len`).
    local_grad: &'w mut [f64],
    counts: RegionCounts,
    /// `|Ω| / n` of the whole problem: ε is in units of the whole problem's spacing.
    spacing2: f64,
    last: Evaluation,
    /// Runs the cells of every evaluation (the border band's regions are large).
    executor: E,
}

impl<'w, 'd, D: Density> RegionObjective<'w, 'd, D> {
    /// `f64` values beyond the workspace for a region of `len` sites.
    pub const fn scratch_len(len: usize) -> usize {
        4 * len
    }

    /// The region `index[..counts.len]` of `sites` (from [`select_region`]) in `domain`, with
    /// `n` = all sites of the problem (for the scale of ε). `workspace` holds `counts.len`
    /// sites, `scratch` [`RegionObjective::scratch_len`] values.
    ///
    /// # Errors
    /// [`Error::TooManySites`], [`Error::BufferTooSmall`] for short buffers;
    /// [`Error::InvalidParameter`] for counts that do not fit `index`, or no free site.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        domain: &Domain<'d>,
        density: D,
        rule: QuadratureRule,
        sites: &[f64],
        index: &[u32],
        counts: RegionCounts,
        workspace: Workspace<'w>,
        scratch: &'w mut [f64],
    ) -> Result<Self, Error> {
        let len = counts.len;
        if counts.free == 0
            || counts.free > counts.evaluated
            || counts.evaluated > len
            || len > index.len()
            || index[..len]
                .iter()
                .any(|&j| 2 * j as usize + 1 >= sites.len())
        {
            return Err(Error::InvalidParameter {
                name: "region counts",
            });
        }
        if len > workspace.capacity() {
            return Err(Error::TooManySites {
                n: len,
                capacity: workspace.capacity(),
            });
        }
        if scratch.len() < Self::scratch_len(len) {
            return Err(Error::BufferTooSmall {
                needed: Self::scratch_len(len),
                got: scratch.len(),
            });
        }
        let (local, rest) = scratch.split_at_mut(2 * len);
        let local_grad = &mut rest[..2 * len];
        let period = domain.period();
        let c = site(sites, index[0] as usize);
        let mut bbox = Aabb::EMPTY;
        for (k, &j) in index[..len].iter().enumerate() {
            // The site itself, shifted by whole periods to its image nearest the centre:
            // `c + offset(c, s)` rounds, and merged two sites 2e-139 apart near the origin
            // when the centre was far from it (found by fuzzing).
            let s = site(sites, j as usize);
            let p = match period {
                Some(per) => {
                    let d = s - c;
                    DVec2::new(
                        s.x - per.x * libm::round(d.x / per.x),
                        s.y - per.y * libm::round(d.y / per.y),
                    )
                }
                None => s,
            };
            local[2 * k] = p.x;
            local[2 * k + 1] = p.y;
            bbox.include(p);
        }
        let n = sites.len() / 2;
        let spacing2 = domain.area() / n as f64;
        let region_domain = match period {
            // The unwrapped region in a rectangle one spacing wider all round: only context
            // cells reach its sides.
            Some(_) => {
                let pad = DVec2::splat(libm::sqrt(spacing2));
                Domain::Convex(ConvexDomain::from_corners(bbox.min - pad, bbox.max + pad))
            }
            None => *domain,
        };
        // The grid's box, which the free sites are also kept in: the sites' box one spacing
        // wider all round (within Ω's box), since a cell's centroid — where its site is
        // drawn to — can lie beyond the outermost sites (a boundary cell's lies towards ∂Ω).
        let grid_box = match period {
            Some(_) => region_domain.bounding_box(),
            None => {
                let pad = DVec2::splat(libm::sqrt(spacing2));
                let b = domain.bounding_box();
                Aabb::new((bbox.min - pad).max(b.min), (bbox.max + pad).min(b.max))
            }
        };
        Ok(RegionObjective {
            domain: region_domain,
            period,
            grid_box,
            density,
            rule,
            workspace,
            local,
            local_grad,
            counts,
            spacing2,
            last: Evaluation::default(),
            executor: Sequential,
        })
    }

    /// The same objective with its cells computed as jobs of `executor` (same bits).
    pub fn with_executor<F: Executor>(self, executor: F) -> RegionObjective<'w, 'd, D, F> {
        RegionObjective {
            domain: self.domain,
            period: self.period,
            grid_box: self.grid_box,
            density: self.density,
            rule: self.rule,
            workspace: self.workspace,
            local: self.local,
            local_grad: self.local_grad,
            counts: self.counts,
            spacing2: self.spacing2,
            last: self.last,
            executor,
        }
    }
}

impl<'w, D: Density, E: Executor> RegionObjective<'w, '_, D, E> {
    /// The ring sizes.
    pub fn counts(&self) -> RegionCounts {
        self.counts
    }

    /// The free sites' current coordinates (the start point for a minimiser), into `x`.
    pub fn free_sites(&self, x: &mut [f64]) {
        let d = 2 * self.counts.free;
        x[..d].copy_from_slice(&self.local[..d]);
    }

    /// Writes the free sites `x` back into the whole problem's `sites` (at `index[..free]`),
    /// wrapped into the period on a periodic domain.
    pub fn write_back(&self, x: &[f64], index: &[u32], sites: &mut [f64]) {
        for (k, &j) in index[..self.counts.free].iter().enumerate() {
            let mut p = DVec2::new(x[2 * k], x[2 * k + 1]);
            if let Some(period) = self.period {
                p = DVec2::new(wrap(p.x, period.x), wrap(p.y, period.y));
            }
            sites[2 * j as usize] = p.x;
            sites[2 * j as usize + 1] = p.y;
        }
    }

    /// The workspace, holding the region's cells of the last evaluation (by region position).
    pub fn workspace(&self) -> &Workspace<'w> {
        &self.workspace
    }
}

impl<D: Density, E: Executor> Objective for RegionObjective<'_, '_, D, E> {
    fn dim(&self) -> usize {
        2 * self.counts.free
    }

    /// Into the domain, and into the region's box: the grid indexes that box only, and a free
    /// site at its side is far beyond the frame (reported as a breach, so a line search backs
    /// off).
    fn project(&self, x: &mut [f64]) {
        let b = self.grid_box;
        for p in x.chunks_exact_mut(2) {
            let q = DVec2::new(p[0], p[1]).clamp(b.min, b.max);
            let q = self.domain.project(q);
            p[0] = q.x;
            p[1] = q.y;
        }
    }

    fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        let RegionCounts {
            free,
            evaluated,
            len,
        } = self.counts;
        if x.len() != 2 * free || grad.len() < 2 * free {
            return Err(Error::BufferTooSmall {
                needed: 2 * free,
                got: x.len().min(grad.len()),
            });
        }
        self.local[..2 * free].copy_from_slice(x);
        let e = evaluate_in_box(
            &self.executor,
            &self.domain,
            self.grid_box,
            self.spacing2,
            evaluated,
            &self.density,
            &self.rule,
            &self.local[..2 * len],
            &mut self.workspace,
            &mut self.local_grad[..2 * len],
        )?;
        let ws = &self.workspace;
        // Every neighbour of a free cell must be evaluated, or the region's energy misses a
        // cell that the free sites change.
        for k in 0..free {
            if ws.neighbours(k).iter().any(|&j| j as usize >= evaluated) {
                return Err(Error::RegionFrameBreached { site: k });
            }
        }
        // On a torus each region site is taken at its image nearest the centre, in a
        // rectangle that is no boundary of Ω: an evaluated cell reaching the rectangle misses
        // what lies beyond it — the other images of a region that wraps around the torus
        // (found by fuzzing: 11 sites, the region all of them; two sites whose cells are
        // strips around the torus). A free cell may get there by a trial step (a line search
        // backs off); a frame cell is there from the start: the region is too large.
        if self.period.is_some() {
            if let Some(k) = (0..free).find(|&k| ws.touches_boundary(k)) {
                return Err(Error::RegionFrameBreached { site: k });
            }
            if (free..evaluated).any(|k| ws.touches_boundary(k)) {
                return Err(Error::RegionSpansPeriod);
            }
        }
        let (masses, energies) = (ws.masses(), ws.cell_energies());
        let mut energy = crate::energy::CompensatedSum::default();
        for &c in &energies[..evaluated] {
            energy.add(c);
        }
        let (mut mass, mut residual, mut g2, mut x2) = (0.0, 0.0, 0.0, 0.0);
        let (mut boundary, mut irregular) = (0, 0);
        for k in 0..free {
            let m = masses[k];
            let (fx, fy) = ws.first_moment(k);
            mass += m;
            if m > 0.0 {
                residual += (fx * fx + fy * fy) / m;
            }
            let (gx, gy) = (self.local_grad[2 * k], self.local_grad[2 * k + 1]);
            grad[2 * k] = gx;
            grad[2 * k + 1] = gy;
            g2 += gx * gx + gy * gy;
            x2 += x[2 * k] * x[2 * k] + x[2 * k + 1] * x[2 * k + 1];
            if ws.touches_boundary(k) {
                boundary += 1;
            } else if ws.neighbours(k).len() != 6 {
                irregular += 1;
            }
        }
        let grad_norm = libm::sqrt(g2);
        self.last = Evaluation {
            n: free,
            energy: energy.value(),
            mass,
            area: e.area,
            eps: if mass > 0.0 {
                libm::sqrt(residual / mass) / libm::sqrt(self.spacing2)
            } else {
                0.0
            },
            grad_norm,
            grad_rel: if x2 > 0.0 {
                grad_norm / libm::sqrt(x2)
            } else {
                grad_norm
            },
            boundary_sites: boundary,
            interior_irregular: irregular,
        };
        Ok(self.last.energy)
    }

    fn last(&self) -> Evaluation {
        self.last
    }

    /// The Lloyd scaling `1/(2 m_i)` of the free cells, as for the whole problem.
    fn precondition(&self, v: &mut [f64]) {
        let masses = self.workspace.masses();
        let free = self.counts.free;
        if v.len() != 2 * free || masses.len() < free || self.last.mass <= 0.0 {
            return;
        }
        let floor = 1e-9 * self.last.mass / free as f64;
        for (k, p) in v.chunks_exact_mut(2).enumerate() {
            let scale = 0.5 / masses[k].max(floor);
            p[0] *= scale;
            p[1] *= scale;
        }
    }
}

/// MCM may perturb the free sites of a region (Ye 2019's MCM on the border band).
impl<D: Density, E: Executor> Perturbable for RegionObjective<'_, '_, D, E> {
    /// Lu §4.4's `w_i` of the free cells at the last evaluation.
    fn perturbation_scales(&self, w: &mut [f64]) {
        for (k, wi) in w.iter_mut().enumerate() {
            *wi = self.workspace.mean_spoke(k);
        }
    }

    /// A point of the region's domain (Ω, or the unwrapped box of a periodic region).
    fn admits(&self, p: &[f64]) -> bool {
        self.domain.contains(DVec2::new(p[0], p[1]))
    }
}

/// Caller storage for [`minimize_region`], for regions of up to `capacity` sites in a problem
/// of `n` sites.
pub struct RegionBuffers<'a> {
    /// `n` zeros (visit marks; zero again after each call).
    pub marks: &'a mut [u32],
    /// `capacity` entries: the region's site indices.
    pub index: &'a mut [u32],
    /// [`Workspace::f64_len`]`(capacity)`.
    pub workspace_f64: &'a mut [f64],
    /// [`Workspace::u32_len`]`(capacity)`.
    pub workspace_u32: &'a mut [u32],
    /// [`RegionBuffers::f64_len`]`(capacity, m)` values: the objective's scratch, the free
    /// sites, their gradient and the L-BFGS history.
    pub scratch: &'a mut [f64],
}

impl RegionBuffers<'_> {
    /// `f64` scratch for regions of up to `capacity` sites and L-BFGS history `m`.
    pub const fn f64_len(capacity: usize, m: usize) -> usize {
        4 * capacity + 4 * capacity + LbfgsMemory::f64_len(2 * capacity, m)
    }

    /// The same storage, borrowed again (to pass it to one call and keep it for the next).
    pub fn reborrow(&mut self) -> RegionBuffers<'_> {
        RegionBuffers {
            marks: &mut *self.marks,
            index: &mut *self.index,
            workspace_f64: &mut *self.workspace_f64,
            workspace_u32: &mut *self.workspace_u32,
            scratch: &mut *self.scratch,
        }
    }
}

/// What [`minimize_region`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegionReport {
    /// The ring sizes.
    pub counts: RegionCounts,
    /// The region's energy (free and frame cells) before.
    pub energy_before: f64,
    /// The L-BFGS report (its energy is the region's energy after).
    pub lbfgs: Report,
}

/// A selected region ready to minimise: its objective and the L-BFGS storage, carved from
/// the caller's [`RegionBuffers`] (without their `marks`).
pub struct PreparedRegion<'w, 'd, D, E = Sequential> {
    /// The region's energy as a function of its free sites.
    pub objective: RegionObjective<'w, 'd, D, E>,
    /// The free sites (`2 free` values), the minimiser's variables.
    pub x: &'w mut [f64],
    grad: &'w mut [f64],
    history: &'w mut [f64],
}

impl<'w, 'd, D: Density> PreparedRegion<'w, 'd, D> {
    /// The region `index[..counts.len]` of `sites` (from [`select_region`] or
    /// [`select_band`]), with `x` holding its free sites. `memory` is the L-BFGS history
    /// length the buffers were sized for ([`RegionBuffers::f64_len`]).
    ///
    /// # Errors
    /// [`Error::BufferTooSmall`] for short buffers; those of [`RegionObjective::new`].
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        domain: &Domain<'d>,
        density: D,
        rule: &QuadratureRule,
        sites: &[f64],
        index: &[u32],
        counts: RegionCounts,
        memory: usize,
        workspace_f64: &'w mut [f64],
        workspace_u32: &'w mut [u32],
        scratch: &'w mut [f64],
    ) -> Result<Self, Error> {
        let cap = index.len();
        if scratch.len() < RegionBuffers::f64_len(cap, memory) {
            return Err(Error::BufferTooSmall {
                needed: RegionBuffers::f64_len(cap, memory),
                got: scratch.len(),
            });
        }
        let (objective_scratch, rest) = scratch.split_at_mut(4 * cap);
        let workspace = Workspace::new(workspace_f64, workspace_u32);
        let objective = RegionObjective::new(
            domain,
            density,
            rule.clone(),
            sites,
            index,
            counts,
            workspace,
            objective_scratch,
        )?;
        let (x, rest) = rest.split_at_mut(2 * cap);
        let (grad, history) = rest.split_at_mut(2 * cap);
        let dim = 2 * counts.free;
        let x = &mut x[..dim];
        objective.free_sites(x);
        Ok(PreparedRegion {
            objective,
            x,
            grad: &mut grad[..dim],
            history,
        })
    }

    /// The same region with its cells computed as jobs of `executor` (same bits).
    pub fn with_executor<F: Executor>(self, executor: F) -> PreparedRegion<'w, 'd, D, F> {
        PreparedRegion {
            objective: self.objective.with_executor(executor),
            x: self.x,
            grad: self.grad,
            history: self.history,
        }
    }
}

impl<'w, 'd, D: Density, E: Executor> PreparedRegion<'w, 'd, D, E> {
    /// The region's energy (free and frame cells) at `x`, evaluated now.
    ///
    /// # Errors
    /// An evaluation error, or [`Error::RegionFrameBreached`].
    pub fn energy(&mut self) -> Result<f64, Error> {
        self.objective.evaluate(self.x, self.grad)
    }

    /// L-BFGS on the free sites from `x` (overwritten with the result; the objective's last
    /// evaluation is then at it).
    ///
    /// # Errors
    /// Those of [`minimize`].
    pub fn minimize<B: Observer>(
        &mut self,
        config: &LbfgsConfig,
        observer: &mut B,
    ) -> Result<Report, Error> {
        let mut memory = LbfgsMemory::new(self.history, self.x.len(), config.memory)?;
        minimize(&mut self.objective, self.x, config, &mut memory, observer)
    }

    /// The objective, the free sites and the L-BFGS history storage, for a global method
    /// that runs its own local searches ([`mod@crate::mcm`] on the border band).
    pub fn parts(&mut self) -> (&mut RegionObjective<'w, 'd, D, E>, &mut [f64], &mut [f64]) {
        (&mut self.objective, self.x, self.history)
    }

    /// Writes the free sites `x` back into the whole problem's `sites`.
    pub fn write_back(&self, index: &[u32], sites: &mut [f64]) {
        self.objective.write_back(self.x, index, sites);
    }
}

/// Minimises the energy over the free sites of the region around `centre` (the others fixed),
/// writing the free sites back into `sites`. `graph` holds the evaluation of `sites` (for
/// [`select_region`]); it is stale for the region afterwards.
///
/// `config`'s ε tolerance applies to the free sites, in units of the whole problem's spacing.
/// A trial step that carries a free cell past the frame is backed off from; a minimum that
/// lies past it (free sites that want to travel further than the frame allows, as from a
/// random start) ends the L-BFGS run as `LineSearchFailed` at the frame: use larger radii.
///
/// # Errors
/// Those of [`select_region`], [`PreparedRegion::new`] and [`minimize`];
/// [`Error::RegionFrameBreached`] if the start itself breaches (from a fresh
/// [`select_region`] only on a torus whose few sites have cells reaching the region's
/// rectangle, or where sites closer than about `1e-8` of the extent make the diagram's
/// topology depend on rounding: the region's cells, clipped in another order, may then
/// share a rounding-level edge with a context site that the whole evaluation did not find);
/// [`Error::RegionSpansPeriod`] for a region that wraps around a torus.
#[allow(clippy::too_many_arguments)]
pub fn minimize_region<D: Density, B: Observer>(
    domain: &Domain<'_>,
    density: D,
    rule: &QuadratureRule,
    sites: &mut [f64],
    graph: &Workspace<'_>,
    centre: usize,
    radii: RegionRadii,
    config: &LbfgsConfig,
    buffers: RegionBuffers<'_>,
    observer: &mut B,
) -> Result<RegionReport, Error> {
    let RegionBuffers {
        marks,
        index,
        workspace_f64,
        workspace_u32,
        scratch,
    } = buffers;
    let counts = select_region(domain, sites, graph, centre, radii, marks, index)?;
    let mut region = PreparedRegion::new(
        domain,
        density,
        rule,
        sites,
        index,
        counts,
        config.memory,
        workspace_f64,
        workspace_u32,
        scratch,
    )?;
    let energy_before = region.energy()?;
    let lbfgs = region.minimize(config, observer)?;
    region.write_back(index, sites);
    Ok(RegionReport {
        counts,
        energy_before,
        lbfgs,
    })
}
