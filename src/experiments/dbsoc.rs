//! Table 5.1's protocol for the networks (thesis §5.4.1): split the episodes 80/20 (the split
//! every method of the table shares, [`super::social_split`]), train
//! DBSoC or an ablation on the training episodes, predict (v, ω) for every step of every
//! episode carrying the LSTM state through it, and score both splits by MSE.

use super::error::{ExperimentError, Result};
use lfdpipe_algo::nn::dbsoc::predict;
use lfdpipe_algo::nn::dbsoc::{train, Episodes, TrainConfig};
use lfdpipe_algo::nn::dbsoc::{Dbsoc, DbsocConfig};

/// Episodes as per-step rows (see [`Episodes`]), owned.
#[derive(Debug, Clone, Default)]
pub struct Data {
    pub inputs: Vec<f32>,
    pub input_len: usize,
    /// (v, ω) per step.
    pub targets: Vec<f32>,
    pub lengths: Vec<usize>,
}

impl Data {
    pub fn view(&self) -> Episodes<'_> {
        Episodes {
            inputs: &self.inputs,
            input_len: self.input_len,
            targets: &self.targets,
            lengths: &self.lengths,
        }
    }

    /// The episodes whose `keep` is true, in order.
    pub fn select(&self, keep: &[bool]) -> Data {
        let mut out = Data {
            input_len: self.input_len,
            ..Data::default()
        };
        let mut row = 0;
        for (&len, &k) in self.lengths.iter().zip(keep) {
            if k {
                let d = self.input_len;
                out.inputs.extend_from_slice(&self.inputs[row * d..(row + len) * d]);
                out.targets.extend_from_slice(&self.targets[row * 2..(row + len) * 2]);
                out.lengths.push(len);
            }
            row += len;
        }
        out
    }
}

/// Mean squared errors: over both outputs, of v, of ω.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mse {
    pub mse: f64,
    pub mse_v: f64,
    pub mse_w: f64,
}

/// MSE of `pred` against `targets` (both `n × 2`, (v, ω) rows) over the rows where `rows` is
/// true; `None` when there are none.
pub fn mse(pred: &[f32], targets: &[f32], rows: &[bool]) -> Option<Mse> {
    let (mut v, mut w, mut n) = (0.0f64, 0.0f64, 0usize);
    for (i, _) in rows.iter().enumerate().filter(|(_, &r)| r) {
        v += f64::from(pred[2 * i] - targets[2 * i]).powi(2);
        w += f64::from(pred[2 * i + 1] - targets[2 * i + 1]).powi(2);
        n += 1;
    }
    (n > 0).then(|| Mse {
        mse: (v + w) / (2 * n) as f64,
        mse_v: v / n as f64,
        mse_w: w / n as f64,
    })
}

/// What [`run`] returns.
pub struct Outcome {
    /// The trained network (moved off the autodiff device).
    pub model: Dbsoc,
    pub epoch_loss: Vec<f64>,
    /// The test episodes' MSE after each epoch (`None` without test episodes): the learning
    /// curve on held-out data, where over-fitting shows. Reported only, never used to choose.
    pub epoch_test_mse: Vec<Option<f64>>,
    /// (v, ω) predicted for every step of `data`, `Σ lengths × 2`.
    pub predictions: Vec<f32>,
    /// Per step of `data`: whether it belongs to a test episode.
    pub test_rows: Vec<bool>,
    pub train: Option<Mse>,
    pub test: Option<Mse>,
}

/// Trains `net` on the episodes of `data` that `test` does not mark (one flag per episode),
/// then predicts every episode (training and test) from its first step.
pub fn run(
    data: &Data,
    test: &[bool],
    net: &DbsocConfig,
    config: &TrainConfig,
    progress: &mut dyn FnMut(usize, f64, Option<f64>),
) -> Result<Outcome> {
    if test.len() != data.lengths.len() {
        return Err(ExperimentError::input(format!(
            "{} test flags for {} episodes",
            test.len(),
            data.lengths.len()
        )));
    }
    let train_flags: Vec<bool> = test.iter().map(|t| !t).collect();
    let training = data.select(&train_flags);
    if training.lengths.is_empty() {
        return Err(ExperimentError::input(
            "no training episodes: every episode is held out",
        ));
    }
    let device = lfdpipe_algo::nn::cpu_autodiff();
    let model = lfdpipe_algo::nn::seeded(&device, config.seed, || net.init(&device))?;
    use burn::module::Module;
    let held_out = data.select(test);
    let every_row = vec![true; held_out.targets.len() / 2];
    let mut epoch_test_mse = Vec::with_capacity(config.epochs);
    let mut failed = None;
    let trained = train(model, &training.view(), config, &device, &mut |epoch, loss, model| {
        let test_mse = if held_out.lengths.is_empty() {
            None
        } else {
            match predict(&model.valid(), &held_out.view()) {
                Ok(pred) => mse(&pred, &held_out.targets, &every_row).map(|m| m.mse),
                Err(e) => {
                    failed.get_or_insert(e);
                    None
                }
            }
        };
        epoch_test_mse.push(test_mse);
        progress(epoch, loss, test_mse);
    })?;
    if let Some(e) = failed {
        return Err(ExperimentError::input(format!(
            "scoring the test episodes during training: {e}"
        )));
    }
    let model = trained.model.valid();
    let predictions = predict(&model, &data.view())?;
    let test_rows: Vec<bool> = data
        .lengths
        .iter()
        .zip(test)
        .flat_map(|(&len, &t)| std::iter::repeat_n(t, len))
        .collect();
    let train_rows: Vec<bool> = test_rows.iter().map(|t| !t).collect();
    Ok(Outcome {
        train: mse(&predictions, &data.targets, &train_rows),
        test: mse(&predictions, &data.targets, &test_rows),
        model,
        epoch_loss: trained.epoch_loss,
        epoch_test_mse,
        predictions,
        test_rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mse_is_per_output_and_over_the_chosen_rows() {
        let pred = [1.0f32, 0.0, 0.0, 0.0, 5.0, 5.0];
        let targets = [0.0f32, 0.0, 0.0, 2.0, 0.0, 0.0];
        let m = mse(&pred, &targets, &[true, true, false]).unwrap();
        assert_eq!((m.mse_v, m.mse_w, m.mse), (0.5, 2.0, 1.25));
        assert!(mse(&pred, &targets, &[false; 3]).is_none());
    }
}
