//! The surface pieces of the std adapter: OBJ files read (every face form, every error with
//! its line, no panic on garbage) and written bit-exactly, the test ellipsoids (counts,
//! orientation, closedness, curvature, area) and their pictures rendered with resvg.

use gersho::core::DVec3;
use std::collections::BTreeMap;
use std::f64::consts::PI;

use gersho::surface_io::{
    ellipsoid, ellipsoid_area, ellipsoid_gaussian_curvature, read_obj, read_obj_file, surface_svg,
    valence_colour, vertex_valences, write_obj, EllipsoidError, ObjError, ObjFileError,
    TriangleMesh, View, MAX_SUBDIVISIONS, VALENCE_5_BLUE, VALENCE_7_RED, VALENCE_OTHER_ORANGE,
};
use rand_core::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use resvg::tiny_skia::Pixmap;

fn corners(m: &TriangleMesh, t: [u32; 3]) -> [DVec3; 3] {
    t.map(|i| DVec3::from(m.vertices[i as usize]))
}

// ---------------------------------------------------------------------------------------------
// Reading OBJ
// ---------------------------------------------------------------------------------------------

const SQUARE: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n";

#[test]
fn obj_reads_every_face_vertex_form() {
    let text = format!(
        "{SQUARE}vt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n\
         f 1 2 3\nf 1/1 2/2 3/3\nf 1/1/1 2/2/1 3/3/1\nf 1//1 2//1 3//1\n"
    );
    let m = read_obj(&text).unwrap();
    assert_eq!(m.vertices.len(), 4);
    assert_eq!(m.triangles, vec![[0, 1, 2]; 4]);
}

#[test]
fn obj_negative_indices_count_back_from_the_last_vertex_above() {
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 0 0 1\nf -4 -3/-1 -1//-2\n";
    let m = read_obj(text).unwrap();
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 1, 3]]);
}

#[test]
fn obj_polygons_are_fan_triangulated_from_their_first_vertex() {
    let text = format!("{SQUARE}v 0.5 1.5 0\nf 1 2 3 4\nf 4 3 5\nf 2 3 5 4 1\n");
    let m = read_obj(&text).unwrap();
    assert_eq!(
        m.triangles,
        vec![
            [0, 1, 2],
            [0, 2, 3],
            [3, 2, 4],
            [1, 2, 4],
            [1, 4, 3],
            [1, 3, 0]
        ]
    );
    // The quad keeps its orientation: both triangles counter-clockwise seen from +z.
    for &t in &m.triangles[..2] {
        let [a, b, c] = corners(&m, t);
        assert!((b - a).cross(c - a).z > 0.0);
    }
}

#[test]
fn obj_ignores_other_statements_comments_blank_lines_and_crlf() {
    let text = "# a comment\r\nmtllib a.mtl\r\no thing\r\ng group\r\ns 1\r\nusemtl red\r\n\r\n\
                v 0 0 0 # trailing comment\r\n  v\t1 0 0\r\nv 0 1 0 1\r\nv 0 0 1 0.5 0.5 0.5\r\n\
                vn 0 0 1\r\nvt 0 0\r\nvp 0.5\r\nl 1 2\r\ncurv 0 1 1 2\r\nwhatever 1 2 3\r\n\
                f 1 2 3\r\nf 1 3 4 # and so on\r\n";
    let m = read_obj(text).unwrap();
    assert_eq!(
        m.vertices,
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0]
        ]
    );
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
}

#[test]
fn obj_leading_byte_order_mark_is_skipped() {
    let m = read_obj(&format!("\u{feff}{SQUARE}f 1 2 3\n")).unwrap();
    assert_eq!(m.vertices.len(), 4);
    assert_eq!(m.triangles, vec![[0, 1, 2]]);
}

