//! The STPOTR forward pass for a batch of samples in the normalised model frame (`STPOTR.forward` in
//! `python/stpotr/train/model.py`, eval mode, last decoder layer only).

pub mod attention;
pub mod dense;
pub mod embed;
pub mod layers;

use crate::config::{Norm, SharedAttention};
use crate::frame::N_POSE;
use crate::kernels::add_assign;
use crate::model::dense::{LayerNorm, Linear};
use crate::weights::{Scope, Tensors};
use crate::{config::Config, error::Error};
use attention::Attention;
use embed::Embedding;
use layers::{DecoderLayer, EncoderLayer, LayerShape};

/// A pool of f32 buffers reused from call to call. A buffer's storage only ever grows, so once a
/// forward pass has run at a given batch size, later ones allocate and clear nothing.
#[derive(Debug, Default)]
pub struct Scratch {
    free: Vec<Vec<f32>>,
    /// Keys or values of one attention head, packed for `kernels::gemm_packed`.
    pub packed: Vec<f32>,
}

/// A buffer from [`Scratch`]: the first `len` values of its storage.
#[derive(Debug)]
pub struct Buf {
    v: Vec<f32>,
    len: usize,
}

impl std::ops::Deref for Buf {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        &self.v[..self.len]
    }
}

impl std::ops::DerefMut for Buf {
    fn deref_mut(&mut self) -> &mut [f32] {
        &mut self.v[..self.len]
    }
}

impl Scratch {
    /// A buffer of `len` values, **not** cleared: whatever an earlier user left (zeros where the
    /// storage grew). Every caller overwrites its whole buffer.
    pub fn get(&mut self, len: usize) -> Buf {
        let mut v = self.free.pop().unwrap_or_default();
        if v.len() < len {
            v.resize(len, 0.0);
        }
        Buf { v, len }
    }

    /// Returns a buffer to the pool.
    pub fn put(&mut self, b: Buf) {
        self.free.push(b.v);
    }
}

/// Fixed sinusoids, computed in f64 and rounded to f32 like `positional_encoding`:
/// angle = alpha p / beta^(2 floor(i/2) / dim); sin on even channels, cos on odd.
pub fn positional_encoding(length: usize, dim: usize, alpha: f64, beta: f64) -> Vec<f32> {
    let mut pe = Vec::with_capacity(length * dim);
    for p in 0..length {
        for i in 0..dim {
            let angle = alpha * p as f64 / beta.powf(2.0 * (i / 2) as f64 / dim as f64);
            pe.push(if i % 2 == 0 { angle.sin() } else { angle.cos() } as f32);
        }
    }
    pe
}

/// One transformer (pose or trajectory): embedding, encoder, decoder, End Attention, psi head.
#[derive(Debug, Clone)]
struct Branch {
    d: usize,
    n_in: usize,
    n_out: usize,
    embed: Embedding,
    encoder: Vec<EncoderLayer>,
    decoder: Vec<DecoderLayer>,
    enc_norm: Option<LayerNorm>,
    dec_norm: Option<LayerNorm>,
    end: Option<(LayerNorm, Attention)>,
    head: Linear,
    pe_enc: Vec<f32>,
    pe_dec: Vec<f32>,
}

/// What one branch is built from.
struct BranchShape {
    nodes: usize,
    hidden: usize,
    layer: LayerShape,
    out: usize,
}

impl Branch {
    fn load(vs: &mut Scope, s: BranchShape, cfg: &Config) -> Result<Branch, Error> {
        let d = s.layer.d;
        let (pre, eps) = (cfg.norm == Norm::Pre, cfg.ln_eps);
        let embed = Embedding::load(&mut vs.pp("embed"), s.nodes, s.hidden, d, cfg.bn_eps)?;
        let encoder = (0..cfg.enc_layers)
            .map(|i| EncoderLayer::load(&mut vs.pp(format!("encoder.{i}")), s.layer))
            .collect::<Result<_, _>>()?;
        let decoder = (0..cfg.dec_layers)
            .map(|i| DecoderLayer::load(&mut vs.pp(format!("decoder.{i}")), s.layer))
            .collect::<Result<_, _>>()?;
        let norm = |vs: &mut Scope, name: &str| LayerNorm::load(&mut vs.pp(name), d, eps);
        let enc_norm = if pre {
            Some(norm(vs, "enc_norm")?)
        } else {
            None
        };
        let dec_norm = if pre {
            Some(norm(vs, "dec_norm")?)
        } else {
            None
        };
        let end = if cfg.end_attention {
            let end_norm = norm(vs, "end_norm")?;
            let end_attn = Attention::load(&mut vs.pp("end_attn"), d, d, s.layer.heads)?;
            Some((end_norm, end_attn))
        } else {
            None
        };
        let head = Linear::load(&mut vs.pp("head"), d, s.out)?;
        Ok(Branch {
            d,
            n_in: cfg.n_in,
            n_out: cfg.n_out,
            embed,
            encoder,
            decoder,
            enc_norm,
            dec_norm,
            end,
            head,
            pe_enc: positional_encoding(cfg.n_in, d, cfg.pe_alpha, cfg.pe_beta),
            pe_dec: positional_encoding(cfg.n_out, d, cfg.pe_alpha, cfg.pe_beta),
        })
    }

