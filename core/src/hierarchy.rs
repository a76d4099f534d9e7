//! Coarse-to-fine CVT: minimise a few sites, refine by inserting a site at the midpoint of
//! every Delaunay edge (about four times as many sites), minimise again, and so on up to `n`.
//!
//! This is the hierarchical construction of Wang et al. 2016 that Ye 2019 builds on (SPEC §4:
//! levels `n_i = 4·n_{i−1} + c_i`, `n_0` in [25, 100]). On a hexagonal lattice of spacing `a`
//! the old sites plus the edge midpoints form the lattice of spacing `a/2`, so every level
//! starts close to a CVT and needs few iterations: the large-scale rearrangement that makes
//! L-BFGS from a random start slow (SPEC §6) is done on the coarse levels, where it is cheap.
//!
//! A triangulation of `m` points has `3m − 3 − h` edges (`h` sites on its hull), so the
//! midpoints leave the boundary layer short of about one site per boundary cell: a level adds
//! all the midpoints it can use, then one site halfway between each boundary site and the
//! domain boundary (the new, finer boundary layer), both spread evenly over their lists when
//! there are more than needed, and only then — periodic domains — random points from the
//! caller's RNG.

use glam::DVec2;
use rand_core::Rng;

use crate::density::Density;
use crate::domain::Domain;
use crate::error::Error;
use crate::executor::{Executor, Sequential};
use crate::lbfgs::{minimize, LbfgsConfig, LbfgsMemory, Report};
use crate::objective::CvtObjective;
use crate::observer::Observer;
use crate::quadrature::QuadratureRule;
use crate::sampling::uniform_sites;
use crate::workspace::Workspace;

/// Most levels (4^16 sites would need far more memory than any machine has).
pub const MAX_LEVELS: usize = 16;

/// Settings of [`hierarchical`].
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HierarchyConfig {
    /// The coarsest level has at most this many sites (and at least a quarter of it).
    pub coarsest: usize,
    /// ε tolerance of the intermediate levels.
    pub level_tol_eps: f64,
    /// The local search of the finest level (its tolerances are the run's).
    pub finest: LbfgsConfig,
}

impl Default for HierarchyConfig {
    fn default() -> Self {
        Self::new()
    }
}

impl HierarchyConfig {
    /// Coarsest level ≤ 100 sites, intermediate levels to ε ≤ 1e-3, the finest to the
    /// default [`LbfgsConfig`] (ε ≤ 1e-6).
    pub const fn new() -> Self {
        HierarchyConfig {
            coarsest: 100,
            level_tol_eps: 1e-3,
            finest: LbfgsConfig::new(),
        }
    }
}

/// The site counts of the levels, coarsest first: `n_{k−1} = ⌊n_k / 4⌋` until at most
/// `coarsest`. Returns the number of levels written.
pub fn level_sizes(n: usize, coarsest: usize, out: &mut [usize; MAX_LEVELS]) -> usize {
    let mut sizes = [0usize; MAX_LEVELS];
    let mut count = 0;
    let mut m = n;
    loop {
        sizes[count] = m;
        count += 1;
        if m <= coarsest.max(1) || m / 4 == 0 || count == MAX_LEVELS {
            break;
        }
        m /= 4;
    }
    for k in 0..count {
        out[k] = sizes[count - 1 - k];
    }
    count
}

/// Caller storage of [`hierarchical`] for up to `n` sites.
pub struct HierarchyBuffers<'a> {
    /// Workspace f64 storage ([`Workspace::f64_len`]).
    pub workspace_f64: &'a mut [f64],
    /// Workspace u32 storage ([`Workspace::u32_len`]).
    pub workspace_u32: &'a mut [u32],
    /// Objective scratch ([`CvtObjective::scratch_len`]).
    pub scratch: &'a mut [f64],
    /// L-BFGS storage ([`LbfgsMemory::f64_len`] for `2n` variables).
    pub lbfgs: &'a mut [f64],
}

impl HierarchyBuffers<'_> {
    /// The same storage, borrowed again (to pass it to one call and keep it for the next).
    pub fn reborrow(&mut self) -> HierarchyBuffers<'_> {
        HierarchyBuffers {
            workspace_f64: &mut *self.workspace_f64,
            workspace_u32: &mut *self.workspace_u32,
            scratch: &mut *self.scratch,
            lbfgs: &mut *self.lbfgs,
        }
    }
}

