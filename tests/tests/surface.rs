//! Surface CVTs: the restricted Voronoi diagram on a flat mesh is the plane's restricted
//! diagram (checked against the 2D cells, an independent code path), on a closed mesh the
//! dual is a closed triangulation (Euler), the gradient is the energy's, nearest points are
//! the brute force's, bad meshes and sites get typed errors, L-BFGS and MCM run unchanged.

use std::collections::BTreeSet;

use gersho_core::surface::{
    evaluate_surface, evaluate_surface_on, for_each_surface_triangle, random_surface_sites,
    surface_quality, SurfaceMesh, SurfaceObjective, SurfaceWorkspace, VertexDensity,
    CHUNK_TRIANGLES, SLOT_PIECES,
};
use gersho_core::topology::for_each_dual_triangle;
use gersho_core::Executor;
use gersho_core::{
    evaluate, mcm, minimize, DVec2, DVec3, Density, Domain, Error, LbfgsConfig, LbfgsMemory,
    McmConfig, McmMemory, MeshError, Objective, QuadratureRule, Uniform, Workspace,
};
use gersho_tests::{cube_sphere, flat_square, random_sites, surface_fingerprint, Backwards, Lcg};
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Lifts plane sites to z = 0.
fn lift(sites: &[f64]) -> Vec<f64> {
    sites
        .chunks_exact(2)
        .flat_map(|p| [p[0], p[1], 0.0])
        .collect()
}

/// `n` random sites on `mesh` (ρ ≡ 1) from `seed`.
fn uniform_sites(mesh: &SurfaceMesh<'_>, n: usize, seed: u64) -> Vec<f64> {
    let mut sites = vec![0.0; 3 * n];
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    random_surface_sites(mesh, &VertexDensity::UNIFORM, &mut rng, &mut sites).unwrap();
    sites
}

struct Owned {
    f: Vec<f64>,
    u: Vec<u32>,
}

impl Owned {
    fn new(n: usize) -> Self {
        Owned {
            f: vec![0.0; SurfaceWorkspace::f64_len(n)],
            u: vec![0; SurfaceWorkspace::u32_len(n)],
        }
    }
    fn ws(&mut self) -> SurfaceWorkspace<'_> {
        SurfaceWorkspace::new(&mut self.f, &mut self.u)
    }
}

impl Owned {
    /// Buffers for `n` sites and `jobs` job slots.
    fn with_jobs(n: usize, jobs: usize) -> Self {
        Owned {
            f: vec![0.0; SurfaceWorkspace::f64_len_with_jobs(n, jobs)],
            u: vec![0; SurfaceWorkspace::u32_len_with_jobs(n, jobs)],
        }
    }
    fn ws_jobs(&mut self, jobs: usize) -> SurfaceWorkspace<'_> {
        SurfaceWorkspace::with_jobs(&mut self.f, &mut self.u, jobs)
    }
}

/// The fingerprint of the sequential evaluation and of the evaluation on `executor` with
/// `jobs` job slots (or their errors).
fn sequential_and_on<E: Executor>(
    executor: &E,
    jobs: usize,
    mesh: &SurfaceMesh<'_>,
    density: &VertexDensity<'_>,
    sites: &[f64],
) -> (Result<Vec<u64>, Error>, Result<Vec<u64>, Error>) {
    let n = sites.len() / 3;
    let mut owned = Owned::new(n);
    let mut ws = owned.ws();
    let sequential =
        evaluate_surface(mesh, density, sites, &mut ws).map(|s| surface_fingerprint(&s, &ws));
    let mut owned = Owned::with_jobs(n, jobs);
    let mut ws = owned.ws_jobs(jobs);
    assert_eq!(ws.jobs(), jobs.min(64));
    assert!(ws.capacity() >= n);
    let parallel = evaluate_surface_on(executor, mesh, density, sites, &mut ws)
        .map(|s| surface_fingerprint(&s, &ws));
    (sequential, parallel)
}

fn mesh_buf(t: &[[u32; 3]]) -> Vec<u32> {
    vec![0; SurfaceMesh::u32_len(t.len())]
}

