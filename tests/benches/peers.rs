//! Peer benchmark: gersho's full energy + gradient evaluation against bare Delaunay
//! triangulation (`delaunator`) and a Voronoi diagram without integrals (`voronoice`), timed in
//! the same run on the same uniform random sites in [0,1]², one thread.
//!
//! `cargo bench -p gersho-tests --bench peers [-- N ...]` prints one JSON line per n with the
//! medians (ns per site or cell) and the ratios the foundation issue sets targets on. The
//! targets are on the full evaluation (cells, moments, neighbour lists, everything); beside it
//! is the evaluation a line search pays for its trial points under ρ ≡ 1
//! (`evaluate_moments_on`: the same cells and moments, no topology), informative only.
//!
//! A workspace keeps each cell's neighbours as hints for its next evaluation, which builds
//! most cells of a local search from them instead of clipping (`Workspace::hinted_cells`).
//! The timings above are of cold evaluations (no hints, as the peers have none);
//! `gersho_hinted_ns_per_cell` is the full evaluation of the sites moved by a hundredth of a
//! spacing since the one before, as a local search's next step sees them, informative only
//! (`cleared_cells` of them certified by their clearance, `Workspace::cleared_cells`).
//!
//! All are timed in interleaved rounds (gersho, its moments only, delaunator, voronoice, then
//! again), and each ratio is the median of the per-round ratios: this machine's speed drifts
//! by up to 2× within a minute, and timing each program's repetitions in a block of their own
//! gave delaunator ratios from 0.56 to 1.01 in three runs of the same binary.
//!
//! A second line per n (`"sites":"cvt"`) times the same on a CVT of n sites in `unit` (the
//! multilevel method to ε ≤ 1e-4 from its own seed-1 start, computed first and untimed): the
//! sites the optimisers spend nearly all their evaluations on, whose cells are near-hexagons
//! with few candidates within reach.
//! Informative only; the targets are on the random sites.

use std::time::Instant;

use gersho::bench::median;
use gersho::{random_sites, DensityKind, Evaluator, Method, Problem, Tolerances};
use gersho_core::{
    evaluate_moments_on, evaluate_on, Domain, QuadratureRule, Sequential, Uniform, Workspace,
};

/// Seconds one call of `f` takes.
fn time_once(f: &mut impl FnMut()) -> f64 {
    let t = Instant::now();
    f();
    t.elapsed().as_secs_f64()
}

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() {
        vec![10_000, 100_000]
    } else {
        sizes
    };
    for n in sizes {
        let sites = random_sites(&Domain::unit(), n, 1);
        peers(n, "random", &sites);
        let method = Method::Multilevel {
            tolerances: Tolerances {
                eps: 1e-4,
                ..Tolerances::default()
            },
            seed: 1,
        };
        // (The multilevel method builds its own start: the problem's sites only give n.)
        let cvt = Problem::new("unit", DensityKind::Uniform)
            .and_then(|p| p.with_sites(sites))
            .and_then(|p| {
                p.solve(&method, &mut |_: &gersho_core::Event| {
                    std::ops::ControlFlow::Continue(())
                })
            })
            .expect("a multilevel CVT");
        peers(n, "cvt", &cvt.sites);
    }
}

