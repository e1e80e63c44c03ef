//! The arithmetic of an [`Mlp`](crate::Mlp)'s matrix products, chosen per net and decided per
//! product: parameters, gradients, Adam state and outputs are fp32 at every precision.

use std::sync::OnceLock;

use crate::kernel_check::{self, KernelChoice};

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

impl Bf16Kernel {
    /// Its name in logs and run records: `AMX`, `AVX512-BF16`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Amx => "AMX",
            Self::Avx512 => "AVX512-BF16",
        }
    }
}

/// The kernel that runs [`Precision::Bf16`] products in this process, `None` where they run in
/// fp32: the fastest that this CPU offers (AMX where the CPU has AMX-BF16 and Linux granted the
/// tile state, else AVX512-BF16), capped by [`BF16_KERNEL_ENV`], that passed its check on
/// first use ([`bf16_choice`]). Decided once.
pub fn bf16_kernel() -> Option<Bf16Kernel> {
    bf16_choice().chosen
}

/// The process's bf16 kernel choice with what was offered and what failed its check; decided
/// once, before the first product. A kernel that fails is said once on stderr.
pub fn bf16_choice() -> &'static KernelChoice {
    static CHOICE: OnceLock<KernelChoice> = OnceLock::new();
    CHOICE.get_or_init(|| {
        let offered = match std::env::var(BF16_KERNEL_ENV).as_deref() {
            Ok("none") => Vec::new(),
            Ok("avx512") => crate::bf16::offered(Bf16Kernel::Avx512),
            _ => crate::bf16::offered(Bf16Kernel::Amx),
        };
        let choice = kernel_check::choose(&offered, &crate::bf16::matmul_on);
        for (kernel, why) in &choice.rejected {
            let next = choice.chosen.map_or("fp32", Bf16Kernel::name);
            eprintln!("coadapt-nn: the {} bf16 kernel failed its check on first use ({why}); bf16 products run on {next}", kernel.name());
        }
        choice
    })
}

/// The fp32 kernel the `gemm` crate runs on this CPU: AVX-512F where the CPU has it (this crate
/// enables gemm's `x86-v4`), else FMA (AVX2), else scalar — gemm 0.19's own order
/// (`init_gemm_fn`). Their sums are ordered differently, so fp32 results are bit-exact only
/// between runs on the same one.
pub fn fp32_kernel() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "avx512f";
        }
        if std::arch::is_x86_feature_detected!("fma") {
            return "fma";
        }
    }
    "scalar"
}