#[test]
fn a_flat_mesh_gives_the_planes_cells() {
    let domain = Domain::unit();
    for (m, n, seed) in [(1, 50, 1), (7, 200, 2), (40, 300, 3), (3, 2, 4)] {
        let (v, t) = flat_square(m);
        let mut buf = mesh_buf(&t);
        let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
        assert!((mesh.area() - 1.0).abs() < 1e-12);
        let plane = random_sites(&domain, n, seed);
        let sites = lift(&plane);
        let mut owned = Owned::new(n);
        let mut ws = owned.ws();
        let s = evaluate_surface(&mesh, &VertexDensity::UNIFORM, &sites, &mut ws).unwrap();

        let mut f = vec![0.0; Workspace::f64_len(n)];
        let mut u = vec![0; Workspace::u32_len(n)];
        let mut g = vec![0.0; 2 * n];
        let mut ws2 = Workspace::new(&mut f, &mut u);
        let e = evaluate(
            &domain,
            &Uniform,
            &QuadratureRule::default(),
            &plane,
            &mut ws2,
            &mut g,
        )
        .unwrap();
        assert!(
            (s.energy - e.energy).abs() <= 1e-12 * e.energy,
            "{m} {n}: {} {}",
            s.energy,
            e.energy
        );
        assert!((s.mass - 1.0).abs() < 1e-12 && (s.area - 1.0).abs() < 1e-12);
        for i in 0..n {
            let m2 = ws2.masses()[i];
            assert!((ws.masses()[i] - m2).abs() <= 1e-12, "mass {i}");
            assert!((ws.areas()[i] - m2).abs() <= 1e-12, "area {i}");
            let (fx, fy) = ws2.first_moment(i);
            let f3 = ws.first_moment(i);
            assert!(
                (f3 - DVec3::new(fx, fy, 0.0)).length() <= 1e-13,
                "first {i}"
            );
            assert!((ws.cell_energies()[i] - ws2.cell_energies()[i]).abs() <= 1e-14);
            assert_eq!(
                ws.touches_boundary(i),
                ws2.touches_boundary(i),
                "boundary {i}"
            );
        }
        // The dual triangles are the plane's (as sets of sorted triples).
        let mut ours = BTreeSet::new();
        for_each_surface_triangle(&mesh, &sites, &ws, |tri| {
            let p = |i: u32| DVec2::new(plane[2 * i as usize], plane[2 * i as usize + 1]);
            assert!((p(tri[1]) - p(tri[0])).perp_dot(p(tri[2]) - p(tri[0])) > 0.0);
            let mut s = tri;
            s.sort();
            assert!(ours.insert(s), "{s:?} twice");
        });
        let mut theirs = BTreeSet::new();
        for_each_dual_triangle(&domain, &plane, &ws2, |tri| {
            let mut s = tri;
            s.sort();
            theirs.insert(s);
        });
        assert_eq!(ours, theirs, "m {m} n {n}");
        let q = surface_quality(&mesh, &sites, &ws);
        let q2 = gersho_core::quality(&domain, &plane, &ws2);
        assert_eq!(
            (q.interior, q.regular, q.triangles),
            (q2.interior, q2.regular, q2.triangles)
        );
    }
}

/// Two sites 1 apart across the plane of a flat mesh and 6.4e-11 apart along it: their
/// bisector plane lies almost along the mesh and meets it in the line `y = (y_a + y_b)/2`.
/// Both cells must split the mesh on that line; when each placed it by its own rounding
/// they overlapped by 1.1e-7 (found by fuzzing).
#[test]
fn a_bisector_plane_almost_along_the_mesh_splits_it_once() {
    let (v, t) = flat_square(4);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    let (ya, yb) = (0.500_000_000_16, 0.500_000_000_096);
    let sites = [1.5, ya, 0.5, 1.5, yb, -0.5, 0.0, 0.0, 0.0];
    let mut owned = Owned::new(3);
    let mut ws = owned.ws();
    let s = evaluate_surface(&mesh, &VertexDensity::UNIFORM, &sites, &mut ws).unwrap();
    assert!((s.area - 1.0).abs() < 1e-12, "area {}", s.area);
    // Site k (at height ±0.5, y = y_k) is nearer than the origin where
    // 3x + 2y_k·y > 2.5 + y_k², a strip (0.5 − y_k² + 2y_k·y)/3 wide.
    let strip = |yk: f64, y0: f64, y1: f64| {
        let f = |y: f64| ((0.5 - yk * yk) * y + yk * y * y) / 3.0;
        f(y1) - f(y0)
    };
    let split = 0.5 * (ya + yb);
    let (a, b) = (strip(ya, split, 1.0), strip(yb, 0.0, split));
    let expected = [a, b, 1.0 - a - b];
    for (i, e) in expected.iter().enumerate() {
        let a = ws.areas()[i];
        assert!((a - e).abs() < 1e-12, "cell {i}: {a} against {e}");
    }
}

/// Pairs of sites nearly mirrored in a flat mesh (1e-14 to 1e-10 apart along it), with one
/// to three others: the cells must still tile the mesh. Each cell decided from its own piece
/// whether that piece lay in the pair's bisector, so one could drop a piece the other kept
/// or split: up to 15% of the area was lost (found in review).
#[test]
fn nearly_mirrored_pairs_with_other_sites_tile_the_mesh() {
    let (v, t) = flat_square(4);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    let mut lcg = Lcg::new(7);
    let (mut evaluated, mut worst) = (0, 0.0f64);
    for k in 0..10_000 {
        let n = 3 + k % 3;
        let (x, y) = (lcg.next_f64(), lcg.next_f64());
        let h = 0.5 * lcg.next_f64() + 0.01;
        let along = 10f64.powf(-14.0 + 4.0 * lcg.next_f64());
        let mut sites = vec![x, y + along, h, x, y, -h];
        for _ in 2..n {
            sites.extend([lcg.next_f64(), lcg.next_f64(), 0.6 * (lcg.next_f64() - 0.5)]);
        }
        let mut owned = Owned::new(n);
        let mut ws = owned.ws();
        // Other sites may come within the duplicate distance of the pair: skipped.
        if let Ok(s) = evaluate_surface(&mesh, &VertexDensity::UNIFORM, &sites, &mut ws) {
            evaluated += 1;
            worst = worst.max((s.area - 1.0).abs());
        }
    }
    assert!(evaluated > 9_500, "{evaluated}");
    assert!(worst < 1e-10, "the cells miss {worst} of the area");
}

