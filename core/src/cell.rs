//! One restricted Voronoi cell, by half-plane clipping, certified by the security radius.
//!
//! The cell of site `x_i` starts as a convex region containing it — the domain itself (convex
//! domains), the domain's bounding box (non-convex domains, intersected with the convex pieces
//! afterwards), or the box `x_i + [−W/2, W/2] × [−H/2, H/2]` (periodic domains, whose edges are
//! the bisectors with `x_i`'s own images). It is then cut by the bisector of each nearby site,
//! visiting grid buckets (or the k-d tree the grid keeps for very uneven sites) nearest-first.
//!
//! **Certificate (security radius).** Let `r` be the largest distance from `x_i` to a vertex
//! of the current polygon. A site `x_j` with `|x_j − x_i| ≥ 2r` cannot cut it: its bisector is
//! at distance `|x_j − x_i|/2 ≥ r` from `x_i`. The search stops once every unvisited bucket is
//! at least `2r` away, so the cell is exact whatever the configuration — never a fixed
//! neighbour count.
//!
//! **Hinted cells.** A cell can also be built from the neighbours its site had at the previous
//! evaluation ([`CellBuilder`]'s hinted build): the polygon of their bisectors
//! ([`crate::canonical`]), accepted if it lies inside the (convex) domain and no other site
//! within twice its radius cuts it — a count over the same buckets, with no clipping and no
//! sorting, or no count at all while the sites around it have moved too little since their
//! last one ([`crate::clearance`]). Interior cells are rebuilt from their neighbours after
//! clipping too, so all ways give the same bits.
//!
//! All geometry is in coordinates relative to the site, which keeps rounding proportional to
//! the cell's size rather than to the coordinates' magnitude.

use glam::DVec2;

use crate::canonical::{margin_squared, rebuild, Sides, MAX_SIDES};
use crate::clearance::Drift;
use crate::clip::{clip_step, ClipOutcome, Overflow, Polygon, BOUNDARY, INTERNAL, SNAP_TOLERANCE};
use crate::density::Density;
use crate::domain::{wrap, Domain};
use crate::error::Error;
use crate::geometry::{polygon_moments_exact, Aabb, Moments};
use crate::grid::{split_axis, split_box, SiteGrid, LEAF, TREE_DEPTH};
use crate::quadrature::{QuadratureRule, BATCH};

/// Most convex fragments one cell may have in a non-convex domain.
pub const MAX_FRAGMENTS: usize = 128;

/// Most vertices of all fragments of one cell together.
pub const FRAGMENT_CAPACITY: usize = 512;

/// The pieces of one cell: a single convex polygon in convex and periodic domains, several
/// (one per convex piece of the domain it meets) in non-convex ones.
#[derive(Clone)]
pub struct Fragments {
    vertices: [DVec2; FRAGMENT_CAPACITY],
    labels: [u32; FRAGMENT_CAPACITY],
    ends: [u16; MAX_FRAGMENTS],
    count: usize,
}

impl Default for Fragments {
    fn default() -> Self {
        Self::new()
    }
}

impl Fragments {
    /// No fragments.
    pub const fn new() -> Self {
        Fragments {
            vertices: [DVec2::ZERO; FRAGMENT_CAPACITY],
            labels: [0; FRAGMENT_CAPACITY],
            ends: [0; MAX_FRAGMENTS],
            count: 0,
        }
    }

    fn clear(&mut self) {
        self.count = 0;
    }

    fn vertex_count(&self) -> usize {
        if self.count == 0 {
            0
        } else {
            self.ends[self.count - 1] as usize
        }
    }

    fn push(&mut self, p: &Polygon) -> Result<(), Overflow> {
        let start = self.vertex_count();
        let end = start + p.len();
        if self.count == MAX_FRAGMENTS || end > FRAGMENT_CAPACITY {
            return Err(Overflow);
        }
        self.vertices[start..end].copy_from_slice(p.vertices());
        self.labels[start..end].copy_from_slice(p.labels());
        self.ends[self.count] = end as u16;
        self.count += 1;
        Ok(())
    }

    /// Number of fragments.
    pub fn len(&self) -> usize {
        self.count
    }

    /// True if there is no fragment.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Fragment `k`: its vertices (relative to the site) and edge labels.
    pub fn fragment(&self, k: usize) -> (&[DVec2], &[u32]) {
        let start = if k == 0 { 0 } else { self.ends[k - 1] as usize };
        let end = self.ends[k] as usize;
        (&self.vertices[start..end], &self.labels[start..end])
    }
}

/// A computed cell, borrowed from the [`CellBuilder`] that made it.
pub struct Cell<'b> {
    /// Index of the site.
    pub site: usize,
    /// The site's position.
    pub position: DVec2,
    /// Moments about the site: mass, `∫ρ(x − x_i)`, and the cell's energy `∫ρ|x − x_i|²`.
    pub moments: Moments,
    /// True if an edge of the cell (longer than rounding debris) lies on the domain boundary.
    pub touches_boundary: bool,
    /// Mean distance from the site to the cell's vertices (Lu 2012 §4's `w_i`); vertices that
    /// only split an edge at a seam between convex pieces are not counted.
    pub mean_spoke: f64,
    /// False if the cell had more fragments than [`FRAGMENT_CAPACITY`] holds (a cell spanning
    /// hundreds of pieces of a non-convex domain): moments, neighbours and flags are still
    /// exact, only [`Cell::fragment`] shows part of the geometry.
    pub fragments_complete: bool,
    polygon: &'b Polygon,
    fragments: Option<&'b Fragments>,
    neighbours: &'b [u32],
    neighbour_slots: &'b [u32],
    /// Whether the cell was built from hinted neighbours rather than clipped.
    pub(crate) from_hint: bool,
}

impl Cell<'_> {
    /// The distinct sites sharing an edge with this cell, in edge order. Edges no longer than
    /// `1e-10` of the domain's extent are rounding debris of a degenerate vertex (or slivers far
    /// below any meshing scale), not neighbours; the cell's moments still include them.
    pub fn neighbours(&self) -> &[u32] {
        self.neighbours
    }

    /// [`Cell::neighbours`] as grid slots.
    pub(crate) fn neighbour_slots(&self) -> &[u32] {
        self.neighbour_slots
    }

    /// Number of convex fragments (1 except in non-convex domains).
    pub fn fragment_count(&self) -> usize {
        match self.fragments {
            Some(f) => f.len(),
            None => 1,
        }
    }

    /// Fragment `k`: vertices relative to the site, counter-clockwise, and edge labels (a site
    /// index, [`BOUNDARY`] or [`INTERNAL`]).
    pub fn fragment(&self, k: usize) -> (&[DVec2], &[u32]) {
        match self.fragments {
            Some(f) => f.fragment(k),
            None => (self.polygon.vertices(), self.polygon.labels()),
        }
    }

    /// Calls `f(a, b, label)` for every edge `a → b` of every fragment (vertices relative to
    /// the site).
    pub fn for_each_edge(&self, mut f: impl FnMut(DVec2, DVec2, u32)) {
        for k in 0..self.fragment_count() {
            let (v, l) = self.fragment(k);
            // The next vertex without a division per edge (this runs for every edge of
            // every cell at each Hessian assembly).
            let last = v.len().saturating_sub(1);
            for e in 0..v.len() {
                let next = if e == last { 0 } else { e + 1 };
                f(v[e], v[next], l[e]);
            }
        }
    }
}

