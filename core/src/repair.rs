//! Defect repair by local random perturbation (Ye 2019's local optimisation driver; SPEC §4).
//!
//! A defect is an interior site (its cell off ∂Ω) whose valence is not 6. The driver takes the
//! defect of lowest priority `f` (distance to a centre: defects are pushed outward, towards
//! the border, where MCM finishes the work in Ye's hybrid), perturbs the *pending* sites around
//! it (within `R_inner` and of priority at least its own) by up to `r_rd = 0.6r` in x and y,
//! re-minimises the region ([`crate::region`]) and keeps the result if the defect front moved
//! outward (the lowest-priority defect is now farther than `f(x_i) + df_toler`, `df_toler =
//! r/6`) or there are fewer defects (and, if asked, the energy rose by at most
//! `max_energy_rise`, relative). Each defect is first tried by Ye's local generation (the
//! pending sites deleted and regrown outward on the lattice of the sites around them).
//! After `m_rd` failed tries the site joins the hard set `P` and is not taken again.
//!
//! Sites within `border_band · r` of ∂Ω are left alone (Ye blends `f` there; the border band is
//! MCM's). On a periodic domain there is no border and no natural centre: the caller gives
//! the centre (the adapter draws it from the seed's stream, so that no point of the torus is
//! favoured across runs), and distances are periodic.
//!
//! A try is judged on its region alone. The region's free and frame cells are cells of the
//! whole diagram and no cell beyond the frame changes ([`crate::region`]), so the defects
//! after a try are those of the region's cells plus the unchanged ones outside, and the
//! energy changes by the region's change. Only a kept try is evaluated in full (its
//! neighbour graph seeds the next region): the cost of a try does not grow with `n`.
//!
//! Every random number comes from the caller's RNG; every buffer from the caller.

use core::ops::ControlFlow;

use glam::DVec2;
use rand_core::Rng;

use crate::density::Density;
use crate::domain::{offset, Domain};
use crate::energy::evaluate_on;
use crate::error::Error;
use crate::executor::{Executor, Sequential};
use crate::lbfgs::LbfgsConfig;
use crate::observer::{Event, Observer};
use crate::quadrature::QuadratureRule;
use crate::region::{select_region, PreparedRegion, RegionBuffers, RegionCounts, RegionRadii};
use crate::sampling::unit_f64;
use crate::workspace::Workspace;

/// Settings of [`repair_defects`], in units of `r` (half the hexagonal spacing of the whole
/// problem, [`RegionRadii::spacing`]).
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RepairConfig {
    /// Free sites within this many `r` of the defect (Ye: 7).
    pub inner: f64,
    /// The evaluated frame out to this many `r` (Ye: 10).
    pub outer: f64,
    /// The minimised region reaches this many `r` beyond the pending disc (and the frame as
    /// far beyond `outer`): the sites there relax with the moved ones but are not moved.
    /// Measured on `ye-fig7` seed 1 (one pass): 0 → 172 defects left, 0.85 → 132, 2 → 122,
    /// 3.5 → 114, at 1.0×, 1.9×, 1.5×, 2.4× the time of 0.
    pub relax: f64,
    /// Largest perturbation of a pending site, per coordinate, in `r` (Ye: 0.6).
    pub perturbation: f64,
    /// Local generation first (Ye's first move: the pending sites regrown outward from the
    /// optimised ones on their lattice), then the perturbations.
    pub generation: bool,
    /// Perturbation tries per defect before it joins the hard set (Ye's `m_rd`).
    pub tries: usize,
    /// How far the defect front must move outward to count, in `r` (Ye: 1/6).
    pub front_tolerance: f64,
    /// Defects within this many `r` of ∂Ω are left to the border (Ye blends over 4r..6r).
    pub border_band: f64,
    /// Largest relative energy rise of an accepted change (∞: Ye's rules, which judge defects
    /// only; 0: the energy must not rise).
    pub max_energy_rise: f64,
    /// Most defects taken (each one or more tries).
    pub max_steps: usize,
    /// The region minimisation of every try (its ε is in the whole problem's units).
    pub local: LbfgsConfig,
}

