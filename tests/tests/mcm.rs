//! Monte Carlo with Minimization and its baselines: the best never gets worse, descent only
//! accepts decreases, the cooling follows Lu's formulas, proposals stay in Ω, runs repeat bit
//! for bit, bad settings are typed errors, and MCM finds the known optimum of a small
//! hexagon pattern.

use std::ops::ControlFlow;

use gersho_core::mcm::{
    mcm, multistart, Acceptance, Cooling, McmConfig, McmMemory, McmReport, Perturbable,
};
use gersho_core::relocation::Relocation;
use gersho_core::{
    CvtObjective, DVec2, Domain, Error, Evaluation, Event, HexPattern, LbfgsMemory, Objective,
    PeriodicDomain, QuadratureRule, Rho2, Uniform, Workspace,
};
use gersho_tests::random_sites;
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Checks that every evaluated point has its sites in Ω (non-periodic domains).
struct InDomain<O> {
    inner: O,
    domain: Domain<'static>,
}

impl<O> InDomain<O> {
    fn check(&self, x: &[f64]) {
        if self.domain.period().is_none() {
            for (i, p) in x.chunks_exact(2).enumerate() {
                assert!(
                    self.domain.contains(DVec2::new(p[0], p[1])),
                    "site {i} at {p:?} left the domain"
                );
            }
        }
    }
}

impl<O: Objective> Objective for InDomain<O> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn project(&self, x: &mut [f64]) {
        self.inner.project(x)
    }
    fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        self.check(x);
        self.inner.evaluate(x, grad)
    }
    fn evaluate_trial(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        self.check(x);
        self.inner.evaluate_trial(x, grad)
    }
    fn last_is_complete(&self) -> bool {
        self.inner.last_is_complete()
    }
    fn last(&self) -> Evaluation {
        self.inner.last()
    }
    fn precondition(&self, v: &mut [f64]) {
        self.inner.precondition(v)
    }
}

impl<O: Perturbable> Perturbable for InDomain<O> {
    fn perturbation_scales(&self, w: &mut [f64]) {
        self.inner.perturbation_scales(w)
    }
    fn admits(&self, p: &[f64]) -> bool {
        self.inner.admits(p)
    }
    fn relocation(&self, x: &[f64], draws: [f64; 2]) -> Option<Relocation> {
        self.inner.relocation(x, draws)
    }
}

/// Everything a run produces, for comparisons.
struct Outcome {
    report: McmReport,
    sites: Vec<f64>,
    updates: Vec<(usize, f64, f64, bool, f64, f64)>,
}

enum Driver {
    Mcm,
    Multistart,
}

fn run_with(
    domain: Domain<'static>,
    sites: &[f64],
    config: &McmConfig,
    seed: u64,
    driver: Driver,
    stop_after: Option<usize>,
) -> Result<Outcome, Error> {
    let n = sites.len() / 2;
    let mut f = vec![0.0; Workspace::f64_len(n)];
    let mut u = vec![0; Workspace::u32_len(n)];
    let mut scratch = vec![0.0; 2 * n];
    let ws = Workspace::new(&mut f, &mut u);
    let inner = CvtObjective::new(
        domain,
        Uniform,
        QuadratureRule::default(),
        ws,
        &mut scratch,
        n,
    )?;
    let mut objective = InDomain { inner, domain };
    let mut lbfgs_buf = vec![0.0; LbfgsMemory::f64_len(2 * n, 7)];
    let mut lbfgs = LbfgsMemory::new(&mut lbfgs_buf, 2 * n, 7)?;
    let mut buf = vec![0.0; McmMemory::f64_len(2 * n)];
    let mut memory = McmMemory::new(&mut buf, 2 * n)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut x = sites.to_vec();
    let mut updates = Vec::new();
    let mut observer = |e: &Event| {
        if let Event::Update {
            update,
            temperature,
            energy,
            accepted,
            current,
            best,
        } = *e
        {
            updates.push((update, temperature, energy, accepted, current, best));
            if Some(update) == stop_after {
                return ControlFlow::Break(());
            }
        }
        ControlFlow::Continue(())
    };
    let report = match driver {
        Driver::Mcm => mcm(
            &mut objective,
            &mut x,
            config,
            &mut rng,
            &mut lbfgs,
            &mut memory,
            &mut observer,
        )?,
        Driver::Multistart => multistart(
            &mut objective,
            &mut x,
            config,
            &mut rng,
            |rng: &mut Xoshiro256PlusPlus, out: &mut [f64]| {
                gersho_core::sampling::uniform_sites(&domain, rng, out);
            },
            &mut lbfgs,
            &mut memory,
            &mut observer,
        )?,
    };
    objective.inner.canonical(&mut x);
    Ok(Outcome {
        report,
        sites: x,
        updates,
    })
}

