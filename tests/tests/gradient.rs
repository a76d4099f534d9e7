//! The gradient `2 m_i (x_i − c_i)` against central finite differences of the energy, and
//! Lu's ‖g‖/‖X‖ and the scale-free ε recomputed from the workspace.

use gersho_core::QuadratureRule;
use gersho_core::{DVec2, Density, Domain, PeriodicDomain, Rho1, Rho2, Uniform};
use gersho_tests::{eval, eval_rule, random_sites, rel, Eval};

/// A smooth density periodic on the `2 × 1.5` torus used below.
struct PeriodicWave;

impl Density for PeriodicWave {
    fn value(&self, p: DVec2) -> f64 {
        let tau = std::f64::consts::TAU;
        1.0 + 0.6 * (tau * p.x / 2.0).sin() * (tau * p.y / 1.5).cos()
    }
}

fn torus() -> Domain<'static> {
    Domain::Periodic(PeriodicDomain::new(2.0, 1.5).unwrap())
}

/// Largest finite-difference disagreement `‖g_fd − g‖₂ / ‖g‖₂`, and the component-wise
/// `max |g_fd − g| / ‖g‖_∞`.
fn fd_error<D: Density>(
    domain: &Domain<'_>,
    density: &D,
    rule: &QuadratureRule,
    fd_rule: &QuadratureRule,
    sites: &[f64],
) -> (f64, f64) {
    let n = sites.len() / 2;
    let g = eval_rule(domain, density, rule, sites).grad;
    let h = 1e-6 * (domain.area() / n as f64).sqrt();
    let period = domain.period();
    let energy = |k: usize, d: f64| {
        let mut s = sites.to_vec();
        s[k] += d;
        if let Some(p) = period {
            let w = if k & 1 == 0 { p.x } else { p.y };
            s[k] = s[k].rem_euclid(w);
        }
        assert!(
            domain.contains(DVec2::new(s[k & !1], s[k | 1])),
            "perturbed site leaves the domain"
        );
        eval_rule(domain, density, fd_rule, &s).e.energy
    };
    let mut diff2 = 0.0;
    let mut g2 = 0.0;
    let mut dmax = 0.0f64;
    let mut gmax = 0.0f64;
    for (k, &gk) in g.iter().enumerate() {
        let fd = (energy(k, h) - energy(k, -h)) / (2.0 * h);
        diff2 += (fd - gk) * (fd - gk);
        g2 += gk * gk;
        dmax = dmax.max((fd - gk).abs());
        gmax = gmax.max(gk.abs());
    }
    ((diff2 / g2).sqrt(), dmax / gmax)
}

fn check<D: Density>(
    name: &str,
    domain: &Domain<'_>,
    density: &D,
    rule: &QuadratureRule,
    n: usize,
    seeds: std::ops::Range<u64>,
) {
    for seed in seeds {
        let sites = random_sites(domain, n, seed);
        let (e2, einf) = fd_error(domain, density, rule, rule, &sites);
        assert!(
            e2 <= 1e-5 && einf <= 1e-5,
            "{name}, n={n}, seed {seed}, rule ({}, {}): gradient vs central differences: \
             ‖Δ‖/‖g‖ = {e2:.3e}, max|Δ|/max|g| = {einf:.3e}",
            rule.order(),
            rule.subdivision()
        );
    }
}

/// A fine rule, for densities without a length scale.
fn fine() -> QuadratureRule {
    QuadratureRule::new(10, 1).unwrap()
}

/// ∂F/∂x_i = 2m_i(x_i − c_i) against central differences of F, 30 sites in `sq1`, with the
/// default rule: the gradient must be the derivative of the energy as computed (L-BFGS line
/// searches use both), to 1e-5.
#[test]
fn gradient_matches_finite_differences_sq1() {
    let d = Domain::sq1();
    let default = QuadratureRule::default();
    check("sq1 uniform", &d, &Uniform, &default, 30, 0..3);
    check("sq1 rho1", &d, &Rho1, &default, 30, 0..3);
    check("sq1 rho2", &d, &Rho2, &default, 30, 0..3);
    check("sq1 rho2", &d, &Rho2, &default, 100, 0..1);
}

/// The same on the torus, for ρ ≡ 1 and a smooth periodic density.
#[test]
fn gradient_matches_finite_differences_periodic() {
    let d = torus();
    let default = QuadratureRule::default();
    check("torus uniform", &d, &Uniform, &default, 30, 0..3);
    check("torus periodic wave", &d, &PeriodicWave, &default, 30, 0..3);
    check("torus periodic wave", &d, &PeriodicWave, &fine(), 30, 0..1);
}

