//! Shared test helpers and reference implementations.
//!
//! The brute-force reference ([`reference_cells`]) shares no code with the core: every cell
//! starts as the whole domain (or the periodic box around its site, or the plane), is cut by
//! the bisector of *every* other site (and, on the torus, every image that can matter) with a
//! plain Sutherland–Hodgman clipper without any tolerance, and its moments come from a
//! triangle fan rather than the core's Green's-theorem sums. The named domains are rebuilt
//! here from SPEC §2, not read from the core.

pub mod fuzzing;

use std::collections::BTreeMap;

use gersho_core::sampling::uniform_sites;
use gersho_core::{evaluate, DVec3, Density, Domain, Error, Evaluation, QuadratureRule, Workspace};
pub use gersho_core::{DVec2, HexPattern, PeriodicDomain};
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

const SQRT3: f64 = 1.732_050_807_568_877_2;

/// `n` sites uniform in `domain`, from the core's sampler and a seeded xoshiro256++.
pub fn random_sites(domain: &Domain<'_>, n: usize, seed: u64) -> Vec<f64> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut out = vec![0.0; 2 * n];
    uniform_sites(domain, &mut rng, &mut out);
    out
}

/// A tiny deterministic generator for test inputs (jitter, perturbations), independent of the
/// core's sampler: uniform in `[0, 1)`.
pub struct Lcg(u64);

impl Lcg {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Lcg(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03)
    }

    /// The next number in `[0, 1)`.
    pub fn next_f64(&mut self) -> f64 {
        // splitmix64
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

/// Everything one evaluation leaves behind, copied out of the workspace.
#[derive(Clone, Debug)]
pub struct Eval {
    /// The evaluation's figures.
    pub e: Evaluation,
    /// The gradient, `2n` values.
    pub grad: Vec<f64>,
    /// Cell masses.
    pub masses: Vec<f64>,
    /// Cell energies.
    pub energies: Vec<f64>,
    /// First moments about the sites.
    pub firsts: Vec<DVec2>,
    /// Neighbour lists, in the core's order.
    pub neighbours: Vec<Vec<u32>>,
    /// Boundary flags.
    pub boundary: Vec<bool>,
    /// Mean spokes (Lu's `w_i`).
    pub spokes: Vec<f64>,
}

/// Evaluates `sites` with `rule` in a fresh, exactly sized workspace.
///
/// # Errors
/// The core's error.
pub fn try_eval_rule<D: Density>(
    domain: &Domain<'_>,
    density: &D,
    rule: &QuadratureRule,
    sites: &[f64],
) -> Result<Eval, Error> {
    let n = sites.len() / 2;
    let mut f = vec![0.0; Workspace::f64_len(n.max(1))];
    let mut u = vec![0u32; Workspace::u32_len(n.max(1))];
    let mut ws = Workspace::new(&mut f, &mut u);
    let mut grad = vec![0.0; sites.len()];
    let e = evaluate(domain, density, rule, sites, &mut ws, &mut grad)?;
    Ok(Eval {
        e,
        grad,
        masses: ws.masses().to_vec(),
        energies: ws.cell_energies().to_vec(),
        firsts: (0..n)
            .map(|i| {
                let (x, y) = ws.first_moment(i);
                DVec2::new(x, y)
            })
            .collect(),
        neighbours: (0..n).map(|i| ws.neighbours(i).to_vec()).collect(),
        boundary: (0..n).map(|i| ws.touches_boundary(i)).collect(),
        spokes: (0..n).map(|i| ws.mean_spoke(i)).collect(),
    })
}

/// [`try_eval_rule`] with the default rule, panicking on error.
pub fn eval<D: Density>(domain: &Domain<'_>, density: &D, sites: &[f64]) -> Eval {
    eval_rule(domain, density, &QuadratureRule::default(), sites)
}

/// [`try_eval_rule`], panicking on error.
pub fn eval_rule<D: Density>(
    domain: &Domain<'_>,
    density: &D,
    rule: &QuadratureRule,
    sites: &[f64],
) -> Eval {
    match try_eval_rule(domain, density, rule, sites) {
        Ok(e) => e,
        Err(err) => panic!("evaluation failed: {err:?} ({err})"),
    }
}

/// What lies behind an edge of a reference cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Edge {
    /// The bisector with this site (or one of its periodic images).
    Site(usize),
    /// The domain boundary.
    Boundary,
    /// A seam between two pieces of a non-convex domain.
    Seam,
}

