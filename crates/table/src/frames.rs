//! Building and reading the frames and episodes tables as plain Rust data, so that the layers
//! above (ingest, simulators, learners) never assemble Arrow arrays by hand.

use super::parquet_io::{read_validated, write_parquet};
use super::tables::{self, element_names};
use super::TableError;
use arrow::array::{
    Array, ArrayRef, AsArray, FixedSizeListArray, Float32Array, Int64Array, ListBuilder, RecordBatch, StringArray,
    StringBuilder,
};
use arrow::datatypes::{DataType, Field, Float32Type, Int64Type, Schema};
use std::path::Path;
use std::sync::Arc;

/// A frames table in memory: one entry per frame, vectors row-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Frames {
    pub fps: f64,
    pub state_names: Vec<String>,
    pub action_names: Vec<String>,
    pub episode_index: Vec<i64>,
    pub frame_index: Vec<i64>,
    pub t_ns: Vec<i64>,
    /// `len() × state_names.len()` values.
    pub state: Vec<f32>,
    /// `len() × action_names.len()` values.
    pub action: Vec<f32>,
    /// `{path, blake3}` of the recordings the frames came from.
    pub sources: Vec<(String, String)>,
    /// Optional columns beyond state and action (`observation.people`, `subtask_index`, …),
    /// each `len()` long.
    pub columns: Vec<(Field, ArrayRef)>,
    /// Extra file metadata (e.g. `lfdpipe.alignment`), written after the standard keys.
    pub extra_metadata: Vec<(String, String)>,
}

impl Frames {
    pub fn len(&self) -> usize {
        self.episode_index.len()
    }

    pub fn is_empty(&self) -> bool {
        self.episode_index.is_empty()
    }

    pub fn state_of(&self, row: usize) -> &[f32] {
        let w = self.state_names.len();
        &self.state[row * w..(row + 1) * w]
    }

    pub fn action_of(&self, row: usize) -> &[f32] {
        let w = self.action_names.len();
        &self.action[row * w..(row + 1) * w]
    }

    /// Append one frame.
    pub fn push(&mut self, episode: i64, frame: i64, t_ns: i64, state: &[f32], action: &[f32]) {
        debug_assert_eq!(state.len(), self.state_names.len());
        debug_assert_eq!(action.len(), self.action_names.len());
        self.episode_index.push(episode);
        self.frame_index.push(frame);
        self.t_ns.push(t_ns);
        self.state.extend_from_slice(state);
        self.action.extend_from_slice(action);
    }

    fn check(&self) -> Result<(), String> {
        let n = self.len();
        if self.frame_index.len() != n || self.t_ns.len() != n {
            return Err("frames: column lengths differ".into());
        }
        if self.state.len() != n * self.state_names.len() || self.action.len() != n * self.action_names.len() {
            return Err("frames: state/action length is not rows × names".into());
        }
        if self.state_names.is_empty() || self.action_names.is_empty() {
            return Err("frames: state and action need at least one named element".into());
        }
        if self.fps.is_nan() || self.fps <= 0.0 {
            return Err(format!("frames: fps must be positive, got {}", self.fps));
        }
        for (f, a) in &self.columns {
            if a.len() != n {
                return Err(format!("frames: column `{}` has {} rows, not {n}", f.name(), a.len()));
            }
            if f.data_type() != a.data_type() {
                return Err(format!(
                    "frames: column `{}` is declared with another type than its values",
                    f.name()
                ));
            }
        }
        Ok(())
    }

    /// The Arrow batch of the frames table.
    pub fn to_batch(&self) -> Result<RecordBatch, String> {
        self.check()?;
        let mut fields: Vec<Field> = tables::frames_schema(&self.state_names, &self.action_names)
            .fields()
            .iter()
            .map(|f| f.as_ref().clone())
            .collect();
        fields.extend(self.columns.iter().map(|(f, _)| f.clone()));
        let schema = Arc::new(Schema::new(fields));
        let n = self.len();
        let vector = |values: &[f32], width: usize| -> Result<ArrayRef, String> {
            let item = Arc::new(Field::new("item", DataType::Float32, false));
            FixedSizeListArray::try_new(item, width as i32, Arc::new(Float32Array::from(values.to_vec())), None)
                .map(|a| Arc::new(a) as ArrayRef)
                .map_err(|e| e.to_string())
        };
        let index: Int64Array = (0..n as i64).collect();
        let timestamp: Float32Array = self.frame_index.iter().map(|&f| (f as f64 / self.fps) as f32).collect();
        let mut columns: Vec<ArrayRef> = vec![
            Arc::new(Int64Array::from(self.episode_index.clone())),
            Arc::new(Int64Array::from(self.frame_index.clone())),
            Arc::new(index),
            Arc::new(timestamp),
            Arc::new(Int64Array::from(self.t_ns.clone())),
            vector(&self.state, self.state_names.len())?,
            vector(&self.action, self.action_names.len())?,
        ];
        columns.extend(self.columns.iter().map(|(_, a)| a.clone()));
        RecordBatch::try_new(schema, columns).map_err(|e| e.to_string())
    }

