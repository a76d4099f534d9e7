//! Lattices with known energies and topology: the hexagon pattern at its global minimum, the
//! periodic hexagonal lattice, and square lattices (co-circular Voronoi vertices).

use gersho_core::{Domain, HexPattern, PeriodicDomain, Uniform};
use gersho_tests::{eval, hexpat_centres, rel, sorted, Eval};

const SQRT3: f64 = 1.732_050_807_568_877_2;
/// Energy of a regular hexagon of side 1 about its centre: 5√3/8.
const HEX_ENERGY: f64 = 5.0 * SQRT3 / 8.0;

fn valence(r: &Eval, i: usize) -> usize {
    r.neighbours[i].len()
}

/// (a) hexpat 20×20, one site per hexagon centre: F = n·5√3/8, every interior cell a hexagon
/// with 6 neighbours (its lattice neighbours), no irregular interior site.
#[test]
fn hexpat_global_minimum() {
    for (cols, rows) in [(20, 20), (30, 30), (5, 3), (2, 1), (1, 1)] {
        hexpat_centres_are_optimal(cols, rows);
    }
}

fn hexpat_centres_are_optimal(cols: usize, rows: usize) {
    let pattern = HexPattern::new(cols as u32, rows as u32).unwrap();
    let domain = Domain::HexPattern(pattern);
    let mut sites = Vec::new();
    for r in 0..rows as i64 {
        for c in 0..cols as i64 {
            let p = pattern.centre(c, r);
            sites.extend([p.x, p.y]);
        }
    }
    // The core's centres are SPEC's (rebuilt independently here).
    let mine = hexpat_centres(cols, rows);
    for (k, q) in mine.iter().enumerate() {
        let p = (sites[2 * k], sites[2 * k + 1]);
        assert!(
            (p.0 - q.x).abs() < 1e-12 && (p.1 - q.y).abs() < 1e-12,
            "centre {k}: core {p:?}, SPEC {q:?}"
        );
    }
    let n = cols * rows;
    let res = eval(&domain, &Uniform, &sites);
    let want = n as f64 * HEX_ENERGY;
    assert!(
        rel(res.e.energy, want) <= 1e-12,
        "{cols}x{rows}: F = {} vs n·5√3/8 = {want} (rel {:.3e})",
        res.e.energy,
        rel(res.e.energy, want)
    );
    for i in 0..n {
        assert!(
            rel(res.energies[i], HEX_ENERGY) <= 1e-12,
            "cell {i}: energy {} vs 5√3/8",
            res.energies[i]
        );
        assert!(rel(res.masses[i], 1.5 * SQRT3) <= 1e-12, "cell {i} mass");
    }
    assert_eq!(res.e.interior_irregular, 0);
    // Interior (cell off the zig-zag border) ⇔ all six lattice neighbours exist.
    let mut interior = 0;
    for i in 0..n {
        let lattice: Vec<u32> = (0..n)
            .filter(|&j| j != i && (mine[j] - mine[i]).length() < SQRT3 + 1e-9)
            .map(|j| j as u32)
            .collect();
        let is_interior = lattice.len() == 6;
        assert_eq!(
            res.boundary[i],
            !is_interior,
            "site {i}: touches_boundary {} with {} lattice neighbours",
            res.boundary[i],
            lattice.len()
        );
        // Every cell, interior or not, neighbours exactly its lattice neighbours.
        assert_eq!(sorted(&res.neighbours[i]), lattice, "site {i}");
        if is_interior {
            interior += 1;
            assert_eq!(valence(&res, i), 6, "interior site {i}");
        }
    }
    assert_eq!(interior, cols.saturating_sub(2) * rows.saturating_sub(2));
    assert_eq!(res.e.boundary_sites, n - interior);
}

fn periodic_hex_lattice(
    m: usize,
    r: usize,
    s: f64,
    offset: (f64, f64),
) -> (Domain<'static>, Vec<f64>) {
    let w = m as f64 * SQRT3 * s;
    let h = 1.5 * r as f64 * s;
    let domain = Domain::Periodic(PeriodicDomain::new(w, h).unwrap());
    let mut sites = Vec::new();
    for j in 0..r {
        for i in 0..m {
            let shift = if j % 2 == 1 { 0.5 * SQRT3 * s } else { 0.0 };
            sites.push(i as f64 * SQRT3 * s + shift + offset.0);
            sites.push(j as f64 * 1.5 * s + offset.1);
        }
    }
    (domain, sites)
}

