//! criterion benches of the forward pass (`Model::predict_into`, world in, world out): `small`
//! and `paper`, batch 1, 8 and 64, one thread.
//!
//!     cargo bench --bench forward
//!
//! Weights: see `benches/common.rs` ($STPOTR_BENCH_DIR, default /tmp/stpotr-paper).

mod common;

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn forward(c: &mut Criterion) {
    for name in ["small", "paper"] {
        let (model, pool) = common::model(name, 64);
        let mut group = c.benchmark_group(format!("forward/{name}"));
        if name == "paper" {
            group
                .sample_size(10)
                .measurement_time(Duration::from_secs(8));
        }
        for batch in [1usize, 8, 64] {
            let h = &pool[..batch * model.history_frames() * 17 * 3];
            let mut out = vec![0.0; batch * model.n_out() * 17 * 3];
            group.throughput(Throughput::Elements(batch as u64));
            group.bench_with_input(BenchmarkId::new("batch", batch), &batch, |b, &batch| {
                b.iter(|| {
                    model
                        .predict_into(black_box(h), batch, 1, &mut out)
                        .unwrap()
                })
            });
        }
        group.finish();
    }
}

criterion_group!(benches, forward);
criterion_main!(benches);
