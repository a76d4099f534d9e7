//! Fixed-step quadrature of a density's moments over a cell.
//!
//! A cell (convex polygon) is split into a triangle fan, from its first vertex or (under a
//! density of finite length scale, when that needs fewer density points) from the mean of its
//! vertices; each triangle is integrated with a fixed rule. Orders up to 6 use the fully symmetric rules of
//! `triangle_rules` (Dunavant 1985) of degree `2q − 2`: 25 points at the default `q = 6`
//! (degree 10). Higher orders, used as references, use a *collapsed Gauss–Legendre* rule: the
//! square `[0,1]²` is mapped onto the triangle by `(u, v) ↦ (u, (1 − u)v)` (Duffy), with `q`
//! Gauss–Legendre points in each direction and the Jacobian `(1 − u)` folded into the weights,
//! exact for polynomials of total degree `2q − 2` with `q²` points; its nodes and weights are
//! computed deterministically (Newton iteration on the Legendre recurrence with `libm`) when the
//! rule is made. Optionally every triangle is first split into `4^s` congruent sub-triangles.
//!
//! Error: for a smooth ρ the error of a degree-`d` rule on a triangle of diameter `h` is
//! `O(h^{d+1})` times the `d + 1`-st derivatives of `ρ·|x − x_i|²`. To keep `h` small against
//! ρ's own length scale whatever the cell size, every fan triangle is split into `k²`
//! congruent pieces no longer than [`Density::length_scale`] (see
//! [`QuadratureRule::polygon_moments`]; a rule's reach, [`QuadratureRule::with_reach`], scales
//! that limit). Pieces much smaller than the length scale take a
//! coarser symmetric rule ([`COARSE_DEGREES`]) whose error bound `r^{d+1}/(d+1)!` (`r` = size
//! / length scale) is no worse than the full rule's at `r = 1`, the largest piece the split
//! leaves. The default rule meets the foundation target with a wide margin: energy and mass of
//! 444 random sites in `sq2` under ρ1 within about 1e-12 relative of a high-order reference (the
//! target is 1e-8; tested in `tests/`). The margin is needed: F is only piecewise smooth where
//! a piece changes its split or rule, and with degree 8 those jumps stopped L-BFGS short
//! of Lu's ‖∇F‖/‖X‖ ≤ 1e-12 polish (at 1e-10) on 1024 sites under ρ2; with degree 10 every row
//! of Lu Table 3 reaches it. Densities of infinite length scale (the trait's default, e.g.
//! polynomials) always get the full rule.

use glam::DVec2;

use crate::density::Density;
use crate::geometry::{cross, Moments};
use crate::triangle_rules::{symmetric_rule, SymmetricRule, SYMMETRIC_RULES};

/// Most points a rule may have on the reference triangle.
pub const MAX_RULE_POINTS: usize = 1024;

/// Largest order (collapsed Gauss–Legendre points per direction).
pub const MAX_ORDER: usize = 16;

/// A point of a rule: barycentric-like coordinates `(l1, l2)` on the reference triangle and a
/// weight (the weights sum to 1, i.e. they are fractions of the triangle's area).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RulePoint {
    /// Coordinate along the first edge.
    pub l1: f64,
    /// Coordinate along the second edge.
    pub l2: f64,
    /// Weight (fraction of the area).
    pub w: f64,
}

/// A fixed triangle quadrature rule.
#[derive(Clone, Debug)]
pub struct QuadratureRule {
    /// The rule's points, then (unsubdivided rules only) the coarser rules of
    /// [`COARSE_ORDERS`] below its order.
    points: heapless::Vec<RulePoint, MAX_RULE_POINTS>,
    /// Points of the rule itself.
    main_len: usize,
    /// For each coarser rule: its range in `points` and the largest triangle size (relative
    /// to the density's length scale) at which its error bound is no worse than the rule's
    /// own worst case.
    coarse: heapless::Vec<(usize, usize, f64), { COARSE_DEGREES.len() }>,
    degree: usize,
    order: usize,
    subdivision: u32,
    /// Largest piece, in units of the density's length scale ([`QuadratureRule::with_reach`]).
    reach: f64,
}

