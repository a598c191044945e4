//! The one binary format of saved states: the muscle's dynamic state
//! (`Muscle::save_state`) and the FMU state (`fmi::snapshot`) are both written with it, and
//! so is a trained reduced model (`rom::file`).
//!
//! Envelope (little endian):
//! `MAGIC[8] | content u32 | version u32 | payload length u64 | payload | FNV-1a 64 of
//! everything before`. `content` says which of the two states the payload is, `version`
//! the layout of that payload. [`open`] checks magic, content, version, length and checksum
//! before anything is read, so a corrupted or truncated state is refused as a whole.
//!
//! Payload items: `u8`, `u32`, `u64`, `f64` as raw bits (bit-exact round trip), flags
//! (one byte, 0 or 1), length-prefixed byte strings and `f64` vectors, and serde values as
//! a binary tree of `serde_json::Value` with floats as raw bits.

pub mod fnv;

use serde_json::{Map, Number, Value};

pub use fnv::{fnv1a64, fnv1a64_from, FNV_OFFSET};

/// The magic of every state MyoFEM writes.
pub const MAGIC: &[u8; 8] = b"MyoFEMst";

/// What a state holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Content {
    /// `Muscle::save_state`: the dynamic state of one muscle.
    Muscle = 1,
    /// `fmi2SerializeFMUstate`: an FMU instance (its muscle state nested inside).
    FmuState = 2,
    /// A trained reduced model (`rom::file`): bases, sampling, model hash, report.
    Rom = 3,
    /// `Rom::save_state`: the dynamic state of one reduced model.
    RomState = 4,
}

pub const HEAD: usize = 8 + 4 + 4 + 8;
const TAIL: usize = 8;
const MAX_DEPTH: usize = 64;

/// Why bytes could not be written or read as a state.
#[derive(Debug, Clone, PartialEq)]
pub enum CodecError {
    TooShort {
        len: usize,
    },
    BadMagic,
    WrongContent {
        expected: Content,
        got: u32,
    },
    WrongVersion {
        expected: u32,
        got: u32,
    },
    LengthMismatch {
        stated: u64,
        present: u64,
    },
    Checksum,
    Truncated {
        at: usize,
    },
    NonFinite {
        at: Option<usize>,
    },
    BadFlag {
        value: u8,
        at: usize,
    },
    BadTag {
        value: u8,
        at: usize,
    },
    Length {
        n: u64,
        at: usize,
    },
    NotUtf8 {
        at: usize,
    },
    TooDeep,
    Unrepresentable,
    TrailingBytes {
        n: usize,
    },
    /// A serde value that does not read back as `what`.
    Serde {
        what: &'static str,
        message: String,
    },
}

impl std::fmt::Display for CodecError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use CodecError::*;
        match self {
            TooShort { len } => write!(f, "{len} bytes is too short for a MyoFEM state"),
            BadMagic => write!(f, "not a MyoFEM state (bad magic)"),
            WrongContent { expected, got } => {
                write!(
                    f,
                    "state holds content {got}, {expected:?} ({}) expected",
                    *expected as u32
                )
            }
            WrongVersion { expected, got } => {
                write!(
                    f,
                    "state format version {got}, this build reads version {expected}"
                )
            }
            LengthMismatch { stated, present } => write!(
                f,
                "length field says {stated} payload bytes, {present} present (truncated or padded)"
            ),
            Checksum => write!(f, "checksum mismatch (corrupted state)"),
            Truncated { at } => write!(f, "truncated at byte {at}"),
            NonFinite { at: Some(at) } => write!(f, "non-finite number at byte {at}"),
            NonFinite { at: None } => write!(f, "non-finite value in a state"),
            BadFlag { value, at } => write!(f, "bad flag {value} at byte {at}"),
            BadTag { value, at } => write!(f, "bad value tag {value} at byte {at}"),
            Length { n, at } => write!(f, "length {n} exceeds the data at byte {at}"),
            NotUtf8 { at } => write!(f, "string at byte {at} is not UTF-8"),
            TooDeep => write!(f, "nesting too deep"),
            Unrepresentable => write!(f, "unrepresentable number"),
            TrailingBytes { n } => write!(f, "{n} trailing bytes"),
            Serde { what, message } => write!(f, "{what}: {message}"),
        }
    }
}

impl std::error::Error for CodecError {}

/// Builds a payload.
#[derive(Default)]
pub struct Writer(Vec<u8>);

