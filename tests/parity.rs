//! The Rust core against the PyTorch reference (`training/make_fixtures.py` writes the fixtures),
//! plus determinism, input validation and weights-file checking.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};
use stpotr::{Error, InputError, Model};

const VARIANTS: [&str; 9] = [
    "full",
    "no_shared_attention",
    "traj_to_pose",
    "no_end_attention",
    "post_norm",
    "no_canonical_frame",
    "frame_priors",
    "frame_gains",
    "shipped",
];
const TOLERANCE: f64 = 1e-4;
const SAMPLE_IN: usize = 5 * 17 * 3;
const SAMPLE_OUT: usize = 20 * 17 * 3;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn read_f64(st: &SafeTensors, name: &str) -> Vec<f64> {
    let view = st.tensor(name).unwrap();
    assert_eq!(view.dtype(), Dtype::F64, "{name}");
    view.data()
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
        .collect()
}

/// (history, reference output) of an io file.
fn io(path: &Path) -> (Vec<f64>, Vec<f64>) {
    let bytes = std::fs::read(path).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    (read_f64(&st, "history"), read_f64(&st, "output"))
}

fn max_error(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn matches_pytorch_reference() {
    for name in VARIANTS {
        let model = Model::load(fixture(&format!("{name}.safetensors"))).unwrap();
        let (history, expected) = io(&fixture(&format!("{name}.io.safetensors")));
        // The frames each model reads: 5, or 10 for the shipped combination.
        let batch = history.len() / (model.history_frames() * 17 * 3);
        assert_eq!(batch, 3);
        let out = model.predict(&history, batch, 1).unwrap();
        let err = max_error(&out, &expected);
        println!("{name}: max |rust - torch| = {err:.3e} m");
        assert!(err < TOLERANCE, "{name}: max error {err}");
    }
}

#[test]
fn model_is_send_and_sync() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<Model>();
}

#[test]
fn config_and_metadata_are_exposed() {
    let model = Model::load(fixture("traj_to_pose.safetensors")).unwrap();
    let cfg = model.config();
    assert_eq!(
        (cfg.n_in, cfg.n_out, cfg.n_joints),
        (Model::N_IN, Model::N_OUT, Model::N_JOINTS)
    );
    assert_eq!(cfg.shared_attention, stpotr::SharedAttention::TrajToPose);
    assert_eq!(cfg.enc_layers, 1);
    let meta = model.metadata();
    assert_eq!(meta["format"], "stpotr");
    assert_eq!(meta["format_version"], "1");
    assert_eq!(
        &Model::from_bytes(&std::fs::read(fixture("full.safetensors")).unwrap())
            .unwrap()
            .config()
            .name,
        "full"
    );
    assert_eq!(stpotr::Config::from_json(&meta["config"]).unwrap(), *cfg);
    assert!(meta["training"].contains("traj_to_pose"));
    assert_eq!(model.stats().pose_mean.len(), 48);
}

