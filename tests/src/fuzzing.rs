//! Fuzz harnesses: each takes arbitrary bytes, builds an input from them, runs the library and
//! checks invariants (not just "no panic"); a violated invariant panics, which is what the
//! fuzzer reports. `fuzz/fuzz_targets/*.rs` are one-line calls of these, and
//! `tests/tests/replay.rs` runs every committed corpus and regression file through them on
//! stable Rust, so `cargo test` guards every past crash.

use std::ops::ControlFlow;

use arbitrary::{Result as ArbResult, Unstructured};
use gersho_core::{
    evaluate_with, minimize, CvtHessianObjective, CvtObjective, DVec2, DVec3, Density, Domain,
    Error, Event, Hessian, HexPattern, LanczosConfig, LanczosMemory, LbfgsConfig, LbfgsMemory,
    PeriodicDomain, PolygonDomain, QuadratureRule, Uniform, Workspace,
};

use crate::{compare_with_reference, named_domains, NeighbourCheck};

/// A coordinate as a fuzzer likes to make it: raw bits, a small integer (lattice snapping), a
/// dyadic fraction, or a value near a given scale.
fn coordinate(u: &mut Unstructured<'_>, lo: f64, hi: f64) -> ArbResult<f64> {
    let span = hi - lo;
    Ok(match u.int_in_range(0u8..=5)? {
        0 => f64::from_bits(u.arbitrary()?),
        1 => lo + span * (u.int_in_range(0u8..=16)? as f64 / 16.0),
        2 => lo + span * (u.arbitrary::<u16>()? as f64 / 65535.0),
        3 => lo + span * 0.5 + (u.arbitrary::<i8>()? as f64) * 1e-12 * span,
        4 => lo + span * (u.arbitrary::<u32>()? as f64 / u32::MAX as f64),
        _ => [lo, hi, 0.0, -0.0, f64::NAN, f64::INFINITY, 1e300, -1e-300]
            [u.int_in_range(0usize..=7)?],
    })
}

/// Sites for a domain with box `[lo, hi]`: independent points, duplicates, collinear runs,
/// near-coincident pairs.
fn sites(u: &mut Unstructured<'_>, lo: DVec2, hi: DVec2, max: usize) -> ArbResult<Vec<f64>> {
    let n = u.int_in_range(1..=max)?;
    let mut s: Vec<f64> = Vec::with_capacity(2 * n);
    while s.len() < 2 * n {
        match u.int_in_range(0u8..=3)? {
            0 if s.len() >= 2 => {
                // A copy of an earlier site, maybe nudged by an ulp-scale amount.
                let k = u.int_in_range(0..=s.len() / 2 - 1)?;
                let (x, y) = (s[2 * k], s[2 * k + 1]);
                let nudge = u.arbitrary::<i8>()? as f64 * 1e-13 * (hi.x - lo.x);
                s.extend([x + nudge, y]);
            }
            1 => {
                // A point on the line through two corners of the box (collinear runs).
                let t = u.arbitrary::<u16>()? as f64 / 65535.0;
                s.extend([lo.x + t * (hi.x - lo.x), lo.y + t * (hi.y - lo.y)]);
            }
            _ => {
                let x = coordinate(u, lo.x, hi.x)?;
                let y = coordinate(u, lo.y, hi.y)?;
                s.extend([x, y]);
            }
        }
    }
    s.truncate(2 * n);
    Ok(s)
}

/// Evaluates under ρ ≡ 1 and checks what every successful evaluation must satisfy: Σ masses
/// = |Ω| to 1e-12 relative, every cell vertex in Ω, the neighbour relation symmetric, finite
/// figures. Returns the core's result.
fn check_evaluation(domain: &Domain<'_>, sites: &[f64]) -> Result<(), Error> {
    let n = sites.len() / 2;
    let mut f = vec![0.0; Workspace::f64_len(n)];
    let mut uu = vec![0; Workspace::u32_len(n)];
    let mut grad = vec![0.0; 2 * n];
    let mut ws = Workspace::new(&mut f, &mut uu);
    let scale = domain.extent();
    let mut outside = None;
    // How far the clipper's snapping may move the cells' edges, integrated along them: each
    // vertex within SNAP_TOLERANCE·(r + |x_i|)·√2 of a clipping line counts as on it.
    let mut snapping = 0.0;
    let e = evaluate_with(
        domain,
        &Uniform,
        &QuadratureRule::default(),
        sites,
        &mut ws,
        &mut grad,
        |cell| {
            let mut r = 0.0f64;
            let mut perimeter = 0.0;
            for k in 0..cell.fragment_count() {
                let v = cell.fragment(k).0;
                for e in 0..v.len() {
                    r = r.max(v[e].length());
                    perimeter += (v[(e + 1) % v.len()] - v[e]).length();
                }
            }
            let x = cell.position.x.abs().max(cell.position.y.abs());
            snapping += perimeter * 2.0 * gersho_core::clip::SNAP_TOLERANCE * (r + x);
            if domain.period().is_some() {
                return;
            }
            for k in 0..cell.fragment_count() {
                for v in cell.fragment(k).0 {
                    let p = *v + cell.position;
                    let q = domain.project(p);
                    if (q - p).length() > 1e-9 * scale {
                        outside = Some((cell.site, p));
                    }
                }
            }
        },
    )?;
    assert!(
        outside.is_none(),
        "cell vertex outside the domain: {outside:?}"
    );
    // Relative to the area, or — for slivers, whose area is itself only known to rounding of
    // the coordinates' squares — to the bounding box's; plus what snapping may move (only
    // near-degenerate inputs get near that bound).
    let area = domain.area();
    let bbox = domain.bounding_box().size();
    let mass: f64 = ws.masses().iter().sum();
    assert!(
        (mass - area).abs() <= 1e-12 * area.max(bbox.x * bbox.y) + snapping,
        "Σm = {mass} but |Ω| = {area}"
    );
    assert!(
        e.energy.is_finite() && e.energy >= 0.0 && e.eps.is_finite(),
        "{e:?}"
    );
    assert!(grad.iter().all(|g| g.is_finite()));
    for i in 0..n {
        for &j in ws.neighbours(i) {
            if j as usize != i {
                assert!(
                    ws.neighbours(j as usize).contains(&(i as u32)),
                    "{j} is a neighbour of {i} but not the reverse"
                );
            }
        }
    }
    Ok(())
}

/// Fuzz target `cells`: arbitrary sites in each named domain.
pub fn cells(data: &[u8]) {
    let mut u = Unstructured::new(data);
    let Ok(which) = u.int_in_range(0usize..=7) else {
        return;
    };
    let domains = named_domains();
    let (_, domain, reference) = &domains[which];
    let b = domain.bounding_box();
    let Ok(s) = sites(&mut u, b.min, b.max, 40) else {
        return;
    };
    if let Ok(moved) = moved_sites(&mut u, domain, &s) {
        // Twice the first sites: the second evaluation is hinted and leaves clearance
        // bounds, which the moves are then certified by, or not.
        let mut steps = vec![s.clone(), s.clone(), moved];
        if let Ok(again) = moved_sites(&mut u, domain, &steps[2]) {
            steps.push(again);
        }
        hinted_matches_fresh(domain, &steps);
    }
    match check_evaluation(domain, &s) {
        Ok(()) => {
            // Small inputs: equal to the brute-force reference. Neighbour lists are compared
            // only where they are well-posed: sites within 1e-6 of the extent of each other
            // make cells thinner than a rounding error's lever arm, whose short edges meet at
            // grazing angles (no floating-point computation, the reference's included, fixes
            // their ends); their moments are still compared.
            if s.len() <= 2 * 12 {
                let check = if min_distance(&s) >= 1e-6 * domain.extent() {
                    NeighbourCheck::Sandwich
                } else {
                    NeighbourCheck::None
                };
                let bad = compare_with_reference(domain, reference, &s, check)
                    .expect("evaluated once already");
                assert!(bad.is_empty(), "{bad:?}");
            }
        }
        Err(e) => expected_site_error(&e, &s, domain),
    }
}

/// `s` moved as a local search or the fuzzer likes: not at all, every site by a common
/// tiny-to-small step in an arbitrary direction each, one site anywhere, or two sites swapped;
/// moved sites are projected into Ω.
fn moved_sites(u: &mut Unstructured<'_>, domain: &Domain<'_>, s: &[f64]) -> ArbResult<Vec<f64>> {
    let mut moved = s.to_vec();
    let n = s.len() / 2;
    match u.int_in_range(0u8..=3)? {
        0 => {}
        1 => {
            let step = domain.extent() * 10f64.powi(-u.int_in_range(2i32..=15)?);
            for p in moved.chunks_exact_mut(2) {
                let (dx, dy) = (u.arbitrary::<i8>()? as f64, u.arbitrary::<i8>()? as f64);
                let q = domain.project(DVec2::new(
                    p[0] + step * dx / 128.0,
                    p[1] + step * dy / 128.0,
                ));
                (p[0], p[1]) = (q.x, q.y);
            }
        }
        2 => {
            let k = u.int_in_range(0..=n - 1)?;
            let b = domain.bounding_box();
            let q = DVec2::new(
                coordinate(u, b.min.x, b.max.x)?,
                coordinate(u, b.min.y, b.max.y)?,
            );
            (moved[2 * k], moved[2 * k + 1]) = (q.x, q.y);
        }
        _ => {
            let (a, b) = (u.int_in_range(0..=n - 1)?, u.int_in_range(0..=n - 1)?);
            moved.swap(2 * a, 2 * b);
            moved.swap(2 * a + 1, 2 * b + 1);
        }
    }
    Ok(moved)
}

