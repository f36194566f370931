//! The map file's `[people]` section: which tracker topic and fields make the
//! `observation.people` column, in which frame, and who the primary person is. README
//! "[people]".
//!
//! ```toml
//! [people]
//! topic = "/people"                    # people_msgs/People
//! ids = "people[].name"
//! position = "people[].position"
//! velocity = "people[].velocity"       # optional: else rates from the tracks
//! frame = "base_link"                  # optional: the robot frame, checked against header.frame_id
//! tracker_frame = "odom"               # optional: positions in another frame, via tf(frame, tracker_frame)
//! primary = "nearest"                  # or { id = "alice" }
//! max_staleness = 0.3                  # optional
//! ```
//!
//! A message without ids (geometry_msgs/PoseArray: `position = "poses[].position"`) needs
//! `associate = "nearest"` and `gate` (m).

use crate::trajectory::fieldpath::{FieldPath, Step};

/// Who is flagged primary in each episode.
#[derive(Debug, Clone, PartialEq)]
pub enum Primary {
    /// The person nearest the robot at the episode's first frame (the first frame with
    /// anybody), followed by id for the rest of the episode.
    Nearest,
    /// The person with this id, wherever tracked.
    Id(String),
}

/// The `[people]` section, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct PeopleSpec {
    pub topic: String,
    /// The array of people in the message (`people`, `tracks`, `poses`).
    pub array: FieldPath,
    /// Within one element: its id, position (a point: x, y) and velocity (x, y).
    pub ids: Option<FieldPath>,
    pub position: FieldPath,
    pub velocity: Option<FieldPath>,
    /// The robot frame; when given, every message's header.frame_id is checked.
    pub frame: Option<String>,
    /// The frame the positions are in, when not the robot frame (a TF lookup).
    pub tracker_frame: Option<String>,
    pub primary: Primary,
    /// For messages without ids: detections are matched to the previous message's within
    /// this distance (m).
    pub gate: Option<f64>,
    pub max_staleness_ns: i64,
}

const KEYS: &[&str] = &[
    "topic",
    "ids",
    "position",
    "velocity",
    "frame",
    "tracker_frame",
    "primary",
    "associate",
    "gate",
    "max_staleness",
];

const EXAMPLE: &str =
    "[people]\ntopic = \"/people\"\nids = \"people[].name\"\nposition = \"people[].position\"\nprimary = \"nearest\"";

/// An element path `ARRAY[].FIELD…`: the array and the path within one element.
fn element_path(key: &str, text: &str) -> Result<(FieldPath, FieldPath), String> {
    let (array, inner) = text.split_once("[].").ok_or_else(|| {
        format!("`people.{key} = \"{text}\"`: write the array of people, `[]`, then the field in one person, e.g. \"people[].position\" or \"tracks[].pose.pose.position\"")
    })?;
    let array = FieldPath::parse(array).map_err(|e| format!("`people.{key}`: `{array}`: {e}"))?;
    let inner = FieldPath::parse(inner).map_err(|e| format!("`people.{key}`: `{inner}`: {e}"))?;
    if array.selects() || !inner.steps.iter().all(|s| matches!(s, Step::Field(_))) {
        return Err(format!(
            "`people.{key} = \"{text}\"`: the array and the field in it are plain names (no [index] or [field=\"value\"])"
        ));
    }
    Ok((array, inner))
}

fn frame_name(v: &toml::Value, key: &str) -> Result<String, String> {
    let name = v
        .as_str()
        .map(|s| crate::trajectory::fieldpath::normalize_name(s.trim()).to_string())
        .filter(|s| !s.is_empty() && !s.contains([',', '(', ')', ' ']))
        .ok_or_else(|| format!("`people.{key}` must be a frame name, e.g. \"base_link\""))?;
    Ok(name)
}

