//! Parquet read/write. Writes are atomic (temp file + rename), zstd-compressed, with statistics;
//! reads validate against a table spec and name the offending column.

use super::spec::{Extra, TableSpec};
use super::TableError;
use arrow::datatypes::SchemaRef;
use arrow::record_batch::RecordBatch;
use lfdpipe_fsx::AtomicFile;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Row groups of about 128 MiB: large enough for fast scans, small enough to stream.
const ROW_GROUP_BYTES: usize = 128 << 20;

/// A Parquet file read into memory.
#[derive(Debug, Clone)]
pub struct ParquetTable {
    pub path: PathBuf,
    pub schema: SchemaRef,
    pub batches: Vec<RecordBatch>,
    /// The file's key-value metadata (without Arrow's own `ARROW:schema`).
    pub metadata: BTreeMap<String, String>,
}

impl ParquetTable {
    pub fn num_rows(&self) -> usize {
        self.batches.iter().map(|b| b.num_rows()).sum()
    }

    /// All batches concatenated into one.
    pub fn concat(&self) -> Result<RecordBatch, TableError> {
        arrow::compute::concat_batches(&self.schema, &self.batches).map_err(|source| TableError::Arrow {
            path: self.path.clone(),
            source,
        })
    }
}

/// Write `batches` (all of `schema`) to `path` atomically, with `metadata` as key-value pairs.
///
/// The pairs go into both places readers look: the Parquet file's key-value metadata (parquet-rs,
/// DuckDB, `pyarrow.parquet.read_metadata`) and the metadata of the Arrow schema embedded in it
/// (`ARROW:schema`), which is what `pyarrow.parquet.read_table(f).schema.metadata` and polars
/// show. A pair given here wins over one of the same key already in `schema`'s metadata.
pub fn write_parquet(
    path: &Path,
    schema: SchemaRef,
    batches: &[RecordBatch],
    metadata: &[(String, String)],
) -> Result<(), TableError> {
    let io = |source| TableError::Io {
        path: path.to_path_buf(),
        source,
    };
    let pq = |source| TableError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let kv: Vec<KeyValue> = metadata
        .iter()
        .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
        .collect();
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(3).map_err(pq)?))
        .set_statistics_enabled(EnabledStatistics::Page)
        .set_max_row_group_bytes(Some(ROW_GROUP_BYTES))
        .set_key_value_metadata(if kv.is_empty() { None } else { Some(kv) })
        .build();
    let schema = with_schema_metadata(&schema, metadata);
    let mut out = AtomicFile::create(path).map_err(io)?;
    {
        let mut writer = ArrowWriter::try_new(out.file(), schema, Some(props)).map_err(pq)?;
        for b in batches {
            writer.write(b).map_err(pq)?;
        }
        writer.close().map_err(pq)?;
    }
    out.commit().map_err(io)
}

/// `schema` with `metadata` added to its own (a pair given here wins over one of the same key),
/// for the Arrow schema a writer embeds in the file: readers that take a table's metadata from
/// the Arrow schema (pyarrow's `read_table`, polars) then see the same pairs as the file's
/// key-value metadata. Arrow's own `ARROW:schema` key is never copied.
pub fn with_schema_metadata(schema: &SchemaRef, metadata: &[(String, String)]) -> SchemaRef {
    let extra = metadata.iter().filter(|(k, _)| k != ARROW_SCHEMA_KEY);
    if extra.clone().next().is_none() {
        return schema.clone();
    }
    let mut all = schema.metadata().clone();
    for (k, v) in extra {
        all.insert(k.clone(), v.clone());
    }
    Arc::new(schema.as_ref().clone().with_metadata(all))
}

/// The key under which a Parquet file carries its Arrow schema.
const ARROW_SCHEMA_KEY: &str = "ARROW:schema";

