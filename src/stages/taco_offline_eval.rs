//! `kind = "taco-offline-eval"`: a trained TACO model (a `taco` stage's out) scored on held-out
//! demonstrations without a simulator, for datasets no world in lfdpipe can replay (`taco-eval`
//! rolls out in Nav-World). Deps: the model directory, then a dataset directory (frames with
//! sketches; the frames' `subtask_index` ground truth where there is one). Writes one metrics
//! table, defined in [`crate::experiments::taco_offline`]: a row `subtask = "all"` with the
//! held-out log-likelihood per frame, the action MSE, alignment accuracy and STOP
//! precision/recall/F1 (±`tolerance` frames) with their boundary counts, then a row per sub-task
//! with its frames and the action MSE of its sub-policy on them. Without a ground truth the
//! metrics that need one are null and `ground_truth` says "none". `lfdpipe predict` on a TACO
//! model writes the same table next to segments.parquet.

use super::params::Params;
use super::taco::{decode_name, decode_of, decoder_words};
use crate::data::taco::load_for_model;
use crate::data::taco_model::{read_fitted, Manifest};
use crate::experiments::taco_offline::{evaluate_offline, Offline};
use lfdpipe_algo::taco::Decode;
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::{Metrics, Segments};
use std::path::Path;

pub struct TacoOfflineEval;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("decode", T::Text, D::Described("the model's (its taco stage's `decode`)"), "the held-out segmentation: \"filtered\" (the thesis) or \"viterbi\""),
    ParamDecl::new("tolerance", T::Int, D::Value("1"), "a decoded sub-task boundary matches a true one at most this many frames away"),
];

#[derive(Debug)]
pub(super) struct TacoOfflineEvalConfig {
    decode: Option<Decode>,
    tolerance: usize,
}

impl TacoOfflineEvalConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "taco-offline-eval", PARAMS)?;
        Ok(TacoOfflineEvalConfig {
            decode: if p.has("decode") {
                Some(decode_of(&p.string("decode", None)?)?)
            } else {
                None
            },
            tolerance: p.usize("tolerance", 1)?,
        })
    }
}

/// A model applied to a dataset: its segmentation of every demonstration and its scores.
pub(super) struct OfflineRun {
    pub manifest: Manifest,
    pub decode: Decode,
    pub tolerance: usize,
    pub segments: Segments,
    pub offline: Offline,
}

/// Read the model in `model_dir` and the dataset in `dataset` (refused when either does not read
/// or they do not fit), decode every demonstration (`decode`, or the model's own), and score.
pub(super) fn run_offline(
    model_dir: &Path,
    dataset: &Path,
    decode: Option<Decode>,
    tolerance: usize,
) -> Result<OfflineRun, StageError> {
    let (manifest, fitted) = read_fitted(model_dir)?;
    let decode = match decode {
        Some(d) => d,
        None => decode_of(&manifest.decode)
            .map_err(|e| StageError::new(format!("{}: {e}", model_dir.join("manifest.json").display())).refusal())?,
    };
    let data = load_for_model(dataset, &manifest, model_dir)?;
    let decoded = fitted.align(&data.demos, decode)?;
    let offline = evaluate_offline(&fitted, &data.demos, &decoded, data.truth.as_deref(), tolerance)?;
    Ok(OfflineRun {
        segments: data.segments(&decoded),
        manifest,
        decode,
        tolerance,
        offline,
    })
}

impl OfflineRun {
    pub fn write_segments(&self, path: &Path) -> Result<(), StageError> {
        self.segments.write(path, decoder_words(self.decode)).stage_err()
    }

