//! Protobuf channels (MCAP `protobuf` encoding, schema = a FileDescriptorSet): each message is
//! decoded with prost-reflect from the descriptor the recording carries and laid out as columns
//! typed from that descriptor: messages → structs, `repeated` → lists, maps → maps, enums → their
//! names, `bytes` → base64 text (as in protobuf's JSON mapping), google.protobuf.Timestamp →
//! `timestamp[ns]`, wrapper types → their value.

use super::json::JsonDecoder;
use arrow::array::RecordBatch;
use arrow::datatypes::{DataType, Field, Fields, TimeUnit};
use prost_reflect::{DescriptorPool, DynamicMessage, FieldDescriptor, Kind, MessageDescriptor, SerializeOptions};
use std::sync::Arc;

const MAX_DEPTH: usize = 32;

fn scalar_type(kind: &Kind, depth: usize) -> Result<DataType, String> {
    Ok(match kind {
        Kind::Double => DataType::Float64,
        Kind::Float => DataType::Float32,
        Kind::Int32 | Kind::Sint32 | Kind::Sfixed32 => DataType::Int32,
        Kind::Int64 | Kind::Sint64 | Kind::Sfixed64 => DataType::Int64,
        Kind::Uint32 | Kind::Fixed32 => DataType::UInt32,
        Kind::Uint64 | Kind::Fixed64 => DataType::UInt64,
        Kind::Bool => DataType::Boolean,
        Kind::String | Kind::Bytes | Kind::Enum(_) => DataType::Utf8,
        Kind::Message(m) => message_type(m, depth + 1)?,
    })
}

fn message_type(m: &MessageDescriptor, depth: usize) -> Result<DataType, String> {
    if depth > MAX_DEPTH {
        return Err(format!(
            "`{}` nests more than {MAX_DEPTH} levels (a recursive message?)",
            m.full_name()
        ));
    }
    Ok(match m.full_name() {
        "google.protobuf.Timestamp" => DataType::Timestamp(TimeUnit::Nanosecond, None),
        "google.protobuf.Duration" => DataType::Utf8,
        "google.protobuf.DoubleValue" => DataType::Float64,
        "google.protobuf.FloatValue" => DataType::Float32,
        "google.protobuf.Int64Value" => DataType::Int64,
        "google.protobuf.UInt64Value" => DataType::UInt64,
        "google.protobuf.Int32Value" => DataType::Int32,
        "google.protobuf.UInt32Value" => DataType::UInt32,
        "google.protobuf.BoolValue" => DataType::Boolean,
        "google.protobuf.StringValue" | "google.protobuf.BytesValue" => DataType::Utf8,
        name @ ("google.protobuf.Struct"
        | "google.protobuf.Value"
        | "google.protobuf.ListValue"
        | "google.protobuf.Any") => return Err(format!("the well-known type `{name}` is not supported")),
        _ => DataType::Struct(message_fields(m, depth)?),
    })
}

fn field_type(f: &FieldDescriptor, depth: usize) -> Result<DataType, String> {
    if f.is_map() {
        let Kind::Message(entry) = f.kind() else {
            return Err(format!("map field `{}` without an entry type", f.name()));
        };
        let key = Field::new("keys", scalar_type(&entry.map_entry_key_field().kind(), depth)?, false);
        let value = Field::new(
            "values",
            scalar_type(&entry.map_entry_value_field().kind(), depth)?,
            true,
        );
        let entries = Field::new("entries", DataType::Struct(Fields::from(vec![key, value])), false);
        return Ok(DataType::Map(Arc::new(entries), false));
    }
    let t = scalar_type(&f.kind(), depth)?;
    Ok(if f.is_list() {
        DataType::List(Arc::new(Field::new("item", t, true)))
    } else {
        t
    })
}

/// Arrow fields of a message, in field-number order of the descriptor.
pub fn message_fields(m: &MessageDescriptor, depth: usize) -> Result<Fields, String> {
    let fields: Result<Vec<Field>, String> = m
        .fields()
        .map(|f| {
            Ok(Field::new(
                f.name(),
                field_type(&f, depth).map_err(|e| format!("{}.{}: {e}", m.name(), f.name()))?,
                true,
            ))
        })
        .collect();
    Ok(Fields::from(fields?))
}

pub struct ProtobufDecoder {
    desc: MessageDescriptor,
    json: JsonDecoder,
    options: SerializeOptions,
    buf: Vec<u8>,
}

impl ProtobufDecoder {
    pub fn new(type_name: &str, schema_encoding: &str, schema: &[u8]) -> Result<Self, String> {
        if schema_encoding != "protobuf" {
            return Err(format!(
                "a protobuf channel needs a `protobuf` schema (a FileDescriptorSet), not `{schema_encoding}`"
            ));
        }
        let pool = DescriptorPool::decode(schema).map_err(|e| format!("the FileDescriptorSet does not parse: {e}"))?;
        let desc = pool
            .get_message_by_name(type_name)
            .ok_or_else(|| format!("the FileDescriptorSet does not define `{type_name}`"))?;
        let fields = message_fields(&desc, 0)?;
        let options = SerializeOptions::new()
            .stringify_64_bit_integers(false)
            .use_proto_field_name(true)
            .skip_default_fields(false);
        Ok(ProtobufDecoder {
            desc,
            json: JsonDecoder::with_fields(fields),
            options,
            buf: Vec::new(),
        })
    }

    pub fn rows(&self) -> usize {
        self.json.rows()
    }

    pub fn decode(&mut self, log_time: i64, publish_time: i64, data: &[u8]) -> Result<(), String> {
        let msg = DynamicMessage::decode(self.desc.clone(), data)
            .map_err(|e| format!("not a valid `{}`: {e}", self.desc.full_name()))?;
        self.buf.clear();
        let mut ser = serde_json::Serializer::new(&mut self.buf);
        msg.serialize_with_options(&mut ser, &self.options)
            .map_err(|e| e.to_string())?;
        self.json.decode(log_time, publish_time, &self.buf)
    }

    pub fn take_batch(&mut self) -> Result<RecordBatch, String> {
        self.json.take_batch()
    }
}
