//! The persistent worker threads of `threads > 1` predictions: one rayon pool per process,
//! built on first use with as many threads as the largest `threads` asked for so far (rebuilt
//! larger when a caller asks for more; at most [`MAX_THREADS`]), so a control loop calling
//! `predict(.., threads = 2)` 10 times a second does not start threads on every call, and no
//! mix of thread counts piles up pools. A forked child, which inherits the pool but none of its
//! threads, builds its own on first use (the parent's is left alone: dropping it would wait for
//! threads that do not exist in the child).
//!
//! Work is divided in a fixed way (samples into equal chunks; a large weight product's output
//! columns into equal panel ranges, handed out by a [`Crew`]), never by which thread gets there
//! first, and no output is ever summed across threads: results are the same, to the bit, for
//! every thread count and pool size. Which thread computes a part does not matter.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// The most threads one prediction uses: `threads` above it (or above what a split can use,
/// [`MAX_SPLIT`] per sample) are capped. The pool never grows past it.
pub const MAX_THREADS: usize = 256;
/// The most threads one sample's products are split over.
pub const MAX_SPLIT: usize = 8;

/// The CPUs this process may run on: predictions make no crew larger than this, since a helper
/// spinning on a CPU that the prediction's own thread needs only slows it down.
pub fn cpus() -> usize {
    static CPUS: OnceLock<usize> = OnceLock::new();
    *CPUS.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// The process's pool: the process that built it, and the pool.
struct Shared {
    pid: u32,
    pool: Arc<rayon::ThreadPool>,
}

/// A pool of at least `threads` workers (`threads` <= [`MAX_THREADS`]), or `None` if the OS
/// refuses the threads (callers then run the work on the calling thread, with the same results).
pub fn get(threads: usize) -> Option<Arc<rayon::ThreadPool>> {
    static POOL: Mutex<Option<Shared>> = Mutex::new(None);
    let threads = threads.min(MAX_THREADS);
    let mut shared = POOL.lock().unwrap_or_else(|e| e.into_inner());
    let pid = std::process::id();
    if let Some(s) = shared.as_ref() {
        if s.pid != pid {
            // A forked child: the pool's threads stayed in the parent. Forget it unjoined.
            std::mem::forget(shared.take());
        } else if s.pool.current_num_threads() >= threads {
            return Some(Arc::clone(&s.pool));
        }
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("stpotr-{i}"))
        .build()
        .ok()?;
    // A smaller pool it replaces ends when its last running prediction lets go of it.
    let pool = Arc::new(pool);
    *shared = Some(Shared {
        pid,
        pool: Arc::clone(&pool),
    });
    Some(pool)
}

/// The threads that share one prediction's large weight products. Waking a sleeping thread for
/// every product would cost about as much as the product, so for the length of the prediction
/// the helpers spin between products. The prediction's own thread publishes each product's parts
/// and takes them too; parts are claimed one at a time, so a helper that never gets a core (all
/// workers busy with other callers) costs only its share of the speed-up, never a deadlock.
pub struct Crew {
    size: usize,
    /// Epoch (high 32 bits), part count (16 bits), next unclaimed part (16 bits).
    state: AtomicU64,
    /// The current product's `Job`, valid while its epoch's parts are unfinished.
    job: AtomicPtr<()>,
    /// Parts of the current epoch finished by helpers.
    done: AtomicUsize,
    stop: AtomicBool,
}

type Job<'a> = &'a (dyn Fn(usize) + Sync);

impl Crew {
    /// The most parts one product is cut into.
    const MAX_PARTS: usize = 0xffff;

    /// Threads sharing a product: the caller and `size - 1` helpers.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Runs `job(i)` for every `i < parts` over this thread and the helpers, and returns once
    /// all are done. Only the thread that made the crew calls this.
    pub fn run(&self, parts: usize, job: Job<'_>) {
        /// Waits, also when a part panics here, until no helper is still inside this product:
        /// the parts nobody has claimed are claimed (and skipped, when unwinding) first.
        struct Wait<'a> {
            crew: &'a Crew,
            epoch: u64,
            parts: usize,
            mine: usize,
        }
        impl Drop for Wait<'_> {
            fn drop(&mut self) {
                while self.crew.claim(self.epoch).is_some() {
                    self.mine += 1;
                }
                while self.mine + self.crew.done.load(Ordering::Acquire) < self.parts {
                    std::hint::spin_loop();
                }
            }
        }
        let parts = parts.min(Self::MAX_PARTS);
        let epoch = (self.state.load(Ordering::Relaxed) >> 32) + 1;
        self.done.store(0, Ordering::Relaxed);
        self.job
            .store(&job as *const Job<'_> as *mut (), Ordering::Relaxed);
        self.state
            .store(epoch << 32 | (parts as u64) << 16, Ordering::Release);
        let mut wait = Wait {
            crew: self,
            epoch,
            parts,
            mine: 0,
        };
        while let Some(i) = self.claim(epoch) {
            wait.mine += 1; // before the part, so that a panic in it is counted too
            job(i);
        }
    }

    /// The next unclaimed part of `epoch`, if any.
    fn claim(&self, epoch: u64) -> Option<usize> {
        let mut s = self.state.load(Ordering::Acquire);
        loop {
            let (e, parts, next) = (s >> 32, (s >> 16) & 0xffff, s & 0xffff);
            if e != epoch || next >= parts {
                return None;
            }
            match self
                .state
                .compare_exchange_weak(s, s + 1, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => return Some(next as usize),
                Err(now) => s = now,
            }
        }
    }

    /// A helper: takes parts of every product until the prediction ends.
    fn help(&self) {
        let mut seen = 0;
        while !self.stop.load(Ordering::Acquire) {
            let epoch = self.state.load(Ordering::Acquire) >> 32;
            if epoch == seen {
                std::hint::spin_loop();
                continue;
            }
            seen = epoch;
            while let Some(i) = self.claim(epoch) {
                // SAFETY: the claim succeeded in `epoch`, so its publisher is still inside
                // `run`, waiting for this part: `job` points at that call's live `Job`.
                let job = unsafe { *(self.job.load(Ordering::Acquire) as *const Job<'_>) };
                // Counted done also if the part panics, so that the publisher stops waiting
                // (the panic then reaches the prediction's caller through the scope).
                let _done = Done(&self.done);
                job(i);
            }
        }
    }
}

/// Adds one to a crew's `done` when dropped.
struct Done<'a>(&'a AtomicUsize);

impl Drop for Done<'_> {
    fn drop(&mut self) {
        self.0.fetch_add(1, Ordering::Release);
    }
}

