//! Builds the bf16 kernels (`src/bf16.c`: AMX and AVX512-BF16) on x86-64 Linux and sets
//! `cfg(bf16_kernels)`; elsewhere, or with a C compiler that lacks the flags, the crate builds
//! without them and every product runs in fp32.

use std::env;

fn main() {
    println!("cargo::rustc-check-cfg=cfg(bf16_kernels)");
    println!("cargo::rerun-if-changed=src/bf16.c");
    let target = |key| env::var(key).unwrap_or_default();
    if target("CARGO_CFG_TARGET_ARCH") != "x86_64" || target("CARGO_CFG_TARGET_OS") != "linux" {
        return;
    }
    let mut build = cc::Build::new();
    build.file("src/bf16.c").opt_level(3);
    // The whole file runs only after run-time detection, so it may use these everywhere.
    for flag in ["-mavx512f", "-mavx512bw", "-mavx512vl", "-mavx512bf16", "-mamx-tile", "-mamx-bf16"] {
        build.flag(flag);
    }
    match build.try_compile("coadapt_bf16") {
        Ok(()) => println!("cargo::rustc-cfg=bf16_kernels"),
        Err(e) => {
            println!("cargo::warning=coadapt-nn without the bf16 kernels (bf16 runs as fp32): {e}")
        }
    }
}
