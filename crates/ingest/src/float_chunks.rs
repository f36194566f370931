//! Parquet column chunks for sensor floats, encoded here rather than by parquet-rs' Arrow writer.
//!
//! Most of a robot log's bytes are float leaves (poses, covariances, scan ranges) under
//! structs, fixed arrays and lists that are never null. The Arrow writer handles every shape
//! through one general path: it gathers each value through an index, materialises a level per
//! value and copies values twice before compressing — half of ingest's time on the benchmark
//! bag. For this one shape the chunk is simple to write directly: repetition and definition
//! levels follow from the list offsets as runs (a list of 36 values is two runs), the values
//! are the Arrow buffer itself, split into byte planes and compressed by zstd. Pages are data
//! pages v2 (levels stored as they are, values compressed apart: with v1 both go through one
//! stream, and zstd copies streamed input into its window, measured at 6 % of ingest), RLE
//! levels, no statistics (floats are not what readers prune by), and an offset index so readers
//! can still seek by page.
//!
//! Values are BYTE_STREAM_SPLIT: byte k of every value, then byte k+1, and so on. A sensor
//! float's sign and exponent bytes barely change while its low mantissa bytes are noise; laid
//! side by side, zstd finds the former nearly free and spends little on the latter. Interleaved
//! (PLAIN), zstd level 1 ran at 450 MB/s on noisy laser ranges and kept 84 % of their size;
//! split, 630 MB/s and 59 % (odometry f64: 360 → 3,900 MB/s, 96 % → 76 %). pyarrow, polars,
//! DuckDB and parquet-rs read it. A page whose values zstd cannot shrink is stored as it is
//! (`is_compressed = false`), so readers do not run a decompressor over it.
//!
//! The chunk is appended to the row group with parquet-rs' `append_column`, which writes the
//! metadata, the footer and the Arrow schema as for any other column.

use arrow::array::{Array, ArrayRef, FixedSizeListArray, Float32Array, Float64Array, ListArray, StructArray};
use arrow::datatypes::DataType;
use bytes::Bytes;
use parquet::basic::{Compression, Encoding, ZstdLevel};
use parquet::column::writer::ColumnCloseResult;
use parquet::file::metadata::ColumnChunkMetaData;
use parquet::file::page_index::offset_index::{OffsetIndexMetaData, PageLocation};
use parquet::schema::types::ColumnDescPtr;
use zstd::zstd_safe;

/// Uncompressed value bytes per page: parquet's customary 1 MiB.
const PAGE_VALUE_BYTES: usize = 1 << 20;

/// The values of a float leaf, borrowed from its Arrow array.
#[derive(Clone, Copy)]
enum Values<'a> {
    F32(&'a [f32]),
    F64(&'a [f64]),
}

impl Values<'_> {
    fn width(&self) -> usize {
        match self {
            Values::F32(_) => 4,
            Values::F64(_) => 8,
        }
    }
    fn bytes(&self, from: usize, to: usize) -> &[u8] {
        // The little-endian IEEE bytes, which is what the buffer holds on a little-endian
        // machine (the only kind `fast_leaves` accepts).
        match self {
            Values::F32(v) => bytemuck::cast_slice(&v[from..to]),
            Values::F64(v) => bytemuck::cast_slice(&v[from..to]),
        }
    }
}

/// A list level between the row and the leaf.
#[derive(Clone, Copy)]
enum Layer<'a> {
    /// A variable list: item range of entry i is offsets[i]..offsets[i + 1].
    List(&'a [i32]),
    /// A fixed-size list of n items.
    Fixed(usize),
}

impl Layer<'_> {
    fn child_start(&self, i: usize) -> usize {
        match self {
            Layer::List(o) => o[i] as usize,
            Layer::Fixed(n) => i * n,
        }
    }
}

/// One float leaf of a top-level column, ready to encode.
pub struct FloatLeaf<'a> {
    layers: Vec<Layer<'a>>,
    values: Values<'a>,
    rows: usize,
}

/// The leaves of a top-level column in Parquet's order (depth first), if every one is a
/// non-null float under non-null structs and lists; `None` sends the column to the general
/// writer.
pub fn fast_leaves<'a>(array: &'a ArrayRef) -> Option<Vec<FloatLeaf<'a>>> {
    if cfg!(target_endian = "big") {
        return None;
    }
    if array.is_empty() {
        return None;
    }
    let mut out = Vec::new();
    collect(array.as_ref(), &mut Vec::new(), array.len(), &mut out).then_some(out)
}