    pub fn metadata(&self) -> Vec<(String, String)> {
        let sources: Vec<serde_json::Value> = self
            .sources
            .iter()
            .map(|(p, d)| serde_json::json!({"path": p, "blake3": d}))
            .collect();
        let mut meta = vec![
            ("lfdpipe.table".into(), "\"frames\"".into()),
            ("fps".into(), self.fps.to_string()),
            ("sources".into(), serde_json::Value::Array(sources).to_string()),
        ];
        meta.extend(self.extra_metadata.iter().cloned());
        meta
    }

    /// An optional column by name.
    pub fn column(&self, name: &str) -> Option<&ArrayRef> {
        self.columns.iter().find(|(f, _)| f.name() == name).map(|(_, a)| a)
    }

    pub fn write(&self, path: &Path) -> Result<(), TableError> {
        let batch = self.to_batch().map_err(|message| TableError::Invalid {
            path: path.to_path_buf(),
            message,
        })?;
        write_parquet(path, batch.schema(), &[batch], &self.metadata())
    }

    /// Read and validate a frames table.
    // Long by design: one column check after another against the frames schema, each a few lines.
    #[allow(clippy::too_many_lines)]
    pub fn read(path: &Path) -> Result<Frames, TableError> {
        let t = read_validated(path, &tables::frames())?;
        let invalid = |message: String| TableError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let fps: f64 = t
            .metadata
            .get("fps")
            .ok_or_else(|| {
                invalid("frames table without `fps` in its file metadata; write it with lfdpipe ingest".into())
            })?
            .parse()
            .map_err(|_| invalid("the `fps` file metadata is not a number".into()))?;
        let names = |col: &str| -> Vec<String> {
            let f = t.schema.field_with_name(col).expect("validated");
            let width = match f.data_type() {
                DataType::FixedSizeList(_, w) => *w as usize,
                _ => 0,
            };
            element_names(f)
                .filter(|n| n.len() == width)
                .unwrap_or_else(|| (0..width).map(|i| format!("{col}[{i}]")).collect())
        };
        let mut frames = Frames {
            fps,
            state_names: names("observation.state"),
            action_names: names("action"),
            sources: t
                .metadata
                .get("sources")
                .and_then(|s| serde_json::from_str::<Vec<serde_json::Value>>(s).ok())
                .map(|v| {
                    v.iter()
                        .map(|s| {
                            (
                                s["path"].as_str().unwrap_or("").to_string(),
                                s["blake3"].as_str().unwrap_or("").to_string(),
                            )
                        })
                        .collect()
                })
                .unwrap_or_default(),
            extra_metadata: t
                .metadata
                .iter()
                .filter(|(k, _)| !["lfdpipe.table", "fps", "sources", "ARROW:schema"].contains(&k.as_str()))
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect(),
            ..Default::default()
        };
        const STANDARD: &[&str] = &[
            "episode_index",
            "frame_index",
            "index",
            "timestamp",
            "t_ns",
            "observation.state",
            "action",
        ];
        let extra_fields: Vec<Field> = t
            .schema
            .fields()
            .iter()
            .filter(|f| !STANDARD.contains(&f.name().as_str()))
            .map(|f| f.as_ref().clone())
            .collect();
        let mut extra_parts: Vec<Vec<ArrayRef>> = vec![Vec::new(); extra_fields.len()];
        for b in &t.batches {
            for (f, parts) in extra_fields.iter().zip(&mut extra_parts) {
                parts.push(b.column_by_name(f.name()).expect("in schema").clone());
            }
        }
        for (f, parts) in extra_fields.into_iter().zip(extra_parts) {
            let refs: Vec<&dyn Array> = parts.iter().map(|a| a.as_ref()).collect();
            let all = if refs.is_empty() {
                arrow::array::new_empty_array(f.data_type())
            } else {
                arrow::compute::concat(&refs).map_err(|e| invalid(format!("column `{}`: {e}", f.name())))?
            };
            frames.columns.push((f, all));
        }
        for b in &t.batches {
            let col = |name: &str| b.column_by_name(name).expect("validated column");
            let ints = |name: &str| -> Result<Vec<i64>, TableError> {
                let a = col(name).as_primitive::<Int64Type>();
                if a.null_count() > 0 {
                    return Err(invalid(format!("column `{name}` has null values")));
                }
                Ok(a.values().to_vec())
            };
            frames.episode_index.extend(ints("episode_index")?);
            frames.frame_index.extend(ints("frame_index")?);
            frames.t_ns.extend(ints("t_ns")?);
            for (name, out) in [("observation.state", &mut frames.state), ("action", &mut frames.action)] {
                let list = col(name).as_fixed_size_list();
                if list.null_count() > 0 {
                    return Err(invalid(format!("column `{name}` has null rows")));
                }
                let values = list.values().as_primitive::<Float32Type>();
                let w = list.value_length() as usize;
                let start = list.offset() * w;
                out.extend_from_slice(&values.values()[start..start + list.len() * w]);
            }
        }
        Ok(frames)
    }
}

