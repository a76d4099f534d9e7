//! Topology and quality figures: the dual mesh of a random CVT is the part of the Delaunay
//! triangulation (by `delaunator`) whose circumcentres lie in Ω; the periodic hexagonal
//! lattice is all regular with 60° triangles; a square lattice has no diagonals.

use std::collections::BTreeSet;

use gersho_core::topology::{for_each_dual_triangle, quality, smallest_angle, ANGLE_BINS};
use gersho_core::{evaluate, DVec2, Domain, PeriodicDomain, QuadratureRule, Uniform, Workspace};
use gersho_tests::random_sites;

const SQRT3: f64 = 1.732_050_807_568_877_2;

/// Evaluates and returns the dual triangles (as sorted triples) and the quality figures.
fn dual(domain: &Domain<'_>, sites: &[f64]) -> (Vec<[u32; 3]>, gersho_core::Quality) {
    let n = sites.len() / 2;
    let mut f = vec![0.0; Workspace::f64_len(n)];
    let mut u = vec![0; Workspace::u32_len(n)];
    let mut g = vec![0.0; 2 * n];
    let mut ws = Workspace::new(&mut f, &mut u);
    evaluate(
        domain,
        &Uniform,
        &QuadratureRule::default(),
        sites,
        &mut ws,
        &mut g,
    )
    .unwrap();
    let mut tris = Vec::new();
    for_each_dual_triangle(domain, sites, &ws, |t| {
        // Counter-clockwise and the first index smallest.
        assert!(t[0] < t[1] && t[0] < t[2], "{t:?}");
        let p = |i: u32| DVec2::new(sites[2 * i as usize], sites[2 * i as usize + 1]);
        if domain.period().is_none() {
            assert!(
                (p(t[1]) - p(t[0])).perp_dot(p(t[2]) - p(t[0])) > 0.0,
                "{t:?}"
            );
        }
        tris.push(t);
    });
    (tris, quality(domain, sites, &ws))
}

fn circumcentre(a: DVec2, b: DVec2, c: DVec2) -> DVec2 {
    let (b, c) = (b - a, c - a);
    let d = 2.0 * b.perp_dot(c);
    a + DVec2::new(
        c.y * b.length_squared() - b.y * c.length_squared(),
        b.x * c.length_squared() - c.x * b.length_squared(),
    ) / d
}

#[test]
fn dual_mesh_is_the_delaunay_part_with_circumcentres_inside() {
    for (domain, n, seed) in [(Domain::unit(), 400, 1), (Domain::oct(), 300, 2)] {
        let sites = random_sites(&domain, n, seed);
        let (tris, q) = dual(&domain, &sites);
        let mine: BTreeSet<[u32; 3]> = tris
            .iter()
            .map(|t| {
                let mut s = *t;
                s.sort();
                s
            })
            .collect();
        assert_eq!(mine.len(), tris.len(), "a triangle was reported twice");
        let points: Vec<delaunator::Point> = sites
            .chunks_exact(2)
            .map(|p| delaunator::Point { x: p[0], y: p[1] })
            .collect();
        let del = delaunator::triangulate(&points);
        let p = |i: usize| DVec2::new(sites[2 * i], sites[2 * i + 1]);
        let mut delaunay = BTreeSet::new();
        let mut must = 0;
        for t in del.triangles.chunks_exact(3) {
            let mut s = [t[0] as u32, t[1] as u32, t[2] as u32];
            s.sort();
            delaunay.insert(s);
            let c = circumcentre(p(t[0]), p(t[1]), p(t[2]));
            let margin = 1e-9;
            let well_inside = domain.contains(c)
                && [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)]
                    .iter()
                    .all(|&(dx, dy)| domain.contains(c + DVec2::new(dx, dy) * margin));
            if well_inside {
                must += 1;
                assert!(mine.contains(&s), "Delaunay triangle {s:?} missing");
            }
        }
        for t in &mine {
            assert!(delaunay.contains(t), "{t:?} is not a Delaunay triangle");
        }
        assert!(must > n, "too few checked triangles");
        assert_eq!(q.triangles, tris.len());
        assert_eq!(q.angle_histogram.iter().sum::<usize>(), q.triangles);
        assert!(q.min_angle > 0.0 && q.min_angle <= q.mean_min_angle);
        assert!(q.mean_min_angle <= 60.0);
        assert!(q.regular <= q.interior && q.interior < n);
        assert!(q.energy_spread > 0.0);
    }
}

#[test]
fn periodic_hexagonal_lattice_is_all_regular() {
    let (m, r, s) = (8usize, 10usize, 0.1);
    let domain =
        Domain::Periodic(PeriodicDomain::new(m as f64 * SQRT3 * s, 1.5 * r as f64 * s).unwrap());
    let mut sites = Vec::new();
    for j in 0..r {
        for i in 0..m {
            let shift = if j % 2 == 1 { 0.5 * SQRT3 * s } else { 0.0 };
            sites.extend([
                i as f64 * SQRT3 * s + shift + 0.013,
                j as f64 * 1.5 * s + 0.021,
            ]);
        }
    }
    let n = m * r;
    let (tris, q) = dual(&domain, &sites);
    assert_eq!(q.interior, n);
    assert_eq!(q.regular, n);
    assert_eq!(q.irregular(), 0);
    // A triangulation of the torus: 2n triangles (Euler characteristic 0).
    assert_eq!(tris.len(), 2 * n);
    assert!((q.min_angle - 60.0).abs() < 1e-9, "{}", q.min_angle);
    assert_eq!(q.angle_histogram[ANGLE_BINS - 1], 2 * n);
    assert!(q.energy_spread < 1e-12);
    for t in &tris {
        assert!((smallest_angle(&domain, &sites, *t) - 60.0).abs() < 1e-9);
    }
}

#[test]
fn square_lattice_has_no_diagonals() {
    let k = 6;
    let mut sites = Vec::new();
    for j in 0..k {
        for i in 0..k {
            sites.extend([(i as f64 + 0.5) / k as f64, (j as f64 + 0.5) / k as f64]);
        }
    }
    let (tris, q) = dual(&Domain::unit(), &sites);
    assert!(tris.is_empty(), "{tris:?}");
    assert_eq!(q.interior, (k - 2) * (k - 2));
    assert_eq!(q.regular, 0);
    assert_eq!(q.min_angle, 0.0);
}
