//! Field paths into decoded messages: `pose.pose.position.x`, `pose.covariance[0]`,
//! `poses[2].position.y`, and selection by value: `transforms[child_frame_id="base_link"]`
//! (the element of an array of messages whose field has that value) and `position[name="elbow"]`
//! (the element at the index where the sibling array `name` holds that value, as in a
//! JointState). A path picks one value per message out of the topic's Arrow columns.

use arrow::array::{Array, ArrayRef, AsArray, RecordBatch, StructArray, UInt64Array};
use arrow::buffer::NullBuffer;
use arrow::datatypes::DataType;
use std::collections::BTreeSet;
use std::fmt;

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Step {
    Field(String),
    Index(usize),
    /// The first element whose `key` (a field of the element, or a sibling array) equals
    /// `value`; a leading `/` is ignored on both sides (ROS 1 frame ids).
    Select {
        key: Vec<String>,
        value: String,
    },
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
                Step::Select { key, value } if value.contains('"') => write!(f, "[{}='{value}']", key.join("."))?,
                Step::Select { key, value } => write!(f, "[{}=\"{value}\"]", key.join("."))?,
            }
        }
        Ok(())
    }
}

/// The names seen at each selection step of a path (for the error when one is never found).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Seen {
    /// One set per `Select` step, in path order; at most [`Seen::MAX`] names each.
    pub names: Vec<BTreeSet<String>>,
}

impl Seen {
    pub const MAX: usize = 200;

    fn add(&mut self, k: usize, name: &str) {
        if self.names.len() <= k {
            self.names.resize(k + 1, BTreeSet::new());
        }
        let set = &mut self.names[k];
        if set.len() < Self::MAX && !set.contains(name) {
            set.insert(name.to_string());
        }
    }

    pub fn merge(&mut self, other: Seen) {
        for (k, set) in other.names.into_iter().enumerate() {
            for n in set {
                self.add(k, &n);
            }
        }
    }
}

/// A frame id or name as compared: without a leading `/` (ROS 1 writes `/base_link`).
pub fn normalize_name(s: &str) -> &str {
    s.strip_prefix('/').unwrap_or(s)
}

fn is_name(s: &str) -> bool {
    !s.is_empty() && s.chars().all(|c| c.is_alphanumeric() || c == '_')
}

const SHAPE: &str = "expected names separated by dots, with optional [index] or [field=\"value\"], e.g. pose.covariance[0] or transforms[child_frame_id=\"base_link\"]";

impl FieldPath {
    pub fn parse(text: &str) -> Result<FieldPath, String> {
        let mut steps = Vec::new();
        let mut rest = text;
        loop {
            let end = rest.find(['.', '[']).unwrap_or(rest.len());
            let name = &rest[..end];
            if !is_name(name) {
                return Err(SHAPE.into());
            }
            steps.push(Step::Field(name.to_string()));
            rest = &rest[end..];
            while let Some(inner) = rest.strip_prefix('[') {
                let (step, after) = bracket(inner)?;
                steps.push(step);
                rest = after;
            }
            if rest.is_empty() {
                break;
            }
            match rest.strip_prefix('.') {
                Some(r) => rest = r,
                None => return Err(format!("unexpected `{rest}` after an index")),
            }
        }
        Ok(FieldPath { steps })
    }

    /// Whether the path selects an element by value somewhere.
    pub fn selects(&self) -> bool {
        self.steps.iter().any(|s| matches!(s, Step::Select { .. }))
    }

    /// The path up to and including its last selection by value (None if it has none): the
    /// fields behind one selection share their samples (the messages holding the element).
    pub fn selection(&self) -> Option<FieldPath> {
        let last = self.steps.iter().rposition(|s| matches!(s, Step::Select { .. }))?;
        Some(FieldPath {
            steps: self.steps[..=last].to_vec(),
        })
    }

    /// The selections by value of the path, in order: (the array they select in, key, value).
    pub fn selections(&self) -> Vec<(String, String, String)> {
        let mut out = Vec::new();
        for (i, s) in self.steps.iter().enumerate() {
            if let Step::Select { key, value } = s {
                let array = FieldPath {
                    steps: self.steps[..i].to_vec(),
                };
                out.push((array.to_string(), key.join("."), value.clone()));
            }
        }
        out
    }

    /// The path's values, one per row of `batch` (null where a row has none: an index past
    /// the end of a variable array, a selection no element matches, or a null parent).
    pub fn extract(&self, batch: &RecordBatch) -> Result<ArrayRef, String> {
        self.extract_seen(batch, &mut Seen::default())
    }

