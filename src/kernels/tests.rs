//! Products on every path against their definition, split products, the small kernels.

use super::simd::relu;
use super::*;

fn reference_on(
    isa: Isa,
    a: &[f32],
    b: &[f32],
    bias: &[f32],
    m: usize,
    k: usize,
    n: usize,
) -> Vec<f32> {
    let fused = isa != Isa::Portable || PORTABLE_FUSED;
    let mut out = vec![0.0; m * n];
    for r in 0..m {
        for c in 0..n {
            let mut acc = bias[c];
            for kk in 0..k {
                let (x, w) = (a[r * k + kk], b[kk * n + c]);
                acc = if fused {
                    x.mul_add(w, acc)
                } else {
                    acc + x * w
                };
            }
            out[r * n + c] = acc;
        }
    }
    out
}

fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

fn values(len: usize, seed: u32) -> Vec<f32> {
    let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
    (0..len)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s % 20_001) as f32 / 10_000.0 - 1.0
        })
        .collect()
}

/// Every path, every row count, partial panels and several `k` blocks: the same bits as one
/// fused multiply-add per `k` in ascending order, whatever the rows are grouped with (and
/// whether a tall block reads them strided or from the k-major copy: 13-28 rows, 4+ panels).
#[test]
fn gemm_is_exact_on_every_path_and_row_count() {
    for &(k, n) in &[(3, 5), (5, 70), (KC + 37, 48), (2 * KC, 64), (17, 33)] {
        let b = values(k * n, (k * 31 + n) as u32);
        let bias = values(n, 7);
        let mat = Matrix::pack(&b, k, n);
        let a = values(120 * k, 3);
        for &isa in Isa::available() {
            let full = reference_on(isa, &a, &b, &bias, 120, k, n);
            for m in [1, 2, 5, 7, 12, 13, 20, 25, 28, 29, 97, 120] {
                let mut out = vec![f32::NAN; m * n];
                mat.gemm_on(isa, &a[..m * k], Some(&bias), Act::None, &mut out);
                assert!(same_bits(&out, &full[..m * n]), "{isa:?} m {m} k {k} n {n}");
                mat.gemm_on(isa, &a[..m * k], Some(&bias), Act::Relu, &mut out);
                assert!(out
                    .iter()
                    .zip(&full)
                    .all(|(x, y)| x.to_bits() == relu(*y).to_bits()));
                mat.gemm_on(isa, &a[..m * k], None, Act::None, &mut out);
                let zero = reference_on(isa, &a[..m * k], &b, &vec![0.0; n], m, k, n);
                assert!(same_bits(&out, &zero));
            }
        }
    }
}

#[test]
fn split_products_equal_one_thread_to_the_bit() {
    // Shapes above SPLIT_MIN, with panel counts that do and do not divide among the parts.
    for &(m, k, n) in &[(5, 512, 512), (20, 300, 200), (7, 2048, 48), (3, 700, 1000)] {
        let b = values(k * n, (k + n) as u32);
        let bias = values(n, 5);
        let mat = Matrix::pack(&b, k, n);
        let a = values(m * k, 9);
        let mut one = vec![0.0; m * n];
        mat.gemm(&a, Some(&bias), Act::Relu, &mut one);
        for parts in [2, 3, 8] {
            let pool = crate::pool::get(parts).expect("threads");
            let mut split = vec![f32::NAN; m * n];
            pool.install(|| {
                crate::pool::with_crew(parts, || mat.gemm(&a, Some(&bias), Act::Relu, &mut split))
            });
            assert!(same_bits(&one, &split), "m {m} k {k} n {n} parts {parts}");
        }
    }
}

#[test]
fn matmul_and_transpose() {
    let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]; // (2, 3)
    let b = [1.0, 0.0, 0.0, 1.0, 1.0, 1.0]; // (3, 2)
    let mut out = [0.0; 4];
    matmul(&a, &b, 2, 3, 2, &mut out);
    assert_eq!(out, [4.0, 5.0, 10.0, 11.0]);
    assert_eq!(transpose(&a, 2, 3), vec![1.0, 4.0, 2.0, 5.0, 3.0, 6.0]);
}

#[test]
fn exp_and_tanh_are_accurate() {
    let mut worst = 0.0f64;
    for i in -87_000..88_000 {
        let x = i as f32 * 1e-3;
        let rel = ((exp(x) as f64 - (x as f64).exp()) / (x as f64).exp()).abs();
        worst = worst.max(rel);
    }
    assert!(worst < 3e-7, "exp relative error {worst}");
    assert_eq!(exp(-200.0), 0.0);
    assert!(exp(88.7).is_finite() && exp(89.0).is_infinite());
    for i in -20_000..20_000 {
        let x = i as f32 * 1e-3;
        assert!(
            (tanh(x) as f64 - (x as f64).tanh()).abs() < 2e-7,
            "tanh {x}"
        );
    }
    assert_eq!(tanh(0.0), 0.0);
    assert_eq!(tanh(-50.0), -1.0);
}