/// Degrees of the coarser rules used on triangles much smaller than the density's length
/// scale (symmetric rules of 12, 16 and 19 points). Degrees 4 and 5 are left out: the error
/// bound's constant flatters them, and on a ρ1 minimiser of 2000 sites in `hex` they raised
/// the default rule's energy error from 1.2e-11 to 7e-11 and order 5's from 2.5e-10 to 6e-8
/// for 5 % fewer points.
pub const COARSE_DEGREES: [usize; 3] = [6, 8, 9];

/// The requested rule has more than [`MAX_RULE_POINTS`] points or an order outside `1..=16`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RuleTooLarge;

impl core::fmt::Display for RuleTooLarge {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "quadrature rule too large (order 1..=16, at most {MAX_RULE_POINTS} points)"
        )
    }
}

impl core::error::Error for RuleTooLarge {}

/// A reach ([`QuadratureRule::with_reach`]) that is not positive.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct InvalidReach;

impl core::fmt::Display for InvalidReach {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "quadrature reach must be positive")
    }
}

impl core::error::Error for InvalidReach {}

impl Default for QuadratureRule {
    fn default() -> Self {
        Self::new(6, 0).unwrap_or_else(|_| unreachable!("the default rule fits"))
    }
}

impl QuadratureRule {
    /// The rule of order `order` (exact to degree `2·order − 2`: symmetric up to order 6,
    /// collapsed Gauss–Legendre of `order` points per direction above) on each of
    /// `4^subdivision` sub-triangles.
    ///
    /// # Errors
    /// [`RuleTooLarge`] if `order` is 0 or above [`MAX_ORDER`] or the rule would exceed
    /// [`MAX_RULE_POINTS`] points.
    pub fn new(order: usize, subdivision: u32) -> Result<Self, RuleTooLarge> {
        if order == 0 || order > MAX_ORDER || subdivision > 4 {
            return Err(RuleTooLarge);
        }
        let pieces = 1usize << (2 * subdivision);
        if order * order * pieces > MAX_RULE_POINTS {
            return Err(RuleTooLarge);
        }
        let mut base: heapless::Vec<RulePoint, { MAX_ORDER * MAX_ORDER }> = heapless::Vec::new();
        let degree = base_rule(order, &mut base)?;
        let mut points = heapless::Vec::new();
        // Sub-triangles of the reference triangle (0,0), (1,0), (0,1): a regular split into
        // k² pieces with k = 2^s, upright and inverted.
        let k = 1usize << subdivision;
        let step = 1.0 / k as f64;
        let scale = 1.0 / (k * k) as f64;
        for a in 0..k {
            for b in 0..(k - a) {
                let o = DVec2::new(a as f64 * step, b as f64 * step);
                let tris: [(DVec2, DVec2, DVec2); 2] = [
                    (o, o + DVec2::new(step, 0.0), o + DVec2::new(0.0, step)),
                    (
                        o + DVec2::new(step, step),
                        o + DVec2::new(0.0, step),
                        o + DVec2::new(step, 0.0),
                    ),
                ];
                let count = if a + b + 1 < k { 2 } else { 1 };
                for &(p0, p1, p2) in &tris[..count] {
                    for q in &base {
                        let p = p0 + (p1 - p0) * q.l1 + (p2 - p0) * q.l2;
                        points
                            .push(RulePoint {
                                l1: p.x,
                                l2: p.y,
                                w: q.w * scale,
                            })
                            .map_err(|_| RuleTooLarge)?;
                    }
                }
            }
        }
        let main_len = points.len();
        let mut rule = QuadratureRule {
            points,
            main_len,
            coarse: heapless::Vec::new(),
            degree,
            order,
            subdivision,
            reach: 1.0,
        };
        if subdivision == 0 {
            rule.add_coarse_rules()?;
        }
        Ok(rule)
    }

    /// The same rule on pieces up to `reach` length scales long (1 for [`QuadratureRule::new`]).
    ///
    /// A reach above 1 trades accuracy for fewer density points: the error bound of each piece
    /// grows as `reach^{d+1}` (`d` the degree). The adapter uses reach 2 or 3 for the
    /// intermediate minimisations of MCM ([`crate::CvtObjective::with_intermediate_rule`]).
    /// An infinite reach never splits: the rule itself is used once on each triangle of the
    /// fan from the cell's first vertex, as codes with a fixed rule per triangle do. That is for
    /// comparisons with them: its error grows with the cells' size against the density's
    /// length scale (1e-3 of the energy of Lu's 256 sites under ρ2 with order 4), and it
    /// jumps where a cell's first vertex changes, which can stall a tight minimisation.
    ///
    /// # Errors
    /// [`InvalidReach`] unless `reach` is positive (and not NaN).
    pub fn with_reach(mut self, reach: f64) -> Result<Self, InvalidReach> {
        if reach.is_nan() || reach <= 0.0 {
            return Err(InvalidReach);
        }
        self.reach = reach;
        if self.subdivision == 0 {
            // The same coarse rules as before, with new limits (none at an infinite reach):
            // they fitted then.
            self.points.truncate(self.main_len);
            self.coarse.clear();
            if reach.is_finite() {
                self.add_coarse_rules()
                    .unwrap_or_else(|_| unreachable!("the coarse rules fitted before"));
            }
        }
        Ok(self)
    }