    /// As [`FieldPath::extract`], adding the names seen at each selection step to `seen`.
    pub fn extract_seen(&self, batch: &RecordBatch, seen: &mut Seen) -> Result<ArrayRef, String> {
        let mut steps = self.steps.iter();
        let Some(Step::Field(first)) = steps.next() else {
            return Err("empty field path".into());
        };
        let mut current = batch
            .column_by_name(first)
            .cloned()
            .ok_or_else(|| format!("no field `{first}`; the message has {}", field_list(batch)))?;
        // The message or struct `current` is a field of (for sibling arrays).
        let mut parent: Option<StructArray> = Some(StructArray::from(batch.clone()));
        let mut walked = first.clone();
        let mut selection = 0;
        for step in steps {
            let next = match step {
                Step::Field(name) => child(&current, name, &walked)?,
                Step::Index(i) => element(&current, *i, &walked)?,
                Step::Select { key, value } => {
                    let r = select(&current, parent.as_ref(), key, value, &walked, selection, seen)?;
                    selection += 1;
                    r
                }
            };
            parent = match step {
                Step::Field(_) => current.as_struct_opt().cloned(),
                _ => None,
            };
            current = next;
            walked.push_str(&match step {
                Step::Field(n) => format!(".{n}"),
                s => FieldPath {
                    steps: vec![Step::Field(String::new()), s.clone()],
                }
                .to_string(),
            });
        }
        Ok(current)
    }
}

