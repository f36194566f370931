//! `kind = "lerobot"` (and `lfdpipe export lerobot`): a trajectory dataset written as a
//! LeRobot v3.0 dataset directory, the layout lerobot's `LeRobotDataset` loads (see
//! [`lfdpipe_table::lerobot`]). Deps: the dataset directory. Params: `robot_type`, `on_gap`.

use super::params::Params;
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::lerobot::export::{export, ExportOptions, ExportReport, OnGap};
use lfdpipe_table::Dataset;
use std::path::Path;

pub struct LeRobot;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("robot_type", T::Text, D::Unset, "info.json's robot_type (e.g. \"so100\"); null when unset"),
    ParamDecl::new("on_gap", T::Text, D::Value("\"split\""), "a hole in an episode's frames (a dropped frame): \"split\" makes each contiguous run an episode (source episode and frame kept as features), \"refuse\" stops naming it"),
];

/// `on_gap` by name.
pub fn on_gap(name: &str) -> Result<OnGap, StageError> {
    match name {
        "split" => Ok(OnGap::Split),
        "refuse" => Ok(OnGap::Refuse),
        other => Err(StageError::new(format!(
            "on_gap = \"{other}\": use \"split\" (each contiguous run of frames an episode) or \"refuse\""
        ))
        .with_param("on_gap")
        .refusal()),
    }
}

/// Exports the dataset in `dataset` into `out`. A dataset that cannot be read or written as
/// LeRobot's (a whole fps, contiguous frames under `refuse`, an `out` that is not empty) is a
/// refusal: exit 2.
pub fn export_dir(dataset: &Path, out: &Path, opts: &ExportOptions) -> Result<ExportReport, StageError> {
    let ds = Dataset::open(dataset).stage_err().map_err(StageError::refusal)?;
    export(&ds, out, opts).stage_err().map_err(StageError::refusal)
}

fn options(params: &toml::Table) -> Result<ExportOptions, StageError> {
    let p = Params::new(params, "lerobot", PARAMS)?;
    Ok(ExportOptions {
        robot_type: p.has("robot_type").then(|| p.string("robot_type", None)).transpose()?,
        on_gap: on_gap(&p.string("on_gap", Some("split"))?)?,
        ..ExportOptions::default()
    })
}

impl Stage for LeRobot {
    fn kind(&self) -> &'static str {
        "lerobot"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "a trajectory dataset as a LeRobot v3.0 dataset (meta/info.json, stats.json, tasks, episodes; data/ Parquet), as `lfdpipe export lerobot`"
    }
    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "one trajectory dataset directory (frames.parquet + episodes.parquet)",
            outs: "one directory: the LeRobot dataset",
            other_params: None,
        }
    }
    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        options(&spec.params)?;
        if spec.outs.len() != 1 || spec.deps.len() != 1 {
            return Err("needs one dep (the dataset directory) and one out (the LeRobot dataset's directory)".into());
        }
        Ok(())
    }
    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let report = export_dir(&ctx.deps[0], &ctx.outs[0], &options(ctx.params)?)?;
        ctx.progress.message(&format!(
            "{} episodes, {} frames, {} tasks",
            report.episodes,
            report.frames,
            report.tasks.len()
        ));
        Ok(())
    }
}
