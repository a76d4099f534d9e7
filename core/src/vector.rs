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
    use super::{axpy_dot, dot};
    use std::vec::Vec;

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