impl RepairConfig {
    /// Ye's settings: generation, then 4 perturbations per defect, acceptance by defects
    /// alone, region minimisations to ε ≤ 1e-6.
    pub fn new() -> Self {
        let mut local = LbfgsConfig::new();
        local.tol_eps = 1e-6;
        local.max_iterations = 2000;
        RepairConfig {
            inner: 7.0,
            outer: 10.0,
            relax: 2.0,
            perturbation: 0.6,
            generation: true,
            tries: 4,
            front_tolerance: 1.0 / 6.0,
            border_band: 6.0,
            max_energy_rise: f64::INFINITY,
            max_steps: usize::MAX,
            local,
        }
    }

    fn check(&self) -> Result<(), Error> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let non_neg = |v: f64| v.is_finite() && v >= 0.0;
        if !(pos(self.inner) && pos(self.outer) && self.inner <= self.outer && non_neg(self.relax))
        {
            return Err(Error::InvalidParameter {
                name: "repair radii",
            });
        }
        if !(non_neg(self.perturbation)
            && non_neg(self.front_tolerance)
            && non_neg(self.border_band)
            && self.max_energy_rise >= 0.0)
        {
            return Err(Error::InvalidParameter {
                name: "repair tolerances",
            });
        }
        if self.tries == 0 && !self.generation {
            return Err(Error::InvalidParameter {
                name: "repair tries",
            });
        }
        Ok(())
    }
}

impl Default for RepairConfig {
    fn default() -> Self {
        Self::new()
    }
}

/// What [`repair_defects`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RepairReport {
    /// Defects taken.
    pub steps: usize,
    /// Tries made (region minimisations).
    pub tries: usize,
    /// Tries kept.
    pub accepted: usize,
    /// Sites in the hard set at the end.
    pub hard: usize,
    /// Interior defects outside the border band at the start and at the end.
    pub defects_before: usize,
    /// See `defects_before`.
    pub defects_after: usize,
    /// Energy at the start and at the end.
    pub energy_before: f64,
    /// See `energy_before`.
    pub energy_after: f64,
    /// True if the observer stopped the run.
    pub interrupted: bool,
    /// Levels whose repair the caller undid ([`crate::hybrid_cvt::hybrid_levels_on`]: the
    /// level minimised again after it had a higher energy than before it); the figures above
    /// are still the repairs' own.
    pub undone: usize,
}

impl RepairReport {
    /// Adds a later run on the same sites (another pass): counts add up, the start is this
    /// one's and the end the later one's.
    pub fn then(&mut self, later: &RepairReport) {
        self.steps += later.steps;
        self.tries += later.tries;
        self.accepted += later.accepted;
        self.hard = later.hard;
        self.defects_after = later.defects_after;
        self.energy_after = later.energy_after;
        self.interrupted |= later.interrupted;
        self.undone += later.undone;
    }
}

/// Caller storage for [`repair_defects`] on `n` sites, regions of up to `capacity` sites.
pub struct RepairBuffers<'a> {
    /// Two workspaces of `n` sites ([`Workspace::f64_len`], [`Workspace::u32_len`]): the
    /// current configuration's and a kept try's.
    pub workspaces: [(&'a mut [f64], &'a mut [u32]); 2],
    /// `2n` values: the gradient of the full evaluations.
    pub grad: &'a mut [f64],
    /// `2n` values: a try's sites.
    pub trial: &'a mut [f64],
    /// `n` values: per-site flags (the hard set `P`, the defects, the current region).
    pub flags: &'a mut [u32],
    /// The region minimisation's storage (its `marks` of length `n`).
    pub region: RegionBuffers<'a>,
}

impl RepairBuffers<'_> {
    /// The same storage, borrowed again (to pass it to one call and keep it for the next).
    pub fn reborrow(&mut self) -> RepairBuffers<'_> {
        let [(fa, ua), (fb, ub)] = &mut self.workspaces;
        RepairBuffers {
            workspaces: [(&mut **fa, &mut **ua), (&mut **fb, &mut **ub)],
            grad: &mut *self.grad,
            trial: &mut *self.trial,
            flags: &mut *self.flags,
            region: self.region.reborrow(),
        }
    }
}

