//! One boosted ensemble of regression trees for one output, fitted by forust-ml with the
//! squared loss; serialized in forust's own JSON format, so forust (Rust or its Python package)
//! loads it as it is.

use super::flat::FlatTrees;
use super::{Features, GbrParams};
use crate::{AlgoError, Result};
use forust_ml::objective::ObjectiveType;
use forust_ml::sampler::SampleMethod;
use forust_ml::{GradientBooster, Matrix};

/// Histogram bins per feature: forust's default, and about what scikit-learn's and LightGBM's
/// histogram learners use (255), so the peer checks grow comparable trees.
const BINS: u16 = 256;

/// A fitted GBR model for one output.
pub struct Regressor {
    booster: GradientBooster,
    /// The booster's trees for prediction (see `flat`).
    flat: FlatTrees,
}

impl std::fmt::Debug for Regressor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Regressor({} trees)", self.booster.trees.len())
    }
}

impl Regressor {
    /// Fit `params.iterations` trees to `y` (one target per row of `x`). The fit starts from the
    /// mean of `y` (forust's `initialize_base_score`), as scikit-learn and LightGBM do.
    pub fn fit(x: &Features, y: &[f64], params: &GbrParams) -> Result<Regressor> {
        params.validate()?;
        if y.len() != x.rows() {
            return Err(AlgoError::input(format!(
                "GBR: {} targets for {} feature rows",
                y.len(),
                x.rows()
            )));
        }
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            return Err(AlgoError::input(format!(
                "GBR: target {i} is {}, not a finite number",
                y[i]
            )));
        }
        let sample_method = if params.subsample < 1.0 {
            SampleMethod::Random
        } else {
            SampleMethod::None
        };
        let mut booster = GradientBooster::default()
            .set_objective_type(ObjectiveType::SquaredLoss)
            .set_iterations(params.iterations)
            .set_learning_rate(params.learning_rate as f32)
            .set_max_depth(params.max_depth)
            .set_max_leaves(usize::MAX)
            .set_l2(params.l2 as f32)
            .set_gamma(0.0)
            .set_min_leaf_weight(params.min_leaf_size as f32)
            .set_initialize_base_score(true)
            .set_nbins(BINS)
            .set_subsample(params.subsample as f32)
            .set_sample_method(sample_method)
            .set_seed(params.seed)
            .set_parallel(true);
        let matrix = Matrix::new(x.column_major(), x.rows(), x.cols());
        let weights = vec![1.0; x.rows()];
        booster
            .fit(&matrix, y, &weights, None)
            .map_err(|source| AlgoError::Gbr {
                context: "GBR fit (forust)",
                source,
            })?;
        Ok(Regressor::wrap(booster))
    }

    fn wrap(booster: GradientBooster) -> Regressor {
        // The trees forust predicts with: the first `prediction_iteration` if set, else all.
        let n = booster
            .prediction_iteration
            .unwrap_or(booster.trees.len())
            .min(booster.trees.len());
        let flat = FlatTrees::new(&booster.trees[..n], booster.base_score, booster.missing);
        Regressor { booster, flat }
    }

    /// One prediction per row of `x`; `x` must have the columns the model was fitted on.
    /// Equal, bit for bit, to forust's `GradientBooster::predict`.
    pub fn predict(&self, x: &Features) -> Vec<f64> {
        self.flat.predict(x.column_major(), x.rows())
    }

    /// Calls `f(i, predictions)` after each tree `i` (0-based) with the predictions of the
    /// first `i + 1` trees for every row of `x`, summed in the order [`Regressor::predict`]
    /// sums them: the learning curve of the ensemble.
    pub fn for_each_stage(&self, x: &Features, f: impl FnMut(usize, &[f64])) {
        self.flat.for_each_stage(x.column_major(), x.rows(), f);
    }

    /// Keeps the first `trees` trees only (early stopping).
    pub fn truncate(&mut self, trees: usize) {
        self.booster.trees.truncate(trees);
        self.booster.prediction_iteration = None;
        self.flat.truncate(trees);
    }

    /// Number of trees in the ensemble.
    pub fn trees(&self) -> usize {
        self.booster.trees.len()
    }

    /// The model in forust's JSON format (`GradientBooster::json_dump`).
    pub fn to_json(&self) -> Result<String> {
        self.booster.json_dump().map_err(|source| AlgoError::Gbr {
            context: "GBR model to JSON",
            source,
        })
    }

    /// A model written by [`Regressor::to_json`] (or by forust itself).
    pub fn from_json(json: &str) -> Result<Regressor> {
        GradientBooster::from_json(json)
            .map(Regressor::wrap)
            .map_err(|source| AlgoError::Gbr {
                context: "GBR model from JSON",
                source,
            })
    }
}