/// An evaluation of `moved` in a workspace that has evaluated `first` (so that its cells may
/// be built from the neighbours they had there) has the bits of one in a fresh workspace:
/// energy, gradient, masses, moments, flags and neighbour lists — or the same error.
fn hinted_matches_fresh(domain: &Domain<'_>, steps: &[Vec<f64>]) {
    let n = steps[0].len() / 2;
    let run = |ws: &mut Workspace<'_>, sites: &[f64]| -> Result<Vec<u64>, Error> {
        let mut grad = vec![0.0; 2 * n];
        let e = gersho_core::evaluate(
            domain,
            &Uniform,
            &QuadratureRule::default(),
            sites,
            ws,
            &mut grad,
        )?;
        let mut bits = vec![e.energy.to_bits(), e.mass.to_bits(), e.eps.to_bits()];
        bits.extend(grad.iter().map(|g| g.to_bits()));
        bits.extend(ws.masses().iter().map(|m| m.to_bits()));
        bits.extend(ws.cell_energies().iter().map(|m| m.to_bits()));
        for i in 0..n {
            let (x, y) = ws.first_moment(i);
            bits.extend([x.to_bits(), y.to_bits(), ws.mean_spoke(i).to_bits()]);
            bits.push(u64::from(ws.touches_boundary(i)));
            bits.push(u64::MAX);
            bits.extend(ws.neighbours(i).iter().map(|&j| u64::from(j)));
        }
        Ok(bits)
    };
    let buffers = || {
        (
            vec![0.0; Workspace::f64_len(n)],
            vec![0u32; Workspace::u32_len(n)],
        )
    };
    let ((mut f1, mut u1), (mut f2, mut u2)) = (buffers(), buffers());
    let mut warm = Workspace::new(&mut f1, &mut u1);
    if run(&mut warm, &steps[0]).is_err() {
        return;
    }
    for (k, sites) in steps.iter().enumerate().skip(1) {
        let hinted = run(&mut warm, sites);
        let mut fresh = Workspace::new(&mut f2, &mut u2);
        let expected = run(&mut fresh, sites);
        match (&hinted, &expected) {
            (Ok(a), Ok(b)) => assert!(
                a == b,
                "step {k}: hinted evaluation ({} cells from hints, {} cleared) differs from a \
                 fresh one",
                warm.hinted_cells(),
                warm.cleared_cells()
            ),
            (Err(a), Err(b)) => {
                assert_eq!(
                    a, b,
                    "step {k}: hinted and fresh evaluations fail differently"
                )
            }
            _ => panic!(
                "step {k}: hinted {:?} against fresh {:?}",
                hinted.is_ok(),
                expected.is_ok()
            ),
        }
    }
}

/// Smallest distance between two sites.
fn min_distance(s: &[f64]) -> f64 {
    let n = s.len() / 2;
    let mut best = f64::INFINITY;
    for i in 0..n {
        for j in i + 1..n {
            best = best.min(DVec2::new(s[2 * i] - s[2 * j], s[2 * i + 1] - s[2 * j + 1]).length());
        }
    }
    best
}

/// The errors arbitrary sites may legitimately cause, and that they are right.
fn expected_site_error(e: &Error, s: &[f64], domain: &Domain<'_>) {
    match *e {
        Error::NonFiniteSite { index } => {
            let (x, y) = (s[2 * index], s[2 * index + 1]);
            assert!(
                !gersho_core::geometry::coordinate_ok(x)
                    || !gersho_core::geometry::coordinate_ok(y)
            );
        }
        Error::SiteOutsideDomain { index } => {
            assert!(!domain.contains(DVec2::new(s[2 * index], s[2 * index + 1])));
        }
        Error::DuplicateSites { a, b } => {
            let d = DVec2::new(s[2 * a] - s[2 * b], s[2 * a + 1] - s[2 * b + 1]);
            assert!(
                a != b && d.length() <= 1e-9 * domain.extent(),
                "{a} {b} are {d:?} apart"
            );
        }
        Error::CellTooComplex { .. } => {}
        ref other => panic!("unexpected error {other:?}"),
    }
}

/// Fuzz target `polygon`: arbitrary vertex lists as a domain.
pub fn polygon(data: &[u8]) {
    let mut u = Unstructured::new(data);
    let Ok(rings) = (|| -> ArbResult<Vec<Vec<DVec2>>> {
        let count = u.int_in_range(1usize..=3)?;
        let mut rings = Vec::new();
        for _ in 0..count {
            let len = u.int_in_range(0usize..=12)?;
            let mut ring = Vec::new();
            for _ in 0..len {
                let x = coordinate(&mut u, -4.0, 4.0)?;
                let y = coordinate(&mut u, -4.0, 4.0)?;
                ring.push(DVec2::new(x, y));
            }
            rings.push(ring);
        }
        Ok(rings)
    })() else {
        return;
    };
    let total: usize = rings.iter().map(|r| r.len()).sum();
    let mut vb = vec![DVec2::ZERO; PolygonDomain::vertex_len(total)];
    let mut ub = vec![0; PolygonDomain::u32_len(total, rings.len() - 1)];
    let refs: Vec<&[DVec2]> = rings.iter().map(|r| r.as_slice()).collect();
    let Ok(poly) = PolygonDomain::new(&refs, &mut vb, &mut ub) else {
        return;
    };
    // A valid domain: its area is the shoelace formula's (outer minus holes).
    let shoelace = |r: &[DVec2]| gersho_core::geometry::signed_area(r).abs();
    let expected = shoelace(&rings[0]) - rings[1..].iter().map(|r| shoelace(r)).sum::<f64>();
    let bbox = poly.bounding_box().size();
    assert!(
        (poly.area() - expected).abs() <= 1e-12 * expected.abs().max(bbox.x * bbox.y),
        "{} vs {expected}",
        poly.area()
    );
    // Its cells tile it.
    let domain = Domain::Polygon(poly);
    let seed = u.arbitrary::<u64>().unwrap_or(0);
    let n = u.int_in_range(1usize..=30).unwrap_or(5);
    let s = crate::random_sites(&domain, n, seed);
    match check_evaluation(&domain, &s) {
        Ok(()) => {}
        Err(e) => expected_site_error(&e, &s, &domain),
    }
}

/// Fuzz target `periodic`: cells on arbitrary tori tile them, and the energy is invariant
/// under translating every site (wrapped) by any vector.
pub fn periodic(data: &[u8]) {
    let mut u = Unstructured::new(data);
    let Ok((w, h)) = (|| -> ArbResult<(f64, f64)> {
        Ok((
            0.05 + u.arbitrary::<u16>()? as f64 / 4000.0,
            0.05 + u.arbitrary::<u16>()? as f64 / 4000.0,
        ))
    })() else {
        return;
    };
    let domain = Domain::Periodic(PeriodicDomain::new(w, h).expect("positive sizes"));
    let b = domain.bounding_box();
    let Ok(s) = sites(&mut u, b.min, b.max, 40) else {
        return;
    };
    match check_evaluation(&domain, &s) {
        Ok(()) => {
            let t = DVec2::new(
                u.arbitrary::<u16>().unwrap_or(7) as f64 / 65535.0 * 3.0 * w,
                u.arbitrary::<u16>().unwrap_or(9) as f64 / 65535.0 * 3.0 * h,
            );
            let moved: Vec<f64> = s
                .chunks_exact(2)
                .flat_map(|p| {
                    let q = domain.project(DVec2::new(p[0], p[1]) + t);
                    [q.x, q.y]
                })
                .collect();
            let a = crate::try_eval_rule(&domain, &Uniform, &QuadratureRule::default(), &s)
                .expect("valid");
            match crate::try_eval_rule(&domain, &Uniform, &QuadratureRule::default(), &moved) {
                Ok(b) => assert!(
                    (a.e.energy - b.e.energy).abs() <= 1e-9 * a.e.energy,
                    "translation by {t:?} changed F: {} -> {}",
                    a.e.energy,
                    b.e.energy
                ),
                // Wrapping can merge two sites a rounding error apart across the seam.
                Err(Error::DuplicateSites { .. }) => {}
                Err(e) => panic!("translated sites failed: {e:?}"),
            }
        }
        Err(e) => expected_site_error(&e, &s, &domain),
    }
}

/// A polynomial density of degree ≤ 4 with non-negative values on `[-4, 4]²` (a positive
/// constant plus squares).
#[derive(Debug, Clone, Copy)]
struct Poly {
    c: [f64; 5],
}

impl Density for Poly {
    fn value(&self, p: DVec2) -> f64 {
        let a = self.c[1] * p.x + self.c[2] * p.y;
        let b = self.c[3] * p.x * p.y + self.c[4];
        self.c[0] + a * a + b * b
    }
}

/// Fuzz target `quadrature`: arbitrary triangles and polynomial densities; the default rule
/// (exact to degree 10) must match a high-order rule to 1e-11 relative, and never give NaN.
pub fn quadrature(data: &[u8]) {
    let mut u = Unstructured::new(data);
    let Ok((tri, poly)) = (|| -> ArbResult<([DVec2; 3], Poly)> {
        let mut t = [DVec2::ZERO; 3];
        for v in &mut t {
            *v = DVec2::new(
                u.arbitrary::<i16>()? as f64 / 8192.0,
                u.arbitrary::<i16>()? as f64 / 8192.0,
            );
        }
        let mut c = [0.0; 5];
        for k in &mut c {
            *k = u.arbitrary::<u8>()? as f64 / 64.0;
        }
        c[0] += 0.01;
        Ok((t, Poly { c }))
    })() else {
        return;
    };
    let rule = QuadratureRule::default();
    let reference = QuadratureRule::new(16, 1).expect("fits");
    let origin = DVec2::new(0.1, -0.2);
    let a = rule
        .polygon_moments(&poly, origin, &tri)
        .expect("finite density");
    let b = reference
        .polygon_moments(&poly, origin, &tri)
        .expect("finite density");
    for (x, y) in [
        (a.mass, b.mass),
        (a.second, b.second),
        (a.first.x, b.first.x),
        (a.first.y, b.first.y),
    ] {
        assert!(x.is_finite());
        let scale = b.mass.abs().max(b.second.abs()).max(1e-300);
        assert!(
            (x - y).abs() <= 1e-11 * scale,
            "{x} vs {y} (triangle {tri:?}, {poly:?})"
        );
    }
}