/// Builds a CVT of `sites.len() / 2` sites coarse to fine; `sites` receives the result.
///
/// The coarsest level starts from uniform random sites drawn from `rng`, which also places
/// the few sites that edge midpoints cannot provide. Returns the finest level's report.
///
/// # Errors
/// Buffers too small, or an evaluation error.
#[allow(clippy::too_many_arguments)]
pub fn hierarchical<D: Density + Copy, R: Rng + ?Sized, B: Observer>(
    domain: &Domain<'_>,
    density: D,
    rule: &QuadratureRule,
    config: &HierarchyConfig,
    rng: &mut R,
    buffers: HierarchyBuffers<'_>,
    sites: &mut [f64],
    observer: &mut B,
) -> Result<Report, Error> {
    hierarchical_on(
        &Sequential,
        domain,
        density,
        rule,
        config,
        rng,
        buffers,
        sites,
        observer,
    )
}

/// [`hierarchical`] with the cells of every evaluation computed as jobs of `executor` (same
/// bits, see [`crate::executor`]).
///
/// # Errors
/// As [`hierarchical`].
#[allow(clippy::too_many_arguments)]
pub fn hierarchical_on<D: Density + Copy, E: Executor, R: Rng + ?Sized, B: Observer>(
    executor: &E,
    domain: &Domain<'_>,
    density: D,
    rule: &QuadratureRule,
    config: &HierarchyConfig,
    rng: &mut R,
    buffers: HierarchyBuffers<'_>,
    sites: &mut [f64],
    observer: &mut B,
) -> Result<Report, Error> {
    hierarchical_levels(
        executor,
        domain,
        density,
        rule,
        config,
        rng,
        buffers,
        sites,
        observer,
        &mut |_: &mut [f64], _: bool, _: &mut R, _: &mut B| Ok(false),
        None,
    )
    .map(|levels| levels.report)
}

/// What [`hierarchical_levels`] did: the finest level's report, and the levels whose change
/// by `after_level` was undone.
pub(crate) struct LevelsOutcome {
    pub report: Report,
    pub undone: usize,
    pub finest_undone: bool,
}

