//! The pictures `gersho run` and `gersho eval --out` write, rendered to pixels (resvg) and
//! looked at: cells filled where the sites are, the defect cell grey, the periodic rectangle
//! filled to its corners, the energy curves and the histogram bars drawn; and the OBJ mesh
//! valid and counter-clockwise.

use std::path::{Path, PathBuf};
use std::process::Command;

use gersho::core::DVec2;
use gersho::pictures::{viridis, Frame, DEFECT_GREY};
use gersho::tessellation::Tessellation;
use gersho::{DensityKind, DomainSpec};
use resvg::tiny_skia::Pixmap;

fn gersho() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gersho"))
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gersho-pictures-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) {
    let o = gersho().args(args).output().unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Renders an SVG file (without fonts: the text is not what is checked) and saves the PNG
/// beside it, so a failing test leaves something to look at.
fn render(path: &Path) -> Pixmap {
    let data = std::fs::read(path).unwrap();
    let tree = resvg::usvg::Tree::from_data(&data, &resvg::usvg::Options::default())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let size = tree.size().to_int_size();
    let mut pixmap = Pixmap::new(size.width(), size.height()).unwrap();
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::default(),
        &mut pixmap.as_mut(),
    );
    pixmap.save_png(path.with_extension("png")).unwrap();
    pixmap
}

fn rgb(p: &Pixmap, (x, y): (f64, f64)) -> [u8; 3] {
    let c = p
        .pixel(x.round() as u32, y.round() as u32)
        .unwrap_or_else(|| panic!("({x}, {y}) is off the picture"));
    [c.red(), c.green(), c.blue()]
}

fn distance(a: [u8; 3], b: [u8; 3]) -> i32 {
    (0..3)
        .map(|k| (a[k] as i32 - b[k] as i32).abs())
        .max()
        .unwrap()
}

/// Distance to the nearest colour of the viridis map.
fn off_viridis(c: [u8; 3]) -> i32 {
    (0..=256)
        .map(|k| distance(c, viridis(k as f64 / 256.0)))
        .min()
        .unwrap()
}

const WHITE: [u8; 3] = [255, 255, 255];

/// Pixels of `p` within `tol` of `colour`.
fn count(p: &Pixmap, colour: [u8; 3], tol: i32) -> usize {
    p.pixels()
        .iter()
        .filter(|c| distance([c.red(), c.green(), c.blue()], colour) <= tol)
        .count()
}

fn read_sites(path: &Path) -> Vec<f64> {
    gersho::sites_io::read_sites(path).unwrap()
}

/// Every face of an OBJ text indexes its vertices (1-based) counter-clockwise; returns the
/// number of faces.
fn check_obj(text: &str) -> usize {
    let (mut v, mut faces) = (Vec::new(), 0);
    for line in text.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["v", x, y, "0"] => v.push(DVec2::new(x.parse().unwrap(), y.parse().unwrap())),
            ["f", a, b, c] => {
                let k = |s: &str| {
                    let k: usize = s.parse().unwrap();
                    assert!(k >= 1 && k <= v.len(), "{line}: index out of range");
                    v[k - 1]
                };
                let (a, b, c) = (k(a), k(b), k(c));
                assert!(
                    (b - a).perp_dot(c - a) > 0.0,
                    "{line}: not counter-clockwise"
                );
                faces += 1;
            }
            [c, ..] if c.starts_with('#') => {}
            [] => {}
            _ => panic!("not OBJ: {line}"),
        }
    }
    faces
}

