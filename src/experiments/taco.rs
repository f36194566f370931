//! TACO's evaluation protocol on Nav-World (thesis §6.4.1, benchmarks.md §5): learned
//! sub-policies are rolled out on sketches under the evaluation settings (transition noise
//! 0.02, landmark noise 0.1), acting with their mean action and a sampled STOP. A sub-task
//! succeeds when its policy STOPs within 0.03 of its landmark, and fails when it STOPs
//! elsewhere or has not stopped after 100 steps; a task succeeds only if every sub-task does.
//! Also the alignment accuracy of decoded segmentations.

use super::error::{ExperimentError, Result};
use lfdpipe_algo::nn::Device;
use lfdpipe_algo::nn::Encoder;
use lfdpipe_algo::nn::SubPolicy;
use lfdpipe_algo::taco::{align_demos, train, train_on_paths, Decode, Demo, Segmentation, TacoConfig};
use lfdpipe_algo::taco::{train_ctc, Ctc, CtcConfig};
use lfdpipe_sim::navworld::{collection_demo, Config, NavWorld, ACTION_DIM, LANDMARKS, STATE_DIM};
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
pub fn rollout(policies: &dyn SubPolicies, sketch: &[usize], seed: u64, episode: u64) -> Result<Outcome> {
    let cfg = Config::EVALUATION;
    let mut rng = lfdpipe_sim::episode_rng(seed, episode);
    // The world and the STOP draws use separate streams, so a policy that stops differently
    // still meets the same landmarks and noise.
    let world_rng = lfdpipe_sim::episode_rng(seed ^ 0x005e_ed0f_7ac0, episode);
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

pub fn evaluate(policies: &dyn SubPolicies, sketches: &[Vec<usize>], episodes: usize, seed: u64) -> Result<Accuracy> {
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
pub fn alignment_accuracy(decoded: &[usize], truth: &[usize]) -> Result<f64> {
    if decoded.len() != truth.len() || truth.is_empty() {
        return Err(ExperimentError::input(format!(
            "decoded and ground-truth segmentations differ in length ({} vs {})",
            decoded.len(),
            truth.len()
        )));
    }
    Ok(decoded.iter().zip(truth).filter(|(a, b)| a == b).count() as f64 / truth.len() as f64)
}

/// The share of steps, pooled over demonstrations, whose decoded sub-task is the ground truth.
pub fn pooled_alignment_accuracy(decoded: &[Vec<usize>], truth: &[Vec<usize>]) -> Result<f64> {
    if decoded.len() != truth.len() {
        return Err(ExperimentError::input(format!(
            "{} decoded segmentations for {} demonstrations",
            decoded.len(),
            truth.len()
        )));
    }
    let mut hits = 0.0;
    let mut steps = 0;
    for (d, t) in decoded.iter().zip(truth) {
        hits += alignment_accuracy(d, t)? * t.len() as f64;
        steps += t.len();
    }
    Ok(hits / steps.max(1) as f64)
}

/// Each segmentation's per-step sketch positions.
pub fn positions(segmentations: Vec<Segmentation>) -> Vec<Vec<usize>> {
    segmentations.into_iter().map(|s| s.positions).collect()
}

/// TACO and its baselines (thesis Table 6.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Alignment and sub-policies learned together (eqs 6.7–6.11).
    Taco,
    /// Gapless CTC aligner (per-step MLP), then behavioural cloning on its segmentation.
    CtcBcMlp,
    /// The same with a bidirectional GRU aligner.
    CtcBcGru,
    /// Behavioural cloning on the ground-truth segmentation.
    GtBc,
}

impl Method {
    pub const ALL: [Method; 4] = [Method::Taco, Method::CtcBcMlp, Method::CtcBcGru, Method::GtBc];

    pub fn name(self) -> &'static str {
        match self {
            Method::Taco => "taco",
            Method::CtcBcMlp => "ctc-bc-mlp",
            Method::CtcBcGru => "ctc-bc-gru",
            Method::GtBc => "gt-bc",
        }
    }

    pub fn parse(name: &str) -> Result<Method> {
        Method::ALL.into_iter().find(|m| m.name() == name).ok_or_else(|| {
            let known: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
            ExperimentError::config(format!("unknown method `{name}`; the methods are {}", known.join(", ")))
        })
    }
}

/// Everything a method's training needs besides the demonstrations.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// The sub-policies and their training (TACO, and the behavioural cloning of the baselines).
    pub taco: TacoConfig,
    /// The CTC aligner's hidden units (MLP: one layer of this size; GRU: per direction).
    pub ctc_hidden: usize,
    pub ctc_epochs: usize,
}

