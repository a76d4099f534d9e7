//! `--density image:FILE`, run as a user would: a dark disc on white pulls the sites into the
//! disc, a PGM and a PNG of the same picture give the same run bit for bit, and a damaged file
//! is a clean error that writes nothing.

use std::path::{Path, PathBuf};
use std::process::Command;

fn gersho() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gersho"))
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gersho-image-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const SIZE: usize = 32;
/// The disc: centre (0.5, 0.35) from the picture's top-left corner, radius 0.25.
const CENTRE: (f64, f64) = (0.5, 0.35);
const RADIUS: f64 = 0.25;

/// Grey samples (row 0 at the top) of a black disc on white.
fn disc() -> Vec<u8> {
    let mut px = Vec::new();
    for r in 0..SIZE {
        for c in 0..SIZE {
            let (x, y) = (
                (c as f64 + 0.5) / SIZE as f64,
                (r as f64 + 0.5) / SIZE as f64,
            );
            let inside = (x - CENTRE.0).powi(2) + (y - CENTRE.1).powi(2) < RADIUS * RADIUS;
            px.push(if inside { 0 } else { 255 });
        }
    }
    px
}

fn write_pgm(path: &Path, px: &[u8]) {
    let mut bytes = format!("P5\n{SIZE} {SIZE}\n255\n").into_bytes();
    bytes.extend_from_slice(px);
    std::fs::write(path, bytes).unwrap();
}

fn write_png(path: &Path, px: &[u8]) {
    let file = std::fs::File::create(path).unwrap();
    let mut e = png::Encoder::new(std::io::BufWriter::new(file), SIZE as u32, SIZE as u32);
    e.set_color(png::ColorType::Grayscale);
    e.set_depth(png::BitDepth::Eight);
    let mut w = e.write_header().unwrap();
    w.write_image_data(px).unwrap();
    w.finish().unwrap();
}

fn run(density: &str, out: &Path) -> serde_json::Value {
    let o = gersho()
        .args([
            "run",
            "--domain",
            "unit",
            "--n",
            "150",
            "--tol",
            "1e-3",
            // Sampled by ρ: from a uniform start the sites outside have no way into the
            // disc past its edge (a poor local minimum, ~45% inside).
            "--start",
            "density",
            "--no-pictures",
            "--density",
            density,
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap()
}

#[test]
fn sites_gather_in_the_dark_disc_and_pgm_and_png_agree() {
    let dir = temp("disc");
    let (pgm, png) = (dir.join("disc.pgm"), dir.join("disc.png"));
    write_pgm(&pgm, &disc());
    write_png(&png, &disc());
    let spec = format!("image:{}", pgm.display());
    let report = run(&spec, &dir.join("pgm"));
    assert_eq!(report["density"], spec.as_str());
    assert_eq!(report["density_image"]["width"], SIZE);
    assert_eq!(report["density_image"]["epsilon"], 0.01);
    assert!(report["ratio"].is_null(), "R is for ρ ≡ 1 only");
    run(&format!("image:{}", png.display()), &dir.join("png"));
    let a = std::fs::read_to_string(dir.join("pgm/sites.csv")).unwrap();
    let b = std::fs::read_to_string(dir.join("png/sites.csv")).unwrap();
    assert_eq!(a, b, "the same picture gives the same run");

    // The disc covers π/16 ≈ 20% of the square; ρ is 101 times higher there, and a CVT's
    // site density goes like ρ^{1/2}: about 70% of the sites should be inside (85% here: the
    // disc's edge draws sites too). Uniformly, 20% would be.
    let sites = gersho::sites_io::parse_sites(&a).unwrap();
    let n = sites.len() / 2;
    let inside = (0..n)
        .filter(|&i| {
            // The picture's top-left is the square's (0, 1).
            let (x, y) = (sites[2 * i], 1.0 - sites[2 * i + 1]);
            (x - CENTRE.0).powi(2) + (y - CENTRE.1).powi(2) < RADIUS * RADIUS
        })
        .count();
    assert!(
        inside as f64 > 0.6 * n as f64,
        "{inside} of {n} sites in the disc"
    );
}

#[test]
fn damaged_pictures_are_clean_errors_before_any_output() {
    let dir = temp("bad");
    let cases: [(&str, &[u8], &str); 4] = [
        (
            "truncated.pgm",
            b"P5\n4 4\n255\n\x00\x01",
            "truncated picture: 2 of 16",
        ),
        ("magic.pgm", b"P7\n1 1\n255\n\x00", "not a PGM"),
        ("maxval.pgm", b"P2 1 1 70000\n1\n", "maxval 70000"),
        ("empty.pgm", b"P5 0 3 255\n", "empty picture"),
    ];
    for (name, bytes, message) in cases {
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        for command in ["run", "eval"] {
            let out = dir.join(format!("out-{name}-{command}"));
            let mut c = gersho();
            c.arg(command)
                .arg("--density")
                .arg(format!("image:{}", path.display()));
            if command == "eval" {
                c.args(["--random", "10", "--out"]).arg(&out);
            } else {
                c.arg("--out").arg(&out);
            }
            let o = c.output().unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(!o.status.success(), "{name}: {command} succeeded");
            assert!(err.contains(message), "{name}: {err}");
            assert!(!err.contains("panicked"), "{err}");
            assert!(!out.exists(), "{name}: {command} wrote output");
        }
    }
    let missing = gersho()
        .args(["run", "--density", "image:/nonexistent/x.png"])
        .output()
        .unwrap();
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("cannot read the picture"));
}
