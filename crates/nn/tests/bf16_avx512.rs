//! `COADAPT_NN_BF16_KERNEL=avx512` keeps a process off AMX: on a CPU with AVX512-BF16 its bf16
//! products run on the vector kernel (so an AMX machine tests both kernels), `Auto` stays fp32,
//! and a CPU without AVX512-BF16 falls back to fp32 instead of faulting (the vector kernel's
//! results are checked in `src/gemm.rs`, on every kernel the CPU has). Its own test binary:
//! the switch is read once per process.

use coadapt_nn::{BF16_KERNEL_ENV, Bf16Kernel, Precision, bf16_kernel};

#[test]
fn the_avx512_cap_chooses_the_vector_kernel_where_the_cpu_has_it() {
    // SAFETY: the only test of this binary, run before any thread of ours reads the environment.
    unsafe { std::env::set_var(BF16_KERNEL_ENV, "avx512") };
    // build.rs sets `bf16_kernels` for every target of the crate, this test included: a build
    // without the kernels (a C compiler without the AVX-512 flags) has none at all.
    let has_it = cfg!(bf16_kernels) && cpu_has_avx512_bf16();
    assert_eq!(bf16_kernel(), has_it.then_some(Bf16Kernel::Avx512), "under the avx512 cap");
    assert_eq!(Precision::Auto.resolve(), Precision::F32, "Auto runs bf16 on AMX only");
}

#[cfg(target_arch = "x86_64")]
fn cpu_has_avx512_bf16() -> bool {
    is_x86_feature_detected!("avx512f")
        && is_x86_feature_detected!("avx512bw")
        && is_x86_feature_detected!("avx512vl")
        && is_x86_feature_detected!("avx512bf16")
}

#[cfg(not(target_arch = "x86_64"))]
fn cpu_has_avx512_bf16() -> bool {
    false
}
