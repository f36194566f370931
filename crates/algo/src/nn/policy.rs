//! A TACO sub-policy (thesis §6.4): two separate networks over the state, one for the action
//! and one for STOP.
//!
//! - Continuous actions: the action network outputs the mean μ(s) of a Gaussian with a fixed
//!   scale σ per dimension, log π(a|s) = Σ_j [−½((a_j − μ_j)/σ)² − log σ − ½ log 2π].
//! - Discrete actions: the action network outputs logits of a categorical distribution.
//! - STOP: the STOP network outputs two logits, a 2-way softmax over (continue, STOP).
//!
//! Dropout sits only in the STOP network; its rate can be changed between epochs
//! ([`SubPolicy::set_stop_dropout`]).

use burn::module::Module;
use burn::tensor::activation::{log_softmax, softmax};
use burn::tensor::{Device, Int, Tensor, TensorData};

use super::mlp::{check_rate, Mlp, MlpConfig, Nonlinearity};
use crate::{AlgoError, Result};

const LOG_SQRT_2PI: f64 = 0.918_938_533_204_672_7;

/// The action space of a sub-policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ActionSpace {
    /// `dim`-dimensional actions, Gaussian with the fixed standard deviation `scale`.
    Continuous { dim: usize, scale: f64 },
    /// One of `n` actions.
    Discrete { n: usize },
}

