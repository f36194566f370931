//! A multilayer perceptron: `input → hidden… → output`, a nonlinearity (and dropout, when its
//! rate is above 0) after each hidden layer, a linear output layer.

use crate::{AlgoError, Result};
use burn::module::Module;
use burn::nn::activation::{Activation, ActivationConfig};
use burn::nn::{Dropout, DropoutConfig, Linear, LinearConfig};
use burn::tensor::{Device, Tensor};

/// The hidden layers' nonlinearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Nonlinearity {
    Relu,
    Tanh,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MlpConfig {
    pub input: usize,
    pub hidden: Vec<usize>,
    pub output: usize,
    pub nonlinearity: Nonlinearity,
    /// Dropout rate after each hidden layer, in [0, 1); 0 disables it.
    pub dropout: f64,
}

#[derive(Module, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
    activation: Activation,
    dropout: Dropout,
}

/// Checks a dropout rate: finite and in [0, 1).
pub(crate) fn check_rate(rate: f64) -> Result<()> {
    if rate.is_finite() && (0.0..1.0).contains(&rate) {
        Ok(())
    } else {
        Err(AlgoError::config(format!("dropout rate must be in [0, 1), got {rate}")))
    }
}

impl MlpConfig {
    /// The network with freshly initialised weights (burn's default initialiser, drawn from
    /// the device's random stream).
    pub fn init(&self, device: &Device) -> Result<Mlp> {
        if self.input == 0 || self.output == 0 || self.hidden.contains(&0) {
            return Err(AlgoError::config(format!(
                "MLP layer sizes must be positive, got input {}, hidden {:?}, output {}",
                self.input, self.hidden, self.output
            )));
        }
        check_rate(self.dropout)?;
        let mut sizes = Vec::with_capacity(self.hidden.len() + 2);
        sizes.push(self.input);
        sizes.extend_from_slice(&self.hidden);
        sizes.push(self.output);
        let layers = sizes
            .windows(2)
            .map(|w| LinearConfig::new(w[0], w[1]).init(device))
            .collect();
        let activation = match self.nonlinearity {
            Nonlinearity::Relu => ActivationConfig::Relu,
            Nonlinearity::Tanh => ActivationConfig::Tanh,
        }
        .init(device);
        Ok(Mlp {
            layers,
            activation,
            dropout: DropoutConfig::new(self.dropout).init(),
        })
    }
}

impl Mlp {
    /// `[N, input] → [N, output]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        let mut x = x;
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(x);
            if i < last {
                x = self.dropout.forward(self.activation.forward(x));
            }
        }
        x
    }

    pub fn dropout(&self) -> f64 {
        self.dropout.prob
    }

    /// Changes the dropout rate (e.g. per epoch). Dropout acts only on autodiff devices and in
    /// training mode, so evaluation on [`cpu`](super::cpu) or after `valid()` is deterministic.
    pub fn set_dropout(&mut self, rate: f64) -> Result<()> {
        check_rate(rate)?;
        self.dropout.prob = rate;
        Ok(())
    }
}