    /// The metrics table: the row "all", then one per sub-task of the model.
    pub fn write_metrics(&self, path: &Path, stage: &str, dataset: &str, model_dir: &Path) -> Result<(), StageError> {
        let o = &self.offline;
        let n = 1 + self.manifest.subtasks.len();
        let all_only = |v: Option<f64>| -> Vec<Option<f64>> { std::iter::once(v).chain(vec![None; n - 1]).collect() };
        let count = |v: Option<usize>| -> Vec<Option<i64>> {
            std::iter::once(v.map(|c| c as i64)).chain(vec![None; n - 1]).collect()
        };
        let truth = o.truth.map(|t| t.boundaries);
        let ground_truth = if o.truth.is_some() { "subtask_index" } else { "none" };
        let subtask_frames = o.subtasks.iter().map(|s| s.frames as i64);
        Metrics::new()
            .text("method", vec![self.manifest.method.clone(); n])
            .text("dataset", vec![dataset.to_string(); n])
            .text(
                "subtask",
                std::iter::once("all".to_string())
                    .chain(self.manifest.subtasks.iter().cloned())
                    .collect(),
            )
            .text("ground_truth", vec![ground_truth.into(); n])
            .text("decode", vec![decode_name(self.decode).into(); n])
            .int("episodes", vec![o.episodes as i64; n])
            .int(
                "frames",
                std::iter::once(o.frames as i64).chain(subtask_frames).collect(),
            )
            .float("log_likelihood_per_frame", all_only(Some(o.log_likelihood_per_frame())))
            .float(
                "action_mse",
                std::iter::once(Some(o.overall_action_mse()))
                    .chain((0..n - 1).map(|k| o.action_mse(k)))
                    .collect(),
            )
            .float("alignment_acc", all_only(o.alignment_accuracy()))
            .float("stop_precision", all_only(truth.and_then(|b| b.precision())))
            .float("stop_recall", all_only(truth.and_then(|b| b.recall())))
            .float("stop_f1", all_only(truth.and_then(|b| b.f1())))
            .optional_int("boundaries_predicted", count(Some(o.predicted_boundaries)))
            .optional_int("boundaries_true", count(truth.map(|b| b.truth)))
            .optional_int("boundaries_matched", count(truth.map(|b| b.matched)))
            .int("tolerance", vec![self.tolerance as i64; n])
            .meta("model_dir", model_dir.display().to_string())
            .meta(
                "ground_truth",
                match o.truth {
                    Some(_) => "the frames' subtask_index column (true sketch position per frame)".into(),
                    None => "none: the frames have no subtask_index column, so alignment_acc, stop_* and \
                             boundaries_true/matched are null (not measured)"
                        .into(),
                },
            )
            .write(path, stage)
            .stage_err()
    }
}

impl Stage for TacoOfflineEval {
    fn kind(&self) -> &'static str {
        "taco-offline-eval"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "a taco model scored on held-out demonstrations without a simulator: log-likelihood, per-sub-policy action MSE, and with ground truth alignment accuracy and STOP precision/recall → metrics"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "two directories, in this order: a taco stage's out (manifest.json …), then a held-out dataset (frames.parquet + episodes.parquet with sketches; frames' `subtask_index` for the metrics that need ground truth)",
            outs: "one metrics table: a row subtask \"all\" (log_likelihood_per_frame, action_mse, alignment_acc, stop_precision/recall/f1, boundaries_*), then a row per sub-task (frames decoded to it, its action_mse); ground-truth metrics null without `subtask_index`",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        TacoOfflineEvalConfig::from_params(&spec.params)?;
        if spec.outs.len() != 1 {
            return Err("needs exactly one out: the metrics table".into());
        }
        if spec.deps.len() != 2 {
            return Err("needs two deps: a taco stage's out directory, then the held-out dataset directory".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let s = TacoOfflineEvalConfig::from_params(ctx.params)?;
        let (model_dir, dataset) = (&ctx.deps[0], &ctx.deps[1]);
        ctx.progress.message("decoding the held-out demonstrations");
        let run = run_offline(model_dir, dataset, s.decode, s.tolerance)?;
        run.write_metrics(&ctx.outs[0], ctx.name, &dataset.display().to_string(), model_dir)
    }
}