/// One row of the episodes table.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    pub episode_index: i64,
    pub source: String,
    pub source_blake3: String,
    pub label: Label,
    pub sketch: Vec<String>,
    pub length: i64,
    pub dataset_from_index: i64,
    pub dataset_to_index: i64,
    pub t_start_ns: i64,
    pub t_end_ns: i64,
}

/// Whether a demonstration succeeded (IRLF learns from both).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Label {
    Success,
    Failure,
    Unknown,
}

impl Label {
    pub fn as_str(&self) -> &'static str {
        match self {
            Label::Success => "success",
            Label::Failure => "failure",
            Label::Unknown => "unknown",
        }
    }

    pub fn parse(s: &str) -> Option<Label> {
        match s {
            "success" => Some(Label::Success),
            "failure" => Some(Label::Failure),
            "unknown" => Some(Label::Unknown),
            _ => None,
        }
    }
}

pub fn episodes_batch(episodes: &[Episode]) -> Result<RecordBatch, String> {
    let schema = Arc::new(tables::episodes_schema());
    let ints = |f: &dyn Fn(&Episode) -> i64| -> ArrayRef { Arc::new(episodes.iter().map(f).collect::<Int64Array>()) };
    let strs = |f: &dyn Fn(&Episode) -> &str| -> ArrayRef {
        Arc::new(episodes.iter().map(|e| Some(f(e))).collect::<StringArray>())
    };
    let mut sketch =
        ListBuilder::new(StringBuilder::new()).with_field(Arc::new(Field::new("item", DataType::Utf8, true)));
    for e in episodes {
        for s in &e.sketch {
            sketch.values().append_value(s);
        }
        sketch.append(true);
    }
    let columns: Vec<ArrayRef> = vec![
        ints(&|e| e.episode_index),
        strs(&|e| &e.source),
        strs(&|e| &e.source_blake3),
        strs(&|e| e.label.as_str()),
        Arc::new(sketch.finish()),
        ints(&|e| e.length),
        ints(&|e| e.dataset_from_index),
        ints(&|e| e.dataset_to_index),
        ints(&|e| e.t_start_ns),
        ints(&|e| e.t_end_ns),
    ];
    RecordBatch::try_new(schema, columns).map_err(|e| e.to_string())
}

pub fn write_episodes(path: &Path, episodes: &[Episode]) -> Result<(), TableError> {
    let batch = episodes_batch(episodes).map_err(|message| TableError::Invalid {
        path: path.to_path_buf(),
        message,
    })?;
    write_parquet(
        path,
        batch.schema(),
        &[batch],
        &[("lfdpipe.table".into(), "\"episodes\"".into())],
    )
}

/// Read and validate an episodes table; labels must be success, failure or unknown.
pub fn read_episodes(path: &Path) -> Result<Vec<Episode>, TableError> {
    let t = read_validated(path, &tables::episodes())?;
    let invalid = |message: String| TableError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let mut out = Vec::new();
    for b in &t.batches {
        let int = |name: &str| {
            b.column_by_name(name)
                .expect("validated")
                .as_primitive::<Int64Type>()
                .clone()
        };
        let string = |name: &str| b.column_by_name(name).expect("validated").as_string::<i32>().clone();
        let (idx, len, from, to, t0, t1) = (
            int("episode_index"),
            int("length"),
            int("dataset_from_index"),
            int("dataset_to_index"),
            int("t_start_ns"),
            int("t_end_ns"),
        );
        let (source, digest, label) = (string("source"), string("source_blake3"), string("label"));
        let sketch = b.column_by_name("sketch").expect("validated").as_list::<i32>().clone();
        for i in 0..b.num_rows() {
            let l = label.value(i);
            let label = Label::parse(l).ok_or_else(|| {
                invalid(format!(
                    "episode {}: label `{l}` is not success, failure or unknown",
                    idx.value(i)
                ))
            })?;
            let sk = sketch.value(i);
            let sk = sk.as_string::<i32>();
            out.push(Episode {
                episode_index: idx.value(i),
                source: source.value(i).to_string(),
                source_blake3: digest.value(i).to_string(),
                label,
                sketch: (0..sk.len()).map(|k| sk.value(k).to_string()).collect(),
                length: len.value(i),
                dataset_from_index: from.value(i),
                dataset_to_index: to.value(i),
                t_start_ns: t0.value(i),
                t_end_ns: t1.value(i),
            });
        }
    }
    Ok(out)
}
