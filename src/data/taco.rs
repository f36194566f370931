//! TACO's view of a trajectory dataset (a directory with frames.parquet and episodes.parquet):
//! one demonstration per episode with its sketch as sub-task indices, and — where the frames
//! carry a `subtask_index` column (the sketch position per frame) — the ground-truth
//! segmentation. Sub-tasks are indexed by name, sorted, unless a trained model fixes them.

use crate::data::taco_model::Manifest;
use arrow::array::AsArray;
use arrow::datatypes::{DataType, Int64Type};
use lfdpipe_algo::taco::{Demo, Segmentation};
use lfdpipe_pipeline::StageError;
use lfdpipe_pipeline::StageResultExt;
use lfdpipe_table::Dataset as TableDataset;
use lfdpipe_table::Segments;
use std::collections::BTreeSet;
use std::path::Path;

pub struct Dataset {
    pub demos: Vec<Demo>,
    /// Per demonstration, the ground-truth sketch position of every frame.
    pub truth: Option<Vec<Vec<usize>>>,
    pub episode_index: Vec<i64>,
    pub frame_index: Vec<Vec<i64>>,
    /// Sub-task names; a sketch entry k names `subtasks[k]`.
    pub subtasks: Vec<String>,
    pub state_names: Vec<String>,
    pub action_names: Vec<String>,
}

/// Demonstrations and, where known, their ground-truth segmentations.
pub type Subset = (Vec<Demo>, Option<Vec<Vec<usize>>>);

impl Dataset {
    /// The first `n` demonstrations (all when `n` is None); an error naming the dataset if it
    /// has fewer.
    pub fn take(&self, n: Option<usize>, what: &str) -> Result<Subset, String> {
        let n = n.unwrap_or(self.demos.len());
        if n > self.demos.len() || n == 0 {
            return Err(format!(
                "{what} has {} episodes; asked for {n} (param `episodes`)",
                self.demos.len()
            ));
        }
        Ok((self.demos[..n].to_vec(), self.truth.as_ref().map(|t| t[..n].to_vec())))
    }
}

impl Dataset {
    /// The segments rows of the first `decoded.len()` demonstrations: per frame, the decoded
    /// sub-task, its sketch position and its probability.
    pub fn segments(&self, decoded: &[Segmentation]) -> Segments {
        let mut out = Segments::default();
        for (i, seg) in decoded.iter().enumerate() {
            for (t, (&l, &p)) in seg.positions.iter().zip(&seg.probability).enumerate() {
                out.episode_index.push(self.episode_index[i]);
                out.frame_index.push(self.frame_index[i][t]);
                out.subtask.push(self.subtasks[self.demos[i].sketch[l]].clone());
                out.sketch_position.push(l as i64);
                out.posterior.push(p);
            }
        }
        out
    }
}

/// Read the dataset in `dir` for the trained model `manifest` describes, its sketches indexed by
/// the model's sub-tasks. Every problem is a refusal (the dataset must change, or the model):
/// tables that do not read, sketches naming a sub-task the model lacks, and state or action
/// columns that differ from the model's in size or names, each named.
pub fn load_for_model(dir: &Path, manifest: &Manifest, model_dir: &Path) -> Result<Dataset, StageError> {
    let data = load(dir, Some(&manifest.subtasks)).map_err(StageError::refusal)?;
    for (what, model, dataset) in [
        ("state", &manifest.state_names, &data.state_names),
        ("action", &manifest.action_names, &data.action_names),
    ] {
        let difference = if model.len() != dataset.len() {
            format!(
                "the model takes {} {what} values [{}], the dataset has {} [{}]",
                model.len(),
                model.join(", "),
                dataset.len(),
                dataset.join(", ")
            )
        } else if model != dataset {
            format!(
                "{what} names differ: model has [{}], dataset has [{}]",
                model.join(", "),
                dataset.join(", ")
            )
        } else {
            continue;
        };
        return Err(StageError::new(format!(
            "{} does not fit the model in {}: {difference}",
            dir.display(),
            model_dir.display()
        ))
        .refusal());
    }
    Ok(data)
}

