//! The exact Hessian of the CVT energy, assembled from the Voronoi edges, in caller storage.
//!
//! **Derivation** (Iri, Murota & Ohya 1984; Liu et al. 2009 §3; Du & Emelianenko). The
//! gradient is `g_i = 2∫_{Ω_i} ρ(x)(x_i − x) dx`. Differentiating it moves the domain of
//! integration: the edge `e_ij` shared with site `j` is the zero set of
//! `h(x) = |x − x_i|² − |x − x_j|²` (`Ω_i` on the side `h ≤ 0`), whose outward unit normal is
//! `(x_j − x_i)/d_ij`, `d_ij = |x_j − x_i|`. Moving `x_j` by `δ` moves the edge outward with
//! normal speed `(x_j − x)·δ / d_ij`; moving `x_i` by `δ`, with `(x − x_i)·δ / d_ij`. Hence
//!
//! ```text
//! ∂g_i/∂x_j = +(2/d_ij) ∫_{e_ij} ρ (x − x_i)(x − x_j)ᵀ ds                 (j ≠ i)
//! ∂g_i/∂x_i = 2 m_i I − Σ_j (2/d_ij) ∫_{e_ij} ρ (x − x_i)(x − x_i)ᵀ ds
//! ```
//!
//! The off-diagonal block carries a plus sign with an integrand that is negative along the
//! normal (`x − x_i` and `x − x_j` point to opposite sides of the edge): in 1D, two cells
//! meeting at `b = (x_1 + x_2)/2` give `∂g_1/∂x_2 = x_1 − b < 0`. (Some statements write the
//! minus sign with the factor `(x_j − x)`; `tests/tests/newton.rs` checks this form against
//! central differences of the gradient.) Edges on `∂Ω` and seams between convex pieces of a
//! non-convex domain contribute nothing: `∂Ω` does not move. On a periodic domain `x_j` is the
//! image of site `j` behind the edge (an edge to an image of `i` itself lands on the diagonal).
//!
//! With `u = x − x_i` and `y = x_j − x_i`, only `S = ∫ρ uuᵀ ds` and `M = ∫ρ u ds` are needed:
//! `∫ρ u(u − y)ᵀ ds = S − M yᵀ`. For ρ ≡ 1 they are closed-form in the edge's end points; for
//! any other density they are integrated by Gauss–Legendre of the quadrature rule's order along
//! the edge, split into pieces no longer than [`Density::length_scale`].
//!
//! **Storage**: 2×2 blocks in CSR by site, columns in the order of the cell's edges; the
//! diagonal blocks (symmetric, three numbers) and their inverses (the block-Jacobi
//! preconditioner) per site. Each cell computes its own blocks; the two of a pair are then
//! averaged into an exactly symmetric matrix (their difference is rounding), and a block with
//! no partner (an edge one side snapped away at a sliver, as in [`crate::energy`]) is dropped.

use glam::DVec2;

use crate::cell::{is_site_label, Cell};
use crate::density::Density;
use crate::domain::Domain;
use crate::energy::{evaluate_with, Evaluation};
use crate::error::Error;
use crate::geometry::image_offset;
use crate::quadrature::{gauss_legendre_unit, QuadratureRule, MAX_ORDER};
use crate::workspace::{Workspace, NEIGHBOURS_PER_SITE};

/// Most pieces an edge is split into for the quadrature of a non-uniform density.
pub const MAX_EDGE_PIECES: usize = 64;

/// The sparse Hessian of the last [`evaluate_hessian`], over caller buffers.
#[derive(Debug)]
pub struct Hessian<'a> {
    f: &'a mut [f64],
    u: &'a mut [u32],
    capacity: usize,
    n: usize,
    used: usize,
    /// Diagonal blocks of the last assembly that were not safely positive definite.
    indefinite: usize,
}

/// Off-diagonal entries reserved for `cap` sites (as many as the workspace's neighbour pool).
const fn pool(cap: usize) -> usize {
    NEIGHBOURS_PER_SITE * cap + 64
}

