//! The lowest curvature of an objective at a point: the smallest eigenvalue of its Hessian
//! relative to the objective's preconditioner, by Lanczos, in caller storage.
//!
//! A local method stops where the gradient is small (ε ≤ tol, SPEC §5); that alone does not
//! make the point a local minimum. A CVT stopped at ε ≤ 1e-4 can sit on the slope of a saddle:
//! 16,000 sites in `unit` (the multilevel method of seed 1 to ε ≤ 1e-3, then L-BFGS to 1e-4)
//! still have three directions of negative curvature, each on about ten sites (the Hessian's
//! three lowest eigenvalues, relative to the masses, are −0.026, −0.017 and −0.007; the next
//! are the lattice's long waves, from +5.6e-5). Their minimum to ε ≤ 1e-6 has none.
//!
//! With `P` the objective's [`Objective::precondition`](crate::objective::Objective::precondition) (for the CVT energy the Lloyd scaling
//! `diag(1/(2 m_i))`), the curvatures are the eigenvalues `λ` of `H v = λ P⁻¹ v`: for the CVT
//! energy, curvature along `v` relative to `2 m_i`, so `1` is the curvature of a site alone in
//! its fixed cell and a negative `λ` a direction in which the energy falls. Lanczos on `P·H`,
//! which is self-adjoint in the `P⁻¹` inner product, needs only products with `H` and `P`:
//! each basis vector `q` is kept with its image `P⁻¹q` (Golub & Van Loan, *Matrix
//! Computations*, 4th ed., §10.1 and the `B`-inner-product form of §8.7). The smallest
//! eigenvalue of the tridiagonal matrix of the first `k` steps (Sturm bisection) is an upper
//! bound on the smallest curvature that falls towards it; the basis is not reorthogonalised
//! (only the lowest Ritz value is used, and lost orthogonality only repeats converged values).
//! So a **negative result proves a direction of negative curvature**, while a positive one
//! is conclusive only when it has converged: the lowest long waves of a large CVT are very
//! flat (5.6e-5 above) and take a few hundred steps.
//!
//! The start vector is fixed (a hash of the index, not a random draw), so the result is the
//! same bits on every run; every sum runs in index order.

use crate::error::Error;
use crate::objective::HessianObjective;
use crate::vector::dot;

/// Settings of [`lowest_curvature`].
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LanczosConfig {
    /// Most Lanczos steps (Hessian products); also the tridiagonal storage.
    pub max_steps: usize,
    /// Converged when the lowest Ritz value moved by at most `tol` times the Ritz values'
    /// spread over the last [`CHECK_EVERY`] steps.
    pub tol: f64,
}

/// Curvatures below `−NEGATIVE_CURVATURE` count as negative: far above the rounding of a zero
/// mode (the translations of a lattice on a torus read below 1e-9) and far below the
/// curvatures that stop a local search on a saddle (1e-3 to 1e-1).
pub const NEGATIVE_CURVATURE: f64 = 1e-6;

/// Steps between two convergence checks of [`lowest_curvature`].
pub const CHECK_EVERY: usize = 10;

impl Default for LanczosConfig {
    fn default() -> Self {
        Self::new()
    }
}

impl LanczosConfig {
    /// 300 steps, `tol = 1e-6`: enough to resolve the localised negative curvatures of a CVT
    /// (tens of steps) and, up to some 16,000 sites, its lowest long wave.
    pub const fn new() -> Self {
        LanczosConfig {
            max_steps: 300,
            tol: 1e-6,
        }
    }
}

/// What [`lowest_curvature`] found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowestCurvature {
    /// The lowest Ritz value: an upper bound on the smallest curvature (negative: a direction
    /// in which the objective falls).
    pub value: f64,
    /// Lanczos steps taken (Hessian products).
    pub steps: usize,
    /// True if the value settled (or the Krylov space was exhausted) within the steps.
    pub converged: bool,
}

/// Lanczos storage for `dim` variables and up to `max_steps` steps, from a caller slice.
pub struct LanczosMemory<'a> {
    buf: &'a mut [f64],
    dim: usize,
    max_steps: usize,
}

impl<'a> LanczosMemory<'a> {
    /// `f64` elements needed: five vectors, the tridiagonal matrix and the scratch of its
    /// eigenvector.
    pub const fn f64_len(dim: usize, max_steps: usize) -> usize {
        5 * dim + 5 * max_steps
    }

    /// Storage over `buf`.
    ///
    /// # Errors
    /// [`Error::BufferTooSmall`] if `buf` is shorter than [`LanczosMemory::f64_len`].
    pub fn new(buf: &'a mut [f64], dim: usize, max_steps: usize) -> Result<Self, Error> {
        let needed = Self::f64_len(dim, max_steps);
        if buf.len() < needed {
            return Err(Error::BufferTooSmall {
                needed,
                got: buf.len(),
            });
        }
        Ok(LanczosMemory {
            buf,
            dim,
            max_steps,
        })
    }
}

