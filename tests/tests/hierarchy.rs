//! Coarse-to-fine CVT: the right number of distinct sites in Ω, a local minimum to the asked
//! tolerance, the same bits from the same seed, in convex, periodic and hexpat domains.

use gersho::{local::multilevel_sites, DensityKind, Tolerances};
use gersho_core::{Domain, HexPattern, PeriodicDomain};

#[test]
fn multilevel_reaches_a_local_minimum_with_n_sites() {
    let tol = Tolerances {
        eps: 1e-5,
        grad_rel: 0.0,
        max_iterations: 20_000,
    };
    for (domain, n) in [
        (Domain::unit(), 1000usize),
        (Domain::oct(), 777),
        (
            Domain::Periodic(PeriodicDomain::new(1.0, 0.8).unwrap()),
            500,
        ),
        (Domain::HexPattern(HexPattern::new(12, 10).unwrap()), 480),
    ] {
        let (sites, out) = multilevel_sites(&domain, DensityKind::Uniform, n, 3, tol, &mut ())
            .expect("multilevel");
        assert_eq!(sites.len(), 2 * n);
        assert!(out.report.termination.converged(), "{:?}", out.report);
        // A fresh evaluation of the returned sites confirms the tolerance (and validates them:
        // in Ω, finite, pairwise distinct).
        let fresh = gersho_tests::eval(&domain, &gersho_core::Uniform, &sites).e;
        assert!(fresh.eps <= 1e-5, "eps {}", fresh.eps);
        assert_eq!(fresh.energy.to_bits(), out.evaluation.energy.to_bits());
        let (again, _) =
            multilevel_sites(&domain, DensityKind::Uniform, n, 3, tol, &mut ()).unwrap();
        assert!(
            sites
                .iter()
                .zip(&again)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "not repeatable"
        );
    }
}

#[test]
fn multilevel_beats_a_random_start_on_average() {
    // Ye 2019 Table 1: hierarchical minima lie below the traditional ones (random start).
    let tol = Tolerances {
        eps: 1e-5,
        grad_rel: 0.0,
        max_iterations: 20_000,
    };
    let domain = Domain::unit();
    let (mut ml, mut rs) = (0.0, 0.0);
    for seed in 1..=3 {
        ml += multilevel_sites(&domain, DensityKind::Uniform, 2000, seed, tol, &mut ())
            .unwrap()
            .1
            .evaluation
            .energy;
        let mut s = gersho::random_sites(&domain, 2000, seed);
        rs += gersho::minimize_sites(
            &domain,
            DensityKind::Uniform,
            gersho::LocalMethod::Lbfgs,
            tol,
            &mut s,
            &mut (),
        )
        .unwrap()
        .evaluation
        .energy;
    }
    assert!(ml < rs, "multilevel {ml:e} vs random start {rs:e}");
}