    /// Largest piece of the split, in units of the density's length scale.
    pub fn reach(&self) -> f64 {
        self.reach
    }

    /// Appends the coarser rules of [`COARSE_DEGREES`] below the rule's degree, each with the
    /// largest piece (in length scales) at which its error bound is no worse than the rule's
    /// own worst case.
    fn add_coarse_rules(&mut self) -> Result<(), RuleTooLarge> {
        // Error bound of a degree-d rule on a triangle of size r (in units of the density's
        // length scale): ~ r^(d+1) / (d+1)!. The split keeps r ≤ reach, where the rule's own
        // bound is reach^(degree+1) / (degree+1)!; a coarser rule is used up to the r at
        // which its bound reaches that.
        let log_fact = |k: usize| (2..=k).map(|i| libm::log(i as f64)).sum::<f64>();
        let worst = (self.degree + 1) as f64 * libm::log(self.reach) - log_fact(self.degree + 1);
        for rule in SYMMETRIC_RULES
            .iter()
            .filter(|r| COARSE_DEGREES.contains(&r.degree) && r.degree < self.degree)
        {
            let k = rule.degree + 1;
            let r_max = libm::exp((worst + log_fact(k)) / k as f64);
            let start = self.points.len();
            push_symmetric(rule, &mut self.points)?;
            self.coarse
                .push((start, self.points.len(), r_max))
                .map_err(|_| RuleTooLarge)?;
        }
        Ok(())
    }

    /// The rule to use on a triangle whose longest edge squared is `longest2`, for a density
    /// of length scale `scale`: the coarsest rule whose error bound there is no worse than
    /// this rule's worst case (the full rule, 0, if the length scale is infinite; coarse rule
    /// `k` is `k + 1`).
    #[inline]
    fn rule_for(&self, longest2: f64, scale: f64) -> u8 {
        if scale.is_finite() {
            for (k, &(_, _, r_max)) in self.coarse.iter().enumerate() {
                let limit = r_max * scale;
                if longest2 <= limit * limit {
                    return k as u8 + 1;
                }
            }
        }
        0
    }

    /// The points of rule `rule` ([`QuadratureRule::rule_for`]).
    #[inline]
    fn rule_points(&self, rule: u8) -> &[RulePoint] {
        match rule.checked_sub(1) {
            Some(k) => {
                let (start, end, _) = self.coarse[usize::from(k)];
                &self.points[start..end]
            }
            None => &self.points[..self.main_len],
        }
    }

    /// The rule's points.
    pub fn points(&self) -> &[RulePoint] {
        &self.points[..self.main_len]
    }

    /// Order: the rule is exact to degree `2·order − 2`.
    pub fn order(&self) -> usize {
        self.order
    }

    /// Subdivision level.
    pub fn subdivision(&self) -> u32 {
        self.subdivision
    }