fn small_config(updates: usize) -> McmConfig {
    let mut c = McmConfig::new();
    c.updates = updates;
    c.calibration_samples = 4;
    c
}

fn energy_of(domain: &Domain<'_>, sites: &[f64]) -> f64 {
    gersho_tests::eval(domain, &Uniform, sites).e.energy
}

#[test]
fn mcm_keeps_the_best_and_follows_the_metropolis_bookkeeping() {
    let domain = Domain::sq1();
    let start = random_sites(&domain, 40, 3);
    let out = run_with(domain, &start, &small_config(30), 11, Driver::Mcm, None).unwrap();
    let r = &out.report;
    assert_eq!(r.updates, 30);
    assert_eq!(out.updates.len(), 30);
    assert!(r.initial_temperature > 0.0);
    assert!(r.best_energy <= r.start_energy);
    assert!(r.polish.energy <= r.best_energy * (1.0 + 1e-12));
    assert!(r.polish.grad_rel <= 1e-12, "polished to Lu's 1e-12");
    let accepted = out.updates.iter().filter(|u| u.3).count();
    assert_eq!(accepted, r.accepted);
    // The best is the running minimum of the start and every proposal.
    let mut best = r.start_energy;
    let mut current = r.start_energy;
    for (k, &(update, temperature, energy, take, cur, b)) in out.updates.iter().enumerate() {
        assert_eq!(update, k + 1);
        let expected_t = r.initial_temperature * (1.0 - k as f64 / 30.0).powi(6);
        assert!((temperature - expected_t).abs() <= 1e-12 * expected_t.max(1e-300));
        if energy < current {
            assert!(take, "a decrease is always accepted");
        }
        if take {
            current = energy;
        }
        assert_eq!(cur.to_bits(), current.to_bits());
        best = best.min(energy);
        assert!(b <= best, "best {b} above the running minimum {best}");
    }
    // The returned sites are the reported minimiser.
    let e = energy_of(&domain, &out.sites);
    assert!((e - r.polish.energy).abs() <= 1e-12 * e);
}

#[test]
fn descent_accepts_only_decreases() {
    let domain = Domain::sq1();
    let start = random_sites(&domain, 40, 4);
    let mut config = small_config(25);
    config.acceptance = Acceptance::Descent;
    let out = run_with(domain, &start, &config, 5, Driver::Mcm, None).unwrap();
    assert_eq!(out.report.initial_temperature, 0.0);
    let mut current = out.report.start_energy;
    for &(_, t, energy, take, cur, _) in &out.updates {
        assert_eq!(t, 0.0);
        assert_eq!(take, energy < current);
        if take {
            current = energy;
        }
        assert_eq!(cur.to_bits(), current.to_bits());
        assert!(cur <= out.report.start_energy);
    }
}

#[test]
fn multistart_keeps_the_best_of_the_restarts() {
    let domain = Domain::sq1();
    let start = random_sites(&domain, 30, 5);
    let out = run_with(
        domain,
        &start,
        &small_config(8),
        6,
        Driver::Multistart,
        None,
    )
    .unwrap();
    let min = out
        .updates
        .iter()
        .map(|u| u.2)
        .fold(out.report.start_energy, f64::min);
    assert_eq!(out.report.best_energy.to_bits(), min.to_bits());
    assert!(out.report.polish.energy <= min * (1.0 + 1e-12));
}

