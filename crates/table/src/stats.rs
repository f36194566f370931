//! Per-column statistics of tables: count, min, max, mean, std and quantiles, per element for
//! vector columns. Pure computation over Arrow arrays; the `stats` stage does the file work.

use super::spec::type_name;
use super::tables::element_names;
use arrow::array::{Array, ArrayRef, AsArray, FixedSizeListArray};
use arrow::datatypes::{DataType, Field, Float64Type};
use arrow::record_batch::RecordBatch;
use serde_json::{json, Map, Value};

/// The quantiles reported, with their column names (as LeRobot's stats.json).
pub const QUANTILES: [(&str, f64); 5] = [
    ("q01", 0.01),
    ("q10", 0.10),
    ("q50", 0.50),
    ("q90", 0.90),
    ("q99", 0.99),
];

/// Statistics of one column element (a scalar column has one element, 0).
#[derive(Debug, Clone, PartialEq)]
pub struct ElementStats {
    pub column: String,
    pub element: usize,
    pub element_name: Option<String>,
    pub count: u64,
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub mean: Option<f64>,
    /// Population standard deviation (ddof = 0), as numpy's default.
    pub std: Option<f64>,
    /// In the order of [`QUANTILES`].
    pub quantiles: [Option<f64>; 5],
}

/// A column that statistics do not apply to, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Skipped {
    pub column: String,
    pub ty: String,
}

struct ColumnAcc {
    name: String,
    names: Option<Vec<String>>,
    /// One value buffer per element.
    values: Vec<Vec<f64>>,
}

/// Accumulates the values of numeric columns over many batches (and files), then summarises.
#[derive(Default)]
pub struct StatsAccumulator {
    columns: Vec<ColumnAcc>,
    skipped: Vec<Skipped>,
    only: Option<Vec<String>>,
}

fn is_numeric(t: &DataType) -> bool {
    t.is_numeric() || matches!(t, DataType::Boolean)
}

fn to_f64(array: &ArrayRef) -> Option<ArrayRef> {
    arrow::compute::cast(array, &DataType::Float64).ok()
}

impl StatsAccumulator {
    /// Restrict to these columns (all numeric columns when `None`).
    pub fn new(only: Option<Vec<String>>) -> Self {
        StatsAccumulator {
            only,
            ..Default::default()
        }
    }

    fn column_mut(&mut self, field: &Field, width: usize) -> &mut ColumnAcc {
        let pos = match self.columns.iter().position(|c| c.name == *field.name()) {
            Some(p) => p,
            None => {
                self.columns.push(ColumnAcc {
                    name: field.name().clone(),
                    names: element_names(field),
                    values: vec![Vec::new(); width],
                });
                self.columns.len() - 1
            }
        };
        let acc = &mut self.columns[pos];
        if acc.values.len() < width {
            acc.values.resize(width, Vec::new());
        }
        acc
    }

    /// Add one batch; columns absent from earlier batches are added as they appear.
    pub fn add_batch(&mut self, batch: &RecordBatch) {
        let schema = batch.schema();
        for (field, array) in schema.fields().iter().zip(batch.columns()) {
            if let Some(only) = &self.only {
                if !only.iter().any(|c| c == field.name()) {
                    continue;
                }
            }
            match field.data_type() {
                t if is_numeric(t) => {
                    if let Some(f) = to_f64(array) {
                        let acc = self.column_mut(field, 1);
                        push_values(&mut acc.values[0], &f, 0, 1, f.len());
                    }
                }
                DataType::FixedSizeList(item, width) if is_numeric(item.data_type()) => {
                    let width = *width as usize;
                    let list: &FixedSizeListArray = array.as_fixed_size_list();
                    if let Some(child) = to_f64(list.values()) {
                        let acc = self.column_mut(field, width);
                        for row in 0..list.len() {
                            if list.is_null(row) {
                                continue;
                            }
                            let start = list.value_offset_at(row);
                            for (j, buf) in acc.values.iter_mut().enumerate().take(width) {
                                push_values(buf, &child, start + j, 1, 1);
                            }
                        }
                    }
                }
                other => {
                    if !self.skipped.iter().any(|s| s.column == *field.name()) {
                        self.skipped.push(Skipped {
                            column: field.name().clone(),
                            ty: type_name(other),
                        });
                    }
                }
            }
        }
    }

    /// Columns that were present but not numeric.
    pub fn skipped(&self) -> &[Skipped] {
        &self.skipped
    }

    pub fn finish(self) -> Vec<ElementStats> {
        let mut out = Vec::new();
        for c in self.columns {
            for (j, mut v) in c.values.into_iter().enumerate() {
                let name = c.names.as_ref().and_then(|n| n.get(j).cloned());
                out.push(summarise(&c.name, j, name, &mut v));
            }
        }
        out
    }
}

