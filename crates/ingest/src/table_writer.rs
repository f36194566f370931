//! One topic table's Parquet file. Columns whose leaves are all non-null floats are encoded by
//! `float_chunks`; every other column goes through parquet-rs' own Arrow column writers, with
//! the table's properties (dictionaries for text, statistics on prunable columns, LZ4 blobs).
//! Each batch becomes one row group, so memory stays at one batch per topic.
//!
//! A row group's column chunks can be encoded in parallel on rayon's pool (the caller decides
//! when: see `write_tables`) and are appended in schema order: compression is most of ingest's
//! work (on the scan-heavy benchmark mix the writer thread did 1.9 s of the 2.5 s of CPU while
//! the decoder did 0.24 s), and the columns of one batch are independent.

use super::float_chunks::{fast_leaves, matches_descriptor, FloatChunkEncoder, FloatLeaf};
use arrow::array::RecordBatch;
use arrow::datatypes::SchemaRef;
use bytes::Bytes;
use parquet::arrow::arrow_writer::{
    compute_leaves, ArrowColumnChunk, ArrowColumnWriter, ArrowLeafColumn, ArrowRowGroupWriterFactory,
};
use parquet::arrow::{add_encoded_arrow_schema_to_metadata, ArrowSchemaConverter};
use parquet::basic::Compression;
use parquet::basic::ZstdLevel;
use parquet::column::writer::ColumnCloseResult;
use parquet::errors::ParquetError;
use parquet::file::properties::{WriterProperties, WriterPropertiesPtr};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::ColumnDescPtr;
use rayon::prelude::*;
use std::fs::File;
use std::ops::Range;
use std::sync::Arc;
use std::sync::Mutex;

pub struct TableWriter {
    file: SerializedFileWriter<File>,
    columns: ArrowRowGroupWriterFactory,
    schema: SchemaRef,
    /// The Parquet leaf columns of each top-level field, in schema order.
    field_leaves: Vec<Range<usize>>,
    /// Kept apart from `file` (which the row group borrows) for the leaves' compression.
    leaf_descriptors: Vec<ColumnDescPtr>,
    props: WriterPropertiesPtr,
    /// Float encoders (a zstd context and scratch buffers each) kept between row groups; a
    /// worker takes one, or makes one when all are in use.
    floats: Mutex<Vec<FloatChunkEncoder>>,
    row_groups: usize,
}

/// One column chunk to encode.
enum Work<'a> {
    Float {
        leaf: FloatLeaf<'a>,
        level: ZstdLevel,
        descr: ColumnDescPtr,
    },
    /// Boxed: a column writer is large beside a float leaf, and most work is float leaves.
    General {
        writer: Box<ArrowColumnWriter>,
        leaf: ArrowLeafColumn,
    },
}

/// An encoded column chunk, ready to append to the row group.
enum Encoded {
    Float(Bytes, ColumnCloseResult),
    General(ArrowColumnChunk),
}

fn other(e: String) -> ParquetError {
    ParquetError::General(e)
}

impl TableWriter {
    pub fn try_new(file: File, schema: SchemaRef, props: WriterProperties) -> Result<Self, ParquetError> {
        let parquet_schema = ArrowSchemaConverter::new().convert(&schema)?;
        let mut props = props;
        // The Arrow schema travels in the footer, as ArrowWriter does, so readers get back
        // timestamps, durations and fixed-size lists rather than their Parquet encodings.
        // Its metadata carries the file's key-value pairs, where pyarrow's read_table and polars
        // look for them (as lfdpipe_table::write_parquet writes them).
        let pairs: Vec<(String, String)> = props
            .key_value_metadata()
            .into_iter()
            .flatten()
            .filter_map(|kv| Some((kv.key.clone(), kv.value.clone()?)))
            .collect();
        add_encoded_arrow_schema_to_metadata(&lfdpipe_table::with_schema_metadata(&schema, &pairs), &mut props);
        let props = Arc::new(props);
        let file = SerializedFileWriter::new(file, parquet_schema.root_schema_ptr(), props.clone())?;
        let columns = ArrowRowGroupWriterFactory::try_new(&file, schema.clone())?;
        let descr = file.schema_descr();
        // Leaves are numbered depth first, so each field's leaves are one contiguous run.
        let mut counts = vec![0usize; schema.fields().len()];
        for leaf in 0..descr.num_columns() {
            counts[descr.get_column_root_idx(leaf)] += 1;
        }
        let mut start = 0;
        let field_leaves = counts
            .iter()
            .map(|n| {
                start += n;
                start - n..start
            })
            .collect();
        let leaf_descriptors = (0..descr.num_columns()).map(|i| descr.column(i)).collect();
        Ok(TableWriter {
            leaf_descriptors,
            file,
            columns,
            schema,
            field_leaves,
            props,
            floats: Mutex::new(Vec::new()),
            row_groups: 0,
        })
    }

