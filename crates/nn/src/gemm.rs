//! The only place that multiplies matrices. Callers describe operands as strided views, so a
//! transposed operand costs nothing; a GPU backend would replace this module alone.
//!
//! Backends, chosen per product at run time ([`matmul_at`]):
//! - fp32: the `gemm` crate, single-threaded, with its AVX-512 kernels (chosen at run time by
//!   CPU feature detection, so no `-C target-cpu` is needed). On the project's CPU it beat
//!   `matrixmultiply` on every shape of the 3×200 nets: 136 vs 147 µs for 256×200·200×200
//!   (~150 vs ~140 GFLOP/s), and 2.2 vs 19.5 µs for the 200→1 output layer of Q.
//! - bf16 on AMX or AVX512-BF16 (`crate::bf16`, see [`bf16_kernel`]), for nets at
//!   [`Precision::Bf16`]: operands rounded to bf16 and packed per product (a layer's weights
//!   once per weight change, see [`Prepared`]), fp32 accumulation and fp32 results.

use crate::Matrix;
use crate::bf16::{self, PackedB};
use crate::precision::{Precision, bf16_kernel};

/// A read-only strided view: element `(r, c)` is `data[r * rs + c * cs]`.
#[derive(Clone, Copy)]
pub(crate) struct View<'a> {
    pub(crate) data: &'a [f32],
    pub(crate) rows: usize,
    pub(crate) cols: usize,
    pub(crate) rs: usize,
    pub(crate) cs: usize,
}

impl<'a> View<'a> {
    /// Row-major view of a contiguous `rows × cols` slice.
    pub(crate) fn new(data: &'a [f32], rows: usize, cols: usize) -> Self {
        assert!(data.len() >= rows * cols, "gemm view: slice too short");
        Self { data, rows, cols, rs: cols, cs: 1 }
    }

    /// Row-major view of a whole matrix.
    pub(crate) fn of(m: &'a Matrix) -> Self {
        Self::new(&m.data, m.rows, m.cols)
    }

    /// The transpose, by swapping strides.
    pub(crate) fn t(self) -> Self {
        Self { data: self.data, rows: self.cols, cols: self.rows, rs: self.cs, cs: self.rs }
    }

    /// Element `(r, c)`.
    #[cfg(test)]
    pub(crate) fn at(&self, r: usize, c: usize) -> f32 {
        self.data[r * self.rs + c * self.cs]
    }
}

