//! The same input gives the same bits: twice in one workspace, in a fresh workspace, in a
//! larger workspace, through `evaluate_with`, and with the cells computed on 2, 3 or 4 threads
//! (`evaluate_on`), in any order.

use gersho::Threads;
use gersho_core::{
    evaluate, evaluate_moments_on, evaluate_on, evaluate_with, Density, Domain, Error, Executor,
    QuadratureRule, Rho1, Rho2, Sequential, Uniform, Workspace,
};
use gersho_tests::{clustered_sites, named_domains, random_sites};

/// One scoped thread per job, started in reverse order: jobs finish in whatever order the
/// scheduler likes, the opposite of the sequential loop's.
struct Reversed;

impl Executor for Reversed {
    fn parallelism(&self) -> usize {
        3
    }

    fn for_each<T: Send, F: Fn(&mut T) + Sync>(&self, items: &mut [T], f: F) {
        std::thread::scope(|s| {
            for item in items.iter_mut().rev() {
                let f = &f;
                s.spawn(move || f(item));
            }
        });
    }
}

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
    bits(&e, &grad, ws)
}

/// [`fingerprint`] of an evaluation whose cells are jobs of `executor`.
fn fingerprint_on<D: Density, E: Executor>(
    executor: &E,
    domain: &Domain<'_>,
    density: &D,
    sites: &[f64],
    ws: &mut Workspace<'_>,
) -> Vec<u64> {
    let mut grad = vec![0.0; sites.len()];
    let rule = QuadratureRule::default();
    let e =
        evaluate_on(executor, domain, density, &rule, sites, ws, &mut grad).expect("evaluation");
    bits(&e, &grad, ws)
}