/// Mean squared error of `pred` against `truth` (same length, non-empty).
pub fn mse(pred: &[f64], truth: &[f64]) -> f64 {
    let n = truth.len().max(1) as f64;
    pred.iter().zip(truth).map(|(p, t)| (p - t) * (p - t)).sum::<f64>() / n
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stump_params() -> GbrParams {
        GbrParams {
            iterations: 1,
            learning_rate: 1.0,
            max_depth: 1,
            min_leaf_size: 1,
            subsample: 1.0,
            l2: 0.0,
            seed: 0,
        }
    }

    fn one_d(xs: &[f32]) -> Features {
        Features::from_rows(&xs.iter().map(|&x| vec![x]).collect::<Vec<_>>()).unwrap()
    }

    /// The least-squares stump by enumeration: every threshold between consecutive distinct
    /// values, each side predicted by its mean; the split with the smallest squared error.
    fn best_stump(xs: &[f32], ys: &[f64]) -> Vec<f64> {
        let mut cuts: Vec<f32> = xs.to_vec();
        cuts.sort_by(f32::total_cmp);
        cuts.dedup();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let mut best: Option<(f64, Vec<f64>)> = None;
        for c in cuts.windows(2).map(|w| (w[0] + w[1]) / 2.0) {
            let left: Vec<f64> = xs.iter().zip(ys).filter(|(x, _)| **x < c).map(|(_, y)| *y).collect();
            let right: Vec<f64> = xs.iter().zip(ys).filter(|(x, _)| **x >= c).map(|(_, y)| *y).collect();
            let (ml, mr) = (mean(&left), mean(&right));
            let pred: Vec<f64> = xs.iter().map(|&x| if x < c { ml } else { mr }).collect();
            let sse = mse(&pred, ys);
            if best.as_ref().is_none_or(|(b, _)| sse < *b - 1e-12) {
                best = Some((sse, pred));
            }
        }
        best.map(|(_, p)| p).unwrap()
    }

    #[test]
    fn a_stump_is_the_best_split_by_enumeration() {
        let xs = [0.3f32, 1.2, -0.7, 2.5, 0.9, 1.8, -1.4, 3.1, 0.1, 2.2, -0.2, 1.5];
        let ys: Vec<f64> = xs
            .iter()
            .enumerate()
            .map(|(i, &x)| (x as f64 * 1.7).sin() + 0.3 * (i % 3) as f64)
            .collect();
        let model = Regressor::fit(&one_d(&xs), &ys, &stump_params()).unwrap();
        assert_eq!(model.trees(), 1);
        let got = model.predict(&one_d(&xs));
        let want = best_stump(&xs, &ys);
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() < 1e-5, "stump {got:?}\nenumeration {want:?}");
        }
    }

    #[test]
    fn a_constant_target_is_predicted_constant() {
        let xs: Vec<f32> = (0..50).map(|i| i as f32 * 0.1).collect();
        let ys = vec![0.42; xs.len()];
        let p = GbrParams {
            iterations: 5,
            max_depth: 3,
            ..GbrParams::default()
        };
        let model = Regressor::fit(&one_d(&xs), &ys, &p).unwrap();
        for v in model.predict(&one_d(&[-5.0, 0.0, 2.5, 100.0])) {
            assert!((v - 0.42).abs() < 1e-9, "{v}");
        }
    }

    #[test]
    fn min_leaf_size_bounds_every_leaf() {
        // With 10 rows and min_leaf_size 5, a stump can only split 5 | 5.
        let xs: Vec<f32> = (0..10).map(|i| i as f32).collect();
        let ys: Vec<f64> = (0..10).map(|i| if i == 9 { 10.0 } else { 0.0 }).collect();
        let p = GbrParams {
            min_leaf_size: 5,
            ..stump_params()
        };
        let pred = Regressor::fit(&one_d(&xs), &ys, &p).unwrap().predict(&one_d(&xs));
        assert!((pred[0] - 0.0).abs() < 1e-9 && (pred[9] - 2.0).abs() < 1e-9, "{pred:?}");
    }

    #[test]
    fn boosting_fits_a_smooth_function_and_round_trips_through_json() {
        let rows: Vec<Vec<f32>> = (0..400)
            .map(|i| vec![(i % 20) as f32 / 10.0, (i / 20) as f32 / 10.0])
            .collect();
        let ys: Vec<f64> = rows.iter().map(|r| (r[0] as f64).sin() + 0.5 * r[1] as f64).collect();
        let x = Features::from_rows(&rows).unwrap();
        let p = GbrParams {
            iterations: 50,
            max_depth: 3,
            min_leaf_size: 5,
            subsample: 0.8,
            seed: 7,
            ..GbrParams::default()
        };
        let model = Regressor::fit(&x, &ys, &p).unwrap();
        let pred = model.predict(&x);
        let var = mse(&vec![ys.iter().sum::<f64>() / ys.len() as f64; ys.len()], &ys);
        assert!(
            mse(&pred, &ys) < 0.02 * var,
            "mse {} vs variance {var}",
            mse(&pred, &ys)
        );
        let json = model.to_json().unwrap();
        let again = Regressor::fit(&x, &ys, &p).unwrap();
        assert_eq!(
            json,
            again.to_json().unwrap(),
            "same data, params and seed → same model"
        );
        assert_eq!(Regressor::from_json(&json).unwrap().predict(&x), pred);
    }

    /// The flattened trees predict what forust's own predict does, bit for bit, on the training
    /// rows and rows the fit never saw, after truncation and through JSON.
    #[test]
    fn predictions_equal_forusts_own_bit_for_bit() {
        let mut rng = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        let rows: Vec<Vec<f32>> = (0..3000)
            .map(|_| (0..4).map(|_| (next() * 4.0 - 2.0) as f32).collect())
            .collect();
        let y: Vec<f64> = rows
            .iter()
            .map(|r| (f64::from(r[0]) * 1.3).sin() + f64::from(r[1] * r[2]) + 0.1 * next())
            .collect();
        let x = Features::from_rows(&rows).unwrap();
        let params = GbrParams {
            iterations: 40,
            max_depth: 5,
            min_leaf_size: 5,
            ..GbrParams::default()
        };
        let mut model = Regressor::fit(&x, &y, &params).unwrap();
        // Features are finite (`Features::from_rows` refuses NaN), so no row takes a missing branch.
        let fresh: Vec<Vec<f32>> = (0..2000)
            .map(|_| (0..4).map(|_| (next() * 5.0 - 2.5) as f32).collect())
            .collect();
        let fresh = Features::from_rows(&fresh).unwrap();
        let forust = |m: &Regressor, x: &Features| {
            m.booster
                .predict(&Matrix::new(x.column_major(), x.rows(), x.cols()), false)
        };
        let bits = |v: Vec<f64>| v.into_iter().map(f64::to_bits).collect::<Vec<_>>();
        for data in [&x, &fresh] {
            assert_eq!(bits(model.predict(data)), bits(forust(&model, data)));
        }
        let mut last = Vec::new();
        model.for_each_stage(&fresh, |i, p| {
            if i + 1 == model.trees() {
                last = p.to_vec();
            }
        });
        assert_eq!(bits(last), bits(forust(&model, &fresh)));
        model.truncate(13);
        assert_eq!(bits(model.predict(&fresh)), bits(forust(&model, &fresh)));
        let back = Regressor::from_json(&model.to_json().unwrap()).unwrap();
        assert_eq!(back.trees(), 13);
        assert_eq!(bits(back.predict(&fresh)), bits(forust(&model, &fresh)));
    }

    #[test]
    fn bad_inputs_are_refused() {
        let x = one_d(&[0.0, 1.0]);
        assert!(Regressor::fit(&x, &[1.0], &stump_params())
            .unwrap_err()
            .to_string()
            .contains("2 feature rows"));
        assert!(Regressor::fit(&x, &[1.0, f64::NAN], &stump_params())
            .unwrap_err()
            .to_string()
            .contains("target 1"));
        let bad = GbrParams {
            max_depth: 0,
            ..stump_params()
        };
        assert!(Regressor::fit(&x, &[1.0, 2.0], &bad)
            .unwrap_err()
            .to_string()
            .contains("max_depth"));
        assert!(Regressor::from_json("{").is_err());
    }
}
