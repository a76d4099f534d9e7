//! Replays every committed fuzz input — the seed corpora (`fuzz/corpus/<target>/`) and every
//! minimised crash ever found (`fuzz/regressions/<target>/`) — through the same harnesses the
//! fuzzer runs (`gersho_tests::fuzzing`), on stable Rust, plus a few hundred seeded random
//! inputs per target.

use std::path::PathBuf;

use gersho_tests::fuzzing::{run, TARGETS};
use rand_core::{Rng, SeedableRng};

fn fuzz_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

fn replay(target: &str) -> usize {
    let mut count = 0;
    for kind in ["corpus", "regressions"] {
        let dir = fuzz_dir().join(kind).join(target);
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file())
            .collect();
        files.sort();
        for f in files {
            let data = std::fs::read(&f).unwrap();
            let result = std::panic::catch_unwind(|| run(target, &data));
            assert!(result.is_ok(), "{} fails", f.display());
            count += 1;
        }
    }
    count
}

fn random_inputs(target: &str, count: usize) {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(0x5eed ^ target.len() as u64);
    for k in 0..count {
        let len = (rng.next_u32() % 512) as usize;
        let data: Vec<u8> = (0..len).map(|_| rng.next_u32() as u8).collect();
        let result = std::panic::catch_unwind(|| run(target, &data));
        assert!(
            result.is_ok(),
            "{target}: random input {k} ({len} bytes) fails: {data:?}"
        );
    }
}

macro_rules! replay_tests {
    ($($name:ident => $target:literal),* $(,)?) => {
        /// The targets that have a replay test.
        const REPLAYED: &[&str] = &[$($target),*];
        $(
        #[test]
        fn $name() {
            let replayed = replay($target);
            assert!(replayed > 0, "no corpus for {}", $target);
            random_inputs($target, 300);
        }
    )*};
}

replay_tests! {
    replay_cells => "cells",
    replay_surface => "surface",
    replay_polygon => "polygon",
    replay_periodic => "periodic",
    replay_quadrature => "quadrature",
    replay_lbfgs => "lbfgs",
    replay_mcm_step => "mcm_step",
    replay_parsers => "parsers",
    replay_region => "region",
    replay_repair => "repair",
}

#[test]
fn every_target_has_a_replay_test() {
    // The harnesses, the fuzz workspace's targets and the replay tests above name the same set.
    let mut harnesses: Vec<&str> = TARGETS.to_vec();
    harnesses.sort();
    let mut fuzz_targets: Vec<String> = std::fs::read_dir(fuzz_dir().join("fuzz_targets"))
        .unwrap()
        .filter_map(|e| {
            let name = e.ok()?.file_name().into_string().ok()?;
            name.strip_suffix(".rs").map(str::to_owned)
        })
        .collect();
    fuzz_targets.sort();
    assert_eq!(harnesses, fuzz_targets);
    let manifest = std::fs::read_to_string(fuzz_dir().join("Cargo.toml")).unwrap();
    let mut replayed: Vec<&str> = REPLAYED.to_vec();
    replayed.sort();
    assert_eq!(harnesses, replayed);
    for t in TARGETS {
        assert!(
            manifest.contains(&format!("name = \"{t}\"")),
            "fuzz/Cargo.toml lacks {t}"
        );
    }
}
