//! Quadrature: exactness for polynomial densities, the constant-density path, and THE TARGET
//! (SPEC foundation): 444 random sites in `sq2` under ρ1, default rule within 1e-8 relative of
//! a high-order reference.

use gersho_core::{DVec2, Density, Domain, QuadratureRule, Rho1, Rho2, Uniform};
use gersho_tests::{eval, eval_rule, random_sites, rel};

/// ρ = 1 + x²y + ½y⁴ (degree 4; positive on `sq1`, minimum ≈ 0.405).
struct Poly;

impl Density for Poly {
    fn value(&self, p: DVec2) -> f64 {
        1.0 + p.x * p.x * p.y + 0.5 * p.y * p.y * p.y * p.y
    }
}

/// ρ ≡ 2 through the general (quadrature) path.
struct Two;

impl Density for Two {
    fn value(&self, _p: DVec2) -> f64 {
        2.0
    }
}

/// Relative disagreement of every per-cell figure of two evaluations, against the totals.
fn max_cell_disagreement(a: &gersho_tests::Eval, b: &gersho_tests::Eval) -> f64 {
    let m: f64 = b.masses.iter().sum();
    let e: f64 = b.energies.iter().sum();
    let f: f64 = (0..b.masses.len())
        .map(|i| (b.masses[i] * b.energies[i]).sqrt())
        .sum();
    let mut worst = 0.0f64;
    for i in 0..b.masses.len() {
        worst = worst
            .max((a.masses[i] - b.masses[i]).abs() / m)
            .max((a.energies[i] - b.energies[i]).abs() / e)
            .max((a.firsts[i] - b.firsts[i]).length() / f);
    }
    worst
}

/// (a) ρ of degree 4 times |x − x_i|² is degree 6: order 4 (degree 6) is exact, so it agrees
/// with a much finer rule to rounding; and Σm equals ∫_{sq1} ρ = 4.4 exactly.
#[test]
fn polynomial_density_is_integrated_exactly() {
    let d = Domain::sq1();
    let low = QuadratureRule::new(4, 0).unwrap();
    assert_eq!(low.degree(), 6);
    for (n, seed) in [(1, 0), (7, 1), (100, 2), (1000, 3)] {
        let sites = random_sites(&d, n, seed);
        let a = eval_rule(&d, &Poly, &low, &sites);
        for high in [
            QuadratureRule::new(10, 1).unwrap(),
            QuadratureRule::new(8, 2).unwrap(),
            QuadratureRule::new(16, 0).unwrap(),
        ] {
            let b = eval_rule(&d, &Poly, &high, &sites);
            assert!(
                rel(a.e.energy, b.e.energy) <= 1e-12,
                "n={n}: F(4,0) = {} vs F({},{}) = {}",
                a.e.energy,
                high.order(),
                high.subdivision(),
                b.e.energy
            );
            assert!(rel(a.e.mass, b.e.mass) <= 1e-12);
            let w = max_cell_disagreement(&a, &b);
            assert!(w <= 1e-12, "n={n}: per-cell disagreement {w:.3e}");
        }
        // ∫_{[-1,1]²} 1 + x²y + y⁴/2 = 4 + 0 + ½·(2/5)·2 = 4.4.
        assert!(
            rel(a.e.mass, 4.4) <= 1e-12,
            "n={n}: Σm = {} vs 4.4",
            a.e.mass
        );
        assert!(rel(a.masses.iter().sum::<f64>(), 4.4) <= 1e-12);
    }
}

/// (a) A polynomial of degree 7 is not integrated exactly by order 4: the comparison above can
/// fail.
#[test]
fn order_four_is_not_exact_beyond_degree_six() {
    struct Deg6;
    impl Density for Deg6 {
        fn value(&self, p: DVec2) -> f64 {
            // x⁶ + 1: times |x|² → degree 8 > 6.
            1.0 + p.x.powi(6)
        }
    }
    let d = Domain::sq1();
    let sites = random_sites(&d, 5, 4);
    let a = eval_rule(&d, &Deg6, &QuadratureRule::new(4, 0).unwrap(), &sites);
    let b = eval_rule(&d, &Deg6, &QuadratureRule::new(16, 0).unwrap(), &sites);
    assert!(rel(a.e.energy, b.e.energy) > 1e-9);
    // But order 5 (degree 8) is exact for it.
    let c = eval_rule(&d, &Deg6, &QuadratureRule::new(5, 0).unwrap(), &sites);
    assert!(rel(c.e.energy, b.e.energy) <= 1e-12);
}

