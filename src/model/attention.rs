//! Plain multi-head attention (`Attention` in `training/model.py`): q, k, v and output
//! projections with bias, softmax over the keys, no mask.

use crate::kernels::{axpy, dot, softmax, Linear};
use crate::weights::Tensors;
use crate::Error;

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
    pub fn load(
        t: &mut Tensors,
        prefix: &str,
        d: usize,
        d_kv: usize,
        heads: usize,
    ) -> Result<Self, Error> {
        Ok(Attention {
            heads,
            q: Linear::load(t, &format!("{prefix}.q"), d, d)?,
            k: Linear::load(t, &format!("{prefix}.k"), d_kv, d)?,
            v: Linear::load(t, &format!("{prefix}.v"), d_kv, d)?,
            o: Linear::load(t, &format!("{prefix}.o"), d, d)?,
        })
    }

    /// `query (tq, d)`, `kv (tk, d_kv)` -> `(tq, d)`.
    pub fn forward(&self, query: &[f32], tq: usize, kv: &[f32], tk: usize) -> Vec<f32> {
        let d = self.q.d_out;
        let dh = d / self.heads;
        let scale = (dh as f64).sqrt() as f32;
        let q = self.q.apply(query, tq);
        let k = self.k.apply(kv, tk);
        let v = self.v.apply(kv, tk);
        let mut y = vec![0.0f32; tq * d];
        let mut w = vec![0.0f32; tk];
        for h in 0..self.heads {
            let cols = h * dh..(h + 1) * dh;
            for i in 0..tq {
                let qi = &q[i * d..][cols.clone()];
                for (j, wj) in w.iter_mut().enumerate() {
                    *wj = dot(qi, &k[j * d..][cols.clone()]) / scale;
                }
                softmax(&mut w);
                let yi = &mut y[i * d..][cols.clone()];
                for (j, &wj) in w.iter().enumerate() {
                    axpy(wj, &v[j * d..][cols.clone()], yi);
                }
            }
        }
        self.o.apply(&y, tq)
    }
}
