//! Restricted Voronoi cells against the brute-force reference: total mass, per-cell moments,
//! neighbour relation, on random and on near-degenerate inputs, in every domain.

use gersho_core::DVec2;
use gersho_core::{Domain, PeriodicDomain, Uniform};
use gersho_tests::{
    clustered_sites, compare_with_reference, eval, named_domains, random_sites, sorted,
    try_eval_rule, Edge, Lcg, NeighbourCheck, RefDomain,
};

fn report(bad: &[String]) -> String {
    let mut s = bad.iter().take(20).cloned().collect::<Vec<_>>().join("\n");
    if bad.len() > 20 {
        s.push_str(&format!("\n… and {} more", bad.len() - 20));
    }
    s
}

fn mass_sums(names: &[&str], ns: &[usize]) {
    let mut bad = Vec::new();
    for (name, domain, reference) in named_domains() {
        if !names.contains(&name) {
            continue;
        }
        let area = reference.area();
        assert!(
            (domain.area() - area).abs() <= 1e-12 * area,
            "{name}: core area {} vs SPEC area {area}",
            domain.area()
        );
        for &n in ns {
            let sites = random_sites(&domain, n, 1000 + n as u64);
            match try_eval_rule(
                &domain,
                &Uniform,
                &gersho_core::QuadratureRule::default(),
                &sites,
            ) {
                Ok(r) => {
                    let sum: f64 = r.masses.iter().sum();
                    if (sum - area).abs() > 1e-12 * area || (r.e.mass - area).abs() > 1e-12 * area {
                        bad.push(format!(
                            "{name} n={n}: Σm = {sum}, e.mass = {}, |Ω| = {area} (rel {:.3e})",
                            r.e.mass,
                            (sum - area).abs() / area
                        ));
                    }
                    if r.masses.iter().any(|&m| m <= 0.0) {
                        bad.push(format!("{name} n={n}: a cell has no positive mass"));
                    }
                }
                Err(e) => bad.push(format!("{name} n={n}: error {e:?}")),
            }
        }
    }
    assert!(bad.is_empty(), "{}", report(&bad));
}

/// (a) Σ m_i = |Ω| to 1e-12 relative, n = 1 … 5000, every domain (in hexpat 20×20 a cell of
/// few sites spans hundreds of hexagons).
#[test]
fn masses_sum_to_area() {
    let all = [
        "unit",
        "sq1",
        "sq2",
        "oct",
        "hex",
        "periodic1x1",
        "periodic2x0.7",
    ];
    mass_sums(&all, &[1, 2, 10, 500, 5000]);
    mass_sums(&["hexpat20x20"], &[1, 2, 10, 50, 100, 500, 5000]);
    // n = 100, seed 27 once overflowed the per-cell fragment scratch.
    let d = named_domains().remove(5).1;
    let sites = random_sites(&d, 100, 27);
    let r = try_eval_rule(
        &d,
        &Uniform,
        &gersho_core::QuadratureRule::default(),
        &sites,
    );
    let sum: f64 = r.expect("hexpat n=100 seed 27").masses.iter().sum();
    assert!((sum - d.area()).abs() <= 1e-12 * d.area());
}

fn reference_agreement(names: &[&str], ns: &[usize], check: NeighbourCheck) {
    let mut bad = Vec::new();
    for (name, domain, reference) in named_domains() {
        if !names.contains(&name) {
            continue;
        }
        for &n in ns {
            for seed in 0..2u64 {
                let sites = random_sites(&domain, n, 7 * n as u64 + seed);
                match compare_with_reference(&domain, &reference, &sites, check) {
                    Ok(b) => bad.extend(b.into_iter().map(|s| format!("{name} n={n}: {s}"))),
                    Err(e) => bad.push(format!("{name} n={n} seed {seed}: error {e:?}")),
                }
            }
        }
    }
    assert!(bad.is_empty(), "{}", report(&bad));
}

/// (b) + (d) per-cell mass, energy, first moment, boundary flag and neighbour list equal the
/// brute-force reference on random sites.
#[test]
fn cells_match_reference_convex_and_periodic() {
    reference_agreement(
        &[
            "unit",
            "sq1",
            "sq2",
            "oct",
            "hex",
            "periodic1x1",
            "periodic2x0.7",
        ],
        &[1, 2, 3, 5, 10, 40, 300],
        NeighbourCheck::Exact,
    );
}

