//! stpotr: human trajectory and pose prediction (STPOTR) for robots that walk ahead of people.
//!
//! The pure-Rust inference core: load a weights file exported by `python/stpotr/train/export.py`, then
//! predict 20 future frames of a 17-joint skeleton from the last observed ones (10 for the
//! bundled model), in the world frame.
//! `python/stpotr/train/model.py`, `python/stpotr/train/frame.py` and `training/reference.py` are the specification.

/// `impl Default` for types whose default is their `const DEFAULT` (a `const`, so the Python
/// bindings name the same values in their signatures).
macro_rules! default_is_const {
    ($ty:ty) => {
        impl Default for $ty {
            fn default() -> Self {
                Self::DEFAULT
            }
        }
    };
}

mod arena;
pub mod config;
pub mod error;
pub mod follow;
pub mod frame;
pub mod kernels;
pub mod load;
pub mod model;
mod pool;
pub mod skeleton;
pub mod spread;
pub mod tracker;
pub mod weights;

#[cfg(feature = "python")]
mod python;

use std::collections::BTreeMap;

pub use config::{Config, Norm, SharedAttention};
pub use error::{Error, InputError};
pub use frame::Stats;
pub use kernels::Precision;
pub use skeleton::{MAX_COORDINATE, MAX_HIP_SPEED};

use config::Gains;
use frame::{N_JOINTS, N_POSE};
use model::Network;

/// A loaded, checked model: `Send + Sync` and immutable, so one instance serves every thread.
#[derive(Debug, Clone)]
pub struct Model {
    config: Config,
    metadata: BTreeMap<String, String>,
    stats: Stats,
    net: Network,
    /// Whether a prediction with fewer samples than threads splits its weight products over the
    /// spare threads: only for models whose weights stream from memory (see [`SPLIT_BYTES`]).
    split_products: bool,
    /// The weight of each term of the prediction per output frame ([`frame::recipe_gains`]).
    gains: Gains,
    /// How the weight matrices are stored.
    precision: Precision,
    /// How sure each prediction is, where the file carries a `spread` entry.
    spread: Option<spread::Spread>,
}

impl Model {
    /// Observed frames of the shipped configs (the loaded config's `n_in` is what counts).
    pub const N_IN: usize = skeleton::N_IN;
    /// Predicted frames of the shipped configs (the loaded config's `n_out` is what counts).
    pub const N_OUT: usize = skeleton::N_OUT;
    pub const N_JOINTS: usize = N_JOINTS;

    pub fn config(&self) -> &Config {
        &self.config
    }

    /// How the weight matrices are stored ([`Model::load_with`]).
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// The file's raw metadata strings (`format`, `format_version`, `config`, `stats`, `training`).
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// Turns the product split of [`Model::predict_into`] on or off whatever the model's size
    /// (for tests: results must not change).
    #[doc(hidden)]
    pub fn set_split_products(&mut self, on: bool) {
        self.split_products = on;
    }

    /// Observed frames per sample: the frames a prediction reads ([`Config::history`]; the
    /// network sees the last `config().n_in` of them).
    pub fn history_frames(&self) -> usize {
        self.config.history()
    }

    /// How sure the predictions are, where the file carries a spread model.
    pub fn spread(&self) -> Option<&spread::Spread> {
        self.spread.as_ref()
    }

    /// The spread of each predicted frame of `batch` histories (as [`Model::predict`] takes
    /// them), `batch * n_out` frames; an error where the file carries no spread.
    pub fn predict_spread_into(
        &self,
        history: &[f64],
        batch: usize,
        out: &mut [spread::FrameSpread],
    ) -> Result<(), Error> {
        let Some(spread) = &self.spread else {
            return Err(Error::Spread("this weights file carries no spread".into()));
        };
        self.check_history(history, batch, 1)?;
        let (frames, n_out) = (self.history_frames(), self.n_out());
        if out.len() != batch * n_out {
            return Err(Error::Spread(format!(
                "the output holds {} frames, expected {}",
                out.len(),
                batch * n_out
            )));
        }
        for (h, o) in history
            .chunks_exact(frames * N_JOINTS * 3)
            .zip(out.chunks_exact_mut(n_out))
        {
            spread.predict_into(h, frames, o);
        }
        Ok(())
    }

