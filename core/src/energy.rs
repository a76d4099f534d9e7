//! The CVT energy, its gradient and the residuals, in one pass over the cells.
//!
//! `F(X) = Σ_i ∫_{Ω_i} ρ|x − x_i|²`, `∂F/∂x_i = 2 m_i (x_i − c_i)` (SPEC §1). Every per-cell
//! quantity is stored by site index, and every sum runs in site-index order, so the bits of the
//! result do not depend on the order in which cells were computed (the std adapter computes
//! them on several threads).

use glam::DVec2;

use crate::canonical::MAX_SIDES;
use crate::cell::{Cell, CellBuilder};
use crate::clearance::{block_drift, Drift};
use crate::density::Density;
use crate::domain::Domain;
use crate::error::Error;
use crate::executor::{job_count, runs, Executor, Sequential, MAX_JOBS};
use crate::geometry::{coordinate_ok, Aabb};
use crate::grid::{GridBuffers, SiteGrid};
use crate::quadrature::QuadratureRule;
use crate::workspace::Workspace;

/// Figures of one evaluation (SPEC §5).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Evaluation {
    /// Number of sites.
    pub n: usize,
    /// The CVT energy F.
    pub energy: f64,
    /// Σ m_i (= |Ω| for ρ ≡ 1).
    pub mass: f64,
    /// Area |Ω|.
    pub area: f64,
    /// Scale-free residual ε = √(Σ m_i|x_i − c_i|² / Σ m_i) / √(|Ω|/n).
    pub eps: f64,
    /// ‖∇F‖.
    pub grad_norm: f64,
    /// Lu's ‖∇F‖ / ‖X‖.
    pub grad_rel: f64,
    /// Sites whose cell touches the domain boundary (0 from [`evaluate_moments_on`]).
    pub boundary_sites: usize,
    /// Interior sites (cell off the boundary) whose valence is not 6 (0 from
    /// [`evaluate_moments_on`]).
    pub interior_irregular: usize,
}

impl Evaluation {
    /// R = F / (0.160375·A²/n): the energy relative to the hexagonal limit (for ρ ≡ 1).
    pub fn ratio(&self) -> f64 {
        hexagonal_ratio(self.energy, self.area, self.n)
    }
}

/// Twice the normalised second moment of the regular hexagon, 2G = 5/(18√3) (SPEC §1).
pub const TWO_G: f64 = 0.160_375_360_750_476_4;

/// R = F / (2G·A²/n).
pub fn hexagonal_ratio(energy: f64, area: f64, n: usize) -> f64 {
    energy / (TWO_G * area * area / n as f64)
}

/// Checks that `sites` holds finite, in-range x, y pairs inside `domain`.
///
/// # Errors
/// [`Error::OddCoordinateCount`], [`Error::NoSites`], [`Error::NonFiniteSite`],
/// [`Error::SiteOutsideDomain`].
pub fn validate_sites(domain: &Domain<'_>, sites: &[f64]) -> Result<usize, Error> {
    validate_sites_on(&Sequential, domain, sites)
}

/// [`validate_sites`] with the sites checked in jobs of `executor`; the error is the one of the
/// lowest index, as the sequential check finds it.
fn validate_sites_on<E: Executor>(
    executor: &E,
    domain: &Domain<'_>,
    sites: &[f64],
) -> Result<usize, Error> {
    if sites.len() % 2 != 0 {
        return Err(Error::OddCoordinateCount);
    }
    let n = sites.len() / 2;
    if n == 0 {
        return Err(Error::NoSites);
    }
    // A check costs nanoseconds: only large inputs are worth splitting.
    let jobs = match executor.parallelism() {
        0 | 1 => 1,
        p => (2 * p).min(n / 8192).clamp(1, MAX_JOBS),
    };
    let mut runs: heapless::Vec<(core::ops::Range<usize>, Result<(), Error>), MAX_JOBS> =
        heapless::Vec::new();
    for j in 0..jobs {
        if runs
            .push((n * j / jobs..n * (j + 1) / jobs, Ok(())))
            .is_err()
        {
            unreachable!("jobs ≤ MAX_JOBS");
        }
    }
    executor.for_each(&mut runs, |(range, outcome)| {
        *outcome = check_sites(domain, sites, range.clone());
    });
    for (_, outcome) in &runs {
        outcome.as_ref().map_err(|e| *e)?;
    }
    Ok(n)
}

/// Checks sites `range`, stopping at the first bad one.
fn check_sites(
    domain: &Domain<'_>,
    sites: &[f64],
    range: core::ops::Range<usize>,
) -> Result<(), Error> {
    if let Some((lo, hi)) = domain.box_bounds() {
        // A rectangle: one branch-free pass over the box, within the coordinate contract;
        // only if a site fails does the loop below find the first and say why.
        let bound = DVec2::splat(crate::geometry::MAX_COORDINATE);
        let (lo, hi) = (lo.max(-bound), hi.min(bound));
        let mut inside = true;
        for p in sites[2 * range.start..2 * range.end].chunks_exact(2) {
            inside &= crate::domain::in_box(DVec2::new(p[0], p[1]), lo, hi);
        }
        if inside {
            return Ok(());
        }
    }
    for i in range {
        let (x, y) = (sites[2 * i], sites[2 * i + 1]);
        if !coordinate_ok(x) || !coordinate_ok(y) {
            return Err(Error::NonFiniteSite { index: i });
        }
        if !domain.contains(DVec2::new(x, y)) {
            return Err(Error::SiteOutsideDomain { index: i });
        }
    }
    Ok(())
}

/// Energy, gradient (into `grad`, `2n` values) and residuals of `sites` (x, y pairs).
///
/// Per-cell results (masses, moments, neighbours, boundary flags) stay in `ws` for the layers
/// above.
///
/// # Errors
/// Invalid sites (see [`validate_sites`]), [`Error::DuplicateSites`], a workspace or `grad`
/// too small ([`Error::TooManySites`], [`Error::BufferTooSmall`]), [`Error::CellTooComplex`],
/// [`Error::NeighbourPoolFull`], [`Error::BadDensity`]. On error `sites` is untouched and
/// `grad` and `ws` hold no meaningful values.
///
/// # Examples
/// ```
/// use gersho_core::{evaluate, Domain, QuadratureRule, Uniform, Workspace};
/// let sites = [0.25, 0.25, 0.75, 0.25, 0.25, 0.75, 0.75, 0.75];
/// let (mut f, mut u) = (vec![0.0; Workspace::f64_len(4)], vec![0; Workspace::u32_len(4)]);
/// let mut ws = Workspace::new(&mut f, &mut u);
/// let mut grad = [0.0; 8];
/// let e = evaluate(&Domain::unit(), &Uniform, &QuadratureRule::default(), &sites, &mut ws, &mut grad)?;
/// assert!((e.energy - 1.0 / 24.0).abs() < 1e-15); // four squares of side 1/2: 4 · s⁴/6
/// assert!(e.eps < 1e-15);
/// # Ok::<(), gersho_core::Error>(())
/// ```
pub fn evaluate<D: Density>(
    domain: &Domain<'_>,
    density: &D,
    rule: &QuadratureRule,
    sites: &[f64],
    ws: &mut Workspace<'_>,
    grad: &mut [f64],
) -> Result<Evaluation, Error> {
    evaluate_with(domain, density, rule, sites, ws, grad, |_| {})
}