fn collect<'a>(array: &'a dyn Array, layers: &mut Vec<Layer<'a>>, rows: usize, out: &mut Vec<FloatLeaf<'a>>) -> bool {
    // Sliced arrays would need their offsets carried through; ingest's batches never are.
    if array.null_count() != 0 || array.offset() != 0 {
        return false;
    }
    let any = array.as_any();
    let mut leaf = |values| {
        out.push(FloatLeaf {
            layers: layers.clone(),
            values,
            rows,
        });
        true
    };
    // Each arm downcasts to the array its data type names; a mismatch (never produced by
    // arrow-rs) sends the column to the general writer rather than panicking.
    match array.data_type() {
        DataType::Float32 => any
            .downcast_ref::<Float32Array>()
            .is_some_and(|v| leaf(Values::F32(v.values()))),
        DataType::Float64 => any
            .downcast_ref::<Float64Array>()
            .is_some_and(|v| leaf(Values::F64(v.values()))),
        DataType::Struct(fields) if !fields.is_empty() && fields.iter().all(|f| !f.is_nullable()) => any
            .downcast_ref::<StructArray>()
            .is_some_and(|s| s.columns().iter().all(|c| collect(c.as_ref(), layers, rows, out))),
        DataType::List(item) if !item.is_nullable() => {
            let Some(l) = any.downcast_ref::<ListArray>() else {
                return false;
            };
            layers.push(Layer::List(l.offsets().as_ref()));
            let ok = collect(l.values().as_ref(), layers, rows, out);
            layers.pop();
            ok
        }
        DataType::FixedSizeList(item, n) if !item.is_nullable() && *n > 0 => {
            let Some(l) = any.downcast_ref::<FixedSizeListArray>() else {
                return false;
            };
            layers.push(Layer::Fixed(*n as usize));
            let ok = collect(l.values().as_ref(), layers, rows, out);
            layers.pop();
            ok
        }
        _ => false,
    }
}

/// Whether the leaf's nesting gives the levels Parquet's schema expects for `descr` (a
/// non-null list adds one repetition and one definition level; structs add none).
pub fn matches_descriptor(leaf: &FloatLeaf, descr: &ColumnDescPtr) -> bool {
    let depth = leaf.layers.len() as i16;
    let physical_ok = matches!(
        (leaf.values, descr.physical_type()),
        (Values::F32(_), parquet::basic::Type::FLOAT) | (Values::F64(_), parquet::basic::Type::DOUBLE)
    );
    physical_ok && descr.max_def_level() == depth && descr.max_rep_level() == depth
}

/// Runs of one level value, written as Parquet's RLE/bit-packed hybrid using RLE runs only
/// (levels here come in long runs; a value is one byte since levels never exceed 255).
#[derive(Default)]
struct LevelRuns {
    out: Vec<u8>,
    value: u8,
    count: u32,
    entries: usize,
}

impl LevelRuns {
    fn push(&mut self, value: u8, count: u32) {
        if count == 0 {
            return;
        }
        self.entries += count as usize;
        if value == self.value {
            self.count += count;
            return;
        }
        self.flush();
        self.value = value;
        self.count = count;
    }

    fn flush(&mut self) {
        if self.count > 0 {
            put_varint(&mut self.out, u64::from(self.count) << 1);
            self.out.push(self.value);
            self.count = 0;
        }
    }

    fn finish(&mut self) -> &[u8] {
        self.flush();
        &self.out
    }

    fn clear(&mut self) {
        self.out.clear();
        self.value = 0;
        self.count = 0;
        self.entries = 0;
    }
}

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// Levels of item `i` at list depth `d` (0 = the row), depth first.
fn levels(layers: &[Layer], d: usize, i: usize, rep: u8, rep_runs: &mut LevelRuns, def_runs: &mut LevelRuns) {
    let layer = layers[d];
    let (start, end) = (layer.child_start(i), layer.child_start(i + 1));
    let depth = (d + 1) as u8;
    if start == end {
        // An empty list: one entry, defined down to the list itself.
        rep_runs.push(rep, 1);
        def_runs.push(d as u8, 1);
    } else if d + 1 == layers.len() {
        // The innermost list: its items are leaf values, all defined.
        let n = (end - start) as u32;
        rep_runs.push(rep, 1);
        rep_runs.push(depth, n - 1);
        def_runs.push(depth, n);
    } else {
        levels(layers, d + 1, start, rep, rep_runs, def_runs);
        for c in start + 1..end {
            levels(layers, d + 1, c, depth, rep_runs, def_runs);
        }
    }
}