#[test]
fn softmax_rows() {
    // Two rows of 11 (past one chunk of 8): each normalised on its own, the max subtracted.
    let mut s: Vec<f32> = (0..22).map(|i| (i % 11) as f32 * 0.7).collect();
    s[3] = 1000.0;
    softmax(&mut s, 11);
    assert!((s[3] - 1.0).abs() < 1e-6 && s[0] < 1e-30);
    let row: Vec<f64> = (0..11).map(|i| (i as f64 * 0.7).exp()).collect();
    let total: f64 = row.iter().sum();
    for (i, &v) in s[11..].iter().enumerate() {
        assert!((v as f64 - row[i] / total).abs() < 1e-6, "softmax {i}");
    }
}

/// 16- and 8-bit weights on every path, every row count (both AVX-512 block shapes), partial
/// panels and several `k` blocks: the same bits as the f32 product of the rounded weights.
#[test]
fn reduced_precision_weights_are_the_f32_product_of_the_rounded_weights() {
    for precision in [Precision::Bf16, Precision::F16, Precision::Int8] {
        for &(k, n) in &[(3, 5), (5, 70), (KC + 37, 48), (KC + 37, 80), (17, 33)] {
            let b = values(k * n, (k * 17 + n) as u32);
            let rounded = precision.rounded(&b, k, n).unwrap();
            assert!(
                rounded.iter().zip(&b).any(|(r, x)| r != x),
                "nothing was rounded"
            );
            let bias = values(n, 5);
            let mat = Matrix::pack_at(&b, k, n, precision).unwrap();
            assert_eq!(mat.precision(), precision);
            let a = values(40 * k, 9);
            for &isa in Isa::available() {
                let want = reference_on(isa, &a, &rounded, &bias, 40, k, n);
                for m in [1, 5, 13, 28, 29, 40] {
                    let mut out = vec![f32::NAN; m * n];
                    mat.gemm_on(isa, &a[..m * k], Some(&bias), Act::None, &mut out);
                    assert!(
                        same_bits(&out, &want[..m * n]),
                        "{precision:?} {isa:?} k {k} n {n} m {m}"
                    );
                }
            }
        }
    }
}

#[test]
fn float16_refuses_weights_beyond_its_range() {
    let b = [1.0, -70_000.0, 2.0, 1e6];
    let err = Matrix::pack_at(&b, 2, 2, Precision::F16).unwrap_err();
    assert_eq!(err, -70_000.0);
    let ok = Matrix::pack_at(&b, 2, 2, Precision::Bf16);
    assert!(ok.is_ok());
    assert_eq!(Precision::F16.round(65_504.0), Some(65_504.0));
    assert_eq!(Precision::from_name("bf16"), Some(Precision::Bf16));
    assert_eq!(Precision::from_name("int8"), Some(Precision::Int8));
    assert_eq!(Precision::from_name("f64"), None);
}

/// int8: each column's largest weight keeps its magnitude (127 steps of its scale), every weight
/// is within half a step, a column of zeros stays zeros, and a weight that is not finite refuses.
#[test]
fn int8_rounds_each_column_to_127_steps_of_its_largest_weight() {
    let (k, n) = (9, 3);
    let mut b = values(k * n, 3);
    for kk in 0..k {
        b[kk * n + 2] = 0.0;
    }
    b[4 * n + 1] = -8.0; // column 1's largest magnitude
    let r = Precision::Int8.rounded(&b, k, n).unwrap();
    assert!((r[4 * n + 1] + 8.0).abs() <= 8.0 * f32::EPSILON);
    for j in 0..n {
        let max = (0..k).map(|kk| b[kk * n + j].abs()).fold(0.0f32, f32::max);
        for kk in 0..k {
            let (x, y) = (b[kk * n + j], r[kk * n + j]);
            assert!(
                (x - y).abs() <= max / 127.0 * 0.5001,
                "column {j}: {x} -> {y}"
            );
        }
    }
    assert!((0..k).all(|kk| r[kk * n + 2] == 0.0));
    b[5] = f32::INFINITY;
    assert_eq!(Precision::Int8.rounded(&b, k, n), Err(f32::INFINITY));
    assert_eq!(
        Matrix::pack_at(&b, k, n, Precision::Int8).unwrap_err(),
        f32::INFINITY
    );
}
