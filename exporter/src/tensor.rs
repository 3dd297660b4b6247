//! The two owned array types of the exporter: [`Matrix`] (`[rows, cols]`)
//! and [`Clip`] (a motion, `[T, J, 3]`), both row-major `f32`.

use crate::error::Error;

/// A row-major `[rows, cols]` matrix of `f32`.
#[derive(Clone, Debug, PartialEq)]
pub struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f32>,
}

impl Matrix {
    /// A `[rows, cols]` matrix of zeros.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            data: vec![0.0; rows * cols],
        }
    }

    /// Wraps `data` as `[rows, cols]`; fails when the length is not
    /// `rows · cols`.
    pub fn from_vec(rows: usize, cols: usize, data: Vec<f32>) -> Result<Self, Error> {
        if rows.checked_mul(cols) != Some(data.len()) {
            return Err(Error::BadInput {
                what: "matrix data",
                expected: format!("{rows}·{cols} = {} values", rows.saturating_mul(cols)),
                found: format!("{} values", data.len()),
            });
        }
        Ok(Self { rows, cols, data })
    }

    /// Builds a matrix element by element.
    pub fn from_fn(rows: usize, cols: usize, mut f: impl FnMut(usize, usize) -> f32) -> Self {
        let mut data = Vec::with_capacity(rows * cols);
        for r in 0..rows {
            for c in 0..cols {
                data.push(f(r, c));
            }
        }
        Self { rows, cols, data }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// `[rows, cols]`.
    pub fn shape(&self) -> [usize; 2] {
        [self.rows, self.cols]
    }

    /// All elements, row-major.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// All elements, row-major, mutable.
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// Row `r` (panics when `r >= rows`, like slice indexing).
    pub fn row(&self, r: usize) -> &[f32] {
        &self.data[r * self.cols..(r + 1) * self.cols]
    }

    /// Row `r`, mutable.
    pub fn row_mut(&mut self, r: usize) -> &mut [f32] {
        &mut self.data[r * self.cols..(r + 1) * self.cols]
    }

    /// Element `[r, c]`.
    pub fn get(&self, r: usize, c: usize) -> f32 {
        self.data[r * self.cols + c]
    }

    /// The transpose, `[cols, rows]`.
    pub fn transpose(&self) -> Matrix {
        Matrix::from_fn(self.cols, self.rows, |r, c| self.get(c, r))
    }

    /// Consumes the matrix, giving its elements.
    pub fn into_vec(self) -> Vec<f32> {
        self.data
    }
}

/// A motion clip: `[T, J, 3]` joint positions in metres, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Clip {
    frames: usize,
    joints: usize,
    data: Vec<f32>,
}

impl Clip {
    /// A clip of `frames` frames of `joints` joints, all at the origin.
    pub fn zeros(frames: usize, joints: usize) -> Self {
        Self {
            frames,
            joints,
            data: vec![0.0; frames * joints * 3],
        }
    }

    /// Wraps `data` as `[frames, joints, 3]`; fails when the length is wrong.
    pub fn from_vec(frames: usize, joints: usize, data: Vec<f32>) -> Result<Self, Error> {
        let want = frames.checked_mul(joints).and_then(|n| n.checked_mul(3));
        if want != Some(data.len()) {
            return Err(Error::BadInput {
                what: "clip data",
                expected: format!("{frames}·{joints}·3 values"),
                found: format!("{} values", data.len()),
            });
        }
        Ok(Self {
            frames,
            joints,
            data,
        })
    }

    /// `T`, the number of frames.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// `J`, the number of joints.
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// `[T, J, 3]`.
    pub fn shape(&self) -> [usize; 3] {
        [self.frames, self.joints, 3]
    }

    /// All positions, row-major.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// Frame `t` as `J · 3` values.
    pub fn frame(&self, t: usize) -> &[f32] {
        let n = self.joints * 3;
        &self.data[t * n..(t + 1) * n]
    }

    /// Frame `t`, mutable.
    pub fn frame_mut(&mut self, t: usize) -> &mut [f32] {
        let n = self.joints * 3;
        &mut self.data[t * n..(t + 1) * n]
    }

    /// The position of joint `j` in frame `t`.
    pub fn position(&self, t: usize, j: usize) -> [f32; 3] {
        let i = (t * self.joints + j) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }
}
