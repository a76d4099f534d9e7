//! Typed errors: one small `Copy` enum per concern, with `From` conversions into [`Error`].

use core::fmt;

/// Why a polygon (or a named domain's parameters) was rejected as a domain.
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DomainError {
    /// A ring has fewer than three vertices.
    TooFewVertices {
        /// Index of the ring (0 is the outer ring).
        ring: usize,
    },
    /// A vertex coordinate is NaN or infinite, or outside the accepted coordinate range.
    NonFiniteVertex {
        /// Index of the vertex in the caller's vertex list.
        index: usize,
    },
    /// The domain's extent (the longer side of its bounding box) is below
    /// [`crate::geometry::MIN_EXTENT`].
    ExtentTooSmall,
    /// A vertex lies farther from the origin than [`crate::geometry::MAX_OFFSET_RATIO`] times
    /// the domain's extent (along either axis).
    FarFromOrigin {
        /// Index of the vertex in the caller's vertex list.
        index: usize,
    },
    /// Two consecutive vertices of a ring are equal.
    DuplicateVertex {
        /// Index of the second of the two equal vertices.
        index: usize,
    },
    /// A ring (or the whole domain) encloses no area.
    ZeroArea,
    /// Two edges cross or touch where they are not neighbours in their ring.
    SelfIntersection {
        /// Index of the first vertex of one offending edge.
        edge_a: usize,
        /// Index of the first vertex of the other offending edge.
        edge_b: usize,
    },
    /// A hole is not strictly inside the outer ring (or lies inside another hole).
    HoleOutsideOuter {
        /// Index of the ring (1 is the first hole).
        ring: usize,
    },
    /// A named domain's parameters are invalid (zero or negative size, unknown name).
    BadParameters,
    /// The polygon needs more storage than the caller's buffers hold.
    BufferTooSmall {
        /// Elements needed.
        needed: usize,
        /// Elements provided.
        got: usize,
    },
}

impl fmt::Display for DomainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::TooFewVertices { ring } => write!(f, "ring {ring} has fewer than 3 vertices"),
            Self::NonFiniteVertex { index } => {
                write!(
                    f,
                    "vertex {index} is not finite or is out of the accepted range"
                )
            }
            Self::ExtentTooSmall => write!(f, "the domain is smaller than the accepted extent"),
            Self::FarFromOrigin { index } => write!(
                f,
                "vertex {index} is too far from the origin for the domain's extent"
            ),
            Self::DuplicateVertex { index } => {
                write!(f, "vertex {index} repeats the vertex before it")
            }
            Self::ZeroArea => write!(f, "the domain has zero area"),
            Self::SelfIntersection { edge_a, edge_b } => {
                write!(
                    f,
                    "edges starting at vertices {edge_a} and {edge_b} intersect"
                )
            }
            Self::HoleOutsideOuter { ring } => {
                write!(f, "hole {ring} is not strictly inside the outer ring")
            }
            Self::BadParameters => write!(f, "invalid domain parameters"),
            Self::BufferTooSmall { needed, got } => {
                write!(f, "domain buffer too small: needed {needed}, got {got}")
            }
        }
    }
}

impl core::error::Error for DomainError {}

