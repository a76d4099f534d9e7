//! Local minimisation: L-BFGS and Lloyd reach known minima, never increase the energy, keep
//! sites in Ω, report every termination reason, and repeat bit for bit.

use std::ops::ControlFlow;

use gersho_core::{
    lloyd, minimize, CvtObjective, DVec2, Density, Domain, Error, Evaluation, Event, HexPattern,
    LbfgsConfig, LbfgsMemory, LloydConfig, Objective, PeriodicDomain, PolygonDomain,
    QuadratureRule, Report, Rho1, Termination, Uniform, Workspace,
};
use gersho_tests::{hexpat_centres, random_sites, Lcg};

/// Wraps an objective and checks that every point it is asked to evaluate has its sites in Ω.
struct InDomain<'a, O> {
    inner: O,
    domain: Domain<'a>,
    evaluations: usize,
}

impl<O> InDomain<'_, O> {
    /// Asserts that every site of `x` is in Ω, and counts the evaluation.
    fn check(&mut self, x: &[f64]) {
        if self.domain.period().is_none() {
            for (i, p) in x.chunks_exact(2).enumerate() {
                assert!(
                    self.domain.contains(DVec2::new(p[0], p[1])),
                    "trial site {i} at {p:?} left the domain"
                );
            }
        }
        self.evaluations += 1;
    }
}

impl<O: Objective> Objective for InDomain<'_, O> {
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
    fn initial_step(&self) -> f64 {
        self.inner.initial_step()
    }
}

struct Buffers {
    f: Vec<f64>,
    u: Vec<u32>,
    scratch: Vec<f64>,
    memory: Vec<f64>,
}

impl Buffers {
    fn new(n: usize) -> Self {
        Buffers {
            f: vec![0.0; Workspace::f64_len(n)],
            u: vec![0; Workspace::u32_len(n)],
            scratch: vec![0.0; 2 * n],
            memory: vec![0.0; LbfgsMemory::f64_len(2 * n, 7)],
        }
    }
}

/// Runs L-BFGS through the in-domain check; returns the report and every accepted energy.
fn lbfgs_run<D: Density>(
    domain: Domain<'_>,
    density: D,
    sites: &mut [f64],
    config: &LbfgsConfig,
) -> (Report, Vec<f64>) {
    let n = sites.len() / 2;
    let mut b = Buffers::new(n);
    let ws = Workspace::new(&mut b.f, &mut b.u);
    let inner = CvtObjective::new(
        domain,
        density,
        QuadratureRule::default(),
        ws,
        &mut b.scratch,
        n,
    )
    .unwrap();
    let mut objective = InDomain {
        inner,
        domain,
        evaluations: 0,
    };
    let mut memory = LbfgsMemory::new(&mut b.memory, 2 * n, 7).unwrap();
    let mut energies = Vec::new();
    let mut observer = |e: &Event| {
        let Event::Iteration { energy, .. } = *e else {
            unreachable!()
        };
        energies.push(energy);
        ControlFlow::Continue(())
    };
    let report = minimize(&mut objective, sites, config, &mut memory, &mut observer).unwrap();
    assert_eq!(
        report.evaluations, objective.evaluations,
        "evaluation count"
    );
    objective.inner.canonical(sites);
    (report, energies)
}

/// Non-increasing up to the energy's own rounding (`gersho_core::lbfgs::ROUNDING`, relative).
fn non_increasing(energies: &[f64], start: f64) {
    let mut prev = start;
    for (k, &e) in energies.iter().enumerate() {
        let slack = gersho_core::lbfgs::ROUNDING * prev.abs();
        assert!(
            e <= prev + slack,
            "energy rose at iteration {}: {prev:e} -> {e:e}",
            k + 1
        );
        assert!(e.is_finite());
        prev = e;
    }
}

fn start_energy(domain: &Domain<'_>, sites: &[f64]) -> f64 {
    gersho_tests::eval(domain, &Uniform, sites).e.energy
}

