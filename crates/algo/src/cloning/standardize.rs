//! Input standardisation: each input element shifted by its mean and divided by its standard
//! deviation over the training rows (population std; a constant element gets std 1, so it maps
//! to 0). The statistics are kept as f32 — the values the model applies — so a saved model
//! applies exactly the same numbers after a round trip through JSON.

use crate::{AlgoError, Result};

/// Per-element mean and standard deviation.
#[derive(Debug, Clone, PartialEq)]
pub struct Standardizer {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl Standardizer {
    /// The statistics of `rows` (row-major, `width` values each; accumulated in f64).
    pub fn fit(rows: &[f32], width: usize) -> Result<Standardizer> {
        if width == 0 || rows.is_empty() || !rows.len().is_multiple_of(width) {
            return Err(AlgoError::input(format!(
                "standardisation needs whole rows of {width} values, got {}",
                rows.len()
            )));
        }
        let n = (rows.len() / width) as f64;
        let mut mean = vec![0.0f64; width];
        for row in rows.chunks(width) {
            for (m, &x) in mean.iter_mut().zip(row) {
                *m += f64::from(x);
            }
        }
        mean.iter_mut().for_each(|m| *m /= n);
        let mut var = vec![0.0f64; width];
        for row in rows.chunks(width) {
            for ((v, &x), m) in var.iter_mut().zip(row).zip(&mean) {
                *v += (f64::from(x) - m).powi(2);
            }
        }
        let std = var
            .iter()
            .map(|v| {
                let s = (v / n).sqrt() as f32;
                if s > 0.0 && s.is_finite() {
                    s
                } else {
                    1.0
                }
            })
            .collect();
        Ok(Standardizer {
            mean: mean.iter().map(|&m| m as f32).collect(),
            std,
        })
    }

    /// The identity on `width` elements.
    pub fn identity(width: usize) -> Standardizer {
        Standardizer {
            mean: vec![0.0; width],
            std: vec![1.0; width],
        }
    }

    pub fn width(&self) -> usize {
        self.mean.len()
    }

    /// `(x − mean) / std` of every row, in f32.
    pub fn apply(&self, rows: &[f32]) -> Result<Vec<f32>> {
        let w = self.width();
        if w == 0 || !rows.len().is_multiple_of(w) {
            return Err(AlgoError::input(format!(
                "rows of {w} input values expected, got {} values",
                rows.len()
            )));
        }
        Ok(rows
            .chunks(w)
            .flat_map(|row| {
                row.iter()
                    .zip(self.mean.iter().zip(&self.std))
                    .map(|(&x, (&m, &s))| (x - m) / s)
            })
            .collect())
    }

    /// Checks a loaded standardiser: equal lengths, finite means, positive finite stds.
    pub fn validate(&self) -> Result<()> {
        if self.mean.len() != self.std.len() || self.mean.is_empty() {
            return Err(AlgoError::weights(format!(
                "normalisation: {} means and {} stds",
                self.mean.len(),
                self.std.len()
            )));
        }
        if self.mean.iter().any(|m| !m.is_finite()) || self.std.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(AlgoError::weights(
                "normalisation: means must be finite and stds finite and positive",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standardised_training_rows_have_mean_0_and_std_1_and_constants_map_to_0() {
        let rows = [1.0f32, 5.0, 2.0, 5.0, 3.0, 5.0, 6.0, 5.0];
        let s = Standardizer::fit(&rows, 2).unwrap();
        assert_eq!(s.mean, [3.0, 5.0]);
        // Population std of 1, 2, 3, 6: sqrt(14 / 4).
        assert!((s.std[0] - 3.5f32.sqrt()).abs() < 1e-6);
        assert_eq!(s.std[1], 1.0, "a constant element keeps std 1");
        let z = s.apply(&rows).unwrap();
        let col = |j: usize| z.iter().skip(j).step_by(2).copied().collect::<Vec<f32>>();
        let mean0: f32 = col(0).iter().sum::<f32>() / 4.0;
        let var0: f32 = col(0).iter().map(|x| x * x).sum::<f32>() / 4.0;
        assert!(mean0.abs() < 1e-6 && (var0 - 1.0).abs() < 1e-5, "{mean0} {var0}");
        assert_eq!(col(1), [0.0; 4]);
        assert!(s.apply(&[1.0, 2.0, 3.0]).is_err());
        assert!(Standardizer::fit(&[], 2).is_err());
        assert!(Standardizer {
            mean: vec![0.0],
            std: vec![0.0]
        }
        .validate()
        .is_err());
    }
}
