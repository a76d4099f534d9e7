//! General polygon domains (non-convex, with holes): mass, per-cell agreement with the
//! brute-force reference, typed errors, and the adapter's polygon files.

use gersho::DomainSpec;
use gersho_core::geometry::point_in_ring;
use gersho_core::{DVec2, Domain, DomainError, PolygonDomain, Uniform};
use gersho_tests::{
    compare_with_reference, random_sites, try_eval_rule, Edge, NeighbourCheck, RefDomain,
};

fn pts(v: &[(f64, f64)]) -> Vec<DVec2> {
    v.iter().map(|&(x, y)| DVec2::new(x, y)).collect()
}

/// An L-shaped domain with a square hole: outer ring, hole, and a decomposition into
/// rectangles for the reference (labels found by probing just outside each edge).
fn l_with_hole() -> (Vec<DVec2>, Vec<DVec2>, RefDomain) {
    let outer = pts(&[
        (0.0, 0.0),
        (4.0, 0.0),
        (4.0, 4.0),
        (2.0, 4.0),
        (2.0, 2.0),
        (0.0, 2.0),
    ]);
    let hole = pts(&[(0.5, 0.5), (0.5, 1.5), (1.5, 1.5), (1.5, 0.5)]);
    // The grid of all vertex coordinates: each of its cells inside the domain is a piece, and
    // each piece edge is then wholly seam or wholly boundary.
    let cuts = [0.0, 0.5, 1.5, 2.0, 4.0];
    let mut rects = Vec::new();
    for i in 0..4 {
        for j in 0..4 {
            rects.push((cuts[i], cuts[j], cuts[i + 1], cuts[j + 1]));
        }
    }
    let inside = |p: DVec2| point_in_ring(&outer, p) && !point_in_ring(&hole, p);
    let pieces = rects
        .iter()
        .filter(|&&(x0, y0, x1, y1)| inside(DVec2::new(0.5 * (x0 + x1), 0.5 * (y0 + y1))))
        .map(|&(x0, y0, x1, y1)| {
            let c = [
                DVec2::new(x0, y0),
                DVec2::new(x1, y0),
                DVec2::new(x1, y1),
                DVec2::new(x0, y1),
            ];
            (0..4)
                .map(|k| {
                    let (a, b) = (c[k], c[(k + 1) % 4]);
                    let e = b - a;
                    let outward = DVec2::new(e.y, -e.x).normalize() * 1e-6;
                    let probe = 0.5 * (a + b) + outward;
                    (
                        a,
                        if inside(probe) {
                            Edge::Seam
                        } else {
                            Edge::Boundary
                        },
                    )
                })
                .collect()
        })
        .collect();
    (outer, hole, RefDomain::Pieces(pieces))
}

#[test]
fn l_with_hole_matches_reference_and_tiles() {
    let (outer, hole, reference) = l_with_hole();
    let mut vb = vec![DVec2::ZERO; PolygonDomain::vertex_len(10)];
    let mut ub = vec![0; PolygonDomain::u32_len(10, 1)];
    let poly = PolygonDomain::new(&[&outer, &hole], &mut vb, &mut ub).expect("valid polygon");
    let domain = Domain::Polygon(poly);
    assert_eq!(domain.area(), 11.0);
    assert!((reference.area() - 11.0).abs() < 1e-12);
    for n in [1usize, 2, 5, 30, 300, 3000] {
        let sites = random_sites(&domain, n, 11 + n as u64);
        let r = try_eval_rule(&domain, &Uniform, &Default::default(), &sites).expect("evaluates");
        let sum: f64 = r.masses.iter().sum();
        assert!((sum - 11.0).abs() <= 1e-12 * 11.0, "n = {n}: Σm = {sum}");
        if n <= 300 {
            let bad = compare_with_reference(&domain, &reference, &sites, NeighbourCheck::Exact)
                .expect("evaluates");
            assert!(bad.is_empty(), "n = {n}: {bad:#?}");
        }
    }
}

#[test]
fn sites_on_polygon_vertices_and_edges() {
    let (outer, hole, reference) = l_with_hole();
    let mut vb = vec![DVec2::ZERO; 10];
    let mut ub = vec![0; PolygonDomain::u32_len(10, 1)];
    let domain = Domain::Polygon(PolygonDomain::new(&[&outer, &hole], &mut vb, &mut ub).unwrap());
    let mut sites = Vec::new();
    for p in outer.iter().chain(hole.iter()) {
        sites.extend([p.x, p.y]);
    }
    sites.extend([1.0, 0.5, 3.0, 3.0, 1.0, 1.75, 2.0, 3.0]);
    let bad = compare_with_reference(&domain, &reference, &sites, NeighbourCheck::Sandwich)
        .expect("evaluates");
    assert!(bad.is_empty(), "{bad:#?}");
}

