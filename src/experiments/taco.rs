//! TACO's evaluation protocol on Nav-World (thesis §6.4.1, benchmarks.md §5): learned
//! sub-policies are rolled out on sketches under the evaluation settings (transition noise
//! 0.02, landmark noise 0.1), acting with their mean action and a sampled STOP. A sub-task
//! succeeds when its policy STOPs within 0.03 of its landmark, and fails when it STOPs
//! elsewhere or has not stopped after 100 steps; a task succeeds only if every sub-task does.
//! Also the alignment accuracy of decoded segmentations.

use crate::algo::taco::train::Demo;
use crate::sim::navworld::{collection_demo, Config, NavWorld, ACTION_DIM, LANDMARKS, STATE_DIM};
use rand::Rng;

/// What a learned policy gives at a state: for the sub-policy of `landmark`, its mean action
/// and its probability of STOP.
pub trait SubPolicies: Sync {
    fn act(&self, landmark: usize, state: &[f64; STATE_DIM]) -> ([f64; ACTION_DIM], f64);
}

/// One rollout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Outcome {
    pub subtasks: usize,
    pub subtasks_done: usize,
}

impl Outcome {
    pub fn task_done(&self) -> bool {
        self.subtasks_done == self.subtasks
    }
}

/// Roll the sub-policies out on `sketch` (landmark indices) from the evaluation stream
/// (seed, episode). The STOP of the active sub-policy is asked at each state before it acts
/// (as in the alignment model, eq 6.10): on STOP, the next sub-policy acts from that state.
pub fn rollout(policies: &dyn SubPolicies, sketch: &[usize], seed: u64, episode: u64) -> Result<Outcome, String> {
    let cfg = Config::EVALUATION;
    let mut rng = crate::sim::episode_rng(seed, episode);
    // The world and the STOP draws use separate streams, so a policy that stops differently
    // still meets the same landmarks and noise.
    let world_rng = crate::sim::episode_rng(seed ^ 0x005e_ed0f_7ac0, episode);
    let mut world = NavWorld::reset(cfg, sketch, world_rng)?;
    let mut state = world.state();
    let mut done = 0;
    for &landmark in sketch {
        let mut stopped = false;
        for _ in 0..cfg.max_steps_per_subtask {
            let (action, p_stop) = policies.act(landmark, &state);
            if rng.random::<f64>() < p_stop.clamp(0.0, 1.0) {
                stopped = true;
                break;
            }
            state = world.move_agent(action);
        }
        // The sub-task also gets its STOP decision after its last step.
        if !stopped {
            let (_, p_stop) = policies.act(landmark, &state);
            stopped = rng.random::<f64>() < p_stop.clamp(0.0, 1.0);
        }
        if stopped && world.distance_to(landmark) <= cfg.reach_radius {
            done += 1;
        }
    }
    Ok(Outcome {
        subtasks: sketch.len(),
        subtasks_done: done,
    })
}

/// Task and sub-task accuracy over `episodes` rollouts per sketch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Accuracy {
    pub task: f64,
    pub subtask: f64,
    pub rollouts: usize,
}

pub fn evaluate(
    policies: &dyn SubPolicies,
    sketches: &[Vec<usize>],
    episodes: usize,
    seed: u64,
) -> Result<Accuracy, String> {
    use rayon::prelude::*;
    let jobs: Vec<(usize, usize)> = (0..sketches.len())
        .flat_map(|s| (0..episodes).map(move |e| (s, e)))
        .collect();
    let outcomes: Vec<Outcome> = jobs
        .par_iter()
        .map(|&(s, e)| rollout(policies, &sketches[s], seed, (s * episodes + e) as u64))
        .collect::<Result<_, _>>()?;
    let n = outcomes.len().max(1) as f64;
    Ok(Accuracy {
        task: outcomes.iter().filter(|o| o.task_done()).count() as f64 / n,
        subtask: outcomes
            .iter()
            .map(|o| o.subtasks_done as f64 / o.subtasks as f64)
            .sum::<f64>()
            / n,
        rollouts: outcomes.len(),
    })
}

/// Every sketch of `length` landmarks with no landmark twice in a row (the zero-shot
/// evaluation set draws from these).
pub fn sketches_of_length(length: usize) -> Vec<Vec<usize>> {
    let mut out: Vec<Vec<usize>> = vec![Vec::new()];
    for _ in 0..length {
        let mut next = Vec::new();
        for s in &out {
            for l in (0..LANDMARKS).filter(|&l| s.last() != Some(&l)) {
                let mut n = s.clone();
                n.push(l);
                next.push(n);
            }
        }
        out = next;
    }
    out
}

/// Nav-World collection demonstrations `range` of a run seeded with `seed`, as TACO trains on
/// them (sketch = landmark indices), with each one's ground-truth sketch position per step.
pub fn navworld_demos(seed: u64, range: std::ops::Range<u64>) -> (Vec<Demo>, Vec<Vec<usize>>) {
    range
        .map(|k| {
            let d = collection_demo(seed, k);
            let demo = Demo {
                states: d.steps.iter().flat_map(|s| s.state.iter().map(|&x| x as f32)).collect(),
                actions: d
                    .steps
                    .iter()
                    .flat_map(|s| s.action.iter().map(|&x| x as f32))
                    .collect(),
                sketch: d.sketch.clone(),
            };
            (demo, d.steps.iter().map(|s| s.subtask).collect())
        })
        .unzip()
}

