//! Latency harness: times single `predict` calls (batch 1, 1 thread, and a few other cases) and
//! prints p50, p99 and max.
//!
//!     cargo bench --bench latency [-- small|paper ...] [--iters N] [--batch1] [--gap MS]
//!         [--precision f32,bf16,f16,int8] [--json]
//!
//! `--batch1` runs only batch 1, 1 thread; `--gap MS` sleeps that long before each call (100: a
//! 10 Hz control loop, whose caches and cores cool in between); `--precision` the weight
//! precisions to time (default f32); `--json` adds one `JSON {...}` line per case (read by
//! `benches/peers.py`).
//!
//! Weights: see `benches/common.rs` ($STPOTR_BENCH_DIR, default /tmp/stpotr-paper).

mod common;

use std::hint::black_box;
use std::time::Instant;

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let mut iters = None;
    let mut gap = 0.0f64;
    let json = args.iter().any(|a| a == "--json");
    let batch1 = args.iter().any(|a| a == "--batch1");
    let mut names = Vec::new();
    let mut precisions = vec![stpotr::Precision::F32];
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a == "--precision" {
            let list = it.next().map_or("", String::as_str);
            precisions = list
                .split(',')
                .map(|p| {
                    stpotr::Precision::from_name(p).unwrap_or_else(|| {
                        let names: Vec<_> =
                            stpotr::Precision::ALL.iter().map(|q| q.name()).collect();
                        panic!("--precision {p}: not one of {}", names.join(","))
                    })
                })
                .collect();
        } else if a == "--iters" {
            iters = it.next().and_then(|v| v.parse::<usize>().ok());
        } else if a == "--gap" {
            gap = it.next().and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
        } else if !a.starts_with('-') {
            names.push(a.clone());
        }
    }
    if names.is_empty() {
        names = vec!["small".into(), "paper".into()];
    }
    println!("kernels: {}", stpotr::kernels::isa().name());
    println!(
        "{:<6} {:>5} {:>5} {:>7} {:>6} {:>10} {:>10} {:>10} {:>12}",
        "model", "prec", "batch", "threads", "iters", "p50 ms", "p99 ms", "max ms", "samples/s"
    );
    for (name, precision) in names
        .iter()
        .flat_map(|n| precisions.iter().map(move |p| (n, *p)))
    {
        let prec = precision.name();
        let (model, pool) = common::model_at(name, 64, precision);
        let sample = model.history_frames() * 17 * 3;
        let all: &[(usize, usize)] = &[(1, 1), (1, 2), (8, 1), (32, 1), (32, 2)];
        let cases = if batch1 { &all[..1] } else { all };
        for &(batch, threads) in cases {
            let per_call = if name == "paper" { 25e-3 } else { 0.6e-3 } * batch as f64;
            let n = iters.unwrap_or(((2.0 / (per_call + gap * 1e-3)) as usize).clamp(20, 5000));
            let mut out = vec![0.0; batch * model.n_out() * 17 * 3];
            let n_pool = pool.len() / sample;
            let mut times = Vec::with_capacity(n);
            for i in 0..n + 5 {
                let start = (i * batch) % (n_pool - batch + 1);
                let h = &pool[start * sample..(start + batch) * sample];
                if gap > 0.0 {
                    std::thread::sleep(std::time::Duration::from_secs_f64(gap * 1e-3));
                }
                let t = Instant::now();
                model
                    .predict_into(black_box(h), batch, threads, &mut out)
                    .unwrap();
                black_box(&out);
                if i >= 5 {
                    times.push(t.elapsed().as_secs_f64() * 1e3);
                }
            }
            times.sort_by(f64::total_cmp);
            let p50 = percentile(&times, 0.5);
            println!(
                "{name:<6} {prec:>5} {batch:>5} {threads:>7} {n:>6} {p50:>10.4} {:>10.4} {:>10.4} {:>12.0}",
                percentile(&times, 0.99),
                times[times.len() - 1],
                batch as f64 / (p50 * 1e-3)
            );
            if json {
                println!(
                    "JSON {{\"model\": \"{name}\", \"precision\": \"{prec}\", \"batch\": {batch}, \
                     \"threads\": {threads}, \
                     \"iters\": {n}, \"p50_ms\": {p50}, \"p99_ms\": {}, \"max_ms\": {}, \
                     \"kernels\": \"{}\"}}",
                    percentile(&times, 0.99),
                    times[times.len() - 1],
                    stpotr::kernels::isa().name()
                );
            }
        }
    }
}