#[test]
fn same_seed_same_bits_other_seed_other_path() {
    let domain = Domain::oct();
    let start = random_sites(&domain, 60, 8);
    let config = small_config(12);
    let a = run_with(domain, &start, &config, 42, Driver::Mcm, None).unwrap();
    let b = run_with(domain, &start, &config, 42, Driver::Mcm, None).unwrap();
    let c = run_with(domain, &start, &config, 43, Driver::Mcm, None).unwrap();
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.sites), bits(&b.sites));
    assert_eq!(a.report, b.report);
    assert_ne!(
        a.updates.iter().map(|u| u.2.to_bits()).collect::<Vec<_>>(),
        c.updates.iter().map(|u| u.2.to_bits()).collect::<Vec<_>>()
    );
}

#[test]
fn proposals_stay_inside_a_non_convex_domain_and_on_the_torus() {
    let pattern = Domain::HexPattern(HexPattern::new(4, 4).unwrap());
    let start = random_sites(&pattern, 16, 9);
    let out = run_with(pattern, &start, &small_config(10), 1, Driver::Mcm, None).unwrap();
    for p in out.sites.chunks_exact(2) {
        assert!(pattern.contains(DVec2::new(p[0], p[1])));
    }
    let torus = Domain::Periodic(PeriodicDomain::new(1.0, 1.0).unwrap());
    let start = random_sites(&torus, 30, 2);
    let out = run_with(torus, &start, &small_config(10), 1, Driver::Mcm, None).unwrap();
    for p in out.sites.chunks_exact(2) {
        assert!((0.0..1.0).contains(&p[0]) && (0.0..1.0).contains(&p[1]));
    }
    assert!(out.report.polish.energy <= out.report.start_energy);
}

#[test]
fn mcm_finds_the_optimum_of_a_hexagon_pattern() {
    // Lu Figs. 9–10: one site per hexagon is the global minimum, F* = n·5√3/8. Small
    // patterns often fall into it from a random start, so take the first start that does not.
    let pattern = Domain::HexPattern(HexPattern::new(10, 10).unwrap());
    let n = 100;
    let optimum = n as f64 * 5.0 * 3f64.sqrt() / 8.0;
    let mut tried = 0;
    for seed in 1..=20 {
        let start = random_sites(&pattern, n, seed);
        let local = run_with(pattern, &start, &small_config(0), 7, Driver::Mcm, None).unwrap();
        if local.report.start_energy <= optimum * (1.0 + 1e-6) {
            continue;
        }
        let out = run_with(pattern, &start, &small_config(100), 7, Driver::Mcm, None).unwrap();
        tried += 1;
        let gap = (out.report.polish.energy - optimum) / optimum;
        assert!(
            gap.abs() <= 1e-9,
            "seed {seed}: gap {gap:e} (start {})",
            out.report.start_energy
        );
        if tried == 2 {
            return;
        }
    }
    panic!("fewer than two of 20 random starts missed the optimum");
}

/// The optimum of a 10×10 hexagon pattern with the site of hexagon `from` moved into hexagon
/// `to`, next to that one's own site: a vacancy and a doubly occupied hexagon.
fn pattern_with_a_vacancy(pattern: HexPattern, from: (i64, i64), to: (i64, i64)) -> Vec<f64> {
    let mut sites = Vec::new();
    for row in 0..10 {
        for col in 0..10 {
            let mut c = pattern.centre(col, row);
            if (col, row) == from {
                c = pattern.centre(to.0, to.1) + DVec2::new(0.3, 0.1);
            }
            sites.extend([c.x, c.y]);
        }
    }
    sites
}

