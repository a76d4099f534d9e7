//! The lowest curvature by Lanczos ([`gersho_core::lanczos`]): against a dense eigensolver,
//! on a centroidal saddle (the square lattice) and on known minima, bitwise repeatable, and
//! every error typed.

use gersho_core::{
    lowest_curvature, lowest_curvature_direction, minimize_second_order, CvtHessianObjective,
    CvtObjective, Density, Domain, Error, Hessian, HessianObjective, HexPattern, LanczosConfig,
    LanczosMemory, LbfgsMemory, LowestCurvature, PeriodicDomain, QuadratureRule, Rho2,
    SecondOrderBuffers, SecondOrderConfig, SecondOrderReport, Uniform, Workspace,
};
use gersho_tests::{hexpat_centres, random_sites};

const SQRT3: f64 = 1.732_050_807_568_877_2;

/// Buffers of a Hessian objective over `n` sites.
struct Buffers {
    f: Vec<f64>,
    u: Vec<u32>,
    scratch: Vec<f64>,
    hf: Vec<f64>,
    hu: Vec<u32>,
}

impl Buffers {
    fn new(n: usize) -> Self {
        Buffers {
            f: vec![0.0; Workspace::f64_len(n)],
            u: vec![0; Workspace::u32_len(n)],
            scratch: vec![0.0; 2 * n],
            hf: vec![0.0; Hessian::f64_len(n)],
            hu: vec![0; Hessian::u32_len(n)],
        }
    }

    fn objective<'b, 'd, D: Density>(
        &'b mut self,
        domain: Domain<'d>,
        density: D,
        n: usize,
    ) -> CvtHessianObjective<'b, 'd, D> {
        let ws = Workspace::new(&mut self.f, &mut self.u);
        let inner = CvtObjective::new(
            domain,
            density,
            QuadratureRule::default(),
            ws,
            &mut self.scratch,
            n,
        )
        .expect("sized");
        CvtHessianObjective::new(inner, Hessian::new(&mut self.hf, &mut self.hu)).expect("sized")
    }
}

fn curvature<D: Density>(
    domain: Domain<'_>,
    density: D,
    sites: &[f64],
    steps: usize,
) -> Result<LowestCurvature, Error> {
    let n = sites.len() / 2;
    let mut b = Buffers::new(n);
    let mut objective = b.objective(domain, density, n);
    let mut config = LanczosConfig::new();
    config.max_steps = steps;
    let mut buf = vec![0.0; LanczosMemory::f64_len(2 * n, steps)];
    let mut memory = LanczosMemory::new(&mut buf, 2 * n, steps).expect("sized");
    let mut grad = vec![0.0; 2 * n];
    lowest_curvature(&mut objective, sites, &mut grad, &config, &mut memory)
}

/// The smallest eigenvalue of `D^{-1/2} H D^{-1/2}` (`D = diag(2 m_i)`), from the assembled
/// Hessian applied to unit vectors and a cyclic Jacobi eigensolver.
fn dense_lowest<D: Density>(domain: Domain<'_>, density: D, sites: &[f64]) -> f64 {
    let n = sites.len() / 2;
    let dim = 2 * n;
    let mut b = Buffers::new(n);
    let mut objective = b.objective(domain, density, n);
    let mut grad = vec![0.0; dim];
    objective.evaluate_hessian(sites, &mut grad).unwrap();
    let scale: Vec<f64> = (0..dim)
        .map(|k| 1.0 / (2.0 * objective.workspace().masses()[k / 2]).sqrt())
        .collect();
    let mut a = vec![0.0; dim * dim];
    let (mut e, mut col) = (vec![0.0; dim], vec![0.0; dim]);
    for j in 0..dim {
        e.fill(0.0);
        e[j] = 1.0;
        objective.hessian_product(&e, &mut col);
        for i in 0..dim {
            a[i * dim + j] = scale[i] * col[i] * scale[j];
        }
    }
    jacobi_eigenvalues(&mut a, dim)
        .into_iter()
        .fold(f64::INFINITY, f64::min)
}

