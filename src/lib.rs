//! stpotr: human trajectory and pose prediction (STPOTR) for robots that walk ahead of people.
//!
//! The pure-Rust inference core: load a weights file exported by `training/export.py`, then
//! predict 20 future frames of a 17-joint skeleton from 5 observed ones, in the world frame.
//! `training/model.py`, `training/frame.py` and `training/reference.py` are the specification.

pub mod config;
pub mod error;
pub mod frame;
pub mod kernels;
pub mod model;
pub mod weights;

#[cfg(feature = "python")]
mod python;

use std::collections::BTreeMap;
use std::path::Path;

pub use config::{Config, Norm, SharedAttention};
pub use error::{Error, InputError};
pub use frame::Stats;

use frame::{Frame, N_JOINTS, N_POSE};
use model::Network;
use weights::WeightsFile;

/// A loaded, checked model: `Send + Sync` and immutable, so one instance serves every thread.
#[derive(Debug, Clone)]
pub struct Model {
    config: Config,
    metadata: BTreeMap<String, String>,
    stats: Stats,
    net: Network,
}

impl Model {
    /// Observed frames of the shipped configs (the loaded config's `n_in` is what counts).
    pub const N_IN: usize = 5;
    /// Predicted frames of the shipped configs (the loaded config's `n_out` is what counts).
    pub const N_OUT: usize = 20;
    pub const N_JOINTS: usize = N_JOINTS;

    /// Reads and checks a weights file.
    pub fn load(path: impl AsRef<Path>) -> Result<Model, Error> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Model::from_bytes(&bytes)
    }

    /// Parses and checks the bytes of a weights file: any malformed input is an `Err`.
    pub fn from_bytes(bytes: &[u8]) -> Result<Model, Error> {
        let file = WeightsFile::parse(bytes)?;
        let net = Network::load(file.tensors, &file.config)?;
        Ok(Model {
            config: file.config,
            metadata: file.metadata,
            stats: file.stats,
            net,
        })
    }

    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The file's raw metadata strings (`format`, `format_version`, `config`, `stats`, `training`).
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// Observed frames per sample.
    pub fn n_in(&self) -> usize {
        self.config.n_in
    }

    /// Predicted frames per sample.
    pub fn n_out(&self) -> usize {
        self.config.n_out
    }

    /// `history`: `batch * n_in * 17 * 3` world-frame joints (row-major, z up, metres); returns
    /// `batch * n_out * 17 * 3` predicted world-frame joints. Samples are split over `threads`
    /// scoped threads; each sample's result is the same whatever `batch` and `threads` are.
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
        let threads = threads.min(batch);
        if threads == 1 {
            for (h, o) in history
                .chunks_exact(sample_in)
                .zip(out.chunks_exact_mut(sample_out))
            {
                self.predict_one(h, o);
            }
            return Ok(());
        }
        let per_thread = batch.div_ceil(threads);
        std::thread::scope(|scope| {
            let chunks: Vec<_> = history
                .chunks(per_thread * sample_in)
                .zip(out.chunks_mut(per_thread * sample_out))
                .map(|(hs, os)| {
                    // Shared borrows only, so the work can be rerun here should the OS refuse a
                    // thread; each thread returns its samples' results.
                    let work = move || {
                        let mut o = vec![0.0; hs.len() / sample_in * sample_out];
                        for (h, oi) in hs
                            .chunks_exact(sample_in)
                            .zip(o.chunks_exact_mut(sample_out))
                        {
                            self.predict_one(h, oi);
                        }
                        o
                    };
                    let handle = std::thread::Builder::new().spawn_scoped(scope, work);
                    (os, work, handle)
                })
                .collect();
            for (os, work, handle) in chunks {
                let result = match handle {
                    Ok(h) => h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)),
                    Err(_) => work(),
                };
                os.copy_from_slice(&result);
            }
        });
        Ok(())
    }

    fn sample_in(&self) -> usize {
        self.config.n_in * N_JOINTS * 3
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
        let expected = batch.checked_mul(self.sample_out());
        if expected != Some(out.len()) {
            return Err(InputError::OutputLength {
                found: out.len(),
                expected: expected.unwrap_or(usize::MAX),
                batch,
                frames: self.config.n_out,
            }
            .into());
        }
        Ok(())
    }

    fn check_history(&self, history: &[f64], batch: usize, threads: usize) -> Result<(), Error> {
        if batch == 0 {
            return Err(InputError::EmptyBatch.into());
        }
        if threads == 0 {
            return Err(InputError::ZeroThreads.into());
        }
        let expected = batch.checked_mul(self.sample_in());
        if expected != Some(history.len()) {
            return Err(InputError::HistoryLength {
                found: history.len(),
                expected: expected.unwrap_or(usize::MAX),
                batch,
                frames: self.config.n_in,
            }
            .into());
        }
        if let Some(i) = history.iter().position(|v| !v.is_finite()) {
            let joint = i / 3;
            return Err(InputError::NonFiniteHistory {
                batch: joint / (self.config.n_in * N_JOINTS),
                frame: joint / N_JOINTS % self.config.n_in,
                joint: joint % N_JOINTS,
            }
            .into());
        }
        Ok(())
    }

    /// One sample, world in, world out, like `training/reference.py::predict_world`: the frame
    /// and normalisation in f64, the network in f32.
    fn predict_one(&self, history: &[f64], out: &mut [f64]) {
        let (n_in, n_out, s) = (self.config.n_in, self.config.n_out, &self.stats);
        let frame = Frame::from_history(history, self.config.canonical_frame);
        let mut pose = vec![0.0f64; n_in * N_POSE];
        let mut traj = vec![0.0f64; n_in * 3];
        frame.to_model(history, &mut pose, &mut traj);
        frame::normalise(&mut pose, &s.pose_mean, &s.pose_std);
        frame::normalise(&mut traj, &s.traj_mean, &s.traj_std);
        let pose32: Vec<f32> = pose.iter().map(|&v| v as f32).collect();
        let traj32: Vec<f32> = traj.iter().map(|&v| v as f32).collect();
        let mut pose_out32 = vec![0.0f32; n_out * N_POSE];
        let mut traj_out32 = vec![0.0f32; n_out * 3];
        self.net
            .forward(&pose32, &traj32, &mut pose_out32, &mut traj_out32);
        let mut pose_out: Vec<f64> = pose_out32.iter().map(|&v| v as f64).collect();
        let mut traj_out: Vec<f64> = traj_out32.iter().map(|&v| v as f64).collect();
        frame::denormalise(&mut pose_out, &s.pose_mean, &s.pose_std);
        frame::denormalise(&mut traj_out, &s.traj_mean, &s.traj_std);
        frame.to_world(&pose_out, &traj_out, out);
    }
}
