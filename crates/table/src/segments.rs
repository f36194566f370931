//! The segments table: per frame of each demonstration, the decoded sub-task and its
//! probability (TACO and its baselines).

use super::parquet_io::write_parquet;
use super::{tables, TableError};
use arrow::array::{Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema};
use std::path::Path;
use std::sync::Arc;

/// Segments rows, column by column.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Segments {
    pub episode_index: Vec<i64>,
    pub frame_index: Vec<i64>,
    pub subtask: Vec<String>,
    pub sketch_position: Vec<i64>,
    pub posterior: Vec<f64>,
}

impl Segments {
    /// Write with `decoder` (how the sub-tasks were read off) in the file metadata.
    pub fn write(&self, path: &Path, decoder: &str) -> Result<(), TableError> {
        let spec = tables::segments();
        let schema = Arc::new(Schema::new(
            spec.columns
                .iter()
                .map(|c| Field::new(c.name, c.ty.to_arrow(None), c.nullable))
                .collect::<Vec<_>>(),
        ));
        debug_assert!(schema.fields().iter().map(|f| f.data_type()).eq([
            &DataType::Int64,
            &DataType::Int64,
            &DataType::Utf8,
            &DataType::Int64,
            &DataType::Float64
        ]));
        let batch = RecordBatch::try_new(
            schema.clone(),
            vec![
                Arc::new(Int64Array::from(self.episode_index.clone())),
                Arc::new(Int64Array::from(self.frame_index.clone())),
                Arc::new(StringArray::from(self.subtask.clone())),
                Arc::new(Int64Array::from(self.sketch_position.clone())),
                Arc::new(Float64Array::from(self.posterior.clone())),
            ],
        )
        .map_err(|e| TableError::Invalid {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let meta = vec![
            ("lfdpipe.table".to_string(), "\"segments\"".to_string()),
            ("decoder".to_string(), decoder.to_string()),
        ];
        write_parquet(path, schema, &[batch], &meta)
    }
}
