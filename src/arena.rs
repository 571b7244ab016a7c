//! Where the packed weights live. While a model loads, its matrices are packed one after the
//! other into large chunks of anonymous memory that Linux may back with 2 MB pages
//! (`MADV_HUGEPAGE`), in the order the forward pass reads them: a batch-1 prediction streams the
//! weights from memory, and with 4 KB pages the hardware prefetchers stop at every page boundary
//! (measured, `cargo bench --bench latency`, interleaved A/B: paper batch 1 15.4-16.5 -> 13.5-13.7
//! ms, batch 32 270-277 -> 254-257 ms). Outside a load (tests, scratch) a matrix owns a `Vec`.

use std::cell::RefCell;
use std::sync::Arc;

// The one import in the core that runs up the layers: the precision is the kernels' (what they
// pack), and the arena only stores what they packed at it.
use crate::kernels::Precision;

/// Floats per chunk (64 MB), unless one matrix needs more. Untouched pages of a chunk are never
/// made resident, so a small model pays for what it uses (rounded up to one 2 MB page).
const CHUNK: usize = 16 << 20;
/// Chunk starts are aligned to this many bytes, so that whole 2 MB pages fit in them.
const HUGE: usize = 2 << 20;
/// Matrices start on cache lines.
const LINE: usize = 16;

/// One chunk: written only while its model loads (disjoint ranges, one thread), then read-only.
pub struct Chunk {
    _map: memmap2::MmapMut,
    ptr: *mut f32,
    cap: usize,
}

// SAFETY: after the load that fills it, a chunk is never written again; during the load only the
// loading thread writes, each range once, before any reader can see it.
unsafe impl Send for Chunk {}
unsafe impl Sync for Chunk {}

impl Chunk {
    fn new(floats: usize) -> Option<Chunk> {
        let map = memmap2::MmapMut::map_anon(floats * 4 + HUGE).ok()?;
        #[cfg(target_os = "linux")]
        let _ = map.advise(memmap2::Advice::HugePage); // a hint: without it, 4 KB pages
        let base = map.as_ptr() as usize;
        let offset = base.next_multiple_of(HUGE) - base;
        // SAFETY: `offset < HUGE`, inside the map; the map lives as long as the chunk.
        let ptr = unsafe { map.as_ptr().add(offset) } as *mut f32;
        Some(Chunk {
            _map: map,
            ptr,
            cap: floats,
        })
    }
}

/// The values of one packed matrix.
#[derive(Clone)]
pub enum Panels {
    Owned(Vec<f32>),
    Shared {
        chunk: Arc<Chunk>,
        start: usize,
        len: usize,
    },
}

impl std::ops::Deref for Panels {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        match self {
            Panels::Owned(v) => v,
            // SAFETY: `start + len <= cap`, written before this `Panels` was made.
            Panels::Shared { chunk, start, len } => unsafe {
                std::slice::from_raw_parts(chunk.ptr.add(*start), *len)
            },
        }
    }
}

impl std::fmt::Debug for Panels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Panels({} values)", self.len())
    }
}

/// The chunk being filled by this thread's load, and how much of it is used; the precision the
/// load packs its matrices at, and the first weight that precision could not hold.
struct Builder {
    chunk: Option<Arc<Chunk>>,
    used: usize,
    precision: Precision,
    out_of_range: Option<f32>,
}

thread_local! {
    static BUILDER: RefCell<Option<Builder>> = const { RefCell::new(None) };
}

/// Runs `f` with `builder` as this thread's (restored afterwards, also on a panic).
fn with_builder<R>(builder: Option<Builder>, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<Builder>);
    impl Drop for Restore {
        fn drop(&mut self) {
            BUILDER.with(|b| *b.borrow_mut() = self.0.take());
        }
    }
    let _restore = Restore(BUILDER.with(|b| std::mem::replace(&mut *b.borrow_mut(), builder)));
    f()
}

/// Runs `f` (a model load) with every matrix it packs placed in shared chunks, at `precision`;
/// `Err(x)`: the first weight `x` that `precision` cannot hold (float16 beyond 65504).
pub fn with_arena<R>(precision: Precision, f: impl FnOnce() -> R) -> Result<R, f32> {
    let builder = Builder {
        chunk: None,
        used: 0,
        precision,
        out_of_range: None,
    };
    with_builder(Some(builder), || {
        let r = f();
        match BUILDER.with(|b| b.borrow().as_ref().and_then(|b| b.out_of_range)) {
            Some(x) => Err(x),
            None => Ok(r),
        }
    })
}

/// The precision matrices are packed at now: the running load's, f32 outside one.
pub fn precision() -> Precision {
    BUILDER.with(|b| b.borrow().as_ref().map_or(Precision::F32, |b| b.precision))
}

/// Records that the running load met a weight its precision cannot hold.
pub fn out_of_range(x: f32) {
    BUILDER.with(|b| {
        if let Some(b) = b.borrow_mut().as_mut() {
            b.out_of_range.get_or_insert(x);
        }
    });
}

/// Runs `f` (inside a load) with the matrices it packs in `Vec`s: for temporaries, which would
/// otherwise keep their share of a chunk resident for the model's life.
pub fn outside<R>(f: impl FnOnce() -> R) -> R {
    with_builder(None, f)
}

/// `len` values filled by `fill` (which must write all of them): in the current load's chunk if
/// a load is running, else in a `Vec`.
pub fn alloc(len: usize, fill: impl FnOnce(&mut [f32])) -> Panels {
    let place = BUILDER.with(|b| {
        let mut b = b.borrow_mut();
        let b = b.as_mut()?;
        let start = b.used.next_multiple_of(LINE);
        let (chunk, start) = match b.chunk.as_ref().filter(|c| start + len <= c.cap) {
            Some(chunk) => (Arc::clone(chunk), start),
            None => {
                let chunk = Arc::new(Chunk::new(len.max(CHUNK))?);
                b.chunk = Some(Arc::clone(&chunk));
                (chunk, 0)
            }
        };
        b.used = start + len;
        Some((chunk, start))
    });
    match place {
        Some((chunk, start)) => {
            // SAFETY: `[start, start + len)` lies in the chunk and is handed out once, here.
            let buf = unsafe { std::slice::from_raw_parts_mut(chunk.ptr.add(start), len) };
            fill(buf);
            Panels::Shared { chunk, start, len }
        }
        None => {
            let mut v = vec![0.0; len];
            fill(&mut v);
            Panels::Owned(v)
        }
    }
}
