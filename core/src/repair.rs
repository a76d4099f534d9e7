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
//! Every random number comes from the caller's RNG; every buffer from the caller.

use core::ops::ControlFlow;

use glam::DVec2;
use rand_core::Rng;

use crate::density::Density;
use crate::domain::{offset, Domain};
use crate::energy::evaluate;
use crate::error::Error;
use crate::lbfgs::LbfgsConfig;
use crate::observer::{Event, Observer};
use crate::quadrature::QuadratureRule;
use crate::region::{minimize_region, RegionBuffers, RegionRadii};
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
        if !(pos(self.inner) && pos(self.outer) && self.inner <= self.outer) {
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
}

/// Caller storage for [`repair_defects`] on `n` sites, regions of up to `capacity` sites.
pub struct RepairBuffers<'a> {
    /// Two workspaces of `n` sites ([`Workspace::f64_len`], [`Workspace::u32_len`]): the
    /// current configuration's and a try's.
    pub workspaces: [(&'a mut [f64], &'a mut [u32]); 2],
    /// `2n` values: the gradient of the full evaluations.
    pub grad: &'a mut [f64],
    /// `2n` values: a try's sites.
    pub trial: &'a mut [f64],
    /// `n` values: the hard set (nonzero = in `P`).
    pub hard: &'a mut [u32],
    /// The region minimisation's storage (its `marks` of length `n`).
    pub region: RegionBuffers<'a>,
}

/// The figures of one configuration that the acceptance rule reads.
#[derive(Clone, Copy, Debug)]
struct Defects {
    /// Defects outside the border band and the hard set.
    count: usize,
    /// The lowest-priority one (`None` if there is none), with its priority.
    front: Option<(usize, f64)>,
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

