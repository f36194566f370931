//! Alignment streams: what a map's keys become before alignment. A stream is one set of
//! samples aligned one way (as-of or linear, with its max_staleness):
//!
//! - a topic's messages (the fields of one key without a selection by value);
//! - the messages of a topic that hold a selected element (`transforms[child_frame_id="base_link"]…`,
//!   `position[name="elbow"]`): a message without the element is no sample of it;
//! - a TF lookup `tf(PARENT, CHILD)`: fresh when every dynamic link on its path is.
//!
//! A stream is made of *units*, the time series that must each be fresh for a frame: one for a
//! topic stream, one per dynamic link for a lookup.

use super::align::Pick;
use super::collect::TopicSamples;
use super::expr::{Expr, Func};
use super::fieldpath::{is_number, FieldPath, Step};
use super::map::{Align, Source, TrajectoryMap};
use super::rotation::{unwrap, Quat, Transform};
use super::tf::{Link, LookupPath, TfBuffer};
use arrow::array::{Array, ArrayRef, AsArray, Float64Array, StructArray};
use arrow::buffer::ScalarBuffer;
use arrow::datatypes::{DataType, Field, Float64Type};
use std::borrow::Cow;
use std::collections::HashMap;
use std::sync::Arc;

/// One stream of the map.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamDef {
    /// In reports: the topic, `topic:selection`, or `tf(PARENT, CHILD)`.
    pub name: String,
    pub source: Source,
    /// The selection by value the stream's fields share (topics only).
    pub selection: Option<FieldPath>,
    pub align: Align,
    pub max_staleness_ns: i64,
    /// Numbers per frame (state, action, columns of a function or of a lookup).
    pub numbers: Vec<Expr>,
    /// Fields taken as they are into extra columns.
    pub fields: Vec<FieldPath>,
    /// Only `once = true` columns read it (a latched topic): its last sample does not end the
    /// episode's frames.
    pub latched: bool,
}

/// Where an extra column comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ColumnRef {
    /// A field of a topic stream, taken as-of (floats interpolate under linear).
    Field { stream: usize, field: usize },
    /// A number per frame (float64).
    Number { stream: usize, number: usize },
    /// A lookup's translation (x, y, z) or rotation (x, y, z, w) as a struct.
    TfStruct { stream: usize, rotation: bool },
}

impl ColumnRef {
    pub fn stream(&self) -> usize {
        match *self {
            ColumnRef::Field { stream, .. } | ColumnRef::Number { stream, .. } | ColumnRef::TfStruct { stream, .. } => {
                stream
            }
        }
    }
}

/// The streams of a map and where each vector element and column takes its value.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub streams: Vec<StreamDef>,
    /// (stream, number) per state element.
    pub state: Vec<(usize, usize)>,
    pub action: Vec<(usize, usize)>,
    pub columns: Vec<ColumnRef>,
    /// The stream of the `[people]` tracker topic (its people array taken as-of).
    pub people: Option<usize>,
}