/// (a) ρ ≡ 2 through quadrature gives exactly twice the uniform (exact-moment) results.
#[test]
fn constant_density_is_twice_uniform() {
    for (d, n) in [
        (Domain::sq1(), 300),
        (Domain::oct(), 50),
        (Domain::hex(), 1),
        (
            Domain::Periodic(gersho_core::PeriodicDomain::new(2.0, 0.7).unwrap()),
            200,
        ),
    ] {
        let sites = random_sites(&d, n, 12);
        let u = eval(&d, &Uniform, &sites);
        let t = eval(&d, &Two, &sites);
        assert!(
            rel(t.e.energy, 2.0 * u.e.energy) <= 1e-13,
            "n={n}: F(ρ≡2) = {} vs 2·F(ρ≡1) = {}",
            t.e.energy,
            2.0 * u.e.energy
        );
        assert!(rel(t.e.mass, 2.0 * u.e.mass) <= 1e-13);
        let mut doubled = u.clone();
        doubled.masses.iter_mut().for_each(|m| *m *= 2.0);
        doubled.energies.iter_mut().for_each(|m| *m *= 2.0);
        doubled.firsts.iter_mut().for_each(|m| *m *= 2.0);
        let w = max_cell_disagreement(&t, &doubled);
        assert!(w <= 1e-13, "per-cell disagreement {w:.3e}");
        for i in 0..2 * n {
            assert!((t.grad[i] - 2.0 * u.grad[i]).abs() <= 1e-12 * u.e.grad_norm * 2.0);
        }
        assert_eq!(t.neighbours, u.neighbours);
    }
}

/// THE TARGET: 444 random sites in `sq2` under ρ1; energy and mass with the default rule
/// within 1e-8 relative of a high-order reference.
#[test]
fn target_444_sites_sq2_rho1() {
    let d = Domain::sq2();
    // The reference: two high-order rules that agree far below the tolerance.
    let r16 = QuadratureRule::new(16, 1).unwrap();
    let r14 = QuadratureRule::new(14, 1).unwrap();
    let default = QuadratureRule::default();
    // ∫_{[-2,2]²} ρ1 = (∫e^{−20x²})² + 0.05(∫sin²πx)² = π/20·erf(√80)² + 0.2, erf(√80) = 1 in f64.
    let exact_mass = std::f64::consts::PI / 20.0 + 0.2;
    for seed in 0..3 {
        let sites = random_sites(&d, 444, 444 + seed);
        let hi = eval_rule(&d, &Rho1, &r16, &sites);
        let hi2 = eval_rule(&d, &Rho1, &r14, &sites);
        assert!(
            rel(hi2.e.energy, hi.e.energy) <= 1e-12,
            "reference not converged"
        );
        assert!(
            rel(hi.e.mass, exact_mass) <= 1e-12,
            "reference mass {}",
            hi.e.mass
        );
        let lo = eval_rule(&d, &Rho1, &default, &sites);
        let de = rel(lo.e.energy, hi.e.energy);
        let dm = rel(lo.e.mass, hi.e.mass);
        println!("seed {seed}: default rule energy rel err {de:.3e}, mass rel err {dm:.3e}");
        assert!(
            de <= 1e-8 && dm <= 1e-8,
            "seed {seed}: default rule vs (16,1): energy rel err {de:.3e}, mass rel err {dm:.3e}"
        );
    }
}

/// The same target for ρ2 at the size Lu uses (256 sites in `sq1`).
#[test]
fn target_256_sites_sq1_rho2() {
    let d = Domain::sq1();
    let r16 = QuadratureRule::new(16, 1).unwrap();
    // ∫_{[-1,1]²} e^{−10r²} = (√(π/10)·erf(√10))².
    let erf_sqrt10 = 0.999_992_255_783_569;
    let exact_mass = std::f64::consts::PI / 10.0 * erf_sqrt10 * erf_sqrt10;
    for seed in 0..2 {
        let sites = random_sites(&d, 256, 256 + seed);
        let hi = eval_rule(&d, &Rho2, &r16, &sites);
        assert!(
            rel(hi.e.mass, exact_mass) <= 1e-12,
            "reference mass {} vs {exact_mass}",
            hi.e.mass
        );
        let lo = eval(&d, &Rho2, &sites);
        let de = rel(lo.e.energy, hi.e.energy);
        let dm = rel(lo.e.mass, hi.e.mass);
        assert!(
            de <= 1e-8 && dm <= 1e-8,
            "seed {seed}: default rule vs (16,1): energy rel err {de:.3e}, mass rel err {dm:.3e}"
        );
    }
}

/// Rules the core must refuse.
#[test]
fn oversized_rules_are_refused() {
    assert!(QuadratureRule::new(0, 0).is_err());
    assert!(QuadratureRule::new(17, 0).is_err());
    assert!(QuadratureRule::new(10, 2).is_err());
    assert!(QuadratureRule::new(1, 5).is_err());
    let r = QuadratureRule::new(16, 1).unwrap();
    assert_eq!(r.points().len(), 1024);
    let s: f64 = r.points().iter().map(|p| p.w).sum();
    assert!((s - 1.0).abs() < 1e-13);
    assert_eq!(QuadratureRule::default().order(), 6);
}

