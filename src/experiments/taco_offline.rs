//! A trained TACO model (or baseline) evaluated offline, on demonstrations without a simulator:
//! how likely the model finds them, how well each sub-policy predicts the actions of the frames
//! decoded to it, and — where the frames carry the true sketch position — how well the decoded
//! segmentation matches it.
//!
//! - Log-likelihood: TACO's objective, log p(τ, a | s) of each demonstration under the
//!   sub-policies' Gaussian action model and STOP networks, summed over every alignment with its
//!   sketch (thesis eq 6.10), then summed over demonstrations and divided by their frames. For
//!   CTC-BC too it is the sub-policies' (its aligner has no action model).
//! - Action MSE of sub-policy k: the mean over the frames decoded to sub-task k and over the
//!   action elements of (a − μ_k(s))², μ_k the sub-policy's mean action.
//! - Alignment accuracy: the share of frames, pooled over demonstrations, whose decoded sketch
//!   position is the true one.
//! - STOP precision / recall / F1: the decoded boundaries (frames t whose sketch position
//!   differs from t + 1's) against the true ones, matched one-to-one within `tolerance` frames
//!   in the same demonstration, counts pooled over demonstrations (see
//!   [`lfdpipe_algo::taco::boundaries`] for the matching).

use super::error::{ExperimentError, Result};
use super::taco::Fitted;
use lfdpipe_algo::taco::{boundaries, log_likelihoods, BoundaryCounts, Demo, Segmentation};

/// The frames decoded to one sub-task and their summed squared action error.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SubtaskFit {
    pub frames: usize,
    pub squared_error: f64,
}

/// The scores that need a ground truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthScores {
    /// Frames whose decoded sketch position is the true one.
    pub aligned_frames: usize,
    pub boundaries: BoundaryCounts,
}

/// One model on one dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct Offline {
    pub episodes: usize,
    pub frames: usize,
    pub action_dim: usize,
    /// Frames t whose decoded sketch position differs from t + 1's, over all demonstrations.
    pub predicted_boundaries: usize,
    /// Σ over demonstrations of log p(τ, a | s).
    pub log_likelihood: f64,
    /// Indexed by sub-task (the model's order).
    pub subtasks: Vec<SubtaskFit>,
    /// None when the dataset has no ground truth.
    pub truth: Option<TruthScores>,
}

impl Offline {
    pub fn log_likelihood_per_frame(&self) -> f64 {
        self.log_likelihood / self.frames as f64
    }

    /// Sub-task k's action MSE; None when no frame was decoded to it.
    pub fn action_mse(&self, k: usize) -> Option<f64> {
        let s = self.subtasks.get(k)?;
        (s.frames > 0).then(|| s.squared_error / (s.frames * self.action_dim) as f64)
    }

    /// The action MSE over every frame, each under the sub-policy it was decoded to.
    pub fn overall_action_mse(&self) -> f64 {
        let sse: f64 = self.subtasks.iter().map(|s| s.squared_error).sum();
        sse / (self.frames * self.action_dim) as f64
    }

    pub fn alignment_accuracy(&self) -> Option<f64> {
        self.truth.map(|t| t.aligned_frames as f64 / self.frames as f64)
    }
}