impl Plan {
    pub fn new(map: &TrajectoryMap) -> Plan {
        let mut plan = Plan {
            streams: Vec::new(),
            state: Vec::new(),
            action: Vec::new(),
            columns: Vec::new(),
            people: None,
        };
        for (parts, vector) in [(&map.state, 0), (&map.action, 1)] {
            for part in parts {
                for e in &part.fields {
                    let s = plan.stream(&part.source, e, part.align, part.max_staleness_ns);
                    let n = plan.number(s, e);
                    if vector == 0 {
                        plan.state.push((s, n));
                    } else {
                        plan.action.push((s, n));
                    }
                }
            }
        }
        for c in &map.columns {
            let s = plan.stream(&c.source, &c.field, c.align, c.max_staleness_ns);
            let r = match (&c.source, c.field.func, c.field.unwrap) {
                (Source::Topic(_), Func::Value, false) => {
                    let fields = &mut plan.streams[s].fields;
                    let field = fields.iter().position(|f| *f == c.field.path).unwrap_or_else(|| {
                        fields.push(c.field.path.clone());
                        fields.len() - 1
                    });
                    ColumnRef::Field { stream: s, field }
                }
                (Source::Tf { .. }, Func::Value, false) if c.field.path.steps.len() == 1 => ColumnRef::TfStruct {
                    stream: s,
                    rotation: c.field.path.steps[0] == Step::Field("rotation".into()),
                },
                _ => ColumnRef::Number {
                    stream: s,
                    number: plan.number(s, &c.field),
                },
            };
            plan.columns.push(r);
        }
        if let Some(p) = &map.people {
            // A list per frame: as-of whatever the map's align (the map refuses the topic in
            // other sections, so this stream is the people section's own).
            let array = Expr {
                func: Func::Value,
                path: p.array.clone(),
                unwrap: false,
            };
            let s = plan.stream(&Source::Topic(p.topic.clone()), &array, Align::AsOf, p.max_staleness_ns);
            plan.streams[s].fields = p.paths();
            plan.people = Some(s);
        }
        for (i, s) in plan.streams.iter_mut().enumerate() {
            let in_vectors = plan.state.iter().chain(&plan.action).any(|&(st, _)| st == i);
            let once: Vec<bool> = map
                .columns
                .iter()
                .zip(&plan.columns)
                .filter(|(_, r)| r.stream() == i)
                .map(|(c, _)| c.once)
                .collect();
            s.latched = !in_vectors && !once.is_empty() && once.iter().all(|&o| o);
        }
        plan
    }

    fn stream(&mut self, source: &Source, e: &Expr, align: Align, max_staleness_ns: i64) -> usize {
        let selection = match source {
            Source::Topic(_) => e.path.selection(),
            Source::Tf { .. } => None,
        };
        if let Some(i) = self
            .streams
            .iter()
            .position(|s| s.source == *source && s.selection == selection)
        {
            return i;
        }
        let name = match (source, &selection) {
            (Source::Topic(t), Some(sel)) => format!("{t}:{sel}"),
            (s, _) => s.to_string(),
        };
        self.streams.push(StreamDef {
            name,
            source: source.clone(),
            selection,
            align,
            max_staleness_ns,
            numbers: Vec::new(),
            fields: Vec::new(),
            latched: false,
        });
        self.streams.len() - 1
    }

    fn number(&mut self, s: usize, e: &Expr) -> usize {
        let numbers = &mut self.streams[s].numbers;
        numbers.iter().position(|x| x == e).unwrap_or_else(|| {
            numbers.push(e.clone());
            numbers.len() - 1
        })
    }
}

/// A stream's number samples.
enum NumberSamples {
    Scalar(ScalarBuffer<f64>),
    /// Unit quaternions, and which angle of (yaw, pitch, roll) is taken.
    Angle(Vec<Quat>, usize),
}

/// A topic stream's samples: only messages with every number present (and, for a selection,
/// holding the element).
pub struct TopicStream<'a> {
    pub samples: &'a TopicSamples,
    pub times: Cow<'a, [i64]>,
    /// Row of `samples` for each kept sample (`None`: all rows are kept).
    rows: Option<Vec<u32>>,
    numbers: Vec<NumberSamples>,
}

/// A lookup: its path and each step's link.
pub struct TfStream<'a> {
    path: LookupPath,
    links: Vec<&'a Link>,
}