#[test]
fn deterministic_across_calls_threads_and_batch_position() {
    let model = Model::load(fixture("full.safetensors")).unwrap();
    let (history, _) = io(&fixture("full.io.safetensors"));
    let reference = bits(&model.predict(&history, 3, 1).unwrap());
    for _ in 0..3 {
        assert_eq!(bits(&model.predict(&history, 3, 1).unwrap()), reference);
    }
    for threads in [2, 3, 8] {
        assert_eq!(
            bits(&model.predict(&history, 3, threads).unwrap()),
            reference,
            "threads {threads}"
        );
    }
    let mut into = vec![0.0; 3 * SAMPLE_OUT];
    model.predict_into(&history, 3, 2, &mut into).unwrap();
    assert_eq!(bits(&into), reference);
    // Fewer samples than threads: the products split over the spare threads. The bundled model
    // has products above the split's minimum size (the fixtures' are below it), and it does not
    // split by default: force it.
    let bundled = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/python/stpotr/weights/small.safetensors"
    );
    let mut split = Model::load(bundled).unwrap();
    // The bundled model reads more frames than the fixture's samples hold: repeat them.
    let (frame, held) = (17 * 3, history.len() / 3 / (17 * 3));
    let long: Vec<f64> = history
        .chunks(held * frame)
        .flat_map(|s| {
            (0..split.history_frames()).flat_map(move |k| s[k % held * frame..][..frame].to_vec())
        })
        .collect();
    let sample_in = split.history_frames() * frame;
    let one = bits(&split.predict(&long, 3, 1).unwrap());
    split.set_split_products(true);
    for threads in [2, 3, 8, 64] {
        assert_eq!(
            bits(&split.predict(&long, 3, threads).unwrap()),
            one,
            "split, threads {threads}"
        );
        assert_eq!(
            bits(
                &split
                    .predict(&long[sample_in..2 * sample_in], 1, threads)
                    .unwrap()
            ),
            one[SAMPLE_OUT..2 * SAMPLE_OUT],
            "split, batch 1, threads {threads}"
        );
    }
    // Several callers at once on the same pools (a worker waiting inside one prediction's split
    // may run another's): still the same bits.
    std::thread::scope(|scope| {
        for caller in 0..4 {
            let (split, long, one) = (&split, &long, &one);
            scope.spawn(move || {
                for round in 0..5 {
                    let threads = 2 + (caller + round) % 3;
                    let s = (caller + round) % 3;
                    let out = split
                        .predict(&long[s * sample_in..(s + 1) * sample_in], 1, threads)
                        .unwrap();
                    assert_eq!(bits(&out), one[s * SAMPLE_OUT..(s + 1) * SAMPLE_OUT]);
                    assert_eq!(bits(&split.predict(long, 3, threads).unwrap()), *one);
                }
            });
        }
    });
    // Sample 1 alone, then at every position k of a batch of 5 filled with the other samples.
    let sample = &history[SAMPLE_IN..2 * SAMPLE_IN];
    let alone = bits(&model.predict(sample, 1, 1).unwrap());
    assert_eq!(alone, reference[SAMPLE_OUT..2 * SAMPLE_OUT]);
    for k in 0..5 {
        let mut batch = Vec::new();
        for i in 0..5 {
            let s = if i == k { 1 } else { [0, 2][i % 2] };
            batch.extend_from_slice(&history[s * SAMPLE_IN..(s + 1) * SAMPLE_IN]);
        }
        for threads in [1, 2, 3] {
            let out = model.predict(&batch, 5, threads).unwrap();
            assert_eq!(
                bits(&out[k * SAMPLE_OUT..(k + 1) * SAMPLE_OUT]),
                alone,
                "k {k} threads {threads}"
            );
        }
    }
}

#[test]
fn rejects_bad_history_and_arguments() {
    let model = Model::load(fixture("full.safetensors")).unwrap();
    let (history, _) = io(&fixture("full.io.safetensors"));
    let err = |r: Result<Vec<f64>, Error>| r.unwrap_err().to_string();

    let mut nan = history.clone();
    // batch 2, frame 3, joint 11, coordinate y.
    nan[((2 * 5 + 3) * 17 + 11) * 3 + 1] = f64::NAN;
    let msg = err(model.predict(&nan, 3, 1));
    assert_eq!(
        msg,
        "history contains NaN or infinite values at batch 2, frame 3, joint 11"
    );
    assert!(matches!(
        model.predict(&nan, 3, 1),
        Err(Error::Input(InputError::NonFiniteHistory {
            batch: 2,
            frame: 3,
            joint: 11
        }))
    ));
    let mut inf = history.clone();
    inf[0] = f64::NEG_INFINITY;
    assert!(err(model.predict(&inf, 3, 2)).contains("at batch 0, frame 0, joint 0"));

    let msg = err(model.predict(&history[1..], 3, 1));
    assert!(
        msg.contains("history has 764 values, expected 765"),
        "{msg}"
    );
    let msg = err(model.predict(&history, 2, 1));
    assert!(
        msg.contains("history has 765 values, expected 510"),
        "{msg}"
    );
    assert!(err(model.predict(&[], 0, 1)).contains("batch must be at least 1"));
    assert!(err(model.predict(&history, 3, 0)).contains("threads must be at least 1"));
    let mut out = vec![0.0; 10];
    let msg = model
        .predict_into(&history, 3, 1, &mut out)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("output buffer has 10 values, expected 3060"),
        "{msg}"
    );
    // An absurd batch overflows nothing and panics nowhere.
    assert!(model
        .predict_into(&history, usize::MAX, 1, &mut out)
        .is_err());
    assert!(err(model.predict(&history, usize::MAX, 1)).contains("history has 765 values"));
    // More threads than samples is fine.
    assert_eq!(
        model.predict(&history, 3, usize::MAX).unwrap().len(),
        3 * SAMPLE_OUT
    );
}

#[test]
fn missing_file_names_the_path() {
    let path = fixture("no_such_model.safetensors");
    let msg = Model::load(&path).unwrap_err().to_string();
    assert!(msg.contains("no_such_model.safetensors"), "{msg}");
}

/// One tensor of a weights file, owned, for rewriting.
struct Owned {
    name: String,
    dtype: Dtype,
    shape: Vec<usize>,
    data: Vec<u8>,
}

