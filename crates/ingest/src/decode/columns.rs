//! Column builders shaped like the message: one per field, nested as the message nests. Values
//! are appended straight from the wire; `truncate` rolls back a message that failed halfway,
//! so a bad message never leaves the columns out of step.

use arrow::array::{
    ArrayRef, BinaryArray, BooleanArray, DurationNanosecondArray, FixedSizeBinaryArray, FixedSizeListArray, ListArray,
    PrimitiveArray, StringArray, StructArray, TimestampNanosecondArray,
};
use arrow::buffer::{Buffer, OffsetBuffer, ScalarBuffer};
use arrow::datatypes::{DataType, Field, Fields, TimeUnit};
use lfdpipe_formats::Prim;
use lfdpipe_formats::WireCursor as Cursor;
use std::sync::Arc;

/// The wire cursor's errors are messages; the decoder adds the field's path and the message.
type Result<T> = std::result::Result<T, String>;

/// Values that take no bytes on the wire (arrays of field-less messages) kept per column and
/// batch: see `Col::fill`.
const MAX_EMPTY_VALUES: usize = 1 << 24;

/// A builder of one column, holding its values and how they are laid out on the wire.
#[derive(Debug, Clone)]
pub enum Col {
    Bool(Vec<bool>),
    I8(Vec<i8>),
    U8(Vec<u8>),
    I16(Vec<i16>),
    U16(Vec<u16>),
    I32(Vec<i32>),
    U32(Vec<u32>),
    I64(Vec<i64>),
    U64(Vec<u64>),
    F32(Vec<f32>),
    F64(Vec<f64>),
    /// Nanoseconds; `wire` is one of the four time primitives.
    Time {
        wire: Prim,
        ns: Vec<i64>,
    },
    Str {
        offsets: Vec<i32>,
        data: Vec<u8>,
    },
    /// A variable-length byte array (`uint8[]`, `char[]`).
    Bytes {
        offsets: Vec<i32>,
        data: Vec<u8>,
    },
    /// A fixed-length byte array (`uint8[N]`).
    /// `rows` is kept apart from `data` because N may be 0.
    FixedBytes {
        n: usize,
        data: Vec<u8>,
        rows: usize,
    },
    Struct {
        names: Vec<String>,
        children: Vec<Col>,
        len: usize,
    },
    /// A message with no fields: nothing stored (CDR still spends one byte on it).
    Empty {
        len: usize,
    },
    List {
        offsets: Vec<i32>,
        child: Box<Col>,
    },
    /// A fixed-length array (`T[N]`); `rows` as for `FixedBytes`.
    Fixed {
        n: usize,
        child: Box<Col>,
        rows: usize,
    },
}

fn le<const N: usize>(c: &mut Cursor) -> Result<[u8; N]> {
    c.prim::<N>()
}

/// Append `count` primitives in one go: the common case of float and int arrays.
fn bulk<T: bytemuck::Pod, const N: usize>(
    v: &mut Vec<T>,
    c: &mut Cursor,
    count: usize,
    conv: fn([u8; N]) -> T,
) -> Result<()> {
    if count == 0 {
        // An empty sequence is its length alone: no alignment for elements that are not there.
        return Ok(());
    }
    c.align(N)?;
    let bytes = c.take(count.checked_mul(N).ok_or("array too large")?)?;
    if c.little() == cfg!(target_endian = "little") && std::mem::size_of::<T>() == N {
        // The wire's byte order is the machine's: the values are the bytes, copied as one block
        // (an element-wise loop was a tenth of ingest's time).
        let start = v.len();
        v.resize(start + count, T::zeroed());
        bytemuck::cast_slice_mut::<T, u8>(&mut v[start..]).copy_from_slice(bytes);
    } else {
        let little = c.little();
        v.extend(bytes.chunks_exact(N).map(|chunk| {
            let mut a = [0u8; N];
            a.copy_from_slice(chunk); // chunks_exact: always N bytes
            if !little {
                a.reverse();
            }
            conv(a)
        }));
    }
    Ok(())
}

