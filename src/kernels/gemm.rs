//! Weight matrices packed into panels, and the product driver that walks their register blocks
//! (the blocks themselves are `super::simd`'s).

use super::dispatch::{isa, Isa};
pub use super::simd::NR;
use super::simd::{run_block, storage_bytes, widen_int8, Block, Init, BF16, F16, F32, I8};

/// Depth of one `k` block: a 16 KiB slice of a panel, which stays in L1 while every row block of
/// a row chunk runs down it.
pub const KC: usize = 256;
/// Rows per chunk: the chunk's `(MC, KC)` slice of the input stays in L2.
const MC: usize = 96;

/// How a [`Matrix`]'s weights are stored: f32, or 16 or 8 bits that the register kernels widen
/// to f32. Every bfloat16 and float16 value is an f32, and an int8 weight is widened to the f32
/// `q * scale` of its column, so a reduced-precision product is exactly the f32 product of the
/// rounded weights ([`Precision::rounded`]), with the same determinism on every path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    #[default]
    F32,
    /// bfloat16: f32's range, 8 significant bits.
    Bf16,
    /// IEEE float16: 11 significant bits, magnitudes up to 65504.
    F16,
    /// Integers in -127..=127 times one f32 scale per output column (the column's largest
    /// magnitude / 127): a quarter of f32's bytes, about 25 times float16's rounding error.
    Int8,
}

impl Precision {
    pub const ALL: [Precision; 4] = [
        Precision::F32,
        Precision::Bf16,
        Precision::F16,
        Precision::Int8,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Bf16 => "bf16",
            Precision::F16 => "f16",
            Precision::Int8 => "int8",
        }
    }

    pub fn from_name(name: &str) -> Option<Precision> {
        Precision::ALL.into_iter().find(|p| p.name() == name)
    }

    /// Bytes per stored weight.
    pub fn bytes(self) -> usize {
        storage_bytes(self.code())
    }

    /// The 16-bit pattern of `x` rounded to nearest (ties to even); `None` for f32 and int8, or
    /// where a finite `x` has no finite float16.
    pub fn bits16(self, x: f32) -> Option<u16> {
        match self {
            Precision::F32 | Precision::Int8 => None,
            Precision::Bf16 => Some(half::bf16::from_f32(x).to_bits()),
            Precision::F16 => {
                let h = half::f16::from_f32(x);
                (h.is_finite() || !x.is_finite()).then_some(h.to_bits())
            }
        }
    }

    /// `x` as this precision stores it, widened back to f32 (`None`: out of float16's range).
    /// int8 rounds a whole column at once: [`Precision::rounded`].
    pub fn round(self, x: f32) -> Option<f32> {
        match self {
            Precision::F32 => Some(x),
            Precision::Bf16 => self.bits16(x).map(|b| half::bf16::from_bits(b).to_f32()),
            Precision::F16 => self.bits16(x).map(|b| half::f16::from_bits(b).to_f32()),
            Precision::Int8 => None,
        }
    }

    /// The row-major `(k, n)` matrix `b` as a [`Matrix`] at this precision multiplies with it,
    /// in f32. `Err(x)`: the weight `x` does not fit (float16's range; int8: not finite).
    pub fn rounded(self, b: &[f32], k: usize, n: usize) -> Result<Vec<f32>, f32> {
        check_pack("rounded", b, k, n);
        if self == Precision::Int8 {
            let scales = int8_scales(k, n, |kk, j| b[kk * n + j])?;
            return Ok((0..k * n)
                .map(|i| widen_int8(int8_of(b[i], scales[i % n]), scales[i % n]))
                .collect());
        }
        b.iter().map(|&x| self.round(x).ok_or(x)).collect()
    }

    /// The kernels' const parameter.
    pub(super) fn code(self) -> u8 {
        match self {
            Precision::F32 => F32,
            Precision::Bf16 => BF16,
            Precision::F16 => F16,
            Precision::Int8 => I8,
        }
    }
}

/// The int8 scale of each column of a `(k, n)` matrix (its largest magnitude / 127; 1 for a
/// column of zeros), padded to whole panels with 1. `Err(x)`: a weight that is not finite.
fn int8_scales(k: usize, n: usize, get: impl Fn(usize, usize) -> f32) -> Result<Vec<f32>, f32> {
    let mut scales = vec![1.0f32; n.div_ceil(NR) * NR];
    for (j, s) in scales.iter_mut().enumerate().take(n) {
        let mut max = 0.0f32;
        for kk in 0..k {
            let x = get(kk, j);
            if !x.is_finite() {
                return Err(x);
            }
            max = max.max(x.abs());
        }
        if max > 0.0 {
            *s = max / 127.0;
        }
    }
    Ok(scales)
}

/// `x / scale` rounded to the nearest integer (ties to even), within -127..=127.
fn int8_of(x: f32, scale: f32) -> i8 {
    (x / scale).round_ties_even().clamp(-127.0, 127.0) as i8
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
    precision: Precision,
    /// f32 slots; a 16-bit matrix packs two weights in each, an int8 one four.
    packed: crate::arena::Panels,
    /// int8: each column's scale, padded to whole panels; empty otherwise.
    scales: Vec<f32>,
}