/// A domain as the reference sees it, built from SPEC §2.
#[derive(Clone, Debug)]
pub enum RefDomain {
    /// A convex polygon, counter-clockwise.
    Convex(Vec<DVec2>),
    /// `[0, W) × [0, H)` with opposite sides identified.
    Periodic {
        /// Width.
        w: f64,
        /// Height.
        h: f64,
    },
    /// A union of disjoint convex pieces, each with a label per edge.
    Pieces(Vec<Vec<(DVec2, Edge)>>),
}

impl RefDomain {
    /// The axis-aligned rectangle `[x0, x1] × [y0, y1]`.
    pub fn rectangle(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        RefDomain::Convex(vec![
            DVec2::new(x0, y0),
            DVec2::new(x1, y0),
            DVec2::new(x1, y1),
            DVec2::new(x0, y1),
        ])
    }

    /// `unit`: `[0,1]²`.
    pub fn unit() -> Self {
        Self::rectangle(0.0, 0.0, 1.0, 1.0)
    }

    /// `sq1`: `[−1,1]²`.
    pub fn sq1() -> Self {
        Self::rectangle(-1.0, -1.0, 1.0, 1.0)
    }

    /// `sq2`: `[−2,2]²`.
    pub fn sq2() -> Self {
        Self::rectangle(-2.0, -2.0, 2.0, 2.0)
    }

    /// `oct`: the regular octagon of circumradius 2 centred at 0.
    pub fn oct() -> Self {
        RefDomain::Convex(
            (0..8)
                .map(|k| {
                    let a = k as f64 * std::f64::consts::FRAC_PI_4;
                    DVec2::new(2.0 * a.cos(), 2.0 * a.sin())
                })
                .collect(),
        )
    }

    /// `hex`: vertices `(±2, 0)`, `(±1, ±√3)`.
    pub fn hex() -> Self {
        RefDomain::Convex(vec![
            DVec2::new(2.0, 0.0),
            DVec2::new(1.0, SQRT3),
            DVec2::new(-1.0, SQRT3),
            DVec2::new(-2.0, 0.0),
            DVec2::new(-1.0, -SQRT3),
            DVec2::new(1.0, -SQRT3),
        ])
    }

    /// `hexpat cols×rows`: pointy-top hexagons of side 1, odd rows shifted right by √3/2, the
    /// bounding box centred at the origin.
    pub fn hexpat(cols: usize, rows: usize) -> Self {
        let centres = hexpat_centres(cols, rows);
        let corner = |k: usize| {
            let a = std::f64::consts::FRAC_PI_6 * (2 * k) as f64 - std::f64::consts::FRAC_PI_6;
            DVec2::new(a.cos(), a.sin())
        };
        let pieces = centres
            .iter()
            .map(|&c| {
                (0..6)
                    .map(|k| {
                        let a = c + corner(k);
                        let b = c + corner(k + 1);
                        // Mirror the centre across the edge: another hexagon there ⇒ a seam.
                        let mirror = 2.0 * (0.5 * (a + b)) - c;
                        let seam = centres.iter().any(|&o| (o - mirror).length() < 1e-6);
                        (a, if seam { Edge::Seam } else { Edge::Boundary })
                    })
                    .collect()
            })
            .collect();
        RefDomain::Pieces(pieces)
    }

    /// The periodic rectangle `W × H`.
    pub fn periodic(w: f64, h: f64) -> Self {
        RefDomain::Periodic { w, h }
    }

    /// Area.
    pub fn area(&self) -> f64 {
        match self {
            RefDomain::Convex(v) => fan_moments(v).0,
            RefDomain::Periodic { w, h } => w * h,
            RefDomain::Pieces(p) => p
                .iter()
                .map(|piece| fan_moments(&piece.iter().map(|q| q.0).collect::<Vec<_>>()).0)
                .sum(),
        }
    }
}

