//! Trust no kernel this CPU has not checked: before a process's first bf16 product, every bf16
//! kernel the CPU offers multiplies a few edge shapes and its result is compared with the fp32
//! product of the same operands. A kernel that fails is never used: the process falls back to
//! the next one (AMX → AVX512-BF16 → fp32), says so once on stderr, and records why
//! ([`KernelChoice`], which a run writes next to its results).
//!
//! The shapes are the ones a layout or padding error shows in: M, N and K that are no multiple
//! of 16, an odd K, a transposed operand, `beta = 1` (accumulating into C) and `beta = 0` over a
//! C full of NaN (which must be overwritten), and a NaN in an input, which must come out where
//! fp32 puts it (its row of C) and nowhere else.

use crate::gemm::View;
use crate::precision::Bf16Kernel;

/// `c = a · b + beta · c` on a given kernel (the real one, or a test's stand-in).
pub type Multiply<'a> = &'a dyn Fn(Bf16Kernel, View<'_>, View<'_>, f32, &mut [f32]);

/// (M, K, N) of the checked products.
const SHAPES: [(usize, usize, usize); 3] = [(17, 33, 19), (5, 7, 21), (33, 70, 16)];

/// The row of A (of the second shape) that holds a NaN in the NaN case.
const NAN_ROW: usize = 1;

/// What a process chose for its bf16 products, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct KernelChoice {
    /// The kernels this CPU (and [`crate::BF16_KERNEL_ENV`]) offered, fastest first.
    pub offered: Vec<Bf16Kernel>,
    /// Those that failed their check, each with the first mismatch.
    pub rejected: Vec<(Bf16Kernel, String)>,
    /// The kernel that passed, fastest first; `None`: bf16 products run in fp32.
    pub chosen: Option<Bf16Kernel>,
}

/// Checks `offered` in order with `multiply` and keeps the first that passes.
pub fn choose(offered: &[Bf16Kernel], multiply: Multiply<'_>) -> KernelChoice {
    let mut rejected = Vec::new();
    for &kernel in offered {
        match check(kernel, multiply) {
            Ok(()) => return KernelChoice { offered: offered.to_vec(), rejected, chosen: Some(kernel) },
            Err(why) => rejected.push((kernel, why)),
        }
    }
    KernelChoice { offered: offered.to_vec(), rejected, chosen: None }
}

/// The largest error of a bf16 product against fp32 on operands whose |a|·|b| terms (and
/// |beta·c|) sum to `size`, with inner width `k`: each operand rounds to bf16 with a relative
/// error of at most 2⁻⁹, so a product term by at most 2⁻⁸ + 2⁻¹⁸; both sums round in fp32,
/// by at most (k + 1)·2⁻²⁴ each (γ bound, with slack: 2⁻²³). Anything beyond is not rounding.
pub fn tolerance(k: usize, size: f64) -> f64 {
    (2f64.powi(-8) + 2f64.powi(-17) + (k as f64 + 1.0) * 2f64.powi(-23)) * size + f64::from(f32::MIN_POSITIVE)
}

/// Checks one kernel on every shape, both betas, both layouts of the operands, and the NaN
/// case; the first mismatch, described.
pub fn check(kernel: Bf16Kernel, multiply: Multiply<'_>) -> Result<(), String> {
    for (m, k, n) in SHAPES {
        let (a, b) = (values(m * k, 1), values(k * n, 2));
        compare(kernel, multiply, (m, k, n), &a, &b, false)?;
        compare(kernel, multiply, (m, k, n), &a, &b, true)?;
    }
    let (m, k, n) = SHAPES[1];
    let (mut a, b) = (values(m * k, 3), values(k * n, 4));
    a[NAN_ROW * k + k / 2] = f32::NAN;
    compare(kernel, multiply, (m, k, n), &a, &b, false)
}

