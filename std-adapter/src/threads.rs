//! Threads for the core's [`Executor`]: the cells of one evaluation computed on a pool.
//!
//! The core splits the cell loop into jobs over disjoint runs of cells and sums the results in
//! site order afterwards, so the bits do not depend on the pool: `--threads 1`, `2` and `4` give
//! the same sites, energies and files (the `threads` test compares them byte for byte).

use gersho_core::Executor;
use rayon::prelude::*;

/// A fixed number of worker threads (a rayon pool of its own, so that several runs side by
/// side do not share one global pool); one thread means no pool at all.
#[derive(Debug)]
pub struct Threads {
    pool: Option<rayon::ThreadPool>,
    count: usize,
}

impl Threads {
    /// `count` threads (0 = every core of the machine).
    ///
    /// # Errors
    /// The operating system refused to start the threads.
    pub fn new(count: usize) -> Result<Self, rayon::ThreadPoolBuildError> {
        let count = if count == 0 { available() } else { count };
        let pool = if count > 1 {
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(count)
                    .thread_name(|i| format!("gersho-{i}"))
                    .build()?,
            )
        } else {
            None
        };
        Ok(Threads { pool, count })
    }

    /// One thread: everything on the caller's.
    pub fn single() -> Self {
        Threads {
            pool: None,
            count: 1,
        }
    }

    /// Number of threads.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Runs `op` on one of the pool's threads (without a pool, on the caller's), so that the
    /// jobs it hands to [`Executor::for_each`] start on that thread at once: from outside,
    /// every call woke a sleeping worker to start and the caller again to go on, a few tens
    /// of microseconds each on these machines, at every one of an evaluation's passes. The
    /// evaluator and the local methods on a pool (`minimize_sites_on`, `multilevel_sites_on`,
    /// `hybrid_sites_on`: their observers must therefore be `Send`) run inside it.
    pub fn install<R: Send>(&self, op: impl FnOnce() -> R + Send) -> R {
        match &self.pool {
            Some(pool) => pool.install(op),
            None => op(),
        }
    }
}

/// The machine's cores (1 if unknown).
pub fn available() -> usize {
    std::thread::available_parallelism().map_or(1, usize::from)
}

impl Executor for Threads {
    fn parallelism(&self) -> usize {
        self.count
    }

    fn for_each<T: Send, F: Fn(&mut T) + Sync>(&self, items: &mut [T], f: F) {
        match &self.pool {
            // Every item a task of its own: rayon otherwise runs items in pairs that cannot be
            // split once started, and one thread waited for the other's last pair.
            Some(pool) => pool.install(|| items.par_iter_mut().with_max_len(1).for_each(&f)),
            None => items.iter_mut().for_each(f),
        }
    }
}