/// Sites 5 and 8 (z ≈ −7e-11, found by fuzzing among others) have a bisector plane within
/// 3e-12 of the scale of one triangle's corners, a triangle that site 6 cuts too. The two
/// sites' side values at their pieces' own vertices disagreed by rounding, 1e-4 of the
/// values, and the cells overlapped by 9e-8 there.
#[test]
fn a_bisector_almost_along_a_triangle_that_a_third_site_cuts_is_shared_once() {
    let (v, t) = cube_sphere(3);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    let sites = [
        -0.6128869142803683,
        -0.5473903780568382,
        -0.5473903780568382,
        0.13984182319306682,
        -0.5350411768767542,
        0.7739295740867984,
        0.633442935910101,
        -0.4043947713087299,
        0.6304100136973005,
        1.3401401321823352,
        -1e-300,
        1.4045340337332908,
        -0.49730172017357427,
        0.03272216919425035,
        -0.795035834051737,
        1.2431953260817425,
        0.9488079073381632,
        -7.865390588906429e-11,
        0.9045340337332908,
        -0.30151134457776363,
        0.3015113445777635,
        2.0239999257091803,
        1.69114113215344,
        0.5371636077183187,
        0.1757310221504683,
        0.3518152352187984,
        -6.476486673991879e-11,
        0.9587878758448758,
        -0.5863479704358621,
        0.63041001369701,
        -2.269634951279367,
        -0.9072931020584711,
        -2.3106098167416986,
        -0.6019211809196953,
        -2.282524275733709,
        -0.36195164248650147,
    ];
    let mut owned = Owned::new(12);
    let mut ws = owned.ws();
    let s = evaluate_surface(&mesh, &VertexDensity::UNIFORM, &sites, &mut ws).unwrap();
    assert!(
        (s.area - mesh.area()).abs() <= 1e-13 * mesh.area(),
        "cells cover {} of {}",
        s.area,
        mesh.area()
    );
}

/// Two sites 5e-6 apart, 7e-6 from a corner of a triangle 0.4 wide whose other corners lie
/// within 1e-6 of their bisector (found by fuzzing). The bisector's normal came from the
/// sites' offsets to the triangle's corner, each rounded, and turned enough to move the
/// cut by 7e-7: 6e-8 of area went to the wrong cell. The reference is the same clipping in
/// 60-digit arithmetic (mpmath), 11.755308670207802.
#[test]
fn a_bisector_grazing_a_triangle_is_placed_by_the_sites_own_difference() {
    let (v, t) = cube_sphere(3);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    let sites = [
        -0.6882472016116853,
        -0.22940873255114863,
        -0.6882472016116853,
        -0.6882515236992668,
        -0.22941101622968949,
        -0.6882500445035764,
    ];
    let mut owned = Owned::new(2);
    let mut ws = owned.ws();
    evaluate_surface(&mesh, &VertexDensity::UNIFORM, &sites, &mut ws).unwrap();
    let a = ws.areas()[0];
    assert!((a - 11.755_308_670_207_802).abs() < 1e-11, "{a}");
}

/// Sites b and c mirrored exactly in a flat mesh (a tie), a 1e-8 beside c and all three
/// 1.3e5 from the mesh: a and b's bisector is within 1e-19 of the mesh's plane, a and c's
/// is the line x = 0.5 + 4.8e-9. Ties within a tolerance were not transitive (a ~ b, b ~ c,
/// but a–c cut), and the half nearer c went to no cell (found by fuzzing). Only an exact tie
/// is one now: b owns that half, ahead of c.
#[test]
fn ties_are_exact_so_that_they_are_transitive() {
    let (v, t) = flat_square(1);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    let z = 128_180.770_750_062;
    let sites = [
        0.499_999_999_828,
        -0.375,
        z,
        0.500_000_009_828,
        -0.375,
        -z,
        0.500_000_009_828,
        -0.375,
        z,
    ];
    let mut owned = Owned::new(3);
    let mut ws = owned.ws();
    let s = evaluate_surface(&mesh, &VertexDensity::UNIFORM, &sites, &mut ws).unwrap();
    assert!((s.area - 1.0).abs() < 1e-12, "cells cover {}", s.area);
    let split = 0.5 * (0.499_999_999_828 + 0.500_000_009_828);
    let areas = ws.areas();
    assert!((areas[0] - split).abs() < 1e-12, "{areas:?}");
    assert!(
        (areas[1] - (1.0 - split)).abs() < 1e-12 && areas[2] == 0.0,
        "{areas:?}"
    );
}

/// A corner of the 8-triangle cube, a copy nudged by 1.2e-8 and the copy's mirror in the top
/// face's plane (found by fuzzing): the first and the mirror are tied on the top face to
/// rounding, so their side test there was noise, and with the nudged copy the three sites'
/// pairwise decisions were cyclic on part of the face, which went to no cell. Where the
/// fast values cannot place the bisector, they are recomputed to the last bit; the cells
/// now tile the cube and match the same clipping in 80-digit arithmetic (mpmath; the f64
/// brute force in absolute coordinates is off by 1.8e-8 here, its own rounding).
#[test]
fn a_pair_tied_to_rounding_beside_a_third_site_leaves_no_gap() {
    let (v, t) = cube_sphere(1);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    let sites = [
        -0.5773502691896258,
        0.5773502691896258,
        -0.5773502691896258,
        -0.57735026102466,
        0.5773502773545917,
        1.7320508075688776,
        -0.5773502602081635,
        0.5773502781710882,
        -0.5773502691896262,
    ];
    let mut owned = Owned::new(3);
    let mut ws = owned.ws();
    let s = evaluate_surface(&mesh, &VertexDensity::UNIFORM, &sites, &mut ws).unwrap();
    assert!(
        (s.area - mesh.area()).abs() <= 1e-14 * mesh.area(),
        "cells cover {} of {}",
        s.area,
        mesh.area()
    );
    let expected = [
        4.000000108115745,
        3.548_383_197_566_701e-7,
        3.999_999_537_045_937_4,
    ];
    for (i, e) in expected.iter().enumerate() {
        assert!(
            (ws.areas()[i] - e).abs() < 1e-12,
            "cell {i}: {} against {e}",
            ws.areas()[i]
        );
    }
}

