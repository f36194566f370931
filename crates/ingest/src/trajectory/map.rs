//! The map file: how recordings become trajectories (which topic fields make the state and
//! the action, at what rate, how episodes are split and labelled). README "Trajectories".

use super::expr::{Expr, Func};
use super::fieldpath::{normalize_name, FieldPath, Step};
use super::people::{self, PeopleSpec};
use std::path::{Path, PathBuf};

/// Which time a sample is placed at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// When the recorder received the message.
    LogTime,
    /// The message's own `header.stamp` (when the sensor measured it).
    Header,
}

/// How a frame takes its value from a topic's samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Align {
    /// The latest sample at or before the frame time.
    AsOf,
    /// Interpolated between the samples around the frame time (numbers only; other columns
    /// fall back to as-of).
    Linear,
}

/// A field of a topic.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicField {
    pub topic: String,
    pub field: FieldPath,
}

/// Where a map key's values come from: a topic, or a TF lookup `tf(PARENT, CHILD)` composed
/// from the TF topics.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Source {
    Topic(String),
    /// The transform of `child` in `parent`'s frame (names without a leading `/`).
    Tf {
        parent: String,
        child: String,
    },
}

impl Source {
    /// A key as written: `tf(PARENT, CHILD)` is a lookup, anything else a topic.
    fn parse(key: &str) -> Result<Source, String> {
        let Some(inner) = key.trim().strip_prefix("tf(") else {
            return Ok(Source::Topic(key.to_string()));
        };
        let shape = || format!("`{key}`: a TF lookup is written \"tf(PARENT, CHILD)\", e.g. \"tf(odom, base_link)\"");
        let inner = inner.strip_suffix(')').ok_or_else(shape)?;
        let (parent, child) = inner.split_once(',').ok_or_else(shape)?;
        let (parent, child) = (normalize_name(parent.trim()), normalize_name(child.trim()));
        let ok = |s: &str| !s.is_empty() && !s.contains([',', '(', ')', ' ']);
        if !ok(parent) || !ok(child) {
            return Err(shape());
        }
        if parent == child {
            return Err(format!(
                "`{key}`: a frame's transform to itself is the identity; name two frames"
            ));
        }
        Ok(Source::Tf {
            parent: parent.to_string(),
            child: child.to_string(),
        })
    }

    pub fn topic(&self) -> Option<&str> {
        match self {
            Source::Topic(t) => Some(t),
            Source::Tf { .. } => None,
        }
    }
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Source::Topic(t) => f.write_str(t),
            Source::Tf { parent, child } => write!(f, "tf({parent}, {child})"),
        }
    }
}

/// The fields of one topic (or TF lookup) that fill part of a vector (state or action), in
/// order, with how that key is aligned.
#[derive(Debug, Clone, PartialEq)]
pub struct VectorPart {
    /// The key as written in the map.
    pub topic: String,
    pub source: Source,
    pub fields: Vec<Expr>,
    pub align: Align,
    pub max_staleness_ns: i64,
}

/// An extra frames column taken from one topic field (`observation.people`, `subtask_index`)
/// or TF lookup field.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtraColumn {
    pub name: String,
    /// `topic` as written and the field's path (a function of a field becomes a float64 column).
    pub topic: String,
    pub source: Source,
    pub field: Expr,
    pub align: Align,
    pub max_staleness_ns: i64,
    /// `once = true`: the value only at each episode's first frame, null at the others. For a
    /// latched topic (a map, published once as a recording starts) that would otherwise be
    /// copied into every frame; its samples never go stale unless `max_staleness` says so, and
    /// it does not end the frames (they run on past its last sample).
    pub once: bool,
}

/// The staleness of a `once` column's topic without its own `max_staleness`: never stale.
pub const LATCHED_STALENESS_NS: i64 = i64::MAX / 4;

#[derive(Debug, Clone, PartialEq)]
pub enum Split {
    /// One episode per recording.
    Recording,
    /// A new episode starts at every marker message whose field differs from the previous one.
    Marker(TopicField),
}

#[derive(Debug, Clone, PartialEq)]
pub enum LabelSource {
    Fixed(lfdpipe_table::Label),
    /// The last message on the topic within the episode: `success`/`failure`/`unknown`, a
    /// boolean (true = success) or an integer (non-zero = success).
    Topic(TopicField),
    /// A CSV file with columns `recording,label` or `recording,episode,label`.
    File(PathBuf),
}

#[derive(Debug, Clone, PartialEq)]
pub enum SketchSource {
    Fixed(Vec<String>),
    /// A list-of-strings field (the first message in the episode gives the sketch), or a
    /// scalar field (each message in the episode adds one sub-task).
    Topic(TopicField),
}