    /// Polynomial degree integrated exactly (at least `2·order − 2`).
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// Moments of ρ over a convex polygon given relative to `origin` (the site), about `origin`.
    ///
    /// The fan is from the first vertex, or from the vertices' mean if that needs fewer
    /// density points. Each fan triangle is split regularly into `k²` congruent pieces, with
    /// the smallest `k` (at most [`MAX_SPLIT`]) that makes their longest edge no longer than
    /// the rule's reach ([`QuadratureRule::with_reach`]; 1 by default) times the density's
    /// [`Density::length_scale`]. An infinite reach never splits, and keeps the first fan.
    ///
    /// Returns `None` if ρ is negative or not finite at a quadrature point.
    pub fn polygon_moments<D: Density>(
        &self,
        density: &D,
        origin: DVec2,
        vertices: &[DVec2],
    ) -> Option<Moments> {
        let mut m = Moments::default();
        let n = vertices.len();
        if n < 3 {
            return Some(m);
        }
        let scale = density.length_scale();
        let v0 = vertices[0];
        let from_first = |k: usize| [v0, vertices[k + 1], vertices[k + 2]];
        // (An infinite reach never splits: the first fan, the rule once on each triangle.)
        if scale.is_finite() && self.reach.is_finite() && n > 3 {
            // A fan from the first vertex has n − 2 triangles, but its diagonals are as long
            // as the cell: a cell a little wider than the length scale gets every triangle
            // split. A fan from the vertices' mean has n triangles no longer than the cell's
            // radius. Take the one with fewer density points (the same error bound per piece;
            // the first fan on a tie). The splits of the first `SPLIT_MEMO` triangles are
            // worked out once, for the count and the integration.
            let mut first_splits = [Split::default(); SPLIT_MEMO];
            let mut first_points = 0;
            for k in 0..n - 2 {
                let split = self.split(from_first(k), scale);
                first_points += self.points_of(split);
                if k < SPLIT_MEMO {
                    first_splits[k] = split;
                }
            }
            let centre = vertices.iter().fold(DVec2::ZERO, |s, &v| s + v) / n as f64;
            let from_centre = |k: usize| {
                let next = if k + 1 == n { 0 } else { k + 1 };
                [centre, vertices[k], vertices[next]]
            };
            let mut centre_splits = [Split::default(); SPLIT_MEMO];
            let mut centre_points = 0;
            for k in 0..n {
                let split = self.split(from_centre(k), scale);
                centre_points += self.points_of(split);
                if centre_points >= first_points {
                    break;
                }
                if k < SPLIT_MEMO {
                    centre_splits[k] = split;
                }
            }
            if centre_points < first_points {
                self.fan(
                    density,
                    origin,
                    n,
                    from_centre,
                    &centre_splits,
                    scale,
                    &mut m,
                )?;
            } else {
                self.fan(
                    density,
                    origin,
                    n - 2,
                    from_first,
                    &first_splits,
                    scale,
                    &mut m,
                )?;
            }
            return Some(m);
        }
        self.fan(density, origin, n - 2, from_first, &[], scale, &mut m)?;
        Some(m)
    }

    /// Adds the moments of the fan of triangles `triangle(0..count)` to `m`, with the splits
    /// in `memo` (worked out here beyond it).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn fan<D: Density>(
        &self,
        density: &D,
        origin: DVec2,
        count: usize,
        triangle: impl Fn(usize) -> [DVec2; 3],
        memo: &[Split],
        scale: f64,
        m: &mut Moments,
    ) -> Option<()> {
        for k in 0..count {
            let t = triangle(k);
            let split = memo.get(k).copied().unwrap_or_else(|| self.split(t, scale));
            self.triangle(density, origin, t, split, m)?;
        }
        Some(())
    }

    /// Density points of a triangle split by `split`.
    #[inline]
    fn points_of(&self, split: Split) -> usize {
        let pieces = usize::from(split.pieces);
        pieces * pieces * self.rule_points(split.rule).len()
    }

    /// The regular split of the triangle `t` into pieces no longer than `reach × scale`, and
    /// the rule for its pieces.
    #[inline]
    fn split(&self, t: [DVec2; 3], scale: f64) -> Split {
        let [a, b, c] = t;
        let longest = (b - a)
            .length_squared()
            .max((c - b).length_squared())
            .max((a - c).length_squared());
        let piece = scale * self.reach;
        let pieces = if longest > piece * piece {
            (libm::ceil(libm::sqrt(longest) / piece) as usize).min(MAX_SPLIT)
        } else {
            1
        };
        let step = 1.0 / pieces as f64;
        Split {
            pieces: pieces as u8,
            rule: self.rule_for(longest * step * step, scale),
        }
    }

    /// Adds the moments of the triangle `t` to `m`, by the pieces of `split`
    /// ([`QuadratureRule::split`]).
    #[inline]
    fn triangle<D: Density>(
        &self,
        density: &D,
        origin: DVec2,
        t: [DVec2; 3],
        split: Split,
        m: &mut Moments,
    ) -> Option<()> {
        let [a, b, c] = t;
        let points = self.rule_points(split.rule);
        let split = usize::from(split.pieces);
        let step = 1.0 / split as f64;
        let (e1, e2) = ((b - a) * step, (c - a) * step);
        for i in 0..split {
            for j in 0..(split - i) {
                let o = a + e1 * i as f64 + e2 * j as f64;
                m.add(&triangle_moments(points, density, origin, o, e1, e2)?);
                if i + j + 1 < split {
                    // The inverted piece between three upright ones.
                    m.add(&triangle_moments(
                        points,
                        density,
                        origin,
                        o + e1 + e2,
                        -e1,
                        -e2,
                    )?);
                }
            }
        }
        Some(())
    }
}

