//! The map file: how recordings become trajectories (which topic fields make the state and
//! the action, at what rate, how episodes are split and labelled). README "Trajectories".

use super::fieldpath::FieldPath;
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

/// The fields of one topic that fill part of a vector (state or action), in order.
#[derive(Debug, Clone, PartialEq)]
pub struct VectorPart {
    pub topic: String,
    pub fields: Vec<FieldPath>,
}

/// An extra frames column taken from one topic field (`observation.people`, `subtask_index`).
#[derive(Debug, Clone, PartialEq)]
pub struct ExtraColumn {
    pub name: String,
    pub source: TopicField,
}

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
        let max_staleness = match t.get("max_staleness") {
            None => 2.5 / fps,
            Some(toml::Value::Integer(i)) => *i as f64,
            Some(toml::Value::Float(f)) => *f,
            Some(_) => return Err(err("`max_staleness` must be a number of seconds, e.g. 0.25".into())),
        };
        if !(0.0..1e9).contains(&max_staleness) {
            return Err(err(format!(
                "`max_staleness` must be a non-negative number of seconds, got {max_staleness}"
            )));
        }
        let state = vector_parts(t, "state", &err)?;
        let action = vector_parts(t, "action", &err)?;
        let state_names = names(t, "state_names", &state, &err)?;
        let action_names = names(t, "action_names", &action, &err)?;
        let columns = extra_columns(t, &err)?;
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
            max_staleness_ns: (max_staleness * 1e9).round() as i64,
            state,
            action,
            state_names,
            action_names,
            columns,
            split,
            label,
            sketch,
        })
    }

    /// Every topic the frames are built from (state, action and extra columns), each once,
    /// in the order they first appear.
    pub fn frame_topics(&self) -> Vec<&str> {
        let mut out: Vec<&str> = Vec::new();
        let all = self
            .state
            .iter()
            .chain(&self.action)
            .map(|p| p.topic.as_str())
            .chain(self.columns.iter().map(|c| c.source.topic.as_str()));
        for t in all {
            if !out.contains(&t) {
                out.push(t);
            }
        }
        out
    }

    /// Every topic the map reads, frames and episode markers alike.
    pub fn all_topics(&self) -> Vec<&str> {
        let mut out = self.frame_topics();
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

fn vector_parts(t: &toml::Table, key: &str, err: &dyn Fn(String) -> MapError) -> Result<Vec<VectorPart>, MapError> {
    let example = if key == "state" {
        "[state]\n\"/odom\" = [\"pose.pose.position.x\", \"pose.pose.position.y\"]"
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
    for (topic, fields) in table {
        let list = fields.as_array().filter(|a| !a.is_empty()).ok_or_else(|| {
            err(format!(
                "`{key}.\"{topic}\"` must be a non-empty list of field paths, e.g.\n{example}"
            ))
        })?;
        let mut paths = Vec::new();
        for f in list {
            let s = f.as_str().ok_or_else(|| {
                err(format!(
                    "`{key}.\"{topic}\"`: field paths are strings like \"pose.pose.position.x\""
                ))
            })?;
            paths.push(FieldPath::parse(s).map_err(|m| err(format!("`{key}.\"{topic}\"`: field `{s}`: {m}")))?);
        }
        parts.push(VectorPart {
            topic: topic.clone(),
            fields: paths,
        });
    }
    Ok(parts)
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

fn extra_columns(t: &toml::Table, err: &dyn Fn(String) -> MapError) -> Result<Vec<ExtraColumn>, MapError> {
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
        out.push(ExtraColumn {
            name: name.clone(),
            source: topic_field(v, &format!("columns.\"{name}\""), err)?,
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
}