/// The lowest curvature of `objective` at `x` (see the module docs). Evaluates the Hessian at
/// `x` once (writing the gradient into `grad`), then takes up to `config.max_steps` Lanczos
/// steps (one Hessian product and one preconditioner application each).
///
/// # Errors
/// [`Error::InvalidParameter`] (`"max_steps"`, `"tol"`) for zero steps, more steps than
/// `memory` holds, or a tolerance that is not finite and non-negative;
/// [`Error::BufferTooSmall`] if `x`, `grad` or `memory` do not match the objective's
/// dimension; [`Error::NoSites`] for a zero-dimensional objective;
/// [`Error::CurvatureOverflow`] if the first curvature is beyond f64 (a later overflow ends
/// the run, unconverged, with what the steps before it found); the evaluation's errors.
pub fn lowest_curvature<O: HessianObjective>(
    objective: &mut O,
    x: &[f64],
    grad: &mut [f64],
    config: &LanczosConfig,
    memory: &mut LanczosMemory<'_>,
) -> Result<LowestCurvature, Error> {
    check(objective, x, grad, config, memory, None)?;
    objective.evaluate_hessian(x, grad)?;
    pass(objective, config, memory, None)
}

/// [`lowest_curvature`] and, if the value is below `only_below`, its direction: writes into
/// `direction` the Ritz vector `v` of the lowest value, with `‖v‖² = vᵀP⁻¹v = 1` (for the
/// CVT energy `Σ 2 m_i |v_i|² = 1`) and `vᵀHv` the value (else zeros). A second Lanczos pass,
/// the same bits as the first, sums the basis vectors with the weights of the tridiagonal
/// matrix's eigenvector (found by inverse iteration), so no basis is stored: a direction
/// costs the products twice.
///
/// # Errors
/// As [`lowest_curvature`]; [`Error::BufferTooSmall`] if `direction` is not the objective's
/// dimension.
pub fn lowest_curvature_direction<O: HessianObjective>(
    objective: &mut O,
    x: &[f64],
    grad: &mut [f64],
    config: &LanczosConfig,
    memory: &mut LanczosMemory<'_>,
    direction: &mut [f64],
    only_below: f64,
) -> Result<LowestCurvature, Error> {
    check(objective, x, grad, config, memory, Some(direction.len()))?;
    objective.evaluate_hessian(x, grad)?;
    let found = pass(objective, config, memory, None)?;
    direction.fill(0.0);
    if found.value.is_nan() || found.value >= only_below {
        return Ok(found);
    }
    let k = found.steps;
    let (_, tail) = memory.buf.split_at_mut(5 * memory.dim);
    let (t, scratch) = tail.split_at_mut(2 * memory.max_steps);
    let (alpha, beta) = t.split_at(memory.max_steps);
    let (weights, work) = scratch.split_at_mut(memory.max_steps);
    tridiagonal_eigenvector(
        &alpha[..k],
        &beta[..k.saturating_sub(1)],
        found.value,
        &mut weights[..k],
        work,
    );
    // The second pass stops after the same k steps (the same bits take the same branches).
    let mut again = *config;
    again.max_steps = k;
    pass(objective, &again, memory, Some(direction))?;
    Ok(found)
}

/// The argument checks shared by both entry points.
fn check<O: HessianObjective>(
    objective: &O,
    x: &[f64],
    grad: &[f64],
    config: &LanczosConfig,
    memory: &LanczosMemory<'_>,
    direction: Option<usize>,
) -> Result<(), Error> {
    let dim = objective.dim();
    if config.max_steps == 0 || config.max_steps > memory.max_steps {
        return Err(Error::InvalidParameter { name: "max_steps" });
    }
    if !(config.tol >= 0.0 && config.tol.is_finite()) {
        return Err(Error::InvalidParameter { name: "tol" });
    }
    let shortest = x
        .len()
        .min(grad.len())
        .min(memory.dim)
        .min(direction.unwrap_or(dim));
    if x.len() != dim
        || grad.len() != dim
        || memory.dim != dim
        || direction.is_some_and(|d| d != dim)
    {
        return Err(Error::BufferTooSmall {
            needed: dim,
            got: shortest,
        });
    }
    if dim == 0 {
        return Err(Error::NoSites);
    }
    Ok(())
}

