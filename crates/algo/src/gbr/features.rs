//! The dense feature matrix GBR trains on. forust reads features a column at a time (it bins
//! and histograms each feature separately), so rows are stored column-major.

use crate::{AlgoError, Result};

/// `rows` × `cols` finite values, column-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Features {
    rows: usize,
    cols: usize,
    values: Vec<f64>,
}

impl Features {
    /// The matrix whose row `i` is `rows[i]`; all rows must have the same, non-zero length and
    /// hold finite values (forust would read NaN as "missing", which our features never are).
    pub fn from_rows<R: AsRef<[f32]>>(rows: &[R]) -> Result<Features> {
        let cols = rows.first().map_or(0, |r| r.as_ref().len());
        if rows.is_empty() || cols == 0 {
            return Err(AlgoError::input("GBR features: no rows, or rows without features"));
        }
        let mut values = vec![0.0; rows.len() * cols];
        for (i, row) in rows.iter().enumerate() {
            let row = row.as_ref();
            if row.len() != cols {
                return Err(AlgoError::input(format!(
                    "GBR features: row {i} has {} features, row 0 has {cols}",
                    row.len()
                )));
            }
            for (j, &x) in row.iter().enumerate() {
                if !x.is_finite() {
                    return Err(AlgoError::input(format!(
                        "GBR features: row {i}, feature {j} is {x}, not a finite number"
                    )));
                }
                values[j * rows.len() + i] = x as f64;
            }
        }
        Ok(Features {
            rows: rows.len(),
            cols,
            values,
        })
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Column `j`, one value per row.
    pub fn column(&self, j: usize) -> &[f64] {
        &self.values[j * self.rows..(j + 1) * self.rows]
    }

    /// The column-major values, as forust's `Matrix` takes them.
    pub(super) fn column_major(&self) -> &[f64] {
        &self.values
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stores_rows_column_major() {
        let f = Features::from_rows(&[vec![1.0f32, 2.0], vec![3.0, 4.0], vec![5.0, 6.0]]).unwrap();
        assert_eq!((f.rows(), f.cols()), (3, 2));
        assert_eq!(f.column(0), &[1.0, 3.0, 5.0]);
        assert_eq!(f.column(1), &[2.0, 4.0, 6.0]);
    }

    #[test]
    fn refuses_ragged_empty_and_nan() {
        assert!(Features::from_rows::<Vec<f32>>(&[]).is_err());
        assert!(Features::from_rows(&[vec![1.0f32], vec![1.0, 2.0]])
            .unwrap_err()
            .to_string()
            .contains("row 1"));
        assert!(Features::from_rows(&[vec![f32::NAN]])
            .unwrap_err()
            .to_string()
            .contains("feature 0"));
    }
}