/// Score `fitted` on `demos`, given their segmentation `decoded` (the model's own, from
/// [`Fitted::align`]) and, where known, the true sketch position of every frame.
pub fn evaluate_offline(
    fitted: &Fitted,
    demos: &[Demo],
    decoded: &[Segmentation],
    truth: Option<&[Vec<usize>]>,
    tolerance: usize,
) -> Result<Offline> {
    let d = fitted.state_dim;
    if demos.is_empty() || decoded.len() != demos.len() || truth.is_some_and(|t| t.len() != demos.len()) {
        return Err(ExperimentError::input(format!(
            "{} demonstrations, {} segmentations and {} ground truths must agree (and not be 0)",
            demos.len(),
            decoded.len(),
            truth.map_or(demos.len(), <[_]>::len)
        )));
    }
    let mut action_dim = None;
    // Per sub-task, the states and actions of the frames decoded to it.
    let k_max = fitted.policies.len();
    let mut states = vec![Vec::new(); k_max];
    let mut actions = vec![Vec::new(); k_max];
    let mut frames = 0;
    let mut predicted_boundaries = 0;
    let mut truth_scores = truth.map(|_| TruthScores {
        aligned_frames: 0,
        boundaries: BoundaryCounts::default(),
    });
    for (i, (demo, seg)) in demos.iter().zip(decoded).enumerate() {
        let (steps, a) = demo.shape(d).map_err(|e| e.in_demonstration(i))?;
        if *action_dim.get_or_insert(a) != a || seg.positions.len() != steps {
            return Err(ExperimentError::input(format!(
                "demonstration {i}: {steps} frames with actions of width {a}, a segmentation of {} frames",
                seg.positions.len()
            )));
        }
        for (t, &l) in seg.positions.iter().enumerate() {
            let k = *demo.sketch.get(l).filter(|&&k| k < k_max).ok_or_else(|| {
                ExperimentError::input(format!("demonstration {i}: sketch position {l} out of range"))
            })?;
            states[k].extend_from_slice(&demo.states[t * d..(t + 1) * d]);
            actions[k].extend_from_slice(&demo.actions[t * a..(t + 1) * a]);
        }
        frames += steps;
        predicted_boundaries += boundaries(&seg.positions).len();
        if let (Some(scores), Some(truth)) = (truth_scores.as_mut(), truth) {
            let true_path = &truth[i];
            if true_path.len() != steps {
                return Err(ExperimentError::input(format!(
                    "demonstration {i}: {steps} frames but a ground truth of {}",
                    true_path.len()
                )));
            }
            scores.aligned_frames += seg.positions.iter().zip(true_path).filter(|(a, b)| a == b).count();
            scores.boundaries = scores.boundaries + BoundaryCounts::of(&seg.positions, true_path, tolerance);
        }
    }
    let action_dim = action_dim.unwrap_or(0);
    let subtasks = (0..k_max)
        .map(|k| squared_error(fitted, k, &states[k], &actions[k], action_dim))
        .collect::<Result<Vec<_>>>()?;
    let log_likelihood: f64 = log_likelihoods(&fitted.policies, demos, d)?.iter().sum();
    Ok(Offline {
        episodes: demos.len(),
        frames,
        action_dim,
        predicted_boundaries,
        log_likelihood,
        subtasks,
        truth: truth_scores,
    })
}