/// The fixture `full.safetensors`, changed by `edit`, serialised and sealed again.
fn rewrite(edit: impl FnOnce(&mut Vec<Owned>, &mut HashMap<String, String>)) -> Vec<u8> {
    let bytes = std::fs::read(fixture("full.safetensors")).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
    let mut metadata = header.metadata().clone().unwrap();
    let mut tensors: Vec<Owned> = st
        .iter()
        .map(|(name, v)| Owned {
            name: name.to_string(),
            dtype: v.dtype(),
            shape: v.shape().to_vec(),
            data: v.data().to_vec(),
        })
        .collect();
    edit(&mut tensors, &mut metadata);
    let views: Vec<(String, TensorView)> = tensors
        .iter()
        .map(|t| {
            (
                t.name.clone(),
                TensorView::new(t.dtype, t.shape.clone(), &t.data).unwrap(),
            )
        })
        .collect();
    let bytes = safetensors::serialize(views, Some(metadata)).unwrap();
    // Sealed: each edit is refused for what it changed, not by the digest.
    stpotr::weights::seal(&bytes).unwrap()
}

fn load_err(bytes: &[u8]) -> String {
    Model::from_bytes(bytes).unwrap_err().to_string()
}

fn find<'a>(tensors: &'a mut [Owned], name: &str) -> &'a mut Owned {
    tensors.iter_mut().find(|t| t.name == name).unwrap()
}

#[test]
fn unchanged_rewrite_loads() {
    Model::from_bytes(&rewrite(|_, _| {})).unwrap();
}

#[test]
fn rejects_bad_tensors() {
    let renamed = rewrite(|t, _| {
        find(t, "pose.encoder.1.ffn.up.bias").name = "pose.encoder.1.ffn.up.b".into()
    });
    let msg = load_err(&renamed);
    assert!(
        msg.contains("`pose.encoder.1.ffn.up.bias` is missing") && msg.contains("[16]"),
        "{msg}"
    );

    let reshaped = rewrite(|t, _| find(t, "pose.head.weight").shape = vec![8, 48]);
    let msg = load_err(&reshaped);
    assert!(
        msg.contains("`pose.head.weight` has shape [8, 48], expected [48, 8]"),
        "{msg}"
    );

    let half = rewrite(|t, _| {
        let w = find(t, "traj.embed.inp.gc.weight");
        w.dtype = Dtype::F16;
        w.data.truncate(w.data.len() / 2);
    });
    let msg = load_err(&half);
    assert!(
        msg.contains("`traj.embed.inp.gc.weight` has dtype F16, expected F32"),
        "{msg}"
    );

    let extra = rewrite(|t, _| {
        t.push(Owned {
            name: "pose.extra.weight".into(),
            dtype: Dtype::F32,
            shape: vec![2],
            data: vec![0; 8],
        })
    });
    let msg = load_err(&extra);
    assert!(
        msg.contains("`pose.extra.weight` (shape [2])") && msg.contains("not expected"),
        "{msg}"
    );

    let nan = rewrite(|t, _| {
        find(t, "shared_attn.k.bias").data[4..8].copy_from_slice(&f32::NAN.to_le_bytes())
    });
    let msg = load_err(&nan);
    assert!(
        msg.contains("`shared_attn.k.bias` contains a NaN or infinite value at flat index 1"),
        "{msg}"
    );

    // A file whose config says there is no Shared Attention still holds its tensors.
    let ablated = rewrite(|_, m| {
        let cfg = m["config"].replace("\"pose_to_traj\"", "\"none\"");
        m.insert("config".into(), cfg);
    });
    let msg = load_err(&ablated);
    assert!(
        msg.contains("not expected") && msg.contains("shared_"),
        "{msg}"
    );
    // And a post-norm config finds no use for the pre-norm final LayerNorms.
    let post = rewrite(|_, m| {
        let cfg = m["config"].replace("\"pre\"", "\"post\"");
        m.insert("config".into(), cfg);
    });
    let msg = load_err(&post);
    assert!(
        msg.contains("`pose.dec_norm.bias`") && msg.contains("not expected"),
        "{msg}"
    );
}

