//! Behaviour cloning on any trajectory dataset as a protocol: per-frame inputs (the columns the
//! user names) → history windows within each episode → a split by episode → a regressor fitted
//! on the training episodes (`lfdpipe_algo::cloning`) → the action predicted for every frame of
//! every episode → MSE, MAE and R² per split and action element.
//!
//! Prediction has one path, [`predict`], taken by the training protocol too: the fitted model is
//! saved to its parts (header + files), loaded back, and only the loaded model predicts. A model
//! read from its files later (`lfdpipe predict`) is the same model and predicts the same bits.

use super::error::{ExperimentError, Result};
use lfdpipe_algo::cloning::{fit, scores, split_episodes, windows, CurvePoint, FitConfig, Model, Rows, Score};
use lfdpipe_algo::cloning::{Files, Split, SplitPlan};
use serde_json::{json, Value};

/// One input column: its name, and one name per element (the state's names for
/// `observation.state`, the field's `names` metadata, or `column[i]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Input {
    pub column: String,
    /// `Some(names)` for a vector column, `None` for a scalar one.
    pub names: Option<Vec<String>>,
}

impl Input {
    pub fn size(&self) -> usize {
        self.names.as_ref().map_or(1, Vec::len)
    }

    /// The per-frame names of its elements as x columns are named: `column[i]`, or `column`.
    pub fn element_keys(&self) -> Vec<String> {
        match &self.names {
            Some(n) => (0..n.len()).map(|i| format!("{}[{i}]", self.column)).collect(),
            None => vec![self.column.clone()],
        }
    }
}

/// What a dataset is, as far as a model cares: rate, state and action names, input columns.
#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    pub fps: f64,
    pub state_names: Vec<String>,
    pub action_names: Vec<String>,
    pub inputs: Vec<Input>,
}

/// A dataset's frames as rows: episodes in order, `x` the per-frame inputs (`width` values, the
/// inputs' elements in order), `y` the actions.
#[derive(Debug, Clone, Default)]
pub struct Frames {
    pub x: Vec<f32>,
    pub width: usize,
    pub y: Vec<f32>,
    pub outputs: usize,
    /// Episode indices, in order, and their frame counts.
    pub episodes: Vec<i64>,
    pub lengths: Vec<usize>,
    /// Per row.
    pub episode_index: Vec<i64>,
    pub frame_index: Vec<i64>,
}

/// The protocol's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub fit: FitConfig,
    /// T: frames per window (1: the current frame only).
    pub history: usize,
    pub split: SplitPlan,
}

/// One row of the metrics: a split, an action element (or "all"), its scores.
#[derive(Debug, Clone, PartialEq)]
pub struct ScoreRow {
    pub split: String,
    pub element: String,
    pub score: Score,
}

/// What [`train`] returns.
pub struct Outcome {
    /// The model as loaded back from `header` and `files`: what predicted.
    pub model: Model,
    /// The regressor's header (`Model::to_parts`) and files.
    pub header: Value,
    pub files: Files,
    /// The split of each episode, in order.
    pub splits: Vec<Split>,
    /// The split of each row.
    pub row_split: Vec<Split>,
    /// The windowed, un-normalised inputs of every row (`history × width` each).
    pub x: Vec<f32>,
    pub predictions: Vec<f32>,
    pub scores: Vec<ScoreRow>,
    pub curve: Vec<CurvePoint>,
    /// The epoch (or boosting iteration) whose weights the model keeps.
    pub kept: usize,
}

/// The rows of the episodes `keep` marks.
fn select(x: &[f32], width: usize, y: &[f32], m: usize, lengths: &[usize], keep: &[bool]) -> Owned {
    let mut out = Owned {
        width,
        outputs: m,
        ..Owned::default()
    };
    let mut row = 0;
    for (&len, &k) in lengths.iter().zip(keep) {
        if k {
            out.x.extend_from_slice(&x[row * width..(row + len) * width]);
            out.y.extend_from_slice(&y[row * m..(row + len) * m]);
            out.lengths.push(len);
        }
        row += len;
    }
    out
}

