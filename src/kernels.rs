//! The numeric kernels of the forward pass, on f32 row-major slices.
//!
//! The weight products ([`Matrix::gemm`]) are written for this model's shapes: few rows (5 to 25
//! per sample, a few hundred for a batch) against weights 3 to 8192 deep and up to 2048 wide.
//! Weights are repacked once at load into 16-column panels, cut along `k` into blocks of [`KC`];
//! a register block (on AVX-512, up to 28 rows x 16 columns, or 12 rows x 32 for many rows) runs
//! down one panel block, so the weights stream from memory once per product however many rows
//! there are. Bias and ReLU are fused.
//!
//! **Determinism.** Every output element is `init` (the bias, or 0) followed by one fused
//! multiply-add per `k`, in ascending `k`; the accumulator is stored and reloaded between `k`
//! blocks, which does not change its value. Rows never mix, so how rows are grouped into register
//! blocks (which depends on the batch size) cannot change a result. All code paths (AVX-512,
//! AVX2+FMA, and the portable one, which uses `f32::mul_add`) do exactly this arithmetic, so they
//! agree to the bit; the path is chosen once per process ([`isa`]). The exception: an x86-64
//! build without FMA enabled at compile time (the default target) has the portable path
//! multiply and add separately ([`PORTABLE_FUSED`]); it is only chosen on CPUs without AVX2 and
//! FMA (or when `STPOTR_KERNELS=portable` forces it), and its results are deterministic but
//! differ from the other paths' in the last bits.
//!
//! The other kernels (LayerNorm, softmax, attention, [`exp`], [`tanh`]) are plain Rust with a
//! fixed operation order and no fused operations, so they too give the same bits on every path.

use std::sync::OnceLock;

/// Output columns per panel of a [`Matrix`]: one AVX-512 register.
pub const NR: usize = 16;
/// Depth of one `k` block: a 16 KiB slice of a panel, which stays in L1 while every row block of
/// a row chunk runs down it.
pub const KC: usize = 256;
/// Rows per chunk: the chunk's `(MC, KC)` slice of the input stays in L2.
const MC: usize = 96;

/// The instruction set the weight products run on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// Plain Rust with `f32::mul_add` (vectorised by the compiler where the target allows).
    Portable,
    /// x86-64 AVX2 with FMA: register blocks of up to 6 rows x 16 columns.
    Avx2,
    /// x86-64 AVX-512F: register blocks of up to 28 rows x 16 columns, or for more rows 12 x 32
    /// (two panels); the next panels prefetched into L2 while the first row block runs.
    Avx512,
}

impl Isa {
    /// Every path this CPU can run, fastest last.
    pub fn available() -> &'static [Isa] {
        static AVAILABLE: OnceLock<Vec<Isa>> = OnceLock::new();
        AVAILABLE.get_or_init(Isa::detect)
    }

    fn detect() -> Vec<Isa> {
        let mut v = vec![Isa::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                v.push(Isa::Avx2);
            }
            if std::is_x86_feature_detected!("avx512f")
                && std::is_x86_feature_detected!("avx2")
                && std::is_x86_feature_detected!("fma")
            {
                v.push(Isa::Avx512);
            }
        }
        v
    }

    pub fn name(self) -> &'static str {
        match self {
            Isa::Portable => "portable",
            Isa::Avx2 => "avx2+fma",
            Isa::Avx512 => "avx512f",
        }
    }
}

/// The path used by [`Matrix::gemm`]: the fastest available, or the one `STPOTR_KERNELS`
/// (`portable`, `avx2`, `avx512`) names if this CPU has it. Fixed at first use.
pub fn isa() -> Isa {
    static ISA: OnceLock<Isa> = OnceLock::new();
    *ISA.get_or_init(|| {
        let available = Isa::available();
        let wanted = std::env::var("STPOTR_KERNELS").ok();
        let named = match wanted.as_deref() {
            Some("portable") => Some(Isa::Portable),
            Some("avx2") => Some(Isa::Avx2),
            Some("avx512") => Some(Isa::Avx512),
            _ => None,
        };
        match named {
            Some(i) if available.contains(&i) => i,
            _ => *available.last().unwrap_or(&Isa::Portable),
        }
    })
}

/// What the product's epilogue applies (after the last `k` block).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Act {
    None,
    /// `x > 0 ? x : +0`.
    Relu,
}

/// A weight matrix `(k, n)` (in, out), repacked at load. For each `k` block `[k0, k0 + kc)` and
/// each panel `p` (columns `p*NR..`, zero-padded to `NR`), the `kc x NR` values are contiguous;
/// blocks follow each other, so a batch-1 product reads the weights front to back.
#[derive(Debug, Clone)]
pub struct Matrix {
    pub k: usize,
    pub n: usize,
    packed: crate::arena::Panels,
}

/// The accumulator's starting value in one register block.
#[derive(Clone, Copy)]
enum Init {
    Zero,
    Bias(*const f32),
    /// Continue from `out` (a later `k` block).
    Out,
}

/// One register block: `rows x cols` outputs of one panel, or two adjacent ones (`w1` non-null,
/// `cols <= 2 NR`), over one `k` block.
#[derive(Clone, Copy)]
struct Block {
    a: *const f32,
    lda: usize,
    /// The panel block (`kc x NR`, row stride `NR`), and the next panel's or null.
    w: *const f32,
    w1: *const f32,
    /// Weights to prefetch while this block runs (the next panels), or null.
    pf: *const f32,
    kc: usize,
    out: *mut f32,
    ldo: usize,
    cols: usize,
    init: Init,
    relu: bool,
}

