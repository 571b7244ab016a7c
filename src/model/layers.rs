//! Encoder and decoder layers (pre- or post-norm), their feed-forward block and LayerNorm loading.

use crate::kernels::{add_assign, LayerNorm, Linear};
use crate::model::attention::Attention;
use crate::weights::Tensors;
use crate::Error;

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

    pub fn forward(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut h = self.up.apply(x, rows);
        for v in h.iter_mut() {
            *v = v.max(0.0);
        }
        self.down.apply(&h, rows)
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

    /// `x (rows, d)`, updated in place.
    pub fn forward(&self, x: &mut [f32], rows: usize) {
        if self.pre_norm {
            let h = self.norm1.apply(x);
            add_assign(x, &self.self_attn.forward(&h, rows, &h, rows));
            let h = self.norm2.apply(x);
            add_assign(x, &self.ffn.forward(&h, rows));
        } else {
            let a = self.self_attn.forward(x, rows, x, rows);
            add_assign(x, &a);
            let h = self.norm1.apply(x);
            x.copy_from_slice(&h);
            add_assign(x, &self.ffn.forward(&h, rows));
            let h = self.norm2.apply(x);
            x.copy_from_slice(&h);
        }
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

    /// `x (rows, d)` updated in place, attending to `memory (mem_rows, d)`.
    pub fn forward(&self, x: &mut [f32], rows: usize, memory: &[f32], mem_rows: usize) {
        if self.pre_norm {
            let h = self.norm1.apply(x);
            add_assign(x, &self.self_attn.forward(&h, rows, &h, rows));
            let h = self.norm2.apply(x);
            add_assign(x, &self.cross_attn.forward(&h, rows, memory, mem_rows));
            let h = self.norm3.apply(x);
            add_assign(x, &self.ffn.forward(&h, rows));
        } else {
            let a = self.self_attn.forward(x, rows, x, rows);
            add_assign(x, &a);
            let h = self.norm1.apply(x);
            x.copy_from_slice(&h);
            add_assign(x, &self.cross_attn.forward(&h, rows, memory, mem_rows));
            let h = self.norm2.apply(x);
            x.copy_from_slice(&h);
            add_assign(x, &self.ffn.forward(&h, rows));
            let h = self.norm3.apply(x);
            x.copy_from_slice(&h);
        }
    }
}
