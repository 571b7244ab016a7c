//! The dense layer and LayerNorm beside their loaders: what the embedding, the attention and the
//! encoder and decoder layers are made of.

use crate::error::Error;
use crate::kernels::{layer_norm, Act, Matrix};
use crate::weights::Scope;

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
        layer_norm(&self.weight, &self.bias, self.eps, x, out)
    }

    pub fn apply(&self, x: &[f32]) -> Vec<f32> {
        let mut out = vec![0.0; x.len()];
        self.forward(x, &mut out);
        out
    }
}

impl Linear {
    /// PyTorch's `weight (d_out, d_in)` and `bias (d_out,)` under the scope.
    pub fn load(vs: &mut Scope, d_in: usize, d_out: usize) -> Result<Linear, Error> {
        let weight = vs.take("weight", &[d_out, d_in])?;
        let bias = vs.take("bias", &[d_out])?;
        Ok(Linear::from_torch(&weight, bias, d_in, d_out))
    }
}

impl LayerNorm {
    /// PyTorch's `weight (d,)` and `bias (d,)` under the scope.
    pub fn load(vs: &mut Scope, d: usize, eps: f64) -> Result<LayerNorm, Error> {
        Ok(LayerNorm {
            weight: vs.take("weight", &[d])?,
            bias: vs.take("bias", &[d])?,
            eps,
        })
    }
}