#[test]
fn a_relocation_moves_the_surplus_site_of_a_pair_into_the_vacancy() {
    // Lu Figs. 9–10's failure mode: a vacancy and a doubly occupied hexagon five hexagons
    // apart, a local minimum. Lu's perturbation moves every site by less than a cell; one
    // relocation (ELBG's shift) takes a site of the pair to the vacancy.
    let hexes = HexPattern::new(10, 10).unwrap();
    let pattern = Domain::HexPattern(hexes);
    let optimum = 100.0 * 5.0 * 3f64.sqrt() / 8.0;
    let start = pattern_with_a_vacancy(hexes, (2, 2), (7, 5));
    let mut config = small_config(0);
    let local = run_with(pattern, &start, &config, 3, Driver::Mcm, None).unwrap();
    assert!(
        local.report.start_energy > optimum * (1.0 + 1e-4),
        "the defect pair is a local minimum above F*"
    );
    // Descent (T = 0) with relocations only: the first one that finds the pair lands on F*.
    config.updates = 4;
    config.initial_temperature = Some(0.0);
    config.relocation = 1.0;
    let out = run_with(pattern, &start, &config, 3, Driver::Mcm, None).unwrap();
    assert_eq!(out.report.relocations, 4);
    let gap = (out.report.polish.energy - optimum) / optimum;
    assert!(gap.abs() <= 1e-9, "gap {gap:e}");
    assert!(out.report.best_update >= 1);
}

#[test]
fn relocations_are_drawn_only_when_asked_for() {
    // Probability 0 draws nothing: Lu's runs keep their bits. A probability in between
    // mixes both proposals on one stream, the same bits run after run.
    let domain = Domain::oct();
    let start = random_sites(&domain, 40, 4);
    let bits = |o: &Outcome| o.sites.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let lu = run_with(domain, &start, &small_config(10), 2, Driver::Mcm, None).unwrap();
    assert_eq!(lu.report.relocations, 0);
    let mut mixed = small_config(10);
    mixed.relocation = 0.5;
    let a = run_with(domain, &start, &mixed, 2, Driver::Mcm, None).unwrap();
    let b = run_with(domain, &start, &mixed, 2, Driver::Mcm, None).unwrap();
    assert!(a.report.relocations > 0 && a.report.relocations < 10);
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(a.report, b.report);
    // Multistart ignores it.
    let plain = run_with(
        domain,
        &start,
        &small_config(5),
        2,
        Driver::Multistart,
        None,
    )
    .unwrap();
    let mut asked = small_config(5);
    asked.relocation = 1.0;
    let ignored = run_with(domain, &start, &asked, 2, Driver::Multistart, None).unwrap();
    assert_eq!(bits(&plain), bits(&ignored));
    assert_eq!(ignored.report.relocations, 0);
}

#[test]
fn an_interrupted_run_returns_its_best_polished() {
    let domain = Domain::sq1();
    let start = random_sites(&domain, 30, 6);
    let out = run_with(domain, &start, &small_config(50), 3, Driver::Mcm, Some(5)).unwrap();
    assert!(out.report.interrupted);
    assert_eq!(out.report.updates, 5);
    assert!(out.report.polish.grad_rel <= 1e-12);
    let e = energy_of(&domain, &out.sites);
    assert!(e <= out.report.start_energy * (1.0 + 1e-12));
}

#[test]
fn bad_settings_and_buffers_are_typed_errors() {
    let domain = Domain::sq1();
    let start = random_sites(&domain, 10, 1);
    for (name, change) in [
        (
            "h",
            (|c: &mut McmConfig| c.h = f64::NAN) as fn(&mut McmConfig),
        ),
        ("h", |c| c.h = -1.0),
        ("p0", |c| c.p0 = 1.0),
        ("cooling", |c| c.cooling = Cooling::Geometric(1.5)),
        ("cooling", |c| c.cooling = Cooling::Power(f64::INFINITY)),
        ("initial_temperature", |c| {
            c.initial_temperature = Some(-1.0)
        }),
        ("relocation", |c| c.relocation = f64::NAN),
        ("relocation", |c| c.relocation = 1.5),
        ("relocation", |c| c.relocation = -0.1),
    ] {
        let mut c = small_config(3);
        change(&mut c);
        let err = run_with(domain, &start, &c, 1, Driver::Mcm, None)
            .err()
            .unwrap();
        assert_eq!(err, Error::InvalidParameter { name });
    }
    let mut buf = vec![0.0; McmMemory::f64_len(20) - 1];
    assert!(matches!(
        McmMemory::new(&mut buf, 20),
        Err(Error::BufferTooSmall { .. })
    ));
}