#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryMap {
    /// Where the map was read from (for messages and relative paths).
    pub file: PathBuf,
    pub fps: f64,
    pub clock: Clock,
    pub align: Align,
    pub max_staleness_ns: i64,
    pub state: Vec<VectorPart>,
    pub action: Vec<VectorPart>,
    pub state_names: Vec<String>,
    pub action_names: Vec<String>,
    pub columns: Vec<ExtraColumn>,
    pub split: Split,
    pub label: LabelSource,
    pub sketch: SketchSource,
    /// Topics the TF tree is read from (tf2_msgs/TFMessage); a topic whose name ends in
    /// `tf_static` holds static links.
    pub tf_topics: Vec<String>,
    /// `[people]`: the tracker topic that makes `observation.people`.
    pub people: Option<PeopleSpec>,
}

/// The fields a TF lookup has.
pub const TF_FIELDS: &str = "translation.x, translation.y, translation.z and rotation (rotation.x … rotation.w, canonical with w ≥ 0, or yaw(rotation), pitch(rotation), roll(rotation))";

/// Whether a topic of `[tf] topics` holds static links.
pub fn is_static_tf_topic(topic: &str) -> bool {
    topic.ends_with("tf_static")
}

/// A problem with a map file, naming the file, the key and what to write instead.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {message}", file.display())]
pub struct MapError {
    pub file: PathBuf,
    pub message: String,
}

/// Columns a map may add to the frames table besides `observation.*` ones.
const EXTRA_COLUMNS: &[&str] = &["task_index", "subtask_index", "next.reward", "next.done"];

impl TrajectoryMap {
    pub fn read(path: &Path) -> Result<TrajectoryMap, MapError> {
        let text = std::fs::read_to_string(path).map_err(|e| MapError {
            file: path.to_path_buf(),
            message: format!("cannot read the map file: {e}"),
        })?;
        Self::parse(&text, path)
    }

    /// Parse map text; `file` names it in errors and anchors relative paths.
    pub fn parse(text: &str, file: &Path) -> Result<TrajectoryMap, MapError> {
        let table: toml::Table = toml::from_str(text).map_err(|e| MapError {
            file: file.to_path_buf(),
            message: e.to_string().trim().to_string(),
        })?;
        Self::from_table(&table, file)
    }