/// `flags` bit: the site is in the hard set `P`.
const HARD: u32 = 1;
/// `flags` bit: the site is a defect of the current configuration (interior, valence ≠ 6,
/// outside the border band).
const DEFECT: u32 = 2;
/// `flags` bit: the site's cell is evaluated in the current step's region (free or frame).
const MEMBER: u32 = 4;

/// The figures of one configuration that the acceptance rule reads.
#[derive(Clone, Copy, Debug, Default)]
struct Defects {
    /// Defects outside the hard set.
    count: usize,
    /// The lowest-priority one (`None` if there is none), with its priority.
    front: Option<(usize, f64)>,
}

impl Defects {
    fn add(&mut self, i: usize, f: f64) {
        self.count += 1;
        if self.front.is_none_or(|(_, g)| f < g) {
            self.front = Some((i, f));
        }
    }
}

/// Priority and border band of one problem.
struct Priorities<'d> {
    domain: Domain<'d>,
    centre: DVec2,
    band: f64,
}

impl Priorities<'_> {
    fn priority(&self, p: DVec2) -> f64 {
        offset(self.domain.period(), self.centre, p).length()
    }

    fn in_band(&self, p: DVec2) -> bool {
        match self.domain.nearest_boundary_point(p) {
            Some(q) => (q - p).length() < self.band,
            None => false,
        }
    }

    /// A cell off ∂Ω whose valence is not 6, outside the border band.
    fn is_defect(&self, p: DVec2, touches_boundary: bool, valence: usize) -> bool {
        !touches_boundary && valence != 6 && !self.in_band(p)
    }

    /// Marks the defects of the evaluated configuration in `flags` and returns those outside
    /// the hard set.
    fn mark_defects(&self, sites: &[f64], ws: &Workspace<'_>, flags: &mut [u32]) -> Defects {
        for (i, flag) in flags.iter_mut().enumerate().take(ws.len()) {
            let defect =
                self.is_defect(at(sites, i), ws.touches_boundary(i), ws.neighbours(i).len());
            *flag = (*flag & !DEFECT) | if defect { DEFECT } else { 0 };
        }
        self.count(sites, flags, 0)
    }

    /// The defects marked in `flags` outside the hard set and without any of the `skip` bits.
    fn count(&self, sites: &[f64], flags: &[u32], skip: u32) -> Defects {
        let mut defects = Defects::default();
        for (i, &flag) in flags.iter().enumerate() {
            if flag & DEFECT != 0 && flag & (HARD | skip) == 0 {
                defects.add(i, self.priority(at(sites, i)));
            }
        }
        defects
    }
}

fn at(sites: &[f64], j: usize) -> DVec2 {
    DVec2::new(sites[2 * j], sites[2 * j + 1])
}

/// Repairs the defects of `sites` (a local minimiser, overwritten) one by one, lowest priority
/// first: `centre` is the point priorities are measured from (the domain's centre for Ye's
/// square).
///
/// # Errors
/// [`Error::InvalidParameter`] for bad settings, short buffers ([`Error::BufferTooSmall`],
/// [`Error::TooManySites`]), or an evaluation error of the start. A try that fails to
/// evaluate is a failed try, not an error.
#[allow(clippy::too_many_arguments)]
pub fn repair_defects<D: Density + Copy, R: Rng + ?Sized, B: Observer>(
    domain: &Domain<'_>,
    density: D,
    rule: &QuadratureRule,
    config: &RepairConfig,
    centre: DVec2,
    rng: &mut R,
    buffers: RepairBuffers<'_>,
    sites: &mut [f64],
    observer: &mut B,
) -> Result<RepairReport, Error> {
    repair_defects_on(
        &Sequential,
        domain,
        density,
        rule,
        config,
        centre,
        rng,
        buffers,
        sites,
        observer,
    )
}