impl Writer {
    pub fn new() -> Writer {
        Writer(Vec::new())
    }
    pub fn u8(&mut self, b: u8) {
        self.0.push(b);
    }
    pub fn flag(&mut self, b: bool) {
        self.u8(b as u8);
    }
    pub fn u32(&mut self, x: u32) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    pub fn u64(&mut self, x: u64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    /// Any float, as raw bits (the reader decides whether a non-finite one is acceptable).
    pub fn f64(&mut self, x: f64) {
        self.u64(x.to_bits());
    }
    /// A float that must be finite.
    pub fn finite(&mut self, x: f64) -> Result<(), CodecError> {
        if !x.is_finite() {
            return Err(CodecError::NonFinite { at: None });
        }
        self.f64(x);
        Ok(())
    }
    /// A flag and a finite float (0 when absent).
    pub fn opt(&mut self, x: Option<f64>) -> Result<(), CodecError> {
        self.flag(x.is_some());
        self.finite(x.unwrap_or(0.0))
    }
    pub fn bytes(&mut self, b: &[u8]) {
        self.u64(b.len() as u64);
        self.0.extend_from_slice(b);
    }
    pub fn vec(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        for &x in v {
            self.f64(x);
        }
    }
    fn value(&mut self, v: &Value) -> Result<(), CodecError> {
        match v {
            Value::Null => self.u8(0),
            Value::Bool(false) => self.u8(1),
            Value::Bool(true) => self.u8(2),
            Value::Number(n) => {
                if let Some(u) = n.as_u64() {
                    self.u8(3);
                    self.u64(u);
                } else if let Some(i) = n.as_i64() {
                    self.u8(4);
                    self.u64(i as u64);
                } else if let Some(f) = n.as_f64() {
                    self.u8(5);
                    self.finite(f)?;
                } else {
                    return Err(CodecError::Unrepresentable);
                }
            }
            Value::String(s) => {
                self.u8(6);
                self.bytes(s.as_bytes());
            }
            Value::Array(a) => {
                self.u8(7);
                self.u64(a.len() as u64);
                for x in a {
                    self.value(x)?;
                }
            }
            Value::Object(o) => {
                self.u8(8);
                self.u64(o.len() as u64);
                for (k, x) in o {
                    self.bytes(k.as_bytes());
                    self.value(x)?;
                }
            }
        }
        Ok(())
    }
    /// A serde value; every float in it must be finite.
    pub fn serde<T>(&mut self, t: &T) -> Result<(), CodecError>
    where
        T: serde::Serialize + serde::de::DeserializeOwned + PartialEq,
    {
        let v = serde_json::to_value(t).map_err(|_| CodecError::Unrepresentable)?;
        // serde_json turns a non-finite float into null: such a value does not read back
        // as itself (a null is fine where it stands for `None`).
        let back: Option<T> = serde_json::from_value(v.clone()).ok();
        if back.as_ref() != Some(t) {
            return Err(CodecError::NonFinite { at: None });
        }
        self.value(&v)
    }
    /// The complete state: envelope around this payload.
    pub fn seal(self, content: Content, version: u32) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.0.len() + HEAD + TAIL);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(content as u32).to_le_bytes());
        out.extend_from_slice(&version.to_le_bytes());
        out.extend_from_slice(&(self.0.len() as u64).to_le_bytes());
        out.extend_from_slice(&self.0);
        let h = fnv1a64(&out);
        out.extend_from_slice(&h.to_le_bytes());
        out
    }
}

/// The first u64 of the body of `b` (at least the header and 8 bytes of a file of this
/// content and version), read without the length and checksum checks of [`open`]: a
/// peek at a field that selects the file, which is then opened as a whole.
pub fn peek_u64_after_head(b: &[u8], content: Content, version: u32) -> Option<u64> {
    if b.len() < HEAD + 8 || &b[..8] != MAGIC {
        return None;
    }
    let word = |at: usize| u32::from_le_bytes(b[at..at + 4].try_into().unwrap());
    if word(8) != content as u32 || word(12) != version {
        return None;
    }
    Some(u64::from_le_bytes(b[HEAD..HEAD + 8].try_into().unwrap()))
}

/// Checks the envelope of `b` and returns a reader of its payload.
pub fn open(b: &[u8], content: Content, version: u32) -> Result<Reader<'_>, CodecError> {
    if b.len() < HEAD + TAIL {
        return Err(CodecError::TooShort { len: b.len() });
    }
    if &b[..8] != MAGIC {
        return Err(CodecError::BadMagic);
    }
    let mut r = Reader { b, pos: 8 };
    let got = r.u32()?;
    if got != content as u32 {
        return Err(CodecError::WrongContent {
            expected: content,
            got,
        });
    }
    let got = r.u32()?;
    if got != version {
        return Err(CodecError::WrongVersion {
            expected: version,
            got,
        });
    }
    let stated = r.u64()?;
    let present = (b.len() - HEAD - TAIL) as u64;
    if stated != present {
        return Err(CodecError::LengthMismatch { stated, present });
    }
    let body_end = b.len() - TAIL;
    let stored = u64::from_le_bytes(b[body_end..].try_into().unwrap());
    if fnv1a64(&b[..body_end]) != stored {
        return Err(CodecError::Checksum);
    }
    Ok(Reader {
        b: &b[..body_end],
        pos: HEAD,
    })
}