/// [`evaluate`], calling `visit` with every cell as it is computed (for pictures and meshes).
///
/// # Errors
/// As [`evaluate`].
pub fn evaluate_with<D: Density>(
    domain: &Domain<'_>,
    density: &D,
    rule: &QuadratureRule,
    sites: &[f64],
    ws: &mut Workspace<'_>,
    grad: &mut [f64],
    mut visit: impl FnMut(&Cell<'_>),
) -> Result<Evaluation, Error> {
    evaluate_cells(
        &Sequential,
        domain,
        Scope::whole(domain),
        sites,
        ws,
        grad,
        |cells| cells.build_sequential(density, rule, &mut visit),
    )
}

/// [`evaluate`] with the cells computed as jobs of `executor` (the std adapter's threads).
///
/// The cells are split into contiguous runs of slots, one job each; every cell depends on the
/// sites only, and every sum runs afterwards in site order, so the result has the same bits
/// as [`evaluate`] whatever the executor. Below two jobs of [`MIN_CELLS_PER_JOB`] cells the
/// work is not split, and nothing is handed to the executor.
///
/// # Errors
/// As [`evaluate`] (the same error for the same input).
pub fn evaluate_on<D: Density, E: Executor>(
    executor: &E,
    domain: &Domain<'_>,
    density: &D,
    rule: &QuadratureRule,
    sites: &[f64],
    ws: &mut Workspace<'_>,
    grad: &mut [f64],
) -> Result<Evaluation, Error> {
    let scope = Scope::whole(domain);
    evaluate_scoped(executor, domain, scope, density, rule, sites, ws, grad)
}

/// [`evaluate_on`] without the topology: the energy, gradient, masses and moments (with the
/// same bits), but no neighbour lists, boundary flags or spokes, and no
/// [`Evaluation::boundary_sites`] or [`Evaluation::interior_irregular`] counts (both 0).
/// [`Workspace::has_topology`] is then false.
///
/// Under ρ ≡ 1 the topology is about a fifth of an evaluation (the outline of every cell and
/// the symmetrisation of the neighbour relation), so a line search evaluates its trial points
/// this way ([`crate::objective::Objective::evaluate_trial`]).
///
/// # Errors
/// As [`evaluate`].
pub fn evaluate_moments_on<D: Density, E: Executor>(
    executor: &E,
    domain: &Domain<'_>,
    density: &D,
    rule: &QuadratureRule,
    sites: &[f64],
    ws: &mut Workspace<'_>,
    grad: &mut [f64],
) -> Result<Evaluation, Error> {
    let scope = Scope {
        topology: false,
        ..Scope::whole(domain)
    };
    evaluate_scoped(executor, domain, scope, density, rule, sites, ws, grad)
}

/// [`evaluate_on`] and [`evaluate_moments_on`]: the cells of `scope` as jobs of `executor`.
#[allow(clippy::too_many_arguments)]
fn evaluate_scoped<D: Density, E: Executor>(
    executor: &E,
    domain: &Domain<'_>,
    scope: Scope,
    density: &D,
    rule: &QuadratureRule,
    sites: &[f64],
    ws: &mut Workspace<'_>,
    grad: &mut [f64],
) -> Result<Evaluation, Error> {
    // Each job handed over costs a thread wake-up: below two runs of cells the passes after
    // them cost less than that, too.
    if cell_jobs(executor, sites.len() / 2) <= 1 {
        return evaluate_cells(&Sequential, domain, scope, sites, ws, grad, |cells| {
            cells.build_sequential(density, rule, &mut |_| {})
        });
    }
    evaluate_cells(executor, domain, scope, sites, ws, grad, |cells| {
        cells.build_parallel(executor, density, rule)
    })
}

/// [`evaluate`] of sites that all lie in `grid_box`, a part of the domain: the spatial grid
/// covers that box only, so a few hundred sites of a region (the `region` module) are indexed
/// as finely as if they filled the domain, and its buckets are sized to `site_area` per site
/// (the whole problem's `|Ω|/n`) where the sites fill only part of the box (a band along
/// ∂Ω). The cells are those of these sites alone, and only the first `cells_for` sites get
/// one: the others only shape them (a region's context, whose own cells reach out to the
/// box and cost rings of buckets each). Their moments are zero and their lists empty, and
/// an edge to one of them is kept on the word of the cell that has it (there is no other
/// side to agree).
#[allow(clippy::too_many_arguments)]
pub(crate) fn evaluate_in_box<D: Density, E: Executor>(
    executor: &E,
    domain: &Domain<'_>,
    grid_box: Aabb,
    site_area: f64,
    cells_for: usize,
    density: &D,
    rule: &QuadratureRule,
    sites: &[f64],
    ws: &mut Workspace<'_>,
    grad: &mut [f64],
) -> Result<Evaluation, Error> {
    let scope = Scope {
        grid_box,
        site_area: Some(site_area),
        cells_for,
        topology: true,
        hinted: false,
    };
    evaluate_cells(executor, domain, scope, sites, ws, grad, |cells| {
        cells.build_parallel(executor, density, rule)
    })
}

/// What one evaluation covers: the box its grid spans, the area per site it sizes buckets to
/// (`None`: the box's own), and the sites that get a cell (`..cells_for`).
#[derive(Clone, Copy)]
struct Scope {
    grid_box: Aabb,
    site_area: Option<f64>,
    cells_for: usize,
    /// Whether the cells' neighbour lists, boundary flags and spokes are computed too.
    topology: bool,
    /// Whether the cells are built from the neighbours of the workspace's previous
    /// evaluation where they make the cell, and leave theirs for the next
    /// ([`CellBuilder::build_hinted`]; every cell is the same either way).
    hinted: bool,
}

impl Scope {
    /// Every site's cell, on a grid over the domain's box.
    fn whole(domain: &Domain<'_>) -> Self {
        Scope {
            grid_box: domain.bounding_box(),
            site_area: None,
            cells_for: usize::MAX,
            topology: true,
            hinted: true,
        }
    }
}

/// Fewest cells worth a job of their own: a job costs a thread wake-up (microseconds), a cell
/// about a microsecond.
pub const MIN_CELLS_PER_JOB: usize = 512;

/// The per-slot outputs of the cell loop, over the workspace's arrays.
struct CellOutputs<'g, 'a, 'd> {
    domain: Domain<'d>,
    grid: &'g SiteGrid<'g>,
    n: usize,
    /// All `n` slots as one run (its offsets into the whole pool).
    all: CellRun<'a>,
    /// Cells built from their hints, and of those, cells certified by their clearance bound,
    /// once built.
    hinted: usize,
    cleared: usize,
}

