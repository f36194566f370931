//! Training TACO: every epoch, each sub-policy scores every step of every demonstration in one
//! batched pass; the alignment posteriors of each demonstration ([`super::align::posteriors`])
//! become per-step weights; each sub-policy then takes an Adam step on its weighted
//! log-likelihoods. With the weights held fixed, that step follows the exact gradient of
//! −Σ_demos log p(τ, a | s) / N (the posteriors are d log p / d log-probabilities).
//!
//! The baselines share the loop: behavioural cloning on a fixed segmentation (GT-BC on the
//! ground truth, CTC-BC on its aligner's) is the same step with each demonstration's path in
//! place of the posteriors ([`path_posteriors`]), see [`train_on_paths`].

use super::align::{decode, forward, path_posteriors, posteriors, Inputs};
pub use super::align::{Decode, Segmentation};
use crate::nn::bc::{dropout_at, posterior_weights, Weights};
use crate::nn::policy::{to_vec, Actions, StepLogProbs, SubPolicy, SubPolicyConfig};
use crate::{AlgoError, Result};
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};

/// One demonstration: `T × state_dim` states, `T × action_dim` continuous actions, and its
/// sketch as sub-task indices (0..n_subtasks).
#[derive(Debug, Clone, PartialEq)]
pub struct Demo {
    pub states: Vec<f32>,
    pub actions: Vec<f32>,
    pub sketch: Vec<usize>,
}