pub enum Prepared<'a> {
    Topic(TopicStream<'a>),
    Tf(TfStream<'a>),
}

fn numbers_of(array: &ArrayRef, what: &str) -> Result<Float64Array, String> {
    if !is_number(array.data_type()) {
        return Err(format!(
            "`{what}` is {}, but state and action take numbers; map it under [columns] instead",
            lfdpipe_table::type_name(array.data_type())
        ));
    }
    let f = arrow::compute::cast(array, &DataType::Float64).map_err(|e| format!("`{what}`: {e}"))?;
    Ok(f.as_primitive::<Float64Type>().clone())
}

/// A quaternion field's unit quaternions per row (None: null, zero or not finite).
fn quats_of(array: &ArrayRef, what: &str, func: &str) -> Result<Vec<Option<Quat>>, String> {
    let not = || {
        format!(
            "`{what}`: {func}(…) takes a quaternion, a message with fields x, y, z, w (e.g. pose.pose.orientation), but `{}` is {}",
            what.split_once(':').map(|x| x.1).unwrap_or(what),
            lfdpipe_table::type_name(array.data_type())
        )
    };
    let s = array.as_struct_opt().ok_or_else(not)?;
    let mut parts = Vec::new();
    for n in ["x", "y", "z", "w"] {
        let c = s.column_by_name(n).ok_or_else(not)?;
        if !is_number(c.data_type()) {
            return Err(not());
        }
        parts.push(numbers_of(c, what)?);
    }
    Ok((0..s.len())
        .map(|r| {
            if s.is_null(r) || parts.iter().any(|p| p.is_null(r)) {
                return None;
            }
            Quat::new(
                parts[0].value(r),
                parts[1].value(r),
                parts[2].value(r),
                parts[3].value(r),
            )
            .normalized()
        })
        .collect())
}

/// Why a selection found no message: the names present at each of its selections.
fn missing_selection(s: &TopicSamples, def: &StreamDef, sel: &FieldPath, rec: &str) -> String {
    let path = def.numbers.iter().map(|e| &e.path).chain(&def.fields).next();
    let Some(path) = path else {
        return format!("{rec}: `{sel}` selects nothing, and its stream has no field to report on");
    };
    let seen = &s.seen[s.path_index(path)];
    for (k, (array, key, value)) in sel.selections().into_iter().enumerate() {
        let names = seen.names.get(k).cloned().unwrap_or_default();
        if names.contains(super::fieldpath::normalize_name(&value)) {
            continue;
        }
        let present = if names.is_empty() {
            format!("no message of it has any element in `{array}`")
        } else {
            let mut list: Vec<String> = names.into_iter().collect();
            if list.len() >= super::fieldpath::Seen::MAX {
                list.push("…".into());
            }
            format!("the {key}s present are {}", list.join(", "))
        };
        return format!(
            "{rec}: topic `{}`: `{sel}`: no message has an element of `{array}` with {key} = \"{value}\"; {present} (a ROS 1 leading `/` is ignored)",
            s.topic
        );
    }
    format!(
        "{rec}: topic `{}`: `{sel}`: no message holds the selected element with every mapped field present",
        s.topic
    )
}

impl<'a> TopicStream<'a> {
    pub fn new(samples: &'a TopicSamples, def: &StreamDef, rec: &str) -> Result<TopicStream<'a>, String> {
        let n = samples.times.len();
        let mut valid: Option<Vec<bool>> = None;
        let mut and = |ok: &dyn Fn(usize) -> bool| {
            let v = valid.get_or_insert_with(|| vec![true; n]);
            for (r, x) in v.iter_mut().enumerate() {
                *x &= ok(r);
            }
        };
        enum Raw {
            Scalar(Float64Array),
            Angle(Vec<Option<Quat>>, usize),
        }
        let mut raw = Vec::new();
        for e in &def.numbers {
            let what = format!("{}:{}", samples.topic, e.path);
            let col = samples.column(&e.path);
            match e.func.angle() {
                None => {
                    let f = numbers_of(col, &what)?;
                    if f.null_count() > 0 {
                        and(&|r| f.is_valid(r));
                    }
                    raw.push(Raw::Scalar(f));
                }
                Some(k) => {
                    let q = quats_of(col, &what, e.func.name())?;
                    if q.iter().any(Option::is_none) {
                        and(&|r| q[r].is_some());
                    }
                    raw.push(Raw::Angle(q, k));
                }
            }
        }
        if def.selection.is_some() {
            for f in &def.fields {
                let col = samples.column(f);
                if col.null_count() > 0 {
                    and(&|r| col.is_valid(r));
                }
            }
        }
        let rows: Option<Vec<u32>> = valid.map(|v| (0..n).filter(|&r| v[r]).map(|r| r as u32).collect());
        let numbers = raw
            .into_iter()
            .map(|r| match (r, &rows) {
                (Raw::Scalar(f), None) => NumberSamples::Scalar(f.values().clone()),
                (Raw::Scalar(f), Some(rows)) => {
                    NumberSamples::Scalar(rows.iter().map(|&r| f.value(r as usize)).collect())
                }
                (Raw::Angle(q, k), None) => NumberSamples::Angle(q.into_iter().flatten().collect(), k),
                (Raw::Angle(q, k), Some(rows)) => {
                    NumberSamples::Angle(rows.iter().filter_map(|&r| q[r as usize]).collect(), k)
                }
            })
            .collect();
        let times = match &rows {
            None => Cow::Borrowed(&samples.times[..]),
            Some(rows) => Cow::Owned(rows.iter().map(|&r| samples.times[r as usize]).collect()),
        };
        if let (Some(sel), true, false) = (&def.selection, times.is_empty(), samples.times.is_empty()) {
            return Err(missing_selection(samples, def, sel, rec));
        }
        Ok(TopicStream {
            samples,
            times,
            rows,
            numbers,
        })
    }

    /// The row of `samples` of kept sample `i`.
    pub fn row(&self, i: usize) -> u32 {
        match &self.rows {
            Some(rows) => rows[i],
            None => i as u32,
        }
    }

    fn number(&self, k: usize, p: Pick) -> f64 {
        match &self.numbers[k] {
            NumberSamples::Scalar(v) => p.value(v),
            NumberSamples::Angle(q, a) => {
                let q = match p {
                    Pick::At(i) => q[i],
                    Pick::Between(i, w) => super::rotation::slerp(q[i], q[i + 1], w),
                };
                q.yaw_pitch_roll()[*a]
            }
        }
    }
}

impl<'a> TfStream<'a> {
    pub fn new(tf: &'a TfBuffer, parent: &str, child: &str, rec: &str) -> Result<TfStream<'a>, String> {
        let path = tf.resolve(parent, child).map_err(|e| format!("{rec}: {e}"))?;
        let links: Vec<&Link> = path.steps.iter().map(|&(i, _)| &tf.links[i]).collect();
        if let Some(l) = links.iter().find(|l| l.is_static && l.values.is_empty()) {
            return Err(format!(
                "{rec}: tf({parent}, {child}): the static link {} → {} (on {}) has no valid transform (its quaternion is zero or not finite)",
                l.parent, l.child, l.topic
            ));
        }
        Ok(TfStream { path, links })
    }

    /// The dynamic links of the path (index into the path's steps).
    fn dynamic(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.links.len()).filter(|&k| !self.links[k].is_static)
    }

    /// The transform at each of `times` (sorted), every dynamic link interpolated between its
    /// samples around the time as tf2 does; `None` where a link has no sample within
    /// `max_staleness_ns` on either side.
    pub fn at_times(&self, times: &[i64], max_staleness_ns: i64) -> Vec<Option<Transform>> {
        let picks: Vec<Vec<Option<Pick>>> = self
            .dynamic()
            .map(|k| super::align::pick(&self.links[k].times, times, Align::Linear, max_staleness_ns))
            .collect();
        (0..times.len())
            .map(|f| {
                let at: Option<Vec<Pick>> = picks.iter().map(|p| p[f]).collect();
                at.map(|at| self.at(&at))
            })
            .collect()
    }

    /// The transform at a frame, given the pick of each dynamic link (in `dynamic()` order).
    fn at(&self, picks: &[Pick]) -> Transform {
        let mut d = picks.iter();
        let values: Vec<Transform> = self
            .links
            .iter()
            .map(|l| {
                if l.is_static {
                    return l.values.last().copied().unwrap_or(Transform::IDENTITY);
                }
                match d.next().copied() {
                    Some(Pick::At(i)) => l.values[i],
                    Some(Pick::Between(i, w)) => l.values[i].interpolate(l.values[i + 1], w),
                    None => Transform::IDENTITY,
                }
            })
            .collect();
        self.path.compose(|k| values[k])
    }
}

/// A lookup's number: translation.x|y|z, rotation.x|y|z|w (canonical), an angle of rotation.
fn tf_number(t: &Transform, e: &Expr) -> f64 {
    if let Some(k) = e.func.angle() {
        return t.rotation.yaw_pitch_roll()[k];
    }
    let q = t.rotation.canonical();
    match e.path.steps.as_slice() {
        [Step::Field(a), Step::Field(b)] => match (a.as_str(), b.as_str()) {
            ("translation", "x") => t.translation[0],
            ("translation", "y") => t.translation[1],
            ("translation", "z") => t.translation[2],
            ("rotation", "x") => q.x,
            ("rotation", "y") => q.y,
            ("rotation", "z") => q.z,
            _ => q.w,
        },
        _ => f64::NAN,
    }
}

/// A unit: a time series that must be fresh, with its name in reports.
pub struct Unit<'a> {
    pub name: String,
    /// The topic it is read from (for a link, its TF topic).
    pub topic: String,
    pub times: &'a [i64],
    pub header_times: bool,
}

impl<'a> Prepared<'a> {
    pub fn new(
        def: &StreamDef,
        topics: &'a HashMap<String, TopicSamples>,
        tf: Option<&'a TfBuffer>,
        rec: &str,
        missing: &dyn Fn(&str) -> String,
    ) -> Result<Prepared<'a>, String> {
        match &def.source {
            Source::Topic(t) => {
                let s = topics.get(t).ok_or_else(|| missing(t))?;
                Ok(Prepared::Topic(TopicStream::new(s, def, rec)?))
            }
            Source::Tf { parent, child } => {
                let tf = tf.ok_or_else(|| format!("{rec}: tf({parent}, {child}): the TF topics were not read"))?;
                Ok(Prepared::Tf(TfStream::new(tf, parent, child, rec)?))
            }
        }
    }

    pub fn units(&self) -> Vec<Unit<'_>> {
        match self {
            Prepared::Topic(t) => vec![Unit {
                name: t.samples.topic.clone(),
                topic: t.samples.topic.clone(),
                times: &t.times,
                header_times: t.samples.header_times,
            }],
            Prepared::Tf(t) => t
                .dynamic()
                .map(|k| Unit {
                    name: format!("{} → {}", t.links[k].parent, t.links[k].child),
                    topic: t.links[k].topic.clone(),
                    times: &t.links[k].times,
                    header_times: false,
                })
                .collect(),
        }
    }

    /// The numbers of stream `def` at the kept frames (`picks[u][f]`: unit u's pick at frame
    /// f, relative to the whole series), unwrapped where asked.
    pub fn numbers(&self, def: &StreamDef, picks: &[Vec<Pick>], frames: usize) -> Vec<Vec<f64>> {
        let mut out: Vec<Vec<f64>> = match self {
            Prepared::Topic(t) => (0..def.numbers.len())
                .map(|k| picks[0].iter().map(|&p| t.number(k, p)).collect())
                .collect(),
            Prepared::Tf(_) => {
                let transforms = self.transforms(picks, frames);
                def.numbers
                    .iter()
                    .map(|e| transforms.iter().map(|x| tf_number(x, e)).collect())
                    .collect()
            }
        };
        for (e, v) in def.numbers.iter().zip(&mut out) {
            if e.unwrap {
                unwrap(v);
            }
        }
        out
    }

    /// A lookup's transform at each kept frame (`frames` of them: a path of static links
    /// only has no units).
    pub fn transforms(&self, picks: &[Vec<Pick>], frames: usize) -> Vec<Transform> {
        let Prepared::Tf(t) = self else {
            return Vec::new();
        };
        let mut at = Vec::with_capacity(picks.len());
        (0..frames)
            .map(|f| {
                at.clear();
                at.extend(picks.iter().map(|p| p[f]));
                t.at(&at)
            })
            .collect()
    }

    pub fn topic(&self) -> Option<&TopicStream<'a>> {
        match self {
            Prepared::Topic(t) => Some(t),
            Prepared::Tf(_) => None,
        }
    }
}