#[test]
fn rejects_bad_metadata() {
    for key in ["format", "format_version", "config", "stats"] {
        let missing = rewrite(|_, m| {
            m.remove(key);
        });
        let msg = load_err(&missing);
        assert!(msg.contains(&format!("no `{key}` entry")), "{msg}");
    }
    let wrong = rewrite(|_, m| {
        m.insert("format_version".into(), "2".into());
    });
    let msg = load_err(&wrong);
    assert!(
        msg.contains("format_version") && msg.contains("\"2\""),
        "{msg}"
    );
    let format = rewrite(|_, m| {
        m.insert("format".into(), "pytorch".into());
    });
    assert!(load_err(&format).contains("pytorch"));

    let bad_json = rewrite(|_, m| {
        m.insert("config".into(), "{\"d_pose\": 8,".into());
    });
    assert!(load_err(&bad_json).contains("invalid model config"));
    let unknown = rewrite(|_, m| {
        let cfg = m["config"].replacen('{', "{\"colour\": \"red\", ", 1);
        m.insert("config".into(), cfg);
    });
    let msg = load_err(&unknown);
    assert!(
        msg.contains("invalid model config") && msg.contains("colour"),
        "{msg}"
    );
    let heads = rewrite(|_, m| {
        let cfg = m["config"].replace("\"heads_pose\": 2", "\"heads_pose\": 3");
        m.insert("config".into(), cfg);
    });
    assert!(
        load_err(&heads).contains("heads_pose"),
        "{}",
        load_err(&heads)
    );
    let stats = rewrite(|_, m| {
        m.insert("stats".into(), "{\"pose_mean\": [0.0]}".into());
    });
    assert!(load_err(&stats).contains("invalid normalisation stats"));
    let no_metadata = safetensors::serialize(Vec::<(String, TensorView)>::new(), None).unwrap();
    assert!(load_err(&no_metadata).contains("no `format` entry"));
}

/// Truncated and bit-flipped files must give `Err` (or, for harmless flips, `Ok`): never a panic.
#[test]
fn hostile_bytes_never_panic() {
    let bytes = std::fs::read(fixture("full.safetensors")).unwrap();
    let mut lengths: Vec<usize> = (0..64).collect();
    lengths.extend((64..bytes.len()).step_by(331));
    lengths.push(bytes.len() - 1);
    for n in lengths {
        assert!(Model::from_bytes(&bytes[..n]).is_err(), "prefix {n}");
    }
    assert!(Model::from_bytes(b"garbage, not a safetensors file").is_err());
    assert!(Model::from_bytes(&u64::MAX.to_le_bytes()).is_err());

    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let (mut ok, mut err) = (0, 0);
    // STPOTR_FUZZ_ITERS raises the count for a longer run.
    let iters = std::env::var("STPOTR_FUZZ_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1500);
    for _ in 0..iters {
        let mut b = bytes.clone();
        for _ in 0..1 + next() % 3 {
            // Half the flips land in the header, where they do the most damage.
            let i = if next() % 2 == 0 {
                next() as usize % 20_000
            } else {
                next() as usize % b.len()
            };
            b[i] ^= 1 << (next() % 8);
        }
        // Almost every flip breaks the digest; sealed again, the flip reaches the checks behind it.
        let resealed = stpotr::weights::seal(&b).ok();
        for b in std::iter::once(b).chain(resealed) {
            match Model::from_bytes(&b) {
                Ok(model) => {
                    ok += 1;
                    let (history, _) = io(&fixture("full.io.safetensors"));
                    let _ = model.predict(&history, 3, 2);
                }
                Err(_) => err += 1,
            }
        }
    }
    println!("flipped files (and those sealed again): {ok} loaded, {err} rejected");
    assert!(ok > 0 && err > 0);

    // A header that declares a huge tensor.
    let header = br#"{"pose.head.weight":{"dtype":"F32","shape":[4294967296,4294967296],"data_offsets":[0,16]}}"#;
    let mut hostile = (header.len() as u64).to_le_bytes().to_vec();
    hostile.extend_from_slice(header);
    hostile.extend_from_slice(&[0; 16]);
    assert!(Model::from_bytes(&hostile).is_err());
}

/// The shipped-size configs (`small`, `paper`) against the PyTorch reference files that
/// `python -m training.make_fixtures --paper DIR` writes (150 MB: not in the repo). pytest checks
/// the same configs against live torch on every run (`tests/test_parity.py`); this is the
/// Rust-only cross-check: `STPOTR_REFERENCE_DIR=DIR cargo test --release -- --ignored`.
#[test]
#[ignore = "needs STPOTR_REFERENCE_DIR with the 150 MB paper reference files"]
fn large_models_match_pytorch_reference() {
    let dir = std::env::var_os("STPOTR_REFERENCE_DIR").expect("set STPOTR_REFERENCE_DIR");
    for name in ["small", "paper"] {
        let dir = Path::new(&dir);
        let model = Model::load(dir.join(format!("{name}.safetensors"))).unwrap();
        let (history, expected) = io(&dir.join(format!("{name}.io.safetensors")));
        let batch = history.len() / SAMPLE_IN;
        let out = model.predict(&history, batch, 1).unwrap();
        let err = max_error(&out, &expected);
        println!("{name}: max |rust - torch| = {err:.3e} m over batch {batch}");
        assert!(err < TOLERANCE, "{name}: max error {err}");
    }
}