/// A triangular lattice in the unit square (spacing 1/8) with one extra site near the centre
/// of a lattice triangle (off it: at the centre the next ring's bisectors pass through the
/// cell's corners): that site's cell has fewer than six sides, an interior defect.
fn lattice_with_a_defect() -> (Vec<f64>, usize) {
    let a = 0.125;
    let h = a * 3f64.sqrt() / 2.0;
    let mut sites = Vec::new();
    let mut row = 0;
    while 0.06 + row as f64 * h < 1.0 {
        let y = 0.06 + row as f64 * h;
        let mut x = 0.06 + if row % 2 == 1 { a / 2.0 } else { 0.0 };
        while x < 1.0 {
            sites.extend([x, y]);
            x += a;
        }
        row += 1;
    }
    // Rows 3 and 4: (0.06 + 3a, y3), (0.06 + 4a, y3) and (0.06 + 3.5a, y4).
    let (y3, y4) = (0.06 + 3.0 * h, 0.06 + 4.0 * h);
    let c = DVec2::new(0.06 + 3.5 * a + 0.004, (2.0 * y3 + y4) / 3.0 - 0.003);
    sites.extend([c.x, c.y]);
    (sites.clone(), sites.len() / 2 - 1)
}

#[test]
fn eval_pictures_show_energies_and_grey_the_defect_cell() {
    let dir = temp("eval");
    let (sites, defect) = lattice_with_a_defect();
    let csv = dir.join("sites.csv");
    std::fs::write(&csv, gersho::sites_io::format_sites(&sites)).unwrap();
    let out = dir.join("out");
    run(&[
        "eval",
        "--domain",
        "unit",
        csv.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let spec = DomainSpec::parse("unit").unwrap();
    let t = Tessellation::capture(&spec.domain(), DensityKind::Uniform, &sites).unwrap();
    assert!(
        t.cells[defect].is_defect(),
        "valence {}",
        t.cells[defect].valence
    );
    let frame = Frame::of(&t);
    let cells = render(&out.join("cells.svg"));
    assert_eq!(
        (cells.width() as f64, cells.height() as f64),
        frame.page(),
        "the page is the frame's"
    );
    // Inside the defect cell, beside its dot: grey.
    let site = t.cells[defect].site;
    let beside = frame.px(site + DVec2::new(0.02, 0.0));
    assert!(
        distance(rgb(&cells, beside), DEFECT_GREY) <= 2,
        "defect cell drawn {:?}",
        rgb(&cells, beside)
    );
    // At the site itself: the black dot.
    assert!(distance(rgb(&cells, frame.px(site)), [0, 0, 0]) <= 30);
    // Every regular interior cell is a viridis colour, not white and not grey.
    let mut regular = 0;
    for c in t.cells.iter().filter(|c| c.interior && c.valence == 6) {
        let px = rgb(&cells, frame.px(c.site + DVec2::new(0.025, 0.0)));
        assert!(off_viridis(px) <= 3, "{:?} drawn {px:?}", c.site);
        regular += 1;
    }
    assert!(regular >= 20, "{regular} regular cells");
    // Outside the domain (the margin) stays white; ∂Ω is outlined in black.
    assert_eq!(rgb(&cells, (5.0, 5.0)), WHITE);
    let edge = frame.px(DVec2::new(0.5, 0.0));
    assert!(
        distance(rgb(&cells, edge), [0, 0, 0]) <= 100,
        "{:?}",
        rgb(&cells, edge)
    );
    // The colour bar spans the whole map.
    assert!(count(&cells, viridis(0.0), 8) > 20 && count(&cells, viridis(1.0), 8) > 20);

    let angles = render(&out.join("angles.svg"));
    // The 55–60° bar of the lattice's equilateral triangles fills the plot's height (51 × 350
    // pixels).
    assert!(count(&angles, [0x3b, 0x52, 0x8b], 4) > 15_000);
    let obj = std::fs::read_to_string(out.join("dual.obj")).unwrap();
    assert_eq!(check_obj(&obj), t.triangles.len());
    assert!(t.triangles.len() > 100);
    assert!(!out.join("energy.svg").exists(), "eval has no trace");
}

#[test]
fn mcm_run_writes_all_pictures_and_a_valid_mesh() {
    let dir = temp("mcm");
    let out = dir.join("out");
    run(&[
        "run",
        "--domain",
        "oct",
        "--n",
        "120",
        "--method",
        "mcm",
        "--k",
        "6",
        "--out",
        out.to_str().unwrap(),
    ]);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let files = report["files"].as_array().unwrap();
    for name in ["cells.svg", "energy.svg", "angles.svg", "dual.obj"] {
        assert!(files.iter().any(|f| f == name), "report lists {name}");
    }
    let sites = read_sites(&out.join("sites.csv"));
    let spec = DomainSpec::parse("oct").unwrap();
    let t = Tessellation::capture(&spec.domain(), DensityKind::Uniform, &sites).unwrap();
    let frame = Frame::of(&t);
    let cells = render(&out.join("cells.svg"));
    let spacing = (t.evaluation.area / 120.0).sqrt();
    for c in &t.cells {
        let px = rgb(&cells, frame.px(c.site + DVec2::new(0.25 * spacing, 0.0)));
        let grey = distance(px, DEFECT_GREY) <= 2;
        assert!(
            grey == c.is_defect() && (grey || off_viridis(px) <= 3),
            "cell of {:?} drawn {px:?}",
            c.site
        );
    }
    // The octagon's corners lie outside the box's corners: those stay white.
    let corner = frame.px(t.bounding_box.min + DVec2::splat(0.05));
    assert_eq!(rgb(&cells, corner), WHITE);

    let energy = render(&out.join("energy.svg"));
    // The best-so-far staircase (dark purple; the legend's sample is 60 pixels of it).
    assert!(count(&energy, [0x44, 0x01, 0x54], 10) > 300);
    let angles = render(&out.join("angles.svg"));
    assert!(count(&angles, [0x3b, 0x52, 0x8b], 4) > 5_000);
    let obj = std::fs::read_to_string(out.join("dual.obj")).unwrap();
    assert_eq!(check_obj(&obj), t.triangles.len());
}

#[test]
fn periodic_cells_fill_the_rectangle_to_its_corners() {
    let dir = temp("periodic");
    let out = dir.join("out");
    run(&[
        "run",
        "--domain",
        "periodic:1.5x1",
        "--n",
        "60",
        "--out",
        out.to_str().unwrap(),
    ]);
    let sites = read_sites(&out.join("sites.csv"));
    let spec = DomainSpec::parse("periodic:1.5x1").unwrap();
    let t = Tessellation::capture(&spec.domain(), DensityKind::Uniform, &sites).unwrap();
    let frame = Frame::of(&t);
    let cells = render(&out.join("cells.svg"));
    // Cells reaching past one side are drawn again at the other: no gap anywhere inside,
    // nothing outside (the clip path).
    for (x, y) in [
        (0.003, 0.003),
        (1.497, 0.003),
        (0.003, 0.997),
        (1.497, 0.997),
        (0.75, 0.5),
    ] {
        let px = rgb(&cells, frame.px(DVec2::new(x, y)));
        assert_ne!(px, WHITE, "({x}, {y}) left empty");
    }
    for (x, y) in [(-0.01, 0.5), (1.51, 0.5), (0.75, -0.01), (0.75, 1.01)] {
        assert_eq!(rgb(&cells, frame.px(DVec2::new(x, y))), WHITE, "({x}, {y})");
    }
    // The torus has 2n dual triangles; seams use image vertices, all counter-clockwise.
    let obj = std::fs::read_to_string(out.join("dual.obj")).unwrap();
    assert_eq!(check_obj(&obj), 120);
    // A local run plots its energy per iteration.
    let energy = render(&out.join("energy.svg"));
    assert!(count(&energy, [0x3b, 0x52, 0x8b], 10) > 300);
}

#[test]
fn no_pictures_skips_the_svgs_but_not_the_mesh() {
    let dir = temp("nopic");
    let out = dir.join("out");
    run(&[
        "run",
        "--n",
        "50",
        "--no-pictures",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(out.join("dual.obj").exists() && out.join("report.json").exists());
    for name in ["cells.svg", "energy.svg", "angles.svg"] {
        assert!(!out.join(name).exists(), "{name} written");
    }
}
