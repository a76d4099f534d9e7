//! Triangle meshes of surfaces on the std side: Wavefront OBJ reading and writing, test
//! ellipsoids with their exact curvature and area, and an SVG picture of a mesh.
//!
//! These are the pieces around surface remeshing (Lu 2012 §5.4: a constrained CVT on a
//! triangle mesh, remeshed as the dual triangle mesh). The core takes a mesh as vertices and
//! counter-clockwise triangles and checks its manifoldness itself (edges of more than two
//! triangles, inconsistent orientation, zero-area triangles), so this module checks only what
//! the file says: syntax, index ranges and faces naming a vertex twice. A mesh read here may
//! still be rejected by the core.
//!
//! Points are plain `[f64; 3]` so that callers need no vector library.
//!
//! ```
//! use gersho::surface_io::{ellipsoid, read_obj, write_obj};
//! let mesh = ellipsoid(2.0, 1.0, 1.0, 1)?;
//! assert_eq!((mesh.vertices.len(), mesh.triangles.len()), (42, 80));
//! assert_eq!(read_obj(&write_obj(&mesh, "a spheroid"))?, mesh);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::collections::BTreeMap;
use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt::{self, Write};
use std::path::{Path, PathBuf};

use gersho_core::DVec3;

use crate::svg::{num, PathData, Svg};

/// A triangle mesh: vertex positions and triangles of 0-based vertex indices, each
/// counter-clockwise seen from outside (the orientation the core expects).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangleMesh {
    /// Vertex positions.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles as 0-based indices into `vertices`.
    pub triangles: Vec<[u32; 3]>,
}

impl TriangleMesh {
    /// The total area of the triangles. The fields are public, so nothing guarantees the
    /// indices: a triangle naming a vertex that does not exist is skipped rather than panicking.
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .filter_map(|t| corners(&self.vertices, t))
            .map(|[a, b, c]| 0.5 * (b - a).cross(c - a).length())
            .sum()
    }
}

/// The three corner positions of `t`, or `None` if an index is out of range.
fn corners(vertices: &[[f64; 3]], t: &[u32; 3]) -> Option<[DVec3; 3]> {
    Some([
        DVec3::from(*vertices.get(t[0] as usize)?),
        DVec3::from(*vertices.get(t[1] as usize)?),
        DVec3::from(*vertices.get(t[2] as usize)?),
    ])
}

// ---------------------------------------------------------------------------------------------
// Reading OBJ
// ---------------------------------------------------------------------------------------------

/// The most vertices a mesh may have: triangles store `u32` indices.
pub const MAX_VERTICES: usize = u32::MAX as usize;

/// OBJ text that is not a triangle mesh. `line` is 1-based.
#[derive(Clone, Debug, PartialEq)]
pub enum ObjError {
    /// A `v` coordinate is not a number.
    MalformedNumber {
        /// 1-based line number.
        line: usize,
        /// The offending token (shortened if long).
        token: String,
    },
    /// A `v` coordinate is infinite or NaN (`inf`, `nan`, `1e999`).
    NonFiniteCoordinate {
        /// 1-based line number.
        line: usize,
        /// The offending token (shortened if long).
        token: String,
    },
    /// A `v` line has neither 3 (`x y z`), 4 (`x y z w`) nor 6 (`x y z r g b`) numbers.
    VertexArity {
        /// 1-based line number.
        line: usize,
        /// How many numbers it has.
        count: usize,
    },
    /// A `v` line has a weight `w` other than 1. Weights belong to rational curves and
    /// surfaces; on a polygon vertex one is almost certainly a mistake, and guessing between
    /// ignoring it and dividing by it would silently change the surface.
    VertexWeight {
        /// 1-based line number.
        line: usize,
        /// The weight.
        w: f64,
    },
    /// An `f` vertex is not `i`, `i/t`, `i/t/n` or `i//n` with integer indices.
    MalformedFaceVertex {
        /// 1-based line number.
        line: usize,
        /// The offending token (shortened if long).
        token: String,
    },
    /// An `f` line names fewer than 3 vertices.
    TooFewFaceVertices {
        /// 1-based line number.
        line: usize,
        /// How many it names.
        count: usize,
    },
    /// An `f` vertex index is 0 or names a vertex not defined above the face.
    IndexOutOfRange {
        /// 1-based line number.
        line: usize,
        /// The index as written (1-based, or negative relative to the last vertex).
        index: i64,
        /// How many vertices were defined above the face.
        vertices: usize,
    },
    /// An `f` line names the same vertex twice (as `f 1 1 2`): the face is degenerate.
    RepeatedVertex {
        /// 1-based line number.
        line: usize,
        /// The vertex, 1-based as in the file.
        vertex: usize,
    },
    /// More vertices than `u32` indices can name.
    TooManyVertices {
        /// 1-based line number of the first vertex over the limit.
        line: usize,
        /// The limit ([`MAX_VERTICES`]).
        limit: usize,
    },
    /// The text defines no vertex.
    NoVertices,
    /// The text defines vertices but no face.
    NoFaces,
}