/// Computes cells one at a time, with its own scratch polygons (about 20 KB).
pub struct CellBuilder<'g, 'd> {
    domain: Domain<'d>,
    grid: &'g SiteGrid<'g>,
    /// Ping-pong buffers of the convex cell; `cur` is the live one.
    bufs: [Polygon; 2],
    cur: usize,
    /// The convex piece being intersected, and the ping-pong buffers of that intersection.
    piece: Polygon,
    piece_bufs: [Polygon; 2],
    fragments: Fragments,
    outline: Outline,
    near: Near,
    /// The domain's extent (its bounding box's longer side), once rather than per cell.
    extent: f64,
    /// Whether cells of convex and periodic domains get their outline (neighbours, boundary
    /// flag, mean spoke).
    topology: bool,
    /// Whether the current cell was rebuilt from its neighbours ([`crate::canonical`]).
    rebuilt: bool,
    /// The neighbours (slots) of the last cell, if rebuilt: see [`CellBuilder::hint`].
    hint: [u32; MAX_SIDES],
    hint_len: usize,
    /// This evaluation's displacements since the snapshot of the sites ([`crate::clearance`]).
    drift: Drift<'g>,
    /// The clearance bound the last cell leaves with its hint (`−∞`: none).
    clearance: f64,
    /// Whether the last cell was certified by its bound alone.
    cleared: bool,
}

impl<'g, 'd> CellBuilder<'g, 'd> {
    /// A builder over `domain` and the grid of its sites.
    pub fn new(domain: Domain<'d>, grid: &'g SiteGrid<'g>) -> Self {
        CellBuilder {
            domain,
            grid,
            bufs: [Polygon::new(), Polygon::new()],
            cur: 0,
            piece: Polygon::new(),
            piece_bufs: [Polygon::new(), Polygon::new()],
            fragments: Fragments::new(),
            outline: Outline::new(),
            near: Near::new(),
            extent: domain.extent(),
            topology: true,
            rebuilt: false,
            hint: [0; MAX_SIDES],
            hint_len: 0,
            drift: Drift::NONE,
            clearance: f64::NEG_INFINITY,
            cleared: false,
        }
    }

    /// The same builder, certifying hinted cells by their clearance bounds under `drift`
    /// where they allow ([`crate::clearance`]).
    pub(crate) fn with_drift(mut self, drift: Drift<'g>) -> Self {
        self.drift = drift;
        self
    }

    /// The same builder, making the outline of cells in convex and periodic domains only if
    /// `topology` (without it their neighbour lists are empty, their boundary flag false and
    /// their mean spoke 0; for [`crate::energy::evaluate_moments_on`]).
    pub(crate) fn with_topology(mut self, topology: bool) -> Self {
        self.topology = topology;
        self
    }

    /// The site in grid slot `slot`.
    pub(crate) fn site_of_slot(&self, slot: usize) -> usize {
        self.grid.site_of_slot(slot)
    }

    /// The start polygon of the cell of `slot` in `bufs[0]`; true if the domain is convex
    /// (or periodic), so the clipped cell is the cell.
    fn start(&mut self, slot: usize) -> Result<bool, Error> {
        let grid = self.grid;
        let site = grid.site_of_slot(slot);
        let p = grid.position(slot);
        let too_complex = |_: Overflow| Error::CellTooComplex { site };
        self.cur = 0;
        let start = &mut self.bufs[0];
        Ok(match &self.domain {
            Domain::Convex(c) => {
                c.start_polygon(p, start).map_err(too_complex)?;
                true
            }
            Domain::Periodic(d) => {
                let h = d.size() * 0.5;
                push_box(start, Aabb::new(-h, h), slot as u32).map_err(too_complex)?;
                true
            }
            _ => {
                let b = self.domain.bounding_box().translated(-p);
                push_box(start, b, BOUNDARY).map_err(too_complex)?;
                false
            }
        })
    }

    /// The neighbours (grid slots, in edge order) of the last cell built, if it was rebuilt
    /// from them (see [`crate::canonical`]); else empty. A hint for the next evaluation.
    pub(crate) fn hint(&self) -> &[u32] {
        &self.hint[..self.hint_len]
    }

    /// [`CellBuilder::hint`] as all [`MAX_SIDES`] slots (those past its length unspecified).
    pub(crate) fn hint_slots(&self) -> &[u32; MAX_SIDES] {
        &self.hint
    }

    /// The clearance bound the last cell leaves with its hint ([`crate::clearance`]; `−∞` if
    /// none), and whether that cell was certified by its bound alone.
    pub(crate) fn clearance(&self) -> (f64, bool) {
        (self.clearance, self.cleared)
    }