#[derive(Debug, Default)]
struct Owned {
    x: Vec<f32>,
    width: usize,
    y: Vec<f32>,
    outputs: usize,
    lengths: Vec<usize>,
}

impl Owned {
    fn rows(&self) -> Rows<'_> {
        Rows {
            x: &self.x,
            width: self.width,
            y: &self.y,
            outputs: self.outputs,
            lengths: &self.lengths,
        }
    }
}

/// `model` saved to its parts and loaded back.
fn round_trip(model: &Model) -> Result<(Model, Value, Files)> {
    let (header, files) = model.to_parts()?;
    let text = header.to_string();
    let parsed: Value = serde_json::from_str(&text)
        .map_err(|e| ExperimentError::input(format!("the model's header does not read back: {e}")))?;
    let loaded = Model::from_parts(&parsed, &mut |name| {
        files
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, b)| b.clone())
            .ok_or_else(|| lfdpipe_algo::AlgoError::weights(format!("no file {name}")))
    })?;
    Ok((loaded, parsed, files))
}

/// Trains on `data` as `settings` say; `progress` sees each point of the learning curve.
pub fn train(data: &Frames, settings: &Settings, progress: &mut dyn FnMut(&CurvePoint)) -> Result<Outcome> {
    if data.lengths.is_empty() {
        return Err(ExperimentError::input("the dataset has no episodes"));
    }
    let splits = split_episodes(&data.episodes, &settings.split)?;
    let x = windows(&data.x, data.width, &data.lengths, settings.history)?;
    let width = data.width * settings.history;
    let m = data.outputs;
    let part = |s: Split| {
        let keep: Vec<bool> = splits.iter().map(|x| *x == s).collect();
        select(&x, width, &data.y, m, &data.lengths, &keep)
    };
    let (train_rows, val_rows) = (part(Split::Train), part(Split::Validation));
    let validation = (!val_rows.lengths.is_empty()).then(|| val_rows.rows());
    let fitted = fit(&train_rows.rows(), validation.as_ref(), &settings.fit, progress)?;
    let (model, header, files) = round_trip(&fitted.model)?;
    let predictions = predict_windowed(&model, &x, width, &data.lengths)?;
    let row_split: Vec<Split> = splits
        .iter()
        .zip(&data.lengths)
        .flat_map(|(&s, &len)| std::iter::repeat_n(s, len))
        .collect();
    Ok(Outcome {
        scores: score_rows(
            &predictions,
            &data.y,
            m,
            &row_split,
            &[Split::Train, Split::Validation, Split::Test],
        ),
        model,
        header,
        files,
        splits,
        row_split,
        x,
        predictions,
        curve: fitted.curve,
        kept: fitted.kept,
    })
}

fn predict_windowed(model: &Model, x: &[f32], width: usize, lengths: &[usize]) -> Result<Vec<f32>> {
    Ok(model.predict(&Rows {
        x,
        width,
        y: &[],
        outputs: model.outputs(),
        lengths,
    })?)
}

/// The model's action for every row of `data`, with `history` frames per window: the windowed
/// inputs and the predictions.
pub fn predict(model: &Model, data: &Frames, history: usize) -> Result<(Vec<f32>, Vec<f32>)> {
    let x = windows(&data.x, data.width, &data.lengths, history)?;
    let p = predict_windowed(model, &x, data.width * history, &data.lengths)?;
    Ok((x, p))
}

/// Per split (of `which`, those with rows): one row per action element (`element` = its index,
/// named by the caller) and one for all of them.
pub fn score_rows(pred: &[f32], y: &[f32], outputs: usize, row_split: &[Split], which: &[Split]) -> Vec<ScoreRow> {
    let mut out = Vec::new();
    for &s in which {
        let keep: Vec<bool> = row_split.iter().map(|r| *r == s).collect();
        out.extend(split_scores(pred, y, outputs, &keep, s.name()));
    }
    out
}