/// The index of the first leaf value of row `r`.
fn first_value(layers: &[Layer], r: usize) -> usize {
    layers.iter().fold(r, |i, l| l.child_start(i))
}

/// A reusable encoder (its zstd context and scratch buffers survive between chunks).
pub struct FloatChunkEncoder {
    cctx: zstd_safe::CCtx<'static>,
    level: ZstdLevel,
    rep: LevelRuns,
    def: LevelRuns,
    compressed: Vec<u8>,
    /// The page's values split into byte planes.
    planes: Vec<u8>,
}

impl FloatChunkEncoder {
    pub fn new(level: ZstdLevel) -> Result<Self, String> {
        let mut cctx = zstd_safe::CCtx::try_create().ok_or("zstd could not allocate a compression context")?;
        cctx.set_parameter(zstd_safe::CParameter::CompressionLevel(level.compression_level()))
            .map_err(|code| format!("zstd: {}", zstd_safe::get_error_name(code)))?;
        Ok(FloatChunkEncoder {
            cctx,
            level,
            rep: LevelRuns::default(),
            def: LevelRuns::default(),
            compressed: Vec::new(),
            planes: Vec::new(),
        })
    }

    pub fn level(&self) -> ZstdLevel {
        self.level
    }

    /// Encode one leaf as a column chunk: its bytes (offsets from 0) and the metadata that
    /// `SerializedRowGroupWriter::append_column` needs.
    pub fn encode(&mut self, leaf: &FloatLeaf, descr: ColumnDescPtr) -> Result<(Bytes, ColumnCloseResult), String> {
        let mut chunk = Vec::new();
        let mut locations = Vec::new();
        let (mut uncompressed_total, mut entries_total) = (0usize, 0usize);
        let width = leaf.values.width();
        let per_page = (PAGE_VALUE_BYTES / width).max(1);
        let mut row = 0;
        while row < leaf.rows {
            // Pages end on row boundaries (readers with an offset index rely on it): take rows
            // until the page holds about PAGE_VALUE_BYTES of values.
            let v0 = first_value(&leaf.layers, row);
            let end_row = page_end(&leaf.layers, row, leaf.rows, v0 + per_page);
            let v1 = first_value(&leaf.layers, end_row);
            self.rep.clear();
            self.def.clear();
            let entries = if leaf.layers.is_empty() {
                end_row - row
            } else {
                for r in row..end_row {
                    levels(&leaf.layers, 0, r, 0, &mut self.rep, &mut self.def);
                }
                self.rep.entries
            };
            let offset = chunk.len();
            let uncompressed = self.page(leaf, end_row - row, (v0, v1), entries, &mut chunk)?;
            locations.push(PageLocation {
                offset: offset as i64,
                compressed_page_size: (chunk.len() - offset) as i32,
                first_row_index: row as i64,
            });
            uncompressed_total += uncompressed;
            entries_total += entries;
            row = end_row;
        }
        let mut encodings = vec![Encoding::BYTE_STREAM_SPLIT];
        if !leaf.layers.is_empty() {
            encodings.push(Encoding::RLE);
        }
        let metadata = ColumnChunkMetaData::builder(descr)
            .set_encodings(encodings)
            .set_compression(Compression::ZSTD(self.level))
            .set_num_values(entries_total as i64)
            .set_total_compressed_size(chunk.len() as i64)
            .set_total_uncompressed_size(uncompressed_total as i64)
            .set_data_page_offset(0)
            .build()
            .map_err(|e| e.to_string())?;
        let close = ColumnCloseResult {
            bytes_written: chunk.len() as u64,
            rows_written: leaf.rows as u64,
            metadata,
            bloom_filter: None,
            column_index: None,
            offset_index: Some(OffsetIndexMetaData {
                page_locations: locations,
                unencoded_byte_array_data_bytes: None,
            }),
        };
        Ok((Bytes::from(chunk), close))
    }