impl ObjError {
    /// The 1-based line number of the error, if it belongs to a line.
    pub fn line(&self) -> Option<usize> {
        match self {
            Self::MalformedNumber { line, .. }
            | Self::NonFiniteCoordinate { line, .. }
            | Self::VertexArity { line, .. }
            | Self::VertexWeight { line, .. }
            | Self::MalformedFaceVertex { line, .. }
            | Self::TooFewFaceVertices { line, .. }
            | Self::IndexOutOfRange { line, .. }
            | Self::RepeatedVertex { line, .. }
            | Self::TooManyVertices { line, .. } => Some(*line),
            Self::NoVertices | Self::NoFaces => None,
        }
    }
}

impl fmt::Display for ObjError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::MalformedNumber { line, token } => {
                write!(f, "line {line}: '{token}' is not a number")
            }
            Self::NonFiniteCoordinate { line, token } => {
                write!(f, "line {line}: coordinate '{token}' is not finite")
            }
            Self::VertexArity { line, count } => write!(
                f,
                "line {line}: a vertex has 3 coordinates (x y z, optionally w, or x y z r g b), \
                 this one {count} numbers"
            ),
            Self::VertexWeight { line, w } => write!(
                f,
                "line {line}: vertex weight w = {w} is not supported (only w = 1, the default)"
            ),
            Self::MalformedFaceVertex { line, token } => write!(
                f,
                "line {line}: face vertex '{token}' is not i, i/t, i/t/n or i//n with integer \
                 indices"
            ),
            Self::TooFewFaceVertices { line, count } => {
                write!(
                    f,
                    "line {line}: a face needs 3 vertices or more, this one has {count}"
                )
            }
            Self::IndexOutOfRange {
                line,
                index: 0,
                vertices: _,
            } => write!(
                f,
                "line {line}: vertex index 0 is invalid (OBJ indices start at 1)"
            ),
            Self::IndexOutOfRange {
                line,
                index,
                vertices,
            } => write!(
                f,
                "line {line}: vertex index {index} is out of range: {vertices} vertices are \
                 defined above the face"
            ),
            Self::RepeatedVertex { line, vertex } => write!(
                f,
                "line {line}: the face names vertex {vertex} twice (a degenerate face)"
            ),
            Self::TooManyVertices { line, limit } => {
                write!(f, "line {line}: more than {limit} vertices")
            }
            Self::NoVertices => write!(f, "no vertices ('v' lines)"),
            Self::NoFaces => write!(f, "no faces ('f' lines)"),
        }
    }
}

impl std::error::Error for ObjError {}

/// Reads a Wavefront OBJ triangle mesh.
///
/// * `v x y z` is a vertex. A fourth number `w` must be 1 (see [`ObjError::VertexWeight`]);
///   six numbers `x y z r g b` (the common vertex-colour extension) are read as `x y z`.
/// * `f` is a face of vertices `i`, `i/t`, `i/t/n` or `i//n`; only `i` is used, the texture
///   and normal indices are checked to be integers and otherwise ignored. Indices are 1-based;
///   a negative index counts back from the last vertex defined above the face (`-1` is that
///   vertex). Every index must name a vertex defined above the face: writers put vertices
///   first, and checking as we go gives the error the face's line.
/// * A face of more than 3 vertices is fan-triangulated from its first vertex, keeping its
///   orientation, so that a quad mesh can be remeshed as it is; this is exact for convex
///   (and star-shaped from the first vertex) planar polygons, which is what meshes hold.
/// * Every other statement (`vn vt vp g o s usemtl mtllib l`, curves, …) is ignored, as is
///   text from `#` to the end of a line; blank lines are skipped; CRLF line ends and a
///   leading byte-order mark are fine. Lines continued with `\` are not supported (the
///   `\` is read as a malformed token).
///
/// Only clearly malformed `v` and `f` lines are rejected. The geometry is not checked beyond
/// finite coordinates: zero-area triangles and non-manifold edges are the core's to reject.
///
/// # Errors
/// The first problem found, as an [`ObjError`] naming its line. Never panics.
pub fn read_obj(text: &str) -> Result<TriangleMesh, ObjError> {
    read_obj_limited(text, MAX_VERTICES)
}

