//! Field expressions of a map: a field path, or a function of one: `yaw(F)`, `pitch(F)`,
//! `roll(F)` of a quaternion field F (tf2's convention, R = Rz(yaw)·Ry(pitch)·Rx(roll)), and
//! `unwrap(…)` of an angle, unwrapped along each episode's frames.

use super::fieldpath::FieldPath;
use std::fmt;

/// What is taken of the field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Func {
    /// The field's number as it is.
    Value,
    Yaw,
    Pitch,
    Roll,
}

impl Func {
    pub fn name(self) -> &'static str {
        match self {
            Func::Value => "",
            Func::Yaw => "yaw",
            Func::Pitch => "pitch",
            Func::Roll => "roll",
        }
    }

    /// Index in (yaw, pitch, roll), for the angle functions.
    pub fn angle(self) -> Option<usize> {
        match self {
            Func::Value => None,
            Func::Yaw => Some(0),
            Func::Pitch => Some(1),
            Func::Roll => Some(2),
        }
    }
}

/// A number per sample: `F`, `yaw(F)`, `unwrap(yaw(F))`, `unwrap(F)`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Expr {
    pub func: Func,
    pub path: FieldPath,
    /// Unwrapped along the episode's frames (as numpy.unwrap).
    pub unwrap: bool,
}

impl fmt::Display for Expr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let inner = match self.func {
            Func::Value => self.path.to_string(),
            func => format!("{}({})", func.name(), self.path),
        };
        if self.unwrap {
            write!(f, "unwrap({inner})")
        } else {
            f.write_str(&inner)
        }
    }
}

const FUNCTIONS: &str = "yaw(F), pitch(F), roll(F) of a quaternion field F, and unwrap(…) of an angle, e.g. unwrap(yaw(pose.pose.orientation))";

/// `name(inner)` → (name, inner), if the text is a call.
fn call(text: &str) -> Option<(&str, &str)> {
    let open = text.find('(')?;
    let name = &text[..open];
    // A selection value may hold a parenthesis: only a leading `name(` is a call.
    if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        return None;
    }
    let inner = text[open + 1..].strip_suffix(')')?;
    Some((name.trim(), inner.trim()))
}

impl Expr {
    pub fn field(path: FieldPath) -> Expr {
        Expr {
            func: Func::Value,
            path,
            unwrap: false,
        }
    }

    pub fn parse(text: &str) -> Result<Expr, String> {
        let text = text.trim();
        let (unwrap, body) = match call(text) {
            Some(("unwrap", inner)) => (true, inner),
            _ => (false, text),
        };
        let (func, path) = match call(body) {
            Some(("yaw", p)) => (Func::Yaw, p),
            Some(("pitch", p)) => (Func::Pitch, p),
            Some(("roll", p)) => (Func::Roll, p),
            Some(("unwrap", _)) => return Err("unwrap(…) is applied once, around the angle: unwrap(yaw(F))".into()),
            Some((name, _)) => {
                return Err(format!(
                    "unknown function `{name}`; the field functions are {FUNCTIONS}"
                ))
            }
            None if body.contains('(') && !body.contains('[') => {
                return Err(format!(
                    "`{body}` is not a field path or a function call; the field functions are {FUNCTIONS}"
                ))
            }
            None => (Func::Value, body),
        };
        if call(path).is_some() {
            return Err(format!(
                "`{text}`: a function takes a field path, not another function (only unwrap(…) goes around one)"
            ));
        }
        Ok(Expr {
            func,
            path: FieldPath::parse(path)?,
            unwrap,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_functions_and_prints_them_back() {
        for t in [
            "pose.pose.position.x",
            "yaw(pose.pose.orientation)",
            "pitch(rotation)",
            "roll(transforms[child_frame_id=\"base_link\"].transform.rotation)",
            "unwrap(yaw(pose.pose.orientation))",
            "unwrap(theta)",
        ] {
            assert_eq!(Expr::parse(t).unwrap().to_string(), t);
        }
        let e = Expr::parse(" unwrap( yaw( orientation ) ) ").unwrap();
        assert_eq!((e.func, e.unwrap), (Func::Yaw, true));
        // A parenthesis inside a selection value is no call.
        let e = Expr::parse("transforms[child_frame_id=\"a(b)\"].x").unwrap();
        assert_eq!(e.func, Func::Value);
        for (bad, says) in [
            ("heading(q)", "unknown function `heading`"),
            ("yaw(unwrap(q))", "not another function"),
            ("unwrap(unwrap(q))", "applied once"),
            ("yaw(q", "not a field path"),
            ("yaw(q[)", "`[` without"),
        ] {
            let e = Expr::parse(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }
}
