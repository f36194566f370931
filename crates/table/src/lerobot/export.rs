//! A trajectory dataset (frames + episodes) written as a LeRobot v3.0 dataset directory.
//!
//! LeRobot's loader needs each episode's frames contiguous, at timestamps exactly k/fps; our
//! frames keep a dropped frame as a hole in `frame_index`. With [`OnGap::Split`] each
//! contiguous run becomes an episode of its own (its source episode and frame kept in the
//! `source_episode_index` and `source_frame_index` features); [`OnGap::Refuse`] names the
//! first hole instead. Each episode's task is its sketch's sub-task names joined with ", ", or
//! its label when it has no sketch. The frames' `subtask_index` (the position in the episode's
//! sketch) becomes lerobot's `subtask_index` (an index into meta/subtasks.parquet, the sorted
//! sub-task names), and `sketch_position` keeps the position itself, so that reading the
//! dataset back gives the same sketch positions even where a sketch repeats a sub-task.
//!
//! The directory is written under a temporary name beside `out` and renamed into place whole.

use super::stats::{dataset_stats, episode_stats, FeatureStats, Values, QUANTILES};
use super::{chunk_file, next_file, Feature, CHUNKS_SIZE, CODEBASE_VERSION, DATA_FILES_SIZE_IN_MB, DATA_PATH};
use super::{EPISODES_DIR, INFO_PATH, STATS_PATH, SUBTASKS_PATH, TASKS_PATH, VIDEO_FILES_SIZE_IN_MB};
use crate::tables::element_names;
use crate::{Dataset, Episode, TableError};
use arrow::array::{
    Array, ArrayRef, AsArray, FixedSizeListArray, Float32Array, Float64Array, Int64Array, LargeStringArray,
    ListBuilder, RecordBatch, StringArray, StringBuilder,
};
use arrow::datatypes::{DataType, Field, Float32Type, Float64Type, Int64Type, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde_json::{json, Map, Value};
use std::collections::{BTreeSet, HashMap};
use std::fs::{self, File};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What to do with a hole in an episode's frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnGap {
    Split,
    Refuse,
}

#[derive(Debug, Clone)]
pub struct ExportOptions {
    pub robot_type: Option<String>,
    pub on_gap: OnGap,
    /// A data file rolls over before it would reach this size (lerobot's default 100 MB).
    pub data_files_size_in_mb: f64,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions {
            robot_type: None,
            on_gap: OnGap::Split,
            data_files_size_in_mb: DATA_FILES_SIZE_IN_MB as f64,
        }
    }
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportReport {
    pub episodes: usize,
    pub frames: usize,
    pub tasks: Vec<String>,
    /// Source episodes cut at holes, with the number of episodes each became.
    pub split: Vec<(i64, usize)>,
    /// Frame columns left out, with why.
    pub skipped: Vec<(String, String)>,
    pub data_files: usize,
    pub features: Vec<String>,
}

/// One exported episode: a contiguous run of source frames.
struct Run {
    source: usize,
    rows: std::ops::Range<usize>,
}

/// A frames column as a LeRobot feature: its values frame-major, in the dtype written.
enum Column {
    F32(Vec<f32>),
    F64(Vec<f64>),
    I64(Vec<i64>),
    Text(Vec<String>),
}

impl Column {
    fn values(&self) -> Option<Values<'_>> {
        match self {
            Column::F32(v) => Some(Values::F32(v)),
            Column::F64(v) => Some(Values::F64(v)),
            Column::I64(v) => Some(Values::I64(v)),
            Column::Text(_) => None,
        }
    }
}