    /// Write `batch` as one row group, its columns encoded in parallel or on this thread.
    pub fn write(&mut self, batch: &RecordBatch, parallel: bool) -> Result<(), ParquetError> {
        let mut general = self.columns.create_column_writers(self.row_groups)?.into_iter();
        let mut work = Vec::new();
        for (f, (field, column)) in self.schema.fields().iter().zip(batch.columns()).enumerate() {
            let leaves = self.field_leaves[f].clone();
            let writers: Vec<_> = general.by_ref().take(leaves.len()).collect();
            let descr = |i: usize| self.leaf_descriptors[i].clone();
            // The direct path writes zstd only: a column given another codec takes the general one.
            let zstd = |i: usize| match self.props.compression(descr(i).path()) {
                Compression::ZSTD(level) => Some(level),
                _ => None,
            };
            // Every leaf direct (with its zstd level), or the whole column general.
            let floats: Option<Vec<_>> = fast_leaves(column)
                .filter(|found| found.len() == leaves.len())
                .and_then(|found| {
                    found
                        .into_iter()
                        .zip(leaves.clone())
                        .map(|(l, i)| zstd(i).filter(|_| matches_descriptor(&l, &descr(i))).map(|z| (l, z)))
                        .collect()
                });
            match floats {
                Some(found) => work.extend(found.into_iter().zip(leaves).map(|((leaf, level), i)| Work::Float {
                    leaf,
                    level,
                    descr: descr(i),
                })),
                None => work.extend(
                    writers
                        .into_iter()
                        .zip(compute_leaves(field, column)?)
                        .map(|(writer, leaf)| Work::General {
                            writer: Box::new(writer),
                            leaf,
                        }),
                ),
            }
        }
        let encoded: Vec<Encoded> = if parallel {
            work.into_par_iter().map(|w| self.encode(w)).collect::<Result<_, _>>()?
        } else {
            work.into_iter().map(|w| self.encode(w)).collect::<Result<_, _>>()?
        };
        let mut group = self.file.next_row_group()?;
        for chunk in encoded {
            match chunk {
                Encoded::Float(bytes, close) => group.append_column(&bytes, close)?,
                Encoded::General(chunk) => chunk.append_to_row_group(&mut group)?,
            }
        }
        group.close()?;
        self.row_groups += 1;
        Ok(())
    }

    /// Encode one column chunk (on a pool thread).
    fn encode(&self, work: Work) -> Result<Encoded, ParquetError> {
        match work {
            Work::Float { leaf, level, descr } => {
                let pooled = {
                    let mut pool = self
                        .floats
                        .lock()
                        .map_err(|_| other("a float encoder panicked".into()))?;
                    pool.iter()
                        .position(|e| e.level() == level)
                        .map(|i| pool.swap_remove(i))
                };
                let mut encoder = match pooled {
                    Some(e) => e,
                    None => FloatChunkEncoder::new(level).map_err(other)?,
                };
                let encoded = encoder.encode(&leaf, descr).map_err(other);
                if let Ok(mut pool) = self.floats.lock() {
                    pool.push(encoder);
                }
                let (bytes, close) = encoded?;
                Ok(Encoded::Float(bytes, close))
            }
            Work::General { mut writer, leaf } => {
                writer.write(&leaf)?;
                Ok(Encoded::General(writer.close()?))
            }
        }
    }