/// Eigenvalues of the symmetric `n × n` matrix `a` (destroyed), by cyclic Jacobi rotations.
fn jacobi_eigenvalues(a: &mut [f64], n: usize) -> Vec<f64> {
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * n + j] * a[i * n + j])
            .sum();
        if off < 1e-30 {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p * n + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[k * n + p], a[k * n + q]);
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p * n + k], a[q * n + k]);
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
            }
        }
    }
    (0..n).map(|i| a[i * n + i]).collect()
}

/// On a few dozen sites Lanczos settles on the lowest eigenvalue of the dense solver, to
/// rounding, in a convex domain, a non-convex one and on the torus, with and without a density.
#[test]
fn lanczos_matches_a_dense_eigensolver() {
    let oct = Domain::oct();
    let hexpat = Domain::HexPattern(HexPattern::new(3, 3).unwrap());
    let torus = Domain::Periodic(PeriodicDomain::new(2.0, 1.5).unwrap());
    for (name, domain, n) in [
        ("oct", oct, 24),
        ("hexpat:3x3", hexpat, 20),
        ("torus", torus, 22),
    ] {
        for seed in [1, 2] {
            let sites = random_sites(&domain, n, seed);
            let exact = dense_lowest(domain, Uniform, &sites);
            let c = curvature(domain, Uniform, &sites, 300).unwrap();
            assert!(c.converged, "{name} seed {seed}: {c:?}");
            assert!(c.steps <= 2 * n + 1, "{name} seed {seed}: {c:?}");
            assert!(
                (c.value - exact).abs() < 1e-9,
                "{name} seed {seed}: {c:?} against {exact}"
            );
        }
    }
    let sq1 = Domain::sq1();
    let sites = random_sites(&sq1, 24, 3);
    let exact = dense_lowest(sq1, Rho2, &sites);
    let c = curvature(sq1, Rho2, &sites, 300).unwrap();
    assert!(
        (c.value - exact).abs() < 1e-9,
        "rho2: {c:?} against {exact}"
    );
}

/// The square lattice in `unit` is centroidal (ε at rounding level) but a saddle: shearing
/// alternate rows lowers the energy. Its ε alone would call it converged.
#[test]
fn the_square_lattice_is_a_centroidal_saddle() {
    let k = 10;
    let sites: Vec<f64> = (0..k * k)
        .flat_map(|i| {
            [
                ((i / k) as f64 + 0.5) / k as f64,
                ((i % k) as f64 + 0.5) / k as f64,
            ]
        })
        .collect();
    let unit = Domain::unit();
    let e = gersho_tests::eval(&unit, &Uniform, &sites).e;
    assert!(e.eps < 1e-12, "{e:?}");
    let c = curvature(unit, Uniform, &sites, 300).unwrap();
    assert!(c.converged && c.value < -0.25, "{c:?}");
}

/// Known minima: the hexagon centres of `hexpat` (its global minimum) have only positive
/// curvature; the perfect lattice on the torus has exactly zero, the two translations.
#[test]
fn known_minima_have_no_negative_curvature() {
    let hexpat = Domain::HexPattern(HexPattern::new(8, 8).unwrap());
    let sites: Vec<f64> = hexpat_centres(8, 8)
        .iter()
        .flat_map(|c| [c.x, c.y])
        .collect();
    let c = curvature(hexpat, Uniform, &sites, 300).unwrap();
    assert!(c.converged && c.value > 1e-3, "{c:?}");

    let (m, r) = (8, 8);
    let torus = Domain::Periodic(PeriodicDomain::new(m as f64 * SQRT3, 1.5 * r as f64).unwrap());
    let sites: Vec<f64> = (0..m * r)
        .flat_map(|k| {
            let (i, j) = (k % m, k / m);
            let shift = if j % 2 == 1 { 0.5 * SQRT3 } else { 0.0 };
            [i as f64 * SQRT3 + shift + 0.3, j as f64 * 1.5 + 0.2]
        })
        .collect();
    let c = curvature(torus, Uniform, &sites, 300).unwrap();
    assert!(c.converged && c.value.abs() < 1e-9, "{c:?}");
}