    /// `x (b * n_in, nodes * 3)` -> (memory `(b * n_in, d)`, query: each sample's last frame's
    /// embedding `(b, d)`), both from `ws` (to be put back).
    fn encode(&self, x: &[f32], b: usize, ws: &mut Scratch) -> (Buf, Buf) {
        let (d, n_in) = (self.d, self.n_in);
        let mut h = ws.get(b * n_in * d);
        self.embed.forward(x, b * n_in, &mut h, ws);
        let mut query = ws.get(b * d);
        for (q, e) in query.chunks_exact_mut(d).zip(h.chunks_exact(n_in * d)) {
            q.copy_from_slice(&e[(n_in - 1) * d..]);
        }
        for sample in h.chunks_exact_mut(n_in * d) {
            add_assign(sample, &self.pe_enc);
        }
        for layer in &self.encoder {
            layer.forward(&mut h, n_in, ws);
        }
        if let Some(norm) = &self.enc_norm {
            let mut n = ws.get(h.len());
            norm.forward(&h, &mut n);
            ws.put(std::mem::replace(&mut h, n));
        }
        (h, query)
    }

    /// The last decoder layer's prediction `out (b * n_out, width)`: psi(output) + each
    /// sample's last observed frame (`last(s)`, `width` values).
    fn decode<'a>(
        &self,
        memory: &[f32],
        query: &[f32],
        last: impl Fn(usize) -> &'a [f32],
        out: &mut [f32],
        ws: &mut Scratch,
    ) {
        let (d, n_in, n_out) = (self.d, self.n_in, self.n_out);
        let b = query.len() / d;
        let mut h = ws.get(b * n_out * d);
        for (sample, q) in h.chunks_exact_mut(n_out * d).zip(query.chunks_exact(d)) {
            for (row, pe) in sample.chunks_exact_mut(d).zip(self.pe_dec.chunks_exact(d)) {
                row.copy_from_slice(pe);
                add_assign(row, q);
            }
        }
        for layer in &self.decoder {
            layer.forward(&mut h, n_out, memory, n_in, ws);
        }
        let mut y = match &self.dec_norm {
            Some(norm) => {
                let mut y = ws.get(h.len());
                norm.forward(&h, &mut y);
                ws.put(h);
                y
            }
            None => h,
        };
        if let Some((end_norm, end_attn)) = &self.end {
            // Self-attention over [memory; y] per sample, keeping the last n_out rows: only those
            // rows need queries, every row is a key and value. LayerNorm is row-wise, so the
            // query rows are copied out of the normalised [memory; y].
            let rows = n_in + n_out;
            let mut z = ws.get(b * rows * d);
            for (s, zs) in z.chunks_exact_mut(rows * d).enumerate() {
                zs[..n_in * d].copy_from_slice(&memory[s * n_in * d..(s + 1) * n_in * d]);
                zs[n_in * d..].copy_from_slice(&y[s * n_out * d..(s + 1) * n_out * d]);
            }
            let mut zn = ws.get(z.len());
            end_norm.forward(&z, &mut zn);
            let mut qn = ws.get(y.len());
            for (q, zs) in qn
                .chunks_exact_mut(n_out * d)
                .zip(zn.chunks_exact(rows * d))
            {
                q.copy_from_slice(&zs[n_in * d..]);
            }
            let mut a = ws.get(y.len());
            end_attn.forward(&qn, n_out, &zn, rows, &mut a, ws);
            add_assign(&mut y, &a);
            for buf in [z, zn, qn, a] {
                ws.put(buf);
            }
        }
        self.head.forward(&y, b * n_out, out);
        let width = self.head.d_out;
        for (s, sample) in out.chunks_exact_mut(n_out * width).enumerate().take(b) {
            let last = last(s);
            for row in sample.chunks_exact_mut(width) {
                add_assign(row, last);
            }
        }
        ws.put(y);
    }
}

/// Shared Attention between the two encoder memories.
#[derive(Debug, Clone)]
struct Shared {
    mode: SharedAttention,
    proj: Linear,
    attn: Attention,
}

/// The two branches and their Shared Attention: immutable after load.
#[derive(Debug, Clone)]
pub struct Network {
    n_in: usize,
    n_out: usize,
    pose: Branch,
    traj: Branch,
    shared: Option<Shared>,
}

