//! The small kernels: LayerNorm, exp, tanh, softmax, small unpacked products. Plain Rust with a
//! fixed operation order, compiled for the chosen instruction set by [`with_avx2`].

use super::dispatch::with_avx2;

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

with_avx2!(
    /// LayerNorm of each row of `weight.len()` values: biased variance, statistics in f64.
    pub fn layer_norm / layer_norm_avx2(weight: &[f32], bias: &[f32], eps: f64, x: &[f32], out: &mut [f32]) => layer_norm_impl
);

#[inline(always)]
fn layer_norm_impl(weight: &[f32], bias: &[f32], eps: f64, x: &[f32], out: &mut [f32]) {
    {
        let d = weight.len();
        for (x_row, out_row) in x.chunks_exact(d).zip(out.chunks_exact_mut(d)) {
            let mean = sum8(x_row, |v| v) / d as f64;
            let var = sum8(x_row, |v| (v - mean) * (v - mean)) / d as f64;
            let inv = 1.0 / (var + eps).sqrt();
            let (mean, inv) = (mean as f32, inv as f32);
            for (((o, &v), &w), &b) in out_row.iter_mut().zip(x_row).zip(weight).zip(bias) {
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