/// Hexagon centres of `hexpat cols×rows`, row by row (index `row·cols + col`).
pub fn hexpat_centres(cols: usize, rows: usize) -> Vec<DVec2> {
    let half = 0.5 * SQRT3;
    let max_x = (cols as f64 - 1.0) * SQRT3 + half + if rows > 1 { half } else { 0.0 };
    let max_y = (rows as f64 - 1.0) * 1.5 + 1.0;
    let offset = DVec2::new(0.5 * (max_x - half), 0.5 * (max_y - 1.0));
    let mut out = Vec::with_capacity(cols * rows);
    for r in 0..rows {
        for c in 0..cols {
            let shift = if r % 2 == 1 { half } else { 0.0 };
            out.push(DVec2::new(c as f64 * SQRT3 + shift, r as f64 * 1.5) - offset);
        }
    }
    out
}

/// A domain of the core paired with its reference twin, by name.
pub fn named_domains() -> Vec<(&'static str, Domain<'static>, RefDomain)> {
    vec![
        ("unit", Domain::unit(), RefDomain::unit()),
        ("sq1", Domain::sq1(), RefDomain::sq1()),
        ("sq2", Domain::sq2(), RefDomain::sq2()),
        ("oct", Domain::oct(), RefDomain::oct()),
        ("hex", Domain::hex(), RefDomain::hex()),
        (
            "hexpat20x20",
            Domain::HexPattern(HexPattern::new(20, 20).expect("valid pattern")),
            RefDomain::hexpat(20, 20),
        ),
        (
            "periodic1x1",
            Domain::Periodic(PeriodicDomain::new(1.0, 1.0).expect("valid period")),
            RefDomain::periodic(1.0, 1.0),
        ),
        (
            "periodic2x0.7",
            Domain::Periodic(PeriodicDomain::new(2.0, 0.7).expect("valid period")),
            RefDomain::periodic(2.0, 0.7),
        ),
    ]
}

/// One reference cell, in coordinates relative to its site.
#[derive(Clone, Debug)]
pub struct RefCell {
    /// Convex fragments, counter-clockwise; each vertex carries the label of its outgoing edge.
    pub fragments: Vec<Vec<(DVec2, Edge)>>,
    /// Area.
    pub mass: f64,
    /// `∫(x − x_i)`.
    pub first: DVec2,
    /// `∫|x − x_i|²`.
    pub energy: f64,
    /// Total length of the edges behind each label.
    pub edge_length: BTreeMap<Edge, f64>,
}

impl RefCell {
    /// Sites sharing an edge longer than `min_len` with this cell.
    pub fn neighbours_longer_than(&self, min_len: f64) -> Vec<u32> {
        self.edge_length
            .iter()
            .filter_map(|(e, &l)| match e {
                Edge::Site(j) if l > min_len => Some(*j as u32),
                _ => None,
            })
            .collect()
    }

    /// Length of the cell's boundary edges.
    pub fn boundary_length(&self) -> f64 {
        self.edge_length
            .get(&Edge::Boundary)
            .copied()
            .unwrap_or(0.0)
    }
}

/// Sutherland–Hodgman: the part of `poly` with `n·x ≤ c`, no tolerance; new edges get `label`.
pub fn clip_half_plane(
    poly: &[(DVec2, Edge)],
    n: DVec2,
    c: f64,
    label: Edge,
) -> Vec<(DVec2, Edge)> {
    let len = poly.len();
    let mut out = Vec::with_capacity(len + 1);
    for k in 0..len {
        let (a, la) = poly[k];
        let b = poly[(k + 1) % len].0;
        let da = n.dot(a) - c;
        let db = n.dot(b) - c;
        if da <= 0.0 {
            if db > 0.0 {
                if da == 0.0 {
                    out.push((a, label));
                } else {
                    out.push((a, la));
                    out.push((a + (b - a) * (da / (da - db)), label));
                }
            } else {
                out.push((a, la));
            }
        } else if db < 0.0 {
            out.push((a + (b - a) * (da / (da - db)), la));
        }
    }
    if out.len() < 3 {
        out.clear();
    }
    out
}