fn bits(e: &gersho_core::Evaluation, grad: &[f64], ws: &Workspace<'_>) -> Vec<u64> {
    let mut out = moment_bits(e, grad, ws);
    out.extend([e.boundary_sites as u64, e.interior_irregular as u64]);
    for i in 0..e.n {
        out.push(ws.mean_spoke(i).to_bits());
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

/// The cells computed as jobs on 2, 3 (in reverse order) or 4 threads give the same bits as on
/// one: energies, gradients, moments, flags and neighbour lists (n large enough to be split).
#[test]
fn threads_give_the_same_bits() {
    let pools = [2, 4].map(|t| Threads::new(t).expect("threads"));
    let clustered = named_domains()
        .into_iter()
        .filter(|(_, d, _)| d.period().is_none())
        .map(|(name, d, r)| (format!("{name} clustered"), d, r, true));
    let all = named_domains()
        .into_iter()
        .map(|(name, d, r)| (name.to_string(), d, r, false))
        .chain(clustered);
    for (name, domain, _, clustered) in all {
        let n = 2600;
        let sites = if clustered {
            clustered_sites(&domain, n, 78)
        } else {
            random_sites(&domain, n, 77)
        };
        let (mut f, mut u) = (
            vec![0.0; Workspace::f64_len(n)],
            vec![0u32; Workspace::u32_len(n)],
        );
        let mut ws = Workspace::new(&mut f, &mut u);
        for (dname, d) in [("uniform", &Uniform as &dyn DensityBits), ("rho2", &Rho2)] {
            let one = d.plain(&domain, &sites, &mut ws);
            for pool in &pools {
                let many = d.on(pool, &domain, &sites, &mut ws);
                assert!(
                    one == many,
                    "{name} {dname}: {} threads differ",
                    pool.count()
                );
            }
            let reversed = d.on_reversed(&domain, &sites, &mut ws);
            assert!(
                one == reversed,
                "{name} {dname}: jobs in reverse order differ"
            );
        }
    }
}

/// The energy, gradient and per-cell moments of an evaluation, as bits (no topology).
fn moment_bits(e: &gersho_core::Evaluation, grad: &[f64], ws: &Workspace<'_>) -> Vec<u64> {
    let mut out = vec![
        e.energy.to_bits(),
        e.mass.to_bits(),
        e.area.to_bits(),
        e.eps.to_bits(),
        e.grad_norm.to_bits(),
        e.grad_rel.to_bits(),
        e.n as u64,
    ];
    out.extend(grad.iter().map(|g| g.to_bits()));
    out.extend(ws.masses().iter().map(|g| g.to_bits()));
    out.extend(ws.cell_energies().iter().map(|g| g.to_bits()));
    for i in 0..e.n {
        let (x, y) = ws.first_moment(i);
        out.extend([x.to_bits(), y.to_bits()]);
    }
    out
}

/// `evaluate_moments_on` (the line search's trial evaluation) has the bits of a full
/// evaluation's energy, gradient and moments, on one thread or two, in every named domain and
/// under every density; it says it has no topology, counts nothing, and the next full
/// evaluation in the same workspace is as if it had not happened.
#[test]
fn moments_only_evaluation_has_the_bits_of_the_full_one() {
    let pool = Threads::new(2).expect("threads");
    for (name, domain, _) in named_domains() {
        let n = 1100; // two jobs of cells on two threads
        let sites = random_sites(&domain, n, 91);
        let (mut f, mut u) = (
            vec![0.0; Workspace::f64_len(n)],
            vec![0u32; Workspace::u32_len(n)],
        );
        let mut ws = Workspace::new(&mut f, &mut u);
        for (dname, density) in [
            ("uniform", &Uniform as &dyn DensityBits),
            ("rho1", &Rho1),
            ("rho2", &Rho2),
        ] {
            let full_bits = density.plain(&domain, &sites, &mut ws);
            assert!(
                ws.has_topology(),
                "{name} {dname}: a full evaluation has it"
            );
            for threaded in [false, true] {
                let lean = density.moments(threaded.then_some(&pool), &domain, &sites, &mut ws);
                assert!(!ws.has_topology(), "{name} {dname}: no topology after it");
                let full = density.full_moments(&domain, &sites, &mut ws);
                assert!(ws.has_topology(), "{name} {dname}: topology again");
                assert!(
                    lean == full,
                    "{name} {dname} (threaded: {threaded}): moments-only bits differ"
                );
                assert!(
                    density.plain(&domain, &sites, &mut ws) == full_bits,
                    "{name} {dname}: a full evaluation after it differs"
                );
            }
        }
    }
}

/// Object-safe access to the fingerprints of one density (the executor methods are generic).
trait DensityBits {
    fn plain(&self, domain: &Domain<'_>, sites: &[f64], ws: &mut Workspace<'_>) -> Vec<u64>;
    fn on(
        &self,
        t: &Threads,
        domain: &Domain<'_>,
        sites: &[f64],
        ws: &mut Workspace<'_>,
    ) -> Vec<u64>;
    fn on_reversed(&self, domain: &Domain<'_>, sites: &[f64], ws: &mut Workspace<'_>) -> Vec<u64>;
    /// [`moment_bits`] of `evaluate_moments_on` (on `pool`, or on this thread), with the
    /// boundary and irregular counts it reports, which must be 0.
    fn moments(
        &self,
        pool: Option<&Threads>,
        domain: &Domain<'_>,
        sites: &[f64],
        ws: &mut Workspace<'_>,
    ) -> Vec<u64>;
    /// [`moment_bits`] of a full evaluation.
    fn full_moments(&self, domain: &Domain<'_>, sites: &[f64], ws: &mut Workspace<'_>) -> Vec<u64>;
}

impl<D: Density> DensityBits for D {
    fn plain(&self, domain: &Domain<'_>, sites: &[f64], ws: &mut Workspace<'_>) -> Vec<u64> {
        fingerprint(domain, self, sites, ws, false)
    }
    fn on(
        &self,
        t: &Threads,
        domain: &Domain<'_>,
        sites: &[f64],
        ws: &mut Workspace<'_>,
    ) -> Vec<u64> {
        fingerprint_on(t, domain, self, sites, ws)
    }
    fn on_reversed(&self, domain: &Domain<'_>, sites: &[f64], ws: &mut Workspace<'_>) -> Vec<u64> {
        fingerprint_on(&Reversed, domain, self, sites, ws)
    }
    fn moments(
        &self,
        pool: Option<&Threads>,
        domain: &Domain<'_>,
        sites: &[f64],
        ws: &mut Workspace<'_>,
    ) -> Vec<u64> {
        let mut grad = vec![0.0; sites.len()];
        let rule = QuadratureRule::default();
        let e = match pool {
            Some(t) => evaluate_moments_on(t, domain, self, &rule, sites, ws, &mut grad),
            None => evaluate_moments_on(&Sequential, domain, self, &rule, sites, ws, &mut grad),
        }
        .expect("evaluation");
        assert_eq!((e.boundary_sites, e.interior_irregular), (0, 0));
        moment_bits(&e, &grad, ws)
    }
    fn full_moments(&self, domain: &Domain<'_>, sites: &[f64], ws: &mut Workspace<'_>) -> Vec<u64> {
        let mut grad = vec![0.0; sites.len()];
        let e = evaluate(
            domain,
            self,
            &QuadratureRule::default(),
            sites,
            ws,
            &mut grad,
        )
        .expect("evaluation");
        moment_bits(&e, &grad, ws)
    }
}

/// A threaded evaluation fails with the error the sequential loop meets first, in slot order:
/// a duplicate site far into the last job, and a density that turns negative in one corner.
#[test]
fn threads_give_the_same_error() {
    let domain = Domain::unit();
    let n = 3000;
    let mut sites = random_sites(&domain, n, 9);
    let rule = QuadratureRule::default();
    let (mut f, mut u) = (
        vec![0.0; Workspace::f64_len(n)],
        vec![0u32; Workspace::u32_len(n)],
    );
    let mut ws = Workspace::new(&mut f, &mut u);
    let mut grad = vec![0.0; 2 * n];
    let pool = Threads::new(3).expect("threads");
    // Two pairs of duplicates: the error names the one met first.
    sites[2 * 2999] = sites[2 * 17];
    sites[2 * 2999 + 1] = sites[2 * 17 + 1];
    sites[2 * 1500] = sites[2 * 2998];
    sites[2 * 1500 + 1] = sites[2 * 2998 + 1];
    let one = evaluate(&domain, &Uniform, &rule, &sites, &mut ws, &mut grad).unwrap_err();
    assert!(matches!(one, Error::DuplicateSites { .. }), "{one:?}");
    for _ in 0..5 {
        let many = evaluate_on(&pool, &domain, &Uniform, &rule, &sites, &mut ws, &mut grad);
        assert_eq!(many.unwrap_err(), one);
        let rev = evaluate_on(
            &Reversed, &domain, &Uniform, &rule, &sites, &mut ws, &mut grad,
        );
        assert_eq!(rev.unwrap_err(), one);
    }

    // Invalid sites, in a problem large enough for the check itself to be split: the lowest
    // index is named.
    let big = 20_000;
    let mut bad = random_sites(&domain, big, 11);
    bad[2 * 19_000] = 1.5;
    bad[2 * 12_000 + 1] = f64::NAN;
    let (mut bf, mut bu) = (
        vec![0.0; Workspace::f64_len(big)],
        vec![0u32; Workspace::u32_len(big)],
    );
    let mut bws = Workspace::new(&mut bf, &mut bu);
    let mut bgrad = vec![0.0; 2 * big];
    let one = evaluate(&domain, &Uniform, &rule, &bad, &mut bws, &mut bgrad).unwrap_err();
    assert_eq!(one, Error::NonFiniteSite { index: 12_000 });
    let many = evaluate_on(&pool, &domain, &Uniform, &rule, &bad, &mut bws, &mut bgrad);
    assert_eq!(many.unwrap_err(), one);
    bad[2 * 12_000 + 1] = 0.5;
    let many = evaluate_on(
        &Reversed, &domain, &Uniform, &rule, &bad, &mut bws, &mut bgrad,
    );
    assert_eq!(
        many.unwrap_err(),
        Error::SiteOutsideDomain { index: 19_000 }
    );

    struct NegativeCorners;
    impl Density for NegativeCorners {
        fn value(&self, p: gersho_core::DVec2) -> f64 {
            if (p.x > 0.97 && p.y > 0.97) || (p.x < 0.03 && p.y < 0.03) {
                -1.0
            } else {
                1.0
            }
        }
    }
    let sites = random_sites(&domain, n, 10);
    let one = evaluate(&domain, &NegativeCorners, &rule, &sites, &mut ws, &mut grad).unwrap_err();
    assert!(matches!(one, Error::BadDensity { .. }), "{one:?}");
    let many = evaluate_on(
        &pool,
        &domain,
        &NegativeCorners,
        &rule,
        &sites,
        &mut ws,
        &mut grad,
    );
    assert_eq!(many.unwrap_err(), one);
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

/// Cells built from the neighbours of the workspace's previous evaluation (its hints) have the
/// bits of cells clipped afresh. Along trajectories of moving sites — Lloyd steps, as at the
/// start of a local search, then moves of a hundredth of a spacing, as near its end — every
/// evaluation in a workspace that has seen the steps before (on one thread, on two, and
/// moments only) equals the evaluation of the same sites in a fresh workspace; and in the
/// convex domains most cells of the later steps were in fact hinted.
#[test]
fn hinted_cells_have_the_bits_of_clipped_ones() {
    let pool = Threads::new(2).expect("threads");
    for (name, domain, _) in named_domains() {
        let n = 1100; // two jobs of cells on two threads
        let mut sites = random_sites(&domain, n, 57);
        let mut lcg = 0x2545_f491_4f6c_dd1du64;
        let mut jitter = || {
            lcg = lcg
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (lcg >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let spacing = (domain.area() / n as f64).sqrt();
        let buffers = || {
            (
                vec![0.0; Workspace::f64_len(n)],
                vec![0u32; Workspace::u32_len(n)],
            )
        };
        let ((mut f1, mut u1), (mut f2, mut u2), (mut f3, mut u3)) =
            (buffers(), buffers(), buffers());
        let mut seq = Workspace::new(&mut f1, &mut u1);
        let mut threaded = Workspace::new(&mut f2, &mut u2);
        let mut lean = Workspace::new(&mut f3, &mut u3);
        for (dname, density) in [("uniform", &Uniform as &dyn DensityBits), ("rho1", &Rho1)] {
            let (mut hinted, mut cells) = (0, 0);
            let (mut cleared, mut later_cells) = (0, 0);
            for step in 0..14 {
                let (mut fresh_f, mut fresh_u) = buffers();
                let mut fresh = Workspace::new(&mut fresh_f, &mut fresh_u);
                let expected = density.plain(&domain, &sites, &mut fresh);
                assert_eq!(
                    fresh.hinted_cells(),
                    0,
                    "{name}: a fresh workspace has no hints"
                );
                let context = format!("{name} {dname} step {step}");
                assert!(
                    density.plain(&domain, &sites, &mut seq) == expected,
                    "{context}: hinted evaluation differs"
                );
                if step >= 6 {
                    hinted += seq.hinted_cells();
                    cells += n;
                }
                if step >= 8 {
                    // Counted at step 6 or 7 (after the Lloyd steps' long moves), then
                    // certified by their clearance.
                    cleared += seq.cleared_cells();
                    later_cells += n;
                }
                assert!(
                    density.on(&pool, &domain, &sites, &mut threaded) == expected,
                    "{context}: hinted evaluation on two threads differs"
                );
                let moments = density.moments(None, &domain, &sites, &mut lean);
                assert!(
                    moments == density.full_moments(&domain, &sites, &mut fresh),
                    "{context}: hinted moments-only evaluation differs"
                );
                // The next sites: a Lloyd step, or a small random move (kept in Ω).
                for i in 0..n {
                    let p = if step < 6 {
                        let (fx, fy) = seq.first_moment(i);
                        let m = seq.masses()[i];
                        gersho_core::DVec2::new(sites[2 * i] + fx / m, sites[2 * i + 1] + fy / m)
                    } else {
                        gersho_core::DVec2::new(
                            sites[2 * i] + 0.01 * spacing * jitter(),
                            sites[2 * i + 1] + 0.01 * spacing * jitter(),
                        )
                    };
                    let p = domain.project(p);
                    (sites[2 * i], sites[2 * i + 1]) = (p.x, p.y);
                }
            }
            if matches!(domain, Domain::Convex(_)) {
                assert!(
                    hinted * 10 > cells * 7,
                    "{name} {dname}: only {hinted} of {cells} cells hinted"
                );
                // (Six Lloyd steps from random sites leave uneven cells, some reaching past
                // their block: about 58 % of them in `unit`, against 93 % near a CVT.)
                assert!(
                    cleared * 10 > later_cells * 4,
                    "{name} {dname}: only {cleared} of {later_cells} cells cleared"
                );
            } else {
                assert_eq!(hinted, 0, "{name}: hints are for convex domains");
                assert_eq!(cleared, 0, "{name}: clearances are hints'");
            }
        }
    }
}

/// A site that jumps next to a cell certified by its clearance ([`gersho_core::clearance`])
/// is seen: the warm evaluation still has the bits of a fresh one, and the cells away from
/// the jump are still certified without a count.
#[test]
fn a_site_jumping_into_a_cleared_cell_is_seen() {
    let domain = Domain::unit();
    let n = 900;
    let mut sites = random_sites(&domain, n, 91);
    let rule = QuadratureRule::default();
    let (mut f, mut u) = (
        vec![0.0; Workspace::f64_len(n)],
        vec![0u32; Workspace::u32_len(n)],
    );
    let mut ws = Workspace::new(&mut f, &mut u);
    let mut grad = vec![0.0; 2 * n];
    // Lloyd steps towards a CVT, whose cells have room to spare.
    for _ in 0..40 {
        evaluate(&domain, &Uniform, &rule, &sites, &mut ws, &mut grad).expect("evaluation");
        for i in 0..n {
            let (fx, fy) = ws.first_moment(i);
            let m = ws.masses()[i];
            (sites[2 * i], sites[2 * i + 1]) = (sites[2 * i] + fx / m, sites[2 * i + 1] + fy / m);
        }
    }
    let spacing = (1.0 / n as f64).sqrt();
    let fresh_bits = |sites: &[f64]| {
        let (mut f, mut u) = (
            vec![0.0; Workspace::f64_len(n)],
            vec![0u32; Workspace::u32_len(n)],
        );
        fingerprint(
            &domain,
            &Uniform,
            sites,
            &mut Workspace::new(&mut f, &mut u),
            false,
        )
    };
    // Twice as they are: the second evaluation counts and leaves the bounds.
    for _ in 0..2 {
        fingerprint(&domain, &Uniform, &sites, &mut ws, false);
    }
    // The interior site nearest the centre, and a far one that jumps next to it, at a
    // fifth, then a third, then half a spacing; then back where it was.
    let nearest = |c: (f64, f64)| {
        (0..n)
            .min_by(|&a, &b| {
                let d = |i: usize| (sites[2 * i] - c.0).hypot(sites[2 * i + 1] - c.1);
                d(a).total_cmp(&d(b))
            })
            .expect("sites")
    };
    let (centre, far) = (nearest((0.5, 0.5)), nearest((0.1, 0.1)));
    let home = (sites[2 * far], sites[2 * far + 1]);
    for (k, offset) in [0.2, 0.33, 0.5, -1.0].into_iter().enumerate() {
        (sites[2 * far], sites[2 * far + 1]) = if offset > 0.0 {
            (
                sites[2 * centre] + offset * spacing,
                sites[2 * centre + 1] + 0.1 * spacing,
            )
        } else {
            home
        };
        let warm = fingerprint(&domain, &Uniform, &sites, &mut ws, false);
        assert!(
            warm == fresh_bits(&sites),
            "jump {k}: the warm evaluation differs"
        );
        assert!(
            ws.cleared_cells() * 10 > n * 8,
            "jump {k}: only {} cells cleared",
            ws.cleared_cells()
        );
        assert!(
            ws.cleared_cells() < ws.hinted_cells(),
            "jump {k}: the cells beside the jump were counted or clipped"
        );
    }
}