/// [`hierarchical_on`] with `after_level` called on every level's sites once they are
/// minimised (`true` with the finest level): if it changes them (and says so by returning
/// `true`), the level is minimised again before it is refined or returned. With `backup`
/// (`2n` values), a change whose minimiser has a higher energy than the level had before it
/// is undone: the sites before it are restored (and evaluated again, so the refinement sees
/// their neighbours).
///
/// # Errors
/// As [`hierarchical`], and those of `after_level`; [`Error::BufferTooSmall`] if `backup` is
/// shorter than `sites`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn hierarchical_levels<D, E, R, B, F>(
    executor: &E,
    domain: &Domain<'_>,
    density: D,
    rule: &QuadratureRule,
    config: &HierarchyConfig,
    rng: &mut R,
    buffers: HierarchyBuffers<'_>,
    sites: &mut [f64],
    observer: &mut B,
    after_level: &mut F,
    mut backup: Option<&mut [f64]>,
) -> Result<LevelsOutcome, Error>
where
    D: Density + Copy,
    E: Executor,
    R: Rng + ?Sized,
    B: Observer,
    F: FnMut(&mut [f64], bool, &mut R, &mut B) -> Result<bool, Error>,
{
    let n = sites.len() / 2;
    if n == 0 {
        return Err(Error::NoSites);
    }
    if let Some(b) = &backup {
        if b.len() < sites.len() {
            return Err(Error::BufferTooSmall {
                needed: sites.len(),
                got: b.len(),
            });
        }
    }
    let (mut undone, mut finest_undone) = (0, false);
    let mut sizes = [0usize; MAX_LEVELS];
    let levels = level_sizes(n, config.coarsest, &mut sizes);
    let HierarchyBuffers {
        workspace_f64,
        workspace_u32,
        scratch,
        lbfgs,
    } = buffers;
    uniform_sites(domain, rng, &mut sites[..2 * sizes[0]]);
    let mut report = None;
    for level in 0..levels {
        let m = sizes[level];
        let finest = level + 1 == levels;
        let mut lbfgs_config = config.finest;
        if !finest {
            lbfgs_config.tol_eps = config.level_tol_eps;
            lbfgs_config.tol_grad_rel = 0.0;
        }
        let ws = Workspace::new(&mut *workspace_f64, &mut *workspace_u32);
        let mut objective =
            CvtObjective::new(*domain, density, rule.clone(), ws, &mut *scratch, m)?
                .with_executor(executor);
        let mut memory = LbfgsMemory::new(&mut *lbfgs, 2 * m, lbfgs_config.memory)?;
        let x = &mut sites[..2 * m];
        let mut r = minimize(&mut objective, x, &lbfgs_config, &mut memory, observer)?;
        objective.canonical(x);
        if let Some(b) = backup.as_deref_mut() {
            b[..x.len()].copy_from_slice(x);
        }
        let before = r.energy;
        if after_level(x, finest, rng, observer)? {
            let mut memory = LbfgsMemory::new(&mut *lbfgs, 2 * m, lbfgs_config.memory)?;
            r = minimize(&mut objective, x, &lbfgs_config, &mut memory, observer)?;
            objective.canonical(x);
            if let Some(b) = backup.as_deref_mut() {
                if r.energy > before {
                    x.copy_from_slice(&b[..x.len()]);
                    // From the level's minimiser again (usually one evaluation), so that the
                    // workspace, whose neighbour lists the refinement splits, and the report
                    // are the restored sites'.
                    let mut memory = LbfgsMemory::new(&mut *lbfgs, 2 * m, lbfgs_config.memory)?;
                    r = minimize(&mut objective, x, &lbfgs_config, &mut memory, observer)?;
                    objective.canonical(x);
                    undone += 1;
                    finest_undone = finest;
                }
            }
        }
        if finest {
            report = Some(r);
            break;
        }
        // The objective's workspace holds the evaluation of the accepted point: its
        // neighbour lists are the Delaunay edges to split.
        refine(
            domain,
            objective.workspace(),
            sites,
            m,
            sizes[level + 1],
            rng,
        );
    }
    report
        .map(|report| LevelsOutcome {
            report,
            undone,
            finest_undone,
        })
        .ok_or(Error::NoSites)
}

/// Writes sites `m..target` into `sites`: midpoints of the Delaunay edges of the first `m`,
/// then points between boundary sites and the boundary, then random points.
fn refine<R: Rng + ?Sized>(
    domain: &Domain<'_>,
    ws: &Workspace<'_>,
    sites: &mut [f64],
    m: usize,
    target: usize,
    rng: &mut R,
) {
    let site = |s: &[f64], i: usize| DVec2::new(s[2 * i], s[2 * i + 1]);
    let period = domain.period();
    let edges: usize = (0..m)
        .map(|i| {
            ws.neighbours(i)
                .iter()
                .filter(|&&j| (j as usize) > i)
                .count()
        })
        .sum();
    let mut written = m;
    let mut take = (target - written).min(edges);
    let mut seen = 0usize;
    for i in 0..m {
        for &j in ws.neighbours(i) {
            let j = j as usize;
            if j <= i {
                continue;
            }
            let chosen = evenly(seen, take, edges);
            seen += 1;
            if !chosen {
                continue;
            }
            let a = site(sites, i);
            let mut b = site(sites, j);
            if let Some(p) = period {
                // The minimum image of j seen from i.
                let d = b - a;
                b -= DVec2::new(libm::round(d.x / p.x) * p.x, libm::round(d.y / p.y) * p.y);
            }
            let mid = domain.project((a + b) * 0.5);
            sites[2 * written] = mid.x;
            sites[2 * written + 1] = mid.y;
            written += 1;
        }
    }
    let boundary = (0..m).filter(|&i| ws.touches_boundary(i)).count();
    take = (target - written).min(boundary);
    seen = 0;
    for i in 0..m {
        if !ws.touches_boundary(i) {
            continue;
        }
        let chosen = evenly(seen, take, boundary);
        seen += 1;
        if !chosen {
            continue;
        }
        let a = site(sites, i);
        if let Some(b) = domain.nearest_boundary_point(a) {
            let q = domain.project((a + b) * 0.5);
            sites[2 * written] = q.x;
            sites[2 * written + 1] = q.y;
            written += 1;
        }
    }
    uniform_sites(domain, rng, &mut sites[2 * written..2 * target]);
}

