//! Defect repair (Ye 2019's local optimisation driver): it never adds defects, reports the
//! energy of the sites it returns, gives the same bits twice, leaves a perfect lattice alone,
//! and rejects bad settings with typed errors.

use gersho::repair::repair_sites;
use gersho::{DensityKind, LocalMethod, Tolerances};
use gersho_core::{
    evaluate, repair_defects, DVec2, Domain, Error, PeriodicDomain, QuadratureRule, RepairConfig,
    Uniform, Workspace,
};
use gersho_tests::random_sites;
use rand_core::SeedableRng;

/// Runs the core's repair with fresh buffers (the trial buffer `trial_len` long if given),
/// centre (0.5, 0.5), seed 1.
fn repair(
    domain: &Domain<'_>,
    config: &RepairConfig,
    sites: &mut [f64],
    trial_len: Option<usize>,
) -> Result<gersho_core::RepairReport, Error> {
    let mut storage = gersho::repair::RepairStorage::new(sites.len() / 2, config.local.memory);
    let mut buffers = storage.buffers();
    if let Some(len) = trial_len {
        buffers.trial = &mut buffers.trial[..len];
    }
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
    repair_defects(
        domain,
        Uniform,
        &QuadratureRule::default(),
        config,
        DVec2::new(0.5, 0.5),
        &mut rng,
        buffers,
        sites,
        &mut (),
    )
}

fn torus() -> Domain<'static> {
    Domain::Periodic(PeriodicDomain::new(1.0, 1.0).unwrap())
}

fn energy(domain: &Domain<'_>, sites: &[f64]) -> f64 {
    let n = sites.len() / 2;
    let (mut f, mut u) = (
        vec![0.0; Workspace::f64_len(n)],
        vec![0; Workspace::u32_len(n)],
    );
    let mut ws = Workspace::new(&mut f, &mut u);
    let mut g = vec![0.0; 2 * n];
    evaluate(
        domain,
        &Uniform,
        &QuadratureRule::default(),
        sites,
        &mut ws,
        &mut g,
    )
    .unwrap()
    .energy
}

#[test]
fn repair_removes_defects_and_reports_what_it_returns() {
    let domain = torus();
    let n = 500;
    let tol = Tolerances {
        eps: 1e-6,
        ..Default::default()
    };
    let mut start = random_sites(&domain, n, 4);
    gersho::minimize_sites(
        &domain,
        DensityKind::Uniform,
        LocalMethod::Lbfgs,
        tol,
        &mut start,
        &mut (),
    )
    .unwrap();
    let run = || {
        let mut sites = start.clone();
        let out = repair_sites(&domain, &RepairConfig::new(), None, 4, tol, 2, &mut sites).unwrap();
        (sites, out)
    };
    let (sites, out) = run();
    let r = out.report;
    assert!(
        r.defects_before > 0,
        "a random start's minimiser has defects"
    );
    assert!(
        r.accepted > 0 && r.accepted <= r.tries && r.hard <= r.steps,
        "{r:?}"
    );
    assert!(
        out.quality_after.irregular() < out.quality_before.irregular(),
        "{out:?}"
    );
    assert!(out.energy_after < out.energy_before, "{out:?}");
    assert_eq!(
        energy(&domain, &sites).to_bits(),
        out.energy_after.to_bits()
    );
    let (again, out2) = run();
    assert!(again
        .iter()
        .zip(&sites)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    assert_eq!(out2.report, out.report);
}

#[test]
fn a_perfect_lattice_is_left_alone() {
    // 12 × 14 hexagonal lattice on a torus of the matching aspect: every cell a regular hexagon.
    let (cols, rows) = (12usize, 14usize);
    let (w, h) = (1.0, rows as f64 * (3f64.sqrt() / 2.0) / cols as f64);
    let domain = Domain::Periodic(PeriodicDomain::new(w, h).unwrap());
    let mut sites = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            sites.push((c as f64 + 0.5 * (r % 2) as f64 + 0.25) / cols as f64);
            sites.push((r as f64 + 0.5) * h / rows as f64);
        }
    }
    let before = sites.clone();
    let report = repair(&domain, &RepairConfig::new(), &mut sites, None).unwrap();
    assert_eq!(
        (report.defects_before, report.steps, report.defects_after),
        (0, 0, 0)
    );
    assert_eq!(sites, before);
}

#[test]
fn bad_settings_and_buffers_are_typed_errors() {
    let domain = Domain::unit();
    let n = 200;
    let mut sites = random_sites(&domain, n, 2);
    let try_with = |config: &RepairConfig, sites: &mut [f64], trial_len: usize| {
        repair(&domain, config, sites, Some(trial_len))
    };
    let mut c = RepairConfig::new();
    c.inner = 12.0; // beyond outer
    assert!(matches!(
        try_with(&c, &mut sites, 2 * n),
        Err(Error::InvalidParameter { .. })
    ));
    let mut c = RepairConfig::new();
    c.perturbation = f64::NAN;
    assert!(matches!(
        try_with(&c, &mut sites, 2 * n),
        Err(Error::InvalidParameter { .. })
    ));
    let mut c = RepairConfig::new();
    c.tries = 0;
    c.generation = false;
    assert!(matches!(
        try_with(&c, &mut sites, 2 * n),
        Err(Error::InvalidParameter { .. })
    ));
    let before = sites.clone();
    assert!(matches!(
        try_with(&RepairConfig::new(), &mut sites, 10),
        Err(Error::BufferTooSmall { .. })
    ));
    assert_eq!(sites, before, "the sites are untouched on error");
}