    /// Append one data page (v2: header, levels as they are, then the values compressed)
    /// holding rows `rows`, values v0..v1 and the levels gathered in `self.rep`/`self.def`;
    /// returns its uncompressed size with header.
    fn page(
        &mut self,
        leaf: &FloatLeaf,
        rows: usize,
        (v0, v1): (usize, usize),
        entries: usize,
        chunk: &mut Vec<u8>,
    ) -> Result<usize, String> {
        let values = leaf.values.bytes(v0, v1);
        split_byte_planes(values, leaf.values.width(), &mut self.planes);
        self.compressed.clear();
        self.compressed.reserve(zstd_safe::compress_bound(values.len()));
        self.cctx
            .compress2(&mut self.compressed, &self.planes)
            .map_err(|code| format!("zstd: {}", zstd_safe::get_error_name(code)))?;
        let compressed = self.compressed.len() < self.planes.len();
        let stored = if compressed { &self.compressed } else { &self.planes };
        let (rep, def): (&[u8], &[u8]) = if leaf.layers.is_empty() {
            (&[], &[])
        } else {
            (self.rep.finish(), self.def.finish())
        };
        let header = page_header(&PageSizes {
            entries,
            rows,
            rep: rep.len(),
            def: def.len(),
            values: values.len(),
            stored_values: stored.len(),
            compressed,
        });
        chunk.extend_from_slice(&header);
        chunk.extend_from_slice(rep);
        chunk.extend_from_slice(def);
        chunk.extend_from_slice(stored);
        Ok(header.len() + rep.len() + def.len() + values.len())
    }
}

/// The row where a page that starts at `row` should end: the first row after it whose first
/// value is at or past `value_target`, or the end.
fn page_end(layers: &[Layer], row: usize, rows: usize, value_target: usize) -> usize {
    let (mut lo, mut hi) = (row + 1, rows);
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if first_value(layers, mid) >= value_target {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    lo
}

/// BYTE_STREAM_SPLIT: byte k of value i goes to `out[k * n + i]`, for values of `width` bytes.
fn split_byte_planes(values: &[u8], width: usize, out: &mut Vec<u8>) {
    let n = values.len() / width;
    out.clear();
    out.resize(values.len(), 0);
    // One plane at a time: each pass reads with a fixed stride and writes sequentially.
    for (k, plane) in out.chunks_exact_mut(n.max(1)).enumerate().take(width) {
        for (dst, value) in plane.iter_mut().zip(values.chunks_exact(width)) {
            *dst = value[k];
        }
    }
}

/// What a data page holds, for its header.
struct PageSizes {
    entries: usize,
    rows: usize,
    rep: usize,
    def: usize,
    values: usize,
    /// Bytes of values as stored: compressed, or as they are.
    stored_values: usize,
    compressed: bool,
}

/// A v2 data page header in Thrift's compact protocol: PageHeader with a DataPageHeaderV2
/// (BYTE_STREAM_SPLIT values, RLE levels, no nulls, no statistics).
fn page_header(p: &PageSizes) -> Vec<u8> {
    fn i32_field(out: &mut Vec<u8>, delta: u8, v: usize) {
        let v = v as i64;
        out.push((delta << 4) | 5); // field type 5: i32
        put_varint(out, ((v << 1) ^ (v >> 63)) as u64); // zigzag
    }
    const DATA_PAGE_V2: usize = 3;
    const BYTE_STREAM_SPLIT: usize = 9;
    let levels = p.rep + p.def;
    let mut h = Vec::with_capacity(40);
    i32_field(&mut h, 1, DATA_PAGE_V2); // 1: type
    i32_field(&mut h, 1, levels + p.values); // 2: uncompressed_page_size
    i32_field(&mut h, 1, levels + p.stored_values); // 3: compressed_page_size
    h.push((5 << 4) | 12); // 8: data_page_header_v2, a struct
    i32_field(&mut h, 1, p.entries); // 1: num_values
    i32_field(&mut h, 1, 0); // 2: num_nulls
    i32_field(&mut h, 1, p.rows); // 3: num_rows
    i32_field(&mut h, 1, BYTE_STREAM_SPLIT); // 4: encoding
    i32_field(&mut h, 1, p.def); // 5: definition_levels_byte_length
    i32_field(&mut h, 1, p.rep); // 6: repetition_levels_byte_length
    if !p.compressed {
        h.push((1 << 4) | 2); // 7: is_compressed, a bool field whose type says false
    }
    h.push(0); // end of DataPageHeaderV2 (an absent is_compressed means true)
    h.push(0); // end of PageHeader
    h
}