/// Read a whole Parquet file.
pub fn read_parquet(path: &Path) -> Result<ParquetTable, TableError> {
    let file = File::open(path).map_err(|source| TableError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let pq = |source| TableError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(pq)?;
    let metadata = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .map(|kvs| {
            kvs.iter()
                .filter(|kv| kv.key != ARROW_SCHEMA_KEY)
                .map(|kv| (kv.key.clone(), kv.value.clone().unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default();
    let schema = builder.schema().clone();
    let reader = builder.build().map_err(pq)?;
    let batches = reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(|source| TableError::Arrow {
            path: path.to_path_buf(),
            source,
        })?;
    Ok(ParquetTable {
        path: path.to_path_buf(),
        schema,
        batches,
        metadata,
    })
}

/// Read a Parquet file and check it against `spec`.
pub fn read_validated(path: &Path, spec: &TableSpec) -> Result<ParquetTable, TableError> {
    let table = read_parquet(path)?;
    validate_schema(path, &table.schema, spec)?;
    Ok(table)
}

/// Check a schema against a spec: every required column present with the right type, declared
/// optional columns of the right type, and no columns the spec does not allow.
pub fn validate_schema(path: &Path, schema: &arrow::datatypes::Schema, spec: &TableSpec) -> Result<(), TableError> {
    for c in &spec.columns {
        match schema.field_with_name(c.name) {
            Ok(f) => {
                if !c.ty.matches(f.data_type()) {
                    return Err(TableError::WrongType {
                        path: path.to_path_buf(),
                        table: spec.name,
                        column: c.name.to_string(),
                        expected: c.ty.describe(),
                        found: super::spec::type_name(f.data_type()),
                    });
                }
            }
            Err(_) if c.required => {
                return Err(TableError::MissingColumn {
                    path: path.to_path_buf(),
                    table: spec.name,
                    column: c.name.to_string(),
                    expected: c.ty.describe(),
                })
            }
            Err(_) => {}
        }
    }
    for f in schema.fields() {
        if spec.column(f.name()).is_some() {
            continue;
        }
        let (allowed, hint) = match spec.extra {
            Extra::Any => (true, ""),
            Extra::Prefixed(p) => (
                f.name().starts_with(p),
                "extra columns of this table must be named with its prefix",
            ),
            Extra::None => (false, "this table has no extra columns"),
        };
        if !allowed {
            let hint = if let Extra::Prefixed(p) = spec.extra {
                if p == "observation." {
                    "extra columns of frames must be named `observation.*`"
                } else {
                    hint
                }
            } else {
                hint
            };
            return Err(TableError::UnexpectedColumn {
                path: path.to_path_buf(),
                table: spec.name,
                column: f.name().to_string(),
                found: super::spec::type_name(f.data_type()),
                hint,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::Int64Array;
    use arrow::datatypes::{DataType, Field, Schema};
    use std::collections::HashMap;

    #[test]
    fn metadata_goes_into_the_embedded_arrow_schema_too() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.parquet");
        let own = HashMap::from([
            ("kept".to_string(), "yes".to_string()),
            ("fps".to_string(), "5".to_string()),
        ]);
        let schema = Arc::new(Schema::new(vec![Field::new("a", DataType::Int64, false)]).with_metadata(own));
        let batch = RecordBatch::try_new(schema.clone(), vec![Arc::new(Int64Array::from(vec![1, 2]))]).unwrap();
        let meta = [
            ("fps".to_string(), "10".to_string()),
            ("ARROW:schema".to_string(), "x".to_string()),
        ];
        write_parquet(&path, schema, &[batch], &meta[..1]).unwrap();
        // The Arrow schema embedded in the file, alone (without the file's other pairs).
        let builder = ParquetRecordBatchReaderBuilder::try_new(File::open(&path).unwrap()).unwrap();
        let file_md = builder.metadata().file_metadata();
        let arrow_only: Vec<KeyValue> = file_md
            .key_value_metadata()
            .unwrap()
            .iter()
            .filter(|kv| kv.key == ARROW_SCHEMA_KEY)
            .cloned()
            .collect();
        let embedded = parquet::arrow::parquet_to_arrow_schema(file_md.schema_descr(), Some(&arrow_only)).unwrap();
        assert_eq!(
            embedded.metadata().get("fps").map(String::as_str),
            Some("10"),
            "the pair given wins"
        );
        assert_eq!(embedded.metadata().get("kept").map(String::as_str), Some("yes"));
        let t = read_parquet(&path).unwrap();
        assert_eq!(t.metadata.get("fps").map(String::as_str), Some("10"));
        assert!(!t.metadata.contains_key(ARROW_SCHEMA_KEY));
        let s = with_schema_metadata(&t.schema, &meta[1..]);
        assert!(
            s.metadata().get(ARROW_SCHEMA_KEY).is_none(),
            "Arrow's own key is never copied"
        );
    }
}
