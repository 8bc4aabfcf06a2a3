//! A whole file with a checksum (manifests, snapshots): an 8-byte magic naming what it
//! is, the payload's length (u64 LE) and CRC-32C (u32 LE), then the payload; written
//! through [`atomic_file::replace`](super::atomic_file::replace), so a reader finds the old
//! file or the new one, and a damaged one is told apart from a good one.

use std::io;
use std::path::{Path, PathBuf};

use crate::storage::atomic_file;

const HEADER_BYTES: usize = 8 + 8 + 4;

/// Why a checked file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CheckedFileError {
    /// The operating system refused.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What it said.
        source: io::Error,
    },
    /// The file is not what it should be, or its bytes changed.
    #[error("{path}: {reason}")]
    Damaged {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// Replaces the file at `path` with `payload` under `magic`, atomically and durably.
pub fn write(path: &Path, magic: &[u8; 8], payload: &[u8]) -> io::Result<()> {
    let mut bytes = Vec::with_capacity(HEADER_BYTES + payload.len());
    bytes.extend_from_slice(magic);
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&crc32c::crc32c(payload).to_le_bytes());
    bytes.extend_from_slice(payload);
    atomic_file::replace(path, &bytes)
}

/// The payload of the file at `path`, `None` if there is none.
pub fn read(path: &Path, magic: &[u8; 8]) -> Result<Option<Vec<u8>>, CheckedFileError> {
    let damaged = |reason: String| CheckedFileError::Damaged {
        path: path.to_owned(),
        reason,
    };
    let Some(mut bytes) = atomic_file::read(path).map_err(|source| CheckedFileError::Io {
        path: path.to_owned(),
        source,
    })?
    else {
        return Ok(None);
    };
    if bytes.len() < HEADER_BYTES {
        return Err(damaged(format!("{} bytes, shorter than its header", bytes.len())));
    }
    if bytes[..8] != magic[..] {
        return Err(damaged(format!(
            "does not start with {:?}",
            String::from_utf8_lossy(magic)
        )));
    }
    let length = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes"));
    let crc = u32::from_le_bytes(bytes[16..20].try_into().expect("4 bytes"));
    let payload_bytes = (bytes.len() - HEADER_BYTES) as u64;
    if length != payload_bytes {
        return Err(damaged(format!(
            "its header says {length} bytes of payload, the file has {payload_bytes}"
        )));
    }
    let payload = bytes.split_off(HEADER_BYTES);
    if crc32c::crc32c(&payload) != crc {
        return Err(damaged("the payload's checksum does not match".into()));
    }
    Ok(Some(payload))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_back_what_was_written_and_names_every_kind_of_damage() {
        let dir = std::env::temp_dir().join(format!("seamap-checked-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("file");
        assert!(read(&path, b"SMTEST01").unwrap().is_none());
        write(&path, b"SMTEST01", b"payload").unwrap();
        assert_eq!(read(&path, b"SMTEST01").unwrap().unwrap(), b"payload");
        let good = std::fs::read(&path).unwrap();
        let reason = |bytes: &[u8], magic: &[u8; 8]| {
            std::fs::write(&path, bytes).unwrap();
            match read(&path, magic) {
                Err(CheckedFileError::Damaged { reason, .. }) => reason,
                other => panic!("{other:?}"),
            }
        };
        assert!(reason(&good, b"SMOTHER1").contains("does not start"));
        assert!(reason(&good[..good.len() - 1], b"SMTEST01").contains("the file has 6"));
        assert!(reason(&good[..5], b"SMTEST01").contains("shorter than its header"));
        let mut flipped = good.clone();
        *flipped.last_mut().unwrap() ^= 1;
        assert!(reason(&flipped, b"SMTEST01").contains("checksum"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