impl Matrix {
    /// From a row-major `(k, n)` matrix (shapes are checked at load; a mismatch is a bug).
    pub fn pack(b: &[f32], k: usize, n: usize) -> Matrix {
        assert!(
            k > 0 && n > 0 && b.len() == k * n,
            "Matrix::pack: {} values for ({k}, {n})",
            b.len()
        );
        Matrix::pack_with(k, n, |kk, j| b[kk * n + j])
    }

    /// From PyTorch's `(out = n, in = k)` layout, without a transposed copy.
    pub fn pack_transposed(w: &[f32], k: usize, n: usize) -> Matrix {
        assert!(
            k > 0 && n > 0 && w.len() == k * n,
            "Matrix::pack_transposed: {} values for ({n}, {k})",
            w.len()
        );
        Matrix::pack_with(k, n, |kk, j| w[j * k + kk])
    }

    /// From any `(k, n)` matrix given element by element.
    pub fn pack_with(k: usize, n: usize, get: impl Fn(usize, usize) -> f32) -> Matrix {
        let len = k * n.div_ceil(NR) * NR;
        let packed = crate::arena::alloc(len, |buf| {
            let mut v = buf.iter_mut();
            pack_each(k, n, get, |x| {
                if let Some(slot) = v.next() {
                    *slot = x;
                }
            });
        });
        Matrix { k, n, packed }
    }

    /// `out (m, n) = act(init + a (m, k) self)` with `init` the bias (or 0), `m = a.len() / k`.
    pub fn gemm(&self, a: &[f32], bias: Option<&[f32]>, act: Act, out: &mut [f32]) {
        self.gemm_on(isa(), a, bias, act, out);
    }

    /// [`Matrix::gemm`] on a given path (tests compare the paths).
    ///
    /// Panics if `isa` is not available on this CPU, or on mismatched lengths.
    pub fn gemm_on(&self, isa: Isa, a: &[f32], bias: Option<&[f32]>, act: Act, out: &mut [f32]) {
        let (k, n) = (self.k, self.n);
        let m = a.len() / k;
        assert!(
            a.len() == m * k && out.len() >= m * n,
            "Matrix::gemm: a {} / out {} for ({m}, {k}) x ({k}, {n})",
            a.len(),
            out.len()
        );
        assert!(
            bias.is_none_or(|b| b.len() == n),
            "Matrix::gemm: bias length"
        );
        assert!(Isa::available().contains(&isa), "{isa:?} not available");
        if m == 0 {
            return;
        }
        gemm_raw(isa, &self.packed, k, n, a, k, m, bias, act, out, n);
    }
}

/// The values of a `(k, n)` matrix `get(kk, j)` in [`Matrix`]'s layout, in order, to `put`.
#[inline(always)]
fn pack_each(k: usize, n: usize, get: impl Fn(usize, usize) -> f32, mut put: impl FnMut(f32)) {
    let panels = n.div_ceil(NR);
    for k0 in (0..k).step_by(KC) {
        let k1 = (k0 + KC).min(k);
        for p in 0..panels {
            for kk in k0..k1 {
                for j in p * NR..(p + 1) * NR {
                    put(if j < n { get(kk, j) } else { 0.0 });
                }
            }
        }
    }
}

/// [`Matrix`]'s layout of the `(k, n)` block `b[kk][j] = src[kk * ld + j]` (or, `transposed`,
/// `src[j * ld + kk]`) of a strided matrix: the attention's per-head keys and values, packed on
/// every call, so written as plain copies rather than through a closure.
#[inline(always)]
pub fn pack_strided_into(
    src: &[f32],
    ld: usize,
    k: usize,
    n: usize,
    transposed: bool,
    packed: &mut Vec<f32>,
) {
    let panels = n.div_ceil(NR);
    packed.clear();
    packed.resize(k * panels * NR, 0.0);
    let mut dst = packed.chunks_exact_mut(NR);
    for k0 in (0..k).step_by(KC) {
        for p in 0..panels {
            let (j0, j1) = (p * NR, ((p + 1) * NR).min(n));
            for kk in k0..(k0 + KC).min(k) {
                let Some(d) = dst.next() else { return };
                if transposed {
                    for (v, j) in d.iter_mut().zip(j0..j1) {
                        *v = src[j * ld + kk];
                    }
                } else {
                    d[..j1 - j0].copy_from_slice(&src[kk * ld + j0..kk * ld + j1]);
                }
            }
        }
    }
}

/// `out[r * ldo + c] = act(init + sum_kk a[r * lda + kk] b[kk][c])` for `r < m`, `c < n`, with
/// `b` in [`Matrix`]'s layout ([`pack_strided_into`]; the arithmetic of [`Matrix::gemm`], on strided rows).
#[allow(clippy::too_many_arguments)]
pub fn gemm_packed(
    packed: &[f32],
    k: usize,
    n: usize,
    a: &[f32],
    lda: usize,
    m: usize,
    out: &mut [f32],
    ldo: usize,
) {
    if m == 0 {
        return;
    }
    assert!(
        lda >= k && ldo >= n && a.len() >= (m - 1) * lda + k && out.len() >= (m - 1) * ldo + n,
        "gemm_packed: strides"
    );
    assert!(
        packed.len() >= k * n.div_ceil(NR) * NR,
        "gemm_packed: packed"
    );
    gemm_raw(isa(), packed, k, n, a, lda, m, None, Act::None, out, ldo);
}

