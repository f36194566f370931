//! Behavioural cloning of one sub-policy with Adam on weighted rows.
//!
//! Each row t is a state s_t, an action a_t and three weights; the loss minimised is
//!
//! ```text
//! −(1/B) Σ_{t ∈ batch} [w^a_t log π(a_t|s_t) + w^s_t log P(STOP|s_t) + w^c_t log P(continue|s_t)]
//! ```
//!
//! GT-BC uses w^a = 1 and STOP labels as (w^s, w^c) = (1, 0) or (0, 1) ([`Rows::from_labels`]);
//! TACO will use its alignment posteriors as the weights, held fixed during a gradient step.
//! The STOP network's dropout decays linearly from the configured rate at the first epoch to 0
//! at the last ([`dropout_at`]).

use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::mlp::check_rate;
use super::policy::{ActionRows, SubPolicy};
use crate::taco::align::Posteriors;
use crate::{AlgoError, Result};

/// Per-row weights, each ≥ 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    /// w^a: weight of log π(a|s).
    pub action: Vec<f32>,
    /// w^s: weight of log P(STOP|s).
    pub stop: Vec<f32>,
    /// w^c: weight of log P(continue|s).
    pub go: Vec<f32>,
}

/// Training rows, `n` of them.
#[derive(Debug, Clone)]
pub struct Rows<'a> {
    /// Row-major `n × state_dim`.
    pub states: &'a [f32],
    pub state_dim: usize,
    pub actions: ActionRows<'a>,
    pub weights: Weights,
}

impl<'a> Rows<'a> {
    /// Rows with a per-row weight w and STOP labels: w^a = w, (w^s, w^c) = (w, 0) where the
    /// label is STOP and (0, w) where it is not.
    pub fn from_labels(
        states: &'a [f32],
        state_dim: usize,
        actions: ActionRows<'a>,
        stop: &[bool],
        weight: &[f32],
    ) -> Result<Self> {
        if stop.len() != weight.len() {
            return Err(AlgoError::input(format!(
                "{} STOP labels but {} weights",
                stop.len(),
                weight.len()
            )));
        }
        let weights = Weights {
            action: weight.to_vec(),
            stop: stop
                .iter()
                .zip(weight)
                .map(|(&s, &w)| if s { w } else { 0.0 })
                .collect(),
            go: stop
                .iter()
                .zip(weight)
                .map(|(&s, &w)| if s { 0.0 } else { w })
                .collect(),
        };
        Ok(Rows {
            states,
            state_dim,
            actions,
            weights,
        })
    }

    pub fn len(&self) -> usize {
        self.weights.action.len()
    }

    pub fn is_empty(&self) -> bool {
        self.weights.action.is_empty()
    }

    fn check(&self, policy: &SubPolicy) -> Result<()> {
        let n = self.len();
        if n == 0 {
            return Err(AlgoError::input("behavioural cloning needs at least one row"));
        }
        if self.state_dim == 0 || self.states.len() != n * self.state_dim {
            return Err(AlgoError::input(format!(
                "states have {} values, expected rows × state_dim = {n} × {}",
                self.states.len(),
                self.state_dim
            )));
        }
        if self.states.iter().any(|x| !x.is_finite()) {
            return Err(AlgoError::input("states must be finite"));
        }
        for (name, w) in [("stop weights", &self.weights.stop), ("go weights", &self.weights.go)] {
            if w.len() != n {
                return Err(AlgoError::input(format!("{name}: {} values, expected {n}", w.len())));
            }
        }
        for (name, w) in [
            ("action weights", &self.weights.action),
            ("stop weights", &self.weights.stop),
            ("go weights", &self.weights.go),
        ] {
            if w.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(AlgoError::input(format!("{name} must be finite and ≥ 0")));
            }
        }
        self.actions.check(policy.action_space(), n)
    }
}