/// Lu's densities are not periodic; on the torus the core must still integrate one density
/// over Ω = [0,W)×[0,H) (see also `quadrature.rs`).
#[test]
fn gradient_matches_finite_differences_periodic_lu_densities() {
    let d = torus();
    let default = QuadratureRule::default();
    check("torus rho1", &d, &Rho1, &default, 30, 0..2);
    check("torus rho2", &d, &Rho2, &default, 30, 0..2);
}

fn check_figures(domain: &Domain<'_>, r: &Eval, sites: &[f64]) {
    let n = sites.len() / 2;
    let mut residual = 0.0;
    let mut mass = 0.0;
    let mut g2 = 0.0;
    let mut x2 = 0.0;
    let mut energy = 0.0;
    for i in 0..n {
        let m = r.masses[i];
        let f = r.firsts[i];
        // ∂F/∂x_i = 2 m_i (x_i − c_i) = −2·first_i, with c_i = x_i + first_i/m_i.
        let c = DVec2::new(sites[2 * i], sites[2 * i + 1]) + f / m;
        let g = 2.0 * m * (DVec2::new(sites[2 * i], sites[2 * i + 1]) - c);
        assert!(
            (g.x - r.grad[2 * i]).abs() <= 1e-12 * g.length().max(1e-300)
                && (g.y - r.grad[2 * i + 1]).abs() <= 1e-12 * g.length().max(1e-300),
            "site {i}: grad ({}, {}) vs 2m(x − c) = {g:?}",
            r.grad[2 * i],
            r.grad[2 * i + 1]
        );
        residual += m * (f / m).length_squared();
        mass += m;
        energy += r.energies[i];
        g2 += r.grad[2 * i].powi(2) + r.grad[2 * i + 1].powi(2);
        x2 += sites[2 * i].powi(2) + sites[2 * i + 1].powi(2);
    }
    let area = domain.area();
    let eps = (residual / mass).sqrt() / (area / n as f64).sqrt();
    assert!(rel(r.e.energy, energy) <= 1e-14, "energy");
    assert!(rel(r.e.mass, mass) <= 1e-14, "mass");
    assert_eq!(r.e.area, area);
    assert_eq!(r.e.n, n);
    assert!(rel(r.e.eps, eps) <= 1e-12, "eps {} vs {eps}", r.e.eps);
    assert!(rel(r.e.grad_norm, g2.sqrt()) <= 1e-14, "grad_norm");
    let grad_rel = g2.sqrt() / x2.sqrt();
    assert!(
        rel(r.e.grad_rel, grad_rel) <= 1e-14,
        "grad_rel {} vs ‖g‖/‖X‖ = {grad_rel}",
        r.e.grad_rel
    );
    assert_eq!(
        r.e.boundary_sites,
        r.boundary.iter().filter(|&&b| b).count()
    );
    let irregular = (0..n)
        .filter(|&i| !r.boundary[i] && r.neighbours[i].len() != 6)
        .count();
    assert_eq!(r.e.interior_irregular, irregular);
}

/// ε, ‖g‖, ‖g‖/‖X‖, Σm, F and the topology counts recomputed from the per-site data.
#[test]
fn evaluation_figures_match_workspace_data() {
    for (domain, n) in [
        (Domain::sq1(), 30),
        (Domain::unit(), 1000),
        (Domain::oct(), 500),
        (torus(), 200),
    ] {
        let sites = random_sites(&domain, n, 3);
        check_figures(&domain, &eval(&domain, &Uniform, &sites), &sites);
        check_figures(&domain, &eval(&domain, &Rho1, &sites), &sites);
        check_figures(&domain, &eval(&domain, &Rho2, &sites), &sites);
    }
}

/// ε at a CVT is 0, and at the four-square configuration the gradient vanishes.
#[test]
fn residuals_vanish_at_a_cvt() {
    let sites = [0.25, 0.25, 0.75, 0.25, 0.25, 0.75, 0.75, 0.75];
    let r = eval(&Domain::unit(), &Uniform, &sites);
    assert!(r.e.eps < 1e-15 && r.e.grad_norm < 1e-15, "{:?}", r.e);
    // A Lloyd step from random sites lowers F (F is a descent function of Lloyd's map).
    let d = Domain::sq1();
    let mut s = random_sites(&d, 100, 8);
    let before = eval(&d, &Rho2, &s);
    for i in 0..100 {
        let f = before.firsts[i] / before.masses[i];
        s[2 * i] += f.x;
        s[2 * i + 1] += f.y;
    }
    let after = eval(&d, &Rho2, &s);
    assert!(after.e.energy < before.e.energy);
    assert!(after.e.eps < before.e.eps);
}