fn tight() -> LbfgsConfig {
    let mut c = LbfgsConfig::new();
    c.tol_eps = 1e-9;
    c
}

#[test]
fn perturbed_hexpat_centres_return_to_the_known_optimum() {
    let hp = HexPattern::new(20, 20).unwrap();
    let domain = Domain::HexPattern(hp);
    let mut rng = Lcg::new(5);
    let mut sites: Vec<f64> = hexpat_centres(20, 20)
        .iter()
        .flat_map(|c| [c.x + rng.range(-0.05, 0.05), c.y + rng.range(-0.05, 0.05)])
        .collect();
    let f0 = start_energy(&domain, &sites);
    let (report, energies) = lbfgs_run(domain, Uniform, &mut sites, &tight());
    let n = 400.0;
    let f_star = n * 5.0 * 3f64.sqrt() / 8.0;
    assert_eq!(report.termination, Termination::EpsTolerance, "{report:?}");
    assert!(
        (report.energy - f_star).abs() <= 1e-12 * f_star,
        "F = {} vs F* = {f_star}",
        report.energy
    );
    non_increasing(&energies, f0);
}

#[test]
fn perturbed_periodic_lattice_returns_to_the_known_optimum() {
    let (m, r, s) = (8usize, 10usize, 0.1);
    let (w, h) = (m as f64 * 3f64.sqrt() * s, 1.5 * r as f64 * s);
    let domain = Domain::Periodic(PeriodicDomain::new(w, h).unwrap());
    let mut rng = Lcg::new(9);
    let mut sites = Vec::new();
    for j in 0..r {
        for i in 0..m {
            let x = i as f64 * 3f64.sqrt() * s
                + if j % 2 == 1 {
                    0.5 * 3f64.sqrt() * s
                } else {
                    0.0
                }
                + 0.013;
            let y = j as f64 * 1.5 * s + 0.021;
            sites.push((x + rng.range(-0.01, 0.01)).rem_euclid(w));
            sites.push((y + rng.range(-0.01, 0.01)).rem_euclid(h));
        }
    }
    let f0 = start_energy(&domain, &sites);
    let (report, energies) = lbfgs_run(domain, Uniform, &mut sites, &tight());
    let f_star = (m * r) as f64 * 5.0 * 3f64.sqrt() / 8.0 * s.powi(4);
    assert_eq!(report.termination, Termination::EpsTolerance, "{report:?}");
    assert!(
        (report.energy - f_star).abs() <= 1e-12 * f_star,
        "F = {} vs F* = {f_star}",
        report.energy
    );
    non_increasing(&energies, f0);
    for p in sites.chunks_exact(2) {
        assert!(
            domain.contains(DVec2::new(p[0], p[1])),
            "site {p:?} not wrapped"
        );
    }
}

#[test]
fn lbfgs_never_increases_the_energy_and_keeps_sites_inside() {
    let sharp = [
        DVec2::new(0.0, 0.0),
        DVec2::new(3.0, 0.0),
        DVec2::new(0.3, 0.25),
        DVec2::new(0.0, 1.0),
    ];
    let mut vb = vec![DVec2::ZERO; 4];
    let mut ub = vec![0; PolygonDomain::u32_len(4, 0)];
    let poly = Domain::Polygon(PolygonDomain::new(&[&sharp], &mut vb, &mut ub).unwrap());
    let domains = [
        Domain::unit(),
        Domain::oct(),
        Domain::HexPattern(HexPattern::new(6, 5).unwrap()),
        Domain::Periodic(PeriodicDomain::new(1.0, 0.6).unwrap()),
        poly,
    ];
    for (k, domain) in domains.iter().enumerate() {
        for n in [3usize, 40, 300] {
            let mut sites = random_sites(domain, n, 100 + n as u64);
            let f0 = start_energy(domain, &sites);
            let mut c = LbfgsConfig::new();
            c.tol_eps = 1e-7;
            c.max_iterations = 2000;
            let (report, energies) = lbfgs_run(*domain, Uniform, &mut sites, &c);
            non_increasing(&energies, f0);
            assert!(report.energy <= f0, "domain {k} n {n}");
            assert!(
                report.termination.converged() || report.termination == Termination::Stalled,
                "domain {k} n {n}: {report:?}"
            );
            gersho_core::validate_sites(domain, &sites).expect("final sites in the domain");
        }
    }
}