/// `c = a · b + beta · c`, where `c` is a contiguous row-major `a.rows × b.cols` slice.
/// With `beta == 0` the old contents of `c` are ignored (even NaN).
pub(crate) fn matmul(a: View<'_>, b: View<'_>, beta: f32, c: &mut [f32]) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    assert_eq!(k, b.rows, "gemm: inner dimensions differ");
    assert_eq!(c.len(), m * n, "gemm: output has the wrong size");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        // An empty sum (e.g. a gradient over zero rows): only the scaling of `c` remains.
        c.iter_mut().for_each(|v| *v *= beta);
        return;
    }
    // SAFETY: every element the product reads lies inside its slice (`View::new` checked
    // `rows × cols` fits and transposing keeps that), `c` holds exactly `m × n` values, and the
    // output does not alias the inputs (it is borrowed mutably).
    unsafe {
        // gemm's convention: dst = alpha · dst + beta · lhs · rhs (dst read only if asked).
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            beta != 0.0,
            a.data.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.data.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            beta,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// Products narrower than this in the inner or the output width stay fp32 at every precision:
/// there the tile padding costs more than bf16 gains (Q's 200 → 1 output layer, the policy's
/// 12 outputs, the gradients through them).
const MIN_BF16_WIDTH: usize = 16;

/// Whether a product of inner width `k` and output width `n` runs in bf16 at `precision`. It
/// does not depend on the row count, so a row's result never depends on the batch around it.
fn takes_bf16(precision: Precision, k: usize, n: usize) -> bool {
    precision == Precision::Bf16 && k >= MIN_BF16_WIDTH && n >= MIN_BF16_WIDTH && bf16_kernel().is_some()
}

/// [`matmul`] at `precision`: in bf16 where [`Precision::Bf16`] says so, else in fp32.
pub(crate) fn matmul_at(precision: Precision, a: View<'_>, b: View<'_>, beta: f32, c: &mut [f32]) {
    if takes_bf16(precision, a.cols, b.cols) {
        bf16::matmul(a, b, beta, c);
    } else {
        matmul(a, b, beta, c);
    }
}

/// The right operand of many products `a · b` with the same `b` (a layer's weights over the
/// row blocks and the passes between two weight changes), packed once when they run in bf16.
#[derive(Clone, Debug, Default)]
pub(crate) struct Prepared {
    /// `b` packed for the bf16 kernel; `None` when the products run in fp32.
    packed: Option<PackedB>,
}

impl Prepared {
    /// Prepares `b` for products at `precision`, reusing the allocation.
    pub(crate) fn prepare(&mut self, precision: Precision, b: View<'_>) {
        if takes_bf16(precision, b.rows, b.cols) {
            self.packed.get_or_insert_default().pack(b);
        } else {
            self.packed = None;
        }
    }

    /// `c = a · b + beta · c`, where `b` is the operand last given to [`Prepared::prepare`].
    pub(crate) fn matmul(&self, a: View<'_>, b: View<'_>, beta: f32, c: &mut [f32]) {
        match &self.packed {
            Some(packed) => bf16::matmul_packed(a, packed, beta, c),
            None => matmul(a, b, beta, c),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::precision::Bf16Kernel;

    /// Round to nearest even at bf16 (the kernel's rounding; no denormals or NaN here).
    fn bf16(v: f32) -> f64 {
        let bits = v.to_bits();
        f64::from(f32::from_bits((bits + 0x7fff + ((bits >> 16) & 1)) & 0xffff_0000))
    }

    fn values(n: usize, seed: u32) -> Vec<f32> {
        (0..n as u32).map(|i| ((i.wrapping_mul(2_654_435_761) ^ seed) % 2001) as f32 / 1000.0 - 1.0).collect()
    }

    /// Whether this CPU has `kernel` (the check on first use aside: this test checks it itself).
    fn here(kernel: Bf16Kernel) -> bool {
        bf16::offered(Bf16Kernel::Amx).contains(&kernel)
    }

    /// Says, where CI's log shows it (a write to the stderr handle is not captured by the test
    /// harness, as `eprintln!` is), that a kernel's accuracy test did not run on this CPU.
    fn not_run(kernel: Bf16Kernel) {
        use std::io::Write;
        let line = format!("NOT RUN: the {} bf16 kernel's accuracy test: this CPU lacks the kernel\n", kernel.name());
        let _ = std::io::stderr().write_all(line.as_bytes());
    }

    /// Every packing path (plain operands, and transposed ones, which pack by columns; widths
    /// that are no multiple of a tile, rows that are no multiple of 16) and both `beta`s give
    /// the exact product of the bf16-rounded operands, up to fp32 summation: no kernel adds an
    /// error of its own.
    /// On AMX, where the CPU has it; said in CI's log where it does not.
    #[test]
    #[cfg_attr(not(bf16_kernels), ignore = "built without the bf16 kernels (no x86-64 Linux C compiler with their flags)")]
    fn amx_products_equal_the_product_of_rounded_operands() {
        if here(Bf16Kernel::Amx) { check_kernel(Bf16Kernel::Amx) } else { not_run(Bf16Kernel::Amx) }
    }

    /// On AVX512-BF16, where the CPU has it (AMX CPUs have it too); said where it does not.
    #[test]
    #[cfg_attr(not(bf16_kernels), ignore = "built without the bf16 kernels (no x86-64 Linux C compiler with their flags)")]
    fn avx512_bf16_products_equal_the_product_of_rounded_operands() {
        if here(Bf16Kernel::Avx512) { check_kernel(Bf16Kernel::Avx512) } else { not_run(Bf16Kernel::Avx512) }
    }

    fn check_kernel(kernel: Bf16Kernel) {
        for (m, k, n) in [(37, 29, 45), (16, 16, 16), (256, 200, 200), (3, 70, 33), (9, 40, 20)] {
            let (a, b) = (values(m * k, 1), values(k * n, 2));
            // a as itself and as the transpose of a k × m matrix; b likewise.
            let a_t: Vec<f32> = (0..k * m).map(|i| a[(i % m) * k + i / m]).collect();
            let b_t: Vec<f32> = (0..n * k).map(|i| b[(i % k) * n + i / k]).collect();
            let views = [(View::new(&a, m, k), View::new(&b, k, n)), (View::new(&a_t, k, m).t(), View::new(&b_t, n, k).t())];
            for (va, vb) in views {
                for beta in [0.0, 1.0] {
                    let old = values(m * n, 3);
                    let mut c = if beta == 0.0 { vec![f32::NAN; m * n] } else { old.clone() };
                    bf16::matmul_on(kernel, va, vb, beta, &mut c);
                    for i in 0..m {
                        for j in 0..n {
                            let (mut exact, mut size) = (0.0, 0.0);
                            for p in 0..k {
                                let t = bf16(a[i * k + p]) * bf16(b[p * n + j]);
                                exact += t;
                                size += t.abs();
                            }
                            exact += f64::from(beta * old[i * n + j]);
                            let got = f64::from(c[i * n + j]);
                            assert!(
                                (got - exact).abs() <= 1e-6 * (size + 1.0),
                                "{kernel:?} {m}x{k}x{n} beta {beta} ({i}, {j}): {got} vs {exact}"
                            );
                        }
                    }
                }
            }
        }
    }

    /// Products narrower than a tile in the inner or output width stay fp32 bit for bit.
    #[test]
    fn narrow_products_stay_fp32() {
        for (m, k, n) in [(64, 200, 1), (64, 12, 200), (64, 200, 15)] {
            let (a, b) = (values(m * k, 4), values(k * n, 5));
            let (mut c16, mut c32) = (vec![0.0; m * n], vec![0.0; m * n]);
            matmul_at(Precision::Bf16, View::new(&a, m, k), View::new(&b, k, n), 0.0, &mut c16);
            matmul(View::new(&a, m, k), View::new(&b, k, n), 0.0, &mut c32);
            assert_eq!(c16, c32, "{m}x{k}x{n}");
        }
    }
}