/// The cells of the slots `start..start + mass.len()`, with a region of the neighbour pool of
/// their own: one job.
struct CellRun<'a> {
    start: usize,
    mass: &'a mut [f64],
    first: &'a mut [f64],
    energy: &'a mut [f64],
    spoke: &'a mut [f64],
    flags: &'a mut [u32],
    /// Offsets into `pool` (local to the run).
    nbr_start: &'a mut [u32],
    pool: &'a mut [u32],
    /// Entries of `pool` used, or the first error.
    outcome: Result<usize, Error>,
    /// Only sites of lower index get a cell (the others are geometry: no moments, no list).
    cells_for: usize,
    /// Whether neighbour lists, boundary flags and spokes are recorded (else: empty, 0).
    topology: bool,
    /// The previous evaluation's hints, if any (read by every run).
    hints_in: Option<HintsIn<'a>>,
    /// This evaluation's hints, if they are kept.
    hints_out: Option<HintsOut<'a>>,
    /// This evaluation's displacements since the snapshot ([`crate::clearance`]).
    drift: Drift<'a>,
    /// Cells built from their hints, and of those, cells certified by their clearance bound.
    hinted: usize,
    cleared: usize,
}

/// The hints of the previous evaluation, as [`crate::workspace::Layout::hints`] keeps them,
/// and the maps between its slots and this one's.
#[derive(Clone, Copy)]
struct HintsIn<'a> {
    labels: &'a [u32],
    counts: &'a [u32],
    /// The clearance bound of each previous slot's cell ([`crate::clearance`]).
    clearances: &'a [f64],
    /// The previous slot of each slot, and the slot of each previous slot.
    prev_of: &'a [u32],
    slot_of_prev: &'a [u32],
}

impl HintsIn<'_> {
    /// The neighbours of the site in `slot` at the previous evaluation, as slots of this one,
    /// into `out`; returns how many, and the cell's clearance bound.
    #[inline(always)]
    fn get(&self, slot: usize, out: &mut [u32; MAX_SIDES]) -> (usize, f64) {
        let prev = self.prev_of[slot] as usize;
        let m = (self.counts[prev] as usize).min(MAX_SIDES);
        let labels = &self.labels[MAX_SIDES * prev..MAX_SIDES * prev + m];
        for (o, &l) in out.iter_mut().zip(labels) {
            *o = self.slot_of_prev[l as usize];
        }
        (m, self.clearances[prev])
    }
}

/// This evaluation's hints, per slot of a run: [`MAX_SIDES`] labels, their count and the
/// cell's clearance bound.
struct HintsOut<'a> {
    labels: &'a mut [u32],
    counts: &'a mut [u32],
    clearances: &'a mut [f64],
}

impl HintsOut<'_> {
    /// The first `len` slots' hints, and the rest.
    fn split(self, len: usize) -> (Self, Self) {
        let (l, rest_l) = self.labels.split_at_mut(MAX_SIDES * len);
        let (c, rest_c) = self.counts.split_at_mut(len);
        let (b, rest_b) = self.clearances.split_at_mut(len);
        (
            HintsOut {
                labels: l,
                counts: c,
                clearances: b,
            },
            HintsOut {
                labels: rest_l,
                counts: rest_c,
                clearances: rest_b,
            },
        )
    }
}

impl CellRun<'_> {
    /// Computes the run's cells in slot order, stopping at the first error.
    fn build<D: Density>(
        &mut self,
        builder: &mut CellBuilder<'_, '_>,
        density: &D,
        rule: &QuadratureRule,
        visit: &mut impl FnMut(&Cell<'_>),
    ) {
        let mut used = 0usize;
        for k in 0..self.mass.len() {
            if builder.site_of_slot(self.start + k) >= self.cells_for {
                self.mass[k] = 0.0;
                self.first[2 * k] = 0.0;
                self.first[2 * k + 1] = 0.0;
                self.energy[k] = 0.0;
                self.flags[k] = 0;
                self.nbr_start[k] = used as u32;
                self.spoke[k] = 0.0;
                if let Some(out) = &mut self.hints_out {
                    out.counts[k] = 0;
                    out.clearances[k] = f64::NEG_INFINITY;
                }
                continue;
            }
            let slot = self.start + k;
            let mut hint = [0u32; MAX_SIDES];
            let (hinted, bound) = match &self.hints_in {
                Some(h) => h.get(slot, &mut hint),
                None => (0, f64::NEG_INFINITY),
            };
            let built = if hinted > 0 {
                let cell = builder.build_hinted(slot, &hint[..hinted], bound, density, rule);
                self.hinted += usize::from(matches!(&cell, Ok(c) if c.from_hint));
                cell
            } else {
                builder.build(slot, density, rule)
            };
            let cell = match built {
                Ok(cell) => cell,
                Err(e) => {
                    self.outcome = Err(e);
                    return;
                }
            };
            let m = cell.moments;
            self.mass[k] = m.mass;
            self.first[2 * k] = m.first.x;
            self.first[2 * k + 1] = m.first.y;
            self.energy[k] = m.second;
            self.flags[k] = cell.touches_boundary as u32;
            self.nbr_start[k] = used as u32;
            if self.topology {
                match record_neighbours(&cell, self.pool, used) {
                    Ok(end) => used = end,
                    Err(e) => {
                        self.outcome = Err(e);
                        return;
                    }
                }
            }
            self.spoke[k] = cell.mean_spoke;
            visit(&cell);
            if let Some(out) = &mut self.hints_out {
                // All eight slots (a fixed copy, not a `memcpy` call); the count says how many
                // are the hint.
                out.labels[MAX_SIDES * k..MAX_SIDES * (k + 1)]
                    .copy_from_slice(builder.hint_slots());
                out.counts[k] = builder.hint().len() as u32;
                let (bound, cleared) = builder.clearance();
                out.clearances[k] = bound;
                self.cleared += usize::from(cleared);
            }
        }
        self.outcome = Ok(used);
    }
}

