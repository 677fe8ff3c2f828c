//! The model file: a versioned, checksummed postcard blob that `lfd` writes and the controller core's
//! GMR (`firmware_core::Gmr`) loads.
//!
//! Place in the data flow: the contract between the learning side and the controller. `lfd` trains a
//! GMM and [`encode`]s it; `firmware-core` [`parse`]s it on the MCU (or the host) and precomputes its
//! regression. `#![no_std]`, no allocator; no byte string makes it panic.
//!
//! # Format, version 1
//!
//! ```text
//! postcard(Header { magic: *b"S5GM", version: 1, k, i, o, t0, t1 })   k components, i inputs, o outputs,
//!                                                                     t0..t1 the input time span
//! postcard(f32) x k                 priors
//! postcard(f32) x k (d + d*d)       per component: mean (d = i + o), covariance (d x d, row-major),
//!                                   inputs first, then outputs
//! CRC-32/ISO-HDLC of all the above, 4 bytes little-endian
//! ```
//!
//! postcard writes each f32 as its 4 little-endian bytes and the header's integers as varints.
//! Loading checks, in order: length, checksum, magic, version, sizes against what the loader can hold
//! (K at most its capacity, its `I` and `O`), finiteness, priors (each >= 0, sum 1 within 1e-4), symmetry and positive
//! definiteness of every covariance. No byte string makes it panic.

#![no_std]
#![forbid(unsafe_code)]
#![deny(clippy::indexing_slicing, clippy::arithmetic_side_effects)]
#![deny(clippy::panic, clippy::expect_used, clippy::unwrap_used)]

/// The most components the smart5 controller holds (`firmware_core::MAX_COMPONENTS`): the largest
/// K training tries by default.
pub const CONTROLLER_COMPONENTS: usize = 12;

use serde::{Deserialize, Serialize};

/// The file's first four bytes.
pub const MAGIC: [u8; 4] = *b"S5GM";
/// The format version this crate reads and writes.
pub const VERSION: u16 = 1;

const CRC32: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// The model file's header.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// [`MAGIC`].
    pub magic: [u8; 4],
    /// [`VERSION`].
    pub version: u16,
    /// Components.
    pub k: u8,
    /// Input dimensions.
    pub i: u8,
    /// Output dimensions.
    pub o: u8,
    /// Start of the input (time) span of the demonstrations, s.
    pub t0: f32,
    /// End of the input span, s.
    pub t1: f32,
}

impl Header {
    /// Number of f32 values after the header.
    pub const fn value_count(&self) -> usize {
        // at most 255 (510 + 510^2): no overflow on 32-bit targets; saturating all the same
        let k = self.k as usize;
        let d = (self.i as usize).saturating_add(self.o as usize);
        k.saturating_add(k.saturating_mul(d.saturating_add(d.saturating_mul(d))))
    }

    /// Bytes of the values after the header.
    const fn values_len(&self) -> usize {
        self.value_count().saturating_mul(4)
    }
}

/// Why a model blob was rejected.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ModelError {
    /// Shorter than a header and checksum.
    TooShort {
        /// Bytes given.
        len: usize,
    },
    /// The checksum does not match: the file is damaged.
    Checksum {
        /// In the file.
        stored: u32,
        /// Of the content.
        computed: u32,
    },
    /// Not a smart5 model file.
    BadMagic,
    /// A version this build does not read.
    Version {
        /// Found.
        found: u16,
    },
    /// Sizes the loader cannot hold: no components, more than its capacity, or other dimensions.
    Size {
        /// (k, i, o) in the file.
        found: (u8, u8, u8),
        /// Most components the loader holds.
        capacity: usize,
        /// (I, O) the loader is built for.
        dims: (usize, usize),
    },
    /// The content ends early or has bytes left over.
    Length,
    /// A NaN or infinite value (index of the value after the header; `usize::MAX` for t0/t1).
    NonFinite {
        /// Index.
        index: usize,
    },
    /// t1 <= t0.
    TimeSpan,
    /// The span ends beyond [`MAX_MODEL_TIME_S`], the model time the progress frame carries.
    TimeBeyond {
        /// The span's end, s.
        t1: f32,
    },
    /// A negative prior.
    NegativePrior {
        /// Component.
        component: usize,
    },
    /// Priors that do not sum to 1.
    PriorSum {
        /// Their sum.
        sum: f32,
    },
    /// A covariance that is not symmetric.
    NotSymmetric {
        /// Component.
        component: usize,
    },
    /// A covariance that is not positive definite (input block, or its Schur complement).
    NotPositiveDefinite {
        /// Component.
        component: usize,
    },
    /// The output buffer is too small (when encoding).
    BufferTooSmall,
}

