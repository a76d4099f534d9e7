//! The library API ([`gersho::Problem`]): the same bits as the command line, typed errors.

use std::ops::ControlFlow;

use gersho::core::Event;
use gersho::{DensityKind, GlobalMethod, GlobalSettings, Method, Problem, SolveError};

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn a_solve_gives_the_bits_of_gersho_run() {
    let dir = std::env::temp_dir().join(format!("gersho-api-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_gersho"))
        .args([
            "run", "--domain", "oct", "--n", "40", "--method", "mcm", "--k", "6", "--seed", "3",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cli = gersho::sites_io::read_sites(&dir.join("sites.csv")).unwrap();
    let problem = Problem::new("oct", DensityKind::Uniform)
        .unwrap()
        .with_random_sites(40, 3)
        .unwrap();
    let s = problem
        .solve(&Method::mcm(DensityKind::Uniform, 6, 3), &mut ())
        .unwrap();
    assert_eq!(bits(&s.sites), bits(&cli));
    assert_eq!(s.stats.updates, Some(6));
    assert_eq!(s.stats.trace.len(), 6);
    assert_eq!(s.energy.to_bits(), s.evaluation.energy.to_bits());
    assert!(s.energy <= s.stats.start_energy.unwrap());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn every_method_runs_from_the_same_problem_and_the_problem_is_unchanged() {
    let problem = Problem::new("sq1", DensityKind::Rho2)
        .unwrap()
        .with_density_sites(30, 5)
        .unwrap();
    let start = problem.sites().to_vec();
    let start_energy = problem.evaluate().unwrap().energy;
    let tolerances = gersho::Tolerances {
        eps: 1e-5,
        ..Default::default()
    };
    let mut descent = GlobalSettings::lu(GlobalMethod::Descent, DensityKind::Rho2, 1);
    descent.config.updates = 3;
    let mut multistart = descent.clone();
    multistart.method = GlobalMethod::Multistart;
    for method in [
        Method::lbfgs(1e-5),
        Method::Local(gersho::LocalMethod::Lloyd, tolerances),
        Method::Local(gersho::LocalMethod::Hybrid, tolerances),
        Method::Multilevel {
            tolerances,
            seed: 2,
        },
        Method::Global(Box::new(descent)),
        Method::Global(Box::new(multistart)),
    ] {
        let s = problem.solve(&method, &mut ()).unwrap();
        assert_eq!(s.sites.len(), 60, "{method:?}");
        assert!(s.evaluation.eps <= 1e-5, "{method:?}: {}", s.evaluation.eps);
        if !matches!(method, Method::Multilevel { .. }) {
            assert!(s.energy < start_energy, "{method:?}");
        }
        assert!(!s.stats.interrupted);
        assert_eq!(bits(problem.sites()), bits(&start));
    }
}

#[test]
fn an_observer_stops_a_global_run_which_still_returns_its_best() {
    let problem = Problem::new("sq1", DensityKind::Uniform)
        .unwrap()
        .with_random_sites(30, 2)
        .unwrap();
    let mut stop = |e: &Event| match e {
        Event::Update { update: 2, .. } => ControlFlow::Break(()),
        _ => ControlFlow::Continue(()),
    };
    let s = problem
        .solve(&Method::mcm(DensityKind::Uniform, 50, 2), &mut stop)
        .unwrap();
    assert!(s.stats.interrupted);
    assert_eq!(s.stats.updates, Some(2));
    assert!(s.evaluation.grad_rel <= 1e-12, "the best is still polished");
}

#[test]
fn bad_problems_are_typed_errors_with_messages() {
    let e = Problem::new("moon", DensityKind::Uniform).unwrap_err();
    assert!(matches!(e, SolveError::Spec(_)));
    assert!(e.to_string().contains("unknown domain"), "{e}");
    let unit = Problem::new("unit", DensityKind::Uniform).unwrap();
    assert_eq!(
        unit.solve(&Method::lbfgs(1e-6), &mut ()).unwrap_err(),
        SolveError::NoSites
    );
    assert_eq!(
        unit.clone().with_random_sites(0, 1).unwrap_err(),
        SolveError::NoSites
    );
    let e = unit.with_sites(vec![0.5, 0.5, 1.5, 0.5]).unwrap_err();
    assert!(matches!(e, SolveError::Core(_)));
    assert!(e.to_string().contains("outside the domain"), "{e}");
    let source = std::error::Error::source(&e).expect("the core's error is the source");
    assert_eq!(source.to_string(), e.to_string());
}
