//! The persistent worker threads of `threads > 1` predictions: one rayon pool per thread count,
//! built on first use and kept for the life of the process, so a control loop calling
//! `predict(.., threads = 2)` 10 times a second does not start threads on every call.
//!
//! Work is divided in a fixed way (samples into equal chunks; a large weight product's output
//! columns into equal panel ranges), never by which thread gets there first, and no output is
//! ever summed across threads: results are the same, to the bit, for every thread count.

use std::cell::Cell;
use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

/// The most threads one prediction uses: `threads` above it (or above what a split can use,
/// [`MAX_SPLIT`] per sample) are capped.
pub const MAX_THREADS: usize = 256;
/// The most threads one sample's products are split over.
pub const MAX_SPLIT: usize = 8;

/// The pool of `threads` workers, or `None` if the OS refuses the threads (callers then run the work on the calling thread, with
/// the same results). Pools are kept for the life of the process.
pub fn get(threads: usize) -> Option<&'static rayon::ThreadPool> {
    static POOLS: OnceLock<Mutex<HashMap<usize, &'static rayon::ThreadPool>>> = OnceLock::new();
    let mut pools = POOLS
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    if let Some(pool) = pools.get(&threads) {
        return Some(pool);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("stpotr-{i}"))
        .build()
        .ok()?;
    let pool: &'static rayon::ThreadPool = Box::leak(Box::new(pool));
    pools.insert(threads, pool);
    Some(pool)
}

thread_local! {
    /// The pool and the number of column ranges this thread's large weight products are split
    /// into.
    static SPLIT: Cell<Option<(&'static rayon::ThreadPool, usize)>> = const { Cell::new(None) };
}

/// Runs `f` with this thread's large weight products split over `parts` threads of `pool`.
pub fn with_split<R>(pool: &'static rayon::ThreadPool, parts: usize, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<(&'static rayon::ThreadPool, usize)>);
    impl Drop for Restore {
        fn drop(&mut self) {
            SPLIT.with(|s| s.set(self.0));
        }
    }
    let split = (parts > 1).then_some((pool, parts));
    let _restore = Restore(SPLIT.with(|s| s.replace(split)));
    f()
}

/// The current thread's split, if its products are to be split.
pub fn split() -> Option<(&'static rayon::ThreadPool, usize)> {
    SPLIT.with(|s| s.get())
}