    /// The cell of the site in grid slot `slot`, with its moments under `density`.
    ///
    /// # Errors
    /// [`Error::DuplicateSites`], [`Error::CellTooComplex`], [`Error::BadDensity`].
    ///
    /// Interior cells of convex domains are rebuilt from their neighbours where that is well
    /// conditioned ([`crate::canonical`]), so that their bits do not depend on the order of
    /// the cuts.
    pub fn build<D: Density>(
        &mut self,
        slot: usize,
        density: &D,
        rule: &QuadratureRule,
    ) -> Result<Cell<'_>, Error> {
        let convex_domain = self.start(slot)?;
        (self.clearance, self.cleared) = (f64::NEG_INFINITY, false);
        let grid = self.grid;
        let (site, p) = (grid.site_of_slot(slot), grid.position(slot));
        match grid.tree {
            Some(root) => self.clip_by_tree(slot, site, p, root)?,
            None => self.clip_by_neighbours(slot, site, p)?,
        }
        self.rebuilt = false;
        if let Domain::Convex(_) = self.domain {
            let sides = Sides::new(self.bufs[self.cur].labels(), |l| {
                grid.position(l as usize) - p
            });
            if let Some(sides) = sides {
                let [a, b] = &mut self.bufs;
                let out = if self.cur == 0 { b } else { a };
                if rebuild(&sides, coordinate_scale(p), out) {
                    self.cur ^= 1;
                    self.rebuilt = true;
                }
            }
        }
        self.finish(slot, convex_domain, density, rule)
    }

    /// The cell of `slot`, built from `hint` (its neighbours' slots in edge order, from an
    /// earlier evaluation) if they make it, else clipped as [`CellBuilder::build`] does: the
    /// same cell, with the same bits, either way (see [`crate::canonical`]).
    ///
    /// They make it if they bound a well-conditioned interior cell of a convex domain (the
    /// rebuild's conditions), that cell lies inside the domain by the margin, and every other
    /// site within twice its radius (and the margin) clears it by the margin too. That
    /// certificate needs no clipping and no sorting: the cell's clearance `bound` from an
    /// earlier count if the sites have moved too little to reach it ([`crate::clearance`]),
    /// else a pass over the 3×3 block (and the rings beyond, as far as the radius reaches)
    /// counting the sites within reach, which must be the hinted ones alone, and an exact test
    /// of each other one only where there are more.
    pub(crate) fn build_hinted<D: Density>(
        &mut self,
        slot: usize,
        hint: &[u32],
        bound: f64,
        density: &D,
        rule: &QuadratureRule,
    ) -> Result<Cell<'_>, Error> {
        if self.certify_hint(slot, hint, bound) {
            self.cur = 0;
            self.rebuilt = true;
            let mut cell = self.finish(slot, true, density, rule)?;
            cell.from_hint = true;
            return Ok(cell);
        }
        self.build(slot, density, rule)
    }

    /// Builds the cell of `slot` from `hint` into `bufs[0]` and certifies it (see
    /// [`CellBuilder::build_hinted`]).
    fn certify_hint(&mut self, slot: usize, hint: &[u32], bound: f64) -> bool {
        (self.clearance, self.cleared) = (f64::NEG_INFINITY, false);
        let grid = self.grid;
        let Domain::Convex(domain) = &self.domain else {
            return false;
        };
        if grid.tree.is_some() || grid.period.is_some() {
            return false;
        }
        let p = grid.position(slot);
        let Some(sides) = Sides::new(hint, |l| grid.position(l as usize) - p) else {
            return false;
        };
        let scale = coordinate_scale(p);
        let cell = &mut self.bufs[0];
        if !rebuild(&sides, scale, cell) {
            return false;
        }
        let r2 = cell.max_norm_squared();
        let (radius, margin) = (libm::sqrt(r2), libm::sqrt(margin_squared(r2, scale)));
        if !domain.holds_inside(p, cell.vertices(), radius, margin) {
            return false;
        }
        // Every site at more than 2(R + margin) clears every vertex by the margin.
        let reach = 2.0 * (radius + margin);
        let bucket = grid.bucket_coords(p);
        let gap = block_gap(grid, p, bucket);
        let clearance = self.drift.carried(grid, bucket, bound, gap);
        if self.drift.clears(clearance, reach) {
            (self.clearance, self.cleared) = (clearance, true);
            return true;
        }
        let mut count = Reaching {
            reach2: reach * reach,
            count: 0,
        };
        // The block holds the site itself (at distance 0), which is not counted; counting
        // never fails.
        let (within, beyond2) = within_block(grid, p, bucket, count.reach2);
        count.count = within.saturating_sub(1);
        let _ = visit_rings(grid, slot, p, bucket, &mut count);
        // Each hinted neighbour is within reach (its edge is at |u|/2 ≤ R from the site),
        // so as many as there are hints means none other is.
        if count.count == sides.len {
            if gap >= reach {
                // The rings added nothing: the nearest other site is the block's nearest
                // beyond reach, or outside the block.
                let nearest = libm::sqrt(beyond2).min(gap);
                self.clearance = self.drift.counted(nearest);
            }
            return true;
        }
        let mut clear = Clearing {
            sides: &sides,
            cell,
            margin,
            reach2: count.reach2,
        };
        visit_block(grid, slot, p, bucket, &mut clear).is_ok()
            && visit_rings(grid, slot, p, bucket, &mut clear).is_ok()
    }

    /// The cell of `slot` from its clipped (or rebuilt) polygon: moments, and (as configured)
    /// outline.
    fn finish<D: Density>(
        &mut self,
        slot: usize,
        convex_domain: bool,
        density: &D,
        rule: &QuadratureRule,
    ) -> Result<Cell<'_>, Error> {
        let grid = self.grid;
        let site = grid.site_of_slot(slot);
        let p = grid.position(slot);
        let too_complex = |_: Overflow| Error::CellTooComplex { site };
        self.hint_len = 0;
        if self.rebuilt {
            // A rebuilt cell has at most eight edges: a fixed copy, not a `memcpy` call.
            let cell = &self.bufs[self.cur];
            self.hint = cell.first_labels();
            self.hint_len = cell.len();
        }
        let cell = &self.bufs[self.cur];

        let period = self.domain.period();
        self.outline.reset(self.extent);
        if convex_domain || self.inside_domain(p) {
            let moments = match period {
                Some(period) if !D::UNIFORM => {
                    let seamed = Periodized { density, period };
                    seamed_moments(
                        &seamed,
                        rule,
                        p,
                        cell,
                        &mut self.piece_bufs,
                        &mut self.piece,
                    )
                }
                _ => polygon_moments(density, rule, p, cell.vertices()),
            }
            .ok_or(Error::BadDensity { site })?;
            if self.topology {
                if self.rebuilt {
                    self.outline.absorb_rebuilt(cell);
                } else {
                    self.outline.absorb(cell).map_err(too_complex)?;
                }
                self.outline.finish(grid);
                slots_to_sites(self.bufs[self.cur].labels_mut(), grid);
            }
            return Ok(Cell {
                site,
                position: p,
                moments,
                touches_boundary: self.outline.touches_boundary,
                mean_spoke: self.outline.mean_spoke(),
                fragments_complete: true,
                polygon: &self.bufs[self.cur],
                fragments: None,
                neighbours: self.outline.neighbours(),
                neighbour_slots: self.outline.neighbour_slots(),
                from_hint: false,
            });
        }
        // Non-convex domain, cell near the boundary: intersect with each convex piece it meets.
        let mut moments = Moments::default();
        self.fragments.clear();
        let mut cell_box = Aabb::EMPTY;
        for v in cell.vertices() {
            cell_box.include(*v + p);
        }
        let (bufs, frags, outline) = (&mut self.piece_bufs, &mut self.fragments, &mut self.outline);
        let mut complete = true;
        let (radius, scale) = (libm::sqrt(cell.max_norm_squared()), coordinate_scale(p));
        let intersect = |piece: &Polygon| -> Result<(), Error> {
            // The piece is clipped by the cell's edges, not the cell by the piece's: the
            // fragment's vertices are then the piece's own corners (exact) or crossings of a
            // piece edge with a cell edge. Clipping the cell by a sliver piece's two long,
            // nearly parallel edges instead found its apex as their intersection, off by
            // rounding over the angle between them (found by fuzzing).
            bufs[0].copy_from(piece);
            let mut cur = 0;
            let verts = cell.vertices();
            let n = verts.len();
            for k in 0..n {
                let label = cell.labels()[k];
                let (normal, offset, tol) = if is_site_label(label) {
                    // A neighbour's edge: its bisector itself, as the cell was clipped by it.
                    // The line through the edge's two ends instead turned with their rounding
                    // over the edge's length: a 2e-10-long edge at 1 from the site came out
                    // flat where its bisector rises by 1e-9, and cut a wedge off the pieces
                    // across the cell (found by fuzzing).
                    let u = grid.position(label as usize) - p;
                    let tol =
                        SNAP_TOLERANCE * (libm::fabs(u.x) + libm::fabs(u.y)) * (radius + scale);
                    (u, 0.5 * u.length_squared(), tol)
                } else {
                    // An edge of the domain's box: axis-aligned, its ends exactly on it.
                    // Cell edge k runs v_k → v_{k+1}; the cell lies on its left.
                    let a = verts[k];
                    let e = verts[(k + 1) % n] - a;
                    let normal = DVec2::new(e.y, -e.x);
                    let tol = SNAP_TOLERANCE * e.length() * (a.length() + e.length());
                    (normal, normal.dot(a), tol)
                };
                let outcome =
                    clip_step(bufs, &mut cur, normal, offset, tol, label).map_err(too_complex)?;
                if outcome == ClipOutcome::Empty {
                    return Ok(());
                }
            }
            // A seam of the piece lying on a cell edge is that Voronoi edge: it takes the cell
            // edge's label (so a cell that coincides with a piece keeps its neighbours).
            relabel_seams(&mut bufs[cur], cell);
            let fragment = &bufs[cur];
            let m = polygon_moments(density, rule, p, fragment.vertices())
                .ok_or(Error::BadDensity { site })?;
            moments.add(&m);
            outline.absorb(fragment).map_err(too_complex)?;
            if complete && frags.push(fragment).is_err() {
                complete = false;
            }
            Ok(())
        };
        match &self.domain {
            Domain::HexPattern(h) => h.for_each_piece(
                &cell_box,
                p,
                &mut self.piece,
                Error::CellTooComplex { site },
                intersect,
            )?,
            Domain::Polygon(poly) => poly.for_each_piece(
                &cell_box,
                p,
                &mut self.piece,
                Error::CellTooComplex { site },
                intersect,
            )?,
            _ => unreachable!("convex and periodic domains return above"),
        }
        self.outline.finish(grid);
        slots_to_sites(self.bufs[self.cur].labels_mut(), grid);
        let count = self.fragments.vertex_count();
        slots_to_sites(&mut self.fragments.labels[..count], grid);
        Ok(Cell {
            site,
            position: p,
            moments,
            touches_boundary: self.outline.touches_boundary,
            mean_spoke: self.outline.mean_spoke(),
            fragments_complete: complete,
            polygon: &self.bufs[self.cur],
            fragments: Some(&self.fragments),
            neighbours: self.outline.neighbours(),
            neighbour_slots: self.outline.neighbour_slots(),
            from_hint: false,
        })
    }

    /// True if the convex cell lies wholly inside a non-convex domain.
    fn inside_domain(&self, p: DVec2) -> bool {
        let mut b = Aabb::EMPTY;
        for v in self.bufs[self.cur].vertices() {
            b.include(*v + p);
        }
        match &self.domain {
            Domain::HexPattern(h) => h.box_inside(&b),
            Domain::Polygon(poly) => poly.box_inside(&b),
            _ => false,
        }
    }

    /// Cuts the cell by the bisectors of all sites that can reach it (security radius).
    ///
    /// Buckets are visited in square rings around the site's bucket. Ring 0 and ring 1 (the
    /// 3×3 block) are gathered and clipped nearest-first: the nearest sites are almost always
    /// the true neighbours, so the cell is small after a handful of clips and the security
    /// radius then rejects the remaining candidates with one comparison each. Ring `k ≥ 2` is
    /// visited only while its distance from the site — the distance to the outside of the
    /// `(2k − 1)²` block, measured from the site's actual position — is below `2r`.
    fn clip_by_neighbours(&mut self, slot: usize, site: usize, p: DVec2) -> Result<(), Error> {
        let grid = self.grid;
        let (bx, by) = grid.bucket_coords(p);
        let mut clipper = Clipper::new(grid, &mut self.bufs, &mut self.cur, site, p);

        let near = &mut self.near;
        near.len = 0;
        // The sites of the 3×3 block are less than two buckets away along each axis.
        near.key_scale = 512.0 / (4.0 * grid.cell.length_squared());
        let (gx, gy) = grid.dims;
        // Non-periodic grids: the 3×3 block is three contiguous slot ranges, gathered by a
        // tight loop when they fit the sorter.
        let mut rows = [0..0, 0..0, 0..0];
        let mut total = usize::MAX;
        if grid.period.is_none() {
            total = 0;
            let (x0, x1) = ((bx - 1).max(0), (bx + 1).min(gx - 1));
            for (r, dy) in rows.iter_mut().zip(-1..=1) {
                if (0..gy).contains(&(by + dy)) {
                    *r = grid.row_slots(by + dy, x0, x1);
                    total += r.len();
                }
            }
        }
        if total <= NEAR_CAPACITY + 1 {
            // The middle row holds the site itself: it is left out by splitting the row.
            let [below, middle, above] = rows;
            debug_assert!(middle.contains(&slot));
            let rows = [below, middle.start..slot, slot + 1..middle.end, above];
            near.gather(grid, p, rows);
        } else {
            for dy in -1..=1 {
                visit_row(grid, slot, p, by + dy, bx - 1, bx + 1, |c| {
                    match near.push(c) {
                        Ok(()) => Ok(()),
                        // More near sites than the sorter holds (clustered input): clip
                        // directly.
                        Err(c) => clipper.clip(c),
                    }
                })?;
            }
        }
        near.sort();
        for c in near.sorted() {
            if c.u2 >= 4.0 * clipper.r2 {
                // The order is by the rounded key (see `sort_key`): a later candidate's
                // scaled squared distance is at least this one's (capped at 511) less one, so
                // beyond that none of them reaches.
                let s = near.key_scale;
                if (c.u2 * s).min(511.0) - 1.0 >= 4.0 * clipper.r2 * s * (1.0 + 1e-14) {
                    break;
                }
                continue;
            }
            clipper.clip_reaching(c)?;
        }

        visit_rings(grid, slot, p, (bx, by), &mut clipper)
    }
}