/// A trained method: its sub-policies, and CTC-BC's aligner.
pub struct Fitted {
    pub method: Method,
    pub policies: Vec<SubPolicy>,
    pub aligner: Option<Ctc>,
    pub state_dim: usize,
    /// Mean −log p per demonstration per epoch of the sub-policies' training.
    pub epoch_nll: Vec<f64>,
}

/// Train `method` on `demos`; GT-BC needs each demonstration's ground-truth sketch positions.
pub fn fit(
    method: Method,
    demos: &[Demo],
    truth: Option<&[Vec<usize>]>,
    settings: &Settings,
    device: &Device,
) -> Result<Fitted> {
    let cfg = &settings.taco;
    let (policies, aligner, epoch_nll) = match method {
        Method::Taco => {
            let t = train(demos, cfg, device)?;
            (t.policies, None, t.epoch_nll)
        }
        Method::GtBc => {
            let truth = truth.ok_or_else(|| {
                ExperimentError::input("gt-bc needs the ground-truth segmentation (a subtask_index column)")
            })?;
            let t = train_on_paths(demos, truth, cfg, device)?;
            (t.policies, None, t.epoch_nll)
        }
        Method::CtcBcMlp | Method::CtcBcGru => {
            let encoder = match method {
                Method::CtcBcMlp => Encoder::Mlp {
                    hidden: vec![settings.ctc_hidden],
                    nonlinearity: cfg.policy.nonlinearity,
                },
                _ => Encoder::BiGru {
                    hidden: settings.ctc_hidden,
                },
            };
            let ctc = train_ctc(
                demos,
                &CtcConfig {
                    n_subtasks: cfg.n_subtasks,
                    state_dim: cfg.policy.state_dim,
                    encoder,
                    epochs: settings.ctc_epochs,
                    batch: cfg.batch,
                    learning_rate: cfg.learning_rate,
                    seed: cfg.seed,
                },
                device,
            )?;
            // The argmax alignment of the training set is the segmentation to clone.
            let paths = positions(ctc.align(demos, Decode::Viterbi)?);
            let t = train_on_paths(demos, &paths, cfg, device)?;
            (t.policies, Some(ctc), t.epoch_nll)
        }
    };
    Ok(Fitted {
        method,
        policies,
        aligner,
        state_dim: cfg.policy.state_dim,
        epoch_nll,
    })
}

impl Fitted {
    /// The method's segmentation of `demos`: CTC-BC's by its aligner, the others' by TACO's
    /// alignment under their sub-policies (how the thesis scores GT-BC's alignment).
    pub fn align(&self, demos: &[Demo], how: Decode) -> Result<Vec<Segmentation>> {
        match &self.aligner {
            Some(ctc) => Ok(ctc.align(demos, how)?),
            None => Ok(align_demos(&self.policies, demos, self.state_dim, how)?),
        }
    }
}

/// Learned sub-policies (indexed by landmark) as the rollout's [`SubPolicies`].
pub struct Learned {
    policies: Vec<SubPolicy>,
}

impl Learned {
    pub fn new(policies: &[SubPolicy]) -> Result<Learned> {
        use burn::module::Module;
        if policies.len() != LANDMARKS {
            return Err(ExperimentError::input(format!(
                "Nav-World needs {LANDMARKS} sub-policies, one per landmark, got {}",
                policies.len()
            )));
        }
        Ok(Learned {
            policies: policies.iter().map(|p| p.valid()).collect(),
        })
    }
}

impl SubPolicies for Learned {
    fn act(&self, landmark: usize, state: &[f64; STATE_DIM]) -> ([f64; ACTION_DIM], f64) {
        let s: Vec<f32> = state.iter().map(|&x| x as f32).collect();
        match self.policies[landmark].predict(&s, STATE_DIM) {
            Ok((mean, p_stop)) if mean.len() == ACTION_DIM && p_stop.len() == 1 => {
                (std::array::from_fn(|j| f64::from(mean[j])), f64::from(p_stop[0]))
            }
            // predict only fails on malformed input, which a rollout never builds.
            _ => ([0.0; ACTION_DIM], 1.0),
        }
    }
}

/// The 12 training sketches of benchmarks.md §5 (normal-shot evaluation).
pub fn training_sketches() -> Vec<Vec<usize>> {
    lfdpipe_sim::navworld::TRAINING_SKETCHES
        .iter()
        .map(|s| s.to_vec())
        .collect()
}

/// One evaluated model: (method, n_demos, split, alignment_acc, task_acc).
pub type EvalRow = (String, i64, String, f64, f64);