fn invalid(path: &Path, message: impl Into<String>) -> TableError {
    TableError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Replaces the frames' sub-task positions (`subtask_index`) with a segmentation's: TACO's
/// decoded `sketch_position` per (episode_index, frame_index) of a segments.parquet. Every
/// frame must have one.
pub fn use_segments(ds: &mut Dataset, segments: &Path) -> Result<(), TableError> {
    let t = crate::parquet_io::read_parquet(segments)?.concat()?;
    let ints = |name: &str| -> Result<Vec<i64>, TableError> {
        let c = t
            .column_by_name(name)
            .ok_or_else(|| invalid(segments, format!("no `{name}` column; a segments table (a taco stage's segments.parquet) has episode_index, frame_index and sketch_position")))?;
        let c = arrow::compute::cast(c, &DataType::Int64).map_err(|source| TableError::Arrow {
            path: segments.to_path_buf(),
            source,
        })?;
        Ok(c.as_primitive::<Int64Type>().values().to_vec())
    };
    let (e, f, p) = (ints("episode_index")?, ints("frame_index")?, ints("sketch_position")?);
    let at: HashMap<(i64, i64), i64> = e.into_iter().zip(f).zip(p).collect();
    let frames = &mut ds.frames;
    let positions = (0..frames.len())
        .map(|r| {
            let key = (frames.episode_index[r], frames.frame_index[r]);
            at.get(&key).copied().ok_or_else(|| {
                invalid(
                    segments,
                    format!(
                        "has no segment for episode {} frame {}: segment the same dataset (the taco stage's deps)",
                        key.0, key.1
                    ),
                )
            })
        })
        .collect::<Result<Vec<i64>, _>>()?;
    frames.columns.retain(|(f, _)| f.name() != "subtask_index");
    frames.columns.push((
        Field::new("subtask_index", DataType::Int64, false),
        Arc::new(Int64Array::from(positions)),
    ));
    Ok(())
}

/// The contiguous runs of each episode's frames (in the episodes table's order).
/// The runs, and the source episodes cut at holes with how many runs each became.
type Runs = (Vec<Run>, Vec<(i64, usize)>);

fn runs(ds: &Dataset, on_gap: OnGap) -> Result<Runs, TableError> {
    let mut out = Vec::new();
    let mut split = Vec::new();
    for (e, ep) in ds.episodes.iter().enumerate() {
        let rows = ds.frames_of(ep)?;
        let fi = &ds.frames.frame_index;
        let mut start = rows.start;
        let mut pieces = 0;
        for r in rows.start + 1..=rows.end {
            if r == rows.end || fi[r] != fi[r - 1] + 1 {
                if r < rows.end && on_gap == OnGap::Refuse {
                    return Err(invalid(
                        &ds.frames_path,
                        format!(
                            "episode {} has a hole after frame {} (the next frame is {}): LeRobot needs contiguous frames; export with --on-gap split to make each run an episode of its own",
                            ep.episode_index,
                            fi[r - 1],
                            fi[r]
                        ),
                    ));
                }
                out.push(Run {
                    source: e,
                    rows: start..r,
                });
                pieces += 1;
                start = r;
            }
        }
        if pieces > 1 {
            split.push((ep.episode_index, pieces));
        }
    }
    Ok((out, split))
}

/// The episode's task: its sketch joined with ", ", or its label.
pub(crate) fn task_of(ep: &Episode) -> String {
    if ep.sketch.is_empty() {
        ep.label.as_str().to_string()
    } else {
        ep.sketch.join(", ")
    }
}

/// A frames column as a feature, or why it cannot be one.
fn feature_column(field: &Field, array: &ArrayRef, rows: &[usize]) -> Result<(Feature, Column), String> {
    if array.null_count() > 0 {
        return Err("it has missing values (LeRobot features have a value in every frame)".into());
    }
    let (width, values, item) = match field.data_type() {
        DataType::FixedSizeList(item, w) => {
            let list = array.as_fixed_size_list();
            let values = list
                .values()
                .slice(list.offset() * *w as usize, list.len() * *w as usize);
            (*w as usize, values, item.data_type().clone())
        }
        t if t.is_numeric() => (1, array.clone(), t.clone()),
        t => {
            return Err(format!(
                "it is {t} (LeRobot features are fixed-shape numeric arrays, images or videos)"
            ))
        }
    };
    let pick = |w: usize| -> Vec<usize> { rows.iter().flat_map(|&r| r * w..(r + 1) * w).collect() };
    let idx = pick(width);
    let column = match item {
        DataType::Float32 => {
            let v = values.as_primitive::<Float32Type>().values();
            Column::F32(idx.iter().map(|&i| v[i]).collect())
        }
        DataType::Float64 => {
            let v = values.as_primitive::<Float64Type>().values();
            Column::F64(idx.iter().map(|&i| v[i]).collect())
        }
        t if t.is_integer() => {
            let cast = arrow::compute::cast(&values, &DataType::Int64).map_err(|e| e.to_string())?;
            let v = cast.as_primitive::<Int64Type>().values();
            Column::I64(idx.iter().map(|&i| v[i]).collect())
        }
        t => return Err(format!("its elements are {t}")),
    };
    let dtype = match column {
        Column::F32(_) => "float32",
        Column::F64(_) => "float64",
        _ => "int64",
    };
    let names = element_names(field).filter(|n| n.len() == width);
    Ok((
        Feature {
            name: field.name().clone(),
            dtype,
            shape: width,
            names,
        },
        column,
    ))
}

/// The Arrow field and array of a feature's rows `range` (frame-major values of `width`).
fn arrow_column(f: &Feature, c: &Column, range: std::ops::Range<usize>) -> Result<(Field, ArrayRef), String> {
    let w = f.shape;
    let part = range.start * w..range.end * w;
    let (dt, flat): (DataType, ArrayRef) = match c {
        Column::F32(v) => (DataType::Float32, Arc::new(Float32Array::from(v[part].to_vec()))),
        Column::F64(v) => (DataType::Float64, Arc::new(Float64Array::from(v[part].to_vec()))),
        Column::I64(v) => (DataType::Int64, Arc::new(Int64Array::from(v[part].to_vec()))),
        Column::Text(v) => (DataType::Utf8, Arc::new(StringArray::from(v[part].to_vec()))),
    };
    if w == 1 {
        return Ok((Field::new(&f.name, dt, true), flat));
    }
    // pyarrow's (and so lerobot's) name for a list's child.
    let item = Arc::new(Field::new("element", dt, true));
    let list = FixedSizeListArray::try_new(item.clone(), w as i32, flat, None).map_err(|e| e.to_string())?;
    Ok((
        Field::new(&f.name, DataType::FixedSizeList(item, w as i32), true),
        Arc::new(list),
    ))
}

/// A pandas-readable table whose index is `names` (lerobot reads tasks and sub-tasks with
/// `pd.read_parquet` and looks a name up as the row's index).
fn write_indexed_names(path: &Path, names: &[String], index_column: &str) -> Result<(), TableError> {
    let pandas = json!({
        "index_columns": ["__index_level_0__"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "str", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": index_column, "field_name": index_column, "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
            {"name": null, "field_name": "__index_level_0__", "pandas_type": "object", "numpy_type": "str", "metadata": null}
        ],
        "attributes": {},
        "creator": {"library": "lfdpipe", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.0"
    });
    let schema = Arc::new(
        Schema::new(vec![
            Field::new(index_column, DataType::Int64, true),
            Field::new("__index_level_0__", DataType::LargeUtf8, true),
        ])
        .with_metadata(HashMap::from([("pandas".to_string(), pandas.to_string())])),
    );
    let batch = RecordBatch::try_new(
        schema.clone(),
        vec![
            Arc::new(Int64Array::from((0..names.len() as i64).collect::<Vec<_>>())),
            Arc::new(LargeStringArray::from(names.to_vec())),
        ],
    )
    .map_err(|e| invalid(path, e.to_string()))?;
    write_one(path, &[batch])
}

/// Snappy, as lerobot's files are (pyarrow's default), rather than the zstd of our own tables;
/// the files need no temporary names of their own: the whole directory is renamed into place.
fn snappy() -> WriterProperties {
    WriterProperties::builder().set_compression(Compression::SNAPPY).build()
}

fn write_one(path: &Path, batches: &[RecordBatch]) -> Result<(), TableError> {
    let io = |source| TableError::Io {
        path: path.to_path_buf(),
        source,
    };
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).map_err(io)?;
    }
    let file = File::create(path).map_err(io)?;
    let pq = |source| TableError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let mut w = ArrowWriter::try_new(file, batches[0].schema(), Some(snappy())).map_err(pq)?;
    for b in batches {
        w.write(b).map_err(pq)?;
    }
    w.close().map_err(pq)?;
    Ok(())
}

