//! A unidirectional LSTM layer whose four gates share one input and one recurrent matrix.
//!
//! burn's `nn::Lstm` computes each gate with its own pair of matrix products and writes every
//! step into the output with a `slice_assign`: per step 8 products plus an assignment, each a
//! node of the autodiff graph. Here the input projection of all steps is one product
//! `[B·T, in] × [in, 4H]` before the recurrence, and each step adds one `[B, H] × [H, 4H]`
//! product — the layout cuDNN and PyTorch use, and what makes DBSoC's training affordable on a
//! CPU. The gate equations are the standard ones (PyTorch's gate order i, f, g, o):
//!
//! ```text
//! [i f g o] = x_t W_x + h_{t−1} W_h + b
//! c_t = σ(f) ⊙ c_{t−1} + σ(i) ⊙ tanh(g)
//! h_t = σ(o) ⊙ tanh(c_t)
//! ```
//!
//! Tested against burn's `Lstm` on the same weights and against central finite differences.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::{sigmoid, tanh};
use burn::tensor::{Device, Tensor};

/// An LSTM state: cell and hidden, each `[B, H]`.
#[derive(Debug, Clone)]
pub struct State {
    pub cell: Tensor<2>,
    pub hidden: Tensor<2>,
}

impl State {
    pub fn zeros(batch: usize, hidden: usize, device: &Device) -> Self {
        State {
            cell: Tensor::zeros([batch, hidden], device),
            hidden: Tensor::zeros([batch, hidden], device),
        }
    }

    /// The same values cut from the autodiff graph: truncated back-propagation through time.
    pub fn detach(self) -> Self {
        State {
            cell: self.cell.detach(),
            hidden: self.hidden.detach(),
        }
    }

    /// Rows multiplied by `keep` (`[B, 1]`, 1 to carry the state on, 0 to start afresh).
    pub fn masked(self, keep: &Tensor<2>) -> Self {
        State {
            cell: self.cell * keep.clone(),
            hidden: self.hidden * keep.clone(),
        }
    }
}

#[derive(Module, Debug)]
pub struct LstmLayer {
    /// `in → 4H`, with the bias of all four gates.
    pub(crate) input: Linear,
    /// `H → 4H`, no bias (one bias per gate is enough).
    pub(crate) recurrent: Linear,
    #[module(skip)]
    hidden: usize,
}