/// What the ring search visits sites for: it stops where no site left can be within
/// `reach2` (squared distance from the site).
trait Reach {
    fn reach2(&self) -> f64;
    fn visit(&mut self, c: Candidate) -> Result<(), Error>;
}

impl Reach for Clipper<'_> {
    #[inline(always)]
    fn reach2(&self) -> f64 {
        4.0 * self.r2
    }

    #[inline(always)]
    fn visit(&mut self, c: Candidate) -> Result<(), Error> {
        self.clip(c)
    }
}

/// Counts the sites strictly within reach (other than the cell's own).
struct Reaching {
    reach2: f64,
    count: usize,
}

impl Reach for Reaching {
    #[inline(always)]
    fn reach2(&self) -> f64 {
        self.reach2
    }

    #[inline(always)]
    fn visit(&mut self, c: Candidate) -> Result<(), Error> {
        self.count += usize::from(c.u2 < self.reach2);
        Ok(())
    }
}

/// Checks that every site within reach is one of the cell's sides or clears every vertex of
/// the cell by the margin; fails at the first that does neither.
struct Clearing<'a> {
    sides: &'a Sides,
    cell: &'a Polygon,
    margin: f64,
    reach2: f64,
}

impl Reach for Clearing<'_> {
    #[inline(always)]
    fn reach2(&self) -> f64 {
        self.reach2
    }

    fn visit(&mut self, c: Candidate) -> Result<(), Error> {
        if c.u2 >= self.reach2 || self.sides.labels[..self.sides.len].contains(&c.label) {
            return Ok(());
        }
        let reach = self
            .cell
            .vertices()
            .iter()
            .fold(f64::NEG_INFINITY, |m, v| m.max(c.u.dot(*v)));
        // The bisector is at (|u|²/2 − u·v)/|u| beyond vertex v.
        let gap = 0.5 * c.u2 - reach;
        if gap > 0.0 && gap * gap > self.margin * self.margin * c.u2 {
            Ok(())
        } else {
            // Only a signal to stop the search (the caller discards it and clips the cell).
            Err(Error::CellTooComplex {
                site: c.label as usize,
            })
        }
    }
}

/// The number of sites of the 3×3 block of buckets around `(bx, by)` (of a grid that is not
/// periodic) strictly within `reach2` of `p`, as one tight loop over its three rows.
#[inline(always)]
fn within_block(grid: &SiteGrid<'_>, p: DVec2, (bx, by): (i32, i32), reach2: f64) -> (usize, f64) {
    let (gx, gy) = grid.dims;
    let (x0, x1) = ((bx - 1).max(0), (bx + 1).min(gx - 1));
    let (mut within, mut beyond2) = (0, f64::INFINITY);
    for row in (by - 1).max(0)..=(by + 1).min(gy - 1) {
        for xy in grid.positions(grid.row_slots(row, x0, x1)).chunks_exact(2) {
            let u2 = (DVec2::new(xy[0], xy[1]) - p).length_squared();
            within += usize::from(u2 < reach2);
            let far = if u2 >= reach2 { u2 } else { f64::INFINITY };
            beyond2 = if far < beyond2 { far } else { beyond2 };
        }
    }
    (within, beyond2)
}

/// The distance from `p`, in bucket `(bx, by)`, to the outside of the 3×3 block of buckets
/// around it, where another bucket lies (infinite on a side where the block ends at the
/// grid's edge: no site lies beyond it). Sites outside the block are at least that far.
#[inline(always)]
fn block_gap(grid: &SiteGrid<'_>, p: DVec2, (bx, by): (i32, i32)) -> f64 {
    let (gx, gy) = grid.dims;
    let lo = grid.origin + DVec2::new((bx - 1) as f64 * grid.cell.x, (by - 1) as f64 * grid.cell.y);
    let hi = grid.origin + DVec2::new((bx + 2) as f64 * grid.cell.x, (by + 2) as f64 * grid.cell.y);
    let side = |beyond: bool, gap: f64| if beyond { gap } else { f64::INFINITY };
    // (Compares rather than `f64::min`, whose NaN rules cost instructions: no gap is NaN.)
    let min = |a: f64, b: f64| if a < b { a } else { b };
    min(
        min(side(bx >= 2, p.x - lo.x), side(bx + 2 < gx, hi.x - p.x)),
        min(side(by >= 2, p.y - lo.y), side(by + 2 < gy, hi.y - p.y)),
    )
}

