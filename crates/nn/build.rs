//! Builds the AMX kernel (`src/amx.c`) on x86-64 Linux and sets `cfg(amx_kernel)`; elsewhere,
//! or with a C compiler that lacks the AMX flags, the crate builds without it and every product
//! runs in fp32.

use std::env;

fn main() {
    println!("cargo::rustc-check-cfg=cfg(amx_kernel)");
    println!("cargo::rerun-if-changed=src/amx.c");
    let target = |key| env::var(key).unwrap_or_default();
    if target("CARGO_CFG_TARGET_ARCH") != "x86_64" || target("CARGO_CFG_TARGET_OS") != "linux" {
        return;
    }
    let mut build = cc::Build::new();
    build.file("src/amx.c").opt_level(3);
    // The whole file runs only after run-time detection, so it may use these everywhere.
    for flag in ["-mavx512f", "-mavx512bw", "-mavx512vl", "-mavx512bf16", "-mamx-tile", "-mamx-bf16"] {
        build.flag(flag);
    }
    match build.try_compile("coadapt_amx") {
        Ok(()) => println!("cargo::rustc-cfg=amx_kernel"),
        Err(e) => {
            println!("cargo::warning=coadapt-nn without the AMX kernel (bf16 runs as fp32): {e}")
        }
    }
}
