//! bf16 products on Intel AMX tiles or AVX512-BF16 vectors (the kernels are C, `src/bf16.c`,
//! built by `build.rs` on x86-64 Linux): fp32 operands are rounded to bf16 and packed into the
//! tile layouts, which both kernels read; products accumulate in fp32, and results are written
//! as fp32. Padding and layout stay in here.

use std::cell::RefCell;

use crate::gemm::View;
use crate::precision::{Bf16Kernel, bf16_kernel};

/// Widths are padded to this many columns of fp32 results (one tile row, 64 bytes).
const TILE_COLS: usize = 16;
/// The inner width is padded to this many bf16 values (one tile row, 64 bytes).
const TILE_K: usize = 32;

/// 64 bytes, 64-byte aligned: one tile row; the packed operands are made of these, so every
/// row of a tile starts on a cache line (AMX loads and stores are slow otherwise).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Line([u8; 64]);

/// A right operand `b` (`k × n`) packed for the kernel: `k` padded to [`TILE_K`], `n` to
/// [`TILE_COLS`], pairs of consecutive rows interleaved (the layout TDPBF16PS reads).
#[derive(Clone, Debug, Default)]
pub(crate) struct PackedB {
    lines: Vec<Line>,
    k: usize,
    n: usize,
}

impl PackedB {
    /// Packs `b`, reusing the allocation.
    pub(crate) fn pack(&mut self, b: View<'_>) {
        let (kp, np) = (padded_k(b.rows), b.cols.next_multiple_of(TILE_COLS));
        resize_lines(&mut self.lines, kp / 2 * np * 4);
        (self.k, self.n) = (b.rows, b.cols);
        // SAFETY: `b` lies inside its slice (View::new checked it); `lines` holds the
        // `kp/2 × np` words written; only called once `enable` succeeded.
        unsafe {
            ffi::coadapt_amx_pack_b(b.data.as_ptr(), b.rs as isize, b.cs as isize, b.rows, b.cols, self.lines.as_mut_ptr().cast(), kp, np);
        }
    }
}

/// Scratch of one thread: the packed left operand, and the right one when it is packed per call.
#[derive(Default)]
struct Scratch {
    a: Vec<Line>,
    b: PackedB,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::default();
}

/// `c = a · b + beta · c` in bf16 with fp32 accumulation (`b` packed here).
pub(crate) fn matmul(a: View<'_>, b: View<'_>, beta: f32, c: &mut [f32]) {
    matmul_on(process_kernel(), a, b, beta, c);
}

/// [`matmul`] on `kernel`, which [`offered`] must have offered.
pub(crate) fn matmul_on(kernel: Bf16Kernel, a: View<'_>, b: View<'_>, beta: f32, c: &mut [f32]) {
    SCRATCH.with_borrow_mut(|s| {
        s.b.pack(b);
        multiply(kernel, &mut s.a, a, &s.b, beta, c);
    });
}

/// `c = a · b + beta · c` with `b` packed beforehand (once for many row blocks).
pub(crate) fn matmul_packed(a: View<'_>, b: &PackedB, beta: f32, c: &mut [f32]) {
    assert_eq!(c.len(), a.rows * b.n, "gemm: output has the wrong size");
    SCRATCH.with_borrow_mut(|s| multiply(process_kernel(), &mut s.a, a, b, beta, c));
}

/// The process's kernel: gemm sends a product here only when [`bf16_kernel`] found one.
fn process_kernel() -> Bf16Kernel {
    bf16_kernel().expect("a bf16 product without a bf16 kernel (gemm checks bf16_kernel)")
}

/// Packs `a` into `a_lines` and runs `kernel`: `c = a · b + beta · c`.
fn multiply(kernel: Bf16Kernel, a_lines: &mut Vec<Line>, a: View<'_>, b: &PackedB, beta: f32, c: &mut [f32]) {
    assert_eq!(a.cols, b.k, "gemm: inner dimensions differ");
    assert_eq!(c.len(), a.rows * b.n, "gemm: output has the wrong size");
    let (mp, kp, np) = (a.rows.next_multiple_of(TILE_COLS), padded_k(a.cols), b.n.next_multiple_of(TILE_COLS));
    resize_lines(a_lines, mp * kp * 2);
    let kernel = match kernel {
        Bf16Kernel::Amx => 0,
        Bf16Kernel::Avx512 => 1,
    };
    // SAFETY: `a` lies inside its slice; `a_lines` holds `mp × kp` bf16 and `b` its packed
    // `kp/2 × np` words (same `kp`: the inner widths agree); `c` holds `a.rows × b.n` values,
    // written with row stride `b.n`; `offered` found the kernel's instructions (and, for AMX,
    // Linux granted the tile state) before any product got here.
    unsafe {
        ffi::coadapt_amx_pack_a(a.data.as_ptr(), a.rs as isize, a.cs as isize, a.rows, a.cols, a_lines.as_mut_ptr().cast(), mp, kp);
        ffi::coadapt_bf16_matmul(kernel, a_lines.as_ptr().cast(), b.lines.as_ptr().cast(), a.rows, b.n, kp, np, c.as_mut_ptr(), b.n, beta);
    }
}