impl LstmLayer {
    /// A layer with burn's default `Linear` initialisation (uniform in ±1/√fan_in, as PyTorch).
    pub fn new(input: usize, hidden: usize, device: &Device) -> Self {
        LstmLayer {
            input: LinearConfig::new(input, 4 * hidden).init(device),
            recurrent: LinearConfig::new(hidden, 4 * hidden).with_bias(false).init(device),
            hidden,
        }
    }

    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// `[B, T, in]` from `state` (zeros if `None`) → the hidden state of every step
    /// `[B, T, H]` and the state after the last step.
    pub fn forward(&self, x: Tensor<3>, state: Option<State>) -> (Tensor<3>, State) {
        let [b, t_len, _] = x.dims();
        let device = x.device();
        let projected = self.input.forward(x);
        let State { mut cell, mut hidden } = state.unwrap_or_else(|| State::zeros(b, self.hidden, &device));
        let mut outputs = Vec::with_capacity(t_len);
        for t in 0..t_len {
            let gates =
                projected.clone().narrow(1, t, 1).reshape([b, 4 * self.hidden]) + self.recurrent.forward(hidden);
            let [i, f, g, o]: [Tensor<2>; 4] = match gates.chunk(4, 1).try_into() {
                Ok(parts) => parts,
                Err(_) => unreachable!("4H columns always split into 4 gates"),
            };
            cell = sigmoid(f) * cell + sigmoid(i) * tanh(g);
            hidden = sigmoid(o) * tanh(cell.clone());
            outputs.push(hidden.clone());
        }
        (Tensor::stack(outputs, 1), State { cell, hidden })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::policy::to_vec;
    use crate::nn::{cpu, cpu_autodiff, seeded};
    use burn::module::Param;
    use burn::nn::{GateController, LstmConfig, LstmState};
    use burn::tensor::TensorData;

    fn input(b: usize, t: usize, d: usize, device: &Device) -> Tensor<3> {
        let values: Vec<f32> = (0..b * t * d).map(|k| ((k * 37 % 17) as f32 / 8.0) - 1.0).collect();
        Tensor::from_data(TensorData::new(values, [b, t, d]), device)
    }

    /// burn's own LSTM with this layer's weights: gate k of ours is columns kH..(k+1)H.
    fn as_burn_lstm(layer: &LstmLayer, device: &Device) -> burn::nn::Lstm {
        let h = layer.hidden;
        let [d, _] = layer.input.weight.dims();
        let mut lstm = LstmConfig::new(d, h, true).init(device);
        let gate = |k: usize| {
            let mut g = GateController::new(d, h, true, burn::nn::Initializer::Zeros, device);
            g.input_transform.weight = Param::from_tensor(layer.input.weight.val().narrow(1, k * h, h));
            g.input_transform.bias = layer
                .input
                .bias
                .as_ref()
                .map(|bias| Param::from_tensor(bias.val().narrow(0, k * h, h)));
            g.hidden_transform.weight = Param::from_tensor(layer.recurrent.weight.val().narrow(1, k * h, h));
            g
        };
        lstm.input_gate = gate(0);
        lstm.forget_gate = Some(gate(1));
        lstm.cell_gate = gate(2);
        lstm.output_gate = gate(3);
        lstm
    }

    #[test]
    fn the_fused_layer_computes_what_burns_lstm_computes_on_the_same_weights() {
        let device = cpu();
        let layer = seeded(&device, 11, || LstmLayer::new(3, 5, &device));
        // burn's Lstm draws its (replaced) initial weights: take a turn on the random stream.
        let burn_lstm = seeded(&device, 12, || as_burn_lstm(&layer, &device));
        let x = input(2, 6, 3, &device);
        let start = State {
            cell: Tensor::from_data(
                TensorData::new((0..10).map(|k| k as f32 * 0.1 - 0.5).collect(), [2, 5]),
                &device,
            ),
            hidden: Tensor::from_data(
                TensorData::new((0..10).map(|k| 0.3 - k as f32 * 0.05).collect(), [2, 5]),
                &device,
            ),
        };
        let (ours, ours_end) = layer.forward(x.clone(), Some(start.clone()));
        let (theirs, theirs_end) = burn_lstm.forward(x, Some(LstmState::new(start.cell, start.hidden)));
        let close = |a: Vec<f32>, b: Vec<f32>| {
            assert_eq!(a.len(), b.len());
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() < 1e-5, "{a:?} vs {b:?}");
            }
        };
        close(to_vec(ours), to_vec(theirs));
        close(to_vec(ours_end.cell), to_vec(theirs_end.cell));
        close(to_vec(ours_end.hidden), to_vec(theirs_end.hidden));
    }

    #[test]
    fn gradients_match_central_finite_differences() {
        // L = Σ_t Σ_j w_tj h_tj for fixed w; d L / d W_x and d L / d W_h by autodiff against
        // (L(θ+ε) − L(θ−ε)) / 2ε on every weight of a 2-input, 3-unit layer over 4 steps.
        let device = cpu_autodiff();
        let layer = seeded(&device, 5, || LstmLayer::new(2, 3, &device));
        let x = input(1, 4, 2, &device);
        let w: Tensor<3> = Tensor::from_data(
            TensorData::new((0..12).map(|k| (k as f32 * 0.7).sin()).collect(), [1, 4, 3]),
            &device,
        );
        let loss = |layer: &LstmLayer| (layer.forward(x.clone(), None).0 * w.clone()).sum();
        let grads = loss(&layer).backward();
        for which in ["input", "recurrent"] {
            let param = |l: &LstmLayer| match which {
                "input" => l.input.weight.val(),
                _ => l.recurrent.weight.val(),
            };
            let analytic = to_vec(param(&layer).grad(&grads).unwrap());
            let base = to_vec(param(&layer));
            let dims = param(&layer).dims();
            let eps = 1e-2f32;
            for k in 0..base.len() {
                let shifted = |delta: f32| {
                    let mut v = base.clone();
                    v[k] += delta;
                    let tensor = Tensor::<2>::from_data(TensorData::new(v, dims), &device);
                    let mut l = layer.clone();
                    match which {
                        "input" => l.input.weight = Param::from_tensor(tensor),
                        _ => l.recurrent.weight = Param::from_tensor(tensor),
                    }
                    to_vec(loss(&l))[0]
                };
                let numeric = (shifted(eps) - shifted(-eps)) / (2.0 * eps);
                assert!(
                    (numeric - analytic[k]).abs() < 2e-3 + 1e-2 * analytic[k].abs(),
                    "{which} weight {k}: finite differences {numeric}, autodiff {}",
                    analytic[k]
                );
            }
        }
    }
}