/// Area, first moment and second moment (about the origin) of a convex polygon, by a triangle
/// fan from its first vertex: `∫_T x xᵀ = A/12 (Σ v vᵀ + s sᵀ)`, `s = Σ v`.
pub fn fan_moments(v: &[DVec2]) -> (f64, DVec2, f64) {
    let mut area = 0.0;
    let mut first = DVec2::ZERO;
    let mut second = 0.0;
    if v.len() < 3 {
        return (area, first, second);
    }
    let a = v[0];
    for k in 1..v.len() - 1 {
        let (b, c) = (v[k], v[k + 1]);
        let e1 = b - a;
        let e2 = c - a;
        let t = 0.5 * (e1.x * e2.y - e1.y * e2.x);
        let s = a + b + c;
        area += t;
        first += s * (t / 3.0);
        second += t / 12.0 * (a.length_squared() + b.length_squared() + c.length_squared())
            + t / 12.0 * s.length_squared();
    }
    (area, first, second)
}

fn finish_cell(fragments: Vec<Vec<(DVec2, Edge)>>) -> RefCell {
    let mut mass = 0.0;
    let mut first = DVec2::ZERO;
    let mut energy = 0.0;
    let mut edge_length = BTreeMap::new();
    for f in &fragments {
        let v: Vec<DVec2> = f.iter().map(|q| q.0).collect();
        let (a, m1, m2) = fan_moments(&v);
        mass += a;
        first += m1;
        energy += m2;
        for k in 0..f.len() {
            let l = (f[(k + 1) % f.len()].0 - f[k].0).length();
            *edge_length.entry(f[k].1).or_insert(0.0) += l;
        }
    }
    RefCell {
        fragments,
        mass,
        first,
        energy,
        edge_length,
    }
}

fn site(sites: &[f64], i: usize) -> DVec2 {
    DVec2::new(sites[2 * i], sites[2 * i + 1])
}

/// `q + shift − p` to within a rounding of the result, not of `q + shift` (whose rounding at
/// the period's magnitude turns the bisector of an image next to `p`): `q − p` and its
/// rounding error by Dekker's fast two-sum on the larger and smaller magnitude, each part
/// shifted separately.
fn shifted_offset(q: DVec2, shift: DVec2, p: DVec2) -> DVec2 {
    if shift == DVec2::ZERO {
        return q - p;
    }
    let component = |q: f64, s: f64, p: f64| {
        let (a, b) = if q.abs() >= p.abs() { (q, -p) } else { (-p, q) };
        let d = a + b;
        let error = b - (d - a);
        (d + s) + error
    };
    DVec2::new(component(q.x, shift.x, p.x), component(q.y, shift.y, p.y))
}

/// Cuts `poly` (relative to site `i`) by the bisector with every other site, shifted by `shifts`.
fn clip_by_all(
    mut poly: Vec<(DVec2, Edge)>,
    sites: &[f64],
    i: usize,
    shifts: &[DVec2],
) -> Vec<(DVec2, Edge)> {
    let p = site(sites, i);
    for j in 0..sites.len() / 2 {
        if j == i {
            continue;
        }
        for s in shifts {
            let u = shifted_offset(site(sites, j), *s, p);
            poly = clip_half_plane(&poly, u, 0.5 * u.length_squared(), Edge::Site(j));
            if poly.is_empty() {
                return poly;
            }
        }
    }
    poly
}

