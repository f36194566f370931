//! A summary of one Parquet file for people and machines: schema, row count, statistics, first
//! rows (as text for people, with times in ISO 8601 UTC, and as typed JSON values).

use super::parquet_io::{read_parquet, validate_schema};
use super::spec::type_name;
use super::stats::{ElementStats, StatsAccumulator, QUANTILES};
use super::tables::{by_name, element_names};
use super::TableError;
use arrow::array::{Array, AsArray};
use arrow::datatypes::{
    DataType, DurationMicrosecondType, DurationMillisecondType, DurationNanosecondType, DurationSecondType,
    Float16Type, Float32Type, Float64Type, Int16Type, Int32Type, Int64Type, Int8Type, TimeUnit,
    TimestampMicrosecondType, TimestampMillisecondType, TimestampNanosecondType, TimestampSecondType, UInt16Type,
    UInt32Type, UInt64Type, UInt8Type,
};
use arrow::util::display::{ArrayFormatter, FormatOptions};
use lfdpipe_fsx::iso8601_utc;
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
    /// The first rows as text, for people (times as ISO 8601 UTC).
    pub head: Vec<Vec<String>>,
    /// The same rows as typed JSON values: numbers, bools, null, strings, lists and structs as
    /// arrays and objects, times as ISO 8601 UTC strings, durations as integers of their unit.
    pub head_values: Vec<Vec<Value>>,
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
    // Timestamps without a zone hold UTC (what lfdpipe writes): say so with the `Z`.
    let opts = FormatOptions::default()
        .with_null("null")
        .with_timestamp_format(Some("%Y-%m-%dT%H:%M:%S%.fZ"));
    let mut head_rows = Vec::new();
    let mut head_values = Vec::new();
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
            head_values.push(b.columns().iter().map(|c| cell_json(c.as_ref(), i, &opts)).collect());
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
        head_values,
    })
}

/// Row `i` of `array` as a typed JSON value: null, a bool, a number (a float that is NaN or
/// infinite as its text, JSON having none), a string, an array (lists), an object (structs and
/// maps with text keys), a timestamp as ISO 8601 UTC, a duration as an integer of its unit. Other
/// types (binary, decimals, dates) as the text people see.
fn cell_json(array: &dyn Array, i: usize, opts: &FormatOptions) -> Value {
    if array.is_null(i) {
        return Value::Null;
    }
    let text = || {
        ArrayFormatter::try_new(array, opts)
            .map(|f| Value::String(f.value(i).to_string()))
            .unwrap_or(Value::Null)
    };
    let float = |v: f64| {
        if v.is_finite() {
            json!(v)
        } else {
            Value::String(v.to_string())
        }
    };
    macro_rules! prim {
        ($t:ty) => {
            json!(array.as_primitive::<$t>().value(i))
        };
    }
    match array.data_type() {
        DataType::Null => Value::Null,
        DataType::Boolean => json!(array.as_boolean().value(i)),
        DataType::Int8 => prim!(Int8Type),
        DataType::Int16 => prim!(Int16Type),
        DataType::Int32 => prim!(Int32Type),
        DataType::Int64 => prim!(Int64Type),
        DataType::UInt8 => prim!(UInt8Type),
        DataType::UInt16 => prim!(UInt16Type),
        DataType::UInt32 => prim!(UInt32Type),
        DataType::UInt64 => prim!(UInt64Type),
        DataType::Float16 => float(array.as_primitive::<Float16Type>().value(i).to_f64()),
        DataType::Float32 => float(f64::from(array.as_primitive::<Float32Type>().value(i))),
        DataType::Float64 => float(array.as_primitive::<Float64Type>().value(i)),
        DataType::Utf8 => json!(array.as_string::<i32>().value(i)),
        DataType::LargeUtf8 => json!(array.as_string::<i64>().value(i)),
        DataType::Utf8View => json!(array.as_string_view().value(i)),
        DataType::Timestamp(unit, None) => {
            let v = match unit {
                TimeUnit::Second => array
                    .as_primitive::<TimestampSecondType>()
                    .value(i)
                    .checked_mul(1_000_000_000),
                TimeUnit::Millisecond => array
                    .as_primitive::<TimestampMillisecondType>()
                    .value(i)
                    .checked_mul(1_000_000),
                TimeUnit::Microsecond => array
                    .as_primitive::<TimestampMicrosecondType>()
                    .value(i)
                    .checked_mul(1_000),
                TimeUnit::Nanosecond => Some(array.as_primitive::<TimestampNanosecondType>().value(i)),
            };
            v.map(|ns| Value::String(iso8601_utc(ns))).unwrap_or_else(text)
        }
        DataType::Duration(unit) => match unit {
            TimeUnit::Second => prim!(DurationSecondType),
            TimeUnit::Millisecond => prim!(DurationMillisecondType),
            TimeUnit::Microsecond => prim!(DurationMicrosecondType),
            TimeUnit::Nanosecond => prim!(DurationNanosecondType),
        },
        DataType::List(_) => list_json(array.as_list::<i32>().value(i).as_ref(), opts),
        DataType::LargeList(_) => list_json(array.as_list::<i64>().value(i).as_ref(), opts),
        DataType::FixedSizeList(_, _) => list_json(array.as_fixed_size_list().value(i).as_ref(), opts),
        DataType::Struct(fields) => {
            let s = array.as_struct();
            Value::Object(
                fields
                    .iter()
                    .zip(s.columns())
                    .map(|(f, c)| (f.name().clone(), cell_json(c.as_ref(), i, opts)))
                    .collect(),
            )
        }
        DataType::Map(_, _) => {
            let entries = array.as_map().value(i);
            let (keys, values) = (entries.column(0), entries.column(1));
            let as_object: Option<serde_json::Map<String, Value>> = (0..entries.len())
                .map(|k| match cell_json(keys.as_ref(), k, opts) {
                    Value::String(key) => Some((key, cell_json(values.as_ref(), k, opts))),
                    _ => None,
                })
                .collect();
            match as_object {
                Some(m) => Value::Object(m),
                None => list_json(&entries, opts),
            }
        }
        DataType::Dictionary(_, _) => {
            let d = array.as_any_dictionary();
            match d.normalized_keys().get(i) {
                Some(&k) => cell_json(d.values().as_ref(), k, opts),
                None => text(),
            }
        }
        _ => text(),
    }
}

fn list_json(values: &dyn Array, opts: &FormatOptions) -> Value {
    Value::Array((0..values.len()).map(|k| cell_json(values, k, opts)).collect())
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
            "head": self.head_values.iter().map(|row| {
                self.head_columns.iter().cloned().zip(row.iter().cloned()).collect::<serde_json::Map<_, _>>()
            }).collect::<Vec<_>>(),
        })
    }
}