/// [`read_obj`] with the vertex limit as a parameter, so that the limit can be tested without
/// four billion vertices.
fn read_obj_limited(text: &str, max_vertices: usize) -> Result<TriangleMesh, ObjError> {
    let mut mesh = TriangleMesh::default();
    // Reused between faces: a file is mostly faces.
    let mut polygon: Vec<u32> = Vec::new();
    let mut scratch: Vec<u32> = Vec::new();
    // A byte-order mark (Windows editors write one) would otherwise glue itself to the first
    // keyword and hide a first `v` line.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    // `split_whitespace` below also drops the '\r' of a CRLF line end.
    for (k, raw) in text.split('\n').enumerate() {
        let line = k + 1;
        let content = raw.split('#').next().unwrap_or_default();
        let mut tokens = content.split_whitespace();
        match tokens.next() {
            Some("v") => {
                let p = parse_vertex(line, tokens)?;
                if mesh.vertices.len() >= max_vertices {
                    return Err(ObjError::TooManyVertices {
                        line,
                        limit: max_vertices,
                    });
                }
                mesh.vertices.push(p);
            }
            Some("f") => {
                parse_face(line, tokens, mesh.vertices.len(), &mut polygon)?;
                check_distinct(line, &polygon, &mut scratch)?;
                // A fan from the first vertex keeps the face's orientation.
                for k in 1..polygon.len() - 1 {
                    mesh.triangles
                        .push([polygon[0], polygon[k], polygon[k + 1]]);
                }
            }
            _ => {}
        }
    }
    if mesh.vertices.is_empty() {
        return Err(ObjError::NoVertices);
    }
    if mesh.triangles.is_empty() {
        return Err(ObjError::NoFaces);
    }
    Ok(mesh)
}

/// A token for an error message, shortened so that a garbage line does not become a
/// megabyte message.
fn excerpt(token: &str) -> String {
    const MAX: usize = 40;
    if token.chars().count() <= MAX {
        token.to_string()
    } else {
        let mut s: String = token.chars().take(MAX).collect();
        s.push('…');
        s
    }
}

fn parse_vertex<'a>(
    line: usize,
    tokens: impl Iterator<Item = &'a str>,
) -> Result<[f64; 3], ObjError> {
    // Enough room for the longest accepted form; further numbers are only counted.
    let mut values = [0.0; 6];
    let mut count = 0;
    for token in tokens {
        let v: f64 = token.parse().map_err(|_| ObjError::MalformedNumber {
            line,
            token: excerpt(token),
        })?;
        if !v.is_finite() {
            return Err(ObjError::NonFiniteCoordinate {
                line,
                token: excerpt(token),
            });
        }
        if let Some(slot) = values.get_mut(count) {
            *slot = v;
        }
        count += 1;
    }
    match count {
        3 | 6 => {}
        4 if values[3] == 1.0 => {}
        4 => return Err(ObjError::VertexWeight { line, w: values[3] }),
        _ => return Err(ObjError::VertexArity { line, count }),
    }
    Ok([values[0], values[1], values[2]])
}

/// The 0-based vertices of an `f` line into `polygon`, checked against the `vertices`
/// defined so far.
fn parse_face<'a>(
    line: usize,
    tokens: impl Iterator<Item = &'a str>,
    vertices: usize,
    polygon: &mut Vec<u32>,
) -> Result<(), ObjError> {
    polygon.clear();
    for token in tokens {
        let malformed = || ObjError::MalformedFaceVertex {
            line,
            token: excerpt(token),
        };
        let mut parts = token.split('/');
        let vertex = parts.next().unwrap_or_default();
        let texture = parts.next();
        let normal = parts.next();
        if parts.next().is_some() {
            return Err(malformed());
        }
        // Texture and normal indices are not used, but a non-integer one means the line is
        // not what we think it is.
        for other in [texture, normal].into_iter().flatten() {
            if !other.is_empty() && other.parse::<i64>().is_err() {
                return Err(malformed());
            }
        }
        let index: i64 = vertex.parse().map_err(|_| malformed())?;
        let resolved = resolve_index(index, vertices).ok_or(ObjError::IndexOutOfRange {
            line,
            index,
            vertices,
        })?;
        polygon.push(resolved);
    }
    if polygon.len() < 3 {
        return Err(ObjError::TooFewFaceVertices {
            line,
            count: polygon.len(),
        });
    }
    Ok(())
}

/// The 0-based vertex an OBJ index names when `vertices` vertices are defined: 1-based if
/// positive, counting back from the last if negative, `None` if 0 or out of range.
fn resolve_index(index: i64, vertices: usize) -> Option<u32> {
    // `vertices` ≤ MAX_VERTICES, so neither the conversion nor the sums overflow.
    let count = i64::try_from(vertices).ok()?;
    let zero_based = match index {
        0 => return None,
        i if i > 0 => i - 1,
        i => count + i,
    };
    if (0..count).contains(&zero_based) {
        u32::try_from(zero_based).ok()
    } else {
        None
    }
}

/// Rejects a polygon naming a vertex twice: one of its fan triangles would be degenerate, or
/// the polygon would not be simple. Sorting a copy keeps a long garbage face from costing
/// quadratic time.
fn check_distinct(line: usize, polygon: &[u32], scratch: &mut Vec<u32>) -> Result<(), ObjError> {
    scratch.clear();
    scratch.extend_from_slice(polygon);
    scratch.sort_unstable();
    match scratch.windows(2).find(|w| w[0] == w[1]) {
        Some(w) => Err(ObjError::RepeatedVertex {
            line,
            vertex: w[0] as usize + 1,
        }),
        None => Ok(()),
    }
}

/// An OBJ file that could not be read.
#[derive(Debug)]
pub enum ObjFileError {
    /// The file could not be opened or read.
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// The file is not a triangle mesh.
    Obj {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        error: ObjError,
    },
}