/// Products smaller than this many multiply-adds run on one thread even when a split is asked
/// for ([`crate::pool::with_crew`]): below it, handing parts over costs more than it saves.
const SPLIT_MIN: usize = 1 << 20;

/// The output of a product shared by the threads of a split, each writing its own columns.
#[derive(Clone, Copy)]
struct OutPtr(*mut f32);
// SAFETY: the threads of a split write disjoint column ranges, and the caller's `&mut` borrow
// of the output outlives them (`Crew::run` returns once every part is done).
unsafe impl Send for OutPtr {}
unsafe impl Sync for OutPtr {}

/// The shared driver; lengths checked by the callers. Under a split, the output's panels are
/// cut into equal ranges of panel pairs, one per thread; each output is computed exactly as on
/// one thread.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn gemm_raw(
    isa: Isa,
    packed: &[f32],
    k: usize,
    n: usize,
    a: &[f32],
    lda: usize,
    m: usize,
    bias: Option<&[f32]>,
    act: Act,
    out: &mut [f32],
    ldo: usize,
) {
    let panels = n.div_ceil(NR);
    let pairs = panels.div_ceil(2);
    let crew = crate::pool::crew().filter(|_| m * k * n >= SPLIT_MIN);
    let parts = crew.map_or(1, |c| c.size().min(pairs));
    let product = Product {
        isa,
        packed,
        k,
        n,
        a,
        lda,
        m,
        bias,
        act,
        out: OutPtr(out.as_mut_ptr()),
        ldo,
    };
    let run = |part: usize| {
        let lo = (2 * (pairs * part / parts)).min(panels);
        let hi = (2 * (pairs * (part + 1) / parts)).min(panels);
        // SAFETY: lengths checked by the callers; parts write disjoint columns.
        unsafe { product.panels(lo, hi) }
    };
    match crew {
        Some(crew) if parts > 1 => crew.run(parts, &run),
        _ => run(0),
    }
}

/// One product's operands, as [`gemm_raw`] got them.
struct Product<'a> {
    isa: Isa,
    packed: &'a [f32],
    k: usize,
    n: usize,
    a: &'a [f32],
    lda: usize,
    m: usize,
    bias: Option<&'a [f32]>,
    act: Act,
    out: OutPtr,
    ldo: usize,
}

impl Product<'_> {
    /// Panels `p_lo..p_hi` of the product (all `k` blocks, all rows).
    ///
    /// # Safety
    /// `out` must hold `(m - 1) * ldo + n` values, not written by anyone else in these columns.
    #[inline(always)]
    unsafe fn panels(&self, p_lo: usize, p_hi: usize) {
        let Product {
            isa,
            packed,
            k,
            n,
            a,
            lda,
            m,
            bias,
            act,
            out,
            ldo,
        } = *self;
        let panels = n.div_ceil(NR);
        for k0 in (0..k).step_by(KC) {
            let kc = (k - k0).min(KC);
            let last = k0 + kc == k;
            let blocks = &packed[k0 * panels * NR..];
            for r0 in (0..m).step_by(MC) {
                let rows = (m - r0).min(MC);
                // AVX-512: up to 28 rows (one sample's 5, 20 or 25) in one block of one panel, so
                // each weight is read once and the stream from memory never pauses; more rows in
                // balanced blocks of up to 12 x 32 (two panels; a lone last panel alone), which
                // reuse each weight from L1. (Measured, `cargo bench --bench latency`: paper batch 1
                // 18.4 -> 16.5 ms with the tall blocks; batch 32 290 -> 345 ms had they been used
                // there too.)
                let (pair, max_rows) = match isa {
                    Isa::Avx512 if rows <= 28 => (false, 28),
                    Isa::Avx512 => (true, 12),
                    Isa::Avx2 => (false, 6),
                    Isa::Portable => (false, 12),
                };
                let nb = rows.div_ceil(max_rows);
                let mut p = p_lo;
                while p < p_hi {
                    let two = pair && p + 1 < panels;
                    let col = p * NR;
                    let cols = (n - col).min(if two { 2 * NR } else { NR });
                    let w = blocks[p * kc * NR..(p + 1) * kc * NR].as_ptr();
                    let w1 = if two {
                        blocks[(p + 1) * kc * NR..(p + 2) * kc * NR].as_ptr()
                    } else {
                        std::ptr::null()
                    };
                    // Prefetch the next panels during the first row block, so that the weights
                    // stream while the other blocks compute.
                    let step = if two { 2 } else { 1 };
                    let next = blocks.as_ptr().wrapping_add((p + step) * kc * NR);
                    let mut r = r0;
                    for b in 0..nb {
                        let mr = rows / nb + usize::from(b < rows % nb);
                        let init = if k0 > 0 {
                            Init::Out
                        } else {
                            match bias {
                                Some(bias) => Init::Bias(bias[col..].as_ptr()),
                                None => Init::Zero,
                            }
                        };
                        let blk = Block {
                            a: a[r * lda + k0..].as_ptr(),
                            lda,
                            w,
                            w1,
                            pf: if b == 0 { next } else { std::ptr::null() },
                            kc,
                            out: out.0.wrapping_add(r * ldo + col),
                            ldo,
                            cols,
                            init,
                            relu: last && act == Act::Relu,
                        };
                        // SAFETY: the block's rows, columns and depth lie inside `a`, `out`,
                        // `bias` and the panels (checked by the callers); `isa` is available.
                        unsafe { run_block(isa, mr, &blk) };
                        r += mr;
                    }
                    p += step;
                }
            }
        }
    }
}