impl<'a> Hessian<'a> {
    /// `f64` elements needed for `n` sites: per site the diagonal block and its inverse
    /// (3 + 3), per neighbour entry one 2×2 block.
    pub const fn f64_len(n: usize) -> usize {
        6 * n + 4 * pool(n)
    }

    /// `u32` elements needed for `n` sites: per row its start, its site, and the row of each
    /// site; one column per entry.
    pub const fn u32_len(n: usize) -> usize {
        3 * n + 1 + pool(n)
    }

    /// A Hessian over the caller's buffers; its capacity is the largest `n` both fit.
    pub fn new(f: &'a mut [f64], u: &'a mut [u32]) -> Self {
        let capacity = crate::workspace::largest_fitting(f.len() / 6 + 1, |n| {
            Self::f64_len(n) <= f.len() && Self::u32_len(n) <= u.len()
        });
        Hessian {
            f,
            u,
            capacity,
            n: 0,
            used: 0,
            indefinite: 0,
        }
    }

    /// Most sites this storage holds.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Number of sites of the last assembly (0 before any).
    pub fn len(&self) -> usize {
        self.n
    }

    /// True before the first assembly.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Stored off-diagonal blocks.
    pub fn off_diagonal_blocks(&self) -> usize {
        self.used
    }

    /// Diagonal blocks that were not safely positive definite (where [`Hessian::precondition`]
    /// uses the Lloyd scaling): none near a non-degenerate minimum, many far from one.
    pub fn indefinite_blocks(&self) -> usize {
        self.indefinite
    }