/// A hole 1e-214 across just below a spike 1e-10 wide: the ray from the hole to +x meets
/// the spike's tip vertex, where two edges cross it. Rounding made the second the nearer, and
/// the hole was bridged to that edge's far end, across the outside: a needle triangle of area
/// 1e-52 outside the polygon, along which cells got vertices 0.26 outside it (found by
/// fuzzing). Every triangle must lie inside.
#[test]
fn a_hole_whose_ray_meets_a_vertex_is_bridged_to_it() {
    let outer = pts(&[
        (3.0, -3.9710688944838637),
        (-8e-12, -2.430029755092699),
        (-0.7793698023956663, 0.0),
        (-3.991666754705754, 5.44e-10),
        (0.3881284809643706, -3.4660725416063163e-219),
        (0.611725605235371, 1.5),
    ]);
    let hole = pts(&[
        (-0.0, -2.2715242823134045e-214),
        (1.79698411049232e-52, -6.904844368143894e-258),
        (-6.904844368143894e-258, -6.904844368143894e-258),
    ]);
    let mut vb = vec![DVec2::ZERO; PolygonDomain::vertex_len(9)];
    let mut ub = vec![0; PolygonDomain::u32_len(9, 1)];
    let poly = PolygonDomain::new(&[&outer, &hole], &mut vb, &mut ub).unwrap();
    for t in 0..poly.triangle_count() {
        let [a, b, c] = poly.triangle(t);
        assert!(
            poly.contains((a + b + c) / 3.0),
            "triangle {t} ({a:?}, {b:?}, {c:?}) is outside"
        );
    }
}

#[test]
fn polygon_errors_and_outside_sites() {
    let outer = pts(&[(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0)]);
    let outside_hole = pts(&[(5.0, 5.0), (6.0, 5.0), (6.0, 6.0)]);
    let mut vb = vec![DVec2::ZERO; 16];
    let mut ub = vec![0; PolygonDomain::u32_len(16, 3)];
    assert_eq!(
        PolygonDomain::new(&[&outer, &outside_hole], &mut vb, &mut ub).unwrap_err(),
        DomainError::HoleOutsideOuter { ring: 1 }
    );
    let h1 = pts(&[(1.0, 1.0), (3.0, 1.0), (3.0, 3.0), (1.0, 3.0)]);
    let nested = pts(&[(1.5, 1.5), (2.5, 1.5), (2.5, 2.5)]);
    assert_eq!(
        PolygonDomain::new(&[&outer, &h1, &nested], &mut vb, &mut ub).unwrap_err(),
        DomainError::HoleOutsideOuter { ring: 2 }
    );
    let domain = Domain::Polygon(PolygonDomain::new(&[&outer, &h1], &mut vb, &mut ub).unwrap());
    let sites = [0.5, 0.5, 2.0, 2.0];
    let before = sites;
    let err = try_eval_rule(&domain, &Uniform, &Default::default(), &sites).unwrap_err();
    assert_eq!(err, gersho_core::Error::SiteOutsideDomain { index: 1 });
    assert_eq!(sites, before);
}

#[test]
fn adapter_reads_polygon_files() {
    let dir = std::env::temp_dir().join(format!("gersho-poly-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("l.txt");
    std::fs::write(
        &file,
        "# L with a hole\n0 0\n4 0\n4 4\n2 4\n2 2\n0 2\n\n0.5 0.5\n0.5 1.5\n1.5 1.5\n1.5 0.5\n",
    )
    .unwrap();
    let spec = DomainSpec::parse(file.to_str().unwrap()).expect("polygon file");
    assert_eq!(spec.domain().area(), 11.0);
    let sites = random_sites(&spec.domain(), 200, 3);
    let mut ev = gersho::Evaluator::new(200);
    let e = ev
        .evaluate(&spec.domain(), gersho::DensityKind::Rho2, &sites)
        .expect("evaluates");
    assert!(e.mass > 0.0 && e.mass.is_finite());
    std::fs::write(&file, "0 0\n4 0\nfour 4\n").unwrap();
    let err = DomainSpec::parse(file.to_str().unwrap()).unwrap_err();
    assert!(err.0.contains("line 3"), "{err}");
    std::fs::write(&file, "0 0\n4 4\n4 0\n0 4\n").unwrap();
    let err = DomainSpec::parse(file.to_str().unwrap()).unwrap_err();
    assert!(err.0.contains("intersect"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// An L-shape rotated and scaled by (0.9, 0.3) so that its reflex corner lies, in exact
/// arithmetic, on the diagonal of a candidate ear and is computed 1e-16 outside it: the ear
/// test must still count it as blocking (it had cut off part of the outside, and the valid L
/// was rejected as self-intersecting).
#[test]
fn rotated_l_whose_reflex_corner_rounds_off_a_diagonal_triangulates() {
    let ring: Vec<DVec2> = [
        (0.0, 0.0),
        (2.0, 0.0),
        (2.0, 1.0),
        (1.0, 1.0),
        (1.0, 2.0),
        (0.0, 2.0),
    ]
    .iter()
    .map(|&(x, y)| DVec2::new(0.9 * x + 0.3 * y, -0.3 * x + 0.9 * y))
    .collect();
    let mut vb = vec![DVec2::ZERO; 6];
    let mut ub = vec![0; PolygonDomain::u32_len(6, 0)];
    let poly = PolygonDomain::new(&[&ring], &mut vb, &mut ub).expect("a simple L");
    // The scale 0.9² + 0.3² = 0.9 of the L's area 3.
    assert!((poly.area() - 2.7).abs() < 1e-12, "{}", poly.area());
    let domain = Domain::Polygon(poly);
    let sites = random_sites(&domain, 50, 1);
    let masses = gersho_tests::eval(&domain, &Uniform, &sites).masses;
    let mass: f64 = masses.iter().sum();
    assert!((mass - 2.7).abs() < 1e-12, "Σm = {mass}");
}