/// ρ = 1 + x + 2y, linear: exact on every triangle.
struct Linear;

impl Density for Linear {
    fn value(&self, p: DVec2) -> f64 {
        1.0 + p.x + 2.0 * p.y
    }
}

#[test]
fn a_linear_density_is_integrated_exactly() {
    let domain = Domain::unit();
    let (v, t) = flat_square(5);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    let values: Vec<f64> = v.iter().map(|p| 1.0 + p.x + 2.0 * p.y).collect();
    let density = VertexDensity::new(&mesh, &values).unwrap();
    assert!((density.mass(&mesh) - 2.5).abs() < 1e-14);
    let n = 120;
    let plane = random_sites(&domain, n, 9);
    let sites = lift(&plane);
    let mut owned = Owned::new(n);
    let mut ws = owned.ws();
    let s = evaluate_surface(&mesh, &density, &sites, &mut ws).unwrap();
    let plane_eval = gersho_tests::eval(&domain, &Linear, &plane);
    let e = plane_eval.e;
    assert!((s.mass - 2.5).abs() < 1e-13, "{}", s.mass);
    assert!(
        (s.energy - e.energy).abs() <= 1e-10 * e.energy,
        "{} {}",
        s.energy,
        e.energy
    );
    for i in 0..n {
        assert!((ws.masses()[i] - plane_eval.masses[i]).abs() <= 1e-12);
    }
}

#[test]
fn a_closed_surface_has_a_closed_dual() {
    let (v, t) = cube_sphere(12);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    assert!(!mesh.has_boundary());
    for (n, seed) in [(40, 1), (500, 2), (3000, 3)] {
        let sites = uniform_sites(&mesh, n, seed);
        let mut owned = Owned::new(n);
        let mut ws = owned.ws();
        let s = evaluate_surface(&mesh, &VertexDensity::UNIFORM, &sites, &mut ws).unwrap();
        assert!(
            (s.area - mesh.area()).abs() < 1e-12 * mesh.area(),
            "{} {}",
            s.area,
            mesh.area()
        );
        assert_eq!(s.boundary_sites, 0);
        // Euler: a triangulated sphere with n vertices has 2n − 4 faces, each vertex of
        // valence ≥ 3; the valences sum to 3F.
        assert_eq!(s.dual_triangles, 2 * n - 4, "n {n}");
        let mut edges = BTreeSet::new();
        for_each_surface_triangle(&mesh, &sites, &ws, |tri| {
            for k in 0..3 {
                // Every directed edge once: a consistently oriented closed mesh.
                assert!(edges.insert((tri[k], tri[(k + 1) % 3])), "{tri:?}");
            }
        });
        for &(a, b) in &edges {
            assert!(edges.contains(&(b, a)));
        }
        let total: usize = (0..n).map(|i| ws.valence(i)).sum();
        assert_eq!(total, 3 * s.dual_triangles);
    }
}

#[test]
fn nearest_points_are_the_brute_forces() {
    let (v, t) = cube_sphere(6);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    let mut lcg = Lcg::new(5);
    for k in 0..10_000 {
        let r = if k % 3 == 0 { 3.0 } else { 1.3 };
        let q = DVec3::new(lcg.range(-r, r), lcg.range(-r, r), lcg.range(-r, r));
        let got = mesh.nearest_point(q);
        let mut best = (f64::INFINITY, 0);
        for tri in 0..t.len() {
            let p = gersho_core::surface::closest_point_on_triangle(q, mesh.corners(tri));
            let d = (p - q).length_squared();
            if d < best.0 {
                best = (d, tri);
            }
        }
        assert_eq!(got.triangle as usize, best.1, "query {q}");
        assert!(((got.point - q).length_squared() - best.0).abs() <= 1e-15);
    }
}

/// Corners 3e95 apart were accepted (each below the old 1e100 limit) and the triangle's
/// area came out infinite (its cross product's square overflowed; found by fuzzing). Up to
/// `MAX_COORDINATE` everything is finite; beyond it the vertex is an error.
#[test]
fn huge_meshes_have_finite_areas_or_are_refused() {
    let big = gersho_core::surface::MAX_COORDINATE;
    let t = [[0u32, 1, 2]];
    let at = |s: f64| {
        vec![
            DVec3::new(-s, -s, 0.0),
            DVec3::new(s, -s, 0.0),
            DVec3::new(-s, s, s),
        ]
    };
    let mut buf = mesh_buf(&t);
    let v = at(big);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    assert!(mesh.area().is_finite() && mesh.area() > 0.0);
    let sites = [0.0, 0.0, big];
    let mut owned = Owned::new(1);
    let mut ws = owned.ws();
    let s = evaluate_surface(&mesh, &VertexDensity::UNIFORM, &sites, &mut ws).unwrap();
    assert!(s.energy.is_finite() && (s.area - mesh.area()).abs() <= 1e-12 * mesh.area());
    let v = at(3e95);
    let mut buf = mesh_buf(&t);
    assert_eq!(
        SurfaceMesh::new(&v, &t, &mut buf).unwrap_err(),
        MeshError::NonFiniteVertex { vertex: 0 }
    );
}

