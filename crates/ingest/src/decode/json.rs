//! JSON channels (MCAP `json` encoding): the message fields become columns, typed from the
//! channel's JSON Schema (`jsonschema`), or inferred from the first message when the channel has
//! none. Each message is decoded on its own, so one malformed message is skipped alone.

use arrow::array::{ArrayRef, RecordBatch, TimestampNanosecondArray};
use arrow::buffer::ScalarBuffer;
use arrow::datatypes::{DataType, Field, Fields, Schema, SchemaRef, TimeUnit};
use serde_json::Value;
use std::sync::Arc;

/// Arrow type of a JSON Schema node (objects → structs in property order, arrays → lists).
fn arrow_type(node: &Value) -> Result<DataType, String> {
    let ty = match node.get("type") {
        Some(Value::String(t)) => t.as_str(),
        // `["number", "null"]`: the first non-null type.
        Some(Value::Array(ts)) => ts
            .iter()
            .filter_map(|t| t.as_str())
            .find(|t| *t != "null")
            .unwrap_or("string"),
        _ if node.get("properties").is_some() => "object",
        _ => return Err(format!("a schema node without a `type`: {node}")),
    };
    Ok(match ty {
        "boolean" => DataType::Boolean,
        "integer" => DataType::Int64,
        "number" => DataType::Float64,
        "string" => DataType::Utf8,
        "array" => {
            let items = node.get("items").ok_or("an array without `items`")?;
            DataType::List(Arc::new(Field::new("item", arrow_type(items)?, true)))
        }
        "object" => DataType::Struct(object_fields(node)?),
        other => return Err(format!("JSON Schema type `{other}` is not supported")),
    })
}

fn object_fields(node: &Value) -> Result<Fields, String> {
    let props = node
        .get("properties")
        .and_then(|p| p.as_object())
        .ok_or("an object without `properties`")?;
    let fields: Result<Vec<Field>, String> = props
        .iter()
        .map(|(name, sub)| {
            Ok(Field::new(
                name,
                arrow_type(sub).map_err(|e| format!("{name}: {e}"))?,
                true,
            ))
        })
        .collect();
    Ok(Fields::from(fields?))
}

/// Decodes one JSON channel.
pub struct JsonDecoder {
    schema: Option<SchemaRef>,
    message_fields: Option<Fields>,
    batches: Vec<RecordBatch>,
    log_time: Vec<i64>,
    publish_time: Vec<i64>,
}

fn full_schema(fields: &Fields) -> SchemaRef {
    let ts = DataType::Timestamp(TimeUnit::Nanosecond, None);
    let mut all = vec![
        Field::new("log_time", ts.clone(), false),
        Field::new("publish_time", ts, false),
    ];
    for f in fields.iter() {
        let name = if f.name() == "log_time" || f.name() == "publish_time" {
            format!("msg_{}", f.name())
        } else {
            f.name().clone()
        };
        all.push(f.as_ref().clone().with_name(name));
    }
    Arc::new(Schema::new(all))
}

impl JsonDecoder {
    /// From the channel's schema (JSON Schema text, or empty to infer from the first message).
    pub fn new(schema_encoding: &str, schema: &[u8]) -> Result<Self, String> {
        let mut d = JsonDecoder {
            schema: None,
            message_fields: None,
            batches: vec![],
            log_time: vec![],
            publish_time: vec![],
        };
        if !schema.is_empty() {
            if schema_encoding != "jsonschema" {
                return Err(format!(
                    "a json channel with a `{schema_encoding}` schema (jsonschema expected)"
                ));
            }
            let node: Value =
                serde_json::from_slice(schema).map_err(|e| format!("the JSON Schema does not parse: {e}"))?;
            let fields = object_fields(&node)?;
            d.schema = Some(full_schema(&fields));
            d.message_fields = Some(fields);
        }
        Ok(d)
    }

    /// With the message's Arrow fields given (protobuf channels derive them from the descriptor).
    pub fn with_fields(fields: Fields) -> Self {
        JsonDecoder {
            schema: Some(full_schema(&fields)),
            message_fields: Some(fields),
            batches: vec![],
            log_time: vec![],
            publish_time: vec![],
        }
    }

