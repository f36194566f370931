//! A LeRobot v3.0 dataset directory read as frames and episodes, so that every stage that
//! takes a trajectory dataset takes one: fps and features from meta/info.json, the frames
//! from data/*/*.parquet in file order, the episodes from meta/episodes/*/*.parquet, tasks
//! from meta/tasks.parquet.
//!
//! `observation.state` and `action` become the frames' state and action (float32, element
//! names from info.json); every other numeric feature is kept as a column of its own, apart
//! from lerobot's bookkeeping (`timestamp`, `frame_index`, `episode_index`, `index`,
//! `task_index`). An episode's sketch is its task split at ", " and its label the `label`
//! feature when there is one (what `lfdpipe export lerobot` writes); the frames' sketch
//! positions (our `subtask_index`) come from `sketch_position`, or from lerobot's
//! `subtask_index` through meta/subtasks.parquet.

use super::{EPISODES_DIR, INFO_PATH, SUBTASKS_PATH, TASKS_PATH};
use crate::parquet_io::read_parquet;
use crate::tables::named_vector_field;
use crate::{Episode, Frames, Label, TableError};
use arrow::array::{Array, ArrayRef, AsArray, Int64Array, RecordBatch};
use arrow::datatypes::{DataType, Float32Type, Int64Type};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// lerobot's own columns, not data.
const BOOKKEEPING: &[&str] = &["timestamp", "frame_index", "episode_index", "index", "task_index"];
/// Columns our export adds, read back into the episodes rather than kept as frame columns.
const EPISODE_LEVEL: &[&str] = &["label", "sketch_position"];

