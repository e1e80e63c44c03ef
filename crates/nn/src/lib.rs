//! coadapt-nn: a small, fused MLP engine for the fixed architectures of coadapt.
//!
//! What it has, and nothing more: dense ReLU stacks ([`Mlp`]) with a forward pass that records what
//! backprop needs ([`Tape`]), a hand-derived backward pass that accumulates [`Grads`], inference
//! ([`Mlp::predict`]) over large batches, Monte-Carlo dropout with one mask per pass
//! ([`DropoutMasks`]), concrete dropout with learned per-layer rates ([`ConcreteDropout`]),
//! torch-exact [`Adam`], and safetensors checkpoints.
//!
//! All matrices are row-major `f32`, one sample per row. The matrix products go through one small
//! internal module (`gemm`), so a GPU backend could replace it without touching callers. It uses
//! the `gemm` crate with its AVX-512 kernels chosen at run time, or, for a net at
//! [`Precision::Bf16`] on a CPU with AMX or AVX512-BF16, a small C kernel that multiplies bf16
//! operands with fp32 accumulation (weights, gradients and outputs stay fp32); bias, ReLU and the dropout mask
//! are applied in one pass over each product's output, and every buffer lives in a [`Tape`] or
//! [`Grads`], so steady-state training allocates nothing.
//!
//! Every type is `Send + Sync`: callers run independent nets in parallel (Q1 ∥ Q2, individual ∥
//! population) with `rayon::join`; the engine itself is single-threaded per call, except
//! [`Mlp::predict_par`], which splits a large inference batch by rows.
//!
//! ```
//! use coadapt_nn::{Adam, Grads, Matrix, Mlp, MlpSpec, Tape};
//! use rand::SeedableRng;
//!
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
//! let mut q = Mlp::new(&MlpSpec::rlkit(29, vec![200; 3], 1), &mut rng);
//! let mut adam = Adam::new(&q, 3e-4);
//! let (mut tape, mut grads) = (Tape::new(), Grads::zeros_like(&q));
//! let x = Matrix::zeros(256, 29);
//! let out = q.forward(&x, None, &mut tape);
//! let grad_out = Matrix::from_vec(256, 1, out.data.iter().map(|v| 2.0 * v / 256.0).collect()); // d mean(q²)
//! grads.zero();
//! q.backward(&tape, &grad_out, &mut grads, None);
//! grads.clamp(1.0);
//! adam.step(&mut q, &grads);
//! ```
#![warn(missing_docs)]

mod adam;
mod bf16;
mod concrete;
mod dropout;
mod error;
mod gemm;
mod io;
mod kernel_check;
mod matrix;
mod mlp;
mod precision;

pub use adam::{Adam, FlatAdam};
pub use concrete::{ConcreteDropout, ConcreteSpec, RelaxedMasks};
pub use dropout::{DropoutMasks, DropoutRates, DropoutSpec};
pub use error::NnError;
pub use io::{NamedTensor, TensorMap, from_safetensors_bytes, load_safetensors, save_safetensors, to_safetensors_bytes};
pub use kernel_check::KernelChoice;
pub use matrix::Matrix;
pub use mlp::{Grads, Linear, Mlp, MlpSpec, PAR_MIN_ROWS, Tape};
pub use precision::{BF16_KERNEL_ENV, Bf16Kernel, Precision, bf16_choice, bf16_kernel, fp32_kernel};
