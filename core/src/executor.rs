//! Running independent jobs, possibly at the same time, without the core knowing about threads.
//!
//! The core is `no_std` and has no threads; a caller that has them (the std adapter) implements
//! [`Executor`] and the cell loop of [`crate::energy::evaluate_on`] is split into jobs over
//! disjoint ranges of cells. Each cell is computed from the sites alone, never from another
//! job's results, and every sum runs afterwards in site order on one thread, so the bits of the
//! energy, the gradient and the neighbour lists do not depend on the executor or on how many
//! threads it uses.
//!
//! ```
//! use gersho_core::executor::{Executor, Sequential};
//! let mut items = [1, 2, 3];
//! Sequential.for_each(&mut items, |x| *x *= 10);
//! assert_eq!(items, [10, 20, 30]);
//! ```

/// Applies one function to every item of a slice, in any order and possibly concurrently.
///
/// Implementations must call `f` exactly once on each item and return only when all calls have
/// returned. The items are disjoint (`&mut`), so no job sees another's data.
pub trait Executor {
    /// How many jobs the work is worth splitting into (1 = run everything in one job).
    fn parallelism(&self) -> usize;

    /// Calls `f` on each item of `items`.
    fn for_each<T: Send, F: Fn(&mut T) + Sync>(&self, items: &mut [T], f: F);
}

/// Everything on the calling thread, in order.
#[derive(Clone, Copy, Debug, Default)]
pub struct Sequential;

impl Executor for Sequential {
    fn parallelism(&self) -> usize {
        1
    }

    fn for_each<T: Send, F: Fn(&mut T) + Sync>(&self, items: &mut [T], f: F) {
        items.iter_mut().for_each(f);
    }
}

impl<E: Executor + ?Sized> Executor for &E {
    fn parallelism(&self) -> usize {
        (**self).parallelism()
    }

    fn for_each<T: Send, F: Fn(&mut T) + Sync>(&self, items: &mut [T], f: F) {
        (**self).for_each(items, f);
    }
}

/// Most jobs one pass is split into (their bookkeeping lives on the stack).
pub(crate) const MAX_JOBS: usize = 64;

/// Jobs to split `n` items into: `per_thread` per thread, so that uneven runs even out, none
/// smaller than `min_per_job` items; one on a single thread.
pub(crate) fn job_count<E: Executor>(
    executor: &E,
    n: usize,
    min_per_job: usize,
    per_thread: usize,
) -> usize {
    match executor.parallelism() {
        0 | 1 => 1,
        p => (per_thread * p).min(n / min_per_job).clamp(1, MAX_JOBS),
    }
}

/// `items`, in groups of `stride` (a site's x and y, say), cut into `jobs` contiguous runs
/// (`jobs` ≤ [`MAX_JOBS`]) of about as many groups, each with the index of its first group:
/// the partition depends on `items.len()`, `stride` and `jobs` only.
pub(crate) fn runs<T>(
    items: &mut [T],
    stride: usize,
    jobs: usize,
) -> heapless::Vec<(usize, &mut [T]), MAX_JOBS> {
    let groups = items.len() / stride;
    let mut runs = heapless::Vec::new();
    let (mut rest, mut start) = (items, 0);
    for j in 0..jobs {
        let end = groups * (j + 1) / jobs;
        let (run, tail) = core::mem::take(&mut rest).split_at_mut(stride * (end - start));
        if runs.push((start, run)).is_err() {
            unreachable!("jobs ≤ MAX_JOBS");
        }
        (rest, start) = (tail, end);
    }
    runs
}
