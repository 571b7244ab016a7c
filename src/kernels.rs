//! The numeric kernels of the forward pass, on f32 row-major slices.
//!
//! Products are written as "row times matrix" with the matrix stored `(in, out)`: the inner loop
//! is an axpy over a contiguous output row, which the compiler vectorises without reassociating
//! any sum. Every output value is accumulated in one fixed order (over `k`, ascending), whatever
//! the number of rows, so results are bit-identical across batch sizes and threads.

/// `out (m, n) = a (m, k) b (k, n)`.
pub fn matmul(a: &[f32], b: &[f32], m: usize, k: usize, n: usize, out: &mut [f32]) {
    debug_assert!(a.len() >= m * k && b.len() >= k * n && out.len() >= m * n);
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

/// A dense layer `y = x W^T + b` (PyTorch's nn.Linear), with W repacked to `(in, out)`.
#[derive(Debug, Clone)]
pub struct Linear {
    pub d_in: usize,
    pub d_out: usize,
    /// `(d_in, d_out)`, row-major: the transpose of PyTorch's `(out, in)` weight.
    pub weight_t: Vec<f32>,
    pub bias: Vec<f32>,
}

impl Linear {
    /// From PyTorch's `(out, in)` weight and `(out,)` bias.
    pub fn from_torch(weight: &[f32], bias: Vec<f32>, d_in: usize, d_out: usize) -> Linear {
        Linear {
            d_in,
            d_out,
            weight_t: transpose(weight, d_out, d_in),
            bias,
        }
    }

    /// `out (rows, d_out) = x (rows, d_in) W^T + b`.
    pub fn forward(&self, x: &[f32], rows: usize, out: &mut [f32]) {
        let (k, n) = (self.d_in, self.d_out);
        for (x_row, out_row) in x.chunks_exact(k).zip(out.chunks_exact_mut(n)).take(rows) {
            out_row.copy_from_slice(&self.bias);
            for (&xi, w_row) in x_row.iter().zip(self.weight_t.chunks_exact(n)) {
                axpy(xi, w_row, out_row);
            }
        }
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
            for (((o, &v), &w), &b) in out_row.iter_mut().zip(x_row).zip(&self.weight).zip(&self.bias) {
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
