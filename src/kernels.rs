//! The numeric kernels of the forward pass, on f32 row-major slices.
//!
//! Products are written as "row times matrix" with the matrix stored `(in, out)` (weights in
//! column tiles, see [`Matrix`]): the inner loop is an axpy over a contiguous run of outputs,
//! which the compiler vectorises without reassociating any sum. Every output value is accumulated in one fixed order (over `k`, ascending), whatever
//! the number of rows, so results are bit-identical across batch sizes and threads.

/// `out (m, n) = a (m, k) b (k, n)`, for products of two activations (small; `b` not packed).
pub fn matmul(a: &[f32], b: &[f32], m: usize, k: usize, n: usize, out: &mut [f32]) {
    for (a_row, out_row) in a.chunks_exact(k).zip(out.chunks_exact_mut(n)).take(m) {
        out_row.fill(0.0);
        for (&x, b_row) in a_row.iter().zip(b.chunks_exact(n)) {
            axpy(x, b_row, out_row);
        }
    }
}

/// `y += a x`, over contiguous slices of equal length.
#[inline]
pub fn axpy(a: f32, x: &[f32], y: &mut [f32]) {
    for (yi, &xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// Output columns per tile of a [`Matrix`].
const TILE: usize = 64;

/// A weight matrix `(k, n)` (in, out), repacked at load into column tiles: tile `t` holds columns
/// `t*TILE..` (at most `TILE` of them) for every `k`, contiguously. One tile stays in cache while
/// every input row is multiplied with it, so the weights stream from memory once per product.
#[derive(Debug, Clone)]
pub struct Matrix {
    pub k: usize,
    pub n: usize,
    packed: Vec<f32>,
}

impl Matrix {
    /// From a row-major `(k, n)` matrix (shapes are checked at load; a mismatch is a bug).
    pub fn pack(b: &[f32], k: usize, n: usize) -> Matrix {
        assert!(
            k > 0 && n > 0 && b.len() == k * n,
            "Matrix::pack: {} values for ({k}, {n})",
            b.len()
        );
        let mut packed = Vec::with_capacity(k * n);
        for c0 in (0..n).step_by(TILE) {
            let c1 = (c0 + TILE).min(n);
            for row in b.chunks_exact(n).take(k) {
                packed.extend_from_slice(&row[c0..c1]);
            }
        }
        Matrix { k, n, packed }
    }

    /// `out (m, n) += a (m, k) self`, `m = a.len() / k`. Rows go four at a time within a tile;
    /// every sum runs over `k` in ascending order, so the result does not depend on `m` or on
    /// how rows are grouped.
    pub fn accumulate(&self, a: &[f32], out: &mut [f32]) {
        let (k, n) = (self.k, self.n);
        let m = a.len() / k;
        for c0 in (0..n).step_by(TILE) {
            let c1 = (c0 + TILE).min(n);
            let width = c1 - c0;
            let tile = &self.packed[k * c0..k * c0 + k * width];
            let mut r = 0;
            while r + 4 <= m {
                let rows = &a[r * k..(r + 4) * k];
                let (a0, rest) = rows.split_at(k);
                let (a1, rest) = rest.split_at(k);
                let (a2, a3) = rest.split_at(k);
                let (o0, rest) = out[r * n..(r + 4) * n].split_at_mut(n);
                let (o1, rest) = rest.split_at_mut(n);
                let (o2, o3) = rest.split_at_mut(n);
                let (o0, o1) = (&mut o0[c0..c1], &mut o1[c0..c1]);
                let (o2, o3) = (&mut o2[c0..c1], &mut o3[c0..c1]);
                for (kk, w) in tile.chunks_exact(width).enumerate() {
                    let (x0, x1, x2, x3) = (a0[kk], a1[kk], a2[kk], a3[kk]);
                    let ys = o0
                        .iter_mut()
                        .zip(o1.iter_mut())
                        .zip(o2.iter_mut())
                        .zip(o3.iter_mut());
                    for ((((y0, y1), y2), y3), &wj) in ys.zip(w) {
                        *y0 += x0 * wj;
                        *y1 += x1 * wj;
                        *y2 += x2 * wj;
                        *y3 += x3 * wj;
                    }
                }
                r += 4;
            }
            for r in r..m {
                let o = &mut out[r * n + c0..r * n + c1];
                for (&x, w) in a[r * k..(r + 1) * k].iter().zip(tile.chunks_exact(width)) {
                    axpy(x, w, o);
                }
            }
        }
    }
}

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
            weight: Matrix::pack(&transpose(weight, d_out, d_in), d_in, d_out),
            bias,
        }
    }

    /// `out (rows, d_out) = x (rows, d_in) W^T + b`.
    pub fn forward(&self, x: &[f32], rows: usize, out: &mut [f32]) {
        let out = &mut out[..rows * self.d_out];
        for out_row in out.chunks_exact_mut(self.d_out) {
            out_row.copy_from_slice(&self.bias);
        }
        self.weight.accumulate(&x[..rows * self.d_in], out);
    }

    /// `forward` into a new `(rows, d_out)` vector.
    pub fn apply(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut out = vec![0.0; rows * self.d_out];
        self.forward(x, rows, &mut out);
        out
    }
}

