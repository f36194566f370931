//! BLAKE3 content digests of files.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::fs::File;
use std::io::{self, Read, Write};
use std::path::Path;

/// Files at least this large are hashed with several threads over a memory map.
const PARALLEL_HASH_BYTES: u64 = 16 << 20;
const BUF_BYTES: usize = 256 << 10;

/// A BLAKE3 digest, shown and stored as 64 hex digits.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Digest(pub [u8; 32]);

impl Digest {
    #[cfg(test)]
    pub fn of_bytes(bytes: &[u8]) -> Self {
        Digest(*blake3::hash(bytes).as_bytes())
    }

    pub fn hex(&self) -> String {
        blake3::Hash::from_bytes(self.0).to_hex().to_string()
    }

    pub fn from_hex(s: &str) -> Option<Self> {
        blake3::Hash::from_hex(s).ok().map(|h| Digest(*h.as_bytes()))
    }
}

impl fmt::Display for Digest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.hex())
    }
}

impl fmt::Debug for Digest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Digest({})", &self.hex()[..12])
    }
}

impl Serialize for Digest {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.hex())
    }
}

impl<'de> Deserialize<'de> for Digest {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Digest::from_hex(&s).ok_or_else(|| serde::de::Error::custom(format!("not a BLAKE3 hex digest: {s}")))
    }
}

/// Digest and size of a file's content.
pub fn hash_file(path: &Path) -> io::Result<(Digest, u64)> {
    let file = File::open(path)?;
    let len = file.metadata()?.len();
    let mut hasher = blake3::Hasher::new();
    if len >= PARALLEL_HASH_BYTES {
        hasher.update_mmap_rayon(path)?;
        return Ok((Digest(*hasher.finalize().as_bytes()), hasher.count()));
    }
    let n = copy_hashing(file, &mut hasher, None)?;
    Ok((Digest(*hasher.finalize().as_bytes()), n))
}

/// Stream `src` into `dst` (if any) while hashing it; returns the bytes copied. One read pass
/// both stores and fingerprints a file, so what is stored is exactly what was hashed.
pub fn copy_hashing(
    mut src: impl Read,
    hasher: &mut blake3::Hasher,
    mut dst: Option<&mut dyn Write>,
) -> io::Result<u64> {
    let mut buf = vec![0u8; BUF_BYTES];
    let mut total = 0u64;
    loop {
        let n = match src.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        hasher.update(&buf[..n]);
        if let Some(d) = dst.as_mut() {
            d.write_all(&buf[..n])?;
        }
        total += n as u64;
    }
    Ok(total)
}
