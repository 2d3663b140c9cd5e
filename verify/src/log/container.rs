//! The MCAP container, read defensively: CRCs are verified before any record body is parsed.
//!
//! mcap 0.26's readers, at their defaults, trust lengths and skip CRCs: a
//! flipped length asks for an enormous allocation (the process aborts), some
//! damaged records panic while parsing (e.g. an attachment body shorter than
//! its CRC field is sliced at `len - 4`), and flipped payload bytes come back
//! as wrong messages. This module reads in two passes:
//!
//! 1. *Framing.* `sans_io::LinearReader` with `emit_chunks` walks the top-level
//!    records without parsing them, with a record length limit and the data-
//!    and summary-section CRCs on. Every record's byte offset is known here.
//! 2. *Parsing.* Only the records of pass 1 are parsed. A chunk is decompressed
//!    whole, into a buffer of the size it declares (checked against the limit
//!    first), and its records are framed and parsed only once its own CRC has
//!    matched, so a damaged chunk yields nothing. (mcap's `ChunkReader` would
//!    size its buffer from each inner record's unchecked length.)
//!    A panic inside the mcap parser (possible only for a record no CRC covers,
//!    e.g. in a truncated file) is caught and reported as corruption.
//!
//! A truncated file gives every record that ended before the cut (whole
//! chunks only) and a [`ScanError`] whose offset is where the last complete
//! record ended.

use std::panic::{catch_unwind, AssertUnwindSafe};

use std::io::Read;

use mcap::records::{op, ChunkHeader, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;

/// Limits of the reader.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadOptions {
    /// Largest record, and largest chunk before or after decompression,
    /// accepted (bytes). Our writer's chunks are about 1 MiB.
    pub record_length_limit: usize,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            record_length_limit: 256 << 20,
        }
    }
}

/// How a scan stopped early.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ScanErrorKind {
    /// The bytes ran out inside a record or before the footer.
    Truncated,
    /// Anything else: magic, CRC, length limit, unparseable record.
    Corrupt,
}

/// Where and why a scan stopped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{} at byte {offset}: {reason}", match kind { ScanErrorKind::Truncated => "truncated", ScanErrorKind::Corrupt => "corrupt" })]
pub struct ScanError {
    /// Truncation or corruption.
    pub kind: ScanErrorKind,
    /// Byte offset: for truncation, where the last complete record ended; for
    /// corruption, the start of the record (or chunk) at fault, or how far
    /// framing got.
    pub offset: u64,
    /// What was wrong.
    pub reason: String,
}

/// The records of a file in file order, chunks flattened, each with the
/// offset of its top-level record (a record from a chunk has its chunk's offset).
#[derive(Debug, Default)]
pub struct Scan {
    /// `(offset, record)`.
    pub records: Vec<(u64, Record<'static>)>,
    /// Why the scan stopped before the end, if it did.
    pub error: Option<ScanError>,
}

impl Scan {
    /// The messages stably sorted by `log_time` (ties keep file order), as an
    /// indexed reader delivers them.
    pub fn messages_by_time(&self) -> Vec<&Record<'static>> {
        let mut m: Vec<&Record<'static>> = self
            .records
            .iter()
            .map(|(_, r)| r)
            .filter(|r| matches!(r, Record::Message { .. }))
            .collect();
        m.sort_by_key(|r| match r {
            Record::Message { header, .. } => header.log_time,
            _ => 0,
        });
        m
    }
}

const MAGIC_LEN: u64 = 8;

/// Reads every record of `bytes` (a whole MCAP file).
pub fn scan(bytes: &[u8], opts: ReadOptions) -> Scan {
    let (frames, framing_error) = frame(bytes, opts);
    let mut out = Scan::default();
    for (offset, opcode, body) in frames {
        if let Err(e) = parse_into(&mut out.records, offset, opcode, body, opts) {
            out.error = Some(e);
            return out;
        }
    }
    out.error = framing_error;
    out
}

/// A top-level record: `(offset, opcode, body)`.
type Frame<'a> = (u64, u8, &'a [u8]);

