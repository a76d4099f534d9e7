//! Relocation proposals: the site of a cell of low energy moves to the largest hole next to a
//! cell of high energy.
//!
//! This is the codeword shift of the enhanced LBG algorithm (Patanè & Russo 2001, *Neural
//! Networks* 14), used as a proposal of MCM ([`crate::mcm::McmConfig::relocation`]). By
//! Gersho's equipartition every cell of a good quantiser carries about the same energy
//! `F_i`, whatever the density; a site that shares its place with another carries far less
//! (two halves of a hexagon carry a quarter each), and the cells around a vacancy carry more.
//! Lu's perturbation moves every site by less than its cell's size, so such a pair of defects
//! several cells apart only meets by a random walk of the defects, which the cooling often
//! stops first (Lu Figs. 9–10: `hexpat`). One relocation takes the surplus site to the
//! vacancy; the local minimisation and the Metropolis rule judge the move like any other.
//!
//! The choice, from two uniform numbers of the caller's RNG:
//! - the source `i` with probability ∝ `((F̄ − F_i)/F̄)₊⁴` (`F̄` the mean cell energy);
//! - a cell `j` with probability ∝ `((F_j − F̄)/F̄)₊⁴`: the fourth power puts nearly all the
//!   weight on the few outliers instead of the many cells that are a little off the mean;
//! - the target: the vertex of the cell of `j` farthest from `x_j` (a circumcentre of `x_j`
//!   and two of its neighbours, in Ω), the centre of the largest empty circle touching `x_j`.
//!
//! Sums and scans run in site index order: the choice depends on the bits of the evaluation
//! and the two numbers only.

use glam::DVec2;

use crate::domain::{offset, Domain};
use crate::workspace::Workspace;

/// A relocation: `site` moves to `to`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Relocation {
    /// The site that moves.
    pub site: usize,
    /// Where it goes (in Ω; on a periodic domain possibly outside the period rectangle, as
    /// the optimisers' unwrapped coordinates are).
    pub to: DVec2,
}

/// The relocation drawn by `draws` (two numbers in `[0, 1)`) for `sites` (x, y pairs), whose
/// evaluation `ws` holds; `None` when every cell carries the mean energy (nothing to move)
/// or the chosen cell has no such vertex in Ω.
pub fn choose_relocation(
    domain: &Domain<'_>,
    sites: &[f64],
    ws: &Workspace<'_>,
    draws: [f64; 2],
) -> Option<Relocation> {
    let energies = ws.cell_energies();
    let n = energies.len().min(sites.len() / 2);
    if n < 2 {
        return None;
    }
    let mean = energies[..n].iter().sum::<f64>() / n as f64;
    if !(mean > 0.0 && mean.is_finite()) {
        return None;
    }
    let excess = |f: f64| libm::pow(f.max(0.0), 4.0);
    let source = roulette(&energies[..n], |f| excess((mean - f) / mean), draws[0])?;
    let cell = roulette(&energies[..n], |f| excess((f - mean) / mean), draws[1])?;
    let to = farthest_vertex(domain, sites, ws, cell)?;
    Some(Relocation { site: source, to })
}

/// The index drawn by `u` in `[0, 1)` with probability ∝ `weight(values[i])`; `None` if the
/// weights sum to zero or overflow.
fn roulette(values: &[f64], weight: impl Fn(f64) -> f64, u: f64) -> Option<usize> {
    let total: f64 = values.iter().map(|&v| weight(v)).sum();
    if !(total > 0.0 && total.is_finite()) {
        return None;
    }
    let goal = u * total;
    let mut sum = 0.0;
    let mut last = None;
    for (i, &v) in values.iter().enumerate() {
        let w = weight(v);
        if w > 0.0 {
            sum += w;
            last = Some(i);
            if goal < sum {
                return last;
            }
        }
    }
    // Rounding left `goal` at the total: the last cell with weight.
    last
}