/// Fuzz target `lbfgs`: arbitrary starts and tiny budgets; the energy never rises (beyond its
/// own rounding), never becomes NaN, sites stay in Ω, and a termination reason is returned;
/// the curvature check of the result is finite and repeats its bits.
pub fn lbfgs(data: &[u8]) {
    let mut u = Unstructured::new(data);
    let Ok(which) = u.int_in_range(0usize..=2) else {
        return;
    };
    let domain = fuzz_domain(which);
    let b = domain.bounding_box();
    let Ok(mut s) = sites(&mut u, b.min, b.max, 24) else {
        return;
    };
    let max_iterations = u.int_in_range(0usize..=40).unwrap_or(5);
    let max_evaluations = u.int_in_range(1usize..=80).unwrap_or(10);
    let n = s.len() / 2;
    if gersho_core::validate_sites(&domain, &s).is_err() {
        return;
    }
    let mut f = vec![0.0; Workspace::f64_len(n)];
    let mut uu = vec![0; Workspace::u32_len(n)];
    let mut scratch = vec![0.0; 2 * n];
    let mut mem = vec![0.0; LbfgsMemory::f64_len(2 * n, 7)];
    let ws = Workspace::new(&mut f, &mut uu);
    let mut objective = CvtObjective::new(
        domain,
        Uniform,
        QuadratureRule::default(),
        ws,
        &mut scratch,
        n,
    )
    .expect("sized");
    let mut memory = LbfgsMemory::new(&mut mem, 2 * n, 7).expect("sized");
    let mut config = LbfgsConfig::new();
    config.max_iterations = max_iterations;
    config.max_evaluations = max_evaluations;
    let mut energies = Vec::new();
    let mut observer = |e: &Event| {
        let Event::Iteration { energy, .. } = *e else {
            return ControlFlow::Continue(());
        };
        energies.push(energy);
        ControlFlow::Continue(())
    };
    let start = crate::try_eval_rule(&domain, &Uniform, &QuadratureRule::default(), &s);
    match minimize(&mut objective, &mut s, &config, &mut memory, &mut observer) {
        Ok(report) => {
            let mut prev = start.expect("valid start").e.energy;
            for &e in &energies {
                assert!(
                    e.is_finite() && e <= prev + gersho_core::lbfgs::ROUNDING * prev,
                    "{prev} -> {e}"
                );
                prev = e;
            }
            assert!(report.energy.is_finite());
            objective.canonical(&mut s);
            gersho_core::validate_sites(&domain, &s).expect("final sites in the domain");
            // The report's figures are those of the returned point.
            let fresh = crate::try_eval_rule(&domain, &Uniform, &QuadratureRule::default(), &s)
                .expect("final sites evaluate");
            assert_eq!(
                report.energy.to_bits(),
                fresh.e.energy.to_bits(),
                "{report:?} vs {}",
                fresh.e.energy
            );
            // The curvature check of the result: a finite value within its steps, the same
            // bits twice.
            let (mut hf, mut hu) = (vec![0.0; Hessian::f64_len(n)], vec![0; Hessian::u32_len(n)]);
            let mut objective =
                CvtHessianObjective::new(objective, Hessian::new(&mut hf, &mut hu)).expect("sized");
            let mut config = LanczosConfig::new();
            config.max_steps = 30;
            let mut buf = vec![0.0; LanczosMemory::f64_len(2 * n, 30)];
            let mut memory = LanczosMemory::new(&mut buf, 2 * n, 30).expect("sized");
            let mut curvature = || {
                let (mut grad, mut v) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
                gersho_core::lowest_curvature_direction(
                    &mut objective,
                    &s,
                    &mut grad,
                    &config,
                    &mut memory,
                    &mut v,
                    f64::INFINITY,
                )
                .map(|c| (c, v))
            };
            match curvature() {
                Ok((c, v)) => {
                    // (Sites 1e-150 of their spacing apart have curvatures near 1e150, whose
                    // squares end the run unconverged: still a finite bound.)
                    assert!(c.value.is_finite() && c.steps <= 30, "{c:?}");
                    assert!(v.iter().all(|x| x.is_finite()), "{c:?}");
                    let (again, w) = curvature().expect("the same sites again");
                    assert_eq!(again, c);
                    assert!(v.iter().zip(&w).all(|(a, b)| a.to_bits() == b.to_bits()));
                }
                Err(Error::CurvatureOverflow) => {}
                Err(e) => panic!("curvature check of evaluated sites: {e:?}"),
            }
        }
        // Duplicates (also after projection onto one boundary point) and overflowing cells
        // are typed errors.
        Err(Error::DuplicateSites { .. } | Error::CellTooComplex { .. }) => {}
        Err(e) => panic!("unexpected error {e:?}"),
    }
}

/// Fuzz target `mcm_step`: a few MCM (or descent, or multistart) updates from arbitrary sites
/// with arbitrary settings and tiny budgets: a typed error exactly when a setting is out of
/// range or the start is invalid; otherwise the best never exceeds the start, every figure is
/// finite, the sites end in Ω, and a second run with the same seed, stopped at an arbitrary
/// checkpoint and resumed from it, repeats the bits.
pub fn mcm_step(data: &[u8]) {
    use gersho_core::mcm::{
        mcm_checkpointed, multistart_checkpointed, Acceptance, Cooling, McmConfig, McmMemory,
        McmState,
    };
    use rand_core::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;
    use std::ops::ControlFlow;
    let mut u = Unstructured::new(data);
    let Ok((which, s, config, seed, driver, stop)) = (|| -> ArbResult<_> {
        let which = u.int_in_range(0usize..=2)?;
        let domain = fuzz_domain(which);
        let b = domain.bounding_box();
        let s = sites(&mut u, b.min, b.max, 12)?;
        let mut c = McmConfig::new();
        c.updates = u.int_in_range(0usize..=4)?;
        c.calibration_samples = u.int_in_range(0usize..=3)?;
        c.h = match u.int_in_range(0u8..=3)? {
            0 => f64::from_bits(u.arbitrary()?),
            _ => u.arbitrary::<u8>()? as f64 / 64.0,
        };
        c.cooling = match u.int_in_range(0u8..=2)? {
            0 => Cooling::Power(u.arbitrary::<i8>()? as f64 / 8.0),
            1 => Cooling::Geometric(u.arbitrary::<i8>()? as f64 / 64.0),
            _ => Cooling::Power(f64::from_bits(u.arbitrary()?)),
        };
        c.p0 = match u.int_in_range(0u8..=2)? {
            0 => f64::from_bits(u.arbitrary()?),
            _ => 0.8,
        };
        c.initial_temperature = match u.int_in_range(0u8..=2)? {
            0 => Some(f64::from_bits(u.arbitrary()?)),
            1 => Some(u.arbitrary::<u8>()? as f64 * 1e-4),
            _ => None,
        };
        c.acceptance = if u.arbitrary()? {
            Acceptance::Descent
        } else {
            Acceptance::Metropolis
        };
        c.relocation = match u.int_in_range(0u8..=3)? {
            0 => f64::from_bits(u.arbitrary()?),
            1 => 1.0,
            2 => u.arbitrary::<u8>()? as f64 / 255.0,
            _ => 0.0,
        };
        for stage in [&mut c.intermediate, &mut c.polish] {
            stage.max_iterations = u.int_in_range(0usize..=15)?;
            stage.max_evaluations = u.int_in_range(1usize..=30)?;
        }
        let stop = u.int_in_range(0usize..=c.updates)?;
        Ok((
            which,
            s,
            c,
            u.arbitrary::<u64>()?,
            u.arbitrary::<bool>()?,
            stop,
        ))
    })() else {
        return;
    };
    let domain = fuzz_domain(which);
    let valid_settings = config.h.is_finite()
        && config.h >= 0.0
        && match config.cooling {
            Cooling::Power(r) => r.is_finite() && r >= 0.0,
            Cooling::Geometric(a) => a.is_finite() && a > 0.0 && a <= 1.0,
            _ => true,
        }
        && config.p0 > 0.0
        && config.p0 < 1.0
        && config
            .initial_temperature
            .is_none_or(|t| t.is_finite() && t >= 0.0)
        && (0.0..=1.0).contains(&config.relocation);
    // Like `minimize`, the drivers first project the start into Ω (wrap it on the torus).
    let projected: Vec<f64> = s
        .chunks_exact(2)
        .flat_map(|p| {
            let q = domain.project(DVec2::new(p[0], p[1]));
            [q.x, q.y]
        })
        .collect();
    let valid_start = gersho_core::validate_sites(&domain, &projected).is_ok();
    let n = s.len() / 2;
    // A run: straight, stopped at the checkpoint after update `stop_at` (returning what it
    // saved there), or resumed from such a save.
    type Save = (McmState, Vec<f64>, Xoshiro256PlusPlus);
    let once = |stop_at: Option<usize>, resume: Option<&Save>| {
        let mut f = vec![0.0; Workspace::f64_len(n)];
        let mut uu = vec![0; Workspace::u32_len(n)];
        let mut scratch = vec![0.0; 2 * n];
        let ws = Workspace::new(&mut f, &mut uu);
        let mut objective = CvtObjective::new(
            domain,
            Uniform,
            QuadratureRule::default(),
            ws,
            &mut scratch,
            n,
        )
        .expect("sized");
        let mut lb = vec![0.0; LbfgsMemory::f64_len(2 * n, 7)];
        let mut lbfgs = LbfgsMemory::new(&mut lb, 2 * n, 7).expect("sized");
        let mut mb = vec![0.0; McmMemory::f64_len(2 * n)];
        let mut memory = McmMemory::new(&mut mb, 2 * n).expect("sized");
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        if let Some((_, saved, saved_rng)) = resume {
            let (current, best, scales) = memory.parts_mut();
            current.copy_from_slice(&saved[..2 * n]);
            best.copy_from_slice(&saved[2 * n..4 * n]);
            scales.copy_from_slice(&saved[4 * n..]);
            rng = saved_rng.clone();
        }
        let mut save = None;
        let mut checkpoint = |state: &McmState, m: &McmMemory<'_>, rng: &Xoshiro256PlusPlus| {
            if Some(state.updates) != stop_at {
                return ControlFlow::Continue(());
            }
            save = Some((
                *state,
                [m.current(), m.best(), m.scales()].concat(),
                rng.clone(),
            ));
            ControlFlow::Break(())
        };
        let state = resume.map(|r| &r.0);
        let mut x = s.clone();
        let r = if driver {
            mcm_checkpointed(
                &mut objective,
                &mut x,
                &config,
                &mut rng,
                &mut lbfgs,
                &mut memory,
                state,
                &mut (),
                &mut checkpoint,
            )
        } else {
            multistart_checkpointed(
                &mut objective,
                &mut x,
                &config,
                &mut rng,
                |rng: &mut Xoshiro256PlusPlus, out: &mut [f64]| {
                    gersho_core::sampling::uniform_sites(&domain, rng, out);
                },
                &mut lbfgs,
                &mut memory,
                state,
                &mut (),
                &mut checkpoint,
            )
        };
        objective.canonical(&mut x);
        (r, x, save)
    };
    let (result, x, _) = once(None, None);
    match result {
        Ok(r) => {
            assert!(valid_settings, "accepted invalid settings {config:?}");
            assert!(valid_start, "accepted an invalid start");
            assert!(r.start_energy.is_finite() && r.polish.energy.is_finite());
            assert!(r.best_energy <= r.start_energy, "{r:?}");
            assert!(r.initial_temperature.is_finite() && r.initial_temperature >= 0.0);
            assert!(r.polish.energy <= r.best_energy * (1.0 + 1e-12), "{r:?}");
            assert!(r.updates <= config.updates && r.accepted <= r.updates);
            assert!(r.relocations <= r.updates, "{r:?}");
            assert!(driver || r.relocations == 0, "multistart relocated: {r:?}");
            gersho_core::validate_sites(&domain, &x).expect("final sites in the domain");
            let (stopped, _, save) = once(Some(stop), None);
            let save = save.expect("every update offers a checkpoint");
            // (Its polish, of another best, may fail where the straight run's did not.)
            if let Ok(stopped) = stopped {
                assert_eq!(stopped.updates, stop);
                assert!(stopped.interrupted);
            }
            let (again, y, _) = once(None, Some(&save));
            assert_eq!(again, Ok(r));
            assert!(x.iter().zip(&y).all(|(a, b)| a.to_bits() == b.to_bits()));
        }
        Err(Error::InvalidParameter { .. }) => assert!(!valid_settings),
        // An invalid start, or an overflowing cell: typed errors of the start's evaluation.
        Err(Error::DuplicateSites { .. } | Error::CellTooComplex { .. }) => {}
        Err(Error::NonFiniteSite { .. } | Error::SiteOutsideDomain { .. } | Error::NoSites) => {
            assert!(!valid_start)
        }
        Err(e) => panic!("unexpected error {e:?}"),
    }
}