    fn split(&mut self) -> Parts<'_> {
        let cap = self.capacity;
        let (diag, rest) = self.f.split_at_mut(3 * cap);
        let (inv, rest) = rest.split_at_mut(3 * cap);
        let blocks = &mut rest[..4 * pool(cap)];
        let (start, rest) = self.u.split_at_mut(cap + 1);
        let (site, rest) = rest.split_at_mut(cap);
        let (row_of, rest) = rest.split_at_mut(cap);
        let cols = &mut rest[..pool(cap)];
        Parts {
            diag,
            inv,
            blocks,
            start,
            site,
            row_of,
            cols,
        }
    }

    fn view(&self) -> View<'_> {
        let cap = self.capacity;
        let (diag, rest) = self.f.split_at(3 * cap);
        let (inv, blocks) = rest.split_at(3 * cap);
        let (start, rest) = self.u.split_at(cap + 1);
        let (site, rest) = rest.split_at(cap);
        let (row_of, cols) = rest.split_at(cap);
        View {
            diag,
            inv,
            blocks,
            start,
            site,
            row_of,
            cols,
        }
    }

    /// The diagonal block of site `i`, `[∂²F/∂x², ∂²F/∂x∂y, ∂²F/∂y²]`.
    ///
    /// # Panics
    /// If `i ≥ len()` (as [`Workspace::neighbours`]).
    pub fn diagonal(&self, i: usize) -> [f64; 3] {
        let v = self.view();
        let k = v.row_of[i] as usize;
        [v.diag[3 * k], v.diag[3 * k + 1], v.diag[3 * k + 2]]
    }

    /// The off-diagonal row of site `i`: the neighbours `j` and the blocks `∂²F/∂x_i∂x_j`
    /// (row-major, four numbers each).
    ///
    /// # Panics
    /// If `i ≥ len()`.
    pub fn row(&self, i: usize) -> (&[u32], &[f64]) {
        let v = self.view();
        let k = v.row_of[i] as usize;
        let (s, e) = (v.start[k] as usize, v.start[k + 1] as usize);
        (&v.cols[s..e], &v.blocks[4 * s..4 * e])
    }

    /// `out = H v` (`2n` values each), summed in a fixed order.
    ///
    /// Rows are stored in the order the cells were computed (the grid's spatial order), and
    /// are applied in that order: each row's columns are then its spatial neighbours. Does
    /// nothing if `v` or `out` is shorter than `2·len()`.
    pub fn apply(&self, v: &[f64], out: &mut [f64]) {
        if v.len() < 2 * self.n || out.len() < 2 * self.n {
            return;
        }
        let h = self.view();
        for k in 0..self.n {
            let i = h.site[k] as usize;
            let d = &h.diag[3 * k..3 * k + 3];
            let (vx, vy) = (v[2 * i], v[2 * i + 1]);
            let mut ox = d[0] * vx + d[1] * vy;
            let mut oy = d[1] * vx + d[2] * vy;
            for e in h.start[k] as usize..h.start[k + 1] as usize {
                let j = h.cols[e] as usize;
                let b = &h.blocks[4 * e..4 * e + 4];
                let (wx, wy) = (v[2 * j], v[2 * j + 1]);
                ox += b[0] * wx + b[1] * wy;
                oy += b[2] * wx + b[3] * wy;
            }
            out[2 * i] = ox;
            out[2 * i + 1] = oy;
        }
    }

    /// Applies the symmetric block SSOR preconditioner with relaxation `omega` (in `(0, 2)`)
    /// to `v`, in place: `M = (D + ωL) D⁻¹ (D + ωLᵀ) / (ω(2 − ω))` with `L` the blocks below
    /// the diagonal in the rows' storage (spatial) order and `D` the positive definite
    /// diagonal blocks of [`Hessian::precondition`], so `M` is symmetric positive definite.
    /// Costs about one [`Hessian::apply`]. Does nothing if `v` is shorter than `2·len()` or
    /// `omega` is outside `(0, 2)`.
    pub fn precondition_ssor(&self, v: &mut [f64], omega: f64) {
        if v.len() < 2 * self.n || !(omega > 0.0 && omega < 2.0) {
            return;
        }
        let h = self.view();
        let n = self.n;
        let solve = |k: usize, x: f64, y: f64| {
            let q = &h.inv[3 * k..3 * k + 3];
            (q[0] * x + q[1] * y, q[1] * x + q[2] * y)
        };
        // Forward: (D + ωL) y = v, in place (earlier rows already hold y).
        for k in 0..n {
            let i = h.site[k] as usize;
            let (mut x, mut y) = (v[2 * i], v[2 * i + 1]);
            for e in h.start[k] as usize..h.start[k + 1] as usize {
                let j = h.cols[e] as usize;
                if (h.row_of[j] as usize) < k {
                    let b = &h.blocks[4 * e..4 * e + 4];
                    x -= omega * (b[0] * v[2 * j] + b[1] * v[2 * j + 1]);
                    y -= omega * (b[2] * v[2 * j] + b[3] * v[2 * j + 1]);
                }
            }
            let (a, b) = solve(k, x, y);
            v[2 * i] = a;
            v[2 * i + 1] = b;
        }
        // y ← D y, then backward: (D + ωLᵀ) z = y (later rows already hold z).
        for k in (0..n).rev() {
            let i = h.site[k] as usize;
            let q = &h.inv[3 * k..3 * k + 3];
            let det = q[0] * q[2] - q[1] * q[1];
            let (yx, yy) = (v[2 * i], v[2 * i + 1]);
            let (mut x, mut y) = ((q[2] * yx - q[1] * yy) / det, (q[0] * yy - q[1] * yx) / det);
            for e in h.start[k] as usize..h.start[k + 1] as usize {
                let j = h.cols[e] as usize;
                if (h.row_of[j] as usize) > k {
                    let b = &h.blocks[4 * e..4 * e + 4];
                    x -= omega * (b[0] * v[2 * j] + b[1] * v[2 * j + 1]);
                    y -= omega * (b[2] * v[2 * j] + b[3] * v[2 * j + 1]);
                }
            }
            let (a, b) = solve(k, x, y);
            v[2 * i] = a;
            v[2 * i + 1] = b;
        }
        let s = omega * (2.0 - omega);
        for x in v[..2 * n].iter_mut() {
            *x *= s;
        }
    }

    /// Applies the block-Jacobi preconditioner (the inverse diagonal blocks) to `v`, in place.
    ///
    /// Where a diagonal block is not safely positive definite (a cell whose edges outweigh its
    /// mass term, far from a CVT) the Lloyd scaling `1/(2 m_i)` stands in, so the
    /// preconditioner is always symmetric positive definite. Does nothing if `v` is shorter
    /// than `2·len()`.
    pub fn precondition(&self, v: &mut [f64]) {
        if v.len() < 2 * self.n {
            return;
        }
        let h = self.view();
        for k in 0..self.n {
            let i = h.site[k] as usize;
            let q = &h.inv[3 * k..3 * k + 3];
            let (x, y) = (v[2 * i], v[2 * i + 1]);
            v[2 * i] = q[0] * x + q[1] * y;
            v[2 * i + 1] = q[1] * x + q[2] * y;
        }
    }
}