/// Visits the sites of the 3×3 block of buckets around `(bx, by)` (other than `slot`).
#[inline(always)]
fn visit_block(
    grid: &SiteGrid<'_>,
    slot: usize,
    p: DVec2,
    (bx, by): (i32, i32),
    visitor: &mut impl Reach,
) -> Result<(), Error> {
    for dy in -1..=1 {
        visit_row(grid, slot, p, by + dy, bx - 1, bx + 1, |c| visitor.visit(c))?;
    }
    Ok(())
}

/// Visits the rings `k ≥ 2` of buckets around `(bx, by)`: ring `k` only while its distance
/// from the site — the distance to the outside of the `(2k − 1)²` block, measured from the
/// site's actual position — is below the visitor's reach, and of its buckets only those within
/// reach.
#[inline(always)]
fn visit_rings(
    grid: &SiteGrid<'_>,
    slot: usize,
    p: DVec2,
    (bx, by): (i32, i32),
    visitor: &mut impl Reach,
) -> Result<(), Error> {
    let (gx, gy) = grid.dims;
    let lo = grid.origin + DVec2::new(bx as f64 * grid.cell.x, by as f64 * grid.cell.y);
    // Distances from the site to the four sides of its own bucket.
    let (left, right) = (p.x - lo.x, lo.x + grid.cell.x - p.x);
    let (below, above) = (p.y - lo.y, lo.y + grid.cell.y - p.y);
    let mut k = 2;
    loop {
        let (reach_x, reach_y) = ((k - 1) as f64 * grid.cell.x, (k - 1) as f64 * grid.cell.y);
        let ring_distance = (left + reach_x)
            .min(right + reach_x)
            .min(below + reach_y)
            .min(above + reach_y);
        if ring_distance * ring_distance >= visitor.reach2() {
            return Ok(());
        }
        if grid.period.is_none() && bx - k < 0 && by - k < 0 && bx + k >= gx && by + k >= gy {
            return Ok(());
        }
        // Bottom and top rows, then the left and right columns between them.
        for (row, gap) in [(by - k, below + reach_y), (by + k, above + reach_y)] {
            if gap * gap < visitor.reach2() {
                visit_row(grid, slot, p, row, bx - k, bx + k, |c| visitor.visit(c))?;
            }
        }
        for d in (-k + 1)..k {
            for col in [bx - k, bx + k] {
                if grid.distance2_to_bucket(p, col, by + d) < visitor.reach2() {
                    visit_row(grid, slot, p, by + d, col, col, |c| visitor.visit(c))?;
                }
            }
        }
        k += 1;
    }
}

impl CellBuilder<'_, '_> {
    /// Cuts the cell by the bisectors of all sites that can reach it, found in the k-d tree
    /// of [`SiteGrid`] (see `grid::build_tree`) instead of its buckets.
    ///
    /// Nearest-first in the classic way: down to the site's own leaf, whose sites are
    /// clipped first, then back up, each ancestor's median (by the `2r` reach test) and the
    /// far side of its split only if its box meets the cell's flower, the union of the discs
    /// through the site centred on the cell's vertices: a site outside all of them is nearer
    /// its own site than every vertex is, so its bisector cannot cut. The flower is the one
    /// of the cell as it is then; it only shrinks with the cell, so a box skipped holds no
    /// site that cuts the final cell either.
    fn clip_by_tree(
        &mut self,
        slot: usize,
        site: usize,
        p: DVec2,
        root: Aabb,
    ) -> Result<(), Error> {
        let grid = self.grid;
        let mut clipper = Clipper::new(grid, &mut self.bufs, &mut self.cur, site, p);
        let candidate = |j: usize| {
            let u = grid.position(j) - p;
            Candidate {
                u,
                u2: u.length_squared(),
                label: j as u32,
            }
        };
        // Deferred at each level of the way down: the node's median and its far half.
        let mut deferred: heapless::Vec<(usize, usize, usize, Aabb), TREE_DEPTH> =
            heapless::Vec::new();
        let mut next = Some((0, grid.len(), root));
        loop {
            if let Some((mut lo, mut hi, mut b)) = next.take() {
                while hi - lo > LEAF {
                    let m = lo + (hi - lo) / 2;
                    let axis = split_axis(&b);
                    let at = grid.position(m)[axis];
                    let (low, high) = split_box(&b, axis, at);
                    let far = if p[axis] < at {
                        let far = (m, m + 1, hi, high);
                        (hi, b) = (m, low);
                        far
                    } else {
                        let far = (m, lo, m, low);
                        (lo, b) = (m + 1, high);
                        far
                    };
                    if deferred.push(far).is_err() {
                        unreachable!("a tree of usize sites is at most 64 deep");
                    }
                }
                // A leaf's sites nearest first: the first leaf is the site's own, its first
                // clips start from the whole domain, and a near cut first leaves less to cut
                // for the others (21.9 clips a cell instead of 23.4 on a ρ1 CVT).
                let mut leaf = [candidate(lo); LEAF];
                let mut len = 0;
                for j in (lo..hi).filter(|&j| j != slot) {
                    let c = candidate(j);
                    let mut k = len;
                    while k > 0 && leaf[k - 1].u2 > c.u2 {
                        leaf[k] = leaf[k - 1];
                        k -= 1;
                    }
                    leaf[k] = c;
                    len += 1;
                }
                for &c in &leaf[..len] {
                    clipper.clip(c)?;
                }
            }
            let Some((m, lo, hi, b)) = deferred.pop() else {
                break;
            };
            if m != slot {
                clipper.clip(candidate(m))?;
            }
            // A site cuts the cell only inside the flower: the discs through the site
            // centred on the cell's vertices (|q − v| < |v|). The box itself is left as the
            // build made it (its sides decide the split axes below it); the vertices are
            // moved to it instead, and `slack` covers the rounding of that move, while the
            // relative margin keeps every site that cuts by more than the clip's snapping
            // tolerance.
            // The flower lies in the disc of radius 2r about the site: a box outside it is
            // passed by one distance instead of a test per vertex. Its slack is four times
            // the largest a vertex's test below allows (|v|₁ ≤ √2·r), which covers that slack
            // reached from both the vertex and the site, and the rounding of this distance.
            let scale = libm::fabs(p.x) + libm::fabs(p.y);
            let near = {
                let slack = 32.0 * f64::EPSILON * (scale + 2.0 * clipper.r);
                let bound = 4.0 * clipper.r2 * (1.0 + 1e-12) + slack * (4.0 * clipper.r + slack);
                b.distance_squared(p) < bound
            };
            let reaches = near
                && clipper.bufs[*clipper.cur].vertices().iter().any(|v| {
                    let l1 = libm::fabs(v.x) + libm::fabs(v.y);
                    let slack = 8.0 * f64::EPSILON * (scale + l1);
                    // (|v| + slack)² ≤ |v|² + 2·slack·|v|₁ + slack².
                    let bound = v.length_squared() * (1.0 + 1e-12) + slack * (2.0 * l1 + slack);
                    b.distance_squared(p + *v) < bound
                });
            if lo < hi && reaches {
                next = Some((lo, hi, b));
            }
        }
        Ok(())
    }
}