/// What a `region` input asks for: a region around `centre` (may be out of range) of radii
/// `radii` (may be invalid) in an index of `capacity` entries, minimised within a budget.
#[derive(Debug)]
struct RegionInput {
    which: usize,
    sites: Vec<f64>,
    centre: usize,
    radii: gersho_core::RegionRadii,
    capacity: usize,
    config: LbfgsConfig,
}

fn region_input(u: &mut Unstructured<'_>) -> ArbResult<RegionInput> {
    let which = u.int_in_range(0usize..=7)?;
    let domain = named_domains()[which].1;
    let b = domain.bounding_box();
    let sites = sites(u, b.min, b.max, 40)?;
    let n = sites.len() / 2;
    let centre = u.int_in_range(0..=n)?;
    // Radii in units of the spacing, mostly valid: sorted and finite; sometimes raw bits.
    let spacing = gersho_core::RegionRadii::spacing(domain.area(), n);
    let mut r = [0.0; 3];
    for v in &mut r {
        *v = match u.int_in_range(0u8..=7)? {
            0 => f64::from_bits(u.arbitrary()?),
            _ => spacing * u.arbitrary::<u8>()? as f64 / 16.0,
        };
    }
    if u.int_in_range(0u8..=7)? != 0 {
        r.sort_by(f64::total_cmp);
    }
    let radii = gersho_core::RegionRadii {
        inner: r[0],
        outer: r[1],
        context: r[2],
    };
    let capacity = u.int_in_range(0..=n + 1)?;
    let mut config = LbfgsConfig::new();
    config.max_iterations = u.int_in_range(0usize..=12)?;
    config.max_evaluations = u.int_in_range(1usize..=24)?;
    config.memory = u.int_in_range(1usize..=7)?;
    Ok(RegionInput {
        which,
        sites,
        centre,
        radii,
        capacity,
        config,
    })
}

/// The vector from `a` to `b` by the minimum image (plainly `b − a` off the torus).
fn minimum_image(domain: &Domain<'_>, a: DVec2, b: DVec2) -> DVec2 {
    let mut d = b - a;
    if let Some(p) = domain.period() {
        d.x -= p.x * (d.x / p.x).round();
        d.y -= p.y * (d.y / p.y).round();
    }
    d
}

/// The documented shape of a region found by `select_region` in the evaluation `graph`:
/// ordered counts, distinct in-range indices with the centre first, free sites the whole
/// component of the centre within `R_inner` (in breadth-first order, each found from an
/// earlier one), every free cell's neighbours and theirs evaluated, every evaluated cell's
/// neighbours in the region.
fn check_region_shape(
    domain: &Domain<'_>,
    s: &[f64],
    graph: &Workspace<'_>,
    input: &RegionInput,
    index: &[u32],
    counts: gersho_core::RegionCounts,
) {
    let n = s.len() / 2;
    let gersho_core::RegionCounts {
        free,
        evaluated,
        len,
    } = counts;
    assert!(
        1 <= free && free <= evaluated && evaluated <= len && len <= input.capacity,
        "{counts:?} with capacity {}",
        input.capacity
    );
    assert_eq!(index[0] as usize, input.centre);
    // Position of each site in the region.
    let mut position = vec![usize::MAX; n];
    for (k, &j) in index[..len].iter().enumerate() {
        let j = j as usize;
        assert!(j < n, "index {j} of {n} sites");
        assert_eq!(position[j], usize::MAX, "site {j} twice in the region");
        position[j] = k;
    }
    let at = |j: usize| DVec2::new(s[2 * j], s[2 * j + 1]);
    let c = at(input.centre);
    let inner2 = input.radii.inner * input.radii.inner;
    for (k, &j) in index[..free].iter().enumerate() {
        let j = j as usize;
        assert!(
            minimum_image(domain, c, at(j)).length_squared() <= inner2,
            "free site {j} beyond R_inner"
        );
        let neighbours = graph.neighbours(j);
        if k > 0 {
            assert!(
                neighbours.iter().any(|&m| position[m as usize] < k),
                "free site {j} is not reached from an earlier free site"
            );
        }
        for &m in neighbours {
            let m = m as usize;
            if m == j {
                continue;
            }
            if minimum_image(domain, c, at(m)).length_squared() <= inner2 {
                assert!(
                    position[m] < free,
                    "{m} is connected within R_inner but not free"
                );
            }
            assert!(
                position[m] < evaluated,
                "neighbour {m} of a free cell not evaluated"
            );
            for &q in graph.neighbours(m) {
                assert!(
                    position[q as usize] < evaluated,
                    "second-ring neighbour {q} of a free cell not evaluated"
                );
            }
        }
    }
    for &j in &index[..evaluated] {
        for &m in graph.neighbours(j as usize) {
            assert!(
                position[m as usize] < len,
                "neighbour {m} of evaluated {j} not in the region"
            );
        }
    }
}

/// Fuzz target `region`: a region around an arbitrary centre, of arbitrary radii, in
/// arbitrary sites of each named domain (tori included), minimised on a tiny budget. Either a
/// typed error that the input explains, or: the region has its documented shape, its
/// gradient at the start is the whole gradient of its free sites, and after
/// `minimize_region` the sites are in Ω, only free sites changed, and the region's energy
/// fell by what the whole energy fell (to 1e-9 relative).
pub fn region(data: &[u8]) {
    let mut u = Unstructured::new(data);
    let Ok(input) = region_input(&mut u) else {
        return;
    };
    check_region(&input);
}