/// # Safety
/// `blk` must describe memory inside live slices and `isa` must be available.
unsafe fn run_block(isa: Isa, mr: usize, blk: &Block) {
    macro_rules! by_rows {
        ($f:ident, $($n:literal)*) => {
            match mr { $($n => $f::<$n>(blk),)* _ => unreachable!("register block of {mr} rows") }
        };
    }
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 if !blk.w1.is_null() => by_rows!(block_avx512_pair, 1 2 3 4 5 6 7 8 9 10 11 12),
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => {
            by_rows!(block_avx512, 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28)
        }
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => by_rows!(block_avx2, 1 2 3 4 5 6),
        _ => by_rows!(block_portable, 1 2 3 4 5 6 7 8 9 10 11 12),
    }
}

/// # Safety
/// See [`run_block`].
unsafe fn block_portable<const MR: usize>(blk: &Block) {
    let cols = blk.cols;
    let mut acc = [[0.0f32; NR]; MR];
    for (r, row) in acc.iter_mut().enumerate() {
        let src = match blk.init {
            Init::Zero => None,
            Init::Bias(b) => Some(b),
            Init::Out => Some(blk.out.add(r * blk.ldo) as *const f32),
        };
        if let Some(src) = src {
            row[..cols].copy_from_slice(std::slice::from_raw_parts(src, cols));
        }
    }
    for kk in 0..blk.kc {
        let w = &*(blk.w.add(kk * NR) as *const [f32; NR]);
        for (r, row) in acc.iter_mut().enumerate() {
            let x = *blk.a.add(r * blk.lda + kk);
            for (y, &wj) in row.iter_mut().zip(w) {
                *y = if PORTABLE_FUSED {
                    x.mul_add(wj, *y)
                } else {
                    *y + x * wj
                };
            }
        }
    }
    for (r, row) in acc.iter().enumerate() {
        let dst = std::slice::from_raw_parts_mut(blk.out.add(r * blk.ldo), cols);
        for (d, &v) in dst.iter_mut().zip(row) {
            *d = if blk.relu { relu(v) } else { v };
        }
    }
}

/// Whether the portable path fuses its multiply-adds: everywhere but on x86-64 built without
/// FMA, where `mul_add` would be a library call (that path is only chosen on CPUs without FMA,
/// or when forced, and its results then differ in the last bits from the SIMD paths').
pub const PORTABLE_FUSED: bool = !cfg!(target_arch = "x86_64") || cfg!(target_feature = "fma");

#[inline(always)]
fn relu(v: f32) -> f32 {
    if v > 0.0 {
        v
    } else {
        0.0
    }
}

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn lanes16(c: usize) -> __mmask16 {
    if c >= 16 {
        0xffff
    } else {
        ((1u32 << c) - 1) as __mmask16
    }
}

/// # Safety
/// See [`run_block`]; needs AVX-512F. One panel, up to 28 rows (or the last of an odd count of
/// panels under 12-row blocks).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn block_avx512<const MR: usize>(blk: &Block) {
    let m0 = lanes16(blk.cols);
    let mut acc = [_mm512_setzero_ps(); MR];
    match blk.init {
        Init::Zero => {}
        Init::Bias(b) => {
            let b0 = _mm512_maskz_loadu_ps(m0, b);
            for a in acc.iter_mut() {
                *a = b0;
            }
        }
        Init::Out => {
            for (r, a) in acc.iter_mut().enumerate() {
                *a = _mm512_maskz_loadu_ps(m0, blk.out.wrapping_add(r * blk.ldo));
            }
        }
    }
    let mut w = blk.w;
    let mut a = blk.a;
    let mut pf = blk.pf;
    for _ in 0..blk.kc {
        if !blk.pf.is_null() {
            _mm_prefetch::<_MM_HINT_T1>(pf as *const i8);
            pf = pf.wrapping_add(NR);
        }
        let w0 = _mm512_loadu_ps(w);
        for (r, acc) in acc.iter_mut().enumerate() {
            *acc = _mm512_fmadd_ps(_mm512_set1_ps(*a.add(r * blk.lda)), w0, *acc);
        }
        w = w.add(NR);
        a = a.add(1);
    }
    for (r, acc) in acc.iter().enumerate() {
        // max(x, +0) returns the second operand for -0 and NaN, like `relu`.
        let v = if blk.relu {
            _mm512_max_ps(*acc, _mm512_setzero_ps())
        } else {
            *acc
        };
        _mm512_mask_storeu_ps(blk.out.wrapping_add(r * blk.ldo), m0, v);
    }
}