/// Read the dataset in `dir`. With `subtasks`, sketches must use those names (a trained
/// model's); otherwise the names found, sorted, become the sub-tasks.
pub fn load(dir: &Path, subtasks: Option<&[String]>) -> Result<Dataset, StageError> {
    let dataset = TableDataset::open(dir).stage_err()?;
    let (frames, episodes) = (&dataset.frames, &dataset.episodes);
    let (frames_path, episodes_path) = (&dataset.frames_path, &dataset.episodes_path);
    let names: Vec<String> = match subtasks {
        Some(s) => {
            let unknown: BTreeSet<&String> = episodes
                .iter()
                .flat_map(|e| &e.sketch)
                .filter(|n| !s.contains(n))
                .collect();
            if !unknown.is_empty() {
                let unknown: Vec<&str> = unknown.iter().map(|n| n.as_str()).collect();
                return Err(StageError::new(format!(
                    "{}: the sketches name sub-task(s) {} that the model has no sub-policy for; the model's are {}",
                    episodes_path.display(),
                    unknown.join(", "),
                    s.join(", ")
                ))
                .refusal());
            }
            s.to_vec()
        }
        None => {
            let found: BTreeSet<&String> = episodes.iter().flat_map(|e| &e.sketch).collect();
            found.into_iter().cloned().collect()
        }
    };
    if names.is_empty() {
        return Err(format!(
            "{}: no episode has a sketch; TACO needs each episode's ordered sub-tasks (the map's [episode] sketch)",
            episodes_path.display()
        )
        .into());
    }
    let subtask_index = match frames.column("subtask_index") {
        Some(col) => {
            let ints = arrow::compute::cast(col, &DataType::Int64).map_err(|e| {
                StageError::caused_by(e)
                    .context("column subtask_index")
                    .with_file(frames_path)
            })?;
            Some(ints.as_primitive::<Int64Type>().values().to_vec())
        }
        None => None,
    };
    let (d, a) = (frames.state_names.len(), frames.action_names.len());
    let mut data = Dataset {
        demos: Vec::with_capacity(episodes.len()),
        truth: subtask_index.as_ref().map(|_| Vec::with_capacity(episodes.len())),
        episode_index: Vec::with_capacity(episodes.len()),
        frame_index: Vec::with_capacity(episodes.len()),
        subtasks: names.clone(),
        state_names: frames.state_names.clone(),
        action_names: frames.action_names.clone(),
    };
    for ep in episodes {
        let where_ = || format!("{} episode {}", episodes_path.display(), ep.episode_index);
        let sketch = ep
            .sketch
            .iter()
            .map(|s| {
                names.iter().position(|n| n == s).ok_or_else(|| {
                    format!(
                        "{}: sub-task `{s}` is not one of the model's: {}",
                        where_(),
                        names.join(", ")
                    )
                })
            })
            .collect::<Result<Vec<usize>, String>>()?;
        if sketch.is_empty() {
            return Err(format!("{}: empty sketch; every training episode needs one", where_()).into());
        }
        let rows = dataset.frames_of(ep).stage_err()?;
        let (from, to) = (rows.start, rows.end);
        if to - from < sketch.len() {
            return Err(format!(
                "{}: {} frames cannot cover a sketch of {} sub-tasks",
                where_(),
                to - from,
                sketch.len()
            )
            .into());
        }
        if let (Some(truth), Some(index)) = (data.truth.as_mut(), &subtask_index) {
            let path: Vec<usize> = index[from..to].iter().map(|&i| i.max(0) as usize).collect();
            lfdpipe_algo::taco::path_posteriors(&path, sketch.len())
                .map_err(|e| format!("{}: column subtask_index: {e}", where_()))?;
            truth.push(path);
        }
        data.demos.push(Demo {
            states: frames.state[from * d..to * d].to_vec(),
            actions: frames.action[from * a..to * a].to_vec(),
            sketch,
        });
        data.episode_index.push(ep.episode_index);
        data.frame_index.push(frames.frame_index[from..to].to_vec());
    }
    Ok(data)
}
