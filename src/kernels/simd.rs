//! Every `unsafe` SIMD register kernel of the products, in one file a reviewer can read alone.
//! Each computes one register block ([`Block`]) of `out = init + a w` exactly as the portable
//! kernel does: one fused multiply-add per `k`, in ascending `k`. Each is generic over the
//! weights' storage `P` ([`F32`], [`BF16`], [`F16`], [`I8`]): reduced-precision weights are
//! widened to f32 exactly as they are loaded (an int8 one times its column's scale, one rounded
//! multiply: [`widen_int8`]), so the arithmetic is the f32 kernel's on the rounded weights.

use super::dispatch::Isa;

/// Output columns per panel of a [`super::Matrix`]: one AVX-512 register.
pub const NR: usize = 16;

/// The weights' storage, as the kernels' const generic parameter (`gemm::Precision::code`).
pub(super) const F32: u8 = 0;
pub(super) const BF16: u8 = 1;
pub(super) const F16: u8 = 2;
pub(super) const I8: u8 = 3;

/// The accumulator's starting value in one register block.
#[derive(Clone, Copy)]
pub(super) enum Init {
    Zero,
    Bias(*const f32),
    /// Continue from `out` (a later `k` block).
    Out,
}

/// One register block: `rows x cols` outputs of one panel, or two adjacent ones (`w1` non-null,
/// `cols <= 2 NR`), over one `k` block.
#[derive(Clone, Copy)]
pub(super) struct Block {
    /// The block's rows of the input: row `r`, depth `kk` at `a[r * lda + kk]`, or, `a_packed`
    /// (one-panel AVX-512 blocks only), at `a[kk * rows + r]`.
    pub(super) a: *const f32,
    pub(super) lda: usize,
    pub(super) a_packed: bool,
    /// The panel block (`kc x NR` weights of the product's precision, row stride `NR`), and the
    /// next panel's or null.
    pub(super) w: *const u8,
    pub(super) w1: *const u8,
    /// Weights to prefetch while this block runs (the next panels), or null.
    pub(super) pf: *const u8,
    /// int8: the scales of the block's columns (`NR`, or `2 NR` with `w1`); else unused.
    pub(super) scale: *const f32,
    pub(super) kc: usize,
    pub(super) out: *mut f32,
    pub(super) ldo: usize,
    pub(super) cols: usize,
    pub(super) init: Init,
    pub(super) relu: bool,
}

/// The f32 an int8 weight stands for, on every path (the SIMD ones multiply the same way).
#[inline(always)]
pub(super) fn widen_int8(q: i8, scale: f32) -> f32 {
    q as f32 * scale
}

/// Bytes per stored weight of storage `code` (`gemm::Precision::bytes` reads this too).
pub(super) const fn storage_bytes(code: u8) -> usize {
    match code {
        F32 => 4,
        I8 => 1,
        _ => 2,
    }
}

/// Bytes per stored weight of storage `P`.
const fn size_of<const P: u8>() -> usize {
    storage_bytes(P)
}

/// # Safety
/// `blk` must describe memory inside live slices and `isa` must be available.
pub(super) unsafe fn run_block(isa: Isa, storage: u8, mr: usize, blk: &Block) {
    match storage {
        F32 => run_block_of::<F32>(isa, mr, blk),
        BF16 => run_block_of::<BF16>(isa, mr, blk),
        F16 => run_block_of::<F16>(isa, mr, blk),
        _ => run_block_of::<I8>(isa, mr, blk),
    }
}

