//! `kind = "stats"`: per-column statistics of Parquet tables, as LeRobot-style JSON and as a
//! Parquet table (`stats`). Columns are named as they are or by field paths into structs
//! (`pose.pose.position.x`); what cannot be summarised fails the stage, naming what there is
//! (see [`lfdpipe_table::table_stats`]).

use super::params::Params;
use arrow::array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use lfdpipe_pipeline::{KindDoc, ParamDecl, ParamDefault as D, ParamType as T, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError, StageSpec};
use lfdpipe_table::{table_stats, tables, write_parquet};
use lfdpipe_table::{to_lerobot_json, QUANTILES};
use std::path::PathBuf;
use std::sync::Arc;

pub struct Stats;

#[rustfmt::skip]
const PARAMS: &[ParamDecl] = &[
    ParamDecl::new("columns", T::TextList, D::Described("every numeric column"), "only these columns, e.g. [\"action\"], or fields of struct columns by path, e.g. [\"pose.pose.position.x\"] (numbers and fixed-size arrays of numbers; a name no table has is an error listing the columns there are)"),
];

#[derive(Debug)]
pub(super) struct StatsConfig {
    /// None: every numeric column.
    columns: Option<Vec<String>>,
}

impl StatsConfig {
    pub(super) fn from_params(params: &toml::Table) -> Result<Self, StageError> {
        let p = Params::new(params, "stats", PARAMS)?;
        let columns = match p.raw("columns") {
            None => None,
            Some(toml::Value::Array(a)) => Some(
                a.iter()
                    .map(|v| {
                        v.as_str()
                            .map(str::to_string)
                            .ok_or_else(|| "param `columns` must be a list of column names".to_string())
                    })
                    .collect::<Result<Vec<_>, _>>()?,
            ),
            Some(_) => {
                return Err("param `columns` must be a list of column names, e.g. columns = [\"action\"]".into())
            }
        };
        if columns.as_ref().is_some_and(Vec::is_empty) {
            return Err("param `columns` is empty: name the columns, e.g. columns = [\"action\"], or leave it out for every numeric column".into());
        }
        if let Some(blank) = columns
            .iter()
            .flatten()
            .find(|c| c.trim().is_empty() || c.starts_with('.') || c.ends_with('.'))
        {
            return Err(format!(
                "param `columns`: `{blank}` is not a column name or field path (e.g. \"pose.pose.position.x\")"
            )
            .into());
        }
        Ok(StatsConfig { columns })
    }
}

impl Stage for Stats {
    fn kind(&self) -> &'static str {
        "stats"
    }
    fn version(&self) -> u32 {
        // 2: field paths into structs; names no table has, and tables with nothing numeric, fail
        // (version 1 wrote `{}`, and such cached results must not stand).
        2
    }
    fn summary(&self) -> &'static str {
        "per-column statistics (count, min, max, mean, std, q01…q99) of the Parquet files in deps; outs: a .json and/or a .parquet"
    }

    fn params(&self) -> &'static [ParamDecl] {
        PARAMS
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "the Parquet files to summarise (files, directories or globs)",
            outs: "a .json (LeRobot stats.json layout) and/or a .parquet (a `stats` table)",
            other_params: None,
        }
    }

    fn check(&self, spec: &StageSpec) -> Result<(), StageError> {
        StatsConfig::from_params(&spec.params)?;
        if spec.outs.is_empty() {
            return Err("needs outs: a .json file (LeRobot stats.json layout) and/or a .parquet file".into());
        }
        for o in &spec.outs {
            if !(o.value.ends_with(".json") || o.value.ends_with(".parquet")) {
                return Err(format!("out `{}` must end in .json or .parquet", o.value).into());
            }
        }
        if spec.deps.is_empty() {
            return Err("needs deps: the Parquet files (or directories, globs) to summarise".into());
        }
        Ok(())
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let files: Vec<&PathBuf> = ctx
            .inputs
            .iter()
            .filter(|p| p.extension().is_some_and(|e| e == "parquet"))
            .collect();
        if files.is_empty() {
            return Err("no .parquet file among the deps".into());
        }
        let only = StatsConfig::from_params(ctx.params)?.columns;
        ctx.progress.set_total(files.len() as u64);
        let paths: Vec<&std::path::Path> = files.iter().map(|f| f.as_path()).collect();
        let mut read = 0;
        let stats = table_stats(&paths, only.as_deref(), &mut |f| {
            if read > 0 {
                ctx.progress.advance(1);
            }
            read += 1;
            ctx.progress.message(&format!("reading {}", f.display()));
        })
        .stage_err()?;
        ctx.progress.advance(1);
        let inputs: Vec<String> = files
            .iter()
            .map(|f| f.strip_prefix(ctx.dir).unwrap_or(f).display().to_string())
            .collect();
        for out in ctx.outs {
            if out.extension().is_some_and(|e| e == "json") {
                let text = serde_json::to_string_pretty(&to_lerobot_json(&stats)).stage_err()?;
                lfdpipe_fsx::write_atomic(out, text.as_bytes()).in_file(out)?;
            } else {
                let spec = tables::column_stats();
                let schema = Arc::new(arrow::datatypes::Schema::new(
                    spec.columns
                        .iter()
                        .map(|c| spec.field(c.name, None).expect("declared column"))
                        .collect::<Vec<_>>(),
                ));
                let f64col = |get: &dyn Fn(&lfdpipe_table::ElementStats) -> Option<f64>| -> ArrayRef {
                    Arc::new(stats.iter().map(get).collect::<Float64Array>())
                };
                let mut columns: Vec<ArrayRef> = vec![
                    Arc::new(stats.iter().map(|s| Some(s.column.clone())).collect::<StringArray>()),
                    Arc::new(stats.iter().map(|s| s.element as i64).collect::<Int64Array>()),
                    Arc::new(stats.iter().map(|s| s.element_name.clone()).collect::<StringArray>()),
                    Arc::new(stats.iter().map(|s| s.count as i64).collect::<Int64Array>()),
                    f64col(&|s| s.min),
                    f64col(&|s| s.max),
                    f64col(&|s| s.mean),
                    f64col(&|s| s.std),
                ];
                for k in 0..QUANTILES.len() {
                    columns.push(f64col(&|s| s.quantiles[k]));
                }
                let batch = RecordBatch::try_new(schema.clone(), columns).stage_err()?;
                let meta = vec![
                    ("lfdpipe.table".to_string(), "\"stats\"".to_string()),
                    ("inputs".to_string(), serde_json::to_string(&inputs).unwrap_or_default()),
                ];
                write_parquet(out, schema, &[batch], &meta).stage_err()?;
            }
        }
        Ok(())
    }
}
