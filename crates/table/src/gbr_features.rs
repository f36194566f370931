//! `gbr_features.parquet`: the exact feature matrix the `gbr` stage trained and tested on — split,
//! x0..x{n−1} (float32, as built), y_v, y_w — with the hyperparameters as JSON under the file
//! metadata key `gbr.params`, so a peer (scikit-learn, LightGBM) can refit on the same rows.

use super::parquet_io::{read_parquet, write_parquet};
use super::TableError;
use arrow::array::{Array, ArrayRef, AsArray, Float32Array, Float64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Float32Type, Float64Type, Schema};
use std::path::Path;
use std::sync::Arc;

/// The metadata key of the hyperparameters (a JSON object).
pub const PARAMS_KEY: &str = "gbr.params";

/// The feature matrix, row by row.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct GbrFeatures {
    /// "train" or "test", per row.
    pub split: Vec<String>,
    /// One feature vector per row, all of one length.
    pub x: Vec<Vec<f32>>,
    pub y_v: Vec<f64>,
    pub y_w: Vec<f64>,
    /// The JSON stored under [`PARAMS_KEY`].
    pub params_json: String,
}

impl GbrFeatures {
    pub fn write(&self, path: &Path) -> Result<(), TableError> {
        let invalid = |message: String| TableError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let cols = self.x.first().map_or(0, Vec::len);
        if self.x.iter().any(|r| r.len() != cols) {
            return Err(invalid("feature rows of different lengths".into()));
        }
        let mut fields = vec![Field::new("split", DataType::Utf8, false)];
        let mut arrays: Vec<ArrayRef> = vec![Arc::new(StringArray::from(self.split.clone()))];
        for j in 0..cols {
            fields.push(Field::new(format!("x{j}"), DataType::Float32, false));
            arrays.push(Arc::new(Float32Array::from_iter_values(self.x.iter().map(|r| r[j]))));
        }
        for (name, y) in [("y_v", &self.y_v), ("y_w", &self.y_w)] {
            fields.push(Field::new(name, DataType::Float64, false));
            arrays.push(Arc::new(Float64Array::from(y.clone())));
        }
        let schema = Arc::new(Schema::new(fields));
        let batch = RecordBatch::try_new(schema.clone(), arrays).map_err(|e| invalid(e.to_string()))?;
        let meta = vec![
            ("lfdpipe.table".to_string(), "\"gbr_features\"".to_string()),
            (PARAMS_KEY.to_string(), self.params_json.clone()),
        ];
        write_parquet(path, schema, &[batch], &meta)
    }

    /// Read a file [`GbrFeatures::write`] wrote.
    pub fn read(path: &Path) -> Result<GbrFeatures, TableError> {
        let t = read_parquet(path)?;
        let invalid = |message: String| TableError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let batch = t.concat()?;
        let column = |name: &str| {
            batch
                .column_by_name(name)
                .ok_or_else(|| invalid(format!("no column `{name}`: not a gbr_features table")))
        };
        let split = column("split")?
            .as_string_opt::<i32>()
            .ok_or_else(|| invalid("column `split` is not text".into()))?
            .iter()
            .map(|s| s.unwrap_or("").to_string())
            .collect();
        let floats = |name: &str| -> Result<Vec<f64>, TableError> {
            let c = column(name)?;
            c.as_primitive_opt::<Float64Type>()
                .map(|a| a.values().to_vec())
                .ok_or_else(|| invalid(format!("column `{name}` is not float64")))
        };
        let cols = (0..)
            .take_while(|j| batch.column_by_name(&format!("x{j}")).is_some())
            .count();
        let mut x = vec![Vec::with_capacity(cols); batch.num_rows()];
        for j in 0..cols {
            let c = column(&format!("x{j}"))?;
            let a = c
                .as_primitive_opt::<Float32Type>()
                .ok_or_else(|| invalid(format!("column `x{j}` is not float32")))?;
            if a.null_count() > 0 {
                return Err(invalid(format!("column `x{j}` has nulls")));
            }
            for (row, v) in x.iter_mut().zip(a.values()) {
                row.push(*v);
            }
        }
        Ok(GbrFeatures {
            split,
            x,
            y_v: floats("y_v")?,
            y_w: floats("y_w")?,
            params_json: t.metadata.get(PARAMS_KEY).cloned().unwrap_or_default(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("gbr_features.parquet");
        let f = GbrFeatures {
            split: vec!["train".into(), "test".into()],
            x: vec![vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.5]],
            y_v: vec![0.1, 0.2],
            y_w: vec![-0.3, 0.4],
            params_json: r#"{"iterations":3}"#.into(),
        };
        f.write(&path).unwrap();
        assert_eq!(GbrFeatures::read(&path).unwrap(), f);
    }
}