fn check_region(input: &RegionInput) {
    use gersho_core::{minimize_region, select_region, Objective, RegionBuffers, RegionObjective};
    let domain = named_domains()[input.which].1;
    let s = &input.sites;
    let n = s.len() / 2;
    let rule = QuadratureRule::default();
    let mut whole_f = vec![0.0; Workspace::f64_len(n)];
    let mut whole_u = vec![0; Workspace::u32_len(n)];
    let mut whole_grad = vec![0.0; 2 * n];
    let mut graph = Workspace::new(&mut whole_f, &mut whole_u);
    let f0 = match gersho_core::evaluate(&domain, &Uniform, &rule, s, &mut graph, &mut whole_grad) {
        Ok(e) => e.energy,
        Err(e) => return expected_site_error(&e, s, &domain),
    };
    let r = input.radii;
    let ok = |v: f64| v.is_finite() && v >= 0.0;
    let valid_radii =
        ok(r.inner) && ok(r.outer) && ok(r.context) && r.inner <= r.outer && r.outer <= r.context;
    let cap = input.capacity;
    let mut marks = vec![0u32; n];
    let mut index = vec![0u32; cap];
    let counts = match select_region(&domain, s, &graph, input.centre, r, &mut marks, &mut index) {
        Ok(counts) => counts,
        Err(Error::InvalidParameter { .. }) => {
            assert!(!valid_radii || input.centre >= n, "{input:?}");
            return;
        }
        Err(Error::TooManySites { .. }) => {
            assert!(valid_radii && input.centre < n);
            assert!(marks.iter().all(|&m| m == 0), "marks zero again");
            // The region, with room for every site, is larger than the capacity.
            let mut all = vec![0u32; n];
            let whole = select_region(&domain, s, &graph, input.centre, r, &mut marks, &mut all)
                .expect("room for every site");
            assert!(whole.len > cap, "{whole:?} fits {cap}");
            return;
        }
        Err(e) => panic!("unexpected error {e:?}"),
    };
    assert!(valid_radii && input.centre < n, "accepted {input:?}");
    assert!(marks.iter().all(|&m| m == 0), "marks zero again");
    check_region_shape(&domain, s, &graph, input, &index, counts);

    // At the start, the region's gradient is the whole gradient of its free sites, and its
    // energy the whole evaluation's free and frame cells'.
    let len = counts.len;
    let (mut rf, mut ru) = (
        vec![0.0; Workspace::f64_len(len)],
        vec![0; Workspace::u32_len(len)],
    );
    let mut scratch = vec![0.0; RegionObjective::<Uniform>::scratch_len(len)];
    let mut objective = RegionObjective::new(
        &domain,
        Uniform,
        rule.clone(),
        s,
        &index,
        counts,
        Workspace::new(&mut rf, &mut ru),
        &mut scratch,
    )
    .expect("a region from select_region");
    let mut x = vec![0.0; 2 * counts.free];
    objective.free_sites(&mut x);
    let mut g = vec![0.0; x.len()];
    let start = match objective.evaluate(&x, &mut g) {
        Ok(start) => start,
        // A torus of few sites: an evaluated cell reaches the rectangle the region is
        // unwrapped into.
        Err(Error::RegionFrameBreached { .. } | Error::RegionSpansPeriod)
            if domain.period().is_some() =>
        {
            return
        }
        // Sites 1e-12 of the extent apart on a line: their strip cells' bisectors are known
        // only to ε·extent/distance, so the region's grid (another clipping order) may find a
        // rounding-level edge to a context site that the whole evaluation did not. A typed
        // error, as documented at `minimize_region`.
        Err(Error::RegionFrameBreached { .. })
            if f64::EPSILON * domain.extent() / min_distance(s).max(f64::MIN_POSITIVE) > 1e-8 =>
        {
            return
        }
        // On a torus, unwrapping adds a period to the coordinates of the sites across the
        // seam, rounding them to its ulps: sites closer than that merge (documented in
        // `region`). The indices are positions in the region.
        Err(Error::DuplicateSites { a, b })
            if domain.period().is_some_and(|w| {
                let (i, j) = (index[a] as usize, index[b] as usize);
                let d = DVec2::new(s[2 * j] - s[2 * i], s[2 * j + 1] - s[2 * i + 1]);
                // The minimum image.
                let d = d - w * (d / w).round();
                d.length() <= 8.0 * f64::EPSILON * domain.extent()
            }) =>
        {
            return
        }
        Err(e) => panic!("a fresh region fails to evaluate: {e:?}"),
    };
    // The region's cells are clipped in another order than the whole's (its grid covers
    // another box), so they agree to rounding, amplified for sites much closer than the
    // extent: a bisector's direction is then only known to ε·extent/distance, its lever arm
    // (as in `cells`).
    let lever = |s: &[f64]| f64::EPSILON * domain.extent() / min_distance(s).max(f64::MIN_POSITIVE);
    let relative = 1e-9 + 1e3 * lever(s);
    let scale = whole_grad.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (k, &j) in index[..counts.free].iter().enumerate() {
        for a in 0..2 {
            let (region, whole) = (g[2 * k + a], whole_grad[2 * j as usize + a]);
            assert!(
                (region - whole).abs() <= relative * scale,
                "gradient of free site {j}: region {region} vs whole {whole}"
            );
        }
    }
    // Sites closer than 1e-6 of the extent (as in `cells`) may share edges below the
    // neighbour threshold (1e-10 of the extent): the graph misses those neighbours, a region
    // walked along it may lack the sites around a frame cell, and that cell's energy is then
    // not the whole's. Its change under the free sites' moves still is (checked below).
    if min_distance(s) >= 1e-6 * domain.extent() {
        let cell_energies = graph.cell_energies();
        let whole_part: f64 = index[..counts.evaluated]
            .iter()
            .map(|&j| cell_energies[j as usize])
            .sum();
        assert!(
            (start - whole_part).abs() <= relative * whole_part.max(1e-13 * f0),
            "region energy {start} vs its cells in the whole evaluation {whole_part}"
        );
    }
    drop(objective);

    let mut moved = s.clone();
    let (mut wf, mut wu) = (
        vec![0.0; Workspace::f64_len(cap)],
        vec![0; Workspace::u32_len(cap)],
    );
    let mut scratch = vec![0.0; RegionBuffers::f64_len(cap, input.config.memory)];
    let report = minimize_region(
        &domain,
        Uniform,
        &rule,
        &mut moved,
        &graph,
        input.centre,
        r,
        &input.config,
        RegionBuffers {
            marks: &mut marks,
            index: &mut index,
            workspace_f64: &mut wf,
            workspace_u32: &mut wu,
            scratch: &mut scratch,
        },
        &mut (),
    );
    let report = match report {
        Ok(report) => report,
        // Free sites projected onto one boundary point, or a cell beyond the scratch.
        Err(Error::DuplicateSites { .. } | Error::CellTooComplex { .. }) => return,
        Err(e) => panic!("unexpected error {e:?}"),
    };
    assert_eq!(report.counts, counts);
    assert_eq!(report.energy_before.to_bits(), start.to_bits());
    assert!(
        report.lbfgs.energy <= start + gersho_core::lbfgs::ROUNDING * start,
        "{report:?}"
    );
    gersho_core::validate_sites(&domain, &moved).expect("sites stay in the domain");
    let mut is_free = vec![false; n];
    for &j in &index[..counts.free] {
        is_free[j as usize] = true;
    }
    for i in (0..n).filter(|&i| !is_free[i]) {
        assert!(
            moved[2 * i].to_bits() == s[2 * i].to_bits()
                && moved[2 * i + 1].to_bits() == s[2 * i + 1].to_bits(),
            "site {i} is not free but moved"
        );
    }
    let f1 = crate::try_eval_rule(&domain, &Uniform, &rule, &moved)
        .expect("the moved sites evaluate")
        .e
        .energy;
    let (dr, dw) = (report.lbfgs.energy - start, f1 - f0);
    let relative = 1e-9 + 1e3 * lever(s).max(lever(&moved));
    assert!(
        (dr - dw).abs() <= relative * dw.abs() + (1e-13 + 1e3 * lever(&moved)) * f0,
        "region ΔF {dr:e}, whole ΔF {dw:e} ({report:?})"
    );
}

/// The domains of the optimiser targets: the unit square, a non-convex hexagon pattern, a
/// torus.
fn fuzz_domain(which: usize) -> Domain<'static> {
    match which {
        0 => Domain::unit(),
        1 => Domain::HexPattern(HexPattern::new(4, 3).expect("valid")),
        _ => Domain::Periodic(PeriodicDomain::new(1.0, 0.7).expect("valid")),
    }
}

/// The domains of the `repair` target: the unit square, the octagon, a small hexagon
/// pattern (non-convex), a torus.
fn repair_domain(which: usize) -> Domain<'static> {
    match which {
        0 => Domain::unit(),
        1 => Domain::oct(),
        2 => Domain::HexPattern(HexPattern::new(4, 3).expect("valid")),
        _ => Domain::Periodic(PeriodicDomain::new(1.0, 0.7).expect("valid")),
    }
}

/// A bad value for a `repair` setting: raw bits, negative, NaN, ±∞ or zero.
fn bad_setting(u: &mut Unstructured<'_>) -> ArbResult<f64> {
    Ok(match u.int_in_range(0u8..=1)? {
        0 => f64::from_bits(u.arbitrary()?),
        _ => [
            -1.0,
            f64::NAN,
            f64::INFINITY,
            0.0,
            -0.0,
            f64::NEG_INFINITY,
            -1e-300,
        ][u.int_in_range(0usize..=6)?],
    })
}

/// A valid `repair` setting around `typical`: within `(0, 2·typical]`.
fn good_setting(u: &mut Unstructured<'_>, typical: f64) -> ArbResult<f64> {
    Ok(typical * (1 + u.arbitrary::<u8>()? as usize) as f64 / 128.0)
}

/// What a `repair` input asks for.
#[derive(Debug)]
struct RepairInput {
    which: usize,
    sites: Vec<f64>,
    config: gersho_core::RepairConfig,
    centre: DVec2,
    seed: u64,
    /// Region capacity of the storage (`None`: room for every site).
    capacity: Option<usize>,
}