/// The inner width padded to whole tiles.
fn padded_k(k: usize) -> usize {
    k.next_multiple_of(TILE_K)
}

/// Makes `lines` hold `bytes` (a multiple of 64), reusing the allocation.
fn resize_lines(lines: &mut Vec<Line>, bytes: usize) {
    lines.resize(bytes / size_of::<Line>(), Line([0; 64]));
}

/// The kernels this CPU and OS can run, up to `cap`, fastest first (AMX, then AVX512-BF16);
/// asks Linux for the tile state before offering AMX. Each still has to pass its check
/// ([`crate::kernel_check`]) before a product runs on it.
pub(crate) fn offered(cap: Bf16Kernel) -> Vec<Bf16Kernel> {
    // SAFETY: a system call that changes no memory of ours.
    let amx = cap == Bf16Kernel::Amx && cpu_has_amx() && unsafe { ffi::coadapt_amx_enable() } == 0;
    let amx = amx.then_some(Bf16Kernel::Amx);
    amx.into_iter().chain(cpu_has_avx512_bf16().then_some(Bf16Kernel::Avx512)).collect()
}

/// AVX512-BF16 plus the AVX-512 subsets the packing and the vector kernel use.
#[cfg(bf16_kernels)]
fn cpu_has_avx512_bf16() -> bool {
    is_x86_feature_detected!("avx512f")
        && is_x86_feature_detected!("avx512bw")
        && is_x86_feature_detected!("avx512vl")
        && is_x86_feature_detected!("avx512bf16")
}

/// AMX-TILE and AMX-BF16 (CPUID leaf 7, EDX bits 24 and 22) beside [`cpu_has_avx512_bf16`].
#[cfg(bf16_kernels)]
fn cpu_has_amx() -> bool {
    cpu_has_avx512_bf16() && {
        // CPUID leaf 7 exists on every CPU with AVX-512, checked first.
        let edx = std::arch::x86_64::__cpuid_count(7, 0).edx;
        edx & (1 << 22) != 0 && edx & (1 << 24) != 0
    }
}

#[cfg(not(bf16_kernels))]
fn cpu_has_avx512_bf16() -> bool {
    false
}

#[cfg(not(bf16_kernels))]
fn cpu_has_amx() -> bool {
    false
}

/// Built without the kernels: `offered` offers none, so no product ever calls these.
#[cfg(not(bf16_kernels))]
#[allow(clippy::too_many_arguments)]
mod ffi {
    const ABSENT: &str = "the bf16 kernels were not built";
    pub unsafe fn coadapt_amx_enable() -> i32 {
        -1
    }
    pub unsafe fn coadapt_amx_pack_a(_: *const f32, _: isize, _: isize, _: usize, _: usize, _: *mut u16, _: usize, _: usize) {
        unreachable!("{ABSENT}")
    }
    pub unsafe fn coadapt_amx_pack_b(_: *const f32, _: isize, _: isize, _: usize, _: usize, _: *mut u32, _: usize, _: usize) {
        unreachable!("{ABSENT}")
    }
    pub unsafe fn coadapt_bf16_matmul(
        _: i32,
        _: *const u16,
        _: *const u32,
        _: usize,
        _: usize,
        _: usize,
        _: usize,
        _: *mut f32,
        _: usize,
        _: f32,
    ) {
        unreachable!("{ABSENT}")
    }
}

#[cfg(bf16_kernels)]
mod ffi {
    unsafe extern "C" {
        pub fn coadapt_amx_enable() -> i32;
        pub fn coadapt_amx_pack_a(src: *const f32, rs: isize, cs: isize, m: usize, k: usize, dst: *mut u16, mp: usize, kp: usize);
        pub fn coadapt_amx_pack_b(src: *const f32, rs: isize, cs: isize, k: usize, n: usize, dst: *mut u32, kp: usize, np: usize);
        /// `kernel` 0 is AMX, 1 AVX512-BF16.
        pub fn coadapt_bf16_matmul(
            kernel: i32,
            a: *const u16,
            b: *const u32,
            m: usize,
            n: usize,
            kp: usize,
            np: usize,
            c: *mut f32,
            ldc: usize,
            beta: f32,
        );
    }
}
