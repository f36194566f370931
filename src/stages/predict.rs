//! `kind = "predict"` (and `lfdpipe predict`): a trained model applied to another trajectory
//! dataset. Deps: the model directory, then the dataset directory.
//!
//! - A behaviour-cloning model (a `bc` stage's out, model.json): a dataset whose fps, state or
//!   action names or sizes, or input columns differ from the model's is refused, naming the
//!   difference. Writes predictions.parquet (as the bc stage's, split "all") and metrics.parquet
//!   (the bc stage's columns, split "all"). On the training dataset the predictions are the bc
//!   stage's own, bit for bit: both go through [`crate::experiments::bc::predict`] with the model
//!   read from its files.
//! - A TACO model (a `taco` stage's out, manifest.json): a dataset whose state or action columns
//!   or sketch sub-tasks do not fit the model is refused, naming the difference. Writes
//!   segments.parquet (the taco stage's table: the dataset's demonstrations segmented, decoded as
//!   the model's stage decoded) and metrics.parquet (the `taco-offline-eval` table; its
//!   ground-truth metrics null when the frames have no `subtask_index`). On the training dataset
//!   the segments are the taco stage's own.
//! - An IRL policy (an `irl` stage's out, policy.parquet + mdp.json): see
//!   [`super::predict_irl`].

use std::path::{Path, PathBuf};

use super::taco::decode_name;
use super::taco_offline_eval::run_offline;
use crate::data::taco_model;
use crate::experiments::bc::{check_compatible, predict, split_scores, ScoreRow};
use lfdpipe_pipeline::{KindDoc, ParamDecl, Progress, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};

pub struct Predict;

/// What a prediction run did, by the kind of model.
pub enum Predicted {
    Bc(PredictSummary),
    Taco(TacoSummary),
    Irl(super::predict_irl::IrlSummary),
}

/// A TACO model's segmentation of a dataset and its offline scores.
pub struct TacoSummary {
    pub method: String,
    pub decode: &'static str,
    pub subtasks: Vec<String>,
    pub offline: crate::experiments::taco_offline::Offline,
    pub out: PathBuf,
}

/// A bc model's predictions.
#[derive(Debug)]
pub struct PredictSummary {
    pub model: String,
    pub episodes: usize,
    pub frames: usize,
    pub scores: Vec<ScoreRow>,
    pub action_names: Vec<String>,
    pub out: PathBuf,
}

/// Applies the model in `model_dir` to the dataset in `dataset`, writing into `out`: a TACO
/// model when the directory has a TACO manifest and no bc model.json, else a bc model.
pub fn predict_dirs(
    model_dir: &Path,
    dataset: &Path,
    out: &Path,
    stage: &str,
    progress: &dyn Progress,
) -> Result<Predicted, StageError> {
    if super::predict_irl::is_irl_dir(model_dir) {
        progress.message("scoring the frames with the IRL policy");
        return super::predict_irl::predict_irl(model_dir, dataset, out, stage).map(Predicted::Irl);
    }
    let taco = model_dir.join(taco_model::MANIFEST).is_file() && !model_dir.join("model.json").exists();
    if taco {
        progress.message("segmenting with the TACO model");
        return predict_taco(model_dir, dataset, out, stage).map(Predicted::Taco);
    }
    predict_bc(model_dir, dataset, out, stage, progress).map(Predicted::Bc)
}

/// A TACO model's segments and offline metrics for `dataset`.
fn predict_taco(model_dir: &Path, dataset: &Path, out: &Path, stage: &str) -> Result<TacoSummary, StageError> {
    let run = run_offline(model_dir, dataset, None, 1)?;
    std::fs::create_dir_all(out).in_file(out)?;
    run.write_segments(&out.join("segments.parquet"))?;
    run.write_metrics(
        &out.join("metrics.parquet"),
        stage,
        &dataset.display().to_string(),
        model_dir,
    )?;
    Ok(TacoSummary {
        method: run.manifest.method.clone(),
        decode: decode_name(run.decode),
        subtasks: run.manifest.subtasks.clone(),
        offline: run.offline,
        out: out.to_path_buf(),
    })
}

fn predict_bc(
    model_dir: &Path,
    dataset: &Path,
    out: &Path,
    stage: &str,
    progress: &dyn Progress,
) -> Result<PredictSummary, StageError> {
    // A model or dataset that is not there, or that does not fit, is a refusal (exit 2).
    let m = crate::data::bc::read_model(model_dir).map_err(StageError::refusal)?;
    let columns: Vec<String> = m.shape.inputs.iter().map(|i| i.column.clone()).collect();
    let (shape, data) = crate::data::bc::read(dataset, &columns).map_err(|e| {
        e.context(format!("the dataset for the model in {}", model_dir.display()))
            .refusal()
    })?;
    check_compatible(&m.shape, &shape).map_err(|e| {
        StageError::new(format!(
            "{} does not fit the model in {}: {e}",
            dataset.display(),
            model_dir.display()
        ))
        .refusal()
    })?;
    let kind = m.model.kind().name().to_string();
    progress.message(&format!(
        "{kind} model on {} episodes, {} frames",
        data.lengths.len(),
        data.episode_index.len()
    ));
    let (_, predictions) = predict(&m.model, &data, m.history)?;
    std::fs::create_dir_all(out).in_file(out)?;
    let n = data.episode_index.len();
    let split = vec!["all"; n];
    let meta = vec![
        ("bc.model".to_string(), kind.clone()),
        ("bc.model_dir".to_string(), model_dir.display().to_string()),
        ("stage".to_string(), stage.to_string()),
    ];
    crate::data::bc::write_predictions(
        &out.join("predictions.parquet"),
        &split,
        &data,
        &shape.action_names,
        &predictions,
        &meta,
    )?;
    let scores = split_scores(&predictions, &data.y, data.outputs, &vec![true; n], "all");
    super::bc::write_metrics(&out.join("metrics.parquet"), stage, &kind, &scores, &shape.action_names)?;
    Ok(PredictSummary {
        model: kind,
        episodes: data.lengths.len(),
        frames: n,
        scores,
        action_names: shape.action_names,
        out: out.to_path_buf(),
    })
}

impl Stage for Predict {
    fn kind(&self) -> &'static str {
        "predict"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "a trained bc or taco model applied to another trajectory dataset (refused if it does not fit the model) → bc: predictions, metrics; taco: segments, offline metrics (as `lfdpipe predict`)"
    }
    fn params(&self) -> &'static [ParamDecl] {
        &[]
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "two directories, in this order: a bc stage's out (model.json …) or a taco stage's out (manifest.json …), then a trajectory dataset directory (frames.parquet + episodes.parquet; for taco, with sketches)",
            outs: "one directory: bc: predictions.parquet (split \"all\"), metrics.parquet (MSE, MAE, R² per action element and overall); taco: segments.parquet, metrics.parquet (as taco-offline-eval's)",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        super::params::Params::new(&spec.params, "predict", &[])?;
        if spec.outs.len() != 1 {
            return Err("needs exactly one out: the directory for predictions.parquet (taco: segments.parquet) and metrics.parquet".into());
        }
        if spec.deps.len() != 2 {
            return Err(
                "needs two deps: the model directory (a bc or taco stage's out), then the dataset directory".into(),
            );
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        crate::memory::keep_freed_memory();
        predict_dirs(&ctx.deps[0], &ctx.deps[1], &ctx.outs[0], ctx.name, ctx.progress)?;
        Ok(())
    }
}
