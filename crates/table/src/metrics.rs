//! Metrics tables: key columns (`method`, `task`, `split`, `run`) and any number of
//! measurement columns, built column by column and written with the table's conventions.

use super::parquet_io::{read_validated, write_parquet};
use super::{tables, TableError};
use arrow::array::{Array, ArrayRef, AsArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Float64Type, Schema};
use std::path::Path;
use std::sync::Arc;

/// A metrics table being built: columns in the order they are added.
#[derive(Debug, Default)]
pub struct Metrics {
    fields: Vec<Field>,
    columns: Vec<ArrayRef>,
    metadata: Vec<(String, String)>,
}

impl Metrics {
    pub fn new() -> Metrics {
        Metrics::default()
    }

    pub fn text(mut self, name: &str, values: Vec<String>) -> Metrics {
        self.fields.push(Field::new(name, DataType::Utf8, false));
        self.columns.push(Arc::new(StringArray::from(values)));
        self
    }

    pub fn int(mut self, name: &str, values: Vec<i64>) -> Metrics {
        self.fields.push(Field::new(name, DataType::Int64, false));
        self.columns.push(Arc::new(Int64Array::from(values)));
        self
    }

    /// An integer column with nulls: a count that is absent for some rows (not 0).
    pub fn optional_int(mut self, name: &str, values: Vec<Option<i64>>) -> Metrics {
        self.fields.push(Field::new(name, DataType::Int64, true));
        self.columns.push(Arc::new(Int64Array::from(values)));
        self
    }

    pub fn float(mut self, name: &str, values: Vec<Option<f64>>) -> Metrics {
        self.fields.push(Field::new(name, DataType::Float64, true));
        self.columns.push(Arc::new(Float64Array::from(values)));
        self
    }

    pub fn meta(mut self, key: &str, value: String) -> Metrics {
        self.metadata.push((key.to_string(), value));
        self
    }

    pub fn write(self, path: &Path, stage: &str) -> Result<(), TableError> {
        let invalid = |message: String| TableError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        if !self.fields.iter().any(|f| f.name() == "method") {
            return Err(invalid("a metrics table needs a `method` column".into()));
        }
        let schema = Arc::new(Schema::new(self.fields));
        let batch = RecordBatch::try_new(schema.clone(), self.columns).map_err(|e| invalid(e.to_string()))?;
        let mut meta = vec![
            ("lfdpipe.table".to_string(), "\"metrics\"".to_string()),
            ("stage".to_string(), stage.to_string()),
        ];
        meta.extend(self.metadata);
        write_parquet(path, schema, &[batch], &meta)
    }
}

/// A metrics table read back: column name → values, for plotting and checks.
#[derive(Debug, Clone, Default)]
pub struct MetricsTable {
    pub names: Vec<String>,
    pub columns: Vec<Column>,
    pub rows: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    Text(Vec<String>),
    Number(Vec<Option<f64>>),
}

impl MetricsTable {
    pub fn read(path: &Path) -> Result<MetricsTable, TableError> {
        let t = read_validated(path, &tables::metrics())?;
        let mut out = MetricsTable {
            names: t.schema.fields().iter().map(|f| f.name().clone()).collect(),
            ..Default::default()
        };
        for (i, f) in t.schema.fields().iter().enumerate() {
            let parts: Vec<&ArrayRef> = t.batches.iter().map(|b| b.column(i)).collect();
            let col = match f.data_type() {
                DataType::Utf8 => Column::Text(
                    parts
                        .iter()
                        .flat_map(|a| a.as_string::<i32>().iter().map(|v| v.unwrap_or("").to_string()))
                        .collect(),
                ),
                t if t.is_numeric() => {
                    let mut values = Vec::new();
                    for a in &parts {
                        // A decimal too large for f64 is the one numeric cast that can fail.
                        let f = arrow::compute::cast(a, &DataType::Float64).map_err(|e| TableError::Invalid {
                            path: path.to_path_buf(),
                            message: format!("column `{}` does not convert to float64: {e}", f.name()),
                        })?;
                        values.extend(f.as_primitive::<Float64Type>().iter());
                    }
                    Column::Number(values)
                }
                _ => Column::Text(vec![String::new(); parts.iter().map(|a| a.len()).sum()]),
            };
            out.columns.push(col);
        }
        out.rows = t.batches.iter().map(|b| b.num_rows()).sum();
        Ok(out)
    }

    /// Append `other`'s rows; both must have the same columns (names and kinds) in the same order.
    pub fn append(&mut self, other: MetricsTable) -> Result<(), String> {
        if self.rows == 0 && self.names.is_empty() {
            *self = other;
            return Ok(());
        }
        if self.names != other.names {
            return Err(format!(
                "metrics tables with different columns: [{}] and [{}]",
                self.names.join(", "),
                other.names.join(", ")
            ));
        }
        for (name, (mine, theirs)) in self.names.iter().zip(self.columns.iter_mut().zip(other.columns)) {
            match (mine, theirs) {
                (Column::Text(a), Column::Text(b)) => a.extend(b),
                (Column::Number(a), Column::Number(b)) => a.extend(b),
                _ => return Err(format!("column `{name}` is text in one table and numeric in the other")),
            }
        }
        self.rows += other.rows;
        Ok(())
    }

    pub fn column(&self, name: &str) -> Option<&Column> {
        self.names.iter().position(|n| n == name).map(|i| &self.columns[i])
    }

    pub fn text(&self, name: &str) -> Result<&[String], String> {
        match self.column(name) {
            Some(Column::Text(v)) => Ok(v),
            Some(_) => Err(format!("column `{name}` is numeric, not text")),
            None => Err(format!("no column `{name}`; the table has {}", self.names.join(", "))),
        }
    }

    pub fn number(&self, name: &str) -> Result<&[Option<f64>], String> {
        match self.column(name) {
            Some(Column::Number(v)) => Ok(v),
            Some(_) => Err(format!("column `{name}` is text, not a number")),
            None => Err(format!("no column `{name}`; the table has {}", self.names.join(", "))),
        }
    }
}