/// `kernel`'s `a · b + beta · c` (a and b as given, or `transposed`: each read through the
/// transpose of its transpose, as the packing's column path reads them) against fp32 in f64,
/// for beta 0 (over NaN) and 1.
fn compare(
    kernel: Bf16Kernel,
    multiply: Multiply<'_>,
    (m, k, n): (usize, usize, usize),
    a: &[f32],
    b: &[f32],
    transposed: bool,
) -> Result<(), String> {
    // The transposed copies only where they are read.
    let (a_t, b_t): (Vec<f32>, Vec<f32>) = if transposed {
        ((0..k * m).map(|i| a[(i % m) * k + i / m]).collect(), (0..n * k).map(|i| b[(i % k) * n + i / k]).collect())
    } else {
        (Vec::new(), Vec::new())
    };
    let (va, vb) =
        if transposed { (View::new(&a_t, k, m).t(), View::new(&b_t, n, k).t()) } else { (View::new(a, m, k), View::new(b, k, n)) };
    for beta in [0.0, 1.0] {
        let old = values(m * n, 5);
        let mut c = if beta == 0.0 { vec![f32::NAN; m * n] } else { old.clone() };
        multiply(kernel, va, vb, beta, &mut c);
        for i in 0..m {
            for j in 0..n {
                let terms = (0..k).map(|p| f64::from(a[i * k + p]) * f64::from(b[p * n + j]));
                let exact = terms.clone().sum::<f64>() + f64::from(beta * old[i * n + j]);
                let size = terms.map(f64::abs).sum::<f64>() + f64::from((beta * old[i * n + j]).abs());
                let got = f64::from(c[i * n + j]);
                let at = || format!("{m}×{k}×{n}{}, beta {beta}, c[{i}][{j}]", if transposed { " (transposed)" } else { "" });
                if exact.is_nan() != got.is_nan() {
                    return Err(format!("{}: {got} where fp32 gives {exact}", at()));
                }
                if !exact.is_nan() && (got - exact).abs() > tolerance(k, size) {
                    return Err(format!("{}: {got} against fp32's {exact} (bf16 rounding allows ±{:.3e})", at(), tolerance(k, size)));
                }
            }
        }
    }
    Ok(())
}