/// Why a triangle mesh (or its vertex density) was rejected as a surface.
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshError {
    /// The mesh has no triangles.
    NoTriangles,
    /// More triangles or vertices than `u32` indices (and the buffers' offsets) hold.
    TooLarge,
    /// A vertex coordinate is NaN, infinite or beyond
    /// [`crate::surface::MAX_COORDINATE`].
    NonFiniteVertex {
        /// Index of the vertex.
        vertex: usize,
    },
    /// A triangle names a vertex that does not exist.
    IndexOutOfRange {
        /// Index of the triangle.
        triangle: usize,
        /// The vertex index it names.
        index: u32,
    },
    /// A triangle repeats a vertex or has (next to) no area
    /// ([`crate::surface::DEGENERATE_TRIANGLE`]).
    DegenerateTriangle {
        /// Index of the triangle.
        triangle: usize,
    },
    /// An edge is shared by more than two triangles.
    NonManifoldEdge {
        /// The lowest-numbered triangle holding it.
        triangle: usize,
        /// Its edge (corner `edge` to corner `edge + 1`).
        edge: usize,
    },
    /// Two triangles run along their shared edge in the same direction: their orientations
    /// disagree (or the surface is not orientable).
    InconsistentOrientation {
        /// The higher-numbered of the two triangles.
        triangle: usize,
        /// Its edge (corner `edge` to corner `edge + 1`).
        edge: usize,
    },
    /// The vertex density is negative, NaN or infinite at a vertex.
    BadDensity {
        /// Index of the vertex.
        vertex: usize,
    },
    /// The vertex density has a different number of values than the mesh has vertices.
    DensityLength {
        /// Values needed (the vertex count).
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// The density integrates to zero over the mesh.
    ZeroMass,
    /// The mesh needs more storage than the caller's buffer holds.
    BufferTooSmall {
        /// Elements needed.
        needed: usize,
        /// Elements provided.
        got: usize,
    },
}

impl fmt::Display for MeshError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NoTriangles => write!(f, "the mesh has no triangles"),
            Self::TooLarge => write!(f, "the mesh has more triangles or vertices than u32 indices hold"),
            Self::NonFiniteVertex { vertex } => write!(
                f,
                "vertex {vertex} is not finite or is out of the accepted range"
            ),
            Self::IndexOutOfRange { triangle, index } => write!(
                f,
                "triangle {triangle} names vertex {index}, which does not exist"
            ),
            Self::DegenerateTriangle { triangle } => {
                write!(f, "triangle {triangle} repeats a vertex or has no area")
            }
            Self::NonManifoldEdge { triangle, edge } => write!(
                f,
                "edge {edge} of triangle {triangle} is shared by more than two triangles (non-manifold)"
            ),
            Self::InconsistentOrientation { triangle, edge } => write!(
                f,
                "edge {edge} of triangle {triangle} runs the same way as in its neighbour (inconsistent orientation)"
            ),
            Self::BadDensity { vertex } => {
                write!(f, "the density at vertex {vertex} is negative or not finite")
            }
            Self::DensityLength { expected, got } => write!(
                f,
                "the density has {got} values for {expected} vertices"
            ),
            Self::ZeroMass => write!(f, "the density integrates to zero over the mesh"),
            Self::BufferTooSmall { needed, got } => {
                write!(f, "mesh buffer too small: needed {needed}, got {got}")
            }
        }
    }
}

impl core::error::Error for MeshError {}

