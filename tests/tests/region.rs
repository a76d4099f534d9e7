//! Region-restricted minimisation: the region's energy change is the whole energy's change,
//! only free sites move, periodic regions across the seam work, and a frame too thin is a
//! typed error.

use gersho_core::{
    evaluate, minimize_region, select_region, Density, Domain, Error, LbfgsConfig, Objective,
    QuadratureRule, RegionBuffers, RegionObjective, RegionRadii, Rho2, Uniform, Workspace,
};
use gersho_tests::{random_sites, Lcg};

/// Buffers for a whole evaluation of `n` sites.
struct Whole {
    f: Vec<f64>,
    u: Vec<u32>,
    grad: Vec<f64>,
}

impl Whole {
    fn new(n: usize) -> Self {
        Whole {
            f: vec![0.0; Workspace::f64_len(n)],
            u: vec![0; Workspace::u32_len(n)],
            grad: vec![0.0; 2 * n],
        }
    }

    fn energy<D: Density>(&mut self, domain: &Domain<'_>, density: &D, sites: &[f64]) -> f64 {
        let mut ws = Workspace::new(&mut self.f, &mut self.u);
        evaluate(
            domain,
            density,
            &QuadratureRule::default(),
            sites,
            &mut ws,
            &mut self.grad,
        )
        .expect("evaluation")
        .energy
    }
}

/// The site nearest to `p`.
fn nearest(sites: &[f64], p: (f64, f64)) -> usize {
    (0..sites.len() / 2)
        .min_by(|&a, &b| {
            let d = |i: usize| (sites[2 * i] - p.0).powi(2) + (sites[2 * i + 1] - p.1).powi(2);
            d(a).total_cmp(&d(b))
        })
        .unwrap()
}

/// Moving the free sites changes the region's energy by what it changes the whole energy by,
/// and the region's gradient is the whole gradient of the free sites.
fn check_energy_change<D: Density + Copy>(
    name: &str,
    domain: &Domain<'_>,
    density: D,
    n: usize,
    at: (f64, f64),
) {
    let sites = random_sites(domain, n, 21);
    let mut whole = Whole::new(n);
    let rule = QuadratureRule::default();
    let mut ws = Workspace::new(&mut whole.f, &mut whole.u);
    evaluate(domain, &density, &rule, &sites, &mut ws, &mut whole.grad).unwrap();
    let spacing = RegionRadii::spacing(domain.area(), n);
    let centre = nearest(&sites, at);
    let mut marks = vec![0u32; n];
    let mut index = vec![0u32; 2000];
    let counts = select_region(
        domain,
        &sites,
        &ws,
        centre,
        RegionRadii::ye(spacing),
        &mut marks,
        &mut index,
    )
    .unwrap();
    assert!(
        marks.iter().all(|&m| m == 0),
        "{name}: marks are zero again"
    );
    assert_eq!(index[0] as usize, centre);
    assert!(
        counts.free >= 25 && counts.evaluated > counts.free && counts.len > counts.evaluated,
        "{name}: {counts:?}"
    );
    let whole_grad: Vec<f64> = index[..counts.free]
        .iter()
        .flat_map(|&j| [whole.grad[2 * j as usize], whole.grad[2 * j as usize + 1]])
        .collect();

    let (mut rf, mut ru) = (
        vec![0.0; Workspace::f64_len(counts.len)],
        vec![0; Workspace::u32_len(counts.len)],
    );
    let mut scratch = vec![0.0; RegionObjective::<D>::scratch_len(counts.len)];
    let mut objective = RegionObjective::new(
        domain,
        density,
        rule.clone(),
        &sites,
        &index,
        counts,
        Workspace::new(&mut rf, &mut ru),
        &mut scratch,
    )
    .unwrap();
    let mut x = vec![0.0; 2 * counts.free];
    objective.free_sites(&mut x);
    let mut g = vec![0.0; x.len()];
    let before = objective.evaluate(&x, &mut g).unwrap();
    // The free and frame cells have the whole diagram's neighbours (the repair counts their
    // defects); the context only shapes them and has no cell of its own.
    let region_ws = objective.workspace();
    for k in 0..counts.len {
        let mut mine: Vec<u32> = region_ws
            .neighbours(k)
            .iter()
            .map(|&t| index[t as usize])
            .collect();
        mine.sort_unstable();
        if k < counts.evaluated {
            let mut whole_list = ws.neighbours(index[k] as usize).to_vec();
            whole_list.sort_unstable();
            assert_eq!(mine, whole_list, "{name}: neighbours of region site {k}");
        } else {
            assert!(
                mine.is_empty() && region_ws.masses()[k] == 0.0,
                "{name}: context {k}"
            );
        }
    }
    // Same gradient as the whole evaluation's, up to the rounding of a different cell order.
    let scale = whole_grad.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (a, b) in g.iter().zip(&whole_grad) {
        assert!((a - b).abs() <= 1e-9 * scale, "{name}: gradient {a} vs {b}");
    }
    // Move every free site by a tenth of a spacing.
    let mut lcg = Lcg::new(5);
    for v in x.iter_mut() {
        *v += 0.1 * spacing * (lcg.next_f64() - 0.5);
    }
    objective.project(&mut x);
    let after = objective.evaluate(&x, &mut g).unwrap();
    let mut moved = sites.clone();
    objective.write_back(&x, &index, &mut moved);
    let (f0, f1) = (
        whole.energy(domain, &density, &sites),
        whole.energy(domain, &density, &moved),
    );
    let (dr, dw) = (after - before, f1 - f0);
    assert!(
        dw.abs() > 1e-6 * f0 / n as f64,
        "{name}: the move changed the energy"
    );
    // Up to rounding (and, for ρ ≢ 1, the quadrature of cells triangulated from another first
    // vertex): far below the change itself.
    assert!(
        (dr - dw).abs() <= 1e-9 * dw.abs() + 1e-13 * f0,
        "{name}: region ΔF {dr:e}, whole ΔF {dw:e}"
    );
}

