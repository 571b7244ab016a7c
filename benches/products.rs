//! The weight products alone: how fast one core streams a model's worth of distinct weights
//! through `Matrix::gemm`, per weight precision and per row count (5: an encoder at batch 1; 20:
//! a decoder), in GB/s of weights read and GFLOP/s.
//!
//!     cargo bench --bench products [-- --rounds N] [--hot]
//!
//! 40 matrices of 512 x 2048 (160 MB at f32, more than any cache), each product over all of them;
//! the precisions alternate round by round so that a noisy machine hits them alike; best and
//! median of the rounds. `--hot`: one 512 x 512 matrix, 200 products per round (its weights stay
//! in L2: the register kernels' own rate; times per product).

use std::time::Instant;

use stpotr::kernels::{Act, Matrix, Precision};

fn main() {
    let rounds = std::env::args()
        .skip_while(|a| a != "--rounds")
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(10usize);
    let hot = std::env::args().any(|a| a == "--hot");
    let (k, n, count, reps) = if hot {
        (512, 512, 1, 200)
    } else {
        (512, 2048, 40, 1)
    };
    let mut s = 1u32;
    let b: Vec<f32> = (0..k * n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s % 2001) as f32 / 1000.0 - 1.0
        })
        .collect();
    let mats: Vec<(Precision, Vec<Matrix>)> = Precision::ALL
        .iter()
        .map(|&p| {
            let m = (0..count)
                .map(|_| Matrix::pack_at(&b, k, n, p).expect("fits"))
                .collect();
            (p, m)
        })
        .collect();
    println!("kernels: {}", stpotr::kernels::isa().name());
    println!(
        "{:>5} {:>5} {:>10} {:>10} {:>8} {:>8}",
        "prec", "rows", "best ms", "median ms", "GB/s", "GFLOP/s"
    );
    for rows in [5usize, 20] {
        let a: Vec<f32> = (0..rows * k).map(|i| (i % 7) as f32 * 0.1).collect();
        let mut out = vec![0.0f32; rows * n];
        let mut times = vec![Vec::new(); mats.len()];
        for _ in 0..rounds {
            for ((_, ms), t) in mats.iter().zip(times.iter_mut()) {
                let start = Instant::now();
                for _ in 0..reps {
                    for m in ms {
                        m.gemm(&a, None, Act::None, &mut out);
                    }
                }
                t.push(start.elapsed().as_secs_f64() / reps as f64);
            }
        }
        for ((p, _), t) in mats.iter().zip(times.iter_mut()) {
            t.sort_by(f64::total_cmp);
            let (best, median) = (t[0], t[t.len() / 2]);
            let bytes = (k * n * count * p.bytes()) as f64;
            let flops = (2 * rows * k * n * count) as f64;
            println!(
                "{:>5} {rows:>5} {:>10.2} {:>10.2} {:>8.1} {:>8.0}",
                p.name(),
                best * 1e3,
                median * 1e3,
                bytes / best / 1e9,
                flops / best / 1e9
            );
        }
    }
}
