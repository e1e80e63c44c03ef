//! A plain row-major `f32` matrix.

use serde::{Deserialize, Serialize};

/// Row-major `f32` matrix: element `(r, c)` is `data[r * cols + c]`, one sample per row.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Matrix {
    /// Number of rows (samples).
    pub rows: usize,
    /// Number of columns (features).
    pub cols: usize,
    /// `rows * cols` values, row after row.
    pub data: Vec<f32>,
}

impl Matrix {
    /// A `rows × cols` matrix of zeros.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Self { rows, cols, data: vec![0.0; rows * cols] }
    }

    /// Wraps `data` as a `rows × cols` matrix.
    ///
    /// # Panics
    /// If `data.len() != rows * cols` (a programmer error, not an input error).
    pub fn from_vec(rows: usize, cols: usize, data: Vec<f32>) -> Self {
        assert_eq!(data.len(), rows * cols, "Matrix::from_vec: {rows}x{cols} needs {} values", rows * cols);
        Self { rows, cols, data }
    }

    /// Row `i` as a slice of `cols` values.
    pub fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }

    /// Row `i` as a mutable slice of `cols` values.
    pub fn row_mut(&mut self, i: usize) -> &mut [f32] {
        &mut self.data[i * self.cols..(i + 1) * self.cols]
    }

    /// Changes the shape to `rows × cols`, reusing the allocation when it is big enough.
    /// The values afterwards are unspecified (old values are kept, new ones are zero).
    pub fn resize(&mut self, rows: usize, cols: usize) {
        self.rows = rows;
        self.cols = cols;
        self.data.resize(rows * cols, 0.0);
    }

    /// Number of values, `rows * cols`.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True when the matrix holds no values.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The shape as `[rows, cols]` (the checkpoint shape).
    pub fn shape(&self) -> [usize; 2] {
        [self.rows, self.cols]
    }
}
