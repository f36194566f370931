//! Training DBSoC with truncated back-propagation through time (Adam, MSE).
//!
//! Each episode is cut into contiguous chunks of T steps (the last one padded, its padding
//! masked out of the loss). Every epoch the episodes are shuffled (seeded) and dealt onto
//! `batch_size` *lanes*, each new episode onto the lane with the fewest chunks so far; gradient
//! step k trains on chunk k of every lane at once. Because a lane holds an episode's chunks in
//! order, the LSTM state after chunk k is carried (detached: the gradient stops at the chunk
//! boundary) into chunk k + 1 of the same lane, and reset to zero where a lane starts a new
//! episode. So training sees the same long-running state the streaming predictor carries on the
//! robot, and each image passes through the CNN once per epoch: all `batch_size × T` steps of a
//! gradient step go through it as one batch before being reshaped to `[batch, T, features]`.
//!
//! The loop is written once for any network with LSTM state ([`Recurrent`]) and any number of
//! outputs per step ([`Sequences`]); DBSoC is one such network, behaviour cloning's LSTM
//! regressor (`crate::cloning`) another.

use std::ops::ControlFlow;

use burn::module::Module;
use burn::optim::{AdamConfig, AdamWConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::lstm::State;
use super::Dbsoc;
use crate::{AlgoError, Result};

/// Episodes laid end to end: `inputs` is `Σ lengths × input_len`, `targets` `Σ lengths × 2`
/// ((v, ω) per step), both row-major.
#[derive(Debug, Clone, Copy)]
pub struct Episodes<'a> {
    pub inputs: &'a [f32],
    pub input_len: usize,
    pub targets: &'a [f32],
    pub lengths: &'a [usize],
}

impl<'a> Episodes<'a> {
    pub fn steps(&self) -> usize {
        self.lengths.iter().sum()
    }

    /// The same rows as [`Sequences`] with DBSoC's two outputs per step.
    pub(crate) fn sequences(&self) -> Sequences<'a> {
        Sequences {
            inputs: self.inputs,
            input_len: self.input_len,
            targets: self.targets,
            target_len: 2,
            lengths: self.lengths,
        }
    }
}

/// A network whose state runs along an episode: a stack of LSTM layers and whatever comes
/// before and after them, mapping `[B, T, input_len]` to `[B, T, output_len]`.
pub(crate) trait Recurrent: Module {
    /// Values per step of the input rows.
    fn input_len(&self) -> usize;
    /// Values per step of the output rows.
    fn output_len(&self) -> usize;
    /// The state of a fresh episode for `batch` of them (one per LSTM layer).
    fn initial_state(&self, batch: usize, device: &Device) -> Vec<State>;
    /// `[B, T, input_len]` from `state` (zeros when `None`) → `[B, T, output_len]` and the
    /// state after the last step.
    fn forward(&self, x: Tensor<3>, state: Option<Vec<State>>) -> (Tensor<3>, Vec<State>);
}

impl Recurrent for Dbsoc {
    fn input_len(&self) -> usize {
        Dbsoc::input_len(self)
    }
    fn output_len(&self) -> usize {
        2
    }
    fn initial_state(&self, batch: usize, device: &Device) -> Vec<State> {
        Dbsoc::initial_state(self, batch, device)
    }
    fn forward(&self, x: Tensor<3>, state: Option<Vec<State>>) -> (Tensor<3>, Vec<State>) {
        Dbsoc::forward(self, x, state)
    }
}

/// Episodes laid end to end with any number of targets per step: `inputs` is
/// `Σ lengths × input_len`, `targets` `Σ lengths × target_len` (or empty, to predict).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sequences<'a> {
    pub inputs: &'a [f32],
    pub input_len: usize,
    pub targets: &'a [f32],
    pub target_len: usize,
    pub lengths: &'a [usize],
}