/// [`repair_defects`] with the full evaluations (the start's and every kept try's) computed
/// as jobs of `executor` (same bits, see [`crate::executor`]).
///
/// # Errors
/// As [`repair_defects`].
#[allow(clippy::too_many_arguments)]
pub fn repair_defects_on<D: Density + Copy, E: Executor, R: Rng + ?Sized, B: Observer>(
    executor: &E,
    domain: &Domain<'_>,
    density: D,
    rule: &QuadratureRule,
    config: &RepairConfig,
    centre: DVec2,
    rng: &mut R,
    buffers: RepairBuffers<'_>,
    sites: &mut [f64],
    observer: &mut B,
) -> Result<RepairReport, Error> {
    config.check()?;
    let n = sites.len() / 2;
    let RepairBuffers {
        workspaces: [(fa, ua), (fb, ub)],
        grad,
        trial,
        flags,
        region,
    } = buffers;
    if grad.len() < 2 * n || trial.len() < 2 * n || flags.len() < n {
        return Err(Error::BufferTooSmall {
            needed: 2 * n,
            got: grad.len().min(trial.len()).min(2 * flags.len()),
        });
    }
    let (grad, trial, flags) = (&mut grad[..2 * n], &mut trial[..2 * n], &mut flags[..n]);
    flags.fill(0);
    let spacing = RegionRadii::spacing(domain.area(), n);
    let r = 0.5 * spacing;
    let radii = RegionRadii {
        inner: config.inner * r,
        outer: config.outer * r,
        context: config.outer * r + 3.0 * spacing,
    };
    // The minimised region reaches `relax` beyond the pending disc on every side.
    let relax = config.relax * r;
    let selection = RegionRadii {
        inner: radii.inner + relax,
        outer: radii.outer + relax,
        context: radii.context + relax,
    };
    let pri = Priorities {
        domain: *domain,
        centre,
        band: config.border_band * r,
    };
    let mut current = Workspace::new(fa, ua);
    let mut attempt = Workspace::new(fb, ub);
    let mut energy =
        evaluate_on(executor, domain, &density, rule, sites, &mut current, grad)?.energy;
    let mut defects = pri.mark_defects(sites, &current, flags);
    let mut report = RepairReport {
        defects_before: defects.count,
        energy_before: energy,
        ..RepairReport::default()
    };
    let RegionBuffers {
        marks,
        index,
        workspace_f64,
        workspace_u32,
        scratch,
    } = region;
    trial.copy_from_slice(sites);
    'steps: while let Some((i, fi)) = defects.front {
        if report.steps == config.max_steps {
            break;
        }
        report.steps += 1;
        let mut kept = false;
        // The region around the defect, selected once for all its tries: every site a try
        // moves is one of its free sites.
        if let Ok(counts) = select_region(domain, sites, &current, i, selection, marks, index) {
            let region = &index[..counts.len];
            for &j in &region[..counts.evaluated] {
                flags[j as usize] |= MEMBER;
            }
            let outside = pri.count(sites, flags, MEMBER);
            let energy_before = PreparedRegion::new(
                domain,
                density,
                rule,
                sites,
                index,
                counts,
                config.local.memory,
                &mut *workspace_f64,
                &mut *workspace_u32,
                &mut *scratch,
            )
            .and_then(|mut prepared| prepared.energy());
            let generation = usize::from(config.generation);
            // A region that cannot be evaluated as it stands gets no tries.
            let tries = if energy_before.is_ok() {
                generation + config.tries
            } else {
                0
            };
            let region_before = energy_before.unwrap_or(f64::NAN);
            for t in 0..tries {
                let pending = Pending {
                    pri: &pri,
                    sites,
                    region,
                    free: counts.free,
                    fi,
                    inner: radii.inner,
                };
                if t < generation {
                    if !regrow_pending(&pending, &current, rng, trial) {
                        // A regrowth that placed nothing may still have jittered the
                        // pending sites: undo it, or a later kept try carries them along.
                        copy_free(region, counts.free, sites, trial);
                        continue;
                    }
                } else {
                    perturb_pending(&pending, config.perturbation * r, rng, trial);
                }
                report.tries += 1;
                let judged = judge_try(
                    domain,
                    density,
                    rule,
                    &config.local,
                    &pri,
                    trial,
                    index,
                    counts,
                    flags,
                    outside,
                    TryStorage {
                        workspace_f64: &mut *workspace_f64,
                        workspace_u32: &mut *workspace_u32,
                        scratch: &mut *scratch,
                    },
                );
                let accepted = judged.is_ok_and(|(after, region_after)| {
                    let outward = after
                        .front
                        .is_none_or(|(_, f)| f > fi + config.front_tolerance * r);
                    let fewer = after.count < defects.count;
                    let e = energy + (region_after - region_before);
                    (outward || fewer) && e <= energy * (1.0 + config.max_energy_rise)
                });
                let evaluated = accepted
                    .then(|| {
                        evaluate_on(executor, domain, &density, rule, trial, &mut attempt, grad)
                    })
                    .and_then(Result::ok);
                if let Some(e) = evaluated {
                    copy_free(region, counts.free, trial, sites);
                    core::mem::swap(&mut current, &mut attempt);
                    energy = e.energy;
                    report.accepted += 1;
                    kept = true;
                    break;
                }
                copy_free(region, counts.free, sites, trial);
            }
            for &j in &index[..counts.evaluated] {
                flags[j as usize] &= !MEMBER;
            }
        }
        if kept {
            defects = pri.mark_defects(sites, &current, flags);
        } else {
            flags[i] |= HARD;
            defects = pri.count(sites, flags, 0);
        }
        let event = Event::Repair {
            step: report.steps,
            defects: defects.count,
            accepted: kept,
            energy,
        };
        if observer.observe(&event) == ControlFlow::Break(()) {
            report.interrupted = true;
            break 'steps;
        }
    }
    report.hard = flags.iter().filter(|&&f| f & HARD != 0).count();
    for flag in flags.iter_mut() {
        *flag &= !HARD;
    }
    report.defects_after = pri.count(sites, flags, 0).count;
    report.energy_after = energy;
    Ok(report)
}

