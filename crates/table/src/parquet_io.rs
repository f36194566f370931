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
                .filter(|kv| kv.key != "ARROW:schema")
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