/// The brute-force restricted Voronoi cells of `sites` in `domain` (uniform density).
pub fn reference_cells(domain: &RefDomain, sites: &[f64]) -> Vec<RefCell> {
    let n = sites.len() / 2;
    let none = [DVec2::ZERO];
    (0..n)
        .map(|i| {
            let p = site(sites, i);
            match domain {
                RefDomain::Convex(v) => {
                    let start = v.iter().map(|&q| (q - p, Edge::Boundary)).collect();
                    finish_cell(vec![clip_by_all(start, sites, i, &none)])
                }
                RefDomain::Periodic { w, h } => {
                    // The cell lies in the box of half-sides W/2, H/2 (its own images' bisectors),
                    // so only images within twice the box's circumradius can cut it.
                    let reach = (w * w + h * h).sqrt();
                    let ka = (reach / w).ceil() as i64 + 1;
                    let kb = (reach / h).ceil() as i64 + 1;
                    let mut shifts = Vec::new();
                    for a in -ka..=ka {
                        for b in -kb..=kb {
                            shifts.push(DVec2::new(a as f64 * w, b as f64 * h));
                        }
                    }
                    let (hw, hh) = (0.5 * w, 0.5 * h);
                    let start = vec![
                        (DVec2::new(-hw, -hh), Edge::Site(i)),
                        (DVec2::new(hw, -hh), Edge::Site(i)),
                        (DVec2::new(hw, hh), Edge::Site(i)),
                        (DVec2::new(-hw, hh), Edge::Site(i)),
                    ];
                    finish_cell(vec![clip_by_all(start, sites, i, &shifts)])
                }
                RefDomain::Pieces(pieces) => {
                    let mut lo = DVec2::splat(f64::INFINITY);
                    let mut hi = DVec2::splat(f64::NEG_INFINITY);
                    for q in pieces.iter().flatten() {
                        lo = lo.min(q.0 - p);
                        hi = hi.max(q.0 - p);
                    }
                    let (lo, hi) = (lo - DVec2::ONE, hi + DVec2::ONE);
                    let start = vec![
                        (lo, Edge::Boundary),
                        (DVec2::new(hi.x, lo.y), Edge::Boundary),
                        (hi, Edge::Boundary),
                        (DVec2::new(lo.x, hi.y), Edge::Boundary),
                    ];
                    let plane_cell = clip_by_all(start, sites, i, &none);
                    let mut fragments = Vec::new();
                    for piece in pieces {
                        let mut f = plane_cell.clone();
                        for k in 0..piece.len() {
                            let (a, label) = piece[k];
                            let b = piece[(k + 1) % piece.len()].0;
                            let (a, b) = (a - p, b - p);
                            let e = b - a;
                            let normal = DVec2::new(e.y, -e.x);
                            f = clip_half_plane(&f, normal, normal.dot(a), label);
                            if f.is_empty() {
                                break;
                            }
                        }
                        if !f.is_empty() {
                            fragments.push(f);
                        }
                    }
                    finish_cell(fragments)
                }
            }
        })
        .collect()
}

/// Relative difference `|a − b| / |b|` (or `|a − b|` when `b` is 0).
pub fn rel(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        (a - b).abs()
    } else {
        ((a - b) / b).abs()
    }
}

/// Sorted copy.
pub fn sorted(v: &[u32]) -> Vec<u32> {
    let mut v = v.to_vec();
    v.sort_unstable();
    v
}

/// Per-cell tolerances of [`compare_with_reference`], relative to the totals.
pub const REFERENCE_TOL: f64 = 1e-10;

