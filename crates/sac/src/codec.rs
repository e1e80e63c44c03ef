//! Raw little-endian encoding of the buffers for checkpoints: an 8-byte magic naming the kind, a
//! `u32` format version, the fields as `u32`/`u64` scalars and length-prefixed blocks of
//! `f32`/`u32`/`u8`, and a trailing 64-bit checksum of every byte before it.
//!
//! The reader trusts nothing: lengths are bounded, blocks grow only as bytes actually arrive (a
//! corrupt length cannot make it allocate gigabytes up front), a short read is `Corrupt`, and the
//! checksum catches flipped bits in the data blocks.

use std::io::{Read, Write};

use crate::SacError;

/// Format version written into every buffer header.
pub(crate) const VERSION: u32 = 1;

/// Bytes converted per chunk when writing or reading a block.
const CHUNK_BYTES: usize = 1 << 16;

/// Streaming 64-bit checksum over 8-byte little-endian words (an FNV-style multiply with an
/// xorshift). Each step is a bijection of the state, so a change in any single word always
/// changes the result.
struct Checksum {
    state: u64,
    pending: [u8; 8],
    n_pending: usize,
    total: u64,
}

impl Checksum {
    fn new() -> Self {
        Self { state: 0xcbf2_9ce4_8422_2325, pending: [0; 8], n_pending: 0, total: 0 }
    }

    fn mix(&mut self, word: u64) {
        let h = (self.state ^ word).wrapping_mul(0x0000_0100_0000_01b3);
        self.state = h ^ (h >> 29);
    }

    fn update(&mut self, mut bytes: &[u8]) {
        self.total += bytes.len() as u64;
        while self.n_pending > 0 && !bytes.is_empty() {
            self.pending[self.n_pending] = bytes[0];
            self.n_pending += 1;
            bytes = &bytes[1..];
            if self.n_pending == 8 {
                self.mix(u64::from_le_bytes(self.pending));
                self.n_pending = 0;
            }
        }
        let mut words = bytes.chunks_exact(8);
        for w in &mut words {
            self.mix(u64::from_le_bytes(w.try_into().expect("chunks_exact(8)")));
        }
        let rest = words.remainder();
        self.pending[..rest.len()].copy_from_slice(rest);
        self.n_pending = rest.len();
    }

    fn finish(&self) -> u64 {
        let mut last = [0u8; 8];
        last[..self.n_pending].copy_from_slice(&self.pending[..self.n_pending]);
        let mut tail = Self { state: self.state, ..Self::new() };
        tail.mix(u64::from_le_bytes(last));
        tail.mix(self.total);
        tail.state
    }
}

/// A little-endian value that can live in a block.
pub(crate) trait Scalar: Copy {
    const SIZE: usize;
    fn put(self, out: &mut [u8]);
    fn get(bytes: &[u8]) -> Self;
}

macro_rules! scalar {
    ($t:ty) => {
        impl Scalar for $t {
            const SIZE: usize = std::mem::size_of::<$t>();
            fn put(self, out: &mut [u8]) {
                out.copy_from_slice(&self.to_le_bytes());
            }
            fn get(bytes: &[u8]) -> Self {
                <$t>::from_le_bytes(bytes.try_into().expect("exact scalar size"))
            }
        }
    };
}
scalar!(f32);
scalar!(u32);
scalar!(u64);
scalar!(u8);

/// Writes the encoding and checksums it as it goes.
pub(crate) struct Encoder<'w, W: Write> {
    out: &'w mut W,
    sum: Checksum,
    what: &'static str,
    scratch: Vec<u8>,
}

impl<'w, W: Write> Encoder<'w, W> {
    /// Starts an encoding of kind `magic` with the current [`VERSION`].
    pub(crate) fn new(out: &'w mut W, magic: &[u8; 8], what: &'static str) -> Result<Self, SacError> {
        let mut enc = Self { out, sum: Checksum::new(), what, scratch: Vec::new() };
        enc.bytes(magic)?;
        enc.scalar(VERSION)?;
        Ok(enc)
    }

    fn bytes(&mut self, bytes: &[u8]) -> Result<(), SacError> {
        self.sum.update(bytes);
        self.out.write_all(bytes).map_err(|source| SacError::Io { op: "write", what: self.what, source })
    }

    /// One scalar field.
    pub(crate) fn scalar<T: Scalar>(&mut self, v: T) -> Result<(), SacError> {
        let mut b = [0u8; 8];
        v.put(&mut b[..T::SIZE]);
        self.bytes(&b[..T::SIZE])
    }

    /// A `usize` field, as `u64`.
    pub(crate) fn len(&mut self, n: usize) -> Result<(), SacError> {
        self.scalar(n as u64)
    }

    /// A block: its length as `u64`, then the values.
    pub(crate) fn block<T: Scalar>(&mut self, values: &[T]) -> Result<(), SacError> {
        self.len(values.len())?;
        let per_chunk = CHUNK_BYTES / T::SIZE;
        let mut scratch = std::mem::take(&mut self.scratch);
        for chunk in values.chunks(per_chunk) {
            scratch.resize(chunk.len() * T::SIZE, 0);
            for (v, out) in chunk.iter().zip(scratch.chunks_exact_mut(T::SIZE)) {
                v.put(out);
            }
            self.bytes(&scratch)?;
        }
        self.scratch = scratch;
        Ok(())
    }