impl PeopleSpec {
    /// Check the `[people]` table; `max_staleness_ns` is the map's default.
    // Long by design: one validation pass over the section's keys, each a short block.
    #[allow(clippy::too_many_lines)]
    pub fn from_value(v: &toml::Value, max_staleness_ns: i64) -> Result<PeopleSpec, String> {
        let t = v
            .as_table()
            .ok_or_else(|| format!("`people` must be a table:\n{EXAMPLE}"))?;
        if let Some(k) = t.keys().find(|k| !KEYS.contains(&k.as_str())) {
            return Err(format!("unknown key `people.{k}`; [people] has {}", KEYS.join(", ")));
        }
        let text = |key: &str| -> Result<Option<&str>, String> {
            match t.get(key) {
                None => Ok(None),
                Some(toml::Value::String(s)) => Ok(Some(s)),
                Some(_) => Err(format!("`people.{key}` must be a string")),
            }
        };
        let topic = text("topic")?
            .ok_or_else(|| format!("[people] needs `topic`, the tracker's topic, e.g.\n{EXAMPLE}"))?
            .to_string();
        let position = text("position")?.ok_or_else(|| {
            "[people] needs `position`, the people's positions, e.g. \"people[].position\" (people_msgs/People) or \"poses[].position\" (geometry_msgs/PoseArray)".to_string()
        })?;
        let (array, position) = element_path("position", position)?;
        let same_array = |key: &str| -> Result<Option<FieldPath>, String> {
            let Some(s) = text(key)? else { return Ok(None) };
            let (a, inner) = element_path(key, s)?;
            if a != array {
                return Err(format!(
                    "`people.{key} = \"{s}\"` is in the array `{a}`, `people.position` in `{array}`: every field of [people] is in the same array of people"
                ));
            }
            Ok(Some(inner))
        };
        let ids = same_array("ids")?;
        let velocity = same_array("velocity")?;
        let frame = t.get("frame").map(|v| frame_name(v, "frame")).transpose()?;
        let tracker_frame = t
            .get("tracker_frame")
            .map(|v| frame_name(v, "tracker_frame"))
            .transpose()?;
        match (&frame, &tracker_frame) {
            (None, Some(_)) => {
                return Err(
                    "`people.tracker_frame` needs `people.frame`, the robot frame the positions are looked up in (tf(frame, tracker_frame)), e.g. frame = \"base_link\"".into(),
                )
            }
            (Some(f), Some(tf)) if f == tf => {
                return Err(format!(
                    "`people.tracker_frame = \"{tf}\"` is the robot frame itself; leave tracker_frame out"
                ))
            }
            _ => {}
        }
        if tracker_frame.is_some() && velocity.is_some() {
            return Err(
                "`people.velocity` with `people.tracker_frame`: a velocity in the tracker's frame is the person's own, and ρ̇, φ̇ are rates relative to the moving robot; leave `velocity` out (the rates then come from the tracks, looked up in the robot frame)".into(),
            );
        }
        let gate = match (t.get("associate"), ids.is_some()) {
            (None, true) => {
                if t.contains_key("gate") {
                    return Err("`people.gate` is for messages without ids (with associate = \"nearest\"); the tracker names its people by `people.ids`".into());
                }
                None
            }
            (None, false) => {
                return Err(format!(
                    "[people] needs `ids`, the field naming each tracked person (e.g. \"{array}[].name\", \"{array}[].track_id\"); a message without ids (geometry_msgs/PoseArray) needs associate = \"nearest\" and gate = METRES, which match each message's detections to the previous message's"
                ))
            }
            (Some(_), true) => {
                return Err("`people.associate` is for messages without ids; [people] has `ids`: leave associate out, or ids".into())
            }
            (Some(toml::Value::String(s)), false) if s == "nearest" => {
                let g = match t.get("gate") {
                    Some(toml::Value::Float(f)) => *f,
                    Some(toml::Value::Integer(i)) => *i as f64,
                    Some(_) => return Err("`people.gate` must be a distance in metres, e.g. gate = 1.0".into()),
                    None => return Err("associate = \"nearest\" needs `people.gate`, the farthest (m) a person moves between two tracker messages, e.g. gate = 1.0".into()),
                };
                if !(g.is_finite() && g > 0.0) {
                    return Err(format!("`people.gate` must be a positive distance in metres, got {g}"));
                }
                Some(g)
            }
            (Some(_), false) => return Err("`people.associate` must be \"nearest\" (with gate = METRES)".into()),
        };
        let primary = match t.get("primary") {
            None => Primary::Nearest,
            Some(toml::Value::String(s)) if s == "nearest" => Primary::Nearest,
            Some(toml::Value::Table(p)) if p.len() == 1 && p.get("id").is_some_and(|i| i.is_str() || i.is_integer()) => {
                if gate.is_some() {
                    return Err("`people.primary = { id = … }`: the ids of associated detections are only numbers in order of appearance; use primary = \"nearest\"".into());
                }
                let id = &p["id"];
                Primary::Id(id.as_str().map_or_else(|| id.to_string(), str::to_string))
            }
            Some(_) => {
                return Err("`people.primary` must be \"nearest\" (the person nearest the robot at the episode's start) or { id = \"alice\" }".into())
            }
        };
        let max_staleness_ns = match t.get("max_staleness") {
            None => max_staleness_ns,
            Some(v) => crate::trajectory::map::staleness(v, "people.max_staleness")?,
        };
        Ok(PeopleSpec {
            topic,
            array,
            ids,
            position,
            velocity,
            frame,
            tracker_frame,
            primary,
            gate,
            max_staleness_ns,
        })
    }

    /// The TF lookup the positions need, if any: (robot frame, tracker frame).
    pub fn lookup(&self) -> Option<(&str, &str)> {
        Some((self.frame.as_deref()?, self.tracker_frame.as_deref()?))
    }