/// The thesis' Nav-World claims (Table 6.2, Fig 6.4) checked on seed means per (method,
/// n_demos, split): TACO's alignment accuracy ≥ 95 % at 400 demonstrations; TACO above each
/// CTC-BC variant in alignment and in task accuracy at every size; TACO's zero-shot task
/// accuracy within `close` of GT-BC's at the largest size.
pub fn claims(rows: &[EvalRow], close: f64) -> serde_json::Value {
    use std::collections::BTreeMap;
    let mut sums: BTreeMap<(String, i64, String), (f64, f64, usize)> = BTreeMap::new();
    for (m, n, split, align, task) in rows {
        let e = sums.entry((m.clone(), *n, split.clone())).or_default();
        e.0 += align;
        e.1 += task;
        e.2 += 1;
    }
    let mean = |m: &str, n: i64, split: &str| {
        sums.get(&(m.to_string(), n, split.to_string()))
            .map(|(a, t, k)| (a / *k as f64, t / *k as f64))
    };
    let mut sizes: Vec<i64> = sums.keys().map(|k| k.1).collect();
    sizes.sort_unstable();
    sizes.dedup();
    let mut checks = Vec::new();
    if let Some((align, _)) = mean("taco", 400, "zero-shot") {
        checks.push(serde_json::json!({
            "claim": "taco alignment accuracy ≥ 0.95 at 400 demonstrations (thesis 0.953)",
            "n_demos": 400, "taco": align, "holds": align >= 0.95,
        }));
    }
    for &n in &sizes {
        let Some((taco_align, taco_task)) = mean("taco", n, "zero-shot") else {
            continue;
        };
        for ctc in ["ctc-bc-mlp", "ctc-bc-gru"] {
            let Some((align, task)) = mean(ctc, n, "zero-shot") else {
                continue;
            };
            checks.push(serde_json::json!({
                "claim": format!("taco alignment accuracy > {ctc}"), "n_demos": n,
                "taco": taco_align, ctc: align, "holds": taco_align > align,
            }));
            checks.push(serde_json::json!({
                "claim": format!("taco zero-shot task accuracy > {ctc}"), "n_demos": n,
                "taco": taco_task, ctc: task, "holds": taco_task > task,
            }));
        }
    }
    if let Some(&n) = sizes.iter().max() {
        if let (Some((_, taco)), Some((_, gt))) = (mean("taco", n, "zero-shot"), mean("gt-bc", n, "zero-shot")) {
            checks.push(serde_json::json!({
                "claim": format!("taco zero-shot task accuracy within {close} of gt-bc at the largest size"),
                "n_demos": n, "taco": taco, "gt-bc": gt, "holds": taco >= gt - close,
            }));
        }
    }
    let all = !checks.is_empty() && checks.iter().all(|c| c["holds"] == true);
    serde_json::json!({ "world": "navworld", "all_hold": all, "checks": checks })
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfdpipe_algo::nn::Nonlinearity;
    use lfdpipe_algo::nn::{ActionSpace, SubPolicyConfig};
    use lfdpipe_algo::taco::{align_demos, train, Decode, TacoConfig};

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
        let cfg = quick_settings().taco;
        let device = lfdpipe_algo::nn::cpu_autodiff();
        let taco = train(&train_set, &cfg, &device).unwrap();
        let first = taco.epoch_nll[0];
        let last = *taco.epoch_nll.last().unwrap();
        assert!(last < first, "the negative log-likelihood falls: {first} → {last}");
        let accuracy = |decode| {
            let decoded = positions(align_demos(&taco.policies, &test_set, 8, decode).unwrap());
            pooled_alignment_accuracy(&decoded, &truth).unwrap()
        };
        let (filtered, viterbi) = (accuracy(Decode::Filtered), accuracy(Decode::Viterbi));
        eprintln!("alignment accuracy: filtered {filtered}, Viterbi {viterbi}; nll {first} → {last}");
        assert!(viterbi > 0.8, "alignment accuracy on held-out demonstrations {viterbi}");
    }
    fn quick_settings() -> Settings {
        Settings {
            taco: TacoConfig {
                n_subtasks: 4,
                policy: SubPolicyConfig {
                    state_dim: 8,
                    action: ActionSpace::Continuous { dim: 2, scale: 0.05 },
                    action_hidden: vec![32],
                    stop_hidden: vec![32],
                    nonlinearity: Nonlinearity::Relu,
                    stop_dropout: 0.2,
                },
                epochs: 40,
                batch: 6,
                learning_rate: 0.005,
                seed: 1,
            },
            ctc_hidden: 32,
            ctc_epochs: 40,
        }
    }

    #[test]
    fn every_method_learns_to_segment_and_the_baselines_policies_act() {
        let (train_set, train_truth) = navworld_demos(5, 0..36);
        let (test_set, truth) = navworld_demos(5, 100..112);
        let device = lfdpipe_algo::nn::cpu_autodiff();
        for method in [Method::GtBc, Method::CtcBcMlp, Method::CtcBcGru] {
            let fitted = fit(method, &train_set, Some(&train_truth), &quick_settings(), &device).unwrap();
            let acc = pooled_alignment_accuracy(&positions(fitted.align(&test_set, Decode::Viterbi).unwrap()), &truth)
                .unwrap();
            eprintln!("{}: held-out alignment accuracy {acc:.3}", method.name());
            // Chance is about 1/3; CTC-BC is the weak aligner of the three (thesis Table 6.2).
            let floor = if method == Method::GtBc { 0.9 } else { 0.45 };
            assert!(acc > floor, "{}: alignment accuracy {acc}", method.name());
        }
        assert!(fit(Method::GtBc, &train_set, None, &quick_settings(), &device).is_err());
        assert_eq!(Method::parse("ctc-bc-gru").unwrap(), Method::CtcBcGru);
        assert!(Method::parse("ctc")
            .unwrap_err()
            .to_string()
            .contains("taco, ctc-bc-mlp"));
    }

    #[test]
    fn training_is_reproducible_from_its_seed_even_beside_another_training() {
        let (demos, _) = navworld_demos(2, 0..8);
        let run = |seed| {
            let mut cfg = quick_settings().taco;
            cfg.epochs = 3;
            cfg.seed = seed;
            train(&demos, &cfg, &lfdpipe_algo::nn::cpu_autodiff()).unwrap()
        };
        let (beside, _) = std::thread::scope(|s| {
            let one = s.spawn(|| run(1));
            let two = s.spawn(|| run(2));
            (one.join().unwrap(), two.join().unwrap())
        });
        let alone = run(1);
        assert_eq!(beside.epoch_nll, alone.epoch_nll);
        for (a, b) in beside.policies.iter().zip(&alone.policies) {
            assert_eq!(
                a.predict(&demos[0].states, 8).unwrap(),
                b.predict(&demos[0].states, 8).unwrap()
            );
        }
    }

    #[test]
    fn claims_compare_seed_means() {
        let row = |m: &str, n, a, t| (m.to_string(), n, "zero-shot".to_string(), a, t);
        let rows = vec![
            row("taco", 400, 0.96, 0.8),
            row("taco", 400, 0.98, 0.9),
            row("ctc-bc-mlp", 400, 0.9, 0.1),
            row("gt-bc", 400, 0.99, 0.95),
            row("taco", 100, 0.9, 0.5),
            row("ctc-bc-mlp", 100, 0.8, 0.0),
        ];
        let c = claims(&rows, 0.1);
        let checks = c["checks"].as_array().unwrap();
        // ≥ 95 % at 400; taco vs ctc-bc-mlp at 100 and at 400 (alignment, task); gt-bc at 400.
        assert_eq!(checks.len(), 6, "{c}");
        assert!((checks[0]["taco"].as_f64().unwrap() - 0.97).abs() < 1e-12);
        assert_eq!(c["all_hold"], true);
        let c = claims(&rows, 0.05);
        assert_eq!(c["all_hold"], false, "0.85 is not within 0.05 of 0.95");
    }

    #[test]
    fn sub_policies_cloned_on_the_true_segmentation_complete_tasks_in_the_simulator() {
        let (train_set, truth) = navworld_demos(5, 0..200);
        let mut settings = quick_settings();
        settings.taco.policy.action_hidden = vec![100];
        settings.taco.policy.stop_hidden = vec![100];
        settings.taco.batch = 10;
        settings.taco.epochs = 60;
        let device = lfdpipe_algo::nn::cpu_autodiff();
        let fitted = fit(Method::GtBc, &train_set, Some(&truth), &settings, &device).unwrap();
        let learned = Learned::new(&fitted.policies).unwrap();
        let a = evaluate(&learned, &training_sketches(), 3, 9).unwrap();
        eprintln!("gt-bc on training sketches: {a:?}");
        // Random or never-stopping sub-policies complete ~0 sub-tasks; at this small size GT-BC
        // completes about half (400 demonstrations × 100 epochs: 99 %, see pipelines/taco-navworld.toml).
        assert!(a.subtask > 0.3, "{a:?}");
    }
}
