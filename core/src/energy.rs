//! The CVT energy, its gradient and the residuals, in one pass over the cells.
//!
//! `F(X) = Σ_i ∫_{Ω_i} ρ|x − x_i|²`, `∂F/∂x_i = 2 m_i (x_i − c_i)` (SPEC §1). Every per-cell
//! quantity is stored by site index, and every sum runs in site-index order, so the bits of the
//! result do not depend on the order in which cells were computed (the std adapter computes
//! them on several threads).

use glam::DVec2;

use crate::cell::{Cell, CellBuilder};
use crate::density::Density;
use crate::domain::Domain;
use crate::error::Error;
use crate::geometry::coordinate_ok;
use crate::grid::SiteGrid;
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
    /// Sites whose cell touches the domain boundary.
    pub boundary_sites: usize,
    /// Interior sites (cell off the boundary) whose valence is not 6.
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
    if sites.len() % 2 != 0 {
        return Err(Error::OddCoordinateCount);
    }
    let n = sites.len() / 2;
    if n == 0 {
        return Err(Error::NoSites);
    }
    for i in 0..n {
        let (x, y) = (sites[2 * i], sites[2 * i + 1]);
        if !coordinate_ok(x) || !coordinate_ok(y) {
            return Err(Error::NonFiniteSite { index: i });
        }
        if !domain.contains(DVec2::new(x, y)) {
            return Err(Error::SiteOutsideDomain { index: i });
        }
    }
    Ok(n)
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
    let n = validate_sites(domain, sites)?;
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
    ws.n = 0;
    let layout = ws.layout();
    let (f, u) = (&mut *ws.f, &mut *ws.u);
    let (positions, rest) = f[layout.positions().0..].split_at_mut(layout.positions().1);
    let (mass, rest) = rest.split_at_mut(layout.mass().1 - layout.mass().0);
    let (first, rest) = rest.split_at_mut(layout.first().1 - layout.first().0);
    let (cell_energy, spoke) = rest.split_at_mut(layout.energy().1 - layout.energy().0);
    let (buckets, rest) = u.split_at_mut(layout.buckets().1);
    let (order, rest) = rest.split_at_mut(layout.order().1 - layout.order().0);
    let (slot_of_site, rest) = rest.split_at_mut(layout.slot_of_site().1 - layout.slot_of_site().0);
    let (flags, rest) = rest.split_at_mut(layout.flags().1 - layout.flags().0);
    let (nbr_start, rest) =
        rest.split_at_mut(layout.neighbour_start().1 - layout.neighbour_start().0);
    let pool = &mut rest[..layout.neighbour_pool().1 - layout.neighbour_pool().0];

    let mut used = 0usize;
    {
        let grid = SiteGrid::build(
            domain.bounding_box(),
            domain.period(),
            sites,
            buckets,
            &mut *order,
            &mut *positions,
        );
        let mut builder = CellBuilder::new(*domain, &grid);
        // Per-cell results are stored by slot (the order cells are computed in), so the stores
        // are sequential; they are moved to site order below. Scattering them by site index
        // here cost a cache miss per array per cell at 1e5 sites, stalling the cell loop.
        for slot in 0..n {
            let cell = builder.build(slot, density, rule)?;
            let m = cell.moments;
            mass[slot] = m.mass;
            first[2 * slot] = m.first.x;
            first[2 * slot + 1] = m.first.y;
            cell_energy[slot] = m.second;
            flags[slot] = cell.touches_boundary as u32;
            nbr_start[slot] = used as u32;
            used = record_neighbours(&cell, pool, used)?;
            spoke[slot] = cell.mean_spoke;
            visit(&cell);
        }
    }
    nbr_start[n] = used as u32;
    symmetrize_neighbours(nbr_start, pool, n);
    // The site counts in slot order (they do not depend on the order), where the neighbour
    // lists are stored: by site, each lookup was a cache miss at 1e6 sites.
    let (mut boundary_sites, mut interior_irregular) = (0, 0);
    for (slot, &f) in flags[..n].iter().enumerate() {
        if f != 0 {
            boundary_sites += 1;
        } else if nbr_start[slot + 1] - nbr_start[slot] != 6 {
            interior_irregular += 1;
        }
    }
    let order = &order[..n];
    for j in &mut pool[..nbr_start[n] as usize] {
        *j = order[*j as usize];
    }
    // Slot order to site order, through the sorted positions (no longer needed) as scratch:
    // each pass is one tight scatter loop, whose misses overlap.
    let scratch = &mut positions[..2 * n];
    for a in [&mut *mass, &mut *cell_energy, &mut *spoke] {
        scratch[..n].copy_from_slice(&a[..n]);
        for (slot, &i) in order.iter().enumerate() {
            a[i as usize] = scratch[slot];
        }
    }
    scratch.copy_from_slice(&first[..2 * n]);
    for (slot, &i) in order.iter().enumerate() {
        let i = i as usize;
        first[2 * i] = scratch[2 * slot];
        first[2 * i + 1] = scratch[2 * slot + 1];
    }
    for (s, f) in scratch[..n].iter_mut().zip(&flags[..n]) {
        *s = f64::from(*f);
    }
    for (slot, &i) in order.iter().enumerate() {
        flags[i as usize] = scratch[slot] as u32;
        slot_of_site[i as usize] = slot as u32;
    }
    for i in 0..n {
        grad[2 * i] = -2.0 * first[2 * i];
        grad[2 * i + 1] = -2.0 * first[2 * i + 1];
    }

    let mut e = Evaluation {
        n,
        area: domain.area(),
        boundary_sites,
        interior_irregular,
        ..Evaluation::default()
    };
    // The energy and mass are summed with Neumaier's compensation: near a minimum the line
    // search compares energies that differ in their last bits, so the sum must not add
    // √n ulps of its own rounding (still in site order, so still deterministic).
    let mut energy = CompensatedSum::default();
    let mut total_mass = CompensatedSum::default();
    let mut residual = 0.0;
    let mut g2 = 0.0;
    let mut x2 = 0.0;
    for i in 0..n {
        energy.add(cell_energy[i]);
        total_mass.add(mass[i]);
        let fm = DVec2::new(first[2 * i], first[2 * i + 1]);
        if mass[i] > 0.0 {
            residual += fm.length_squared() / mass[i];
        }
        g2 += grad[2 * i] * grad[2 * i] + grad[2 * i + 1] * grad[2 * i + 1];
        x2 += sites[2 * i] * sites[2 * i] + sites[2 * i + 1] * sites[2 * i + 1];
    }
    e.energy = energy.value();
    e.mass = total_mass.value();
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
    ws.n = n;
    Ok(e)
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
struct CompensatedSum {
    sum: f64,
    compensation: f64,
}