impl CellOutputs<'_, '_, '_> {
    /// Splits the slots into `jobs` contiguous runs; run `j` gets the part of the pool in
    /// proportion to its cells (the last also the slack).
    fn split(&mut self, jobs: usize) -> heapless::Vec<CellRun<'_>, MAX_JOBS> {
        let n = self.n;
        let per_site = self.all.pool.len() / n.max(1);
        let mut runs = heapless::Vec::new();
        let (mut mass, mut first, mut energy) = (
            &mut *self.all.mass,
            &mut *self.all.first,
            &mut *self.all.energy,
        );
        let (mut spoke, mut flags, mut nbr_start) = (
            &mut *self.all.spoke,
            &mut *self.all.flags,
            &mut self.all.nbr_start[..n],
        );
        let mut pool = &mut *self.all.pool;
        let mut hints_out = self.all.hints_out.as_mut().map(|out| HintsOut {
            labels: &mut *out.labels,
            counts: &mut *out.counts,
            clearances: &mut *out.clearances,
        });
        let (cells_for, topology, hints_in, drift) = (
            self.all.cells_for,
            self.all.topology,
            self.all.hints_in,
            self.all.drift,
        );
        let mut start = 0;
        for j in 0..jobs {
            let end = n * (j + 1) / jobs;
            let len = end - start;
            let pool_len = if j + 1 == jobs {
                pool.len()
            } else {
                per_site * len
            };
            let (m, rest_m) = core::mem::take(&mut mass).split_at_mut(len);
            let (f, rest_f) = core::mem::take(&mut first).split_at_mut(2 * len);
            let (e, rest_e) = core::mem::take(&mut energy).split_at_mut(len);
            let (s, rest_s) = core::mem::take(&mut spoke).split_at_mut(len);
            let (fl, rest_fl) = core::mem::take(&mut flags).split_at_mut(len);
            let (ns, rest_ns) = core::mem::take(&mut nbr_start).split_at_mut(len);
            let (p, rest_p) = core::mem::take(&mut pool).split_at_mut(pool_len);
            (mass, first, energy, spoke, flags, nbr_start, pool) =
                (rest_m, rest_f, rest_e, rest_s, rest_fl, rest_ns, rest_p);
            let run_hints = hints_out.take().map(|out| {
                let (run, rest) = out.split(len);
                hints_out = Some(rest);
                run
            });
            let run = CellRun {
                start,
                mass: m,
                first: f,
                energy: e,
                spoke: s,
                flags: fl,
                nbr_start: ns,
                pool: p,
                outcome: Ok(0),
                cells_for,
                topology,
                hints_in,
                hints_out: run_hints,
                drift,
                hinted: 0,
                cleared: 0,
            };
            if runs.push(run).is_err() {
                unreachable!("jobs ≤ MAX_JOBS");
            }
            start = end;
        }
        runs
    }

    /// All cells in one run on this thread, visiting each; returns the pool entries used.
    fn build_sequential<D: Density>(
        &mut self,
        density: &D,
        rule: &QuadratureRule,
        visit: &mut impl FnMut(&Cell<'_>),
    ) -> Result<usize, Error> {
        let mut builder = CellBuilder::new(self.domain, self.grid)
            .with_topology(self.all.topology)
            .with_drift(self.all.drift);
        let mut runs = self.split(1);
        runs[0].build(&mut builder, density, rule, visit);
        let (outcome, hinted, cleared) = (runs[0].outcome, runs[0].hinted, runs[0].cleared);
        drop(runs);
        (self.hinted, self.cleared) = (hinted, cleared);
        outcome
    }

    /// The cells as jobs of `executor`; the neighbour lists are then moved together in slot
    /// order, so the pool ends as [`CellOutputs::build_sequential`] leaves it.
    fn build_parallel<D: Density, E: Executor>(
        &mut self,
        executor: &E,
        density: &D,
        rule: &QuadratureRule,
    ) -> Result<usize, Error> {
        let jobs = cell_jobs(executor, self.n);
        if jobs <= 1 {
            return self.build_sequential(density, rule, &mut |_| {});
        }
        let (domain, grid, topology, drift) =
            (self.domain, self.grid, self.all.topology, self.all.drift);
        // (first slot, pool offset, entries used) of each run, once the runs are dropped.
        let mut extents: heapless::Vec<(usize, usize, usize), MAX_JOBS> = heapless::Vec::new();
        let (mut hinted, mut cleared) = (0, 0);
        {
            let mut runs = self.split(jobs);
            executor.for_each(&mut runs, |run| {
                let mut builder = CellBuilder::new(domain, grid)
                    .with_topology(topology)
                    .with_drift(drift);
                run.build(&mut builder, density, rule, &mut |_| {});
            });
            let mut offset = 0;
            for run in &runs {
                match run.outcome {
                    Ok(used) => {
                        let _ = extents.push((run.start, offset, used));
                        offset += run.pool.len();
                        hinted += run.hinted;
                        cleared += run.cleared;
                    }
                    // A run that filled its share of the pool may fit in the whole of it:
                    // the sequential loop decides (and gives its error, if any).
                    Err(Error::NeighbourPoolFull { .. }) => {
                        drop(runs);
                        return self.build_sequential(density, rule, &mut |_| {});
                    }
                    // The first error in slot order, as the sequential loop would meet it.
                    Err(e) => return Err(e),
                }
            }
        }
        let mut used = 0usize;
        for (j, &(start, offset, len)) in extents.iter().enumerate() {
            let end = extents.get(j + 1).map_or(self.n, |x| x.0);
            self.all.pool.copy_within(offset..offset + len, used);
            for s in &mut self.all.nbr_start[start..end] {
                *s += used as u32;
            }
            used += len;
        }
        (self.hinted, self.cleared) = (hinted, cleared);
        Ok(used)
    }
}

/// Jobs to split `n` cells into: a few per thread, none smaller than [`MIN_CELLS_PER_JOB`].
fn cell_jobs<E: Executor>(executor: &E, n: usize) -> usize {
    job_count(executor, n, MIN_CELLS_PER_JOB, 32)
}

