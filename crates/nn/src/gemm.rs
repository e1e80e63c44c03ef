//! The only place that multiplies matrices. Callers describe operands as strided views, so a
//! transposed operand costs nothing; a GPU backend would replace this module alone.
//!
//! Backend: the `gemm` crate, single-threaded, with its AVX-512 kernels (chosen at run time by
//! CPU feature detection, so no `-C target-cpu` is needed). On the project's CPU it beat
//! `matrixmultiply` on every shape of the 3×200 nets: 136 vs 147 µs for 256×200·200×200
//! (~150 vs ~140 GFLOP/s), and 2.2 vs 19.5 µs for the 200→1 output layer of Q.

use crate::Matrix;

/// A read-only strided view: element `(r, c)` is `data[r * rs + c * cs]`.
#[derive(Clone, Copy)]
pub(crate) struct View<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

impl<'a> View<'a> {
    /// Row-major view of a contiguous `rows × cols` slice.
    pub(crate) fn new(data: &'a [f32], rows: usize, cols: usize) -> Self {
        assert!(data.len() >= rows * cols, "gemm view: slice too short");
        Self {
            data,
            rows,
            cols,
            rs: cols,
            cs: 1,
        }
    }

    /// Row-major view of a whole matrix.
    pub(crate) fn of(m: &'a Matrix) -> Self {
        Self::new(&m.data, m.rows, m.cols)
    }

    /// The transpose, by swapping strides.
    pub(crate) fn t(self) -> Self {
        Self {
            data: self.data,
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
        }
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