impl fmt::Display for ObjFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Obj { path, error } => write!(f, "{}: {error}", path.display()),
        }
    }
}

impl std::error::Error for ObjFileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            Self::Obj { error, .. } => Some(error),
        }
    }
}

/// Reads an OBJ file with [`read_obj`]. Bytes that are not UTF-8 are replaced rather than
/// rejected: they occur in comments and material names (Latin-1 exporters), never in the
/// numbers that matter.
///
/// # Errors
/// [`ObjFileError::Io`] if the file cannot be read, [`ObjFileError::Obj`] if it is not a
/// triangle mesh; both name the path.
pub fn read_obj_file(path: &Path) -> Result<TriangleMesh, ObjFileError> {
    let bytes = std::fs::read(path).map_err(|source| ObjFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_obj(&String::from_utf8_lossy(&bytes)).map_err(|error| ObjFileError::Obj {
        path: path.to_path_buf(),
        error,
    })
}

// ---------------------------------------------------------------------------------------------
// Writing OBJ
// ---------------------------------------------------------------------------------------------

/// The OBJ text of `mesh`: a `# caption` line (line breaks in the caption become spaces, so
/// it stays one comment), a line of counts, one `v x y z` per vertex and one `f i j k`
/// (1-based) per triangle.
///
/// Coordinates are written with Rust's `{}`, the shortest text that parses back to the same
/// `f64`, so [`read_obj`] gives back the identical bits (`-0` included). A non-finite
/// coordinate is written as `inf`/`NaN`, which [`read_obj`] rejects.
pub fn write_obj(mesh: &TriangleMesh, caption: &str) -> String {
    let mut out = String::with_capacity(64 * mesh.vertices.len() + 24 * mesh.triangles.len());
    let _ = writeln!(
        out,
        "# {}\n# {} vertices, {} triangles",
        caption.replace(['\r', '\n'], " "),
        mesh.vertices.len(),
        mesh.triangles.len()
    );
    for [x, y, z] in &mesh.vertices {
        let _ = writeln!(out, "v {x} {y} {z}");
    }
    for &[a, b, c] in &mesh.triangles {
        let (a, b, c) = (u64::from(a) + 1, u64::from(b) + 1, u64::from(c) + 1);
        let _ = writeln!(out, "f {a} {b} {c}");
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Ellipsoids
// ---------------------------------------------------------------------------------------------

/// The most subdivisions [`ellipsoid`] makes: 8 gives 1,310,720 triangles, and each further
/// one quadruples the memory.
pub const MAX_SUBDIVISIONS: u32 = 8;

/// Arguments [`ellipsoid`] rejects.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EllipsoidError {
    /// A semi-axis is not a positive finite number.
    SemiAxis {
        /// `'a'`, `'b'` or `'c'`.
        axis: char,
        /// Its value.
        value: f64,
    },
    /// More than [`MAX_SUBDIVISIONS`] subdivisions.
    Subdivisions {
        /// The number asked for.
        subdivisions: u32,
    },
}

impl fmt::Display for EllipsoidError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::SemiAxis { axis, value } => write!(
                f,
                "semi-axis {axis} = {value} is not a positive finite number"
            ),
            Self::Subdivisions { subdivisions } => write!(
                f,
                "{subdivisions} subdivisions are too many: at most {MAX_SUBDIVISIONS} \
                 ({} triangles)",
                20u64 << (2 * MAX_SUBDIVISIONS)
            ),
        }
    }
}

impl std::error::Error for EllipsoidError {}

fn check_semi_axes(a: f64, b: f64, c: f64) -> Result<(), EllipsoidError> {
    for (axis, value) in [('a', a), ('b', b), ('c', c)] {
        if !(value.is_finite() && value > 0.0) {
            return Err(EllipsoidError::SemiAxis { axis, value });
        }
    }
    Ok(())
}

/// A closed test surface: the ellipsoid x²/a² + y²/b² + z²/c² = 1 as an icosphere (a regular
/// icosahedron whose triangles are split into 4, `subdivisions` times, the new vertices pushed
/// out to the unit sphere) scaled by (a, b, c). It has 20·4^s triangles and 10·4^s + 2
/// vertices, every vertex on the ellipsoid, every triangle counter-clockwise seen from outside
/// (a linear map of positive determinant keeps orientations). Twelve vertices have valence 5,
/// the others 6.
///
/// The output depends on nothing but the arguments (shared midpoints are found in a
/// `BTreeMap`, vertices numbered in the order the triangles are split).
///
/// # Errors
/// [`EllipsoidError`] for a semi-axis that is not positive and finite, or more than
/// [`MAX_SUBDIVISIONS`] subdivisions.
pub fn ellipsoid(
    a: f64,
    b: f64,
    c: f64,
    subdivisions: u32,
) -> Result<TriangleMesh, EllipsoidError> {
    check_semi_axes(a, b, c)?;
    if subdivisions > MAX_SUBDIVISIONS {
        return Err(EllipsoidError::Subdivisions { subdivisions });
    }
    let mut mesh = icosahedron();
    for _ in 0..subdivisions {
        mesh = subdivide(&mesh);
    }
    for v in &mut mesh.vertices {
        *v = [a * v[0], b * v[1], c * v[2]];
    }
    Ok(mesh)
}

