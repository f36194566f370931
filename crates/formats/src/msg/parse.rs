//! The `.msg` grammar, small and table-driven:
//!
//! ```text
//! # comment
//! TYPE NAME                 a field (TYPE: primitive, string, string<=N, pkg/Type, Type)
//! TYPE[] NAME  TYPE[N] NAME  TYPE[<=N] NAME      arrays
//! TYPE NAME=VALUE           a constant (not a field)
//! TYPE NAME VALUE           ROS 2: a field with a default value (ignored)
//! ================          then `MSG: pkg/Type` and that type's definition
//! ```

use std::collections::HashMap;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    Ros1,
    Ros2,
}

/// Primitive types, including the two time types (ROS 1 `time`/`duration`, ROS 2
/// `builtin_interfaces/Time`/`Duration`), which decode to nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Prim {
    Bool,
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
    /// ROS 1 `time`: u32 sec, u32 nsec.
    Time1,
    /// ROS 1 `duration`: i32 sec, i32 nsec.
    Duration1,
    /// ROS 2 `builtin_interfaces/Time`: i32 sec, u32 nanosec.
    Time2,
    /// ROS 2 `builtin_interfaces/Duration`: i32 sec, u32 nanosec.
    Duration2,
}

impl Prim {
    /// Size on the wire; also the CDR alignment (time types align as their 4-byte members).
    pub fn size(self) -> usize {
        match self {
            Prim::Bool | Prim::I8 | Prim::U8 => 1,
            Prim::I16 | Prim::U16 => 2,
            Prim::I32 | Prim::U32 | Prim::F32 => 4,
            Prim::I64 | Prim::U64 | Prim::F64 | Prim::Time1 | Prim::Duration1 | Prim::Time2 | Prim::Duration2 => 8,
        }
    }

    pub fn align(self) -> usize {
        match self {
            Prim::Time1 | Prim::Duration1 | Prim::Time2 | Prim::Duration2 => 4,
            p => p.size(),
        }
    }

