//! Every message type the recording writers know, in one place: the standard ROS types we write
//! and lfdpipe's own (`lfdpipe_msgs`). Each type has its ROS 1 and ROS 2 field lists (they
//! differ only where the ROS versions do: `std_msgs/Header` and time). From these the writers
//! build the definition bundles recordings carry (`====…` / `MSG: pkg/Type`, as `rosbag record`
//! and `ros2 bag record` write them) and the ROS 1 md5sums.
//!
//! # lfdpipe_msgs
//!
//! ```text
//! lfdpipe_msgs/Landmarks   std_msgs/Header header
//!                          float64[8] relative     agent − landmark i, flattened (x0, y0, …, x3, y3)
//!                          float64[8] absolute     landmark positions, flattened the same way
//! lfdpipe_msgs/SubTask     std_msgs/Header header
//!                          uint8 index             position in the sketch (ground truth)
//!                          string name             the sub-task's name, e.g. landmark_3
//! lfdpipe_msgs/Sketch      string[] subtasks       the task: sub-task names in order
//! lfdpipe_msgs/GridState   std_msgs/Header header
//!                          uint32 index            IRLF gridworld state index
//!                          float64[5] vars         (rx, ry, ox, oy, dir)
//! lfdpipe_msgs/FactoryState std_msgs/Header header
//!                          uint32 index            Factory state index
//!                          float64[9] vars         the nine binary variables, in index order
//! lfdpipe_msgs/DiscreteAction std_msgs/Header header
//!                          uint32 index            action index
//!                          string name             its name
//! lfdpipe_msgs/Disc       float64 x, float64 y    a round obstacle's centre (m)
//!                          float64 radius          and radius (m)
//! lfdpipe_msgs/DiscObstacles std_msgs/Header header
//!                          float64[4] bounds       the room: x0, y0, x1, y1 (m)
//!                          float64 clearance       the robot's radius (m)
//!                          Disc[] discs            the obstacles
//! lfdpipe_msgs/Person      float32 rho             range, m (robot frame: x forward, y left)
//!                          float32 phi             bearing, rad, counter-clockwise from the heading
//!                          float32 rho_dot         range rate, m/s
//!                          float32 phi_dot         bearing rate, rad/s
//!                          bool primary            the pilot's primary interaction target
//! lfdpipe_msgs/People      std_msgs/Header header
//!                          lfdpipe_msgs/Person[] people   the tracks of one perception step
//! ```
//!
//! Adding a type: one entry in `DEFS`, with both field lists; the unit tests check that every
//! type resolves and (for the standard ones) that its ROS 1 md5sum is the official one.

use md5::{Digest, Md5};

/// One message type. Field lists are `.msg` text: `type name` per line, constants as
/// `type NAME=value`. An empty list means the type does not exist in that ROS version.
pub struct MsgDef {
    /// `pkg/Type`.
    pub name: &'static str,
    pub ros1: &'static str,
    pub ros2: &'static str,
}

