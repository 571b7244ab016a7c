//! phi, the input embedding of each branch (`Embedding` in `python/stpotr/train/model.py`): graph
//! convolutions with a learned dense adjacency, BatchNorm (eval: running statistics) and tanh,
//! then the nodes flattened and projected to the model width.

use crate::error::Error;
use crate::kernels::{add_assign, axpy, matmul, scale_shift_tanh, Act, Matrix};
use crate::model::dense::Linear;
use crate::model::Scratch;
use crate::weights::Scope;

/// `n` nodes, `d_in` features in and `d_out` out of a graph convolution.
#[derive(Debug, Clone, Copy)]
pub struct GraphShape {
    pub n: usize,
    pub d_in: usize,
    pub d_out: usize,
}

/// `out = A (H W)`: adjacency `(n, n)`, weight `(d_in, d_out)`, no bias.
#[derive(Debug, Clone)]
pub struct GraphConv {
    n: usize,
    d_out: usize,
    adjacency: Vec<f32>,
    weight: Matrix,
}

impl GraphConv {
    pub fn load(vs: &mut Scope, s: GraphShape) -> Result<Self, Error> {
        let GraphShape { n, d_in, d_out } = s;
        let adjacency = vs.take("adjacency", &[n, n])?;
        let weight = vs.take("weight", &[d_in, d_out])?;
        Ok(GraphConv {
            n,
            d_out,
            adjacency,
            weight: Matrix::pack(&weight, d_in, d_out),
        })
    }

    /// `x (frames * n, d_in)` -> `out (frames * n, d_out)`, each frame's nodes mixed by A.
    pub fn forward(&self, x: &[f32], frames: usize, out: &mut [f32], ws: &mut Scratch) {
        let (n, d) = (self.n, self.d_out);
        let mut hw = ws.get(frames * n * d);
        self.weight
            .gemm(&x[..frames * n * self.weight.k], None, Act::None, &mut hw);
        for (hw_f, out_f) in hw.chunks_exact(n * d).zip(out.chunks_exact_mut(n * d)) {
            matmul(&self.adjacency, hw_f, n, n, d, out_f);
        }
        ws.put(hw);
    }
}

/// GraphConv, BatchNorm over the flattened (node, feature) vector, tanh (dropout: identity).
#[derive(Debug, Clone)]
pub struct GraphBlock {
    gc: GraphConv,
    /// BatchNorm folded at load: `y = x * scale + shift`, per (node, feature).
    scale: Vec<f32>,
    shift: Vec<f32>,
}

impl GraphBlock {
    pub fn load(vs: &mut Scope, s: GraphShape, bn_eps: f64) -> Result<Self, Error> {
        let gc = GraphConv::load(&mut vs.pp("gc"), s)?;
        let (n, d_out) = (s.n, s.d_out);
        let shape = [n * d_out];
        let weight = vs.take("bn.weight", &shape)?;
        let bias = vs.take("bn.bias", &shape)?;
        let mean = vs.take("bn.running_mean", &shape)?;
        let var_name = vs.name("bn.running_var");
        let var = vs.take("bn.running_var", &shape)?;
        if let Some(index) = var.iter().position(|&v| v < 0.0) {
            return Err(Error::TensorValue {
                name: var_name,
                index,
                value: var[index] as f64,
                rule: ">= 0 (a variance)".to_string(),
            });
        }
        let mut scale = Vec::with_capacity(n * d_out);
        let mut shift = Vec::with_capacity(n * d_out);
        for i in 0..n * d_out {
            let s = weight[i] as f64 / (var[i] as f64 + bn_eps).sqrt();
            scale.push(s as f32);
            shift.push((bias[i] as f64 - mean[i] as f64 * s) as f32);
        }
        Ok(GraphBlock { gc, scale, shift })
    }

    /// Output features per node.
    pub fn width(&self) -> usize {
        self.gc.d_out
    }

    /// `x (frames * n, d_in)` -> `y (frames * n, d_out)`.
    pub fn forward(&self, x: &[f32], frames: usize, y: &mut [f32], ws: &mut Scratch) {
        self.gc.forward(x, frames, y, ws);
        scale_shift_tanh(y, &self.scale, &self.shift);
    }
}

/// phi: GC(3 -> H), a residual block of two GC(H -> H), GC(H -> D), flatten, Linear(n D -> D).
///
/// The last graph convolution and the projection are linear with nothing between them, so they
/// are folded at load into one product from the flattened `(n H)` features to `D`:
/// `M[j H + e][o] = sum_i A[i][j] sum_c W[e][c] P[o][i D + c]`. At batch 1 that is 5 x nH x D
/// multiply-adds instead of 5n x H x D + 5n x n x D + 5 x nD x D (`small`: 0.66 M instead of
/// 2.1 M); the result differs from the two-step one by rounding only.
#[derive(Debug, Clone)]
pub struct Embedding {
    n: usize,
    inp: GraphBlock,
    res1: GraphBlock,
    res2: GraphBlock,
    out: Linear,
}

impl Embedding {
    pub fn load(
        vs: &mut Scope,
        n: usize,
        hidden: usize,
        d: usize,
        bn_eps: f64,
    ) -> Result<Self, Error> {
        let block = |vs: &mut Scope, name: &str, d_in: usize| {
            let s = GraphShape {
                n,
                d_in,
                d_out: hidden,
            };
            GraphBlock::load(&mut vs.pp(name), s, bn_eps)
        };
        let inp = block(vs, "inp", 3)?;
        let res1 = block(vs, "res1", hidden)?;
        let res2 = block(vs, "res2", hidden)?;
        let adjacency = vs.take("out.adjacency", &[n, n])?;
        let w = vs.take("out.weight", &[hidden, d])?;
        let p = vs.take("proj.weight", &[d, n * d])?;
        let bias = vs.take("proj.bias", &[d])?;
        let mut fused = vec![0.0f32; n * hidden * d];
        let mut q = vec![0.0f32; hidden * d];
        for i in 0..n {
            // q (H, D) = W (H, D) P_i^T, with P_i^T[c][o] = P[o][i D + c]; P_i^T is a
            // temporary, so not packed into the model's weights memory.
            let p_i =
                crate::arena::outside(|| Matrix::pack_with(d, d, |c, o| p[o * n * d + i * d + c]));
            p_i.gemm(&w, None, Act::None, &mut q);
            for (j, m_j) in fused.chunks_exact_mut(hidden * d).enumerate() {
                axpy(adjacency[i * n + j], &q, m_j);
            }
        }
        Ok(Embedding {
            n,
            inp,
            res1,
            res2,
            out: Linear::from_in_out(&fused, bias, n * hidden, d),
        })
    }

    /// `x (frames, n * 3)` -> `out (frames, D)` (`frames` over every sample of the batch).
    pub fn forward(&self, x: &[f32], frames: usize, out: &mut [f32], ws: &mut Scratch) {
        let hidden = self.res1.width();
        let mut h = ws.get(frames * self.n * hidden);
        let mut r1 = ws.get(frames * self.n * hidden);
        let mut r2 = ws.get(frames * self.n * hidden);
        self.inp.forward(x, frames, &mut h, ws);
        self.res1.forward(&h, frames, &mut r1, ws);
        self.res2.forward(&r1, frames, &mut r2, ws);
        add_assign(&mut h, &r2);
        // h is (frames * n, H) row-major, i.e. (frames, n H): the fused product's input.
        self.out.forward(&h, frames, out);
        for buf in [h, r1, r2] {
            ws.put(buf);
        }
    }
}
