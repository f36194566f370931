//! CTC-BC's aligner (thesis §6.4): a network reads concat(state, action) at every step and
//! gives log-probabilities y_t(k) over the sub-tasks; trained with a *gapless* CTC loss (no
//! blank label) on the sketch. Without blanks, a CTC path is exactly a TACO path — start at
//! the first sub-task, end at the last, stay or advance by one per step — scored by Π_t
//! y_t(b_{l_t}) with no STOP terms, so the same recursion ([`super::align`]) gives the loss
//! (log_pi = log y, log STOP = log continue = 0) and its exact gradient: the posteriors γ_t(l)
//! as fixed weights of the per-step log-probabilities. The alignment of a demonstration is then
//! read off the trained network (Viterbi: the argmax alignment; or forward-filtered).

use super::align::{decode, posteriors, Decode, Inputs, Segmentation};
use super::train::Demo;
use crate::nn::policy::to_vec;
use crate::nn::sequence::{Encoder, SequenceClassifier, SequenceClassifierConfig, Sequences};
use crate::{AlgoError, Result};
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};

#[derive(Debug, Clone, PartialEq)]
pub struct CtcConfig {
    pub n_subtasks: usize,
    pub state_dim: usize,
    pub encoder: Encoder,
    pub epochs: usize,
    /// Demonstrations per gradient step.
    pub batch: usize,
    pub learning_rate: f64,
    pub seed: u64,
}

/// The trained aligner and the mean −log p(sketch | demonstration) per epoch.
pub struct Ctc {
    pub net: SequenceClassifier,
    pub state_dim: usize,
    pub epoch_nll: Vec<f64>,
}

/// concat(state, action) per step of each demonstration, end to end. An error names the
/// demonstration at fault by its position in `demos` plus `first` (the index of `demos[0]`).
fn sequences(demos: &[&Demo], first: usize, state_dim: usize) -> Result<Sequences> {
    let mut values = Vec::new();
    let mut lengths = Vec::with_capacity(demos.len());
    let mut dim = None;
    for (i, demo) in demos.iter().enumerate() {
        let (steps, a) = demo.shape(state_dim).map_err(|e| e.in_demonstration(first + i))?;
        if *dim.get_or_insert(state_dim + a) != state_dim + a {
            return Err(AlgoError::input("its actions differ in width from the others").in_demonstration(first + i));
        }
        for t in 0..steps {
            values.extend_from_slice(&demo.states[t * state_dim..(t + 1) * state_dim]);
            values.extend_from_slice(&demo.actions[t * a..(t + 1) * a]);
        }
        lengths.push(steps);
    }
    Ok(Sequences {
        values,
        dim: dim.unwrap_or(state_dim),
        lengths,
    })
}

/// The alignment inputs of one demonstration from its rows of y (`K` columns).
fn inputs_of(log_y: &[f32], classes: usize, sketch: &[usize]) -> Inputs {
    let steps = log_y.len() / classes;
    let l_max = sketch.len();
    let mut log_pi = vec![0.0; steps * l_max];
    for t in 0..steps {
        for (l, &b) in sketch.iter().enumerate() {
            log_pi[t * l_max + l] = f64::from(log_y[t * classes + b]).min(0.0);
        }
    }
    Inputs {
        steps,
        positions: l_max,
        log_pi,
        log_stop: vec![0.0; steps * l_max],
        log_go: vec![0.0; steps * l_max],
    }
}

fn check(demos: &[Demo], cfg: &CtcConfig) -> Result<()> {
    if demos.is_empty() || cfg.epochs == 0 || cfg.batch == 0 {
        return Err(AlgoError::config(
            "the CTC aligner needs demonstrations, epochs ≥ 1 and batch ≥ 1",
        ));
    }
    if !(cfg.learning_rate.is_finite() && cfg.learning_rate > 0.0) {
        return Err(AlgoError::config(format!(
            "learning_rate must be positive, got {}",
            cfg.learning_rate
        )));
    }
    for (i, demo) in demos.iter().enumerate() {
        if demo.sketch.is_empty() || demo.sketch.iter().any(|&b| b >= cfg.n_subtasks) {
            return Err(
                AlgoError::input(format!("its sketch must name sub-tasks 0..{}", cfg.n_subtasks)).in_demonstration(i),
            );
        }
    }
    Ok(())
}

/// Train the aligner on `device` (autodiff) with Adam, `batch` demonstrations per step in a
/// seeded random order.
pub fn train_ctc(demos: &[Demo], cfg: &CtcConfig, device: &Device) -> Result<Ctc> {
    check(demos, cfg)?;
    crate::nn::seeded(device, cfg.seed, || train_seeded(demos, cfg, device))
}

