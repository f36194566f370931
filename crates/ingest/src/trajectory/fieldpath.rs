//! Field paths into decoded messages: `pose.pose.position.x`, `pose.covariance[0]`,
//! `poses[2].position.y`. A path picks one value per message out of the topic's Arrow columns.

use arrow::array::{Array, ArrayRef, AsArray, RecordBatch, UInt64Array};
use arrow::buffer::NullBuffer;
use arrow::datatypes::DataType;
use std::fmt;

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Step {
    Field(String),
    Index(usize),
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct FieldPath {
    pub steps: Vec<Step>,
}

impl fmt::Display for FieldPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, s) in self.steps.iter().enumerate() {
            match s {
                Step::Field(n) if i == 0 => write!(f, "{n}")?,
                Step::Field(n) => write!(f, ".{n}")?,
                Step::Index(k) => write!(f, "[{k}]")?,
            }
        }
        Ok(())
    }
}

impl FieldPath {
    pub fn parse(text: &str) -> Result<FieldPath, String> {
        let mut steps = Vec::new();
        for part in text.split('.') {
            let (name, mut rest) = match part.find('[') {
                Some(i) => (&part[..i], &part[i..]),
                None => (part, ""),
            };
            if name.is_empty() || !name.chars().all(|c| c.is_alphanumeric() || c == '_') {
                return Err("expected names separated by dots, with optional [index], e.g. pose.covariance[0]".into());
            }
            steps.push(Step::Field(name.to_string()));
            while !rest.is_empty() {
                let close = rest.find(']').ok_or("an `[` without its `]`")?;
                let index: usize = rest[1..close]
                    .parse()
                    .map_err(|_| format!("`{}` is not an array index (0, 1, …)", &rest[1..close]))?;
                steps.push(Step::Index(index));
                rest = &rest[close + 1..];
                if !rest.is_empty() && !rest.starts_with('[') {
                    return Err(format!("unexpected `{rest}` after an index"));
                }
            }
        }
        Ok(FieldPath { steps })
    }

    /// The path's values, one per row of `batch` (null where a row has none: an index past
    /// the end of a variable array, or a null parent).
    pub fn extract(&self, batch: &RecordBatch) -> Result<ArrayRef, String> {
        let mut steps = self.steps.iter();
        let Some(Step::Field(first)) = steps.next() else {
            return Err("empty field path".into());
        };
        let mut current = batch
            .column_by_name(first)
            .cloned()
            .ok_or_else(|| format!("no field `{first}`; the message has {}", field_list(batch)))?;
        let mut walked = first.clone();
        for step in steps {
            current = match step {
                Step::Field(name) => child(&current, name, &walked)?,
                Step::Index(i) => element(&current, *i, &walked)?,
            };
            match step {
                Step::Field(n) => {
                    walked.push('.');
                    walked.push_str(n);
                }
                Step::Index(i) => walked.push_str(&format!("[{i}]")),
            }
        }
        Ok(current)
    }
}

fn field_list(batch: &RecordBatch) -> String {
    let names: Vec<&str> = batch
        .schema_ref()
        .fields()
        .iter()
        .map(|f| f.name().as_str())
        .filter(|n| *n != "log_time" && *n != "publish_time")
        .collect();
    if names.is_empty() {
        "no fields".into()
    } else {
        names.join(", ")
    }
}

/// `array` with the nulls of its parent added.
fn with_parent_nulls(array: ArrayRef, parent: Option<&NullBuffer>) -> ArrayRef {
    let Some(parent) = parent else { return array };
    let nulls = NullBuffer::union(Some(parent), array.logical_nulls().as_ref());
    let data = array.to_data().into_builder().nulls(nulls).build();
    match data {
        Ok(d) => arrow::array::make_array(d),
        Err(_) => array,
    }
}

fn child(array: &ArrayRef, name: &str, walked: &str) -> Result<ArrayRef, String> {
    match array.data_type() {
        DataType::Struct(fields) => {
            let s = array.as_struct();
            let col = s.column_by_name(name).cloned().ok_or_else(|| {
                let names: Vec<&str> = fields.iter().map(|f| f.name().as_str()).collect();
                format!("`{walked}` has no field `{name}`; it has {}", names.join(", "))
            })?;
            Ok(with_parent_nulls(col, s.nulls()))
        }
        t => Err(format!(
            "`{walked}` is {}, not a message: it has no field `{name}`",
            lfdpipe_table::type_name(t)
        )),
    }
}