/// # Safety
/// See [`run_block`]; needs AVX-512F. Two adjacent panels, up to 12 rows.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn block_avx512_pair<const MR: usize>(blk: &Block) {
    let cols = blk.cols;
    let (m0, m1) = (lanes16(cols), lanes16(cols.saturating_sub(16)));
    let mut acc0 = [_mm512_setzero_ps(); MR];
    let mut acc1 = [_mm512_setzero_ps(); MR];
    match blk.init {
        Init::Zero => {}
        Init::Bias(b) => {
            let b0 = _mm512_maskz_loadu_ps(m0, b);
            let b1 = _mm512_maskz_loadu_ps(m1, b.wrapping_add(16));
            for r in 0..MR {
                acc0[r] = b0;
                acc1[r] = b1;
            }
        }
        Init::Out => {
            for r in 0..MR {
                let o = blk.out.wrapping_add(r * blk.ldo);
                acc0[r] = _mm512_maskz_loadu_ps(m0, o);
                acc1[r] = _mm512_maskz_loadu_ps(m1, o.wrapping_add(16));
            }
        }
    }
    let (mut w, mut w1) = (blk.w, blk.w1);
    let mut a = blk.a;
    let mut pf = blk.pf;
    for _ in 0..blk.kc {
        if !blk.pf.is_null() {
            _mm_prefetch::<_MM_HINT_T1>(pf as *const i8);
            _mm_prefetch::<_MM_HINT_T1>(pf.wrapping_add(16) as *const i8);
            pf = pf.wrapping_add(2 * NR);
        }
        let w0 = _mm512_loadu_ps(w);
        let w1v = _mm512_loadu_ps(w1);
        for r in 0..MR {
            let x = _mm512_set1_ps(*a.add(r * blk.lda));
            acc0[r] = _mm512_fmadd_ps(x, w0, acc0[r]);
            acc1[r] = _mm512_fmadd_ps(x, w1v, acc1[r]);
        }
        w = w.add(NR);
        w1 = w1.add(NR);
        a = a.add(1);
    }
    if blk.relu {
        let z = _mm512_setzero_ps();
        for r in 0..MR {
            acc0[r] = _mm512_max_ps(acc0[r], z);
            acc1[r] = _mm512_max_ps(acc1[r], z);
        }
    }
    for r in 0..MR {
        let o = blk.out.wrapping_add(r * blk.ldo);
        _mm512_mask_storeu_ps(o, m0, acc0[r]);
        _mm512_mask_storeu_ps(o.wrapping_add(16), m1, acc1[r]);
    }
}

/// # Safety
/// See [`run_block`]; needs AVX2 and FMA. Handles at most 16 columns.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn block_avx2<const MR: usize>(blk: &Block) {
    let cols = blk.cols;
    let mask = |c: usize| {
        let idx = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        _mm256_cmpgt_epi32(_mm256_set1_epi32(c.min(8) as i32), idx)
    };
    let (m0, m1) = (mask(cols), mask(cols.saturating_sub(8)));
    let mut acc0 = [_mm256_setzero_ps(); MR];
    let mut acc1 = [_mm256_setzero_ps(); MR];
    match blk.init {
        Init::Zero => {}
        Init::Bias(b) => {
            let b0 = _mm256_maskload_ps(b, m0);
            let b1 = _mm256_maskload_ps(b.wrapping_add(8), m1);
            for r in 0..MR {
                acc0[r] = b0;
                acc1[r] = b1;
            }
        }
        Init::Out => {
            for r in 0..MR {
                let o = blk.out.wrapping_add(r * blk.ldo);
                acc0[r] = _mm256_maskload_ps(o, m0);
                acc1[r] = _mm256_maskload_ps(o.wrapping_add(8), m1);
            }
        }
    }
    let mut w = blk.w;
    let mut a = blk.a;
    for _ in 0..blk.kc {
        let w0 = _mm256_loadu_ps(w);
        let w1 = _mm256_loadu_ps(w.add(8));
        for r in 0..MR {
            let x = _mm256_broadcast_ss(&*a.add(r * blk.lda));
            acc0[r] = _mm256_fmadd_ps(x, w0, acc0[r]);
            acc1[r] = _mm256_fmadd_ps(x, w1, acc1[r]);
        }
        w = w.add(NR);
        a = a.add(1);
    }
    if blk.relu {
        let z = _mm256_setzero_ps();
        for r in 0..MR {
            acc0[r] = _mm256_max_ps(acc0[r], z);
            acc1[r] = _mm256_max_ps(acc1[r], z);
        }
    }
    for r in 0..MR {
        let o = blk.out.wrapping_add(r * blk.ldo);
        _mm256_maskstore_ps(o, m0, acc0[r]);
        _mm256_maskstore_ps(o.wrapping_add(8), m1, acc1[r]);
    }
}

/// Defines `$name`, which runs `$imp` (an `#[inline(always)]` function) compiled for the chosen
/// path ([`isa`]): AVX-512 or AVX2 registers for the compiler's vectorisation of the small
/// kernels (attention, LayerNorm, tanh). The arithmetic is the same on every path: Rust never
/// fuses or reorders floating-point operations, whatever the register width.
macro_rules! with_avx2 {
    ($(#[$m:meta])* $vis:vis fn $name:ident / $fast:ident ($($arg:ident: $ty:ty),* $(,)?) => $imp:path) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                unsafe fn $fast($($arg: $ty),*) {
                    $imp($($arg),*)
                }
                #[target_feature(enable = "avx512f,avx2,fma")]
                unsafe fn wide($($arg: $ty),*) {
                    $imp($($arg),*)
                }
                match $crate::kernels::isa() {
                    // SAFETY: a path is only chosen when the CPU has its features
                    // (`Isa::detect`).
                    $crate::kernels::Isa::Avx512 => return unsafe { wide($($arg),*) },
                    $crate::kernels::Isa::Avx2 => return unsafe { $fast($($arg),*) },
                    $crate::kernels::Isa::Portable => {}
                }
            }
            $imp($($arg),*)
        }
    };
}
pub(crate) use with_avx2;

/// A dense layer `y = x W^T + b` (PyTorch's nn.Linear), W repacked from `(out, in)`.
#[derive(Debug, Clone)]
pub struct Linear {
    pub d_in: usize,
    pub d_out: usize,
    weight: Matrix,
    bias: Vec<f32>,
}

impl Linear {
    /// From PyTorch's `(out, in)` weight and `(out,)` bias.
    pub fn from_torch(weight: &[f32], bias: Vec<f32>, d_in: usize, d_out: usize) -> Linear {
        Linear {
            d_in,
            d_out,
            weight: Matrix::pack_transposed(weight, d_in, d_out),
            bias,
        }
    }

