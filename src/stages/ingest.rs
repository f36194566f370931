//! `kind = "ingest"`: recordings (the deps) → per-topic Parquet tables and an inventory in the
//! one out directory, as `lfdpipe ingest`; with a `map` param, trajectories (frames.parquet,
//! episodes.parquet) as `lfdpipe ingest --map`.

use super::params::Params;
use lfdpipe_ingest::IngestOptions;
use lfdpipe_ingest::{expand_inputs, ingest_all};
use lfdpipe_ingest::{ingest_trajectories, TrajectoryMap};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use std::path::{Path, PathBuf};

pub struct Ingest;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("topics", T::TextList, D::Described("every topic"), "only these topics, e.g. [\"/odom\"]"),
    ParamDecl::new("recover", T::Bool, D::Value("false"), "keep every complete message of a damaged recording and report what was skipped"),
    ParamDecl::new("undecodable", T::Text, D::Value("\"fail\""), "a topic that cannot be decoded: \"fail\" stops naming it, \"skip\" leaves it out (listed in the inventory with its count and why), \"raw\" keeps its messages' times, sequence and bytes"),
    ParamDecl::new("map", T::Other("string or table"), D::Unset, "a map file (relative to the pipeline, inside deps) or an inline map table: write trajectories instead (README \"Trajectories\")"),
    ParamDecl::new("raw", T::Bool, D::Value("false"), "with `map`: also write the per-topic tables and the inventory"),
];

/// Where the stage's map comes from.
#[derive(Debug)]
enum MapParam {
    None,
    /// A map file, relative to the pipeline; it must be inside the deps so that editing it
    /// reruns the stage.
    File(String),
    /// The map written inline: `[stages.x.params.map]`.
    Inline(toml::Table),
}

#[derive(Debug)]
pub(super) struct IngestConfig {
    opts: IngestOptions,
    raw: bool,
    map: MapParam,
}

impl IngestConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        Params::new(params, "ingest", PARAMS)?;
        let mut opts = IngestOptions::default();
        let mut raw = false;
        for (k, v) in params {
            match (k.as_str(), v) {
                ("raw", toml::Value::Boolean(b)) => raw = *b,
                ("raw", _) => return Err("param `raw` must be true or false".into()),
                ("topics", toml::Value::Array(a)) => {
                    opts.topics = a
                        .iter()
                        .map(|t| {
                            t.as_str()
                                .map(str::to_string)
                                .ok_or("param `topics` must be a list of topic names")
                        })
                        .collect::<Result<_, _>>()?;
                }
                ("recover", toml::Value::Boolean(b)) => opts.recover = *b,
                ("topics", _) => return Err("param `topics` must be a list of topic names, e.g. [\"/odom\"]".into()),
                ("recover", _) => return Err("param `recover` must be true or false".into()),
                ("undecodable", v) => {
                    opts.undecodable = v.as_str().and_then(|s| s.parse().ok()).ok_or_else(|| {
                        format!(
                            "param `undecodable` must be one of {}, e.g. undecodable = \"skip\"",
                            lfdpipe_ingest::Undecodable::NAMES.join(", ")
                        )
                    })?;
                }
                // `map` below; no other param gets past `Params::new`.
                _ => {}
            }
        }
        let map = match params.get("map") {
            None => MapParam::None,
            Some(toml::Value::String(s)) => MapParam::File(s.clone()),
            Some(toml::Value::Table(t)) => {
                TrajectoryMap::from_table(t, Path::new("params.map")).map_err(|e| e.message)?;
                MapParam::Inline(t.clone())
            }
            Some(_) => {
                return Err(
                    "param `map` must be the path of a map file or an inline table (README \"Trajectories\")".into(),
                )
            }
        };
        Ok(IngestConfig { opts, raw, map })
    }
}