/// Calls `f` with every site (other than `slot` itself) in the buckets `bx0..=bx1` of row `by`,
/// in unwrapped bucket coordinates (periodic images carry their shift).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn visit_row(
    grid: &SiteGrid<'_>,
    slot: usize,
    p: DVec2,
    by: i32,
    bx0: i32,
    bx1: i32,
    mut f: impl FnMut(Candidate) -> Result<(), Error>,
) -> Result<(), Error> {
    let (gx, gy) = grid.dims;
    let mut emit = |j: usize, shift: DVec2| {
        if j == slot {
            // The site itself, or one of its own periodic images: the nearest images'
            // bisectors are the start box's edges and farther ones cannot reach the box.
            return Ok(());
        }
        let u = crate::geometry::image_offset(grid.position(j), shift, p);
        f(Candidate {
            u,
            u2: u.length_squared(),
            label: j as u32,
        })
    };
    match grid.period {
        None => {
            if by < 0 || by >= gy {
                return Ok(());
            }
            // The buckets of one row are consecutive in slot order: one contiguous range.
            let (x0, x1) = (bx0.max(0), bx1.min(gx - 1));
            if x0 > x1 {
                return Ok(());
            }
            for j in grid.row_slots(by, x0, x1) {
                emit(j, DVec2::ZERO)?;
            }
        }
        Some(_) => {
            for bx in bx0..=bx1 {
                if let Some((wx, wy, shift)) = grid.wrap(bx, by) {
                    for j in grid.bucket_slots(wx, wy) {
                        emit(j, shift)?;
                    }
                }
            }
        }
    }
    Ok(())
}

/// The clipping state of one cell: the ping-pong polygons and the current squared radius.
struct Clipper<'a> {
    grid: &'a SiteGrid<'a>,
    bufs: &'a mut [Polygon; 2],
    cur: &'a mut usize,
    site: usize,
    /// Magnitude of the site's coordinates, for the rounding tolerance.
    scale: f64,
    /// Largest squared distance from the site to a vertex of the current polygon.
    r2: f64,
    /// An upper bound on its square root, within 6.1% (only the tolerance uses it).
    r: f64,
}

impl<'a> Clipper<'a> {
    /// The clipping state of the cell of `site` at `p`, whose start polygon is
    /// `bufs[*cur]`.
    fn new(
        grid: &'a SiteGrid<'a>,
        bufs: &'a mut [Polygon; 2],
        cur: &'a mut usize,
        site: usize,
        p: DVec2,
    ) -> Self {
        let mut clipper = Clipper {
            grid,
            bufs,
            cur,
            site,
            scale: coordinate_scale(p),
            r2: 0.0,
            r: 0.0,
        };
        clipper.set_radius();
        clipper
    }

    /// Takes the radius from the current polygon, once per cut.
    #[inline]
    fn set_radius(&mut self) {
        self.r2 = self.bufs[*self.cur].max_norm_squared();
        self.r = sqrt_upper_bound(self.r2);
    }

    /// Clips by one candidate site at offset `c.u` from the site, if it can reach the cell.
    ///
    /// The reach test is inlined at every call site; the clip itself is one out-of-line
    /// copy for the rings, which mostly fail the test.
    #[inline(always)]
    fn clip(&mut self, c: Candidate) -> Result<(), Error> {
        if c.u2 >= 4.0 * self.r2 {
            return Ok(());
        }
        self.clip_reaching_outlined(c)
    }

    #[inline(never)]
    fn clip_reaching_outlined(&mut self, c: Candidate) -> Result<(), Error> {
        self.clip_reaching(c)
    }

    /// [`Clipper::clip`] for a candidate that passed the reach test, inlined into the
    /// nearest-first loop, where most clips happen: a call there cost a register save and
    /// restore and a result through memory on each of the dozen clips of a cell.
    #[inline(always)]
    fn clip_reaching(&mut self, c: Candidate) -> Result<(), Error> {
        if c.u2 == 0.0 {
            return Err(duplicate(
                self.site,
                self.grid.site_of_slot(c.label as usize),
            ));
        }
        // |u|·(r + |x_i|) bounds the rounding of the signed distances; |u| ≤ |u_x| + |u_y|
        // saves a square root and only loosens the bound by at most √2.
        let tol = SNAP_TOLERANCE * (libm::fabs(c.u.x) + libm::fabs(c.u.y)) * (self.r + self.scale);
        let outcome = clip_step(self.bufs, self.cur, c.u, 0.5 * c.u2, tol, c.label)
            .map_err(|_| Error::CellTooComplex { site: self.site })?;
        match outcome {
            ClipOutcome::Unchanged => {}
            ClipOutcome::Cut => self.set_radius(),
            // The site is not strictly inside its own half-plane: numerically coincident.
            ClipOutcome::Empty => {
                return Err(duplicate(
                    self.site,
                    self.grid.site_of_slot(c.label as usize),
                ))
            }
        }
        Ok(())
    }
}

/// The magnitude of a site's coordinates, which the rounding of its cell's geometry scales
/// with (all of it is relative to the site).
#[inline(always)]
fn coordinate_scale(p: DVec2) -> f64 {
    libm::fabs(p.x).max(libm::fabs(p.y))
}

/// An upper bound on `√x` within 6.1%, for the rounding tolerance: halving the exponent and
/// mantissa bits together is `2^k (1 + f/2) ≥ 2^k √(1 + f)` (the mean of 1 and `1 + f`
/// against their geometric mean), and similarly for odd exponents. A square root sat on the
/// path from one clip to the next (its latency is a fifth of a clip), where only the scale of
/// the tolerance needs it. Zero and subnormal `x` (cells below 1e-154) take the square root.
#[inline(always)]
fn sqrt_upper_bound(x: f64) -> f64 {
    if x >= f64::MIN_POSITIVE {
        f64::from_bits((x.to_bits() >> 1) + 0x1ff8_0000_0000_0000)
    } else {
        libm::sqrt(x)
    }
}

/// Most near candidates sorted before clipping (more are clipped unsorted, still exactly).
/// (A power of two: ranks are masked with `NEAR_CAPACITY − 1` instead of bounds-checked.)
const NEAR_CAPACITY: usize = 64;
const _: () = assert!(NEAR_CAPACITY.is_power_of_two());

/// The candidates of the 3×3 block, sorted by distance.
///
/// Stored field by field: writing a `Candidate` whole went through a stack copy whose
/// 16-byte reload spans two narrower stores, a store-forwarding stall on every push.
struct Near {
    u: [DVec2; NEAR_CAPACITY],
    u2: [f64; NEAR_CAPACITY],
    labels: [u32; NEAR_CAPACITY],
    /// Sort keys (see [`sort_key`]); entries past `len` up to a multiple of 8 are `Key::MAX`.
    keys: [Key; NEAR_CAPACITY],
    /// Scales squared distances so that the 3×3 block spans `0..512`.
    key_scale: f64,
    /// `order[r]` is the index of the candidate of rank `r`.
    order: [u8; NEAR_CAPACITY],
    len: usize,
}

impl Near {
    const fn new() -> Self {
        Near {
            u: [DVec2::ZERO; NEAR_CAPACITY],
            u2: [0.0; NEAR_CAPACITY],
            labels: [0; NEAR_CAPACITY],
            keys: [0; NEAR_CAPACITY],
            key_scale: 0.0,
            order: [0; NEAR_CAPACITY],
            len: 0,
        }
    }

    /// Stores `c`, or hands it back when full.
    #[inline(always)]
    fn push(&mut self, c: Candidate) -> Result<(), Candidate> {
        if self.len == NEAR_CAPACITY {
            return Err(c);
        }
        let k = self.len;
        self.keys[k] = sort_key(c.u2 * self.key_scale, k);
        self.u[k] = c.u;
        self.u2[k] = c.u2;
        self.labels[k] = c.label;
        self.len = k + 1;
        Ok(())
    }

    /// Stores the sites of the slot ranges `rows` (at most `NEAR_CAPACITY` in all, the site
    /// itself not among them).
    #[inline(always)]
    fn gather(&mut self, grid: &SiteGrid<'_>, p: DVec2, rows: [core::ops::Range<usize>; 4]) {
        let mut k = 0;
        for row in rows {
            let start = row.start;
            // One slice per row, so the loop has no per-site bounds checks; `k` stays below
            // `NEAR_CAPACITY` (checked by the caller), which the mask tells the compiler.
            for (i, xy) in grid.positions(row).chunks_exact(2).enumerate() {
                let k_ = k & (NEAR_CAPACITY - 1);
                let u = DVec2::new(xy[0], xy[1]) - p;
                let u2 = u.length_squared();
                self.keys[k_] = sort_key(u2 * self.key_scale, k_);
                self.u[k_] = u;
                self.u2[k_] = u2;
                self.labels[k_] = (start + i) as u32;
                k += 1;
            }
        }
        self.len = k;
    }

