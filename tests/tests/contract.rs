//! The coordinate contract (crate docs of `gersho_core`): every limit is enforced at the
//! domain's construction with its typed error, and problems just inside each limit still
//! tile Ω, evaluate like the same problem at unit scale, and minimise with the sites in Ω.

use gersho_core::geometry::{MAX_COORDINATE, MAX_OFFSET_RATIO, MIN_AREA_RATIO, MIN_EXTENT};
use gersho_core::{
    validate_sites, ConvexDomain, DVec2, Domain, DomainError, Error, PeriodicDomain, PolygonDomain,
    Uniform,
};
use gersho_tests::{random_sites, try_eval_rule, Lcg};

/// The unit square's sites mapped onto `domain = [origin, origin + scale]²`.
fn mapped(unit_sites: &[f64], origin: DVec2, scale: f64) -> Vec<f64> {
    unit_sites
        .chunks_exact(2)
        .flat_map(|p| [origin.x + scale * p[0], origin.y + scale * p[1]])
        .collect()
}

/// Evaluates `sites` in `domain` and checks that the cells tile it (Σm = |Ω| to 1e-12
/// relative); returns the energy.
fn tiled_energy(domain: &Domain<'_>, sites: &[f64]) -> f64 {
    let ev = try_eval_rule(domain, &Uniform, &Default::default(), sites)
        .unwrap_or_else(|e| panic!("{e}"));
    let mass: f64 = ev.masses.iter().sum();
    let area = domain.area();
    assert!(
        (mass - area).abs() <= 1e-12 * area,
        "Σm = {mass:e} but |Ω| = {area:e}"
    );
    ev.e.energy
}

/// Minimises from `sites` and checks that it converges with every site in Ω.
fn minimises_in_domain(domain: &Domain<'_>, sites: &[f64]) {
    let mut x = sites.to_vec();
    let tolerances = gersho::Tolerances {
        eps: 1e-6,
        ..Default::default()
    };
    let outcome = gersho::minimize_sites(
        domain,
        gersho::DensityKind::Uniform,
        gersho::LocalMethod::Lbfgs,
        tolerances,
        &mut x,
        &mut (),
    )
    .expect("minimises");
    assert_eq!(
        outcome.report.termination,
        gersho_core::Termination::EpsTolerance,
        "{:?}",
        outcome.report
    );
    validate_sites(domain, &x).expect("every site in Ω");
}

fn square(min: DVec2, side: f64) -> Result<ConvexDomain, DomainError> {
    ConvexDomain::rectangle(min, min + DVec2::splat(side))
}

#[test]
fn extent_below_the_minimum_is_rejected() {
    let tiny = 0.5 * MIN_EXTENT;
    assert_eq!(
        square(DVec2::ZERO, tiny).unwrap_err(),
        DomainError::ExtentTooSmall
    );
    // A square of side 1e-200 has an area of 0 in f64; it is still named for its extent.
    assert_eq!(
        square(DVec2::ZERO, 1e-200).unwrap_err(),
        DomainError::ExtentTooSmall
    );
    assert_eq!(
        PeriodicDomain::new(tiny, tiny).unwrap_err(),
        DomainError::ExtentTooSmall
    );
    let triangle = [DVec2::ZERO, DVec2::new(tiny, 0.0), DVec2::new(0.0, tiny)];
    let mut vb = vec![DVec2::ZERO; 3];
    let mut ub = vec![0; PolygonDomain::u32_len(3, 0)];
    assert_eq!(
        PolygonDomain::new(&[&triangle], &mut vb, &mut ub).unwrap_err(),
        DomainError::ExtentTooSmall
    );
}

#[test]
fn extent_at_the_minimum_evaluates_like_the_unit_square() {
    let n = 300;
    let unit = random_sites(&Domain::unit(), n, 3);
    let reference = tiled_energy(&Domain::unit(), &unit);
    let s = MIN_EXTENT;
    let domain = Domain::Convex(square(DVec2::ZERO, s).expect("at the minimum extent"));
    let sites = mapped(&unit, DVec2::ZERO, s);
    // The energy scales as the fourth power of the length; a power-of-two scale would be
    // exact, 1e-12 costs a few roundings.
    let energy = tiled_energy(&domain, &sites) / (s * s * s * s);
    assert!(
        (energy - reference).abs() <= 1e-12 * reference,
        "{energy} vs {reference}"
    );
    minimises_in_domain(&domain, &sites);
    let torus = Domain::Periodic(PeriodicDomain::new(s, s).expect("at the minimum extent"));
    tiled_energy(&torus, &sites);
    minimises_in_domain(&torus, &sites);
}