    /// Build from an already-parsed table (an inline `map = {…}` stage param).
    // Long by design: one validation pass over the map file's sections, each a short block, in the order the README documents them.
    #[allow(clippy::too_many_lines)]
    pub fn from_table(t: &toml::Table, file: &Path) -> Result<TrajectoryMap, MapError> {
        let err = |message: String| MapError {
            file: file.to_path_buf(),
            message,
        };
        const KEYS: &[&str] = &[
            "fps",
            "clock",
            "align",
            "max_staleness",
            "state",
            "action",
            "state_names",
            "action_names",
            "columns",
            "episode",
            "tf",
            "people",
        ];
        if let Some(k) = t.keys().find(|k| !KEYS.contains(&k.as_str())) {
            return Err(err(format!("unknown key `{k}`; a map has {}", KEYS.join(", "))));
        }
        let fps = match t.get("fps") {
            Some(toml::Value::Integer(i)) => *i as f64,
            Some(toml::Value::Float(f)) => *f,
            Some(_) => return Err(err("`fps` must be a number of frames per second, e.g. fps = 10".into())),
            None => {
                return Err(err(
                    "missing `fps`: the control rate of the frames, e.g. fps = 10".into()
                ))
            }
        };
        if !(fps.is_finite() && fps > 0.0 && fps <= 1e6) {
            return Err(err(format!(
                "`fps` must be between 0 and 1e6 frames per second, got {fps}"
            )));
        }
        let clock = match t.get("clock").map(|v| v.as_str()) {
            None | Some(Some("log_time")) => Clock::LogTime,
            Some(Some("header")) => Clock::Header,
            _ => {
                return Err(err(
                    "`clock` must be \"log_time\" or \"header\" (each message's header.stamp)".into(),
                ))
            }
        };
        let align = match t.get("align").map(|v| v.as_str()) {
            None | Some(Some("asof")) => Align::AsOf,
            Some(Some("linear")) => Align::Linear,
            _ => return Err(err("`align` must be \"asof\" or \"linear\"".into())),
        };
        let max_staleness_ns = match t.get("max_staleness") {
            None => seconds_ns(2.5 / fps),
            Some(v) => staleness(v, "max_staleness").map_err(err)?,
        };
        let defaults = Defaults {
            align,
            max_staleness_ns,
        };
        let state = vector_parts(t, "state", defaults, &err)?;
        let action = vector_parts(t, "action", defaults, &err)?;
        let state_names = names(t, "state_names", &state, &err)?;
        let action_names = names(t, "action_names", &action, &err)?;
        let columns = extra_columns(t, defaults, &err)?;
        let tf_topics = tf_topics(t, &err)?;
        same_settings_per_source(&state, &action, &columns).map_err(err)?;
        let people = t
            .get("people")
            .map(|v| PeopleSpec::from_value(v, max_staleness_ns))
            .transpose()
            .map_err(err)?;
        if let Some(p) = &people {
            people_apart(p, &state, &action, &columns).map_err(err)?;
        }
        let episode = match t.get("episode") {
            None => toml::Table::new(),
            Some(toml::Value::Table(e)) => e.clone(),
            Some(_) => {
                return Err(err(
                    "`episode` must be a table: [episode] split = …, label = …, sketch = …".into(),
                ))
            }
        };
        if let Some(k) = episode
            .keys()
            .find(|k| !["split", "label", "sketch"].contains(&k.as_str()))
        {
            return Err(err(format!(
                "unknown key `episode.{k}`; [episode] has split, label and sketch"
            )));
        }
        let split = match episode.get("split") {
            None => Split::Recording,
            Some(toml::Value::String(s)) if s == "recording" => Split::Recording,
            Some(v @ toml::Value::Table(_)) => Split::Marker(topic_field(v, "episode.split", &err)?),
            Some(_) => return Err(err(
                "`episode.split` must be \"recording\" or a marker topic: { topic = \"/episode\", field = \"data\" }"
                    .into(),
            )),
        };
        let label = match episode.get("label") {
            None => LabelSource::Fixed(lfdpipe_table::Label::Unknown),
            Some(toml::Value::String(s)) => LabelSource::Fixed(lfdpipe_table::Label::parse(s).ok_or_else(|| {
                err(format!("`episode.label = \"{s}\"`: a fixed label is success, failure or unknown"))
            })?),
            Some(toml::Value::Table(l)) if l.contains_key("file") => {
                let f = l.get("file").and_then(|f| f.as_str()).ok_or_else(|| {
                    err("`episode.label.file` must be the path of a CSV file (recording,label)".into())
                })?;
                let base = file.parent().unwrap_or(Path::new("."));
                LabelSource::File(base.join(f))
            }
            Some(v @ toml::Value::Table(_)) => LabelSource::Topic(topic_field(v, "episode.label", &err)?),
            Some(_) => {
                return Err(err(
                    "`episode.label` must be \"success\"/\"failure\"/\"unknown\", a topic { topic = \"/outcome\", field = \"data\" } or a file { file = \"labels.csv\" }".into(),
                ))
            }
        };
        let sketch = match episode.get("sketch") {
            None => SketchSource::Fixed(Vec::new()),
            Some(toml::Value::Array(a)) => SketchSource::Fixed(
                a.iter()
                    .map(|s| s.as_str().map(str::to_string))
                    .collect::<Option<Vec<_>>>()
                    .ok_or_else(|| err("`episode.sketch` must be a list of sub-task names".into()))?,
            ),
            Some(v @ toml::Value::Table(_)) => SketchSource::Topic(topic_field(v, "episode.sketch", &err)?),
            Some(_) => {
                return Err(err(
                    "`episode.sketch` must be a list of sub-task names or a topic { topic = \"/sketch\", field = \"data\" }"
                        .into(),
                ))
            }
        };
        Ok(TrajectoryMap {
            file: file.to_path_buf(),
            fps,
            clock,
            align,
            max_staleness_ns,
            state,
            action,
            state_names,
            action_names,
            columns,
            split,
            label,
            sketch,
            tf_topics,
            people,
        })
    }

    /// The extra frames columns, in the order the frames hold them: `[columns]`, then the
    /// people column of `[people]`.
    pub fn column_names(&self) -> Vec<&str> {
        let mut out: Vec<&str> = self.columns.iter().map(|c| c.name.as_str()).collect();
        if self.people.is_some() {
            out.push(people::COLUMN);
        }
        out
    }

    /// The TF lookups of the map, each once: (parent, child).
    pub fn lookups(&self) -> Vec<(&str, &str)> {
        let mut out: Vec<(&str, &str)> = Vec::new();
        let sources = self
            .state
            .iter()
            .chain(&self.action)
            .map(|p| &p.source)
            .chain(self.columns.iter().map(|c| &c.source));
        for s in sources {
            if let Source::Tf { parent, child } = s {
                if !out.contains(&(parent.as_str(), child.as_str())) {
                    out.push((parent, child));
                }
            }
        }
        if let Some(l) = self.people.as_ref().and_then(PeopleSpec::lookup) {
            if !out.contains(&l) {
                out.push(l);
            }
        }
        out
    }

    /// Every topic the frames are built from (state, action and extra columns), each once,
    /// in the order they first appear (not the TF topics of lookups).
    pub fn frame_topics(&self) -> Vec<&str> {
        let mut out: Vec<&str> = Vec::new();
        let all = self
            .state
            .iter()
            .chain(&self.action)
            .filter_map(|p| p.source.topic())
            .chain(self.columns.iter().filter_map(|c| c.source.topic()))
            .chain(self.people.iter().map(|p| p.topic.as_str()));
        for t in all {
            if !out.contains(&t) {
                out.push(t);
            }
        }
        out
    }

