//! GBR hyperparameters, validated before anything is fitted so a bad value is reported by name.

use crate::{AlgoError, Result};

/// The hyperparameters of one boosted ensemble.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GbrParams {
    /// Number of trees.
    pub iterations: usize,
    /// Shrinkage applied to every tree's leaf weights, in (0, 1].
    pub learning_rate: f64,
    /// Depth of each tree; 1 is a stump.
    pub max_depth: usize,
    /// Fewest training rows a leaf may hold (the hessian of the squared loss is 1 per row, so
    /// forust's minimum leaf weight is exactly a row count).
    pub min_leaf_size: usize,
    /// Share of the rows drawn (without replacement) to grow each tree, in (0, 1]; 1 uses all.
    pub subsample: f64,
    /// L2 penalty on leaf weights (forust's `l2`; 0 gives plain least-squares leaves, as in
    /// scikit-learn's and LightGBM's defaults).
    pub l2: f64,
    /// Seed of the row subsampling.
    pub seed: u64,
}

impl Default for GbrParams {
    /// 100 trees of depth 6 at learning rate 0.1, leaves of at least 20 rows, no subsampling,
    /// no L2: the usual histogram-GBM defaults (scikit-learn's HistGradientBoostingRegressor,
    /// LightGBM), which the peer checks compare against.
    fn default() -> Self {
        GbrParams {
            iterations: 100,
            learning_rate: 0.1,
            max_depth: 6,
            min_leaf_size: 20,
            subsample: 1.0,
            l2: 0.0,
            seed: 0,
        }
    }
}

impl GbrParams {
    /// Every value in range, or a message naming the first that is not.
    pub fn validate(&self) -> Result<()> {
        if self.iterations == 0 {
            return Err(AlgoError::config(
                "GBR param `iterations` must be at least 1, e.g. iterations = 100",
            ));
        }
        if !(self.learning_rate > 0.0 && self.learning_rate <= 1.0) {
            return Err(AlgoError::config(format!(
                "GBR param `learning_rate` = {} must be in (0, 1], e.g. learning_rate = 0.1",
                self.learning_rate
            )));
        }
        if self.max_depth == 0 || self.max_depth > 30 {
            return Err(AlgoError::config(format!(
                "GBR param `max_depth` = {} must be between 1 (a stump) and 30",
                self.max_depth
            )));
        }
        if self.min_leaf_size == 0 {
            return Err(AlgoError::config(
                "GBR param `min_leaf_size` must be at least 1, e.g. min_leaf_size = 20",
            ));
        }
        if !(self.subsample > 0.0 && self.subsample <= 1.0) {
            return Err(AlgoError::config(format!(
                "GBR param `subsample` = {} must be in (0, 1]; 1 grows every tree on all rows",
                self.subsample
            )));
        }
        if !(self.l2 >= 0.0 && self.l2.is_finite()) {
            return Err(AlgoError::config(format!(
                "GBR param `l2` = {} must be a finite number ≥ 0",
                self.l2
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        GbrParams::default().validate().unwrap();
    }

    #[test]
    fn each_bad_value_is_named() {
        let d = GbrParams::default();
        let cases = [
            (GbrParams { iterations: 0, ..d }, "iterations"),
            (
                GbrParams {
                    learning_rate: 0.0,
                    ..d
                },
                "learning_rate",
            ),
            (
                GbrParams {
                    learning_rate: f64::NAN,
                    ..d
                },
                "learning_rate",
            ),
            (GbrParams { max_depth: 0, ..d }, "max_depth"),
            (GbrParams { min_leaf_size: 0, ..d }, "min_leaf_size"),
            (GbrParams { subsample: 1.5, ..d }, "subsample"),
            (GbrParams { subsample: 0.0, ..d }, "subsample"),
            (GbrParams { l2: -1.0, ..d }, "l2"),
        ];
        for (p, name) in cases {
            let e = p.validate().unwrap_err();
            assert!(e.to_string().contains(&format!("`{name}`")), "{e}");
        }
    }
}