    /// Predicted frames per sample.
    pub fn n_out(&self) -> usize {
        self.config.n_out
    }

    /// `history`: `batch * n_in * 17 * 3` world-frame joints (row-major, z up, metres, each within
    /// +-[`MAX_COORDINATE`]); returns `batch * n_out * 17 * 3` predicted world-frame joints, all
    /// finite, each hip within reach of the last observed one at [`MAX_HIP_SPEED`] (else
    /// [`InputError::NonFinitePrediction`] or [`InputError::ImplausiblePrediction`] names the
    /// sample). With `threads > 1` the work runs on a persistent pool of that many threads
    /// (samples split over them, or with fewer samples than threads the large weight products'
    /// columns); each sample's result is the same, to the bit, whatever `batch` and `threads` are.
    pub fn predict(
        &self,
        history: &[f64],
        batch: usize,
        threads: usize,
    ) -> Result<Vec<f64>, Error> {
        // The history's length bounds the allocation: check it first.
        self.check_history(history, batch, threads)?;
        let mut out = vec![0.0; batch * self.sample_out()];
        self.predict_into(history, batch, threads, &mut out)?;
        Ok(out)
    }

    /// [`Model::predict`] into a caller-provided buffer of `batch * n_out * 17 * 3` values.
    pub fn predict_into(
        &self,
        history: &[f64],
        batch: usize,
        threads: usize,
        out: &mut [f64],
    ) -> Result<(), Error> {
        self.check_inputs(history, batch, threads, out)?;
        let (sample_in, sample_out) = (self.sample_in(), self.sample_out());
        let serial = |history: &[f64], out: &mut [f64]| {
            WORKSPACE.with(|ws| match ws.try_borrow_mut() {
                Ok(mut ws) => self.predict_chunks(history, out, &mut ws),
                // A pool worker waiting inside one prediction may run another's part: that
                // one gets a fresh workspace (same results).
                Err(_) => self.predict_chunks(history, out, &mut Workspace::default()),
            })
        };
        let per_sample = if self.split_products {
            pool::MAX_SPLIT
        } else {
            1
        };
        let threads = threads
            .min(batch.saturating_mul(per_sample))
            .min(pool::MAX_THREADS);
        let pool = if threads > 1 {
            pool::get(threads)
        } else {
            None
        };
        let Some(pool) = pool else {
            serial(history, out);
            return self.check_output(history, out);
        };
        let pool = &*pool;
        // Samples in `chunks` equal parts, one per worker (this thread waits); with fewer
        // samples than threads, the large products of each part split over the threads left
        // (batch 1: all of them).
        let chunks = threads.min(batch);
        let per_chunk = batch.div_ceil(chunks);
        let split = (threads / chunks).min(pool::cpus());
        let serial = &serial;
        pool.install(|| {
            rayon::scope(|scope| {
                let mut parts = history
                    .chunks(per_chunk * sample_in)
                    .zip(out.chunks_mut(per_chunk * sample_out));
                let first = parts.next();
                for (hs, os) in parts {
                    scope.spawn(move |_| pool::with_crew(split, || serial(hs, os)));
                }
                if let Some((hs, os)) = first {
                    pool::with_crew(split, || serial(hs, os));
                }
            })
        });
        self.check_output(history, out)
    }

    fn sample_in(&self) -> usize {
        self.history_frames() * N_JOINTS * 3
    }

    fn sample_out(&self) -> usize {
        self.config.n_out * N_JOINTS * 3
    }