impl Network {
    /// Builds the network from the tensors the config calls for; any other tensor is an error.
    pub fn load(mut t: Tensors, cfg: &Config) -> Result<Network, Error> {
        let (pre, eps) = (cfg.norm == Norm::Pre, cfg.ln_eps);
        let pose_layer = LayerShape {
            d: cfg.d_pose,
            ffn: cfg.ffn_pose,
            heads: cfg.heads_pose,
            pre_norm: pre,
            eps,
        };
        let traj_layer = LayerShape {
            d: cfg.d_traj,
            ffn: cfg.ffn_traj,
            heads: cfg.heads_traj,
            pre_norm: pre,
            eps,
        };
        let pose = Branch::load(
            &mut t.root().pp("pose"),
            BranchShape {
                nodes: cfg.n_pose(),
                hidden: cfg.gcn_pose,
                layer: pose_layer,
                out: N_POSE,
            },
            cfg,
        )?;
        let traj = Branch::load(
            &mut t.root().pp("traj"),
            BranchShape {
                nodes: 1,
                hidden: cfg.gcn_traj,
                layer: traj_layer,
                out: 3,
            },
            cfg,
        )?;
        let shared = match cfg.shared_attention {
            SharedAttention::None => None,
            mode => {
                // The attending branch (width `to`, heads) reads the other's projected memory.
                let (from, to, heads) = match mode {
                    SharedAttention::PoseToTraj => (cfg.d_pose, cfg.d_traj, cfg.heads_traj),
                    _ => (cfg.d_traj, cfg.d_pose, cfg.heads_pose),
                };
                Some(Shared {
                    mode,
                    proj: Linear::load(&mut t.root().pp("shared_proj"), from, to)?,
                    attn: Attention::load(&mut t.root().pp("shared_attn"), to, to, heads)?,
                })
            }
        };
        t.finish()?;
        Ok(Network {
            n_in: cfg.n_in,
            n_out: cfg.n_out,
            pose,
            traj,
            shared,
        })
    }

    /// `b` samples. Inputs: normalised pose `(b, n_in, 48)` and trajectory `(b, n_in, 3)`;
    /// outputs: normalised predictions `(b, n_out, 48)` and `(b, n_out, 3)`. Every sample's
    /// result is the same, to the bit, whatever `b` is and wherever the sample sits in the batch.
    pub fn forward(
        &self,
        pose: &[f32],
        traj: &[f32],
        pose_out: &mut [f32],
        traj_out: &mut [f32],
        ws: &mut Scratch,
    ) {
        let n_in = self.n_in;
        let b = traj.len() / (n_in * 3);
        let (mut pose_mem, pose_q) = self.pose.encode(pose, b, ws);
        let (mut traj_mem, traj_q) = self.traj.encode(traj, b, ws);
        if let Some(s) = &self.shared {
            let (src, dst) = match s.mode {
                SharedAttention::PoseToTraj => (&pose_mem, &mut traj_mem),
                SharedAttention::TrajToPose => (&traj_mem, &mut pose_mem),
                SharedAttention::None => unreachable!("no Shared block without Shared Attention"),
            };
            let mut p = ws.get(b * n_in * s.proj.d_out);
            s.proj.forward(src, b * n_in, &mut p);
            let mut a = ws.get(dst.len());
            s.attn.forward(dst, n_in, &p, n_in, &mut a, ws);
            add_assign(dst, &a);
            ws.put(p);
            ws.put(a);
        }
        let last_pose = |s: usize| &pose[(s * n_in + n_in - 1) * N_POSE..][..N_POSE];
        let last_traj = |s: usize| &traj[(s * n_in + n_in - 1) * 3..][..3];
        self.pose
            .decode(&pose_mem, &pose_q, last_pose, pose_out, ws);
        self.traj
            .decode(&traj_mem, &traj_q, last_traj, traj_out, ws);
        for buf in [pose_mem, pose_q, traj_mem, traj_q] {
            ws.put(buf);
        }
    }

    pub fn n_out(&self) -> usize {
        self.n_out
    }
}

#[cfg(test)]
mod tests {
    use super::positional_encoding;

    #[test]
    fn positional_encoding_values() {
        let pe = positional_encoding(3, 4, 10.0, 500.0);
        // p = 0: sin 0, cos 0 alternating.
        assert_eq!(&pe[..4], &[0.0, 1.0, 0.0, 1.0]);
        // p = 1, i = 2: angle = 10 / 500^(2/4).
        let a = 10.0f64 / 500f64.sqrt();
        assert_eq!(pe[4 + 2], a.sin() as f32);
        assert_eq!(pe[8 + 1], 20.0f64.cos() as f32);
    }
}