/// The rule on the reference triangle that `order` asks for, into `base`; returns its degree.
///
/// Orders up to 6 (degree 10) take the symmetric rule of degree `2·order − 2` (of degree 1 for
/// order 1), higher orders the collapsed Gauss–Legendre product of `order²` points.
fn base_rule(
    order: usize,
    base: &mut heapless::Vec<RulePoint, { MAX_ORDER * MAX_ORDER }>,
) -> Result<usize, RuleTooLarge> {
    if let Some(rule) = symmetric_rule(2 * order - 2).filter(|_| order <= SYMMETRIC_MAX_ORDER) {
        push_symmetric(rule, base)?;
        return Ok(rule.degree);
    }
    let mut nodes = [0.0; MAX_ORDER];
    let mut weights = [0.0; MAX_ORDER];
    gauss_legendre_unit(order, &mut nodes, &mut weights);
    for i in 0..order {
        for j in 0..order {
            let u = nodes[i];
            let v = nodes[j];
            let w = 2.0 * weights[i] * weights[j] * (1.0 - u);
            base.push(RulePoint {
                l1: u,
                l2: (1.0 - u) * v,
                w,
            })
            .map_err(|_| RuleTooLarge)?;
        }
    }
    Ok(2 * order - 2)
}

/// Appends the points of `rule` to `points`.
fn push_symmetric<const N: usize>(
    rule: &SymmetricRule,
    points: &mut heapless::Vec<RulePoint, N>,
) -> Result<(), RuleTooLarge> {
    let mut full = false;
    rule.for_each_point(|l1, l2, w| full |= points.push(RulePoint { l1, l2, w }).is_err());
    if full {
        Err(RuleTooLarge)
    } else {
        Ok(())
    }
}

/// Highest order served by a symmetric rule.
const SYMMETRIC_MAX_ORDER: usize = 6;

/// Moments of the triangle `(o, o + e1, o + e2)` (coordinates relative to `origin`) by the
/// rule `points`.
///
/// The points go to the density [`BATCH`] at a time ([`Density::values`]), so that it can
/// evaluate them in SIMD lanes; the sums run point by point in the rule's order.
#[inline]
fn triangle_moments<D: Density>(
    points: &[RulePoint],
    density: &D,
    origin: DVec2,
    o: DVec2,
    e1: DVec2,
    e2: DVec2,
) -> Option<Moments> {
    let area = 0.5 * cross(e1, e2);
    let mut mass = 0.0;
    let mut first = DVec2::ZERO;
    let mut second = 0.0;
    let mut local = [DVec2::ZERO; BATCH];
    let (mut xs, mut ys, mut rho) = ([0.0; BATCH], [0.0; BATCH], [0.0; BATCH]);
    for batch in points.chunks(BATCH) {
        let len = batch.len();
        for (k, q) in batch.iter().enumerate() {
            let p = o + e1 * q.l1 + e2 * q.l2;
            let x = origin + p;
            (local[k], xs[k], ys[k]) = (p, x.x, x.y);
        }
        density.values(&xs[..len], &ys[..len], &mut rho[..len]);
        for ((q, &p), &rho) in batch.iter().zip(&local).zip(&rho) {
            if !(rho >= 0.0 && rho.is_finite()) {
                return None;
            }
            let w = q.w * rho;
            mass += w;
            first += p * w;
            second += w * p.length_squared();
        }
    }
    Some(Moments {
        mass: area * mass,
        first: first * area,
        second: area * second,
    })
}

/// Most points the quadrature hands a density at once ([`Density::values`]): the largest
/// symmetric rule has 25.
pub const BATCH: usize = 32;

/// Most pieces per side of a fan triangle's regular split (`16² = 256` pieces).
pub const MAX_SPLIT: usize = 16;