/// stats.json's entry (or an episode's `stats/…` columns) of a feature.
fn stats_json(s: &FeatureStats) -> Value {
    let num = |x: f64| {
        if s.integer {
            json!(x as i64)
        } else {
            json!(x)
        }
    };
    let mut m = Map::new();
    m.insert("min".into(), s.elements.iter().map(|e| num(e.min)).collect());
    m.insert("max".into(), s.elements.iter().map(|e| num(e.max)).collect());
    m.insert("mean".into(), s.elements.iter().map(|e| json!(e.mean)).collect());
    m.insert("std".into(), s.elements.iter().map(|e| json!(e.std)).collect());
    m.insert("count".into(), json!([s.count]));
    for (k, (_, key)) in QUANTILES.iter().enumerate() {
        m.insert(
            (*key).into(),
            s.elements.iter().map(|e| json!(e.quantiles[k])).collect(),
        );
    }
    Value::Object(m)
}

/// Writes `ds` as a LeRobot dataset at `out` (which must not exist, or be empty).
pub fn export(ds: &Dataset, out: &Path, opts: &ExportOptions) -> Result<ExportReport, TableError> {
    let f = &ds.frames;
    let fps = f.fps;
    if !(fps >= 1.0 && fps.fract() == 0.0) {
        return Err(invalid(
            &ds.frames_path,
            format!("fps is {fps}: LeRobot datasets have a whole number of frames per second; ingest with a whole `fps` in the map"),
        ));
    }
    if out.exists() && fs::read_dir(out).map(|mut d| d.next().is_some()).unwrap_or(true) {
        return Err(invalid(
            out,
            "already exists and is not empty; remove it or export to another --out",
        ));
    }
    let (runs, split) = runs(ds, opts.on_gap)?;
    if runs.is_empty() {
        return Err(invalid(&ds.episodes_path, "no episodes to export"));
    }
    let rows: Vec<usize> = runs.iter().flat_map(|r| r.rows.clone()).collect();
    // Tasks in order of first appearance, sub-tasks sorted by name.
    let mut tasks: Vec<String> = Vec::new();
    let mut run_task = Vec::with_capacity(runs.len());
    for r in &runs {
        let t = task_of(&ds.episodes[r.source]);
        let k = tasks.iter().position(|x| *x == t).unwrap_or_else(|| {
            tasks.push(t);
            tasks.len() - 1
        });
        run_task.push(k as i64);
    }
    let vocabulary: Vec<String> = ds
        .episodes
        .iter()
        .flat_map(|e| e.sketch.iter().cloned())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();

    let (features, skipped, ts64) = features_of(ds, &runs, &rows, &run_task, &vocabulary)?;
    let tmp = out.with_file_name(format!(
        ".{}.tmp-{}",
        out.file_name().and_then(|n| n.to_str()).unwrap_or("lerobot"),
        std::process::id()
    ));
    let _ = fs::remove_dir_all(&tmp);
    let result = write_dir(&tmp, ds, &runs, &features, &tasks, &vocabulary, &ts64, opts);
    let data_files = match result {
        Ok(n) => n,
        Err(e) => {
            let _ = fs::remove_dir_all(&tmp);
            return Err(e);
        }
    };
    if out.exists() {
        fs::remove_dir(out).map_err(|source| TableError::Io {
            path: out.to_path_buf(),
            source,
        })?;
    }
    fs::rename(&tmp, out).map_err(|source| TableError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    Ok(ExportReport {
        episodes: runs.len(),
        frames: rows.len(),
        tasks,
        split,
        skipped,
        data_files,
        features: features.iter().map(|(f, _)| f.name.clone()).collect(),
    })
}

/// The features, their values, the columns left out and the timestamps in float64.
type Built = (Vec<(Feature, Column)>, Vec<(String, String)>, Vec<f64>);

/// Every feature's values over the exported `rows`, in lerobot's order: the data, then its
/// bookkeeping columns.
fn features_of(
    ds: &Dataset,
    runs: &[Run],
    rows: &[usize],
    run_task: &[i64],
    vocabulary: &[String],
) -> Result<Built, TableError> {
    let f = &ds.frames;
    let fps = f.fps;
    let mut features: Vec<(Feature, Column)> = Vec::new();
    let mut skipped = Vec::new();
    let vector = |name: &str, names: &[String], values: &[f32]| -> (Feature, Column) {
        let w = names.len();
        (
            Feature {
                name: name.into(),
                dtype: "float32",
                shape: w,
                names: Some(names.to_vec()),
            },
            Column::F32(
                rows.iter()
                    .flat_map(|&r| values[r * w..(r + 1) * w].iter().copied())
                    .collect(),
            ),
        )
    };
    features.push(vector("observation.state", &f.state_names, &f.state));
    features.push(vector("action", &f.action_names, &f.action));
    let mut position: Option<Vec<i64>> = None;
    for (field, array) in &f.columns {
        if field.name() == "subtask_index" {
            match feature_column(field, array, rows) {
                Ok((_, Column::I64(p))) => position = Some(p),
                Ok(_) => skipped.push((field.name().clone(), "it is not an integer column".into())),
                Err(why) => skipped.push((field.name().clone(), why)),
            }
            continue;
        }
        match feature_column(field, array, rows) {
            Ok(fc) => features.push(fc),
            Err(why) => skipped.push((field.name().clone(), why)),
        }
    }
    let scalar = |name: &str, dtype: &'static str| Feature {
        name: name.into(),
        dtype,
        shape: 1,
        names: None,
    };
    if let Some(p) = position {
        features.extend(subtask_features(ds, runs, rows, p, vocabulary)?);
    }
    let labels = runs
        .iter()
        .flat_map(|r| std::iter::repeat_n(ds.episodes[r.source].label.as_str().to_string(), r.rows.len()))
        .collect();
    features.push((scalar("label", "string"), Column::Text(labels)));
    let source_episode = runs
        .iter()
        .flat_map(|r| std::iter::repeat_n(ds.episodes[r.source].episode_index, r.rows.len()))
        .collect();
    features.push((scalar("source_episode_index", "int64"), Column::I64(source_episode)));
    features.push((
        scalar("source_frame_index", "int64"),
        Column::I64(rows.iter().map(|&r| f.frame_index[r]).collect()),
    ));
    // lerobot's own columns: the timestamp as its writer computes it (k / fps, a float64 in
    // its buffers, stored as float32), frame, episode, global index and task.
    let local: Vec<i64> = runs.iter().flat_map(|r| 0..r.rows.len() as i64).collect();
    let ts64: Vec<f64> = local.iter().map(|&k| k as f64 / fps).collect();
    features.push((
        scalar("timestamp", "float32"),
        Column::F32(ts64.iter().map(|&t| t as f32).collect()),
    ));
    features.push((scalar("frame_index", "int64"), Column::I64(local.clone())));
    features.push((
        scalar("episode_index", "int64"),
        Column::I64(
            runs.iter()
                .enumerate()
                .flat_map(|(e, r)| std::iter::repeat_n(e as i64, r.rows.len()))
                .collect(),
        ),
    ));
    features.push((scalar("index", "int64"), Column::I64((0..rows.len() as i64).collect())));
    features.push((
        scalar("task_index", "int64"),
        Column::I64(
            runs.iter()
                .zip(run_task)
                .flat_map(|(r, &t)| std::iter::repeat_n(t, r.rows.len()))
                .collect(),
        ),
    ));

    for (f, c) in &features {
        check_finite(ds, rows, f, c)?;
    }
    Ok((features, skipped, ts64))
}

