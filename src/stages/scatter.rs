//! `kind = "scatter"`: predicted against demonstrated outputs (thesis Fig 5.5), one row of
//! panels per method and one column per output (v, ω), with the y = x diagonal, as PNG and/or
//! SVG.
//!
//! Each dep is a predictions table (`split`, and per output `o` the columns `o` and `o_pred`, as
//! the gbr and dbsoc stages write) or a stage's out directory holding `predictions.parquet`.
//! A method's label is the `methods` param's entry for its dep, else the first `method` of the
//! `metrics.parquet` beside the predictions, else the directory's name. Only the rows of the
//! `split` param are drawn (default "test"; "all" draws every row); `max_points` thins each panel
//! to at most that many points by an even stride (deterministic; 0 keeps all). A method whose
//! `training.parquet` lies beside its predictions (a dbsoc out directory) has its epochs in its
//! panels' titles, and is called a smoke test below [`SMOKE_EPOCHS`](crate::report::scatter::SMOKE_EPOCHS).

use super::params::Params;
use crate::report::scatter::{trained_label, write_scatter, ScatterPanel};
use arrow::array::{Array, AsArray};
use arrow::datatypes::{DataType, Float64Type};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::read_parquet;
use lfdpipe_table::MetricsTable;
use std::path::{Path, PathBuf};

pub struct Scatter;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("methods", T::Texts, D::Described("per dep: the method of the metrics.parquet beside it, else its directory's name"), "the methods' labels, one per dep, in order"),
    ParamDecl::new("outputs", T::Texts, D::Value("[\"v\", \"w\"]"), "the output columns drawn: a panel per output `o`, `o_pred` against `o`"),
    ParamDecl::new("split", T::Text, D::Value("\"test\""), "the rows drawn: a `split` value (\"test\", \"train\") or \"all\""),
    ParamDecl::new("max_points", T::Int, D::Value("0"), "thin each panel to at most this many points by an even stride; 0 keeps all"),
    ParamDecl::new("title", T::Text, D::Value("\"\""), "the figure's title, in front of each panel's"),
];

#[derive(Debug)]
pub(super) struct ScatterConfig {
    methods: Vec<String>,
    outputs: Vec<String>,
    split: String,
    max_points: usize,
    title: String,
}

impl ScatterConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "scatter", PARAMS)?;
        let outputs = p.strings("outputs", &["v", "w"])?;
        if outputs.is_empty() {
            return Err("param `outputs` is empty: the output columns to draw, e.g. outputs = [\"v\", \"w\"]".into());
        }
        Ok(ScatterConfig {
            methods: p.strings("methods", &[])?,
            outputs,
            split: p.string("split", Some("test"))?,
            max_points: p.usize("max_points", 0)?,
            title: p.string("title", Some(""))?,
        })
    }
}

/// The predictions file of a dep: the file itself, or `predictions.parquet` in a directory.
fn predictions_path(dep: &Path) -> PathBuf {
    if dep.is_dir() {
        dep.join("predictions.parquet")
    } else {
        dep.to_path_buf()
    }
}

/// The label of a method with no `methods` entry: the metrics table's first method beside the
/// predictions, else the directory's name.
fn default_label(predictions: &Path) -> String {
    let dir = predictions.parent().unwrap_or(Path::new("."));
    let from_metrics = MetricsTable::read(&dir.join("metrics.parquet"))
        .ok()
        .and_then(|t| t.text("method").ok().and_then(|m| m.first().cloned()));
    from_metrics.unwrap_or_else(|| {
        dir.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    })
}

/// How many epochs the model of these predictions trained, if the stage that wrote them says:
/// the rows of the `training.parquet` beside them (one per epoch, as the dbsoc stage writes).
fn epochs_beside(predictions: &Path) -> Option<usize> {
    let dir = predictions.parent()?;
    MetricsTable::read(&dir.join("training.parquet")).ok().map(|t| t.rows)
}

/// How an output column is named on the figure (the thesis writes ω for the angular velocity).
fn display(output: &str) -> &str {
    match output {
        "w" => "ω",
        o => o,
    }
}

