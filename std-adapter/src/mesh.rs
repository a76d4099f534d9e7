//! The dual triangle mesh as a Wavefront OBJ file (`dual.obj`): one `v x y 0` per site, one
//! `f i j k` (1-based, counter-clockwise seen from +z) per dual triangle.
//!
//! On a periodic domain a triangle across a seam joins a site to the minimum images of its
//! neighbours ([`gersho_core::topology`]); drawn with the sites themselves it would span the
//! rectangle and flip. Its far corners are written as extra vertices at the images' positions
//! (after the `n` sites, each named in a comment), so the file is a planar mesh whose every
//! face is counter-clockwise and as small as its triangle.

use std::collections::BTreeMap;
use std::fmt::Write;

use gersho_core::DVec2;

use crate::tessellation::Tessellation;

/// The OBJ text of `t`'s dual mesh; `caption` goes into the header comment.
pub fn dual_obj(t: &Tessellation, caption: &str) -> String {
    let n = t.cells.len();
    let mut out = String::with_capacity(40 * n + 30 * t.triangles.len());
    let _ = writeln!(
        out,
        "# gersho dual mesh: {}\n# {n} sites, {} triangles",
        caption.replace('\n', " "),
        t.triangles.len()
    );
    for c in &t.cells {
        let _ = writeln!(out, "v {} {} 0", c.site.x, c.site.y);
    }
    // (site, period shift) -> 1-based index of its image vertex; ordered so the file does not
    // depend on hashing.
    let mut extra: BTreeMap<(u32, i64, i64), usize> = BTreeMap::new();
    let mut extra_lines = String::new();
    let mut faces = String::with_capacity(30 * t.triangles.len());
    for &[i, a, b] in &t.triangles {
        let p = t.cells[i as usize].site;
        let mut index = |j: u32| -> usize {
            let Some(period) = t.period else {
                return j as usize + 1;
            };
            let q = t.cells[j as usize].site;
            let d = q - p;
            // The same minimum image as the core's topology module.
            let shift = DVec2::new(-(d.x / period.x).round(), -(d.y / period.y).round());
            if shift == DVec2::ZERO {
                return j as usize + 1;
            }
            let key = (j, shift.x as i64, shift.y as i64);
            let next = n + extra.len() + 1;
            *extra.entry(key).or_insert_with(|| {
                let v = q + shift * period;
                let _ = writeln!(
                    extra_lines,
                    "v {} {} 0\n# ^ vertex {next}: site {} shifted by ({}, {}) periods",
                    v.x,
                    v.y,
                    j + 1,
                    key.1,
                    key.2
                );
                next
            })
        };
        let (ia, ib) = (index(a), index(b));
        let _ = writeln!(faces, "f {} {ia} {ib}", i + 1);
    }
    out.push_str(&extra_lines);
    out.push_str(&faces);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DensityKind;
    use gersho_core::Domain;

    /// Vertices and faces of an OBJ text, checking its syntax.
    fn parse(obj: &str) -> (Vec<DVec2>, Vec<[usize; 3]>) {
        let (mut v, mut f) = (Vec::new(), Vec::new());
        for line in obj.lines() {
            let w: Vec<&str> = line.split_whitespace().collect();
            match w.first() {
                Some(&"v") => {
                    assert_eq!(w.len(), 4, "{line}");
                    v.push(DVec2::new(w[1].parse().unwrap(), w[2].parse().unwrap()));
                    assert_eq!(w[3], "0");
                }
                Some(&"f") => {
                    assert_eq!(w.len(), 4, "{line}");
                    let k = |s: &str| s.parse::<usize>().unwrap();
                    f.push([k(w[1]), k(w[2]), k(w[3])]);
                }
                Some(s) if s.starts_with('#') => {}
                None => {}
                other => panic!("unexpected line {other:?}"),
            }
        }
        (v, f)
    }

    fn check_ccw(obj: &str) -> usize {
        let (v, f) = parse(obj);
        for t in &f {
            for &k in t {
                assert!(k >= 1 && k <= v.len(), "index {k} of {}", v.len());
            }
            let (a, b, c) = (v[t[0] - 1], v[t[1] - 1], v[t[2] - 1]);
            assert!(
                (b - a).perp_dot(c - a) > 0.0,
                "{t:?} is not counter-clockwise"
            );
        }
        f.len()
    }

    #[test]
    fn a_jittered_lattice_meshes_counter_clockwise() {
        let domain = Domain::unit();
        let sites = crate::random_sites(&domain, 200, 3);
        let t = Tessellation::capture(&domain, DensityKind::Uniform, &sites).unwrap();
        let obj = dual_obj(&t, "unit");
        assert_eq!(check_ccw(&obj), t.triangles.len());
        // Euler: a triangulation of a disc with n vertices, b of them on its hull, has
        // 2n − b − 2 triangles; random sites give a Delaunay triangulation of their hull.
        assert!(t.triangles.len() > 300, "{}", t.triangles.len());
    }

    #[test]
    fn periodic_seams_use_image_vertices() {
        let domain = Domain::Periodic(gersho_core::PeriodicDomain::new(1.0, 1.0).unwrap());
        let sites = crate::random_sites(&domain, 100, 5);
        let t = Tessellation::capture(&domain, DensityKind::Uniform, &sites).unwrap();
        let obj = dual_obj(&t, "periodic:1x1");
        // On the torus V − E + F = 0 with E = 3F/2: F = 2n.
        assert_eq!(check_ccw(&obj), 200);
        let (v, _) = parse(&obj);
        assert!(v.len() > 100, "seams need image vertices");
    }
}
