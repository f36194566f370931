//! Behaviour cloning's tables and files: a trajectory dataset's frames as rows of the inputs
//! the user names (`observation.state` and other numeric frame columns) and the action; the
//! predictions and features tables; and a model directory (`model.json` plus the regressor's
//! files) written and read back.

use std::path::Path;
use std::sync::Arc;

use arrow::array::{ArrayRef, FixedSizeListArray, Float32Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema};
use lfdpipe_algo::cloning::Model;
use lfdpipe_pipeline::{StageError, StageResultExt};
use lfdpipe_table::Dataset;
use serde_json::Value;

use crate::experiments::bc::{Frames, Input, Shape};

use super::columns;
pub use super::columns::{NOT_INPUTS, STATE};
/// What model.json's `format` says.
pub const FORMAT: &str = "lfdpipe-bc";
/// model.json's layout version.
pub const VERSION: u64 = 1;

/// Reads the dataset in `dir` (frames.parquet + episodes.parquet) as rows of `inputs` (frame
/// column names) and the action, episode by episode in the episodes table's order.
pub fn read(dir: &Path, inputs: &[String]) -> Result<(Shape, Frames), StageError> {
    // Not a dataset directory: the dep is wrong, a refusal (exit 2).
    let ds = Dataset::open(dir).stage_err().map_err(StageError::refusal)?;
    let f = &ds.frames;
    let file = &ds.frames_path;
    let mut columns: Vec<(Input, Vec<f32>)> = Vec::with_capacity(inputs.len());
    for name in inputs {
        // A column that is not there, or not numbers, cannot be learned from: refused (exit 2).
        columns.push(
            input_column(f, name)
                .map_err(|e| StageError::new(e).refusal())
                .in_file(file)?,
        );
    }
    let width: usize = columns.iter().map(|(i, _)| i.size()).sum();
    let m = f.action_names.len();
    let mut data = Frames {
        width,
        outputs: m,
        ..Frames::default()
    };
    for ep in &ds.episodes {
        let rows = ds.frames_of(ep).stage_err()?;
        data.episodes.push(ep.episode_index);
        data.lengths.push(rows.len());
        for r in rows {
            for (input, values) in &columns {
                let k = input.size();
                data.x.extend_from_slice(&values[r * k..(r + 1) * k]);
            }
            data.y.extend_from_slice(f.action_of(r));
            data.episode_index.push(f.episode_index[r]);
            data.frame_index.push(f.frame_index[r]);
        }
    }
    if data.lengths.is_empty() {
        return Err(StageError::new(format!("{}: no episodes", ds.episodes_path.display())));
    }
    let shape = Shape {
        fps: f.fps,
        state_names: f.state_names.clone(),
        action_names: f.action_names.clone(),
        inputs: columns.into_iter().map(|(i, _)| i).collect(),
    };
    Ok((shape, data))
}

/// One input column's elements per frame (`len × size`), f32.
fn input_column(f: &lfdpipe_table::Frames, name: &str) -> Result<(Input, Vec<f32>), String> {
    let c = columns::numeric_column(f, name, "input column", "inputs (param `inputs`)")?;
    Ok((
        Input {
            column: name.into(),
            names: c.names,
        },
        c.values,
    ))
}

/// A fixed-size float32 list column named `name` with its element names, as the frames' action.
fn vector(name: &str, values: &[f32], names: &[String]) -> Result<(Field, ArrayRef), StageError> {
    let field = lfdpipe_table::tables::named_vector_field(name, names);
    let item = Arc::new(Field::new("item", DataType::Float32, false));
    let array = FixedSizeListArray::try_new(
        item,
        names.len() as i32,
        Arc::new(Float32Array::from(values.to_vec())),
        None,
    )
    .stage_err()?;
    Ok((field, Arc::new(array)))
}

/// predictions.parquet: split, episode_index, frame_index, action, action_pred (fixed-size
/// float32 lists named like the frames' action), one row per frame.
pub fn write_predictions(
    path: &Path,
    split: &[&str],
    data: &Frames,
    action_names: &[String],
    predictions: &[f32],
    meta: &[(String, String)],
) -> Result<(), StageError> {
    let (action_field, action) = vector("action", &data.y, action_names)?;
    let (pred_field, pred) = vector("action_pred", predictions, action_names)?;
    let schema = Arc::new(Schema::new(vec![
        Field::new("split", DataType::Utf8, false),
        Field::new("episode_index", DataType::Int64, false),
        Field::new("frame_index", DataType::Int64, false),
        action_field,
        pred_field,
    ]));
    let columns: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from(split.to_vec())),
        Arc::new(Int64Array::from(data.episode_index.clone())),
        Arc::new(Int64Array::from(data.frame_index.clone())),
        action,
        pred,
    ];
    let batch = RecordBatch::try_new(schema.clone(), columns).stage_err()?;
    let mut metadata = vec![("lfdpipe.table".to_string(), "\"bc_predictions\"".to_string())];
    metadata.extend(meta.iter().cloned());
    lfdpipe_table::write_parquet(path, schema, &[batch], &metadata).stage_err()
}

