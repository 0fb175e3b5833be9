//! The stored form of a LUT set: a versioned, checksummed blob that another process (a replica
//! behind the same load balancer, through the server's store) can read back instead of
//! building the set again. Pure computation: bytes in, bytes out; no I/O, no async.
//!
//! Layout, every integer and float little-endian:
//!
//! ```text
//! 0   magic          8 bytes  "SKYLUT\r\n"
//! 8   format         u32      FORMAT_VERSION (this layout)
//! 12  header bytes   u32      length of the header section
//! 16  payload bytes  u64      length of the payload
//! 24  checksum       u32      CRC-32 (IEEE) of header section and payload
//! 28  reserved       u32      0
//! 32  header         crate version, the canonical key the set answers (`LutKey::canonical`),
//!                    the plan (what was built and skipped, and why)
//!     payload        domain, shell, column table, channel groups (each table's shape, then
//!                    its texels as f32), sky-view table, order report, timings
//! ```
//!
//! Texels are written straight from the tables into the blob and read straight from the blob
//! into the new tables: one copy each way. A blob that fails any check — magic, format, crate
//! version, lengths, checksum, key, or a malformed field — is refused with a [`StoredError`];
//! nothing of it is used. The media are not stored: they are a function of the atmosphere,
//! whose canonical key the header holds.

mod read;
mod write;

use super::{LutKey, LutOptions, LutSet};
use crate::atmosphere::Atmosphere;
use read::In;
use std::fmt;
use std::sync::Arc;
use write::Out;

/// The first eight bytes of every stored set.
pub const MAGIC: [u8; 8] = *b"SKYLUT\r\n";
/// The version of this layout; raised whenever it changes.
pub const FORMAT_VERSION: u32 = 7;
/// The crate that wrote a set must be the one reading it: tables may change between versions.
const CRATE_VERSION: &str = env!("CARGO_PKG_VERSION");
const FIXED: usize = 32;

/// Why a blob was refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StoredError {
    /// Shorter than its fixed header, or than the lengths the header gives.
    Truncated,
    BadMagic,
    /// Written in another layout.
    Format(u32),
    /// Written by another version of the crate.
    CrateVersion(String),
    /// Longer than the lengths the header gives.
    TrailingBytes,
    Checksum {
        stored: u32,
        computed: u32,
    },
    /// The set of another key (a hash collision or a misplaced value).
    WrongKey,
    /// A field out of its range (an unknown tag, a size that does not add up).
    Malformed(&'static str),
}

impl fmt::Display for StoredError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StoredError::Truncated => f.write_str("truncated"),
            StoredError::BadMagic => f.write_str("not a stored LUT set (bad magic)"),
            StoredError::Format(v) => write!(f, "format {v}, this build reads {FORMAT_VERSION}"),
            StoredError::CrateVersion(v) => {
                write!(f, "written by skyserve {v}, this is {CRATE_VERSION}")
            }
            StoredError::TrailingBytes => f.write_str("bytes after the payload"),
            StoredError::Checksum { stored, computed } => {
                write!(f, "checksum {computed:08x}, header says {stored:08x}")
            }
            StoredError::WrongKey => f.write_str("the set of another key"),
            StoredError::Malformed(what) => write!(f, "malformed: {what}"),
        }
    }
}

impl std::error::Error for StoredError {}

type Result<T> = std::result::Result<T, StoredError>;

/// The stored form of `set`, which answers requests for `key` (the key it was built for,
/// which may name a smaller domain than the set's own: a scene seen from space gets the full
/// set).
pub fn write(set: &LutSet, key: &LutKey) -> Vec<u8> {
    let mut header = Out(Vec::with_capacity(4096));
    header.str(CRATE_VERSION);
    header.str(&key.canonical());
    header.plan(&set.plan);
    let mut out = Out(Vec::with_capacity(
        FIXED + header.0.len() + set.bytes() + 4096,
    ));
    out.0.extend_from_slice(&MAGIC);
    out.u32(FORMAT_VERSION);
    out.u32(header.0.len() as u32);
    out.u64(0); // payload length, patched below
    out.u32(0); // checksum, patched below
    out.u32(0);
    out.0.extend_from_slice(&header.0);
    let payload_at = out.0.len();
    out.payload(set);
    let payload_len = (out.0.len() - payload_at) as u64;
    out.0[16..24].copy_from_slice(&payload_len.to_le_bytes());
    let crc = crc32fast::hash(&out.0[FIXED..]);
    out.0[24..28].copy_from_slice(&crc.to_le_bytes());
    out.0
}

/// The set `blob` holds, if it is whole, of this layout and crate version, and the set of
/// `key`; `atmosphere` and `options` are those `key` was made from.
pub fn read(
    blob: &[u8],
    atmosphere: Arc<Atmosphere>,
    options: LutOptions,
    key: &LutKey,
) -> Result<LutSet> {
    let fixed = blob.get(..FIXED).ok_or(StoredError::Truncated)?;
    if fixed[..8] != MAGIC {
        return Err(StoredError::BadMagic);
    }
    let mut f = In(&fixed[8..]);
    let format = f.u32()?;
    if format != FORMAT_VERSION {
        return Err(StoredError::Format(format));
    }
    let header_len = f.u32()? as usize;
    let payload_len = usize::try_from(f.u64()?).map_err(|_| StoredError::Truncated)?;
    let stored = f.u32()?;
    let total = header_len
        .checked_add(payload_len)
        .and_then(|n| n.checked_add(FIXED))
        .ok_or(StoredError::Truncated)?;
    if blob.len() < total {
        return Err(StoredError::Truncated);
    }
    if blob.len() > total {
        return Err(StoredError::TrailingBytes);
    }
    let computed = crc32fast::hash(&blob[FIXED..]);
    if computed != stored {
        return Err(StoredError::Checksum { stored, computed });
    }
    let mut h = In(&blob[FIXED..FIXED + header_len]);
    let version = h.str()?;
    if version != CRATE_VERSION {
        return Err(StoredError::CrateVersion(version.to_string()));
    }
    if h.str()? != key.canonical() {
        return Err(StoredError::WrongKey);
    }
    let plan = h.plan()?;
    let mut p = In(&blob[FIXED + header_len..]);
    let set = p.payload(atmosphere, options, plan)?;
    if !p.0.is_empty() {
        return Err(StoredError::Malformed("payload longer than its fields"));
    }
    Ok(set)
}