/// (b) + (d) in the non-convex hexagon pattern.
#[test]
fn cells_match_reference_hexpat() {
    reference_agreement(
        &["hexpat20x20"],
        &[1, 2, 10, 60, 300],
        NeighbourCheck::Exact,
    );
}

fn jittered_grid(domain: &Domain<'_>, k: usize, jitter: f64, seed: u64) -> Vec<f64> {
    let b = domain.bounding_box();
    let size = b.size();
    let mut rng = Lcg::new(seed);
    let mut out = Vec::new();
    for j in 0..k {
        for i in 0..k {
            let x = b.min.x + (i as f64 + 0.5) / k as f64 * size.x;
            let y = b.min.y + (j as f64 + 0.5) / k as f64 * size.y;
            out.push(x + jitter * rng.range(-1.0, 1.0));
            out.push(y + jitter * rng.range(-1.0, 1.0));
        }
    }
    out
}

fn near_degenerate_cases() -> Vec<(String, Domain<'static>, RefDomain, Vec<f64>)> {
    let mut cases = Vec::new();
    let p1 = Domain::Periodic(PeriodicDomain::new(1.0, 1.0).unwrap());
    let p2 = Domain::Periodic(PeriodicDomain::new(2.0, 0.7).unwrap());

    // Sites on a grid with 1e-12 jitter: every Voronoi vertex nearly co-circular.
    for (name, d, r) in [
        ("unit", Domain::unit(), RefDomain::unit()),
        ("sq2", Domain::sq2(), RefDomain::sq2()),
        ("periodic1x1", p1, RefDomain::periodic(1.0, 1.0)),
    ] {
        for seed in 0..3 {
            let j = 1e-12 * d.extent();
            cases.push((
                format!("jittered grid {name} seed {seed}"),
                d,
                r.clone(),
                jittered_grid(&d, 12, j, seed),
            ));
        }
        cases.push((
            format!("exact grid {name}"),
            d,
            r.clone(),
            jittered_grid(&d, 9, 0.0, 0),
        ));
    }

    // Collinear sites.
    let mut rng = Lcg::new(5);
    let mut line = Vec::new();
    for _ in 0..20 {
        line.extend([rng.range(0.0, 1.0), 0.5]);
    }
    cases.push((
        "collinear horizontal unit".into(),
        Domain::unit(),
        RefDomain::unit(),
        line,
    ));
    let diag: Vec<f64> = (0..15)
        .flat_map(|k| {
            let t = -0.95 + 1.9 * k as f64 / 14.0;
            [t, t]
        })
        .collect();
    cases.push((
        "collinear diagonal sq1".into(),
        Domain::sq1(),
        RefDomain::sq1(),
        diag,
    ));
    let slanted: Vec<f64> = (0..12)
        .flat_map(|k| {
            let t = -1.8 + 3.6 * k as f64 / 11.0;
            [t * 0.3f64.cos(), t * 0.3f64.sin()]
        })
        .collect();
    cases.push((
        "collinear slanted oct".into(),
        Domain::oct(),
        RefDomain::oct(),
        slanted,
    ));
    let vertical: Vec<f64> = (0..10)
        .flat_map(|k| [0.3, 0.05 + 0.06 * k as f64])
        .collect();
    cases.push((
        "collinear vertical periodic2x0.7".into(),
        p2,
        RefDomain::periodic(2.0, 0.7),
        vertical,
    ));

    // Sites on the boundary and on the domain's vertices.
    let mut unit_b = vec![
        0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0, 0.5, 0.0, 1.0, 0.5, 0.5, 1.0, 0.0, 0.5, 0.0, 0.25,
    ];
    unit_b.extend(random_sites(&Domain::unit(), 20, 3));
    cases.push((
        "boundary+vertices unit".into(),
        Domain::unit(),
        RefDomain::unit(),
        unit_b,
    ));
    for (name, d, r) in [
        ("oct", Domain::oct(), RefDomain::oct()),
        ("hex", Domain::hex(), RefDomain::hex()),
    ] {
        let RefDomain::Convex(v) = &r else {
            unreachable!()
        };
        let mut s = Vec::new();
        for k in 0..v.len() {
            let a = v[k];
            let b = v[(k + 1) % v.len()];
            let m = 0.5 * (a + b);
            s.extend([a.x, a.y, m.x, m.y]);
        }
        s.extend([0.0, 0.0]);
        cases.push((
            format!("vertices+midpoints {name}"),
            d,
            r.clone(),
            s.clone(),
        ));
        s.extend(random_sites(&d, 30, 11));
        cases.push((format!("vertices+midpoints+random {name}"), d, r, s));
    }
    let mut per_b = vec![
        0.0,
        0.0,
        0.0,
        0.35,
        1.0,
        0.0,
        1.999_999_999_999,
        0.699_999_999_999,
    ];
    per_b.extend(random_sites(&p2, 15, 4));
    cases.push((
        "periodic sites on x=0 / y=0 / near W,H".into(),
        p2,
        RefDomain::periodic(2.0, 0.7),
        per_b,
    ));

    // Every vertex of the honeycomb of a hexagon pattern (boundary zig-zag included): each
    // hexagon centre is then a Voronoi vertex shared by six cells.
    // (Corners from the core's centres, so that boundary corners are exactly on the boundary:
    // see `hexpat_accepts_points_within_rounding_of_its_boundary`.)
    let hp = gersho_core::HexPattern::new(6, 4).unwrap();
    let h = 0.5 * 3f64.sqrt();
    let corners = [
        (h, -0.5),
        (h, 0.5),
        (0.0, 1.0),
        (-h, 0.5),
        (-h, -0.5),
        (0.0, -1.0),
    ];
    let mut verts: Vec<gersho_core::DVec2> = Vec::new();
    for r in 0..4 {
        for c in 0..6 {
            for (x, y) in corners {
                let q = hp.centre(c, r) + gersho_core::DVec2::new(x, y);
                if verts.iter().all(|v| (*v - q).length() > 1e-9) {
                    verts.push(q);
                }
            }
        }
    }
    let honeycomb: Vec<f64> = verts.iter().flat_map(|v| [v.x, v.y]).collect();
    cases.push((
        "honeycomb vertices hexpat 6x4".into(),
        Domain::HexPattern(hp),
        RefDomain::hexpat(6, 4),
        honeycomb,
    ));

    // Two sites 1e-12·extent apart, among random ones.
    for (name, d, r, a, dir) in [
        (
            "sq1",
            Domain::sq1(),
            RefDomain::sq1(),
            (0.3, 0.4),
            (1.0, 0.0),
        ),
        (
            "sq1",
            Domain::sq1(),
            RefDomain::sq1(),
            (-0.2, 0.1),
            (0.6, 0.8),
        ),
        (
            "unit",
            Domain::unit(),
            RefDomain::unit(),
            (1.0, 0.5),
            (0.0, 1.0),
        ),
        (
            "hex",
            Domain::hex(),
            RefDomain::hex(),
            (0.0, 0.0),
            (1.0, 1.0),
        ),
    ] {
        let eps = 1e-12 * d.extent();
        let mut s = random_sites(&d, 30, 17);
        s.extend([a.0, a.1, a.0 + eps * dir.0, a.1 + eps * dir.1]);
        cases.push((format!("close pair in {name} at {a:?}"), d, r, s));
    }
    // A close pair across the periodic seam: (0, y) and (W − 1e-12, y).
    let mut s = random_sites(&p1, 20, 23);
    s.extend([0.0, 0.5, 1.0 - 1e-12, 0.5]);
    cases.push((
        "close pair across the seam periodic1x1".into(),
        p1,
        RefDomain::periodic(1.0, 1.0),
        s,
    ));
    cases
}

