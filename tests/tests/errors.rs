//! Every typed error is reachable, carries the right indices, and leaves the caller's sites
//! untouched; a workspace that saw an error evaluates the next input as a fresh one would.

use gersho_core::{
    evaluate, ConvexDomain, DVec2, Density, Domain, DomainError, Error, HexPattern, PeriodicDomain,
    QuadratureRule, Uniform, Workspace,
};
use gersho_tests::{clustered_sites, eval, random_sites};

fn bits(s: &[f64]) -> Vec<u64> {
    s.iter().map(|v| v.to_bits()).collect()
}

/// Evaluates in a workspace sized for `cap` sites with a gradient of `grad_len`; checks the
/// sites are unchanged afterwards.
fn run_sized<D: Density>(
    domain: &Domain<'_>,
    density: &D,
    sites: &[f64],
    cap: usize,
    grad_len: usize,
) -> Result<gersho_core::Evaluation, Error> {
    let before = bits(sites);
    let mut f = vec![0.0; Workspace::f64_len(cap)];
    let mut u = vec![0u32; Workspace::u32_len(cap)];
    let mut ws = Workspace::new(&mut f, &mut u);
    let mut grad = vec![0.0; grad_len];
    let r = evaluate(
        domain,
        density,
        &QuadratureRule::default(),
        sites,
        &mut ws,
        &mut grad,
    );
    assert_eq!(bits(sites), before, "sites changed");
    r
}

fn run<D: Density>(domain: &Domain<'_>, density: &D, sites: &[f64]) -> Result<(), Error> {
    let n = (sites.len() / 2).max(1);
    run_sized(domain, density, sites, n, sites.len()).map(|_| ())
}

fn err(domain: &Domain<'_>, sites: &[f64]) -> Error {
    match run(domain, &Uniform, sites) {
        Ok(()) => panic!("sites {sites:?} were accepted"),
        Err(e) => {
            // Every error has a lower-case message.
            let msg = e.to_string();
            assert!(!msg.is_empty() && msg.chars().next().unwrap().is_lowercase());
            e
        }
    }
}

fn hexpat() -> (HexPattern, Domain<'static>) {
    let h = HexPattern::new(20, 20).unwrap();
    (h, Domain::HexPattern(h))
}

fn periodic() -> Domain<'static> {
    Domain::Periodic(PeriodicDomain::new(2.0, 0.7).unwrap())
}

#[test]
fn no_sites_and_odd_count() {
    for d in [Domain::unit(), periodic(), hexpat().1] {
        assert_eq!(err(&d, &[]), Error::NoSites);
        assert_eq!(err(&d, &[0.5]), Error::OddCoordinateCount);
        assert_eq!(err(&d, &[0.1, 0.1, 0.2]), Error::OddCoordinateCount);
    }
}

#[test]
fn non_finite_sites() {
    let d = Domain::sq1();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e13, -1e13] {
        assert_eq!(
            err(&d, &[0.1, 0.2, 0.3, bad, 0.0, 0.0]),
            Error::NonFiniteSite { index: 1 },
            "y = {bad}"
        );
        assert_eq!(
            err(&d, &[bad, 0.2, 0.3, 0.4]),
            Error::NonFiniteSite { index: 0 },
            "x = {bad}"
        );
        assert_eq!(
            err(&periodic(), &[0.1, 0.2, bad, 0.4]),
            Error::NonFiniteSite { index: 1 }
        );
    }
    // Sites are checked in index order: the first offending site is reported.
    assert_eq!(
        err(&d, &[5.0, 5.0, f64::NAN, 0.0]),
        Error::SiteOutsideDomain { index: 0 }
    );
    // A rectangle reaching the coordinate contract's edge: a site past the edge, but inside
    // the rectangle's edge tolerance, is still beyond the contract.
    let edge = gersho_core::geometry::MAX_COORDINATE;
    let wide =
        Domain::Convex(ConvexDomain::rectangle(DVec2::splat(-edge), DVec2::splat(edge)).unwrap());
    assert_eq!(
        err(&wide, &[0.0, 0.0, edge + 0.05, 0.0]),
        Error::NonFiniteSite { index: 1 }
    );
}