/// How a fan triangle is integrated: `pieces²` congruent pieces, each by rule `rule`
/// ([`QuadratureRule::rule_for`]).
#[derive(Clone, Copy, Debug, Default)]
struct Split {
    pieces: u8,
    rule: u8,
}

/// Fan triangles of a cell whose splits are kept between counting and integrating (cells of
/// more vertices work the rest out twice).
const SPLIT_MEMO: usize = 32;

/// Gauss–Legendre nodes and weights on `[0, 1]`.
pub(crate) fn gauss_legendre_unit(
    n: usize,
    nodes: &mut [f64; MAX_ORDER],
    weights: &mut [f64; MAX_ORDER],
) {
    for i in 0..n {
        // Initial guess (Tricomi), then Newton on P_n.
        let mut x = libm::cos(core::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5));
        let mut dp = 1.0;
        for _ in 0..100 {
            let (p, d) = legendre(n, x);
            dp = d;
            let dx = p / d;
            x -= dx;
            if libm::fabs(dx) < 1e-16 {
                break;
            }
        }
        let (_, d) = legendre(n, x);
        dp = if d != 0.0 { d } else { dp };
        let w = 2.0 / ((1.0 - x * x) * dp * dp);
        nodes[i] = 0.5 * (1.0 - x);
        weights[i] = 0.5 * w;
    }
}

