//! Decoding messages straight into Arrow: a compiled plan per channel appends each message's
//! fields to column builders, and batches of rows are taken out as they fill.

pub mod columns;
mod json;
pub mod plan;
mod protobuf;

use arrow::array::{ArrayRef, RecordBatch, TimestampNanosecondArray};
use arrow::buffer::ScalarBuffer;
use arrow::datatypes::{DataType, Field, Schema, SchemaRef, TimeUnit};
use columns::Col;
use lfdpipe_formats::WireCursor as Cursor;
use lfdpipe_formats::{parse_bundle, standard_definition, Dialect, Registry};
use lfdpipe_formats::{Channel, Encoding};
use std::sync::Arc;

/// Where a channel's definition came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DefinitionSource {
    Recording,
    /// lfdpipe's bundled standard definitions (the recording carried none).
    Bundled,
}

/// A decoder for any channel lfdpipe reads: ROS 1 and CDR through compiled plans, JSON through
/// its schema.
pub enum ChannelDecoder {
    Ros(Decoder),
    Json(json::JsonDecoder),
    Protobuf(Box<protobuf::ProtobufDecoder>),
}

impl ChannelDecoder {
    pub fn for_channel(ch: &Channel) -> Result<Self, String> {
        match ch.encoding {
            Encoding::Json => Ok(ChannelDecoder::Json(json::JsonDecoder::new(
                &ch.schema_encoding,
                &ch.schema,
            )?)),
            Encoding::Protobuf => {
                let d = protobuf::ProtobufDecoder::new(&ch.type_name, &ch.schema_encoding, &ch.schema)?;
                Ok(ChannelDecoder::Protobuf(Box::new(d)))
            }
            _ => Ok(ChannelDecoder::Ros(Decoder::for_channel(ch)?)),
        }
    }

    pub fn decode(&mut self, log_time: i64, publish_time: i64, data: &[u8]) -> Result<(), String> {
        match self {
            ChannelDecoder::Ros(d) => d.decode(log_time, publish_time, data),
            ChannelDecoder::Json(d) => d.decode(log_time, publish_time, data),
            ChannelDecoder::Protobuf(d) => d.decode(log_time, publish_time, data),
        }
    }

    pub fn rows(&self) -> usize {
        match self {
            ChannelDecoder::Ros(d) => d.rows(),
            ChannelDecoder::Json(d) => d.rows(),
            ChannelDecoder::Protobuf(d) => d.rows(),
        }
    }

    pub fn take_batch(&mut self) -> Result<RecordBatch, String> {
        match self {
            ChannelDecoder::Ros(d) => d.take_batch(),
            ChannelDecoder::Json(d) => d.take_batch(),
            ChannelDecoder::Protobuf(d) => d.take_batch(),
        }
    }

    pub fn definition(&self) -> DefinitionSource {
        match self {
            ChannelDecoder::Ros(d) => d.definition,
            ChannelDecoder::Json(_) | ChannelDecoder::Protobuf(_) => DefinitionSource::Recording,
        }
    }
}

/// Decodes one ROS channel's messages into rows.
pub struct Decoder {
    cdr: bool,
    /// The message's fields, as top-level columns.
    names: Vec<String>,
    cols: Vec<Col>,
    log_time: Vec<i64>,
    publish_time: Vec<i64>,
    schema: SchemaRef,
    pub definition: DefinitionSource,
}

/// Column names the table itself uses; a message field of the same name gets a `msg_` prefix.
const RESERVED: [&str; 2] = ["log_time", "publish_time"];

