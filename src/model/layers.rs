//! The encoder and decoder layers (pre- or post-norm) and their feed-forward block.

use crate::error::Error;
use crate::kernels::{add_assign, Act};
use crate::model::attention::Attention;
use crate::model::dense::{LayerNorm, Linear};
use crate::model::Scratch;
use crate::weights::Scope;

/// `down(relu(up(x)))` (dropout: identity).
#[derive(Debug, Clone)]
pub struct FeedForward {
    up: Linear,
    down: Linear,
}

impl FeedForward {
    pub fn load(vs: &mut Scope, d: usize, ffn: usize) -> Result<Self, Error> {
        Ok(FeedForward {
            up: Linear::load(&mut vs.pp("up"), d, ffn)?,
            down: Linear::load(&mut vs.pp("down"), ffn, d)?,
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
    pub fn load(vs: &mut Scope, s: LayerShape) -> Result<Self, Error> {
        Ok(EncoderLayer {
            pre_norm: s.pre_norm,
            self_attn: Attention::load(&mut vs.pp("self_attn"), s.d, s.d, s.heads)?,
            ffn: FeedForward::load(&mut vs.pp("ffn"), s.d, s.ffn)?,
            norm1: LayerNorm::load(&mut vs.pp("norm1"), s.d, s.eps)?,
            norm2: LayerNorm::load(&mut vs.pp("norm2"), s.d, s.eps)?,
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
    pub fn load(vs: &mut Scope, s: LayerShape) -> Result<Self, Error> {
        Ok(DecoderLayer {
            pre_norm: s.pre_norm,
            self_attn: Attention::load(&mut vs.pp("self_attn"), s.d, s.d, s.heads)?,
            cross_attn: Attention::load(&mut vs.pp("cross_attn"), s.d, s.d, s.heads)?,
            ffn: FeedForward::load(&mut vs.pp("ffn"), s.d, s.ffn)?,
            norm1: LayerNorm::load(&mut vs.pp("norm1"), s.d, s.eps)?,
            norm2: LayerNorm::load(&mut vs.pp("norm2"), s.d, s.eps)?,
            norm3: LayerNorm::load(&mut vs.pp("norm3"), s.d, s.eps)?,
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
