//! Recordings → trajectories: `lfdpipe ingest INPUT... --map MAP.toml --out DIR` writes
//! `DIR/frames.parquet` and `DIR/episodes.parquet` (README "Trajectories").
//!
//! Per recording (in parallel): decode only the mapped topics, keep only the mapped fields
//! ([`collect`]) and the TF links the lookups need ([`tf`]), split into episodes and align every
//! stream (a topic, a selection by value, a TF lookup: [`streams`]) onto each episode's frame
//! grid ([`frames`], over [`align`]). Then number episodes and frames in input order and write
//! both tables, each atomically. What was dropped, and every gap, is counted per topic, in the
//! frames' file metadata (`lfdpipe.alignment`) and in the returned summary.

mod align;
pub mod collect;
mod diagnose;
mod expr;
mod fieldpath;
mod frames;
pub mod map;
pub mod people;
mod rotation;
mod streams;
pub mod tf;
mod tree;

pub use tree::{tf_tree, TfTree, TreeLink};

use crate::run::Input;
use crate::IngestError;
use arrow::array::{Array, ArrayRef};
use arrow::datatypes::{DataType, Field};
use frames::{RecordingFrames, TopicStats};
use lfdpipe_formats as formats;
use lfdpipe_table::{self as table, Episode, Frames, Label};
use map::{LabelSource, TrajectoryMap};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// What a mapped ingest produced, for people (`print`) and machines (`--json`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct TrajectorySummary {
    pub frames_path: PathBuf,
    pub episodes_path: PathBuf,
    pub fps: f64,
    pub align: &'static str,
    pub clock: &'static str,
    pub max_staleness_s: f64,
    pub recordings: usize,
    pub episodes: usize,
    pub frames: usize,
    /// Frames on the grid that were dropped because some topic was too stale.
    pub dropped_frames: u64,
    pub labels: LabelCounts,
    /// Per mapped topic, summed over recordings.
    pub topics: Vec<TopicStats>,
    /// Episodes that gave no frames, and messages skipped under --recover, in words.
    pub warnings: Vec<String>,
    pub seconds: Timings,
}

/// Where the time went, in seconds (read and align are summed over recordings, which run in
/// parallel; total is wall time).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Timings {
    /// Reading and decoding the mapped topics.
    pub read: f64,
    /// Aligning them onto the frame grids.
    pub align: f64,
    /// Writing frames.parquet and episodes.parquet.
    pub write: f64,
    pub total: f64,
    /// Of read and align, the time spent on TF lookups: taking the transforms out of the
    /// decoded TF messages, aligning the links and composing them.
    pub tf: f64,
}

#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct LabelCounts {
    pub success: usize,
    pub failure: usize,
    pub unknown: usize,
}

/// Labels from a sidecar CSV (`recording,label` or `recording,episode,label`).
#[derive(Debug, Default)]
struct LabelFile {
    /// (recording as written, episode within it or None for all, label)
    rows: Vec<(String, Option<usize>, Label)>,
}