/// Four sites on one line 1e-10 apart above a site that has a neighbour 4e-10 to its left, in
/// hexpat (found by fuzzing). That site's cell has a 2e-10-long edge at 0.93 from it, whose
/// bisector is nearly concurrent with three others. The pieces across the cell must be clipped
/// by the bisectors, not by the lines through the short edges' rounded ends, which cut a wedge
/// of 1.9e-8 off it. Moments only: neighbour lists of sites 1e-11 of the extent apart are not
/// well-posed (see the fuzz harness).
#[test]
fn nearly_concurrent_bisectors_keep_the_mass_in_hexpat() {
    let domain = Domain::HexPattern(gersho_core::HexPattern::new(20, 20).expect("valid pattern"));
    let sites = vec![
        -1.5623062757134487e-9,
        1.8539211567500438,
        -1.7362907793337424e-9,
        1.8539211567500438,
        14.041088508778529,
        12.061078049897002,
        -1.8250583832216473e-9,
        1.8539211567500438,
        -2.141071053062589e-9,
        1.8539211567500438,
        -1e-300,
        -3.05e-11,
        -4.0122956957333054e-10,
        -3.05e-11,
        -1e-300,
        9.53125,
        13.315140583185748,
        1e-300,
    ];
    moments_and_mass_match(&domain, &RefDomain::hexpat(20, 20), &sites, domain.area());
}