    fn check_inputs(
        &self,
        history: &[f64],
        batch: usize,
        threads: usize,
        out: &[f64],
    ) -> Result<(), Error> {
        self.check_history(history, batch, threads)?;
        check_length("output buffer", out.len(), batch, self.config.n_out)
    }

    fn check_history(&self, history: &[f64], batch: usize, threads: usize) -> Result<(), Error> {
        if batch == 0 {
            return Err(InputError::EmptyBatch.into());
        }
        if threads == 0 {
            return Err(InputError::ZeroThreads.into());
        }
        check_length("history", history.len(), batch, self.history_frames())?;
        // One pass for both checks (a NaN fails the range test too).
        let in_range = |v: &f64| v.abs() <= MAX_COORDINATE; // false for NaN too
        if let Some(i) = history.iter().position(|v| !in_range(v)) {
            let joint = i / 3;
            let (batch, frame, joint) = (
                joint / (self.history_frames() * N_JOINTS),
                joint / N_JOINTS % self.history_frames(),
                joint % N_JOINTS,
            );
            return Err(if history[i].is_finite() {
                InputError::HistoryRange {
                    batch,
                    frame,
                    joint,
                    value: history[i],
                    limit: MAX_COORDINATE,
                }
            } else {
                InputError::NonFiniteHistory {
                    batch,
                    frame,
                    joint,
                }
            }
            .into());
        }
        Ok(())
    }

    /// The output guarantees, sample by sample: finite, and each hip within [`MAX_HIP_SPEED`] of
    /// the last observed hip.
    fn check_output(&self, history: &[f64], out: &[f64]) -> Result<(), Error> {
        let frame = N_JOINTS * 3;
        let hip = skeleton::HIP * 3;
        for (batch, (h, o)) in history
            .chunks_exact(self.sample_in())
            .zip(out.chunks_exact(self.sample_out()))
            .enumerate()
        {
            if o.iter().any(|v| !v.is_finite()) {
                return Err(InputError::NonFinitePrediction { batch }.into());
            }
            let last = &h[h.len() - frame + hip..][..3];
            for (k, joints) in o.chunks_exact(frame).enumerate() {
                let p = &joints[hip..hip + 3];
                let distance = (0..3).map(|i| (p[i] - last[i]).powi(2)).sum::<f64>().sqrt();
                let limit = MAX_HIP_SPEED * (k + 1) as f64 * skeleton::DT;
                if distance > limit {
                    return Err(InputError::ImplausiblePrediction {
                        batch,
                        frame: k,
                        distance,
                        limit,
                    }
                    .into());
                }
            }
        }
        Ok(())
    }

    /// Samples in groups of up to [`CHUNK`], world in, world out, like
    /// `training/reference.py::predict_world`: the frame and normalisation in f64 per sample, the
    /// network in f32 over the group (every product row-wise, so a sample's result does not
    /// depend on the group it is in).
    fn predict_chunks(&self, history: &[f64], out: &mut [f64], ws: &mut Workspace) {
        let (sample_in, sample_out) = (self.sample_in(), self.sample_out());
        for (hs, os) in history
            .chunks(CHUNK * sample_in)
            .zip(out.chunks_mut(CHUNK * sample_out))
        {
            self.predict_group(hs, os, ws);
        }
    }