fn element(array: &ArrayRef, i: usize, walked: &str) -> Result<ArrayRef, String> {
    let n = array.len();
    let (values, indices): (ArrayRef, UInt64Array) = match array.data_type() {
        DataType::FixedSizeList(_, w) => {
            let w = *w as usize;
            if i >= w {
                return Err(format!("index {i} is past the end of `{walked}`, a fixed array of {w}"));
            }
            let l = array.as_fixed_size_list();
            let start = l.offset() * w;
            let idx = (0..n).map(|r| Some((start + r * w + i) as u64)).collect();
            (l.values().clone(), idx)
        }
        DataType::List(_) => variable_element(array.as_list::<i32>(), i),
        DataType::LargeList(_) => variable_element(array.as_list::<i64>(), i),
        t => {
            return Err(format!(
                "`{walked}` is {}, not an array: it cannot be indexed with [{i}]",
                lfdpipe_table::type_name(t)
            ))
        }
    };
    let taken = arrow::compute::take(values.as_ref(), &indices, None).map_err(|e| e.to_string())?;
    Ok(with_parent_nulls(taken, array.logical_nulls().as_ref()))
}

/// Element `i` of each row of a variable array: (the values, their indices; null past a row's end).
fn variable_element<O: arrow::array::OffsetSizeTrait>(
    l: &arrow::array::GenericListArray<O>,
    i: usize,
) -> (ArrayRef, UInt64Array) {
    let off = l.value_offsets();
    let idx = (0..l.len())
        .map(|r| {
            let (a, b) = (off[r].as_usize(), off[r + 1].as_usize());
            (a + i < b).then_some((a + i) as u64)
        })
        .collect();
    (l.values().clone(), idx)
}

/// Whether values of this type can go into a state or action vector.
pub fn is_number(t: &DataType) -> bool {
    t.is_numeric() || matches!(t, DataType::Boolean)
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::{FixedSizeListArray, Float64Array, ListArray, StructArray};
    use arrow::datatypes::{Field, Float64Type, Schema};
    use std::sync::Arc;

    fn batch() -> RecordBatch {
        let cov = FixedSizeListArray::try_new(
            Arc::new(Field::new("item", DataType::Float64, false)),
            3,
            Arc::new(Float64Array::from(vec![1., 2., 3., 4., 5., 6.])),
            None,
        )
        .unwrap();
        let pos = StructArray::from(vec![(
            Arc::new(Field::new("x", DataType::Float64, false)),
            Arc::new(Float64Array::from(vec![10., 20.])) as ArrayRef,
        )]);
        let pose = StructArray::from(vec![
            (
                Arc::new(Field::new("position", pos.data_type().clone(), false)),
                Arc::new(pos) as ArrayRef,
            ),
            (
                Arc::new(Field::new("covariance", cov.data_type().clone(), false)),
                Arc::new(cov) as ArrayRef,
            ),
        ]);
        let ranges = ListArray::from_iter_primitive::<Float64Type, _, _>(vec![
            Some(vec![Some(7.0)]),
            Some(vec![Some(8.0), Some(9.0)]),
        ]);
        let schema = Schema::new(vec![
            Field::new("pose", pose.data_type().clone(), false),
            Field::new("ranges", ranges.data_type().clone(), false),
        ]);
        RecordBatch::try_new(Arc::new(schema), vec![Arc::new(pose), Arc::new(ranges)]).unwrap()
    }

    fn values(path: &str) -> Vec<Option<f64>> {
        let a = FieldPath::parse(path).unwrap().extract(&batch()).unwrap();
        a.as_primitive::<Float64Type>().iter().collect()
    }

    #[test]
    fn parses_and_prints() {
        for p in [
            "x",
            "pose.pose.position.x",
            "pose.covariance[0]",
            "poses[2].position.y",
            "m[1][2]",
        ] {
            assert_eq!(FieldPath::parse(p).unwrap().to_string(), p);
        }
        for bad in ["", "a..b", "a[", "a[x]", "a[1]b", ".a", "a b"] {
            assert!(FieldPath::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn reaches_into_structs_fixed_and_variable_arrays() {
        assert_eq!(values("pose.position.x"), vec![Some(10.), Some(20.)]);
        assert_eq!(values("pose.covariance[0]"), vec![Some(1.), Some(4.)]);
        assert_eq!(values("pose.covariance[2]"), vec![Some(3.), Some(6.)]);
        assert_eq!(values("ranges[1]"), vec![None, Some(9.)]);
    }

    #[test]
    fn errors_say_what_is_there() {
        let e = |p: &str| FieldPath::parse(p).unwrap().extract(&batch()).unwrap_err();
        assert!(e("twist").contains("has pose, ranges"), "{}", e("twist"));
        assert!(e("pose.orientation").contains("has position, covariance"));
        assert!(e("pose.covariance[3]").contains("fixed array of 3"));
        assert!(e("pose.position.x.y").contains("not a message"));
        assert!(e("pose.position[0]").contains("not an array"));
    }
}