fn train_seeded(demos: &[Demo], cfg: &CtcConfig, device: &Device) -> Result<Ctc> {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let input = sequences(&[&demos[0]], 0, cfg.state_dim)?.dim;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut net = SequenceClassifierConfig {
        input,
        classes: cfg.n_subtasks.max(2),
        encoder: cfg.encoder.clone(),
    }
    .init(device)?;
    let classes = cfg.n_subtasks.max(2);
    let mut optimizer = AdamConfig::new().init();
    let mut order: Vec<usize> = (0..demos.len()).collect();
    let mut epoch_nll = Vec::with_capacity(cfg.epochs);
    for _ in 0..cfg.epochs {
        order.shuffle(&mut rng);
        let mut nll = 0.0;
        for chunk in order.chunks(cfg.batch) {
            let batch: Vec<&Demo> = chunk.iter().map(|&i| &demos[i]).collect();
            // Errors name the demonstration by its place in the batch.
            let seqs = sequences(&batch, 0, cfg.state_dim)?;
            let log_y = net.log_probs(&seqs, device)?;
            let values = to_vec(log_y.clone());
            // w_t(k) = Σ_{l: b_l = k} γ_t(l): d log p / d log y_t(k).
            let mut weights = vec![0.0f32; values.len()];
            let mut row = 0;
            for (demo, &steps) in batch.iter().zip(&seqs.lengths) {
                let ys = &values[row * classes..(row + steps) * classes];
                let (alignment, post) = posteriors(&inputs_of(ys, classes, &demo.sketch))?;
                nll -= alignment.log_likelihood;
                let l_max = demo.sketch.len();
                for t in 0..steps {
                    for (l, &b) in demo.sketch.iter().enumerate() {
                        weights[(row + t) * classes + b] += post.pi[t * l_max + l] as f32;
                    }
                }
                row += steps;
            }
            let w = Tensor::<2>::from_data(TensorData::new(weights, [seqs.steps(), classes]), device);
            let loss = (log_y * w).sum().div_scalar(-(batch.len() as f64));
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = optimizer.step(cfg.learning_rate, net, grads);
        }
        epoch_nll.push(nll / demos.len() as f64);
    }
    Ok(Ctc {
        net,
        state_dim: cfg.state_dim,
        epoch_nll,
    })
}

impl Ctc {
    /// Each demonstration's per-step sketch position under the trained aligner.
    pub fn align(&self, demos: &[Demo], how: Decode) -> Result<Vec<Segmentation>> {
        use burn::module::Module;
        let device = crate::nn::cpu();
        let net = self.net.valid();
        let mut out = Vec::with_capacity(demos.len());
        for (i, demo) in demos.iter().enumerate() {
            let seqs = sequences(&[demo], i, self.state_dim)?;
            let values = to_vec(net.log_probs(&seqs, &device)?);
            let classes = values.len() / seqs.steps();
            let inputs = inputs_of(&values, classes, &demo.sketch);
            out.push(decode(&inputs, how).map_err(|e| e.in_demonstration(i))?);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::mlp::Nonlinearity;

    /// Two sub-tasks whose steps differ in one feature: sub-task 0 has action (1, 0), sub-task
    /// 1 has (0, 1); the state carries nothing. Sketches are [0, 1] or [1, 0].
    fn demos(n: usize) -> (Vec<Demo>, Vec<Vec<usize>>) {
        (0..n)
            .map(|i| {
                let sketch = if i % 2 == 0 { vec![0, 1] } else { vec![1, 0] };
                let (first, second) = (3 + i % 4, 2 + (i * 5) % 3);
                let mut actions = Vec::new();
                let mut truth = Vec::new();
                for (pos, len) in [(0, first), (1, second)] {
                    for _ in 0..len {
                        actions.extend(if sketch[pos] == 0 { [1.0, 0.0] } else { [0.0, 1.0] });
                        truth.push(pos);
                    }
                }
                let steps = first + second;
                (
                    Demo {
                        states: vec![0.0; steps],
                        actions,
                        sketch,
                    },
                    truth,
                )
            })
            .unzip()
    }

    #[test]
    fn the_gapless_ctc_aligner_learns_to_segment() {
        let (train, _) = demos(16);
        let (test, truth) = demos(6);
        for encoder in [
            Encoder::Mlp {
                hidden: vec![8],
                nonlinearity: Nonlinearity::Tanh,
            },
            Encoder::BiGru { hidden: 6 },
        ] {
            let cfg = CtcConfig {
                n_subtasks: 2,
                state_dim: 1,
                encoder: encoder.clone(),
                epochs: 60,
                batch: 4,
                learning_rate: 0.02,
                seed: 2,
            };
            let ctc = train_ctc(&train, &cfg, &crate::nn::cpu_autodiff()).unwrap();
            assert!(
                ctc.epoch_nll.last().unwrap() < &ctc.epoch_nll[0],
                "{encoder:?}: {:?}",
                ctc.epoch_nll
            );
            let decoded: Vec<Vec<usize>> = ctc
                .align(&test, Decode::Viterbi)
                .unwrap()
                .into_iter()
                .map(|s| s.positions)
                .collect();
            assert_eq!(decoded, truth, "{encoder:?}");
        }
    }

    #[test]
    fn bad_sketches_are_refused() {
        let (mut train, _) = demos(2);
        train[0].sketch = vec![0, 5];
        let cfg = CtcConfig {
            n_subtasks: 2,
            state_dim: 1,
            encoder: Encoder::BiGru { hidden: 2 },
            epochs: 1,
            batch: 1,
            learning_rate: 0.01,
            seed: 0,
        };
        let err = train_ctc(&train, &cfg, &crate::nn::cpu_autodiff()).err().unwrap();
        assert!(err.to_string().contains("demonstration 0"), "{err}");
        assert!(matches!(err, AlgoError::InDemonstration { index: 0, .. }), "{err:?}");
    }

    #[test]
    fn aligning_names_the_demonstration_at_fault() {
        let (train, _) = demos(2);
        let cfg = CtcConfig {
            n_subtasks: 2,
            state_dim: 1,
            encoder: Encoder::Mlp {
                hidden: vec![2],
                nonlinearity: Nonlinearity::Tanh,
            },
            epochs: 1,
            batch: 2,
            learning_rate: 0.01,
            seed: 0,
        };
        let ctc = train_ctc(&train, &cfg, &crate::nn::cpu_autodiff()).unwrap();
        let (mut test, _) = demos(3);
        test[2].actions.pop();
        let err = ctc.align(&test, Decode::Viterbi).err().unwrap();
        assert_eq!(
            err.to_string(),
            "demonstration 2: states and actions do not have the same number of steps"
        );
        assert!(matches!(err, AlgoError::InDemonstration { index: 2, .. }), "{err:?}");
    }
}
