//! The `gersho` command line, run as a user would (these live beside the binary because only
//! its own package's tests can locate it).

use std::path::PathBuf;
use std::process::Command;

fn gersho() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gersho"))
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gersho-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn json_of(text: &str) -> serde_json::Value {
    serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("not JSON ({e}): {text}"))
}

#[test]
fn run_writes_sites_and_a_report_that_a_fresh_evaluation_confirms() {
    let dir = temp("run");
    let out = dir.join("out");
    let o = gersho()
        .args([
            "run", "--domain", "oct", "--n", "300", "--seed", "5", "--tol", "1e-5", "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = json_of(&std::fs::read_to_string(out.join("report.json")).unwrap());
    for key in [
        "method",
        "domain",
        "density",
        "n",
        "seed",
        "energy",
        "ratio",
        "eps",
        "grad_rel",
        "iterations",
        "evaluations",
        "termination",
        "wall_s",
        "threads",
    ] {
        assert!(report.get(key).is_some(), "report.json lacks {key}");
    }
    assert_eq!(report["termination"], "eps_tolerance");
    assert!(report["eps"].as_f64().unwrap() <= 1e-5);
    let e = gersho()
        .args(["eval", "--domain", "oct"])
        .arg(out.join("sites.csv"))
        .output()
        .unwrap();
    assert!(e.status.success(), "{}", String::from_utf8_lossy(&e.stderr));
    let fresh = json_of(&String::from_utf8_lossy(&e.stdout));
    assert_eq!(
        fresh["energy"].as_f64().unwrap().to_bits(),
        report["energy"].as_f64().unwrap().to_bits()
    );
    assert_eq!(fresh["n"], 300);
    // Same seed, same bytes.
    let out2 = dir.join("out2");
    let o = gersho()
        .args([
            "run", "--domain", "oct", "--n", "300", "--seed", "5", "--tol", "1e-5", "--out",
        ])
        .arg(&out2)
        .output()
        .unwrap();
    assert!(o.status.success());
    assert_eq!(
        std::fs::read(out.join("sites.csv")).unwrap(),
        std::fs::read(out2.join("sites.csv")).unwrap()
    );
    // Restarting from the written sites is already converged.
    let out3 = dir.join("out3");
    let o = gersho()
        .args(["run", "--domain", "oct", "--tol", "1e-5", "--init"])
        .arg(out.join("sites.csv"))
        .arg("--out")
        .arg(&out3)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r3 = json_of(&std::fs::read_to_string(out3.join("report.json")).unwrap());
    assert_eq!(r3["iterations"], 0);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn mcm_run_reports_its_updates_and_never_ends_above_its_start() {
    let dir = temp("mcm");
    let out = dir.join("out");
    let o = gersho()
        .args([
            "run", "--domain", "sq1", "--n", "40", "--method", "mcm", "--k", "6", "--seed", "3",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = json_of(&std::fs::read_to_string(out.join("report.json")).unwrap());
    for key in ["k", "accepted", "best_update", "start_energy", "trace", "h"] {
        assert!(report.get(key).is_some(), "report.json lacks {key}");
    }
    assert_eq!(report["k"], 6);
    assert_eq!(report["h"], 0.8);
    assert!(report["energy"].as_f64().unwrap() <= report["start_energy"].as_f64().unwrap());
    assert!(report["grad_rel"].as_f64().unwrap() <= 1e-11);
    let trace = std::fs::read_to_string(out.join("energy.csv")).unwrap();
    let lines: Vec<&str> = trace.lines().collect();
    assert_eq!(lines[0], "update,temperature,energy,accepted,current,best");
    assert_eq!(lines.len(), 7);
    let accepted: usize = lines[1..]
        .iter()
        .map(|l| l.split(',').nth(3).unwrap().parse::<usize>().unwrap())
        .sum();
    assert_eq!(report["accepted"].as_u64().unwrap() as usize, accepted);
    // The same command again gives the same bytes.
    let again = dir.join("again");
    let o = gersho()
        .args([
            "run", "--domain", "sq1", "--n", "40", "--method", "mcm", "--k", "6", "--seed", "3",
            "--out",
        ])
        .arg(&again)
        .output()
        .unwrap();
    assert!(o.status.success());
    for f in ["sites.csv", "energy.csv"] {
        assert_eq!(
            std::fs::read(out.join(f)).unwrap(),
            std::fs::read(again.join(f)).unwrap(),
            "{f} differs between identical runs"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_arguments_fail_cleanly_without_output() {
    let dir = temp("bad");
    let outside = dir.join("outside.csv");
    std::fs::write(&outside, "x,y\n0.5,0.5\n1.5,0.5\n").unwrap();
    let malformed = dir.join("malformed.csv");
    std::fs::write(&malformed, "x,y\n0.5,0.5\n0.25\n").unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["--n".into(), "0".into()], "at least 1"),
        (vec!["--domain".into(), "moon".into()], "unknown domain"),
        (vec!["--domain".into(), "hexpat:0x3".into()], "hexpat"),
        (vec!["--method".into(), "newton".into()], "unknown method"),
        (vec!["--n".into(), "1000000000".into()], "exceeds"),
        (
            vec![
                "--init".into(),
                dir.join("missing.csv").display().to_string(),
            ],
            "missing.csv",
        ),
        (
            vec!["--init".into(), outside.display().to_string()],
            "outside the domain",
        ),
        (
            vec!["--init".into(), malformed.display().to_string()],
            "line 3",
        ),
        (vec!["--tol=-1".into()], "non-negative"),
        (
            vec![
                "--method".into(),
                "mcm".into(),
                "--cooling".into(),
                "slow".into(),
            ],
            "unknown cooling",
        ),
        (
            vec!["--method".into(), "mcm".into(), "--h".into(), "nan".into()],
            "--h must be",
        ),
        (
            vec!["--method".into(), "mcm".into(), "--t0=-1".into()],
            "--t0 must be",
        ),
        (
            vec![
                "--method".into(),
                "descent".into(),
                "--tol-grad".into(),
                "0".into(),
            ],
            "nothing would stop",
        ),
    ];
    for (k, (args, message)) in cases.iter().enumerate() {
        let out = dir.join(format!("out{k}"));
        let o = gersho()
            .arg("run")
            .args(args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(
            stderr.contains(message),
            "{args:?}: stderr {stderr:?} lacks {message:?}"
        );
        assert!(!out.exists(), "{args:?} left an output directory");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn eval_names_the_malformed_line() {
    let dir = temp("eval");
    let f = dir.join("s.csv");
    std::fs::write(&f, "x,y\n0.1,0.2\n0.3,zero\n").unwrap();
    let o = gersho()
        .args(["eval", "--domain", "unit"])
        .arg(&f)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("line 3"));
    std::fs::write(&f, "0.1,0.2\n0.3,0.4\n0.3,0.4\n").unwrap();
    let o = gersho()
        .args(["eval", "--domain", "unit"])
        .arg(&f)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("sites 1 and 2 coincide"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn every_command_has_help() {
    for args in [
        vec!["--help"],
        vec!["run", "--help"],
        vec!["eval", "--help"],
        vec!["bench", "--help"],
        vec!["bench", "eval", "--help"],
        vec!["bench", "lbfgs", "--help"],
        vec!["experiment", "--help"],
        vec!["experiment", "lu-local", "--help"],
        vec!["experiment", "lu-table3", "--help"],
        vec!["experiment", "lu-table2", "--help"],
        vec!["experiment", "lu-fig11", "--help"],
        vec!["experiment", "hexpat", "--help"],
        vec!["experiment", "lu-fig1", "--help"],
    ] {
        let o = gersho().args(&args).output().unwrap();
        assert!(o.status.success(), "{args:?}");
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains("Usage"), "{args:?}: {text}");
    }
}

/// `--threads 1`, `2` and `4` write byte-identical sites and the same energies (local and
/// global methods, on problems large enough for the cells to be split into jobs).
#[test]
fn thread_count_does_not_change_a_single_bit() {
    let dir = temp("threads");
    let cases: [&[&str]; 3] = [
        &["--domain", "oct", "--n", "3000", "--tol", "1e-4"],
        &[
            "--domain",
            "hexpat:30x30",
            "--n",
            "1500",
            "--method",
            "multilevel",
            "--tol",
            "1e-4",
        ],
        &[
            "--domain",
            "unit",
            "--n",
            "1200",
            "--density",
            "rho2",
            "--method",
            "mcm",
            "--k",
            "2",
            "--update-tol",
            "1e-3",
            "--tol",
            "1e-4",
            "--tol-grad",
            "0",
        ],
    ];
    for (c, args) in cases.iter().enumerate() {
        let mut first: Option<(Vec<u8>, serde_json::Value)> = None;
        for threads in ["1", "2", "4"] {
            let out = dir.join(format!("case{c}-t{threads}"));
            let o = gersho()
                .arg("run")
                .args(*args)
                .args(["--seed", "3", "--threads", threads, "--out"])
                .arg(&out)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let sites = std::fs::read(out.join("sites.csv")).unwrap();
            let report = json_of(&std::fs::read_to_string(out.join("report.json")).unwrap());
            assert_eq!(report["threads"].as_u64(), Some(threads.parse().unwrap()));
            match &first {
                None => first = Some((sites, report)),
                Some((s1, r1)) => {
                    assert!(
                        *s1 == sites,
                        "case {c}: sites.csv differs on {threads} threads"
                    );
                    for key in ["energy", "eps", "grad_rel", "iterations", "evaluations"] {
                        assert_eq!(r1[key], report[key], "case {c}: {key} on {threads} threads");
                    }
                }
            }
        }
    }
}