    /// From a row-major `(in, out)` weight (not PyTorch's layout) and `(out,)` bias.
    pub fn from_in_out(weight: &[f32], bias: Vec<f32>, d_in: usize, d_out: usize) -> Linear {
        Linear {
            d_in,
            d_out,
            weight: Matrix::pack(weight, d_in, d_out),
            bias,
        }
    }

    /// `out (rows, d_out) = act(x (rows, d_in) W^T + b)`, `rows = x.len() / d_in`.
    pub fn forward_act(&self, x: &[f32], act: Act, out: &mut [f32]) {
        self.weight.gemm(x, Some(&self.bias), act, out);
    }

    /// `out (rows, d_out) = x (rows, d_in) W^T + b`, for the first `rows` rows of `x`.
    pub fn forward(&self, x: &[f32], rows: usize, out: &mut [f32]) {
        self.forward_act(
            &x[..rows * self.d_in],
            Act::None,
            &mut out[..rows * self.d_out],
        );
    }

    /// `forward` into a new `(rows, d_out)` vector.
    pub fn apply(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut out = vec![0.0; rows * self.d_out];
        self.forward(x, rows, &mut out);
        out
    }
}

with_avx2!(pub fn matmul / matmul_avx2(a: &[f32], b: &[f32], m: usize, k: usize, n: usize, out: &mut [f32]) => matmul_impl);

/// `out (m, n) = a (m, k) b (k, n)`, for small unpacked products (e.g. the graph adjacency);
/// every sum runs over `k` ascending from 0, without fused operations.
#[inline(always)]
fn matmul_impl(a: &[f32], b: &[f32], m: usize, k: usize, n: usize, out: &mut [f32]) {
    for (a_row, out_row) in a.chunks_exact(k).zip(out.chunks_exact_mut(n)).take(m) {
        out_row.fill(0.0);
        for (&x, b_row) in a_row.iter().zip(b.chunks_exact(n)) {
            axpy(x, b_row, out_row);
        }
    }
}

/// `y += a x`, over contiguous slices of equal length.
#[inline(always)]
pub fn axpy(a: f32, x: &[f32], y: &mut [f32]) {
    for (yi, &xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// `(rows, cols)` -> `(cols, rows)`.
pub fn transpose(a: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut t = vec![0.0; rows * cols];
    transpose_into(a, rows, cols, &mut t);
    t
}

/// `(rows, cols)` -> `(cols, rows)` into `t`.
#[inline(always)]
pub fn transpose_into(a: &[f32], rows: usize, cols: usize, t: &mut [f32]) {
    assert!(
        a.len() == rows * cols && t.len() >= rows * cols,
        "transpose: {} values for ({rows}, {cols})",
        a.len()
    );
    for (r, row) in a.chunks_exact(cols).enumerate().take(rows) {
        for (c, &v) in row.iter().enumerate() {
            t[c * rows + r] = v;
        }
    }
}

/// `x` reduced by `op` over 8 interleaved lanes (`x_i` into lane `i % 8`, each lane from `init`
/// through `map`), the lanes then combined in a fixed order: the same operations, in the same
/// order, whatever the vector width the compiler picks.
#[inline(always)]
fn fold8<T: Copy>(x: &[f32], init: T, map: impl Fn(f32) -> T, op: impl Fn(T, T) -> T) -> T {
    let mut s = [init; 8];
    let chunks = x.chunks_exact(8);
    let tail = chunks.remainder();
    for c in chunks {
        for (si, &v) in s.iter_mut().zip(c) {
            *si = op(*si, map(v));
        }
    }
    for (si, &v) in s.iter_mut().zip(tail) {
        *si = op(*si, map(v));
    }
    op(
        op(op(s[0], s[4]), op(s[2], s[6])),
        op(op(s[1], s[5]), op(s[3], s[7])),
    )
}

/// `sum_i f(x_i)` in f64 ([`fold8`]).
#[inline(always)]
fn sum8(x: &[f32], f: impl Fn(f64) -> f64) -> f64 {
    fold8(x, 0.0, |v| f(v as f64), |a, b| a + b)
}

/// LayerNorm over each row of `d` values: biased variance, statistics accumulated in f64.
#[derive(Debug, Clone)]
pub struct LayerNorm {
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
    pub eps: f64,
}

impl LayerNorm {
    /// `out = LN(x)` row by row; `out` and `x` have the same length.
    pub fn forward(&self, x: &[f32], out: &mut [f32]) {
        layer_norm(self, x, out)
    }

    pub fn apply(&self, x: &[f32]) -> Vec<f32> {
        let mut out = vec![0.0; x.len()];
        self.forward(x, &mut out);
        out
    }
}

with_avx2!(fn layer_norm / layer_norm_avx2(ln: &LayerNorm, x: &[f32], out: &mut [f32]) => layer_norm_impl);

#[inline(always)]
fn layer_norm_impl(ln: &LayerNorm, x: &[f32], out: &mut [f32]) {
    {
        let d = ln.weight.len();
        for (x_row, out_row) in x.chunks_exact(d).zip(out.chunks_exact_mut(d)) {
            let mean = sum8(x_row, |v| v) / d as f64;
            let var = sum8(x_row, |v| (v - mean) * (v - mean)) / d as f64;
            let inv = 1.0 / (var + ln.eps).sqrt();
            let (mean, inv) = (mean as f32, inv as f32);
            for (((o, &v), &w), &b) in out_row.iter_mut().zip(x_row).zip(&ln.weight).zip(&ln.bias) {
                *o = (v - mean) * inv * w + b;
            }
        }
    }
}

/// `e^x` in f32: Cody-Waite reduction `x = n ln2 + r`, a degree-6 polynomial for `e^r` (about
/// 1 ulp), scaled by `2^n` through the exponent bits. Plain multiplies and adds in a fixed order
/// (no libm), so it vectorises and gives the same bits on every platform. `x < -87.3` gives 0,
/// `x > 88.7` gives +inf.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    // Round to nearest (even) by the 1.5 * 2^23 trick: plain adds, valid far beyond |x| < 128.
    const ROUND: f32 = 12_582_912.0;
    let xc = x.clamp(-87.336_55, 88.722_83);
    // t = n + 1.5 * 2^23 holds n in its low mantissa bits: read n from the bits rather than by
    // a float-to-int conversion, which keeps the whole function vectorisable.
    let t = xc * LOG2E + ROUND;
    let n = t - ROUND;
    let r = (xc - n * LN2_HI) - n * LN2_LO;
    let p = 1.0 / 720.0;
    let p = p * r + 1.0 / 120.0;
    let p = p * r + 1.0 / 24.0;
    let p = p * r + 1.0 / 6.0;
    let p = p * r + 0.5;
    let p = p * r + 1.0;
    let p = p * r + 1.0;
    // 2^n as two factors, so n = 128 (x near 88.7) and n = -126 stay representable.
    let n = t.to_bits().wrapping_sub(ROUND.to_bits()) as i32;
    let h = n >> 1;
    let s1 = f32::from_bits(((h + 127) as u32) << 23);
    let s2 = f32::from_bits(((n - h + 127) as u32) << 23);
    let y = p * s1 * s2;
    if x < -87.336_55 {
        0.0
    } else if x > 88.722_83 {
        f32::INFINITY
    } else {
        y
    }
}

with_avx2!(
    /// `y = tanh(y * scale + shift)` per row of `scale.len()` values (BatchNorm folded, then tanh).
    pub fn scale_shift_tanh / scale_shift_tanh_avx2(y: &mut [f32], scale: &[f32], shift: &[f32]) => scale_shift_tanh_impl
);

#[inline(always)]
fn scale_shift_tanh_impl(y: &mut [f32], scale: &[f32], shift: &[f32]) {
    for row in y.chunks_exact_mut(scale.len()) {
        for ((v, &s), &b) in row.iter_mut().zip(scale).zip(shift) {
            *v = tanh(*v * s + b);
        }
    }
}

/// `tanh x = sign(x) (1 - 2 / (e^{2|x|} + 1))` on [`exp`]; absolute error below 2e-7.
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    let e = exp(2.0 * x.abs());
    let t = 1.0 - 2.0 / (e + 1.0);
    t.copysign(x)
}