#[test]
fn sites_outside_the_domain() {
    // Convex.
    assert_eq!(
        err(&Domain::sq1(), &[0.0, 0.0, 1.5, 0.0]),
        Error::SiteOutsideDomain { index: 1 }
    );
    assert_eq!(
        err(&Domain::unit(), &[0.5, 0.5, 0.2, 0.3, 0.5, -1e-9]),
        Error::SiteOutsideDomain { index: 2 }
    );
    // Just outside a slanted edge of the octagon (edge from (2,0) to (√2,√2)).
    let a = DVec2::new(2.0, 0.0);
    let b = DVec2::new(2f64.sqrt(), 2f64.sqrt());
    let m = 0.5 * (a + b);
    let out = m + (m.normalize()) * 1e-6;
    assert_eq!(
        err(&Domain::oct(), &[0.0, 0.0, out.x, out.y]),
        Error::SiteOutsideDomain { index: 1 }
    );
    assert!(run(&Domain::oct(), &Uniform, &[0.0, 0.0, m.x, m.y]).is_ok());
    // Hexagon pattern: inside the bounding box, in a notch of the zig-zag border.
    let (h, d) = hexpat();
    let c = h.centre(0, 0);
    let below_between = DVec2::new(c.x + 0.5 * 3f64.sqrt(), c.y - 0.9);
    let left_of_odd_row = h.centre(0, 1) - DVec2::new(0.5 * 3f64.sqrt() + 0.1, 0.0);
    for p in [below_between, left_of_odd_row] {
        let bb = d.bounding_box();
        assert!(p.x > bb.min.x && p.x < bb.max.x && p.y > bb.min.y && p.y < bb.max.y);
        assert_eq!(
            err(&d, &[c.x, c.y, p.x, p.y]),
            Error::SiteOutsideDomain { index: 1 },
            "{p:?}"
        );
    }
    // Periodic: [0, W) × [0, H) is half-open.
    let p = periodic();
    assert_eq!(
        err(&p, &[0.5, 0.5, 2.0, 0.3]),
        Error::SiteOutsideDomain { index: 1 }
    );
    assert_eq!(err(&p, &[0.5, 0.7]), Error::SiteOutsideDomain { index: 0 });
    assert_eq!(
        err(&p, &[0.5, 0.5, -1e-300, 0.3]),
        Error::SiteOutsideDomain { index: 1 }
    );
    assert!(run(&p, &Uniform, &[0.0, 0.0, 1.999_999_999, 0.699_999_999]).is_ok());
}

#[test]
fn duplicate_sites() {
    for d in [Domain::unit(), periodic(), hexpat().1] {
        let mut s = random_sites(&d, 300, 5);
        // Site 231 repeats site 7.
        s[462] = s[14];
        s[463] = s[15];
        assert_eq!(err(&d, &s), Error::DuplicateSites { a: 7, b: 231 }, "{d:?}");
    }
    // Clustered sites (indexed by the k-d tree): a repeat inside the cluster, and one in the
    // sparse surroundings.
    for d in [Domain::unit(), hexpat().1] {
        let mut s = clustered_sites(&d, 600, 8);
        s[2 * 300] = s[2 * 100];
        s[2 * 300 + 1] = s[2 * 100 + 1];
        assert_eq!(
            err(&d, &s),
            Error::DuplicateSites { a: 100, b: 300 },
            "{d:?}"
        );
        let mut s = clustered_sites(&d, 600, 8);
        s[2 * 599] = s[2 * 6];
        s[2 * 599 + 1] = s[2 * 6 + 1];
        assert_eq!(err(&d, &s), Error::DuplicateSites { a: 6, b: 599 }, "{d:?}");
    }
    assert_eq!(
        err(&Domain::unit(), &[0.5, 0.5, 0.5, 0.5]),
        Error::DuplicateSites { a: 0, b: 1 }
    );
    // Distinct by one ulp is not a duplicate.
    let x = 0.5f64;
    let next = f64::from_bits(x.to_bits() + 1);
    assert!(run(&Domain::unit(), &Uniform, &[x, x, next, x]).is_ok());
}

#[test]
fn workspace_and_gradient_too_small() {
    let d = Domain::sq1();
    let sites = random_sites(&d, 5, 1);
    assert_eq!(
        run_sized(&d, &Uniform, &sites, 3, 10).unwrap_err(),
        Error::TooManySites { n: 5, capacity: 3 }
    );
    assert_eq!(
        run_sized(&d, &Uniform, &sites, 0, 10).unwrap_err(),
        Error::TooManySites { n: 5, capacity: 0 }
    );
    assert_eq!(
        run_sized(&d, &Uniform, &sites, 5, 9).unwrap_err(),
        Error::BufferTooSmall { needed: 10, got: 9 }
    );
    assert!(run_sized(&d, &Uniform, &sites, 5, 10).is_ok());
    assert!(run_sized(&d, &Uniform, &sites, 50, 11).is_ok());
    for n in [0, 1, 2, 5, 100, 4097] {
        let mut f = vec![0.0; Workspace::f64_len(n)];
        let mut u = vec![0u32; Workspace::u32_len(n)];
        assert_eq!(Workspace::new(&mut f, &mut u).capacity(), n);
    }
    // f64 the limit.
    let mut f = vec![0.0; Workspace::f64_len(4)];
    let mut u = vec![0u32; Workspace::u32_len(9)];
    assert_eq!(Workspace::new(&mut f, &mut u).capacity(), 4);
}