    /// Sorts by rank counting: the rank of a key is the number of smaller keys (all keys are
    /// distinct). Its n² comparisons are branch-free and vectorise, where an insertion sort of
    /// two dozen random keys mispredicts about once per key. The ranks are counted for eight
    /// keys at once (one key against a row of them), so no horizontal sum is needed.
    fn sort(&mut self) {
        let n = self.len;
        // Pad to a multiple of 8 with keys larger than any real one: the inner loop is whole
        // vectors, and the padding ranks are never read.
        let padded = (n + 7) & !7;
        self.keys[n..padded].fill(Key::MAX);
        // The usual sizes (a 3×3 block holds about 18 or 36 sites, at two or four per
        // bucket) with a fixed row width, so the keys and counts stay in registers.
        match padded {
            0..=16 => rank_order::<16>(&self.keys, n, &mut self.order),
            17..=24 => rank_order::<24>(&self.keys, n, &mut self.order),
            25..=32 => rank_order::<32>(&self.keys, n, &mut self.order),
            33..=40 => rank_order::<40>(&self.keys, n, &mut self.order),
            41..=48 => rank_order::<48>(&self.keys, n, &mut self.order),
            _ => rank_order::<NEAR_CAPACITY>(&self.keys, n, &mut self.order),
        }
    }

    fn sorted(&self) -> impl Iterator<Item = Candidate> + '_ {
        self.order[..self.len].iter().map(|&i| Candidate {
            u: self.u[i as usize],
            u2: self.u2[i as usize],
            label: self.labels[i as usize],
        })
    }
}

/// Puts the indices of the first `n` of `keys` (distinct, with the keys from `n` up to `W`
/// larger than all of them) into `order` by rank.
#[inline(always)]
fn rank_order<const W: usize>(
    keys: &[Key; NEAR_CAPACITY],
    n: usize,
    order: &mut [u8; NEAR_CAPACITY],
) {
    let row: &[Key; W] = keys[..W].try_into().expect("W ≤ NEAR_CAPACITY");
    // The counts of a whole row at a time, one smaller key after another: no horizontal sums.
    // (`black_box` keeps the compiler from vectorising across `j` instead, which kept the
    // counts in memory and cost twice the instructions.)
    let mut rank = [0 as Key; W];
    for &kj in &keys[..n] {
        let kj = core::hint::black_box(kj);
        rank = core::array::from_fn(|i| rank[i] + (kj < row[i]) as Key);
    }
    for (i, &r) in rank[..n].iter().enumerate() {
        order[r as usize & (NEAR_CAPACITY - 1)] = i as u8;
    }
}

/// Sort keys: 16 bits, eight to a vector compare.
type Key = i16;

/// The sort key of candidate `k < 64` at scaled squared distance `q ≥ 0` (the 3×3 block
/// spans `0..512`): `q` rounded to 9 bits above the 6-bit index. All keys are distinct and
/// below `Key::MAX` (64 candidates leave no padding), so near-ties (within 1/512 of the block)
/// fall back to gathering order, deterministically. The order only has to be roughly
/// nearest-first: it decides the cost of the clipping, not the cell.
#[inline(always)]
fn sort_key(q: f64, k: usize) -> Key {
    let q = if q < 511.0 { q } else { 511.0 };
    // Adding 2⁵² rounds to an integer in the low mantissa bits: no saturating conversion.
    let q = (q + 4_503_599_627_370_496.0).to_bits() as Key;
    (q << 6) | k as Key
}

/// A site that may cut the cell: its offset from the cell's site, squared distance and index.
#[derive(Clone, Copy)]
struct Candidate {
    u: DVec2,
    u2: f64,
    label: u32,
}

#[cold]
fn duplicate(a: usize, b: usize) -> Error {
    Error::DuplicateSites {
        a: a.min(b),
        b: a.max(b),
    }
}

/// Writes the box `b` as a counter-clockwise polygon with every edge labelled `label`.
fn push_box(out: &mut Polygon, b: Aabb, label: u32) -> Result<(), Overflow> {
    out.clear();
    for (x, y) in [
        (b.min.x, b.min.y),
        (b.max.x, b.min.y),
        (b.max.x, b.max.y),
        (b.min.x, b.max.y),
    ] {
        out.push(DVec2::new(x, y), label)?;
    }
    Ok(())
}

/// Neighbours and spokes of a cell, gathered fragment by fragment.
///
/// Edge labels name sites by grid slot while a cell is built: the energy pass checks that
/// neighbour relations are mutual in slot space, where a cell's neighbours are stored close to
/// it (site indices are in caller order, which is random). [`Outline::finish`] translates.
struct Outline {
    neighbours: [u32; MAX_NEIGHBOURS],
    sites: [u32; MAX_NEIGHBOURS],
    count: usize,
    min_edge2: f64,
    spoke_sum: f64,
    spokes: usize,
    /// An edge longer than the debris threshold lies on the domain boundary.
    touches_boundary: bool,
}

/// Most distinct neighbours one cell may have (a polygon has at most that many edges).
pub const MAX_NEIGHBOURS: usize = crate::clip::POLYGON_CAPACITY;

impl Outline {
    const fn new() -> Self {
        Outline {
            neighbours: [0; MAX_NEIGHBOURS],
            sites: [0; MAX_NEIGHBOURS],
            count: 0,
            min_edge2: 0.0,
            spoke_sum: 0.0,
            spokes: 0,
            touches_boundary: false,
        }
    }

    /// Starts a cell. Edges up to `1e-10` of the domain's extent are not neighbour relations:
    /// one threshold for every cell, so both cells of a short edge decide alike (a threshold
    /// relative to each cell's own size made the relation asymmetric at slivers).
    fn reset(&mut self, domain_extent: f64) {
        self.count = 0;
        self.min_edge2 = 1e-20 * domain_extent * domain_extent;
        self.spoke_sum = 0.0;
        self.spokes = 0;
        self.touches_boundary = false;
    }

    fn absorb(&mut self, p: &Polygon) -> Result<(), Overflow> {
        let (v, l) = (p.vertices(), p.labels());
        let Some(&last) = l.last() else { return Ok(()) };
        let mut prev_label = last;
        for e in 0..v.len() {
            let label = l[e];
            if label != INTERNAL && prev_label != INTERNAL {
                self.spoke_sum += v[e].length();
                self.spokes += 1;
            }
            prev_label = label;
            let next = if e + 1 == v.len() { v[0] } else { v[e + 1] };
            if (next - v[e]).length_squared() <= self.min_edge2 {
                continue;
            }
            if label == BOUNDARY {
                self.touches_boundary = true;
            }
            if !is_site_label(label) || self.neighbours[..self.count].contains(&label) {
                continue;
            }
            if self.count == MAX_NEIGHBOURS {
                return Err(Overflow);
            }
            self.neighbours[self.count] = label;
            self.count += 1;
        }
        Ok(())
    }

    /// [`Outline::absorb`] of a cell rebuilt from its neighbours ([`crate::canonical`]): its
    /// labels are distinct sites, so neither the boundary, seams nor repeats need a test (the
    /// result is the same).
    fn absorb_rebuilt(&mut self, p: &Polygon) {
        let (v, l) = (p.vertices(), p.labels());
        for e in 0..v.len() {
            self.spoke_sum += v[e].length();
            let next = if e + 1 == v.len() { v[0] } else { v[e + 1] };
            self.neighbours[self.count] = l[e];
            self.count += usize::from((next - v[e]).length_squared() > self.min_edge2);
        }
        self.spokes += v.len();
    }