    /// Every topic the map reads, frames and episode markers alike (the TF topics when the map
    /// has a lookup).
    pub fn all_topics(&self) -> Vec<&str> {
        let mut out = self.frame_topics();
        if !self.lookups().is_empty() {
            for t in &self.tf_topics {
                if !out.contains(&t.as_str()) {
                    out.push(t);
                }
            }
        }
        let extra = [
            match &self.split {
                Split::Marker(tf) => Some(tf.topic.as_str()),
                Split::Recording => None,
            },
            match &self.label {
                LabelSource::Topic(tf) => Some(tf.topic.as_str()),
                _ => None,
            },
            match &self.sketch {
                SketchSource::Topic(tf) => Some(tf.topic.as_str()),
                SketchSource::Fixed(_) => None,
            },
        ];
        for t in extra.into_iter().flatten() {
            if !out.contains(&t) {
                out.push(t);
            }
        }
        out
    }
}

/// The global alignment settings, which a key's own table may override.
#[derive(Debug, Clone, Copy)]
struct Defaults {
    align: Align,
    max_staleness_ns: i64,
}

fn seconds_ns(s: f64) -> i64 {
    (s * 1e9).round() as i64
}

pub(super) fn staleness(v: &toml::Value, key: &str) -> Result<i64, String> {
    let s = match v {
        toml::Value::Integer(i) => *i as f64,
        toml::Value::Float(f) => *f,
        _ => return Err(format!("`{key}` must be a number of seconds, e.g. 0.25")),
    };
    if !(0.0..1e9).contains(&s) {
        return Err(format!("`{key}` must be a non-negative number of seconds, got {s}"));
    }
    Ok(seconds_ns(s))
}

fn align_of(v: &toml::Value, key: &str) -> Result<Align, String> {
    match v.as_str() {
        Some("asof") => Ok(Align::AsOf),
        Some("linear") => Ok(Align::Linear),
        _ => Err(format!("`{key}` must be \"asof\" or \"linear\"")),
    }
}

/// A key's own `align` and `max_staleness`, over the defaults.
fn settings(t: &toml::Table, key: &str, d: Defaults) -> Result<(Align, i64), String> {
    let align = match t.get("align") {
        None => d.align,
        Some(v) => align_of(v, &format!("{key}.align"))?,
    };
    let stale = match t.get("max_staleness") {
        None => d.max_staleness_ns,
        Some(v) => staleness(v, &format!("{key}.max_staleness"))?,
    };
    Ok((align, stale))
}

/// A TF lookup's field: translation.x|y|z, rotation.x|y|z|w, a function of rotation; under
/// [columns] also translation and rotation themselves.
fn check_tf_field(e: &Expr, column: bool) -> Result<(), String> {
    let names: Vec<&str> = e
        .path
        .steps
        .iter()
        .map(|s| match s {
            Step::Field(n) => n.as_str(),
            _ => "[",
        })
        .collect();
    let ok = match (e.func, names.as_slice()) {
        (Func::Value, ["translation", "x" | "y" | "z"]) => true,
        (Func::Value, ["rotation", "x" | "y" | "z" | "w"]) => !e.unwrap,
        (Func::Value, ["translation" | "rotation"]) => column && !e.unwrap,
        (_, ["rotation"]) => true,
        _ => false,
    };
    if ok {
        Ok(())
    } else {
        Err(format!("field `{e}`: a TF lookup has {TF_FIELDS}"))
    }
}

