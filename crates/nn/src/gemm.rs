//! The only place that multiplies matrices. Callers describe operands as strided views, so a
//! transposed operand costs nothing; a GPU backend would replace this module alone.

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
        c.iter_mut().for_each(|v| *v *= beta);
        return;
    }
    #[cfg(feature = "gemm-crate")]
    unsafe {
        gemm::gemm(
            m, n, k, c.as_mut_ptr(), 1, n as isize, beta != 0.0,
            a.data.as_ptr(), a.cs as isize, a.rs as isize,
            b.data.as_ptr(), b.cs as isize, b.rs as isize,
            beta, 1.0, false, false, false, gemm::Parallelism::None,
        );
    }
    #[cfg(not(feature = "gemm-crate"))]
    // The views were checked to lie inside their slices (new() and the asserts above), which is
    // all sgemm's raw-pointer contract needs.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.data.as_ptr(),
            a.rs as isize,
            a.cs as isize,
            b.data.as_ptr(),
            b.rs as isize,
            b.cs as isize,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}
