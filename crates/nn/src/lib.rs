//! coadapt-nn: a small, fused MLP engine for the fixed architectures of coadapt.
//!
//! What it has, and nothing more: dense ReLU stacks ([`Mlp`]) with a forward pass that records what
//! backprop needs ([`Tape`]), a hand-derived backward pass that accumulates [`Grads`], inference
//! ([`Mlp::predict`]) over large batches, Monte-Carlo dropout with one mask per pass
//! ([`DropoutMasks`]), torch-exact [`Adam`], and safetensors checkpoints.
//!
//! All matrices are row-major `f32`, one sample per row. The matrix products go through one small
//! internal module (`gemm`), so a GPU backend could replace it without touching callers.
//!
//! Every type is `Send + Sync`: callers run independent nets in parallel (Q1 ∥ Q2, individual ∥
//! population) with `rayon::join`; the engine itself stays single-threaded for small batches.

mod adam;
mod dropout;
mod error;
mod gemm;
mod io;
mod matrix;
mod mlp;

pub use adam::Adam;
pub use dropout::{DropoutMasks, DropoutSpec};
pub use error::NnError;
pub use io::{
    NamedTensor, TensorMap, from_safetensors_bytes, load_safetensors, save_safetensors,
    to_safetensors_bytes,
};
pub use matrix::Matrix;
pub use mlp::{Grads, Linear, Mlp, MlpSpec, Tape};