/// One panel per output: the (demonstrated, predicted) pairs of the chosen split.
fn read_panels(path: &Path, label: &str, s: &ScatterConfig) -> Result<Vec<ScatterPanel>, StageError> {
    let at = |e: String| format!("{}: {e}", path.display());
    let table = read_parquet(path).stage_err()?;
    let batch = table.concat().stage_err()?;
    let column = |name: &str| {
        batch.column_by_name(name).ok_or_else(|| {
            let have: Vec<String> = batch.schema().fields().iter().map(|f| f.name().clone()).collect();
            at(format!(
                "no column `{name}`; a predictions table has split and, per output, `o` and `o_pred` (it has {})",
                have.join(", ")
            ))
        })
    };
    let floats = |name: &str| -> Result<Vec<Option<f64>>, StageError> {
        let c = column(name)?;
        if !c.data_type().is_numeric() {
            return Err(at(format!("column `{name}` is {}, not numeric", c.data_type())).into());
        }
        let f = arrow::compute::cast(c, &DataType::Float64).in_file(path)?;
        Ok(f.as_primitive::<Float64Type>().iter().collect())
    };
    let split = column("split")?;
    let split = split
        .as_string_opt::<i32>()
        .ok_or_else(|| at("column `split` is not text".into()))?;
    let keep: Vec<usize> = (0..batch.num_rows())
        .filter(|&i| s.split == "all" || (split.is_valid(i) && split.value(i) == s.split))
        .collect();
    if keep.is_empty() {
        return Err(at(format!(
            "no rows with split `{}` (param `split`: e.g. \"test\", \"train\" or \"all\")",
            s.split
        ))
        .into());
    }
    let stride = match s.max_points {
        0 => 1,
        m => keep.len().div_ceil(m),
    };
    let mut panels = Vec::new();
    for o in &s.outputs {
        let (demo, pred) = (floats(o)?, floats(&format!("{o}_pred"))?);
        let points = keep
            .iter()
            .step_by(stride)
            .filter_map(|&i| Some((demo[i]?, pred[i]?)))
            .collect();
        let mut panel = ScatterPanel {
            title: String::new(),
            x_label: format!("demonstrated {}", display(o)),
            y_label: format!("predicted {}", display(o)),
            points,
        };
        let mse = panel.mse().map(|m| format!(" · MSE {m:.4}")).unwrap_or_default();
        panel.title = [s.title.as_str(), &format!("{label} · {}{mse}", display(o))]
            .iter()
            .filter(|t| !t.is_empty())
            .cloned()
            .collect::<Vec<_>>()
            .join(" · ");
        panels.push(panel);
    }
    Ok(panels)
}

impl Stage for Scatter {
    fn kind(&self) -> &'static str {
        "scatter"
    }
    fn version(&self) -> u32 {
        // 2: a method's panels say how many epochs it trained, and that a few are a smoke test;
        // axis labels without -0 and with one number of decimals.
        2
    }
    fn summary(&self) -> &'static str {
        "predicted against demonstrated (v, ω) from predictions tables: a row per method, a column per output, the y = x diagonal (Fig 5.5) → .png and/or .svg"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "one per method: a predictions table (`split`, `o` and `o_pred` per output) or a gbr/dbsoc out directory holding predictions.parquet",
            outs: ".png and/or .svg files: the same figure in each",
            other_params: None,
        }
    }

    fn check(&self, spec_: &StageSpec) -> Result<(), StageError> {
        let s = ScatterConfig::from_params(&spec_.params)?;
        if spec_.deps.is_empty() {
            return Err("needs deps: one predictions table (or a gbr/dbsoc out directory) per method".into());
        }
        if !s.methods.is_empty() && s.methods.len() != spec_.deps.len() {
            return Err(format!(
                "param `methods` names {} methods for {} deps: give one label per dep, in order",
                s.methods.len(),
                spec_.deps.len()
            )
            .into());
        }
        super::plot::check_figure_outs(&spec_.outs)?;
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let s = ScatterConfig::from_params(ctx.params)?;
        let mut panels = Vec::new();
        for (k, dep) in ctx.deps.iter().enumerate() {
            let path = predictions_path(dep);
            let label = s.methods.get(k).cloned().unwrap_or_else(|| default_label(&path));
            let label = trained_label(&label, epochs_beside(&path));
            panels.extend(read_panels(&path, &label, &s)?);
        }
        for out in ctx.outs {
            write_scatter(out, &panels, s.outputs.len())?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfdpipe_table::Metrics;

    fn params(extra: &str) -> ScatterConfig {
        ScatterConfig::from_params(&toml::from_str(extra).unwrap()).unwrap()
    }

    #[test]
    fn reads_the_split_thins_by_stride_and_refuses_missing_columns() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("predictions.parquet");
        let f = |v: &[f64]| v.iter().map(|x| Some(*x)).collect();
        let split = ["train", "test", "test", "test", "test"].map(String::from).to_vec();
        Metrics::new()
            .text("method", vec!["gbr".into(); 5])
            .text("split", split)
            .float("v", f(&[9.0, 0.0, 1.0, 2.0, 3.0]))
            .float("v_pred", f(&[9.0, 0.5, 1.0, 2.0, 3.0]))
            .float("w", f(&[0.0; 5]))
            .float("w_pred", f(&[0.0; 5]))
            .write(&path, "test")
            .unwrap();
        let p = read_panels(&path, "gbr", &params("")).unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(p[0].points, vec![(0.0, 0.5), (1.0, 1.0), (2.0, 2.0), (3.0, 3.0)]);
        assert_eq!(p[0].title, "gbr · v · MSE 0.0625");
        assert_eq!(p[1].x_label, "demonstrated ω");
        let thin = read_panels(&path, "gbr", &params("max_points = 2")).unwrap();
        assert_eq!(thin[0].points, vec![(0.0, 0.5), (2.0, 2.0)]);
        assert_eq!(
            read_panels(&path, "gbr", &params("split = \"all\"")).unwrap()[0]
                .points
                .len(),
            5
        );
        assert!(read_panels(&path, "gbr", &params("split = \"val\""))
            .unwrap_err()
            .to_string()
            .contains("param `split`"));
        let e = read_panels(&path, "gbr", &params("outputs = [\"x\"]"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("no column `x`"), "{e}");
        // The method's label defaults to the metrics table beside the predictions.
        Metrics::new()
            .text("method", vec!["dbsoc".into()])
            .write(&dir.path().join("metrics.parquet"), "test")
            .unwrap();
        assert_eq!(default_label(&path), "dbsoc");
    }
}