/// Errors of the cell, energy and gradient evaluation.
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Error {
    /// A caller buffer is shorter than the problem needs.
    BufferTooSmall {
        /// Elements needed.
        needed: usize,
        /// Elements provided.
        got: usize,
    },
    /// No sites were given.
    NoSites,
    /// The number of sites exceeds what the workspace was sized for, or what u32 indices hold.
    TooManySites {
        /// Sites given.
        n: usize,
        /// Sites the workspace holds.
        capacity: usize,
    },
    /// The sites slice has odd length (it holds x, y pairs).
    OddCoordinateCount,
    /// The sites slice of a surface problem is not a whole number of x, y, z triples.
    SurfaceCoordinateCount,
    /// A site has a NaN or infinite coordinate, or one beyond the accepted range.
    NonFiniteSite {
        /// Index of the site.
        index: usize,
    },
    /// A site lies outside the domain.
    SiteOutsideDomain {
        /// Index of the site.
        index: usize,
    },
    /// Two sites have identical coordinates.
    DuplicateSites {
        /// Index of one site.
        a: usize,
        /// Index of the other site.
        b: usize,
    },
    /// A cell needed more polygon vertices than the per-cell scratch holds.
    CellTooComplex {
        /// Index of the site whose cell overflowed.
        site: usize,
    },
    /// The neighbour-list pool of the workspace overflowed.
    NeighbourPoolFull {
        /// Index of the site being recorded.
        site: usize,
    },
    /// The density returned a negative, NaN or infinite value.
    BadDensity {
        /// Index of the site whose cell was being integrated.
        site: usize,
    },
    /// The domain is invalid.
    InvalidDomain(DomainError),
    /// The surface mesh (or its density) is invalid.
    InvalidMesh(MeshError),
    /// A setting of an optimiser is out of its range (negative, NaN, infinite, …).
    InvalidParameter {
        /// The setting's name.
        name: &'static str,
    },
    /// In a region-restricted minimisation, a free site's cell came to share an edge with a
    /// site whose cell is not evaluated (the frame around the free sites is too thin for the
    /// move): the region's energy would no longer be the whole energy's change.
    RegionFrameBreached {
        /// Position of the free site in the region.
        site: usize,
    },
    /// In a region-restricted minimisation on a periodic domain, the region wraps around the
    /// torus: a frame cell reaches the rectangle the region is unwrapped into, so its sites
    /// have no one image that all its cells agree on (use smaller radii, or more sites).
    RegionSpansPeriod,
    /// The energy's curvature along the first Lanczos vector ([`crate::lanczos`]) is beyond
    /// f64's range: some sites are so close against their spacing (1e-150 of it and less)
    /// that the Hessian's entries, which grow as the inverse distances, overflow.
    CurvatureOverflow,
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::BufferTooSmall { needed, got } => {
                write!(f, "buffer too small: needed {needed}, got {got}")
            }
            Self::NoSites => write!(f, "no sites given"),
            Self::TooManySites { n, capacity } => {
                write!(f, "{n} sites exceed the capacity of {capacity}")
            }
            Self::OddCoordinateCount => write!(f, "the coordinate slice has odd length"),
            Self::SurfaceCoordinateCount => {
                write!(
                    f,
                    "the coordinate slice is not a whole number of x, y, z triples"
                )
            }
            Self::NonFiniteSite { index } => {
                write!(
                    f,
                    "site {index} is not finite or is out of the accepted range"
                )
            }
            Self::SiteOutsideDomain { index } => write!(f, "site {index} lies outside the domain"),
            Self::DuplicateSites { a, b } => write!(f, "sites {a} and {b} coincide"),
            Self::CellTooComplex { site } => {
                write!(f, "the cell of site {site} has too many vertices")
            }
            Self::NeighbourPoolFull { site } => {
                write!(f, "neighbour pool full while recording site {site}")
            }
            Self::BadDensity { site } => {
                write!(
                    f,
                    "the density is negative or not finite in the cell of site {site}"
                )
            }
            Self::InvalidDomain(e) => write!(f, "invalid domain: {e}"),
            Self::InvalidMesh(e) => write!(f, "invalid mesh: {e}"),
            Self::InvalidParameter { name } => write!(f, "invalid setting: {name}"),
            Self::RegionFrameBreached { site } => write!(
                f,
                "free site {site} of the region reached beyond its frame (make the frame thicker)"
            ),
            Self::CurvatureOverflow => write!(
                f,
                "the curvature overflows f64 (sites nearly coincident against their spacing)"
            ),
            Self::RegionSpansPeriod => {
                write!(f, "the region wraps around the torus (use smaller radii)")
            }
        }
    }
}

impl core::error::Error for Error {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            Self::InvalidDomain(e) => Some(e),
            Self::InvalidMesh(e) => Some(e),
            _ => None,
        }
    }
}

impl From<DomainError> for Error {
    fn from(e: DomainError) -> Self {
        Self::InvalidDomain(e)
    }
}

impl From<MeshError> for Error {
    fn from(e: MeshError) -> Self {
        Self::InvalidMesh(e)
    }
}