const DEFS: &[MsgDef] = &[
    MsgDef {
        name: "builtin_interfaces/Time",
        ros1: "",
        ros2: "int32 sec\nuint32 nanosec",
    },
    MsgDef {
        name: "std_msgs/Header",
        ros1: "uint32 seq\ntime stamp\nstring frame_id",
        ros2: "builtin_interfaces/Time stamp\nstring frame_id",
    },
    MsgDef {
        name: "std_msgs/String",
        ros1: "string data",
        ros2: "string data",
    },
    MsgDef {
        name: "geometry_msgs/Point",
        ros1: "float64 x\nfloat64 y\nfloat64 z",
        ros2: "float64 x\nfloat64 y\nfloat64 z",
    },
    MsgDef {
        name: "geometry_msgs/Quaternion",
        ros1: "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
        ros2: "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    },
    MsgDef {
        name: "geometry_msgs/Vector3",
        ros1: "float64 x\nfloat64 y\nfloat64 z",
        ros2: "float64 x\nfloat64 y\nfloat64 z",
    },
    MsgDef {
        name: "geometry_msgs/Pose",
        ros1: "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
        ros2: "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
    },
    MsgDef {
        name: "geometry_msgs/PoseStamped",
        ros1: "std_msgs/Header header\ngeometry_msgs/Pose pose",
        ros2: "std_msgs/Header header\ngeometry_msgs/Pose pose",
    },
    MsgDef {
        name: "geometry_msgs/PoseArray",
        ros1: "std_msgs/Header header\ngeometry_msgs/Pose[] poses",
        ros2: "std_msgs/Header header\ngeometry_msgs/Pose[] poses",
    },
    MsgDef {
        name: "geometry_msgs/Pose2D",
        ros1: "float64 x\nfloat64 y\nfloat64 theta",
        ros2: "float64 x\nfloat64 y\nfloat64 theta",
    },
    MsgDef {
        name: "geometry_msgs/Twist",
        ros1: "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
        ros2: "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
    },
    MsgDef {
        name: "lfdpipe_msgs/Landmarks",
        ros1: "std_msgs/Header header\nfloat64[8] relative\nfloat64[8] absolute",
        ros2: "std_msgs/Header header\nfloat64[8] relative\nfloat64[8] absolute",
    },
    MsgDef {
        name: "lfdpipe_msgs/SubTask",
        ros1: "std_msgs/Header header\nuint8 index\nstring name",
        ros2: "std_msgs/Header header\nuint8 index\nstring name",
    },
    MsgDef {
        name: "lfdpipe_msgs/Sketch",
        ros1: "string[] subtasks",
        ros2: "string[] subtasks",
    },
    MsgDef {
        name: "lfdpipe_msgs/GridState",
        ros1: "std_msgs/Header header\nuint32 index\nfloat64[5] vars",
        ros2: "std_msgs/Header header\nuint32 index\nfloat64[5] vars",
    },
    MsgDef {
        name: "lfdpipe_msgs/FactoryState",
        ros1: "std_msgs/Header header\nuint32 index\nfloat64[9] vars",
        ros2: "std_msgs/Header header\nuint32 index\nfloat64[9] vars",
    },
    MsgDef {
        name: "lfdpipe_msgs/DiscreteAction",
        ros1: "std_msgs/Header header\nuint32 index\nstring name",
        ros2: "std_msgs/Header header\nuint32 index\nstring name",
    },
    MsgDef {
        name: "lfdpipe_msgs/Disc",
        ros1: "float64 x\nfloat64 y\nfloat64 radius",
        ros2: "float64 x\nfloat64 y\nfloat64 radius",
    },
    MsgDef {
        name: "lfdpipe_msgs/DiscObstacles",
        ros1: "std_msgs/Header header\nfloat64[4] bounds\nfloat64 clearance\nlfdpipe_msgs/Disc[] discs",
        ros2: "std_msgs/Header header\nfloat64[4] bounds\nfloat64 clearance\nlfdpipe_msgs/Disc[] discs",
    },
    MsgDef {
        name: "lfdpipe_msgs/Person",
        ros1: "float32 rho\nfloat32 phi\nfloat32 rho_dot\nfloat32 phi_dot\nbool primary",
        ros2: "float32 rho\nfloat32 phi\nfloat32 rho_dot\nfloat32 phi_dot\nbool primary",
    },
    MsgDef {
        name: "lfdpipe_msgs/People",
        ros1: "std_msgs/Header header\nlfdpipe_msgs/Person[] people",
        ros2: "std_msgs/Header header\nlfdpipe_msgs/Person[] people",
    },
];

/// Which ROS a definition or serialization is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    Ros1,
    Ros2,
}

const BUILTINS: &[&str] = &[
    "bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "float32",
    "float64", "string", "time", "duration",
];

const SEPARATOR: &str = "================================================================================";

fn lookup(name: &str, dialect: Dialect) -> Result<&'static str, String> {
    let def = DEFS
        .iter()
        .find(|d| d.name == name)
        .ok_or_else(|| format!("no message type `{name}` is known to the recording writers"))?;
    let text = match dialect {
        Dialect::Ros1 => def.ros1,
        Dialect::Ros2 => def.ros2,
    };
    if text.is_empty() {
        return Err(format!("`{name}` has no {dialect:?} definition"));
    }
    Ok(text)
}

/// `pkg/Type` → `pkg/msg/Type`, the ROS 2 spelling of a type name.
pub fn ros2_name(name: &str) -> String {
    match name.split_once('/') {
        Some((pkg, ty)) => format!("{pkg}/msg/{ty}"),
        None => name.to_string(),
    }
}

/// A field line's parts: (type with any array suffix, base type, name), or None for a
/// constant, comment or blank line.
fn field(line: &str) -> Option<(&str, &str, &str)> {
    let line = line.split('#').next().unwrap_or("").trim();
    if line.is_empty() || line.contains('=') {
        return None;
    }
    let mut parts = line.split_whitespace();
    let ty = parts.next()?;
    let name = parts.next()?;
    let base = ty.split('[').next().unwrap_or(ty);
    Some((ty, base, name))
}

/// The message type a field's base type names, or None for a builtin.
fn nested(base: &str, pkg: &str) -> Option<String> {
    if BUILTINS.contains(&base) {
        None
    } else if base.contains('/') {
        Some(base.to_string())
    } else if base == "Header" {
        Some("std_msgs/Header".into())
    } else {
        Some(format!("{pkg}/{base}"))
    }
}

fn package(name: &str) -> &str {
    name.split('/').next().unwrap_or("")
}