/// Validates, builds the grid, runs `build_cells` over the workspace's per-slot arrays, then
/// makes the neighbour relation symmetric (marking on `executor`), moves the results to site
/// order and sums them (in site order).
fn evaluate_cells<E: Executor>(
    executor: &E,
    domain: &Domain<'_>,
    scope: Scope,
    sites: &[f64],
    ws: &mut Workspace<'_>,
    grad: &mut [f64],
    build_cells: impl FnOnce(&mut CellOutputs<'_, '_, '_>) -> Result<usize, Error>,
) -> Result<Evaluation, Error> {
    let n = validate_sites_on(executor, domain, sites)?;
    if n > ws.capacity() || n > crate::clip::MAX_SITE_LABEL as usize {
        return Err(Error::TooManySites {
            n,
            capacity: ws.capacity(),
        });
    }
    if grad.len() < 2 * n {
        return Err(Error::BufferTooSmall {
            needed: 2 * n,
            got: grad.len(),
        });
    }
    (ws.n, ws.topology) = (0, false);
    let (ws_capacity, hint_set, hint_n) = (ws.capacity(), ws.hint_set, ws.hint_n);
    let layout = ws.layout();
    let (f, u) = (&mut *ws.f, &mut *ws.u);
    let (positions, rest) = f[layout.positions().0..].split_at_mut(layout.positions().1);
    let (mass, rest) = rest.split_at_mut(layout.mass().1 - layout.mass().0);
    let (first, rest) = rest.split_at_mut(layout.first().1 - layout.first().0);
    let (cell_energy, rest) = rest.split_at_mut(layout.energy().1 - layout.energy().0);
    let (spoke, rest) = rest.split_at_mut(layout.spoke().1 - layout.spoke().0);
    let (snapshot, rest) = rest.split_at_mut(layout.snapshot().1 - layout.snapshot().0);
    let (clearances0, rest) = rest.split_at_mut(layout.clearances(0).1 - layout.clearances(0).0);
    let (clearances1, drift_buf) =
        rest.split_at_mut(layout.clearances(1).1 - layout.clearances(1).0);
    let (buckets, rest) = u.split_at_mut(layout.buckets().1);
    let (order, rest) = rest.split_at_mut(layout.order().1 - layout.order().0);
    let (slot_of_site, rest) = rest.split_at_mut(layout.slot_of_site().1 - layout.slot_of_site().0);
    let (flags, rest) = rest.split_at_mut(layout.flags().1 - layout.flags().0);
    let (nbr_start, rest) =
        rest.split_at_mut(layout.neighbour_start().1 - layout.neighbour_start().0);
    let (pool, rest) = rest.split_at_mut(layout.neighbour_pool().1 - layout.neighbour_pool().0);
    let (set0, rest) = rest.split_at_mut(layout.hints(0).1 - layout.hints(0).0);
    let (set1, maps) = rest.split_at_mut(layout.hints(1).1 - layout.hints(1).0);
    let cap = ws_capacity;
    // Hints are read from the set the last hinted evaluation wrote, and written to the other.
    let (read_set, write_set) = if hint_set == 0 {
        (&*set0, set1)
    } else {
        (&*set1, set0)
    };
    let (read_clearances, write_clearances) = if hint_set == 0 {
        (&*clearances0, clearances1)
    } else {
        (&*clearances1, clearances0)
    };
    let hinted = scope.hinted && matches!(domain, Domain::Convex(_));

    let (used, hinted_cells, cleared_cells);
    {
        let buffers = GridBuffers {
            bucket_start: buckets,
            order: &mut *order,
            positions: &mut *positions,
            bucket_of: &mut slot_of_site[..n],
        };
        let grid = SiteGrid::build(
            executor,
            scope.grid_box,
            scope.site_area,
            domain.period(),
            sites,
            buffers,
        );
        let hints_in = if hinted && hint_n == n && grid.tree.is_none() {
            let (prev_of, slot_of_prev) = maps.split_at_mut(cap);
            let prev_slot_of_site = &read_set[(MAX_SIDES + 1) * cap..][..n];
            for slot in 0..n {
                let prev = prev_slot_of_site[grid.site_of_slot(slot)];
                prev_of[slot] = prev;
                slot_of_prev[prev as usize] = slot as u32;
            }
            Some(HintsIn {
                labels: &read_set[..MAX_SIDES * cap],
                counts: &read_set[MAX_SIDES * cap..(MAX_SIDES + 1) * cap],
                clearances: &read_clearances[..cap],
                prev_of: &prev_of[..n],
                slot_of_prev: &slot_of_prev[..n],
            })
        } else {
            None
        };
        // The snapshot belongs to the hints read (both are written by the same evaluation).
        let drift = match hints_in {
            Some(_) => {
                let (scratch, out) = drift_buf.split_at_mut(drift_buf.len() / 2);
                block_drift(
                    &grid,
                    &sites[..2 * n],
                    &snapshot[..2 * n],
                    &slot_of_site[..n],
                    scratch,
                    out,
                );
                let b = scope.grid_box;
                Drift::new(
                    out,
                    b.min.abs().max(b.max.abs()).max_element() + domain.extent(),
                )
            }
            None => Drift::NONE,
        };
        let (out_labels, out_rest) = write_set.split_at_mut(MAX_SIDES * cap);
        let hints_out = hinted.then(|| HintsOut {
            labels: &mut out_labels[..MAX_SIDES * n],
            counts: &mut out_rest[..n],
            clearances: &mut write_clearances[..n],
        });
        // Per-cell results are stored by slot (the order cells are computed in), so the stores
        // are sequential; they are moved to site order below. Scattering them by site index
        // here cost a cache miss per array per cell at 1e5 sites, stalling the cell loop.
        let mut outputs = CellOutputs {
            domain: *domain,
            grid: &grid,
            n,
            all: CellRun {
                start: 0,
                mass: &mut mass[..n],
                first: &mut first[..2 * n],
                energy: &mut cell_energy[..n],
                spoke: &mut spoke[..n],
                flags: &mut flags[..n],
                nbr_start: &mut nbr_start[..n],
                pool: &mut *pool,
                outcome: Ok(0),
                cells_for: scope.cells_for,
                topology: scope.topology,
                hints_in,
                hints_out,
                drift,
                hinted: 0,
                cleared: 0,
            },
            hinted: 0,
            cleared: 0,
        };
        used = build_cells(&mut outputs)?;
        (hinted_cells, cleared_cells) = (outputs.hinted, outputs.cleared);
    }
    nbr_start[n] = used as u32;
    // `slot_of_site` is filled only at the end: until then it holds the sites' buckets, then
    // the mutual-edge masks.
    let masks = &mut slot_of_site[..n];
    let geometry_only = |slot: usize| order[slot] as usize >= scope.cells_for;
    if scope.topology {
        mark_mutual_neighbours(executor, nbr_start, pool, masks, &geometry_only);
        symmetrize_neighbours(nbr_start, pool, masks, &geometry_only);
    }
    // Slot order to site order: independent passes (each one tight scatter loop, whose misses
    // overlap), and the sums over what each round has put in site order, run as jobs of the
    // executor, in two rounds because the passes share the scratch. Every sum is the same loop
    // in site order whichever job runs it, so its bits do not depend on the executor.
    let order = &order[..n];
    let (scratch_a, scratch_b) = positions[..2 * n].split_at_mut(n);
    let used = nbr_start[n] as usize;
    let (mut boundary_sites, mut interior_irregular, mut x2) = (0, 0, 0.0);
    let (mut energy, mut total_mass, mut residual, mut g2) = (0.0, 0.0, 0.0, 0.0);
    // Each round's longest jobs first (as measured at 1e5 sites), so that a thread that
    // finishes early evens out the rest with the short ones. Without the topology the lists
    // are empty and the flags zero, so each round's last job (the site counts, the spokes)
    // is not needed.
    let topology_jobs = usize::from(scope.topology);
    let mut first_round = [
        SiteOrderJob::FirstMoments {
            first: &first[..2 * n],
            grad: &mut grad[..2 * n],
        },
        SiteOrderJob::Labels {
            pool: &mut pool[..used],
        },
        SiteOrderJob::Values {
            values: &mut mass[..n],
            scratch: &mut *scratch_a,
        },
        SiteOrderJob::Values {
            values: &mut cell_energy[..n],
            scratch: &mut *scratch_b,
        },
        SiteOrderJob::SumSquaredSites {
            sites: &sites[..2 * n],
            x2: &mut x2,
        },
        SiteOrderJob::CountSites {
            flags: &flags[..n],
            starts: &nbr_start[..n + 1],
            boundary: &mut boundary_sites,
            interior_irregular: &mut interior_irregular,
        },
    ];
    let jobs = first_round.len() - 1 + topology_jobs;
    executor.for_each(&mut first_round[..jobs], |job| job.run(order));
    let mass = &mass[..n];
    let mut second_round = [
        SiteOrderJob::GradientAndResiduals {
            mass,
            first: &mut first[..2 * n],
            grad: &mut grad[..2 * n],
            residual: &mut residual,
            g2: &mut g2,
        },
        SiteOrderJob::FlagsAndSlots {
            flags: &mut flags[..n],
            slot_of_site: &mut slot_of_site[..n],
        },
        SiteOrderJob::CompensatedSum {
            values: &cell_energy[..n],
            sum: &mut energy,
        },
        SiteOrderJob::CompensatedSum {
            values: mass,
            sum: &mut total_mass,
        },
        SiteOrderJob::Values {
            values: &mut spoke[..n],
            scratch: scratch_a,
        },
    ];
    let jobs = second_round.len() - 1 + topology_jobs;
    executor.for_each(&mut second_round[..jobs], |job| job.run(order));
    // (Without the topology the counts were not made: 0.)
    let mut e = Evaluation {
        n,
        energy,
        mass: total_mass,
        area: domain.area(),
        boundary_sites,
        interior_irregular,
        ..Evaluation::default()
    };
    e.eps = if e.mass > 0.0 {
        libm::sqrt(residual / e.mass) / libm::sqrt(e.area / n as f64)
    } else {
        0.0
    };
    e.grad_norm = libm::sqrt(g2);
    e.grad_rel = if x2 > 0.0 {
        e.grad_norm / libm::sqrt(x2)
    } else {
        e.grad_norm
    };
    if hinted {
        write_set[(MAX_SIDES + 1) * cap..][..n].copy_from_slice(&slot_of_site[..n]);
        snapshot[..2 * n].copy_from_slice(&sites[..2 * n]);
        (ws.hint_set, ws.hint_n) = (1 - hint_set, n);
    }
    ws.n = n;
    ws.topology = scope.topology;
    (ws.hinted_cells, ws.cleared_cells) = (hinted_cells, cleared_cells);
    Ok(e)
}

/// One job after the cells: a pass from slot order to site order (`order[slot]` = site), or
/// sums over arrays in site order (or, for the site counts, in slot order, where the neighbour
/// lists are stored: by site, each lookup was a cache miss at 1e6 sites; counts do not depend
/// on the order).
enum SiteOrderJob<'a> {
    /// `values[order[s]] = values[s]` (all at once), through `scratch`.
    Values {
        values: &'a mut [f64],
        scratch: &'a mut [f64],
    },
    /// The first moments scattered into `grad` (site order), the scratch they are moved
    /// through.
    FirstMoments {
        first: &'a [f64],
        grad: &'a mut [f64],
    },
    /// The boundary flags through `slot_of_site` (the mutual-edge masks, no longer needed),
    /// then `slot_of_site` itself.
    FlagsAndSlots {
        flags: &'a mut [u32],
        slot_of_site: &'a mut [u32],
    },
    /// The neighbour lists' entries from slots to sites.
    Labels { pool: &'a mut [u32] },
    /// Sites whose cell touches the boundary, and interior ones whose valence is not 6.
    CountSites {
        flags: &'a [u32],
        starts: &'a [u32],
        boundary: &'a mut usize,
        interior_irregular: &'a mut usize,
    },
    /// Σ |x_i|².
    SumSquaredSites { sites: &'a [f64], x2: &'a mut f64 },
    /// The sum (F, Σ m_i) with Neumaier's compensation: near a minimum the line search
    /// compares energies that differ in their last bits, so the sum must not add √n ulps of
    /// its own rounding.
    CompensatedSum { values: &'a [f64], sum: &'a mut f64 },
    /// The first moments (site order) copied from `grad` back into `first`, `grad` made the
    /// gradient `−2·first`, and the sums Σ m_i|x_i − c_i|² (= Σ |first_i|²/m_i) and ‖∇F‖²:
    /// one pass over both.
    GradientAndResiduals {
        mass: &'a [f64],
        first: &'a mut [f64],
        grad: &'a mut [f64],
        residual: &'a mut f64,
        g2: &'a mut f64,
    },
}

impl SiteOrderJob<'_> {
    fn run(&mut self, order: &[u32]) {
        match self {
            SiteOrderJob::Values { values, scratch } => {
                scratch.copy_from_slice(values);
                for (slot, &i) in order.iter().enumerate() {
                    values[i as usize] = scratch[slot];
                }
            }
            SiteOrderJob::FirstMoments { first, grad } => {
                grad.fill(0.0);
                for (slot, &i) in order.iter().enumerate() {
                    let i = i as usize;
                    grad[2 * i] = first[2 * slot];
                    grad[2 * i + 1] = first[2 * slot + 1];
                }
            }
            SiteOrderJob::FlagsAndSlots {
                flags,
                slot_of_site,
            } => {
                slot_of_site.copy_from_slice(flags);
                for (slot, &i) in order.iter().enumerate() {
                    flags[i as usize] = slot_of_site[slot];
                }
                for (slot, &i) in order.iter().enumerate() {
                    slot_of_site[i as usize] = slot as u32;
                }
            }
            SiteOrderJob::Labels { pool } => {
                for j in pool.iter_mut() {
                    *j = order[*j as usize];
                }
            }
            SiteOrderJob::CountSites {
                flags,
                starts,
                boundary,
                interior_irregular,
            } => {
                // Without branches: a valence of 6 is a coin toss at random sites.
                let (mut on_boundary, mut irregular) = (0, 0);
                for (&f, s) in flags.iter().zip(starts.windows(2)) {
                    on_boundary += usize::from(f != 0);
                    irregular += usize::from(f == 0 && s[1] - s[0] != 6);
                }
                (**boundary, **interior_irregular) = (on_boundary, irregular);
            }
            SiteOrderJob::SumSquaredSites { sites, x2 } => {
                **x2 = sites
                    .chunks_exact(2)
                    .fold(0.0, |x2, p| x2 + (p[0] * p[0] + p[1] * p[1]));
            }
            SiteOrderJob::CompensatedSum { values, sum } => {
                let mut total = CompensatedSum::default();
                for &x in values.iter() {
                    total.add(x);
                }
                **sum = total.value();
            }
            SiteOrderJob::GradientAndResiduals {
                mass,
                first,
                grad,
                residual,
                g2,
            } => {
                let (mut r, mut gg) = (0.0, 0.0);
                let pairs = first.chunks_exact_mut(2).zip(grad.chunks_exact_mut(2));
                for (&m, (f, g)) in mass.iter().zip(pairs) {
                    f.copy_from_slice(g);
                    if m > 0.0 {
                        r += DVec2::new(f[0], f[1]).length_squared() / m;
                    }
                    g[0] *= -2.0;
                    g[1] *= -2.0;
                    gg += g[0] * g[0] + g[1] * g[1];
                }
                (**residual, **g2) = (r, gg);
            }
        }
    }
}