#[test]
fn obj_errors_name_their_line() {
    let f = "f 1 2 3\n";
    let cases: Vec<(String, ObjError)> = vec![
        (
            format!("{SQUARE}v 1 x 0\n{f}"),
            ObjError::MalformedNumber {
                line: 5,
                token: "x".into(),
            },
        ),
        (
            format!("v 1 2 3\nv 1e999 0 0\n{f}"),
            ObjError::NonFiniteCoordinate {
                line: 2,
                token: "1e999".into(),
            },
        ),
        (
            "v nan 0 0\n".into(),
            ObjError::NonFiniteCoordinate {
                line: 1,
                token: "nan".into(),
            },
        ),
        (
            "v 1 2\n".into(),
            ObjError::VertexArity { line: 1, count: 2 },
        ),
        (
            "v 1 2 3 4 5\n".into(),
            ObjError::VertexArity { line: 1, count: 5 },
        ),
        ("v\n".into(), ObjError::VertexArity { line: 1, count: 0 }),
        (
            "\n\nv 1 2 3 2\n".into(),
            ObjError::VertexWeight { line: 3, w: 2.0 },
        ),
        (
            format!("{SQUARE}f 1 2\n"),
            ObjError::TooFewFaceVertices { line: 5, count: 2 },
        ),
        (
            format!("{SQUARE}f\n"),
            ObjError::TooFewFaceVertices { line: 5, count: 0 },
        ),
        (
            format!("{SQUARE}f 0 1 2\n"),
            ObjError::IndexOutOfRange {
                line: 5,
                index: 0,
                vertices: 4,
            },
        ),
        (
            format!("{SQUARE}f 1 2 5\n"),
            ObjError::IndexOutOfRange {
                line: 5,
                index: 5,
                vertices: 4,
            },
        ),
        (
            format!("{SQUARE}f -5 1 2\n"),
            ObjError::IndexOutOfRange {
                line: 5,
                index: -5,
                vertices: 4,
            },
        ),
        (
            // A face may only name vertices defined above it.
            "v 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\n".into(),
            ObjError::IndexOutOfRange {
                line: 3,
                index: 3,
                vertices: 2,
            },
        ),
        (
            format!("{SQUARE}f 1 1 2\n"),
            ObjError::RepeatedVertex { line: 5, vertex: 1 },
        ),
        (
            format!("{SQUARE}f 1 2 3 -2\n"),
            ObjError::RepeatedVertex { line: 5, vertex: 3 },
        ),
        (
            format!("{SQUARE}f 1/2/3/4 2 3\n"),
            ObjError::MalformedFaceVertex {
                line: 5,
                token: "1/2/3/4".into(),
            },
        ),
        (
            format!("{SQUARE}f 1 2 3.0\n"),
            ObjError::MalformedFaceVertex {
                line: 5,
                token: "3.0".into(),
            },
        ),
        (
            format!("{SQUARE}f 1/a 2 3\n"),
            ObjError::MalformedFaceVertex {
                line: 5,
                token: "1/a".into(),
            },
        ),
        (
            format!("{SQUARE}f /1 2 3\n"),
            ObjError::MalformedFaceVertex {
                line: 5,
                token: "/1".into(),
            },
        ),
        ("".into(), ObjError::NoVertices),
        ("# only a comment\r\n\r\n".into(), ObjError::NoVertices),
        (SQUARE.into(), ObjError::NoFaces),
    ];
    for (text, want) in cases {
        let got = read_obj(&text);
        assert_eq!(got, Err(want.clone()), "{text:?}");
        // Every message names the line, when there is one.
        let message = want.to_string();
        match want.line() {
            Some(line) => assert!(message.starts_with(&format!("line {line}: ")), "{message}"),
            None => assert!(!message.starts_with("line"), "{message}"),
        }
    }
}

#[test]
fn obj_error_messages_say_what_is_wrong() {
    let e = read_obj(&format!("{SQUARE}f 1 2 9\n")).unwrap_err();
    assert_eq!(
        e.to_string(),
        "line 5: vertex index 9 is out of range: 4 vertices are defined above the face"
    );
    let e = read_obj(&format!("{SQUARE}f 0 1 2\n")).unwrap_err();
    assert!(e.to_string().contains("start at 1"), "{e}");
    let e = read_obj("v 0 0 0 0\n").unwrap_err();
    assert!(e.to_string().contains("w = 0"), "{e}");
    // A long garbage token is shortened in the message.
    let long = "x".repeat(10_000);
    let e = read_obj(&format!("v {long} 0 0\n")).unwrap_err();
    assert!(e.to_string().len() < 200, "{e}");
}

