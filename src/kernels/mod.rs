//! The numeric kernels of the forward pass, on f32 row-major slices.
//!
//! The weight products ([`Matrix::gemm`]) are written for this model's shapes: few rows (5 to 25
//! per sample, a few hundred for a batch) against weights 3 to 8192 deep and up to 2048 wide.
//! Weights are repacked once at load into 16-column panels, cut along `k` into blocks of [`KC`];
//! a register block (on AVX-512, up to 28 rows x 16 columns, or 12 rows x 32 for many rows) runs
//! down one panel block, so the weights stream from memory once per product however many rows
//! there are. Bias and ReLU are fused.
//!
//! **Determinism.** Every output element is `init` (the bias, or 0) followed by one fused
//! multiply-add per `k`, in ascending `k`; the accumulator is stored and reloaded between `k`
//! blocks, which does not change its value. Rows never mix, so how rows are grouped into register
//! blocks (which depends on the batch size) cannot change a result. All code paths (AVX-512,
//! AVX2+FMA, and the portable one, which uses `f32::mul_add`) do exactly this arithmetic, so they
//! agree to the bit; the path is chosen once per process ([`isa`]). The exception: an x86-64
//! build without FMA enabled at compile time (the default target) has the portable path
//! multiply and add separately ([`PORTABLE_FUSED`]); it is only chosen on CPUs without AVX2 and
//! FMA (or when `STPOTR_KERNELS=portable` forces it), and its results are deterministic but
//! differ from the other paths' in the last bits.
//!
//! The other kernels (LayerNorm, softmax, attention, [`exp`], [`tanh`]) are plain Rust with a
//! fixed operation order and no fused operations, so they too give the same bits on every path.
//!
//! Where things are: [`dispatch`] chooses the instruction set once per process; [`gemm`] packs
//! weights and drives the products; `simd` holds every `unsafe` SIMD register kernel (the only
//! file a reviewer of the intrinsics needs); [`pointwise`] the small kernels (LayerNorm, exp,
//! tanh, softmax, small unpacked products). The layers built on them ([`crate::model::dense`])
//! live beside their loader.

pub mod dispatch;
pub mod gemm;
pub mod pointwise;
mod simd;

pub(crate) use dispatch::with_avx2;
pub use dispatch::{isa, requested, Isa};
pub use gemm::{gemm_packed, pack_strided_into, Act, Matrix, PackedRef, Precision, KC, NR};
pub use pointwise::{
    add_assign, axpy, dot, exp, layer_norm, matmul, scale_shift_tanh, softmax, tanh, transpose,
    transpose_into,
};
pub use simd::PORTABLE_FUSED;

#[cfg(test)]
mod tests;