    /// Counts the defects of the evaluated configuration and finds the front.
    fn defects(&self, sites: &[f64], ws: &Workspace<'_>, hard: &[u32]) -> Defects {
        let mut count = 0;
        let mut front: Option<(usize, f64)> = None;
        for i in 0..ws.len() {
            if ws.touches_boundary(i) || ws.neighbours(i).len() == 6 || hard[i] != 0 {
                continue;
            }
            let p = DVec2::new(sites[2 * i], sites[2 * i + 1]);
            if self.in_band(p) {
                continue;
            }
            count += 1;
            let f = self.priority(p);
            if front.is_none_or(|(_, g)| f < g) {
                front = Some((i, f));
            }
        }
        Defects { count, front }
    }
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
    config.check()?;
    let n = sites.len() / 2;
    let RepairBuffers {
        workspaces: [(fa, ua), (fb, ub)],
        grad,
        trial,
        hard,
        region,
    } = buffers;
    if grad.len() < 2 * n || trial.len() < 2 * n || hard.len() < n {
        return Err(Error::BufferTooSmall {
            needed: 2 * n,
            got: grad.len().min(trial.len()).min(2 * hard.len()),
        });
    }
    let (grad, trial, hard) = (&mut grad[..2 * n], &mut trial[..2 * n], &mut hard[..n]);
    hard.fill(0);
    let spacing = RegionRadii::spacing(domain.area(), n);
    let r = 0.5 * spacing;
    let radii = RegionRadii {
        inner: config.inner * r,
        outer: config.outer * r,
        context: config.outer * r + 3.0 * spacing,
    };
    let pri = Priorities {
        domain: *domain,
        centre,
        band: config.border_band * r,
    };
    let mut current = Workspace::new(fa, ua);
    let mut attempt = Workspace::new(fb, ub);
    let mut energy = evaluate(domain, &density, rule, sites, &mut current, grad)?.energy;
    let mut defects = pri.defects(sites, &current, hard);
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
    'steps: while let Some((i, fi)) = defects.front {
        if report.steps == config.max_steps {
            break;
        }
        report.steps += 1;
        let mut kept = false;
        let generation = usize::from(config.generation);
        for t in 0..generation + config.tries {
            trial.copy_from_slice(sites);
            if t < generation {
                let grown = regrow_pending(&pri, sites, &current, i, fi, radii.inner, rng, trial);
                if !grown {
                    continue;
                }
            } else {
                perturb_pending(
                    &pri,
                    sites,
                    i,
                    fi,
                    radii.inner,
                    config.perturbation * r,
                    rng,
                    trial,
                );
            }
            report.tries += 1;
            // The region is centred on site i's new place: widen it by how far that moved,
            // so that it still holds every moved site.
            let moved = offset_length(domain, sites, trial, i);
            let region_radii = RegionRadii {
                inner: radii.inner + moved,
                outer: radii.outer + moved,
                context: radii.context + moved,
            };
            let local = minimize_region(
                domain,
                density,
                rule,
                trial,
                &current,
                i,
                region_radii,
                &config.local,
                RegionBuffers {
                    marks: &mut *marks,
                    index: &mut *index,
                    workspace_f64: &mut *workspace_f64,
                    workspace_u32: &mut *workspace_u32,
                    scratch: &mut *scratch,
                },
                &mut (),
            );
            if local.is_err() {
                continue;
            }
            let Ok(e) = evaluate(domain, &density, rule, trial, &mut attempt, grad) else {
                continue;
            };
            let after = pri.defects(trial, &attempt, hard);
            let outward = after
                .front
                .is_none_or(|(_, f)| f > fi + config.front_tolerance * r);
            let fewer = after.count < defects.count;
            let affordable = e.energy <= energy * (1.0 + config.max_energy_rise);
            if (outward || fewer) && affordable {
                sites.copy_from_slice(trial);
                core::mem::swap(&mut current, &mut attempt);
                energy = e.energy;
                defects = after;
                report.accepted += 1;
                kept = true;
                break;
            }
        }
        if !kept {
            hard[i] = 1;
            defects = pri.defects(sites, &current, hard);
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
    report.hard = hard.iter().filter(|&&h| h != 0).count();
    hard.fill(0);
    report.defects_after = pri.defects(sites, &current, hard).count;
    report.energy_after = energy;
    Ok(report)
}

/// Moves the pending sites around defect `i` (within `inner` of it, priority at least `fi`)
/// by up to `amount` in x and y (uniform, from `rng`), kept in Ω.
#[allow(clippy::too_many_arguments)]
fn perturb_pending<R: Rng + ?Sized>(
    pri: &Priorities<'_>,
    sites: &[f64],
    i: usize,
    fi: f64,
    inner: f64,
    amount: f64,
    rng: &mut R,
    trial: &mut [f64],
) {
    let c = DVec2::new(sites[2 * i], sites[2 * i + 1]);
    let period = pri.domain.period();
    for j in 0..sites.len() / 2 {
        let p = DVec2::new(sites[2 * j], sites[2 * j + 1]);
        let d = offset(period, c, p);
        if d.length_squared() > inner * inner || pri.priority(p) < fi {
            continue;
        }
        let dx = amount * (2.0 * unit_f64(rng) - 1.0);
        let dy = amount * (2.0 * unit_f64(rng) - 1.0);
        let q = pri.domain.project(p + DVec2::new(dx, dy));
        trial[2 * j] = q.x;
        trial[2 * j + 1] = q.y;
    }
}

/// How far site `i` moved from `sites` to `trial` (periodic distance on a torus).
fn offset_length(domain: &Domain<'_>, sites: &[f64], trial: &[f64], i: usize) -> f64 {
    let from = DVec2::new(sites[2 * i], sites[2 * i + 1]);
    let to = DVec2::new(trial[2 * i], trial[2 * i + 1]);
    offset(domain.period(), from, to).length()
}

/// Ye's local generation: deletes the pending sites around defect `i` (within `inner`, priority
/// at least `fi`) and regrows as many outward from the others, on the lattice the regular
/// sites nearby already form (its orientation from their neighbour directions, the mean of
/// `6φ` on the circle, and its spacing from their edge lengths): breadth-first from the kept
/// sites nearest the centre, a candidate `s + a·(cos(θ + k·60°), sin(θ + k·60°))` is placed if
/// it lies in the disc and in Ω and at least `0.75a` from every site. Regrowth stops at the
/// deleted count (the highest-priority candidates are the ones not placed); sites it could not
/// place keep their perturbed old positions. Returns false if there is no lattice to follow.
#[allow(clippy::too_many_arguments)]
fn regrow_pending<R: Rng + ?Sized>(
    pri: &Priorities<'_>,
    sites: &[f64],
    ws: &Workspace<'_>,
    i: usize,
    fi: f64,
    inner: f64,
    rng: &mut R,
    trial: &mut [f64],
) -> bool {
    let n = sites.len() / 2;
    let period = pri.domain.period();
    let at = |j: usize| DVec2::new(sites[2 * j], sites[2 * j + 1]);
    let c = at(i);
    let rel = |p: DVec2| offset(period, c, p);
    let reach = inner + 2.0 * libm::sqrt(pri.domain.area() / n as f64);
    let is_pending = |j: usize| rel(at(j)).length() <= inner && pri.priority(at(j)) >= fi;
    // The lattice of the regular, kept sites around the disc.
    let (mut s6, mut c6, mut len, mut count) = (0.0, 0.0, 0.0, 0usize);
    for j in 0..n {
        let d = rel(at(j));
        if is_pending(j)
            || d.length() > reach
            || ws.touches_boundary(j)
            || ws.neighbours(j).len() != 6
        {
            continue;
        }
        for &k in ws.neighbours(j) {
            let v = rel(at(k as usize)) - d;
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
    // The pending sites' indices are reused for the regrown points, in index order: slots
    // before `next` hold regrown points, later pending slots are deleted (not obstacles).
    let slot_from = |from: usize| (from..n).find(|&j| is_pending(j));
    let mut next = 0usize;
    let mut left = (0..n).filter(|&j| is_pending(j)).count();
    let mut placed = 0usize;
    let min2 = (0.75 * a) * (0.75 * a);
    let crowded = |q: DVec2, trial: &[f64], next: usize| {
        (0..n).any(|j| {
            if is_pending(j) && j >= next {
                return false;
            }
            let p = DVec2::new(trial[2 * j], trial[2 * j + 1]);
            (rel(p) - q).length_squared() < min2
        })
    };
    // Seeds in rings of distance from the centre, inner rings first (breadth-first outward):
    // kept sites, and the points regrown so far.
    let rings = 8;
    for ring in 0..=rings {
        let lo = reach * ring as f64 / (rings + 1) as f64;
        let hi = reach * (ring + 1) as f64 / (rings + 1) as f64;
        for j in 0..n {
            if left == 0 {
                break;
            }
            let source = if is_pending(j) {
                if j >= next {
                    continue;
                }
                rel(DVec2::new(trial[2 * j], trial[2 * j + 1]))
            } else {
                rel(at(j))
            };
            if source.length() < lo || source.length() >= hi {
                continue;
            }
            for dir in dirs {
                let q = source + dir;
                if left == 0
                    || q.length() > inner
                    || !pri.domain.contains(c + q)
                    || pri.priority(c + q) < fi
                    || crowded(q, trial, next)
                {
                    continue;
                }
                let Some(slot) = slot_from(next) else {
                    left = 0;
                    break;
                };
                let p = pri.domain.project(c + q);
                trial[2 * slot] = p.x;
                trial[2 * slot + 1] = p.y;
                next = slot + 1;
                placed += 1;
                left -= 1;
            }
        }
    }
    // Pending sites not regrown stay near their old places, jittered so that none coincides
    // with a regrown one.
    let mut j = next;
    while let Some(slot) = slot_from(j) {
        let jitter = DVec2::new(2.0 * unit_f64(rng) - 1.0, 2.0 * unit_f64(rng) - 1.0) * (0.1 * a);
        let p = pri.domain.project(at(slot) + jitter);
        trial[2 * slot] = p.x;
        trial[2 * slot + 1] = p.y;
        j = slot + 1;
    }
    placed > 0
}