/// Appends the cell's neighbours (as slots) to `pool` from `start`; returns the new end.
fn record_neighbours(cell: &Cell<'_>, pool: &mut [u32], start: usize) -> Result<usize, Error> {
    let nb = cell.neighbour_slots();
    let end = start + nb.len();
    if end > pool.len() {
        return Err(Error::NeighbourPoolFull { site: cell.site });
    }
    pool[start..end].copy_from_slice(nb);
    Ok(end)
}

/// Neumaier's compensated summation (Kahan–Babuška): the sum of `n` terms to within about
/// one ulp, independent of `n`.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct CompensatedSum {
    sum: f64,
    compensation: f64,
}

impl CompensatedSum {
    #[inline]
    pub(crate) fn add(&mut self, x: f64) {
        let t = self.sum + x;
        if libm::fabs(self.sum) >= libm::fabs(x) {
            self.compensation += (self.sum - t) + x;
        } else {
            self.compensation += (x - t) + self.sum;
        }
        self.sum = t;
    }

    pub(crate) fn value(&self) -> f64 {
        self.sum + self.compensation
    }
}

/// A cell's mask of mutual edges whose list is too long for one: decided when compacting.
const LONG_LIST: u32 = u32::MAX;

/// For each slot `s`, bit `k` of `masks[s]` says whether its `k`-th recorded neighbour `t`
/// lists `s` too ([`LONG_LIST`] for lists of more than 31). The lists are only read, so the
/// slots are split into jobs of `executor`; this is the random-access half of
/// [`symmetrize_neighbours`] (each lookup reads a nearby cell's list).
fn mark_mutual_neighbours<E: Executor>(
    executor: &E,
    starts: &[u32],
    pool: &[u32],
    masks: &mut [u32],
    geometry_only: &(impl Fn(usize) -> bool + Sync),
) {
    let mut runs = runs(masks, 1, cell_jobs(executor, masks.len()));
    executor.for_each(&mut runs, |(first, masks)| {
        for (k, mask) in masks.iter_mut().enumerate() {
            let s = *first + k;
            let (a, b) = (starts[s] as usize, starts[s + 1] as usize);
            *mask = if b - a > 31 {
                LONG_LIST
            } else {
                pool[a..b].iter().enumerate().fold(0, |m, (bit, &t)| {
                    let t = t as usize;
                    let mutual = t == s || geometry_only(t) || {
                        let (ta, tb) = (starts[t] as usize, starts[t + 1] as usize);
                        list_contains(pool, ta, tb, s as u32)
                    };
                    m | (u32::from(mutual) << bit)
                })
            };
        }
    });
}