/// `(rows, cols)` -> `(cols, rows)`.
pub fn transpose(a: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    assert_eq!(
        a.len(),
        rows * cols,
        "transpose: {} values for ({rows}, {cols})",
        a.len()
    );
    let mut t = vec![0.0; rows * cols];
    for (r, row) in a.chunks_exact(cols).enumerate().take(rows) {
        for (c, &v) in row.iter().enumerate() {
            t[c * rows + r] = v;
        }
    }
    t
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
        let d = self.weight.len();
        for (x_row, out_row) in x.chunks_exact(d).zip(out.chunks_exact_mut(d)) {
            let mean = x_row.iter().map(|&v| v as f64).sum::<f64>() / d as f64;
            let var = x_row
                .iter()
                .map(|&v| {
                    let c = v as f64 - mean;
                    c * c
                })
                .sum::<f64>()
                / d as f64;
            let inv = 1.0 / (var + self.eps).sqrt();
            let (mean, inv) = (mean as f32, inv as f32);
            for (((o, &v), &w), &b) in out_row
                .iter_mut()
                .zip(x_row)
                .zip(&self.weight)
                .zip(&self.bias)
            {
                *o = (v - mean) * inv * w + b;
            }
        }
    }

    pub fn apply(&self, x: &[f32]) -> Vec<f32> {
        let mut out = vec![0.0; x.len()];
        self.forward(x, &mut out);
        out
    }
}

/// Softmax of one row in place, the maximum subtracted first.
pub fn softmax(row: &mut [f32]) {
    let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0f32;
    for v in row.iter_mut() {
        *v = (*v - max).exp();
        sum += *v;
    }
    let inv = 1.0 / sum;
    for v in row.iter_mut() {
        *v *= inv;
    }
}

/// `sum_i a_i b_i`, in ascending order.
#[inline]
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).fold(0.0, |s, (&x, &y)| s + x * y)
}

/// `y += x` elementwise.
#[inline]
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

    #[test]
    fn packed_matrix_matches_plain_product() {
        // Sizes that leave a partial tile and a partial block of four rows.
        let (m, k, n) = (7, 5, 70);
        let a: Vec<f32> = (0..m * k).map(|i| (i % 13) as f32 - 6.0).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i % 7) as f32 * 0.5 - 1.0).collect();
        let mut plain = vec![0.0; m * n];
        matmul(&a, &b, m, k, n, &mut plain);
        let mut packed = vec![0.0; m * n];
        Matrix::pack(&b, k, n).accumulate(&a, &mut packed);
        assert_eq!(plain, packed);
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
        let mut s = [1000.0, 1000.0, 0.0];
        softmax(&mut s);
        assert!((s[0] - 0.5).abs() < 1e-6 && s[2] < 1e-30);
    }
}