/// The arrays, by row (the order cells were computed in).
struct Parts<'p> {
    /// Diagonal blocks `[xx, xy, yy]`.
    diag: &'p mut [f64],
    /// Their (safe) inverses; during assembly, the cell's mass in the first slot.
    inv: &'p mut [f64],
    blocks: &'p mut [f64],
    /// Row `k`'s entries are `start[k]..start[k + 1]`.
    start: &'p mut [u32],
    /// The site of each row.
    site: &'p mut [u32],
    /// The row of each site.
    row_of: &'p mut [u32],
    cols: &'p mut [u32],
}

struct View<'p> {
    diag: &'p [f64],
    inv: &'p [f64],
    blocks: &'p [f64],
    start: &'p [u32],
    site: &'p [u32],
    row_of: &'p [u32],
    cols: &'p [u32],
}

/// Gauss–Legendre nodes and weights on `[0, 1]` for the edge integrals.
struct EdgeRule {
    nodes: [f64; MAX_ORDER],
    weights: [f64; MAX_ORDER],
    order: usize,
}

/// `(S, M)` of the segment `a → b` (relative to the site): `S = ∫ρ uuᵀ ds` as
/// `[xx, xy, yy]`, `M = ∫ρ u ds`. `None` if ρ is negative or not finite at a node.
fn edge_moments<D: Density>(
    density: &D,
    rule: &EdgeRule,
    domain: &Domain<'_>,
    origin: DVec2,
    a: DVec2,
    b: DVec2,
) -> Option<([f64; 3], DVec2)> {
    let e = b - a;
    let len = e.length();
    if D::UNIFORM {
        // ∫₀¹ (a + t e)(a + t e)ᵀ dt = (aaᵀ + bbᵀ)/3 + (abᵀ + baᵀ)/6.
        let s = [
            len * ((a.x * a.x + b.x * b.x) / 3.0 + a.x * b.x / 3.0),
            len * ((a.x * a.y + b.x * b.y) / 3.0 + (a.x * b.y + b.x * a.y) / 6.0),
            len * ((a.y * a.y + b.y * b.y) / 3.0 + a.y * b.y / 3.0),
        ];
        return Some((s, (a + b) * (0.5 * len)));
    }
    let mut s = [0.0; 3];
    let mut m = DVec2::ZERO;
    let Some(period) = domain.period() else {
        segment_moments(density, rule, origin, a, b, false, domain, &mut s, &mut m)?;
        return Some((s, m));
    };
    // On a periodic domain ρ is read at the wrapped point, and a density that is not itself
    // periodic (Lu's) jumps across the seams x = kW, y = kH: the edge is split there, so
    // Gauss–Legendre sees a smooth integrand on each piece. A cell lies in a box of one period
    // around its site, so an edge crosses at most one seam in each direction.
    let mut cuts = [0.0, 1.0, 1.0, 1.0];
    let mut count = 1;
    for axis in 0..2 {
        let (pa, pb, w) = if axis == 0 {
            (origin.x + a.x, origin.x + b.x, period.x)
        } else {
            (origin.y + a.y, origin.y + b.y, period.y)
        };
        let (lo, hi) = (pa.min(pb), pa.max(pb));
        let k = libm::floor(hi / w) * w;
        if k > lo && k < hi {
            let t = (k - pa) / (pb - pa);
            if t > 0.0 && t < 1.0 {
                cuts[count] = t;
                count += 1;
            }
        }
    }
    cuts[count] = 1.0;
    if count == 3 && cuts[1] > cuts[2] {
        cuts.swap(1, 2);
    }
    for c in 0..count {
        let (p0, p1) = (a + e * cuts[c], a + e * cuts[c + 1]);
        segment_moments(density, rule, origin, p0, p1, true, domain, &mut s, &mut m)?;
    }
    Some((s, m))
}