#[test]
fn cooling_schedules_follow_lu() {
    let p = Cooling::Power(6.0);
    assert_eq!(p.temperature(2.0, 0, 10), 2.0);
    assert!((p.temperature(2.0, 5, 10) - 2.0 * 0.5f64.powi(6)).abs() < 1e-15);
    assert_eq!(p.temperature(2.0, 10, 10), 0.0);
    let g = Cooling::Geometric(0.9);
    assert!((g.temperature(1.0, 3, 10) - 0.729).abs() < 1e-15);
}

#[test]
fn densities_run_through_the_same_driver() {
    // ρ2 with Lu's h = 0.6: the start's minimiser is improved or kept, never worsened.
    let domain = Domain::sq1();
    let n = 30;
    let start = random_sites(&domain, n, 12);
    let mut f = vec![0.0; Workspace::f64_len(n)];
    let mut u = vec![0; Workspace::u32_len(n)];
    let mut scratch = vec![0.0; 2 * n];
    let ws = Workspace::new(&mut f, &mut u);
    let mut objective =
        CvtObjective::new(domain, Rho2, QuadratureRule::default(), ws, &mut scratch, n).unwrap();
    let mut lbfgs_buf = vec![0.0; LbfgsMemory::f64_len(2 * n, 7)];
    let mut lbfgs = LbfgsMemory::new(&mut lbfgs_buf, 2 * n, 7).unwrap();
    let mut buf = vec![0.0; McmMemory::f64_len(2 * n)];
    let mut memory = McmMemory::new(&mut buf, 2 * n).unwrap();
    let mut config = small_config(10);
    config.h = 0.6;
    let mut x = start.clone();
    let r = mcm(
        &mut objective,
        &mut x,
        &config,
        &mut Xoshiro256PlusPlus::seed_from_u64(1),
        &mut lbfgs,
        &mut memory,
        &mut (),
    )
    .unwrap();
    assert!(r.polish.energy <= r.start_energy * (1.0 + 1e-12));
    // Under quadrature F is only piecewise smooth (pieces change split level), so with 30
    // sites — cells larger than ρ2's length scale — L-BFGS may stop with a named reason a
    // little short of 1e-12 (Lu's own cases reach it: `gersho experiment lu-local`).
    assert!(
        r.polish.grad_rel <= 1e-12
            || (r.polish.termination == gersho_core::Termination::LineSearchFailed
                && r.polish.grad_rel <= 1e-8),
        "{:?}",
        r.polish
    );
}

