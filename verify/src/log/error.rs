//! Typed errors of the log reader and writer: each names the file, what was wrong and where.

use std::path::PathBuf;

use super::container::{ScanError, ScanErrorKind};

/// Why a log could not be read or written.
///
/// `offset` is a byte offset into the file; `field` a path such as
/// `message[12].obs[3]` or `metadata.gpo.obs_dim`.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// Opening, reading or writing the file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The file ends inside a record: everything before `offset` was read.
    #[error("{}: truncated at byte {offset} (file is {len} bytes): {reason}", path.display())]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Where the last complete record ended.
        offset: u64,
        /// File length.
        len: u64,
        /// What the reader was waiting for.
        reason: String,
    },
    /// The MCAP structure is damaged (bad magic, CRC mismatch, a record
    /// longer than allowed, an unparseable record).
    #[error("{}: corrupt MCAP near byte {offset}: {reason}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Start of the record (or chunk) the problem was found in.
        offset: u64,
        /// What was wrong.
        reason: String,
    },
    /// Reading on would pass a [`crate::log::ReadOptions`] limit (a chunk's
    /// size, the total decompressed, or what the reader keeps).
    #[error("{}: near byte {offset}: {reason}", path.display())]
    Limit {
        /// The file.
        path: PathBuf,
        /// Start of the record (or chunk) that would pass the limit.
        offset: u64,
        /// Which limit and by how much.
        reason: String,
    },
    /// The MCAP is sound but its content does not follow the `/gpo/step` format.
    #[error("{}: {field}: {reason}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// Which part, e.g. `message[3].obs` or `metadata.gpo.version`.
        field: String,
        /// What was found and what was expected.
        reason: String,
    },
    /// A value cannot be written in the chosen encoding.
    #[error("{}: {field} is {value}, which JSON cannot carry (use the binary encoding)", path.display())]
    NotRepresentable {
        /// The file being written.
        path: PathBuf,
        /// Which value.
        field: String,
        /// The value.
        value: f64,
    },
}

impl LogError {
    /// The error of a container walk that stopped early, for the file at `path` of `len` bytes.
    pub(crate) fn from_scan(path: &std::path::Path, e: ScanError, len: u64) -> Self {
        let path = path.to_path_buf();
        match e.kind {
            ScanErrorKind::Truncated => LogError::Truncated {
                path,
                offset: e.offset,
                len,
                reason: e.reason,
            },
            ScanErrorKind::Corrupt => LogError::Corrupt {
                path,
                offset: e.offset,
                reason: e.reason,
            },
            ScanErrorKind::Limit => LogError::Limit {
                path,
                offset: e.offset,
                reason: e.reason,
            },
        }
    }

    /// A [`LogError::Format`] for `path`.
    pub(crate) fn format(
        path: &std::path::Path,
        field: impl Into<String>,
        reason: impl Into<String>,
    ) -> Self {
        LogError::Format {
            path: path.to_path_buf(),
            field: field.into(),
            reason: reason.into(),
        }
    }
}