/// A NaN or infinite value has no place in LeRobot's statistics (numpy's histogram refuses
/// it) nor in a policy's normalisation: refused, naming the feature and the frame.
fn check_finite(ds: &Dataset, rows: &[usize], f: &Feature, c: &Column) -> Result<(), TableError> {
    let bad = match c {
        Column::F32(v) => v.iter().position(|x| !x.is_finite()),
        Column::F64(v) => v.iter().position(|x| !x.is_finite()),
        Column::I64(_) | Column::Text(_) => None,
    };
    match bad {
        None => Ok(()),
        Some(i) => {
            let r = rows[i / f.shape.max(1)];
            Err(invalid(
                &ds.frames_path,
                format!(
                    "`{}` is not finite at episode {} frame {}: LeRobot features need numbers; drop the frame or fill the value before exporting",
                    f.name, ds.frames.episode_index[r], ds.frames.frame_index[r]
                ),
            ))
        }
    }
}

/// lerobot's `subtask_index` (each frame's sub-task in the sorted names) and our
/// `sketch_position` (its position in the episode's sketch) from the frames' positions `p`.
fn subtask_features(
    ds: &Dataset,
    runs: &[Run],
    rows: &[usize],
    p: Vec<i64>,
    vocabulary: &[String],
) -> Result<[(Feature, Column); 2], TableError> {
    let scalar = |name: &str| Feature {
        name: name.into(),
        dtype: "int64",
        shape: 1,
        names: None,
    };
    // The sketch position → the sub-task's index in the sorted names.
    let mut global = Vec::with_capacity(p.len());
    let mut k = 0;
    for r in runs {
        let sketch = &ds.episodes[r.source].sketch;
        for _ in r.rows.clone() {
            let name = usize::try_from(p[k]).ok().and_then(|i| sketch.get(i)).ok_or_else(|| {
                invalid(
                    &ds.frames_path,
                    format!(
                        "frame {}: subtask_index {} is not a position in episode {}'s sketch of {}",
                        rows[k],
                        p[k],
                        ds.episodes[r.source].episode_index,
                        sketch.len()
                    ),
                )
            })?;
            global.push(vocabulary.binary_search(name).expect("in the vocabulary") as i64);
            k += 1;
        }
    }
    Ok([
        (scalar("subtask_index"), Column::I64(global)),
        (scalar("sketch_position"), Column::I64(p)),
    ])
}