fn invalid(path: &Path, message: impl Into<String>) -> TableError {
    TableError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// The `.parquet` files under `dir`'s `chunk-*` folders, sorted (lerobot's file order).
fn chunk_files(dir: &Path) -> Result<Vec<PathBuf>, TableError> {
    let io = |source| TableError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let mut out = Vec::new();
    for chunk in std::fs::read_dir(dir).map_err(io)? {
        let chunk = chunk.map_err(io)?.path();
        if chunk.is_dir() {
            for f in std::fs::read_dir(&chunk).map_err(io)? {
                let f = f.map_err(io)?.path();
                if f.extension().is_some_and(|e| e == "parquet") {
                    out.push(f);
                }
            }
        }
    }
    out.sort();
    if out.is_empty() {
        return Err(invalid(
            dir,
            "holds no chunk-*/file-*.parquet; not a LeRobot v3 dataset",
        ));
    }
    Ok(out)
}

fn concat(paths: &[PathBuf]) -> Result<RecordBatch, TableError> {
    let mut batches = Vec::new();
    for p in paths {
        let t = read_parquet(p)?;
        batches.push(t.concat()?);
    }
    let schema = batches[0].schema();
    arrow::compute::concat_batches(&schema, &batches).map_err(|source| TableError::Arrow {
        path: paths[0].clone(),
        source,
    })
}

/// A pandas table's index column (lerobot's tasks and sub-tasks are looked up by it).
fn index_names(path: &Path) -> Result<Vec<String>, TableError> {
    let b = read_parquet(path)?.concat()?;
    let col = b
        .column_by_name("__index_level_0__")
        .or_else(|| b.column_by_name("task"))
        .ok_or_else(|| {
            invalid(
                path,
                "no index column (`__index_level_0__`): not written by pandas as lerobot writes it",
            )
        })?;
    let text = arrow::compute::cast(col, &DataType::Utf8).map_err(|source| TableError::Arrow {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(text
        .as_string::<i32>()
        .iter()
        .map(|s| s.unwrap_or("").to_string())
        .collect())
}

fn ints(b: &RecordBatch, name: &str, path: &Path) -> Result<Vec<i64>, TableError> {
    let col = b
        .column_by_name(name)
        .ok_or_else(|| invalid(path, format!("no `{name}` column")))?;
    let cast = arrow::compute::cast(col, &DataType::Int64).map_err(|source| TableError::Arrow {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(cast.as_primitive::<Int64Type>().values().to_vec())
}

/// A feature's element names from info.json (a list, or lerobot's older `{"motors": [...]}`).
fn names_of(feature: &Value, width: usize, key: &str) -> Vec<String> {
    let list = match &feature["names"] {
        Value::Array(a) => Some(a.clone()),
        Value::Object(m) => m.values().next().and_then(|v| v.as_array().cloned()),
        _ => None,
    };
    list.map(|a| {
        a.iter()
            .map(|v| v.as_str().unwrap_or("").to_string())
            .collect::<Vec<_>>()
    })
    .filter(|n| n.len() == width)
    .unwrap_or_else(|| (0..width).map(|i| format!("{key}[{i}]")).collect())
}

/// A float32 vector feature's values frame-major (a scalar column has width 1).
fn floats(col: &ArrayRef, path: &Path, name: &str) -> Result<(usize, Vec<f32>), TableError> {
    let arrow_err = |source| TableError::Arrow {
        path: path.to_path_buf(),
        source,
    };
    match col.data_type() {
        DataType::FixedSizeList(_, w) => {
            let list = col.as_fixed_size_list();
            let w = *w as usize;
            let values = arrow::compute::cast(list.values(), &DataType::Float32).map_err(arrow_err)?;
            let v = values.as_primitive::<Float32Type>().values();
            Ok((w, v[list.offset() * w..(list.offset() + list.len()) * w].to_vec()))
        }
        DataType::List(_) | DataType::LargeList(_) => Err(invalid(
            path,
            format!("feature `{name}` is a variable-length list; lfdpipe reads fixed-shape vectors"),
        )),
        _ => {
            let v = arrow::compute::cast(col, &DataType::Float32).map_err(arrow_err)?;
            Ok((1, v.as_primitive::<Float32Type>().values().to_vec()))
        }
    }
}

/// Reads the LeRobot dataset in `dir`.
pub fn read(dir: &Path) -> Result<(Frames, Vec<Episode>), TableError> {
    let info_path = dir.join(INFO_PATH);
    let info: Value = std::fs::read_to_string(&info_path)
        .map_err(|source| TableError::Io {
            path: info_path.clone(),
            source,
        })
        .and_then(|t| serde_json::from_str(&t).map_err(|e| invalid(&info_path, e.to_string())))?;
    let version = info["codebase_version"].as_str().unwrap_or("");
    if !version.starts_with("v3") {
        return Err(invalid(
            &info_path,
            format!("codebase_version {version:?}: lfdpipe reads LeRobot v3 datasets (convert older ones with lerobot's convert_dataset_v21_to_v30)"),
        ));
    }
    let fps = info["fps"]
        .as_f64()
        .filter(|f| *f > 0.0)
        .ok_or_else(|| invalid(&info_path, "no positive `fps`"))?;
    let features = info["features"]
        .as_object()
        .ok_or_else(|| invalid(&info_path, "no `features`"))?;
    for key in ["observation.state", "action"] {
        if !features.contains_key(key) {
            return Err(invalid(
                &info_path,
                format!("no `{key}` feature; lfdpipe's datasets need observation.state and action"),
            ));
        }
    }
    let data_dir = dir.join("data");
    let data = concat(&chunk_files(&data_dir)?)?;
    let col = |name: &str| {
        data.column_by_name(name)
            .cloned()
            .ok_or_else(|| invalid(&data_dir, format!("no `{name}` column")))
    };
    let (sw, state) = floats(&col("observation.state")?, &data_dir, "observation.state")?;
    let (aw, action) = floats(&col("action")?, &data_dir, "action")?;
    let state_names = names_of(&features["observation.state"], sw, "observation.state");
    let action_names = names_of(&features["action"], aw, "action");
    let episode_index = ints(&data, "episode_index", &data_dir)?;
    let frame_index = ints(&data, "frame_index", &data_dir)?;
    let mut frames = Frames {
        fps,
        state_names,
        action_names,
        t_ns: frame_index
            .iter()
            .map(|&k| (k as f64 * 1e9 / fps).round() as i64)
            .collect(),
        episode_index,
        frame_index,
        state,
        action,
        ..Default::default()
    };
    // Episodes, with tasks, labels and sketches.
    let eps_dir = dir.join(EPISODES_DIR);
    let eps = concat(&chunk_files(&eps_dir)?)?;
    let tasks = index_names(&dir.join(TASKS_PATH))?;
    let task_index = ints(&data, "task_index", &data_dir)?;
    let label_col = data
        .column_by_name("label")
        .map(|c| arrow::compute::cast(c, &DataType::Utf8));
    let episodes = episodes_of(dir, &eps, &eps_dir, &frames, &tasks, &task_index, label_col)?;
    // Sketch positions: ours, or derived from lerobot's sub-task indices.
    let position = match data.column_by_name("sketch_position") {
        Some(_) => Some(ints(&data, "sketch_position", &data_dir)?),
        None if data.column_by_name("subtask_index").is_some() && dir.join(SUBTASKS_PATH).is_file() => {
            let names = index_names(&dir.join(SUBTASKS_PATH))?;
            let global = ints(&data, "subtask_index", &data_dir)?;
            Some(positions_from_subtasks(&episodes, &global, &names).map_err(|e| invalid(&data_dir, e))?)
        }
        None => None,
    };
    if let Some(p) = position {
        frames.columns.push((
            arrow::datatypes::Field::new("subtask_index", DataType::Int64, false),
            Arc::new(Int64Array::from(p)),
        ));
    }
    extra_columns(&data, &data_dir, features, &mut frames)?;
    Ok((frames, episodes))
}

/// The episodes table's rows with each episode's task (as its sketch) and label.
fn episodes_of(
    dir: &Path,
    eps: &RecordBatch,
    eps_dir: &Path,
    frames: &Frames,
    tasks: &[String],
    task_index: &[i64],
    label_col: Option<Result<ArrayRef, arrow::error::ArrowError>>,
) -> Result<Vec<Episode>, TableError> {
    let e_index = ints(eps, "episode_index", eps_dir)?;
    let from = ints(eps, "dataset_from_index", eps_dir)?;
    let to = ints(eps, "dataset_to_index", eps_dir)?;
    let mut episodes = Vec::with_capacity(e_index.len());
    for k in 0..e_index.len() {
        let (f, t) = (from[k], to[k]);
        let range = usize::try_from(f)
            .ok()
            .zip(usize::try_from(t).ok())
            .filter(|(f, t)| f < t && *t <= frames.len());
        let Some((f, t)) = range else {
            return Err(invalid(
                eps_dir,
                format!("episode {}: frames {f}..{t} are not in the data", e_index[k]),
            ));
        };
        let task = tasks.get(task_index[f] as usize).cloned().unwrap_or_default();
        let label = match &label_col {
            Some(Ok(c)) => Label::parse(c.as_string::<i32>().value(f)).unwrap_or(Label::Unknown),
            _ => Label::parse(&task).unwrap_or(Label::Unknown),
        };
        let sketch = if Label::parse(&task).is_some() {
            Vec::new()
        } else {
            task.split(", ").map(str::to_string).collect()
        };
        episodes.push(Episode {
            episode_index: e_index[k],
            source: dir.display().to_string(),
            source_blake3: String::new(),
            label,
            sketch,
            length: t as i64 - f as i64,
            dataset_from_index: f as i64,
            dataset_to_index: t as i64,
            t_start_ns: frames.t_ns[f],
            t_end_ns: frames.t_ns[t - 1],
        });
    }
    Ok(episodes)
}

/// Every other numeric feature, as a frames column.
fn extra_columns(
    data: &RecordBatch,
    data_dir: &Path,
    features: &serde_json::Map<String, Value>,
    frames: &mut Frames,
) -> Result<(), TableError> {
    for field in data.schema().fields() {
        let name = field.name().as_str();
        let skip = ["observation.state", "action", "subtask_index"].contains(&name)
            || BOOKKEEPING.contains(&name)
            || EPISODE_LEVEL.contains(&name);
        let numeric = match field.data_type() {
            DataType::FixedSizeList(item, _) => item.data_type().is_numeric(),
            t => t.is_numeric(),
        };
        if skip || !numeric {
            continue;
        }
        let array = data.column_by_name(name).expect("in schema").clone();
        let field = match field.data_type() {
            DataType::FixedSizeList(_, w) => {
                let names = names_of(&features[name], *w as usize, name);
                let f = named_vector_field(name, &names);
                let values = floats(&array, data_dir, name)?.1;
                let item = Arc::new(arrow::datatypes::Field::new("item", DataType::Float32, false));
                let list = arrow::array::FixedSizeListArray::try_new(
                    item,
                    *w,
                    Arc::new(arrow::array::Float32Array::from(values)),
                    None,
                )
                .map_err(|source| TableError::Arrow {
                    path: data_dir.to_path_buf(),
                    source,
                })?;
                frames.columns.push((f, Arc::new(list)));
                continue;
            }
            _ => field.as_ref().clone(),
        };
        frames.columns.push((field, array));
    }
    Ok(())
}

/// Each frame's position in its episode's sketch from lerobot's sub-task index: the position
/// moves on when the sub-task becomes the sketch's next one.
fn positions_from_subtasks(episodes: &[Episode], global: &[i64], names: &[String]) -> Result<Vec<i64>, String> {
    let mut out = vec![0i64; global.len()];
    for ep in episodes {
        let (f, t) = (ep.dataset_from_index as usize, ep.dataset_to_index as usize);
        let mut pos = 0usize;
        for r in f..t {
            let name = names
                .get(global[r] as usize)
                .ok_or_else(|| format!("frame {r}: subtask_index {} is not in meta/subtasks.parquet", global[r]))?;
            while ep.sketch.get(pos).is_some_and(|s| s != name) {
                pos += 1;
            }
            if pos >= ep.sketch.len() {
                return Err(format!(
                    "frame {r}: sub-task `{name}` does not follow the sketch of episode {} ({})",
                    ep.episode_index,
                    ep.sketch.join(", ")
                ));
            }
            out[r] = pos as i64;
        }
    }
    Ok(out)
}