impl core::fmt::Display for ModelError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            ModelError::TooShort { len } => write!(f, "model file too short ({len} bytes)"),
            ModelError::Checksum { stored, computed } => {
                write!(
                    f,
                    "model file damaged: checksum 0x{stored:08X} stored, 0x{computed:08X} computed"
                )
            }
            ModelError::BadMagic => write!(f, "not a smart5 model file (magic is not S5GM)"),
            ModelError::Version { found } => write!(
                f,
                "model format version {found}; this build reads {VERSION}"
            ),
            ModelError::Size {
                found,
                capacity,
                dims,
            } => write!(
                f,
                "model has K={}, I={}, O={}; this controller holds K=1..={capacity}, I={}, O={}",
                found.0, found.1, found.2, dims.0, dims.1
            ),
            ModelError::Length => write!(f, "model content length does not match its header"),
            ModelError::NonFinite { index } => write!(f, "model value #{index} is not finite"),
            ModelError::TimeSpan => write!(f, "model time span t1 <= t0"),
            ModelError::TimeBeyond { t1 } => write!(
                f,
                "model time span ends at {t1} s, beyond the {MAX_MODEL_TIME_S} s the controller's \
                 progress frame carries (demonstrations longer than that cannot be played)"
            ),
            ModelError::NegativePrior { component } => {
                write!(f, "component {component}: negative prior")
            }
            ModelError::PriorSum { sum } => write!(f, "priors sum to {sum}, not 1"),
            ModelError::NotSymmetric { component } => {
                write!(f, "component {component}: covariance not symmetric")
            }
            ModelError::NotPositiveDefinite { component } => {
                write!(f, "component {component}: covariance not positive definite")
            }
            ModelError::BufferTooSmall => write!(f, "output buffer too small for the model"),
        }
    }
}

impl core::error::Error for ModelError {}

/// The latest model time a model may span, s: the progress frame carries model time as a `u16` of
/// milliseconds. Files whose span ends later are refused when read and when written.
pub const MAX_MODEL_TIME_S: f32 = 65.535;

/// Size in bytes of a model file with this header.
pub fn encoded_len(h: &Header) -> usize {
    let mut buf = [0u8; 32];
    let head = postcard::to_slice(h, &mut buf)
        .map(|s| s.len())
        .unwrap_or(32);
    head.saturating_add(h.values_len()).saturating_add(4)
}

/// The 4 bytes at `at` of `buf`, if there are 4.
fn word(buf: &[u8], at: usize) -> Option<[u8; 4]> {
    let b = buf.get(at..at.checked_add(4)?)?;
    Some([*b.first()?, *b.get(1)?, *b.get(2)?, *b.get(3)?])
}

/// The 4 bytes at `at` of `buf` to write, if there is room.
fn word_mut(buf: &mut [u8], at: usize) -> Option<&mut [u8]> {
    buf.get_mut(at..at.checked_add(4)?)
}

/// Write a model file into `out`: the header, then `values` (exactly `h.value_count()` of them, in the
/// order the format defines), then the checksum. Returns the length written.
pub fn encode(
    h: &Header,
    values: impl IntoIterator<Item = f32>,
    out: &mut [u8],
) -> Result<usize, ModelError> {
    if h.t1 > MAX_MODEL_TIME_S {
        return Err(ModelError::TimeBeyond { t1: h.t1 });
    }
    let mut n = postcard::to_slice(h, out)
        .map_err(|_| ModelError::BufferTooSmall)?
        .len();
    let mut count = 0usize;
    for v in values {
        let dst = word_mut(out, n).ok_or(ModelError::BufferTooSmall)?;
        dst.copy_from_slice(&v.to_le_bytes());
        n = n.saturating_add(4);
        count = count.saturating_add(1);
    }
    if count != h.value_count() {
        return Err(ModelError::Length);
    }
    let crc = CRC32.checksum(out.get(..n).ok_or(ModelError::BufferTooSmall)?);
    word_mut(out, n)
        .ok_or(ModelError::BufferTooSmall)?
        .copy_from_slice(&crc.to_le_bytes());
    Ok(n.saturating_add(4))
}

/// Check length, checksum, magic and version; return the header and the value bytes.
pub fn parse(bytes: &[u8]) -> Result<(Header, &[u8]), ModelError> {
    let too_short = ModelError::TooShort { len: bytes.len() };
    if bytes.len() < 8 {
        return Err(too_short);
    }
    let (content, tail) = bytes
        .split_at_checked(bytes.len().saturating_sub(4))
        .ok_or(too_short)?;
    let stored = u32::from_le_bytes(word(tail, 0).ok_or(too_short)?);
    let computed = CRC32.checksum(content);
    if stored != computed {
        return Err(ModelError::Checksum { stored, computed });
    }
    if content.get(..4) != Some(&MAGIC[..]) {
        return Err(ModelError::BadMagic);
    }
    let (h, rest): (Header, &[u8]) =
        postcard::take_from_bytes(content).map_err(|_| ModelError::Length)?;
    if h.version != VERSION {
        return Err(ModelError::Version { found: h.version });
    }
    if rest.len() != h.values_len() {
        return Err(ModelError::Length);
    }
    if !h.t0.is_finite() || !h.t1.is_finite() {
        return Err(ModelError::NonFinite { index: usize::MAX });
    }
    if h.t1 <= h.t0 {
        return Err(ModelError::TimeSpan);
    }
    if h.t1 > MAX_MODEL_TIME_S {
        return Err(ModelError::TimeBeyond { t1: h.t1 });
    }
    Ok((h, rest))
}

/// The `index`-th f32 of the value bytes, checked finite (callers check the length first).
pub fn value(values: &[u8], index: usize) -> Result<f32, ModelError> {
    let at = index.checked_mul(4).ok_or(ModelError::Length)?;
    let v = f32::from_le_bytes(word(values, at).ok_or(ModelError::Length)?);
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ModelError::NonFinite { index })
    }
}