/// Whether the dep `dep` (as declared) covers the file `file` (both relative to the pipeline).
fn covers(dep: &str, file: &str) -> bool {
    let (dep, file) = (dep.trim_end_matches('/'), file.trim_start_matches("./"));
    let dep = dep.trim_start_matches("./");
    file == dep || file.strip_prefix(dep).is_some_and(|rest| rest.starts_with('/'))
}

impl Stage for Ingest {
    fn kind(&self) -> &'static str {
        "ingest"
    }
    fn version(&self) -> u32 {
        2
    }
    fn summary(&self) -> &'static str {
        "recordings in deps (MCAP, ROS 1 bags, ROS 2 bag folders) → one Parquet table per topic + inventory.parquet; with param `map`, frames.parquet + episodes.parquet"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "the recordings: MCAP files, ROS 1 bags, ROS 2 bag folders, directories holding them or globs (and the map file, with `map` naming one)",
            outs: "one directory: a Parquet table per topic + inventory.parquet; with `map`, frames.parquet + episodes.parquet",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        let config = IngestConfig::from_params(&spec.params)?;
        if let MapParam::File(f) = &config.map {
            if !spec.deps.iter().any(|d| covers(&d.value, f)) {
                return Err(format!(
                    "the map file `{f}` must be in deps (itself or a directory holding it), so that editing it reruns the stage"
                )
                .into());
            }
        }
        if spec.outs.len() != 1 {
            return Err("needs exactly one out: the directory the tables are written to".into());
        }
        if spec.deps.is_empty() {
            return Err("needs deps: the recordings to ingest (files, bag folders, directories or globs)".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let IngestConfig { opts, raw, map } = IngestConfig::from_params(ctx.params)?;
        // The map file itself may be a dep; it is not a recording.
        let map_file: Option<PathBuf> = match &map {
            MapParam::File(f) => Some(ctx.dir.join(f)),
            _ => None,
        };
        let map = match map {
            MapParam::None => None,
            MapParam::File(f) => Some(TrajectoryMap::read(&ctx.dir.join(&f)).stage_err()?),
            MapParam::Inline(t) => {
                Some(TrajectoryMap::from_table(&t, &ctx.dir.join(format!("{}.params.map", ctx.name))).stage_err()?)
            }
        };
        let given: Vec<String> = ctx
            .deps
            .iter()
            .filter(|d| map_file.as_ref() != Some(*d))
            .map(|d| d.display().to_string())
            .collect();
        let inputs = expand_inputs(&given).stage_err()?;
        // Recordings are named in the inventory relative to the pipeline, so the table is the
        // same wherever the workspace lives.
        let inputs: Vec<_> = inputs
            .into_iter()
            .map(|mut i| {
                if let Ok(rel) = i.path.strip_prefix(ctx.dir) {
                    i.display = rel.display().to_string();
                }
                i
            })
            .collect();
        let total: u64 = inputs.iter().map(|i| lfdpipe_formats::size_of(&i.path)).sum();
        ctx.progress.set_total(total);
        let out = &ctx.outs[0];
        let jobs = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        if map.is_none() || raw {
            crate::memory::keep_freed_memory();
            ingest_all(&inputs, out, &opts, jobs, &|bytes, msgs| {
                ctx.progress
                    .message(&format!("{:.1} MB, {msgs} messages", bytes as f64 / 1e6));
            })
            .stage_err()?;
        }
        if let Some(map) = map {
            let s = ingest_trajectories(&inputs, &map, out, jobs, opts.recover, &|bytes| {
                ctx.progress.message(&format!("{:.1} MB aligned", bytes as f64 / 1e6));
            })
            .stage_err()?;
            ctx.progress.message(&format!(
                "{} episodes, {} frames, {} dropped",
                s.episodes, s.frames, s.dropped_frames
            ));
            // The summary goes to the stage log (`lfdpipe run -v` shows it).
            let text = serde_json::to_string_pretty(&s).unwrap_or_default();
            std::fs::write(ctx.log, text).in_file(ctx.log)?;
        }
        Ok(())
    }
}
