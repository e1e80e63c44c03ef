//! The arithmetic of an [`Mlp`](crate::Mlp)'s matrix products, chosen per net and decided per
//! product: parameters, gradients, Adam state and outputs are fp32 at every precision.

use std::sync::OnceLock;

use serde::{Deserialize, Serialize};

/// Precision of the matrix products (an engine setting, never part of a checkpoint).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// fp32 throughout: the reference arithmetic.
    #[default]
    F32,
    /// bf16 operands with fp32 accumulation, on the process's [`bf16_kernel`], for every
    /// product whose inner and output widths are both at least 16 (narrower ones, such as Q's
    /// 200 → 1 output layer, are faster in fp32); fp32 for the rest, and for everything on a
    /// CPU with neither kernel.
    Bf16,
    /// [`Precision::Bf16`] where the kernel is AMX, else [`Precision::F32`]: AVX512-BF16 is
    /// run only when asked for (see [`Bf16Kernel::Avx512`]).
    Auto,
}

impl Precision {
    /// The precision the engine runs: `Auto` decided for this process, the others as they are.
    pub fn resolve(self) -> Self {
        match self {
            Self::Auto if bf16_kernel() == Some(Bf16Kernel::Amx) => Self::Bf16,
            Self::Auto => Self::F32,
            other => other,
        }
    }
}

/// The kernel that multiplies a [`Precision::Bf16`] product's bf16 operands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bf16Kernel {
    /// Intel AMX tiles (TDPBF16PS): ~15× the fp32 path's rate on the product alone.
    Amx,
    /// AVX512-BF16 vectors (VDPBF16PS), on CPUs without AMX (AMD Zen 4 and later, Intel Cooper
    /// Lake): two products per fp32 lane and instruction, so at most 2× the fp32 path.
    Avx512,
}

/// Environment variable that caps the bf16 kernel of this process: `avx512` keeps it off AMX
/// (to test the vector kernel on an AMX CPU), `none` off both (every product fp32, as on a CPU
/// with neither). Unset or anything else: the fastest this CPU has. Read once, before the
/// first product.
pub const BF16_KERNEL_ENV: &str = "COADAPT_NN_BF16_KERNEL";

/// The kernel that runs [`Precision::Bf16`] products in this process, `None` where they run in
/// fp32: AMX where the CPU has AMX-BF16 and Linux granted the tile state, else AVX512-BF16
/// where the CPU has it, both capped by [`BF16_KERNEL_ENV`]. Decided once.
pub fn bf16_kernel() -> Option<Bf16Kernel> {
    static KERNEL: OnceLock<Option<Bf16Kernel>> = OnceLock::new();
    *KERNEL.get_or_init(|| match std::env::var(BF16_KERNEL_ENV).as_deref() {
        Ok("none") => None,
        Ok("avx512") => crate::bf16::detect(Bf16Kernel::Avx512),
        _ => crate::bf16::detect(Bf16Kernel::Amx),
    })
}