/// Append `count` values of a Float64 array starting at `start` (step `step`), skipping nulls and NaN.
fn push_values(buf: &mut Vec<f64>, array: &ArrayRef, start: usize, step: usize, count: usize) {
    let a = array.as_primitive::<Float64Type>();
    for k in 0..count {
        let i = start + k * step;
        if a.is_valid(i) {
            let x = a.value(i);
            if !x.is_nan() {
                buf.push(x);
            }
        }
    }
}

/// Quantile by linear interpolation between order statistics (numpy's default method).
pub fn quantile_sorted(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    Some(sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64))
}

fn summarise(column: &str, element: usize, element_name: Option<String>, v: &mut [f64]) -> ElementStats {
    let n = v.len();
    let mut s = ElementStats {
        column: column.to_string(),
        element,
        element_name,
        count: n as u64,
        min: None,
        max: None,
        mean: None,
        std: None,
        quantiles: [None; 5],
    };
    if n == 0 {
        return s;
    }
    v.sort_unstable_by(f64::total_cmp);
    let mean = pairwise_sum(v) / n as f64;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
    s.min = Some(v[0]);
    s.max = Some(v[n - 1]);
    s.mean = Some(mean);
    s.std = Some(var.sqrt());
    for (k, (_, q)) in QUANTILES.iter().enumerate() {
        s.quantiles[k] = quantile_sorted(v, *q);
    }
    s
}

/// Pairwise summation: error grows with log n rather than n, as numpy's sum.
fn pairwise_sum(v: &[f64]) -> f64 {
    if v.len() <= 128 {
        v.iter().sum()
    } else {
        let (a, b) = v.split_at(v.len() / 2);
        pairwise_sum(a) + pairwise_sum(b)
    }
}

/// LeRobot-style stats.json: `{column: {min: [..], max: [..], mean: [..], std: [..], count: [..], q01: [..], …}}`,
/// one list entry per element.
pub fn to_lerobot_json(stats: &[ElementStats]) -> Value {
    let mut out = Map::new();
    for s in stats {
        let entry = out.entry(s.column.clone()).or_insert_with(|| {
            let mut m = Map::new();
            for key in ["min", "max", "mean", "std", "count"]
                .into_iter()
                .chain(QUANTILES.iter().map(|q| q.0))
            {
                m.insert(key.to_string(), Value::Array(vec![]));
            }
            Value::Object(m)
        });
        let m = entry.as_object_mut().expect("stats entry is an object");
        let push = |m: &mut Map<String, Value>, k: &str, v: Value| {
            if let Some(Value::Array(a)) = m.get_mut(k) {
                a.push(v);
            }
        };
        push(m, "min", num(s.min));
        push(m, "max", num(s.max));
        push(m, "mean", num(s.mean));
        push(m, "std", num(s.std));
        push(m, "count", json!(s.count));
        for (k, (name, _)) in QUANTILES.iter().enumerate() {
            push(m, name, num(s.quantiles[k]));
        }
        if let Some(name) = &s.element_name {
            let names = m.entry("names").or_insert_with(|| Value::Array(vec![]));
            if let Value::Array(a) = names {
                a.push(json!(name));
            }
        }
    }
    Value::Object(out)
}

fn num(x: Option<f64>) -> Value {
    match x {
        Some(v) if v.is_finite() => json!(v),
        _ => Value::Null,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_numpy_linear() {
        // numpy.quantile([1, 2, 3, 4], [0.1, 0.5, 0.99]) = [1.3, 2.5, 3.97]
        let v = [1.0, 2.0, 3.0, 4.0];
        assert!((quantile_sorted(&v, 0.1).unwrap() - 1.3).abs() < 1e-12);
        assert!((quantile_sorted(&v, 0.5).unwrap() - 2.5).abs() < 1e-12);
        assert!((quantile_sorted(&v, 0.99).unwrap() - 3.97).abs() < 1e-12);
        assert_eq!(quantile_sorted(&[], 0.5), None);
        assert_eq!(quantile_sorted(&[7.0], 0.9), Some(7.0));
    }

    #[test]
    fn summary_of_small_column() {
        let mut v = vec![3.0, 1.0, 2.0, 6.0];
        let s = summarise("x", 0, None, &mut v);
        assert_eq!(s.count, 4);
        assert_eq!(s.min, Some(1.0));
        assert_eq!(s.max, Some(6.0));
        assert_eq!(s.mean, Some(3.0));
        // population variance: (4 + 1 + 0 + 9) / 4 = 3.5
        assert!((s.std.unwrap() - 3.5f64.sqrt()).abs() < 1e-12);
    }
}