/// [`repair_defects_on`] in up to `passes` passes, each with an empty hard set (a repair
/// elsewhere can make a hard defect repairable), while the last one kept a try and was not
/// interrupted; the reports are added up ([`RepairReport::then`]).
///
/// # Errors
/// As [`repair_defects`]; [`Error::InvalidParameter`] for no pass.
#[allow(clippy::too_many_arguments)]
pub fn repair_in_passes_on<D: Density + Copy, E: Executor, R: Rng + ?Sized, B: Observer>(
    executor: &E,
    domain: &Domain<'_>,
    density: D,
    rule: &QuadratureRule,
    config: &RepairConfig,
    centre: DVec2,
    passes: usize,
    rng: &mut R,
    mut buffers: RepairBuffers<'_>,
    sites: &mut [f64],
    observer: &mut B,
) -> Result<RepairReport, Error> {
    let mut total: Option<RepairReport> = None;
    for _ in 0..passes {
        let pass = repair_defects_on(
            executor,
            domain,
            density,
            rule,
            config,
            centre,
            rng,
            buffers.reborrow(),
            sites,
            observer,
        )?;
        match &mut total {
            Some(t) => t.then(&pass),
            None => total = Some(pass),
        }
        if pass.accepted == 0 || pass.interrupted {
            break;
        }
    }
    total.ok_or(Error::InvalidParameter {
        name: "repair passes",
    })
}

/// The region storage a try borrows.
struct TryStorage<'a> {
    workspace_f64: &'a mut [f64],
    workspace_u32: &'a mut [u32],
    scratch: &'a mut [f64],
}