/// One Lanczos run on the Hessian of the last evaluation. With `accumulate`, adds
/// `weights[j]·q_j` (the weights in the memory's scratch) for every basis vector `q_j`.
fn pass<O: HessianObjective>(
    objective: &O,
    config: &LanczosConfig,
    memory: &mut LanczosMemory<'_>,
    mut accumulate: Option<&mut [f64]>,
) -> Result<LowestCurvature, Error> {
    let dim = memory.dim;
    let (vectors, tail) = memory.buf.split_at_mut(5 * dim);
    let (tridiagonal, scratch) = tail.split_at_mut(2 * memory.max_steps);
    let (alpha, beta) = tridiagonal.split_at_mut(memory.max_steps);
    let weights = &scratch[..memory.max_steps];
    let (q, rest) = vectors.split_at_mut(dim);
    let (q_prev, rest) = rest.split_at_mut(dim);
    let (u, rest) = rest.split_at_mut(dim);
    let (u_prev, rest) = rest.split_at_mut(dim);
    let y = &mut rest[..dim];

    // Start: u (the P⁻¹-image) fixed, q = P u, scaled to ‖q‖_{P⁻¹} = √(uᵀq) = 1.
    for (i, ui) in u.iter_mut().enumerate() {
        *ui = start_entry(i);
    }
    q.copy_from_slice(u);
    objective.precondition(q);
    let norm = libm::sqrt(dot(u, q));
    if !(norm > 0.0 && norm.is_finite()) {
        return Err(Error::InvalidParameter {
            name: "precondition",
        });
    }
    scale(q, 1.0 / norm);
    scale(u, 1.0 / norm);
    q_prev.fill(0.0);
    u_prev.fill(0.0);

    let mut b = 0.0;
    let mut lowest = f64::INFINITY;
    let mut steps = 0;
    let mut converged = false;
    while steps < config.max_steps {
        if let Some(v) = accumulate.as_deref_mut() {
            let w = weights[steps];
            for (vk, qk) in v.iter_mut().zip(q.iter()) {
                *vk += w * qk;
            }
        }
        // y = H q is the P⁻¹-image of T q = P H q; α = ⟨T q, q⟩ = qᵀ H q.
        objective.hessian_product(q, y);
        let a = dot(q, y);
        if !a.is_finite() {
            // Curvatures beyond f64 (sites nearly coincident against their spacing): what
            // the finite steps found still bounds the lowest one; with none, nothing does.
            if steps == 0 {
                return Err(Error::CurvatureOverflow);
            }
            break;
        }
        alpha[steps] = a;
        steps += 1;
        // The P⁻¹-image of r = T q − α q − β q_prev is y − α u − β u_prev (into u_prev), and
        // r itself P applied to it (into q_prev); then the pairs swap roles.
        for k in 0..dim {
            u_prev[k] = y[k] - a * u[k] - b * u_prev[k];
        }
        y.copy_from_slice(u_prev);
        objective.precondition(y);
        q_prev.copy_from_slice(y);
        let b2 = dot(q_prev, u_prev);
        // The next vector's norm overflowed (or is NaN): T so far is all there is.
        let overflow = !b2.is_finite();
        // The Krylov space is exhausted (or the rest is rounding): T's eigenvalues are exact.
        let exhausted = !overflow && (b2 <= 0.0 || libm::sqrt(b2) <= 1e-14 * libm::fabs(a).max(b));
        if exhausted || overflow || steps % CHECK_EVERY == 0 || steps == config.max_steps {
            let (low, high) = extreme_eigenvalues(&alpha[..steps], &beta[..steps - 1]);
            let settled = libm::fabs(low - lowest) <= config.tol * (high - low);
            lowest = low;
            if exhausted || overflow || settled {
                converged = (exhausted || settled) && !overflow;
                break;
            }
        }
        b = libm::sqrt(b2);
        beta[steps - 1] = b;
        scale(q_prev, 1.0 / b);
        scale(u_prev, 1.0 / b);
        // q_prev, u_prev now hold the next vector: swap, so that q, u are the current pair.
        q.swap_with_slice(q_prev);
        u.swap_with_slice(u_prev);
    }
    if !converged {
        // Stopped between checks (an overflow of the next α): the Ritz value of every step.
        lowest = extreme_eigenvalues(&alpha[..steps], &beta[..steps - 1]).0;
    }
    Ok(LowestCurvature {
        value: lowest,
        steps,
        converged,
    })
}