/// One demonstration's per-step weights for sub-policy `sub_task` from its alignment posteriors
/// (`T × L`, L = `sketch.len()`): w^a_t = Σ_{l: b_l = sub_task} γ_t(l), and w^s_t, w^c_t the
/// same sums of the switch (l → l+1 at t) and stay posteriors. With these held fixed, the
/// weighted loss of [`batch_loss`] has the gradient of −log p(τ, a | s) (up to the batch mean),
/// because d log p / d log π_{b_l}(· | s_t) is exactly that posterior.
pub fn posterior_weights(post: &Posteriors, sketch: &[usize], sub_task: usize) -> Result<Weights> {
    let l_max = sketch.len();
    if l_max == 0 || !post.pi.len().is_multiple_of(l_max) {
        return Err(AlgoError::input(format!(
            "{} posteriors are not rows of {l_max} sketch positions",
            post.pi.len()
        )));
    }
    if post.stop.len() != post.pi.len() || post.go.len() != post.pi.len() {
        return Err(AlgoError::input("posteriors pi, stop and go differ in length"));
    }
    let sum = |v: &[f64]| -> Vec<f32> {
        v.chunks(l_max)
            .map(|row| {
                row.iter()
                    .zip(sketch)
                    .filter(|(_, &b)| b == sub_task)
                    .map(|(w, _)| *w)
                    .sum::<f64>() as f32
            })
            .collect()
    };
    Ok(Weights {
        action: sum(&post.pi),
        stop: sum(&post.stop),
        go: sum(&post.go),
    })
}

#[derive(Debug, Clone, PartialEq)]
pub struct TrainConfig {
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    /// Seeds the batch order and the device's random stream (dropout masks); see
    /// [`super::seeded`] for why trainings in one process take turns.
    pub seed: u64,
    /// STOP-network dropout at the first epoch, in [0, 1); decays linearly to 0.
    pub stop_dropout: f64,
}

/// The STOP-network dropout rate of `epoch` (0-based) out of `epochs`: linear from `initial`
/// at epoch 0 to 0 at the last epoch.
pub fn dropout_at(initial: f64, epoch: usize, epochs: usize) -> f64 {
    if epochs <= 1 {
        return 0.0;
    }
    initial * (1.0 - epoch as f64 / (epochs - 1) as f64).max(0.0)
}

/// The weighted loss of one batch (indices into `rows`), a `[1]` tensor.
pub fn batch_loss(policy: &SubPolicy, rows: &Rows, index: &[usize], device: &Device) -> Result<Tensor<1>> {
    let d = rows.state_dim;
    let b = index.len();
    let states: Vec<f32> = index
        .iter()
        .flat_map(|&i| rows.states[i * d..(i + 1) * d].iter().copied())
        .collect();
    let states = Tensor::<2>::from_data(TensorData::new(states, [b, d]), device);
    let actions = rows.actions.select(policy.action_space(), index, device)?;
    let weights = |w: &[f32]| {
        let v: Vec<f32> = index.iter().map(|&i| w[i]).collect();
        Tensor::<1>::from_data(TensorData::new(v, [b]), device)
    };
    let lp = policy.log_probs(states, &actions)?;
    let w = &rows.weights;
    let total = lp.action * weights(&w.action) + lp.stop * weights(&w.stop) + lp.go * weights(&w.go);
    Ok(total.sum().div_scalar(-(b as f64)))
}

/// The trained policy and the mean loss per epoch.
#[derive(Debug, Clone)]
pub struct Trained {
    pub policy: SubPolicy,
    pub epoch_loss: Vec<f64>,
}

