//! Inference: whole episodes at once, and one frame at a time on the robot.
//!
//! Both carry the LSTM state from the first step of an episode to its last, as training does
//! across its chunks (see [`super::train`]), so a prediction depends on the whole history seen.

use burn::module::Module;
use burn::tensor::{Tensor, TensorData};

use super::lstm::State;
use super::train::{batch, lanes, Episodes, Recurrent, Sequences};
use super::Dbsoc;
use crate::nn::policy::to_vec;
use crate::{AlgoError, Result};

/// Steps per forward call in [`predict`]: long enough that per-call overhead is small, short
/// enough that the CNN's activations of `lanes × PREDICT_CHUNK` images stay small.
const PREDICT_CHUNK: usize = 100;
/// Episodes predicted side by side in [`predict`].
const PREDICT_LANES: usize = 16;

/// (v, ω) for every step of every episode, `Σ lengths × 2` in the order of `data.inputs`
/// (`data.targets` is ignored and may be empty). Runs on the CPU without gradients.
pub fn predict(model: &Dbsoc, data: &Episodes) -> Result<Vec<f32>> {
    predict_sequences(model, &data.sequences())
}

/// [`predict`] for any [`Recurrent`] network: `Σ lengths × output_len` values. Deterministic:
/// the same network and the same episodes give the same bits, whatever ran before.
pub(crate) fn predict_sequences<M: Recurrent>(model: &M, data: &Sequences) -> Result<Vec<f32>> {
    data.check(model, false)?;
    let model = model.valid();
    let device = crate::nn::cpu();
    let model = model.to_device(&device);
    let no_targets = Sequences { targets: &[], ..*data };
    let starts = data.starts();
    let order: Vec<usize> = (0..data.lengths.len()).collect();
    let lanes = lanes(
        data.lengths,
        &order,
        PREDICT_LANES.min(data.lengths.len()),
        PREDICT_CHUNK,
    );
    let rounds = lanes.iter().map(Vec::len).max().unwrap_or(0);
    let m = model.output_len();
    let mut out = vec![0.0f32; m * data.steps()];
    let mut state = model.initial_state(lanes.len(), &device);
    for k in 0..rounds {
        let b = batch(&no_targets, &starts, &lanes, k, PREDICT_CHUNK, &device);
        let start = state.into_iter().map(|s| s.masked(&b.keep)).collect();
        let (pred, end) = model.forward(b.inputs, Some(start));
        let pred = to_vec(pred);
        for (lane, chunks) in lanes.iter().enumerate() {
            let Some(c) = chunks.get(k) else { continue };
            let row = starts[c.episode] + c.offset;
            let at = lane * PREDICT_CHUNK;
            out[row * m..(row + c.len) * m].copy_from_slice(&pred[at * m..(at + c.len) * m]);
        }
        state = end;
    }
    Ok(out)
}

/// A trained network answering one frame at a time, carrying its LSTM state between frames:
/// what runs on the robot at 10 Hz.
pub struct Predictor {
    model: Dbsoc,
    state: Vec<State>,
}

impl Predictor {
    /// Starts an episode with `model` (moved to the CPU, gradients off).
    pub fn new(model: &Dbsoc) -> Self {
        let device = crate::nn::cpu();
        let model = model.valid().to_device(&device);
        let state = model.initial_state(1, &device);
        Predictor { model, state }
    }

    /// Forgets the history: the next frame starts a new episode.
    pub fn reset(&mut self) {
        self.state = self.model.initial_state(1, &crate::nn::cpu());
    }

    /// (v, ω) for the next frame (`input_len` values: the image row-major or the vector).
    pub fn step(&mut self, frame: &[f32]) -> Result<[f32; 2]> {
        let d = self.model.input_len();
        if frame.len() != d {
            return Err(AlgoError::input(format!(
                "a frame has {} values, the network takes {d}",
                frame.len()
            )));
        }
        if frame.iter().any(|x| !x.is_finite()) {
            return Err(AlgoError::input("frame values must be finite"));
        }
        let x = Tensor::<3>::from_data(TensorData::new(frame.to_vec(), [1, 1, d]), &crate::nn::cpu());
        let state = std::mem::take(&mut self.state);
        let (y, end) = self.model.forward(x, Some(state));
        self.state = end;
        let y = to_vec(y);
        Ok([y[0], y[1]])
    }
}
