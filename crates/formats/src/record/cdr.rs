//! ROS 2 serialization: CDR (XCDR1) little endian, as rmw implementations write it. A 4-byte
//! encapsulation header (`00 01 00 00`), then the fields; each primitive is aligned to its size
//! (8 for 64-bit types) counted from the end of the header; a string is a `u32` length that
//! counts the terminating NUL, the bytes, and the NUL; a sequence is a `u32` count and its
//! elements; a fixed array is its elements only. Nested messages add no alignment of their own.

use super::value::{split_time, Value};

/// Builds one CDR message.
pub struct CdrWriter {
    buf: Vec<u8>,
}

const HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

impl Default for CdrWriter {
    fn default() -> Self {
        CdrWriter { buf: HEADER.to_vec() }
    }
}

impl CdrWriter {
    fn align(&mut self, n: usize) {
        let pad = (n - (self.buf.len() - HEADER.len()) % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }
    pub fn put_u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    pub fn put_u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn put_i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn put_f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn put_f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn put_string(&mut self, s: &str) -> Result<(), String> {
        let len = u32::try_from(s.len() + 1).map_err(|_| "a string over 4 GiB".to_string())?;
        self.put_u32(len);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        Ok(())
    }
    pub fn put_len(&mut self, n: usize) -> Result<(), String> {
        self.put_u32(u32::try_from(n).map_err(|_| "a sequence of over 2³² elements".to_string())?);
        Ok(())
    }

    pub fn put(&mut self, v: &Value) -> Result<(), String> {
        match v {
            Value::U8(x) => self.put_u8(*x),
            Value::U32(x) => self.put_u32(*x),
            Value::F32(x) => self.put_f32(*x),
            Value::F64(x) => self.put_f64(*x),
            Value::Bool(b) => self.put_u8(u8::from(*b)),
            Value::Str(s) => self.put_string(s)?,
            Value::F64Array(xs) => xs.iter().for_each(|x| self.put_f64(*x)),
            Value::StrSeq(xs) => {
                self.put_len(xs.len())?;
                for s in xs {
                    self.put_string(s)?;
                }
            }
            Value::Seq(xs) => {
                self.put_len(xs.len())?;
                for x in xs {
                    self.put(x)?;
                }
            }
            Value::Header { stamp_ns, frame_id, .. } => {
                let (sec, nsec) = split_time(*stamp_ns)?;
                // split_time keeps seconds within i32.
                self.put_i32(sec as i32);
                self.put_u32(nsec);
                self.put_string(frame_id)?;
            }
            Value::Msg(fields) => {
                for f in fields {
                    self.put(f)?;
                }
            }
        }
        Ok(())
    }

    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// The CDR bytes of one message.
pub fn encode(msg: &Value) -> Result<Vec<u8>, String> {
    let mut w = CdrWriter::default();
    w.put(msg)?;
    Ok(w.finish())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_after_the_encapsulation_header() {
        // u8, then f64: 7 bytes of padding so the f64 starts at offset 8 of the body.
        let b = encode(&Value::Msg(vec![Value::U8(1), Value::F64(2.0)])).unwrap();
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        assert_eq!(b.len(), 4 + 8 + 8);
        assert_eq!(&b[4..12], &[1, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(&b[12..], &2.0f64.to_le_bytes());
        // u8, u32: 3 bytes of padding.
        let b = encode(&Value::Msg(vec![Value::U8(7), Value::U32(9)])).unwrap();
        assert_eq!(&b[4..], &[7, 0, 0, 0, 9, 0, 0, 0]);
    }

    #[test]
    fn strings_count_their_nul_and_align_what_follows() {
        // "ab": length 3, 'a' 'b' NUL, then a u32 aligned to 4 (1 byte of padding).
        let b = encode(&Value::Msg(vec![Value::Str("ab".into()), Value::U32(5)])).unwrap();
        assert_eq!(&b[4..], &[3, 0, 0, 0, b'a', b'b', 0, 0, 5, 0, 0, 0]);
        // An f64 after a string of 1 byte: body offset 4 + 2 = 6 → padded to 8.
        let b = encode(&Value::Msg(vec![Value::Str("x".into()), Value::F64(1.0)])).unwrap();
        assert_eq!(b.len(), 4 + 8 + 8);
    }

    #[test]
    fn a_header_is_sec_nanosec_frame_and_a_sequence_has_a_count() {
        let h = Value::Header {
            seq: 99,
            stamp_ns: 1_000_000_002,
            frame_id: "map".into(),
        };
        let b = encode(&Value::Msg(vec![h, Value::StrSeq(vec!["a".into()])])).unwrap();
        let mut want = vec![0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 4, 0, 0, 0, b'm', b'a', b'p', 0];
        want.extend_from_slice(&[1, 0, 0, 0, 2, 0, 0, 0, b'a', 0]);
        assert_eq!(b, want);
    }

    #[test]
    fn f32_aligns_to_4_bool_is_one_byte_and_a_message_sequence_has_a_count() {
        let person = |r: f32, p: bool| Value::Msg(vec![Value::F32(r), Value::Bool(p)]);
        let b = encode(&Value::Msg(vec![
            Value::U8(9),
            Value::Seq(vec![person(1.5, true), person(-2.0, false)]),
        ]))
        .unwrap();
        let mut want = vec![0, 1, 0, 0, 9, 0, 0, 0, 2, 0, 0, 0];
        want.extend_from_slice(&1.5f32.to_le_bytes());
        want.extend_from_slice(&[1, 0, 0, 0]);
        want.extend_from_slice(&(-2.0f32).to_le_bytes());
        want.push(0);
        assert_eq!(b, want);
    }

    #[test]
    fn fixed_arrays_have_no_length() {
        let b = encode(&Value::Msg(vec![Value::F64Array(vec![1.0, 2.0])])).unwrap();
        assert_eq!(b.len(), 4 + 16);
    }

    #[test]
    fn a_sequence_is_a_count_then_its_elements_each_aligned() {
        // u8, pad to 4, count 1, then the f64 at offset 8 (already aligned).
        let b = encode(&Value::Msg(vec![Value::U8(1), Value::Seq(vec![Value::F64(2.0)])])).unwrap();
        let mut want = vec![0, 1, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0];
        want.extend_from_slice(&2.0f64.to_le_bytes());
        assert_eq!(b, want);
        // A count, then u8 elements packed.
        let b = encode(&Value::Seq(vec![Value::U8(7), Value::U8(8)])).unwrap();
        assert_eq!(b, vec![0, 1, 0, 0, 2, 0, 0, 0, 7, 8]);
    }
}