#[test]
fn the_hybrid_local_search_runs_the_same_driver_and_repeats_its_bits() {
    use gersho_core::mcm::HybridSearch;
    use gersho_core::{CvtHessianObjective, Hessian, NewtonConfig, NewtonMemory};
    let domain = Domain::oct();
    let n = 60;
    let start = random_sites(&domain, n, 21);
    let run = || {
        let mut f = vec![0.0; Workspace::f64_len(n)];
        let mut u = vec![0; Workspace::u32_len(n)];
        let mut scratch = vec![0.0; 2 * n];
        let mut hf = vec![0.0; Hessian::f64_len(n)];
        let mut hu = vec![0; Hessian::u32_len(n)];
        let ws = Workspace::new(&mut f, &mut u);
        let first = CvtObjective::new(
            domain,
            Uniform,
            QuadratureRule::default(),
            ws,
            &mut scratch,
            n,
        )
        .unwrap();
        let mut objective =
            CvtHessianObjective::new(first, Hessian::new(&mut hf, &mut hu)).unwrap();
        let mut lb = vec![0.0; LbfgsMemory::f64_len(2 * n, 7)];
        let mut nb = vec![0.0; NewtonMemory::f64_len(2 * n)];
        let mut search = HybridSearch {
            lbfgs: LbfgsMemory::new(&mut lb, 2 * n, 7).unwrap(),
            newton: NewtonMemory::new(&mut nb, 2 * n).unwrap(),
            newton_config: NewtonConfig::new(),
            switch_eps: 1e-3,
        };
        let mut buf = vec![0.0; McmMemory::f64_len(2 * n)];
        let mut memory = McmMemory::new(&mut buf, 2 * n).unwrap();
        let mut x = start.clone();
        let r = mcm(
            &mut objective,
            &mut x,
            &small_config(8),
            &mut Xoshiro256PlusPlus::seed_from_u64(4),
            &mut search,
            &mut memory,
            &mut (),
        )
        .unwrap();
        objective.canonical(&mut x);
        (r, x)
    };
    let (a, xa) = run();
    let (b, xb) = run();
    assert_eq!(a, b);
    assert!(xa.iter().zip(&xb).all(|(p, q)| p.to_bits() == q.to_bits()));
    assert!(a.best_energy <= a.start_energy);
    assert!(a.polish.grad_rel <= 1e-12, "{:?}", a.polish);
    // The report describes the returned sites.
    let e = energy_of(&domain, &xa);
    assert!(
        (e - a.polish.energy).abs() <= 1e-12 * e,
        "{e} vs {}",
        a.polish.energy
    );
}

/// A run saved at an update: its state, its memory (current, best, scales) and its RNG.
#[derive(Clone)]
struct Saved {
    state: gersho_core::mcm::McmState,
    memory: Vec<f64>,
    rng: Xoshiro256PlusPlus,
}

/// Runs `driver` from `sites` (or, with `resume`, from a saved run), stopping at the
/// checkpoint after update `stop_at` if given; returns the report, the final sites, the
/// updates seen, and the saved run at `stop_at`.
fn checkpointed_run(
    domain: Domain<'static>,
    sites: &[f64],
    config: &McmConfig,
    seed: u64,
    driver: &Driver,
    stop_at: Option<usize>,
    resume: Option<&Saved>,
) -> (Outcome, Option<Saved>) {
    use gersho_core::mcm::{mcm_checkpointed, multistart_checkpointed, McmState};
    let n = sites.len() / 2;
    let mut f = vec![0.0; Workspace::f64_len(n)];
    let mut u = vec![0; Workspace::u32_len(n)];
    let mut scratch = vec![0.0; 2 * n];
    let ws = Workspace::new(&mut f, &mut u);
    let rule = QuadratureRule::default();
    let mut objective = CvtObjective::new(domain, Uniform, rule, ws, &mut scratch, n).unwrap();
    let mut lbfgs_buf = vec![0.0; LbfgsMemory::f64_len(2 * n, 7)];
    let mut lbfgs = LbfgsMemory::new(&mut lbfgs_buf, 2 * n, 7).unwrap();
    let mut buf = vec![0.0; McmMemory::f64_len(2 * n)];
    let mut memory = McmMemory::new(&mut buf, 2 * n).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    if let Some(saved) = resume {
        let (current, best, scales) = memory.parts_mut();
        current.copy_from_slice(&saved.memory[..2 * n]);
        best.copy_from_slice(&saved.memory[2 * n..4 * n]);
        scales.copy_from_slice(&saved.memory[4 * n..]);
        rng = saved.rng.clone();
    }
    let mut x = sites.to_vec();
    let mut updates = Vec::new();
    let mut observer = |e: &Event| {
        if let Event::Update {
            update,
            temperature,
            energy,
            accepted,
            current,
            best,
        } = *e
        {
            updates.push((update, temperature, energy, accepted, current, best));
        }
        ControlFlow::Continue(())
    };
    let mut saved = None;
    let mut checkpoint = |state: &McmState, m: &McmMemory<'_>, rng: &Xoshiro256PlusPlus| {
        if Some(state.updates) != stop_at {
            return ControlFlow::Continue(());
        }
        let memory = [m.current(), m.best(), m.scales()].concat();
        saved = Some(Saved {
            state: *state,
            memory,
            rng: rng.clone(),
        });
        ControlFlow::Break(())
    };
    let state = resume.map(|s| &s.state);
    let report = match driver {
        Driver::Mcm => mcm_checkpointed(
            &mut objective,
            &mut x,
            config,
            &mut rng,
            &mut lbfgs,
            &mut memory,
            state,
            &mut observer,
            &mut checkpoint,
        ),
        Driver::Multistart => multistart_checkpointed(
            &mut objective,
            &mut x,
            config,
            &mut rng,
            |rng: &mut Xoshiro256PlusPlus, out: &mut [f64]| {
                gersho_core::sampling::uniform_sites(&domain, rng, out);
            },
            &mut lbfgs,
            &mut memory,
            state,
            &mut observer,
            &mut checkpoint,
        ),
    }
    .unwrap();
    objective.canonical(&mut x);
    let outcome = Outcome {
        report,
        sites: x,
        updates,
    };
    (outcome, saved)
}