fn vector_parts(
    t: &toml::Table,
    key: &str,
    d: Defaults,
    err: &dyn Fn(String) -> MapError,
) -> Result<Vec<VectorPart>, MapError> {
    let example = if key == "state" {
        "[state]\n\"/odom\" = [\"pose.pose.position.x\", \"yaw(pose.pose.orientation)\"]\n\"/amcl_pose\" = { fields = [\"pose.pose.position.x\"], max_staleness = 2.0, align = \"linear\" }"
    } else {
        "[action]\n\"/cmd_vel\" = [\"linear.x\", \"angular.z\"]"
    };
    let table = match t.get(key) {
        Some(toml::Value::Table(s)) if !s.is_empty() => s,
        Some(toml::Value::Table(_)) | None => {
            return Err(err(format!(
                "missing `[{key}]`: which topic fields make the {key}, e.g.\n{example}"
            )))
        }
        Some(_) => {
            return Err(err(format!(
                "`{key}` must be a table of topic = [fields], e.g.\n{example}"
            )))
        }
    };
    let mut parts = Vec::new();
    for (topic, value) in table {
        let at = format!("{key}.\"{topic}\"");
        let (fields, align, max_staleness_ns) = match value {
            toml::Value::Table(own) => {
                if let Some(k) = own
                    .keys()
                    .find(|k| !["fields", "max_staleness", "align"].contains(&k.as_str()))
                {
                    return Err(err(format!(
                        "`{at}.{k}`: a topic's table has fields, max_staleness and align, e.g.\n{example}"
                    )));
                }
                let (align, stale) = settings(own, &at, d).map_err(err)?;
                let fields = own.get("fields").ok_or_else(|| {
                    err(format!(
                        "`{at}` needs `fields`, the list of field paths, e.g.\n{example}"
                    ))
                })?;
                (fields, align, stale)
            }
            v => (v, d.align, d.max_staleness_ns),
        };
        let list = fields.as_array().filter(|a| !a.is_empty()).ok_or_else(|| {
            err(format!(
                "`{at}` must be a non-empty list of field paths, e.g.\n{example}"
            ))
        })?;
        let source = Source::parse(topic).map_err(err)?;
        let mut exprs = Vec::new();
        for f in list {
            let s = f
                .as_str()
                .ok_or_else(|| err(format!("`{at}`: field paths are strings like \"pose.pose.position.x\"")))?;
            let e = Expr::parse(s).map_err(|m| err(format!("`{at}`: field `{s}`: {m}")))?;
            if matches!(source, Source::Tf { .. }) {
                check_tf_field(&e, false).map_err(|m| err(format!("`{at}`: {m}")))?;
            }
            exprs.push(e);
        }
        parts.push(VectorPart {
            topic: topic.clone(),
            source,
            fields: exprs,
            align,
            max_staleness_ns,
        });
    }
    Ok(parts)
}

/// Every use of one topic (or lookup) is aligned the same way: a topic is one set of samples.
fn same_settings_per_source(
    state: &[VectorPart],
    action: &[VectorPart],
    columns: &[ExtraColumn],
) -> Result<(), String> {
    let mut seen: Vec<(&Source, Align, i64, String)> = Vec::new();
    let uses = state
        .iter()
        .map(|p| {
            (
                &p.source,
                p.align,
                p.max_staleness_ns,
                format!("[state] \"{}\"", p.topic),
            )
        })
        .chain(action.iter().map(|p| {
            (
                &p.source,
                p.align,
                p.max_staleness_ns,
                format!("[action] \"{}\"", p.topic),
            )
        }))
        .chain(columns.iter().map(|c| {
            (
                &c.source,
                c.align,
                c.max_staleness_ns,
                format!("[columns] \"{}\"", c.name),
            )
        }));
    let show = |a: Align, s: i64| {
        format!(
            "align = \"{}\", max_staleness = {} s",
            if a == Align::AsOf { "asof" } else { "linear" },
            s as f64 / 1e9
        )
    };
    for (src, align, stale, at) in uses {
        match seen.iter().find(|(s, ..)| *s == src) {
            Some((_, a, st, first)) if (*a, *st) != (align, stale) => {
                return Err(format!(
                    "`{src}` is aligned with {} in {first} but with {} in {at}; a topic is aligned one way: give every key of it the same align and max_staleness",
                    show(*a, *st),
                    show(align, stale)
                ))
            }
            Some(_) => {}
            None => seen.push((src, align, stale, at)),
        }
    }
    Ok(())
}

/// The `[people]` topic is read by that section alone (its stream is a list taken as-of), and
/// it is the only source of `observation.people`.
fn people_apart(
    p: &PeopleSpec,
    state: &[VectorPart],
    action: &[VectorPart],
    columns: &[ExtraColumn],
) -> Result<(), String> {
    if let Some(c) = columns.iter().find(|c| c.name == people::COLUMN) {
        return Err(format!(
            "`columns.\"{}\"` and [people] both make `{}`; keep one (the [people] section computes it from a tracker's positions)",
            c.name,
            people::COLUMN
        ));
    }
    let elsewhere = state
        .iter()
        .map(|v| (&v.source, "state"))
        .chain(action.iter().map(|v| (&v.source, "action")))
        .chain(columns.iter().map(|c| (&c.source, "columns")))
        .find(|(s, _)| s.topic() == Some(p.topic.as_str()));
    if let Some((_, section)) = elsewhere {
        return Err(format!(
            "`{}` is the [people] topic and also read in [{section}]; a tracker topic is read by [people] only",
            p.topic
        ));
    }
    Ok(())
}

fn tf_topics(t: &toml::Table, err: &dyn Fn(String) -> MapError) -> Result<Vec<String>, MapError> {
    let shape = || err("`tf` must be a table: [tf] topics = [\"/tf\", \"/tf_static\"]".into());
    let Some(v) = t.get("tf") else {
        return Ok(vec!["/tf".into(), "/tf_static".into()]);
    };
    let table = v.as_table().ok_or_else(shape)?;
    if let Some(k) = table.keys().find(|k| *k != "topics") {
        return Err(err(format!(
            "unknown key `tf.{k}`; [tf] has topics (the tf2_msgs/TFMessage topics, e.g. [\"/tf\", \"/tf_static\"]; names ending in tf_static hold static links)"
        )));
    }
    let topics = table
        .get("topics")
        .and_then(|v| v.as_array())
        .and_then(|a| {
            a.iter()
                .map(|s| s.as_str().map(str::to_string))
                .collect::<Option<Vec<_>>>()
        })
        .filter(|a| !a.is_empty())
        .ok_or_else(shape)?;
    Ok(topics)
}

