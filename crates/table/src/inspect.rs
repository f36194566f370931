//! A summary of one Parquet file for people and machines: schema, row count, statistics, first rows.

use super::parquet_io::{read_parquet, validate_schema};
use super::spec::type_name;
use super::stats::{ElementStats, StatsAccumulator, QUANTILES};
use super::tables::{by_name, element_names};
use super::TableError;
use arrow::util::display::{ArrayFormatter, FormatOptions};
use serde_json::{json, Value};
use std::path::Path;

#[derive(Debug, Clone)]
pub struct ColumnInfo {
    pub name: String,
    pub ty: String,
    pub nullable: bool,
    pub element_names: Option<Vec<String>>,
}

#[derive(Debug, Clone)]
pub struct Inspection {
    pub path: String,
    pub rows: usize,
    pub table: Option<String>,
    /// `Some(Ok)` when the file declares a known table kind and matches it.
    pub validation: Option<Result<(), String>>,
    pub columns: Vec<ColumnInfo>,
    pub metadata: Vec<(String, String)>,
    pub stats: Vec<ElementStats>,
    pub head_columns: Vec<String>,
    pub head: Vec<Vec<String>>,
}

/// Whether `path` is a Parquet file (by its magic bytes).
pub fn is_parquet(path: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; 4];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok()
        && &head == b"PAR1"
}

/// Inspect `path`, keeping the first `head` rows.
pub fn inspect(path: &Path, head: usize) -> Result<Inspection, TableError> {
    let table = read_parquet(path)?;
    let declared = table
        .metadata
        .get("lfdpipe.table")
        .and_then(|v| serde_json::from_str::<String>(v).ok());
    let validation = declared
        .as_deref()
        .and_then(by_name)
        .map(|spec| validate_schema(path, &table.schema, &spec).map_err(|e| e.to_string()));
    let columns = table
        .schema
        .fields()
        .iter()
        .map(|f| ColumnInfo {
            name: f.name().clone(),
            ty: type_name(f.data_type()),
            nullable: f.is_nullable(),
            element_names: element_names(f),
        })
        .collect();
    let mut acc = StatsAccumulator::new(None);
    for b in &table.batches {
        acc.add_batch(b);
    }
    let opts = FormatOptions::default().with_null("null");
    let mut head_rows = Vec::new();
    'batches: for b in &table.batches {
        let formatters: Vec<_> = b
            .columns()
            .iter()
            .map(|c| ArrayFormatter::try_new(c.as_ref(), &opts))
            .collect::<Result<_, _>>()
            .map_err(|source| TableError::Arrow {
                path: path.to_path_buf(),
                source,
            })?;
        for i in 0..b.num_rows() {
            if head_rows.len() >= head {
                break 'batches;
            }
            head_rows.push(formatters.iter().map(|f| f.value(i).to_string()).collect());
        }
    }
    Ok(Inspection {
        path: path.display().to_string(),
        rows: table.num_rows(),
        table: declared,
        validation,
        columns,
        metadata: table.metadata.into_iter().collect(),
        stats: acc.finish(),
        head_columns: table.schema.fields().iter().map(|f| f.name().clone()).collect(),
        head: head_rows,
    })
}

impl Inspection {
    pub fn to_json(&self) -> Value {
        let stats: Vec<Value> = self
            .stats
            .iter()
            .map(|s| {
                let mut v = json!({
                    "column": s.column, "element": s.element, "element_name": s.element_name,
                    "count": s.count, "min": s.min, "max": s.max, "mean": s.mean, "std": s.std,
                });
                for (k, (name, _)) in QUANTILES.iter().enumerate() {
                    v[*name] = json!(s.quantiles[k]);
                }
                v
            })
            .collect();
        json!({
            "path": self.path,
            "rows": self.rows,
            "table": self.table,
            "valid": self.validation.as_ref().map(|r| r.is_ok()),
            "validation_error": self.validation.as_ref().and_then(|r| r.as_ref().err()),
            "columns": self.columns.iter().map(|c| json!({
                "name": c.name, "type": c.ty, "nullable": c.nullable, "names": c.element_names,
            })).collect::<Vec<_>>(),
            "metadata": self.metadata.iter().map(|(k, v)| (k.clone(), json!(v))).collect::<serde_json::Map<_, _>>(),
            "stats": stats,
            "head": self.head.iter().map(|row| {
                self.head_columns.iter().cloned().zip(row.iter().map(|v| json!(v))).collect::<serde_json::Map<_, _>>()
            }).collect::<Vec<_>>(),
        })
    }
}