/// Minimises the try's region (`trial`, overwritten with the result) and returns the whole
/// problem's defects after it (those of the region's cells, and `outside`, the unchanged
/// ones elsewhere) and the region's energy.
#[allow(clippy::too_many_arguments)]
fn judge_try<D: Density + Copy>(
    domain: &Domain<'_>,
    density: D,
    rule: &QuadratureRule,
    local: &LbfgsConfig,
    pri: &Priorities<'_>,
    trial: &mut [f64],
    index: &[u32],
    counts: RegionCounts,
    flags: &[u32],
    outside: Defects,
    storage: TryStorage<'_>,
) -> Result<(Defects, f64), Error> {
    let mut prepared = PreparedRegion::new(
        domain,
        density,
        rule,
        trial,
        index,
        counts,
        local.memory,
        storage.workspace_f64,
        storage.workspace_u32,
        storage.scratch,
    )?;
    let report = prepared.minimize(local, &mut ())?;
    prepared.write_back(index, trial);
    let ws = prepared.objective.workspace();
    let mut after = outside;
    for (k, &j) in index[..counts.evaluated].iter().enumerate() {
        let j = j as usize;
        let p = at(trial, j);
        if flags[j] & HARD == 0 && pri.is_defect(p, ws.touches_boundary(k), ws.neighbours(k).len())
        {
            after.add(j, pri.priority(p));
        }
    }
    Ok((after, report.energy))
}

/// Copies the region's free sites from `from` to `to` (the only sites a try changes).
fn copy_free(region: &[u32], free: usize, from: &[f64], to: &mut [f64]) {
    for &j in &region[..free] {
        let j = j as usize;
        to[2 * j] = from[2 * j];
        to[2 * j + 1] = from[2 * j + 1];
    }
}

/// The pending sites of a step: the region's free sites within `inner` of the defect and of
/// priority at least the defect's.
struct Pending<'a, 'd> {
    pri: &'a Priorities<'d>,
    sites: &'a [f64],
    /// The region's site indices, free first.
    region: &'a [u32],
    free: usize,
    fi: f64,
    inner: f64,
}

impl Pending<'_, '_> {
    /// True if region position `k` holds a pending site.
    fn at(&self, k: usize) -> bool {
        if k >= self.free {
            return false;
        }
        let p = at(self.sites, self.region[k] as usize);
        let centre = at(self.sites, self.region[0] as usize);
        offset(self.pri.domain.period(), centre, p).length() <= self.inner
            && self.pri.priority(p) >= self.fi
    }
}

/// Moves the pending sites by up to `amount` in x and y (uniform, from `rng`), kept in Ω.
fn perturb_pending<R: Rng + ?Sized>(
    pending: &Pending<'_, '_>,
    amount: f64,
    rng: &mut R,
    trial: &mut [f64],
) {
    for k in 0..pending.free {
        if !pending.at(k) {
            continue;
        }
        let j = pending.region[k] as usize;
        let dx = amount * (2.0 * unit_f64(rng) - 1.0);
        let dy = amount * (2.0 * unit_f64(rng) - 1.0);
        let q = pending
            .pri
            .domain
            .project(at(pending.sites, j) + DVec2::new(dx, dy));
        trial[2 * j] = q.x;
        trial[2 * j + 1] = q.y;
    }
}