/// Adds `S` and `M` of the segment `a → b` to `s`, `m`, by Gauss–Legendre on pieces no longer
/// than the density's length scale.
#[allow(clippy::too_many_arguments)]
fn segment_moments<D: Density>(
    density: &D,
    rule: &EdgeRule,
    origin: DVec2,
    a: DVec2,
    b: DVec2,
    periodic: bool,
    domain: &Domain<'_>,
    s: &mut [f64; 3],
    m: &mut DVec2,
) -> Option<()> {
    let e = b - a;
    let len = e.length();
    let scale = density.length_scale();
    let mut pieces = 1usize;
    while pieces < MAX_EDGE_PIECES && len > scale * pieces as f64 {
        pieces *= 2;
    }
    let step = e / pieces as f64;
    let w_len = len / pieces as f64;
    // A piece's nodes go to the density at once (`Density::values`, SIMD lanes for ρ1, ρ2).
    let order = rule.order;
    let mut local = [DVec2::ZERO; MAX_ORDER];
    let (mut xs, mut ys, mut rho) = ([0.0; MAX_ORDER], [0.0; MAX_ORDER], [0.0; MAX_ORDER]);
    for p in 0..pieces {
        let o = a + step * p as f64;
        for q in 0..order {
            let u = o + step * rule.nodes[q];
            let x = if periodic {
                domain.project(origin + u)
            } else {
                origin + u
            };
            (local[q], xs[q], ys[q]) = (u, x.x, x.y);
        }
        density.values(&xs[..order], &ys[..order], &mut rho[..order]);
        for q in 0..order {
            let (u, rho) = (local[q], rho[q]);
            if !(rho >= 0.0 && rho.is_finite()) {
                return None;
            }
            let w = rule.weights[q] * rho * w_len;
            s[0] += w * u.x * u.x;
            s[1] += w * u.x * u.y;
            s[2] += w * u.y * u.y;
            *m += u * w;
        }
    }
    Some(())
}