/// Everything under `dir`; returns the number of data files.
#[allow(clippy::too_many_arguments)]
fn write_dir(
    dir: &Path,
    ds: &Dataset,
    runs: &[Run],
    features: &[(Feature, Column)],
    tasks: &[String],
    vocabulary: &[String],
    ts64: &[f64],
    opts: &ExportOptions,
) -> Result<usize, TableError> {
    let hf = json!({"info": {"features": features.iter().map(|(f, _)| (f.name.clone(), f.hf_json())).collect::<Map<_, _>>()}});
    let (placed, run_stats, data_files, start) = write_data(dir, runs, features, ts64, opts, &hf)?;
    write_episodes(dir, ds, runs, features, tasks, &placed, &run_stats)?;
    write_indexed_names(&dir.join(TASKS_PATH), tasks, "task_index")?;
    if !vocabulary.is_empty() && features.iter().any(|(f, _)| f.name == "subtask_index") {
        write_indexed_names(&dir.join(SUBTASKS_PATH), vocabulary, "subtask_index")?;
    }
    // stats.json: the episodes' stats combined in order.
    let mut stats = Map::new();
    for (k, (f, _)) in features.iter().enumerate() {
        let per_run: Vec<FeatureStats> = run_stats.iter().filter_map(|s| s[k].clone()).collect();
        if let Some(s) = dataset_stats(&per_run) {
            stats.insert(f.name.clone(), stats_json(&s));
        }
    }
    write_json(&dir.join(STATS_PATH), &Value::Object(stats))?;
    let info = json!({
        "codebase_version": CODEBASE_VERSION,
        "robot_type": opts.robot_type,
        "total_episodes": runs.len(),
        "total_frames": start,
        "total_tasks": tasks.len(),
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": opts.data_files_size_in_mb,
        "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
        "fps": ds.frames.fps as i64,
        "splits": {"train": format!("0:{}", runs.len())},
        "data_path": DATA_PATH,
        "video_path": null,
        "features": features.iter().map(|(f, _)| (f.name.clone(), f.json())).collect::<Map<_, _>>(),
    });
    write_json(&dir.join(INFO_PATH), &info)?;
    Ok(data_files)
}