impl Demo {
    /// (steps, action width) for states of `state_dim`; an error when the states are not whole
    /// rows or the actions do not split into as many rows.
    pub fn shape(&self, state_dim: usize) -> Result<(usize, usize)> {
        let steps = self.states.len() / state_dim.max(1);
        if steps == 0 || self.states.len() != steps * state_dim || !self.actions.len().is_multiple_of(steps) {
            return Err(AlgoError::input(
                "states and actions do not have the same number of steps",
            ));
        }
        Ok((steps, self.actions.len() / steps))
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct TacoConfig {
    pub n_subtasks: usize,
    pub policy: SubPolicyConfig,
    pub epochs: usize,
    /// Demonstrations per gradient step (thesis Nav-World: 10).
    pub batch: usize,
    pub learning_rate: f64,
    pub seed: u64,
}

/// The trained sub-policies and the mean negative log-likelihood per demonstration, per epoch
/// (TACO: −log p(τ, a | s) marginalised over alignments; on fixed paths: −log p of the path).
pub struct Taco {
    pub policies: Vec<SubPolicy>,
    pub epoch_nll: Vec<f64>,
}

/// One sub-policy's (log π, log P(STOP), log P(continue)) at every step.
type Scores = (Vec<f64>, Vec<f64>, Vec<f64>);

/// One sub-policy's per-step log-probabilities as f64 rows.
fn scores_of(lp: &StepLogProbs) -> Scores {
    let f = |t: &Tensor<1>| to_vec(t.clone()).into_iter().map(f64::from).collect::<Vec<_>>();
    (f(&lp.action), f(&lp.stop), f(&lp.go))
}

/// Every sub-policy's per-step log-probabilities over all steps of `demos`, as f64 rows.
fn score_all(policies: &[SubPolicy], states: &Tensor<2>, actions: &Actions) -> Result<Vec<Scores>> {
    policies
        .iter()
        .map(|p| Ok(scores_of(&p.log_probs(states.clone(), actions)?)))
        .collect()
}

/// The alignment inputs of demonstration `d` (its steps start at `offset` in the scores).
fn inputs_of(demo: &Demo, offset: usize, steps: usize, scores: &[Scores]) -> Inputs {
    let l_max = demo.sketch.len();
    let mut x = Inputs {
        steps,
        positions: l_max,
        log_pi: vec![0.0; steps * l_max],
        log_stop: vec![0.0; steps * l_max],
        log_go: vec![0.0; steps * l_max],
    };
    for t in 0..steps {
        for (l, &b) in demo.sketch.iter().enumerate() {
            let (pi, stop, go) = &scores[b];
            x.log_pi[t * l_max + l] = pi[offset + t];
            // f32 networks can round a log-probability a hair above 0.
            x.log_stop[t * l_max + l] = stop[offset + t].min(0.0);
            x.log_go[t * l_max + l] = go[offset + t].min(0.0);
        }
    }
    x
}

fn check(demos: &[Demo], cfg: &TacoConfig) -> Result<(usize, usize)> {
    let d = cfg.policy.state_dim;
    let a = match cfg.policy.action {
        crate::nn::policy::ActionSpace::Continuous { dim, .. } => dim,
        crate::nn::policy::ActionSpace::Discrete { .. } => {
            return Err(AlgoError::config("this TACO trainer takes continuous actions"))
        }
    };
    if demos.is_empty() || cfg.epochs == 0 || cfg.n_subtasks == 0 {
        return Err(AlgoError::config(
            "TACO needs demonstrations, epochs ≥ 1 and at least one sub-task",
        ));
    }
    for (i, demo) in demos.iter().enumerate() {
        let (_, width) = demo.shape(d).map_err(|e| e.in_demonstration(i))?;
        if width != a {
            return Err(
                AlgoError::input(format!("actions of width {width}, the sub-policies take {a}")).in_demonstration(i),
            );
        }
        if demo.sketch.is_empty() || demo.sketch.iter().any(|&b| b >= cfg.n_subtasks) {
            return Err(
                AlgoError::input(format!("its sketch must name sub-tasks 0..{}", cfg.n_subtasks)).in_demonstration(i),
            );
        }
    }
    Ok((d, a))
}

/// What the sub-policies are fitted to.
#[derive(Debug, Clone, Copy)]
enum Targets<'a> {
    /// TACO: the alignment posteriors under the current sub-policies, recomputed every step.
    Alignment,
    /// Behavioural cloning: one fixed segmentation (per-step sketch positions) per demonstration.
    Paths(&'a [Vec<usize>]),
}

/// Train one sub-policy per sub-task with TACO's objective on `device` (autodiff): each epoch
/// visits the demonstrations in a seeded random order, `batch` at a time.
pub fn train(demos: &[Demo], cfg: &TacoConfig, device: &Device) -> Result<Taco> {
    fit(demos, Targets::Alignment, cfg, device)
}

/// Behavioural cloning of one sub-policy per sub-task on given segmentations (`paths[i][t]` =
/// demonstration i's sketch position at step t): the action at every step, continue while the
/// position stays, STOP of the finished sub-task at the first state of the next one. Same
/// batching, optimiser and dropout schedule as [`train`].
pub fn train_on_paths(demos: &[Demo], paths: &[Vec<usize>], cfg: &TacoConfig, device: &Device) -> Result<Taco> {
    if paths.len() != demos.len() {
        return Err(AlgoError::input(format!(
            "{} segmentations for {} demonstrations",
            paths.len(),
            demos.len()
        )));
    }
    let d = cfg.policy.state_dim.max(1);
    for (i, (demo, path)) in demos.iter().zip(paths).enumerate() {
        let steps = demo.states.len() / d;
        if path.len() != steps {
            return Err(
                AlgoError::input(format!("{steps} steps but a segmentation of {}", path.len())).in_demonstration(i),
            );
        }
        path_posteriors(path, demo.sketch.len()).map_err(|e| e.in_demonstration(i))?;
    }
    fit(demos, Targets::Paths(paths), cfg, device)
}

fn fit(demos: &[Demo], targets: Targets, cfg: &TacoConfig, device: &Device) -> Result<Taco> {
    let (d, a) = check(demos, cfg)?;
    if cfg.batch == 0 {
        return Err(AlgoError::config("batch must be at least one demonstration"));
    }
    crate::nn::seeded(device, cfg.seed, || fit_seeded(demos, targets, (d, a), cfg, device))
}

fn fit_seeded(
    demos: &[Demo],
    targets: Targets,
    (d, a): (usize, usize),
    cfg: &TacoConfig,
    device: &Device,
) -> Result<Taco> {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut policies: Vec<SubPolicy> = (0..cfg.n_subtasks)
        .map(|_| cfg.policy.init(device))
        .collect::<Result<_, _>>()?;
    let mut optimizers: Vec<_> = (0..cfg.n_subtasks).map(|_| AdamConfig::new().init()).collect();
    let mut order: Vec<usize> = (0..demos.len()).collect();
    let mut epoch_nll = Vec::with_capacity(cfg.epochs);
    for epoch in 0..cfg.epochs {
        for p in policies.iter_mut() {
            p.set_stop_dropout(dropout_at(cfg.policy.stop_dropout, epoch, cfg.epochs))?;
        }
        order.shuffle(&mut rng);
        let mut nll = 0.0;
        for chunk in order.chunks(cfg.batch) {
            nll += step(
                &mut policies,
                &mut optimizers,
                demos,
                chunk,
                targets,
                (d, a),
                cfg,
                device,
            )?;
        }
        epoch_nll.push(nll / demos.len() as f64);
    }
    Ok(Taco { policies, epoch_nll })
}

/// One gradient step on the demonstrations `batch` (indices); returns the batch's total −log p.
/// Each sub-policy runs once, with gradients, over every step of the batch: its values feed the
/// alignment, and the same graph then takes the posterior-weighted loss (weights held fixed).
#[allow(clippy::too_many_arguments)]
fn step(
    policies: &mut [SubPolicy],
    optimizers: &mut [burn::optim::ModuleOptimizer],
    demos: &[Demo],
    batch: &[usize],
    targets: Targets,
    (d, a): (usize, usize),
    cfg: &TacoConfig,
    device: &Device,
) -> Result<f64> {
    let states: Vec<f32> = batch.iter().flat_map(|&i| demos[i].states.iter().copied()).collect();
    let actions: Vec<f32> = batch.iter().flat_map(|&i| demos[i].actions.iter().copied()).collect();
    let n = states.len() / d;
    let state_t = Tensor::<2>::from_data(TensorData::new(states, [n, d]), device);
    let action_t = Actions::Continuous(Tensor::<2>::from_data(TensorData::new(actions, [n, a]), device));
    let log_probs: Vec<StepLogProbs> = policies
        .iter()
        .map(|p| p.log_probs(state_t.clone(), &action_t))
        .collect::<Result<_, _>>()?;
    let scores: Vec<Scores> = match targets {
        Targets::Alignment => log_probs.iter().map(scores_of).collect(),
        Targets::Paths(_) => Vec::new(),
    };
    let mut weights: Vec<Weights> = (0..cfg.n_subtasks)
        .map(|_| Weights {
            action: Vec::with_capacity(n),
            stop: Vec::with_capacity(n),
            go: Vec::with_capacity(n),
        })
        .collect();
    let mut nll = 0.0;
    let mut offset = 0;
    for &i in batch {
        let demo = &demos[i];
        let t = demo.states.len() / d;
        let post = match targets {
            Targets::Alignment => {
                let (alignment, post) = posteriors(&inputs_of(demo, offset, t, &scores))?;
                nll -= alignment.log_likelihood;
                post
            }
            Targets::Paths(paths) => path_posteriors(&paths[i], demo.sketch.len())?,
        };
        for (k, w) in weights.iter_mut().enumerate() {
            let pw = posterior_weights(&post, &demo.sketch, k)?;
            w.action.extend(pw.action);
            w.stop.extend(pw.stop);
            w.go.extend(pw.go);
        }
        offset += t;
    }
    let column = |w: Vec<f32>| Tensor::<1>::from_data(TensorData::new(w, [n]), device);
    let mut total: Option<Tensor<1>> = None;
    let mut used = Vec::new();
    for (k, (w, lp)) in weights.into_iter().zip(log_probs).enumerate() {
        if w.action.iter().chain(&w.stop).chain(&w.go).all(|v| *v == 0.0) {
            continue; // a sub-task no demonstration of the batch uses
        }
        // −Σ_t [w^a log π + w^s log STOP + w^c log continue] / (demonstrations in the batch)
        let loss = (lp.action * column(w.action) + lp.stop * column(w.stop) + lp.go * column(w.go))
            .sum()
            .div_scalar(-(batch.len() as f64));
        total = Some(match total {
            Some(t) => t + loss,
            None => loss,
        });
        used.push(k);
    }
    let Some(total) = total else {
        return Ok(nll);
    };
    if let Targets::Paths(_) = targets {
        // On a fixed path the weighted loss is −log p of the path itself.
        nll += f64::from(to_vec(total.clone())[0]) * batch.len() as f64;
    }
    let mut grads = total.backward();
    for k in used {
        let g = GradientsParams::from_module(&mut grads, &policies[k]);
        policies[k] = optimizers[k].step(cfg.learning_rate, policies[k].clone(), g);
    }
    Ok(nll)
}

/// Each demonstration's alignment inputs under the sub-policies (every sub-policy scores every
/// step once), in order.
fn alignment_inputs(policies: &[SubPolicy], demos: &[Demo], state_dim: usize) -> Result<Vec<Inputs>> {
    let device = crate::nn::cpu();
    use burn::module::Module;
    let valid: Vec<SubPolicy> = policies.iter().map(|p| p.valid()).collect();
    let mut out = Vec::with_capacity(demos.len());
    for (i, demo) in demos.iter().enumerate() {
        let (t, a) = demo.shape(state_dim).map_err(|e| e.in_demonstration(i))?;
        if demo.sketch.iter().any(|&b| b >= valid.len()) {
            return Err(AlgoError::input(format!(
                "its sketch names a sub-task beyond the {} sub-policies",
                valid.len()
            ))
            .in_demonstration(i));
        }
        let s = Tensor::<2>::from_data(TensorData::new(demo.states.clone(), [t, state_dim]), &device);
        let acts = Actions::Continuous(Tensor::<2>::from_data(
            TensorData::new(demo.actions.clone(), [t, a]),
            &device,
        ));
        let scores = score_all(&valid, &s, &acts)?;
        out.push(inputs_of(demo, 0, t, &scores));
    }
    Ok(out)
}

/// Each demonstration's segmentation under the sub-policies (TACO's alignment of it).
pub fn align_demos(policies: &[SubPolicy], demos: &[Demo], state_dim: usize, how: Decode) -> Result<Vec<Segmentation>> {
    alignment_inputs(policies, demos, state_dim)?
        .iter()
        .enumerate()
        .map(|(i, x)| decode(x, how).map_err(|e| e.in_demonstration(i)))
        .collect()
}

/// Each demonstration's log p(τ, a | s) under the sub-policies: TACO's objective, the action
/// densities and STOP decisions summed over every alignment with the sketch (−∞ where none
/// is possible).
pub fn log_likelihoods(policies: &[SubPolicy], demos: &[Demo], state_dim: usize) -> Result<Vec<f64>> {
    alignment_inputs(policies, demos, state_dim)?
        .iter()
        .map(|x| Ok(forward(x)?.log_likelihood))
        .collect()
}