/// Trains `policy` on `rows` with Adam on `device` (an autodiff device, e.g.
/// [`cpu_autodiff`](super::cpu_autodiff)); the policy must live on that device.
pub fn train(policy: SubPolicy, rows: &Rows, config: &TrainConfig, device: &Device) -> Result<Trained> {
    rows.check(&policy)?;
    if config.epochs == 0 || config.batch_size == 0 {
        return Err(AlgoError::config(format!(
            "epochs and batch_size must be positive, got {} and {}",
            config.epochs, config.batch_size
        )));
    }
    if !(config.learning_rate.is_finite() && config.learning_rate > 0.0) {
        return Err(AlgoError::config(format!(
            "learning_rate must be positive, got {}",
            config.learning_rate
        )));
    }
    check_rate(config.stop_dropout)?;
    if !device.is_autodiff() {
        return Err(AlgoError::config("training needs an autodiff device (cpu_autodiff)"));
    }
    super::seeded(device, config.seed, || train_seeded(policy, rows, config, device))
}

fn train_seeded(policy: SubPolicy, rows: &Rows, config: &TrainConfig, device: &Device) -> Result<Trained> {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut optimizer = AdamConfig::new().init();
    let mut policy = policy;
    let mut order: Vec<usize> = (0..rows.len()).collect();
    let mut epoch_loss = Vec::with_capacity(config.epochs);
    for epoch in 0..config.epochs {
        policy.set_stop_dropout(dropout_at(config.stop_dropout, epoch, config.epochs))?;
        order.shuffle(&mut rng);
        let mut sum = 0.0;
        for batch in order.chunks(config.batch_size) {
            let loss = batch_loss(&policy, rows, batch, device)?;
            sum += f64::from(super::policy::to_vec(loss.clone())[0]) * batch.len() as f64;
            let grads = GradientsParams::from_grads(loss.backward(), &policy);
            policy = optimizer.step(config.learning_rate, policy, grads);
        }
        epoch_loss.push(sum / rows.len() as f64);
    }
    Ok(Trained { policy, epoch_loss })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::cpu_autodiff;
    use crate::nn::mlp::Nonlinearity;
    use crate::nn::policy::{ActionSpace, SubPolicyConfig};
    use burn::module::Module;

    /// One segment towards a goal: a = 0.3 (g − s), capped at length 0.08; STOP at the last step.
    fn segment(steps: usize) -> (Vec<f32>, Vec<f32>, Vec<bool>) {
        let goal = [0.8f32, 0.6];
        let mut s = [0.1f32, 0.15];
        let (mut states, mut actions, mut stop) = (Vec::new(), Vec::new(), Vec::new());
        for t in 0..steps {
            let mut a = [0.3 * (goal[0] - s[0]), 0.3 * (goal[1] - s[1])];
            let len = (a[0] * a[0] + a[1] * a[1]).sqrt();
            if len > 0.08 {
                a = [a[0] * 0.08 / len, a[1] * 0.08 / len];
            }
            states.extend_from_slice(&s);
            actions.extend_from_slice(&a);
            stop.push(t + 1 == steps);
            s = [s[0] + a[0], s[1] + a[1]];
        }
        (states, actions, stop)
    }

    fn mean_sq_error(policy: &SubPolicy, states: &[f32], actions: &[f32]) -> f64 {
        let (mean, _) = policy.predict(states, 2).unwrap();
        mean.iter()
            .zip(actions)
            .map(|(m, a)| f64::from(m - a).powi(2))
            .sum::<f64>()
            / actions.len() as f64
    }

    fn config() -> SubPolicyConfig {
        SubPolicyConfig {
            state_dim: 2,
            action: ActionSpace::Continuous { dim: 2, scale: 0.05 },
            action_hidden: vec![16],
            stop_hidden: vec![16],
            nonlinearity: Nonlinearity::Tanh,
            stop_dropout: 0.2,
        }
    }

    #[test]
    fn a_sub_policy_trained_on_one_segment_imitates_it() {
        let device = cpu_autodiff();
        let policy = crate::nn::seeded(&device, 7, || config().init(&device).unwrap());
        let (states, actions, stop) = segment(12);
        let rows = Rows::from_labels(
            &states,
            2,
            ActionRows::Continuous(&actions),
            &stop,
            &vec![1.0; stop.len()],
        )
        .unwrap();
        let before = mean_sq_error(&policy, &states, &actions);
        let train_config = TrainConfig {
            epochs: 1000,
            batch_size: 4,
            learning_rate: 1e-2,
            seed: 7,
            stop_dropout: 0.2,
        };
        let trained = train(policy, &rows, &train_config, &device).unwrap();
        assert_eq!(trained.policy.stop_dropout(), 0.0, "the dropout schedule ends at 0");
        assert!(trained.epoch_loss.last().unwrap() < &trained.epoch_loss[0]);
        let after = mean_sq_error(&trained.policy, &states, &actions);
        assert!(after < 0.05 * before, "action error {before} → {after}");
        let (_, p_stop) = trained.policy.predict(&states, 2).unwrap();
        let last = p_stop.len() - 1;
        assert!(p_stop[last] > 0.5, "P(STOP) at the last step {}", p_stop[last]);
        assert!(
            p_stop[..last].iter().all(|&p| p < 0.5),
            "P(STOP) before the end {p_stop:?}"
        );
    }

    #[test]
    fn log_probs_match_the_closed_forms() {
        // Without dropout: on an autodiff device in training mode it would perturb the STOP net.
        let device = cpu_autodiff();
        let cfg = SubPolicyConfig {
            stop_dropout: 0.0,
            ..config()
        };
        let policy = crate::nn::seeded(&device, 1, || cfg.init(&device).unwrap());
        let states = [0.1f32, 0.2, 0.5, -0.3, 0.9, 0.0];
        let actions = [0.05f32, -0.02, 0.0, 0.1, -0.04, 0.03];
        let x = Tensor::<2>::from_data(TensorData::new(states.to_vec(), [3, 2]), &device);
        let a = ActionRows::Continuous(&actions)
            .select(policy.action_space(), &[0, 1, 2], &device)
            .unwrap();
        let lp = policy.log_probs(x, &a).unwrap();
        let (mean, p_stop) = policy.valid().predict(&states, 2).unwrap();
        let (lp_a, lp_s, lp_g) = (
            crate::nn::policy::to_vec(lp.action),
            crate::nn::policy::to_vec(lp.stop),
            crate::nn::policy::to_vec(lp.go),
        );
        for t in 0..3 {
            let mut expect = 0.0f64;
            for j in 0..2 {
                let z = f64::from(actions[2 * t + j] - mean[2 * t + j]) / 0.05;
                expect += -0.5 * z * z - 0.05f64.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
            }
            assert!(
                (f64::from(lp_a[t]) - expect).abs() < 1e-3 * expect.abs().max(1.0),
                "{} vs {expect}",
                lp_a[t]
            );
            assert!((f64::from(lp_s[t]).exp() - f64::from(p_stop[t])).abs() < 1e-5);
            assert!((f64::from(lp_s[t]).exp() + f64::from(lp_g[t]).exp() - 1.0).abs() < 1e-5);
        }
    }

    #[test]
    fn discrete_actions_are_categorical() {
        let device = cpu_autodiff();
        let mut cfg = config();
        cfg.action = ActionSpace::Discrete { n: 3 };
        let policy = crate::nn::seeded(&device, 1, || cfg.init(&device).unwrap());
        let states = [0.1f32, 0.2, 0.5, -0.3];
        let x = Tensor::<2>::from_data(TensorData::new(states.to_vec(), [2, 2]), &device);
        let (probs, _) = policy.predict(&states, 2).unwrap();
        for k in 0..3 {
            let a = ActionRows::Discrete(&[k, k])
                .select(policy.action_space(), &[0, 1], &device)
                .unwrap();
            let lp = crate::nn::policy::to_vec(policy.log_probs(x.clone(), &a).unwrap().action);
            for t in 0..2 {
                assert!((f64::from(lp[t]).exp() - f64::from(probs[3 * t + k])).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let device = cpu_autodiff();
        let policy = crate::nn::seeded(&device, 1, || config().init(&device).unwrap());
        let states = [0.0f32; 4];
        let actions = [0.0f32; 3];
        let rows = Rows::from_labels(
            &states,
            2,
            ActionRows::Continuous(&actions),
            &[false, true],
            &[1.0, 1.0],
        )
        .unwrap();
        let cfg = TrainConfig {
            epochs: 1,
            batch_size: 1,
            learning_rate: 1e-2,
            seed: 0,
            stop_dropout: 0.0,
        };
        assert!(train(policy.clone(), &rows, &cfg, &device)
            .unwrap_err()
            .to_string()
            .contains("actions"));
        let actions = [0.0f32; 4];
        let rows = Rows::from_labels(
            &states,
            2,
            ActionRows::Continuous(&actions),
            &[false, true],
            &[1.0, 1.0],
        )
        .unwrap();
        assert!(train(policy.clone(), &rows, &cfg, &crate::nn::cpu())
            .unwrap_err()
            .to_string()
            .contains("autodiff"));
        assert!(train(
            policy.clone(),
            &rows,
            &TrainConfig {
                stop_dropout: 1.0,
                ..cfg.clone()
            },
            &device
        )
        .is_err());
        assert!(policy.predict(&states[..3], 2).is_err());
        let x = Tensor::<2>::from_data(TensorData::new(states.to_vec(), [2, 2]), &device);
        let wrong = ActionRows::Discrete(&[0, 1])
            .select(ActionSpace::Discrete { n: 2 }, &[0, 1], &device)
            .unwrap();
        assert!(policy.log_probs(x, &wrong).is_err());
        let mut bad = config();
        bad.stop_dropout = 1.5;
        assert!(bad.init(&device).is_err());
        assert_eq!(dropout_at(0.4, 0, 5), 0.4);
        assert_eq!(dropout_at(0.4, 4, 5), 0.0);
    }

    #[test]
    fn posterior_weights_sum_the_positions_of_a_sub_task() {
        use crate::taco::align::{posteriors, Inputs};
        // Four steps, sketch [3, 5, 3]: positions 0 and 2 are sub-task 3.
        let (steps, positions) = (4, 3);
        let log = |v: &[f64]| v.iter().map(|p| p.ln()).collect::<Vec<_>>();
        let x = Inputs {
            steps,
            positions,
            log_pi: log(&[0.5, 0.2, 0.3, 0.4, 0.6, 0.1, 0.3, 0.3, 0.3, 0.2, 0.5, 0.7]),
            log_stop: log(&[0.5; 12]),
            log_go: log(&[0.5; 12]),
        };
        let (_, post) = posteriors(&x).unwrap();
        let sketch = [3, 5, 3];
        let Weights {
            action: a3,
            stop: s3,
            go: g3,
        } = posterior_weights(&post, &sketch, 3).unwrap();
        let Weights {
            action: a5,
            stop: s5,
            go: g5,
        } = posterior_weights(&post, &sketch, 5).unwrap();
        for t in 0..steps {
            // Each step is at exactly one position; each later step stays or switches.
            assert!((a3[t] + a5[t] - 1.0).abs() < 1e-6);
            let moves = s3[t] + s5[t] + g3[t] + g5[t];
            assert!(
                (moves - if t == 0 { 0.0 } else { 1.0 }).abs() < 1e-6,
                "step {t}: {moves}"
            );
            let row = &post.pi[t * positions..(t + 1) * positions];
            assert!((f64::from(a3[t]) - (row[0] + row[2])).abs() < 1e-6);
        }
        assert!(posterior_weights(&post, &[3, 5, 3, 5, 3], 3).is_err());
        assert_eq!(posterior_weights(&post, &sketch, 9).unwrap().action, vec![0.0; steps]);
    }
}