    /// The table schema, once known (after the first message when inferred).
    pub fn schema(&self) -> Option<SchemaRef> {
        self.schema.clone()
    }

    pub fn rows(&self) -> usize {
        self.log_time.len()
    }

    pub fn decode(&mut self, log_time: i64, publish_time: i64, data: &[u8]) -> Result<(), String> {
        let value: Value = serde_json::from_slice(data).map_err(|e| format!("not valid JSON: {e}"))?;
        if !value.is_object() {
            return Err("a JSON message must be an object".into());
        }
        if self.message_fields.is_none() {
            let inferred = arrow::json::reader::infer_json_schema_from_iterator(std::iter::once(Ok(value.clone())))
                .map_err(|e| format!("cannot infer a schema from the first message: {e}"))?;
            let fields = inferred.fields().clone();
            self.schema = Some(full_schema(&fields));
            self.message_fields = Some(fields);
        }
        let fields = self.message_fields.clone().expect("set above");
        let msg_schema = Arc::new(Schema::new(fields));
        let mut decoder = arrow::json::ReaderBuilder::new(msg_schema)
            .build_decoder()
            .map_err(|e| e.to_string())?;
        decoder.decode(data).map_err(|e| e.to_string())?;
        let batch = decoder
            .flush()
            .map_err(|e| e.to_string())?
            .ok_or("the message decoded to nothing")?;
        if batch.num_rows() != 1 {
            return Err(format!("one message decoded to {} rows", batch.num_rows()));
        }
        self.batches.push(batch);
        self.log_time.push(log_time);
        self.publish_time.push(publish_time);
        Ok(())
    }

    pub fn take_batch(&mut self) -> Result<RecordBatch, String> {
        let schema = self.schema.clone().unwrap_or_else(|| full_schema(&Fields::empty()));
        let fields = self.message_fields.clone().unwrap_or_else(Fields::empty);
        let msg = arrow::compute::concat_batches(&Arc::new(Schema::new(fields)), &std::mem::take(&mut self.batches))
            .map_err(|e| e.to_string())?;
        let ts = |v: &mut Vec<i64>| -> ArrayRef {
            Arc::new(TimestampNanosecondArray::new(
                ScalarBuffer::from(std::mem::take(v)),
                None,
            ))
        };
        let mut columns = vec![ts(&mut self.log_time), ts(&mut self.publish_time)];
        columns.extend(msg.columns().iter().cloned());
        RecordBatch::try_new(schema, columns).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::{Array, AsArray};
    use arrow::datatypes::{Float64Type, Int64Type};

    #[test]
    fn typed_from_json_schema_in_property_order() {
        let schema = br#"{"type":"object","properties":{"z":{"type":"number"},"a":{"type":"array","items":{"type":"integer"}},"p":{"type":"object","properties":{"name":{"type":"string"}}}}}"#;
        let mut d = JsonDecoder::new("jsonschema", schema).unwrap();
        d.decode(1, 2, br#"{"z": 1.5, "a": [1, 2], "p": {"name": "x"}}"#)
            .unwrap();
        assert!(d.decode(3, 3, b"{not json").is_err());
        d.decode(4, 4, br#"{"z": 2}"#).unwrap();
        let b = d.take_batch().unwrap();
        let schema = b.schema();
        let names: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
        assert_eq!(names, ["log_time", "publish_time", "z", "a", "p"]);
        assert_eq!(b.num_rows(), 2);
        assert_eq!(b.column(2).as_primitive::<Float64Type>().values(), &[1.5, 2.0]);
        let a = b.column(3).as_list::<i32>();
        assert_eq!(a.value(0).as_primitive::<Int64Type>().values(), &[1, 2]);
        assert!(a.is_null(1), "a missing field is null");
    }

    #[test]
    fn inferred_from_the_first_message_without_a_schema() {
        let mut d = JsonDecoder::new("", b"").unwrap();
        d.decode(0, 0, br#"{"x": 1, "label": "go"}"#).unwrap();
        d.decode(1, 1, br#"{"x": 2, "label": "stop"}"#).unwrap();
        let b = d.take_batch().unwrap();
        assert_eq!(b.num_rows(), 2);
        assert_eq!(b.column_by_name("label").unwrap().as_string::<i32>().value(1), "stop");
    }
}
