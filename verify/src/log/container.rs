//! The MCAP container, read defensively and in bounded memory: CRCs are verified and every length is checked against its enclosing record before any body is parsed or allocated.
//!
//! mcap 0.26's readers, at their defaults, trust lengths and skip CRCs: a
//! flipped string length asks for an allocation of up to 4 GiB before it is
//! checked (the process aborts), some damaged records panic while parsing
//! (an attachment body shorter than its CRC field is sliced at `len - 4`),
//! flipped payload bytes come back as wrong messages, and a chunk is
//! decompressed into a buffer of the size it declares. This module walks a
//! file once, record by record:
//!
//! - *Framing.* `sans_io::LinearReader` with `emit_chunks` walks the top-level
//!   records without parsing them, with a record length limit (never above
//!   the file's length) and the data- and summary-section CRCs on. Every
//!   record's byte offset is known here.
//! - *Lengths.* Before mcap parses a record, [`check_layout`] walks its
//!   fields and checks every string, byte array and map length against the
//!   bytes of the record that are left, so no parse allocates more than the
//!   record holds and none can panic on a short body.
//! - *Chunks.* One at a time, into one reused buffer: a chunk's declared
//!   size is checked against [`ReadOptions::record_length_limit`] and the
//!   running total against [`ReadOptions::decompressed_limit`], it is
//!   decompressed as a stream that stops one byte past the declared size (so
//!   the buffer grows with what really comes out, not with what the header
//!   claims), and its records are parsed and handed on only once its own CRC
//!   has matched and all of them have parsed, so a damaged chunk yields nothing.
//! - A panic inside the mcap parser (none is known once lengths are checked)
//!   is still caught and reported as corruption.
//!
//! Nothing is kept: [`walk`] hands each record to a visitor, borrowed from the
//! file or the chunk buffer, and the visitor keeps what it needs (the step
//! reader keeps decoded steps and counts them against
//! [`ReadOptions::retained_limit`]). [`scan`] is the visitor that keeps every
//! record, for tests and the conformance corpus.
//!
//! A truncated file gives every record that ended before the cut (whole
//! chunks only) and a [`ScanError`] whose offset is where the last complete
//! record ended.

use std::io::Read;
use std::ops::ControlFlow;
use std::panic::{catch_unwind, AssertUnwindSafe};

use mcap::records::{ChunkHeader, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;

use super::layout::check_layout;

/// Limits of the readers: what a file may make them allocate or do.
///
/// [`ReadOptions::with_max_memory`] derives all three from one budget (the
/// CLI's `--max-memory`); the default budget is [`DEFAULT_MAX_MEMORY`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadOptions {
    /// Largest record, and largest chunk before or after decompression,
    /// accepted (bytes): the most the chunk buffer can grow to. Our writer's
    /// chunks are about 1 MiB, mcap's default 768 KiB.
    pub record_length_limit: usize,
    /// Bytes all chunks of a file may decompress to together. Bounds the time
    /// a small file can cost (zstd decompresses ~1 GiB/s): a 354 KB file of
    /// well-formed chunks can declare 10 GB.
    pub decompressed_limit: u64,
    /// Bytes a reader may keep: the step reader's estimate of its decoded
    /// steps, or [`scan`]'s of its owned records.
    pub retained_limit: usize,
}

/// The default memory budget of a read, 256 MiB: with it, reading any file
/// of up to 10 MB stays below 256 MiB resident (measured in
/// `verify/tests/memory.rs`).
pub const DEFAULT_MAX_MEMORY: u64 = 256 << 20;

impl ReadOptions {
    /// The limits for a memory budget of `bytes` (beyond the file itself,
    /// which is read whole): a quarter for the chunk buffer, half for what is
    /// kept, and 16× the budget of decompression in total.
    pub fn with_max_memory(bytes: u64) -> Self {
        let quarter = usize::try_from(bytes / 4).unwrap_or(usize::MAX);
        let half = usize::try_from(bytes / 2).unwrap_or(usize::MAX);
        ReadOptions {
            record_length_limit: quarter,
            decompressed_limit: bytes.saturating_mul(16),
            retained_limit: half,
        }
    }
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions::with_max_memory(DEFAULT_MAX_MEMORY)
    }
}

