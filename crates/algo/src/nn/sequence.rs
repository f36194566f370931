//! A per-step classifier over sequences: every step of every sequence gets log-probabilities
//! over K classes. CTC-BC's aligner (thesis §6.4) is one, over concat(state, action):
//!
//! - [`Encoder::Mlp`] sees one step at a time;
//! - [`Encoder::BiGru`] sees the whole sequence, a forward and a backward GRU whose states at
//!   each step are concatenated before a linear output layer.
//!
//! A batch is sequences of different lengths laid end to end ([`Sequences`]); the output rows
//! follow the same order, so the caller never sees padding. The GRUs run on a padded
//! `[B, T_max, D]` batch; the backward GRU reads each sequence reversed *before* padding, so its
//! padding also comes last and never reaches a real step.

use burn::module::Module;
use burn::nn::gru::{Gru, GruConfig};
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Int, Tensor, TensorData};

use super::mlp::{Mlp, MlpConfig, Nonlinearity};
use crate::{AlgoError, Result};

#[derive(Debug, Clone, PartialEq)]
pub enum Encoder {
    Mlp {
        hidden: Vec<usize>,
        nonlinearity: Nonlinearity,
    },
    /// `hidden` units per direction.
    BiGru { hidden: usize },
}

#[derive(Debug, Clone, PartialEq)]
pub struct SequenceClassifierConfig {
    pub input: usize,
    pub classes: usize,
    pub encoder: Encoder,
}

#[derive(Module, Debug)]
pub struct SequenceClassifier {
    mlp: Option<Mlp>,
    forward_gru: Option<Gru>,
    backward_gru: Option<Gru>,
    head: Option<Linear>,
    #[module(skip)]
    input: usize,
}

/// Sequences laid end to end: `values` is `Σ lengths × dim`, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequences {
    pub values: Vec<f32>,
    pub dim: usize,
    pub lengths: Vec<usize>,
}

impl Sequences {
    pub fn steps(&self) -> usize {
        self.lengths.iter().sum()
    }

    fn check(&self, input: usize) -> Result<()> {
        if self.dim != input {
            return Err(AlgoError::input(format!(
                "sequences have {} features per step, the network takes {input}",
                self.dim
            )));
        }
        if self.lengths.is_empty() || self.lengths.contains(&0) {
            return Err(AlgoError::input(
                "a batch needs at least one sequence and no empty ones",
            ));
        }
        if self.values.len() != self.steps() * self.dim {
            return Err(AlgoError::input(format!(
                "{} values are not Σ lengths × dim = {} × {}",
                self.values.len(),
                self.steps(),
                self.dim
            )));
        }
        if self.values.iter().any(|v| !v.is_finite()) {
            return Err(AlgoError::input("sequence values must be finite"));
        }
        Ok(())
    }

    /// `[B, T_max, dim]`, each sequence from step 0 (or reversed), zero padding after it.
    fn padded(&self, reversed: bool, device: &Device) -> Tensor<3> {
        let t_max = self.lengths.iter().copied().max().unwrap_or(0);
        let d = self.dim;
        let mut out = vec![0.0f32; self.lengths.len() * t_max * d];
        let mut start = 0;
        for (b, &len) in self.lengths.iter().enumerate() {
            for t in 0..len {
                let src = if reversed { start + len - 1 - t } else { start + t };
                let dst = (b * t_max + t) * d;
                out[dst..dst + d].copy_from_slice(&self.values[src * d..(src + 1) * d]);
            }
            start += len;
        }
        Tensor::from_data(TensorData::new(out, [self.lengths.len(), t_max, d]), device)
    }

    /// Rows of the flattened `[B·T_max, ·]` padded output that hold each real step, in the
    /// end-to-end order (step t of sequence b read at t, or at len−1−t when reversed).
    fn rows(&self, reversed: bool, device: &Device) -> Tensor<1, Int> {
        let t_max = self.lengths.iter().copied().max().unwrap_or(0);
        let mut rows = Vec::with_capacity(self.steps());
        for (b, &len) in self.lengths.iter().enumerate() {
            for t in 0..len {
                let at = if reversed { len - 1 - t } else { t };
                rows.push((b * t_max + at) as i64);
            }
        }
        let n = rows.len();
        Tensor::from_data(TensorData::new(rows, [n]), device)
    }
}

impl SequenceClassifierConfig {
    pub fn init(&self, device: &Device) -> Result<SequenceClassifier> {
        if self.input == 0 || self.classes < 2 {
            return Err(AlgoError::config(format!(
                "a sequence classifier needs inputs and at least 2 classes, got input {}, classes {}",
                self.input, self.classes
            )));
        }
        Ok(match &self.encoder {
            Encoder::Mlp { hidden, nonlinearity } => SequenceClassifier {
                mlp: Some(
                    MlpConfig {
                        input: self.input,
                        hidden: hidden.clone(),
                        output: self.classes,
                        nonlinearity: *nonlinearity,
                        dropout: 0.0,
                    }
                    .init(device)?,
                ),
                forward_gru: None,
                backward_gru: None,
                head: None,
                input: self.input,
            },
            Encoder::BiGru { hidden } => {
                if *hidden == 0 {
                    return Err(AlgoError::config("the GRU needs at least one hidden unit"));
                }
                let gru = || GruConfig::new(self.input, *hidden, true).init(device);
                SequenceClassifier {
                    mlp: None,
                    forward_gru: Some(gru()),
                    backward_gru: Some(gru()),
                    head: Some(LinearConfig::new(2 * hidden, self.classes).init(device)),
                    input: self.input,
                }
            }
        })
    }
}