fn names(
    t: &toml::Table,
    key: &str,
    parts: &[VectorPart],
    err: &dyn Fn(String) -> MapError,
) -> Result<Vec<String>, MapError> {
    let width: usize = parts.iter().map(|p| p.fields.len()).sum();
    match t.get(key) {
        None => Ok(parts
            .iter()
            .flat_map(|p| p.fields.iter().map(move |f| format!("{}:{}", p.topic, f)))
            .collect()),
        Some(toml::Value::Array(a)) => {
            let names: Vec<String> = a
                .iter()
                .map(|s| s.as_str().map(str::to_string))
                .collect::<Option<_>>()
                .ok_or_else(|| err(format!("`{key}` must be a list of names")))?;
            if names.len() != width {
                return Err(err(format!(
                    "`{key}` has {} name(s) but the vector has {width} element(s)",
                    names.len()
                )));
            }
            Ok(names)
        }
        Some(_) => Err(err(format!("`{key}` must be a list of names"))),
    }
}

fn extra_columns(t: &toml::Table, d: Defaults, err: &dyn Fn(String) -> MapError) -> Result<Vec<ExtraColumn>, MapError> {
    let table = match t.get("columns") {
        None => return Ok(Vec::new()),
        Some(toml::Value::Table(c)) => c,
        Some(_) => return Err(err(
            "`columns` must be a table: [columns] \"observation.people\" = { topic = \"/people\", field = \"people\" }"
                .into(),
        )),
    };
    let mut out = Vec::new();
    for (name, v) in table {
        let reserved = ["observation.state", "action"];
        if reserved.contains(&name.as_str())
            || !(name.starts_with("observation.") || EXTRA_COLUMNS.contains(&name.as_str()))
        {
            return Err(err(format!(
                "`columns.\"{name}\"`: extra frame columns are named `observation.<name>` or one of {} (state and action come from [state] and [action])",
                EXTRA_COLUMNS.join(", ")
            )));
        }
        let at = format!("columns.\"{name}\"");
        let shape = || {
            err(format!(
                "`{at}` must be {{ topic = \"/topic\", field = \"path.to.field\" }} (optionally with max_staleness, align and once = true), or a TF lookup {{ topic = \"tf(odom, base_link)\", field = \"translation.x\" }}"
            ))
        };
        let c = v.as_table().ok_or_else(shape)?;
        if c.keys()
            .any(|k| !["topic", "field", "max_staleness", "align", "once"].contains(&k.as_str()))
        {
            return Err(shape());
        }
        let topic = c.get("topic").and_then(|x| x.as_str()).ok_or_else(shape)?;
        let field = c.get("field").and_then(|x| x.as_str()).ok_or_else(shape)?;
        let source = Source::parse(topic).map_err(err)?;
        let field = Expr::parse(field).map_err(|m| err(format!("`{at}`: field `{field}`: {m}")))?;
        if matches!(source, Source::Tf { .. }) {
            check_tf_field(&field, true).map_err(|m| err(format!("`{at}`: {m}")))?;
        }
        let once = match c.get("once") {
            None => false,
            Some(toml::Value::Boolean(b)) => *b,
            Some(_) => return Err(err(format!("`{at}.once` must be true or false"))),
        };
        if once && matches!(source, Source::Tf { .. }) {
            return Err(err(format!(
                "`{at}`: once = true is for a latched topic (a map); a TF lookup changes along the episode"
            )));
        }
        let latched = Defaults {
            max_staleness_ns: LATCHED_STALENESS_NS,
            ..d
        };
        let (align, max_staleness_ns) = settings(c, &at, if once { latched } else { d }).map_err(err)?;
        out.push(ExtraColumn {
            name: name.clone(),
            topic: topic.to_string(),
            source,
            field,
            align,
            max_staleness_ns,
            once,
        });
    }
    Ok(out)
}

