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
