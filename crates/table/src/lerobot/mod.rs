//! LeRobot v3.0 datasets (what lerobot 0.4.4's `LeRobotDataset` writes and loads): a trajectory
//! dataset exported into one ([`export`]), and one read back as frames and episodes
//! ([`read`]). The layout, field by field, follows lerobot's own writer:
//!
//! ```text
//! meta/info.json                               codebase_version, fps, features, totals, paths
//! meta/stats.json                              per feature: min, max, mean, std, count, q01…q99
//! meta/tasks.parquet                           task_index, indexed by the task's text (pandas)
//! meta/subtasks.parquet                        subtask_index, indexed by the sub-task's name
//! meta/episodes/chunk-000/file-000.parquet     per episode: tasks, length, data file, indices, stats/…
//! data/chunk-000/file-000.parquet              the frames, one row group per episode
//! ```

pub mod export;
pub mod read;
pub mod stats;

use serde_json::{json, Value};
use std::path::Path;

pub const CODEBASE_VERSION: &str = "v3.0";
pub const INFO_PATH: &str = "meta/info.json";
pub const STATS_PATH: &str = "meta/stats.json";
pub const TASKS_PATH: &str = "meta/tasks.parquet";
pub const SUBTASKS_PATH: &str = "meta/subtasks.parquet";
pub const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
pub const EPISODES_DIR: &str = "meta/episodes";
/// lerobot's defaults: files per chunk, and the sizes at which a data or video file rolls over.
pub const CHUNKS_SIZE: usize = 1000;
pub const DATA_FILES_SIZE_IN_MB: u64 = 100;
pub const VIDEO_FILES_SIZE_IN_MB: u64 = 200;

/// Whether `dir` holds a LeRobot dataset (its meta/info.json).
pub fn is_lerobot_dir(dir: &Path) -> bool {
    dir.join(INFO_PATH).is_file()
}

/// `chunk-XXX/file-YYY` of a file index (lerobot's `CHUNK_FILE_PATTERN`).
pub fn chunk_file(chunk: usize, file: usize) -> String {
    format!("chunk-{chunk:03}/file-{file:03}")
}

/// The next (chunk, file) after `(chunk, file)`: a chunk holds [`CHUNKS_SIZE`] files.
pub fn next_file(chunk: usize, file: usize) -> (usize, usize) {
    if file + 1 == CHUNKS_SIZE {
        (chunk + 1, 0)
    } else {
        (chunk, file + 1)
    }
}

/// One entry of info.json's `features`.
#[derive(Debug, Clone, PartialEq)]
pub struct Feature {
    pub name: String,
    /// numpy's dtype name: float32, float64, int64, string.
    pub dtype: &'static str,
    pub shape: usize,
    pub names: Option<Vec<String>>,
}

impl Feature {
    pub fn json(&self) -> Value {
        json!({"dtype": self.dtype, "shape": [self.shape], "names": self.names})
    }

    /// The `datasets` feature of the column (the `huggingface` schema metadata lerobot writes).
    pub fn hf_json(&self) -> Value {
        let value = json!({"dtype": self.dtype, "_type": "Value"});
        // lerobot stores every shape-(1,) feature as a scalar column, named or not.
        if self.shape == 1 {
            value
        } else {
            json!({"feature": value, "length": self.shape, "_type": "List"})
        }
    }
}

/// What `lfdpipe inspect` shows of a LeRobot dataset: info.json's description and what the
/// files hold (episodes and frames as read, tasks).
#[derive(Debug, Clone)]
pub struct Summary {
    pub codebase_version: String,
    pub robot_type: Option<String>,
    pub fps: f64,
    pub episodes: usize,
    pub frames: usize,
    pub tasks: Vec<String>,
    /// (name, dtype, shape) per feature.
    pub features: Vec<(String, String, Vec<u64>)>,
}

/// Reads the LeRobot dataset in `dir` and describes it.
pub fn summary(dir: &Path) -> Result<Summary, crate::TableError> {
    let info_path = dir.join(INFO_PATH);
    let text = std::fs::read_to_string(&info_path).map_err(|source| crate::TableError::Io {
        path: info_path.clone(),
        source,
    })?;
    let info: Value = serde_json::from_str(&text).map_err(|e| crate::TableError::Invalid {
        path: info_path.clone(),
        message: e.to_string(),
    })?;
    let (frames, episodes) = read::read(dir)?;
    let mut tasks: Vec<String> = Vec::new();
    for e in &episodes {
        let t = export::task_of(e);
        if !tasks.contains(&t) {
            tasks.push(t);
        }
    }
    let features = info["features"]
        .as_object()
        .map(|m| {
            m.iter()
                .map(|(k, v)| {
                    let shape = v["shape"]
                        .as_array()
                        .map(|a| a.iter().filter_map(Value::as_u64).collect())
                        .unwrap_or_default();
                    (k.clone(), v["dtype"].as_str().unwrap_or("").to_string(), shape)
                })
                .collect()
        })
        .unwrap_or_default();
    Ok(Summary {
        codebase_version: info["codebase_version"].as_str().unwrap_or("").to_string(),
        robot_type: info["robot_type"].as_str().map(str::to_string),
        fps: frames.fps,
        episodes: episodes.len(),
        frames: frames.len(),
        tasks,
        features,
    })
}