/// The regular icosahedron on the unit sphere, counter-clockwise seen from outside. Its
/// vertices are the cyclic permutations of (0, ±1, ±φ); its faces are the triples of
/// mutually adjacent vertices (at distance 2 before normalising), so no face table needs to
/// be typed in and checked.
fn icosahedron() -> TriangleMesh {
    let phi = (1.0 + 5f64.sqrt()) / 2.0;
    let mut vertices = Vec::with_capacity(12);
    for s in [-1.0, 1.0] {
        for t in [-phi, phi] {
            vertices.push([0.0, s, t]);
            vertices.push([s, t, 0.0]);
            vertices.push([t, 0.0, s]);
        }
    }
    // Neighbours are 2 apart; the next distance is 2φ, so the tolerance is generous.
    let adjacent = |i: usize, j: usize| {
        let d = DVec3::from(vertices[i]) - DVec3::from(vertices[j]);
        (d.length_squared() - 4.0).abs() < 1e-6
    };
    let mut triangles = Vec::with_capacity(20);
    for i in 0..12 {
        for j in i + 1..12 {
            for k in j + 1..12 {
                if adjacent(i, j) && adjacent(j, k) && adjacent(i, k) {
                    let [p, q, r] = [i, j, k].map(|v| DVec3::from(vertices[v]));
                    // The origin is inside: outward means the normal points along p.
                    let outward = (q - p).cross(r - p).dot(p) > 0.0;
                    let t = [i as u32, j as u32, k as u32];
                    triangles.push(if outward { t } else { [t[0], t[2], t[1]] });
                }
            }
        }
    }
    let vertices = vertices
        .into_iter()
        .map(|v| DVec3::from(v).normalize().to_array())
        .collect();
    TriangleMesh {
        vertices,
        triangles,
    }
}

