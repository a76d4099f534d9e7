//! The dot product of the optimisers' long vectors (L-BFGS, Newton's CG, Lanczos), in a
//! fixed order.
//!
//! A single running sum `s += a_k·b_k` waits at every element for the previous addition (its
//! latency, three or four cycles), which made the dot products of L-BFGS about 5 % of a
//! 16,000-site minimisation. Eight partial sums, one per residue of `k` mod 8, are
//! independent; they are then added pairwise. The order is fixed by this source alone (Rust
//! does not contract `a·b + c` into a fused multiply-add), so the bits are the same on every
//! machine, whether the compiler vectorises the lanes or not.

/// `Σ a_k b_k` over the common length.
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut lanes = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            lanes[k] += x[k] * y[k];
        }
    }
    for (k, (x, y)) in ra.iter().zip(rb).enumerate() {
        lanes[k] += x * y;
    }
    sum_lanes(lanes)
}

/// `d ← d − a·y`, then `Σ s_k d_k` of the new `d` ([`dot`]'s bits): one pass instead of two
/// over the vectors (the two-loop recursion of L-BFGS pairs each update with the next dot).
#[inline]
pub(crate) fn axpy_dot(d: &mut [f64], a: f64, y: &[f64], s: &[f64]) -> f64 {
    // (Written out: through `fused`, with a third input it does not need, the loop that
    // takes most of the recursion's time cost more instructions.)
    let n = d.len().min(y.len()).min(s.len());
    let (d, y, s) = (&mut d[..n], &y[..n], &s[..n]);
    let mut lanes = [0.0f64; 8];
    let whole = n - n % 8;
    for ((dc, yc), sc) in d[..whole]
        .chunks_exact_mut(8)
        .zip(y[..whole].chunks_exact(8))
        .zip(s[..whole].chunks_exact(8))
    {
        for k in 0..8 {
            dc[k] -= a * yc[k];
            lanes[k] += sc[k] * dc[k];
        }
    }
    for k in whole..n {
        d[k] -= a * y[k];
        lanes[k - whole] += s[k] * d[k];
    }
    sum_lanes(lanes)
}

/// `d ← g − a·y`, then `Σ s_k d_k` of the new `d`: [`axpy_dot`] of `d` = `g` without
/// copying `g` first (the first update of the two-loop recursion).
#[inline]
pub(crate) fn axpy_dot_from(d: &mut [f64], g: &[f64], a: f64, y: &[f64], s: &[f64]) -> f64 {
    fused(d, [g, y, s], |d, g, y, s| {
        *d = g - a * y;
        s * *d
    })
}

/// `d ← d·c`, then `Σ y_k d_k` of the new `d` ([`dot`]'s bits).
#[inline]
pub(crate) fn scale_dot(d: &mut [f64], c: f64, y: &[f64]) -> f64 {
    fused(d, [y, y, y], |d, y, _, _| {
        *d *= c;
        y * *d
    })
}

/// `d ← −(d + c·s)`, then `Σ g_k d_k` of the new `d` ([`dot`]'s bits): the last update of
/// the two-loop recursion, the sign of the step and its slope in one pass.
#[inline]
pub(crate) fn axpy_negate_dot(d: &mut [f64], c: f64, s: &[f64], g: &[f64]) -> f64 {
    fused(d, [s, g, g], |d, s, g, _| {
        *d = -(*d + s * c);
        g * *d
    })
}

/// Each `d_k` updated by `update(&mut d_k, a_k, b_k, c_k)` of the inputs `[a, b, c]` (over
/// the common length), which returns the product it adds to [`dot`]'s lane `k mod 8`: whole
/// blocks of eight first, then the remainder, as `dot` does, in one pass.
#[inline(always)]
fn fused(
    d: &mut [f64],
    [a, b, c]: [&[f64]; 3],
    mut update: impl FnMut(&mut f64, f64, f64, f64) -> f64,
) -> f64 {
    let n = d.len().min(a.len()).min(b.len()).min(c.len());
    let (d, a, b, c) = (&mut d[..n], &a[..n], &b[..n], &c[..n]);
    let mut lanes = [0.0f64; 8];
    let whole = n - n % 8;
    for (((dc, ac), bc), cc) in d[..whole]
        .chunks_exact_mut(8)
        .zip(a[..whole].chunks_exact(8))
        .zip(b[..whole].chunks_exact(8))
        .zip(c[..whole].chunks_exact(8))
    {
        for k in 0..8 {
            lanes[k] += update(&mut dc[k], ac[k], bc[k], cc[k]);
        }
    }
    for k in whole..n {
        lanes[k - whole] += update(&mut d[k], a[k], b[k], c[k]);
    }
    sum_lanes(lanes)
}

