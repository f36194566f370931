//! The predictions table of the social behaviour-cloning methods: per frame of every episode,
//! its split, the demonstrated (v, ω) and the method's prediction. Fig 5.5's scatter plots and
//! the peer checks read it.

use super::parquet_io::write_parquet;
use super::TableError;
use arrow::array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema};
use std::path::Path;
use std::sync::Arc;

/// Predictions rows, column by column (`w` is ω, the angular velocity).
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Predictions {
    pub split: Vec<String>,
    pub episode_index: Vec<i64>,
    pub frame_index: Vec<i64>,
    pub v: Vec<f64>,
    pub w: Vec<f64>,
    pub v_pred: Vec<f64>,
    pub w_pred: Vec<f64>,
}

impl Predictions {
    /// Write with `method` in the file metadata.
    pub fn write(&self, path: &Path, method: &str) -> Result<(), TableError> {
        let f64s = |v: &[f64]| Arc::new(Float64Array::from(v.to_vec())) as ArrayRef;
        let columns: Vec<(&str, ArrayRef)> = vec![
            ("split", Arc::new(StringArray::from(self.split.clone()))),
            ("episode_index", Arc::new(Int64Array::from(self.episode_index.clone()))),
            ("frame_index", Arc::new(Int64Array::from(self.frame_index.clone()))),
            ("v", f64s(&self.v)),
            ("w", f64s(&self.w)),
            ("v_pred", f64s(&self.v_pred)),
            ("w_pred", f64s(&self.w_pred)),
        ];
        let schema = Arc::new(Schema::new(
            columns
                .iter()
                .map(|(n, a)| Field::new(*n, a.data_type().clone(), false))
                .collect::<Vec<_>>(),
        ));
        debug_assert_eq!(schema.field(0).data_type(), &DataType::Utf8);
        let batch =
            RecordBatch::try_new(schema.clone(), columns.into_iter().map(|(_, a)| a).collect()).map_err(|e| {
                TableError::Invalid {
                    path: path.to_path_buf(),
                    message: e.to_string(),
                }
            })?;
        let meta = vec![
            ("lfdpipe.table".to_string(), "\"predictions\"".to_string()),
            ("method".to_string(), method.to_string()),
        ];
        write_parquet(path, schema, &[batch], &meta)
    }
}