/// Sites for `repair`: 20..300 of them, seeded random, snapped to a coarse grid, or a
/// jittered hexagonal lattice with holes, plus near-duplicates and, rarely, raw coordinates.
fn repair_sites_input(u: &mut Unstructured<'_>, domain: &Domain<'_>) -> ArbResult<Vec<f64>> {
    use rand_core::SeedableRng;
    let n = u.int_in_range(20usize..=300)?;
    let b = domain.bounding_box();
    let size = b.size();
    let mut rng = crate::Lcg::new(u.arbitrary()?);
    let mut s = Vec::with_capacity(2 * n);
    match u.int_in_range(0u8..=2)? {
        0 => s = crate::random_sites(domain, n, u.arbitrary()?),
        1 => {
            // Snapped to a grid of `cells` per side (collisions are duplicates).
            let cells = u.int_in_range(2u32..=64)? as f64;
            let mut random = vec![0.0; 2 * n];
            let mut r = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(u.arbitrary()?);
            gersho_core::sampling::uniform_sites(domain, &mut r, &mut random);
            for p in random.chunks_exact(2) {
                let snap =
                    |v: f64, lo: f64, w: f64| lo + ((v - lo) / w * cells).round() * w / cells;
                let q = DVec2::new(snap(p[0], b.min.x, size.x), snap(p[1], b.min.y, size.y));
                let q = domain.project(q);
                s.extend([q.x, q.y]);
            }
        }
        _ => {
            // A hexagonal lattice of about n sites, jittered, with a fraction deleted
            // (vacancies make defects); rows and offset from the input.
            let a = (2.0 * domain.area() / (3f64.sqrt() * n as f64)).sqrt();
            let jitter = a * u.arbitrary::<u8>()? as f64 / 512.0;
            let holes = u.arbitrary::<u8>()? as f64 / 1024.0;
            let angle = u.arbitrary::<u8>()? as f64 / 256.0 * core::f64::consts::FRAC_PI_3;
            let (c, sn) = (angle.cos(), angle.sin());
            let centre = b.min + 0.5 * size;
            let reach = (size.length() / a) as i64 + 1;
            for row in -reach..=reach {
                for col in -reach..=reach {
                    let (x, y) = (
                        (col as f64 + 0.5 * (row & 1) as f64) * a,
                        row as f64 * a * 0.75f64.sqrt(),
                    );
                    let mut p = centre + DVec2::new(c * x - sn * y, sn * x + c * y);
                    p +=
                        DVec2::new(rng.next_f64() * 2.0 - 1.0, rng.next_f64() * 2.0 - 1.0) * jitter;
                    if domain.contains(p) && rng.next_f64() >= holes && s.len() < 2 * 400 {
                        s.extend([p.x, p.y]);
                    }
                }
            }
        }
    }
    // Near-duplicates of earlier sites, and rarely a raw coordinate (invalid sites).
    for _ in 0..u.int_in_range(0u8..=3)? {
        let m = s.len() / 2;
        if m == 0 {
            break;
        }
        let k = u.int_in_range(0..=m - 1)?;
        // From far below to far above the duplicate threshold (1e-9 of the extent).
        let scale = 10f64.powi(-u.int_in_range(6i32..=13)?);
        let nudge = u.arbitrary::<i8>()? as f64 * scale * size.x;
        let q = domain.project(DVec2::new(s[2 * k] + nudge, s[2 * k + 1] - nudge));
        let j = u.int_in_range(0..=m - 1)?;
        s[2 * j] = q.x;
        s[2 * j + 1] = q.y;
    }
    if u.int_in_range(0u8..=15)? == 0 && !s.is_empty() {
        let j = u.int_in_range(0..=s.len() - 1)?;
        s[j] = coordinate(u, b.min.x, b.max.x)?;
    }
    Ok(s)
}

fn repair_input(u: &mut Unstructured<'_>) -> ArbResult<RepairInput> {
    let which = u.int_in_range(0usize..=3)?;
    let domain = repair_domain(which);
    let sites = repair_sites_input(u, &domain)?;
    let mut config = gersho_core::RepairConfig::new();
    config.inner = good_setting(u, 7.0)?;
    config.outer = config.inner + good_setting(u, 3.0)?;
    config.relax = good_setting(u, 2.0)?;
    config.perturbation = good_setting(u, 0.6)?;
    config.front_tolerance = good_setting(u, 1.0 / 6.0)?;
    config.border_band = good_setting(u, 3.0)?;
    config.max_energy_rise = match u.int_in_range(0u8..=3)? {
        0 => f64::INFINITY,
        1 => 0.0,
        _ => good_setting(u, 1e-3)?,
    };
    // One input in four spoils a setting (inner > outer among the ways).
    if u.int_in_range(0u8..=3)? == 0 {
        match u.int_in_range(0u8..=7)? {
            0 => config.inner = bad_setting(u)?,
            1 => config.outer = bad_setting(u)?,
            2 => config.relax = bad_setting(u)?,
            3 => config.perturbation = bad_setting(u)?,
            4 => config.front_tolerance = bad_setting(u)?,
            5 => config.border_band = bad_setting(u)?,
            6 => config.max_energy_rise = bad_setting(u)?,
            _ => config.inner = config.outer * (1.0 + good_setting(u, 1.0)?),
        }
    }
    config.generation = u.arbitrary()?;
    config.tries = u.int_in_range(0usize..=3)?;
    config.max_steps = u.int_in_range(0usize..=3)?;
    config.local.max_iterations = u.int_in_range(0usize..=8)?;
    config.local.max_evaluations = u.int_in_range(1usize..=12)?;
    config.local.memory = u.int_in_range(1usize..=7)?;
    let b = domain.bounding_box();
    let centre = DVec2::new(
        coordinate(u, b.min.x, b.max.x)?,
        coordinate(u, b.min.y, b.max.y)?,
    );
    let seed = u.arbitrary()?;
    let capacity = match u.int_in_range(0u8..=7)? {
        0 => Some(u.int_in_range(1usize..=64)?),
        _ => None,
    };
    Ok(RepairInput {
        which,
        sites,
        config,
        centre,
        seed,
        capacity,
    })
}

/// The defects of `sites` as `repair_defects` defines them, from a fresh evaluation:
/// interior cells (off ∂Ω) of valence ≠ 6 farther than `border_band · r` from ∂Ω, `r` half
/// the hexagonal spacing. Returns the count and the energy.
fn count_defects(
    domain: &Domain<'_>,
    border_band: f64,
    sites: &[f64],
) -> Result<(usize, f64), Error> {
    let n = sites.len() / 2;
    let mut f = vec![0.0; Workspace::f64_len(n)];
    let mut uu = vec![0; Workspace::u32_len(n)];
    let mut grad = vec![0.0; 2 * n];
    let mut ws = Workspace::new(&mut f, &mut uu);
    let e = gersho_core::evaluate(
        domain,
        &Uniform,
        &QuadratureRule::default(),
        sites,
        &mut ws,
        &mut grad,
    )?;
    let band = border_band * 0.5 * gersho_core::RegionRadii::spacing(domain.area(), n);
    let defects = (0..n)
        .filter(|&i| {
            let p = DVec2::new(sites[2 * i], sites[2 * i + 1]);
            let in_band = domain
                .nearest_boundary_point(p)
                .is_some_and(|q| (q - p).length() < band);
            !ws.touches_boundary(i) && ws.neighbours(i).len() != 6 && !in_band
        })
        .count();
    Ok((defects, e.energy))
}

/// Fuzz target `repair`: `repair_defects` on 20..300 sites (random, grid-snapped, jittered
/// hexagonal lattices with holes, near-duplicates) in four domains (a torus among them),
/// with arbitrary settings (bad ones included), centre and seed, a few steps and tiny local
/// budgets. Either the typed error the input explains (bad settings: `InvalidParameter`; bad
/// sites: their evaluation's errors), or: the sites end finite and in Ω, the reported energies
/// are the bits of fresh evaluations of the start and the result, the reported defect counts
/// are the recomputed ones, `accepted ≤ tries`, `hard ≤ steps ≤ max_steps`, one observer
/// event per step, and a second run with the same seed gives the same bits.
pub fn repair(data: &[u8]) {
    let mut u = Unstructured::new(data);
    let Ok(input) = repair_input(&mut u) else {
        return;
    };
    check_repair(&input);
}