fn topic_field(v: &toml::Value, key: &str, err: &dyn Fn(String) -> MapError) -> Result<TopicField, MapError> {
    let shape = || {
        err(format!(
            "`{key}` must be {{ topic = \"/topic\", field = \"path.to.field\" }}"
        ))
    };
    let t = v.as_table().ok_or_else(shape)?;
    if t.keys().any(|k| k != "topic" && k != "field") {
        return Err(shape());
    }
    let topic = t.get("topic").and_then(|x| x.as_str()).ok_or_else(shape)?;
    let field = t.get("field").and_then(|x| x.as_str()).ok_or_else(shape)?;
    Ok(TopicField {
        topic: topic.to_string(),
        field: FieldPath::parse(field).map_err(|m| err(format!("`{key}`: field `{field}`: {m}")))?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = r#"
fps = 10
clock = "log_time"
align = "asof"
max_staleness = 0.25
[state]
"/odom" = ["pose.pose.position.x", "pose.pose.position.y"]
"/imu" = ["angular_velocity.z"]
[action]
"/cmd_vel" = ["linear.x", "angular.z"]
[columns]
"observation.people" = { topic = "/people", field = "people" }
[episode]
split = { topic = "/episode", field = "data" }
label = { topic = "/outcome", field = "data" }
sketch = ["go_red", "go_blue"]
"#;

    #[test]
    fn parses_the_documented_example_in_order() {
        let m = TrajectoryMap::parse(EXAMPLE, Path::new("map.toml")).unwrap();
        assert_eq!(m.fps, 10.0);
        assert_eq!(m.max_staleness_ns, 250_000_000);
        assert_eq!(m.state.len(), 2);
        assert_eq!(m.state[0].topic, "/odom");
        assert_eq!(m.state[1].topic, "/imu");
        assert_eq!(
            m.state_names,
            vec![
                "/odom:pose.pose.position.x",
                "/odom:pose.pose.position.y",
                "/imu:angular_velocity.z"
            ]
        );
        assert_eq!(m.frame_topics(), vec!["/odom", "/imu", "/cmd_vel", "/people"]);
        assert_eq!(
            m.all_topics(),
            vec!["/odom", "/imu", "/cmd_vel", "/people", "/episode", "/outcome"]
        );
        assert!(matches!(m.split, Split::Marker(_)));
        assert_eq!(m.sketch, SketchSource::Fixed(vec!["go_red".into(), "go_blue".into()]));
    }

    #[test]
    fn errors_name_the_key_and_say_what_to_write() {
        let bad = |text: &str| TrajectoryMap::parse(text, Path::new("m.toml")).unwrap_err().to_string();
        assert!(bad("[state]\n\"/a\" = [\"x\"]\n[action]\n\"/b\" = [\"y\"]").contains("missing `fps`"));
        assert!(bad("fps = 10\n[action]\n\"/b\" = [\"y\"]").contains("missing `[state]`"));
        assert!(bad("fps = 0\n").contains("`fps` must be between"));
        let e = bad("fps = 10\nalign = \"cubic\"\n[state]\n\"/a\" = [\"x\"]\n[action]\n\"/b\" = [\"y\"]");
        assert!(e.contains("`align` must be"), "{e}");
        let e = bad("fps = 10\n[state]\n\"/a\" = [\"x[\"]\n[action]\n\"/b\" = [\"y\"]");
        assert!(e.contains("state.\"/a\"") && e.starts_with("m.toml: "), "{e}");
        let e = bad("fps = 10\n[state]\n\"/a\" = [\"x\"]\n[action]\n\"/b\" = [\"y\"]\n[columns]\nfoo = { topic = \"/p\", field = \"x\" }");
        assert!(e.contains("observation.<name>"), "{e}");
        let e = bad("fps = 10\nfsp = 3\n");
        assert!(e.contains("unknown key `fsp`"), "{e}");
    }

    #[test]
    fn a_people_section_adds_its_topic_lookup_and_column_and_stands_alone() {
        let head =
            "fps = 10\n[state]\n\"/odom\" = [\"twist.twist.linear.x\"]\n[action]\n\"/cmd_vel\" = [\"linear.x\"]\n";
        let people = "[people]\ntopic = \"/people\"\nids = \"people[].name\"\nposition = \"people[].position\"\nframe = \"base_link\"\ntracker_frame = \"odom\"\n";
        let m = TrajectoryMap::parse(&format!("{head}{people}"), Path::new("m.toml")).unwrap();
        assert_eq!(m.frame_topics(), vec!["/odom", "/cmd_vel", "/people"]);
        assert_eq!(m.lookups(), vec![("base_link", "odom")]);
        assert_eq!(m.column_names(), vec!["observation.people"]);
        assert!(m.all_topics().contains(&"/tf"), "the lookup reads the TF topics");
        let bad = |text: String| {
            TrajectoryMap::parse(&text, Path::new("m.toml"))
                .unwrap_err()
                .to_string()
        };
        let e = bad(format!(
            "{head}[columns]\n\"observation.people\" = {{ topic = \"/people\", field = \"people\" }}\n{people}"
        ));
        assert!(e.contains("both make `observation.people`"), "{e}");
        let e = bad(format!("{head}{people}").replace("\"/odom\"", "\"/people\""));
        assert!(e.contains("also read in [state]"), "{e}");
        let e = bad(format!("{head}[people]\ntopic = \"/people\"\n"));
        assert!(e.starts_with("m.toml: ") && e.contains("needs `position`"), "{e}");
    }

    #[test]
    fn per_topic_tables_lookups_and_functions() {
        let m = TrajectoryMap::parse(
            r#"
fps = 30
max_staleness = 0.1
[state]
"/odom" = ["pose.pose.position.x", "unwrap(yaw(pose.pose.orientation))"]
"/amcl_pose" = { fields = ["pose.pose.position.x"], max_staleness = 2.0, align = "linear" }
"tf(/odom, base_link)" = ["translation.x", "yaw(rotation)", "rotation.w"]
[action]
"/cmd_vel" = ["linear.x"]
[tf]
topics = ["/robot/tf", "/robot/tf_static"]
"#,
            Path::new("m.toml"),
        )
        .unwrap();
        assert_eq!(m.state.len(), 3);
        assert_eq!(m.state[1].topic, "/amcl_pose", "keys in the order written");
        let amcl = &m.state[1];
        assert_eq!((amcl.align, amcl.max_staleness_ns), (Align::Linear, 2_000_000_000));
        let odom = m.state.iter().find(|p| p.topic == "/odom").unwrap();
        assert_eq!((odom.align, odom.max_staleness_ns), (Align::AsOf, 100_000_000));
        assert_eq!(odom.fields[1].to_string(), "unwrap(yaw(pose.pose.orientation))");
        let tf = m.state.iter().find(|p| p.topic.starts_with("tf(")).unwrap();
        assert_eq!(
            tf.source,
            Source::Tf {
                parent: "odom".into(),
                child: "base_link".into()
            }
        );
        assert!(m
            .state_names
            .contains(&"tf(/odom, base_link):yaw(rotation)".to_string()));
        assert_eq!(m.lookups(), vec![("odom", "base_link")]);
        assert!(m.all_topics().contains(&"/robot/tf_static"));
        assert!(is_static_tf_topic("/robot/tf_static") && !is_static_tf_topic("/tf"));
        assert!(!m.frame_topics().iter().any(|t| t.starts_with("tf(")));
    }

    #[test]
    fn bad_tables_lookups_and_conflicts_are_named() {
        let bad = |state: &str| {
            let text = format!("fps = 10\n[state]\n{state}\n[action]\n\"/cmd_vel\" = [\"linear.x\"]\n");
            TrajectoryMap::parse(&text, Path::new("m.toml"))
                .unwrap_err()
                .to_string()
        };
        let cases = [
            (
                r#""/a" = { fields = ["x"], staleness = 2 }"#,
                "`state.\"/a\".staleness`",
            ),
            (r#""/a" = { max_staleness = 2 }"#, "needs `fields`"),
            (
                r#""/a" = { fields = ["x"], align = "cubic" }"#,
                "`state.\"/a\".align` must be",
            ),
            (r#""/a" = { fields = ["x"], max_staleness = -1 }"#, "non-negative"),
            (r#""tf(odom)" = ["translation.x"]"#, "tf(PARENT, CHILD)"),
            (r#""tf(a, a)" = ["translation.x"]"#, "identity"),
            (
                r#""tf(odom, base_link)" = ["translation.w"]"#,
                "a TF lookup has translation.x",
            ),
            (r#""tf(odom, base_link)" = ["rotation"]"#, "a TF lookup has"),
            (r#""tf(odom, base_link)" = ["yaw(translation)"]"#, "a TF lookup has"),
            (r#""/a" = ["heading(q)"]"#, "unknown function `heading`"),
            (r#""/a" = ['p[name="x"']"#, "expected `]`"),
        ];
        for (state, says) in cases {
            let e = bad(state);
            assert!(e.contains(says) && e.starts_with("m.toml: "), "{state}: {e}");
        }
        let e = TrajectoryMap::parse(
            "fps = 10\n[state]\n\"/a\" = { fields = [\"x\"], max_staleness = 2 }\n[action]\n\"/a\" = [\"y\"]\n",
            Path::new("m.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("`/a` is aligned with") && e.contains("[state]") && e.contains("[action]"),
            "{e}"
        );
        let e = TrajectoryMap::parse(
            "fps = 10\n[state]\n\"/a\" = [\"x\"]\n[action]\n\"/b\" = [\"y\"]\n[tf]\ntopic = \"/tf\"\n",
            Path::new("m.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("unknown key `tf.topic`"), "{e}");
        let e = TrajectoryMap::parse(
            "fps = 10\n[state]\n\"/a\" = [\"x\"]\n[action]\n\"/b\" = [\"y\"]\n[columns]\n\"observation.q\" = { topic = \"tf(a, b)\", field = \"rotation.v\" }\n",
            Path::new("m.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("columns.\"observation.q\"") && e.contains("a TF lookup has"),
            "{e}"
        );
    }
}
