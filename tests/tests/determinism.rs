//! The same input gives the same bits: twice in one workspace, in a fresh workspace, in a
//! larger workspace, and through `evaluate_with`.

use gersho_core::{
    evaluate, evaluate_with, Density, Domain, QuadratureRule, Rho1, Rho2, Uniform, Workspace,
};
use gersho_tests::{named_domains, random_sites};

/// Everything an evaluation writes, as bits.
fn fingerprint<D: Density>(
    domain: &Domain<'_>,
    density: &D,
    sites: &[f64],
    ws: &mut Workspace<'_>,
    with_visitor: bool,
) -> Vec<u64> {
    let n = sites.len() / 2;
    let mut grad = vec![0.0; 2 * n];
    let rule = QuadratureRule::default();
    let mut visited = 0usize;
    let e = if with_visitor {
        evaluate_with(domain, density, &rule, sites, ws, &mut grad, |_| {
            visited += 1
        })
    } else {
        evaluate(domain, density, &rule, sites, ws, &mut grad)
    }
    .expect("evaluation");
    if with_visitor {
        assert_eq!(visited, n, "every cell visited once");
    }
    let mut out = vec![
        e.energy.to_bits(),
        e.mass.to_bits(),
        e.area.to_bits(),
        e.eps.to_bits(),
        e.grad_norm.to_bits(),
        e.grad_rel.to_bits(),
        e.boundary_sites as u64,
        e.interior_irregular as u64,
        e.n as u64,
    ];
    out.extend(grad.iter().map(|g| g.to_bits()));
    out.extend(ws.masses().iter().map(|g| g.to_bits()));
    out.extend(ws.cell_energies().iter().map(|g| g.to_bits()));
    for i in 0..n {
        let (x, y) = ws.first_moment(i);
        out.extend([x.to_bits(), y.to_bits(), ws.mean_spoke(i).to_bits()]);
        out.push(ws.touches_boundary(i) as u64);
        out.push(u64::MAX); // separator between neighbour lists
        out.extend(ws.neighbours(i).iter().map(|&j| j as u64));
    }
    out
}

fn check<D: Density>(name: &str, domain: &Domain<'_>, density: &D, sites: &[f64]) {
    let n = sites.len() / 2;
    let (mut f, mut u) = (
        vec![0.0; Workspace::f64_len(n)],
        vec![0u32; Workspace::u32_len(n)],
    );
    let mut ws = Workspace::new(&mut f, &mut u);
    let first = fingerprint(domain, density, sites, &mut ws, false);
    let second = fingerprint(domain, density, sites, &mut ws, false);
    assert!(first == second, "{name}: second evaluation differs");
    let visited = fingerprint(domain, density, sites, &mut ws, true);
    assert!(first == visited, "{name}: evaluate_with differs");

    // A fresh workspace, whose buffers start out full of garbage.
    let (mut f2, mut u2) = (
        vec![f64::NAN; Workspace::f64_len(n)],
        vec![u32::MAX; Workspace::u32_len(n)],
    );
    let mut ws2 = Workspace::new(&mut f2, &mut u2);
    assert!(
        first == fingerprint(domain, density, sites, &mut ws2, false),
        "{name}: fresh workspace differs"
    );
    // A workspace sized for many more sites (different layout of the same buffers).
    let (mut f3, mut u3) = (
        vec![1.0; Workspace::f64_len(3 * n + 17)],
        vec![7u32; Workspace::u32_len(3 * n + 17)],
    );
    let mut ws3 = Workspace::new(&mut f3, &mut u3);
    assert!(
        first == fingerprint(domain, density, sites, &mut ws3, false),
        "{name}: larger workspace differs"
    );
    // After evaluating something else in it.
    let other = random_sites(domain, n + 5, 4242);
    let _ = fingerprint(domain, density, &other, &mut ws3, false);
    assert!(
        first == fingerprint(domain, density, sites, &mut ws3, false),
        "{name}: reused workspace differs"
    );
}

#[test]
fn same_input_same_bits() {
    for (name, domain, _) in named_domains() {
        let n = if name.starts_with("hexpat") { 600 } else { 400 };
        let sites = random_sites(&domain, n, 31);
        check(&format!("{name} uniform"), &domain, &Uniform, &sites);
        check(&format!("{name} rho1"), &domain, &Rho1, &sites);
        check(&format!("{name} rho2"), &domain, &Rho2, &sites);
    }
}

/// The sampler is deterministic too: the same seed gives the same sites.
#[test]
fn sampler_is_deterministic() {
    for (_, domain, _) in named_domains() {
        let a = random_sites(&domain, 100, 5);
        let b = random_sites(&domain, 100, 5);
        let c = random_sites(&domain, 100, 6);
        assert_eq!(
            a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        assert_ne!(a, c);
        for p in a.chunks(2) {
            assert!(domain.contains(gersho_core::DVec2::new(p[0], p[1])));
        }
    }
}
