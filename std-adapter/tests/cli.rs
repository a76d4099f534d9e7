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
        "min_curvature",
        "min_curvature_converged",
        "curvature_steps",
    ] {
        assert!(report.get(key).is_some(), "report.json lacks {key}");
    }
    assert_eq!(report["termination"], "eps_tolerance");
    assert!(report["eps"].as_f64().unwrap() <= 1e-5);
    // A local minimum: no direction of negative curvature.
    assert!(report["min_curvature"].as_f64().unwrap() > 0.0, "{report}");
    assert_eq!(report["min_curvature_converged"], true);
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
    assert_eq!(
        fresh["min_curvature"].as_f64().unwrap().to_bits(),
        report["min_curvature"].as_f64().unwrap().to_bits()
    );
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
    assert_eq!(report["relocation"], 0.0);
    assert_eq!(report["relocations"], 0);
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
        (
            vec!["--checkpoint-every".into(), "1".into()],
            "applies to the global methods",
        ),
        (
            vec![
                "--method".into(),
                "mcm".into(),
                "--checkpoint-every=-1".into(),
            ],
            "--checkpoint-every must be",
        ),
        (
            vec!["--method".into(), "mcm".into(), "--relocation=1.5".into()],
            "must be a probability",
        ),
        (
            vec![
                "--method".into(),
                "multistart".into(),
                "--relocation=0.5".into(),
            ],
            "mcm and descent only",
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

/// Writes the 8 × 8 square lattice of `unit` (a centroidal saddle) into `dir/square.csv`.
fn square_lattice_file(dir: &std::path::Path) -> PathBuf {
    let f = dir.join("square.csv");
    let k = 8;
    let at = |j: usize| (j as f64 + 0.5) / k as f64;
    let text: String = (0..k * k)
        .map(|i| format!("{},{}\n", at(i / k), at(i % k)))
        .collect();
    std::fs::write(&f, text).unwrap();
    f
}

/// `gersho eval` tells a centroidal saddle from a minimum: the square lattice in `unit` has
/// ε at rounding level and negative curvature; `--curvature-steps 0` skips the check.
#[test]
fn eval_reports_the_lowest_curvature() {
    let dir = temp("curvature");
    let f = square_lattice_file(&dir);
    let eval = |extra: &[&str]| {
        let o = gersho()
            .args(["eval", "--domain", "unit"])
            .args(extra)
            .arg(&f)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        json_of(&String::from_utf8_lossy(&o.stdout))
    };
    let line = eval(&[]);
    assert!(line["eps"].as_f64().unwrap() < 1e-12, "{line}");
    assert!(line["min_curvature"].as_f64().unwrap() < -0.1, "{line}");
    assert_eq!(line["min_curvature_converged"], true);
    assert!(line["curvature_steps"].as_u64().unwrap() > 0);
    let skipped = eval(&["--curvature-steps", "0"]);
    assert!(skipped["min_curvature"].is_null() && skipped["curvature_steps"].is_null());
    std::fs::remove_dir_all(&dir).ok();
}

/// `gersho run --second-order` leaves the square lattice, where L-BFGS stops at once, for a
/// lower minimum with no negative curvature; the global methods refuse it.
#[test]
fn run_second_order_escapes_a_saddle() {
    let dir = temp("second-order");
    let f = square_lattice_file(&dir);
    let run = |extra: &[&str], out: &str| {
        gersho()
            .args(["run", "--domain", "unit", "--init"])
            .arg(&f)
            .args(["--no-pictures", "--out"])
            .arg(dir.join(out))
            .args(extra)
            .output()
            .unwrap()
    };
    let o = run(&[], "plain");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let plain = json_of(&std::fs::read_to_string(dir.join("plain/report.json")).unwrap());
    assert!(plain["min_curvature"].as_f64().unwrap() < -0.1, "{plain}");
    assert!(plain.get("second_order").is_none());
    assert!(String::from_utf8_lossy(&o.stdout).contains("not a local minimum"));
    let o = run(&["--second-order"], "escaped");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let escaped = json_of(&std::fs::read_to_string(dir.join("escaped/report.json")).unwrap());
    assert!(
        escaped["second_order"]["escapes"].as_u64().unwrap() >= 1,
        "{escaped}"
    );
    assert_eq!(escaped["second_order"]["escape_failed"], false);
    assert!(
        escaped["min_curvature"].as_f64().unwrap() > 0.0,
        "{escaped}"
    );
    assert!(
        escaped["energy"].as_f64() < plain["energy"].as_f64(),
        "{escaped}"
    );
    assert!(escaped["eps"].as_f64().unwrap() <= 1e-6);
    let o = run(&["--second-order", "--method", "mcm", "--k", "2"], "mcm");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--second-order"));
    assert!(!dir.join("mcm").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// The help text of `gersho ARGS --help`.
fn help_of(path: &[&str]) -> String {
    let o = gersho().args(path).arg("--help").output().unwrap();
    assert!(o.status.success(), "{path:?} --help failed");
    String::from_utf8(o.stdout).unwrap()
}

/// The entries of a help section (`Commands:` or `Options:`): the first word of each entry
/// and its description (the rest of its line and its continuation lines).
fn section(help: &str, title: &str) -> Vec<(String, String)> {
    let mut entries: Vec<(String, String)> = Vec::new();
    let mut inside = false;
    for line in help.lines() {
        if line == title {
            inside = true;
            continue;
        }
        if !inside {
            continue;
        }
        if line.is_empty() || !line.starts_with(' ') {
            break;
        }
        let trimmed = line.trim_start();
        let indent = line.len() - trimmed.len();
        // Entries are indented by 2 (commands, `-h, --help`) or 6 (long options); their
        // continuation lines by 10.
        if indent <= 6 {
            let words: Vec<&str> = trimmed.split_whitespace().collect();
            let (name, skip) = match words.as_slice() {
                [short, long, ..] if short.ends_with(',') => (long.to_string(), 2),
                [first, ..] => (first.to_string(), 1),
                [] => continue,
            };
            // A value name (`<N>`) belongs to the option; the description follows it.
            let rest: Vec<&str> = words[skip..]
                .iter()
                .skip_while(|w| w.starts_with('<'))
                .copied()
                .collect();
            let takes_value = words[skip..].first().is_some_and(|w| w.starts_with('<'));
            let name = if takes_value {
                format!("{name}=")
            } else {
                name
            };
            entries.push((name, rest.join(" ")));
        } else if let Some(last) = entries.last_mut() {
            last.1.push(' ');
            last.1.push_str(trimmed);
        }
    }
    entries
}

/// Every subcommand path under `path`, found by walking the help texts.
fn subcommands(path: Vec<&'static str>, all: &mut Vec<Vec<&'static str>>) {
    let help = help_of(&path);
    all.push(path.clone());
    for (name, _) in section(&help, "Commands:") {
        if name == "help" {
            continue;
        }
        let mut sub = path.clone();
        sub.push(Box::leak(name.into_boxed_str()));
        subcommands(sub, all);
    }
}

#[test]
fn every_command_has_complete_help() {
    // The options each subcommand must document ("=" marks an option taking a value).
    let expected: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (vec![], vec![]),
        (
            vec!["run"],
            vec![
                "--domain=",
                "--n=",
                "--density=",
                "--method=",
                "--seed=",
                "--tol=",
                "--tol-grad=",
                "--max-iter=",
                "--k=",
                "--h=",
                "--cooling=",
                "--full",
                "--update-tol-grad=",
                "--update-tol=",
                "--search=",
                "--calibration=",
                "--t0=",
                "--relocation=",
                "--start=",
                "--init=",
                "--out=",
                "--threads=",
                "--no-pictures",
                "--checkpoint-every=",
                "--chains=",
                "--border-updates=",
                "--repair-passes=",
                "--border-band=",
                "--border-tol=",
            ],
        ),
        (vec!["resume"], vec![]),
        (
            vec!["eval"],
            vec![
                "--domain=",
                "--density=",
                "--random=",
                "--seed=",
                "--out=",
                "--no-pictures",
            ],
        ),
        (
            vec!["remesh"],
            vec![
                "--mesh=",
                "--ellipsoid=",
                "--n=",
                "--density=",
                "--method=",
                "--k=",
                "--h=",
                "--seed=",
                "--tol=",
                "--polish-tol=",
                "--threads=",
                "--out=",
            ],
        ),
        (vec!["experiment"], vec![]),
        (vec!["experiment", "list"], vec![]),
        (
            vec!["experiment", "lu-local"],
            vec!["--runs=", "--rows=", "--start=", "--threads=", "--json="],
        ),
        (
            vec!["experiment", "lu-table3"],
            vec![
                "--runs=",
                "--threads=",
                "--search=",
                "--quadrature=",
                "--relocation=",
                "--rows=",
                "--full",
                "--json=",
            ],
        ),
        (
            vec!["experiment", "lu-table2"],
            vec![
                "--runs=",
                "--threads=",
                "--search=",
                "--quadrature=",
                "--relocation=",
                "--cases=",
                "--k=",
                "--json=",
            ],
        ),
        (
            vec!["experiment", "lu-fig11"],
            vec![
                "--runs=",
                "--threads=",
                "--search=",
                "--quadrature=",
                "--relocation=",
                "--case=",
                "--random-starts",
                "--k=",
                "--json=",
            ],
        ),
        (
            vec!["experiment", "lu-fig1"],
            vec![
                "--runs=",
                "--threads=",
                "--search=",
                "--quadrature=",
                "--relocation=",
                "--k=",
                "--json=",
            ],
        ),
        (
            vec!["experiment", "ye-fig7"],
            vec![
                "--domain=",
                "--n=",
                "--runs=",
                "--tries=",
                "--max-energy-rise=",
                "--passes=",
                "--json=",
            ],
        ),
        (
            vec!["experiment", "ye-table1"],
            vec![
                "--sizes=",
                "--runs=",
                "--mcm-k=",
                "--mcm-up-to=",
                "--border-updates=",
                "--threads=",
                "--json=",
            ],
        ),
        (
            vec!["experiment", "lu-fig17"],
            vec![
                "--runs=",
                "--n=",
                "--k=",
                "--subdivisions=",
                "--threads=",
                "--eval-threads=",
                "--json=",
            ],
        ),
        (
            vec!["experiment", "hexpat"],
            vec![
                "--runs=",
                "--threads=",
                "--search=",
                "--quadrature=",
                "--relocation=",
                "--size=",
                "--k=",
                "--json=",
            ],
        ),
        (vec!["bench"], vec![]),
        (
            vec!["bench", "lbfgs"],
            vec![
                "--n=",
                "--tol=",
                "--lloyd-max-iter=",
                "--no-lloyd",
                "--method=",
            ],
        ),
        (
            vec!["bench", "eval"],
            vec!["--n=", "--density=", "--threads=", "--reps="],
        ),
        (
            vec!["bench", "chains"],
            vec!["--n=", "--k=", "--chains=", "--threads=", "--reps="],
        ),
        (
            vec!["bench", "region"],
            vec!["--n=", "--centres=", "--inner="],
        ),
        (
            vec!["bench", "surface"],
            vec!["--n=", "--subdivisions=", "--threads=", "--reps="],
        ),
    ];
    let mut found = Vec::new();
    subcommands(vec![], &mut found);
    let mut listed: Vec<Vec<&str>> = expected.iter().map(|(p, _)| p.clone()).collect();
    listed.sort();
    found.sort();
    assert_eq!(found, listed, "the subcommands differ from the test's list");
    for (path, options) in &expected {
        let help = help_of(path);
        assert!(help.contains("Usage: gersho"), "{path:?}: {help}");
        let entries = section(&help, "Options:");
        for option in options {
            assert!(
                entries.iter().any(|(name, _)| name == option),
                "{path:?} --help does not mention {option}:\n{help}"
            );
        }
        for (name, doc) in &entries {
            assert!(
                !doc.trim().is_empty(),
                "{path:?}: {name} has no description"
            );
            // Every option with a value says what it defaults to.
            if name.ends_with('=') {
                assert!(
                    doc.to_lowercase().contains("default"),
                    "{path:?}: {name} does not give its default: {doc}"
                );
            }
        }
    }
}

#[test]
fn experiment_list_names_every_preset_with_a_command_that_parses() {
    let o = gersho().args(["experiment", "list"]).output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    let presets: Vec<String> = section(&help_of(&["experiment"]), "Commands:")
        .into_iter()
        .map(|(name, _)| name)
        .filter(|n| n != "help" && n != "list")
        .collect();
    assert_eq!(presets.len(), 9, "{presets:?}");
    let commands: Vec<&str> = text
        .lines()
        .filter_map(|l| l.trim_start().strip_prefix("gersho "))
        .collect();
    for p in &presets {
        assert!(
            text.lines().any(|l| l.starts_with(&format!("{p}: "))),
            "experiment list lacks {p}:\n{text}"
        );
        assert!(
            commands
                .iter()
                .any(|c| c.starts_with(&format!("experiment {p} "))),
            "experiment list gives no command for {p}"
        );
    }
    for table in [
        "Table 3",
        "Table 2",
        "Fig. 11",
        "Fig. 12",
        "Fig. 13",
        "Figs. 9–10",
        "Fig. 1:",
        "Fig. 17:",
    ] {
        assert!(
            text.contains(table),
            "experiment list does not reproduce {table}"
        );
    }
    for (line, command) in text.lines().zip(text.lines().skip(1)) {
        let Some(command) = command.trim_start().strip_prefix("gersho ") else {
            continue;
        };
        let args: Vec<&str> = command.split_whitespace().collect();
        // clap reads the arguments in order, so an unknown option or a malformed value
        // before `--help` is an error: the command parses.
        let o = gersho().args(&args).arg("--help").output().unwrap();
        assert!(
            o.status.success(),
            "{command}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        if line.contains("(variant)") {
            continue;
        }
        // A default preset spells out the subcommand's own defaults.
        let options = section(&String::from_utf8(o.stdout).unwrap(), "Options:");
        for pair in args[2..].windows(2) {
            let (Some(name), value) = (pair[0].strip_prefix("--"), pair[1]) else {
                continue;
            };
            if value.starts_with("--") {
                continue;
            }
            let doc = &options
                .iter()
                .find(|(n, _)| n == &format!("--{name}="))
                .unwrap_or_else(|| panic!("{command}: --{name} is not an option"))
                .1;
            if let Some(d) = doc.split("[default: ").nth(1) {
                assert_eq!(
                    d.trim_end_matches(']'),
                    value,
                    "{command}: --{name} is not the default"
                );
            }
        }
    }
}

/// Waits for `child` at most `secs` seconds (a hung run fails the test instead of hanging it).
fn wait_for(child: &mut std::process::Child, secs: u64) -> std::process::ExitStatus {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(secs);
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            panic!("the run did not end within {secs} s");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

#[test]
fn without_a_terminal_a_run_draws_no_progress() {
    let dir = temp("quiet");
    let o = gersho()
        .args([
            "run", "--domain", "sq1", "--n", "30", "--method", "mcm", "--k", "5", "--out",
        ])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(
        o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn ctrl_c_stops_a_run_and_writes_its_best_so_far() {
    let dir = temp("sigint");
    let out = dir.join("out");
    let mut child = gersho()
        .args([
            "run", "--domain", "sq1", "--n", "40", "--method", "mcm", "--k", "100000", "--out",
        ])
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1000));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = wait_for(&mut child, 60);
    assert_eq!(status.code(), Some(130), "exit status {status:?}");
    let report = json_of(&std::fs::read_to_string(out.join("report.json")).unwrap());
    assert_eq!(report["interrupted"], true);
    let updates = report["updates"].as_u64().unwrap();
    assert!(updates > 0 && updates < 100_000, "{updates} updates");
    // The best so far was still polished, and the written sites are what the report says.
    assert!(report["grad_rel"].as_f64().unwrap() <= 1e-11);
    let e = gersho()
        .args(["eval", "--domain", "sq1"])
        .arg(out.join("sites.csv"))
        .output()
        .unwrap();
    assert!(e.status.success());
    let fresh = json_of(&String::from_utf8_lossy(&e.stdout));
    assert_eq!(fresh["n"], 40);
    assert_eq!(fresh["energy"], report["energy"]);
    let trace = std::fs::read_to_string(out.join("energy.csv")).unwrap();
    assert_eq!(trace.lines().count() as u64, updates + 1);
    std::fs::remove_dir_all(&dir).ok();
}

/// Starts `gersho experiment ARGS --json FILE`, sends SIGINT after `after_ms`, and returns
/// its exit status, stdout and the JSON file.
fn interrupt_experiment(
    name: &str,
    args: &[&str],
    after_ms: u64,
) -> (std::process::ExitStatus, String, serde_json::Value) {
    let dir = temp(name);
    let json = dir.join("runs.json");
    let mut child = gersho()
        .arg("experiment")
        .args(args)
        .arg("--json")
        .arg(&json)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(after_ms));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = wait_for(&mut child, 120);
    let mut stdout = String::new();
    std::io::Read::read_to_string(&mut child.stdout.take().unwrap(), &mut stdout).unwrap();
    let text = std::fs::read_to_string(&json)
        .unwrap_or_else(|e| panic!("{name}: no JSON file after Ctrl-C ({e}); stdout:\n{stdout}"));
    std::fs::remove_dir_all(&dir).ok();
    (status, stdout, json_of(&text))
}

#[test]
fn ctrl_c_stops_an_experiment_and_writes_the_runs_finished() {
    // A global preset: far more runs than can end before the signal, each of 5 updates.
    let (status, stdout, report) = interrupt_experiment(
        "sigint-table2",
        &[
            "lu-table2",
            "--cases",
            "sq1",
            "--k",
            "5",
            "--runs",
            "100000",
            "--threads",
            "2",
        ],
        2500,
    );
    assert_eq!(status.code(), Some(130), "exit status {status:?}: {stdout}");
    assert_eq!(report["experiment"], "lu-table2");
    assert_eq!(report["interrupted"], true);
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 1, "{stdout}");
    let runs = rows[0]["runs"].as_array().unwrap();
    assert!(
        !runs.is_empty() && runs.len() < 100_000,
        "{} runs",
        runs.len()
    );
    // Only finished runs: every one has all its updates and its polished minimiser, and the
    // row's mean is theirs.
    for r in runs {
        assert_eq!(r["best_trace"].as_array().unwrap().len(), 5, "{r}");
        assert!(r["grad_rel"].as_f64().unwrap() <= 1e-11, "{r}");
    }
    let mean = runs
        .iter()
        .map(|r| r["energy"].as_f64().unwrap())
        .sum::<f64>()
        / runs.len() as f64;
    assert!((rows[0]["mean"].as_f64().unwrap() - mean).abs() <= 1e-15 * mean);
    assert!(stdout.contains("interrupted"), "{stdout}");
    assert!(
        stdout
            .lines()
            .any(|l| l.trim_start().starts_with("sq1     5 |")),
        "{stdout}"
    );

    // A local preset (lu-local, row 1: L-BFGS to ‖g‖/‖X‖ ≤ 1e-12 from each seed).
    let (status, stdout, report) = interrupt_experiment(
        "sigint-local",
        &["lu-local", "--rows", "1,2", "--runs", "100000"],
        2500,
    );
    assert_eq!(status.code(), Some(130), "exit status {status:?}: {stdout}");
    assert_eq!(report["interrupted"], true);
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(
        rows.len(),
        1,
        "the second row started after Ctrl-C: {stdout}"
    );
    let runs = rows[0]["runs"].as_array().unwrap();
    assert!(
        !runs.is_empty() && runs.len() < 100_000,
        "{} runs",
        runs.len()
    );
    for r in runs {
        assert_ne!(r["termination"], "interrupted", "{r}");
    }
}

#[test]
fn a_killed_run_resumed_from_its_checkpoint_ends_with_the_same_bits() {
    let dir = temp("resume");
    let args = [
        "run", "--domain", "sq1", "--n", "40", "--method", "mcm", "--k", "400", "--seed", "9",
    ];
    let straight = dir.join("straight");
    let o = gersho()
        .args(args)
        .arg("--out")
        .arg(&straight)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!straight.join("checkpoint.json").exists());
    // Checkpoints after every update; the run is killed (SIGKILL: no chance to clean up)
    // once one has been written past the start.
    let killed = dir.join("killed");
    let mut child = gersho()
        .args(args)
        .args(["--checkpoint-every", "0", "--out"])
        .arg(&killed)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let checkpoint = killed.join("checkpoint.json");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let saved_at = loop {
        if let Ok(text) = std::fs::read_to_string(&checkpoint) {
            let updates = json_of(&text)["state"]["updates"].as_u64().unwrap();
            if updates > 0 {
                break updates;
            }
        }
        assert!(
            std::time::Instant::now() < deadline,
            "no checkpoint written"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    };
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(saved_at < 400);
    assert!(
        !killed.join("report.json").exists(),
        "the run ended before it was killed: nothing was resumed"
    );
    let o = gersho().arg("resume").arg(&killed).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["sites.csv", "energy.csv"] {
        assert_eq!(
            std::fs::read(straight.join(f)).unwrap(),
            std::fs::read(killed.join(f)).unwrap(),
            "{f} differs from the uninterrupted run's"
        );
    }
    let a = json_of(&std::fs::read_to_string(straight.join("report.json")).unwrap());
    let mut b = json_of(&std::fs::read_to_string(killed.join("report.json")).unwrap());
    b["wall_s"] = a["wall_s"].clone();
    assert_eq!(a, b, "the reports differ beyond the wall time");
    // A finished run leaves no checkpoint behind, and there is nothing left to resume.
    assert!(!checkpoint.exists());
    let o = gersho().arg("resume").arg(&killed).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("checkpoint.json"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_damaged_checkpoint_is_a_clear_error() {
    let dir = temp("damaged");
    let out = dir.join("out");
    let o = gersho()
        .args([
            "run",
            "--domain",
            "sq1",
            "--n",
            "20",
            "--method",
            "descent",
            "--k",
            "3",
            "--checkpoint-every",
            "0",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success());
    // Rebuild a checkpoint the way a crash would leave one, then damage it.
    let cases = [
        ("{", "not a checkpoint"),
        (r#"{"format":"other"}"#, "format"),
        (r#"{"format":"gersho-checkpoint-1"}"#, "lacks 'args'"),
    ];
    for (text, message) in cases {
        std::fs::write(out.join("checkpoint.json"), text).unwrap();
        let o = gersho().arg("resume").arg(&out).output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success());
        assert!(stderr.contains(message), "{text}: {stderr}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_run_stopped_by_ctrl_c_keeps_its_checkpoint_and_resumes_to_the_same_bits() {
    let dir = temp("sigint-resume");
    let args = [
        "run", "--domain", "oct", "--n", "40", "--method", "descent", "--k", "400", "--seed", "4",
    ];
    let straight = dir.join("straight");
    let o = gersho()
        .args(args)
        .arg("--out")
        .arg(&straight)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stopped = dir.join("stopped");
    let mut child = gersho()
        .args(args)
        .args(["--checkpoint-every", "0", "--out"])
        .arg(&stopped)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let checkpoint = stopped.join("checkpoint.json");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !checkpoint.exists() {
        assert!(
            std::time::Instant::now() < deadline,
            "no checkpoint written"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = wait_for(&mut child, 60);
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    assert_eq!(status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("gersho resume"), "{stderr}");
    let report = json_of(&std::fs::read_to_string(stopped.join("report.json")).unwrap());
    assert_eq!(report["interrupted"], true);
    assert!(
        checkpoint.exists(),
        "the interrupted run removed its checkpoint"
    );
    let o = gersho().arg("resume").arg(&stopped).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["sites.csv", "energy.csv"] {
        assert_eq!(
            std::fs::read(straight.join(f)).unwrap(),
            std::fs::read(stopped.join(f)).unwrap(),
            "{f} differs from the uninterrupted run's"
        );
    }
    let report = json_of(&std::fs::read_to_string(stopped.join("report.json")).unwrap());
    assert_eq!(report["interrupted"], false);
    std::fs::remove_dir_all(&dir).ok();
}

/// `--threads 1`, `2` and `4` write byte-identical sites and the same energies (local and
/// global methods, on problems large enough for the cells to be split into jobs).
#[test]
fn thread_count_does_not_change_a_single_bit() {
    let dir = temp("threads");
    let cases: [&[&str]; 4] = [
        &["--domain", "oct", "--n", "3000", "--tol", "1e-4"],
        &[
            "--domain",
            "sq2",
            "--n",
            "900",
            "--method",
            "hybrid",
            "--border-updates",
            "3",
            "--tol",
            "1e-4",
        ],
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
            if report["method"] == "hybrid" {
                assert_eq!(report["border_mcm"]["updates"], 3, "{report}");
                assert!(
                    report["finest_repair"]["steps"].as_u64() > Some(0),
                    "{report}"
                );
            }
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

/// Independent chains: the same bytes on one thread and on two, chain 0 is the single run,
/// and the kept chain is the lowest.
#[test]
fn chains_are_the_same_on_any_thread_count_and_chain_zero_is_the_single_run() {
    let dir = temp("chains");
    let base = [
        "run",
        "--domain",
        "sq1",
        "--n",
        "60",
        "--method",
        "mcm",
        "--k",
        "6",
        "--seed",
        "9",
        "--no-pictures",
    ];
    let run = |extra: &[&str], name: &str| {
        let out = dir.join(name);
        let o = gersho()
            .args(base)
            .args(extra)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (
            std::fs::read(out.join("sites.csv")).unwrap(),
            json_of(&std::fs::read_to_string(out.join("report.json")).unwrap()),
        )
    };
    let (s1, r1) = run(&["--chains", "3", "--threads", "1"], "t1");
    let (s2, r2) = run(&["--chains", "3", "--threads", "2"], "t2");
    assert!(s1 == s2, "sites.csv differs between 1 and 2 threads");
    let energies: Vec<f64> = r2["chains"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["energy"].as_f64().unwrap())
        .collect();
    let e1: Vec<f64> = r1["chains"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["energy"].as_f64().unwrap())
        .collect();
    assert_eq!(energies, e1);
    let best = energies.iter().cloned().fold(f64::INFINITY, f64::min);
    assert_eq!(r1["energy"].as_f64().unwrap(), best);
    let (_, single) = run(&[], "single");
    assert_eq!(
        single["energy"].as_f64().unwrap(),
        e1[0],
        "chain 0 is the single run"
    );
    let o = gersho()
        .args(base)
        .args(["--chains", "2", "--checkpoint-every", "1", "--out"])
        .arg(dir.join("bad"))
        .output()
        .unwrap();
    assert!(!o.status.success());
}

#[test]
fn remesh_writes_a_closed_dual_mesh_and_a_report_a_fresh_evaluation_confirms() {
    let dir = temp("remesh");
    let out = dir.join("out");
    let o = gersho()
        .args([
            "remesh",
            "--ellipsoid",
            "1,0.6,0.4:3",
            "--n",
            "120",
            "--method",
            "mcm",
            "--k",
            "3",
            "--tol",
            "1e-4",
            "--polish-tol",
            "1e-5",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = json_of(&std::fs::read_to_string(out.join("report.json")).unwrap());
    for key in [
        "energy",
        "eps",
        "regular_vertices",
        "local_energy",
        "local_regular_vertices",
        "quality",
        "mcm",
    ] {
        assert!(report.get(key).is_some(), "report.json lacks {key}");
    }
    assert!(report["eps"].as_f64().unwrap() <= 1e-5);
    assert!(report["energy"].as_f64().unwrap() <= report["local_energy"].as_f64().unwrap());
    // The dual mesh reads back as a closed, consistently oriented triangulation of the
    // sites: every directed edge once, and its reverse.
    let text = std::fs::read_to_string(out.join("remesh.obj")).unwrap();
    let mesh = gersho::surface_io::read_obj(&text).unwrap();
    assert_eq!(mesh.vertices.len(), 120);
    assert_eq!(mesh.triangles.len(), 2 * 120 - 4);
    let mut edges = std::collections::BTreeSet::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            assert!(edges.insert((t[k], t[(k + 1) % 3])));
        }
    }
    assert!(edges.iter().all(|&(a, b)| edges.contains(&(b, a))));
    assert_eq!(
        report["quality"]["dual_triangles"].as_u64().unwrap() as usize,
        mesh.triangles.len()
    );
    // The written sites give the reported energy, bit for bit.
    let sites: Vec<f64> = std::fs::read_to_string(out.join("sites.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .flat_map(|l| {
            l.split(',')
                .map(|v| v.parse::<f64>().unwrap())
                .collect::<Vec<_>>()
        })
        .collect();
    let ellipsoid = gersho::surface_io::ellipsoid(1.0, 0.6, 0.4, 3).unwrap();
    // On one thread and on two (the run itself used every core).
    for threads in [1, 2] {
        let (energy, quality) = gersho::remesh::evaluate_sites(
            &ellipsoid,
            gersho::remesh::SurfaceDensity::Uniform,
            None,
            &sites,
            &gersho::Threads::new(threads).unwrap(),
        )
        .unwrap();
        assert_eq!(
            energy.to_bits(),
            report["energy"].as_f64().unwrap().to_bits()
        );
        assert_eq!(
            quality.regular as u64,
            report["regular_vertices"].as_u64().unwrap()
        );
    }
    for f in ["angles.svg", "remesh.svg"] {
        assert!(std::fs::read_to_string(out.join(f))
            .unwrap()
            .starts_with("<svg"));
    }
}

/// `gersho remesh --threads 1`, `2` and `4` write the same bytes: every file, and the report
/// but for its wall time (L-BFGS and MCM, a mesh of 20 chunks of triangles).
#[test]
fn remesh_thread_count_does_not_change_a_single_bit() {
    let dir = temp("remesh-threads");
    let mut first: Option<Vec<Vec<u8>>> = None;
    for threads in ["1", "2", "4"] {
        let out = dir.join(format!("t{threads}"));
        let o = gersho()
            .args([
                "remesh",
                "--ellipsoid",
                "1,0.6,0.4:3",
                "--n",
                "300",
                "--density",
                "curvature3",
                "--method",
                "mcm",
                "--k",
                "2",
                "--tol",
                "1e-4",
                "--polish-tol",
                "1e-4",
                "--threads",
                threads,
                "--out",
            ])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let mut files: Vec<Vec<u8>> = ["sites.csv", "remesh.obj", "angles.svg", "remesh.svg"]
            .iter()
            .map(|f| std::fs::read(out.join(f)).unwrap())
            .collect();
        let mut report = json_of(&std::fs::read_to_string(out.join("report.json")).unwrap());
        assert!(report["mcm"]["evaluations"].as_u64() > Some(0), "{report}");
        report["wall_s"] = serde_json::Value::Null;
        files.push(report.to_string().into_bytes());
        match &first {
            None => first = Some(files),
            Some(f) => {
                for (k, (a, b)) in f.iter().zip(&files).enumerate() {
                    assert!(a == b, "file {k} differs on {threads} threads");
                }
            }
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn remesh_rejects_bad_meshes_and_arguments_with_a_message_and_no_output() {
    let dir = temp("remesh-bad");
    let cases: Vec<(&str, Vec<&str>, &str)> = vec![
        ("malformed", vec![], "v 0 0 0\nv 1 0 zero\nf 1 2 3\n"),
        (
            "non-manifold",
            vec![],
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 0 -1 0\nf 1 2 3\nf 2 1 4\nf 1 2 5\n",
        ),
        (
            "flipped",
            vec![],
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n",
        ),
        ("few-sites", vec!["--n", "3"], ""),
        ("bad-density", vec!["--density", "rho1"], ""),
        ("bad-method", vec!["--method", "lloyd"], ""),
        ("bad-ellipsoid", vec!["--ellipsoid", "1,0.6:5"], ""),
        ("flat-ellipsoid", vec!["--ellipsoid", "1,0,0.4:2"], ""),
    ];
    for (name, args, obj) in cases {
        let out = dir.join(name);
        let mut c = gersho();
        c.arg("remesh").args(&args).arg("--out").arg(&out);
        if !obj.is_empty() {
            let path = dir.join(format!("{name}.obj"));
            std::fs::write(&path, obj).unwrap();
            c.arg("--mesh").arg(&path);
        }
        let o = c.output().unwrap();
        assert!(!o.status.success(), "{name} succeeded");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !err.trim().is_empty() && !err.contains("panicked"),
            "{name}: {err}"
        );
        assert!(!out.exists(), "{name} left an output directory");
    }
}

#[test]
fn ye_fig7_counts_defects_after_the_repair_and_after_the_whole_hybrid() {
    let dir = temp("ye-fig7");
    let json = dir.join("ye-fig7.json");
    let o = gersho()
        .args([
            "experiment",
            "ye-fig7",
            "--n",
            "400",
            "--runs",
            "1",
            "--passes",
            "1",
            "--json",
        ])
        .arg(&json)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = json_of(&std::fs::read_to_string(&json).unwrap());
    let run = &report["runs"][0];
    let count = |v: &serde_json::Value| v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"));
    // Every site of the torus is interior: defects and regular sites make up all of them,
    // before and after the repair and after the hybrid.
    for (defects, regular, interior) in [
        (
            &run["defects_before"],
            &run["regular_before"],
            &run["interior_before"],
        ),
        (
            &run["defects_after"],
            &run["regular_after"],
            &run["interior_after"],
        ),
        (
            &run["hybrid"]["defects"],
            &run["hybrid"]["regular"],
            &run["hybrid"]["interior"],
        ),
    ] {
        assert_eq!(count(defects) + count(regular), 400);
        assert_eq!(count(interior), 400);
    }
    // The hybrid's figures are its own run's: its report's last repair ends where its
    // finest level was before the border stage (none on the torus) and the polish.
    let hybrid = &run["hybrid"];
    let energy = hybrid["energy"].as_f64().unwrap();
    let ratio = energy * 400.0 / (5.0 * 3f64.sqrt() / 8.0 * (2.0 / (3.0 * 3f64.sqrt())).powi(2));
    assert!((1.0..1.05).contains(&ratio), "R = {ratio}");
    let finest = &hybrid["report"]["finest_repair"];
    assert!(count(&finest["undone"]) <= 1);
    assert!(finest["energy_before"].as_f64().unwrap() >= energy * (1.0 - 1e-12));
}

#[test]
fn experiments_reject_a_bad_quadrature_rule_with_a_message_and_no_output() {
    let dir = temp("bad-quadrature");
    let json = dir.join("table.json");
    for (rule, says) in [
        ("0", "order"),
        ("17", "order"),
        ("x", "whole number"),
        ("4:0", "reach"),
        ("4:-1", "reach"),
        ("4:nan", "reach"),
        ("4:y", "number or inf"),
    ] {
        let o = gersho()
            .args(["experiment", "lu-table3", "--rows", "6", "--runs", "1"])
            .args(["--quadrature", rule, "--json"])
            .arg(&json)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "--quadrature {rule} was accepted");
        assert!(err.contains(says), "--quadrature {rule}: {err}");
        assert!(
            !json.exists(),
            "--quadrature {rule} wrote {}",
            json.display()
        );
    }
}