/// Sites of a periodic rectangle 3e-9 from the images of two others across the seam (found
/// by fuzzing): `q + shift` rounded at the period's magnitude turned those bisectors by 5e-7
/// and lost 7e-7 of a cell's area. The exact cells (rational arithmetic, checked once by
/// hand) sum to W·H; so must ours, and the reference's.
#[test]
fn images_next_to_a_site_across_the_seam_keep_the_mass() {
    let (w, h) = (14.8115, 15.91925);
    let domain = Domain::Periodic(PeriodicDomain::new(w, h).expect("positive sizes"));
    let sites = vec![
        9.128729633020525,
        1.0093001258869305,
        1.1690211068559056e-272,
        7.9596250018784716,
        14.809013900968948,
        15.916577965972381,
        7.405750000947936,
        6.964671875,
        14.81149999655143,
        7.959624999984081,
        7.405749999985189,
        7.95962500127354,
        10.824115795263001,
        5.368359273670558,
        9.77559e-11,
        7.9596250018784716,
        9.618943160143436,
        10.33834256504158,
        7.405749999985189,
        7.959625,
    ];
    moments_and_mass_match(&domain, &RefDomain::periodic(w, h), &sites, w * h);
}

/// The cells' moments equal the reference's (neighbour lists not compared), and their masses
/// sum to `area` to 1e-12 relative.
fn moments_and_mass_match(domain: &Domain<'_>, reference: &RefDomain, sites: &[f64], area: f64) {
    let bad = compare_with_reference(domain, reference, sites, NeighbourCheck::None)
        .expect("valid sites");
    assert!(bad.is_empty(), "{}", report(&bad));
    let r = try_eval_rule(
        domain,
        &Uniform,
        &gersho_core::QuadratureRule::default(),
        sites,
    )
    .expect("valid sites");
    let sum: f64 = r.masses.iter().sum();
    assert!(
        (sum - area).abs() <= 1e-12 * area,
        "Σm = {sum}, |Ω| = {area}"
    );
}

/// (b) + (d) on near-degenerate inputs: grids with 1e-12 jitter, collinear sites, sites on the
/// boundary and on vertices, two sites 1e-12·extent apart.
#[test]
fn cells_match_reference_near_degenerate() {
    let mut bad = Vec::new();
    for (name, d, r, sites) in near_degenerate_cases() {
        match compare_with_reference(&d, &r, &sites, NeighbourCheck::Sandwich) {
            Ok(b) => bad.extend(b.into_iter().map(|s| format!("{name}: {s}"))),
            Err(e) => bad.push(format!("{name}: error {e:?}")),
        }
    }
    assert!(bad.is_empty(), "{}", report(&bad));
}

/// (c) j ∈ N(i) ⇔ i ∈ N(j), no repeated entries, no self-neighbour outside the torus.
#[test]
fn neighbour_relation_is_symmetric() {
    let mut bad = Vec::new();
    for (name, domain, _) in named_domains() {
        let periodic = domain.period().is_some();
        let ns: &[usize] = if name.starts_with("hexpat") {
            &[300, 3000]
        } else {
            &[2, 5, 50, 3000]
        };
        for &n in ns {
            let sites = random_sites(&domain, n, 99 + n as u64);
            let r = eval(&domain, &Uniform, &sites);
            for i in 0..n {
                let mine = &r.neighbours[i];
                let mut s = sorted(mine);
                s.dedup();
                if s.len() != mine.len() {
                    bad.push(format!("{name} n={n}: site {i} lists {mine:?}"));
                }
                for &j in mine {
                    let j = j as usize;
                    if j >= n {
                        bad.push(format!("{name} n={n}: site {i} lists {j} ≥ n"));
                        continue;
                    }
                    if j == i && !periodic {
                        bad.push(format!("{name} n={n}: site {i} is its own neighbour"));
                    }
                    if !r.neighbours[j].contains(&(i as u32)) {
                        bad.push(format!(
                            "{name} n={n}: {j} ∈ N({i}) = {mine:?} but N({j}) = {:?}",
                            r.neighbours[j]
                        ));
                    }
                }
            }
        }
    }
    assert!(bad.is_empty(), "{}", report(&bad));
}

