//! Topics kept undecoded (`--undecodable raw`): each message's times, MCAP sequence and payload
//! bytes, so that a topic lfdpipe cannot decode (an unknown encoding, a missing definition) is
//! still in the tables, for a user's own decoder.

use arrow::array::{ArrayBuilder, ArrayRef, BinaryBuilder, RecordBatch, TimestampNanosecondBuilder, UInt32Builder};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef, TimeUnit};
use std::sync::Arc;

/// The payload column's name.
pub const DATA_COLUMN: &str = "data";

/// Builds a table of `log_time`, `publish_time`, `sequence` (null where the format keeps none)
/// and `data` (the message bytes as recorded).
pub struct RawDecoder {
    schema: SchemaRef,
    log_time: TimestampNanosecondBuilder,
    publish_time: TimestampNanosecondBuilder,
    sequence: UInt32Builder,
    data: BinaryBuilder,
}

impl Default for RawDecoder {
    fn default() -> Self {
        let ts = DataType::Timestamp(TimeUnit::Nanosecond, None);
        let schema = Arc::new(Schema::new(vec![
            Field::new("log_time", ts.clone(), false),
            Field::new("publish_time", ts, false),
            Field::new("sequence", DataType::UInt32, true),
            Field::new(DATA_COLUMN, DataType::Binary, false),
        ]));
        RawDecoder {
            schema,
            log_time: TimestampNanosecondBuilder::new(),
            publish_time: TimestampNanosecondBuilder::new(),
            sequence: UInt32Builder::new(),
            data: BinaryBuilder::new(),
        }
    }
}

impl RawDecoder {
    pub fn push(&mut self, log_time: i64, publish_time: i64, sequence: Option<u32>, data: &[u8]) {
        self.log_time.append_value(log_time);
        self.publish_time.append_value(publish_time);
        self.sequence.append_option(sequence);
        self.data.append_value(data);
    }

    pub fn rows(&self) -> usize {
        self.log_time.len()
    }

    /// The rows so far as a batch; the builders start empty again.
    pub fn take_batch(&mut self) -> Result<RecordBatch, String> {
        let columns: Vec<ArrayRef> = vec![
            Arc::new(self.log_time.finish()),
            Arc::new(self.publish_time.finish()),
            Arc::new(self.sequence.finish()),
            Arc::new(self.data.finish()),
        ];
        RecordBatch::try_new(self.schema.clone(), columns).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::{Array, BinaryArray, UInt32Array};

    #[test]
    fn keeps_times_sequence_and_bytes_in_order() {
        let mut d = RawDecoder::default();
        d.push(10, 9, Some(7), b"\x01\x02");
        d.push(20, 19, None, b"");
        assert_eq!(d.rows(), 2);
        let b = d.take_batch().unwrap();
        assert_eq!(b.num_rows(), 2);
        let seq = b.column(2).as_any().downcast_ref::<UInt32Array>().unwrap();
        assert_eq!(seq.value(0), 7);
        assert!(seq.is_null(1));
        let data = b.column(3).as_any().downcast_ref::<BinaryArray>().unwrap();
        assert_eq!(data.value(0), b"\x01\x02");
        assert_eq!(data.value(1), b"");
        assert_eq!(d.rows(), 0, "a batch taken empties the builders");
    }
}