/// The same sites give the same bits; every bad setting or buffer is a typed error.
#[test]
fn curvature_is_repeatable_and_its_errors_are_typed() {
    let unit = Domain::unit();
    let sites = random_sites(&unit, 200, 4);
    let a = curvature(unit, Uniform, &sites, 120).unwrap();
    let b = curvature(unit, Uniform, &sites, 120).unwrap();
    assert_eq!(a.value.to_bits(), b.value.to_bits());
    assert_eq!(a.steps, b.steps);
    // Random sites are far from a minimum.
    assert!(a.value < 0.0, "{a:?}");

    let n = sites.len() / 2;
    let mut bufs = Buffers::new(n);
    let mut objective = bufs.objective(unit, Uniform, n);
    let mut grad = vec![0.0; 2 * n];
    let mut buf = vec![0.0; LanczosMemory::f64_len(2 * n, 50)];
    assert!(matches!(
        LanczosMemory::new(&mut buf[1..], 2 * n, 50),
        Err(Error::BufferTooSmall { .. })
    ));
    let mut memory = LanczosMemory::new(&mut buf, 2 * n, 50).unwrap();
    let mut config = LanczosConfig::new();
    let mut run = |config: &LanczosConfig, x: &[f64], grad: &mut [f64]| {
        lowest_curvature(&mut objective, x, grad, config, &mut memory)
    };
    // More steps than the memory holds (the default 300 > 50), and none.
    assert_eq!(
        run(&config, &sites, &mut grad),
        Err(Error::InvalidParameter { name: "max_steps" })
    );
    config.max_steps = 0;
    assert_eq!(
        run(&config, &sites, &mut grad),
        Err(Error::InvalidParameter { name: "max_steps" })
    );
    config.max_steps = 50;
    for tol in [f64::NAN, -1.0, f64::INFINITY] {
        config.tol = tol;
        assert_eq!(
            run(&config, &sites, &mut grad),
            Err(Error::InvalidParameter { name: "tol" })
        );
    }
    config.tol = 1e-6;
    assert!(matches!(
        run(&config, &sites[2..], &mut grad),
        Err(Error::BufferTooSmall { .. })
    ));
    assert!(matches!(
        run(&config, &sites, &mut grad[1..]),
        Err(Error::BufferTooSmall { .. })
    ));
    let mut bad = sites.clone();
    bad[7] = f64::NAN;
    assert!(matches!(
        run(&config, &bad, &mut grad),
        Err(Error::NonFiniteSite { .. })
    ));
    bad[7] = 3.0;
    assert!(matches!(
        run(&config, &bad, &mut grad),
        Err(Error::SiteOutsideDomain { .. })
    ));
    // The objective still works afterwards.
    let c = run(&config, &sites, &mut grad).unwrap();
    assert!(c.value < 0.0 && c.steps <= 50, "{c:?}");
}

/// The square lattice of `k × k` sites in `unit`, column by column.
fn square_lattice(k: usize) -> Vec<f64> {
    (0..k * k)
        .flat_map(|i| {
            [
                ((i / k) as f64 + 0.5) / k as f64,
                ((i % k) as f64 + 0.5) / k as f64,
            ]
        })
        .collect()
}

/// The direction of the lowest curvature is a unit vector in the masses' norm whose Rayleigh
/// quotient is the value.
#[test]
fn the_direction_has_the_lowest_curvature() {
    let unit = Domain::unit();
    for sites in [square_lattice(8), random_sites(&unit, 150, 9)] {
        let n = sites.len() / 2;
        let mut b = Buffers::new(n);
        let mut objective = b.objective(unit, Uniform, n);
        let config = LanczosConfig::new();
        let mut buf = vec![0.0; LanczosMemory::f64_len(2 * n, config.max_steps)];
        let mut memory = LanczosMemory::new(&mut buf, 2 * n, config.max_steps).unwrap();
        let (mut grad, mut v) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
        let c = lowest_curvature_direction(
            &mut objective,
            &sites,
            &mut grad,
            &config,
            &mut memory,
            &mut v,
            f64::INFINITY,
        )
        .unwrap();
        // Not below the bound asked for: no second pass, no direction.
        let mut none = vec![1.0; 2 * n];
        let same = lowest_curvature_direction(
            &mut objective,
            &sites,
            &mut grad,
            &config,
            &mut memory,
            &mut none,
            c.value,
        )
        .unwrap();
        assert_eq!(same, c);
        assert!(none.iter().all(|&x| x == 0.0));
        let plain = lowest_curvature(&mut objective, &sites, &mut grad, &config, &mut memory);
        assert_eq!(plain.unwrap().value.to_bits(), c.value.to_bits());
        let masses = objective.workspace().masses().to_vec();
        let norm: f64 = (0..2 * n).map(|k| 2.0 * masses[k / 2] * v[k] * v[k]).sum();
        let mut hv = vec![0.0; 2 * n];
        objective.hessian_product(&v, &mut hv);
        let quotient: f64 = v.iter().zip(&hv).map(|(a, b)| a * b).sum::<f64>() / norm;
        assert!((norm - 1.0).abs() < 1e-6, "norm {norm}");
        assert!(
            (quotient - c.value).abs() < 1e-6 * c.value.abs().max(1.0),
            "{quotient} against {c:?}"
        );
        assert!(matches!(
            lowest_curvature_direction(
                &mut objective,
                &sites,
                &mut grad,
                &config,
                &mut memory,
                &mut v[1..],
                f64::INFINITY
            ),
            Err(Error::BufferTooSmall { .. })
        ));
    }
}

