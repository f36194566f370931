//! ROS 1 serialization: little endian, packed (no alignment); a string is a `u32` length and
//! its bytes (no NUL); a variable array is a `u32` count and its elements; a fixed array is its
//! elements; `time` is `u32` seconds and `u32` nanoseconds.

use super::value::{split_time, Value};

/// The ROS 1 bytes of one message.
pub fn encode(msg: &Value) -> Result<Vec<u8>, String> {
    let mut buf = Vec::new();
    put(&mut buf, msg)?;
    Ok(buf)
}

fn put_len(buf: &mut Vec<u8>, n: usize) -> Result<(), String> {
    let n = u32::try_from(n).map_err(|_| "a string or array of over 2³² elements".to_string())?;
    buf.extend_from_slice(&n.to_le_bytes());
    Ok(())
}

fn put_string(buf: &mut Vec<u8>, s: &str) -> Result<(), String> {
    put_len(buf, s.len())?;
    buf.extend_from_slice(s.as_bytes());
    Ok(())
}

fn put(buf: &mut Vec<u8>, v: &Value) -> Result<(), String> {
    match v {
        Value::U8(x) => buf.push(*x),
        Value::U32(x) => buf.extend_from_slice(&x.to_le_bytes()),
        Value::F32(x) => buf.extend_from_slice(&x.to_le_bytes()),
        Value::F64(x) => buf.extend_from_slice(&x.to_le_bytes()),
        Value::Bool(b) => buf.push(u8::from(*b)),
        Value::Str(s) => put_string(buf, s)?,
        Value::F64Array(xs) => xs.iter().for_each(|x| buf.extend_from_slice(&x.to_le_bytes())),
        Value::StrSeq(xs) => {
            put_len(buf, xs.len())?;
            for s in xs {
                put_string(buf, s)?;
            }
        }
        Value::Seq(xs) => {
            put_len(buf, xs.len())?;
            for x in xs {
                put(buf, x)?;
            }
        }
        Value::Header {
            seq,
            stamp_ns,
            frame_id,
        } => {
            let (sec, nsec) = split_time(*stamp_ns)?;
            buf.extend_from_slice(&seq.to_le_bytes());
            buf.extend_from_slice(&sec.to_le_bytes());
            buf.extend_from_slice(&nsec.to_le_bytes());
            put_string(buf, frame_id)?;
        }
        Value::Msg(fields) => {
            for f in fields {
                put(buf, f)?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_little_endian_with_unterminated_strings() {
        let h = Value::Header {
            seq: 7,
            stamp_ns: 2_000_000_003,
            frame_id: "map".into(),
        };
        let b = encode(&Value::Msg(vec![h, Value::U8(1), Value::F64(0.5)])).unwrap();
        let mut want = vec![7, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0, 3, 0, 0, 0, b'm', b'a', b'p', 1];
        want.extend_from_slice(&0.5f64.to_le_bytes());
        assert_eq!(b, want);
        let b = encode(&Value::StrSeq(vec!["ab".into(), String::new()])).unwrap();
        assert_eq!(b, vec![2, 0, 0, 0, 2, 0, 0, 0, b'a', b'b', 0, 0, 0, 0]);
        let b = encode(&Value::Seq(vec![Value::U8(7), Value::U8(8)])).unwrap();
        assert_eq!(b, vec![2, 0, 0, 0, 7, 8]);
    }

    #[test]
    fn message_sequences_are_a_count_then_packed_elements() {
        let person = |r: f32, p: bool| Value::Msg(vec![Value::F32(r), Value::Bool(p)]);
        let b = encode(&Value::Seq(vec![person(1.5, true), person(0.25, false)])).unwrap();
        let mut want = vec![2, 0, 0, 0];
        want.extend_from_slice(&1.5f32.to_le_bytes());
        want.push(1);
        want.extend_from_slice(&0.25f32.to_le_bytes());
        want.push(0);
        assert_eq!(b, want);
    }

    #[test]
    fn times_outside_what_ros_holds_are_refused() {
        let h = Value::Header {
            seq: 0,
            stamp_ns: -1,
            frame_id: String::new(),
        };
        assert!(encode(&h).unwrap_err().contains("1970"));
    }
}
