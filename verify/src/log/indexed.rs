//! Index-based reading: the summary section's schemas, channels and statistics, and messages in log-time order through the chunk index.
//!
//! Wraps mcap's `sans_io::SummaryReader` and `IndexedReader` with the
//! guarantees of [`super::container`]: the summary CRC is checked, every
//! chunk the index names is framed, decompressed within its declared size and
//! CRC-checked by us before the indexed reader sees it, every offset is
//! bounds-checked against the file, and a panic inside mcap is an error.

use std::collections::BTreeMap;
use std::io::SeekFrom;

use mcap::records::{op, MessageHeader, Record, Statistics};
use mcap::sans_io::{
    IndexedReadEvent, IndexedReader, IndexedReaderOptions, SummaryReadEvent, SummaryReader,
    SummaryReaderOptions,
};

use super::container::{
    check_chunk_records, check_section_layout, guarded, parse_checked, ChunkBuffer, ReadOptions,
    ScanError, ScanErrorKind,
};

/// A schema from the summary: `(name, encoding, data)`.
pub type SchemaEntry = (String, String, Vec<u8>);

/// A channel from the summary.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelEntry {
    /// Topic.
    pub topic: String,
    /// Schema id (0: none).
    pub schema_id: u16,
    /// Message encoding.
    pub message_encoding: String,
    /// Channel metadata.
    pub metadata: BTreeMap<String, String>,
}

/// What the summary and the chunk index give.
#[derive(Debug, Clone, PartialEq)]
pub struct Indexed {
    /// By id.
    pub schemas: BTreeMap<u16, SchemaEntry>,
    /// By id.
    pub channels: BTreeMap<u16, ChannelEntry>,
    /// The statistics record, if the file has one.
    pub statistics: Option<Statistics>,
    /// Every message, in log-time order (file order on ties).
    pub messages: Vec<(MessageHeader, Vec<u8>)>,
}

fn corrupt(offset: u64, reason: impl Into<String>) -> ScanError {
    ScanError {
        kind: ScanErrorKind::Corrupt,
        offset,
        reason: reason.into(),
    }
}

/// Bytes a kept message costs beyond its payload, for the retained limit.
const MESSAGE_OVERHEAD: usize = 64;

/// Footer layout from the end: opcode, length, summary_start, summary_offset_start, crc, magic.
const FOOTER_AND_MAGIC: usize = 1 + 8 + 8 + 8 + 4 + 8;

/// Checks the footer's summary CRC (over the summary section and the footer
/// up to the CRC) and the layout of every summary record, before mcap's
/// summary reader parses (and allocates for) them.
fn check_summary(bytes: &[u8]) -> Result<(), ScanError> {
    let n = bytes.len();
    let footer = n
        .checked_sub(FOOTER_AND_MAGIC)
        .ok_or_else(|| corrupt(0, "file too short for a footer"))?;
    if bytes[footer] != op::FOOTER {
        return Err(corrupt(
            footer as u64,
            "no footer record before the end magic",
        ));
    }
    let u64_at = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().unwrap_or_default());
    let summary_start = u64_at(footer + 9);
    let crc = u32::from_le_bytes(
        bytes[footer + 25..footer + 29]
            .try_into()
            .unwrap_or_default(),
    );
    let start = if summary_start == 0 {
        footer as u64
    } else {
        summary_start
    };
    let start = usize::try_from(start)
        .ok()
        .filter(|s| *s <= footer)
        .ok_or_else(|| {
            corrupt(
                footer as u64,
                format!("summary_start {summary_start} lies outside the file"),
            )
        })?;
    if crc != 0 {
        let got = crc32fast::hash(&bytes[start..footer + 25]);
        if got != crc {
            return Err(corrupt(
                start as u64,
                format!("summary CRC mismatch: footer {crc:08x}, data {got:08x}"),
            ));
        }
    }
    check_section_layout(&bytes[start..footer])
        .map_err(|r| corrupt(start as u64, format!("summary: {r}")))
}