fn offset(len: usize) -> Result<i32> {
    i32::try_from(len).map_err(|_| "a column grew past 2 GiB in one batch".to_string())
}

impl Col {
    /// Rows (values) held.
    pub fn len(&self) -> usize {
        match self {
            Col::Bool(v) => v.len(),
            Col::I8(v) => v.len(),
            Col::U8(v) => v.len(),
            Col::I16(v) => v.len(),
            Col::U16(v) => v.len(),
            Col::I32(v) => v.len(),
            Col::U32(v) => v.len(),
            Col::I64(v) => v.len(),
            Col::U64(v) => v.len(),
            Col::F32(v) => v.len(),
            Col::F64(v) => v.len(),
            Col::Time { ns, .. } => ns.len(),
            Col::Str { offsets, .. } | Col::Bytes { offsets, .. } | Col::List { offsets, .. } => offsets.len() - 1,
            Col::FixedBytes { rows, .. } | Col::Fixed { rows, .. } => *rows,
            Col::Struct { len, .. } | Col::Empty { len } => *len,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Drop rows past `n`.
    pub fn truncate(&mut self, n: usize) {
        match self {
            Col::Bool(v) => v.truncate(n),
            Col::I8(v) => v.truncate(n),
            Col::U8(v) => v.truncate(n),
            Col::I16(v) => v.truncate(n),
            Col::U16(v) => v.truncate(n),
            Col::I32(v) => v.truncate(n),
            Col::U32(v) => v.truncate(n),
            Col::I64(v) => v.truncate(n),
            Col::U64(v) => v.truncate(n),
            Col::F32(v) => v.truncate(n),
            Col::F64(v) => v.truncate(n),
            Col::Time { ns, .. } => ns.truncate(n),
            Col::Str { offsets, data } | Col::Bytes { offsets, data } => {
                offsets.truncate(n + 1);
                data.truncate(offsets[n] as usize);
            }
            Col::FixedBytes { n: k, data, rows } => {
                data.truncate(n * *k);
                *rows = (*rows).min(n);
            }
            Col::Struct { children, len, .. } => {
                for c in children {
                    c.truncate(n);
                }
                *len = (*len).min(n);
            }
            Col::Empty { len } => *len = (*len).min(n),
            Col::List { offsets, child } => {
                offsets.truncate(n + 1);
                child.truncate(offsets[n] as usize);
            }
            Col::Fixed { n: k, child, rows } => {
                child.truncate(n * *k);
                *rows = (*rows).min(n);
            }
        }
    }

    /// An empty builder of the same shape.
    pub fn empty_like(&self) -> Col {
        let mut c = self.clone();
        c.truncate(0);
        c
    }

    /// Decode one value from the wire and append it.
    pub fn decode(&mut self, c: &mut Cursor) -> Result<()> {
        match self {
            Col::Bool(v) => v.push(c.u8()? != 0),
            Col::I8(v) => v.push(c.u8()? as i8),
            Col::U8(v) => v.push(c.u8()?),
            Col::I16(v) => v.push(i16::from_le_bytes(le(c)?)),
            Col::U16(v) => v.push(u16::from_le_bytes(le(c)?)),
            Col::I32(v) => v.push(i32::from_le_bytes(le(c)?)),
            Col::U32(v) => v.push(u32::from_le_bytes(le(c)?)),
            Col::I64(v) => v.push(i64::from_le_bytes(le(c)?)),
            Col::U64(v) => v.push(u64::from_le_bytes(le(c)?)),
            Col::F32(v) => v.push(f32::from_le_bytes(le(c)?)),
            Col::F64(v) => v.push(f64::from_le_bytes(le(c)?)),
            Col::Time { wire, ns } => {
                let (sec, frac) = match wire {
                    Prim::Time1 => (c.u32()? as i64, c.u32()? as i64),
                    Prim::Duration1 => (c.i32()? as i64, c.i32()? as i64),
                    _ => (c.i32()? as i64, c.u32()? as i64),
                };
                ns.push(sec * 1_000_000_000 + frac);
            }
            Col::Str { offsets, data } => {
                let s = c.string()?;
                if let Err(e) = std::str::from_utf8(s) {
                    return Err(format!(
                        "a string at offset {} is not UTF-8 ({e})",
                        c.position() - s.len()
                    ));
                }
                data.extend_from_slice(s);
                offsets.push(offset(data.len())?);
            }
            Col::Bytes { offsets, data } => {
                let n = c.length(1)?;
                data.extend_from_slice(c.take(n)?);
                offsets.push(offset(data.len())?);
            }
            Col::FixedBytes { n, data, rows } => {
                data.extend_from_slice(c.take(*n)?);
                *rows += 1;
            }
            Col::Struct { children, len, .. } => {
                for ch in children.iter_mut() {
                    ch.decode(c)?;
                }
                *len += 1;
            }
            Col::Empty { len } => {
                if c.is_cdr() {
                    // CDR gives an empty structure one placeholder byte.
                    c.u8()?;
                }
                *len += 1;
            }
            Col::List { offsets, child } => {
                let min = child.min_wire_bytes(c.is_cdr());
                if min == 0 {
                    // Elements that take no bytes: the length alone says how many.
                    let n = c.u32()? as usize;
                    child.fill(n)?;
                } else {
                    let n = c.length(min)?;
                    child.decode_many(c, n)?;
                }
                offsets.push(offset(child.len())?);
            }
            Col::Fixed { n, child, rows } => {
                if child.min_wire_bytes(c.is_cdr()) == 0 {
                    child.fill(*n)?;
                } else {
                    child.decode_many(c, *n)?;
                }
                *rows += 1;
            }
        }
        Ok(())
    }

    /// Decode `n` values in a row (an array's elements), in bulk where the layout allows.
    fn decode_many(&mut self, c: &mut Cursor, n: usize) -> Result<()> {
        match self {
            Col::F32(v) => bulk(v, c, n, f32::from_le_bytes),
            Col::F64(v) => bulk(v, c, n, f64::from_le_bytes),
            Col::I32(v) => bulk(v, c, n, i32::from_le_bytes),
            Col::U32(v) => bulk(v, c, n, u32::from_le_bytes),
            Col::I64(v) => bulk(v, c, n, i64::from_le_bytes),
            Col::U64(v) => bulk(v, c, n, u64::from_le_bytes),
            Col::I16(v) => bulk(v, c, n, i16::from_le_bytes),
            Col::U16(v) => bulk(v, c, n, u16::from_le_bytes),
            Col::I8(v) => bulk(v, c, n, i8::from_le_bytes),
            _ => {
                for _ in 0..n {
                    self.decode(c)?;
                }
                Ok(())
            }
        }
    }

    /// The fewest bytes one value can take on the wire (bounds array lengths). 0 for values
    /// that take none: field-less messages in ROS 1 (CDR gives them a placeholder byte),
    /// zero-length fixed arrays, and messages made only of those.
    fn min_wire_bytes(&self, cdr: bool) -> usize {
        match self {
            Col::Bool(_) | Col::I8(_) | Col::U8(_) => 1,
            Col::I16(_) | Col::U16(_) => 2,
            Col::I32(_) | Col::U32(_) | Col::F32(_) => 4,
            Col::I64(_) | Col::U64(_) | Col::F64(_) | Col::Time { .. } => 8,
            Col::Str { .. } | Col::Bytes { .. } | Col::List { .. } => 4,
            Col::FixedBytes { n, .. } => *n,
            Col::Struct { children, .. } => children
                .iter()
                .fold(0usize, |a, c| a.saturating_add(c.min_wire_bytes(cdr))),
            Col::Empty { .. } => usize::from(cdr),
            Col::Fixed { n, child, .. } => n.saturating_mul(child.min_wire_bytes(cdr)),
        }
    }

    /// Append `n` values that take no bytes on the wire (see `min_wire_bytes`), without a loop
    /// per value: an array length read from the message, or fixed arrays of fixed arrays, could
    /// otherwise ask for billions of them and hang the decoder. A batch holds at most
    /// `MAX_EMPTY_VALUES` of them per column (no real message comes near it), so that neither
    /// memory nor the Parquet writer's work grows past that.
    fn fill(&mut self, n: usize) -> Result<()> {
        if n == 0 {
            return Ok(());
        }
        let grow = |len: &mut usize| -> Result<()> {
            match len.checked_add(n).filter(|&l| l <= MAX_EMPTY_VALUES) {
                Some(l) => {
                    *len = l;
                    Ok(())
                }
                None => Err(format!(
                    "{n} more values of a field-less message would pass the {MAX_EMPTY_VALUES} that lfdpipe keeps per batch"
                )),
            }
        };
        match self {
            Col::Empty { len } => grow(len),
            Col::FixedBytes { n: 0, rows, .. } => grow(rows),
            Col::Struct { children, len, .. } => {
                grow(len)?;
                for ch in children.iter_mut() {
                    ch.fill(n)?;
                }
                Ok(())
            }
            Col::Fixed { n: k, child, rows } => {
                grow(rows)?;
                child.fill(n.checked_mul(*k).ok_or("array too large")?)
            }
            _ => Err("internal: values that take bytes cannot be filled in".into()),
        }
    }

    /// The Arrow type of the column.
    pub fn data_type(&self) -> DataType {
        match self {
            Col::Bool(_) => DataType::Boolean,
            Col::I8(_) => DataType::Int8,
            Col::U8(_) => DataType::UInt8,
            Col::I16(_) => DataType::Int16,
            Col::U16(_) => DataType::UInt16,
            Col::I32(_) => DataType::Int32,
            Col::U32(_) => DataType::UInt32,
            Col::I64(_) => DataType::Int64,
            Col::U64(_) => DataType::UInt64,
            Col::F32(_) => DataType::Float32,
            Col::F64(_) => DataType::Float64,
            Col::Time {
                wire: Prim::Time1 | Prim::Time2,
                ..
            } => DataType::Timestamp(TimeUnit::Nanosecond, None),
            Col::Time { .. } => DataType::Duration(TimeUnit::Nanosecond),
            Col::Str { .. } => DataType::Utf8,
            Col::Bytes { .. } => DataType::Binary,
            Col::FixedBytes { n, .. } => DataType::FixedSizeBinary(*n as i32),
            Col::Struct { names, children, .. } => DataType::Struct(struct_fields(names, children)),
            Col::Empty { .. } => DataType::Null,
            Col::List { child, .. } => DataType::List(item(child)),
            Col::Fixed { n, child, .. } => DataType::FixedSizeList(item(child), *n as i32),
        }
    }

    /// Move the values out into an Arrow array, leaving the builder empty.
    pub fn finish(&mut self) -> ArrayRef {
        fn prim<T: ArrowPrimitiveType>(v: &mut Vec<T::Native>) -> ArrayRef {
            Arc::new(PrimitiveArray::<T>::new(ScalarBuffer::from(take_reserving(v)), None))
        }
        use arrow::datatypes::*;
        match self {
            Col::Bool(v) => Arc::new(BooleanArray::from(std::mem::take(v))),
            Col::I8(v) => prim::<Int8Type>(v),
            Col::U8(v) => prim::<UInt8Type>(v),
            Col::I16(v) => prim::<Int16Type>(v),
            Col::U16(v) => prim::<UInt16Type>(v),
            Col::I32(v) => prim::<Int32Type>(v),
            Col::U32(v) => prim::<UInt32Type>(v),
            Col::I64(v) => prim::<Int64Type>(v),
            Col::U64(v) => prim::<UInt64Type>(v),
            Col::F32(v) => prim::<Float32Type>(v),
            Col::F64(v) => prim::<Float64Type>(v),
            Col::Time {
                wire: Prim::Time1 | Prim::Time2,
                ns,
            } => Arc::new(TimestampNanosecondArray::new(
                ScalarBuffer::from(take_reserving(ns)),
                None,
            )),
            Col::Time { ns, .. } => Arc::new(DurationNanosecondArray::new(
                ScalarBuffer::from(take_reserving(ns)),
                None,
            )),
            Col::Str { offsets, data } => {
                let (o, d) = take_bytes(offsets, data);
                // Every string was checked to be UTF-8 when it was decoded.
                Arc::new(StringArray::new(o, d, None))
            }
            Col::Bytes { offsets, data } => {
                let (o, d) = take_bytes(offsets, data);
                Arc::new(BinaryArray::new(o, d, None))
            }
            // `rows` is given explicitly: with N = 0 it cannot be derived from the data. The
            // lengths agree by construction (decode and truncate keep data = rows × N).
            Col::FixedBytes { n, data, rows } => Arc::new(
                FixedSizeBinaryArray::try_new_with_len(
                    *n as i32,
                    Buffer::from_vec(take_reserving(data)),
                    None,
                    std::mem::take(rows),
                )
                .expect("fixed bytes hold rows × N bytes"),
            ),
            Col::Struct { names, children, len } => {
                let fields = struct_fields(names, children);
                let arrays: Vec<ArrayRef> = children.iter_mut().map(|c| c.finish()).collect();
                let n = std::mem::take(len);
                if arrays.is_empty() {
                    Arc::new(StructArray::new_empty_fields(n, None))
                } else {
                    Arc::new(StructArray::new(fields, arrays, None))
                }
            }
            Col::Empty { len } => Arc::new(arrow::array::NullArray::new(std::mem::take(len))),
            Col::List { offsets, child } => {
                let field = item(child);
                let o = OffsetBuffer::new(ScalarBuffer::from(take_offsets(offsets)));
                Arc::new(ListArray::new(field, o, child.finish(), None))
            }
            Col::Fixed { n, child, rows } => {
                let field = item(child);
                let len = std::mem::take(rows);
                Arc::new(
                    FixedSizeListArray::try_new_with_length(field, *n as i32, child.finish(), None, len)
                        .expect("a fixed array holds rows × N values"),
                )
            }
        }
    }
}

/// Move a column's values out, leaving room for as many in the next batch: batches of a topic
/// are alike, and growing from empty cost reallocation copies and page faults (~5 % of ingest).
pub(super) fn take_reserving<T>(v: &mut Vec<T>) -> Vec<T> {
    let room = v.len();
    std::mem::replace(v, Vec::with_capacity(room))
}

/// As `take_reserving`, for offsets, which start again at 0.
fn take_offsets(offsets: &mut Vec<i32>) -> Vec<i32> {
    let mut next = Vec::with_capacity(offsets.len());
    next.push(0);
    std::mem::replace(offsets, next)
}

fn take_bytes(offsets: &mut Vec<i32>, data: &mut Vec<u8>) -> (OffsetBuffer<i32>, Buffer) {
    let o = OffsetBuffer::new(ScalarBuffer::from(take_offsets(offsets)));
    (o, Buffer::from_vec(take_reserving(data)))
}

/// The element field of an array: not nullable, but for field-less messages, whose column is
/// Arrow's Null type (Parquet has no struct without fields) and so all nulls.
fn item(child: &Col) -> Arc<Field> {
    Arc::new(Field::new(
        "item",
        child.data_type(),
        matches!(child, Col::Empty { .. }),
    ))
}

fn struct_fields(names: &[String], children: &[Col]) -> Fields {
    Fields::from(
        names
            .iter()
            .zip(children)
            .map(|(n, c)| Field::new(n, c.data_type(), matches!(c, Col::Empty { .. })))
            .collect::<Vec<_>>(),
    )
}