#[test]
fn region_energy_change_is_the_whole_energy_change() {
    check_energy_change("unit centre", &Domain::unit(), Uniform, 3000, (0.5, 0.5));
    check_energy_change("unit corner", &Domain::unit(), Uniform, 3000, (0.02, 0.03));
    check_energy_change("oct rho2 edge", &Domain::sq1(), Rho2, 3000, (0.0, 0.98));
    let torus = Domain::Periodic(gersho_core::PeriodicDomain::new(1.0, 1.0).unwrap());
    // Across both seams of the torus.
    check_energy_change("torus corner", &torus, Uniform, 3000, (0.005, 0.995));
    let hexpat = Domain::HexPattern(gersho_core::HexPattern::new(20, 20).unwrap());
    let b = hexpat.bounding_box();
    check_energy_change(
        "hexpat",
        &hexpat,
        Uniform,
        2000,
        (
            b.min.x + 0.3 * (b.max.x - b.min.x),
            b.min.y + 0.5 * (b.max.y - b.min.y),
        ),
    );
}

/// Minimising a region lowers the whole energy by the region's decrease, moves only free sites,
/// and gives the same bits twice.
#[test]
fn minimize_region_moves_only_free_sites_and_lowers_the_whole_energy() {
    // Ye's use: a local minimiser, with the sites near a centre perturbed by up to r_rd = 0.6r.
    let domain = Domain::unit();
    let n = 4000;
    let mut sites = random_sites(&domain, n, 8);
    let tol = gersho::Tolerances {
        eps: 1e-4,
        ..Default::default()
    };
    gersho::minimize_sites(
        &domain,
        gersho::DensityKind::Uniform,
        gersho::LocalMethod::Lbfgs,
        tol,
        &mut sites,
        &mut (),
    )
    .unwrap();
    let spacing = RegionRadii::spacing(1.0, n);
    let radii = RegionRadii::ye(spacing);
    let centre = nearest(&sites, (0.4, 0.6));
    let c = (sites[2 * centre], sites[2 * centre + 1]);
    let mut lcg = Lcg::new(17);
    for i in 0..n {
        let d2 = (sites[2 * i] - c.0).powi(2) + (sites[2 * i + 1] - c.1).powi(2);
        if d2 < (0.6 * radii.inner).powi(2) {
            sites[2 * i] += 0.3 * spacing * (2.0 * lcg.next_f64() - 1.0);
            sites[2 * i + 1] += 0.3 * spacing * (2.0 * lcg.next_f64() - 1.0);
        }
    }
    let mut whole = Whole::new(n);
    let f0 = whole.energy(&domain, &Uniform, &sites);
    let mut config = LbfgsConfig::new();
    config.tol_eps = 1e-6;
    let run = || {
        let mut moved = sites.clone();
        let mut w = Whole::new(n);
        let graph = Workspace::new(&mut w.f, &mut w.u);
        let mut graph = graph;
        evaluate(
            &domain,
            &Uniform,
            &QuadratureRule::default(),
            &sites,
            &mut graph,
            &mut w.grad,
        )
        .unwrap();
        let cap = 1000;
        let (mut marks, mut index) = (vec![0u32; n], vec![0u32; cap]);
        let (mut f, mut u) = (
            vec![0.0; Workspace::f64_len(cap)],
            vec![0; Workspace::u32_len(cap)],
        );
        let mut scratch = vec![0.0; RegionBuffers::f64_len(cap, config.memory)];
        let report = minimize_region(
            &domain,
            Uniform,
            &QuadratureRule::default(),
            &mut moved,
            &graph,
            centre,
            radii,
            &config,
            RegionBuffers {
                marks: &mut marks,
                index: &mut index,
                workspace_f64: &mut f,
                workspace_u32: &mut u,
                scratch: &mut scratch,
            },
            &mut (),
        )
        .unwrap();
        (moved, report, index)
    };
    let (moved, report, index) = run();
    assert_eq!(
        report.lbfgs.termination,
        gersho_core::Termination::EpsTolerance,
        "{report:?}"
    );
    assert!(report.lbfgs.eps <= 1e-6);
    let free: Vec<usize> = index[..report.counts.free]
        .iter()
        .map(|&j| j as usize)
        .collect();
    for i in 0..n {
        if !free.contains(&i) {
            assert_eq!(moved[2 * i].to_bits(), sites[2 * i].to_bits());
            assert_eq!(moved[2 * i + 1].to_bits(), sites[2 * i + 1].to_bits());
        }
    }
    let f1 = whole.energy(&domain, &Uniform, &moved);
    let (dr, dw) = (report.lbfgs.energy - report.energy_before, f1 - f0);
    assert!(dw < 0.0, "the whole energy fell: {dw:e}");
    assert!(
        (dr - dw).abs() <= 1e-9 * dw.abs(),
        "region ΔF {dr:e}, whole ΔF {dw:e}"
    );
    let (again, report2, _) = run();
    assert!(again
        .iter()
        .zip(&moved)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    assert_eq!(report2, report);
}

/// A free site carried past the frame is a typed error (and a trial step the line search backs
/// off from); bad radii and centres are typed errors too; a region larger than the index
/// buffer says so.
#[test]
fn region_errors_are_typed() {
    let domain = Domain::unit();
    let n = 1000;
    let sites = random_sites(&domain, n, 2);
    let mut w = Whole::new(n);
    let mut ws = Workspace::new(&mut w.f, &mut w.u);
    evaluate(
        &domain,
        &Uniform,
        &QuadratureRule::default(),
        &sites,
        &mut ws,
        &mut w.grad,
    )
    .unwrap();
    let spacing = RegionRadii::spacing(1.0, n);
    let (mut marks, mut index) = (vec![0u32; n], vec![0u32; 500]);
    let thin = RegionRadii {
        inner: 3.0 * spacing,
        outer: 3.0 * spacing,
        context: 6.0 * spacing,
    };
    let counts = select_region(&domain, &sites, &ws, 10, thin, &mut marks, &mut index).unwrap();
    assert!(counts.free > 1 && counts.free < counts.evaluated);
    let (mut rf, mut ru) = (
        vec![0.0; Workspace::f64_len(counts.len)],
        vec![0; Workspace::u32_len(counts.len)],
    );
    let mut scratch = vec![0.0; RegionObjective::<Uniform>::scratch_len(counts.len)];
    let mut objective = RegionObjective::new(
        &domain,
        Uniform,
        QuadratureRule::default(),
        &sites,
        &index,
        counts,
        Workspace::new(&mut rf, &mut ru),
        &mut scratch,
    )
    .unwrap();
    let mut x = vec![0.0; 2 * counts.free];
    objective.free_sites(&mut x);
    let mut g = vec![0.0; x.len()];
    objective.evaluate(&x, &mut g).unwrap();
    // The last free site, three spacings further out from the centre.
    let k = counts.free - 1;
    let (cx, cy) = (x[0], x[1]);
    let (dx, dy) = (x[2 * k] - cx, x[2 * k + 1] - cy);
    let d = (dx * dx + dy * dy).sqrt();
    x[2 * k] = cx + dx * (1.0 + 3.0 * spacing / d);
    x[2 * k + 1] = cy + dy * (1.0 + 3.0 * spacing / d);
    objective.project(&mut x);
    assert!(matches!(
        objective.evaluate(&x, &mut g),
        Err(Error::RegionFrameBreached { site }) if site == k
    ));

    let bad = RegionRadii {
        inner: 2.0,
        outer: 1.0,
        context: 3.0,
    };
    assert!(matches!(
        select_region(&domain, &sites, &ws, 10, bad, &mut marks, &mut index),
        Err(Error::InvalidParameter { .. })
    ));
    let nan = RegionRadii {
        inner: f64::NAN,
        ..thin
    };
    assert!(matches!(
        select_region(&domain, &sites, &ws, 10, nan, &mut marks, &mut index),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(
        select_region(&domain, &sites, &ws, n, thin, &mut marks, &mut index),
        Err(Error::InvalidParameter { .. })
    ));
    let mut small = vec![0u32; 10];
    assert!(matches!(
        select_region(&domain, &sites, &ws, 10, thin, &mut marks, &mut small),
        Err(Error::TooManySites { .. })
    ));
    assert!(
        marks.iter().all(|&m| m == 0),
        "marks are zero again after an error"
    );
}

/// Runs `minimize_region` on a fresh evaluation of `sites`, with room for every site.
fn minimize_whole_region(
    domain: &Domain<'_>,
    sites: &[f64],
    centre: usize,
    radii: RegionRadii,
) -> Result<gersho_core::RegionReport, Error> {
    let n = sites.len() / 2;
    let mut w = Whole::new(n);
    let mut graph = Workspace::new(&mut w.f, &mut w.u);
    evaluate(
        domain,
        &Uniform,
        &QuadratureRule::default(),
        sites,
        &mut graph,
        &mut w.grad,
    )
    .unwrap();
    let config = LbfgsConfig::new();
    let (mut marks, mut index) = (vec![0u32; n], vec![0u32; n]);
    let (mut f, mut u) = (
        vec![0.0; Workspace::f64_len(n)],
        vec![0; Workspace::u32_len(n)],
    );
    let mut scratch = vec![0.0; RegionBuffers::f64_len(n, config.memory)];
    let mut moved = sites.to_vec();
    minimize_region(
        domain,
        Uniform,
        &QuadratureRule::default(),
        &mut moved,
        &graph,
        centre,
        radii,
        &config,
        RegionBuffers {
            marks: &mut marks,
            index: &mut index,
            workspace_f64: &mut f,
            workspace_u32: &mut u,
            scratch: &mut scratch,
        },
        &mut (),
    )
}

/// A region that wraps around a torus (few sites, large radii) has sites whose image nearest
/// the centre is not the one their neighbours see: a typed error, not a wrong gradient (both
/// found by fuzzing; `fuzz/regressions/region/torus-*`).
#[test]
fn region_wrapping_around_a_torus_is_a_typed_error() {
    let torus = Domain::Periodic(gersho_core::PeriodicDomain::new(1.0, 1.0).unwrap());
    let sites = random_sites(&torus, 60, 1);
    // The centre free, every other site in the frame: frame cells reach the rectangle the
    // region is unwrapped into.
    let frame_only = RegionRadii {
        inner: 0.0,
        outer: 2.0,
        context: 2.0,
    };
    assert_eq!(
        minimize_whole_region(&torus, &sites, 0, frame_only).unwrap_err(),
        Error::RegionSpansPeriod
    );
    // Every site free: free cells reach it (the start breaches).
    let all_free = RegionRadii {
        inner: 2.0,
        outer: 2.0,
        context: 2.0,
    };
    assert!(matches!(
        minimize_whole_region(&torus, &sites, 0, all_free).unwrap_err(),
        Error::RegionFrameBreached { .. }
    ));
    // Two sites whose cells are strips around a 2 × 0.7 torus.
    let strips = Domain::Periodic(gersho_core::PeriodicDomain::new(2.0, 0.7).unwrap());
    let pair = [0.3, 0.1, 1.3, 0.1];
    assert!(matches!(
        minimize_whole_region(&strips, &pair, 1, all_free).unwrap_err(),
        Error::RegionFrameBreached { .. }
    ));
    // The same radii on a torus large enough for them minimise (Ye's regions, as repair uses
    // them, are far smaller than the period).
    let n = 500;
    let many = random_sites(&torus, n, 1);
    let report = minimize_whole_region(
        &torus,
        &many,
        0,
        RegionRadii::ye(RegionRadii::spacing(1.0, n)),
    )
    .expect("a region that does not wrap");
    assert!(report.lbfgs.energy <= report.energy_before);
}

/// Region sites keep their own coordinates (off the torus, no re-centring): two sites 2e-139
/// apart near the origin stayed distinct in the whole evaluation and must stay so in a region
/// centred far from them (found by fuzzing: `c + (s − c)` had merged them).
#[test]
fn region_keeps_sites_that_the_whole_evaluation_separates() {
    let hexpat = Domain::HexPattern(gersho_core::HexPattern::new(20, 20).unwrap());
    let sites = [1.4, 0.0, 1e-116, 6.1e-10, 2e-139, 0.0, 0.0, 0.0];
    let everything = RegionRadii {
        inner: 40.0,
        outer: 40.0,
        context: 40.0,
    };
    let report = minimize_whole_region(&hexpat, &sites, 0, everything).expect("no duplicates");
    assert_eq!(report.counts.free, 4);
}