fn check_repair(input: &RepairInput) {
    use gersho::repair::RepairStorage;
    use rand_core::SeedableRng;
    let domain = repair_domain(input.which);
    let config = &input.config;
    let n = input.sites.len() / 2;
    let run = || {
        let mut storage = match input.capacity {
            Some(cap) => RepairStorage::with_capacity(n, config.local.memory, cap),
            None => RepairStorage::with_capacity(n, config.local.memory, n),
        };
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(input.seed);
        let mut sites = input.sites.clone();
        let mut events = 0usize;
        let mut observer = |event: &Event| {
            if let Event::Repair { step, .. } = *event {
                events += 1;
                assert_eq!(step, events, "steps are reported in order");
            }
            ControlFlow::Continue(())
        };
        let result = gersho_core::repair_defects(
            &domain,
            Uniform,
            &QuadratureRule::default(),
            config,
            input.centre,
            &mut rng,
            storage.buffers(),
            &mut sites,
            &mut observer,
        );
        (result, sites, events)
    };
    let pos = |v: f64| v.is_finite() && v > 0.0;
    let non_neg = |v: f64| v.is_finite() && v >= 0.0;
    let valid_settings = pos(config.inner)
        && pos(config.outer)
        && config.inner <= config.outer
        && non_neg(config.relax)
        && non_neg(config.perturbation)
        && non_neg(config.front_tolerance)
        && non_neg(config.border_band)
        && config.max_energy_rise >= 0.0
        && (config.tries > 0 || config.generation);
    let start = count_defects(&domain, config.border_band, &input.sites);
    let (result, sites, events) = run();
    let report = match result {
        Ok(report) => report,
        Err(Error::InvalidParameter { .. }) => {
            assert!(!valid_settings, "rejected valid settings {config:?}");
            return;
        }
        Err(e) => {
            assert!(valid_settings, "accepted invalid settings {config:?}");
            assert_eq!(
                start.as_ref().err(),
                Some(&e),
                "an error the start does not explain"
            );
            expected_site_error(&e, &input.sites, &domain);
            assert!(
                same_bits(&sites, &input.sites),
                "the sites are untouched on error"
            );
            return;
        }
    };
    assert!(valid_settings, "accepted invalid settings {config:?}");
    let (defects_before, energy_before) = start.expect("the start evaluated in the run");
    assert!(
        sites.chunks_exact(2).all(|p| {
            let p = DVec2::new(p[0], p[1]);
            p.is_finite() && domain.contains(p)
        }),
        "a site left the domain"
    );
    let (defects_after, energy_after) =
        count_defects(&domain, config.border_band, &sites).expect("the returned sites evaluate");
    assert_eq!(
        report.energy_before.to_bits(),
        energy_before.to_bits(),
        "{report:?}"
    );
    assert_eq!(
        report.energy_after.to_bits(),
        energy_after.to_bits(),
        "{report:?}"
    );
    assert_eq!(report.defects_before, defects_before, "{report:?}");
    assert_eq!(report.defects_after, defects_after, "{report:?}");
    assert!(report.accepted <= report.tries, "{report:?}");
    assert!(
        report.hard <= report.steps && report.steps <= config.max_steps,
        "{report:?}"
    );
    let per_step = usize::from(config.generation) + config.tries;
    assert!(report.tries <= report.steps * per_step, "{report:?}");
    // A step ends in one kept try, or its defect joins the hard set.
    assert_eq!(report.accepted + report.hard, report.steps, "{report:?}");
    assert_eq!(events, report.steps, "one event per step");
    assert!(!report.interrupted);
    if report.accepted == 0 {
        assert!(
            same_bits(&sites, &input.sites),
            "nothing kept, nothing moved"
        );
    }
    let (again, sites_again, _) = run();
    assert_eq!(again, Ok(report), "same seed, same report");
    assert!(same_bits(&sites, &sites_again), "same seed, same sites");
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Fuzz target `parsers`: the adapter's site, polygon and picture (PGM, PNG) files and domain
/// names: typed errors only, parsed sites written back read as the same bits, and a parsed
/// picture's densities within [ε, 1 + ε].
pub fn parsers(data: &[u8]) {
    if let Ok(img) = gersho::image::GreyImage::from_bytes(data) {
        let eps = gersho::image::IMAGE_EPSILON;
        for r in 0..img.height() {
            for c in 0..img.width() {
                let rho = img.pixel(c, r).expect("inside");
                assert!((eps..=1.0 + eps).contains(&rho), "{rho} at ({c}, {r})");
            }
        }
    }
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(s) = gersho::sites_io::parse_sites(text) {
        let back = gersho::sites_io::parse_sites(&gersho::sites_io::format_sites(&s))
            .expect("own output parses");
        assert!(
            s.iter().zip(&back).all(|(a, b)| a.to_bits() == b.to_bits()) && s.len() == back.len()
        );
    }
    if let Ok(rings) = gersho::problem::parse_polygon(text) {
        let _ = gersho::DomainSpec::from_rings("fuzz", &rings);
    }
    if !text.contains('/') && text.len() < 64 {
        let _ = gersho::DomainSpec::parse(text);
        let _ = gersho::DensityKind::parse(text);
    }
}

/// Runs a harness on `data`; used by the replay test.
pub fn run(target: &str, data: &[u8]) {
    match target {
        "cells" => cells(data),
        "polygon" => polygon(data),
        "periodic" => periodic(data),
        "quadrature" => quadrature(data),
        "lbfgs" => lbfgs(data),
        "mcm_step" => mcm_step(data),
        "parsers" => parsers(data),
        "region" => region(data),
        "repair" => repair(data),
        "surface" => surface(data),
        other => panic!("no harness named {other}"),
    }
}

/// The harness names.
pub const TARGETS: [&str; 10] = [
    "cells",
    "polygon",
    "periodic",
    "quadrature",
    "lbfgs",
    "mcm_step",
    "parsers",
    "region",
    "repair",
    "surface",
];

/// The pieces of every cell in every triangle by brute force: each triangle clipped by the
/// bisector half-spaces of *all* other sites (no grid, no security radius, no flood), their
/// areas and energies summed per site.
fn surface_reference(v: &[DVec3], t: &[[u32; 3]], sites: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = sites.len() / 3;
    let at = |i: usize| DVec3::new(sites[3 * i], sites[3 * i + 1], sites[3 * i + 2]);
    let (mut area, mut energy) = (vec![0.0; n], vec![0.0; n]);
    for tri in t {
        for i in 0..n {
            let xi = at(i);
            let mut poly: Vec<DVec3> = tri.iter().map(|&k| v[k as usize]).collect();
            for j in 0..n {
                if j == i || poly.is_empty() {
                    continue;
                }
                let (xj, mid) = (at(j), (xi + at(j)) * 0.5);
                let side = |p: DVec3| (p - mid).dot(xj - xi);
                // A triangle in the bisector (sites mirrored in its plane, every corner's
                // side exactly zero) goes to the lower-numbered site, as the core rules.
                let corners = tri.map(|k| v[k as usize]);
                if corners.iter().all(|&p| side(p) == 0.0) {
                    if j < i {
                        poly.clear();
                    }
                    continue;
                }
                let mut out = Vec::new();
                for k in 0..poly.len() {
                    let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
                    let (sa, sb) = (side(a), side(b));
                    if sa <= 0.0 {
                        out.push(a);
                    }
                    if (sa < 0.0 && sb > 0.0) || (sa > 0.0 && sb < 0.0) {
                        out.push(a + (b - a) * (sa / (sa - sb)));
                    }
                }
                poly = if out.len() >= 3 { out } else { Vec::new() };
            }
            for k in 1..poly.len().saturating_sub(1) {
                let (a, b, c) = (poly[0] - xi, poly[k] - xi, poly[k + 1] - xi);
                // The area from the vertices' own differences (not through the site, whose
                // distance would cost digits on a small mesh).
                let s = 0.5 * (poly[k] - poly[0]).cross(poly[k + 1] - poly[0]).length();
                area[i] += s;
                // ∫|u|² over a triangle = A/12 (|a+b+c|² + |a|² + |b|² + |c|²).
                energy[i] += s / 12.0
                    * ((a + b + c).length_squared()
                        + a.length_squared()
                        + b.length_squared()
                        + c.length_squared());
            }
        }
    }
    (area, energy)
}

/// How far rounding may move the cells' areas (and, times the second value, a bound on the
/// squared distance from a site to the mesh, their energies) where a bisector meets a
/// triangle at a grazing angle. The side test of a point `p` against the bisector of `x_i`
/// and `x_j` (`d = x_j − x_i`) is good to about `ε(|x − a| + |d|)|d|` (in the frame of the
/// triangle's corner `a`), and moves the bisector's trace in the triangle by that over
/// `|d_t|`, the part of `d` in the triangle's plane: for two sites nearly mirrored in the
/// plane (`d_t` ≈ 1e-10 `|d|`), one ulp of a coordinate moves the trace by 1e-7, far beyond
/// the 1e-9 of the comparison, in the core and in the reference alike, and the two round
/// differently. Each triangle whose bisector passes within that slack adds the area swept,
/// at most its own.
fn bisector_conditioning(mesh: &gersho_core::surface::SurfaceMesh<'_>, s: &[f64]) -> (f64, f64) {
    let n = s.len() / 3;
    let at = |i: usize| DVec3::from_slice(&s[3 * i..]);
    let (mut tol, mut reach2) = (0.0f64, 0.0f64);
    for k in 0..mesh.triangles().len() {
        let [a, b, c] = mesh.corners(k);
        let normal = (b - a).cross(c - a).normalize_or_zero();
        let tri_area = 0.5 * (b - a).cross(c - a).length();
        let perimeter = (b - a).length() + (c - b).length() + (a - c).length();
        for i in 0..n {
            for p in [a, b, c] {
                reach2 = reach2.max((p - at(i)).length_squared());
            }
            for j in 0..i {
                let (xi, xj) = (at(i), at(j));
                let d = xj - xi;
                let slack = 64.0
                    * f64::EPSILON
                    * ((xi - a).length() + (xj - a).length() + a.length() + d.length())
                    * d.length();
                let mid = (xi + xj) * 0.5;
                let sides = [a, b, c].map(|p| (p - mid).dot(d));
                let lowest = sides.iter().copied().fold(f64::INFINITY, f64::min);
                let highest = sides.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                if lowest > slack || highest < -slack {
                    continue; // the bisector passes clear of the triangle
                }
                let tangential = (d - normal * normal.dot(d)).length();
                let swept = if tangential > 0.0 {
                    perimeter * slack / tangential
                } else {
                    f64::INFINITY
                };
                tol += swept.min(tri_area);
            }
        }
    }
    (tol, reach2)
}

/// Surface RVDs: a flat square, a closed cube-sphere or a mesh from the bytes; sites on
/// corners, edges, faces, off the surface, duplicated, non-finite. A successful evaluation
/// covers the mesh (Σ cell areas = its area), has finite, non-negative figures, dual
/// triangles of distinct sites counted into the valences, and equals the brute-force
/// clipping of every triangle by every bisector; a rejection is the typed error its input
/// deserves. The evaluation as jobs of an executor (two job slots, run last first) gives the
/// same bits, or the same error. Nearest points on the mesh agree with a scan of every
/// triangle.
pub fn surface(data: &[u8]) {
    use gersho_core::surface::{
        closest_point_on_triangle, evaluate_surface, evaluate_surface_on, SurfaceMesh,
        SurfaceWorkspace, VertexDensity,
    };
    let mut u = Unstructured::new(data);
    let Ok(kind) = u.int_in_range(0u8..=2) else {
        return;
    };
    let (v, t) = match kind {
        0 => crate::flat_square(u.int_in_range(1usize..=4).unwrap_or(1)),
        1 => crate::cube_sphere(u.int_in_range(1usize..=3).unwrap_or(1)),
        _ => {
            let nv = u.int_in_range(3usize..=8).unwrap_or(3);
            let mut v = Vec::new();
            for _ in 0..nv {
                let mut c = [0.0; 3];
                for x in &mut c {
                    *x = coordinate(&mut u, -1.0, 1.0).unwrap_or(0.0);
                }
                v.push(DVec3::from_array(c));
            }
            let nt = u.int_in_range(1usize..=6).unwrap_or(1);
            let t: Vec<[u32; 3]> = (0..nt)
                .map(|_| [0; 3].map(|_| u.int_in_range(0u32..=nv as u32).unwrap_or(0)))
                .collect();
            (v, t)
        }
    };
    let mut buf = vec![0u32; SurfaceMesh::u32_len(t.len())];
    let mesh = match SurfaceMesh::new(&v, &t, &mut buf) {
        Ok(m) => m,
        Err(_) => {
            assert_eq!(kind, 2, "a generated mesh was rejected");
            return;
        }
    };
    // Sites: mesh vertices, points on edges and faces, free points, copies.
    let n = u.int_in_range(1usize..=12).unwrap_or(1);
    let mut s: Vec<f64> = Vec::new();
    let (lo, hi) = mesh.bounds();
    for _ in 0..n {
        let p = match u.int_in_range(0u8..=4).unwrap_or(0) {
            0 => v[t[u.choose_index(t.len()).unwrap_or(0)][0] as usize],
            1 | 2 => {
                let c = mesh.corners(u.choose_index(t.len()).unwrap_or(0));
                let a = u.arbitrary::<u16>().unwrap_or(0) as f64 / 65535.0;
                let b = if u.arbitrary::<bool>().unwrap_or(false) {
                    0.0
                } else {
                    (1.0 - a) * (u.arbitrary::<u16>().unwrap_or(0) as f64 / 65535.0)
                };
                c[0] * (1.0 - a - b) + c[1] * a + c[2] * b
            }
            3 if s.len() >= 3 => {
                let k = u.choose_index(s.len() / 3).unwrap_or(0);
                DVec3::new(s[3 * k], s[3 * k + 1], s[3 * k + 2])
            }
            _ => DVec3::new(
                coordinate(&mut u, lo.x - 0.5, hi.x + 0.5).unwrap_or(0.0),
                coordinate(&mut u, lo.y - 0.5, hi.y + 0.5).unwrap_or(0.0),
                coordinate(&mut u, lo.z - 0.5, hi.z + 0.5).unwrap_or(0.0),
            ),
        };
        s.extend([p.x, p.y, p.z]);
    }
    // Then, while the input asks, mirrors of earlier sites in a triangle's plane, nudged
    // along it by 1e-8 to 1e-14 of the extent or not at all: pairs whose bisector lies almost
    // in the triangle, the ties of the core's clipping. (After the sites above, so that the
    // inputs found before still decode as they did.)
    let extent = (hi - lo).max_element();
    while s.len() < 3 * 16 && u.arbitrary::<bool>().unwrap_or(false) {
        let p = DVec3::from_slice(&s[3 * u.choose_index(s.len() / 3).unwrap_or(0)..]);
        let [a, b, c] = mesh.corners(u.choose_index(t.len()).unwrap_or(0));
        let normal = (b - a).cross(c - a).normalize_or_zero();
        let mirrored = p - normal * (2.0 * (p - a).dot(normal));
        let e = u.int_in_range(8i32..=15).unwrap_or(15);
        let nudge = if e == 15 {
            0.0
        } else {
            extent * 10f64.powi(-e)
        };
        let q = mirrored + (b - a).normalize_or_zero() * nudge;
        s.extend([q.x, q.y, q.z]);
    }
    let n = s.len() / 3;
    let mut f = vec![0.0; SurfaceWorkspace::f64_len(n)];
    let mut w = vec![0u32; SurfaceWorkspace::u32_len(n)];
    let mut ws = SurfaceWorkspace::new(&mut f, &mut w);
    let bad = s
        .iter()
        .any(|c| !c.is_finite() || c.abs() > gersho_core::surface::MAX_COORDINATE);
    let reach = gersho_core::surface::SITE_REACH * (hi - lo).max_element();
    let far = (0..n).any(|i| {
        let p = DVec3::from_slice(&s[3 * i..]);
        p.cmplt(lo - reach).any() || p.cmpgt(hi + reach).any()
    });
    // Coincident to the core: closer than MIN_SEPARATION of the mesh's extent.
    let apart2 = |i: usize, j: usize| {
        (DVec3::from_slice(&s[3 * i..]) - DVec3::from_slice(&s[3 * j..])).length_squared()
    };
    let coincident2 = (gersho_core::surface::MIN_SEPARATION * (hi - lo).max_element()).powi(2);
    let duplicate = (0..n).any(|i| (0..i).any(|j| apart2(i, j) <= coincident2));
    let result = evaluate_surface(&mesh, &VertexDensity::UNIFORM, &s, &mut ws);
    {
        let mut pf = vec![0.0; SurfaceWorkspace::f64_len_with_jobs(n, 2)];
        let mut pu = vec![0u32; SurfaceWorkspace::u32_len_with_jobs(n, 2)];
        let mut pws = SurfaceWorkspace::with_jobs(&mut pf, &mut pu, 2);
        let parallel = evaluate_surface_on(
            &crate::Backwards,
            &mesh,
            &VertexDensity::UNIFORM,
            &s,
            &mut pws,
        );
        match (&result, &parallel) {
            (Ok(a), Ok(b)) => assert_eq!(
                crate::surface_fingerprint(a, &ws),
                crate::surface_fingerprint(b, &pws),
                "jobs changed the bits: {s:?}"
            ),
            (a, b) => assert_eq!(a.err(), b.err(), "jobs changed the outcome: {s:?}"),
        }
    }
    match result {
        Ok(sum) => {
            assert!(!bad && !duplicate && !far, "accepted bad sites {s:?}");
            let scale = mesh.area();
            // An area from cross products is good to about ε·(longest edge)² per triangle,
            // whatever its size: a sliver's area (validation lets through 1e-12 of its edge²)
            // has fewer good digits than 1e-9.
            let conditioning: f64 = (0..t.len())
                .map(|k| {
                    let [a, b, c] = mesh.corners(k);
                    (b - a)
                        .length_squared()
                        .max((c - b).length_squared())
                        .max((a - c).length_squared())
                })
                .sum::<f64>()
                * 64.0
                * f64::EPSILON;
            let area_tol = 1e-9 * scale + conditioning;
            assert!(
                (sum.area - scale).abs() <= area_tol,
                "cells cover {} of {scale}: {s:?}, areas {:?}, mesh {kind} of {} triangles",
                sum.area,
                ws.areas(),
                t.len()
            );
            assert!(sum.energy.is_finite() && sum.energy >= 0.0);
            let mut valence = vec![0usize; n];
            for k in 0..ws.dual_triangle_count() {
                let ([a, b, c], tri) = ws.dual_triangle(k);
                assert!(a < b && b < c && (c as usize) < n && (tri as usize) < t.len());
                for x in [a, b, c] {
                    valence[x as usize] += 1;
                }
            }
            assert!((0..n).all(|i| ws.valence(i) == valence[i]));
            // The brute force, where the sites' spacing is well above rounding.
            let spacing = (0..n)
                .flat_map(|i| (0..i).map(move |j| (i, j)))
                .map(|(i, j)| {
                    (DVec3::from_slice(&s[3 * i..]) - DVec3::from_slice(&s[3 * j..])).length()
                })
                .fold(f64::INFINITY, f64::min);
            let extent = (hi - lo).max_element();
            if spacing > 1e-6 * extent && s.iter().all(|c| c.abs() < 1e3) {
                let (area, energy) = surface_reference(&v, &t, &s);
                let (cut_tol, reach2) = bisector_conditioning(&mesh, &s);
                for i in 0..n {
                    let tol = 1e-9 * scale.max(energy[i]) + 1e-12;
                    assert!(
                        (ws.areas()[i] - area[i]).abs() <= area_tol + cut_tol,
                        "area {i}: {} vs {}; {s:?}",
                        ws.areas()[i],
                        area[i]
                    );
                    assert!(
                        (ws.cell_energies()[i] - energy[i]).abs()
                            <= tol * (1.0 + extent * extent) + cut_tol * reach2,
                        "energy {i}: {} vs {}; {s:?}",
                        ws.cell_energies()[i],
                        energy[i]
                    );
                }
            }
        }
        Err(Error::NonFiniteSite { .. }) => assert!(bad),
        Err(Error::SiteOutsideDomain { index }) => {
            assert!(far && !bad, "{s:?}");
            let p = DVec3::from_slice(&s[3 * index..]);
            assert!(p.cmplt(lo - reach).any() || p.cmpgt(hi + reach).any());
        }
        Err(Error::DuplicateSites { a, b }) => {
            assert!(duplicate && apart2(a, b) <= coincident2)
        }
        Err(e) => panic!("unexpected {e:?} for {s:?}"),
    }
    // Nearest points: the grid's answer is the scan's.
    for k in 0..n {
        let q = DVec3::from_slice(&s[3 * k..]);
        if !q.is_finite() || q.abs().max_element() > 1e6 {
            continue;
        }
        let got = mesh.nearest_point(q);
        let best = (0..t.len())
            .map(|tri| (closest_point_on_triangle(q, mesh.corners(tri)) - q).length_squared())
            .fold(f64::INFINITY, f64::min);
        assert_eq!(
            (got.point - q).length_squared(),
            best,
            "nearest point of {q}"
        );
    }
}
