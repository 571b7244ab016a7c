//! The STPOTR forward pass for one sample in the normalised model frame (`STPOTR.forward` in
//! `training/model.py`, eval mode, last decoder layer only).

pub mod attention;
pub mod embed;
pub mod layers;

use crate::config::{Norm, SharedAttention};
use crate::frame::N_POSE;
use crate::kernels::{add_assign, LayerNorm, Linear};
use crate::weights::Tensors;
use crate::{Config, Error};
use attention::Attention;
use embed::Embedding;
use layers::{load_layer_norm, DecoderLayer, EncoderLayer, LayerShape};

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
    fn load(t: &mut Tensors, prefix: &str, s: BranchShape, cfg: &Config) -> Result<Branch, Error> {
        let d = s.layer.d;
        let (pre, eps) = (cfg.norm == Norm::Pre, cfg.ln_eps);
        let embed = Embedding::load(
            t,
            &format!("{prefix}.embed"),
            s.nodes,
            s.hidden,
            d,
            cfg.bn_eps,
        )?;
        let encoder = (0..cfg.enc_layers)
            .map(|i| EncoderLayer::load(t, &format!("{prefix}.encoder.{i}"), s.layer))
            .collect::<Result<_, _>>()?;
        let decoder = (0..cfg.dec_layers)
            .map(|i| DecoderLayer::load(t, &format!("{prefix}.decoder.{i}"), s.layer))
            .collect::<Result<_, _>>()?;
        let norm =
            |t: &mut Tensors, name: &str| load_layer_norm(t, &format!("{prefix}.{name}"), d, eps);
        let enc_norm = if pre {
            Some(norm(t, "enc_norm")?)
        } else {
            None
        };
        let dec_norm = if pre {
            Some(norm(t, "dec_norm")?)
        } else {
            None
        };
        let end = if cfg.end_attention {
            let end_norm = norm(t, "end_norm")?;
            let end_attn = Attention::load(t, &format!("{prefix}.end_attn"), d, d, s.layer.heads)?;
            Some((end_norm, end_attn))
        } else {
            None
        };
        let head = Linear::load(t, &format!("{prefix}.head"), d, s.out)?;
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

    /// `x (n_in, nodes * 3)` -> (memory `(n_in, d)`, query: the last frame's embedding `(d,)`).
    fn encode(&self, x: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let e = self.embed.forward(x, self.n_in);
        let query = e[(self.n_in - 1) * self.d..].to_vec();
        let mut h = e;
        add_assign(&mut h, &self.pe_enc);
        for layer in &self.encoder {
            layer.forward(&mut h, self.n_in);
        }
        if let Some(norm) = &self.enc_norm {
            h = norm.apply(&h);
        }
        (h, query)
    }

    /// The last decoder layer's prediction `(n_out, out)`: psi(output) + the last observed frame.
    fn decode(&self, memory: &[f32], query: &[f32], last: &[f32], out: &mut [f32]) {
        let (d, n_in, n_out) = (self.d, self.n_in, self.n_out);
        let mut h = self.pe_dec.clone();
        for row in h.chunks_exact_mut(d) {
            add_assign(row, query);
        }
        for layer in &self.decoder {
            layer.forward(&mut h, n_out, memory, n_in);
        }
        let mut y = match &self.dec_norm {
            Some(norm) => norm.apply(&h),
            None => h,
        };
        if let Some((end_norm, end_attn)) = &self.end {
            // Self-attention over [memory; y], keeping the last n_out rows: only those rows need
            // queries, every row is a key and value.
            let mut z = Vec::with_capacity((n_in + n_out) * d);
            z.extend_from_slice(memory);
            z.extend_from_slice(&y);
            let z = end_norm.apply(&z);
            let a = end_attn.forward(&z[n_in * d..], n_out, &z, n_in + n_out);
            add_assign(&mut y, &a);
        }
        self.head.forward(&y, n_out, out);
        for row in out.chunks_exact_mut(last.len()) {
            add_assign(row, last);
        }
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
            &mut t,
            "pose",
            BranchShape {
                nodes: cfg.n_pose(),
                hidden: cfg.gcn_pose,
                layer: pose_layer,
                out: N_POSE,
            },
            cfg,
        )?;
        let traj = Branch::load(
            &mut t,
            "traj",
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
                    proj: Linear::load(&mut t, "shared_proj", from, to)?,
                    attn: Attention::load(&mut t, "shared_attn", to, to, heads)?,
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

    /// One sample. Inputs: normalised pose `(n_in, 48)` and trajectory `(n_in, 3)`; outputs:
    /// normalised predictions `(n_out, 48)` and `(n_out, 3)`.
    pub fn forward(&self, pose: &[f32], traj: &[f32], pose_out: &mut [f32], traj_out: &mut [f32]) {
        let n_in = self.n_in;
        let (mut pose_mem, pose_q) = self.pose.encode(pose);
        let (mut traj_mem, traj_q) = self.traj.encode(traj);
        if let Some(s) = &self.shared {
            match s.mode {
                SharedAttention::PoseToTraj => {
                    let p = s.proj.apply(&pose_mem, n_in);
                    let a = s.attn.forward(&traj_mem, n_in, &p, n_in);
                    add_assign(&mut traj_mem, &a);
                }
                SharedAttention::TrajToPose => {
                    let p = s.proj.apply(&traj_mem, n_in);
                    let a = s.attn.forward(&pose_mem, n_in, &p, n_in);
                    add_assign(&mut pose_mem, &a);
                }
                SharedAttention::None => {}
            }
        }
        let last_pose = &pose[(n_in - 1) * N_POSE..][..N_POSE];
        let last_traj = &traj[(n_in - 1) * 3..][..3];
        self.pose.decode(&pose_mem, &pose_q, last_pose, pose_out);
        self.traj.decode(&traj_mem, &traj_q, last_traj, traj_out);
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