fn second_order(
    domain: Domain<'_>,
    sites: &mut [f64],
    config: &SecondOrderConfig,
) -> Result<SecondOrderReport, Error> {
    let n = sites.len() / 2;
    let dim = 2 * n;
    let mut b = Buffers::new(n);
    let mut objective = b.objective(domain, Uniform, n);
    let mut lb = vec![0.0; LbfgsMemory::f64_len(dim, 7)];
    let mut kb = vec![0.0; LanczosMemory::f64_len(dim, config.lanczos.max_steps)];
    let (mut d, mut t, mut g) = (vec![0.0; dim], vec![0.0; dim], vec![0.0; dim]);
    let buffers = SecondOrderBuffers {
        lbfgs: LbfgsMemory::new(&mut lb, dim, 7).unwrap(),
        lanczos: LanczosMemory::new(&mut kb, dim, config.lanczos.max_steps).unwrap(),
        direction: &mut d,
        trial: &mut t,
        grad: &mut g,
    };
    let r = minimize_second_order(&mut objective, sites, config, buffers, &mut ());
    objective.canonical(sites);
    r
}

/// From the square lattice, a centroidal saddle where L-BFGS stops at once, the escapes reach
/// a minimum of lower energy (no negative curvature left, ε within the tolerance), with the
/// same bits every run; from a minimum (hexagon centres) nothing moves.
#[test]
fn second_order_minimisation_leaves_saddles() {
    let unit = Domain::unit();
    let k = 8;
    let start = square_lattice(k);
    let saddle_energy = gersho_tests::eval(&unit, &Uniform, &start).e.energy;
    let mut config = SecondOrderConfig::new(0.25 / k as f64);
    config.lbfgs.tol_eps = 1e-6;
    let mut x = start.clone();
    let r = second_order(unit, &mut x, &config).unwrap();
    assert!(r.escapes >= 1 && !r.escape_failed, "{r:?}");
    assert!(r.curvature.value >= -config.threshold, "{r:?}");
    assert!(
        r.report.energy < saddle_energy * (1.0 - 1e-3),
        "{r:?} against {saddle_energy}"
    );
    let fresh = gersho_tests::eval(&unit, &Uniform, &x).e;
    assert!(fresh.eps <= 1e-6, "{fresh:?}");
    assert_eq!(fresh.energy.to_bits(), r.report.energy.to_bits());
    let mut y = start.clone();
    let again = second_order(unit, &mut y, &config).unwrap();
    assert_eq!(again, r);
    assert!(x.iter().zip(&y).all(|(a, b)| a.to_bits() == b.to_bits()));

    let hexpat = Domain::HexPattern(HexPattern::new(6, 6).unwrap());
    let centres: Vec<f64> = hexpat_centres(6, 6)
        .iter()
        .flat_map(|c| [c.x, c.y])
        .collect();
    let mut x = centres.clone();
    let r = second_order(hexpat, &mut x, &SecondOrderConfig::new(0.25)).unwrap();
    assert_eq!(r.escapes, 0, "{r:?}");
    assert!(r.curvature.value > 0.0, "{r:?}");
    assert!(x.iter().zip(&centres).all(|(a, b)| (a - b).abs() < 1e-9));
}