/// The share of steps whose decoded sub-task equals the ground truth.
pub fn alignment_accuracy(decoded: &[usize], truth: &[usize]) -> Result<f64, String> {
    if decoded.len() != truth.len() || truth.is_empty() {
        return Err(format!(
            "decoded and ground-truth segmentations differ in length ({} vs {})",
            decoded.len(),
            truth.len()
        ));
    }
    Ok(decoded.iter().zip(truth).filter(|(a, b)| a == b).count() as f64 / truth.len() as f64)
}

/// The share of steps, pooled over demonstrations, whose decoded sub-task is the ground truth.
pub fn pooled_alignment_accuracy(decoded: &[Vec<usize>], truth: &[Vec<usize>]) -> Result<f64, String> {
    if decoded.len() != truth.len() {
        return Err(format!(
            "{} decoded segmentations for {} demonstrations",
            decoded.len(),
            truth.len()
        ));
    }
    let mut hits = 0.0;
    let mut steps = 0;
    for (d, t) in decoded.iter().zip(truth) {
        hits += alignment_accuracy(d, t)? * t.len() as f64;
        steps += t.len();
    }
    Ok(hits / steps.max(1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::nn::mlp::Nonlinearity;
    use crate::algo::nn::policy::{ActionSpace, SubPolicyConfig};
    use crate::algo::taco::train::{align_demos, train, Decode, TacoConfig};

    /// The expert as sub-policies: heads for its landmark (read from the relative state) and
    /// STOPs once close.
    struct Oracle;

    impl SubPolicies for Oracle {
        fn act(&self, landmark: usize, s: &[f64; STATE_DIM]) -> ([f64; ACTION_DIM], f64) {
            let d = [-s[2 * landmark], -s[2 * landmark + 1]];
            let n = (d[0] * d[0] + d[1] * d[1]).sqrt();
            let stop = if n < 0.01 { 1.0 } else { 0.0 };
            let k = if n > 0.1 { 0.1 / n } else { 1.0 };
            ([d[0] * k, d[1] * k], stop)
        }
    }

    /// Never stops.
    struct Wanderer;

    impl SubPolicies for Wanderer {
        fn act(&self, _: usize, _: &[f64; STATE_DIM]) -> ([f64; ACTION_DIM], f64) {
            ([0.01, 0.0], 0.0)
        }
    }

    #[test]
    fn the_expert_succeeds_and_a_policy_that_never_stops_fails() {
        let sketches = sketches_of_length(4);
        assert_eq!(sketches.len(), 4 * 3 * 3 * 3);
        let held_out: Vec<Vec<usize>> = sketches.into_iter().step_by(9).collect();
        let acc = evaluate(&Oracle, &held_out, 3, 1).unwrap();
        assert!(acc.task >= 0.95, "{acc:?}");
        assert!(acc.subtask >= 0.98, "{acc:?}");
        let acc = evaluate(&Wanderer, &held_out, 2, 1).unwrap();
        assert_eq!((acc.task, acc.subtask), (0.0, 0.0));
        // Deterministic for a seed.
        assert_eq!(
            evaluate(&Oracle, &held_out, 3, 1).unwrap(),
            evaluate(&Oracle, &held_out, 3, 1).unwrap()
        );
    }

    #[test]
    fn alignment_accuracy_counts_matching_steps() {
        assert_eq!(alignment_accuracy(&[0, 0, 1, 2], &[0, 1, 1, 2]).unwrap(), 0.75);
        assert!(alignment_accuracy(&[0], &[0, 1]).is_err());
    }

    #[test]
    fn taco_learns_to_align_nav_world_demonstrations() {
        let (train_set, _) = navworld_demos(3, 0..36);
        let (test_set, truth) = navworld_demos(3, 100..112);
        let cfg = TacoConfig {
            n_subtasks: 4,
            policy: SubPolicyConfig {
                state_dim: 8,
                action: ActionSpace::Continuous { dim: 2, scale: 0.05 },
                action_hidden: vec![32],
                stop_hidden: vec![32],
                nonlinearity: Nonlinearity::Tanh,
                stop_dropout: 0.2,
            },
            epochs: 40,
            batch: 6,
            learning_rate: 0.005,
            seed: 1,
        };
        let device = crate::algo::nn::cpu_autodiff();
        let taco = train(&train_set, &cfg, &device).unwrap();
        let first = taco.epoch_nll[0];
        let last = *taco.epoch_nll.last().unwrap();
        assert!(last < first, "the negative log-likelihood falls: {first} → {last}");
        let accuracy = |decode| {
            let decoded = align_demos(&taco.policies, &test_set, 8, decode).unwrap();
            pooled_alignment_accuracy(&decoded, &truth).unwrap()
        };
        let (filtered, viterbi) = (accuracy(Decode::Filtered), accuracy(Decode::Viterbi));
        eprintln!("alignment accuracy: filtered {filtered}, Viterbi {viterbi}; nll {first} → {last}");
        assert!(viterbi > 0.8, "alignment accuracy on held-out demonstrations {viterbi}");
    }
}