/// One bracket after `[`: an index `2]` or a selection `key="value"]`; returns the rest.
fn bracket(inner: &str) -> Result<(Step, &str), String> {
    let Some(eq) = inner.find(['=', ']']).filter(|&i| inner[i..].starts_with('=')) else {
        let close = inner.find(']').ok_or("an `[` without its `]`")?;
        let index: usize = inner[..close].trim().parse().map_err(|_| {
            format!(
                "`{}` is not an array index (0, 1, …) or a selection field=\"value\"",
                &inner[..close]
            )
        })?;
        return Ok((Step::Index(index), &inner[close + 1..]));
    };
    let key: Vec<String> = inner[..eq].trim().split('.').map(str::to_string).collect();
    if !key.iter().all(|k| is_name(k)) {
        return Err(format!(
            "`[{}=…]`: select by a field name, e.g. [child_frame_id=\"base_link\"] or [name=\"elbow\"]",
            &inner[..eq]
        ));
    }
    let after = inner[eq + 1..].trim_start();
    let quote = after
        .chars()
        .next()
        .filter(|c| *c == '"' || *c == '\'')
        .ok_or_else(|| {
            format!(
                "`[{}=…]`: the value is quoted, e.g. [{}=\"base_link\"]",
                key.join("."),
                key.join(".")
            )
        })?;
    let body = &after[1..];
    let end = body.find(quote).ok_or("a quoted value without its closing quote")?;
    let value = body[..end].to_string();
    let rest = body[end + 1..].trim_start();
    let rest = rest.strip_prefix(']').ok_or("expected `]` after the quoted value")?;
    Ok((Step::Select { key, value }, rest))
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

/// The selection `[key="value"]` on each row of the array `array`: the first element whose
/// field `key` has the value (an array of messages), or else the element at the index where the
/// sibling array `key` of `parent` holds it (JointState's `position[name="elbow"]`).
fn select(
    array: &ArrayRef,
    parent: Option<&StructArray>,
    key: &[String],
    value: &str,
    walked: &str,
    ordinal: usize,
    seen: &mut Seen,
) -> Result<ArrayRef, String> {
    let want = normalize_name(value);
    let Some((offsets, values)) = list_parts(array) else {
        return Err(format!(
            "`{walked}` is {}, not an array: it cannot be selected from with [{}=\"{value}\"]",
            lfdpipe_table::type_name(array.data_type()),
            key.join(".")
        ));
    };
    let in_element = matches!(values.data_type(), DataType::Struct(f) if f.iter().any(|f| f.name() == &key[0]));
    let idx: UInt64Array = if in_element {
        // The key, one value per element of every row.
        let mut k: ArrayRef = values.clone();
        let mut at = format!("{walked}[]");
        for name in key {
            k = child(&k, name, &at)?;
            at.push('.');
            at.push_str(name);
        }
        let k = texts(&k, &at)?;
        let k = k.as_string::<i32>();
        (0..array.len())
            .map(|r| {
                let mut found = None;
                for e in offsets[r]..offsets[r + 1] {
                    if k.is_null(e) {
                        continue;
                    }
                    let name = normalize_name(k.value(e));
                    seen.add(ordinal, name);
                    if found.is_none() && name == want {
                        found = Some(e as u64);
                    }
                }
                found
            })
            .collect()
    } else {
        let sibling = match (key, parent) {
            ([name], Some(p)) => p.column_by_name(name).cloned(),
            _ => None,
        };
        let Some(sibling) = sibling else {
            let has = match values.data_type() {
                DataType::Struct(f) => format!(
                    "its elements have {}",
                    f.iter().map(|f| f.name().as_str()).collect::<Vec<_>>().join(", ")
                ),
                t => format!("its elements are {}", lfdpipe_table::type_name(t)),
            };
            return Err(format!(
                "`{walked}[{}=…]`: no field `{}` to select by: {has}, and the message around it has no array `{}` beside it",
                key.join("."),
                key.join("."),
                key.join(".")
            ));
        };
        let at = format!(
            "{}{}",
            walked
                .rsplit_once('.')
                .map(|(a, _)| format!("{a}."))
                .unwrap_or_default(),
            key[0]
        );
        let Some((soff, svalues)) = list_parts(&sibling) else {
            return Err(format!(
                "`{at}` is {}, not an array of names to select `{walked}` by",
                lfdpipe_table::type_name(sibling.data_type())
            ));
        };
        let names = texts(&svalues, &at)?;
        let names = names.as_string::<i32>();
        let valid = sibling.logical_nulls();
        (0..array.len())
            .map(|r| {
                if valid.as_ref().is_some_and(|v| v.is_null(r)) {
                    return None;
                }
                let mut found = None;
                for (j, e) in (soff[r]..soff[r + 1]).enumerate() {
                    if names.is_null(e) {
                        continue;
                    }
                    let name = normalize_name(names.value(e));
                    seen.add(ordinal, name);
                    if found.is_none() && name == want {
                        found = Some(j);
                    }
                }
                let j = found?;
                (offsets[r] + j < offsets[r + 1]).then_some((offsets[r] + j) as u64)
            })
            .collect()
    };
    let taken = arrow::compute::take(values.as_ref(), &idx, None).map_err(|e| e.to_string())?;
    Ok(with_parent_nulls(taken, array.logical_nulls().as_ref()))
}

/// An array's element offsets per row and its values (fixed or variable arrays).
fn list_parts(array: &ArrayRef) -> Option<(Vec<usize>, ArrayRef)> {
    match array.data_type() {
        DataType::List(_) => {
            let l = array.as_list::<i32>();
            Some((
                l.value_offsets().iter().map(|&o| o as usize).collect(),
                l.values().clone(),
            ))
        }
        DataType::LargeList(_) => {
            let l = array.as_list::<i64>();
            Some((
                l.value_offsets().iter().map(|&o| o as usize).collect(),
                l.values().clone(),
            ))
        }
        DataType::FixedSizeList(_, w) => {
            let w = *w as usize;
            let l = array.as_fixed_size_list();
            let start = l.offset() * w;
            Some(((0..=l.len()).map(|r| start + r * w).collect(), l.values().clone()))
        }
        _ => None,
    }
}

/// Values as text (names are strings; numbers compare by their decimal text).
fn texts(array: &ArrayRef, what: &str) -> Result<ArrayRef, String> {
    if array.data_type() == &DataType::Utf8 {
        return Ok(array.clone());
    }
    arrow::compute::cast(array, &DataType::Utf8).map_err(|_| {
        format!(
            "`{what}` is {}, which cannot be compared with a name",
            lfdpipe_table::type_name(array.data_type())
        )
    })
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
        for bad in [
            "",
            "a..b",
            "a[",
            "a[x]",
            "a[1]b",
            ".a",
            "a b",
            "a[k=v]",
            "a[k=\"v]",
            "a[=\"v\"]",
            "a[k=\"v\"",
            "a(b)",
        ] {
            assert!(FieldPath::parse(bad).is_err(), "{bad}");
        }
        let p = FieldPath::parse("transforms[child_frame_id=\"base.link/1\"].transform.translation.x").unwrap();
        assert_eq!(
            p.to_string(),
            "transforms[child_frame_id=\"base.link/1\"].transform.translation.x"
        );
        assert_eq!(
            p.selection().unwrap().to_string(),
            "transforms[child_frame_id=\"base.link/1\"]"
        );
        let single = FieldPath::parse("position[ name = 'elbow' ]").unwrap();
        assert_eq!(single.to_string(), "position[name=\"elbow\"]");
        assert_eq!(
            single.selections(),
            vec![("position".to_string(), "name".to_string(), "elbow".to_string())]
        );
        assert!(FieldPath::parse("a.b[2]").unwrap().selection().is_none());
        assert!(FieldPath::parse("t[header.frame_id=\"odom\"].x").unwrap().selects());
    }

    /// Two TF-like messages: [("/odom", 1.0), ("base_link", 2.0)] and [("base_link", 3.0)], and
    /// JointState-like name/position arrays whose order changes between messages.
    fn tf_and_joints() -> RecordBatch {
        let child = Arc::new(arrow::array::StringArray::from(vec!["/odom", "base_link", "base_link"])) as ArrayRef;
        let x = Arc::new(Float64Array::from(vec![1.0, 2.0, 3.0])) as ArrayRef;
        let tfs = StructArray::from(vec![
            (Arc::new(Field::new("child_frame_id", DataType::Utf8, false)), child),
            (Arc::new(Field::new("x", DataType::Float64, false)), x),
        ]);
        let item = Arc::new(Field::new("item", tfs.data_type().clone(), false));
        let transforms = ListArray::new(
            item,
            arrow::buffer::OffsetBuffer::from_lengths([2, 1]),
            Arc::new(tfs),
            None,
        );
        let names = arrow::array::ListArray::new(
            Arc::new(Field::new("item", DataType::Utf8, false)),
            arrow::buffer::OffsetBuffer::from_lengths([2, 3]),
            Arc::new(arrow::array::StringArray::from(vec![
                "elbow", "wrist", "wrist", "shoulder", "elbow",
            ])),
            None,
        );
        let position = ListArray::from_iter_primitive::<Float64Type, _, _>(vec![
            Some(vec![Some(0.5), Some(0.6)]),
            Some(vec![Some(1.6), Some(1.4)]), // shorter than its names: elbow has no position
        ]);
        let schema = Schema::new(vec![
            Field::new("transforms", transforms.data_type().clone(), false),
            Field::new("name", names.data_type().clone(), false),
            Field::new("position", position.data_type().clone(), false),
        ]);
        RecordBatch::try_new(
            Arc::new(schema),
            vec![Arc::new(transforms), Arc::new(names), Arc::new(position)],
        )
        .unwrap()
    }

    #[test]
    fn selects_elements_by_value_and_sees_the_names() {
        let b = tf_and_joints();
        let get = |p: &str| -> (Vec<Option<f64>>, Seen) {
            let mut seen = Seen::default();
            let a = FieldPath::parse(p).unwrap().extract_seen(&b, &mut seen).unwrap();
            (a.as_primitive::<Float64Type>().iter().collect(), seen)
        };
        let (v, seen) = get("transforms[child_frame_id=\"base_link\"].x");
        assert_eq!(v, vec![Some(2.0), Some(3.0)]);
        let names: Vec<&str> = seen.names[0].iter().map(String::as_str).collect();
        assert_eq!(names, vec!["base_link", "odom"], "a leading / is not part of the name");
        // A ROS 1 id with its slash, or without, selects the same element.
        assert_eq!(get("transforms[child_frame_id=\"odom\"].x").0, vec![Some(1.0), None]);
        assert_eq!(get("transforms[child_frame_id=\"/odom\"].x").0, vec![Some(1.0), None]);
        assert_eq!(get("transforms[child_frame_id=\"map\"].x").0, vec![None, None]);
        // JointState: by the index of the name in the sibling array.
        assert_eq!(get("position[name=\"wrist\"]").0, vec![Some(0.6), Some(1.6)]);
        assert_eq!(get("position[name=\"elbow\"]").0, vec![Some(0.5), None]);
        let (v, seen) = get("position[name=\"shoulder\"]");
        assert_eq!(v, vec![None, Some(1.4)]);
        assert_eq!(seen.names[0].len(), 3);
        let e = FieldPath::parse("position[joint=\"elbow\"]")
            .unwrap()
            .extract(&b)
            .unwrap_err();
        assert!(e.contains("no field `joint`") && e.contains("float64"), "{e}");
        let e = FieldPath::parse("transforms[frame=\"a\"].x")
            .unwrap()
            .extract(&b)
            .unwrap_err();
        assert!(e.contains("child_frame_id, x"), "{e}");
        let e = FieldPath::parse("name[position=\"1\"]").unwrap().extract(&b);
        assert!(e.is_ok(), "numbers compare by their text");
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