/// (b) The perfect hexagonal lattice on the torus W = M√3·s, H = 1.5R·s: F = n·5√3/8·s⁴ and
/// every site has valence 6.
#[test]
fn periodic_hexagonal_lattice() {
    for (m, r, s, off) in [
        (8, 10, 0.1, (0.013, 0.021)),
        (8, 10, 0.1, (0.0, 0.0)),
        (5, 4, 1.0, (0.3, 0.7)),
        (30, 24, 0.01, (0.004, 0.001)),
    ] {
        let (domain, sites) = periodic_hex_lattice(m, r, s, off);
        let n = m * r;
        let res = eval(&domain, &Uniform, &sites);
        let want = n as f64 * HEX_ENERGY * s.powi(4);
        assert!(
            rel(res.e.energy, want) <= 1e-12,
            "M={m} R={r} s={s}: F = {} vs {want} (rel {:.3e})",
            res.e.energy,
            rel(res.e.energy, want)
        );
        assert!(rel(res.e.mass, domain.area()) <= 1e-12);
        assert_eq!(res.e.boundary_sites, 0, "M={m} R={r}");
        assert_eq!(res.e.interior_irregular, 0, "M={m} R={r}");
        for i in 0..n {
            assert_eq!(
                valence(&res, i),
                6,
                "M={m} R={r} s={s}: site {i} has neighbours {:?}",
                res.neighbours[i]
            );
            assert!(!res.neighbours[i].contains(&(i as u32)));
        }
    }
}

/// (c) The k×k square lattice of cell centres in `unit`: F = n·(1/k)⁴/6, interior sites have
/// exactly their 4 axis neighbours (the co-circular Voronoi vertices make no diagonal edge),
/// so every interior site is irregular.
#[test]
fn square_lattice_unit() {
    for k in [10usize, 7, 31] {
        let mut sites = Vec::new();
        for j in 0..k {
            for i in 0..k {
                sites.push((i as f64 + 0.5) / k as f64);
                sites.push((j as f64 + 0.5) / k as f64);
            }
        }
        let n = k * k;
        let res = eval(&Domain::unit(), &Uniform, &sites);
        let want = n as f64 * (1.0 / k as f64).powi(4) / 6.0;
        assert!(
            rel(res.e.energy, want) <= 1e-13,
            "k={k}: F = {} vs {want} (rel {:.3e})",
            res.e.energy,
            rel(res.e.energy, want)
        );
        let mut interior = 0;
        for j in 0..k {
            for i in 0..k {
                let s = j * k + i;
                let inner = i > 0 && j > 0 && i + 1 < k && j + 1 < k;
                assert_eq!(res.boundary[s], !inner, "k={k}: site ({i},{j})");
                let mut axis = Vec::new();
                if j > 0 {
                    axis.push((s - k) as u32);
                }
                if i > 0 {
                    axis.push((s - 1) as u32);
                }
                if i + 1 < k {
                    axis.push((s + 1) as u32);
                }
                if j + 1 < k {
                    axis.push((s + k) as u32);
                }
                assert_eq!(
                    sorted(&res.neighbours[s]),
                    axis,
                    "k={k}: site ({i},{j}) must neighbour its axis neighbours only"
                );
                if inner {
                    interior += 1;
                    assert_eq!(valence(&res, s), 4);
                }
            }
        }
        assert_eq!(interior, (k - 2) * (k - 2));
        assert_eq!(res.e.interior_irregular, interior, "k={k}");
        assert_eq!(res.e.boundary_sites, n - interior, "k={k}");
    }
}

/// The square lattice on the periodic unit square: valence 4 everywhere, F = n·(1/k)⁴/6.
#[test]
fn square_lattice_periodic() {
    let k = 10usize;
    let domain = Domain::Periodic(PeriodicDomain::new(1.0, 1.0).unwrap());
    let mut sites = Vec::new();
    for j in 0..k {
        for i in 0..k {
            sites.push(i as f64 / k as f64 + 0.03);
            sites.push(j as f64 / k as f64 + 0.01);
        }
    }
    let res = eval(&domain, &Uniform, &sites);
    let n = k * k;
    let want = n as f64 * (1.0 / k as f64).powi(4) / 6.0;
    assert!(rel(res.e.energy, want) <= 1e-13, "F = {}", res.e.energy);
    for s in 0..n {
        let (i, j) = (s % k, s / k);
        let mut axis = vec![
            (j * k + (i + 1) % k) as u32,
            (j * k + (i + k - 1) % k) as u32,
            (((j + 1) % k) * k + i) as u32,
            (((j + k - 1) % k) * k + i) as u32,
        ];
        axis.sort_unstable();
        assert_eq!(sorted(&res.neighbours[s]), axis, "site ({i},{j})");
    }
    assert_eq!(res.e.boundary_sites, 0);
    assert_eq!(res.e.interior_irregular, n);
}