/// A borrowed `(k, n)` right-hand operand in [`Matrix`]'s layout: a [`Matrix`]'s own panels or
/// the f32 ones [`pack_strided_into`] wrote.
#[derive(Clone, Copy)]
pub struct PackedRef<'a> {
    /// f32 slots (two weights in each at 16 bits, four at 8).
    pub panels: &'a [f32],
    pub precision: Precision,
    /// int8: the scale of each column, padded to whole panels; empty otherwise.
    pub scales: &'a [f32],
    pub k: usize,
    pub n: usize,
}

impl<'a> PackedRef<'a> {
    /// f32 panels.
    pub fn new(panels: &'a [f32], k: usize, n: usize) -> Self {
        PackedRef {
            panels,
            precision: Precision::F32,
            scales: &[],
            k,
            n,
        }
    }

    /// How many weights the panels hold.
    fn weights(&self) -> usize {
        self.panels.len() * 4 / self.precision.bytes()
    }
}

fn check_pack(what: &str, values: &[f32], k: usize, n: usize) {
    assert!(
        k > 0 && n > 0 && values.len() == k * n,
        "Matrix::{what}: {} values for k = {k}, n = {n}",
        values.len()
    );
}

impl Matrix {
    /// From a row-major `(k, n)` matrix (shapes are checked at load; a mismatch is a bug).
    pub fn pack(b: &[f32], k: usize, n: usize) -> Matrix {
        check_pack("pack", b, k, n);
        Matrix::pack_with(k, n, |kk, j| b[kk * n + j])
    }

    /// From PyTorch's `(out = n, in = k)` layout, without a transposed copy.
    pub fn pack_transposed(w: &[f32], k: usize, n: usize) -> Matrix {
        check_pack("pack_transposed", w, k, n);
        Matrix::pack_with(k, n, |kk, j| w[j * k + kk])
    }

    /// From any `(k, n)` matrix given element by element, at the running load's precision
    /// (`arena::precision`: f32 outside a load).
    pub fn pack_with(k: usize, n: usize, get: impl Fn(usize, usize) -> f32) -> Matrix {
        let len = k * n.div_ceil(NR) * NR;
        let precision = crate::arena::precision();
        let mut scales = Vec::new();
        let packed = match precision {
            Precision::F32 => crate::arena::alloc(len, |buf| {
                let mut v = buf.iter_mut();
                pack_each(k, n, get, |_, x| {
                    if let Some(slot) = v.next() {
                        *slot = x;
                    }
                });
            }),
            Precision::Int8 => {
                scales = int8_scales(k, n, &get).unwrap_or_else(|x| {
                    crate::arena::out_of_range(x);
                    vec![1.0; n.div_ceil(NR) * NR]
                });
                crate::arena::alloc(len.div_ceil(4), |buf| {
                    let bytes: &mut [i8] = bytemuck::cast_slice_mut(buf);
                    let mut v = bytes.iter_mut();
                    pack_each(k, n, get, |j, x| {
                        if let Some(slot) = v.next() {
                            *slot = int8_of(x, scales[j]);
                        }
                    });
                })
            }
            Precision::Bf16 | Precision::F16 => crate::arena::alloc(len.div_ceil(2), |buf| {
                let halves: &mut [u16] = bytemuck::cast_slice_mut(buf);
                let mut v = halves.iter_mut();
                pack_each(k, n, get, |_, x| {
                    let bits = precision.bits16(x).unwrap_or_else(|| {
                        crate::arena::out_of_range(x);
                        0
                    });
                    if let Some(slot) = v.next() {
                        *slot = bits;
                    }
                });
            }),
        };
        Matrix {
            k,
            n,
            precision,
            packed,
            scales,
        }
    }

    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// [`Matrix::pack`] at `precision`, in the weights memory a model load uses (for benches and
    /// tests; a model's matrices get their load's precision). `Err(x)`: `x` does not fit.
    pub fn pack_at(b: &[f32], k: usize, n: usize, precision: Precision) -> Result<Matrix, f32> {
        crate::arena::with_arena(precision, || Matrix::pack(b, k, n))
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
        gemm_raw(
            isa,
            PackedRef {
                panels: &self.packed,
                precision: self.precision,
                scales: &self.scales,
                k,
                n,
            },
            a,
            k,
            m,
            bias,
            act,
            out,
            n,
        );
    }
}