#[test]
fn lloyd_never_increases_the_energy_and_converges() {
    for domain in [
        Domain::unit(),
        Domain::HexPattern(HexPattern::new(5, 4).unwrap()),
        Domain::Periodic(PeriodicDomain::new(1.0, 1.0).unwrap()),
    ] {
        let n = 60;
        let mut sites = random_sites(&domain, n, 3);
        let f0 = start_energy(&domain, &sites);
        let mut b = Buffers::new(n);
        let ws = Workspace::new(&mut b.f, &mut b.u);
        let mut objective = CvtObjective::new(
            domain,
            Uniform,
            QuadratureRule::default(),
            ws,
            &mut b.scratch,
            n,
        )
        .unwrap();
        let mut energies = Vec::new();
        let mut observer = |e: &Event| {
            let Event::Iteration { energy, .. } = *e else {
                unreachable!()
            };
            energies.push(energy);
            ControlFlow::Continue(())
        };
        let mut config = LloydConfig::new();
        config.tol_eps = 1e-5;
        let mut grad = vec![0.0; 2 * n];
        let report = lloyd(
            &mut objective,
            &mut sites,
            &config,
            &mut grad,
            &mut observer,
        )
        .unwrap();
        assert_eq!(report.termination, Termination::EpsTolerance, "{report:?}");
        assert_describes("lloyd", &objective, &domain, &Uniform, &sites);
        // Lloyd is monotone up to the rounding of the energy's sum.
        let mut prev = f0;
        for &e in &energies {
            assert!(
                e <= prev * (1.0 + 1e-14),
                "Lloyd raised the energy: {prev:e} -> {e:e}"
            );
            prev = e;
        }
    }
}

#[test]
fn rho1_lbfgs_reaches_lu_polish_tolerance() {
    let domain = Domain::sq2();
    let mut sites = random_sites(&domain, 60, 4);
    let mut c = LbfgsConfig::new();
    c.tol_eps = 0.0;
    c.tol_grad_rel = 1e-12;
    let (report, _) = lbfgs_run(domain, Rho1, &mut sites, &c);
    assert_eq!(
        report.termination,
        Termination::GradientTolerance,
        "{report:?}"
    );
    assert!(report.grad_rel <= 1e-12);
}

/// f(x) = Σ x², with a configurable wrong gradient or flat profile, to reach the terminations
/// that a CVT seldom shows.
struct Toy {
    sign: f64,
    scale: f64,
    last: Evaluation,
}

impl Objective for Toy {
    fn dim(&self) -> usize {
        4
    }
    fn project(&self, _x: &mut [f64]) {}
    fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        let mut f = 1.0;
        for k in 0..4 {
            f += self.scale * x[k] * x[k];
            grad[k] = self.sign * 2.0 * self.scale * x[k];
        }
        self.last = Evaluation {
            n: 2,
            energy: f,
            eps: 1.0,
            grad_rel: 1.0,
            ..Evaluation::default()
        };
        Ok(f)
    }
    fn last(&self) -> Evaluation {
        self.last
    }
    /// The exact line minimiser along −∇f.
    fn initial_step(&self) -> f64 {
        0.5 / self.scale
    }
}

fn toy(
    sign: f64,
    scale: f64,
    config: &LbfgsConfig,
    observer: &mut impl gersho_core::Observer,
) -> Report {
    let mut t = Toy {
        sign,
        scale,
        last: Evaluation::default(),
    };
    let mut x = [1.0, -2.0, 0.5, 3.0];
    let mut buf = vec![0.0; LbfgsMemory::f64_len(4, 3)];
    let mut memory = LbfgsMemory::new(&mut buf, 4, 3).unwrap();
    let r = minimize(&mut t, &mut x, config, &mut memory, observer).unwrap();
    assert!(x.iter().all(|v| v.is_finite()));
    r
}