#[test]
fn bad_meshes_get_typed_errors() {
    let v = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(0.0, 0.0, 1.0),
        DVec3::new(2.0, 0.0, 0.0),
    ];
    let check = |t: &[[u32; 3]], v: &[DVec3], want: MeshError| {
        let mut buf = mesh_buf(t);
        assert_eq!(SurfaceMesh::new(v, t, &mut buf).unwrap_err(), want, "{t:?}");
    };
    check(&[], &v, MeshError::NoTriangles);
    check(
        &[[0, 1, 7]],
        &v,
        MeshError::IndexOutOfRange {
            triangle: 0,
            index: 7,
        },
    );
    check(
        &[[0, 1, 1]],
        &v,
        MeshError::DegenerateTriangle { triangle: 0 },
    );
    check(
        &[[0, 1, 4]],
        &v,
        MeshError::DegenerateTriangle { triangle: 0 },
    ); // collinear
    check(
        &[[0, 1, 2], [0, 1, 3]],
        &v,
        MeshError::InconsistentOrientation {
            triangle: 1,
            edge: 0,
        },
    );
    check(
        &[[0, 1, 2], [1, 0, 3], [0, 1, 4]],
        &[v[0], v[1], v[2], v[3], DVec3::new(0.5, -1.0, 0.3)],
        MeshError::NonManifoldEdge {
            triangle: 0,
            edge: 0,
        },
    );
    let mut bad = v.clone();
    bad[2].y = f64::NAN;
    check(&[[0, 1, 2]], &bad, MeshError::NonFiniteVertex { vertex: 2 });
    bad[2].y = f64::INFINITY;
    check(&[[0, 1, 2]], &bad, MeshError::NonFiniteVertex { vertex: 2 });
    let t = [[0u32, 1, 2]];
    let mut short = vec![0; 3];
    assert!(matches!(
        SurfaceMesh::new(&v, &t, &mut short),
        Err(MeshError::BufferTooSmall { .. })
    ));
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    assert_eq!(
        VertexDensity::new(&mesh, &[1.0; 3]).unwrap_err(),
        MeshError::DensityLength {
            expected: 5,
            got: 3
        }
    );
    assert_eq!(
        VertexDensity::new(&mesh, &[1.0, -1.0, 1.0, 1.0, 1.0]).unwrap_err(),
        MeshError::BadDensity { vertex: 1 }
    );
    assert_eq!(
        VertexDensity::new(&mesh, &[0.0, 0.0, 0.0, 1.0, 1.0]).unwrap_err(),
        MeshError::ZeroMass
    );
}

#[test]
fn bad_sites_get_typed_errors_and_leave_no_evaluation() {
    let (v, t) = flat_square(2);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    let mut owned = Owned::new(4);
    let mut ws = owned.ws();
    let d = VertexDensity::UNIFORM;
    let good = [0.1, 0.1, 0.0, 0.9, 0.2, 0.0, 0.5, 0.8, 0.0];
    evaluate_surface(&mesh, &d, &good, &mut ws).unwrap();
    assert_eq!(ws.len(), 3);
    let mut e = |s: &[f64]| evaluate_surface(&mesh, &d, s, &mut ws).unwrap_err();
    assert_eq!(e(&[]), Error::NoSites);
    assert_eq!(e(&good[..4]), Error::SurfaceCoordinateCount);
    let mut nan = good;
    nan[4] = f64::NAN;
    assert_eq!(e(&nan), Error::NonFiniteSite { index: 1 });
    let mut dup = good;
    dup[6..9].copy_from_slice(&good[0..3]);
    assert_eq!(e(&dup), Error::DuplicateSites { a: 0, b: 2 });
    assert_eq!(e(&[0.5; 15]), Error::TooManySites { n: 5, capacity: 4 });
    assert!(ws.is_empty());
}

/// The surface gradient is the derivative of F along the surface: on a flat patch of the
/// sphere mesh, moving a site within its triangle's plane by ±δ changes F as −/+δ·g.
#[test]
fn the_gradient_is_the_energys_derivative_along_the_surface() {
    let (v, t) = cube_sphere(16);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    let n = 200;
    let sites = uniform_sites(&mesh, n, 11);
    let mut owned = Owned::new(n);
    let mut obj = SurfaceObjective::new(&mesh, VertexDensity::UNIFORM, owned.ws(), n).unwrap();
    let mut g = vec![0.0; 3 * n];
    obj.evaluate(&sites, &mut g).unwrap();
    let mut scratch = vec![0.0; 3 * n];
    let mut checked = 0;
    for i in (0..n).step_by(13) {
        let xi = DVec3::new(sites[3 * i], sites[3 * i + 1], sites[3 * i + 2]);
        let gi = DVec3::new(g[3 * i], g[3 * i + 1], g[3 * i + 2]);
        let nrm = mesh.normal(mesh.nearest_point(xi).triangle as usize);
        assert!(
            gi.dot(nrm).abs() <= 1e-15 * (1.0 + gi.length()),
            "tangential"
        );
        if gi.length() == 0.0 {
            continue;
        }
        let dir = gi.normalize();
        let h = 1e-6;
        let mut f_at = |s: f64| {
            scratch.copy_from_slice(&sites);
            let p = xi + dir * s;
            scratch[3 * i..3 * i + 3].copy_from_slice(&[p.x, p.y, p.z]);
            obj.evaluate(&scratch, &mut vec![0.0; 3 * n]).unwrap()
        };
        let fd = (f_at(h) - f_at(-h)) / (2.0 * h);
        assert!(
            (fd - gi.length()).abs() <= 1e-5 * gi.length(),
            "site {i}: {fd} {}",
            gi.length()
        );
        checked += 1;
    }
    assert!(checked >= 10);
}