/// Times gersho and the peers on `sites` (`n` of them, in `unit`) and prints their JSON line.
fn peers(n: usize, kind: &str, sites: &[f64]) {
    let domain = Domain::unit();
    let reps = if n >= 1_000_000 { 7 } else { 15 };

    let mut ev = Evaluator::new(n);
    let mut gersho = || {
        ev.evaluate(&domain, DensityKind::Uniform, sites)
            .expect("valid sites");
    };
    let (mut wf, mut wu) = (
        vec![0.0; Workspace::f64_len(n)],
        vec![0u32; Workspace::u32_len(n)],
    );
    let mut ws = Workspace::new(&mut wf, &mut wu);
    let (rule, mut grad) = (QuadratureRule::default(), vec![0.0; 2 * n]);
    let mut moments = || {
        ws.forget_hints();
        evaluate_moments_on(
            &Sequential,
            &domain,
            &Uniform,
            &rule,
            sites,
            &mut ws,
            &mut grad,
        )
        .expect("valid sites");
    };
    // The sites and a copy moved by a hundredth of a spacing, evaluated in turn.
    let spacing = (1.0 / n as f64).sqrt();
    let mut lcg = 0x9e37_79b9_7f4a_7c15u64;
    let moved: Vec<f64> = sites
        .iter()
        .map(|&x| {
            lcg = lcg
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let jitter = (lcg >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            (x + 0.01 * spacing * jitter).clamp(0.0, 1.0)
        })
        .collect();
    let (mut hf, mut hu) = (
        vec![0.0; Workspace::f64_len(n)],
        vec![0u32; Workspace::u32_len(n)],
    );
    let mut hinted_ws = Workspace::new(&mut hf, &mut hu);
    let mut hinted_grad = vec![0.0; 2 * n];
    let (mut turn, mut hinted_cells, mut cleared_cells) = (0usize, 0usize, 0usize);
    let mut hinted = || {
        let at: &[f64] = if turn % 2 == 0 { &moved } else { sites };
        turn += 1;
        evaluate_on(
            &Sequential,
            &domain,
            &Uniform,
            &rule,
            at,
            &mut hinted_ws,
            &mut hinted_grad,
        )
        .expect("valid sites");
        (hinted_cells, cleared_cells) = (hinted_ws.hinted_cells(), hinted_ws.cleared_cells());
    };
    let dpts: Vec<delaunator::Point> = sites
        .chunks_exact(2)
        .map(|p| delaunator::Point { x: p[0], y: p[1] })
        .collect();
    let mut delaunay = || {
        let t = delaunator::triangulate(&dpts);
        assert!(!t.triangles.is_empty());
    };
    let vpts: Vec<voronoice::Point> = sites
        .chunks_exact(2)
        .map(|p| voronoice::Point { x: p[0], y: p[1] })
        .collect();
    let bbox = voronoice::BoundingBox::new(voronoice::Point { x: 0.5, y: 0.5 }, 1.0, 1.0);
    let mut voronoi = || {
        let v = voronoice::VoronoiBuilder::default()
            .set_sites(vpts.clone())
            .set_bounding_box(bbox.clone())
            .build()
            .expect("voronoice diagram");
        assert_eq!(v.sites().len(), n);
    };
    // One warm-up round, then `reps` timed ones.
    gersho();
    moments();
    hinted();
    delaunay();
    voronoi();
    let (mut g, mut m, mut d, mut v) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut h = Vec::new();
    for _ in 0..reps {
        g.push(time_once(&mut gersho));
        m.push(time_once(&mut moments));
        h.push(time_once(&mut hinted));
        d.push(time_once(&mut delaunay));
        v.push(time_once(&mut voronoi));
    }
    let ratio =
        |peer: &[f64], ours: &[f64]| median(peer.iter().zip(ours).map(|(p, g)| p / g).collect());
    let (delaunator_ratio, voronoice_ratio) = (ratio(&d, &g), ratio(&v, &g));
    let delaunator_moments_ratio = ratio(&d, &m);
    let delaunator_hinted_ratio = ratio(&d, &h);
    let voronoice_hinted_ratio = ratio(&v, &h);
    let (gersho_s, moments_s, hinted_s) = (median(g), median(m), median(h));
    let (delaunator_s, voronoice_s) = (median(d), median(v));

    let per = |s: f64| s * 1e9 / n as f64;
    println!(
        "{}",
        serde_json::json!({
            "bench": "peers",
            "sites": kind,
            "n": n,
            "threads": 1,
            "reps": reps,
            "gersho_eval_ns_per_cell": per(gersho_s),
            "gersho_moments_ns_per_cell": per(moments_s),
            "gersho_hinted_ns_per_cell": per(hinted_s),
            "hinted_cells": hinted_cells,
            "cleared_cells": cleared_cells,
            "delaunator_ns_per_site": per(delaunator_s),
            "voronoice_ns_per_cell": per(voronoice_s),
            "delaunator_over_gersho": delaunator_ratio,
            "voronoice_over_gersho": voronoice_ratio,
            "delaunator_over_gersho_moments": delaunator_moments_ratio,
            "delaunator_over_gersho_hinted": delaunator_hinted_ratio,
            "voronoice_over_gersho_hinted": voronoice_hinted_ratio,
            "target_delaunator_over_gersho": 1.0,
            "target_voronoice_over_gersho": 1.8,
        })
    );
}