/// The unit eigenvector of the symmetric tridiagonal matrix (diagonal `a`, off-diagonal `b`)
/// for its eigenvalue `lambda`, by two steps of inverse iteration with `T − λ'I` (`λ'` just
/// below `lambda`, so the system is solvable), written into `out`; `work` holds `a.len()`.
fn tridiagonal_eigenvector(a: &[f64], b: &[f64], lambda: f64, out: &mut [f64], work: &mut [f64]) {
    let n = a.len();
    let spread = a.iter().chain(b).fold(0.0f64, |m, v| m.max(libm::fabs(*v)));
    let shift = lambda - 1e-10 * spread.max(f64::MIN_POSITIVE);
    for (i, o) in out.iter_mut().enumerate() {
        *o = 1.0 + 0.01 * start_entry(i);
    }
    for _ in 0..3 {
        // Thomas algorithm for (T − shift·I) z = out (no pivoting: T − shift·I is definite).
        let c = &mut work[..n];
        let mut denom = a[0] - shift;
        c[0] = if n > 1 { b[0] / denom } else { 0.0 };
        out[0] /= denom;
        for i in 1..n {
            denom = a[i] - shift - b[i - 1] * c[i - 1];
            c[i] = if i + 1 < n { b[i] / denom } else { 0.0 };
            out[i] = (out[i] - b[i - 1] * out[i - 1]) / denom;
        }
        for i in (0..n.saturating_sub(1)).rev() {
            out[i] -= c[i] * out[i + 1];
        }
        let norm = libm::sqrt(dot(out, out));
        if !(norm > 0.0 && norm.is_finite()) {
            out.fill(0.0);
            out[0] = 1.0;
            return;
        }
        scale(out, 1.0 / norm);
    }
}

/// A fixed start entry in [−½, ½): SplitMix64 of the index (Steele, Lea & Flood 2014), so
/// no mode of a lattice is missed by symmetry and no caller RNG is drawn.
fn start_entry(i: usize) -> f64 {
    let mut z = (i as u64)
        .wrapping_add(1)
        .wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
}

fn scale(v: &mut [f64], s: f64) {
    for x in v {
        *x *= s;
    }
}

/// The smallest and largest eigenvalues of the symmetric tridiagonal matrix with diagonal
/// `a` and off-diagonal `b` (`b.len() + 1 == a.len()`), by Sturm-sequence bisection inside
/// the Gershgorin interval, to rounding.
fn extreme_eigenvalues(a: &[f64], b: &[f64]) -> (f64, f64) {
    let n = a.len();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..n {
        let r = if i > 0 { libm::fabs(b[i - 1]) } else { 0.0 }
            + if i + 1 < n { libm::fabs(b[i]) } else { 0.0 };
        lo = lo.min(a[i] - r);
        hi = hi.max(a[i] + r);
    }
    // Number of eigenvalues below s (the negative pivots of T − sI).
    let below = |s: f64| {
        let mut count = 0;
        let mut d = 1.0;
        for i in 0..n {
            let off = if i > 0 { b[i - 1] * b[i - 1] } else { 0.0 };
            d = a[i] - s - if i > 0 { off / d } else { 0.0 };
            if d == 0.0 {
                d = -f64::EPSILON * (libm::fabs(a[i]) + libm::fabs(s)).max(f64::MIN_POSITIVE);
            }
            if d < 0.0 {
                count += 1;
            }
        }
        count
    };
    let bisect = |target: usize| {
        // The smallest s with at least `target` eigenvalues below it.
        let (mut l, mut h) = (lo, hi);
        for _ in 0..200 {
            let m = 0.5 * (l + h);
            if m <= l || m >= h {
                break;
            }
            if below(m) >= target {
                h = m;
            } else {
                l = m;
            }
        }
        h
    };
    (bisect(1), bisect(n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tridiagonal_eigenvalues_of_the_path_laplacian() {
        // The path of n vertices: eigenvalues 2 − 2cos(kπ/(n + 1)).
        let n = 12;
        let a = [2.0; 12];
        let b = [-1.0; 11];
        let (lo, hi) = extreme_eigenvalues(&a, &b);
        let pi = core::f64::consts::PI;
        let exact_lo = 2.0 - 2.0 * libm::cos(pi / (n as f64 + 1.0));
        let exact_hi = 2.0 - 2.0 * libm::cos(n as f64 * pi / (n as f64 + 1.0));
        assert!((lo - exact_lo).abs() < 1e-14, "{lo} {exact_lo}");
        assert!((hi - exact_hi).abs() < 1e-14, "{hi} {exact_hi}");
        assert_eq!(extreme_eigenvalues(&[-3.5], &[]), (-3.5, -3.5));
    }

    #[test]
    fn start_entries_are_spread_in_the_half_interval() {
        let mut mean = 0.0;
        for i in 0..1000 {
            let e = start_entry(i);
            assert!((-0.5..0.5).contains(&e));
            mean += e / 1000.0;
        }
        assert!(mean.abs() < 0.05, "{mean}");
        assert_ne!(start_entry(0), start_entry(1));
    }
}
