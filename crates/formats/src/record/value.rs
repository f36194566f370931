//! A message's content, as the recording writers take it: a small tree in field order, which
//! [`super::cdr`] and [`super::ros1`] serialize. It carries no type names; the writer pairs it
//! with the definition it declared for the topic ([`super::types`]), and the tests read every
//! recording back with our decoders and with rosbags and mcap to check that the two agree.

/// One field (or a whole message: [`Value::Msg`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    U8(u8),
    U32(u32),
    F32(f32),
    F64(f64),
    Bool(bool),
    Str(String),
    /// `float64[N]`: fixed size, so no length on the wire.
    F64Array(Vec<f64>),
    /// `string[]`: a length, then the strings.
    StrSeq(Vec<String>),
    /// A variable-length array (`float64[]`, `geometry_msgs/Pose[]`): a length, then the
    /// elements.
    Seq(Vec<Value>),
    /// `std_msgs/Header`. `seq` exists only in ROS 1; the stamp is nanoseconds since the epoch
    /// (ROS 1 `time`, ROS 2 `builtin_interfaces/Time`).
    Header {
        seq: u32,
        stamp_ns: i64,
        frame_id: String,
    },
    /// A nested message: its fields in definition order.
    Msg(Vec<Value>),
}

/// Nanoseconds since the epoch → (seconds, nanoseconds), when the seconds fit `u32` and `i32`
/// (1970 to 2038: the range both ROS versions can hold).
pub fn split_time(ns: i64) -> Result<(u32, u32), String> {
    let sec = ns.div_euclid(1_000_000_000);
    let nsec = ns.rem_euclid(1_000_000_000) as u32;
    match i32::try_from(sec) {
        Ok(s) if s >= 0 => Ok((s as u32, nsec)),
        _ => Err(format!(
            "time {ns} ns is outside 1970 to 2038, which ROS 1 and ROS 2 time both hold"
        )),
    }
}