/// Keeps a neighbour `t` of slot `s` only if `s` is a neighbour of `t` too, compacting the
/// lists (by slot, of slots) in place, as [`mark_mutual_neighbours`] marked them.
///
/// Each cell decides its edges on its own, and at slivers a rounding error wide (nearly
/// coincident or co-circular sites) one side can keep an edge that the other snapped away:
/// the relation reported is the one both cells agree on. Lists too long for a mask are checked
/// here, against lists compacted earlier: that gives the same answer as against the original,
/// since `s` was dropped from `t`'s list only if `t` was not in `s`'s. In slot space the lists
/// looked up are those of nearby cells, stored close by; by site index they were a cache miss
/// each at 1e5 sites.
fn symmetrize_neighbours(
    starts: &mut [u32],
    pool: &mut [u32],
    masks: &[u32],
    geometry_only: &impl Fn(usize) -> bool,
) {
    let n = masks.len();
    let mut write = 0u32;
    let mut read = starts[0];
    for s in 0..n {
        let end = starts[s + 1];
        starts[s] = write;
        let mask = masks[s];
        let len = end - read;
        // Nearly every list is kept whole: it moves as one block (if anything before it was
        // dropped), without a test per entry. A list of 32 or more has mask LONG_LIST, which
        // is no full mask.
        if len < 32 && mask == (1 << len) - 1 {
            if write != read {
                pool.copy_within(read as usize..end as usize, write as usize);
            }
            write += len;
            read = end;
            continue;
        }
        for k in read..end {
            let t = pool[k as usize] as usize;
            let mutual = if mask != LONG_LIST {
                mask >> (k - read) & 1 != 0
            } else {
                t == s || geometry_only(t) || {
                    // Slots before `s` are compacted already, later ones not yet: either way
                    // `starts` delimits the list.
                    let (a, b) = (starts[t] as usize, starts[t + 1] as usize);
                    list_contains(pool, a, b, s as u32)
                }
            };
            if mutual {
                pool[write as usize] = t as u32;
                write += 1;
            }
        }
        read = end;
    }
    starts[n] = write;
}