#[test]
fn a_run_stopped_at_an_update_and_resumed_ends_with_the_same_bits() {
    let torus = Domain::Periodic(PeriodicDomain::new(1.0, 1.0).unwrap());
    // (domain, driver, stop, relocation probability)
    let cases = [
        (Domain::sq1(), Driver::Mcm, 0, 0.0),
        (Domain::sq1(), Driver::Mcm, 7, 0.0),
        (Domain::sq1(), Driver::Mcm, 6, 0.5),
        (torus, Driver::Mcm, 5, 0.0),
        (torus, Driver::Mcm, 3, 0.5),
        (Domain::oct(), Driver::Multistart, 4, 0.0),
    ];
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for (domain, driver, stop, relocation) in &cases {
        let start = random_sites(domain, 30, 17);
        let mut config = small_config(12);
        config.relocation = *relocation;
        let (straight, none) = checkpointed_run(*domain, &start, &config, 5, driver, None, None);
        assert!(none.is_none());
        assert!(!straight.report.interrupted);
        let (stopped, saved) =
            checkpointed_run(*domain, &start, &config, 5, driver, Some(*stop), None);
        let saved = saved.expect("the checkpoint at the stop was offered");
        assert!(stopped.report.interrupted);
        assert_eq!(stopped.report.updates, *stop);
        assert_eq!(saved.state.updates, *stop);
        // Resumed from the state (the start sites are not needed: any of the right length).
        let scratch_start = vec![0.5; start.len()];
        let (resumed, _) = checkpointed_run(
            *domain,
            &scratch_start,
            &config,
            0,
            driver,
            None,
            Some(&saved),
        );
        assert_eq!(bits(&resumed.sites), bits(&straight.sites), "{stop}");
        assert_eq!(resumed.report, straight.report, "{stop}");
        assert_eq!(&straight.updates[..*stop], &stopped.updates[..]);
        assert_eq!(&straight.updates[*stop..], &resumed.updates[..]);
        assert_eq!(straight.report.relocations > 0, *relocation > 0.0, "{stop}");
    }
}

#[test]
fn a_resumed_state_past_the_budget_is_a_typed_error() {
    use gersho_core::mcm::{mcm_checkpointed, McmState};
    let domain = Domain::sq1();
    let start = random_sites(&domain, 10, 2);
    let n = 10;
    let mut f = vec![0.0; Workspace::f64_len(n)];
    let mut u = vec![0; Workspace::u32_len(n)];
    let mut scratch = vec![0.0; 2 * n];
    let ws = Workspace::new(&mut f, &mut u);
    let rule = QuadratureRule::default();
    let mut objective = CvtObjective::new(domain, Uniform, rule, ws, &mut scratch, n).unwrap();
    let mut lbfgs_buf = vec![0.0; LbfgsMemory::f64_len(2 * n, 7)];
    let mut lbfgs = LbfgsMemory::new(&mut lbfgs_buf, 2 * n, 7).unwrap();
    let mut buf = vec![0.0; McmMemory::f64_len(2 * n)];
    let mut memory = McmMemory::new(&mut buf, 2 * n).unwrap();
    let state = McmState {
        updates: 13,
        accepted: 0,
        best_update: 0,
        start_energy: 1.0,
        current_energy: 1.0,
        best_energy: 1.0,
        initial_temperature: 1.0,
        iterations: 0,
        evaluations: 0,
        failed: 0,
        relocations: 0,
    };
    let mut x = start;
    let r = mcm_checkpointed(
        &mut objective,
        &mut x,
        &small_config(12),
        &mut Xoshiro256PlusPlus::seed_from_u64(1),
        &mut lbfgs,
        &mut memory,
        Some(&state),
        &mut (),
        &mut (),
    );
    assert_eq!(r, Err(Error::InvalidParameter { name: "resume" }));
}