    /// The paths read from each message: the array, and the header's frame id when checked.
    pub fn paths(&self) -> Vec<FieldPath> {
        let mut out = vec![self.array.clone()];
        if self.frame.is_some() {
            out.push(frame_id_path());
        }
        out
    }

    /// An element path as written in the map.
    pub fn written(&self, inner: &FieldPath) -> String {
        format!("{}[].{inner}", self.array)
    }
}

pub fn frame_id_path() -> FieldPath {
    FieldPath {
        steps: vec![Step::Field("header".into()), Step::Field("frame_id".into())],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<PeopleSpec, String> {
        let t: toml::Table = toml::from_str(text).unwrap();
        PeopleSpec::from_value(&t["people"], 250_000_000)
    }

    #[test]
    fn reads_a_tracker_with_ids_and_a_pose_array_with_association() {
        let p = parse(
            "[people]\ntopic = \"/people\"\nids = \"people[].name\"\nposition = \"people[].position\"\nvelocity = \"people[].velocity\"\nframe = \"/base_link\"\nprimary = { id = \"alice\" }\n",
        )
        .unwrap();
        assert_eq!(p.array.to_string(), "people");
        assert_eq!(p.ids.as_ref().unwrap().to_string(), "name");
        assert_eq!(p.velocity.as_ref().unwrap().to_string(), "velocity");
        assert_eq!(p.frame.as_deref(), Some("base_link"));
        assert_eq!(p.primary, Primary::Id("alice".into()));
        assert_eq!(p.lookup(), None);
        assert_eq!(p.max_staleness_ns, 250_000_000);
        assert_eq!(p.paths().len(), 2);
        let p = parse(
            "[people]\ntopic = \"/tracks\"\nids = \"tracks[].track_id\"\nposition = \"tracks[].pose.pose.position\"\nframe = \"base_link\"\ntracker_frame = \"odom\"\nprimary = { id = 7 }\nmax_staleness = 0.5\n",
        )
        .unwrap();
        assert_eq!(p.position.to_string(), "pose.pose.position");
        assert_eq!(p.lookup(), Some(("base_link", "odom")));
        assert_eq!(p.primary, Primary::Id("7".into()));
        assert_eq!(p.max_staleness_ns, 500_000_000);
        let p =
            parse("[people]\ntopic = \"/poses\"\nposition = \"poses[].position\"\nassociate = \"nearest\"\ngate = 1\n")
                .unwrap();
        assert_eq!((p.gate, p.ids, p.primary), (Some(1.0), None, Primary::Nearest));
    }

    #[test]
    fn mistakes_name_the_key_and_say_what_to_write() {
        let cases = [
            ("position = \"people[].position\"", "needs `topic`"),
            ("topic = \"/p\"\nids = \"people[].name\"", "needs `position`"),
            ("topic = \"/p\"\nposition = \"people.position\"\nids = \"people[].name\"", "`[]`"),
            ("topic = \"/p\"\nposition = \"people[].position\"\nids = \"tracks[].name\"", "same array"),
            ("topic = \"/p\"\nposition = \"poses[].position\"", "associate = \"nearest\""),
            ("topic = \"/p\"\nposition = \"poses[].position\"\nassociate = \"nearest\"", "needs `people.gate`"),
            ("topic = \"/p\"\nposition = \"poses[].position\"\nassociate = \"closest\"\ngate = 1.0", "must be \"nearest\""),
            ("topic = \"/p\"\nposition = \"poses[].position\"\nassociate = \"nearest\"\ngate = -1.0", "positive"),
            ("topic = \"/p\"\nposition = \"poses[].position\"\nassociate = \"nearest\"\ngate = 1.0\nprimary = { id = \"a\" }", "primary = \"nearest\""),
            ("topic = \"/p\"\nposition = \"people[].position\"\nids = \"people[].name\"\nassociate = \"nearest\"", "leave associate out"),
            ("topic = \"/p\"\nposition = \"people[].position\"\nids = \"people[].name\"\ntracker_frame = \"odom\"", "needs `people.frame`"),
            ("topic = \"/p\"\nposition = \"people[].position\"\nids = \"people[].name\"\nvelocity = \"people[].velocity\"\nframe = \"base_link\"\ntracker_frame = \"odom\"", "leave `velocity` out"),
            ("topic = \"/p\"\nposition = \"people[].position\"\nids = \"people[].name\"\nprimary = \"first\"", "`people.primary` must be"),
            ("topic = \"/p\"\nposition = \"people[].position\"\nids = \"people[].name\"\nprimry = \"nearest\"", "unknown key `people.primry`"),
            ("topic = \"/p\"\nposition = \"people[2].position\"\nids = \"people[].name\"", "`[]`"),
        ];
        for (body, says) in cases {
            let e = parse(&format!("[people]\n{body}\n")).unwrap_err();
            assert!(e.contains(says), "{body}: {e}");
        }
    }
}