/// Sub-policy k's summed squared error of its mean action on `states` against `actions`.
fn squared_error(fitted: &Fitted, k: usize, states: &[f32], actions: &[f32], action_dim: usize) -> Result<SubtaskFit> {
    let frames = states.len() / fitted.state_dim.max(1);
    if frames == 0 {
        return Ok(SubtaskFit::default());
    }
    let (mean, _) = fitted.policies[k].predict(states, fitted.state_dim)?;
    if mean.len() != frames * action_dim {
        return Err(ExperimentError::input(format!(
            "sub-policy {k} gives actions of width {}, the demonstrations have {action_dim}",
            mean.len() / frames
        )));
    }
    let squared_error = mean
        .iter()
        .zip(actions)
        .map(|(&m, &a)| (f64::from(a) - f64::from(m)).powi(2))
        .sum();
    Ok(SubtaskFit { frames, squared_error })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiments::taco::{fit, navworld_demos, positions, Method, Settings};
    use lfdpipe_algo::nn::Nonlinearity;
    use lfdpipe_algo::nn::{ActionSpace, SubPolicyConfig};
    use lfdpipe_algo::taco::{Decode, TacoConfig};

    fn quick() -> Settings {
        Settings {
            taco: TacoConfig {
                n_subtasks: 4,
                policy: SubPolicyConfig {
                    state_dim: 8,
                    action: ActionSpace::Continuous { dim: 2, scale: 0.05 },
                    action_hidden: vec![16],
                    stop_hidden: vec![16],
                    nonlinearity: Nonlinearity::Relu,
                    stop_dropout: 0.0,
                },
                epochs: 3,
                batch: 4,
                learning_rate: 0.005,
                seed: 1,
            },
            ctc_hidden: 8,
            ctc_epochs: 2,
        }
    }

    /// The scores recomputed by hand from the pieces: per-frame sub-policy predictions, the
    /// forward recursion's likelihood, and counts over the decoded and true positions.
    #[test]
    fn scores_are_their_definitions() {
        let (train, truth) = navworld_demos(2, 0..8);
        let (test, test_truth) = navworld_demos(2, 50..53);
        let fitted = fit(
            Method::GtBc,
            &train,
            Some(&truth),
            &quick(),
            &lfdpipe_algo::nn::cpu_autodiff(),
        )
        .unwrap();
        let decoded = fitted.align(&test, Decode::Filtered).unwrap();
        let got = evaluate_offline(&fitted, &test, &decoded, Some(&test_truth), 1).unwrap();
        let frames: usize = test_truth.iter().map(Vec::len).sum();
        assert_eq!((got.episodes, got.frames, got.action_dim), (3, frames, 2));
        let ll: f64 = lfdpipe_algo::taco::log_likelihoods(&fitted.policies, &test, 8)
            .unwrap()
            .iter()
            .sum();
        assert_eq!(got.log_likelihood_per_frame(), ll / frames as f64);
        // Squared errors, frame by frame under the decoded sub-policy.
        let mut sse = [0.0f64; 4];
        let mut count = [0usize; 4];
        for (demo, seg) in test.iter().zip(&decoded) {
            for (t, &l) in seg.positions.iter().enumerate() {
                let k = demo.sketch[l];
                let (mean, _) = fitted.policies[k].predict(&demo.states[t * 8..(t + 1) * 8], 8).unwrap();
                for (&a, &m) in demo.actions[t * 2..(t + 1) * 2].iter().zip(&mean) {
                    sse[k] += (f64::from(a) - f64::from(m)).powi(2);
                }
                count[k] += 1;
            }
        }
        for k in 0..4 {
            let mse = got.action_mse(k);
            if count[k] == 0 {
                assert_eq!(mse, None);
            } else {
                let want = sse[k] / (2 * count[k]) as f64;
                // One batched pass against row by row: f32 rounding may differ a little.
                assert!(
                    (mse.unwrap() - want).abs() <= 1e-5 * want.max(1e-9),
                    "{k}: {mse:?} vs {want}"
                );
            }
        }
        let decoded_positions = positions(decoded.clone());
        let hits: usize = decoded_positions
            .iter()
            .zip(&test_truth)
            .map(|(d, t)| d.iter().zip(t).filter(|(a, b)| a == b).count())
            .sum();
        assert_eq!(got.alignment_accuracy(), Some(hits as f64 / frames as f64));
        let b = got.truth.unwrap().boundaries;
        // Every true path crosses each of its sketch's L − 1 boundaries once.
        let true_boundaries: usize = test.iter().map(|d| d.sketch.len() - 1).sum();
        assert_eq!(b.truth, true_boundaries);
        assert_eq!(b.predicted, got.predicted_boundaries);
        assert!(b.matched <= b.predicted.min(b.truth));
        // Without a ground truth, those scores are absent, the others the same.
        let blind = evaluate_offline(&fitted, &test, &decoded, None, 1).unwrap();
        assert_eq!((blind.truth, blind.alignment_accuracy()), (None, None));
        assert_eq!(blind.log_likelihood, got.log_likelihood);
        assert_eq!(blind.subtasks, got.subtasks);
        assert_eq!(blind.predicted_boundaries, got.predicted_boundaries);
        assert!(evaluate_offline(&fitted, &test, &decoded[..2], None, 1).is_err());
    }
}
