//! Declarative table specifications: the expected columns of each table kind, used both to
//! build Arrow schemas and to validate files we read, and exported as `schemas/*.json`.

use arrow::datatypes::{DataType, Field, Fields, TimeUnit};
use serde_json::{json, Value};
use std::sync::Arc;

/// The type a column must have. Mostly an exact Arrow type; vectors of per-dataset width
/// (`observation.state`, `action`) accept any fixed width.
#[derive(Debug, Clone, PartialEq)]
pub enum ColumnType {
    Exact(DataType),
    /// `FixedSizeList<Float32, N>` for any N ≥ 1 (width chosen by the dataset).
    F32Vector,
}

impl ColumnType {
    pub fn matches(&self, found: &DataType) -> bool {
        match self {
            ColumnType::Exact(expected) => same_shape(expected, found),
            ColumnType::F32Vector => match found {
                DataType::FixedSizeList(item, n) => *n >= 1 && item.data_type() == &DataType::Float32,
                _ => false,
            },
        }
    }

    /// The Arrow type to write, given the vector width where the spec leaves it open.
    pub fn to_arrow(&self, width: Option<i32>) -> DataType {
        match self {
            ColumnType::Exact(t) => t.clone(),
            ColumnType::F32Vector => f32_vector(width.unwrap_or(1)),
        }
    }

    pub fn describe(&self) -> String {
        match self {
            ColumnType::Exact(t) => type_name(t),
            ColumnType::F32Vector => "fixed_size_list<float32, N>".to_string(),
        }
    }
}

pub fn f32_vector(width: i32) -> DataType {
    DataType::FixedSizeList(Arc::new(Field::new("item", DataType::Float32, false)), width)
}

pub fn utf8_list() -> DataType {
    DataType::List(Arc::new(Field::new("item", DataType::Utf8, true)))
}

pub fn timestamp_ns() -> DataType {
    DataType::Timestamp(TimeUnit::Nanosecond, None)
}

/// Structural type equality that ignores the names and nullability of list items and the
/// timezone label, which differ between writers (pyarrow names list items `element`,
/// arrow-rs `item`) without changing what the data means.
pub fn same_shape(expected: &DataType, found: &DataType) -> bool {
    use DataType::*;
    match (expected, found) {
        (List(a), List(b)) | (LargeList(a), LargeList(b)) => same_shape(a.data_type(), b.data_type()),
        (FixedSizeList(a, n), FixedSizeList(b, m)) => n == m && same_shape(a.data_type(), b.data_type()),
        (Struct(a), Struct(b)) => {
            a.len() == b.len()
                && a.iter()
                    .zip(b.iter())
                    .all(|(x, y)| x.name() == y.name() && same_shape(x.data_type(), y.data_type()))
        }
        (Timestamp(u1, _), Timestamp(u2, _)) => u1 == u2,
        _ => expected == found,
    }
}

/// A short, pyarrow-like name for an Arrow type, used in messages and schema files.
pub fn type_name(t: &DataType) -> String {
    use DataType::*;
    match t {
        Boolean => "bool".into(),
        Int8 => "int8".into(),
        Int16 => "int16".into(),
        Int32 => "int32".into(),
        Int64 => "int64".into(),
        UInt8 => "uint8".into(),
        UInt16 => "uint16".into(),
        UInt32 => "uint32".into(),
        UInt64 => "uint64".into(),
        Float16 => "float16".into(),
        Float32 => "float32".into(),
        Float64 => "float64".into(),
        Utf8 => "string".into(),
        LargeUtf8 => "large_string".into(),
        Utf8View => "string_view".into(),
        Binary => "binary".into(),
        LargeBinary => "large_binary".into(),
        Timestamp(u, tz) => match tz {
            Some(tz) => format!("timestamp[{}, tz={tz}]", unit(u)),
            None => format!("timestamp[{}]", unit(u)),
        },
        Duration(u) => format!("duration[{}]", unit(u)),
        List(f) => format!("list<{}>", type_name(f.data_type())),
        LargeList(f) => format!("large_list<{}>", type_name(f.data_type())),
        FixedSizeList(f, n) => format!("fixed_size_list<{}, {n}>", type_name(f.data_type())),
        Struct(fields) => format!(
            "struct<{}>",
            fields
                .iter()
                .map(|f| format!("{}: {}", f.name(), type_name(f.data_type())))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        Dictionary(k, v) => format!("dictionary<{}, {}>", type_name(k), type_name(v)),
        Map(entries, _) => match entries.data_type() {
            Struct(kv) if kv.len() == 2 => format!(
                "map<{}, {}>",
                type_name(kv[0].data_type()),
                type_name(kv[1].data_type())
            ),
            other => format!("map<{}>", type_name(other)),
        },
        other => format!("{other}"),
    }
}

fn unit(u: &TimeUnit) -> &'static str {
    match u {
        TimeUnit::Second => "s",
        TimeUnit::Millisecond => "ms",
        TimeUnit::Microsecond => "us",
        TimeUnit::Nanosecond => "ns",
    }
}

/// One column of a table spec.
#[derive(Debug, Clone)]
pub struct ColumnSpec {
    pub name: &'static str,
    pub ty: ColumnType,
    pub nullable: bool,
    pub required: bool,
    pub doc: &'static str,
}

/// Which columns beyond the declared ones a table may carry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Extra {
    /// No other columns.
    None,
    /// Columns whose names start with this prefix (e.g. `observation.`).
    Prefixed(&'static str),
    /// Any other column (metrics, raw messages).
    Any,
}

/// The specification of one table kind.
#[derive(Debug, Clone)]
pub struct TableSpec {
    pub name: &'static str,
    pub doc: &'static str,
    pub columns: Vec<ColumnSpec>,
    pub extra: Extra,
    /// Documented keys of the Parquet file's key-value metadata.
    pub metadata: Vec<(&'static str, &'static str)>,
}

impl TableSpec {
    pub fn column(&self, name: &str) -> Option<&ColumnSpec> {
        self.columns.iter().find(|c| c.name == name)
    }

    /// An Arrow field for a declared column, with the vector width where the spec leaves it open.
    pub fn field(&self, name: &str, width: Option<i32>) -> Option<Field> {
        self.column(name)
            .map(|c| Field::new(c.name, c.ty.to_arrow(width), c.nullable))
    }

    /// The JSON document written to `schemas/<name>.json`.
    pub fn to_json(&self) -> Value {
        let columns: Vec<Value> = self
            .columns
            .iter()
            .map(|c| {
                json!({
                    "name": c.name,
                    "type": c.ty.describe(),
                    "nullable": c.nullable,
                    "required": c.required,
                    "description": c.doc,
                })
            })
            .collect();
        let extra = match self.extra {
            Extra::None => json!("none"),
            Extra::Prefixed(p) => json!(format!("columns named {p}*")),
            Extra::Any => json!("any"),
        };
        let metadata: serde_json::Map<String, Value> =
            self.metadata.iter().map(|(k, v)| (k.to_string(), json!(v))).collect();
        json!({
            "table": self.name,
            "description": self.doc,
            "columns": columns,
            "extra_columns": extra,
            "file_metadata": metadata,
        })
    }
}

/// Fields of a struct type, for specs of nested columns.
pub fn struct_of(fields: Vec<Field>) -> DataType {
    DataType::Struct(Fields::from(fields))
}