/// A lookup's translation or rotation per frame as a struct column (float64 fields).
pub fn tf_struct(transforms: &[Transform], rotation: bool) -> ArrayRef {
    let names: &[&str] = if rotation {
        &["x", "y", "z", "w"]
    } else {
        &["x", "y", "z"]
    };
    let cols: Vec<(Arc<Field>, ArrayRef)> = names
        .iter()
        .enumerate()
        .map(|(k, n)| {
            let v: Float64Array = transforms
                .iter()
                .map(|t| {
                    let q = t.rotation.canonical();
                    Some(if rotation {
                        [q.x, q.y, q.z, q.w][k]
                    } else {
                        t.translation[k]
                    })
                })
                .collect();
            (
                Arc::new(Field::new(*n, DataType::Float64, false)),
                Arc::new(v) as ArrayRef,
            )
        })
        .collect();
    Arc::new(StructArray::from(cols))
}

#[cfg(test)]
mod tests {
    use super::super::align::pick;
    use super::super::map::Clock;
    use super::super::tf::tests::{tf_batch_full, Tf};
    use super::*;

    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            self.0 >> 33
        }
        fn below(&mut self, n: u64) -> u64 {
            self.next() % n
        }
        fn unit(&mut self) -> f64 {
            self.next() as f64 / (1u64 << 31) as f64
        }
    }

    type M = [[f64; 4]; 4];

    /// The homogeneous matrix of a translation and a (not necessarily unit) quaternion.
    fn matrix(t: [f64; 3], q: [f64; 4]) -> M {
        let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        let [x, y, z, w] = [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
        [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - z * w),
                2.0 * (x * z + y * w),
                t[0],
            ],
            [
                2.0 * (x * y + z * w),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - x * w),
                t[1],
            ],
            [
                2.0 * (x * z - y * w),
                2.0 * (y * z + x * w),
                1.0 - 2.0 * (x * x + y * y),
                t[2],
            ],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    fn mul(a: &M, b: &M) -> M {
        let mut c = [[0.0; 4]; 4];
        for i in 0..4 {
            for j in 0..4 {
                c[i][j] = (0..4).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        c
    }

    fn inverse(a: &M) -> M {
        let mut c = [[0.0; 4]; 4];
        for i in 0..3 {
            for j in 0..3 {
                c[i][j] = a[j][i];
            }
            c[i][3] = -(0..3).map(|k| a[k][i] * a[k][3]).sum::<f64>();
        }
        c[3][3] = 1.0;
        c
    }

    /// Shoemake's slerp on the shorter arc (another formula than ours).
    fn brute_slerp(a: [f64; 4], b: [f64; 4], w: f64) -> [f64; 4] {
        let norm = |q: [f64; 4]| {
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            q.map(|v| v / n)
        };
        let (a, mut b) = (norm(a), norm(b));
        let mut dot: f64 = (0..4).map(|k| a[k] * b[k]).sum();
        if dot < 0.0 {
            b = b.map(|v| -v);
            dot = -dot;
        }
        let theta = dot.min(1.0).acos();
        if theta < 1e-9 {
            return norm([0, 1, 2, 3].map(|k| a[k] + (b[k] - a[k]) * w));
        }
        let (sa, sb) = (((1.0 - w) * theta).sin() / theta.sin(), (w * theta).sin() / theta.sin());
        [0, 1, 2, 3].map(|k| sa * a[k] + sb * b[k])
    }

    #[derive(Clone)]
    struct Sample {
        t: i64,
        tr: [f64; 3],
        q: [f64; 4],
    }

    /// A link's value at `t` by scanning every sample (None: stale).
    fn brute_link(s: &[Sample], t: i64, align: Align, tol: i64) -> Option<M> {
        let before = s.iter().filter(|x| x.t <= t).max_by_key(|x| x.t)?;
        if before.t == t {
            return Some(matrix(before.tr, before.q));
        }
        match align {
            Align::AsOf => (t - before.t <= tol).then(|| matrix(before.tr, before.q)),
            Align::Linear => {
                let after = s.iter().filter(|x| x.t > t).min_by_key(|x| x.t)?;
                if t - before.t > tol || after.t - t > tol {
                    return None;
                }
                let w = (t - before.t) as f64 / (after.t - before.t) as f64;
                let tr = [0, 1, 2].map(|k| before.tr[k] + (after.tr[k] - before.tr[k]) * w);
                Some(matrix(tr, brute_slerp(before.q, after.q, w)))
            }
        }
    }

    fn close(a: &M, b: &M) -> bool {
        (0..3).all(|i| (0..4).all(|j| (a[i][j] - b[i][j]).abs() < 1e-9))
    }

    #[test]
    // Long by design: one random case, its brute force and the comparison share their locals.
    #[allow(clippy::too_many_lines)]
    fn lookups_agree_with_brute_force_on_random_trees() {
        let mut rng = Rng(22);
        let mut checked = [0usize; 2];
        for case in 0..400 {
            let n = 2 + rng.below(7) as usize;
            let names: Vec<String> = (0..n).map(|i| format!("f{i}")).collect();
            let parent: Vec<usize> = (0..n)
                .map(|i| if i == 0 { 0 } else { rng.below(i as u64) as usize })
                .collect();
            let is_static: Vec<bool> = (0..n).map(|_| rng.unit() < 0.3).collect();
            let mut samples: Vec<Vec<Sample>> = vec![Vec::new(); n];
            for i in 1..n {
                let m = if is_static[i] { 1 } else { 1 + rng.below(8) as usize };
                let mut times: Vec<i64> = Vec::new();
                while times.len() < m {
                    let t = rng.below(100) as i64;
                    if !times.contains(&t) {
                        times.push(t);
                    }
                }
                times.sort();
                for t in times {
                    let tr = [0, 1, 2].map(|_| rng.unit() * 4.0 - 2.0);
                    let scale = 0.5 + rng.unit() * 1.5;
                    let q = [0, 1, 2, 3].map(|_| (rng.unit() * 2.0 - 1.0) * scale);
                    samples[i].push(Sample { t, tr, q });
                }
            }
            // /tf messages: the dynamic samples of one time together, in a shuffled order.
            let mut dynamic: Vec<(i64, Vec<Tf>)> = Vec::new();
            for t in 0..100 {
                let mut m: Vec<Tf> = (1..n)
                    .filter(|&i| !is_static[i])
                    .flat_map(|i| samples[i].iter().filter(move |s| s.t == t).map(move |s| (i, s)))
                    .map(|(i, s)| (names[parent[i]].as_str(), names[i].as_str(), s.tr, s.q))
                    .collect();
                for k in (1..m.len()).rev() {
                    m.swap(k, rng.below(k as u64 + 1) as usize);
                }
                if !m.is_empty() {
                    dynamic.push((t, m));
                }
            }
            let statics: Vec<Tf> = (1..n)
                .filter(|&i| is_static[i])
                .map(|i| {
                    (
                        names[parent[i]].as_str(),
                        names[i].as_str(),
                        samples[i][0].tr,
                        samples[i][0].q,
                    )
                })
                .collect();
            let p = rng.below(n as u64) as usize;
            let c = (p + 1 + rng.below(n as u64 - 1) as usize) % n;
            let align = if case % 2 == 0 { Align::AsOf } else { Align::Linear };
            let tol = rng.below(30) as i64;
            let mut buffer = TfBuffer::new(&[(names[p].as_str(), names[c].as_str())]);
            if !dynamic.is_empty() {
                buffer
                    .add_batch(&tf_batch_full(&dynamic), "/tf", false, Clock::LogTime)
                    .unwrap();
            }
            if !statics.is_empty() {
                buffer
                    .add_batch(
                        &tf_batch_full(&[(0, statics.clone())]),
                        "/tf_static",
                        true,
                        Clock::LogTime,
                    )
                    .unwrap();
            }
            buffer.finish();
            let stream = TfStream::new(&buffer, &names[p], &names[c], "rec").unwrap();
            let grid: Vec<i64> = (0..=110).collect();
            let dynamic_steps: Vec<usize> = stream.dynamic().collect();
            let picks: Vec<Vec<Option<Pick>>> = dynamic_steps
                .iter()
                .map(|&k| pick(&stream.links[k].times, &grid, align, tol))
                .collect();
            // The brute force: chains to the root, the path between p and c.
            let chain = |mut f: usize| {
                let mut v = vec![f];
                while f != 0 {
                    f = parent[f];
                    v.push(f);
                }
                v
            };
            let (cp, cc) = (chain(p), chain(c));
            let lca = *cc.iter().find(|f| cp.contains(f)).unwrap();
            let on_path: Vec<usize> = cp
                .iter()
                .take_while(|&&f| f != lca)
                .chain(cc.iter().take_while(|&&f| f != lca))
                .copied()
                .collect();
            for (f, &t) in grid.iter().enumerate() {
                let value = |i: usize| -> Option<M> {
                    if is_static[i] {
                        let s = &samples[i][0];
                        return Some(matrix(s.tr, s.q));
                    }
                    brute_link(&samples[i], t, align, tol)
                };
                let fresh = on_path.iter().all(|&i| value(i).is_some());
                let to_root = |x: usize| {
                    let mut m = matrix([0.0; 3], [0.0, 0.0, 0.0, 1.0]);
                    for &i in chain(x).iter().rev().skip(1) {
                        // Links above the common ancestor cancel out: any of their values will do.
                        let v = value(i).unwrap_or_else(|| matrix(samples[i][0].tr, samples[i][0].q));
                        m = mul(&m, &v);
                    }
                    m
                };
                let ours: Option<Vec<Pick>> = picks.iter().map(|p| p[f]).collect();
                assert_eq!(ours.is_some(), fresh, "case {case} frame {t}: fresh?");
                let Some(ours) = ours else { continue };
                let got = stream.at(&ours);
                let got = matrix(
                    got.translation,
                    [got.rotation.x, got.rotation.y, got.rotation.z, got.rotation.w],
                );
                let want = mul(&inverse(&to_root(p)), &to_root(c));
                assert!(close(&got, &want), "case {case} frame {t}: {got:?} vs {want:?}");
                checked[case % 2] += 1;
            }
        }
        assert!(checked[0] > 1000 && checked[1] > 1000, "{checked:?}");
    }

    #[test]
    fn plan_groups_fields_into_streams() {
        let map = TrajectoryMap::parse(
            r#"
fps = 10
max_staleness = 0.5
[state]
"/tf" = ['transforms[child_frame_id="base_link"].transform.translation.x', 'yaw(transforms[child_frame_id="base_link"].transform.rotation)', 'transforms[child_frame_id="odom"].transform.translation.x']
"/joints" = { fields = ['position[name="elbow"]', "header.seq"], max_staleness = 2.0, align = "linear" }
"tf(odom, base_link)" = ["translation.x", "unwrap(yaw(rotation))"]
[action]
"/joints" = { fields = ['position[name="elbow"]'], max_staleness = 2.0, align = "linear" }
[columns]
"observation.pose" = { topic = "tf(odom, base_link)", field = "rotation" }
"observation.elbow" = { topic = "/joints", field = 'velocity[name="elbow"]', max_staleness = 2.0, align = "linear" }
"#,
            std::path::Path::new("m.toml"),
        )
        .unwrap();
        let plan = Plan::new(&map);
        let names: Vec<&str> = plan.streams.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            vec![
                "/tf:transforms[child_frame_id=\"base_link\"]",
                "/tf:transforms[child_frame_id=\"odom\"]",
                "/joints:position[name=\"elbow\"]",
                "/joints",
                "tf(odom, base_link)",
                "/joints:velocity[name=\"elbow\"]",
            ]
        );
        assert_eq!(plan.state, vec![(0, 0), (0, 1), (1, 0), (2, 0), (3, 0), (4, 0), (4, 1)]);
        assert_eq!(plan.action, vec![(2, 0)], "the same field of the same stream, once");
        assert_eq!(plan.streams[2].align, Align::Linear);
        assert_eq!(plan.streams[2].max_staleness_ns, 2_000_000_000);
        assert_eq!(plan.streams[0].max_staleness_ns, 500_000_000);
        assert_eq!(
            plan.columns,
            vec![
                ColumnRef::TfStruct {
                    stream: 4,
                    rotation: true
                },
                ColumnRef::Field { stream: 5, field: 0 }
            ]
        );
        assert_eq!(map.lookups(), vec![("odom", "base_link")]);
    }
}