impl CompensatedSum {
    #[inline]
    fn add(&mut self, x: f64) {
        let t = self.sum + x;
        if libm::fabs(self.sum) >= libm::fabs(x) {
            self.compensation += (self.sum - t) + x;
        } else {
            self.compensation += (x - t) + self.sum;
        }
        self.sum = t;
    }

    fn value(&self) -> f64 {
        self.sum + self.compensation
    }
}

/// Keeps a neighbour `t` of slot `s` only if `s` is a neighbour of `t` too, compacting the
/// lists (by slot, of slots) in place.
///
/// Each cell decides its edges on its own, and at slivers a rounding error wide (nearly
/// coincident or co-circular sites) one side can keep an edge that the other snapped away:
/// the relation reported is the one both cells agree on. Checking against a list compacted
/// earlier gives the same answer as against the original: `s` was dropped from `t`'s list
/// only if `t` was not in `s`'s. In slot space the lists looked up are those of nearby cells,
/// stored close by; by site index they were a cache miss each at 1e5 sites.
fn symmetrize_neighbours(starts: &mut [u32], pool: &mut [u32], n: usize) {
    let mut write = 0u32;
    let mut read = starts[0];
    for s in 0..n {
        let end = starts[s + 1];
        starts[s] = write;
        for k in read..end {
            let t = pool[k as usize] as usize;
            let mutual = t == s || {
                // Slots before `s` are compacted already, later ones not yet: either way
                // `starts` delimits the list.
                let (a, b) = (starts[t] as usize, starts[t + 1] as usize);
                list_contains(pool, a, b, s as u32)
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
        Some(w) if len <= 8 => w
            .iter()
            .enumerate()
            .fold(false, |f, (k, &y)| f | ((y == x) & (k < len))),
        _ => pool[a..b].contains(&x),
    }
}