#[test]
fn every_termination_reason_is_reached() {
    let mut c = LbfgsConfig::new();
    c.tol_eps = 0.0;
    // An ascent "gradient": no step decreases f.
    assert_eq!(
        toy(-1.0, 1.0, &c, &mut ()).termination,
        Termination::LineSearchFailed
    );
    // A decrease far below the energy's precision.
    assert_eq!(
        toy(1.0, 1e-30, &c, &mut ()).termination,
        Termination::Stalled
    );
    // Interrupted by the observer.
    let mut stop = |_: &Event| ControlFlow::Break(());
    assert_eq!(
        toy(1.0, 1.0, &c, &mut stop).termination,
        Termination::Interrupted
    );
    // CVT runs with limits.
    let domain = Domain::unit();
    let mut sites = random_sites(&domain, 200, 8);
    let mut limits = LbfgsConfig::new();
    limits.max_iterations = 5;
    assert_eq!(
        lbfgs_run(domain, Uniform, &mut sites.clone(), &limits)
            .0
            .termination,
        Termination::MaxIterations
    );
    let mut limits = LbfgsConfig::new();
    limits.max_evaluations = 7;
    let (r, _) = lbfgs_run(domain, Uniform, &mut sites.clone(), &limits);
    assert_eq!(r.termination, Termination::MaxEvaluations);
    assert!(r.evaluations <= 8, "{r:?}");
    let mut grad_only = LbfgsConfig::new();
    grad_only.tol_eps = 0.0;
    grad_only.tol_grad_rel = 1e-9;
    assert_eq!(
        lbfgs_run(domain, Uniform, &mut sites, &grad_only)
            .0
            .termination,
        Termination::GradientTolerance
    );
}

#[test]
fn same_seed_same_bits() {
    let domain = Domain::oct();
    let run = || {
        let mut s = random_sites(&domain, 500, 77);
        let (r, e) = lbfgs_run(domain, Uniform, &mut s, &LbfgsConfig::new());
        (
            s.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            r.energy.to_bits(),
            e.len(),
        )
    };
    assert_eq!(run(), run());
}

#[test]
fn bad_buffers_are_typed_errors() {
    let mut small = vec![0.0; 10];
    assert!(matches!(
        LbfgsMemory::new(&mut small, 8, 7),
        Err(Error::BufferTooSmall { .. })
    ));
    let mut f = vec![0.0; Workspace::f64_len(3)];
    let mut u = vec![0; Workspace::u32_len(3)];
    let mut scratch = vec![0.0; 6];
    let ws = Workspace::new(&mut f, &mut u);
    assert!(matches!(
        CvtObjective::new(
            Domain::unit(),
            Uniform,
            QuadratureRule::default(),
            ws,
            &mut scratch,
            10
        ),
        Err(Error::TooManySites { .. })
    ));
}

/// Trial points are evaluated without the topology under ρ ≡ 1, yet L-BFGS (and Lloyd, in
/// `lloyd_never_increases_the_energy_and_converges`) returns with the
/// objective's workspace describing the result in full, as a fresh evaluation of it does
/// (neighbour lists, boundary flags, spokes, the counts), whatever the termination. Under ρ1
/// trials are evaluated in full and the count has no extra evaluation.
#[test]
fn lbfgs_returns_with_the_topology_of_its_result() {
    let hexpat = Domain::HexPattern(HexPattern::new(6, 5).unwrap());
    let torus = Domain::Periodic(PeriodicDomain::new(1.0, 0.8).unwrap());
    let cases = [
        ("unit eps", Domain::unit(), LbfgsConfig::new()),
        ("hexpat eps", hexpat, LbfgsConfig::new()),
        ("torus eps", torus, LbfgsConfig::new()),
        ("oct max_iterations", Domain::oct(), {
            let mut c = LbfgsConfig::new();
            c.max_iterations = 7;
            c
        }),
        ("oct max_evaluations", Domain::oct(), {
            let mut c = LbfgsConfig::new();
            c.max_evaluations = 9;
            c
        }),
    ];
    for (name, domain, config) in cases {
        check_final_topology(name, domain, Uniform, config);
    }
    check_final_topology("oct rho1", Domain::oct(), Rho1, LbfgsConfig::new());
}