/// How a scan stopped early.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ScanErrorKind {
    /// The bytes ran out inside a record or before the footer.
    Truncated,
    /// Anything else: magic, CRC, length limit, unparseable record.
    Corrupt,
    /// The file is sound so far but reading on would pass a [`ReadOptions`] limit.
    Limit,
}

/// Where and why a scan stopped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{} at byte {offset}: {reason}", match kind {
    ScanErrorKind::Truncated => "truncated",
    ScanErrorKind::Corrupt => "corrupt",
    ScanErrorKind::Limit => "over a memory limit",
})]
pub struct ScanError {
    /// Truncation, corruption or a limit.
    pub kind: ScanErrorKind,
    /// Byte offset: for truncation, where the last complete record ended; for
    /// corruption or a limit, the start of the record (or chunk) at fault, or
    /// how far framing got.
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

/// Bytes an owned record costs beyond its payload, for [`scan`]'s count.
const RECORD_OVERHEAD: usize = 160;

/// Reads every record of `bytes` (a whole MCAP file) into memory, up to
/// [`ReadOptions::retained_limit`].
pub fn scan(bytes: &[u8], opts: ReadOptions) -> Scan {
    let mut out = Scan::default();
    let mut kept = 0usize;
    let mut over = None;
    let error = walk(bytes, opts, &mut |offset, record| {
        kept = kept.saturating_add(RECORD_OVERHEAD + payload_len(&record));
        if kept > opts.retained_limit {
            over = Some(limit(
                offset,
                format!(
                    "the records read so far take more than the {}-byte limit",
                    opts.retained_limit
                ),
            ));
            return ControlFlow::Break(());
        }
        out.records.push((offset, record.into_owned()));
        ControlFlow::Continue(())
    });
    out.error = over.or(error);
    out
}

/// The bytes a record borrows (its body, roughly), for memory accounting.
pub(crate) fn payload_len(record: &Record<'_>) -> usize {
    match record {
        Record::Message { data, .. }
        | Record::Schema { data, .. }
        | Record::Chunk { data, .. }
        | Record::Attachment { data, .. }
        | Record::Unknown { data, .. } => data.len(),
        Record::Channel(c) => {
            c.topic.len()
                + c.message_encoding.len()
                + c.metadata
                    .iter()
                    .map(|(k, v)| k.len() + v.len() + 64)
                    .sum::<usize>()
        }
        Record::Metadata(m) => {
            m.name.len()
                + m.metadata
                    .iter()
                    .map(|(k, v)| k.len() + v.len() + 64)
                    .sum::<usize>()
        }
        Record::Statistics(s) => s.channel_message_counts.len() * 48,
        Record::ChunkIndex(c) => c.compression.len() + c.message_index_offsets.len() * 48,
        Record::MessageIndex(m) => m.records.len() * 16,
        _ => 0,
    }
}

/// Walks every record of `bytes` (a whole MCAP file) in file order, chunks
/// flattened, handing each to `visit` with the offset of its top-level record.
///
/// Returns why the walk stopped before the end of the file (`None` when it
/// reached the end, or when `visit` broke off).
pub fn walk(
    bytes: &[u8],
    opts: ReadOptions,
    visit: &mut dyn FnMut(u64, Record<'_>) -> ControlFlow<()>,
) -> Option<ScanError> {
    let options = LinearReaderOptions::default()
        .with_emit_chunks(true)
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true)
        // No top-level record can be longer than the file.
        .with_record_length_limit(opts.record_length_limit.min(bytes.len()));
    let mut reader = LinearReader::new_with_options(options);
    let mut chunks = ChunkBuffer::new(opts);
    let mut fed = 0usize;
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
                // borrow the file instead of the reader.
                let lo = usize::try_from(start + 9).unwrap_or(usize::MAX);
                let Some(body) = bytes.get(lo..lo.saturating_add(data.len())) else {
                    return Some(corrupt(start, "record lies outside the file"));
                };
                match visit_top(start, opcode, body, &mut chunks, visit) {
                    Ok(ControlFlow::Continue(())) => {}
                    Ok(ControlFlow::Break(())) => return None,
                    Err(e) => return Some(e),
                }
            }
            Err(e) => return Some(framing_error(e, pos, bytes.len(), opts, ran_out)),
        }
    }
    None
}

