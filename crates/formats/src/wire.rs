//! Reading the two ROS wire formats: ROS 1 (little endian, packed, u32 length prefixes) and
//! CDR (XCDR1, either endianness, each primitive aligned to its size counted from the end of
//! the 4-byte encapsulation header, strings with their NUL).

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wire {
    Ros1,
    Cdr { little: bool },
}

pub struct Cursor<'a> {
    buf: &'a [u8],
    pos: usize,
    wire: Wire,
    /// Where alignment is counted from (after the CDR header).
    origin: usize,
}

pub type Result<T> = std::result::Result<T, String>;

impl<'a> Cursor<'a> {
    /// A cursor over one message. For CDR, reads and checks the encapsulation header.
    pub fn new(buf: &'a [u8], cdr: bool) -> Result<Self> {
        if !cdr {
            return Ok(Cursor {
                buf,
                pos: 0,
                wire: Wire::Ros1,
                origin: 0,
            });
        }
        let header = buf.get(..4).ok_or("shorter than the 4-byte CDR header")?;
        let little = match (header[0], header[1]) {
            (0, 0) => false,
            (0, 1) => true,
            (a, b) => {
                return Err(format!(
                    "CDR representation 0x{a:02x}{b:02x} is not plain XCDR1 (0x0000 or 0x0001)"
                ))
            }
        };
        Ok(Cursor {
            buf,
            pos: 4,
            wire: Wire::Cdr { little },
            origin: 4,
        })
    }

    pub fn position(&self) -> usize {
        self.pos
    }

    #[inline]
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// Bytes left that are more than CDR's trailing padding (at most 3 bytes to a 4-byte boundary
    /// … or 7 for 8-byte alignment).
    pub fn trailing_garbage(&self) -> usize {
        match self.wire {
            Wire::Ros1 => self.remaining(),
            Wire::Cdr { .. } => {
                let rest = &self.buf[self.pos..];
                if rest.len() < 8 && rest.iter().all(|&b| b == 0) {
                    0
                } else {
                    rest.len()
                }
            }
        }
    }

    #[inline]
    pub fn align(&mut self, n: usize) -> Result<()> {
        if let Wire::Cdr { .. } = self.wire {
            let rel = self.pos - self.origin;
            let pad = (n - rel % n) % n;
            if pad > self.remaining() {
                return Err(self.short(pad));
            }
            self.pos += pad;
        }
        Ok(())
    }

    #[cold]
    #[inline(never)]
    fn short(&self, want: usize) -> String {
        format!(
            "needs {want} more byte(s) at offset {} but the message has {}",
            self.pos,
            self.buf.len()
        )
    }

    /// `n` raw bytes.
    #[inline]
    pub fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if n > self.remaining() {
            return Err(self.short(n));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    /// `N` bytes of a primitive, aligned, in little-endian order.
    #[inline]
    pub fn prim<const N: usize>(&mut self) -> Result<[u8; N]> {
        self.align(N)?;
        let s = self.take(N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if !self.little() {
            a.reverse();
        }
        Ok(a)
    }

    #[inline]
    pub fn little(&self) -> bool {
        !matches!(self.wire, Wire::Cdr { little: false })
    }

    #[inline]
    pub fn is_cdr(&self) -> bool {
        matches!(self.wire, Wire::Cdr { .. })
    }

    #[inline]
    pub fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }

    #[inline]
    pub fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.prim::<4>()?))
    }

    #[inline]
    pub fn i32(&mut self) -> Result<i32> {
        Ok(i32::from_le_bytes(self.prim::<4>()?))
    }

    /// An array or string length, checked against what is left so that a corrupt length can
    /// never cause a huge allocation.
    pub fn length(&mut self, min_element_bytes: usize) -> Result<usize> {
        let n = self.u32()? as usize;
        if n.saturating_mul(min_element_bytes.max(1)) > self.remaining() {
            return Err(format!(
                "length {n} at offset {} exceeds the {} byte(s) left",
                self.pos - 4,
                self.remaining()
            ));
        }
        Ok(n)
    }

    /// A string's bytes, without CDR's terminating NUL.
    pub fn string(&mut self) -> Result<&'a [u8]> {
        let n = self.length(1)?;
        let s = self.take(n)?;
        Ok(match (self.is_cdr(), s.split_last()) {
            (true, Some((0, head))) => head,
            _ => s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_alignment_counts_from_the_header() {
        // header, u8 at 4, then u32 aligned to offset 8 (relative 4).
        let buf = [0, 1, 0, 0, 7, 0xAA, 0xAA, 0xAA, 1, 0, 0, 0];
        let mut c = Cursor::new(&buf, true).unwrap();
        assert_eq!(c.u8().unwrap(), 7);
        assert_eq!(c.u32().unwrap(), 1);
        assert_eq!(c.remaining(), 0);
    }

    #[test]
    fn big_endian_cdr() {
        let buf = [0, 0, 0, 0, 0, 0, 1, 2];
        let mut c = Cursor::new(&buf, true).unwrap();
        assert_eq!(c.u32().unwrap(), 0x0102);
    }

    #[test]
    fn lengths_are_bounded_by_the_message() {
        let buf = [0xff, 0xff, 0xff, 0x7f, 1, 2];
        let mut c = Cursor::new(&buf, false).unwrap();
        assert!(c.length(1).unwrap_err().contains("exceeds"));
    }
}