    /// Writes the checksum; the encoding is complete.
    pub(crate) fn finish(self) -> Result<(), SacError> {
        let sum = self.sum.finish();
        self.out.write_all(&sum.to_le_bytes()).map_err(|source| SacError::Io { op: "write", what: self.what, source })
    }
}

/// Reads an encoding written by [`Encoder`], checking magic, version, bounds and checksum.
pub(crate) struct Decoder<'r, R: Read> {
    input: &'r mut R,
    sum: Checksum,
    what: &'static str,
    scratch: Vec<u8>,
}

impl<'r, R: Read> Decoder<'r, R> {
    /// Reads and checks the magic and version.
    pub(crate) fn new(input: &'r mut R, magic: &[u8; 8], what: &'static str) -> Result<Self, SacError> {
        let mut dec = Self { input, sum: Checksum::new(), what, scratch: Vec::new() };
        let mut found = [0u8; 8];
        dec.bytes(&mut found)?;
        if &found != magic {
            return Err(dec.corrupt(format!("bad magic {found:?}, expected {magic:?}")));
        }
        let version: u32 = dec.scalar()?;
        if version != VERSION {
            return Err(dec.corrupt(format!("format version {version}, this build reads {VERSION}")));
        }
        Ok(dec)
    }

    /// A `Corrupt` error about this encoding.
    pub(crate) fn corrupt(&self, reason: String) -> SacError {
        SacError::Corrupt { what: self.what, reason }
    }

    fn bytes(&mut self, buf: &mut [u8]) -> Result<(), SacError> {
        self.input.read_exact(buf).map_err(|source| match source.kind() {
            std::io::ErrorKind::UnexpectedEof => self.corrupt("truncated".into()),
            _ => SacError::Io { op: "read", what: self.what, source },
        })?;
        self.sum.update(buf);
        Ok(())
    }

    /// One scalar field.
    pub(crate) fn scalar<T: Scalar>(&mut self) -> Result<T, SacError> {
        let mut b = [0u8; 8];
        self.bytes(&mut b[..T::SIZE])?;
        Ok(T::get(&b[..T::SIZE]))
    }

    /// A `usize` field written by [`Encoder::len`], which must be at most `max`.
    pub(crate) fn len(&mut self, field: &str, max: usize) -> Result<usize, SacError> {
        let n: u64 = self.scalar()?;
        match usize::try_from(n) {
            Ok(n) if n <= max => Ok(n),
            _ => Err(self.corrupt(format!("{field} = {n} exceeds {max}"))),
        }
    }

    /// A block of exactly `expected` values (the length written must match).
    pub(crate) fn block<T: Scalar>(&mut self, field: &str, expected: usize) -> Result<Vec<T>, SacError> {
        let n = self.len(field, expected)?;
        if n != expected {
            return Err(self.corrupt(format!("{field} holds {n} values, expected {expected}")));
        }
        let per_chunk = CHUNK_BYTES / T::SIZE;
        let mut values = Vec::with_capacity(n.min(per_chunk));
        let mut scratch = std::mem::take(&mut self.scratch);
        while values.len() < n {
            let m = (n - values.len()).min(per_chunk);
            scratch.resize(m * T::SIZE, 0);
            self.bytes(&mut scratch)?;
            values.extend(scratch.chunks_exact(T::SIZE).map(T::get));
        }
        self.scratch = scratch;
        Ok(values)
    }

    /// Reads the checksum and compares it with the bytes read.
    pub(crate) fn finish(self) -> Result<(), SacError> {
        let computed = self.sum.finish();
        let mut b = [0u8; 8];
        self.input.read_exact(&mut b).map_err(|source| match source.kind() {
            std::io::ErrorKind::UnexpectedEof => SacError::Corrupt { what: self.what, reason: "truncated".into() },
            _ => SacError::Io { op: "read", what: self.what, source },
        })?;
        if u64::from_le_bytes(b) != computed {
            return Err(SacError::Corrupt { what: self.what, reason: "checksum mismatch".into() });
        }
        Ok(())
    }
}

/// `a * b`, or a `Corrupt` error when a decoded size overflows.
pub(crate) fn checked_size<R: Read>(dec: &Decoder<'_, R>, a: usize, b: usize) -> Result<usize, SacError> {
    a.checked_mul(b).ok_or_else(|| dec.corrupt(format!("size {a} x {b} overflows")))
}

#[cfg(test)]
mod tests {
    use super::Checksum;

    /// Splitting the stream differently must not change the checksum.
    #[test]
    fn checksum_is_independent_of_chunking() {
        let data: Vec<u8> = (0..1000u32).map(|i| (i * 37 % 251) as u8).collect();
        let mut whole = Checksum::new();
        whole.update(&data);
        let mut parts = Checksum::new();
        for chunk in data.chunks(13) {
            parts.update(chunk);
        }
        assert_eq!(whole.finish(), parts.finish());
        let mut flipped = data.clone();
        flipped[500] ^= 1;
        let mut other = Checksum::new();
        other.update(&flipped);
        assert_ne!(whole.finish(), other.finish());
    }
}