fn registry_for(ch: &Channel) -> Result<(Registry, Dialect, bool, DefinitionSource), String> {
    let (dialect, cdr) = match ch.encoding {
        Encoding::Ros1 => (Dialect::Ros1, false),
        Encoding::Cdr => (Dialect::Ros2, true),
        ref e => return Err(format!("encoding {e:?} is not a ROS encoding")),
    };
    let text = std::str::from_utf8(&ch.schema).map_err(|_| "the definition is not UTF-8 text".to_string())?;
    let usable = !text.trim().is_empty() && matches!(ch.schema_encoding.as_str(), "ros1msg" | "ros2msg" | "");
    if usable {
        return Ok((
            parse_bundle(dialect, &ch.type_name, text)?,
            dialect,
            cdr,
            DefinitionSource::Recording,
        ));
    }
    if cdr {
        if let Some(bundled) = standard_definition(&ch.type_name) {
            return Ok((
                parse_bundle(dialect, &ch.type_name, &bundled)?,
                dialect,
                cdr,
                DefinitionSource::Bundled,
            ));
        }
    }
    if text.trim().is_empty() && matches!(ch.schema_encoding.as_str(), "ros1msg" | "ros2msg") {
        // A definition that is there and empty: a message type without fields (`std_msgs/Empty`,
        // `test_msgs/Empty`), whose messages are rows with no columns of their own.
        return Ok((
            parse_bundle(dialect, &ch.type_name, "")?,
            dialect,
            cdr,
            DefinitionSource::Recording,
        ));
    }
    if text.trim().is_empty() {
        Err(format!(
            "the recording carries no definition of `{}` (ROS 2 bags store them from Iron on) and it is not one of \
             the bundled standard types",
            ch.type_name
        ))
    } else {
        Err(format!(
            "definitions in `{}` are not supported (ros1msg and ros2msg are), and `{}` is not a bundled standard type",
            ch.schema_encoding, ch.type_name
        ))
    }
}

/// The zstd frame magic, as a compressed payload begins.
const ZSTD_MAGIC: [u8; 4] = [0x28, 0xb5, 0x2f, 0xfd];

/// `e`, saying so when the payload is a zstd frame (a bag compressed per message whose
/// metadata.yaml was lost, or a storage file read without it).
fn compressed_hint(e: String, data: &[u8]) -> String {
    if data.starts_with(&ZSTD_MAGIC) {
        format!(
            "{e}; the payload is zstd-compressed (rosbag2's compression_mode MESSAGE): read the bag folder \
             whose metadata.yaml says so, not its storage file alone"
        )
    } else {
        e
    }
}

impl Decoder {
    pub fn for_channel(ch: &Channel) -> Result<Decoder, String> {
        let (reg, _, cdr, definition) = registry_for(ch)?;
        let root = plan::message(&ch.type_name, &reg, 0)?;
        let (names, cols) = match root {
            Col::Struct { names, children, .. } => (names, children),
            _ => (vec![], vec![]),
        };
        let names: Vec<String> = names
            .into_iter()
            .map(|n| {
                if RESERVED.contains(&n.as_str()) {
                    format!("msg_{n}")
                } else {
                    n
                }
            })
            .collect();
        let ts = DataType::Timestamp(TimeUnit::Nanosecond, None);
        let mut fields = vec![
            Field::new("log_time", ts.clone(), false),
            Field::new("publish_time", ts, false),
        ];
        for (n, c) in names.iter().zip(&cols) {
            fields.push(Field::new(n, c.data_type(), matches!(c, Col::Empty { .. })));
        }
        Ok(Decoder {
            cdr,
            names,
            cols,
            log_time: vec![],
            publish_time: vec![],
            schema: Arc::new(Schema::new(fields)),
            definition,
        })
    }

    pub fn schema(&self) -> SchemaRef {
        self.schema.clone()
    }

    pub fn rows(&self) -> usize {
        self.log_time.len()
    }

    /// Decode one message. On error nothing of it is kept.
    pub fn decode(&mut self, log_time: i64, publish_time: i64, data: &[u8]) -> Result<(), String> {
        let n = self.rows();
        let result = (|| {
            let mut c = Cursor::new(data, self.cdr).map_err(|e| compressed_hint(e, data))?;
            for (name, col) in self.names.iter().zip(self.cols.iter_mut()) {
                col.decode(&mut c).map_err(|e| format!("field `{name}`: {e}"))?;
            }
            match c.trailing_garbage() {
                0 => Ok(()),
                k => Err(format!("{k} byte(s) left over after the last field")),
            }
        })();
        match result {
            Ok(()) => {
                self.log_time.push(log_time);
                self.publish_time.push(publish_time);
                Ok(())
            }
            Err(e) => {
                for col in &mut self.cols {
                    col.truncate(n);
                }
                Err(e)
            }
        }
    }