    pub fn is_byte(self) -> bool {
        matches!(self, Prim::U8 | Prim::I8)
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TypeRef {
    Prim(Prim),
    /// `string` or `string<=N`.
    Str {
        bound: Option<usize>,
    },
    /// A message type, by its normalised full name (`pkg/Type`).
    Msg(String),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArrayKind {
    Scalar,
    Fixed(usize),
    Unbounded,
    Bounded(usize),
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldDef {
    pub name: String,
    pub ty: TypeRef,
    pub array: ArrayKind,
    /// A `uint8`/`char`/`byte` array: raw bytes, stored as Binary.
    pub bytes: bool,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MsgDef {
    pub name: String,
    pub fields: Vec<FieldDef>,
}

/// Resolved message types by normalised name (`pkg/Type`).
#[derive(Debug, Clone, Default)]
pub struct Registry {
    pub types: HashMap<String, MsgDef>,
}

impl Registry {
    pub fn get(&self, name: &str) -> Option<&MsgDef> {
        self.types.get(&normalize_name(name))
    }
}

/// `pkg/msg/Type` → `pkg/Type`.
pub fn normalize_name(name: &str) -> String {
    let parts: Vec<&str> = name.trim().split('/').collect();
    match parts.as_slice() {
        [pkg, "msg", t] | [pkg, "srv", t] | [pkg, "action", t] => format!("{pkg}/{t}"),
        _ => name.trim().to_string(),
    }
}

fn package_of(name: &str) -> &str {
    name.split('/').next().unwrap_or("")
}

fn primitive(dialect: Dialect, name: &str) -> Option<TypeRef> {
    use Prim::*;
    let p = match name {
        "bool" => Bool,
        "int8" => I8,
        "uint8" => U8,
        "int16" => I16,
        "uint16" => U16,
        "int32" => I32,
        "uint32" => U32,
        "int64" => I64,
        "uint64" => U64,
        "float32" => F32,
        "float64" => F64,
        // ROS 1: `byte` is a deprecated int8, `char` a deprecated uint8. ROS 2: `byte` is an
        // octet and `char` an unsigned 8-bit character.
        "byte" => match dialect {
            Dialect::Ros1 => I8,
            Dialect::Ros2 => U8,
        },
        "char" => U8,
        "time" if dialect == Dialect::Ros1 => Time1,
        "duration" if dialect == Dialect::Ros1 => Duration1,
        "string" => return Some(TypeRef::Str { bound: None }),
        _ => return None,
    };
    Some(TypeRef::Prim(p))
}

/// Parse a definition bundle: the root type's text, then `====` separators each followed by
/// `MSG: pkg/Type` and that type's text.
pub fn parse_bundle(dialect: Dialect, root: &str, text: &str) -> Result<Registry, String> {
    let mut sections: Vec<(String, Vec<(usize, &str)>)> = vec![(normalize_name(root), Vec::new())];
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.len() >= 3 && t.chars().all(|c| c == '=') {
            sections.push((String::new(), Vec::new()));
            continue;
        }
        let last = sections.last_mut().expect("at least the root section");
        if last.0.is_empty() {
            if let Some(name) = t.strip_prefix("MSG:") {
                last.0 = normalize_name(name);
                continue;
            }
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            return Err(format!(
                "line {}: expected `MSG: pkg/Type` after a `====` line, found `{t}`",
                i + 1
            ));
        }
        last.1.push((i + 1, line));
    }
    let mut reg = Registry::default();
    for (name, lines) in sections {
        if name.is_empty() {
            continue;
        }
        let def = parse_one(dialect, &name, &lines)?;
        reg.types.entry(name).or_insert(def);
    }
    Ok(reg)
}

fn parse_one(dialect: Dialect, msg: &str, lines: &[(usize, &str)]) -> Result<MsgDef, String> {
    let mut fields = Vec::new();
    for &(no, raw) in lines {
        let err = |m: String| format!("`{msg}` line {no}: {m} (in `{}`)", raw.trim());
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if line == "---" {
            // What rosbag2 stores for a service's event topics (`pkg/srv/Name_Event`): the
            // `.srv` text, not the event message's definition.
            return Err(err(
                "a service or action definition (`---` between request and response), not a message's; \
                 lfdpipe decodes messages only"
                    .into(),
            ));
        }
        let (type_text, rest) = split_ws(line).ok_or_else(|| err("expected `TYPE NAME`".into()))?;
        let rest = rest.trim_start();
        // A constant: NAME=VALUE (a string constant's value runs to the end of the line).
        let name_end = rest
            .find(|c: char| c.is_whitespace() || c == '=' || c == '#')
            .unwrap_or(rest.len());
        let name = &rest[..name_end];
        let after = rest[name_end..].trim_start();
        if after.starts_with('=') {
            continue;
        }
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(err(format!("`{name}` is not a field name")));
        }
        // Anything else after the name is a ROS 2 default value or a comment: not part of the layout.
        let (base, array) = parse_array(type_text).map_err(&err)?;
        let ty = resolve_type(dialect, msg, base).map_err(&err)?;
        let bytes = array != ArrayKind::Scalar
            && matches!(ty, TypeRef::Prim(p) if p == Prim::U8 || (p == Prim::I8 && base == "byte"));
        fields.push(FieldDef {
            name: name.to_string(),
            ty,
            array,
            bytes,
        });
    }
    Ok(MsgDef {
        name: msg.to_string(),
        fields,
    })
}

fn split_ws(s: &str) -> Option<(&str, &str)> {
    let i = s.find(char::is_whitespace)?;
    Some((&s[..i], &s[i..]))
}

fn parse_array(t: &str) -> Result<(&str, ArrayKind), String> {
    let Some(open) = t.find('[') else {
        return Ok((t, ArrayKind::Scalar));
    };
    let inner = t[open + 1..]
        .strip_suffix(']')
        .ok_or_else(|| format!("unclosed `[` in type `{t}`"))?;
    let base = &t[..open];
    let kind = if inner.is_empty() {
        ArrayKind::Unbounded
    } else if let Some(n) = inner.strip_prefix("<=") {
        ArrayKind::Bounded(n.trim().parse().map_err(|_| format!("bad array bound in `{t}`"))?)
    } else {
        ArrayKind::Fixed(inner.trim().parse().map_err(|_| format!("bad array size in `{t}`"))?)
    };
    Ok((base, kind))
}

fn resolve_type(dialect: Dialect, msg: &str, base: &str) -> Result<TypeRef, String> {
    if let Some(bound) = base.strip_prefix("string<=") {
        return Ok(TypeRef::Str {
            bound: Some(bound.parse().map_err(|_| format!("bad string bound in `{base}`"))?),
        });
    }
    if base == "wstring" || base.starts_with("wstring<=") {
        return Err("wstring is not supported".into());
    }
    if let Some(p) = primitive(dialect, base) {
        return Ok(p);
    }
    let full = if base.contains('/') {
        normalize_name(base)
    } else if base == "Header" && dialect == Dialect::Ros1 {
        "std_msgs/Header".to_string()
    } else {
        format!("{}/{base}", package_of(msg))
    };
    Ok(match full.as_str() {
        "builtin_interfaces/Time" => TypeRef::Prim(Prim::Time2),
        "builtin_interfaces/Duration" => TypeRef::Prim(Prim::Duration2),
        _ => TypeRef::Msg(full),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const ODOM: &str = "\
# comment
std_msgs/Header header
string child_frame_id
geometry_msgs/PoseWithCovariance pose
================================================================================
MSG: std_msgs/Header
uint32 seq
time stamp
string frame_id
================================================================================
MSG: geometry_msgs/PoseWithCovariance
Pose pose
float64[36] covariance
================================================================================
MSG: geometry_msgs/Pose
Point position
";

    #[test]
    fn parses_a_ros1_bundle_with_dependencies() {
        let reg = parse_bundle(Dialect::Ros1, "nav_msgs/Odometry", ODOM).unwrap();
        let odom = reg.get("nav_msgs/Odometry").unwrap();
        assert_eq!(odom.fields.len(), 3);
        assert_eq!(odom.fields[0].ty, TypeRef::Msg("std_msgs/Header".into()));
        let pwc = reg.get("geometry_msgs/PoseWithCovariance").unwrap();
        assert_eq!(pwc.fields[0].ty, TypeRef::Msg("geometry_msgs/Pose".into()));
        assert_eq!(pwc.fields[1].array, ArrayKind::Fixed(36));
        assert_eq!(
            reg.get("std_msgs/Header").unwrap().fields[1].ty,
            TypeRef::Prim(Prim::Time1)
        );
    }

    #[test]
    fn constants_defaults_bounds_and_bytes() {
        let text = "\
int32 A=1
string S=hello # not a comment
uint8[] data
char[4] code
byte b
int32 x 5
int32[<=3] small [1, 2]
string<=10 name
builtin_interfaces/Time stamp
Other o
";
        let reg = parse_bundle(Dialect::Ros2, "p/msg/T", text).unwrap();
        let t = reg.get("p/T").unwrap();
        let names: Vec<&str> = t.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["data", "code", "b", "x", "small", "name", "stamp", "o"]);
        assert!(t.fields[0].bytes && t.fields[1].bytes);
        assert_eq!(t.fields[2].ty, TypeRef::Prim(Prim::U8));
        assert_eq!(t.fields[4].array, ArrayKind::Bounded(3));
        assert_eq!(t.fields[5].ty, TypeRef::Str { bound: Some(10) });
        assert_eq!(t.fields[6].ty, TypeRef::Prim(Prim::Time2));
        assert_eq!(t.fields[7].ty, TypeRef::Msg("p/Other".into()));
    }

    #[test]
    fn malformed_lines_are_errors_not_panics() {
        for bad in [
            "int32",
            "int32[ x",
            "int32[x] y",
            "int32 9bad-name",
            "===\nnot a header",
            "string<=q s",
        ] {
            assert!(parse_bundle(Dialect::Ros1, "a/B", bad).is_err(), "{bad}");
        }
        let e = parse_bundle(Dialect::Ros2, "a/srv/B_Event", "int64 a\n---\nint64 sum").unwrap_err();
        assert!(e.contains("service"), "{e}");
    }

    #[test]
    fn an_empty_definition_is_a_type_without_fields() {
        let reg = parse_bundle(Dialect::Ros2, "test_msgs/msg/Empty", "").unwrap();
        assert!(reg.get("test_msgs/Empty").unwrap().fields.is_empty());
    }
}