/// True if item `k` of `total` is one of `take` chosen evenly: where `⌊(k + 1)·take/total⌋`
/// steps up.
fn evenly(k: usize, take: usize, total: usize) -> bool {
    (k + 1) * take / total > k * take / total
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::density::Uniform;
    use crate::domain::PeriodicDomain;
    use rand_core::SeedableRng;
    use std::vec;
    use std::vec::Vec;

    /// Runs one level of 64 sites on the unit torus with `hook` after its minimisation, and
    /// a backup: returns the outcome, the final sites and the sites the hook was given.
    fn torus_level(
        hook: &mut dyn FnMut(&mut [f64]) -> bool,
    ) -> (LevelsOutcome, Vec<f64>, Vec<f64>) {
        let n = 64;
        let torus = PeriodicDomain::new(1.0, 1.0).expect("a unit torus");
        let domain = Domain::Periodic(torus);
        let mut f = vec![0.0; Workspace::f64_len(n)];
        let mut u = vec![0; Workspace::u32_len(n)];
        let mut scratch = vec![0.0; CvtObjective::<Uniform>::scratch_len(n)];
        let config = HierarchyConfig::new();
        let mut lbfgs = vec![0.0; LbfgsMemory::f64_len(2 * n, config.finest.memory)];
        let (mut sites, mut backup) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
        let mut before = Vec::new();
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let outcome = hierarchical_levels(
            &Sequential,
            &domain,
            Uniform,
            &QuadratureRule::default(),
            &config,
            &mut rng,
            HierarchyBuffers {
                workspace_f64: &mut f,
                workspace_u32: &mut u,
                scratch: &mut scratch,
                lbfgs: &mut lbfgs,
            },
            &mut sites,
            &mut (),
            &mut |x: &mut [f64], finest: bool, _: &mut _, _: &mut ()| {
                assert!(finest, "64 sites make one level");
                before = x.to_vec();
                Ok(hook(x))
            },
            Some(&mut backup),
        )
        .expect("the level builds");
        (outcome, sites, before)
    }

    #[test]
    fn a_change_that_ends_higher_is_undone() {
        // The square lattice is a critical point of F (every centroid is its site), so the
        // minimisation after the change stays there, 3.9 % above the hexagonal optimum: above
        // any local minimum of 64 random sites.
        let (outcome, sites, before) = torus_level(&mut |x| {
            for (k, p) in x.chunks_exact_mut(2).enumerate() {
                p[0] = ((k % 8) as f64 + 0.5) / 8.0;
                p[1] = ((k / 8) as f64 + 0.5) / 8.0;
            }
            true
        });
        assert_eq!((outcome.undone, outcome.finest_undone), (1, true));
        assert_eq!(sites, before, "the minimised level is restored bit for bit");
        let ratio = crate::energy::hexagonal_ratio(outcome.report.energy, 1.0, 64);
        assert!(ratio < 1.03, "the restored level's minimiser, R = {ratio}");
    }

    #[test]
    fn a_change_that_ends_no_higher_is_kept() {
        let (outcome, _, _) = torus_level(&mut |_| true);
        assert_eq!((outcome.undone, outcome.finest_undone), (0, false));
        let (outcome, _, _) = torus_level(&mut |_| false);
        assert_eq!((outcome.undone, outcome.finest_undone), (0, false));
    }

    #[test]
    fn level_sizes_quarter_down_to_the_coarsest() {
        let mut s = [0; MAX_LEVELS];
        let k = level_sizes(16000, 100, &mut s);
        assert_eq!(&s[..k], &[62, 250, 1000, 4000, 16000]);
        let k = level_sizes(80, 100, &mut s);
        assert_eq!(&s[..k], &[80]);
        let k = level_sizes(1, 100, &mut s);
        assert_eq!(&s[..k], &[1]);
        let k = level_sizes(usize::MAX, 1, &mut s);
        assert_eq!(k, MAX_LEVELS);
    }

    #[test]
    fn evenly_takes_exactly_take() {
        for total in 1..50 {
            for take in 0..=total {
                assert_eq!((0..total).filter(|&k| evenly(k, take, total)).count(), take);
            }
        }
    }
}