/// Energy, gradient and the sparse Hessian (into `hessian`) of `sites`: [`evaluate`](crate::energy::evaluate), with
/// the Hessian assembled from the cells' edges as they are computed.
///
/// # Errors
/// As [`evaluate`](crate::energy::evaluate); [`Error::TooManySites`] if `hessian` holds fewer
/// sites, [`Error::CellTooComplex`] if a cell had more fragments than it can show
/// ([`Cell::fragments_complete`]), [`Error::BadDensity`] if ρ is negative or not finite on an
/// edge. On error `hessian` holds no meaningful values.
///
/// # Examples
/// ```
/// use gersho_core::{evaluate_hessian, Domain, Hessian, QuadratureRule, Uniform, Workspace};
/// let sites = [0.25, 0.25, 0.75, 0.25, 0.25, 0.75, 0.75, 0.75];
/// let (mut f, mut u) = (vec![0.0; Workspace::f64_len(4)], vec![0; Workspace::u32_len(4)]);
/// let mut ws = Workspace::new(&mut f, &mut u);
/// let (mut hf, mut hu) = (vec![0.0; Hessian::f64_len(4)], vec![0; Hessian::u32_len(4)]);
/// let mut h = Hessian::new(&mut hf, &mut hu);
/// let mut grad = [0.0; 8];
/// evaluate_hessian(&Domain::unit(), &Uniform, &QuadratureRule::default(), &sites, &mut ws, &mut grad, &mut h)?;
/// // Four squares of side 1/2: each site has two neighbours, and H is positive definite here.
/// assert_eq!(h.row(0).0.len(), 2);
/// let d = h.diagonal(0);
/// assert!(d[0] > 0.0 && d[0] * d[2] > d[1] * d[1]);
/// # Ok::<(), gersho_core::Error>(())
/// ```
pub fn evaluate_hessian<D: Density>(
    domain: &Domain<'_>,
    density: &D,
    rule: &QuadratureRule,
    sites: &[f64],
    ws: &mut Workspace<'_>,
    grad: &mut [f64],
    hessian: &mut Hessian<'_>,
) -> Result<Evaluation, Error> {
    let n = sites.len() / 2;
    // `symmetrize` marks columns in their top bit.
    if n > hessian.capacity || n >= 1 << 31 {
        return Err(Error::TooManySites {
            n,
            capacity: hessian.capacity.min((1 << 31) - 1),
        });
    }
    let mut edge_rule = EdgeRule {
        nodes: [0.0; MAX_ORDER],
        weights: [0.0; MAX_ORDER],
        order: rule.order(),
    };
    if !D::UNIFORM {
        gauss_legendre_unit(
            edge_rule.order,
            &mut edge_rule.nodes,
            &mut edge_rule.weights,
        );
    }
    hessian.n = 0;
    hessian.used = 0;
    hessian.indefinite = 0;
    let period = domain.period();
    let mut used = 0usize;
    let mut rows = 0usize;
    let mut failed: Option<Error> = None;
    let e = {
        let parts = hessian.split();
        let Parts {
            diag,
            inv,
            blocks,
            start,
            site,
            row_of,
            cols,
        } = parts;
        let visit = |cell: &Cell<'_>| {
            if failed.is_some() {
                return;
            }
            let i = cell.site;
            if !cell.fragments_complete {
                failed = Some(Error::CellTooComplex { site: i });
                return;
            }
            let first = used;
            let mut count = 0usize;
            for &j in cell.neighbours() {
                if j as usize == i {
                    continue;
                }
                if first + count == cols.len() {
                    failed = Some(Error::NeighbourPoolFull { site: i });
                    return;
                }
                cols[first + count] = j;
                blocks[4 * (first + count)..4 * (first + count + 1)].fill(0.0);
                count += 1;
            }
            let row_cols = &cols[first..first + count];
            let row_blocks = &mut blocks[4 * first..4 * (first + count)];
            let x_i = cell.position;
            // The diagonal as a full 2×2 (row-major) while edges are added.
            let mut d = [0.0f64; 4];
            cell.for_each_edge(|a, b, label| {
                if failed.is_some() || !is_site_label(label) {
                    return;
                }
                let j = label as usize;
                let k = row_cols.iter().position(|&c| c == label);
                if j != i && k.is_none() {
                    // Rounding debris, not a neighbour relation (see `Cell::neighbours`):
                    // its contribution is of the order of its length, i.e. rounding.
                    return;
                }
                let x_j = DVec2::new(sites[2 * j], sites[2 * j + 1]);
                let mut y = x_j - x_i;
                if let Some(p) = period {
                    // The image behind this edge: the reflection of the site in the edge's
                    // line, to the nearest whole period (exact positions, not the clipped
                    // vertices, give the offset; the shift added as the cells add it).
                    let e = b - a;
                    let t = -a.dot(e) / e.length_squared().max(f64::MIN_POSITIVE);
                    let r = (a + e * t) * 2.0;
                    let k = (r - y) / p;
                    let shift = DVec2::new(libm::round(k.x) * p.x, libm::round(k.y) * p.y);
                    y = image_offset(x_j, shift, x_i);
                }
                let dist = y.length();
                if dist.is_nan() || dist <= 0.0 {
                    return;
                }
                let Some((s, m)) = edge_moments(density, &edge_rule, domain, x_i, a, b) else {
                    failed = Some(Error::BadDensity { site: i });
                    return;
                };
                let c = 2.0 / dist;
                d[0] -= c * s[0];
                d[1] -= c * s[1];
                d[2] -= c * s[1];
                d[3] -= c * s[2];
                // (2/d)(S − M yᵀ), row-major.
                let blk = [
                    c * (s[0] - m.x * y.x),
                    c * (s[1] - m.x * y.y),
                    c * (s[1] - m.y * y.x),
                    c * (s[2] - m.y * y.y),
                ];
                match k {
                    Some(k) => {
                        for q in 0..4 {
                            row_blocks[4 * k + q] += blk[q];
                        }
                    }
                    None => {
                        // An edge to an image of the site itself: both sides move with x_i.
                        for q in 0..4 {
                            d[q] += blk[q];
                        }
                    }
                }
            });
            // Everything is stored by row (sequential writes); only the row of the site is
            // scattered (see `energy`: a scattered store per array per cell stalls the loop).
            let mass = cell.moments.mass;
            let k = rows;
            diag[3 * k] = d[0] + 2.0 * mass;
            diag[3 * k + 1] = 0.5 * (d[1] + d[2]);
            diag[3 * k + 2] = d[3] + 2.0 * mass;
            // The mass, for the preconditioner's fallback below.
            inv[3 * k] = mass;
            start[k] = first as u32;
            site[k] = i as u32;
            row_of[i] = k as u32;
            rows += 1;
            used = first + count;
            start[rows] = used as u32;
        };
        evaluate_with(domain, density, rule, sites, ws, grad, visit)
    };
    let e = e?;
    if let Some(err) = failed {
        return Err(err);
    }
    hessian.n = n;
    hessian.used = used;
    let mean_mass = e.mass / n as f64;
    let Parts {
        diag,
        inv,
        blocks,
        start,
        site,
        row_of,
        cols,
    } = hessian.split();
    symmetrize(n, blocks, start, site, row_of, cols);
    let mut indefinite = 0;
    for k in 0..n {
        let (a, b, c) = (diag[3 * k], diag[3 * k + 1], diag[3 * k + 2]);
        let det = a * c - b * b;
        let q = &mut inv[3 * k..3 * k + 3];
        // Safely positive definite: both eigenvalues above 1e-3 of the trace's scale.
        if a > 0.0 && c > 0.0 && det > 1e-6 * (a + c) * (a + c) && det.is_finite() {
            q[0] = c / det;
            q[1] = -b / det;
            q[2] = a / det;
        } else {
            indefinite += 1;
            let scale = 0.5 / q[0].max(1e-9 * mean_mass).max(f64::MIN_POSITIVE);
            q[0] = scale;
            q[1] = 0.0;
            q[2] = scale;
        }
    }
    hessian.indefinite = indefinite;
    Ok(e)
}