/// The types `name` depends on, depth first in field order, each once.
fn dependencies(name: &str, dialect: Dialect, out: &mut Vec<String>) -> Result<(), String> {
    for line in lookup(name, dialect)?.lines() {
        if let Some(dep) = field(line).and_then(|(_, base, _)| nested(base, package(name))) {
            if !out.contains(&dep) {
                out.push(dep.clone());
                dependencies(&dep, dialect, out)?;
            }
        }
    }
    Ok(())
}

/// The full definition text of `name` as a recording carries it: its own fields, then each
/// dependency after a `====` line and `MSG: pkg/Type`.
pub fn definition_bundle(name: &str, dialect: Dialect) -> Result<String, String> {
    let mut text = lookup(name, dialect)?.to_string();
    let mut deps = Vec::new();
    dependencies(name, dialect, &mut deps)?;
    for dep in deps {
        text.push_str(&format!("\n{SEPARATOR}\nMSG: {dep}\n{}", lookup(&dep, dialect)?));
    }
    text.push('\n');
    Ok(text)
}

/// The ROS 1 md5sum of `name` (genmsg's algorithm): the md5 of its constants, then its fields,
/// one per line, a nested type replaced by its own md5sum (without array suffix).
pub fn ros1_md5(name: &str) -> Result<String, String> {
    let text = lookup(name, Dialect::Ros1)?;
    let mut constants = Vec::new();
    let mut fields = Vec::new();
    for line in text.lines() {
        let clean = line.split('#').next().unwrap_or("").trim();
        if clean.is_empty() {
            continue;
        }
        if let Some((ty, value)) = clean.split_once('=') {
            let mut parts = ty.split_whitespace();
            let (Some(t), Some(n)) = (parts.next(), parts.next()) else {
                return Err(format!("`{name}`: bad constant `{line}`"));
            };
            constants.push(format!("{t} {n}={}", value.trim()));
        } else if let Some((ty, base, field_name)) = field(clean) {
            match nested(base, package(name)) {
                Some(dep) => fields.push(format!("{} {field_name}", ros1_md5(&dep)?)),
                None => fields.push(format!("{ty} {field_name}")),
            }
        }
    }
    constants.extend(fields);
    Ok(format!("{:x}", Md5::digest(constants.join("\n").as_bytes())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standard_ros1_md5sums_are_the_official_ones() {
        for (name, md5) in [
            ("std_msgs/Header", "2176decaecbce78abc3b96ef049fabed"),
            ("std_msgs/String", "992ce8a1687cec8c8bd883ec73ca41d1"),
            ("geometry_msgs/Twist", "9f195f881246fdfa2798d1d3eebca84a"),
            ("geometry_msgs/Vector3", "4a842b65f413084dc2b10fb484ea7f17"),
            ("geometry_msgs/Pose", "e45d45a5a1ce597b249e23fb30fc871f"),
            ("geometry_msgs/PoseStamped", "d3812c3cbc69362b77dc0b19b345f8f5"),
            ("geometry_msgs/PoseArray", "916c28c5764443f268b296bb671b9d97"),
            ("geometry_msgs/Pose2D", "938fa65709584ad8e77d238529be13b8"),
        ] {
            assert_eq!(ros1_md5(name).unwrap(), md5, "{name}");
        }
    }

    #[test]
    fn every_type_resolves_in_both_dialects() {
        for d in DEFS {
            for dialect in [Dialect::Ros1, Dialect::Ros2] {
                let text = match dialect {
                    Dialect::Ros1 => d.ros1,
                    Dialect::Ros2 => d.ros2,
                };
                if !text.is_empty() {
                    definition_bundle(d.name, dialect).unwrap_or_else(|e| panic!("{}: {e}", d.name));
                }
            }
        }
    }

    #[test]
    fn bundles_list_each_dependency_once() {
        let b = definition_bundle("geometry_msgs/PoseStamped", Dialect::Ros2).unwrap();
        assert!(b.starts_with("std_msgs/Header header\ngeometry_msgs/Pose pose\n===="));
        for dep in [
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
        ] {
            assert_eq!(b.matches(&format!("MSG: {dep}\n")).count(), 1, "{dep}");
        }
        let b1 = definition_bundle("geometry_msgs/PoseStamped", Dialect::Ros1).unwrap();
        assert!(b1.contains("MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id"));
        assert!(!b1.contains("builtin_interfaces"));
    }

    #[test]
    fn unknown_types_are_named() {
        assert!(ros1_md5("nope/Nope").unwrap_err().contains("nope/Nope"));
        assert!(definition_bundle("builtin_interfaces/Time", Dialect::Ros1).is_err());
        assert_eq!(ros2_name("std_msgs/String"), "std_msgs/msg/String");
    }
}