/// A workspace from buffers of arbitrary lengths holds the largest n both fit.
#[test]
fn workspace_capacity_is_the_largest_that_fits() {
    let mut bad = Vec::new();
    for fcap in [7usize, 10, 50, 1000] {
        for ucap in 1..fcap {
            let mut f = vec![0.0; Workspace::f64_len(fcap)];
            let mut u = vec![0u32; Workspace::u32_len(ucap)];
            let c = Workspace::new(&mut f, &mut u).capacity();
            if c != ucap {
                bad.push(format!("f64_len({fcap}) + u32_len({ucap}): capacity {c}"));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "{} cases, e.g. {:?}",
        bad.len(),
        &bad[..bad.len().min(5)]
    );
}

#[test]
fn cell_too_complex() {
    // A site ringed by 200 others: its cell is a 200-gon.
    let mut s = vec![0.0, 0.0];
    for k in 0..200 {
        let a = std::f64::consts::TAU * k as f64 / 200.0;
        s.extend([0.5 * a.cos(), 0.5 * a.sin()]);
    }
    assert_eq!(err(&Domain::sq1(), &s), Error::CellTooComplex { site: 0 });
    // With 100 around it, it fits.
    let mut s = vec![0.0, 0.0];
    for k in 0..100 {
        let a = std::f64::consts::TAU * k as f64 / 100.0;
        s.extend([0.5 * a.cos(), 0.5 * a.sin()]);
    }
    let r = eval(&Domain::sq1(), &Uniform, &s);
    assert_eq!(r.neighbours[0].len(), 100);
}

#[test]
fn bad_density() {
    struct NegativeRight;
    impl Density for NegativeRight {
        fn value(&self, p: DVec2) -> f64 {
            if p.x > 0.5 {
                -1.0
            } else {
                1.0
            }
        }
    }
    struct NotANumber;
    impl Density for NotANumber {
        fn value(&self, _p: DVec2) -> f64 {
            f64::NAN
        }
    }
    struct Infinite;
    impl Density for Infinite {
        fn value(&self, _p: DVec2) -> f64 {
            f64::INFINITY
        }
    }
    let d = Domain::unit();
    let s = [0.25, 0.5, 0.75, 0.5];
    assert_eq!(
        run(&d, &NegativeRight, &s).unwrap_err(),
        Error::BadDensity { site: 1 }
    );
    assert!(matches!(
        run(&d, &NotANumber, &s).unwrap_err(),
        Error::BadDensity { .. }
    ));
    assert!(matches!(
        run(&d, &Infinite, &[0.5, 0.5]).unwrap_err(),
        Error::BadDensity { site: 0 }
    ));
}

fn square(points: &[(f64, f64)]) -> Vec<DVec2> {
    points.iter().map(|&(x, y)| DVec2::new(x, y)).collect()
}

#[test]
fn domain_errors() {
    use DomainError::*;
    assert_eq!(
        ConvexDomain::new(&square(&[(0.0, 0.0), (1.0, 0.0)])).unwrap_err(),
        TooFewVertices { ring: 0 }
    );
    assert_eq!(
        ConvexDomain::new(&[]).unwrap_err(),
        TooFewVertices { ring: 0 }
    );
    for bad in [f64::NAN, f64::INFINITY, 2e12] {
        assert_eq!(
            ConvexDomain::new(&square(&[(0.0, 0.0), (1.0, 0.0), (bad, 1.0), (0.0, 1.0)]))
                .unwrap_err(),
            NonFiniteVertex { index: 2 }
        );
    }
    assert_eq!(
        ConvexDomain::new(&square(&[(0.0, 0.0), (1.0, 0.0), (1.0, 0.0), (0.0, 1.0)])).unwrap_err(),
        DuplicateVertex { index: 2 }
    );
    // The ring closes: the last vertex repeating the first is a duplicate too.
    assert_eq!(
        ConvexDomain::new(&square(&[(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (0.0, 0.0)])).unwrap_err(),
        DuplicateVertex { index: 0 }
    );
    assert_eq!(
        ConvexDomain::new(&square(&[(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)])).unwrap_err(),
        ZeroArea
    );
    // A dart (reflex corner) and a pentagram (all left turns, winding twice).
    let dart = square(&[(0.0, 0.0), (2.0, 0.0), (1.0, 0.5), (1.0, 2.0)]);
    assert!(matches!(
        ConvexDomain::new(&dart).unwrap_err(),
        SelfIntersection { .. }
    ));
    let star: Vec<DVec2> = (0..5)
        .map(|k| {
            let a = std::f64::consts::TAU * (2 * k) as f64 / 5.0;
            DVec2::new(a.cos(), a.sin())
        })
        .collect();
    assert!(matches!(
        ConvexDomain::new(&star).unwrap_err(),
        SelfIntersection { .. }
    ));
    let cap = gersho_core::domain::CONVEX_CAPACITY;
    let too_many: Vec<DVec2> = (0..cap + 1)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / (cap + 1) as f64;
            DVec2::new(a.cos(), a.sin())
        })
        .collect();
    assert_eq!(
        ConvexDomain::new(&too_many).unwrap_err(),
        BufferTooSmall {
            needed: cap + 1,
            got: cap
        }
    );
    let most: Vec<DVec2> = too_many[..cap]
        .iter()
        .enumerate()
        .map(|(k, _)| {
            let a = std::f64::consts::TAU * k as f64 / cap as f64;
            DVec2::new(a.cos(), a.sin())
        })
        .collect();
    assert!(ConvexDomain::new(&most).is_ok());
    // Named-domain parameters.
    for (w, h) in [
        (0.0, 1.0),
        (1.0, 0.0),
        (-1.0, 1.0),
        (f64::NAN, 1.0),
        (1.0, f64::INFINITY),
    ] {
        assert_eq!(
            PeriodicDomain::new(w, h).unwrap_err(),
            BadParameters,
            "{w}x{h}"
        );
    }
    assert_eq!(HexPattern::new(0, 3).unwrap_err(), BadParameters);
    assert_eq!(HexPattern::new(3, 0).unwrap_err(), BadParameters);
    // Clockwise input is accepted and normalised.
    let cw = square(&[(0.0, 0.0), (0.0, 1.0), (1.0, 1.0), (1.0, 0.0)]);
    let d = Domain::Convex(ConvexDomain::new(&cw).unwrap());
    assert_eq!(d.area(), 1.0);
    // Every domain error converts into Error::InvalidDomain, with a source and a message.
    for e in [
        TooFewVertices { ring: 0 },
        NonFiniteVertex { index: 1 },
        DuplicateVertex { index: 1 },
        ZeroArea,
        SelfIntersection {
            edge_a: 0,
            edge_b: 1,
        },
        BadParameters,
    ] {
        let top: Error = e.into();
        assert_eq!(top, Error::InvalidDomain(e));
        assert!(std::error::Error::source(&top).is_some());
        assert!(top.to_string().contains(&e.to_string()));
    }
}

#[test]
fn quadrature_rule_errors() {
    assert!(QuadratureRule::new(0, 0).is_err());
    assert!(QuadratureRule::new(17, 0).is_err());
    assert!(QuadratureRule::new(16, 2).is_err());
    assert!(!QuadratureRule::new(0, 0)
        .unwrap_err()
        .to_string()
        .is_empty());
}

/// An error leaves the workspace usable: the next evaluation is bit-identical to a fresh one.
#[test]
fn workspace_recovers_after_errors() {
    let d = Domain::sq1();
    let good = random_sites(&d, 60, 9);
    let mut dup = good.clone();
    dup[2] = dup[0];
    dup[3] = dup[1];
    let mut outside = good.clone();
    outside[40] = 3.0;
    let fresh = eval(&d, &Uniform, &good);
    let mut f = vec![0.0; Workspace::f64_len(60)];
    let mut u = vec![0u32; Workspace::u32_len(60)];
    let mut ws = Workspace::new(&mut f, &mut u);
    let mut grad = vec![0.0; 120];
    let rule = QuadratureRule::default();
    assert!(evaluate(&d, &Uniform, &rule, &dup, &mut ws, &mut grad).is_err());
    assert!(evaluate(&d, &Uniform, &rule, &outside, &mut ws, &mut grad).is_err());
    let e = evaluate(&d, &Uniform, &rule, &good, &mut ws, &mut grad).unwrap();
    assert_eq!(e.energy.to_bits(), fresh.e.energy.to_bits());
    assert_eq!(bits(&grad), bits(&fresh.grad));
    assert_eq!(bits(ws.masses()), bits(&fresh.masses));
    for i in 0..60 {
        assert_eq!(ws.neighbours(i), &fresh.neighbours[i][..]);
    }
}

#[test]
fn workspace_stays_within_300_bytes_per_site() {
    for n in [1usize, 10, 1000, 100_000, 10_000_000] {
        let per_site = gersho_core::Workspace::bytes(n) as f64 / n as f64;
        assert!(
            n < 10 || per_site <= 300.0,
            "n = {n}: {per_site} bytes per site"
        );
    }
    // The figure itself, for the record: about 234 bytes per site (106 of them the
    // evaluation's, 88 the two sets of hints, 40 the sites' snapshot, clearances and block
    // drifts).
    let per_site = gersho_core::Workspace::bytes(1_000_000) as f64 / 1e6;
    assert!((225.0..=245.0).contains(&per_site), "{per_site}");
}