    /// Take the rows decoded so far as a batch.
    pub fn take_batch(&mut self) -> Result<RecordBatch, String> {
        let ts = |v: &mut Vec<i64>| -> ArrayRef {
            Arc::new(TimestampNanosecondArray::new(
                ScalarBuffer::from(columns::take_reserving(v)),
                None,
            ))
        };
        let mut arrays = vec![ts(&mut self.log_time), ts(&mut self.publish_time)];
        arrays.extend(self.cols.iter_mut().map(|c| c.finish()));
        RecordBatch::try_new(self.schema.clone(), arrays).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::{Array, AsArray};
    use arrow::datatypes::{Float64Type, UInt32Type};

    fn channel(encoding: Encoding, type_name: &str, def: &str) -> Channel {
        Channel {
            id: 1,
            topic: "/t".into(),
            type_name: type_name.into(),
            encoding: encoding.clone(),
            schema_encoding: if encoding == Encoding::Ros1 {
                "ros1msg"
            } else {
                "ros2msg"
            }
            .into(),
            schema: def.as_bytes().to_vec(),
            md5sum: None,
        }
    }

    #[test]
    fn ros1_nested_arrays_strings_and_time() {
        let def = "Header header\nfloat64[2] xy\nstring[] names\nuint8[] data\n===\nMSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id";
        let mut d = Decoder::for_channel(&channel(Encoding::Ros1, "p/M", def)).unwrap();
        let mut m = Vec::new();
        m.extend(7u32.to_le_bytes());
        m.extend(2u32.to_le_bytes());
        m.extend(5u32.to_le_bytes()); // stamp = 2 s + 5 ns
        m.extend(3u32.to_le_bytes());
        m.extend(b"map");
        m.extend(1.5f64.to_le_bytes());
        m.extend((-2.0f64).to_le_bytes());
        m.extend(2u32.to_le_bytes());
        m.extend(0u32.to_le_bytes()); // ""
        m.extend(2u32.to_le_bytes());
        m.extend("é".as_bytes());
        m.extend(3u32.to_le_bytes());
        m.extend([1, 2, 3]);
        d.decode(10, 10, &m).unwrap();
        // A truncated message is rejected and leaves nothing behind.
        assert!(d.decode(11, 11, &m[..m.len() - 1]).is_err());
        let b = d.take_batch().unwrap();
        assert_eq!(b.num_rows(), 1);
        let header = b.column_by_name("header").unwrap().as_struct();
        assert_eq!(header.column(0).as_primitive::<UInt32Type>().value(0), 7);
        let stamp = header
            .column(1)
            .as_primitive::<arrow::datatypes::TimestampNanosecondType>();
        assert_eq!(stamp.value(0), 2_000_000_005);
        let xy = b.column_by_name("xy").unwrap().as_fixed_size_list();
        assert_eq!(xy.values().as_primitive::<Float64Type>().values(), &[1.5, -2.0]);
        let names = b.column_by_name("names").unwrap().as_list::<i32>();
        let v = names.value(0);
        let s = v.as_string::<i32>();
        assert_eq!((s.value(0), s.value(1)), ("", "é"));
        assert_eq!(
            b.column_by_name("data").unwrap().as_binary::<i32>().value(0),
            &[1, 2, 3]
        );
    }

    #[test]
    fn cdr_alignment_and_nul_terminated_strings() {
        let def = "uint8 a\nfloat64 b\nstring s\nint16[] v\nbuiltin_interfaces/Time t";
        let mut d = Decoder::for_channel(&channel(Encoding::Cdr, "p/msg/M", def)).unwrap();
        let mut m = vec![0, 1, 0, 0];
        m.push(9); // a at rel 0
        m.extend([0; 7]); // pad to rel 8
        m.extend(0.25f64.to_le_bytes()); // rel 8..16
        m.extend(3u32.to_le_bytes()); // rel 16
        m.extend(b"hi\0"); // rel 20..23
        m.push(0); // pad to rel 24
        m.extend(2u32.to_le_bytes());
        m.extend(5i16.to_le_bytes());
        m.extend((-6i16).to_le_bytes()); // rel 28..32
        m.extend(1i32.to_le_bytes());
        m.extend(2u32.to_le_bytes());
        d.decode(0, 0, &m).unwrap();
        let b = d.take_batch().unwrap();
        assert_eq!(
            b.column_by_name("b").unwrap().as_primitive::<Float64Type>().value(0),
            0.25
        );
        assert_eq!(b.column_by_name("s").unwrap().as_string::<i32>().value(0), "hi");
        let v = b.column_by_name("v").unwrap().as_list::<i32>().value(0);
        assert_eq!(v.as_primitive::<arrow::datatypes::Int16Type>().values(), &[5, -6]);
        assert_eq!(
            b.column_by_name("t")
                .unwrap()
                .as_primitive::<arrow::datatypes::TimestampNanosecondType>()
                .value(0),
            1_000_000_002
        );
        assert_eq!(b.column_by_name("t").unwrap().len(), 1);
    }

    #[test]
    fn definitions_found_by_fuzzing_are_refused_cleanly() {
        // Sizes past Arrow's i32.
        for (def, why) in [
            ("uint8[3000000000] big", "larger than"),
            ("int32[2147483648] big", "larger than"),
        ] {
            for enc in [Encoding::Ros1, Encoding::Cdr] {
                let e = Decoder::for_channel(&channel(enc, "p/M", def))
                    .err()
                    .unwrap_or_default();
                assert!(e.contains(why), "{def}: {e}");
            }
        }
    }

    /// Rows, and the lengths of the first field's values, of one decoded batch.
    fn lengths(b: &RecordBatch) -> (usize, Vec<usize>) {
        let col = b.column(2);
        let per_row = match col.data_type() {
            DataType::List(_) => {
                let l = col.as_list::<i32>();
                (0..l.len()).map(|i| l.value_length(i) as usize).collect()
            }
            DataType::FixedSizeList(_, n) => vec![*n as usize; col.len()],
            _ => vec![1; col.len()],
        };
        (b.num_rows(), per_row)
    }

    #[test]
    fn field_less_messages_and_arrays_of_them_decode_to_rows() {
        let defs = "E[] e\nE[3] f\nuint8 tail\n===\nMSG: p/E\n";
        // CDR: one placeholder byte per empty message.
        let mut d = Decoder::for_channel(&channel(Encoding::Cdr, "p/M", defs)).unwrap();
        let mut m = vec![0, 1, 0, 0];
        m.extend(2u32.to_le_bytes());
        m.extend([0, 0, 0, 0, 0, 7]);
        d.decode(0, 0, &m).unwrap();
        // ROS 1: none.
        let mut r = Decoder::for_channel(&channel(Encoding::Ros1, "p/M", defs)).unwrap();
        let mut m1 = Vec::new();
        m1.extend(2u32.to_le_bytes());
        m1.push(7);
        r.decode(0, 0, &m1).unwrap();
        for b in [d.take_batch().unwrap(), r.take_batch().unwrap()] {
            assert_eq!(lengths(&b), (1, vec![2]));
            assert_eq!(b.column_by_name("f").unwrap().as_fixed_size_list().values().len(), 3);
            assert_eq!(
                b.column_by_name("tail")
                    .unwrap()
                    .as_primitive::<arrow::datatypes::UInt8Type>()
                    .value(0),
                7
            );
        }
        // A root type without fields: rows of log and publish times alone.
        for enc in [Encoding::Ros1, Encoding::Cdr] {
            let mut e = Decoder::for_channel(&channel(enc.clone(), "p/Empty", "")).unwrap();
            let msg: &[u8] = if enc == Encoding::Cdr {
                &[0, 1, 0, 0, 0, 0, 0, 0]
            } else {
                &[]
            };
            e.decode(1, 2, msg).unwrap();
            e.decode(3, 4, msg).unwrap();
            let b = e.take_batch().unwrap();
            assert_eq!((b.num_rows(), b.num_columns()), (2, 2), "{enc:?}");
        }
    }

    #[test]
    fn values_that_take_no_bytes_cannot_hang_the_decoder() {
        // In ROS 1 a field-less message takes no bytes, so neither a length field nor fixed
        // arrays of fixed arrays are bounded by the message's size (fuzzing's DEC-5).
        let hostile = [
            ("E[] e\n===\nMSG: p/E\n", u32::MAX.to_le_bytes().to_vec()),
            (
                "O[16777216] o\n===\nMSG: p/O\nW[16777216] w\n===\nMSG: p/W\nint32[0] z\n",
                vec![],
            ),
            ("W[16777216] w\n===\nMSG: p/W\nE e\n===\nMSG: p/E\n", vec![]),
        ];
        // A regression would hang here (no timing is asserted: the test would not finish).
        for (def, msg) in hostile {
            let mut d = Decoder::for_channel(&channel(Encoding::Ros1, "p/M", def)).unwrap();
            // The first message may fit the per-batch cap; at most a few more do.
            let ok = (0..4).filter(|_| d.decode(0, 0, &msg).is_ok()).count();
            assert!(ok <= 1, "{def}: {ok}");
            let e = d.decode(0, 0, &msg).unwrap_err();
            assert!(e.contains("field-less") || e.contains("too large"), "{def}: {e}");
            assert_eq!(d.take_batch().unwrap().num_rows(), ok);
        }
    }

    #[test]
    fn zero_length_fixed_arrays_keep_their_rows() {
        let mut d = Decoder::for_channel(&channel(Encoding::Ros1, "p/M", "uint8[0] z\nint32[0] w\nint32 a")).unwrap();
        d.decode(0, 0, &5i32.to_le_bytes()).unwrap();
        d.decode(1, 1, &6i32.to_le_bytes()).unwrap();
        let b = d.take_batch().unwrap();
        assert_eq!(b.num_rows(), 2);
        assert_eq!(b.column_by_name("z").unwrap().len(), 2);
        assert_eq!(b.column_by_name("w").unwrap().len(), 2);
    }

    #[test]
    fn empty_sequences_of_8_byte_types_take_no_alignment() {
        // Found against mcap-ros2-support and rosbags: an empty float64[] after a u32 is the
        // length alone; the next field follows at once.
        let def = "uint32 a\nfloat64[] v\nuint32 b";
        let mut d = Decoder::for_channel(&channel(Encoding::Cdr, "p/M", def)).unwrap();
        let mut m = vec![0, 1, 0, 0];
        m.extend(1u32.to_le_bytes());
        m.extend(0u32.to_le_bytes());
        m.extend(2u32.to_le_bytes());
        d.decode(0, 0, &m).unwrap();
        let b = d.take_batch().unwrap();
        assert_eq!(b.column_by_name("b").unwrap().as_primitive::<UInt32Type>().value(0), 2);
    }

    #[test]
    fn every_prefix_and_every_corruption_is_an_error_or_a_row_never_a_panic() {
        let def = "string s\nfloat32[] f\nuint8[] data\nint64 x";
        let mut d = Decoder::for_channel(&channel(Encoding::Cdr, "p/M", def)).unwrap();
        let mut m = vec![0, 1, 0, 0];
        m.extend(4u32.to_le_bytes());
        m.extend(b"abc\0");
        m.extend(2u32.to_le_bytes());
        m.extend(1f32.to_le_bytes());
        m.extend(2f32.to_le_bytes());
        m.extend(1u32.to_le_bytes());
        m.push(7); // rel 24
        m.extend([0; 7]); // pad to rel 32 for the 8-byte int
        m.extend(9i64.to_le_bytes());
        d.decode(0, 0, &m).unwrap();
        for k in 0..m.len() {
            assert!(d.decode(0, 0, &m[..k]).is_err(), "prefix {k}");
        }
        for i in 0..m.len() {
            for x in [0x00, 0xff, 0x80] {
                let mut c = m.clone();
                c[i] = x;
                let _ = d.decode(0, 0, &c);
            }
        }
        let rows = d.rows();
        let b = d.take_batch().unwrap();
        assert_eq!(b.num_rows(), rows);
    }
}