    pub fn close(self) -> Result<(), ParquetError> {
        self.file.close().map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::{
        ArrayRef, FixedSizeListArray, Float32Array, Float64Array, Int32Array, ListArray, StringArray, StructArray,
    };
    use arrow::buffer::OffsetBuffer;
    use arrow::datatypes::{DataType, Field, Fields, Schema};
    use parquet::arrow::arrow_reader::{
        ArrowReaderOptions, ParquetRecordBatchReaderBuilder, RowSelection, RowSelector,
    };
    use parquet::file::metadata::PageIndexPolicy;
    use parquet::file::reader::{FileReader, SerializedFileReader};

    fn item(t: DataType) -> Arc<Field> {
        Arc::new(Field::new("item", t, false))
    }

    fn list(t: DataType, lengths: &[usize], values: ArrayRef) -> ArrayRef {
        Arc::new(ListArray::new(
            item(t),
            OffsetBuffer::from_lengths(lengths.iter().copied()),
            values,
            None,
        ))
    }

    fn fixed(t: DataType, n: i32, values: ArrayRef) -> ArrayRef {
        Arc::new(FixedSizeListArray::new(item(t), n, values, None))
    }

    fn f64s(n: usize, seed: f64) -> ArrayRef {
        Arc::new(Float64Array::from_iter_values((0..n).map(|i| seed + i as f64 * 0.37)))
    }

    fn f32s(n: usize, seed: f32) -> ArrayRef {
        Arc::new(Float32Array::from_iter_values(
            (0..n).map(|i| seed + (i % 977) as f32 * 0.5),
        ))
    }

    /// A batch of `rows` rows covering each shape: plain floats, structs with fixed arrays,
    /// lists with empty ones (variable lengths so pages split mid-way), lists of structs of
    /// lists (empties at both levels), fixed arrays of fixed arrays; and columns that must
    /// take the general path (text beside a float, integers).
    fn batch(rows: usize, seed: f64) -> RecordBatch {
        let scan_len = |r: usize| if r % 7 == 3 { 0 } else { 40 + (r * 13) % 200 };
        let scan_lengths: Vec<usize> = (0..rows).map(scan_len).collect();
        let scan_total: usize = scan_lengths.iter().sum();
        let outer: Vec<usize> = (0..rows).map(|r| r % 4).collect();
        let n_outer: usize = outer.iter().sum();
        let inner: Vec<usize> = (0..n_outer).map(|i| (i * 5) % 3).collect();
        let n_inner: usize = inner.iter().sum();
        let point = Fields::from(vec![
            Field::new("x", DataType::Float64, false),
            Field::new("pts", DataType::List(item(DataType::Float64)), false),
        ]);
        let points = StructArray::new(
            point.clone(),
            vec![
                f64s(n_outer, seed),
                list(DataType::Float64, &inner, f64s(n_inner, -seed)),
            ],
            None,
        );
        let pose = Fields::from(vec![
            Field::new("x", DataType::Float64, false),
            Field::new("cov", DataType::FixedSizeList(item(DataType::Float64), 3), false),
        ]);
        let pose_array = StructArray::new(
            pose.clone(),
            vec![
                f64s(rows, seed * 2.0),
                fixed(DataType::Float64, 3, f64s(rows * 3, seed)),
            ],
            None,
        );
        let tagged = Fields::from(vec![
            Field::new("name", DataType::Utf8, false),
            Field::new("v", DataType::Float64, false),
        ]);
        let tagged_array = StructArray::new(
            tagged.clone(),
            vec![
                Arc::new(StringArray::from_iter_values(
                    (0..rows).map(|r| format!("frame{}", r % 3)),
                )),
                f64s(rows, 1.0),
            ],
            None,
        );
        let grid_t = DataType::FixedSizeList(item(DataType::Float32), 2);
        let columns: Vec<(&str, ArrayRef)> = vec![
            ("t", f64s(rows, seed)),
            ("range_min", f32s(rows, 0.25)),
            ("pose", Arc::new(pose_array)),
            (
                "ranges",
                list(DataType::Float32, &scan_lengths, f32s(scan_total, seed as f32)),
            ),
            ("points", list(DataType::Struct(point), &outer, Arc::new(points))),
            (
                "grid",
                fixed(grid_t.clone(), 3, fixed(DataType::Float32, 2, f32s(rows * 6, 2.0))),
            ),
            ("tagged", Arc::new(tagged_array)),
            ("seq", Arc::new(Int32Array::from_iter_values(0..rows as i32))),
        ];
        let fields: Vec<Field> = columns
            .iter()
            .map(|(n, a)| Field::new(*n, a.data_type().clone(), false))
            .collect();
        RecordBatch::try_new(
            Arc::new(Schema::new(fields)),
            columns.into_iter().map(|(_, a)| a).collect(),
        )
        .unwrap()
    }

    fn write(path: &std::path::Path, batches: &[RecordBatch]) {
        let zstd = parquet::basic::Compression::ZSTD(parquet::basic::ZstdLevel::try_new(1).unwrap());
        write_with(path, batches, zstd);
    }

    fn write_with(path: &std::path::Path, batches: &[RecordBatch], compression: parquet::basic::Compression) {
        let props = WriterProperties::builder().set_compression(compression).build();
        let mut w = TableWriter::try_new(File::create(path).unwrap(), batches[0].schema(), props).unwrap();
        // Row groups encoded in parallel and on one thread alternate: both must write the same.
        for (i, b) in batches.iter().enumerate() {
            w.write(b, i % 2 == 0).unwrap();
        }
        w.close().unwrap();
    }

    fn read(path: &std::path::Path, selection: Option<RowSelection>) -> RecordBatch {
        // With a selection the offset index must be there for every column (Required).
        let policy = if selection.is_some() {
            PageIndexPolicy::Required
        } else {
            PageIndexPolicy::Skip
        };
        let options = ArrowReaderOptions::new().with_page_index_policy(policy);
        let mut builder =
            ParquetRecordBatchReaderBuilder::try_new_with_options(File::open(path).unwrap(), options).unwrap();
        if let Some(s) = selection {
            builder = builder.with_row_selection(s);
        }
        let schema = builder.schema().clone();
        let batches: Vec<RecordBatch> = builder.build().unwrap().map(|b| b.unwrap()).collect();
        arrow::compute::concat_batches(&schema, &batches).unwrap()
    }

    #[test]
    fn every_shape_reads_back_exactly_through_parquet_rs() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.parquet");
        // The middle batch's scan column holds ~1.5 MiB of values: more than one page.
        let batches = [batch(50, 1.0), batch(3000, 2.0), batch(1, 3.0)];
        write(&path, &batches);
        let want = arrow::compute::concat_batches(&batches[0].schema(), &batches).unwrap();
        let got = read(&path, None);
        assert_eq!(got.schema(), want.schema(), "the Arrow schema travels in the footer");
        assert_eq!(got, want);

        let file = SerializedFileReader::new(File::open(&path).unwrap()).unwrap();
        let meta = file.metadata();
        assert_eq!(meta.num_row_groups(), 3, "one row group per batch");
        let group = meta.row_group(1);
        let by_name = |name: &str| {
            (0..group.num_columns())
                .map(|i| group.column(i))
                .find(|c| c.column_path().string() == name)
                .unwrap()
        };
        // Floats took the direct path (no statistics), text and integers parquet-rs' writer.
        assert!(by_name("ranges.list.item").statistics().is_none());
        assert!(by_name("seq").statistics().is_some());
        assert!(by_name("tagged.name").statistics().is_some());
    }

