//! Peer benchmark: gersho's full energy + gradient evaluation against bare Delaunay
//! triangulation (`delaunator`) and a Voronoi diagram without integrals (`voronoice`), timed in
//! the same run on the same uniform random sites in [0,1]², one thread.
//!
//! `cargo bench -p gersho-tests --bench peers [-- N ...]` prints one JSON line per n with the
//! medians (ns per site or cell) and the ratios the foundation issue sets targets on.

use std::time::Instant;

use gersho::bench::median;
use gersho::{random_sites, DensityKind, Evaluator};
use gersho_core::Domain;

fn time_reps(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    median(
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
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
        let domain = Domain::unit();
        let sites = random_sites(&domain, n, 1);
        let reps = if n >= 1_000_000 { 5 } else { 9 };

        let mut ev = Evaluator::new(n);
        let gersho_s = time_reps(reps, || {
            ev.evaluate(&domain, DensityKind::Uniform, &sites)
                .expect("valid sites");
        });

        let dpts: Vec<delaunator::Point> = sites
            .chunks_exact(2)
            .map(|p| delaunator::Point { x: p[0], y: p[1] })
            .collect();
        let delaunator_s = time_reps(reps, || {
            let t = delaunator::triangulate(&dpts);
            assert!(!t.triangles.is_empty());
        });

        let vpts: Vec<voronoice::Point> = sites
            .chunks_exact(2)
            .map(|p| voronoice::Point { x: p[0], y: p[1] })
            .collect();
        let bbox = voronoice::BoundingBox::new(voronoice::Point { x: 0.5, y: 0.5 }, 1.0, 1.0);
        let voronoice_s = time_reps(reps, || {
            let v = voronoice::VoronoiBuilder::default()
                .set_sites(vpts.clone())
                .set_bounding_box(bbox.clone())
                .build()
                .expect("voronoice diagram");
            assert_eq!(v.sites().len(), n);
        });

        let per = |s: f64| s * 1e9 / n as f64;
        println!(
            "{}",
            serde_json::json!({
                "bench": "peers",
                "n": n,
                "threads": 1,
                "reps": reps,
                "gersho_eval_ns_per_cell": per(gersho_s),
                "delaunator_ns_per_site": per(delaunator_s),
                "voronoice_ns_per_cell": per(voronoice_s),
                "delaunator_over_gersho": delaunator_s / gersho_s,
                "voronoice_over_gersho": voronoice_s / gersho_s,
                "target_delaunator_over_gersho": 1.0,
                "target_voronoice_over_gersho": 1.8,
            })
        );
    }
}
