//! Per-column statistics of tables: count, min, max, mean, std and quantiles, per element for
//! vector columns. Columns are named as they are, or by a field path into struct columns
//! (`pose.pose.position.x`, as a trajectory map names a message's fields). [`table_stats`]
//! reads the files and refuses, naming what there is, what it cannot take statistics of.

use super::parquet_io::read_parquet;
use super::spec::type_name;
use super::tables::element_names;
use super::TableError;
use arrow::array::{Array, ArrayRef, AsArray, FixedSizeListArray};
use arrow::buffer::NullBuffer;
use arrow::datatypes::{DataType, Field, FieldRef, Fields, Float64Type, Schema};
use arrow::record_batch::RecordBatch;
use serde_json::{json, Map, Value};
use std::path::{Path, PathBuf};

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

    fn column_mut(&mut self, name: &str, field: &Field, width: usize) -> &mut ColumnAcc {
        let pos = match self.columns.iter().position(|c| c.name == name) {
            Some(p) => p,
            None => {
                self.columns.push(ColumnAcc {
                    name: name.to_string(),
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

    /// Add one batch; columns absent from earlier batches are added as they appear. Named
    /// columns (see [`StatsAccumulator::new`]) may be field paths into struct columns; those
    /// the batch lacks are left out (see [`table_stats`] for the checked version).
    pub fn add_batch(&mut self, batch: &RecordBatch) {
        let schema = batch.schema();
        let Some(only) = self.only.take() else {
            for (field, array) in schema.fields().iter().zip(batch.columns()) {
                self.add_column(field.name(), field, array);
            }
            return;
        };
        // In the table's column order (then in the order asked), as without names.
        let mut picked: Vec<(usize, &String, FieldRef, ArrayRef)> = only
            .iter()
            .filter_map(|name| {
                let (steps, field) = resolve(schema.fields(), name).ok()?;
                Some((steps[0], name, field, column_at(batch, &steps)?))
            })
            .collect();
        picked.sort_by_key(|p| p.0);
        for (_, name, field, array) in picked {
            self.add_column(name, &field, &array);
        }
        self.only = Some(only);
    }

    fn add_column(&mut self, name: &str, field: &Field, array: &ArrayRef) {
        match field.data_type() {
            t if is_numeric(t) => {
                if let Some(f) = to_f64(array) {
                    let acc = self.column_mut(name, field, 1);
                    push_values(&mut acc.values[0], &f, 0, 1, f.len());
                }
            }
            DataType::FixedSizeList(item, width) if is_numeric(item.data_type()) => {
                let width = *width as usize;
                let list: &FixedSizeListArray = array.as_fixed_size_list();
                if let Some(child) = to_f64(list.values()) {
                    let acc = self.column_mut(name, field, width);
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
                if !self.skipped.iter().any(|s| s.column == name) {
                    self.skipped.push(Skipped {
                        column: name.to_string(),
                        ty: type_name(other),
                    });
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

/// Whether statistics can be taken of a column of this type: numbers (and flags), or a
/// fixed-size array of them (one statistic per element).
fn takes_stats(t: &DataType) -> bool {
    match t {
        DataType::FixedSizeList(item, _) => is_numeric(item.data_type()),
        t => is_numeric(t),
    }
}

/// The field at `path` among `fields`: a column's name as it is (names may hold dots, as
/// `observation.state`), or a column, then a `.` and a field path into it if it is a struct
/// (`pose.pose.position.x`); the longest name that fits wins at each level. Gives the field's
/// index at each level, or why there is none, in words naming what there is.
fn resolve(fields: &Fields, path: &str) -> Result<(Vec<usize>, FieldRef), String> {
    let mut steps = Vec::new();
    let mut fields = fields.clone();
    let mut rest = path;
    let mut walked = String::new();
    loop {
        let exact = fields.iter().position(|f| f.name() == rest);
        let prefix = || {
            fields
                .iter()
                .enumerate()
                .filter(|(_, f)| rest.len() > f.name().len() + 1)
                .filter(|(_, f)| rest.starts_with(f.name().as_str()) && rest[f.name().len()..].starts_with('.'))
                .max_by_key(|(_, f)| f.name().len())
                .map(|(i, _)| i)
        };
        let Some(i) = exact.or_else(prefix) else {
            let first = rest.split('.').next().unwrap_or(rest);
            let names: Vec<&str> = fields.iter().map(|f| f.name().as_str()).collect();
            return Err(if walked.is_empty() {
                format!("no column `{path}`")
            } else {
                format!("`{walked}` has no field `{first}`; it has {}", names.join(", "))
            });
        };
        let field = fields[i].clone();
        steps.push(i);
        if walked.is_empty() {
            walked = field.name().clone();
        } else {
            walked = format!("{walked}.{}", field.name());
        }
        if exact.is_some() {
            return Ok((steps, field));
        }
        rest = &rest[field.name().len() + 1..];
        match field.data_type() {
            DataType::Struct(children) => fields = children.clone(),
            t => {
                return Err(format!(
                    "`{walked}` is {}, not a struct: it has no field `{rest}`",
                    short_type(t)
                ))
            }
        }
    }
}

/// The column of `batch` at `steps` (see [`resolve`]), with the nulls of the structs above it.
fn column_at(batch: &RecordBatch, steps: &[usize]) -> Option<ArrayRef> {
    let (first, deeper) = steps.split_first()?;
    let mut array = batch.columns().get(*first)?.clone();
    for &i in deeper {
        let parent = array.as_struct_opt()?;
        let child = parent.columns().get(i)?.clone();
        array = match parent.nulls() {
            None => child,
            Some(nulls) => {
                let both = NullBuffer::union(Some(nulls), child.logical_nulls().as_ref());
                arrow::array::make_array(child.to_data().into_builder().nulls(both).build().ok()?)
            }
        };
    }
    Some(array)
}

/// A type in a few words: a struct as `struct` with its field count, anything else in full.
fn short_type(t: &DataType) -> String {
    match t {
        DataType::Struct(f) => format!("struct ({} fields)", f.len()),
        t => type_name(t),
    }
}

/// The field paths under `fields` that statistics can be taken of (numbers, fixed-size arrays of
/// numbers), depth first, each with its type.
fn numeric_paths(fields: &Fields, prefix: &str, out: &mut Vec<String>) {
    for f in fields {
        let path = if prefix.is_empty() {
            f.name().clone()
        } else {
            format!("{prefix}.{}", f.name())
        };
        match f.data_type() {
            DataType::Struct(children) => numeric_paths(children, &path, out),
            t if takes_stats(t) => out.push(path),
            _ => {}
        }
    }
}

/// A table's columns as a list for an error: `name (type)`, at most `MAX_LISTED`.
fn columns_of(schema: &Schema) -> String {
    list(
        schema
            .fields()
            .iter()
            .map(|f| format!("{} ({})", f.name(), short_type(f.data_type()))),
    )
}

/// At most this many names in a list of an error.
const MAX_LISTED: usize = 24;

fn list(items: impl Iterator<Item = String>) -> String {
    let items: Vec<String> = items.collect();
    if items.len() > MAX_LISTED {
        format!("{}, … ({} in all)", items[..MAX_LISTED].join(", "), items.len())
    } else {
        items.join(", ")
    }
}

/// Statistics of the Parquet tables at `paths` together: of the columns `only` names (a
/// column's name, or a field path into a struct column such as `pose.pose.position.x`), else of
/// every numeric column. `reading` is told each file before it is read.
///
/// Refuses, rather than giving nothing, when a named column is in none of the tables (saying
/// which part of a path is missing and what is there), when a named column holds no numbers
/// (text, a struct, a variable-length list), and when there is nothing to take statistics of at
/// all (a raw per-topic table, whose fields are all in structs: the error lists the paths that
/// `only` could name).
pub fn table_stats(
    paths: &[&Path],
    only: Option<&[String]>,
    reading: &mut dyn FnMut(&Path),
) -> Result<Vec<ElementStats>, TableError> {
    let mut acc = StatsAccumulator::new(only.map(<[String]>::to_vec));
    let mut schemas: Vec<Table> = Vec::new();
    for path in paths {
        reading(path);
        let table = read_parquet(path)?;
        for b in &table.batches {
            acc.add_batch(b);
        }
        if table.batches.is_empty() {
            // No rows: its columns still get their (empty) statistics.
            acc.add_batch(&RecordBatch::new_empty(table.schema.clone()));
        }
        schemas.push((path.to_path_buf(), table.schema));
    }
    let invalid = |message: String| TableError::Stats { message };
    for name in only.unwrap_or_default() {
        check_named(&schemas, name).map_err(invalid)?;
    }
    if only.is_none() && acc.columns.is_empty() {
        return Err(invalid(nothing_numeric(&schemas)));
    }
    Ok(acc.finish())
}

/// A table read, for the errors: its path and schema.
type Table = (PathBuf, arrow::datatypes::SchemaRef);

/// What a table has, for an error: `its columns are …` after its path.
fn has(s: &Schema) -> String {
    format!("its columns are {}", columns_of(s))
}

/// Why statistics cannot be taken of the column `name` of these tables, if they cannot: it is in
/// none of them, or one holds it as something other than numbers.
fn check_named(schemas: &[Table], name: &str) -> Result<(), String> {
    let found: Vec<Result<(Vec<usize>, FieldRef), String>> =
        schemas.iter().map(|(_, s)| resolve(s.fields(), name)).collect();
    let not_numbers = schemas.iter().zip(&found).find_map(|((p, _), r)| {
        r.as_ref()
            .ok()
            .filter(|(_, f)| !takes_stats(f.data_type()))
            .map(|(_, f)| (p, f))
    });
    if let Some((path, field)) = not_numbers {
        let (what, hint) = match field.data_type() {
            DataType::Struct(children) => {
                let mut leaves = Vec::new();
                numeric_paths(children, name, &mut leaves);
                match leaves.len() {
                    0 => (" with no numeric field", String::new()),
                    _ => ("", format!("; name its numeric fields: {}", list(leaves.into_iter()))),
                }
            }
            DataType::List(_) | DataType::LargeList(_) => (" (a list of varying length)", String::new()),
            _ => ("", String::new()),
        };
        return Err(format!(
            "{}: column `{name}` is {}{what}: statistics are taken of numbers and fixed-size arrays of numbers{hint}",
            path.display(),
            short_type(field.data_type())
        ));
    }
    if found.iter().any(Result::is_ok) {
        return Ok(());
    }
    let why = |(p, s): &Table, e: &Result<_, String>| {
        let e = e.as_ref().err().cloned().unwrap_or_default();
        if e.starts_with("no column") {
            format!("{}: {e}; {}", p.display(), has(s))
        } else {
            format!("{}: column `{name}`: {e}", p.display())
        }
    };
    Err(match (schemas, &found[..]) {
        ([one], [e]) => why(one, e),
        _ => format!(
            "column `{name}` is in none of the {} tables: {}",
            schemas.len(),
            schemas
                .iter()
                .zip(&found)
                .take(3)
                .map(|(t, e)| why(t, e))
                .collect::<Vec<_>>()
                .join("; ")
        ),
    })
}

/// The error for tables with no numeric column: what they have, and the numeric field paths in
/// their structs that `columns` could name.
fn nothing_numeric(schemas: &[Table]) -> String {
    let mut leaves = Vec::new();
    for (_, s) in schemas {
        let mut these = Vec::new();
        numeric_paths(s.fields(), "", &mut these);
        for l in these {
            if !leaves.contains(&l) {
                leaves.push(l);
            }
        }
    }
    let hint = match &leaves[..] {
        [] => "nor any numeric field in a struct column".to_string(),
        [one, ..] => format!(
            "name numeric fields of struct columns with param `columns`, e.g. columns = [\"{one}\"]; those there are: {}",
            list(leaves.iter().cloned())
        ),
    };
    let whose = match schemas {
        [(p, s)] => format!(
            "{} has no numeric column to take statistics of ({})",
            p.display(),
            has(s)
        ),
        many => format!(
            "none of the {} tables has a numeric column to take statistics of ({})",
            many.len(),
            many.iter()
                .take(3)
                .map(|(p, s)| format!("{}: {}", p.display(), has(s)))
                .collect::<Vec<_>>()
                .join("; ")
        ),
    };
    format!("{whose}; {hint}")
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

    use arrow::array::{Float64Array, Int64Array, StructArray};
    use arrow::buffer::NullBuffer;
    use std::sync::Arc;

    /// `{pose: {x}}` (row 1 of `pose` null, its x a value nonetheless), `observation.state` (a
    /// top-level name with a dot) and `observation` (a struct it must not be taken for).
    fn nested() -> RecordBatch {
        let x = Arc::new(Field::new("x", DataType::Float64, true));
        let pose = StructArray::new(
            vec![x.clone()].into(),
            vec![Arc::new(Float64Array::from(vec![1.0, 100.0, 3.0])) as ArrayRef],
            Some(NullBuffer::from(vec![true, false, true])),
        );
        let observation = StructArray::new(
            vec![Arc::new(Field::new("state", DataType::Int64, true))].into(),
            vec![Arc::new(Int64Array::from(vec![-5, -5, -5])) as ArrayRef],
            None,
        );
        let columns: Vec<(&str, ArrayRef)> = vec![
            ("pose", Arc::new(pose)),
            ("observation.state", Arc::new(Int64Array::from(vec![1, 2, 3]))),
            ("observation", Arc::new(observation)),
        ];
        let schema = Schema::new(
            columns
                .iter()
                .map(|(n, a)| Field::new(*n, a.data_type().clone(), true))
                .collect::<Vec<_>>(),
        );
        RecordBatch::try_new(Arc::new(schema), columns.into_iter().map(|(_, a)| a).collect()).unwrap()
    }

    #[test]
    fn field_paths_reach_into_structs_and_respect_their_nulls() {
        let b = nested();
        let only = ["pose.x", "observation.state"].map(String::from).to_vec();
        let mut acc = StatsAccumulator::new(Some(only));
        acc.add_batch(&b);
        let s = acc.finish();
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].column.as_str(), s[0].count, s[0].max), ("pose.x", 2, Some(3.0)));
        // The column named `observation.state`, not the field `state` of `observation`.
        assert_eq!((s[1].column.as_str(), s[1].min), ("observation.state", Some(1.0)));
        let e = resolve(b.schema().fields(), "pose.y").unwrap_err();
        assert_eq!(e, "`pose` has no field `y`; it has x");
        let e = resolve(b.schema().fields(), "pose.x.z").unwrap_err();
        assert_eq!(e, "`pose.x` is float64, not a struct: it has no field `z`");
        assert_eq!(resolve(b.schema().fields(), "nope").unwrap_err(), "no column `nope`");
        assert_eq!(resolve(b.schema().fields(), "observation.state").unwrap().0, vec![1]);
        let mut paths = Vec::new();
        numeric_paths(b.schema().fields(), "", &mut paths);
        assert_eq!(paths, ["pose.x", "observation.state", "observation.state"]);
    }

    #[test]
    fn table_stats_of_an_empty_table_count_nothing_rather_than_vanish() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("empty.parquet");
        let b = nested();
        crate::write_parquet(&path, b.schema(), &[], &[]).unwrap();
        let only = ["pose.x".to_string()];
        let s = table_stats(&[path.as_path()], Some(&only), &mut |_| {}).unwrap();
        assert_eq!((s.len(), s[0].count, s[0].mean), (1, 0, None));
        let s = table_stats(&[path.as_path()], None, &mut |_| {}).unwrap();
        assert_eq!(s[0].column, "observation.state");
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