/// Bad settings and buffers are typed errors.
#[test]
fn second_order_errors_are_typed() {
    let unit = Domain::unit();
    let mut x = square_lattice(4);
    for (threshold, step, name) in [
        (f64::NAN, 0.1, "threshold"),
        (-1.0, 0.1, "threshold"),
        (1e-6, 0.0, "max_step"),
        (1e-6, f64::INFINITY, "max_step"),
    ] {
        let mut config = SecondOrderConfig::new(step);
        config.threshold = threshold;
        assert_eq!(
            second_order(unit, &mut x, &config),
            Err(Error::InvalidParameter { name })
        );
    }
    let n = x.len() / 2;
    let mut b = Buffers::new(n);
    let mut objective = b.objective(unit, Uniform, n);
    let config = SecondOrderConfig::new(0.05);
    let mut lb = vec![0.0; LbfgsMemory::f64_len(2 * n, 7)];
    let mut kb = vec![0.0; LanczosMemory::f64_len(2 * n, config.lanczos.max_steps)];
    let (mut d, mut t, mut g) = (vec![0.0; 2 * n], vec![0.0; 2 * n - 1], vec![0.0; 2 * n]);
    let buffers = SecondOrderBuffers {
        lbfgs: LbfgsMemory::new(&mut lb, 2 * n, 7).unwrap(),
        lanczos: LanczosMemory::new(&mut kb, 2 * n, config.lanczos.max_steps).unwrap(),
        direction: &mut d,
        trial: &mut t,
        grad: &mut g,
    };
    assert!(matches!(
        minimize_second_order(&mut objective, &mut x, &config, buffers, &mut ()),
        Err(Error::BufferTooSmall { .. })
    ));
}

/// A quadratic `½ xᵀ diag(d) x` with the identity preconditioner: Lanczos on a diagonal.
struct Diagonal(Vec<f64>);

impl gersho_core::Objective for Diagonal {
    fn dim(&self) -> usize {
        self.0.len()
    }
    fn project(&self, _x: &mut [f64]) {}
    fn evaluate(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        for ((g, d), x) in grad.iter_mut().zip(&self.0).zip(x) {
            *g = d * x;
        }
        Ok(0.5 * x.iter().zip(&self.0).map(|(x, d)| d * x * x).sum::<f64>())
    }
    fn last(&self) -> gersho_core::Evaluation {
        gersho_core::Evaluation::default()
    }
}

impl HessianObjective for Diagonal {
    fn evaluate_hessian(&mut self, x: &[f64], grad: &mut [f64]) -> Result<f64, Error> {
        gersho_core::Objective::evaluate(self, x, grad)
    }
    fn hessian_product(&self, v: &[f64], out: &mut [f64]) {
        for ((o, d), v) in out.iter_mut().zip(&self.0).zip(v) {
            *o = d * v;
        }
    }
}

fn diagonal_curvature(d: Vec<f64>) -> Result<LowestCurvature, Error> {
    let dim = d.len();
    let mut objective = Diagonal(d);
    let config = LanczosConfig::new();
    let mut buf = vec![0.0; LanczosMemory::f64_len(dim, config.max_steps)];
    let mut memory = LanczosMemory::new(&mut buf, dim, config.max_steps).unwrap();
    let (x, mut grad) = (vec![0.0; dim], vec![0.0; dim]);
    lowest_curvature(&mut objective, &x, &mut grad, &config, &mut memory)
}

/// Curvatures beyond f64: an overflow after the first step ends the run unconverged with the
/// bound found so far; an overflow at the first is [`Error::CurvatureOverflow`]. A diagonal
/// of distinct values is found exactly (the Krylov space is exhausted).
#[test]
fn curvature_overflow_is_reported() {
    let c = diagonal_curvature(vec![3.0, -2.0, 0.5, 7.0]).unwrap();
    assert!(c.converged && (c.value + 2.0).abs() < 1e-12, "{c:?}");
    // The first Rayleigh quotient is finite, the next vector's norm is not.
    let c = diagonal_curvature(vec![1e200, -1e200, 1.0, 2.0]).unwrap();
    assert!(!c.converged && c.value.is_finite(), "{c:?}");
    assert_eq!(
        diagonal_curvature(vec![f64::INFINITY, 1.0]),
        Err(Error::CurvatureOverflow)
    );
    assert_eq!(diagonal_curvature(vec![]), Err(Error::NoSites));
}