/// Softmax of each row of `width` values in place, the row's maximum subtracted first. The
/// exponentials run over the whole block at once (rows here are 5 to 25 keys, too short to fill
/// vector registers one by one); each row's maximum and sum are [`fold8`]s.
#[inline(always)]
pub fn softmax(block: &mut [f32], width: usize) {
    // `a > b ? a : b`: the finite inputs here need none of `f32::max`'s NaN handling (measured
    // by a scratch program: a 20 x 20 block 1030 -> 780 ns).
    let larger = |a: f32, b: f32| if a > b { a } else { b };
    for row in block.chunks_exact_mut(width) {
        // max is exact in any order, so this is the row's maximum.
        let max = fold8(row, f32::NEG_INFINITY, |v| v, larger);
        for v in row.iter_mut() {
            *v -= max;
        }
    }
    for v in block.iter_mut() {
        *v = exp(*v);
    }
    for row in block.chunks_exact_mut(width) {
        let sum = fold8(row, 0.0, |v| v, |a, b| a + b);
        let inv = 1.0 / sum;
        for v in row.iter_mut() {
            *v *= inv;
        }
    }
}

/// `sum_i a_i b_i`, in ascending order.
#[inline]
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).fold(0.0, |s, (&x, &y)| s + x * y)
}

/// `y += x` elementwise.
#[inline(always)]
pub fn add_assign(y: &mut [f32], x: &[f32]) {
    for (a, &b) in y.iter_mut().zip(x) {
        *a += b;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_matches_definition() {
        // W (out 2, in 3), b (2): y = x W^T + b.
        let w = [1.0, 2.0, 3.0, -1.0, 0.5, 0.0];
        let lin = Linear::from_torch(&w, vec![0.5, -0.5], 3, 2);
        let y = lin.apply(&[1.0, 1.0, 1.0, 2.0, 0.0, -1.0], 2);
        assert_eq!(y, vec![6.5, -1.0, -0.5, -2.5]);
    }

    /// One multiply-add per `k`, ascending, fused unless `isa` is an unfused portable path.
    fn reference_on(
        isa: Isa,
        a: &[f32],
        b: &[f32],
        bias: &[f32],
        m: usize,
        k: usize,
        n: usize,
    ) -> Vec<f32> {
        let fused = isa != Isa::Portable || PORTABLE_FUSED;
        let mut out = vec![0.0; m * n];
        for r in 0..m {
            for c in 0..n {
                let mut acc = bias[c];
                for kk in 0..k {
                    let (x, w) = (a[r * k + kk], b[kk * n + c]);
                    acc = if fused {
                        x.mul_add(w, acc)
                    } else {
                        acc + x * w
                    };
                }
                out[r * n + c] = acc;
            }
        }
        out
    }

    fn values(len: usize, seed: u32) -> Vec<f32> {
        let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
        (0..len)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                (s % 20_001) as f32 / 10_000.0 - 1.0
            })
            .collect()
    }

    /// Every path, every row count, partial panels and several `k` blocks: the same bits as one
    /// fused multiply-add per `k` in ascending order, whatever the rows are grouped with.
    #[test]
    fn gemm_is_exact_on_every_path_and_row_count() {
        for &(k, n) in &[(3, 5), (5, 70), (KC + 37, 48), (2 * KC, 64), (17, 33)] {
            let b = values(k * n, (k * 31 + n) as u32);
            let bias = values(n, 7);
            let mat = Matrix::pack(&b, k, n);
            let a = values(120 * k, 3);
            for &isa in Isa::available() {
                let full = reference_on(isa, &a, &b, &bias, 120, k, n);
                for m in [1, 2, 5, 7, 12, 13, 20, 25, 28, 29, 97, 120] {
                    let mut out = vec![f32::NAN; m * n];
                    mat.gemm_on(isa, &a[..m * k], Some(&bias), Act::None, &mut out);
                    assert!(
                        out.iter()
                            .zip(&full)
                            .all(|(x, y)| x.to_bits() == y.to_bits()),
                        "{isa:?} m {m} k {k} n {n}"
                    );
                    mat.gemm_on(isa, &a[..m * k], Some(&bias), Act::Relu, &mut out);
                    assert!(out
                        .iter()
                        .zip(&full)
                        .all(|(x, y)| x.to_bits() == relu(*y).to_bits()));
                    mat.gemm_on(isa, &a[..m * k], None, Act::None, &mut out);
                    let zero = reference_on(isa, &a[..m * k], &b, &vec![0.0; n], m, k, n);
                    assert!(out
                        .iter()
                        .zip(&zero)
                        .all(|(x, y)| x.to_bits() == y.to_bits()));
                }
            }
        }
    }

    #[test]
    fn split_products_equal_one_thread_to_the_bit() {
        // Shapes above SPLIT_MIN, with panel counts that do and do not divide among the parts.
        for &(m, k, n) in &[(5, 512, 512), (20, 300, 200), (7, 2048, 48), (3, 700, 1000)] {
            let b = values(k * n, (k + n) as u32);
            let bias = values(n, 5);
            let mat = Matrix::pack(&b, k, n);
            let a = values(m * k, 9);
            let mut one = vec![0.0; m * n];
            mat.gemm(&a, Some(&bias), Act::Relu, &mut one);
            for parts in [2, 3, 8] {
                let pool = crate::pool::get(parts).expect("threads");
                let mut split = vec![f32::NAN; m * n];
                pool.install(|| {
                    crate::pool::with_crew(parts, || {
                        mat.gemm(&a, Some(&bias), Act::Relu, &mut split)
                    })
                });
                assert!(
                    one.iter()
                        .zip(&split)
                        .all(|(x, y)| x.to_bits() == y.to_bits()),
                    "m {m} k {k} n {n} parts {parts}"
                );
            }
        }
    }

    #[test]
    fn matmul_and_transpose() {
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]; // (2, 3)
        let b = [1.0, 0.0, 0.0, 1.0, 1.0, 1.0]; // (3, 2)
        let mut out = [0.0; 4];
        matmul(&a, &b, 2, 3, 2, &mut out);
        assert_eq!(out, [4.0, 5.0, 10.0, 11.0]);
        assert_eq!(transpose(&a, 2, 3), vec![1.0, 4.0, 2.0, 5.0, 3.0, 6.0]);
    }

    #[test]
    fn exp_and_tanh_are_accurate() {
        let mut worst = 0.0f64;
        for i in -87_000..88_000 {
            let x = i as f32 * 1e-3;
            let rel = ((exp(x) as f64 - (x as f64).exp()) / (x as f64).exp()).abs();
            worst = worst.max(rel);
        }
        assert!(worst < 3e-7, "exp relative error {worst}");
        assert_eq!(exp(-200.0), 0.0);
        assert!(exp(88.7).is_finite() && exp(89.0).is_infinite());
        for i in -20_000..20_000 {
            let x = i as f32 * 1e-3;
            assert!(
                (tanh(x) as f64 - (x as f64).tanh()).abs() < 2e-7,
                "tanh {x}"
            );
        }
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(-50.0), -1.0);
    }

    #[test]
    fn layer_norm_and_softmax() {
        let ln = LayerNorm {
            weight: vec![1.0; 4],
            bias: vec![0.0; 4],
            eps: 0.0,
        };
        let y = ln.apply(&[1.0, 2.0, 3.0, 4.0]);
        let mean: f32 = y.iter().sum::<f32>() / 4.0;
        let var: f32 = y.iter().map(|v| v * v).sum::<f32>() / 4.0;
        assert!(mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-5);
        // Two rows of 11 (past one chunk of 8): each normalised on its own, the max subtracted.
        let mut s: Vec<f32> = (0..22).map(|i| (i % 11) as f32 * 0.7).collect();
        s[3] = 1000.0;
        softmax(&mut s, 11);
        assert!((s[3] - 1.0).abs() < 1e-6 && s[0] < 1e-30);
        let row: Vec<f64> = (0..11).map(|i| (i as f64 * 0.7).exp()).collect();
        let total: f64 = row.iter().sum();
        for (i, &v) in s[11..].iter().enumerate() {
            assert!((v as f64 - row[i] / total).abs() < 1e-6, "softmax {i}");
        }
    }
}