impl SequenceClassifier {
    /// Log-probabilities over the classes for every step, `[Σ lengths, K]`, in the order of
    /// `batch.values`.
    pub fn log_probs(&self, batch: &Sequences, device: &Device) -> Result<Tensor<2>> {
        batch.check(self.input)?;
        let logits = match (&self.mlp, &self.forward_gru, &self.backward_gru, &self.head) {
            (Some(mlp), ..) => {
                let x = Tensor::<2>::from_data(
                    TensorData::new(batch.values.clone(), [batch.steps(), batch.dim]),
                    device,
                );
                mlp.forward(x)
            }
            (None, Some(fwd), Some(bwd), Some(head)) => {
                let along = |gru: &Gru, reversed: bool| {
                    let out = gru.forward(batch.padded(reversed, device), None);
                    let [b, t, h] = out.dims();
                    out.reshape([b * t, h]).select(0, batch.rows(reversed, device))
                };
                head.forward(Tensor::cat(vec![along(fwd, false), along(bwd, true)], 1))
            }
            _ => return Err(AlgoError::internal("a sequence classifier with a partial GRU encoder")),
        };
        Ok(log_softmax(logits, 1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::policy::to_vec;
    use crate::nn::{cpu, cpu_autodiff};
    use burn::optim::{AdamConfig, GradientsParams};

    fn bigru() -> SequenceClassifierConfig {
        SequenceClassifierConfig {
            input: 1,
            classes: 2,
            encoder: Encoder::BiGru { hidden: 8 },
        }
    }

    #[test]
    fn each_sequence_is_encoded_as_if_it_were_alone() {
        // Padding must not leak into real steps in either direction.
        let device = cpu();
        let net = crate::nn::seeded(&device, 1, || bigru().init(&device).unwrap());
        let a = Sequences {
            values: vec![0.5, -1.0, 2.0],
            dim: 1,
            lengths: vec![3],
        };
        let b = Sequences {
            values: vec![1.0],
            dim: 1,
            lengths: vec![1],
        };
        let both = Sequences {
            values: vec![1.0, 0.5, -1.0, 2.0],
            dim: 1,
            lengths: vec![1, 3],
        };
        let alone: Vec<f32> = [&b, &a]
            .iter()
            .flat_map(|s| to_vec(net.log_probs(s, &device).unwrap()))
            .collect();
        let batched = to_vec(net.log_probs(&both, &device).unwrap());
        assert_eq!(alone.len(), batched.len());
        for (x, y) in alone.iter().zip(&batched) {
            assert!((x - y).abs() < 1e-5, "{alone:?} vs {batched:?}");
        }
        assert!(net
            .log_probs(
                &Sequences {
                    values: vec![1.0],
                    dim: 2,
                    lengths: vec![1]
                },
                &device
            )
            .is_err());
    }

    #[test]
    fn the_bidirectional_gru_learns_a_label_only_the_future_reveals() {
        // Class of each step = the sign of the sequence's last value: an MLP on one step cannot
        // know it, the backward GRU can.
        let device = cpu_autodiff();
        let mut net = crate::nn::seeded(&device, 3, || bigru().init(&device).unwrap());
        let mut opt = AdamConfig::new().init();
        let seqs: Vec<Vec<f32>> = (0..16)
            .map(|i| {
                let last = if i % 2 == 0 { 1.0 } else { -1.0 };
                let mut s: Vec<f32> = (0..4 + i % 3).map(|t| ((i * 7 + t * 3) % 5) as f32 * 0.1).collect();
                s.push(last);
                s
            })
            .collect();
        let batch = Sequences {
            values: seqs.iter().flatten().copied().collect(),
            dim: 1,
            lengths: seqs.iter().map(Vec::len).collect(),
        };
        let labels: Vec<i64> = seqs
            .iter()
            .flat_map(|s| std::iter::repeat_n(if s[s.len() - 1] > 0.0 { 1 } else { 0 }, s.len()))
            .collect();
        let n = labels.len();
        let target = Tensor::<1, Int>::from_data(TensorData::new(labels, [n]), &device);
        let mut loss_value = f32::MAX;
        for _ in 0..150 {
            let lp = net.log_probs(&batch, &device).unwrap();
            let loss = lp.gather(1, target.clone().reshape([n, 1])).mean().neg();
            loss_value = to_vec(loss.clone())[0];
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = opt.step(0.02, net, grads);
        }
        assert!(loss_value < 0.1, "cross-entropy after training {loss_value}");
    }
}