impl LabelFile {
    fn read(path: &Path) -> Result<LabelFile, IngestError> {
        let text = std::fs::read_to_string(path).map_err(|e| IngestError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        let bad = |line: usize, what: String| IngestError::Input(format!("{}:{line}: {what}", path.display()));
        let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
        let Some((_, header)) = lines.next() else {
            return Ok(LabelFile::default());
        };
        let cols: Vec<String> = header.split(',').map(|c| c.trim().to_ascii_lowercase()).collect();
        let find = |n: &str| cols.iter().position(|c| c == n);
        let (Some(rc), Some(lc)) = (find("recording"), find("label")) else {
            return Err(bad(
                1,
                "the header must name the columns `recording` and `label` (and optionally `episode`)".into(),
            ));
        };
        let ec = find("episode");
        let mut rows = Vec::new();
        for (i, line) in lines {
            let cells: Vec<&str> = line.split(',').map(|c| c.trim().trim_matches('"')).collect();
            let cell = |k: usize| cells.get(k).copied().unwrap_or("");
            let label = Label::parse(&cell(lc).to_ascii_lowercase()).ok_or_else(|| {
                bad(
                    i + 1,
                    format!("label `{}` is not success, failure or unknown", cell(lc)),
                )
            })?;
            let episode = match ec.map(cell) {
                None | Some("") => None,
                Some(e) => Some(
                    e.parse()
                        .map_err(|_| bad(i + 1, format!("episode `{e}` is not a number")))?,
                ),
            };
            rows.push((cell(rc).to_string(), episode, label));
        }
        Ok(LabelFile { rows })
    }

    /// The label of episode `k` of a recording, matched by the path as given or its file name.
    fn label(&self, input: &Input, k: usize) -> Option<Label> {
        let name = input.path.file_name().map(|n| n.to_string_lossy().into_owned());
        self.rows
            .iter()
            .rev()
            .find(|(r, e, _)| (r == &input.display || Some(r) == name.as_ref()) && e.is_none_or(|e| e == k))
            .map(|(_, _, l)| *l)
    }
}

struct RecordingResult {
    frames: RecordingFrames,
    digest: String,
    warnings: Vec<String>,
    read_s: f64,
    align_s: f64,
    tf_s: f64,
}

fn one_recording(
    input: &Input,
    map: &TrajectoryMap,
    labels: &LabelFile,
    recover: bool,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<RecordingResult, IngestError> {
    let format = formats::detect(&input.path)?;
    let paths = collect::requested_paths(map);
    let started = std::time::Instant::now();
    let lookups = map.lookups();
    let tf = (!lookups.is_empty()).then(|| tf::TfBuffer::new(&lookups));
    let (digest, collected) = rayon::join(
        || formats::digest(&input.path, format),
        || {
            collect::collect(
                &input.path,
                format,
                &paths,
                map.clock,
                recover,
                progress,
                tf,
                &map.tf_topics,
            )
        },
    );
    let (digest, collected) = (digest?, collected?);
    let read_s = started.elapsed().as_secs_f64();
    let started = std::time::Instant::now();
    let frames = frames::build(map, &collected.topics, collected.tf.as_ref(), &input.display, &|k| {
        labels.label(input, k)
    })
    .map_err(IngestError::Input)?;
    let align_s = started.elapsed().as_secs_f64();
    let mut warnings = collected.report.skipped;
    if map.clock == map::Clock::Header {
        let mut no_header: Vec<&str> = map
            .frame_topics()
            .into_iter()
            .filter(|t| {
                collected
                    .topics
                    .get(*t)
                    .is_some_and(|s| !s.header_times && !s.times.is_empty())
            })
            .collect();
        no_header.sort();
        if !no_header.is_empty() {
            warnings.push(format!(
                "clock = \"header\": {} carry no header; their samples are placed at their log time",
                no_header.join(", ")
            ));
        }
    }
    if let Some(tf) = collected.tf.as_ref().filter(|t| t.invalid > 0) {
        warnings.push(format!(
            "{}: {} transform(s) on the TF topics have a zero or non-finite quaternion; they are no samples",
            input.display, tf.invalid
        ));
    }
    warnings.extend(collected.skipped);
    warnings.extend(frames.warnings.iter().cloned());
    let tf_s = frames.tf_s + collected.tf.as_ref().map_or(0.0, |t| t.seconds);
    Ok(RecordingResult {
        frames,
        digest,
        warnings,
        read_s,
        align_s,
        tf_s,
    })
}

/// The Arrow type a known optional frames column must have, if any.
fn declared_type(name: &str) -> Option<DataType> {
    let spec = table::tables::frames();
    let c = spec.columns.iter().find(|c| c.name == name)?;
    match &c.ty {
        table::ColumnType::Exact(t) => Some(t.clone()),
        table::ColumnType::F32Vector => None,
    }
}

/// Concatenate one column's per-episode parts; known columns take their declared type.
fn assemble_column(name: &str, parts: Vec<ArrayRef>) -> Result<(Field, ArrayRef), String> {
    let first = parts.first().map(|a| a.data_type().clone()).unwrap_or(DataType::Null);
    let target = declared_type(name).unwrap_or(first);
    let cast: Vec<ArrayRef> = parts
        .iter()
        .map(|p| {
            if p.data_type() == &target {
                Ok(p.clone())
            } else {
                arrow::compute::cast(p, &target).map_err(|e| {
                    format!(
                        "column `{name}`: the field is {}, which does not convert to {} ({e})",
                        table::type_name(p.data_type()),
                        table::type_name(&target)
                    )
                })
            }
        })
        .collect::<Result<_, _>>()?;
    let refs: Vec<&dyn Array> = cast.iter().map(|a| a.as_ref()).collect();
    let all = if refs.is_empty() {
        arrow::array::new_empty_array(&target)
    } else {
        arrow::compute::concat(&refs).map_err(|e| format!("column `{name}`: {e}"))?
    };
    Ok((Field::new(name, target, true), all))
}

/// Ingest `inputs` through `map` into `out/frames.parquet` and `out/episodes.parquet`.
// Long by design: the orchestration of one trajectory ingest (inputs, parallel recordings, frames, episodes, summary), read top to bottom.
#[allow(clippy::too_many_lines)]
pub fn ingest_trajectories(
    inputs: &[Input],
    map: &TrajectoryMap,
    out: &Path,
    jobs: usize,
    recover: bool,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<TrajectorySummary, IngestError> {
    if inputs.is_empty() {
        return Err(IngestError::Input("no recordings to ingest".into()));
    }
    let started = std::time::Instant::now();
    let labels = match &map.label {
        LabelSource::File(f) => LabelFile::read(f)?,
        _ => LabelFile::default(),
    };
    let sizes: Vec<u64> = inputs.iter().map(|i| formats::size_of(&i.path)).collect();
    let done: Vec<std::sync::atomic::AtomicU64> = inputs.iter().map(|_| Default::default()).collect();
    let report = |k: usize, bytes: u64| {
        use std::sync::atomic::Ordering::Relaxed;
        done[k].store(bytes.min(sizes[k]), Relaxed);
        progress(done.iter().map(|d| d.load(Relaxed)).sum());
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs.max(1)).build()?;
    let results: Vec<Result<RecordingResult, IngestError>> = pool.install(|| {
        inputs
            .par_iter()
            .enumerate()
            .map(|(k, input)| {
                let r = one_recording(input, map, &labels, recover, &|b| report(k, b));
                report(k, sizes[k]);
                r
            })
            .collect()
    });
    let results = results.into_iter().collect::<Result<Vec<_>, _>>()?;

    let mut frames = Frames {
        fps: map.fps,
        state_names: map.state_names.clone(),
        action_names: map.action_names.clone(),
        ..Default::default()
    };
    let mut episodes: Vec<Episode> = Vec::new();
    let column_names = map.column_names();
    let mut column_parts: Vec<Vec<ArrayRef>> = vec![Vec::new(); column_names.len()];
    let mut topics: Vec<TopicStats> = Vec::new();
    let mut warnings = Vec::new();
    let mut dropped = 0;
    let mut counts = LabelCounts::default();
    let mut seconds = Timings::default();
    for (input, r) in inputs.iter().zip(results) {
        seconds.read += r.read_s;
        seconds.align += r.align_s;
        seconds.tf += r.tf_s;
        frames.sources.push((input.display.clone(), r.digest.clone()));
        warnings.extend(r.warnings);
        dropped += r.frames.dropped_frames;
        for t in r.frames.topics {
            match topics.iter_mut().find(|s| s.topic == t.topic) {
                Some(s) => s.add(&t),
                None => topics.push(t),
            }
        }
        for e in r.frames.episodes {
            let index = episodes.len() as i64;
            let from = frames.len() as i64;
            for (f, &t) in e.t_ns.iter().enumerate() {
                frames.episode_index.push(index);
                frames.frame_index.push(e.frame_index[f]);
                frames.t_ns.push(t);
            }
            frames.state.extend_from_slice(&e.state);
            frames.action.extend_from_slice(&e.action);
            for (parts, c) in column_parts.iter_mut().zip(e.columns) {
                parts.push(c);
            }
            match e.label {
                Label::Success => counts.success += 1,
                Label::Failure => counts.failure += 1,
                Label::Unknown => counts.unknown += 1,
            }
            episodes.push(Episode {
                episode_index: index,
                source: input.display.clone(),
                source_blake3: r.digest.clone(),
                label: e.label,
                sketch: e.sketch,
                length: e.t_ns.len() as i64,
                dataset_from_index: from,
                dataset_to_index: frames.len() as i64,
                t_start_ns: e.t_ns.first().copied().unwrap_or(0),
                t_end_ns: e.t_ns.last().copied().unwrap_or(0),
            });
        }
    }
    // One line per distinct warning (the header-less topics are the same in every recording).
    let mut seen = std::collections::HashSet::new();
    warnings.retain(|w| seen.insert(w.clone()));
    for (name, parts) in column_names.iter().zip(column_parts) {
        frames
            .columns
            .push(assemble_column(name, parts).map_err(IngestError::Batch)?);
    }
    let mut summary = TrajectorySummary {
        frames_path: out.join("frames.parquet"),
        episodes_path: out.join("episodes.parquet"),
        fps: map.fps,
        align: match map.align {
            map::Align::AsOf => "asof",
            map::Align::Linear => "linear",
        },
        clock: match map.clock {
            map::Clock::LogTime => "log_time",
            map::Clock::Header => "header",
        },
        max_staleness_s: map.max_staleness_ns as f64 / 1e9,
        recordings: inputs.len(),
        episodes: episodes.len(),
        frames: frames.len(),
        dropped_frames: dropped,
        labels: counts,
        topics,
        warnings,
        seconds,
    };
    if frames.is_empty() {
        let mut msg = format!("no frames: none of the {} recording(s) gave a frame", inputs.len());
        // The first episode's diagnosis says why (and the clock warning, if any, how).
        let why = summary
            .warnings
            .iter()
            .find(|w| w.contains("no frames"))
            .or(summary.warnings.first());
        if let Some(w) = why {
            msg.push_str(&format!(":\n{w}"));
        }
        if let Some(w) = summary.warnings.iter().find(|w| w.starts_with("clock = ")) {
            msg.push_str(&format!("\n{w}"));
        }
        return Err(IngestError::Input(msg));
    }
    let alignment = serde_json::json!({
        "map": map.file.display().to_string(),
        "fps": summary.fps,
        "align": summary.align,
        "clock": summary.clock,
        "max_staleness_s": summary.max_staleness_s,
        "frames": summary.frames,
        "dropped_frames": summary.dropped_frames,
        "topics": summary.topics,
    });
    frames
        .extra_metadata
        .push(("lfdpipe.alignment".into(), alignment.to_string()));
    std::fs::create_dir_all(out).map_err(|e| IngestError::Io {
        path: out.to_path_buf(),
        source: e,
    })?;
    let writing = std::time::Instant::now();
    frames.write(&summary.frames_path)?;
    table::write_episodes(&summary.episodes_path, &episodes)?;
    summary.seconds.write = writing.elapsed().as_secs_f64();
    summary.seconds.total = started.elapsed().as_secs_f64();
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::{BooleanArray, Float64Array, Int32Array, ListArray, StructArray};
    use arrow::buffer::OffsetBuffer;
    use std::sync::Arc;

    /// People tracks as a recording might type them (float64 fields), per frame 2 then 1 people.
    fn people_f64() -> ArrayRef {
        let f = |name: &str, v: Vec<f64>| -> (Arc<Field>, ArrayRef) {
            (
                Arc::new(Field::new(name, DataType::Float64, false)),
                Arc::new(Float64Array::from(v)),
            )
        };
        let person = StructArray::from(vec![
            f("rho", vec![1.0, 2.0, 3.0]),
            f("phi", vec![0.1, 0.2, 0.3]),
            f("rho_dot", vec![0.0, 0.5, 0.0]),
            f("phi_dot", vec![0.0, 0.0, -0.5]),
            (
                Arc::new(Field::new("primary", DataType::Boolean, false)),
                Arc::new(BooleanArray::from(vec![true, false, true])) as ArrayRef,
            ),
        ]);
        let item = Arc::new(Field::new("item", person.data_type().clone(), false));
        Arc::new(ListArray::new(
            item,
            OffsetBuffer::from_lengths([2, 1]),
            Arc::new(person),
            None,
        ))
    }

    #[test]
    fn known_columns_take_their_declared_type() {
        let (field, people) = assemble_column("observation.people", vec![people_f64()]).unwrap();
        let want = declared_type("observation.people").unwrap();
        assert!(
            lfdpipe_table::same_shape(&want, field.data_type()),
            "{:?}",
            field.data_type()
        );
        assert_eq!(people.len(), 2);
        let (field, sub) = assemble_column("subtask_index", vec![Arc::new(Int32Array::from(vec![0, 1]))]).unwrap();
        assert_eq!(field.data_type(), &DataType::Int64);
        assert_eq!(sub.len(), 2);
        // Other observation columns keep the type they were recorded with.
        let (field, _) = assemble_column("observation.tracks", vec![people_f64()]).unwrap();
        assert_eq!(field.data_type(), people_f64().data_type());
        // A type that cannot become the declared one is an error naming the column.
        let e = assemble_column("observation.people", vec![Arc::new(Int32Array::from(vec![1]))]).unwrap_err();
        assert!(e.contains("observation.people") && e.contains("int32"), "{e}");
    }
}