/// Splits every triangle into 4 at its edge midpoints, pushed to the unit sphere. A midpoint
/// is shared by the two triangles of its edge, so it is looked up by the sorted edge.
fn subdivide(mesh: &TriangleMesh) -> TriangleMesh {
    let mut vertices = mesh.vertices.clone();
    let mut midpoints: BTreeMap<(u32, u32), u32> = BTreeMap::new();
    let mut midpoint = |i: u32, j: u32| -> u32 {
        *midpoints.entry((i.min(j), i.max(j))).or_insert_with(|| {
            let m = DVec3::from(vertices[i as usize]) + DVec3::from(vertices[j as usize]);
            vertices.push(m.normalize().to_array());
            // At most 10·4^8 + 2 vertices: far below u32::MAX.
            (vertices.len() - 1) as u32
        })
    };
    let mut triangles = Vec::with_capacity(4 * mesh.triangles.len());
    for &[a, b, c] in &mesh.triangles {
        let (ab, bc, ca) = (midpoint(a, b), midpoint(b, c), midpoint(c, a));
        // The corner triangles and the middle one, all in the parent's orientation.
        triangles.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    TriangleMesh {
        vertices,
        triangles,
    }
}

/// The Gaussian curvature of the ellipsoid x²/a² + y²/b² + z²/c² = 1 at its point `p`:
/// 1 / (a²b²c² (x²/a⁴ + y²/b⁴ + z²/c⁴)²), to compare a remeshing's sizing with. At the tip
/// (a, 0, 0) it is a²/(b²c²).
///
/// `p` should lie on the ellipsoid (a mesh vertex does, to rounding); off it the formula is
/// evaluated all the same. The lengths are scaled by the largest semi-axis first, so that
/// large or small ellipsoids do not overflow. NaN for a semi-axis that is not positive and
/// finite; infinite at `p` = 0.
pub fn ellipsoid_gaussian_curvature(a: f64, b: f64, c: f64, p: [f64; 3]) -> f64 {
    if check_semi_axes(a, b, c).is_err() {
        return f64::NAN;
    }
    let s = a.max(b).max(c);
    let (a, b, c) = (a / s, b / s, c / s);
    let [x, y, z] = (DVec3::from(p) * (1.0 / s)).to_array();
    let q = x * x / a.powi(4) + y * y / b.powi(4) + z * z / c.powi(4);
    1.0 / ((a * b * c).powi(2) * q * q) / (s * s)
}

/// Gauss–Legendre panels per quarter turn in [`ellipsoid_area`].
const AREA_PANELS: usize = 32;
/// Gauss–Legendre nodes per panel in [`ellipsoid_area`].
const AREA_NODES: usize = 10;

/// The area of the ellipsoid x²/a² + y²/b² + z²/c² = 1, which has no elementary closed form
/// unless two semi-axes are equal. It integrates |∂r/∂θ × ∂r/∂φ| =
/// sin θ √(b²c² sin²θ cos²φ + a²c² sin²θ sin²φ + a²b² cos²θ) over one octant (the ellipsoid's
/// symmetry gives the other seven) with a fixed composite Gauss–Legendre rule, 32 panels of
/// 10 nodes on each axis. The integrand is smooth, so the result is good to about 1e-15
/// relative for aspect ratios up to 30; the integrand's bend at a flat ellipsoid's rim (or a
/// long one's tips) sharpens with the ratio, leaving 1e-10 at 100 and 1e-7 up to 10⁴ (all
/// tested against the spheroid closed forms).
///
/// NaN for a semi-axis that is not positive and finite.
pub fn ellipsoid_area(a: f64, b: f64, c: f64) -> f64 {
    if check_semi_axes(a, b, c).is_err() {
        return f64::NAN;
    }
    // Scaled by the largest semi-axis so that the squares neither overflow nor underflow.
    let s = a.max(b).max(c);
    let (a, b, c) = (a / s, b / s, c / s);
    let rule = composite_gauss_legendre(0.0, FRAC_PI_2, AREA_PANELS, AREA_NODES);
    let mut sum = 0.0;
    for &(theta, w_theta) in &rule {
        let (st, ct) = theta.sin_cos();
        let mut inner = 0.0;
        for &(phi, w_phi) in &rule {
            let (sp, cp) = phi.sin_cos();
            let q = (b * c * st * cp).powi(2) + (a * c * st * sp).powi(2) + (a * b * ct).powi(2);
            inner += w_phi * q.sqrt();
        }
        sum += w_theta * st * inner;
    }
    8.0 * sum * s * s
}

/// P_n(x) and P_n'(x) by the three-term recurrence.
fn legendre(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    for k in 2..=n {
        let k = k as f64;
        let p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
    }
    let n = n as f64;
    (p1, n * (x * p1 - p0) / (x * x - 1.0))
}

/// The `n`-point Gauss–Legendre rule on [-1, 1] (n ≥ 2): the roots of P_n by Newton's method
/// from the usual cosine guesses, weights 2 / ((1 - x²) P_n'(x)²).
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let mut x = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            for _ in 0..100 {
                let (p, dp) = legendre(n, x);
                let step = p / dp;
                x -= step;
                if step.abs() < 1e-15 {
                    break;
                }
            }
            let (_, dp) = legendre(n, x);
            (x, 2.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

/// The `nodes`-point Gauss–Legendre rule on each of `panels` equal panels of [lo, hi].
fn composite_gauss_legendre(lo: f64, hi: f64, panels: usize, nodes: usize) -> Vec<(f64, f64)> {
    let rule = gauss_legendre(nodes);
    let h = (hi - lo) / panels as f64;
    (0..panels)
        .flat_map(|k| {
            let mid = lo + (k as f64 + 0.5) * h;
            rule.iter()
                .map(move |&(x, w)| (mid + 0.5 * h * x, 0.5 * h * w))
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Pictures
// ---------------------------------------------------------------------------------------------

/// Where [`surface_svg`] looks from: the viewer is at azimuth `azimuth_deg` (degrees about
/// +z, from +x towards +y) and elevation `elevation_deg` (degrees above the xy plane), looking
/// along the opposite direction, with +z pointing up the picture (unless looking straight
/// down or up); the picture is `width_px` pixels wide. Non-finite angles count as 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// Degrees about +z, from +x towards +y.
    pub azimuth_deg: f64,
    /// Degrees above the xy plane.
    pub elevation_deg: f64,
    /// Picture width in pixels (clamped to 16–16384); the height follows the mesh.
    pub width_px: u32,
}

impl Default for View {
    /// A three-quarter view from above (35°, 25°), 800 pixels wide: all three axes
    /// foreshortened differently, so the shape reads as 3-D.
    fn default() -> Self {
        View {
            azimuth_deg: 35.0,
            elevation_deg: 25.0,
            width_px: 800,
        }
    }
}

/// Dot colour of a valence-5 vertex.
pub const VALENCE_5_BLUE: [u8; 3] = [30, 90, 230];
/// Dot colour of a valence-7 vertex.
pub const VALENCE_7_RED: [u8; 3] = [220, 30, 30];
/// Dot colour of a vertex of any valence but 5, 6 and 7.
pub const VALENCE_OTHER_ORANGE: [u8; 3] = [245, 150, 20];

/// The dot colour of a vertex of `valence` in a remeshed triangle mesh, where valence 6 is
/// regular (no dot) and irregular vertices are what one looks for: 5 blue, 7 red, others
/// orange.
pub fn valence_colour(valence: usize) -> Option<[u8; 3]> {
    match valence {
        6 => None,
        5 => Some(VALENCE_5_BLUE),
        7 => Some(VALENCE_7_RED),
        _ => Some(VALENCE_OTHER_ORANGE),
    }
}

/// Each vertex's valence: how many distinct vertices share an edge with it (on a closed
/// manifold mesh, also how many triangles meet there). Indices at or beyond `vertex_count`
/// are ignored.
pub fn vertex_valences(vertex_count: usize, triangles: &[[u32; 3]]) -> Vec<usize> {
    let mut edges: Vec<(u32, u32)> = triangles
        .iter()
        .flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)])
        .filter(|&(i, j)| i != j)
        .map(|(i, j)| (i.min(j), i.max(j)))
        .collect();
    edges.sort_unstable();
    edges.dedup();
    let mut valence = vec![0; vertex_count];
    for (i, j) in edges {
        let (i, j) = (i as usize, j as usize);
        if i < vertex_count && j < vertex_count {
            valence[i] += 1;
            valence[j] += 1;
        }
    }
    valence
}

/// The orthographic camera of a [`View`]: `toward` points at the viewer, `right` and `up`
/// span the picture plane (right × up = toward, so counter-clockwise seen from outside is
/// counter-clockwise on the picture for a face turned towards the viewer).
struct Camera {
    toward: DVec3,
    right: DVec3,
    up: DVec3,
}

impl Camera {
    fn new(view: &View) -> Self {
        // A non-finite angle would make every pixel NaN; 0 at least gives a picture.
        let finite_or_zero = |deg: f64| {
            if deg.is_finite() {
                deg.to_radians()
            } else {
                0.0
            }
        };
        let (sa, ca) = finite_or_zero(view.azimuth_deg).sin_cos();
        let (se, ce) = finite_or_zero(view.elevation_deg).sin_cos();
        Camera {
            toward: DVec3::new(ce * ca, ce * sa, se),
            right: DVec3::new(-sa, ca, 0.0),
            up: DVec3::new(-se * ca, -se * sa, ce),
        }
    }

    /// Picture-plane coordinates (x right, y up) of `p`.
    fn plane(&self, p: [f64; 3]) -> (f64, f64) {
        let p = DVec3::from(p);
        (p.dot(self.right), p.dot(self.up))
    }
}

/// The map from picture-plane coordinates to pixels.
struct Fit {
    scale: f64,
    min_x: f64,
    max_y: f64,
    left: f64,
    top: f64,
}

impl Fit {
    fn px(&self, (x, y): (f64, f64)) -> (f64, f64) {
        (
            self.left + (x - self.min_x) * self.scale,
            self.top + (self.max_y - y) * self.scale,
        )
    }
}

/// An orthographic picture of a triangle mesh (such as the dual mesh of a surface
/// remeshing), seen as [`View`] says.
///
/// Triangles facing away from the viewer are culled (the mesh is counter-clockwise seen from
/// outside); the rest are painted far to near by centroid depth, ties by index so that the
/// picture is deterministic, each filled light grey shaded by Lambert's law for a light above
/// left of the viewer, with thin dark edges. A vertex with `Some(colour)` in `vertex_colour`
/// (see [`valence_colour`]) is drawn as a dot on top if one of its triangles faces the viewer;
/// on a non-convex surface such a dot may show through a fold in front of it, and painter's
/// order may misdraw interpenetrating folds. Edge width and dot size follow the mean edge
/// length on the picture, so that dense meshes stay legible.
///
/// The picture is `view.width_px` wide and as high as the mesh needs: the projected bounding
/// box of all finite vertices is fitted into it with a margin (the same framing whatever is
/// culled). Triangles with an out-of-range index or a non-finite corner are skipped, a
/// `vertex_colour` shorter than `vertices` leaves the rest undotted; nothing panics.
pub fn surface_svg(
    vertices: &[[f64; 3]],
    triangles: &[[u32; 3]],
    vertex_colour: &[Option<[u8; 3]>],
    view: View,
) -> String {
    let camera = Camera::new(&view);
    let width = f64::from(view.width_px.clamp(16, 16384));
    let finite = |p: &[f64; 3]| p.iter().all(|v| v.is_finite());

    let (mut min_x, mut max_x, mut min_y, mut max_y) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in vertices.iter().filter(|p| finite(p)) {
        let (x, y) = camera.plane(*p);
        min_x = min_x.min(x);
        max_x = max_x.max(x);
        min_y = min_y.min(y);
        max_y = max_y.max(y);
    }
    let extent = (max_x - min_x).max(max_y - min_y);
    if !extent.is_finite() || extent < 0.0 {
        // No finite vertex, or a box too large for f64: frame the origin rather than write an
        // infinitely high picture.
        (min_x, max_x, min_y, max_y) = (0.0, 0.0, 0.0, 0.0);
    }
    let margin = 0.05 * width;
    let extent = (max_x - min_x).max(max_y - min_y);
    let px_per_unit = if extent > 0.0 {
        (width - 2.0 * margin) / extent
    } else {
        1.0
    };
    let height = (max_y - min_y) * px_per_unit + 2.0 * margin;
    let fit = Fit {
        scale: px_per_unit,
        min_x,
        max_y,
        left: 0.5 * (width - (max_x - min_x) * px_per_unit),
        top: margin,
    };

    let light = (camera.toward * 0.8 + camera.up * 0.5 + camera.right * -0.35).normalize();
    // (depth, index, Lambert factor) of the faces turned towards the viewer.
    let mut faces: Vec<(f64, usize, f64)> = Vec::new();
    let mut visible = vec![false; vertices.len()];
    let mut edge_px = 0.0;
    for (k, t) in triangles.iter().enumerate() {
        let Some([a, b, c]) = corners(vertices, t).filter(|ps| ps.iter().all(|p| p.is_finite()))
        else {
            continue;
        };
        let n = (b - a).cross(c - a);
        // Only faces turned strictly towards the viewer: this also culls edge-on, zero-area
        // and overflowing (NaN) faces.
        let facing = n.dot(camera.toward);
        if facing.is_nan() || facing <= 0.0 {
            continue;
        }
        let depth = (a + b + c).dot(camera.toward) / 3.0;
        faces.push((depth, k, (n.dot(light) / n.length()).max(0.0)));
        for &i in t {
            visible[i as usize] = true;
        }
        edge_px += ((b - a).length() + (c - b).length() + (a - c).length()) / 3.0 * px_per_unit;
    }
    faces.sort_by(|p, q| p.0.total_cmp(&q.0).then(p.1.cmp(&q.1)));
    let mean_edge_px = if faces.is_empty() {
        10.0
    } else {
        edge_px / faces.len() as f64
    };

    let mut svg = Svg::new(width, height);
    let _ = writeln!(
        svg.buffer(),
        "<g stroke=\"#333333\" stroke-width=\"{}\" stroke-linejoin=\"round\">",
        num((mean_edge_px / 12.0).clamp(0.15, 0.6))
    );
    for &(_, k, lambert) in &faces {
        let t = triangles[k];
        let mut path = PathData::new();
        path.polygon(
            t.iter()
                .map(|&i| fit.px(camera.plane(vertices[i as usize]))),
        );
        // Light grey in full light, a third of that where the light misses: enough range to
        // read the shape, and the edges stay visible on the darkest faces.
        let grey = (225.0 * (0.35 + 0.65 * lambert)).round() as u8;
        path.write(&mut svg, &format!("fill=\"{}\"", hex([grey; 3])));
    }
    svg.raw("</g>\n");

    let radius = num((mean_edge_px / 4.0).clamp(1.0, 4.0));
    let _ = writeln!(
        svg.buffer(),
        "<g stroke=\"#222222\" stroke-width=\"{}\">",
        num((mean_edge_px / 20.0).clamp(0.2, 0.6))
    );
    for (i, p) in vertices.iter().enumerate() {
        let Some(Some(colour)) = vertex_colour.get(i) else {
            continue;
        };
        if !visible[i] {
            continue;
        }
        let (x, y) = fit.px(camera.plane(*p));
        let _ = writeln!(
            svg.buffer(),
            "<circle cx=\"{}\" cy=\"{}\" r=\"{radius}\" fill=\"{}\"/>",
            num(x),
            num(y),
            hex(*colour)
        );
    }
    svg.raw("</g>\n");
    svg.finish()
}

fn hex([r, g, b]: [u8; 3]) -> String {
    format!("#{r:02x}{g:02x}{b:02x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        for n in [2, 5, 10] {
            let rule = gauss_legendre(n);
            for degree in 0..2 * n {
                let got: f64 = rule.iter().map(|&(x, w)| w * x.powi(degree as i32)).sum();
                let want = if degree % 2 == 0 {
                    2.0 / (degree as f64 + 1.0)
                } else {
                    0.0
                };
                assert!(
                    (got - want).abs() < 1e-14,
                    "n {n}, x^{degree}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn icosahedron_has_twenty_outward_unit_faces() {
        let m = icosahedron();
        assert_eq!(m.vertices.len(), 12);
        assert_eq!(m.triangles.len(), 20);
        for v in &m.vertices {
            assert!((DVec3::from(*v).length() - 1.0).abs() < 1e-15);
        }
        for t in &m.triangles {
            let [a, b, c] = corners(&m.vertices, t).unwrap();
            assert!((b - a).cross(c - a).dot(a) > 0.0);
        }
    }

    #[test]
    fn vertex_limit_is_an_error_with_its_line() {
        let text = "v 0 0 0\nv 1 0 0\n# third\nv 0 1 0\nf 1 2 3\n";
        assert!(read_obj_limited(text, 3).is_ok());
        assert_eq!(
            read_obj_limited(text, 2),
            Err(ObjError::TooManyVertices { line: 4, limit: 2 })
        );
    }

    #[test]
    fn indices_resolve_at_the_edges_of_their_range() {
        assert_eq!(resolve_index(1, 3), Some(0));
        assert_eq!(resolve_index(3, 3), Some(2));
        assert_eq!(resolve_index(4, 3), None);
        assert_eq!(resolve_index(-1, 3), Some(2));
        assert_eq!(resolve_index(-3, 3), Some(0));
        assert_eq!(resolve_index(-4, 3), None);
        assert_eq!(resolve_index(0, 3), None);
        assert_eq!(resolve_index(i64::MIN, 3), None);
        assert_eq!(resolve_index(i64::MAX, 3), None);
        assert_eq!(resolve_index(-1, 0), None);
        assert_eq!(resolve_index(-1, MAX_VERTICES), Some(u32::MAX - 1));
    }
}
