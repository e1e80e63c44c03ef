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
    /// bf16 operands with fp32 accumulation on AMX for every product whose inner and output
    /// widths are both at least 16 (narrower ones, such as Q's 200 → 1 output layer, are faster
    /// in fp32); fp32 for the rest, and for everything on a CPU without AMX.
    Bf16,
    /// [`Precision::Bf16`] where [`amx_available`], else [`Precision::F32`].
    Auto,
}

impl Precision {
    /// The precision the engine runs: `Auto` decided for this process, the others as they are.
    pub fn resolve(self) -> Self {
        match self {
            Self::Auto if amx_available() => Self::Bf16,
            Self::Auto => Self::F32,
            other => other,
        }
    }
}

/// Environment variable that, when set (to anything), keeps this process off AMX: every
/// product runs in fp32, as on a CPU without AMX. Read once, before the first product.
pub const NO_AMX_ENV: &str = "COADAPT_NN_NO_AMX";

/// Whether [`Precision::Bf16`] products run in bf16 in this process: the CPU has AMX-BF16 and
/// AVX512-BF16, Linux granted the tile state, and [`NO_AMX_ENV`] is unset. Decided once.
pub fn amx_available() -> bool {
    static AVAILABLE: OnceLock<bool> = OnceLock::new();
    *AVAILABLE.get_or_init(|| std::env::var_os(NO_AMX_ENV).is_none() && crate::amx::enable())
}