thread_local! {
    /// The crew of the prediction running on this thread, if its products are to be split.
    static CREW: Cell<*const Crew> = const { Cell::new(std::ptr::null()) };
}

/// Runs `f` with this thread's large weight products shared by `size` threads: this one and
/// `size - 1` helpers on the current rayon pool (call it on a worker of the pool).
pub fn with_crew<R: Send>(size: usize, f: impl FnOnce() -> R + Send) -> R {
    if size < 2 {
        return f();
    }
    let crew = Crew {
        size,
        state: AtomicU64::new(0),
        job: AtomicPtr::new(std::ptr::null_mut()),
        done: AtomicUsize::new(0),
        stop: AtomicBool::new(false),
    };
    struct Finish<'a>(&'a Crew, *const Crew);
    impl Drop for Finish<'_> {
        fn drop(&mut self) {
            // Also on a panic: the helpers must stop spinning for the scope to end.
            self.0.stop.store(true, Ordering::Release);
            CREW.with(|c| c.set(self.1));
        }
    }
    rayon::scope(|scope| {
        for _ in 1..size {
            scope.spawn(|_| crew.help());
        }
        let _finish = Finish(&crew, CREW.with(|c| c.replace(&crew)));
        f()
    })
}

/// The crew of the prediction running on this thread, if any.
pub fn crew<'a>() -> Option<&'a Crew> {
    // SAFETY: the pointer is set only for the extent of `with_crew`, whose `crew` outlives it.
    CREW.with(|c| unsafe { c.get().as_ref() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_part_runs_once_and_a_panicking_part_neither_hangs_nor_is_lost() {
        let pool = get(3).expect("threads");
        assert!(pool.current_num_threads() >= 3);
        let hits: Vec<AtomicUsize> = (0..40).map(|_| AtomicUsize::new(0)).collect();
        pool.install(|| {
            with_crew(3, || {
                let crew = crew().expect("a crew");
                for round in 1..=5 {
                    crew.run(hits.len(), &|i| {
                        hits[i].fetch_add(1, Ordering::Relaxed);
                    });
                    assert!(hits.iter().all(|h| h.load(Ordering::Relaxed) == round));
                }
            })
        });
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            pool.install(|| {
                with_crew(3, || {
                    crew()
                        .expect("a crew")
                        .run(8, &|i| assert_ne!(i, 5, "part 5 fails"));
                })
            })
        }));
        assert!(result.is_err());
        assert!(crew().is_none());
        // The pool still serves.
        assert_eq!(pool.install(|| with_crew(2, || 7)), 7);
    }
}
