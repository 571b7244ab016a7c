//! The dense layer and LayerNorm beside their loaders; encoder and decoder layers (pre- or
//! post-norm) and their feed-forward block.

use crate::kernels::{add_assign, layer_norm, Act, Matrix};
use crate::model::attention::Attention;
use crate::model::Scratch;
use crate::weights::Tensors;
use crate::Error;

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
    /// PyTorch's `{prefix}.weight (d_out, d_in)` and `{prefix}.bias (d_out,)`.
    pub fn load(t: &mut Tensors, prefix: &str, d_in: usize, d_out: usize) -> Result<Linear, Error> {
        let weight = t.take(&format!("{prefix}.weight"), &[d_out, d_in])?;
        let bias = t.take(&format!("{prefix}.bias"), &[d_out])?;
        Ok(Linear::from_torch(&weight, bias, d_in, d_out))
    }
}

pub fn load_layer_norm(
    t: &mut Tensors,
    prefix: &str,
    d: usize,
    eps: f64,
) -> Result<LayerNorm, Error> {
    Ok(LayerNorm {
        weight: t.take(&format!("{prefix}.weight"), &[d])?,
        bias: t.take(&format!("{prefix}.bias"), &[d])?,
        eps,
    })
}

/// `down(relu(up(x)))` (dropout: identity).
#[derive(Debug, Clone)]
pub struct FeedForward {
    up: Linear,
    down: Linear,
}

impl FeedForward {
    pub fn load(t: &mut Tensors, prefix: &str, d: usize, ffn: usize) -> Result<Self, Error> {
        Ok(FeedForward {
            up: Linear::load(t, &format!("{prefix}.up"), d, ffn)?,
            down: Linear::load(t, &format!("{prefix}.down"), ffn, d)?,
        })
    }

    /// `x (rows, d)` -> `out (rows, d)`, ReLU fused into the first product.
    pub fn forward(&self, x: &[f32], out: &mut [f32], ws: &mut Scratch) {
        let rows = x.len() / self.up.d_in;
        let mut h = ws.get(rows * self.up.d_out);
        self.up.forward_act(x, Act::Relu, &mut h);
        self.down.forward(&h, rows, out);
        ws.put(h);
    }
}

/// The shapes shared by every layer of one branch.
#[derive(Debug, Clone, Copy)]
pub struct LayerShape {
    pub d: usize,
    pub ffn: usize,
    pub heads: usize,
    pub pre_norm: bool,
    pub eps: f64,
}

#[derive(Debug, Clone)]
pub struct EncoderLayer {
    pre_norm: bool,
    self_attn: Attention,
    ffn: FeedForward,
    norm1: LayerNorm,
    norm2: LayerNorm,
}

impl EncoderLayer {
    pub fn load(t: &mut Tensors, prefix: &str, s: LayerShape) -> Result<Self, Error> {
        Ok(EncoderLayer {
            pre_norm: s.pre_norm,
            self_attn: Attention::load(t, &format!("{prefix}.self_attn"), s.d, s.d, s.heads)?,
            ffn: FeedForward::load(t, &format!("{prefix}.ffn"), s.d, s.ffn)?,
            norm1: load_layer_norm(t, &format!("{prefix}.norm1"), s.d, s.eps)?,
            norm2: load_layer_norm(t, &format!("{prefix}.norm2"), s.d, s.eps)?,
        })
    }

    /// `x (b * rows, d)`, updated in place (`rows` per sample).
    pub fn forward(&self, x: &mut [f32], rows: usize, ws: &mut Scratch) {
        residual(self.pre_norm, &self.norm1, x, ws, |h, a, ws| {
            self.self_attn.forward(h, rows, h, rows, a, ws)
        });
        residual(self.pre_norm, &self.norm2, x, ws, |h, a, ws| {
            self.ffn.forward(h, a, ws)
        });
    }
}

#[derive(Debug, Clone)]
pub struct DecoderLayer {
    pre_norm: bool,
    self_attn: Attention,
    cross_attn: Attention,
    ffn: FeedForward,
    norm1: LayerNorm,
    norm2: LayerNorm,
    norm3: LayerNorm,
}

impl DecoderLayer {
    pub fn load(t: &mut Tensors, prefix: &str, s: LayerShape) -> Result<Self, Error> {
        Ok(DecoderLayer {
            pre_norm: s.pre_norm,
            self_attn: Attention::load(t, &format!("{prefix}.self_attn"), s.d, s.d, s.heads)?,
            cross_attn: Attention::load(t, &format!("{prefix}.cross_attn"), s.d, s.d, s.heads)?,
            ffn: FeedForward::load(t, &format!("{prefix}.ffn"), s.d, s.ffn)?,
            norm1: load_layer_norm(t, &format!("{prefix}.norm1"), s.d, s.eps)?,
            norm2: load_layer_norm(t, &format!("{prefix}.norm2"), s.d, s.eps)?,
            norm3: load_layer_norm(t, &format!("{prefix}.norm3"), s.d, s.eps)?,
        })
    }

    /// `x (b * rows, d)` updated in place, each sample attending to its `mem_rows` rows of
    /// `memory (b * mem_rows, d)`.
    pub fn forward(
        &self,
        x: &mut [f32],
        rows: usize,
        memory: &[f32],
        mem_rows: usize,
        ws: &mut Scratch,
    ) {
        residual(self.pre_norm, &self.norm1, x, ws, |h, a, ws| {
            self.self_attn.forward(h, rows, h, rows, a, ws)
        });
        residual(self.pre_norm, &self.norm2, x, ws, |h, a, ws| {
            self.cross_attn.forward(h, rows, memory, mem_rows, a, ws)
        });
        residual(self.pre_norm, &self.norm3, x, ws, |h, a, ws| {
            self.ffn.forward(h, a, ws)
        });
    }
}

/// One residual sub-layer on `x` in place: `x + f(norm(x))` (pre-norm) or `norm(x + f(x))`
/// (post-norm, PyTorch's default), `f(input, output, scratch)` writing all of `output`.
fn residual(
    pre_norm: bool,
    norm: &LayerNorm,
    x: &mut [f32],
    ws: &mut Scratch,
    f: impl FnOnce(&[f32], &mut [f32], &mut Scratch),
) {
    let mut h = ws.get(x.len());
    let mut a = ws.get(x.len());
    if pre_norm {
        norm.forward(x, &mut h);
        f(&h, &mut a, ws);
        add_assign(x, &a);
    } else {
        f(x, &mut a, ws);
        add_assign(x, &a);
        norm.forward(x, &mut h);
        x.copy_from_slice(&h);
    }
    ws.put(h);
    ws.put(a);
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
    #[test]
    fn layer_norm_normalises_each_row() {
        let ln = LayerNorm {
            weight: vec![1.0; 4],
            bias: vec![0.0; 4],
            eps: 0.0,
        };
        let y = ln.apply(&[1.0, 2.0, 3.0, 4.0]);
        let mean: f32 = y.iter().sum::<f32>() / 4.0;
        let var: f32 = y.iter().map(|v| v * v).sum::<f32>() / 4.0;
        assert!(mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-5);
    }
}