/// # Safety
/// See [`run_block`].
#[inline(always)]
unsafe fn run_block_of<const P: u8>(isa: Isa, mr: usize, blk: &Block) {
    macro_rules! by_rows {
        ($f:ident, $($n:literal)*) => {
            match mr { $($n => $f::<$n, P>(blk),)* _ => unreachable!("register block of {mr} rows") }
        };
    }
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 if !blk.w1.is_null() => by_rows!(block_avx512_pair, 1 2 3 4 5 6 7 8 9 10 11 12),
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 if blk.a_packed => {
            by_rows!(block_avx512_packed, 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28)
        }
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
unsafe fn block_portable<const MR: usize, const P: u8>(blk: &Block) {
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
        let w = weights_portable::<P>(blk.w.add(kk * NR * size_of::<P>()), blk.scale);
        for (r, row) in acc.iter_mut().enumerate() {
            let x = *blk.a.add(r * blk.lda + kk);
            for (y, &wj) in row.iter_mut().zip(&w) {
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

/// # Safety
/// `w` must point at `NR` weights of storage `P` (and, int8, `scale` at their `NR` scales).
#[inline(always)]
unsafe fn weights_portable<const P: u8>(w: *const u8, scale: *const f32) -> [f32; NR] {
    if P == F32 {
        return std::ptr::read_unaligned(w as *const [f32; NR]);
    }
    if P == I8 {
        let q = std::ptr::read_unaligned(w as *const [i8; NR]);
        let s = std::ptr::read_unaligned(scale as *const [f32; NR]);
        return std::array::from_fn(|j| widen_int8(q[j], s[j]));
    }
    let bits = std::ptr::read_unaligned(w as *const [u16; NR]);
    bits.map(|b| {
        if P == BF16 {
            f32::from_bits((b as u32) << 16)
        } else {
            half::f16::from_bits(b).to_f32()
        }
    })
}

/// Whether the portable path fuses its multiply-adds: everywhere but on x86-64 built without
/// FMA, where `mul_add` would be a library call (that path is only chosen on CPUs without FMA,
/// or when forced, and its results then differ in the last bits from the SIMD paths').
pub const PORTABLE_FUSED: bool = !cfg!(target_arch = "x86_64") || cfg!(target_feature = "fma");

#[inline(always)]
pub(super) fn relu(v: f32) -> f32 {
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

/// The `NR` weights at `w` of storage `P`, as f32 (int8: times `scale`, their columns' scales).
///
/// # Safety
/// `w` must point at `NR` weights; needs AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn weights_avx512<const P: u8>(w: *const u8, scale: __m512) -> __m512 {
    match P {
        F32 => _mm512_loadu_ps(w as *const f32),
        I8 => {
            let q = _mm512_cvtepi8_epi32(_mm_loadu_si128(w as *const __m128i));
            _mm512_mul_ps(_mm512_cvtepi32_ps(q), scale)
        }
        BF16 => {
            let h = _mm512_cvtepu16_epi32(_mm256_loadu_si256(w as *const __m256i));
            _mm512_castsi512_ps(_mm512_slli_epi32::<16>(h))
        }
        _ => _mm512_cvtph_ps(_mm256_loadu_si256(w as *const __m256i)),
    }
}

/// The `NR` scales at `scale` for int8 storage; unused (zero) otherwise.
///
/// # Safety
/// int8: `scale` must point at `NR` values; needs AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn scales_avx512<const P: u8>(scale: *const f32) -> __m512 {
    if P == I8 {
        _mm512_loadu_ps(scale)
    } else {
        _mm512_setzero_ps()
    }
}

/// # Safety
/// See [`run_block`]; needs AVX-512F. One panel, up to 28 rows (or the last of an odd count of
/// panels under 12-row blocks), read strided.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn block_avx512<const MR: usize, const P: u8>(blk: &Block) {
    block_avx512_of::<MR, P, false>(blk)
}

/// # Safety
/// See [`run_block`]; needs AVX-512F. [`block_avx512`] with the rows read from the k-major copy
/// (`Block::a_packed`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn block_avx512_packed<const MR: usize, const P: u8>(blk: &Block) {
    block_avx512_of::<MR, P, true>(blk)
}

/// # Safety
/// See [`run_block`]; needs AVX-512F. `PA`: `blk.a` is the k-major copy.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn block_avx512_of<const MR: usize, const P: u8, const PA: bool>(blk: &Block) {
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
    let step = NR * size_of::<P>();
    let s0 = scales_avx512::<P>(blk.scale);
    // Packed rows sit at fixed offsets from one pointer; strided ones need an address each,
    // which for many rows becomes a chain of adds longer than the multiply-adds it feeds.
    let (lda, a_step) = if PA { (1, MR) } else { (blk.lda, 1) };
    for _ in 0..blk.kc {
        if !blk.pf.is_null() {
            _mm_prefetch::<_MM_HINT_T1>(pf as *const i8);
            pf = pf.wrapping_add(step);
        }
        let w0 = weights_avx512::<P>(w, s0);
        for (r, acc) in acc.iter_mut().enumerate() {
            *acc = _mm512_fmadd_ps(_mm512_set1_ps(*a.add(r * lda)), w0, *acc);
        }
        w = w.add(step);
        a = a.add(a_step);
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
unsafe fn block_avx512_pair<const MR: usize, const P: u8>(blk: &Block) {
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
    let step = NR * size_of::<P>();
    let s0 = scales_avx512::<P>(blk.scale);
    let s1 = scales_avx512::<P>(blk.scale.wrapping_add(NR));
    for _ in 0..blk.kc {
        if !blk.pf.is_null() {
            _mm_prefetch::<_MM_HINT_T1>(pf as *const i8);
            _mm_prefetch::<_MM_HINT_T1>(pf.wrapping_add(step) as *const i8);
            pf = pf.wrapping_add(2 * step);
        }
        let w0 = weights_avx512::<P>(w, s0);
        let w1v = weights_avx512::<P>(w1, s1);
        for r in 0..MR {
            let x = _mm512_set1_ps(*a.add(r * blk.lda));
            acc0[r] = _mm512_fmadd_ps(x, w0, acc0[r]);
            acc1[r] = _mm512_fmadd_ps(x, w1v, acc1[r]);
        }
        w = w.add(step);
        w1 = w1.add(step);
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

/// The 8 weights at `w` of storage `P`, as f32 (int8: times `scale`, their columns' scales).
///
/// # Safety
/// `w` must point at 8 weights; needs AVX2 and F16C.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,f16c")]
#[inline]
unsafe fn weights_avx2<const P: u8>(w: *const u8, scale: __m256) -> __m256 {
    match P {
        F32 => _mm256_loadu_ps(w as *const f32),
        I8 => {
            let q = _mm256_cvtepi8_epi32(_mm_loadl_epi64(w as *const __m128i));
            _mm256_mul_ps(_mm256_cvtepi32_ps(q), scale)
        }
        BF16 => {
            let h = _mm256_cvtepu16_epi32(_mm_loadu_si128(w as *const __m128i));
            _mm256_castsi256_ps(_mm256_slli_epi32::<16>(h))
        }
        _ => _mm256_cvtph_ps(_mm_loadu_si128(w as *const __m128i)),
    }
}

/// # Safety
/// See [`run_block`]; needs AVX2, FMA and F16C. Handles at most 16 columns.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,f16c")]
unsafe fn block_avx2<const MR: usize, const P: u8>(blk: &Block) {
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
    let es = size_of::<P>();
    let (s0, s1) = if P == I8 {
        (
            _mm256_loadu_ps(blk.scale),
            _mm256_loadu_ps(blk.scale.add(8)),
        )
    } else {
        (_mm256_setzero_ps(), _mm256_setzero_ps())
    };
    for _ in 0..blk.kc {
        let w0 = weights_avx2::<P>(w, s0);
        let w1 = weights_avx2::<P>(w.add(8 * es), s1);
        for r in 0..MR {
            let x = _mm256_broadcast_ss(&*a.add(r * blk.lda));
            acc0[r] = _mm256_fmadd_ps(x, w0, acc0[r]);
            acc1[r] = _mm256_fmadd_ps(x, w1, acc1[r]);
        }
        w = w.add(NR * es);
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