/// The eight partial sums added pairwise, in the fixed order both products use.
#[inline(always)]
fn sum_lanes(lanes: [f64; 8]) -> f64 {
    let l = [
        lanes[0] + lanes[4],
        lanes[1] + lanes[5],
        lanes[2] + lanes[6],
        lanes[3] + lanes[7],
    ];
    (l[0] + l[2]) + (l[1] + l[3])
}

#[cfg(test)]
mod tests {
    use super::{axpy_dot, axpy_dot_from, axpy_negate_dot, dot, scale_dot};
    use std::vec::Vec;

    #[test]
    fn the_fused_updates_have_the_bits_of_an_update_then_a_dot() {
        for n in 0..40 {
            let y: Vec<f64> = (0..n).map(|k| 0.1 * k as f64 - 1.3).collect();
            let s: Vec<f64> = (0..n).map(|k| 1.0 / (k as f64 + 1.7)).collect();
            let d0: Vec<f64> = (0..n).map(|k| (k as f64 * 0.37).sin()).collect();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();

            let mut d = d0.clone();
            let fused = axpy_dot_from(&mut d, &d0, 0.77, &y, &s);
            let e: Vec<f64> = (0..n).map(|k| d0[k] - 0.77 * y[k]).collect();
            assert_eq!(bits(&d), bits(&e), "n = {n}");
            assert_eq!(fused.to_bits(), dot(&s, &e).to_bits(), "n = {n}");

            let mut d = d0.clone();
            let fused = scale_dot(&mut d, 0.3, &y);
            let e: Vec<f64> = d0.iter().map(|x| x * 0.3).collect();
            assert_eq!(bits(&d), bits(&e), "n = {n}");
            assert_eq!(fused.to_bits(), dot(&y, &e).to_bits(), "n = {n}");

            let mut d = d0.clone();
            let fused = axpy_negate_dot(&mut d, -0.6, &s, &y);
            let e: Vec<f64> = (0..n).map(|k| -(d0[k] + s[k] * -0.6)).collect();
            assert_eq!(bits(&d), bits(&e), "n = {n}");
            assert_eq!(fused.to_bits(), dot(&y, &e).to_bits(), "n = {n}");
        }
    }

    #[test]
    fn axpy_dot_has_the_bits_of_an_update_then_a_dot() {
        for n in 0..40 {
            let y: Vec<f64> = (0..n).map(|k| 0.1 * k as f64 - 1.3).collect();
            let s: Vec<f64> = (0..n).map(|k| 1.0 / (k as f64 + 1.7)).collect();
            let d0: Vec<f64> = (0..n).map(|k| (k as f64 * 0.37).sin()).collect();
            let mut d = d0.clone();
            let fused = axpy_dot(&mut d, 0.77, &y, &s);
            let mut e = d0.clone();
            for k in 0..n {
                e[k] -= 0.77 * y[k];
            }
            assert_eq!(d, e, "n = {n}");
            assert_eq!(fused.to_bits(), dot(&s, &e).to_bits(), "n = {n}");
        }
    }

    #[test]
    fn dot_is_exact_on_small_integers_and_handles_every_remainder() {
        for n in 0..40 {
            let a: [f64; 40] = core::array::from_fn(|k| k as f64 - 7.0);
            let b: [f64; 40] = core::array::from_fn(|k| (3 * k % 11) as f64);
            let expected: f64 = (0..n).map(|k| a[k] * b[k]).sum();
            assert_eq!(dot(&a[..n], &b[..n]), expected, "n = {n}");
        }
    }
}
