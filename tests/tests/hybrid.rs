//! Ye 2019's hybrid CVT: lower energy than the hierarchical construction it starts from, the
//! same bits on any thread count, the core's entry point on caller buffers, the border band,
//! and typed errors for bad settings.

use std::sync::Arc;

use gersho::hybrid::hybrid_sites_on;
use gersho::{DensityKind, Threads, Tolerances};
use gersho_core::hierarchy::HierarchyBuffers;
use gersho_core::{
    border_updates_for, evaluate, hybrid_cvt_on, select_band, CvtObjective, DVec2, Domain, Error,
    HybridCvtBuffers, HybridCvtConfig, LbfgsMemory, McmMemory, PeriodicDomain, QuadratureRule,
    RegionBuffers, RepairBuffers, Sequential, Uniform, Workspace,
};
use rand_core::SeedableRng;

fn tol() -> Tolerances {
    Tolerances {
        eps: 1e-6,
        ..Default::default()
    }
}

fn hybrid(
    domain: &Domain<'_>,
    n: usize,
    seed: u64,
    threads: usize,
    config: &HybridCvtConfig,
) -> Result<(Vec<f64>, gersho::hybrid::HybridOutcome), Error> {
    let pool = Arc::new(Threads::new(threads).unwrap());
    hybrid_sites_on(
        &pool,
        domain,
        DensityKind::Uniform,
        n,
        seed,
        tol(),
        config,
        &mut (),
    )
}

#[test]
fn hybrid_lowers_the_hierarchical_energy_and_its_defects() {
    let domain = Domain::unit();
    let n = 600;
    let pool = Arc::new(Threads::single());
    for seed in [1, 2] {
        let (_, hier) = gersho::local::multilevel_sites_on(
            &pool,
            &domain,
            DensityKind::Uniform,
            n,
            seed,
            tol(),
            &mut (),
        )
        .unwrap();
        let (sites, out) = hybrid(&domain, n, seed, 1, &HybridCvtConfig::new()).unwrap();
        let e = out.local.evaluation.energy;
        assert!(
            e < hier.evaluation.energy,
            "seed {seed}: hybrid {e} ≥ hierarchical {}",
            hier.evaluation.energy
        );
        let fin = out.levels.finest_repair;
        assert!(fin.defects_after <= fin.defects_before, "{fin:?}");
        let border = out.border.expect("a square has a border band");
        // At 600 sites the 8r band holds more than half of them, so it frees them all.
        assert!(border.updates == 20 && out.band_sites == n);
        assert!(border.best_energy <= border.start_energy);
        assert!(out.levels.levels >= 3);
        // The reported energy is that of the returned sites.
        let fresh = gersho_tests::eval(&domain, &Uniform, &sites).e.energy;
        assert_eq!(fresh.to_bits(), e.to_bits());
        assert!(out.border_share() > 0.0 && out.border_share() < 1.0);
    }
}

#[test]
fn a_band_of_fewer_than_half_the_sites_stays_a_band() {
    let domain = Domain::unit();
    let n = 600;
    let mut config = HybridCvtConfig::new();
    config.border_band = 3.0;
    config.border.updates = 2;
    let (_, out) = hybrid(&domain, n, 1, 1, &config).unwrap();
    assert!(
        out.band_sites > 0 && 2 * out.band_sites < n,
        "{}",
        out.band_sites
    );
    assert_eq!(out.border.unwrap().updates, 2);
}

#[test]
fn the_border_budget_falls_with_n_between_20_and_200_updates() {
    let k: Vec<usize> = [0, 100, 500, 1000, 2000, 4000, 5000, 16000, 1_000_000]
        .into_iter()
        .map(border_updates_for)
        .collect();
    assert_eq!(k, [200, 200, 200, 100, 50, 25, 20, 20, 20]);
    assert_eq!(HybridCvtConfig::for_sites(1000).border.updates, 100);
    assert_eq!(HybridCvtConfig::new().border.updates, 20);
}

#[test]
fn hybrid_bits_do_not_depend_on_the_thread_count() {
    let domain = Domain::oct();
    let config = HybridCvtConfig::new();
    let (one, a) = hybrid(&domain, 700, 3, 1, &config).unwrap();
    let (two, b) = hybrid(&domain, 700, 3, 2, &config).unwrap();
    assert!(one
        .iter()
        .zip(&two)
        .all(|(x, y)| x.to_bits() == y.to_bits()));
    assert_eq!(a.levels.repair, b.levels.repair);
    assert_eq!(a.border, b.border);
}

#[test]
fn a_periodic_domain_has_no_border_stage() {
    let domain = Domain::Periodic(PeriodicDomain::new(1.0, 1.0).unwrap());
    let (_, out) = hybrid(&domain, 500, 1, 1, &HybridCvtConfig::new()).unwrap();
    assert!(out.border.is_none() && out.band_sites == 0);
    let fin = out.levels.finest_repair;
    assert!(fin.defects_after < fin.defects_before, "{fin:?}");
}