#[test]
fn lbfgs_on_a_sphere_reaches_a_ccvt_with_the_same_bits_every_run() {
    let (v, t) = cube_sphere(16);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    let n = 300;
    let run = || {
        let mut sites = uniform_sites(&mesh, n, 3);
        let mut owned = Owned::new(n);
        let mut obj = SurfaceObjective::new(&mesh, VertexDensity::UNIFORM, owned.ws(), n).unwrap();
        let mut g = vec![0.0; 3 * n];
        let start = obj.evaluate(&sites, &mut g).unwrap();
        let mut mem = vec![0.0; LbfgsMemory::f64_len(3 * n, 7)];
        let mut memory = LbfgsMemory::new(&mut mem, 3 * n, 7).unwrap();
        let mut config = LbfgsConfig::default();
        config.tol_eps = 1e-4;
        config.max_iterations = 1000;
        let report = minimize(&mut obj, &mut sites, &config, &mut memory, &mut ()).unwrap();
        let q = surface_quality(&mesh, &sites, obj.workspace());
        (start, report, sites, q)
    };
    let (start, report, sites, q) = run();
    assert!(report.termination.converged(), "{report:?}");
    assert!(
        report.eps <= 1e-4 && report.energy < 0.8 * start,
        "{report:?} {start}"
    );
    // Every site on the surface: within 1e-14 of the coordinate scale (3 here) of its nearest
    // point, where a retraction leaves it (projecting again would only round it anew).
    for p in sites.chunks_exact(3) {
        let q = DVec3::new(p[0], p[1], p[2]);
        assert!((mesh.nearest_point(q).point - q).length() <= 3e-14);
    }
    // A CVT of the sphere is mostly hexagonal.
    assert!(q.regular as f64 > 0.7 * n as f64, "{q:?}");
    let (_, report2, sites2, _) = run();
    assert_eq!(report.energy.to_bits(), report2.energy.to_bits());
    assert!(sites
        .iter()
        .zip(&sites2)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
}

/// A retracted point is left where it is by the next retraction: projecting it again would
/// round it anew, an ulp away (which made MCM's polish start, and end, above its best).
#[test]
fn a_retraction_leaves_sites_already_on_the_surface() {
    let (v, t) = cube_sphere(10);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    let n = 200;
    let mut owned = Owned::new(n);
    let obj = SurfaceObjective::new(&mesh, VertexDensity::UNIFORM, owned.ws(), n).unwrap();
    // Off the surface by up to 0.05, as a line search's trial points are.
    let mut lcg = Lcg::new(5);
    let mut sites: Vec<f64> = uniform_sites(&mesh, n, 5)
        .iter()
        .map(|&c| c * (1.0 + 0.05 * (lcg.next_f64() - 0.5)))
        .collect();
    assert!(obj.retract(&mut sites));
    let mut reprojected = 0;
    for p in sites.chunks_exact(3) {
        let q = DVec3::new(p[0], p[1], p[2]);
        reprojected += usize::from(mesh.nearest_point(q).point != q);
    }
    let once = sites.clone();
    assert!(!obj.retract(&mut sites));
    assert!(once
        .iter()
        .zip(&sites)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    // Without the tolerance, a projection projected again moves some of them.
    assert!(reprojected > 0, "no projection was off by rounding");
}

#[test]
fn mcm_runs_on_a_surface_and_keeps_the_best() {
    let (v, t) = cube_sphere(10);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    let n = 60;
    let mut sites = uniform_sites(&mesh, n, 8);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(8);
    let mut owned = Owned::new(n);
    let mut obj = SurfaceObjective::new(&mesh, VertexDensity::UNIFORM, owned.ws(), n).unwrap();
    let mut mem = vec![0.0; LbfgsMemory::f64_len(3 * n, 7)];
    let mut memory = LbfgsMemory::new(&mut mem, 3 * n, 7).unwrap();
    let mut mcm_buf = vec![0.0; McmMemory::f64_len(3 * n)];
    let mut mcm_memory = McmMemory::new(&mut mcm_buf, 3 * n).unwrap();
    let mut config = McmConfig::default();
    config.updates = 10;
    config.h = 0.8;
    config.calibration_samples = 4;
    for stage in [&mut config.intermediate, &mut config.polish] {
        stage.tol_grad_rel = 0.0;
        stage.tol_eps = 1e-4;
    }
    config.polish.tol_eps = 1e-5;
    // The observer sees every update.
    let mut updates = 0;
    let mut obs = |e: &gersho_core::Event| {
        if let gersho_core::Event::Update { .. } = e {
            updates += 1;
        }
        std::ops::ControlFlow::Continue(())
    };
    let report = mcm(
        &mut obj,
        &mut sites,
        &config,
        &mut rng,
        &mut memory,
        &mut mcm_memory,
        &mut obs,
    )
    .unwrap();
    assert_eq!(updates, 10);
    assert!(report.best_energy <= report.start_energy, "{report:?}");
    assert!(report.polish.energy <= report.best_energy, "{report:?}");
    let mut g = vec![0.0; 3 * n];
    let fresh = obj.evaluate(&sites, &mut g).unwrap();
    assert_eq!(fresh.to_bits(), report.polish.energy.to_bits());
}

/// The discrete Gaussian curvature of the generated ellipsoid: Gauss–Bonnet to rounding, and
/// the smooth surface's curvature at every vertex within the discretisation error.
#[test]
fn the_discrete_curvature_of_an_ellipsoid_is_its_curvature() {
    let (a, b, c) = (1.0, 0.6, 0.4);
    let mut worst_by_level = Vec::new();
    for s in [3, 5] {
        let m = gersho::surface_io::ellipsoid(a, b, c, s).unwrap();
        let v = gersho::remesh::core_vertices(&m);
        let mut buf = mesh_buf(&m.triangles);
        let mesh = SurfaceMesh::new(&v, &m.triangles, &mut buf).unwrap();
        let (mut k, mut area) = (vec![0.0; v.len()], vec![0.0; v.len()]);
        gersho_core::surface::gaussian_curvature(&mesh, &mut k, &mut area).unwrap();
        let total: f64 = k.iter().zip(&area).map(|(k, a)| k * a).sum();
        assert!((total - 4.0 * std::f64::consts::PI).abs() < 1e-9, "{total}");
        let errors: Vec<f64> = v
            .iter()
            .zip(&k)
            .map(|(p, k)| {
                let exact =
                    gersho::surface_io::ellipsoid_gaussian_curvature(a, b, c, [p.x, p.y, p.z]);
                ((k - exact) / exact).abs()
            })
            .collect();
        // Off the icosahedron's 12 vertices of valence 5 (where the angle deficit is off by a
        // fixed fraction, however fine the mesh).
        let valence = gersho::surface_io::vertex_valences(v.len(), &m.triangles);
        let worst6 = errors
            .iter()
            .zip(&valence)
            .filter(|(_, &d)| d == 6)
            .map(|(e, _)| *e)
            .fold(0.0f64, f64::max);
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        worst_by_level.push((worst6, mean));
    }
    eprintln!("worst relative curvature error by level: {worst_by_level:?}");
    let [(worst3, mean3), (worst5, mean5)] = worst_by_level[..] else {
        unreachable!()
    };
    assert!(worst5 < 0.01 && mean5 < 0.002, "{worst_by_level:?}");
    assert!(
        worst5 < worst3 / 2.0 && mean5 < mean3 / 4.0,
        "{worst_by_level:?}"
    );
}

#[test]
fn evaluation_on_threads_has_the_sequential_bits() {
    let ellipsoid = gersho::surface_io::ellipsoid(1.0, 0.6, 0.4, 4).unwrap();
    let ev: Vec<DVec3> = gersho::remesh::core_vertices(&ellipsoid);
    let (cv, ct) = cube_sphere(20);
    let (fv, ft) = flat_square(24);
    let threads = [
        gersho::Threads::new(2).unwrap(),
        gersho::Threads::new(3).unwrap(),
    ];
    for (name, v, t) in [
        ("ellipsoid", &ev, &ellipsoid.triangles),
        ("cube sphere", &cv, &ct),
        ("flat square", &fv, &ft),
    ] {
        // Enough triangles for many chunks, so that rounds of several chunks a slot run.
        assert!(t.len() > 16 * CHUNK_TRIANGLES, "{name}");
        let mut buf = mesh_buf(t);
        let mesh = SurfaceMesh::new(v, t, &mut buf).unwrap();
        // A density that is not linear across triangles: every piece's own moments.
        let values: Vec<f64> = v
            .iter()
            .map(|p| 1.0 + p.x * p.x + 0.5 * (3.0 * p.y).sin())
            .collect();
        let density = VertexDensity::new(&mesh, &values).unwrap();
        for (n, seed) in [(50, 1), (1000, 2), (4000, 3)] {
            let sites = uniform_sites(&mesh, n, seed);
            for d in [VertexDensity::UNIFORM, density] {
                for jobs in [2, 4, 7] {
                    let (a, b) = sequential_and_on(&Backwards, jobs, &mesh, &d, &sites);
                    assert!(a.is_ok(), "{name} n {n}: {a:?}");
                    assert!(a == b, "{name}, n {n}, {jobs} slots backwards");
                    for pool in &threads {
                        let (a, b) =
                            pool.install(|| sequential_and_on(pool, jobs, &mesh, &d, &sites));
                        assert!(
                            a == b,
                            "{name}, n {n}, {jobs} slots on {} threads",
                            pool.count()
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn a_chunk_too_big_for_its_job_slot_is_computed_on_the_calling_thread() {
    // 16 × 16 squares: two rows of squares (64 triangles) are one chunk. 1000 sites all over
    // and more than a slot holds in the first chunk's band y < 1/8: each of those has a
    // piece there (in its own triangle).
    let (v, t) = flat_square(16);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    assert_eq!(t.len(), 8 * CHUNK_TRIANGLES);
    let mut rng = Lcg::new(17);
    let crowd = SLOT_PIECES + 1000;
    let mut sites = Vec::new();
    for k in 0..1000 + crowd {
        let band = if k < 1000 { 1.0 } else { 0.124 };
        sites.extend([rng.next_f64(), band * rng.next_f64(), 0.0]);
    }
    for jobs in [2, 4] {
        let (a, b) = sequential_and_on(&Backwards, jobs, &mesh, &VertexDensity::UNIFORM, &sites);
        assert!(a.is_ok(), "{a:?}");
        assert!(a == b, "{jobs} slots");
        let pool = gersho::Threads::new(2).unwrap();
        let (a, b) =
            pool.install(|| sequential_and_on(&pool, jobs, &mesh, &VertexDensity::UNIFORM, &sites));
        assert!(a == b, "{jobs} slots on 2 threads");
    }
}

#[test]
fn errors_on_threads_are_the_sequential_loops() {
    let (v, t) = cube_sphere(20);
    let mut buf = mesh_buf(&t);
    let mesh = SurfaceMesh::new(&v, &t, &mut buf).unwrap();
    let n = 2000;
    let good = uniform_sites(&mesh, n, 5);
    // Two coincident pairs, in different runs of the nearest-site lists: the error names the
    // pair the sequential loop meets first (site 300), though a later run has one too.
    let mut sites = good.clone();
    for (from, to) in [(1201, 1200), (1900, 300)] {
        let p = [good[3 * from], good[3 * from + 1], good[3 * from + 2]];
        sites[3 * to..3 * to + 3].copy_from_slice(&p);
    }
    let pool = gersho::Threads::new(2).unwrap();
    let (a, b) = sequential_and_on(&Backwards, 4, &mesh, &VertexDensity::UNIFORM, &sites);
    assert_eq!(a, Err(Error::DuplicateSites { a: 300, b: 1900 }));
    assert_eq!(a, b);
    let (_, b) =
        pool.install(|| sequential_and_on(&pool, 4, &mesh, &VertexDensity::UNIFORM, &sites));
    assert_eq!(a, b);
    // A workspace whose buffers do not hold its job slots holds no site: a typed error.
    let mut owned = Owned::new(n);
    let mut ws = SurfaceWorkspace::with_jobs(&mut owned.f, &mut owned.u, 4);
    assert!(ws.capacity() < n);
    assert_eq!(
        evaluate_surface_on(&pool, &mesh, &VertexDensity::UNIFORM, &good, &mut ws),
        Err(Error::TooManySites {
            n,
            capacity: ws.capacity()
        })
    );
    let mut none = (vec![0.0; 10], vec![0u32; 10]);
    let mut ws = SurfaceWorkspace::with_jobs(&mut none.0, &mut none.1, 2);
    assert_eq!((ws.capacity(), ws.jobs()), (0, 0));
    assert_eq!(
        evaluate_surface_on(&pool, &mesh, &VertexDensity::UNIFORM, &good, &mut ws),
        Err(Error::TooManySites { n, capacity: 0 })
    );
}

#[test]
fn the_objective_on_threads_has_the_sequential_bits() {
    // Energy, gradient and retraction of an L-BFGS run: the same sites to the bit.
    let ellipsoid = gersho::surface_io::ellipsoid(1.0, 0.6, 0.4, 4).unwrap();
    let v = gersho::remesh::core_vertices(&ellipsoid);
    let mut buf = mesh_buf(&ellipsoid.triangles);
    let mesh = SurfaceMesh::new(&v, &ellipsoid.triangles, &mut buf).unwrap();
    let n = 600;
    let run = |threads: usize| {
        let pool = gersho::Threads::new(threads).unwrap();
        let jobs = gersho::remesh::surface_jobs(&pool);
        let mut owned = Owned::with_jobs(n, jobs);
        let ws = owned.ws_jobs(jobs);
        let mut obj = SurfaceObjective::new(&mesh, VertexDensity::UNIFORM, ws, n)
            .unwrap()
            .with_executor(&pool);
        // Off the surface: the retraction moves every site.
        let mut sites: Vec<f64> = uniform_sites(&mesh, n, 8)
            .iter()
            .map(|c| 1.01 * c)
            .collect();
        assert!(obj.retract(&mut sites));
        let mut g = vec![0.0; 3 * n];
        let start = obj.evaluate(&sites, &mut g).unwrap();
        let mut mem = vec![0.0; LbfgsMemory::f64_len(3 * n, 7)];
        let mut memory = LbfgsMemory::new(&mut mem, 3 * n, 7).unwrap();
        let mut config = LbfgsConfig::default();
        config.tol_eps = 1e-4;
        config.max_iterations = 60;
        let report = pool
            .install(|| minimize(&mut obj, &mut sites, &config, &mut memory, &mut ()))
            .unwrap();
        let mut bits: Vec<u64> = sites.iter().chain(&g).map(|x| x.to_bits()).collect();
        bits.extend([
            start.to_bits(),
            report.energy.to_bits(),
            report.evaluations as u64,
        ]);
        bits
    };
    let one = run(1);
    assert!(one == run(2), "2 threads");
    assert!(one == run(3), "3 threads");
}
