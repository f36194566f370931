//! The MLP regressor: `nn`'s MLP (linear layers, ReLU or tanh) trained on single rows with Adam
//! (AdamW with weight decay) on the mean squared error, shuffled minibatches (seeded).

use std::ops::ControlFlow;

use burn::module::Module;
use burn::optim::{AdamConfig, AdamWConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::nn::mlp::Mlp;
use crate::nn::policy::to_vec;
use crate::Result;

/// Rows per forward call when predicting: the same chunks for the same rows, whatever else runs.
const PREDICT_ROWS: usize = 4096;

/// The MLP's outputs for `x` (`rows × input`), on the CPU without gradients.
pub(crate) fn predict(model: &Mlp, x: &[f32], input: usize) -> Vec<f32> {
    let device = crate::nn::cpu();
    let model = model.valid().to_device(&device);
    let mut out = Vec::new();
    for chunk in x.chunks(PREDICT_ROWS * input) {
        let n = chunk.len() / input;
        let t = Tensor::<2>::from_data(TensorData::new(chunk.to_vec(), [n, input]), &device);
        out.extend(to_vec(model.forward(t)));
    }
    out
}

/// What one training run takes.
pub(crate) struct MlpTraining<'a> {
    pub x: &'a [f32],
    pub input: usize,
    pub y: &'a [f32],
    pub output: usize,
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    pub weight_decay: f64,
    pub seed: u64,
}

/// Trains `model` (on the autodiff `device`); `after_epoch(epoch, model)` may stop it.
pub(crate) fn train(
    model: Mlp,
    t: &MlpTraining,
    device: &Device,
    after_epoch: &mut dyn FnMut(usize, &Mlp) -> ControlFlow<()>,
) -> Result<Mlp> {
    let mut optimizer: ModuleOptimizer = if t.weight_decay > 0.0 {
        AdamWConfig::new().with_weight_decay(t.weight_decay as f32).init()
    } else {
        AdamConfig::new().init()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(t.seed);
    let n = t.y.len() / t.output;
    let mut order: Vec<usize> = (0..n).collect();
    let mut model = model;
    for epoch in 0..t.epochs {
        order.shuffle(&mut rng);
        for batch in order.chunks(t.batch_size) {
            let b = batch.len();
            let xs: Vec<f32> = batch
                .iter()
                .flat_map(|&i| t.x[i * t.input..(i + 1) * t.input].iter().copied())
                .collect();
            let ys: Vec<f32> = batch
                .iter()
                .flat_map(|&i| t.y[i * t.output..(i + 1) * t.output].iter().copied())
                .collect();
            let x = Tensor::<2>::from_data(TensorData::new(xs, [b, t.input]), device);
            let y = Tensor::<2>::from_data(TensorData::new(ys, [b, t.output]), device);
            let diff = model.forward(x) - y;
            let loss = (diff.clone() * diff).sum().div_scalar((b * t.output) as f64);
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optimizer.step(t.learning_rate, model, grads);
        }
        if after_epoch(epoch, &model).is_break() {
            break;
        }
    }
    Ok(model)
}