fn check_final_topology<D: Density + Copy>(
    name: &str,
    domain: Domain<'_>,
    density: D,
    config: LbfgsConfig,
) {
    let n = 150;
    let mut sites = random_sites(&domain, n, 12);
    let mut b = Buffers::new(n);
    let ws = Workspace::new(&mut b.f, &mut b.u);
    let mut objective = CvtObjective::new(
        domain,
        density,
        QuadratureRule::default(),
        ws,
        &mut b.scratch,
        n,
    )
    .unwrap();
    let mut memory = LbfgsMemory::new(&mut b.memory, 2 * n, 7).unwrap();
    let mut trials = 0usize;
    let mut counting = Counting {
        inner: &mut objective,
        trials: &mut trials,
    };
    let report = minimize(&mut counting, &mut sites, &config, &mut memory, &mut ()).unwrap();
    let last = objective.last();
    assert_eq!(report.energy.to_bits(), last.energy.to_bits(), "{name}");
    assert_describes(name, &objective, &domain, &density, &sites);
    // The counts are compared with a fresh evaluation's: these are not all zero.
    assert!(last.boundary_sites + last.interior_irregular > 0, "{name}");
    if D::UNIFORM {
        assert!(trials > 0, "{name}: trials were evaluated");
    } else {
        assert_eq!(trials, 0, "{name}: every trial evaluated in full");
    }
}

/// The objective's last evaluation is complete, and its figures and workspace are those of a
/// fresh evaluation of `sites`.
fn assert_describes<D: Density>(
    name: &str,
    objective: &CvtObjective<'_, '_, D>,
    domain: &Domain<'_>,
    density: &D,
    sites: &[f64],
) {
    assert!(objective.last_is_complete(), "{name}");
    let ws = objective.workspace();
    assert!(ws.has_topology(), "{name}");
    let mut wrapped = sites.to_vec();
    objective.canonical(&mut wrapped);
    let fresh = gersho_tests::eval(domain, density, &wrapped);
    let last = objective.last();
    assert_eq!(last.energy.to_bits(), fresh.e.energy.to_bits(), "{name}");
    assert_eq!(
        (last.boundary_sites, last.interior_irregular),
        (fresh.e.boundary_sites, fresh.e.interior_irregular),
        "{name}"
    );
    for i in 0..sites.len() / 2 {
        assert_eq!(
            ws.neighbours(i),
            &fresh.neighbours[i][..],
            "{name}: site {i}"
        );
        assert_eq!(ws.touches_boundary(i), fresh.boundary[i], "{name}");
        assert_eq!(
            ws.mean_spoke(i).to_bits(),
            fresh.spokes[i].to_bits(),
            "{name}"
        );
    }
}

/// Counts the trial evaluations that skipped something (`last_is_complete` false after them).
struct Counting<'a, O> {
    inner: &'a mut O,
    trials: &'a mut usize,
}

impl<O: Objective> Objective for Counting<'_, O> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn project(&self, x: &mut [f64]) {
        self.inner.project(x)
    }
    fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        self.inner.evaluate(x, grad)
    }
    fn evaluate_trial(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        let f = self.inner.evaluate_trial(x, grad);
        *self.trials += usize::from(!self.inner.last_is_complete());
        f
    }
    fn last_is_complete(&self) -> bool {
        self.inner.last_is_complete()
    }
    fn last(&self) -> Evaluation {
        self.inner.last()
    }
    fn initial_step(&self) -> f64 {
        self.inner.initial_step()
    }
    fn precondition(&self, v: &mut [f64]) {
        self.inner.precondition(v)
    }
}