/// What stopped the framing pass, as a truncation (the file was cut) or a corruption.
fn framing_error(
    e: McapError,
    pos: u64,
    file_len: usize,
    opts: ReadOptions,
    ran_out: bool,
) -> ScanError {
    let crc = matches!(
        e,
        McapError::BadDataCrc { .. } | McapError::BadSummaryCrc { .. }
    );
    // A record longer than what is left of the file (the framing limit is the
    // file's length) is where a truncated file was cut.
    match e {
        McapError::RecordTooLarge { len, .. } if len <= opts.record_length_limit as u64 => {
            ScanError {
                kind: ScanErrorKind::Truncated,
                offset: pos,
                reason: format!(
                    "the record starting there declares {len} bytes, but only {} follow",
                    (file_len as u64).saturating_sub(pos + 9)
                ),
            }
        }
        McapError::RecordTooLarge { len, .. } => limit(
            pos,
            format!(
                "the record starting there declares {len} bytes, above the {}-byte record limit",
                opts.record_length_limit
            ),
        ),
        _ if ran_out && !crc => ScanError {
            kind: ScanErrorKind::Truncated,
            offset: pos.min(file_len as u64),
            reason: e.to_string(),
        },
        _ => corrupt(pos, &e.to_string()),
    }
}

/// One top-level record: parsed, and if it is a chunk, decompressed, checked
/// whole and flattened.
fn visit_top(
    offset: u64,
    opcode: u8,
    body: &[u8],
    chunks: &mut ChunkBuffer,
    visit: &mut dyn FnMut(u64, Record<'_>) -> ControlFlow<()>,
) -> Result<ControlFlow<()>, ScanError> {
    let record = parse_checked(opcode, body)
        .map_err(|r| corrupt(offset, &format!("record with opcode {opcode:#04x}: {r}")))?;
    let Record::Chunk { header, data } = record else {
        return Ok(visit(offset, record));
    };
    let plain = chunks
        .decompress(&header, &data)
        .map_err(|(kind, r)| ScanError {
            kind,
            offset,
            reason: format!("chunk: {r}"),
        })?;
    // Every record of the chunk parses before any is handed on.
    check_chunk_records(plain).map_err(|r| corrupt(offset, &format!("chunk: {r}")))?;
    for r in ChunkRecords(plain) {
        let r = r.map_err(|r| corrupt(offset, &format!("chunk: {r}")))?;
        if visit(offset, r).is_break() {
            return Ok(ControlFlow::Break(()));
        }
    }
    Ok(ControlFlow::Continue(()))
}

/// Checks that every record of a decompressed chunk frames and parses.
pub(crate) fn check_chunk_records(plain: &[u8]) -> Result<(), String> {
    ChunkRecords(plain).try_for_each(|r| r.map(|_| ()))
}

/// Checks the layout of every record in `section` (a run of whole records,
/// such as the summary section), without parsing any.
pub(crate) fn check_section_layout(mut section: &[u8]) -> Result<(), String> {
    while !section.is_empty() {
        let (opcode, body, rest) =
            split_record(section).ok_or("a record runs past the end of the section")?;
        check_layout(opcode, body).map_err(|r| format!("record with opcode {opcode:#04x}: {r}"))?;
        section = rest;
    }
    Ok(())
}

/// The records of a decompressed chunk, parsed one by one.
struct ChunkRecords<'a>(&'a [u8]);

impl<'a> Iterator for ChunkRecords<'a> {
    type Item = Result<Record<'a>, String>;
    fn next(&mut self) -> Option<Self::Item> {
        if self.0.is_empty() {
            return None;
        }
        let Some((opcode, body, rest)) = split_record(self.0) else {
            self.0 = &[];
            return Some(Err("a record inside it runs past its end".into()));
        };
        self.0 = rest;
        Some(
            parse_checked(opcode, body)
                .map_err(|r| format!("record with opcode {opcode:#04x}: {r}")),
        )
    }
}