#[test]
fn bad_settings_are_typed_errors() {
    let domain = Domain::unit();
    let mut c = HybridCvtConfig::new();
    c.passes = 0;
    assert!(matches!(
        hybrid(&domain, 300, 1, 1, &c),
        Err(Error::InvalidParameter { .. })
    ));
    let mut c = HybridCvtConfig::new();
    c.border.polish.memory = c.border.intermediate.memory + 1;
    assert!(matches!(
        hybrid(&domain, 300, 1, 1, &c),
        Err(Error::InvalidParameter { .. })
    ));
    let mut c = HybridCvtConfig::new();
    c.border.h = f64::NAN;
    assert!(matches!(
        hybrid(&domain, 300, 1, 1, &c),
        Err(Error::InvalidParameter { .. })
    ));
}

#[test]
fn the_border_band_holds_the_sites_near_the_boundary() {
    let domain = Domain::unit();
    let n = 400;
    let sites = gersho_tests::random_sites(&domain, n, 5);
    let (mut f, mut u) = (
        vec![0.0; Workspace::f64_len(n)],
        vec![0; Workspace::u32_len(n)],
    );
    let mut ws = Workspace::new(&mut f, &mut u);
    let mut g = vec![0.0; 2 * n];
    evaluate(
        &domain,
        &Uniform,
        &QuadratureRule::default(),
        &sites,
        &mut ws,
        &mut g,
    )
    .unwrap();
    let (mut marks, mut index) = (vec![0; n], vec![0; n]);
    let band = 0.1;
    let counts = select_band(&domain, &sites, &ws, band, &mut marks, &mut index).unwrap();
    let near = |j: u32| {
        let (x, y) = (sites[2 * j as usize], sites[2 * j as usize + 1]);
        x.min(y).min(1.0 - x).min(1.0 - y) < band
    };
    assert_eq!(
        counts.free,
        (0..n as u32).filter(|&j| near(j)).count(),
        "free = the band"
    );
    assert!(index[..counts.free].iter().all(|&j| near(j)));
    assert!(index[counts.free..counts.len].iter().all(|&j| !near(j)));
    assert!(counts.free < counts.evaluated && counts.evaluated < counts.len);
    assert!(marks.iter().all(|&m| m == 0), "marks are zero again");
    let torus = Domain::Periodic(PeriodicDomain::new(1.0, 1.0).unwrap());
    assert!(matches!(
        select_band(&torus, &sites, &ws, band, &mut marks, &mut index),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(
        select_band(&domain, &sites, &ws, f64::NAN, &mut marks, &mut index),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(
        select_band(&domain, &sites, &ws, band, &mut marks, &mut index[..10]),
        Err(Error::TooManySites { .. })
    ));
}

/// The core's entry point on caller buffers (as an embedded caller would size them).
#[test]
fn the_core_entry_point_runs_on_caller_buffers() {
    let domain = Domain::unit();
    let n = 400;
    let m = 7;
    let cap = n;
    let ws = |k: usize| {
        (
            vec![0.0; Workspace::f64_len(k)],
            vec![0u32; Workspace::u32_len(k)],
        )
    };
    let (mut hf, mut hu) = ws(n);
    let mut scratch = vec![0.0; CvtObjective::<Uniform>::scratch_len(n)];
    let mut lbfgs = vec![0.0; LbfgsMemory::f64_len(2 * n, m)];
    let [(mut af, mut au), (mut bf, mut bu)] = [ws(n), ws(n)];
    let (mut grad, mut trial, mut flags) = (vec![0.0; 2 * n], vec![0.0; 2 * n], vec![0; n]);
    let (mut marks, mut index) = (vec![0; n], vec![0; cap]);
    let (mut rf, mut ru) = ws(cap);
    let mut region_scratch = vec![0.0; RegionBuffers::f64_len(cap, m)];
    let mut mcm = vec![0.0; McmMemory::f64_len(2 * cap)];
    let mut backup = vec![0.0; 2 * n];
    let mut sites = vec![0.0; 2 * n];
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(9);
    let report = hybrid_cvt_on(
        &Sequential,
        &domain,
        Uniform,
        &QuadratureRule::default(),
        &HybridCvtConfig::new(),
        DVec2::new(0.5, 0.5),
        &mut rng,
        HybridCvtBuffers {
            hierarchy: HierarchyBuffers {
                workspace_f64: &mut hf,
                workspace_u32: &mut hu,
                scratch: &mut scratch,
                lbfgs: &mut lbfgs,
            },
            repair: RepairBuffers {
                workspaces: [(&mut af, &mut au), (&mut bf, &mut bu)],
                grad: &mut grad,
                trial: &mut trial,
                flags: &mut flags,
                region: RegionBuffers {
                    marks: &mut marks,
                    index: &mut index,
                    workspace_f64: &mut rf,
                    workspace_u32: &mut ru,
                    scratch: &mut region_scratch,
                },
            },
            mcm: &mut mcm,
            backup: &mut backup,
        },
        &mut sites,
        &mut (),
    )
    .unwrap();
    assert!(report.border.is_some() && report.band_sites > 0);
    assert!(report.polish.eps <= 1e-6, "{:?}", report.polish);
    let fresh = gersho_tests::eval(&domain, &Uniform, &sites).e.energy;
    assert_eq!(fresh.to_bits(), report.polish.energy.to_bits());
    assert!(
        report.repair.accepted > 0,
        "some defect was repaired: {:?}",
        report.repair
    );
}