#[test]
fn obj_huge_indices_are_out_of_range_or_malformed_not_a_panic() {
    for index in [
        "4294967296",
        "4294967297",
        "9223372036854775807",
        "-9223372036854775808",
        "99999999999999999999999",
        "-99999999999999999999999",
    ] {
        let e = read_obj(&format!("{SQUARE}f 1 2 {index}\n")).unwrap_err();
        assert!(
            matches!(
                e,
                ObjError::IndexOutOfRange { line: 5, .. }
                    | ObjError::MalformedFaceVertex { line: 5, .. }
            ),
            "{index}: {e:?}"
        );
    }
}

/// What every mesh `read_obj` accepts satisfies.
fn check_accepted(m: &TriangleMesh) {
    assert!(!m.vertices.is_empty() && !m.triangles.is_empty());
    assert!(m.vertices.iter().flatten().all(|v| v.is_finite()));
    for &[a, b, c] in &m.triangles {
        assert!((a.max(b).max(c) as usize) < m.vertices.len());
        assert!(a != b && b != c && a != c);
    }
}

#[test]
fn obj_reader_never_panics_on_garbage() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2012);
    let mut accepted = 0;
    // Random bytes: mostly rejected at once.
    for _ in 0..3000 {
        let len = (rng.next_u32() % 200) as usize;
        let mut bytes = vec![0u8; len];
        rng.fill_bytes(&mut bytes);
        if let Ok(m) = read_obj(&String::from_utf8_lossy(&bytes)) {
            check_accepted(&m);
        }
    }
    // Soups of OBJ-like tokens, which get deep into the parser.
    const TOKENS: &[&str] = &[
        "v",
        "f",
        "vt",
        "vn",
        "#",
        " ",
        " ",
        " ",
        "\t",
        "\n",
        "\n",
        "\r\n",
        "\r",
        "1",
        "2",
        "3",
        "-1",
        "-2",
        "0",
        "-0",
        "0.5",
        "1e999",
        "nan",
        "inf",
        "-inf",
        "/",
        "//",
        "1/1",
        "2//3",
        "4294967296",
        "-9223372036854775808",
        "99999999999999999999",
        "x",
        "é",
        "+1",
        ".",
        "1e-320",
    ];
    for _ in 0..4000 {
        let n = rng.next_u32() % 60;
        let text: String = (0..n)
            .map(|_| TOKENS[(rng.next_u32() as usize) % TOKENS.len()])
            .collect();
        if let Ok(m) = read_obj(&text) {
            check_accepted(&m);
            accepted += 1;
        }
    }
    // Well-formed lines with random indices, positive and negative, now and then 0 or out of
    // range: many accepted, many rejected.
    for _ in 0..2000 {
        let n = 3 + rng.next_u32() % 6;
        let mut text = String::new();
        for k in 0..n {
            text.push_str(&format!("v {k} {} 0.5\n", k * k));
        }
        for _ in 0..(1 + rng.next_u32() % 3) {
            text.push('f');
            for _ in 0..(3 + rng.next_u32() % 3) {
                let i = 1 + (rng.next_u32() % n) as i64;
                let i = match rng.next_u32() % 20 {
                    0 => 0,
                    1 => i + n as i64,
                    2..=10 => i - n as i64 - 1,
                    _ => i,
                };
                text.push_str(&format!(" {i}"));
            }
            text.push('\n');
        }
        if let Ok(m) = read_obj(&text) {
            check_accepted(&m);
            accepted += 1;
        }
    }
    assert!(
        accepted > 100,
        "only {accepted} accepted: the soups are too thin"
    );
}