/// Compares the core's per-cell mass, energy, first moment, boundary flag and (optionally)
/// neighbour list under ρ ≡ 1 with the brute-force reference; returns the disagreements.
///
/// Masses are compared to `1e-10·Σm`, energies to `1e-10·ΣE`, first moments to
/// `1e-10·Σ√(m_i E_i)` (a bound of `Σ|first_i|`, by Cauchy–Schwarz). `neighbours`: `Exact`
/// asks for the set of sites sharing an edge longer than `1e-9`; `Sandwich` (for degenerate
/// inputs, where the core may drop edges of rounding size) asks for every edge longer than
/// `1e-9` and nothing without a positive-length edge.
pub fn compare_with_reference(
    domain: &Domain<'_>,
    reference: &RefDomain,
    sites: &[f64],
    neighbours: NeighbourCheck,
) -> Result<Vec<String>, Error> {
    let core = try_eval_rule(
        domain,
        &gersho_core::Uniform,
        &QuadratureRule::default(),
        sites,
    )?;
    let cells = reference_cells(reference, sites);
    let mut bad = Vec::new();
    let m_tot: f64 = cells.iter().map(|c| c.mass).sum();
    let e_tot: f64 = cells.iter().map(|c| c.energy).sum();
    let f_tot: f64 = cells.iter().map(|c| (c.mass * c.energy).sqrt()).sum();
    for (i, c) in cells.iter().enumerate() {
        let dm = (core.masses[i] - c.mass).abs();
        if dm > REFERENCE_TOL * m_tot {
            bad.push(format!(
                "site {i}: mass {} vs reference {} (|Δ|/Σm = {:.3e})",
                core.masses[i],
                c.mass,
                dm / m_tot
            ));
        }
        let de = (core.energies[i] - c.energy).abs();
        if de > REFERENCE_TOL * e_tot {
            bad.push(format!(
                "site {i}: energy {} vs reference {} (|Δ|/ΣE = {:.3e})",
                core.energies[i],
                c.energy,
                de / e_tot
            ));
        }
        let df = (core.firsts[i] - c.first).length();
        if df > REFERENCE_TOL * f_tot {
            bad.push(format!(
                "site {i}: first moment {:?} vs reference {:?} (|Δ|/Σ|f| = {:.3e})",
                core.firsts[i],
                c.first,
                df / f_tot
            ));
        }
        let mut got = sorted(&core.neighbours[i]);
        got.dedup();
        if got.len() != core.neighbours[i].len() {
            bad.push(format!(
                "site {i}: repeated neighbours {:?}",
                core.neighbours[i]
            ));
        }
        let ok = match neighbours {
            NeighbourCheck::Exact => {
                let want = c.neighbours_longer_than(1e-9);
                let boundary_ok = core.boundary[i] == (c.boundary_length() > 1e-9);
                if !boundary_ok {
                    bad.push(format!(
                        "site {i}: touches_boundary {} but reference boundary length {:e}",
                        core.boundary[i],
                        c.boundary_length()
                    ));
                }
                got == want
            }
            NeighbourCheck::Sandwich => {
                let must = c.neighbours_longer_than(1e-9);
                let may = c.neighbours_longer_than(0.0);
                must.iter().all(|j| got.contains(j)) && got.iter().all(|j| may.contains(j))
            }
            NeighbourCheck::None => true,
        };
        if !ok {
            bad.push(format!(
                "site {i}: neighbours {got:?} vs reference edges {:?}",
                c.edge_length
            ));
        }
    }
    Ok(bad)
}

/// How [`compare_with_reference`] checks neighbour lists.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NeighbourCheck {
    /// Exactly the sites with a shared edge longer than `1e-9`.
    Exact,
    /// Every edge longer than `1e-9`, and nothing the reference does not have at all.
    Sandwich,
    /// Not checked.
    None,
}

/// The unit square at z = 0 as an m × m grid of squares, each split into two triangles
/// (alternating diagonals), counter-clockwise seen from +z.
pub fn flat_square(m: usize) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let mut v = Vec::new();
    for j in 0..=m {
        for i in 0..=m {
            v.push(DVec3::new(i as f64 / m as f64, j as f64 / m as f64, 0.0));
        }
    }
    let id = |i: usize, j: usize| (j * (m + 1) + i) as u32;
    let mut t = Vec::new();
    for j in 0..m {
        for i in 0..m {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if (i + j) % 2 == 0 {
                t.push([a, b, c]);
                t.push([a, c, d]);
            } else {
                t.push([a, b, d]);
                t.push([b, c, d]);
            }
        }
    }
    (v, t)
}