/// The values of a `(k, n)` matrix `get(kk, j)` in [`Matrix`]'s layout, in order, to `put(j, _)`
/// (`j`: the column, padding included).
#[inline(always)]
fn pack_each(
    k: usize,
    n: usize,
    get: impl Fn(usize, usize) -> f32,
    mut put: impl FnMut(usize, f32),
) {
    let panels = n.div_ceil(NR);
    for k0 in (0..k).step_by(KC) {
        let k1 = (k0 + KC).min(k);
        for p in 0..panels {
            for kk in k0..k1 {
                for j in p * NR..(p + 1) * NR {
                    put(j, if j < n { get(kk, j) } else { 0.0 });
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
pub fn gemm_packed(b: PackedRef<'_>, a: &[f32], lda: usize, m: usize, out: &mut [f32], ldo: usize) {
    let (k, n) = (b.k, b.n);
    if m == 0 {
        return;
    }
    assert!(
        lda >= k && ldo >= n && a.len() >= (m - 1) * lda + k && out.len() >= (m - 1) * ldo + n,
        "gemm_packed: strides"
    );
    assert!(
        b.weights() >= k * n.div_ceil(NR) * NR,
        "gemm_packed: packed"
    );
    gemm_raw(isa(), b, a, lda, m, None, Act::None, out, ldo);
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
    b: PackedRef<'_>,
    a: &[f32],
    lda: usize,
    m: usize,
    bias: Option<&[f32]>,
    act: Act,
    out: &mut [f32],
    ldo: usize,
) {
    let panels = b.n.div_ceil(NR);
    let pairs = panels.div_ceil(2);
    let crew = crate::pool::crew().filter(|_| m * b.k * b.n >= SPLIT_MIN);
    let parts = crew.map_or(1, |c| c.size().min(pairs));
    let product = Product {
        isa,
        b,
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

/// A tall block copies its rows k-major when it runs down at least this many panels (below,
/// the copy costs more than the shorter address arithmetic saves: `Product::panels`).
const PACK_A_PANELS: usize = 32;

thread_local! {
    /// The k-major copy of a tall block's input rows (`Product::panels`), reused from call to
    /// call; each thread of a split packs its own.
    static A_PACK: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// `rows x kc` values of `a` (row stride `lda`) into this thread's [`A_PACK`], k-major: row
/// `r`, depth `kk` at `kk * rows + r`. The pointer is valid until the next copy on this thread.
fn copy_k_major(a: &[f32], lda: usize, rows: usize, kc: usize) -> *const f32 {
    A_PACK.with_borrow_mut(|buf| {
        buf.resize(kc * rows, 0.0);
        for r in 0..rows {
            for (kk, &x) in a[r * lda..][..kc].iter().enumerate() {
                buf[kk * rows + r] = x;
            }
        }
        buf.as_ptr()
    })
}

/// One product's operands, as [`gemm_raw`] got them.
struct Product<'a> {
    isa: Isa,
    b: PackedRef<'a>,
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
            b:
                PackedRef {
                    panels,
                    precision,
                    scales,
                    k,
                    n,
                },
            a,
            lda,
            m,
            bias,
            act,
            out,
            ldo,
        } = *self;
        let (base, es) = (panels.as_ptr() as *const u8, precision.bytes());
        let panels = n.div_ceil(NR);
        for k0 in (0..k).step_by(KC) {
            let kc = (k - k0).min(KC);
            let last = k0 + kc == k;
            // Weight `i` of this k block is `es` bytes at `blocks + i * es`.
            let blocks = base.wrapping_add(k0 * panels * NR * es);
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
                // A tall AVX-512 block of many rows reads them from a k-major copy of this k
                // block (the same values, so the same sums), made once for all its panels: strided
                // rows each need an address, a chain of adds longer than the multiply-adds.
                // (Measured, a 20 x 512 x 512 f32 product with L2-resident weights: 0.089 -> 0.074
                // ms; few rows or panels do not repay the copy.) No other copy is made on this
                // thread while the panels below run.
                let tall = isa == Isa::Avx512 && !pair && rows > 12;
                let a_rows = (tall && p_hi - p_lo >= PACK_A_PANELS)
                    .then(|| copy_k_major(&a[r0 * lda + k0..], lda, rows, kc));
                let mut p = p_lo;
                while p < p_hi {
                    let two = pair && p + 1 < panels;
                    let col = p * NR;
                    let cols = (n - col).min(if two { 2 * NR } else { NR });
                    let w = blocks.wrapping_add(p * kc * NR * es);
                    let w1 = if two {
                        blocks.wrapping_add((p + 1) * kc * NR * es)
                    } else {
                        std::ptr::null()
                    };
                    // Prefetch the next panels during the first row block, so that the weights
                    // stream while the other blocks compute.
                    let step = if two { 2 } else { 1 };
                    let next = blocks.wrapping_add((p + step) * kc * NR * es);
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
                            a: a_rows.unwrap_or_else(|| a[r * lda + k0..].as_ptr()),
                            lda,
                            a_packed: a_rows.is_some(),
                            w,
                            w1,
                            pf: if b == 0 { next } else { std::ptr::null() },
                            scale: if scales.is_empty() {
                                std::ptr::null()
                            } else {
                                scales[col..].as_ptr()
                            },
                            kc,
                            out: out.0.wrapping_add(r * ldo + col),
                            ldo,
                            cols,
                            init,
                            relu: last && act == Act::Relu,
                        };
                        // SAFETY: the block's rows, columns and depth lie inside `a`, `out`,
                        // `bias` and the panels (checked by the callers); `isa` is available.
                        unsafe { run_block(isa, precision.code(), mr, &blk) };
                        r += mr;
                    }
                    p += step;
                }
            }
        }
    }
}