impl Sequences<'_> {
    pub fn steps(&self) -> usize {
        self.lengths.iter().sum()
    }

    /// First step (row) of each episode.
    pub(crate) fn starts(&self) -> Vec<usize> {
        self.lengths
            .iter()
            .scan(0, |acc, &len| {
                let s = *acc;
                *acc += len;
                Some(s)
            })
            .collect()
    }

    pub(crate) fn check<M: Recurrent>(&self, model: &M, with_targets: bool) -> Result<()> {
        if self.input_len != model.input_len() {
            return Err(AlgoError::input(format!(
                "episodes have {} input values per step, the network takes {}",
                self.input_len,
                model.input_len()
            )));
        }
        if self.lengths.is_empty() || self.lengths.contains(&0) {
            return Err(AlgoError::input("at least one episode is needed, and no empty ones"));
        }
        let n = self.steps();
        if self.inputs.len() != n * self.input_len {
            return Err(AlgoError::input(format!(
                "{} input values are not Σ lengths × input_len = {n} × {}",
                self.inputs.len(),
                self.input_len
            )));
        }
        if self.inputs.iter().any(|x| !x.is_finite()) {
            return Err(AlgoError::input("inputs must be finite"));
        }
        if with_targets {
            let m = self.target_len;
            if m != model.output_len() || self.targets.len() != m * n {
                return Err(AlgoError::input(format!(
                    "{} target values are not {} per step for {n} steps",
                    self.targets.len(),
                    model.output_len()
                )));
            }
            if self.targets.iter().any(|x| !x.is_finite()) {
                return Err(AlgoError::input("targets must be finite"));
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct TrainConfig {
    pub epochs: usize,
    /// Lanes: chunks per gradient step.
    pub batch_size: usize,
    /// Steps per chunk, the BPTT horizon (20 in the thesis).
    pub chunk: usize,
    pub learning_rate: f64,
    /// Decoupled weight decay (AdamW) per unit of learning rate; 0 trains with plain Adam.
    pub weight_decay: f64,
    /// Seeds the episode order and the device's random stream (see [`crate::nn::seeded`]).
    pub seed: u64,
}

impl TrainConfig {
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("epochs", self.epochs),
            ("batch_size", self.batch_size),
            ("chunk", self.chunk),
        ] {
            if v == 0 {
                return Err(AlgoError::config(format!("{name} must be positive")));
            }
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(AlgoError::config(format!(
                "learning_rate must be positive, got {}",
                self.learning_rate
            )));
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return Err(AlgoError::config(format!(
                "weight_decay must be 0 or positive, got {}",
                self.weight_decay
            )));
        }
        Ok(())
    }
}

/// One chunk: `len` steps of episode `episode` from its step `offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Chunk {
    pub episode: usize,
    pub offset: usize,
    pub len: usize,
}

/// The episodes (in `order`) dealt onto `lanes` lanes of chunks of `chunk` steps, each episode
/// whole onto the lane with the fewest chunks so far (the lowest index on ties).
pub(crate) fn lanes(lengths: &[usize], order: &[usize], lanes: usize, chunk: usize) -> Vec<Vec<Chunk>> {
    let mut out: Vec<Vec<Chunk>> = vec![Vec::new(); lanes];
    for &e in order {
        let lane = (0..lanes).min_by_key(|&l| (out[l].len(), l)).unwrap_or(0);
        let len = lengths[e];
        out[lane].extend((0..len.div_ceil(chunk)).map(|k| Chunk {
            episode: e,
            offset: k * chunk,
            len: chunk.min(len - k * chunk),
        }));
    }
    out
}

/// Gradient step `k` of `lanes`: inputs `[B, T, d]`, targets `[B, T, m]`, the loss mask
/// `[B, T, 1]` (1 on real steps), `keep` `[B, 1]` (0 where a lane starts an episode) and the
/// number of real steps.
pub(crate) struct Batch {
    pub inputs: Tensor<3>,
    pub targets: Tensor<3>,
    pub mask: Tensor<3>,
    pub keep: Tensor<2>,
    pub steps: usize,
}

pub(crate) fn batch(
    data: &Sequences,
    starts: &[usize],
    lanes: &[Vec<Chunk>],
    k: usize,
    t: usize,
    device: &Device,
) -> Batch {
    let b = lanes.len();
    let d = data.input_len;
    let m = data.target_len;
    let mut inputs = vec![0.0f32; b * t * d];
    let mut targets = vec![0.0f32; b * t * m];
    let mut mask = vec![0.0f32; b * t];
    let mut keep = vec![0.0f32; b];
    let mut steps = 0;
    for (lane, chunks) in lanes.iter().enumerate() {
        let Some(c) = chunks.get(k) else { continue };
        keep[lane] = if c.offset == 0 { 0.0 } else { 1.0 };
        let row = starts[c.episode] + c.offset;
        let at = lane * t;
        inputs[at * d..(at + c.len) * d].copy_from_slice(&data.inputs[row * d..(row + c.len) * d]);
        if !data.targets.is_empty() {
            targets[at * m..(at + c.len) * m].copy_from_slice(&data.targets[row * m..(row + c.len) * m]);
        }
        mask[at..at + c.len].fill(1.0);
        steps += c.len;
    }
    Batch {
        inputs: Tensor::from_data(TensorData::new(inputs, [b, t, d]), device),
        targets: Tensor::from_data(TensorData::new(targets, [b, t, m]), device),
        mask: Tensor::from_data(TensorData::new(mask, [b, t, 1]), device),
        keep: Tensor::from_data(TensorData::new(keep, [b, 1]), device),
        steps,
    }
}