/// A closed convex surface: the unit cube's faces split m × m, pushed onto the sphere of
/// radius 1 (outward orientation).
pub fn cube_sphere(m: usize) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let mut v: Vec<DVec3> = Vec::new();
    let mut t = Vec::new();
    let mut index = BTreeMap::new();
    let mut vertex = |p: DVec3, v: &mut Vec<DVec3>| -> u32 {
        // Cube-surface points are exact multiples of 1/m: key them by integers.
        let key = [0, 1, 2].map(|a| (p[a] * m as f64).round() as i64);
        *index.entry(key).or_insert_with(|| {
            v.push(p.normalize());
            (v.len() - 1) as u32
        })
    };
    for axis in 0..3 {
        for sign in [-1.0, 1.0] {
            // Face axis = sign; (u, w) spans it so that u × w points outward.
            let (ua, wa) = ((axis + 1) % 3, (axis + 2) % 3);
            let point = |a: usize, b: usize| {
                let mut p = DVec3::ZERO;
                p[axis] = sign * 0.5;
                p[ua] = -0.5 + a as f64 / m as f64;
                p[wa] = -0.5 + b as f64 / m as f64;
                p
            };
            for a in 0..m {
                for b in 0..m {
                    let q = [
                        point(a, b),
                        point(a + 1, b),
                        point(a + 1, b + 1),
                        point(a, b + 1),
                    ]
                    .map(|p| vertex(p, &mut v));
                    if sign > 0.0 {
                        t.push([q[0], q[1], q[2]]);
                        t.push([q[0], q[2], q[3]]);
                    } else {
                        t.push([q[0], q[2], q[1]]);
                        t.push([q[0], q[3], q[2]]);
                    }
                }
            }
        }
    }
    (v, t)
}

/// Jobs on the calling thread, the last first, claiming two threads: the order of the jobs
/// of a parallel evaluation reversed, without threads (for the fuzz harnesses, where a
/// thread per job would cost more than the evaluation).
pub struct Backwards;

impl gersho_core::Executor for Backwards {
    fn parallelism(&self) -> usize {
        2
    }

    fn for_each<T: Send, F: Fn(&mut T) + Sync>(&self, items: &mut [T], f: F) {
        items.iter_mut().rev().for_each(f);
    }
}

/// Everything a surface RVD evaluation leaves, as bits: the summary, every cell's mass,
/// first moment, energy, area, boundary flag and valence, and the dual triangles.
pub fn surface_fingerprint(
    summary: &gersho_core::surface::SurfaceSummary,
    ws: &gersho_core::surface::SurfaceWorkspace<'_>,
) -> Vec<u64> {
    let mut bits = vec![
        summary.n as u64,
        summary.energy.to_bits(),
        summary.mass.to_bits(),
        summary.area.to_bits(),
        summary.boundary_sites as u64,
        summary.interior_irregular as u64,
        summary.dual_triangles as u64,
    ];
    for i in 0..ws.len() {
        let first = ws.first_moment(i);
        bits.extend([
            ws.masses()[i].to_bits(),
            first.x.to_bits(),
            first.y.to_bits(),
            first.z.to_bits(),
            ws.cell_energies()[i].to_bits(),
            ws.areas()[i].to_bits(),
            ws.touches_boundary(i) as u64,
            ws.valence(i) as u64,
        ]);
    }
    for k in 0..ws.dual_triangle_count() {
        let ([a, b, c], t) = ws.dual_triangle(k);
        bits.extend([a, b, c, t].map(u64::from));
    }
    bits
}

/// `n` sites clustered the way CVTs of Lu's densities are, but more so: 85 % Gaussian around
/// a point of `domain` (σ = 3 % of its extent), the rest uniform, all inside `domain`. Their
/// bucket counts are uneven enough for the core to index them with its k-d tree.
pub fn clustered_sites(domain: &Domain<'_>, n: usize, seed: u64) -> Vec<f64> {
    let uniform = random_sites(domain, n, seed);
    let centre = (uniform[0], uniform[1]);
    let sigma = 0.03 * domain.extent();
    let mut lcg = Lcg::new(seed ^ 0x5eed);
    let mut out = Vec::with_capacity(2 * n);
    for k in 0..n {
        if k % 7 == 6 {
            out.extend_from_slice(&uniform[2 * k..2 * k + 2]);
            continue;
        }
        loop {
            // Box–Muller.
            let (a, b) = (lcg.next_f64().max(1e-300), lcg.next_f64());
            let r = sigma * (-2.0 * a.ln()).sqrt();
            let t = std::f64::consts::TAU * b;
            let p = (centre.0 + r * t.cos(), centre.1 + r * t.sin());
            if domain.contains(gersho_core::DVec2::new(p.0, p.1)) {
                out.extend_from_slice(&[p.0, p.1]);
                break;
            }
        }
    }
    out
}