impl ActionSpace {
    fn outputs(&self) -> usize {
        match *self {
            ActionSpace::Continuous { dim, .. } => dim,
            ActionSpace::Discrete { n } => n,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SubPolicyConfig {
    pub state_dim: usize,
    pub action: ActionSpace,
    /// Hidden sizes of the action network.
    pub action_hidden: Vec<usize>,
    /// Hidden sizes of the STOP network.
    pub stop_hidden: Vec<usize>,
    pub nonlinearity: Nonlinearity,
    /// Initial dropout rate of the STOP network, in [0, 1).
    pub stop_dropout: f64,
}

#[derive(Module, Debug)]
pub struct SubPolicy {
    action: Mlp,
    stop: Mlp,
    #[module(skip)]
    space: ActionSpace,
}

/// A batch of actions: `[N, dim]` (continuous) or `[N]` indices (discrete).
#[derive(Debug, Clone)]
pub enum Actions {
    Continuous(Tensor<2>),
    Discrete(Tensor<1, Int>),
}

/// Actions as plain rows, to build a tensor batch from.
#[derive(Debug, Clone, Copy)]
pub enum ActionRows<'a> {
    /// Row-major `N × dim`.
    Continuous(&'a [f32]),
    Discrete(&'a [usize]),
}

impl ActionRows<'_> {
    /// Checks the rows against the action space: the kind, `rows × dim` values, finite values
    /// or indices below `n`.
    pub fn check(&self, space: ActionSpace, rows: usize) -> Result<()> {
        match (*self, space) {
            (ActionRows::Continuous(a), ActionSpace::Continuous { dim, .. }) => {
                if a.len() != rows * dim {
                    return Err(AlgoError::input(format!(
                        "actions have {} values, expected rows × dim = {}",
                        a.len(),
                        rows * dim
                    )));
                }
                if a.iter().any(|x| !x.is_finite()) {
                    return Err(AlgoError::input("actions must be finite"));
                }
            }
            (ActionRows::Discrete(a), ActionSpace::Discrete { n }) => {
                if a.len() != rows {
                    return Err(AlgoError::input(format!(
                        "actions have {} values, expected {rows}",
                        a.len()
                    )));
                }
                if let Some(bad) = a.iter().find(|&&x| x >= n) {
                    return Err(AlgoError::input(format!(
                        "action index {bad} out of range for {n} actions"
                    )));
                }
            }
            _ => return Err(AlgoError::input("actions do not match the sub-policy's action space")),
        }
        Ok(())
    }

    /// The tensor batch of the rows at `index`; an error if the kind does not match `space`
    /// or an index is past the rows.
    pub fn select(&self, space: ActionSpace, index: &[usize], device: &Device) -> Result<Actions> {
        let past = |rows: usize| {
            index
                .iter()
                .find(|&&i| i >= rows)
                .map(|i| AlgoError::input(format!("row {i} of {rows} actions")))
        };
        match (*self, space) {
            (ActionRows::Continuous(a), ActionSpace::Continuous { dim, .. }) => {
                if let Some(e) = past(a.len() / dim) {
                    return Err(e);
                }
                let v: Vec<f32> = index
                    .iter()
                    .flat_map(|&i| a[i * dim..(i + 1) * dim].iter().copied())
                    .collect();
                Ok(Actions::Continuous(Tensor::from_data(
                    TensorData::new(v, [index.len(), dim]),
                    device,
                )))
            }
            (ActionRows::Discrete(a), ActionSpace::Discrete { .. }) => {
                if let Some(e) = past(a.len()) {
                    return Err(e);
                }
                let v: Vec<i64> = index.iter().map(|&i| a[i] as i64).collect();
                Ok(Actions::Discrete(Tensor::from_data(
                    TensorData::new(v, [index.len()]),
                    device,
                )))
            }
            _ => Err(AlgoError::input("actions do not match the sub-policy's action space")),
        }
    }
}

/// Per-step log-probabilities of a batch, each `[N]`.
#[derive(Debug, Clone)]
pub struct StepLogProbs {
    /// log π(a_t | s_t).
    pub action: Tensor<1>,
    /// log P(STOP | s_t).
    pub stop: Tensor<1>,
    /// log P(continue | s_t) = log(1 − P(STOP | s_t)).
    pub go: Tensor<1>,
}

impl SubPolicyConfig {
    pub fn init(&self, device: &Device) -> Result<SubPolicy> {
        match self.action {
            ActionSpace::Continuous { dim, scale } => {
                if dim == 0 || !(scale.is_finite() && scale > 0.0) {
                    return Err(AlgoError::config(format!(
                        "continuous actions need dim > 0 and a positive finite scale, got dim {dim}, scale {scale}"
                    )));
                }
            }
            ActionSpace::Discrete { n } => {
                if n < 2 {
                    return Err(AlgoError::config(format!(
                        "discrete actions need at least 2 choices, got {n}"
                    )));
                }
            }
        }
        check_rate(self.stop_dropout)?;
        let action = MlpConfig {
            input: self.state_dim,
            hidden: self.action_hidden.clone(),
            output: self.action.outputs(),
            nonlinearity: self.nonlinearity,
            dropout: 0.0,
        }
        .init(device)?;
        let stop = MlpConfig {
            input: self.state_dim,
            hidden: self.stop_hidden.clone(),
            output: 2,
            nonlinearity: self.nonlinearity,
            dropout: self.stop_dropout,
        }
        .init(device)?;
        Ok(SubPolicy {
            action,
            stop,
            space: self.action,
        })
    }
}

impl SubPolicy {
    pub fn action_space(&self) -> ActionSpace {
        self.space
    }

    pub fn stop_dropout(&self) -> f64 {
        self.stop.dropout()
    }

    pub fn set_stop_dropout(&mut self, rate: f64) -> Result<()> {
        self.stop.set_dropout(rate)
    }

    /// The action network's output: the Gaussian mean (continuous) or logits (discrete), `[N, k]`.
    pub fn action_output(&self, states: Tensor<2>) -> Tensor<2> {
        self.action.forward(states)
    }

    /// log (P(continue), P(STOP)) per state, `[N, 2]`.
    pub fn stop_log_probs(&self, states: Tensor<2>) -> Tensor<2> {
        log_softmax(self.stop.forward(states), 1)
    }

    /// Each network runs once over all N states `[N, d]`; the actions must match the action
    /// space (`[N, dim]` continuous, `[N]` indices below n).
    pub fn log_probs(&self, states: Tensor<2>, actions: &Actions) -> Result<StepLogProbs> {
        let n = states.dims()[0];
        let rows = match actions {
            Actions::Continuous(a) => a.dims()[0],
            Actions::Discrete(a) => a.dims()[0],
        };
        if rows != n {
            return Err(AlgoError::input(format!("{n} states but {rows} actions")));
        }
        let action = match (actions, self.space) {
            (Actions::Continuous(a), ActionSpace::Continuous { dim, scale }) => {
                if a.dims()[1] != dim {
                    return Err(AlgoError::input(format!(
                        "actions have {} columns, expected {dim}",
                        a.dims()[1]
                    )));
                }
                let z = (a.clone() - self.action.forward(states.clone())).div_scalar(scale);
                let constant = dim as f64 * (scale.ln() + LOG_SQRT_2PI);
                (z.clone() * z)
                    .sum_dim(1)
                    .mul_scalar(-0.5)
                    .sub_scalar(constant)
                    .reshape([n])
            }
            (Actions::Discrete(a), ActionSpace::Discrete { .. }) => log_softmax(self.action.forward(states.clone()), 1)
                .gather(1, a.clone().reshape([n, 1]))
                .reshape([n]),
            _ => {
                return Err(AlgoError::input(format!(
                    "actions do not match the action space {:?}",
                    self.space
                )))
            }
        };
        let stop = self.stop_log_probs(states);
        Ok(StepLogProbs {
            action,
            go: stop.clone().narrow(1, 0, 1).reshape([n]),
            stop: stop.narrow(1, 1, 1).reshape([n]),
        })
    }

    /// Evaluation of `n` states (row-major `states`, `n × d`) without gradients or dropout:
    /// the action network's output per state (the mean, or the categorical probabilities) and
    /// P(STOP) per state.
    pub fn predict(&self, states: &[f32], state_dim: usize) -> Result<(Vec<f32>, Vec<f32>)> {
        if state_dim == 0 || !states.len().is_multiple_of(state_dim) {
            return Err(AlgoError::input(format!(
                "{} state values are not rows of state_dim {state_dim}",
                states.len()
            )));
        }
        let model = self.valid();
        let device = model.devices().into_iter().next().unwrap_or_else(super::cpu);
        let n = states.len() / state_dim;
        let x = Tensor::<2>::from_data(TensorData::new(states.to_vec(), [n, state_dim]), &device);
        let mut out = model.action.forward(x.clone());
        if let ActionSpace::Discrete { .. } = self.space {
            out = softmax(out, 1);
        }
        let p_stop = softmax(model.stop.forward(x), 1).narrow(1, 1, 1);
        Ok((to_vec(out), to_vec(p_stop)))
    }
}

/// A float tensor's values, row-major.
pub fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec_as::<f32>().unwrap_or_default()
}