/// Records the bounding box of the points a density is evaluated at (behind a mutex, since a
/// density is `Sync`).
struct Probe<D> {
    inner: D,
    lo: std::sync::Mutex<DVec2>,
    hi: std::sync::Mutex<DVec2>,
}

impl<D: Density> Probe<D> {
    fn new(inner: D) -> Self {
        Probe {
            inner,
            lo: std::sync::Mutex::new(DVec2::splat(f64::INFINITY)),
            hi: std::sync::Mutex::new(DVec2::splat(f64::NEG_INFINITY)),
        }
    }
}

impl<D: Density> Density for Probe<D> {
    fn value(&self, p: DVec2) -> f64 {
        let (mut lo, mut hi) = (self.lo.lock().unwrap(), self.hi.lock().unwrap());
        *lo = lo.min(p);
        *hi = hi.max(p);
        self.inner.value(p)
    }
    fn length_scale(&self) -> f64 {
        self.inner.length_scale()
    }
}

/// ρ = 1 + x: linear, so every rule integrates it exactly on each convex piece it is smooth on.
struct Ramp;

impl Density for Ramp {
    fn value(&self, p: DVec2) -> f64 {
        1.0 + p.x
    }
}

/// ρ = x: non-negative on Ω = [0, W) × [0, H), negative left of it.
struct X;

impl Density for X {
    fn value(&self, p: DVec2) -> f64 {
        p.x
    }
}

/// The density is only ever evaluated on Ω (the `Density` contract), in convex, non-convex
/// and periodic domains.
#[test]
fn density_is_evaluated_on_the_domain_only() {
    for (name, d, _) in gersho_tests::named_domains() {
        let n = if name.starts_with("hexpat") { 500 } else { 50 };
        let sites = random_sites(&d, n, 77);
        let probe = Probe::new(Rho2);
        eval(&d, &probe, &sites);
        let b = d.bounding_box();
        let (lo, hi) = (*probe.lo.lock().unwrap(), *probe.hi.lock().unwrap());
        let tol = 1e-12 * d.extent();
        assert!(
            lo.x >= b.min.x - tol
                && lo.y >= b.min.y - tol
                && hi.x <= b.max.x + tol
                && hi.y <= b.max.y + tol,
            "{name}: density evaluated on [{lo}, {hi}], outside the domain's box [{}, {}]",
            b.min,
            b.max
        );
    }
    // ρ = x is a valid density on the torus [0,1)².
    let torus = Domain::Periodic(gersho_core::PeriodicDomain::new(1.0, 1.0).unwrap());
    let sites = random_sites(&torus, 50, 3);
    let r = gersho_tests::try_eval_rule(&torus, &X, &QuadratureRule::default(), &sites);
    assert!(r.is_ok(), "ρ = x on the torus: {:?}", r.err());
}

/// On the torus a smooth periodic density integrates to ∫_Ω ρ.
#[test]
fn periodic_density_mass_on_the_torus() {
    struct Wave;
    impl Density for Wave {
        fn value(&self, p: DVec2) -> f64 {
            let tau = std::f64::consts::TAU;
            1.0 + 0.6 * (tau * p.x / 2.0).sin() * (tau * p.y / 0.7).cos()
        }
    }
    let torus = Domain::Periodic(gersho_core::PeriodicDomain::new(2.0, 0.7).unwrap());
    for n in [1, 3, 40, 1000] {
        let sites = random_sites(&torus, n, 5);
        let r = eval_rule(&torus, &Wave, &QuadratureRule::new(10, 1).unwrap(), &sites);
        assert!(rel(r.e.mass, 1.4) <= 1e-11, "n={n}: Σm = {}", r.e.mass);
    }
}

/// On the torus a non-periodic density is a function on Ω = [0,W)×[0,H) (discontinuous across
/// the seams): Σm must still be ∫_Ω ρ, e.g. ∫_{[0,1)²} (1 + x) = 1.5.
#[test]
fn non_periodic_density_on_the_torus_integrates_over_the_fundamental_domain() {
    let torus = Domain::Periodic(gersho_core::PeriodicDomain::new(1.0, 1.0).unwrap());
    let mut worst = 0.0f64;
    for n in [1, 10, 100, 1000] {
        let sites = random_sites(&torus, n, 8);
        let r = eval(&torus, &Ramp, &sites);
        worst = worst.max(rel(r.e.mass, 1.5));
    }
    assert!(
        worst <= 1e-12,
        "Σm vs ∫(1+x) = 1.5: worst rel err {worst:.3e}"
    );
}