    /// Translates the neighbours' slots to site indices.
    fn finish(&mut self, grid: &SiteGrid<'_>) {
        for k in 0..self.count {
            self.sites[k] = grid.site_of_slot(self.neighbours[k] as usize) as u32;
        }
    }

    fn neighbours(&self) -> &[u32] {
        &self.sites[..self.count]
    }

    fn neighbour_slots(&self) -> &[u32] {
        &self.neighbours[..self.count]
    }

    fn mean_spoke(&self) -> f64 {
        if self.spokes == 0 {
            0.0
        } else {
            self.spoke_sum / self.spokes as f64
        }
    }
}

/// A density seen through the periodic identification: cells of a periodic domain are built
/// in unwrapped coordinates around their site, so points are wrapped into `[0,W) × [0,H)`
/// before the caller's density sees them.
struct Periodized<'a, D> {
    density: &'a D,
    period: DVec2,
}

impl<D: Density> Density for Periodized<'_, D> {
    const UNIFORM: bool = D::UNIFORM;

    #[inline]
    fn value(&self, p: DVec2) -> f64 {
        let w = DVec2::new(wrap(p.x, self.period.x), wrap(p.y, self.period.y));
        self.density.value(w)
    }

    #[inline]
    fn values(&self, xs: &[f64], ys: &[f64], out: &mut [f64]) {
        let (mut wx, mut wy) = ([0.0; BATCH], [0.0; BATCH]);
        for ((xs, ys), out) in xs
            .chunks(BATCH)
            .zip(ys.chunks(BATCH))
            .zip(out.chunks_mut(BATCH))
        {
            let len = xs.len();
            for k in 0..len {
                (wx[k], wy[k]) = (wrap(xs[k], self.period.x), wrap(ys[k], self.period.y));
            }
            self.density.values(&wx[..len], &wy[..len], out);
        }
    }

    fn length_scale(&self) -> f64 {
        self.density.length_scale()
    }
}

/// Moments of a periodic cell under a (wrapped) density, split at the seams `x ≡ 0` and
/// `y ≡ 0` of the torus: the caller's density need not be periodic, and a jump of it at a seam
/// must not fall inside a quadrature triangle. A cell is at most one period wide, so at most
/// one vertical and one horizontal seam cross it: at most four pieces.
fn seamed_moments<D: Density>(
    density: &Periodized<'_, D>,
    rule: &QuadratureRule,
    origin: DVec2,
    cell: &Polygon,
    halves: &mut [Polygon; 2],
    quarter: &mut Polygon,
) -> Option<Moments> {
    let period = density.period;
    // Seam positions relative to the site (the one of −x, W − x inside the cell, if any).
    let seam =
        |o: f64, w: f64, lo: f64, hi: f64| [-o, w - o].into_iter().find(|&s| s > lo && s < hi);
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for v in cell.vertices() {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    let sx = seam(origin.x, period.x, lo.x, hi.x);
    let sy = seam(origin.y, period.y, lo.y, hi.y);
    let mut total = Moments::default();
    let mut integrate = |piece: &Polygon| -> Option<()> {
        total.add(&rule.polygon_moments(density, origin, piece.vertices())?);
        Some(())
    };
    let (first, second) = halves.split_at_mut(1);
    let (left, right) = (&mut first[0], &mut second[0]);
    let mut split_y =
        |piece: &Polygon, integrate: &mut dyn FnMut(&Polygon) -> Option<()>| -> Option<()> {
            match sy {
                None => integrate(piece),
                Some(s) => {
                    for (normal, offset) in [(DVec2::Y, s), (DVec2::NEG_Y, -s)] {
                        match piece.clip(quarter, normal, offset, 0.0, INTERNAL).ok()? {
                            ClipOutcome::Unchanged => integrate(piece)?,
                            ClipOutcome::Cut => integrate(quarter)?,
                            ClipOutcome::Empty => {}
                        }
                    }
                    Some(())
                }
            }
        };
    match sx {
        None => split_y(cell, &mut integrate)?,
        Some(s) => {
            for (normal, offset, out) in
                [(DVec2::X, s, &mut *left), (DVec2::NEG_X, -s, &mut *right)]
            {
                match cell.clip(out, normal, offset, 0.0, INTERNAL).ok()? {
                    ClipOutcome::Unchanged => split_y(cell, &mut integrate)?,
                    ClipOutcome::Cut => split_y(out, &mut integrate)?,
                    ClipOutcome::Empty => {}
                }
            }
        }
    }
    Some(total)
}

/// Gives every [`INTERNAL`] edge of `fragment` that lies on an edge line of `cell` (both
/// ends within the snapping tolerance) that edge's label.
fn relabel_seams(fragment: &mut Polygon, cell: &Polygon) {
    let (cv, cl) = (cell.vertices(), cell.labels());
    let m = cv.len();
    for k in 0..fragment.len() {
        if fragment.labels()[k] != INTERNAL {
            continue;
        }
        let v = fragment.vertices();
        let (a, b) = (v[k], v[(k + 1) % v.len()]);
        for e in 0..m {
            let (p, q) = (cv[e], cv[(e + 1) % m]);
            let d = q - p;
            let tol = SNAP_TOLERANCE * d.length() * (p.length() + d.length());
            let off = |x: DVec2| libm::fabs(crate::geometry::cross(d, x - p));
            if off(a) <= tol && off(b) <= tol {
                fragment.set_label(k, cl[e]);
                break;
            }
        }
    }
}

/// Moments of one convex polygon (relative to the site at `origin`): exact for ρ ≡ 1.
#[inline]
fn polygon_moments<D: Density>(
    density: &D,
    rule: &QuadratureRule,
    origin: DVec2,
    vertices: &[DVec2],
) -> Option<Moments> {
    if D::UNIFORM {
        Some(polygon_moments_exact(vertices))
    } else {
        rule.polygon_moments(density, origin, vertices)
    }
}

/// Replaces the slots in site labels by the sites' indices.
fn slots_to_sites(labels: &mut [u32], grid: &SiteGrid<'_>) {
    for l in labels {
        if is_site_label(*l) {
            *l = grid.site_of_slot(*l as usize) as u32;
        }
    }
}

/// True if `label` names a site (not the domain boundary or a seam between pieces).
pub fn is_site_label(label: u32) -> bool {
    label != BOUNDARY && label != INTERNAL
}

#[cfg(test)]
mod tests {
    use super::{sqrt_upper_bound, Periodized};
    use crate::density::Density;
    use glam::DVec2;

    #[test]
    fn periodized_batches_have_the_bits_of_single_points() {
        let density = Periodized {
            density: &crate::Rho1,
            period: DVec2::new(2.0, 0.7),
        };
        // Points around and across the seams, some far outside the fundamental domain.
        let xs: [f64; 40] = core::array::from_fn(|k| -3.1 + 0.17 * k as f64);
        let ys: [f64; 40] = core::array::from_fn(|k| 1.9 - 0.11 * k as f64);
        let mut out = [0.0; 40];
        density.values(&xs, &ys, &mut out);
        for k in 0..40 {
            let one = density.value(DVec2::new(xs[k], ys[k]));
            assert_eq!(out[k].to_bits(), one.to_bits(), "point {k}");
        }
    }

    #[test]
    fn sqrt_upper_bound_is_an_upper_bound_within_seven_percent() {
        let mut x = f64::MIN_POSITIVE;
        while x < 1e300 {
            for m in [1.0, 1.000_001, 1.3, 1.999_999, 2.0, 2.5, 3.7, 3.999_999] {
                let y = x * m;
                let (a, r) = (sqrt_upper_bound(y), libm::sqrt(y));
                assert!(a >= r && a <= 1.061 * r, "{y}: {a} vs {r}");
            }
            x *= 3.3;
        }
        assert_eq!(sqrt_upper_bound(0.0), 0.0);
    }
}
