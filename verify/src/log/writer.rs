//! Writes a `/gpo/step` log: one channel, chunked, CRCs on, atomically renamed into place when finished.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::{WriteOptions, Writer};
use tempfile::NamedTempFile;

use super::error::LogError;
use super::meta::{LogMeta, METADATA_NAME};
use super::step::{self, Step, BINARY_ENCODING, JSON_ENCODING, JSON_SCHEMA, SCHEMA_NAME, TOPIC};

/// Message encoding of a log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Encoding {
    /// `json` with a `jsonschema` schema: Foxglove plots it.
    #[default]
    Json,
    /// The compact binary form of [`step`]: for cartpole-hard steps 0.73× the
    /// JSON file (zstd chunks) and 2.9× as fast to read (`cargo bench --bench replay`).
    Binary,
}

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    /// Uncompressed chunks.
    None,
    /// zstd (the MCAP default).
    #[default]
    Zstd,
    /// lz4.
    Lz4,
}

/// How a log is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WriterOptions {
    /// Message encoding.
    pub encoding: Encoding,
    /// Chunk compression.
    pub compression: Compression,
    /// Replace an existing file (otherwise its existence is an error).
    pub overwrite: bool,
}

/// A log being written; nothing appears at `path` until [`LogWriter::finish`].
pub struct LogWriter {
    path: PathBuf,
    tmp: NamedTempFile,
    /// Registers `tmp` for removal if a signal ends the process.
    _token: gpo_export::temporaries::Token,
    mcap: Writer<BufWriter<File>>,
    channel: u16,
    meta: LogMeta,
    encoding: Encoding,
    overwrite: bool,
    written: u64,
}

impl std::fmt::Debug for LogWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogWriter")
            .field("path", &self.path)
            .field("written", &self.written)
            .finish_non_exhaustive()
    }
}

fn mcap_err(path: &Path, e: mcap::McapError) -> LogError {
    LogError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    }
}

impl LogWriter {
    /// Starts a log at `path` with its metadata record.
    pub fn create(path: &Path, meta: &LogMeta, opts: WriterOptions) -> Result<LogWriter, LogError> {
        let io = |source| LogError::Io {
            path: path.to_path_buf(),
            source,
        };
        if !opts.overwrite && path.exists() {
            return Err(io(std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "exists; pass --force to replace it",
            )));
        }
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let mut builder = tempfile::Builder::new();
        builder.prefix(".gpo-log-");
        // A log is an ordinary file: 0666 less the umask, not tempfile's 0600.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            builder.permissions(std::fs::Permissions::from_mode(0o666));
        }
        let (tmp, token) = gpo_export::temporaries::create(|| {
            let t = builder.tempfile_in(dir)?;
            let p = t.path().to_owned();
            Ok((t, p))
        })
        .map_err(io)?;
        let file = tmp.as_file().try_clone().map_err(io)?;
        let compression = match opts.compression {
            Compression::None => None,
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
        };
        let options = WriteOptions::new()
            .profile("")
            .library(concat!("gpo-verify ", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            .calculate_chunk_crcs(true)
            .calculate_data_section_crc(true)
            .calculate_summary_section_crc(true);
        let mut mcap =
            Writer::with_options(BufWriter::new(file), options).map_err(|e| mcap_err(path, e))?;
        let (schema, encoding) = match opts.encoding {
            Encoding::Json => (
                mcap.add_schema(SCHEMA_NAME, "jsonschema", JSON_SCHEMA.as_bytes())
                    .map_err(|e| mcap_err(path, e))?,
                JSON_ENCODING,
            ),
            Encoding::Binary => (0, BINARY_ENCODING),
        };
        let channel = mcap
            .add_channel(schema, TOPIC, encoding, &BTreeMap::new())
            .map_err(|e| mcap_err(path, e))?;
        mcap.write_metadata(&Metadata {
            name: METADATA_NAME.into(),
            metadata: meta.to_map(),
        })
        .map_err(|e| mcap_err(path, e))?;
        Ok(LogWriter {
            path: path.to_path_buf(),
            tmp,
            _token: token,
            mcap,
            channel,
            meta: meta.clone(),
            encoding: opts.encoding,
            overwrite: opts.overwrite,
            written: 0,
        })
    }

    /// Appends one step; its lengths must match the metadata.
    pub fn write(&mut self, s: &Step) -> Result<(), LogError> {
        let at = |f: &str| format!("message[{}].{f}", self.written);
        let check = |name: &str, got: usize, want: usize| {
            if got == want {
                Ok(())
            } else {
                Err(LogError::format(
                    &self.path,
                    at(name),
                    format!("has {got} entries, metadata says {want}"),
                ))
            }
        };
        check("obs", s.obs.len(), self.meta.obs_dim)?;
        check("action", s.action.len(), self.meta.action_dim)?;
        if let (Some(st), Some(d)) = (&s.state, self.meta.state_dim) {
            check("state", st.len(), d)?;
        }
        let data = match self.encoding {
            Encoding::Json => {
                if let Some((field, value)) = step::first_non_finite(s) {
                    return Err(LogError::NotRepresentable {
                        path: self.path.clone(),
                        field: at(&field),
                        value,
                    });
                }
                step::encode_json(s)
            }
            Encoding::Binary => step::encode_binary(s)
                .map_err(|e| LogError::format(&self.path, at("body"), e.to_string()))?,
        };
        let header = MessageHeader {
            channel_id: self.channel,
            sequence: self.written as u32,
            log_time: s.log_time,
            publish_time: s.log_time,
        };
        self.mcap
            .write_to_known_channel(&header, &data)
            .map_err(|e| mcap_err(&self.path, e))?;
        self.written += 1;
        Ok(())
    }

    /// Writes the summary and footer and moves the file into place; returns
    /// the number of steps written.
    pub fn finish(mut self) -> Result<u64, LogError> {
        let path = self.path.clone();
        let io = |source| LogError::Io {
            path: path.clone(),
            source,
        };
        self.mcap.finish().map_err(|e| mcap_err(&path, e))?;
        let mut inner = self.mcap.into_inner();
        inner.flush().map_err(io)?;
        let file = inner.into_inner().map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        let persisted = if self.overwrite {
            self.tmp.persist(&path)
        } else {
            self.tmp.persist_noclobber(&path)
        };
        persisted.map_err(|e| io(e.error))?;
        Ok(self.written)
    }
}
