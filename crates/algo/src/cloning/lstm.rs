//! The LSTM regressor: DBSoC's fused LSTM layers (`nn::dbsoc`'s `LstmLayer`) stacked, then a
//! linear head to the action, trained by DBSoC's truncated BPTT loop (`nn::dbsoc::train`).

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::{Device, Tensor};

use crate::nn::dbsoc::lstm::{LstmLayer, State};
use crate::nn::dbsoc::train::Recurrent;
use crate::{AlgoError, Result};

/// LSTM layers of `hidden` sizes from `input` values per step, a linear head to `output`.
#[derive(Module, Debug)]
pub struct LstmNet {
    lstms: Vec<LstmLayer>,
    head: Linear,
    #[module(skip)]
    input: usize,
    #[module(skip)]
    output: usize,
}

impl LstmNet {
    /// Freshly initialised (draws from the device's random stream: call inside `nn::seeded`).
    pub fn new(input: usize, hidden: &[usize], output: usize, device: &Device) -> Result<LstmNet> {
        if input == 0 || output == 0 || hidden.is_empty() || hidden.contains(&0) {
            return Err(AlgoError::config(format!(
                "param `hidden` (the LSTM layers' sizes) must be positive and not empty, got {hidden:?}"
            )));
        }
        let mut lstms = Vec::with_capacity(hidden.len());
        let mut last = input;
        for &h in hidden {
            lstms.push(LstmLayer::new(last, h, device));
            last = h;
        }
        Ok(LstmNet {
            lstms,
            head: LinearConfig::new(last, output).init(device),
            input,
            output,
        })
    }
}

impl Recurrent for LstmNet {
    fn input_len(&self) -> usize {
        self.input
    }
    fn output_len(&self) -> usize {
        self.output
    }
    fn initial_state(&self, batch: usize, device: &Device) -> Vec<State> {
        self.lstms
            .iter()
            .map(|l| State::zeros(batch, l.hidden(), device))
            .collect()
    }
    fn forward(&self, x: Tensor<3>, state: Option<Vec<State>>) -> (Tensor<3>, Vec<State>) {
        let mut starts: Vec<Option<State>> = match state {
            Some(s) => s.into_iter().map(Some).collect(),
            None => Vec::new(),
        };
        starts.resize(self.lstms.len(), None);
        let mut seq = x;
        let mut ends = Vec::with_capacity(self.lstms.len());
        for (layer, start) in self.lstms.iter().zip(starts) {
            let (out, end) = layer.forward(seq, start);
            seq = out;
            ends.push(end);
        }
        (self.head.forward(seq), ends)
    }
}