/// Ye's local generation: deletes the pending sites and regrows as many outward from the
/// others, on the lattice the regular sites nearby already form (its orientation from their
/// neighbour directions, the mean of `6φ` on the circle, and its spacing from their edge
/// lengths): breadth-first from the kept sites nearest the defect, a candidate
/// `s + a·(cos(θ + k·60°), sin(θ + k·60°))` is placed if it lies within `inner` of the defect,
/// in Ω, of priority at least the defect's, and at least `0.75a` from every site. Regrowth
/// stops at the deleted count (the highest-priority candidates are the ones not placed);
/// sites it could not place keep their old positions, jittered. Returns false if there is no
/// lattice to follow. `ws` holds the evaluation of the step's sites (their neighbour lists).
fn regrow_pending<R: Rng + ?Sized>(
    pending: &Pending<'_, '_>,
    ws: &Workspace<'_>,
    rng: &mut R,
    trial: &mut [f64],
) -> bool {
    let (pri, sites, region, inner) = (pending.pri, pending.sites, pending.region, pending.inner);
    let n = sites.len() / 2;
    let period = pri.domain.period();
    let c = at(sites, region[0] as usize);
    let rel = |p: DVec2| offset(period, c, p);
    let reach = inner + 2.0 * libm::sqrt(pri.domain.area() / n as f64);
    // The lattice of the regular, kept sites around the disc.
    let (mut s6, mut c6, mut len, mut count) = (0.0, 0.0, 0.0, 0usize);
    for (k, &j) in region.iter().enumerate() {
        let j = j as usize;
        let d = rel(at(sites, j));
        if pending.at(k)
            || d.length() > reach
            || ws.touches_boundary(j)
            || ws.neighbours(j).len() != 6
        {
            continue;
        }
        for &m in ws.neighbours(j) {
            let v = rel(at(sites, m as usize)) - d;
            let phi = libm::atan2(v.y, v.x);
            s6 += libm::sin(6.0 * phi);
            c6 += libm::cos(6.0 * phi);
            len += v.length();
            count += 1;
        }
    }
    if count < 12 {
        return false;
    }
    let theta = libm::atan2(s6, c6) / 6.0;
    let a = len / count as f64;
    let dirs: [DVec2; 6] = core::array::from_fn(|k| {
        let t = theta + k as f64 * core::f64::consts::FRAC_PI_3;
        DVec2::new(a * libm::cos(t), a * libm::sin(t))
    });
    // The pending sites' slots are reused for the regrown points, in region order: pending
    // positions before `next` hold regrown points, later ones are deleted (not obstacles).
    let slot_from = |from: usize| (from..pending.free).find(|&k| pending.at(k));
    let mut next = 0usize;
    let mut left = (0..pending.free).filter(|&k| pending.at(k)).count();
    let mut placed = 0usize;
    let min2 = (0.75 * a) * (0.75 * a);
    let crowded = |q: DVec2, trial: &[f64], next: usize| {
        region.iter().enumerate().any(|(k, &j)| {
            if k >= next && pending.at(k) {
                return false;
            }
            (rel(at(trial, j as usize)) - q).length_squared() < min2
        })
    };
    // Seeds in rings of distance from the defect, inner rings first (breadth-first outward):
    // kept sites, and the points regrown so far.
    let rings = 8;
    for ring in 0..=rings {
        let lo = reach * ring as f64 / (rings + 1) as f64;
        let hi = reach * (ring + 1) as f64 / (rings + 1) as f64;
        for (k, &j) in region.iter().enumerate() {
            if left == 0 {
                break;
            }
            let j = j as usize;
            if pending.at(k) && k >= next {
                continue;
            }
            // A kept site's place is the same in `sites` and `trial`; a regrown one's is new.
            let source = rel(at(trial, j));
            if source.length() < lo || source.length() >= hi {
                continue;
            }
            for dir in dirs {
                let q = source + dir;
                if left == 0
                    || q.length() > inner
                    || !pri.domain.contains(c + q)
                    || pri.priority(c + q) < pending.fi
                    || crowded(q, trial, next)
                {
                    continue;
                }
                let Some(slot) = slot_from(next) else {
                    left = 0;
                    break;
                };
                let p = pri.domain.project(c + q);
                let s = region[slot] as usize;
                trial[2 * s] = p.x;
                trial[2 * s + 1] = p.y;
                next = slot + 1;
                placed += 1;
                left -= 1;
            }
        }
    }
    // Pending sites not regrown stay near their old places, jittered so that none coincides
    // with a regrown one.
    let mut k = next;
    while let Some(slot) = slot_from(k) {
        let s = region[slot] as usize;
        let jitter = DVec2::new(2.0 * unit_f64(rng) - 1.0, 2.0 * unit_f64(rng) - 1.0) * (0.1 * a);
        let p = pri.domain.project(at(sites, s) + jitter);
        trial[2 * s] = p.x;
        trial[2 * s + 1] = p.y;
        k = slot + 1;
    }
    placed > 0
}