/// The one buffer chunks are decompressed into, and the running total.
pub(crate) struct ChunkBuffer {
    buf: Vec<u8>,
    total: u64,
    opts: ReadOptions,
}

impl ChunkBuffer {
    pub(crate) fn new(opts: ReadOptions) -> Self {
        ChunkBuffer {
            buf: Vec::new(),
            total: 0,
            opts,
        }
    }

    /// The chunk's records, decompressed into the reused buffer and checked
    /// against the declared size, the limits and the chunk's CRC.
    pub(crate) fn decompress(
        &mut self,
        header: &ChunkHeader,
        data: &[u8],
    ) -> Result<&[u8], (ScanErrorKind, String)> {
        let declared = header.uncompressed_size;
        if declared > self.opts.record_length_limit as u64 {
            return Err((
                ScanErrorKind::Limit,
                format!(
                    "declares {declared} uncompressed bytes, above the {}-byte chunk limit",
                    self.opts.record_length_limit
                ),
            ));
        }
        self.total = self.total.saturating_add(declared);
        if self.total > self.opts.decompressed_limit {
            return Err((
                ScanErrorKind::Limit,
                format!(
                    "the chunks so far declare {} uncompressed bytes in total, above the {}-byte limit",
                    self.total, self.opts.decompressed_limit
                ),
            ));
        }
        let corrupt = |r: String| (ScanErrorKind::Corrupt, r);
        // Reading one byte past the declared size tells "more" from "exactly".
        let cap = declared + 1;
        self.buf.clear();
        match header.compression.as_str() {
            "" => self
                .buf
                .extend_from_slice(&data[..data.len().min(self.opts.record_length_limit + 1)]),
            "zstd" => {
                let mut d = zstd::stream::read::Decoder::with_buffer(data)
                    .map_err(|e| corrupt(format!("zstd: {e}")))?;
                // The window is allocated up front: no larger than the chunk may be.
                d.window_log_max(window_log(self.opts.record_length_limit))
                    .map_err(|e| corrupt(format!("zstd: {e}")))?;
                d.take(cap)
                    .read_to_end(&mut self.buf)
                    .map_err(|e| corrupt(format!("zstd: {e}")))?;
            }
            "lz4" => {
                lz4::Decoder::new(data)
                    .and_then(|d| d.take(cap).read_to_end(&mut self.buf))
                    .map_err(|e| corrupt(format!("lz4: {e}")))?;
            }
            other => {
                return Err(corrupt(format!(
                    "compression {other:?} is not supported (zstd, lz4 or none)"
                )))
            }
        }
        if self.buf.len() as u64 != declared {
            return Err(corrupt(format!(
                "decompressed to {}{} bytes, header says {declared}",
                self.buf.len().min(declared as usize),
                if self.buf.len() as u64 > declared {
                    " or more"
                } else {
                    ""
                }
            )));
        }
        if header.uncompressed_crc != 0 {
            let got = crc32fast::hash(&self.buf);
            if got != header.uncompressed_crc {
                return Err(corrupt(format!(
                    "CRC mismatch: header {:08x}, data {got:08x}",
                    header.uncompressed_crc
                )));
            }
        }
        Ok(&self.buf)
    }
}

/// The zstd window log that keeps the decoder's window within `limit` bytes
/// (zstd accepts 10 to 31).
fn window_log(limit: usize) -> u32 {
    (usize::BITS - 1 - limit.max(1).leading_zeros()).clamp(10, 31)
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

fn limit(offset: u64, reason: String) -> ScanError {
    ScanError {
        kind: ScanErrorKind::Limit,
        offset,
        reason,
    }
}

/// Parses one record body once its layout has been checked.
pub(crate) fn parse_checked(opcode: u8, body: &[u8]) -> Result<Record<'_>, String> {
    check_layout(opcode, body)?;
    guarded(|| mcap::parse_record(opcode, body))
}

/// Runs the mcap parser, turning a panic into an error.
pub(crate) fn guarded<T>(f: impl FnOnce() -> Result<T, McapError>) -> Result<T, String> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(e.to_string()),
        Err(_) => Err("the mcap parser panicked on this record".into()),
    }
}