    fn predict_group(&self, history: &[f64], out: &mut [f64], ws: &mut Workspace) {
        let (n_in, n_out) = (self.config.n_in, self.config.n_out);
        let steps = frame::Steps {
            config: &self.config,
            gains: &self.gains,
            stats: &self.stats,
            read: self.history_frames(),
        };
        let (sample_in, sample_out) = (self.sample_in(), self.sample_out());
        let b = history.len() / sample_in;
        let Workspace {
            scratch,
            frames,
            pose,
            traj,
            pose32,
            traj32,
            pose_out32,
            traj_out32,
            hips,
        } = ws;
        frames.clear();
        pose.resize(n_in.max(n_out) * N_POSE, 0.0);
        traj.resize(n_in.max(n_out) * 3, 0.0);
        pose32.resize(b * n_in * N_POSE, 0.0);
        traj32.resize(b * n_in * 3, 0.0);
        hips.resize(steps.read * 3, 0.0);
        for ((h, p32), t32) in history
            .chunks_exact(sample_in)
            .zip(pose32.chunks_exact_mut(n_in * N_POSE))
            .zip(traj32.chunks_exact_mut(n_in * 3))
        {
            let (pose, traj) = (&mut pose[..n_in * N_POSE], &mut traj[..n_in * 3]);
            frames.push(steps.prepare(h, pose, traj, hips));
            for (d, &v) in p32.iter_mut().zip(pose.iter()) {
                *d = v as f32;
            }
            for (d, &v) in t32.iter_mut().zip(traj.iter()) {
                *d = v as f32;
            }
        }
        pose_out32.resize(b * n_out * N_POSE, 0.0);
        traj_out32.resize(b * n_out * 3, 0.0);
        self.net
            .forward(pose32, traj32, pose_out32, traj_out32, scratch);
        for (((prep, o), p32), t32) in frames
            .iter()
            .zip(out.chunks_exact_mut(sample_out))
            .zip(pose_out32.chunks_exact(n_out * N_POSE))
            .zip(traj_out32.chunks_exact(n_out * 3))
        {
            let (pose, traj) = (&mut pose[..n_out * N_POSE], &mut traj[..n_out * 3]);
            for (d, &v) in pose.iter_mut().zip(p32) {
                *d = v as f64;
            }
            for (d, &v) in traj.iter_mut().zip(t32) {
                *d = v as f64;
            }
            steps.finish(prep, pose, traj, o);
        }
    }
}

/// Samples per forward pass: enough rows that every weight is used by at least 80 of them, few
/// enough that the activations stay in cache.
const CHUNK: usize = 16;

/// Per-thread buffers of [`Model::predict_into`], reused from call to call (no allocation once
/// warm).
#[derive(Debug, Default)]
struct Workspace {
    scratch: model::Scratch,
    frames: Vec<frame::Prepared>,
    pose: Vec<f64>,
    traj: Vec<f64>,
    pose32: Vec<f32>,
    traj32: Vec<f32>,
    pose_out32: Vec<f32>,
    traj_out32: Vec<f32>,
    /// The hip of every frame read, model frame (`hip_history`, or a hip prior over more frames
    /// than the network's).
    hips: Vec<f64>,
}

thread_local! {
    static WORKSPACE: std::cell::RefCell<Workspace> = std::cell::RefCell::default();
}

