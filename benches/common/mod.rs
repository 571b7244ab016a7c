//! Shared by the benches: the random-weight `small` and `paper` models and their histories.
//!
//! The files live in `$STPOTR_BENCH_DIR` (default `/tmp/stpotr-paper`); when missing they are
//! written by `python benches/make_weights.py` (needs torch: `pip install ".[test]"`).

use std::path::PathBuf;
use std::process::Command;

use safetensors::SafeTensors;
use stpotr::{Model, Precision};

pub fn bench_dir() -> PathBuf {
    std::env::var_os("STPOTR_BENCH_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp/stpotr-paper"))
}

/// Loads `name` (`small` or `paper`) and a pool of `count` world histories built from its io file.
#[allow(dead_code)] // each bench compiles this module; `latency` uses `model_at` only
pub fn model(name: &str, count: usize) -> (Model, Vec<f64>) {
    model_at(name, count, Precision::F32)
}

/// [`model`] with its weight matrices stored at `precision`.
pub fn model_at(name: &str, count: usize, precision: Precision) -> (Model, Vec<f64>) {
    let dir = bench_dir();
    let weights = dir.join(format!("{name}.safetensors"));
    if !weights.exists() {
        let root = env!("CARGO_MANIFEST_DIR");
        let status = Command::new("python")
            .arg(format!("{root}/benches/make_weights.py"))
            .arg(&dir)
            .current_dir(root)
            .status()
            .expect("run python benches/make_weights.py");
        assert!(status.success(), "benches/make_weights.py failed");
    }
    let model = Model::load_with(&weights, precision).expect("load bench weights");
    let bytes = std::fs::read(dir.join(format!("{name}.io.safetensors"))).expect("io file");
    let st = SafeTensors::deserialize(&bytes).expect("io file");
    let h = st.tensor("history").expect("history");
    let base: Vec<f64> = h
        .data()
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
        .collect();
    // Distinct samples: the io samples, shifted a little each time round.
    let sample = model.history_frames() * 17 * 3;
    let n_base = base.len() / sample;
    let mut pool = Vec::with_capacity(count * sample);
    for i in 0..count {
        let s = &base[(i % n_base) * sample..][..sample];
        let shift = (i / n_base) as f64 * 0.01;
        pool.extend(s.iter().map(|v| v + shift));
    }
    (model, pool)
}