/// The scores of the rows `keep` marks, named `split`; element j is named `"j"` (the stage
/// puts the action's names in).
pub fn split_scores(pred: &[f32], y: &[f32], outputs: usize, keep: &[bool], split: &str) -> Vec<ScoreRow> {
    let Some((per, all)) = scores(pred, y, outputs, keep) else {
        return Vec::new();
    };
    let mut out: Vec<ScoreRow> = per
        .into_iter()
        .enumerate()
        .map(|(j, score)| ScoreRow {
            split: split.to_string(),
            element: j.to_string(),
            score,
        })
        .collect();
    out.push(ScoreRow {
        split: split.to_string(),
        element: "all".into(),
        score: all,
    });
    out
}

/// Why a dataset does not fit a model, or `Ok`: fps, state and action names and sizes, and the
/// input columns must be the model's.
pub fn check_compatible(model: &Shape, dataset: &Shape) -> Result<()> {
    let list = |v: &[String]| format!("[{}]", v.join(", "));
    for (what, a, b) in [
        ("state", &model.state_names, &dataset.state_names),
        ("action", &model.action_names, &dataset.action_names),
    ] {
        if a.len() != b.len() {
            return Err(ExperimentError::input(format!(
                "{what} sizes differ: model has {} elements {}, dataset has {} {}",
                a.len(),
                list(a),
                b.len(),
                list(b)
            )));
        }
        if a != b {
            return Err(ExperimentError::input(format!(
                "{what} names differ: model has {}, dataset has {}",
                list(a),
                list(b)
            )));
        }
    }
    if (model.fps - dataset.fps).abs() > 1e-9 * model.fps.abs().max(1.0) {
        return Err(ExperimentError::input(format!(
            "fps differs: model was trained at {} fps, dataset has {} fps (history windows count frames)",
            model.fps, dataset.fps
        )));
    }
    for (a, b) in model.inputs.iter().zip(&dataset.inputs) {
        if a.size() != b.size() {
            return Err(ExperimentError::input(format!(
                "input `{}` sizes differ: model has {} elements, dataset has {}",
                a.column,
                a.size(),
                b.size()
            )));
        }
    }
    Ok(())
}

/// The JSON of a [`Shape`]'s inputs, as model.json stores them.
pub fn inputs_json(inputs: &[Input]) -> Value {
    Value::Array(
        inputs
            .iter()
            .map(|i| {
                json!({
                    "column": i.column,
                    "size": i.size(),
                    "names": i.names.clone().unwrap_or_else(|| vec![i.column.clone()]),
                    "vector": i.names.is_some(),
                })
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape() -> Shape {
        Shape {
            fps: 10.0,
            state_names: vec!["x".into(), "y".into(), "yaw".into()],
            action_names: vec!["v".into(), "w".into()],
            inputs: vec![Input {
                column: "observation.state".into(),
                names: Some(vec!["x".into(), "y".into(), "yaw".into()]),
            }],
        }
    }

    #[test]
    fn a_dataset_that_differs_is_refused_naming_the_difference() {
        let model = shape();
        check_compatible(&model, &shape()).unwrap();
        let mut d = shape();
        d.state_names[2] = "theta".into();
        assert_eq!(
            check_compatible(&model, &d).unwrap_err().to_string(),
            "state names differ: model has [x, y, yaw], dataset has [x, y, theta]"
        );
        let mut d = shape();
        d.action_names.pop();
        assert!(check_compatible(&model, &d)
            .unwrap_err()
            .to_string()
            .starts_with("action sizes differ"));
        let mut d = shape();
        d.fps = 20.0;
        assert!(check_compatible(&model, &d)
            .unwrap_err()
            .to_string()
            .contains("fps differs"));
    }
}