/// Averages each block with the transpose of its partner (`H_ij ← (H_ij + H_jiᵀ)/2`) and
/// zeroes blocks that have none, so `H` is exactly symmetric.
///
/// Each pair is matched once, from the row stored later, looking back at its partner's row:
/// rows are stored in the cells' (spatial) order, so that row is near in memory and was
/// touched recently. Matched entries are marked in the top bit of their column until the
/// final pass, which zeroes the unmatched ones.
fn symmetrize(
    n: usize,
    blocks: &mut [f64],
    start: &[u32],
    site: &[u32],
    row_of: &[u32],
    cols: &mut [u32],
) {
    const MARK: u32 = 1 << 31;
    for r in 0..n {
        let i = site[r];
        for k in start[r] as usize..start[r + 1] as usize {
            let rj = row_of[(cols[k] & !MARK) as usize] as usize;
            if rj > r {
                continue;
            }
            let (sj, ej) = (start[rj] as usize, start[rj + 1] as usize);
            let Some(kk) = cols[sj..ej].iter().position(|&c| c == i).map(|p| sj + p) else {
                continue;
            };
            let a = [
                blocks[4 * k],
                blocks[4 * k + 1],
                blocks[4 * k + 2],
                blocks[4 * k + 3],
            ];
            let b = [
                blocks[4 * kk],
                blocks[4 * kk + 1],
                blocks[4 * kk + 2],
                blocks[4 * kk + 3],
            ];
            // H_ij = (A + Bᵀ)/2, H_ji = H_ijᵀ.
            let h = [
                0.5 * (a[0] + b[0]),
                0.5 * (a[1] + b[2]),
                0.5 * (a[2] + b[1]),
                0.5 * (a[3] + b[3]),
            ];
            blocks[4 * k..4 * k + 4].copy_from_slice(&h);
            blocks[4 * kk..4 * kk + 4].copy_from_slice(&[h[0], h[2], h[1], h[3]]);
            cols[k] |= MARK;
            cols[kk] |= MARK;
        }
    }
    let used = start[n] as usize;
    for k in 0..used {
        if cols[k] & MARK == 0 {
            blocks[4 * k..4 * k + 4].fill(0.0);
        }
        cols[k] &= !MARK;
    }
}