/// The trained network (on the training device; `valid()` it for inference) and the mean
/// squared error per epoch (over real steps and both outputs, as it was while training).
#[derive(Debug, Clone)]
pub struct Trained {
    pub model: Dbsoc,
    pub epoch_loss: Vec<f64>,
}

/// Trains `model` (on `device`, an autodiff device) on `data`; `progress(epoch, loss, model)` is
/// called after each epoch (0-based) with the network as it then is, e.g. to score held-out data.
pub fn train(
    model: Dbsoc,
    data: &Episodes,
    config: &TrainConfig,
    device: &Device,
    progress: &mut dyn FnMut(usize, f64, &Dbsoc),
) -> Result<Trained> {
    let (model, epoch_loss) = train_recurrent(model, &data.sequences(), config, device, &mut |e, l, m| {
        progress(e, l, m);
        ControlFlow::Continue(())
    })?;
    Ok(Trained { model, epoch_loss })
}

/// The loop of [`train`] for any [`Recurrent`] network: the trained network and the training
/// MSE per epoch run. `progress` may end the training after any epoch with
/// `ControlFlow::Break` (early stopping).
pub(crate) fn train_recurrent<M: Recurrent>(
    model: M,
    data: &Sequences,
    config: &TrainConfig,
    device: &Device,
    progress: &mut dyn FnMut(usize, f64, &M) -> ControlFlow<()>,
) -> Result<(M, Vec<f64>)> {
    config.validate()?;
    data.check(&model, true)?;
    if !device.is_autodiff() {
        return Err(AlgoError::config("training needs an autodiff device (cpu_autodiff)"));
    }
    crate::nn::seeded(device, config.seed, || {
        let optimizer = if config.weight_decay > 0.0 {
            AdamWConfig::new().with_weight_decay(config.weight_decay as f32).init()
        } else {
            AdamConfig::new().init()
        };
        train_seeded(model, data, config, device, progress, optimizer)
    })
}

fn train_seeded<M: Recurrent>(
    model: M,
    data: &Sequences,
    config: &TrainConfig,
    device: &Device,
    progress: &mut dyn FnMut(usize, f64, &M) -> ControlFlow<()>,
    mut optimizer: ModuleOptimizer,
) -> Result<(M, Vec<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut model = model;
    let starts = data.starts();
    let mut order: Vec<usize> = (0..data.lengths.len()).collect();
    let mut epoch_loss = Vec::with_capacity(config.epochs);
    let t = config.chunk;
    let m = data.target_len;
    for epoch in 0..config.epochs {
        order.shuffle(&mut rng);
        let lanes = lanes(data.lengths, &order, config.batch_size, t);
        let rounds = lanes.iter().map(Vec::len).max().unwrap_or(0);
        let mut state: Vec<State> = model.initial_state(config.batch_size, device);
        let mut sum = 0.0f64;
        for k in 0..rounds {
            let b = batch(data, &starts, &lanes, k, t, device);
            let start = state.into_iter().map(|s| s.masked(&b.keep)).collect();
            let (pred, end) = model.forward(b.inputs, Some(start));
            let diff = (pred - b.targets) * b.mask;
            let loss = (diff.clone() * diff).sum().div_scalar((m * b.steps) as f64);
            sum += f64::from(super::super::policy::to_vec(loss.clone())[0]) * b.steps as f64;
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optimizer.step(config.learning_rate, model, grads);
            state = end.into_iter().map(State::detach).collect();
        }
        let mean = sum / data.steps() as f64;
        epoch_loss.push(mean);
        if progress(epoch, mean, &model).is_break() {
            break;
        }
    }
    Ok((model, epoch_loss))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn episodes_are_dealt_whole_and_in_order_onto_the_emptiest_lane() {
        let l = lanes(&[45, 20, 5], &[0, 1, 2], 2, 20);
        let short = |c: &Chunk| (c.episode, c.offset, c.len);
        assert_eq!(
            l[0].iter().map(short).collect::<Vec<_>>(),
            vec![(0, 0, 20), (0, 20, 20), (0, 40, 5)]
        );
        assert_eq!(l[1].iter().map(short).collect::<Vec<_>>(), vec![(1, 0, 20), (2, 0, 5)]);
    }
}