fn boundary_probes(reference: &RefDomain) -> Vec<(DVec2, DVec2)> {
    // (point on the boundary, outward unit normal) at every boundary vertex and edge midpoint.
    let rings: Vec<Vec<(DVec2, Edge)>> = match reference {
        RefDomain::Convex(v) => vec![v.iter().map(|&p| (p, Edge::Boundary)).collect()],
        RefDomain::Pieces(p) => p.clone(),
        RefDomain::Periodic { .. } => unreachable!(),
    };
    let mut out = Vec::new();
    for ring in &rings {
        for k in 0..ring.len() {
            let (a, label) = ring[k];
            if label != Edge::Boundary {
                continue;
            }
            let b = ring[(k + 1) % ring.len()].0;
            let e = (b - a).normalize();
            let normal = DVec2::new(e.y, -e.x);
            out.push((a, normal));
            out.push((0.5 * (a + b), normal));
        }
    }
    out
}

fn check_boundary_tolerance(names: &[&str]) {
    let mut bad = Vec::new();
    for (name, domain, reference) in named_domains() {
        if !names.contains(&name) {
            continue;
        }
        let ext = domain.extent();
        for (p, normal) in boundary_probes(&reference) {
            // Rounding-size offsets outside (a few ulps of the coordinates) are inside …
            for d in [0.0, 1e-15 * ext, 1e-14 * ext] {
                let q = p + normal * d;
                if !domain.contains(q) {
                    bad.push(format!(
                        "{name}: {q:?} ({d:e} outside the boundary) rejected"
                    ));
                }
            }
            // … a real offset is not.
            let q = p + normal * (1e-9 * ext);
            if domain.contains(q) {
                bad.push(format!("{name}: {q:?} (1e-9·extent outside) accepted"));
            }
        }
    }
    assert!(bad.is_empty(), "{} problems:\n{}", bad.len(), report(&bad));
}

/// `Domain::contains` accepts points within rounding of the boundary (sites placed on an edge
/// or vertex by a computation) and rejects points clearly outside.
#[test]
fn convex_domains_accept_points_within_rounding_of_their_boundary() {
    check_boundary_tolerance(&["unit", "sq1", "sq2", "oct", "hex"]);
}

/// The same for the hexagon pattern.
#[test]
fn hexpat_accepts_points_within_rounding_of_its_boundary() {
    check_boundary_tolerance(&["hexpat20x20"]);
}

/// (b) + (d) on clustered sites, which the core indexes with its k-d tree instead of the
/// bucket grid (dense clusters, sparse surroundings, huge cells next to tiny ones), in
/// convex domains and the non-convex hexagon pattern; and a dense square-lattice cluster
/// (co-circular sites with tied coordinates, the k-d splits' worst case) with sparse sites
/// around it.
#[test]
fn cells_match_reference_clustered() {
    let mut bad = Vec::new();
    for (name, domain, reference) in named_domains() {
        if domain.period().is_some() {
            continue;
        }
        for n in [60, 300, 1000] {
            let sites = clustered_sites(&domain, n, 5 * n as u64);
            match compare_with_reference(&domain, &reference, &sites, NeighbourCheck::Exact) {
                Ok(b) => bad.extend(b.into_iter().map(|s| format!("{name} n={n}: {s}"))),
                Err(e) => bad.push(format!("{name} n={n}: error {e:?}")),
            }
        }
    }
    let (domain, reference) = (Domain::unit(), RefDomain::unit());
    let mut sites = random_sites(&domain, 40, 3);
    for i in 0..24 {
        for j in 0..24 {
            sites.extend([0.3 + 0.004 * i as f64, 0.6 + 0.004 * j as f64]);
        }
    }
    match compare_with_reference(&domain, &reference, &sites, NeighbourCheck::Sandwich) {
        Ok(b) => bad.extend(b.into_iter().map(|s| format!("lattice cluster: {s}"))),
        Err(e) => bad.push(format!("lattice cluster: error {e:?}")),
    }
    assert!(bad.is_empty(), "{}", report(&bad));
}