/// The vertex of the cell of site `j` farthest from it among those that are circumcentres of
/// `j` and two of its neighbours and lie in Ω.
fn farthest_vertex(
    domain: &Domain<'_>,
    sites: &[f64],
    ws: &Workspace<'_>,
    j: usize,
) -> Option<DVec2> {
    let period = domain.period();
    let site = |k: u32| DVec2::new(sites[2 * k as usize], sites[2 * k as usize + 1]);
    let p = site(j as u32);
    let around = ws.neighbours(j);
    let k = around.len();
    // Consecutive edges of an interior cell meet at a vertex equidistant from j and both
    // neighbours, also where more than three cells meet (a lattice) and the two neighbours
    // only touch. A boundary cell's list skips its boundary edges: there only neighbours of
    // each other (a dual triangle) are sure to meet at a vertex of the cell.
    let interior = !ws.touches_boundary(j);
    let mut best: Option<(f64, DVec2)> = None;
    for e in 0..k {
        let (a, b) = (around[e], around[(e + 1) % k]);
        if a == b || !(interior || ws.neighbours(a as usize).contains(&b)) {
            continue;
        }
        let (u, v) = (offset(period, p, site(a)), offset(period, p, site(b)));
        // The circumcentre c of 0, u, v solves 2c·u = |u|², 2c·v = |v|² (Cramer's rule).
        // (Collinear sites, d = 0, have no circumcentre; NaNs fail the finiteness test.)
        let d = 2.0 * u.perp_dot(v);
        if d == 0.0 {
            continue;
        }
        let c = DVec2::new(
            (v.y * u.length_squared() - u.y * v.length_squared()) / d,
            (u.x * v.length_squared() - v.x * u.length_squared()) / d,
        );
        let r2 = c.length_squared();
        let to = p + c;
        let inside = period.is_some() || domain.contains(to);
        if inside && r2.is_finite() && best.is_none_or(|(b2, _)| r2 > b2) {
            best = Some((r2, to));
        }
    }
    best.map(|(_, to)| to)
}

#[cfg(test)]
mod tests {
    use std::vec;
    use std::vec::Vec;

    use super::*;
    use crate::domain::PeriodicDomain;
    use crate::energy::evaluate;
    use crate::quadrature::QuadratureRule;
    use crate::Uniform;

    #[test]
    fn the_surplus_site_of_a_pair_goes_to_the_vacancy() {
        // A periodic 8×8 square lattice (spacing 1/8) with site (2, 2) moved next to site
        // (6, 5): a vacancy at (2.5, 2.5)/8 and a doubly occupied cell.
        let torus = Domain::Periodic(PeriodicDomain::new(1.0, 1.0).unwrap());
        let (side, h) = (8, 0.125);
        let mut sites = Vec::new();
        for row in 0..side {
            for col in 0..side {
                let (mut x, mut y) = ((col as f64 + 0.5) * h, (row as f64 + 0.5) * h);
                if (col, row) == (2, 2) {
                    (x, y) = (6.7 * h, 5.6 * h);
                }
                sites.extend([x, y]);
            }
        }
        let n = side * side;
        let (mut f, mut u) = (
            vec![0.0; Workspace::f64_len(n)],
            vec![0; Workspace::u32_len(n)],
        );
        let mut ws = Workspace::new(&mut f, &mut u);
        let mut grad = vec![0.0; 2 * n];
        let rule = QuadratureRule::default();
        evaluate(&torus, &Uniform, &rule, &sites, &mut ws, &mut grad).unwrap();
        let pair = [2 * side + 2, 5 * side + 6];
        let vacancy = DVec2::new(2.5 * h, 2.5 * h);
        // (The lattice cells weigh ((F̄ − F_i)/F̄)⁴ ≈ 1e-6 each against the pair's ≈ 0.3: only
        // draws within 1e-3 of 0 pick one of them.)
        for draws in [[0.01, 0.01], [0.3, 0.7], [0.99, 0.5]] {
            let r = choose_relocation(&torus, &sites, &ws, draws).unwrap();
            assert!(pair.contains(&r.site), "{draws:?}: site {}", r.site);
            // The four cells around the vacancy meet at its centre, h from their sites; every
            // other vertex is h/√2 from its sites.
            assert!((r.to - vacancy).length() < 0.5 * h, "{draws:?}: {}", r.to);
        }
        // Every cell equal (the lattice itself): nothing to relocate.
        sites[2 * (2 * side + 2)] = 2.5 * h;
        sites[2 * (2 * side + 2) + 1] = 2.5 * h;
        evaluate(&torus, &Uniform, &rule, &sites, &mut ws, &mut grad).unwrap();
        assert_eq!(choose_relocation(&torus, &sites, &ws, [0.5, 0.5]), None);
    }

    #[test]
    fn roulette_follows_the_weights_and_skips_zero_weights() {
        let values = [0.0, 1.0, 0.0, 3.0];
        let w = |v: f64| v;
        assert_eq!(roulette(&values, w, 0.0), Some(1));
        assert_eq!(roulette(&values, w, 0.2499), Some(1));
        assert_eq!(roulette(&values, w, 0.25), Some(3));
        assert_eq!(roulette(&values, w, 0.9999999), Some(3));
        assert_eq!(roulette(&[0.0, 0.0], w, 0.5), None);
        assert_eq!(roulette(&[f64::MAX, f64::MAX], w, 0.5), None);
    }
}