/// With an intermediate rule, the updates evaluate with it and the polish with the
/// objective's own rule: the run takes another path than without it, its reported energy is
/// the full rule's at the returned sites (bits), and the objective evaluates with the full
/// rule again afterwards — also after a run that failed.
#[test]
fn intermediate_minimisations_use_the_intermediate_rule_and_the_polish_the_full_one() {
    let domain = Domain::sq1();
    let n = 40;
    let start = random_sites(&domain, n, 21);
    let mut f = vec![0.0; Workspace::f64_len(n)];
    let mut u = vec![0; Workspace::u32_len(n)];
    let mut scratch = vec![0.0; 2 * n];
    let mut lbfgs_buf = vec![0.0; LbfgsMemory::f64_len(2 * n, 7)];
    let mut buf = vec![0.0; McmMemory::f64_len(2 * n)];
    let mut config = small_config(6);
    config.h = 0.6;
    let mut run = |coarse: Option<usize>, config: &McmConfig| {
        let ws = Workspace::new(&mut f, &mut u);
        let mut objective =
            CvtObjective::new(domain, Rho2, QuadratureRule::default(), ws, &mut scratch, n)
                .unwrap();
        if let Some(order) = coarse {
            objective = objective.with_intermediate_rule(QuadratureRule::new(order, 0).unwrap());
        }
        let mut lbfgs = LbfgsMemory::new(&mut lbfgs_buf, 2 * n, 7).unwrap();
        let mut memory = McmMemory::new(&mut buf, 2 * n).unwrap();
        let mut x = start.clone();
        let mut energies = Vec::new();
        let mut observer = |e: &Event| {
            if let Event::Update { energy, .. } = *e {
                energies.push(energy);
            }
            ControlFlow::Continue(())
        };
        let r = mcm(
            &mut objective,
            &mut x,
            config,
            &mut Xoshiro256PlusPlus::seed_from_u64(4),
            &mut lbfgs,
            &mut memory,
            &mut observer,
        );
        // The objective afterwards: the full rule, whatever happened.
        let mut g = vec![0.0; 2 * n];
        let after = objective.evaluate(&start, &mut g).unwrap();
        (r, x, energies, after)
    };
    let (plain, x_plain, e_plain, after_plain) = run(None, &config);
    let (coarse, x_coarse, e_coarse, after_coarse) = run(Some(2), &config);
    let (plain, coarse) = (plain.unwrap(), coarse.unwrap());
    assert_ne!(
        e_plain, e_coarse,
        "the updates did not see the intermediate rule"
    );
    for (r, x) in [(&plain, &x_plain), (&coarse, &x_coarse)] {
        let fresh = gersho_tests::eval(&domain, &Rho2, x).e.energy;
        assert_eq!(r.polish.energy.to_bits(), fresh.to_bits());
    }
    assert_eq!(after_plain.to_bits(), after_coarse.to_bits());
    // A failing run (bad h) leaves the objective on its full rule too.
    config.h = -1.0;
    let (failed, _, _, after_failed) = run(Some(2), &config);
    assert!(failed.is_err());
    assert_eq!(after_failed.to_bits(), after_plain.to_bits());
}