/// Deterministic values in [-1, 1] (no two neighbours alike).
fn values(n: usize, seed: u32) -> Vec<f32> {
    (0..n as u32).map(|i| ((i.wrapping_mul(2_654_435_761) ^ seed) % 2001) as f32 / 1000.0 - 1.0).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Round to nearest even at bf16, NaN kept (what a correct kernel does to its operands).
    fn bf16(v: f32) -> f32 {
        if v.is_nan() {
            return v;
        }
        let bits = v.to_bits();
        f32::from_bits((bits + 0x7fff + ((bits >> 16) & 1)) & 0xffff_0000)
    }

    /// A correct bf16 kernel on any CPU: the fp32 product of the bf16-rounded operands.
    fn sound(_: Bf16Kernel, a: View<'_>, b: View<'_>, beta: f32, c: &mut [f32]) {
        for i in 0..a.rows {
            for j in 0..b.cols {
                let sum: f32 = (0..a.cols).map(|p| bf16(a.at(i, p)) * bf16(b.at(p, j))).sum();
                c[i * b.cols + j] = sum + if beta == 0.0 { 0.0 } else { beta * c[i * b.cols + j] };
            }
        }
    }

    /// The test-only hook of issue 29: a kernel whose result is forced wrong (here the AMX one,
    /// off by 1 in one element of one shape, where bf16 rounding allows ±0.07: a layout error
    /// is of the order of Σ|a||b|, ~17 here) is rejected with the place it went wrong, and the
    /// process falls back to the next kernel, which passes.
    #[test]
    fn a_kernel_with_a_wrong_result_is_rejected_and_the_next_one_chosen() {
        let wrong_amx = |kernel: Bf16Kernel, a: View<'_>, b: View<'_>, beta: f32, c: &mut [f32]| {
            sound(kernel, a, b, beta, c);
            if kernel == Bf16Kernel::Amx && a.rows == 33 {
                c[40] += 1.0;
            }
        };
        let choice = choose(&[Bf16Kernel::Amx, Bf16Kernel::Avx512], &wrong_amx);
        assert_eq!(choice.chosen, Some(Bf16Kernel::Avx512));
        assert_eq!(choice.rejected.len(), 1);
        let (kernel, why) = &choice.rejected[0];
        assert_eq!(*kernel, Bf16Kernel::Amx);
        assert!(why.starts_with("33×70×16, beta 0, c[2][8]"), "{why}");
    }

    /// A sound kernel passes (the tolerance holds bf16 rounding), so every kernel is kept
    /// that should be; with every kernel failing, none is chosen: fp32.
    #[test]
    fn a_sound_kernel_passes_and_failing_ones_leave_fp32() {
        assert_eq!(choose(&[Bf16Kernel::Amx], &sound).chosen, Some(Bf16Kernel::Amx));
        let truncating = |kernel: Bf16Kernel, a: View<'_>, b: View<'_>, beta: f32, c: &mut [f32]| {
            sound(kernel, a, b, beta, c);
            c.iter_mut().for_each(|v| *v = (*v * 4.0).trunc() / 4.0);
        };
        let choice = choose(&[Bf16Kernel::Amx, Bf16Kernel::Avx512], &truncating);
        assert_eq!(choice.chosen, None);
        assert_eq!(choice.rejected.len(), 2);
    }

    /// Each kind of error the check exists for is caught: a NaN turned into a number (a
    /// rounding that adds its bias to a NaN's bits), a `beta = 0` that reads the old C, a
    /// `beta = 1` that drops it, and a padded row written past the end.
    #[test]
    fn each_kind_of_kernel_error_is_caught() {
        let nan_to_zero = |k: Bf16Kernel, a: View<'_>, b: View<'_>, beta: f32, c: &mut [f32]| {
            sound(k, a, b, beta, c);
            c.iter_mut().filter(|v| v.is_nan()).for_each(|v| *v = 0.0);
        };
        let reads_old = |k: Bf16Kernel, a: View<'_>, b: View<'_>, beta: f32, c: &mut [f32]| {
            let old = c.to_vec();
            sound(k, a, b, 1.0, c);
            if beta == 0.0 {
                c.iter_mut().zip(old).filter(|(_, o)| !o.is_nan()).for_each(|(v, o)| *v += o);
            }
        };
        let drops_old = |k: Bf16Kernel, a: View<'_>, b: View<'_>, _beta: f32, c: &mut [f32]| sound(k, a, b, 0.0, c);
        let shifted_row = |k: Bf16Kernel, a: View<'_>, b: View<'_>, beta: f32, c: &mut [f32]| {
            sound(k, a, b, beta, c);
            if !a.rows.is_multiple_of(16) {
                let n = b.cols;
                c.copy_within(0..n, (a.rows - 1) * n); // the last row overwritten by the first
            }
        };
        for (name, kernel) in
            [("nan", &nan_to_zero as Multiply<'_>), ("beta 0", &reads_old), ("beta 1", &drops_old), ("rows", &shifted_row)]
        {
            assert!(check(Bf16Kernel::Avx512, kernel).is_err(), "{name}: a wrong kernel passed");
        }
    }

    /// Every real kernel this CPU offers passes its own first-use check, so none is rejected
    /// for rounding; said in CI's log where the CPU offers none.
    #[test]
    fn the_kernels_this_cpu_offers_pass_their_check() {
        let offered = crate::bf16::offered(Bf16Kernel::Amx);
        for &kernel in &offered {
            assert_eq!(check(kernel, &crate::bf16::matmul_on), Ok(()), "{}", kernel.name());
        }
        if offered.is_empty() {
            use std::io::Write;
            let _ = std::io::stderr().write_all(b"NOT RUN: the bf16 kernels' first-use check on real kernels: this CPU offers none\n");
        }
    }

    #[test]
    fn the_tolerance_is_bf16_rounding_and_no_more() {
        // One product term of size 1 with k = 1: 2^-8 + 2^-17 + 2 · 2^-23 and a denormal.
        let t = tolerance(1, 1.0);
        assert!(t > 2f64.powi(-8) && t < 2f64.powi(-8) * 1.01, "{t}");
    }
}