/// Pass 1: top-level records `(offset, opcode, body)`, CRC-checked where the
/// file has CRCs, and the error that stopped framing.
fn frame(bytes: &[u8], opts: ReadOptions) -> (Vec<Frame<'_>>, Option<ScanError>) {
    let options = LinearReaderOptions::default()
        .with_emit_chunks(true)
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true)
        // No top-level record can be longer than the file.
        .with_record_length_limit(opts.record_length_limit.min(bytes.len()));
    let mut reader = LinearReader::new_with_options(options);
    let mut fed = 0usize;
    let mut frames = Vec::new();
    let mut pos = MAGIC_LEN;
    let mut ran_out = false;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let n = need.min(bytes.len() - fed);
                ran_out |= n == 0;
                reader.insert(n).copy_from_slice(&bytes[fed..fed + n]);
                reader.notify_read(n);
                fed += n;
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                let start = pos;
                pos += 9 + data.len() as u64;
                // The body lives in the reader's buffer; find it in `bytes` to
                // keep a borrow of the file instead of a copy.
                let lo = usize::try_from(start + 9).unwrap_or(usize::MAX);
                match bytes.get(lo..lo + data.len()) {
                    Some(body) => frames.push((start, opcode, body)),
                    None => {
                        return (frames, Some(corrupt(start, "record lies outside the file")));
                    }
                }
            }
            Err(e) => {
                let crc = matches!(
                    e,
                    McapError::BadDataCrc { .. } | McapError::BadSummaryCrc { .. }
                );
                // A record longer than what is left of the file (the framing
                // limit is the file's length) is where a truncated file was cut.
                let past_end = match e {
                    McapError::RecordTooLarge { len, .. }
                        if len <= opts.record_length_limit as u64 =>
                    {
                        Some(len)
                    }
                    _ => None,
                };
                let error = if let Some(len) = past_end {
                    ScanError {
                        kind: ScanErrorKind::Truncated,
                        offset: pos,
                        reason: format!(
                            "the record starting there declares {len} bytes, but only {} follow",
                            (bytes.len() as u64).saturating_sub(pos + 9)
                        ),
                    }
                } else if ran_out && !crc {
                    ScanError {
                        kind: ScanErrorKind::Truncated,
                        offset: pos.min(bytes.len() as u64),
                        reason: e.to_string(),
                    }
                } else {
                    corrupt(pos, &e.to_string())
                };
                return (frames, Some(error));
            }
        }
    }
    (frames, None)
}

/// The chunk's records, decompressed into a buffer no larger than the size it
/// declares (already checked against the limit) and checked against its CRC.
pub(crate) fn decompress_checked(header: &ChunkHeader, data: &[u8]) -> Result<Vec<u8>, String> {
    let n = usize::try_from(header.uncompressed_size).map_err(|e| e.to_string())?;
    let plain = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => zstd::bulk::decompress(data, n).map_err(|e| format!("zstd: {e}"))?,
        "lz4" => {
            let mut out = Vec::with_capacity(n);
            lz4::Decoder::new(data)
                .and_then(|d| d.take(n as u64 + 1).read_to_end(&mut out))
                .map_err(|e| format!("lz4: {e}"))?;
            out
        }
        other => {
            return Err(format!(
                "compression {other:?} is not supported (zstd, lz4 or none)"
            ))
        }
    };
    if plain.len() != n {
        return Err(format!(
            "decompressed to {} bytes, header says {n}",
            plain.len()
        ));
    }
    if header.uncompressed_crc != 0 {
        let got = crc32fast::hash(&plain);
        if got != header.uncompressed_crc {
            return Err(format!(
                "CRC mismatch: header {:08x}, data {got:08x}",
                header.uncompressed_crc
            ));
        }
    }
    Ok(plain)
}

/// `(opcode, body, rest)` of the record at the front of `buf`, if it fits.
fn split_record(buf: &[u8]) -> Option<(u8, &[u8], &[u8])> {
    let (&opcode, rest) = buf.split_first()?;
    let len = u64::from_le_bytes(rest.get(..8)?.try_into().ok()?);
    let len = usize::try_from(len).ok()?;
    let body = rest.get(8..8usize.checked_add(len)?)?;
    Some((opcode, body, &rest[8 + len..]))
}

fn corrupt(offset: u64, reason: &str) -> ScanError {
    ScanError {
        kind: ScanErrorKind::Corrupt,
        offset,
        reason: reason.to_string(),
    }
}

/// Runs the mcap parser, turning a panic into an error.
pub(crate) fn guarded<T>(f: impl FnOnce() -> Result<T, McapError>) -> Result<T, String> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(e.to_string()),
        Err(_) => Err("the mcap parser panicked on this record".into()),
    }
}

/// Pass 2 for one top-level record.
fn parse_into(
    out: &mut Vec<(u64, Record<'static>)>,
    offset: u64,
    opcode: u8,
    body: &[u8],
    opts: ReadOptions,
) -> Result<(), ScanError> {
    let record = guarded(|| mcap::parse_record(opcode, body).map(Record::into_owned))
        .map_err(|r| corrupt(offset, &format!("record with opcode {opcode:#04x}: {r}")))?;
    let Record::Chunk { header, data } = record else {
        out.push((offset, record));
        return Ok(());
    };
    debug_assert_eq!(opcode, op::CHUNK);
    if header.uncompressed_size > opts.record_length_limit as u64 {
        return Err(corrupt(
            offset,
            &format!(
                "chunk declares {} uncompressed bytes, above the {}-byte limit",
                header.uncompressed_size, opts.record_length_limit
            ),
        ));
    }
    let plain =
        decompress_checked(&header, &data).map_err(|r| corrupt(offset, &format!("chunk: {r}")))?;
    let mut inner = Vec::new();
    let mut rest = &plain[..];
    while !rest.is_empty() {
        let (opcode, body, tail) = split_record(rest)
            .ok_or_else(|| corrupt(offset, "chunk: a record inside it runs past its end"))?;
        let record =
            guarded(|| mcap::parse_record(opcode, body).map(Record::into_owned)).map_err(|r| {
                corrupt(
                    offset,
                    &format!("chunk: record with opcode {opcode:#04x}: {r}"),
                )
            })?;
        inner.push((offset, record));
        rest = tail;
    }
    out.extend(inner);
    Ok(())
}