#[test]
fn obj_file_errors_name_the_path() {
    let dir = std::env::temp_dir().join(format!("gersho-surface-io-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let missing = dir.join("missing.obj");
    let e = read_obj_file(&missing).unwrap_err();
    assert!(matches!(e, ObjFileError::Io { .. }), "{e:?}");
    assert!(e.to_string().contains("missing.obj"), "{e}");
    assert!(std::error::Error::source(&e).is_some());

    let bad = dir.join("bad.obj");
    std::fs::write(&bad, format!("{SQUARE}f 1 2 7\n")).unwrap();
    let e = read_obj_file(&bad).unwrap_err();
    assert!(e.to_string().contains("bad.obj: line 5:"), "{e}");

    // Non-UTF-8 bytes in a comment do not matter.
    let latin1 = dir.join("latin1.obj");
    let mut bytes = b"# caf\xe9\n".to_vec();
    bytes.extend_from_slice(format!("{SQUARE}f 1 2 3\n").as_bytes());
    std::fs::write(&latin1, bytes).unwrap();
    assert_eq!(read_obj_file(&latin1).unwrap().triangles, vec![[0, 1, 2]]);
    let _ = std::fs::remove_dir_all(&dir);
}

// ---------------------------------------------------------------------------------------------
// Writing OBJ
// ---------------------------------------------------------------------------------------------

fn bits(m: &TriangleMesh) -> Vec<[u64; 3]> {
    m.vertices.iter().map(|p| p.map(f64::to_bits)).collect()
}

#[test]
fn obj_written_then_read_gives_identical_bits() {
    let awkward = TriangleMesh {
        vertices: vec![
            [0.1 + 0.2, -0.0, 1e300],
            [f64::MIN_POSITIVE / 3.0, -f64::MAX, 1.0 / 3.0],
            [f64::EPSILON, 123_456_789.123_456_79, -2.5e-8],
        ],
        triangles: vec![[0, 1, 2]],
    };
    let back = read_obj(&write_obj(&awkward, "awkward")).unwrap();
    assert_eq!(bits(&back), bits(&awkward));
    assert_eq!(back.triangles, awkward.triangles);

    let m = ellipsoid(3.0, 2.0, 1.0 / 7.0, 3).unwrap();
    let text = write_obj(&m, "an ellipsoid\nof two lines\r\n");
    assert!(text.starts_with("# an ellipsoid of two lines  \n# 642 vertices, 1280 triangles\n"));
    let back = read_obj(&text).unwrap();
    assert_eq!(bits(&back), bits(&m));
    assert_eq!(back.triangles, m.triangles);
    assert!(text.contains("\nf 1 "), "1-based faces");
}

// ---------------------------------------------------------------------------------------------
// Ellipsoids
// ---------------------------------------------------------------------------------------------

/// Checks that `m` is a closed oriented surface of genus 0 around the origin: every triangle
/// faces away from the origin, every edge is used once in each direction, V − E + F = 2.
fn check_closed_outward(m: &TriangleMesh) {
    let mut directed: BTreeMap<(u32, u32), usize> = BTreeMap::new();
    for &t in &m.triangles {
        let [a, b, c] = corners(m, t);
        let centroid = (a + b + c) / 3.0;
        assert!((b - a).cross(c - a).dot(centroid) > 0.0, "{t:?}");
        for (i, j) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            *directed.entry((i, j)).or_default() += 1;
        }
    }
    for (&(i, j), &n) in &directed {
        assert_eq!(n, 1, "edge {i}-{j} used {n} times in one direction");
        assert_eq!(
            directed.get(&(j, i)),
            Some(&1),
            "edge {i}-{j} has no opposite"
        );
    }
    let (v, e, f) = (m.vertices.len(), directed.len() / 2, m.triangles.len());
    assert_eq!(v as i64 - e as i64 + f as i64, 2);
}

#[test]
fn ellipsoid_counts_orientation_and_closedness() {
    for s in 0..=4 {
        let m = ellipsoid(1.5, 1.0, 0.4, s).unwrap();
        assert_eq!(m.triangles.len(), 20 * 4usize.pow(s));
        assert_eq!(m.vertices.len(), 10 * 4usize.pow(s) + 2);
        check_closed_outward(&m);
        let valences = vertex_valences(m.vertices.len(), &m.triangles);
        assert_eq!(valences.iter().filter(|&&k| k == 5).count(), 12);
        assert!(valences.iter().all(|&k| k == 5 || k == 6));
    }
}

#[test]
fn ellipsoid_vertices_lie_on_the_surface() {
    let (a, b, c) = (2.0, 0.5, 1.25);
    let m = ellipsoid(a, b, c, 4).unwrap();
    for &[x, y, z] in &m.vertices {
        let f = (x / a).powi(2) + (y / b).powi(2) + (z / c).powi(2);
        assert!((f - 1.0).abs() < 1e-14, "{f}");
    }
}

#[test]
fn ellipsoid_is_deterministic() {
    let one = ellipsoid(1.0, 2.0, 3.0, 5).unwrap();
    let two = ellipsoid(1.0, 2.0, 3.0, 5).unwrap();
    assert_eq!(bits(&one), bits(&two));
    assert_eq!(one.triangles, two.triangles);
}

#[test]
fn ellipsoid_rejects_bad_arguments() {
    assert_eq!(
        ellipsoid(1.0, 1.0, 1.0, MAX_SUBDIVISIONS + 1),
        Err(EllipsoidError::Subdivisions {
            subdivisions: MAX_SUBDIVISIONS + 1
        })
    );
    assert!(ellipsoid(1.0, 1.0, 1.0, u32::MAX).is_err());
    for (bad, axis) in [
        (0.0, 'a'),
        (-1.0, 'b'),
        (f64::INFINITY, 'c'),
        (f64::NAN, 'a'),
    ] {
        let mut abc = [1.0; 3];
        abc[(axis as u8 - b'a') as usize] = bad;
        let e = ellipsoid(abc[0], abc[1], abc[2], 1).unwrap_err();
        assert!(
            matches!(e, EllipsoidError::SemiAxis { axis: got, .. } if got == axis),
            "{e:?}"
        );
        assert!(e.to_string().contains(&format!("semi-axis {axis}")), "{e}");
        assert!(ellipsoid_area(abc[0], abc[1], abc[2]).is_nan());
        assert!(ellipsoid_gaussian_curvature(abc[0], abc[1], abc[2], [1.0, 0.0, 0.0]).is_nan());
    }
}

#[test]
fn ellipsoid_curvature_at_the_axis_tips() {
    let (a, b, c) = (3.0, 2.0, 0.5);
    let close = |got: f64, want: f64| assert!((got / want - 1.0).abs() < 1e-14, "{got} vs {want}");
    let k = |p| ellipsoid_gaussian_curvature(a, b, c, p);
    close(k([a, 0.0, 0.0]), a * a / (b * b * c * c));
    close(k([-a, 0.0, 0.0]), a * a / (b * b * c * c));
    close(k([0.0, b, 0.0]), b * b / (a * a * c * c));
    close(k([0.0, 0.0, -c]), c * c / (a * a * b * b));
    // A sphere of radius r: 1/r² everywhere, however large or small.
    for r in [1e-150, 0.3, 1.0, 1e150] {
        let p = [r * 0.6, 0.0, r * 0.8];
        close(ellipsoid_gaussian_curvature(r, r, r, p), 1.0 / (r * r));
    }
}

#[test]
fn ellipsoid_curvature_integrates_to_four_pi() {
    // Gauss–Bonnet: the total curvature of a closed genus-0 surface is 4π, whatever its shape.
    let (a, b, c) = (2.0, 1.0, 0.6);
    let m = ellipsoid(a, b, c, 6).unwrap();
    let total: f64 = m
        .triangles
        .iter()
        .map(|&t| {
            let [p, q, r] = corners(&m, t);
            let area = 0.5 * (q - p).cross(r - p).length();
            // The centroid pushed back onto the ellipsoid along its ray.
            let g = (p + q + r) / 3.0;
            let f = ((g.x / a).powi(2) + (g.y / b).powi(2) + (g.z / c).powi(2)).sqrt();
            area * ellipsoid_gaussian_curvature(a, b, c, (g / f).to_array())
        })
        .sum();
    assert!((total / (4.0 * PI) - 1.0).abs() < 2e-3, "{total}");
}

/// The area of the spheroid with semi-axes (a, a, c), in closed form.
fn spheroid_area(a: f64, c: f64) -> f64 {
    if c < a {
        let e = (1.0 - c * c / (a * a)).sqrt();
        2.0 * PI * a * a + PI * c * c / e * ((1.0 + e) / (1.0 - e)).ln()
    } else {
        let e = (1.0 - a * a / (c * c)).sqrt();
        2.0 * PI * a * a * (1.0 + c / (a * e) * e.asin())
    }
}

#[test]
fn ellipsoid_area_matches_the_sphere_and_the_spheroids() {
    for r in [1e-100, 0.5, 1.0, 7.0, 1e100] {
        let got = ellipsoid_area(r, r, r);
        assert!(
            (got / (4.0 * PI * r * r) - 1.0).abs() < 1e-13,
            "r {r}: {got}"
        );
    }
    for (ratio, tol) in [
        (1.001, 1e-14),
        (2.0, 1e-14),
        (10.0, 1e-14),
        (30.0, 1e-14),
        (100.0, 1e-10),
        (1000.0, 1e-7),
        (1e4, 1e-7),
    ] {
        for (a, c) in [(1.0, 1.0 / ratio), (1.0 / ratio, 1.0)] {
            let want = spheroid_area(a, c);
            // The spheroid's axis along each coordinate in turn.
            for got in [
                ellipsoid_area(a, a, c),
                ellipsoid_area(a, c, a),
                ellipsoid_area(c, a, a),
            ] {
                let rel = (got / want - 1.0).abs();
                assert!(rel < tol, "a {a}, c {c}: {got} vs {want}, {rel:e}");
            }
        }
    }
}

#[test]
fn ellipsoid_area_matches_a_fine_mesh() {
    let (a, b, c) = (1.7, 1.0, 0.45);
    let mesh = ellipsoid(a, b, c, 6).unwrap().area();
    let exact = ellipsoid_area(a, b, c);
    // The inscribed mesh is a little smaller, by O(h²).
    assert!(mesh < exact);
    assert!((mesh / exact - 1.0).abs() < 1e-3, "{mesh} vs {exact}");
}

// ---------------------------------------------------------------------------------------------
// Pictures
// ---------------------------------------------------------------------------------------------

#[test]
fn valence_colours_mark_the_irregular_vertices() {
    assert_eq!(valence_colour(6), None);
    assert_eq!(valence_colour(5), Some(VALENCE_5_BLUE));
    assert_eq!(valence_colour(7), Some(VALENCE_7_RED));
    for k in [0, 1, 3, 4, 8, 12] {
        assert_eq!(valence_colour(k), Some(VALENCE_OTHER_ORANGE));
    }
    // Distinct edges, not triangles: a lone triangle's corners have two neighbours each, and
    // out-of-range indices are ignored.
    assert_eq!(
        vertex_valences(4, &[[0, 1, 2], [0, 1, 9]]),
        vec![2, 2, 2, 0]
    );
}

fn render(svg: &str, name: &str) -> Pixmap {
    let tree = resvg::usvg::Tree::from_data(svg.as_bytes(), &resvg::usvg::Options::default())
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    let size = tree.size().to_int_size();
    let mut pixmap = Pixmap::new(size.width(), size.height()).unwrap();
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::default(),
        &mut pixmap.as_mut(),
    );
    // Saved so that a failing test leaves something to look at.
    let dir = std::env::temp_dir().join(format!("gersho-surface-svg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    pixmap.save_png(dir.join(format!("{name}.png"))).unwrap();
    pixmap
}

fn rgb(p: &Pixmap, x: u32, y: u32) -> [u8; 3] {
    let c = p.pixel(x, y).unwrap();
    [c.red(), c.green(), c.blue()]
}

fn near(a: [u8; 3], b: [u8; 3], tol: i32) -> bool {
    (0..3).all(|k| (a[k] as i32 - b[k] as i32).abs() <= tol)
}

fn count(p: &Pixmap, colour: [u8; 3], tol: i32) -> usize {
    p.pixels()
        .iter()
        .filter(|c| near([c.red(), c.green(), c.blue()], colour, tol))
        .count()
}

fn valence_dots(m: &TriangleMesh) -> Vec<Option<[u8; 3]>> {
    vertex_valences(m.vertices.len(), &m.triangles)
        .into_iter()
        .map(valence_colour)
        .collect()
}

#[test]
fn surface_svg_of_an_ellipsoid_renders() {
    let m = ellipsoid(1.5, 1.0, 0.8, 2).unwrap();
    let svg = surface_svg(
        &m.vertices,
        &m.triangles,
        &valence_dots(&m),
        View::default(),
    );
    assert!(svg.starts_with("<svg"), "{}", &svg[..80]);
    assert!(svg.trim_end().ends_with("</svg>"));
    // Roughly half the triangles face the viewer; about half the 12 valence-5 dots show.
    let paths = svg.matches("<path").count();
    assert!((100..=220).contains(&paths), "{paths} faces drawn of 320");
    let dots = svg.matches("<circle").count();
    assert!((3..=9).contains(&dots), "{dots} dots");
    assert_eq!(
        svg,
        surface_svg(
            &m.vertices,
            &m.triangles,
            &valence_dots(&m),
            View::default()
        ),
        "deterministic"
    );

    let p = render(&svg, "ellipsoid");
    assert_eq!(p.width(), 800);
    assert!(p.height() > 100 && p.height() <= 800, "{}", p.height());
    // White margin, a shaded grey surface in the middle, blue dots somewhere.
    assert_eq!(rgb(&p, 2, 2), [255, 255, 255]);
    let centre = rgb(&p, p.width() / 2, p.height() / 2);
    assert!(
        centre[0] == centre[1] && centre[1] == centre[2] && centre[0] < 250,
        "{centre:?}"
    );
    let grey: usize = (60..=230).map(|g| count(&p, [g; 3], 0)).sum();
    assert!(grey > 100_000, "{grey} grey pixels");
    assert!(count(&p, VALENCE_5_BLUE, 12) > 20);
    assert_eq!(count(&p, VALENCE_7_RED, 12), 0);
}

#[test]
fn surface_svg_culls_back_faces_and_frames_the_mesh() {
    let m = ellipsoid(1.0, 1.0, 1.0, 3).unwrap();
    let none = vec![None; m.vertices.len()];
    let front = View {
        azimuth_deg: 0.0,
        elevation_deg: 0.0,
        width_px: 300,
    };
    let svg = surface_svg(&m.vertices, &m.triangles, &none, front);
    let drawn = svg.matches("<path").count();
    // Seen along an axis, the front half of the sphere is drawn, and nothing else.
    let facing = m
        .triangles
        .iter()
        .filter(|&&t| {
            let [a, b, c] = corners(&m, t);
            (b - a).cross(c - a).x > 0.0
        })
        .count();
    assert_eq!(drawn, facing);
    let p = render(&svg, "sphere");
    // A sphere frames as a square; its centre is grey, its picture's corners white.
    assert_eq!((p.width(), p.height()), (300, 300));
    assert_eq!(rgb(&p, 5, 5), [255, 255, 255]);
    assert_eq!(rgb(&p, 295, 295), [255, 255, 255]);
    assert_ne!(rgb(&p, 150, 150), [255, 255, 255]);
    // The 5 % margin: just inside the rim at mid-height is surface, just outside is white.
    assert_ne!(rgb(&p, 20, 150), [255, 255, 255]);
    assert_eq!(rgb(&p, 10, 150), [255, 255, 255]);
}

#[test]
fn surface_svg_survives_bad_input() {
    let vertices = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [f64::NAN, 0.0, 0.0],
        [1e300, -1e300, 1e300],
    ];
    let triangles = vec![[0, 1, 2], [0, 1, 3], [0, 1, 99], [0, 4, 2], [2, 2, 2]];
    let colours = vec![Some([1, 2, 3]); 2];
    for width_px in [0, 1, 800, u32::MAX] {
        for (azimuth_deg, elevation_deg) in [(0.0, 90.0), (f64::NAN, f64::INFINITY), (-30.0, -89.0)]
        {
            let view = View {
                azimuth_deg,
                elevation_deg,
                width_px,
            };
            for svg in [
                surface_svg(&vertices, &triangles, &colours, view),
                surface_svg(&[], &[], &[], view),
                surface_svg(&vertices[..3], &triangles[..1], &[], view),
            ] {
                assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
                assert!(!svg.contains("NaN") && !svg.contains("inf"));
            }
        }
    }
    // Renderable, even with a box too large for f64.
    let svg = surface_svg(&vertices[..3], &triangles[..1], &colours, View::default());
    render(&svg, "one-triangle");
    let far = [
        [-1e308, -1e308, -1e308],
        [1e308, 1e308, 1e308],
        [1e308, -1e308, 0.0],
    ];
    let svg = surface_svg(&far, &[[0, 1, 2], [0, 2, 1]], &[], View::default());
    let p = render(&svg, "overflowing");
    assert_eq!(p.width(), 800);
}

#[test]
fn obj_line_continuations_are_rejected_not_misread() {
    let e = read_obj(&format!("{SQUARE}f 1 2 \\\n3\n")).unwrap_err();
    assert_eq!(
        e,
        ObjError::MalformedFaceVertex {
            line: 5,
            token: "\\".into()
        }
    );
}