/// `(P_n(x), P_n'(x))` by the three-term recurrence.
fn legendre(n: usize, x: f64) -> (f64, f64) {
    let mut p0 = 1.0;
    let mut p1 = x;
    if n == 0 {
        return (1.0, 0.0);
    }
    for k in 2..=n {
        let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
        p0 = p1;
        p1 = p2;
    }
    let d = n as f64 * (x * p1 - p0) / (x * x - 1.0);
    (p1, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Poly;
    impl Density for Poly {
        fn value(&self, p: DVec2) -> f64 {
            1.0 + p.x * p.x * p.y + 0.5 * p.y * p.y * p.y * p.y
        }
    }

    #[test]
    fn weights_sum_to_one() {
        for (q, s) in [(1, 0), (3, 0), (6, 0), (4, 2)] {
            let r = QuadratureRule::new(q, s).unwrap();
            let total: f64 = r.points().iter().map(|p| p.w).sum();
            assert!((total - 1.0).abs() < 1e-14, "order {q} sub {s}: {total}");
        }
    }

    #[test]
    fn exact_for_polynomials_of_its_degree() {
        // ρ of degree 4, times |x|² → degree 6: order 4 (degree 6) must be exact.
        let tri = [
            DVec2::new(0.1, 0.2),
            DVec2::new(1.3, -0.1),
            DVec2::new(0.4, 0.9),
        ];
        let a = QuadratureRule::new(4, 0)
            .unwrap()
            .polygon_moments(&Poly, DVec2::ZERO, &tri)
            .unwrap();
        let b = QuadratureRule::new(8, 2)
            .unwrap()
            .polygon_moments(&Poly, DVec2::ZERO, &tri)
            .unwrap();
        assert!((a.mass - b.mass).abs() < 1e-14 * b.mass.abs());
        assert!((a.second - b.second).abs() < 1e-14 * b.second.abs());
        assert!((a.first - b.first).length() < 1e-14 * b.first.length());
    }

    /// ρ2 of SPEC §2, counting its density points.
    struct CountingGaussian(core::sync::atomic::AtomicUsize);
    impl Density for CountingGaussian {
        fn value(&self, p: DVec2) -> f64 {
            self.0.fetch_add(1, core::sync::atomic::Ordering::Relaxed);
            crate::Rho2.value(p)
        }
        fn length_scale(&self) -> f64 {
            crate::Rho2.length_scale()
        }
    }

    #[test]
    fn a_longer_reach_takes_fewer_points_within_its_error_bound() {
        // A hexagonal cell about three length scales across, off the Gaussian's centre.
        let cell: [DVec2; 6] = core::array::from_fn(|k| {
            let a = core::f64::consts::FRAC_PI_3 * k as f64;
            DVec2::new(0.35 * libm::cos(a) + 0.2, 0.35 * libm::sin(a) - 0.1)
        });
        let reference = QuadratureRule::new(16, 1)
            .unwrap()
            .polygon_moments(&crate::Rho2, DVec2::ZERO, &cell)
            .unwrap();
        let measure = |rule: &QuadratureRule| {
            let density = CountingGaussian(core::sync::atomic::AtomicUsize::new(0));
            let m = rule.polygon_moments(&density, DVec2::ZERO, &cell).unwrap();
            let points = density.0.load(core::sync::atomic::Ordering::Relaxed);
            (
                m,
                points,
                (m.second - reference.second).abs() / reference.second,
            )
        };
        let default = QuadratureRule::default();
        let (m1, p1, e1) = measure(&default);
        // Reach 1 is the rule itself, bit for bit.
        let (m1b, p1b, _) = measure(&default.clone().with_reach(1.0).unwrap());
        assert_eq!(
            (m1.mass.to_bits(), m1.second.to_bits()),
            (m1b.mass.to_bits(), m1b.second.to_bits())
        );
        assert_eq!(p1, p1b);
        let (_, p2, e2) = measure(&default.clone().with_reach(2.0).unwrap());
        assert!(p2 * 2 < p1, "reach 2: {p2} points against {p1}");
        // The bound grows as reach^11 = 2048 (degree 10), and the coarse rules take larger
        // pieces by the same factor: measured 1.1e-11 → 3.9e-8 on this cell.
        assert!(e1 < 2e-11, "reach 1: error {e1:e}");
        assert!(
            e2 > e1 && e2 < 1e4 * e1 && e2 < 1e-7,
            "reach 2: error {e2:e} against {e1:e}"
        );
    }

    #[test]
    fn an_infinite_reach_is_exact_for_polynomials_of_its_degree() {
        // Vertices relative to the site: the site inside the polygon, and outside it (a
        // fragment of a non-convex domain).
        let polygon = [
            DVec2::new(0.1, 0.2),
            DVec2::new(1.3, -0.1),
            DVec2::new(1.5, 0.8),
            DVec2::new(0.4, 0.9),
        ];
        let rule = QuadratureRule::new(4, 0)
            .unwrap()
            .with_reach(f64::INFINITY)
            .unwrap();
        let reference = QuadratureRule::new(8, 2).unwrap();
        for shift in [DVec2::new(-0.8, -0.4), DVec2::ZERO, DVec2::new(1.0, 3.0)] {
            let local: [DVec2; 4] = core::array::from_fn(|k| polygon[k] - shift);
            let a = rule.polygon_moments(&Poly, shift, &local).unwrap();
            let b = reference.polygon_moments(&Poly, shift, &local).unwrap();
            assert!((a.mass - b.mass).abs() < 1e-13 * b.mass.abs(), "{shift}");
            assert!(
                (a.second - b.second).abs() < 1e-13 * b.second.abs(),
                "{shift}"
            );
            assert!(
                (a.first - b.first).length() < 1e-13 * b.first.length(),
                "{shift}"
            );
        }
    }

    #[test]
    fn an_infinite_reach_takes_the_rule_once_per_fan_triangle() {
        // A hexagon ten length scales across: every fan triangle would be split at reach 1.
        let cell: [DVec2; 6] = core::array::from_fn(|k| {
            let a = core::f64::consts::FRAC_PI_3 * k as f64;
            DVec2::new(1.1 * libm::cos(a), 1.1 * libm::sin(a))
        });
        for order in [3, 4, 6] {
            let rule = QuadratureRule::new(order, 0)
                .unwrap()
                .with_reach(f64::INFINITY)
                .unwrap();
            let density = CountingGaussian(core::sync::atomic::AtomicUsize::new(0));
            let m = rule.polygon_moments(&density, DVec2::ZERO, &cell).unwrap();
            let points = density.0.load(core::sync::atomic::Ordering::Relaxed);
            // The fan from the first vertex: four triangles, the rule once on each.
            assert_eq!(points, 4 * rule.points().len(), "order {order}");
            assert!(m.mass > 0.0 && m.second > 0.0);
        }
    }

    #[test]
    fn rejects_invalid_reaches() {
        for reach in [0.0, -1.0, f64::NAN, f64::NEG_INFINITY] {
            assert_eq!(
                QuadratureRule::default().with_reach(reach).unwrap_err(),
                InvalidReach
            );
        }
    }

    #[test]
    fn rejects_oversized_rules() {
        assert_eq!(QuadratureRule::new(0, 0).unwrap_err(), RuleTooLarge);
        assert_eq!(QuadratureRule::new(17, 0).unwrap_err(), RuleTooLarge);
        assert_eq!(QuadratureRule::new(16, 2).unwrap_err(), RuleTooLarge);
    }
}