/// Reads a payload; every read checks that the bytes are there.
pub struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], CodecError> {
        if n > self.b.len() - self.pos {
            return Err(CodecError::Truncated { at: self.pos });
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    pub fn u8(&mut self) -> Result<u8, CodecError> {
        Ok(self.take(1)?[0])
    }
    pub fn u32(&mut self) -> Result<u32, CodecError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    pub fn u64(&mut self) -> Result<u64, CodecError> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    /// Any float, non-finite ones included.
    pub fn f64(&mut self) -> Result<f64, CodecError> {
        Ok(f64::from_bits(self.u64()?))
    }
    /// A float that must be finite.
    pub fn finite(&mut self) -> Result<f64, CodecError> {
        let x = self.f64()?;
        if x.is_finite() {
            Ok(x)
        } else {
            Err(CodecError::NonFinite {
                at: Some(self.pos - 8),
            })
        }
    }
    pub fn opt(&mut self) -> Result<Option<f64>, CodecError> {
        let some = self.flag()?;
        let x = self.finite()?;
        Ok(some.then_some(x))
    }
    pub fn flag(&mut self) -> Result<bool, CodecError> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            value => Err(CodecError::BadFlag {
                value,
                at: self.pos - 1,
            }),
        }
    }
    /// A count of items of at least `item` bytes each: a larger count is corrupt.
    fn count(&mut self, item: usize) -> Result<usize, CodecError> {
        let n = self.u64()?;
        let at = self.pos;
        if n > ((self.b.len() - self.pos) / item) as u64 {
            return Err(CodecError::Length { n, at });
        }
        Ok(n as usize)
    }
    pub fn bytes(&mut self) -> Result<&'a [u8], CodecError> {
        let n = self.count(1)?;
        self.take(n)
    }
    pub fn vec(&mut self) -> Result<Vec<f64>, CodecError> {
        let n = self.count(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
    fn string(&mut self) -> Result<String, CodecError> {
        let at = self.pos;
        String::from_utf8(self.bytes()?.to_vec()).map_err(|_| CodecError::NotUtf8 { at })
    }
    pub fn text(&mut self) -> Result<String, CodecError> {
        self.string()
    }
    fn value(&mut self, depth: usize) -> Result<Value, CodecError> {
        if depth > MAX_DEPTH {
            return Err(CodecError::TooDeep);
        }
        Ok(match self.u8()? {
            0 => Value::Null,
            1 => Value::Bool(false),
            2 => Value::Bool(true),
            3 => Value::Number(Number::from(self.u64()?)),
            4 => Value::Number(Number::from(self.u64()? as i64)),
            5 => Value::Number(
                Number::from_f64(self.finite()?).ok_or(CodecError::NonFinite { at: None })?,
            ),
            6 => Value::String(self.string()?),
            7 => {
                let n = self.count(1)?;
                let mut a = Vec::with_capacity(n);
                for _ in 0..n {
                    a.push(self.value(depth + 1)?);
                }
                Value::Array(a)
            }
            8 => {
                let n = self.count(1)?;
                let mut o = Map::new();
                for _ in 0..n {
                    let k = self.string()?;
                    let v = self.value(depth + 1)?;
                    o.insert(k, v);
                }
                Value::Object(o)
            }
            value => {
                return Err(CodecError::BadTag {
                    value,
                    at: self.pos - 1,
                })
            }
        })
    }
    pub fn serde<T: serde::de::DeserializeOwned>(
        &mut self,
        what: &'static str,
    ) -> Result<T, CodecError> {
        let v = self.value(0)?;
        serde_json::from_value(v).map_err(|e| CodecError::Serde {
            what,
            message: e.to_string(),
        })
    }
    /// The payload must be read to its end.
    pub fn finish(self) -> Result<(), CodecError> {
        match self.b.len() - self.pos {
            0 => Ok(()),
            n => Err(CodecError::TrailingBytes { n }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<u8> {
        let mut w = Writer::new();
        w.f64(0.1 + 0.2);
        w.vec(&[1.0, -0.0, 1e-300]);
        w.flag(true);
        w.bytes(b"abc");
        w.serde(&serde_json::json!({"a": [1, -2, 0.5], "b": "x"}))
            .unwrap();
        w.seal(Content::Muscle, 7)
    }

    #[test]
    fn round_trip_and_envelope_checks() {
        let b = sample();
        let mut r = open(&b, Content::Muscle, 7).unwrap();
        assert_eq!(r.f64().unwrap().to_bits(), (0.1f64 + 0.2).to_bits());
        let v = r.vec().unwrap();
        assert_eq!(v[1].to_bits(), (-0.0f64).to_bits());
        assert!(r.flag().unwrap());
        assert_eq!(r.bytes().unwrap(), b"abc");
        let j: serde_json::Value = r.serde("json").unwrap();
        assert_eq!(j["a"][2], 0.5);
        r.finish().unwrap();
        assert!(matches!(
            open(&b, Content::FmuState, 7),
            Err(CodecError::WrongContent { .. })
        ));
        assert!(matches!(
            open(&b, Content::Muscle, 8),
            Err(CodecError::WrongVersion { .. })
        ));
        for n in 0..b.len() {
            assert!(open(&b[..n], Content::Muscle, 7).is_err(), "truncated {n}");
        }
        for i in 0..b.len() {
            let mut c = b.clone();
            c[i] ^= 0x04;
            assert!(open(&c, Content::Muscle, 7).is_err(), "flip at {i}");
        }
    }
}