#[test]
fn vertices_far_from_the_origin_are_rejected() {
    // The brief's example: a unit square at 1e12 is beyond MAX_COORDINATE altogether …
    assert_eq!(
        square(DVec2::splat(MAX_COORDINATE), 1.0).unwrap_err(),
        DomainError::NonFiniteVertex { index: 1 }
    );
    // … and at 1e11 within it, but 1e11 extents from the origin.
    assert_eq!(
        square(DVec2::splat(1e11), 1.0).unwrap_err(),
        DomainError::FarFromOrigin { index: 0 }
    );
    // [R − 1, R]² is the farthest unit square; [R, R + 1]² has its corner (R, R) on the limit
    // and (R + 1, R) beyond it.
    let r = MAX_OFFSET_RATIO;
    assert!(square(DVec2::splat(r - 1.0), 1.0).is_ok());
    assert_eq!(
        square(DVec2::splat(r), 1.0).unwrap_err(),
        DomainError::FarFromOrigin { index: 1 }
    );
    // The same relative to any extent (here a power of two, so the corners are exact).
    let s = 2f64.powi(-30);
    assert!(square(DVec2::splat((r - 1.0) * s), s).is_ok());
    assert_eq!(
        square(DVec2::new(-(r + 1.0) * s, 0.0), s).unwrap_err(),
        DomainError::FarFromOrigin { index: 0 }
    );
    // Polygons: indices count through all rings; the outer ring bounds the holes.
    let outer: Vec<DVec2> = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (1.0, 1.0), (1.0, 2.0)]
        .iter()
        .map(|&(x, y)| DVec2::new(x + 2000.0, y))
        .collect();
    let mut vb = vec![DVec2::ZERO; 5];
    let mut ub = vec![0; PolygonDomain::u32_len(5, 0)];
    assert_eq!(
        PolygonDomain::new(&[&outer], &mut vb, &mut ub).unwrap_err(),
        DomainError::FarFromOrigin { index: 1 }
    );
    // Every new error converts into Error::InvalidDomain with a lower-case message.
    for e in [
        DomainError::ExtentTooSmall,
        DomainError::FarFromOrigin { index: 3 },
    ] {
        let top: Error = e.into();
        assert_eq!(top, Error::InvalidDomain(e));
        let msg = top.to_string();
        assert!(msg.contains(&e.to_string()) && msg.chars().next().unwrap().is_lowercase());
    }
}

/// A convex octagon of extent about 2 rotated off the axes (its projections round), centred at
/// `(c, c)`.
fn rotated_octagon(c: f64) -> Domain<'static> {
    Domain::Convex(ConvexDomain::new(&octagon_vertices(c)).expect("valid octagon"))
}

fn octagon_vertices(c: f64) -> Vec<DVec2> {
    (0..8)
        .map(|k| {
            let a = (k as f64 * 45.0 + 10.0).to_radians();
            DVec2::new(c + a.cos(), c + 0.7 * a.sin())
        })
        .collect()
}

#[test]
fn just_inside_the_offset_limit_cells_tile_and_sites_stay_in_the_domain() {
    // The octagon is symmetric about its centre: its farthest coordinate is c + extent/2,
    // so c = (R − ½)·extent is on the limit.
    let at_origin = rotated_octagon(0.0);
    let extent = at_origin.extent();
    let far = (MAX_OFFSET_RATIO - 0.5) * extent * (1.0 - 1e-9);
    let domain = rotated_octagon(far);
    assert!(ConvexDomain::new(&octagon_vertices(far * (1.0 + 2e-9))).is_err());
    let n = 300;
    let sites = random_sites(&domain, n, 11);
    let moved: Vec<f64> = sites.iter().map(|v| v - far).collect();
    let e = tiled_energy(&domain, &sites);
    let e0 = tiled_energy(&at_origin, &moved);
    // The translation itself rounds the sites by 2R·2⁻⁵³ ≈ 2e-13 of the extent.
    assert!((e - e0).abs() <= 1e-10 * e0, "{e} vs {e0} at the origin");
    minimises_in_domain(&domain, &sites);
    // Why the limit sits there: every point projected onto Ω's boundary is accepted as
    // inside (at 1e4 extents, 14% of them were not).
    let mut lcg = Lcg::new(3);
    for _ in 0..20_000 {
        let p = DVec2::new(
            far + 6.0 * lcg.next_f64() - 3.0,
            far + 6.0 * lcg.next_f64() - 3.0,
        );
        let q = domain.project(p);
        assert!(domain.contains(q), "{p:?} projected to {q:?} is outside");
    }
}

#[test]
fn near_pairs_at_the_offset_limit_tile_or_are_duplicates() {
    let r = MAX_OFFSET_RATIO;
    let origin = DVec2::splat(r - 1.0);
    let domain = Domain::Convex(square(origin, 1.0).expect("just inside"));
    let mut sites = mapped(&random_sites(&Domain::unit(), 300, 4), origin, 1.0);
    // Sites 1e-10 of the extent apart are resolved and tile Ω …
    sites[2] = sites[0] + 1e-10;
    sites[3] = sites[1];
    tiled_energy(&domain, &sites);
    // … and coincident ones are the typed error.
    sites[2] = sites[0];
    assert!(matches!(
        try_eval_rule(&domain, &Uniform, &Default::default(), &sites).err(),
        Some(Error::DuplicateSites { a: 0, b: 1 } | Error::DuplicateSites { a: 1, b: 0 })
    ));
}

#[test]
fn thin_tori_are_rejected_like_thin_polygons() {
    // A torus is as thin as its shorter side over its longer: MIN_AREA_RATIO applies.
    let thin = 0.5 * MIN_AREA_RATIO;
    assert_eq!(
        PeriodicDomain::new(1.0, thin).unwrap_err(),
        DomainError::ZeroArea
    );
    let torus = Domain::Periodic(PeriodicDomain::new(1.0, 2.0 * MIN_AREA_RATIO).unwrap());
    assert_eq!(torus.period(), Some(DVec2::new(1.0, 2.0 * MIN_AREA_RATIO)));
}