/// Where each run went, the runs' stats, the number of data files and of frames.
type Written = (Vec<(usize, usize)>, Vec<Vec<Option<FeatureStats>>>, usize, usize);

/// data/chunk-*/file-*.parquet: the runs, one row group each, files rolled over by size.
fn write_data(
    dir: &Path,
    runs: &[Run],
    features: &[(Feature, Column)],
    ts64: &[f64],
    opts: &ExportOptions,
    hf: &Value,
) -> Result<Written, TableError> {
    let limit = opts.data_files_size_in_mb * 1024.0 * 1024.0;
    // Per run: its data file and stats of every non-text feature.
    let mut placed: Vec<(usize, usize)> = Vec::with_capacity(runs.len());
    let mut run_stats: Vec<Vec<Option<FeatureStats>>> = Vec::with_capacity(runs.len());
    let (mut chunk, mut file) = (0usize, 0usize);
    let mut writer: Option<(PathBuf, ArrowWriter<File>)> = None;
    let mut frames_in_file = 0usize;
    let mut start = 0usize;
    let mut data_files = 0;
    for run in runs {
        let len = run.rows.len();
        let range = start..start + len;
        let mut fields = Vec::new();
        let mut arrays = Vec::new();
        let mut stats = Vec::new();
        for (f, c) in features {
            let (field, array) = arrow_column(f, c, range.clone()).map_err(|e| invalid(dir, e))?;
            fields.push(field);
            arrays.push(array);
            // lerobot's writer takes the timestamp's stats from its float64 buffer.
            let s = if f.name == "timestamp" {
                Some(episode_stats(Values::F64(&ts64[range.clone()]), 1))
            } else {
                c.values()
                    .map(|v| episode_stats(slice(v, f.shape, range.clone()), f.shape))
            };
            stats.push(s);
        }
        let schema =
            Arc::new(Schema::new(fields).with_metadata(HashMap::from([("huggingface".to_string(), hf.to_string())])));
        let batch = RecordBatch::try_new(schema.clone(), arrays).map_err(|e| invalid(dir, e.to_string()))?;
        // Roll over as lerobot does: when the file's size plus this episode at the file's
        // average size per frame would reach the limit.
        if let Some((path, w)) = writer.as_mut() {
            let size = w.bytes_written() as f64;
            let per_frame = size / frames_in_file.max(1) as f64;
            if size + per_frame * len as f64 >= limit {
                let (path, w) = (path.clone(), writer.take().expect("open").1);
                close(w, &path)?;
                (chunk, file) = next_file(chunk, file);
                frames_in_file = 0;
            }
        }
        if writer.is_none() {
            let path = dir.join(format!("data/{}.parquet", chunk_file(chunk, file)));
            fs::create_dir_all(path.parent().expect("has a parent")).map_err(|source| TableError::Io {
                path: path.clone(),
                source,
            })?;
            let f = File::create(&path).map_err(|source| TableError::Io {
                path: path.clone(),
                source,
            })?;
            let w = ArrowWriter::try_new(f, schema.clone(), Some(snappy())).map_err(|source| TableError::Parquet {
                path: path.clone(),
                source,
            })?;
            writer = Some((path, w));
            data_files += 1;
        }
        let (path, w) = writer.as_mut().expect("open");
        w.write(&batch).map_err(|source| TableError::Parquet {
            path: path.clone(),
            source,
        })?;
        // One row group per episode, as lerobot's writer leaves them.
        w.flush().map_err(|source| TableError::Parquet {
            path: path.clone(),
            source,
        })?;
        frames_in_file += len;
        placed.push((chunk, file));
        run_stats.push(stats);
        start += len;
    }
    if let Some((path, w)) = writer.take() {
        close(w, &path)?;
    }
    Ok((placed, run_stats, data_files, start))
}

