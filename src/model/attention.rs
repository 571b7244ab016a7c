//! Plain multi-head attention (`Attention` in `python/stpotr/train/model.py`): q, k, v and output
//! projections with bias, softmax over the keys, no mask. Batched: the projections run over the
//! rows of every sample at once, the attention itself sample by sample.

use crate::error::Error;
use crate::kernels::{gemm_packed, pack_strided_into, softmax, with_avx2, PackedRef};
use crate::model::dense::Linear;
use crate::model::Scratch;
use crate::weights::Scope;

#[derive(Debug, Clone)]
pub struct Attention {
    heads: usize,
    q: Linear,
    k: Linear,
    v: Linear,
    o: Linear,
}

impl Attention {
    /// Width `d` split over `heads`; keys and values come from rows of width `d_kv`.
    pub fn load(vs: &mut Scope, d: usize, d_kv: usize, heads: usize) -> Result<Self, Error> {
        Ok(Attention {
            heads,
            q: Linear::load(&mut vs.pp("q"), d, d)?,
            k: Linear::load(&mut vs.pp("k"), d_kv, d)?,
            v: Linear::load(&mut vs.pp("v"), d_kv, d)?,
            o: Linear::load(&mut vs.pp("o"), d, d)?,
        })
    }

    /// `query (b * tq, d)`, `kv (b * tk, d_kv)` -> `out (b * tq, d)`: sample `s`'s queries attend
    /// to sample `s`'s keys only.
    pub fn forward(
        &self,
        query: &[f32],
        tq: usize,
        kv: &[f32],
        tk: usize,
        out: &mut [f32],
        ws: &mut Scratch,
    ) {
        let d = self.q.d_out;
        let b = query.len() / (tq * self.q.d_in);
        let mut q = ws.get(b * tq * d);
        let mut k = ws.get(b * tk * d);
        let mut v = ws.get(b * tk * d);
        self.q.forward(query, b * tq, &mut q);
        self.k.forward(kv, b * tk, &mut k);
        self.v.forward(kv, b * tk, &mut v);
        let mut y = ws.get(b * tq * d);
        let mut scores = ws.get(tq * tk);
        for s in 0..b {
            attend(
                self.heads,
                d,
                &q[s * tq * d..(s + 1) * tq * d],
                &k[s * tk * d..(s + 1) * tk * d],
                &v[s * tk * d..(s + 1) * tk * d],
                &mut y[s * tq * d..(s + 1) * tq * d],
                &mut scores,
                &mut ws.packed,
            );
        }
        self.o.forward(&y, b * tq, out);
        for buf in [q, k, v, y, scores] {
            ws.put(buf);
        }
    }
}

/// One sample: `y (tq, d) = softmax(q k^T / sqrt(dh)) v` per head, `tk = k.len() / d` keys.
/// Both products go through [`gemm_packed`] (each score and each output an ascending fused
/// multiply-add chain from 0), the head's keys and values packed into `packed` first.
#[allow(clippy::too_many_arguments)]
fn attend(
    heads: usize,
    d: usize,
    q: &[f32],
    k: &[f32],
    v: &[f32],
    y: &mut [f32],
    scores: &mut [f32],
    packed: &mut Vec<f32>,
) {
    let (tq, tk) = (q.len() / d, k.len() / d);
    let dh = d / heads;
    let scale = (dh as f64).sqrt() as f32;
    for h in 0..heads {
        let c0 = h * dh;
        // scores (tq, tk) = q_h (tq, dh) k_h^T (dh, tk)
        pack_strided_into(&k[c0..], d, dh, tk, true, packed);
        gemm_packed(PackedRef::new(packed, dh, tk), &q[c0..], d, tq, scores, tk);
        scale_softmax(scores, tk, scale);
        // y_h (tq, dh) = scores (tq, tk) v_h (tk, dh)
        pack_strided_into(&v[c0..], d, tk, dh, false, packed);
        gemm_packed(
            PackedRef::new(packed, tk, dh),
            scores,
            tk,
            tq,
            &mut y[c0..],
            d,
        );
    }
}

with_avx2!(
    /// Each row of `tk` scores divided by `scale`, then softmax.
    fn scale_softmax / scale_softmax_avx2(scores: &mut [f32], tk: usize, scale: f32) => scale_softmax_impl
);

#[inline(always)]
fn scale_softmax_impl(scores: &mut [f32], tk: usize, scale: f32) {
    for s in scores.iter_mut() {
        *s /= scale;
    }
    softmax(scores, tk);
}