/// `Ok` when `found` is `batch` samples of `frames` frames of every joint's `(x, y, z)`, else
/// the length error naming `buffer` (the expected count `usize::MAX` if it overflows).
fn check_length(
    buffer: &'static str,
    found: usize,
    batch: usize,
    frames: usize,
) -> Result<(), Error> {
    match batch.checked_mul(frames * N_JOINTS * 3) {
        Some(expected) if expected == found => Ok(()),
        expected => Err(InputError::Length {
            buffer,
            found,
            expected: expected.unwrap_or(usize::MAX),
            batch,
            frames,
        }
        .into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use safetensors::SafeTensors;
    use std::path::Path;

    const SAMPLE: usize = 5 * N_JOINTS * 3;

    fn fixture(name: &str) -> Vec<u8> {
        std::fs::read(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/fixtures")
                .join(name),
        )
        .unwrap()
    }

    /// The fixture's three histories (5 frames each).
    fn histories() -> Vec<f64> {
        let bytes = fixture("full.io.safetensors");
        let st = SafeTensors::deserialize(&bytes).unwrap();
        let view = st.tensor("history").unwrap();
        view.data()
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
            .collect()
    }

    /// `history`'s sample 0 carried along x at `speed` m/s, whole body.
    fn moving(history: &[f64], speed: f64) -> Vec<f64> {
        let mut h = history[..SAMPLE].to_vec();
        for (f, frame) in h.chunks_exact_mut(N_JOINTS * 3).enumerate() {
            for joint in frame.chunks_exact_mut(3) {
                joint[0] += speed * f as f64 * skeleton::DT;
            }
        }
        h
    }

    #[test]
    fn a_hip_faster_than_any_person_is_refused() {
        // Calibrated gains carry the last observed velocity on, as the bundled model does.
        let model = Model::from_bytes(&fixture("frame_gains.safetensors")).unwrap();
        let history = histories();
        model.predict(&history, 3, 1).unwrap();
        for speed in [0.0, 1.5, 3.0] {
            model.predict(&moving(&history, speed), 1, 1).unwrap();
        }
        // 25 m/s observed: the prediction goes on at about that.
        let fast = moving(&history, 25.0);
        let mut batch = history.clone();
        batch[SAMPLE..2 * SAMPLE].copy_from_slice(&fast);
        for threads in [1, 2] {
            match model.predict(&batch, 3, threads) {
                Err(Error::Input(InputError::ImplausiblePrediction {
                    batch: 1,
                    frame,
                    distance,
                    limit,
                })) => {
                    assert_eq!(limit, MAX_HIP_SPEED * (frame + 1) as f64 * skeleton::DT);
                    assert!(distance > limit, "{distance} {limit}");
                }
                other => panic!("{other:?}"),
            }
        }
        let msg = model.predict(&fast, 1, 1).unwrap_err().to_string();
        assert!(
            msg.contains("batch 0 puts the hip") && msg.contains("at 15 m/s"),
            "{msg}"
        );
    }

    /// The bundled model with every weight matrix and affine gain (`*.weight`) at the largest
    /// value a tensor may hold, sealed so that its digest passes: it loads, and its predictions
    /// (finite, 1e15 m away) are refused. With every tensor at that value they are infinite.
    #[test]
    fn weights_at_the_largest_allowed_value_are_refused_at_predict() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("python/stpotr/weights/small.safetensors");
        let bytes = std::fs::read(path).unwrap();
        let st = SafeTensors::deserialize(&bytes).unwrap();
        let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
        let big: Vec<_> = st
            .tensors()
            .into_iter()
            .map(|(n, v)| {
                let b = match n.ends_with(".weight") {
                    true => weights::MAX_VALUE.to_le_bytes().repeat(v.data().len() / 4),
                    false => v.data().to_vec(),
                };
                (n, v.shape().to_vec(), b)
            })
            .collect();
        let views: Vec<_> = big
            .iter()
            .map(|(n, s, b)| {
                let view =
                    safetensors::tensor::TensorView::new(safetensors::Dtype::F32, s.clone(), b);
                (n.clone(), view.unwrap())
            })
            .collect();
        let unsealed = safetensors::serialize(views, header.metadata().clone()).unwrap();
        let model = Model::from_bytes(&weights::seal(&unsealed).unwrap()).unwrap();
        // The fixture's histories, each frame read twice (the bundled model reads 10).
        let history: Vec<f64> = histories()
            .chunks_exact(N_JOINTS * 3)
            .flat_map(|f| [f, f])
            .flatten()
            .copied()
            .collect();
        assert_eq!(model.history_frames(), 10);
        let err = model.predict(&history, 3, 1).unwrap_err();
        match err {
            Error::Input(InputError::ImplausiblePrediction {
                batch: 0,
                frame: 0,
                distance,
                ..
            }) => assert!(distance > 1e9 && distance.is_finite(), "{distance}"),
            other => panic!("{other}"),
        }
        let msg = model.predict(&history, 3, 1).unwrap_err().to_string();
        assert!(
            msg.contains("e15 m from its last observed position"),
            "{msg}"
        );
    }
}