/// features.parquet: split, episode_index, frame_index, x_0…x_{n−1} (the windowed inputs, as
/// fitted: un-normalised float32), y_0…y_{m−1} (the action), with the file metadata
/// `bc.params` (every param, JSON), `bc.inputs` (the x columns' names, JSON) and `bc.targets`
/// (the y columns' names: the action's, JSON).
#[allow(clippy::too_many_arguments)]
pub fn write_features(
    path: &Path,
    split: &[&str],
    data: &Frames,
    x: &[f32],
    x_names: &[String],
    action_names: &[String],
    params_json: &str,
) -> Result<(), StageError> {
    let (n, w, m) = (data.episode_index.len(), x_names.len(), data.outputs);
    let mut fields = vec![
        Field::new("split", DataType::Utf8, false),
        Field::new("episode_index", DataType::Int64, false),
        Field::new("frame_index", DataType::Int64, false),
    ];
    let mut columns: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from(split.to_vec())),
        Arc::new(Int64Array::from(data.episode_index.clone())),
        Arc::new(Int64Array::from(data.frame_index.clone())),
    ];
    for j in 0..w {
        fields.push(Field::new(format!("x_{j}"), DataType::Float32, false));
        columns.push(Arc::new(Float32Array::from_iter_values((0..n).map(|i| x[i * w + j]))));
    }
    for j in 0..m {
        fields.push(Field::new(format!("y_{j}"), DataType::Float32, false));
        columns.push(Arc::new(Float32Array::from_iter_values(
            (0..n).map(|i| data.y[i * m + j]),
        )));
    }
    let schema = Arc::new(Schema::new(fields));
    let batch = RecordBatch::try_new(schema.clone(), columns).stage_err()?;
    let meta = vec![
        ("lfdpipe.table".to_string(), "\"bc_features\"".to_string()),
        ("bc.params".to_string(), params_json.to_string()),
        ("bc.inputs".to_string(), serde_json::json!(x_names).to_string()),
        ("bc.targets".to_string(), serde_json::json!(action_names).to_string()),
    ];
    lfdpipe_table::write_parquet(path, schema, &[batch], &meta).stage_err()
}

/// Writes `model.json` (`header`, pretty) and the regressor's `files` into `dir`, each atomically.
pub fn write_model(dir: &Path, header: &Value, files: &[(String, Vec<u8>)]) -> Result<(), StageError> {
    std::fs::create_dir_all(dir).in_file(dir)?;
    for (name, bytes) in files {
        let path = dir.join(name);
        lfdpipe_fsx::write_atomic(&path, bytes).in_file(&path)?;
    }
    let path = dir.join("model.json");
    let text = serde_json::to_string_pretty(header).stage_err()? + "\n";
    lfdpipe_fsx::write_atomic(&path, text.as_bytes()).in_file(&path)
}

/// A model directory read back: model.json and the model its `network` section and files give.
pub struct ModelDir {
    pub json: Value,
    pub shape: Shape,
    pub history: usize,
    pub model: Model,
}

/// Reads the model directory `dir` that a bc stage wrote.
pub fn read_model(dir: &Path) -> Result<ModelDir, StageError> {
    let path = dir.join("model.json");
    if !path.is_file() {
        return Err(StageError::new(format!(
            "{}: not found; MODEL_DIR must be the out directory of a `bc` stage (or of a `taco` stage: manifest.json)",
            path.display()
        )));
    }
    let text = std::fs::read_to_string(&path).in_file(&path)?;
    let json: Value = serde_json::from_str(&text).in_file(&path)?;
    let bad = |what: &str| StageError::new(format!("{}: {what}", path.display()));
    if json["format"].as_str() != Some(FORMAT) {
        return Err(bad(&format!(
            "not a behaviour-cloning model (`format` is not \"{FORMAT}\")"
        )));
    }
    if json["version"].as_u64() != Some(VERSION) {
        return Err(bad(&format!(
            "model.json version {} is not {VERSION}, the one this lfdpipe reads",
            json["version"]
        )));
    }
    let names = |k: &str| -> Result<Vec<String>, StageError> {
        json[k]
            .as_array()
            .and_then(|a| a.iter().map(|v| v.as_str().map(str::to_string)).collect())
            .ok_or_else(|| bad(&format!("`{k}` is not a list of names")))
    };
    let inputs = json["inputs"]
        .as_array()
        .ok_or_else(|| bad("`inputs` is not a list"))?
        .iter()
        .map(|i| {
            let column = i["column"]
                .as_str()
                .ok_or_else(|| bad("an input without `column`"))?
                .to_string();
            let names: Option<Vec<String>> = i["names"]
                .as_array()
                .and_then(|a| a.iter().map(|v| v.as_str().map(str::to_string)).collect());
            let names = names.ok_or_else(|| bad("an input without `names`"))?;
            Ok(Input {
                column,
                names: i["vector"].as_bool().unwrap_or(true).then_some(names),
            })
        })
        .collect::<Result<Vec<_>, StageError>>()?;
    let shape = Shape {
        fps: json["fps"].as_f64().ok_or_else(|| bad("`fps` is not a number"))?,
        state_names: names("state_names")?,
        action_names: names("action_names")?,
        inputs,
    };
    let history = json["history"]
        .as_u64()
        .filter(|h| *h > 0)
        .ok_or_else(|| bad("`history` is not a positive integer"))? as usize;
    let model = Model::from_parts(&json["network"], &mut |name| {
        std::fs::read(dir.join(name))
            .map_err(|e| lfdpipe_algo::AlgoError::weights(format!("{}: {e}", dir.join(name).display())))
    })
    .in_file(&path)?;
    Ok(ModelDir {
        json,
        shape,
        history,
        model,
    })
}