/// True if `pool[a..b]` holds `x`. Lists of up to eight are scanned as a fixed window with
/// the entries past `b` masked off: a scan that stops at the match mispredicted its exit about
/// once per lookup, six times per cell.
#[inline(always)]
fn list_contains(pool: &[u32], a: usize, b: usize, x: u32) -> bool {
    let len = b - a;
    match pool.get(a..a + 8) {
        Some(w) if len <= 8 => {
            // The matches as a bit mask (packed compares), the entries past `b` masked off.
            let hits = w
                .iter()
                .enumerate()
                .fold(0u32, |m, (k, &y)| m | (u32::from(y == x) << k));
            hits & ((1u32 << len) - 1) != 0
        }
        _ => pool[a..b].contains(&x),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::density::Uniform;
    use crate::sampling::uniform_sites;
    use crate::workspace::NEIGHBOURS_PER_SITE;
    use rand_core::SeedableRng;
    use std::vec;
    use std::vec::Vec;

    /// One scoped thread per job.
    struct Scoped;

    impl Executor for Scoped {
        fn parallelism(&self) -> usize {
            4
        }

        fn for_each<T: Send, F: Fn(&mut T) + Sync>(&self, items: &mut [T], f: F) {
            std::thread::scope(|s| {
                for item in items.iter_mut() {
                    let f = &f;
                    s.spawn(move || f(item));
                }
            });
        }
    }

    /// Evaluates with the neighbour pool cut to `limit` entries, on `Scoped` threads or not;
    /// returns the result and the pool (by slot) with its offsets.
    fn with_pool(
        sites: &[f64],
        limit: usize,
        threaded: bool,
    ) -> (Result<Evaluation, Error>, Vec<u32>) {
        let n = sites.len() / 2;
        let (mut f, mut u) = (
            vec![0.0; Workspace::f64_len(n)],
            vec![0; Workspace::u32_len(n)],
        );
        let mut ws = Workspace::new(&mut f, &mut u);
        let mut grad = vec![0.0; 2 * n];
        let rule = QuadratureRule::default();
        let mut lists = Vec::new();
        let r = evaluate_cells(
            &Scoped,
            &Domain::unit(),
            Scope::whole(&Domain::unit()),
            sites,
            &mut ws,
            &mut grad,
            |cells| {
                let pool = core::mem::take(&mut cells.all.pool);
                cells.all.pool = &mut pool[..limit];
                let used = if threaded {
                    cells.build_parallel(&Scoped, &Uniform, &rule)
                } else {
                    cells.build_sequential(&Uniform, &rule, &mut |_| {})
                }?;
                lists.extend_from_slice(&cells.all.nbr_start[..n]);
                lists.extend_from_slice(&cells.all.pool[..used]);
                Ok(used)
            },
        );
        (r, lists)
    }

    /// A job that fills its share of the pool hands over to the sequential loop, which either
    /// fits in the whole pool (same lists as with room to spare) or fails as it would alone.
    #[test]
    fn a_full_pool_share_falls_back_to_the_sequential_loop() {
        let n = 3000;
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let mut sites = vec![0.0; 2 * n];
        uniform_sites(&Domain::unit(), &mut rng, &mut sites);
        let roomy = with_pool(&sites, NEIGHBOURS_PER_SITE * n, true);
        let used = roomy.1.len() - n;
        // Fewer than 6 entries per site: some share overflows, but the whole pool fits.
        assert!(used < 6 * n - 10 && used > 5 * n);
        let tight = used + 3;
        assert!(tight / n < 6);
        let seq = with_pool(&sites, tight, false);
        let par = with_pool(&sites, tight, true);
        assert_eq!(
            seq.0.as_ref().map(|e| e.energy.to_bits()),
            roomy.0.as_ref().map(|e| e.energy.to_bits())
        );
        assert_eq!(par.0, seq.0);
        assert_eq!(par.1, roomy.1);
        // One entry short: the same error either way.
        let seq = with_pool(&sites, used - 1, false);
        let par = with_pool(&sites, used - 1, true);
        assert!(
            matches!(seq.0, Err(Error::NeighbourPoolFull { .. })),
            "{:?}",
            seq.0
        );
        assert_eq!(par.0, seq.0);
    }

    /// A list too long for a mask (the centre of a ring of 40) is checked while compacting:
    /// the relation is still symmetric and complete.
    #[test]
    fn long_neighbour_lists_are_symmetrized_too() {
        let ring = 40;
        let mut sites = vec![0.5, 0.5];
        for k in 0..ring {
            let a = 2.0 * core::f64::consts::PI * k as f64 / ring as f64;
            sites.extend([0.5 + 0.3 * libm::cos(a), 0.5 + 0.3 * libm::sin(a)]);
        }
        let n = sites.len() / 2;
        let (mut f, mut u) = (
            vec![0.0; Workspace::f64_len(n)],
            vec![0; Workspace::u32_len(n)],
        );
        let mut ws = Workspace::new(&mut f, &mut u);
        let mut grad = vec![0.0; 2 * n];
        evaluate(
            &Domain::unit(),
            &Uniform,
            &QuadratureRule::default(),
            &sites,
            &mut ws,
            &mut grad,
        )
        .unwrap();
        assert_eq!(ws.neighbours(0).len(), ring);
        for i in 0..n {
            for &j in ws.neighbours(i) {
                assert!(ws.neighbours(j as usize).contains(&(i as u32)), "{i} → {j}");
            }
        }
        for i in 1..n {
            assert!(ws.neighbours(i).contains(&0));
        }
    }
}
