//! `kind = "taco-eval"`: a trained TACO model (a `taco` stage's out) rolled out in the
//! Nav-World simulator (benchmarks.md §5: evaluation noise, mean action, sampled STOP, success
//! radius 0.03, 100 steps per sub-task) on the 12 training sketches (normal-shot) and on every
//! sketch of length `zero_shot_length` (zero-shot), and — with a held-out dataset as the second
//! dep — its alignment accuracy there. Writes one metrics table: a row per sketch set with
//! method, task, split, run, n_demos, seed, alignment_acc, task_acc, subtask_acc, rollouts.

use super::params::Params;
use super::taco::decode_of;
use crate::data::taco as taco_data;
use crate::data::taco_model;
use crate::experiments::taco::{
    evaluate, pooled_alignment_accuracy, positions, sketches_of_length, training_sketches, Fitted, Learned,
};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_sim::navworld::{subtask_name, LANDMARKS};
use lfdpipe_table::Metrics;

pub struct TacoEval;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("world", T::Text, D::Value("\"navworld\""), "the simulator: navworld (the only one; without a simulator, use kind taco-offline-eval)"),
    ParamDecl::new("rollouts", T::Int, D::Value("108"), "rollouts per sketch set, about (each sketch ceil(rollouts / sketches) times), at least 1"),
    ParamDecl::new("zero_shot_length", T::Int, D::Value("4"), "the zero-shot set: every sketch of this length, at least 1"),
    ParamDecl::new("seed", T::Int, D::Value("1"), "seeds the rollouts: the worlds, their noise and the sampled STOPs"),
    ParamDecl::new("decode", T::Text, D::Value("\"filtered\""), "the held-out segmentation: \"filtered\" (the thesis) or \"viterbi\""),
];

#[derive(Debug)]
pub(super) struct TacoEvalConfig {
    rollouts: usize,
    zero_shot_length: usize,
    seed: u64,
    decode: lfdpipe_algo::taco::Decode,
}

impl TacoEvalConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "taco-eval", PARAMS)?;
        let world = p.string("world", Some("navworld"))?;
        if world != "navworld" {
            return Err(format!(
                "param `world` = \"{world}\": the TACO simulator here is navworld; to score a model on a \
                 dataset without a simulator use kind = \"taco-offline-eval\""
            )
            .into());
        }
        let s = TacoEvalConfig {
            rollouts: p.usize("rollouts", 108)?,
            zero_shot_length: p.usize("zero_shot_length", 4)?,
            seed: p.u64("seed", 1)?,
            decode: decode_of(&p.string("decode", Some("filtered"))?)?,
        };
        if s.rollouts == 0 || s.zero_shot_length == 0 {
            return Err("params `rollouts` and `zero_shot_length` must be at least 1".into());
        }
        Ok(s)
    }
}

/// The model's sub-policies in landmark order (sub-policy of `landmark_k` at index k).
fn by_landmark(manifest: &taco_model::Manifest, fitted: &Fitted) -> Result<Learned, StageError> {
    let ordered = (0..LANDMARKS)
        .map(|l| {
            let name = subtask_name(l);
            manifest
                .subtasks
                .iter()
                .position(|s| *s == name)
                .map(|k| fitted.policies[k].clone())
                .ok_or_else(|| {
                    format!(
                        "the model has no sub-policy `{name}`; Nav-World needs landmark_0..landmark_3 \
                         (a model of another task: kind = \"taco-offline-eval\" scores it on held-out data)"
                    )
                })
        })
        .collect::<Result<Vec<_>, String>>()?;
    Ok(Learned::new(&ordered)?)
}

/// `sketches` repeated to about `rollouts` rollouts: each sketch `ceil(rollouts / len)` times.
fn episodes_per_sketch(rollouts: usize, sketches: usize) -> usize {
    rollouts.div_ceil(sketches.max(1))
}

impl Stage for TacoEval {
    fn kind(&self) -> &'static str {
        "taco-eval"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "a taco model rolled out in Nav-World (normal-shot and zero-shot task and sub-task accuracy) and its alignment accuracy on held-out demonstrations → metrics"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "a taco stage's out directory, then optionally a held-out dataset directory (for the alignment accuracy)",
            outs: "one metrics table: a row per sketch set (normal-shot, zero-shot)",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        TacoEvalConfig::from_params(&spec.params)?;
        if spec.outs.len() != 1 {
            return Err("needs exactly one out: the metrics table".into());
        }
        if spec.deps.is_empty() || spec.deps.len() > 2 {
            return Err(
                "needs deps: a taco stage's out directory, then optionally a held-out dataset directory".into(),
            );
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let s = TacoEvalConfig::from_params(ctx.params)?;
        let model_dir = &ctx.deps[0];
        let (manifest, fitted) = taco_model::read_fitted(model_dir)?;
        let alignment = match ctx.deps.get(1) {
            Some(dir) => {
                let data = taco_data::load(dir, Some(&manifest.subtasks))?;
                let truth = data.truth.as_ref().ok_or_else(|| {
                    format!(
                        "{}: the held-out frames have no `subtask_index`, so alignment accuracy cannot be measured",
                        dir.display()
                    )
                })?;
                let decoded = positions(fitted.align(&data.demos, s.decode)?);
                Some(pooled_alignment_accuracy(&decoded, truth)?)
            }
            None => None,
        };
        let learned = by_landmark(&manifest, &fitted)?;
        let sets = [
            ("normal-shot", training_sketches()),
            ("zero-shot", sketches_of_length(s.zero_shot_length)),
        ];
        let mut rows = Vec::new();
        for (split, sketches) in sets {
            ctx.progress.message(&format!("{split} rollouts"));
            let episodes = episodes_per_sketch(s.rollouts, sketches.len());
            let acc = evaluate(&learned, &sketches, episodes, s.seed)?;
            rows.push((split, sketches[0].len(), acc));
        }
        let n = rows.len();
        Metrics::new()
            .text("method", vec![manifest.method.clone(); n])
            .text("task", vec!["navworld".into(); n])
            .text("split", rows.iter().map(|r| r.0.to_string()).collect())
            .int("run", vec![manifest.seed as i64; n])
            .int("n_demos", vec![manifest.episodes as i64; n])
            .int("seed", vec![manifest.seed as i64; n])
            .int("sketch_length", rows.iter().map(|r| r.1 as i64).collect())
            .float("alignment_acc", vec![alignment; n])
            .float("task_acc", rows.iter().map(|r| Some(r.2.task)).collect())
            .float("subtask_acc", rows.iter().map(|r| Some(r.2.subtask)).collect())
            .int("rollouts", rows.iter().map(|r| r.2.rollouts as i64).collect())
            .float("train_seconds", vec![Some(manifest.train_seconds); n])
            .write(&ctx.outs[0], ctx.name)
            .stage_err()?;
        Ok(())
    }
}