fn slice(v: Values<'_>, w: usize, r: std::ops::Range<usize>) -> Values<'_> {
    let p = r.start * w..r.end * w;
    match v {
        Values::F32(x) => Values::F32(&x[p]),
        Values::F64(x) => Values::F64(&x[p]),
        Values::I64(x) => Values::I64(&x[p]),
    }
}

fn close(w: ArrowWriter<File>, path: &Path) -> Result<(), TableError> {
    w.close().map(|_| ()).map_err(|source| TableError::Parquet {
        path: path.to_path_buf(),
        source,
    })
}

fn write_json(path: &Path, v: &Value) -> Result<(), TableError> {
    let io = |source| TableError::Io {
        path: path.to_path_buf(),
        source,
    };
    fs::create_dir_all(path.parent().expect("has a parent")).map_err(io)?;
    let mut text = serde_json::to_string_pretty(v).map_err(|e| invalid(path, e.to_string()))?;
    text.push('\n');
    fs::write(path, text).map_err(io)
}

/// The `stats/NAME/…` columns of feature `k` (none for a text feature).
fn stats_columns(name: &str, k: usize, run_stats: &[Vec<Option<FeatureStats>>]) -> Vec<(Field, ArrayRef)> {
    let mut out = Vec::new();
    let Some(first) = run_stats.first().and_then(|s| s[k].as_ref()) else {
        return Vec::new();
    };
    let list = |get: &dyn Fn(&FeatureStats) -> Vec<f64>, integer: bool| -> ArrayRef {
        if integer {
            let mut b = ListBuilder::new(arrow::array::Int64Builder::new()).with_field(Arc::new(Field::new(
                "element",
                DataType::Int64,
                true,
            )));
            for s in run_stats {
                let s = s[k].as_ref().expect("stats of every run");
                b.values()
                    .append_slice(&get(s).iter().map(|&x| x as i64).collect::<Vec<_>>());
                b.append(true);
            }
            Arc::new(b.finish())
        } else {
            let mut b = ListBuilder::new(arrow::array::Float64Builder::new()).with_field(Arc::new(Field::new(
                "element",
                DataType::Float64,
                true,
            )));
            for s in run_stats {
                let s = s[k].as_ref().expect("stats of every run");
                b.values().append_slice(&get(s));
                b.append(true);
            }
            Arc::new(b.finish())
        }
    };
    let integer = first.integer;
    let mut push = |stat: &str, a: ArrayRef| {
        out.push((
            Field::new(format!("stats/{name}/{stat}"), a.data_type().clone(), true),
            a,
        ));
    };
    push("min", list(&|s| s.elements.iter().map(|e| e.min).collect(), integer));
    push("max", list(&|s| s.elements.iter().map(|e| e.max).collect(), integer));
    push("mean", list(&|s| s.elements.iter().map(|e| e.mean).collect(), false));
    push("std", list(&|s| s.elements.iter().map(|e| e.std).collect(), false));
    push("count", list(&|s| vec![s.count as f64], true));
    for (q, (_, key)) in QUANTILES.iter().enumerate() {
        push(
            key,
            list(&|s| s.elements.iter().map(|e| e.quantiles[q]).collect(), false),
        );
    }
    out
}

/// meta/episodes/chunk-000/file-000.parquet: a row per episode with its task, length, data
/// file, frame range and per-feature stats (`stats/KEY/min` …), as lerobot writes them.
fn write_episodes(
    dir: &Path,
    ds: &Dataset,
    runs: &[Run],
    features: &[(Feature, Column)],
    tasks: &[String],
    placed: &[(usize, usize)],
    run_stats: &[Vec<Option<FeatureStats>>],
) -> Result<(), TableError> {
    let path = dir.join(format!("{EPISODES_DIR}/{}.parquet", chunk_file(0, 0)));
    let n = runs.len();
    let mut fields = Vec::new();
    let mut arrays: Vec<ArrayRef> = Vec::new();
    let int = |name: &str, v: Vec<i64>, fields: &mut Vec<Field>, arrays: &mut Vec<ArrayRef>| {
        fields.push(Field::new(name, DataType::Int64, true));
        arrays.push(Arc::new(Int64Array::from(v)));
    };
    int("episode_index", (0..n as i64).collect(), &mut fields, &mut arrays);
    let mut tb =
        ListBuilder::new(StringBuilder::new()).with_field(Arc::new(Field::new("element", DataType::Utf8, true)));
    for r in runs {
        tb.values().append_value(task_of(&ds.episodes[r.source]));
        tb.append(true);
    }
    let tasks_array = tb.finish();
    fields.push(Field::new("tasks", tasks_array.data_type().clone(), true));
    arrays.push(Arc::new(tasks_array));
    let lengths: Vec<i64> = runs.iter().map(|r| r.rows.len() as i64).collect();
    int("length", lengths.clone(), &mut fields, &mut arrays);
    int(
        "data/chunk_index",
        placed.iter().map(|p| p.0 as i64).collect(),
        &mut fields,
        &mut arrays,
    );
    int(
        "data/file_index",
        placed.iter().map(|p| p.1 as i64).collect(),
        &mut fields,
        &mut arrays,
    );
    let mut from = Vec::with_capacity(n);
    let mut acc = 0i64;
    for l in &lengths {
        from.push(acc);
        acc += l;
    }
    int("dataset_from_index", from.clone(), &mut fields, &mut arrays);
    int(
        "dataset_to_index",
        from.iter().zip(&lengths).map(|(a, b)| a + b).collect(),
        &mut fields,
        &mut arrays,
    );
    for (k, (f, _)) in features.iter().enumerate() {
        for (field, array) in stats_columns(&f.name, k, run_stats) {
            fields.push(field);
            arrays.push(array);
        }
    }
    int("meta/episodes/chunk_index", vec![0; n], &mut fields, &mut arrays);
    int("meta/episodes/file_index", vec![0; n], &mut fields, &mut arrays);
    let _ = tasks;
    let batch =
        RecordBatch::try_new(Arc::new(Schema::new(fields)), arrays).map_err(|e| invalid(&path, e.to_string()))?;
    write_one(&path, &[batch])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lerobot_rolls_chunks_over_after_its_files_per_chunk() {
        assert_eq!(next_file(0, 0), (0, 1));
        assert_eq!(next_file(0, CHUNKS_SIZE - 1), (1, 0));
        assert_eq!(chunk_file(2, 17), "chunk-002/file-017");
    }

    #[test]
    fn a_scalar_feature_is_a_value_column_and_a_vector_a_list_named_element() {
        let f = Feature {
            name: "x".into(),
            dtype: "float32",
            shape: 1,
            names: Some(vec!["x".into()]),
        };
        assert_eq!(f.hf_json(), json!({"dtype": "float32", "_type": "Value"}));
        let (field, _) = arrow_column(&f, &Column::F32(vec![1.0, 2.0]), 0..2).unwrap();
        assert_eq!(field.data_type(), &DataType::Float32);
        let g = Feature { shape: 2, ..f };
        let (field, a) = arrow_column(&g, &Column::F32(vec![1.0, 2.0, 3.0, 4.0]), 1..2).unwrap();
        assert!(matches!(field.data_type(), DataType::FixedSizeList(item, 2) if item.name() == "element"));
        assert_eq!(a.len(), 1);
    }
}