/// Reads `bytes` (a whole file) through its summary and chunk index.
pub fn read_indexed(bytes: &[u8], opts: ReadOptions) -> Result<Indexed, ScanError> {
    check_summary(bytes)?;
    let limit = opts.record_length_limit;
    let summary = guarded(|| {
        let mut reader = SummaryReader::new_with_options(
            SummaryReaderOptions::default()
                .with_file_size(bytes.len() as u64)
                .with_record_length_limit(limit.min(bytes.len())),
        );
        let mut pos = 0usize;
        while let Some(event) = reader.next_event() {
            match event? {
                SummaryReadEvent::SeekRequest(to) => {
                    let target = match to {
                        SeekFrom::Start(p) => Some(p),
                        SeekFrom::End(d) => (bytes.len() as u64).checked_add_signed(d),
                        SeekFrom::Current(d) => (pos as u64).checked_add_signed(d),
                    };
                    pos = target
                        .and_then(|t| usize::try_from(t).ok())
                        .filter(|t| *t <= bytes.len())
                        .ok_or(mcap::McapError::BadFooter)?;
                    reader.notify_seeked(pos as u64);
                }
                SummaryReadEvent::ReadRequest(n) => {
                    let n = n.min(bytes.len() - pos);
                    reader.insert(n).copy_from_slice(&bytes[pos..pos + n]);
                    reader.notify_read(n);
                    pos += n;
                }
            }
        }
        Ok(reader.finish())
    })
    .map_err(|r| corrupt(0, format!("summary: {r}")))?
    .ok_or_else(|| corrupt(0, "the file has no summary section"))?;
    // Every chunk the index names is checked by us before mcap decodes it.
    let mut chunks = ChunkBuffer::new(opts);
    for ci in &summary.chunk_indexes {
        let at = ci.chunk_start_offset;
        let record = usize::try_from(at)
            .ok()
            .and_then(|s| Some((s, usize::try_from(ci.chunk_length).ok()?)))
            .and_then(|(s, len)| bytes.get(s..s.checked_add(len)?))
            .filter(|r| r.len() >= 9 && r[0] == op::CHUNK)
            .ok_or_else(|| corrupt(at, "chunk index points outside the file or not at a chunk"))?;
        let record = parse_checked(op::CHUNK, &record[9..])
            .map_err(|r| corrupt(at, format!("chunk: {r}")))?;
        let Record::Chunk { header, data } = record else {
            return Err(corrupt(
                at,
                "chunk index points at a record that is not a chunk",
            ));
        };
        let plain = chunks
            .decompress(&header, &data)
            .map_err(|(kind, r)| ScanError {
                kind,
                offset: at,
                reason: format!("chunk: {r}"),
            })?;
        check_chunk_records(plain).map_err(|r| corrupt(at, format!("chunk: {r}")))?;
    }
    let mut kept = 0usize;
    let messages = guarded(|| {
        let mut reader = IndexedReader::new_with_options(
            &summary,
            IndexedReaderOptions::new().with_record_length_limit(limit),
        )?;
        let mut out = Vec::new();
        while let Some(event) = reader.next_event() {
            match event? {
                IndexedReadEvent::ReadChunkRequest { offset, length } => {
                    let data = usize::try_from(offset)
                        .ok()
                        .and_then(|s| bytes.get(s..s.checked_add(length)?))
                        .ok_or(mcap::McapError::BadIndex)?;
                    reader.insert_chunk_record_data(offset, data)?;
                }
                IndexedReadEvent::Message { header, data } => {
                    kept = kept.saturating_add(MESSAGE_OVERHEAD + data.len());
                    if kept > opts.retained_limit {
                        // Stop here; the count says why.
                        return Ok(out);
                    }
                    out.push((header, data.to_vec()));
                }
            }
        }
        Ok(out)
    })
    .map_err(|r| corrupt(0, format!("indexed read: {r}")))?;
    if kept > opts.retained_limit {
        return Err(ScanError {
            kind: ScanErrorKind::Limit,
            offset: 0,
            reason: format!(
                "the messages read so far take more than the {}-byte limit",
                opts.retained_limit
            ),
        });
    }
    Ok(Indexed {
        schemas: summary
            .schemas
            .iter()
            .map(|(id, s)| (*id, (s.name.clone(), s.encoding.clone(), s.data.to_vec())))
            .collect(),
        channels: summary
            .channels
            .iter()
            .map(|(id, c)| {
                (
                    *id,
                    ChannelEntry {
                        topic: c.topic.clone(),
                        schema_id: c.schema.as_ref().map_or(0, |s| s.id),
                        message_encoding: c.message_encoding.clone(),
                        metadata: c.metadata.clone(),
                    },
                )
            })
            .collect(),
        statistics: summary.stats.clone(),
        messages,
    })
}