    #[test]
    fn the_offset_index_lets_readers_skip_to_rows() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.parquet");
        let b = batch(6000, 5.0);
        write(&path, std::slice::from_ref(&b));
        let selection = RowSelection::from(vec![
            RowSelector::skip(4100),
            RowSelector::select(300),
            RowSelector::skip(1000),
            RowSelector::select(600),
        ]);
        let got = read(&path, Some(selection));
        let want = arrow::compute::concat_batches(&b.schema(), &[b.slice(4100, 300), b.slice(5400, 600)]).unwrap();
        assert_eq!(got, want);
    }

    #[test]
    fn noise_that_zstd_cannot_shrink_is_stored_as_it_is_and_reads_back() {
        // Every bit random: zstd would grow each page, so pages are written uncompressed
        // (`is_compressed = false`), and readers must still get the values back bit for bit.
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let noise: Vec<f64> = (0..300_000).map(|_| f64::from_bits(next())).collect();
        let schema = Arc::new(Schema::new(vec![Field::new("x", DataType::Float64, false)]));
        let b = RecordBatch::try_new(schema, vec![Arc::new(Float64Array::from(noise)) as ArrayRef]).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.parquet");
        write(&path, std::slice::from_ref(&b));
        // Compared by bits: random bits include NaNs.
        let bits = |b: &RecordBatch| -> Vec<u64> {
            let x = b.column(0).as_any().downcast_ref::<Float64Array>().unwrap();
            x.values().iter().map(|v| v.to_bits()).collect()
        };
        assert_eq!(bits(&read(&path, None)), bits(&b));
        let file = SerializedFileReader::new(File::open(&path).unwrap()).unwrap();
        let column = file.metadata().row_group(0).column(0).clone();
        // Stored as they are: the chunk is no smaller than the values (plus page headers).
        assert!(column.compressed_size() >= 300_000 * 8, "{}", column.compressed_size());
        assert!(column
            .encodings()
            .any(|e| e == parquet::basic::Encoding::BYTE_STREAM_SPLIT));
    }

    #[test]
    fn float_columns_asked_for_another_codec_take_the_general_writer() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.parquet");
        let b = batch(200, 4.0);
        write_with(&path, std::slice::from_ref(&b), parquet::basic::Compression::SNAPPY);
        assert_eq!(read(&path, None), b);
        let file = SerializedFileReader::new(File::open(&path).unwrap()).unwrap();
        let group = file.metadata().row_group(0);
        let ranges = (0..group.num_columns())
            .map(|i| group.column(i))
            .find(|c| c.column_path().string() == "ranges.list.item")
            .unwrap();
        assert_eq!(ranges.compression(), parquet::basic::Compression::SNAPPY);
        assert!(
            ranges.statistics().is_some(),
            "written by parquet-rs, with its statistics"
        );
    }
}
