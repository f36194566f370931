//! `kind = "lerobot"` (and `lfdpipe export lerobot`): a trajectory dataset written as a
//! LeRobot v3.0 dataset directory, the layout lerobot's `LeRobotDataset` loads (see
//! [`lfdpipe_table::lerobot`]). Deps: the dataset directory, and optionally a taco stage's out
//! (its segments.parquet then gives the sub-task of every frame). Params: `robot_type`, `on_gap`.

use super::params::Params;
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::lerobot::export::{export, use_segments, ExportOptions, ExportReport, OnGap};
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
/// With `segments` (a segments.parquet, or the taco stage's out holding one), the frames'
/// sub-tasks are the decoded ones.
pub fn export_dir(
    dataset: &Path,
    segments: Option<&Path>,
    out: &Path,
    opts: &ExportOptions,
) -> Result<ExportReport, StageError> {
    let mut ds = Dataset::open(dataset).stage_err().map_err(StageError::refusal)?;
    if let Some(s) = segments {
        let file = if s.is_dir() {
            s.join("segments.parquet")
        } else {
            s.to_path_buf()
        };
        use_segments(&mut ds, &file).stage_err().map_err(StageError::refusal)?;
    }
    export(&ds, out, opts).stage_err().map_err(StageError::refusal)
}

pub(super) fn options(params: &toml::Table) -> Result<ExportOptions, StageError> {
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
            deps: "a trajectory dataset directory (frames.parquet + episodes.parquet, or a LeRobot one), and optionally a taco stage's out directory: its segments.parquet becomes the frames' sub-tasks",
            outs: "one directory: the LeRobot dataset",
            other_params: None,
        }
    }
    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        options(&spec.params)?;
        if spec.outs.len() != 1 || spec.deps.is_empty() || spec.deps.len() > 2 {
            return Err("needs one dep (the dataset directory; a taco stage's out as a second for its segments) and one out (the LeRobot dataset's directory)".into());
        }
        Ok(())
    }
    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let segments = ctx.deps.get(1).map(|p| p.as_path());
        let report = export_dir(&ctx.deps[0], segments, &ctx.outs[0], &options(ctx.params)?)?;
        ctx.progress.message(&format!(
            "{} episodes, {} frames, {} tasks",
            report.episodes,
            report.frames,
            report.tasks.len()
        ));
        Ok(())
    }
}
