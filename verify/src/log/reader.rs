//! Reads a `/gpo/step` log: every step in file order, checked against the `gpo` metadata.

use std::collections::BTreeMap;
use std::path::Path;

use mcap::records::Record;

use super::container::{scan, ReadOptions, Scan, ScanErrorKind};
use super::error::LogError;
use super::meta::{LogMeta, METADATA_NAME};
use super::step::{self, Step, BINARY_ENCODING, JSON_ENCODING, TOPIC};
use super::writer::Encoding;

/// A log read completely.
#[derive(Debug, Clone, PartialEq)]
pub struct Log {
    /// The `gpo` metadata record.
    pub meta: LogMeta,
    /// The step channel's encoding.
    pub encoding: Encoding,
    /// Steps in file order.
    pub steps: Vec<Step>,
}

/// What could be read from a damaged or truncated log: the steps before the
/// problem (each from a record whose CRC matched, where it had one) and the problem.
#[derive(Debug)]
pub struct Partial {
    /// The metadata, if it was read before the problem.
    pub meta: Option<LogMeta>,
    /// The step channel's encoding, if its channel record was read.
    pub encoding: Option<Encoding>,
    /// Steps read before the problem, in file order.
    pub steps: Vec<Step>,
    /// The problem; `None` means the log is complete and sound.
    pub error: Option<LogError>,
}

/// Reads a whole log; any damage is an error.
pub fn read_log(path: &Path) -> Result<Log, LogError> {
    let bytes = std::fs::read(path).map_err(|source| LogError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let p = read_log_bytes(&bytes, path, ReadOptions::default());
    if let Some(e) = p.error {
        return Err(e);
    }
    let (meta, encoding) = finish_meta(&p, path)?;
    Ok(Log {
        meta,
        encoding,
        steps: p.steps,
    })
}

fn finish_meta(p: &Partial, path: &Path) -> Result<(LogMeta, Encoding), LogError> {
    let meta = p
        .meta
        .clone()
        .ok_or_else(|| LogError::format(path, "metadata.gpo", "is missing: not a gpo log"))?;
    let encoding = p
        .encoding
        .ok_or_else(|| LogError::format(path, format!("channel[{TOPIC}]"), "is missing"))?;
    Ok((meta, encoding))
}

/// Reads as much of a log as is sound. `path` is only used in messages.
///
/// Records are walked in file order; each step message is decoded against
/// the metadata in force where it stands. The decoding itself (most of the
/// work) runs after the walk, on every core; the first problem in file
/// order is the one reported, as a sequential read would find it.
pub fn read_log_bytes(bytes: &[u8], path: &Path, opts: ReadOptions) -> Partial {
    use rayon::prelude::*;
    let Scan { records, error } = scan(bytes, opts);
    let mut out = Partial {
        meta: None,
        encoding: None,
        steps: Vec::new(),
        error: None,
    };
    let mut step_channel: Option<(u16, Encoding)> = None;
    let mut schemas: BTreeMap<u16, (String, String)> = BTreeMap::new();
    // Every metadata record read so far; a message names the one in force.
    let mut metas: Vec<LogMeta> = Vec::new();
    // (bytes, encoding, log time, metadata in force): one per step message.
    let mut messages: Vec<(&[u8], Encoding, u64, Option<usize>)> = Vec::new();
    let fail = |field: String, reason: String| Some(LogError::format(path, field, reason));
    let mut stopped = None;
    for (_, record) in &records {
        let problem = match record {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, (header.name.clone(), header.encoding.clone()));
                None
            }
            Record::Channel(c) if c.topic == TOPIC => {
                let enc = match (c.message_encoding.as_str(), c.schema_id) {
                    (JSON_ENCODING, id) => match schemas.get(&id) {
                        Some((_, e)) if e == "jsonschema" => Ok(Encoding::Json),
                        Some((_, e)) => Err(format!("json messages need a jsonschema schema, schema {id} is {e:?}")),
                        None => Err(format!("schema {id} is not defined before the channel")),
                    },
                    (BINARY_ENCODING, _) => Ok(Encoding::Binary),
                    (other, _) => Err(format!(
                        "message encoding is {other:?}, expected {JSON_ENCODING:?} or {BINARY_ENCODING:?}"
                    )),
                };
                match (enc, step_channel) {
                    (Err(r), _) => fail(format!("channel[{TOPIC}]"), r),
                    (Ok(e), Some((id, prev))) if id != c.id || prev != e => fail(
                        format!("channel[{TOPIC}]"),
                        "is defined twice, differently".into(),
                    ),
                    (Ok(e), _) => {
                        step_channel = Some((c.id, e));
                        out.encoding = Some(e);
                        None
                    }
                }
            }
            Record::Metadata(m) if m.name == METADATA_NAME => {
                match LogMeta::from_map(&m.metadata) {
                    Ok(meta) => {
                        metas.push(meta);
                        None
                    }
                    Err((key, reason)) => fail(format!("metadata.gpo.{key}"), reason),
                }
            }
            Record::Message { header, data } => match step_channel {
                Some((id, enc)) if id == header.channel_id => {
                    messages.push((data, enc, header.log_time, metas.len().checked_sub(1)));
                    None
                }
                _ => None,
            },
            _ => None,
        };
        if problem.is_some() {
            stopped = problem;
            break;
        }
    }
    let decoded: Vec<Result<Step, String>> = messages
        .par_iter()
        .map(|&(data, enc, log_time, meta)| decode(data, enc, log_time, meta.map(|k| &metas[k])))
        .collect();
    out.steps.reserve(decoded.len());
    for (index, d) in decoded.into_iter().enumerate() {
        match d {
            Ok(s) => out.steps.push(s),
            Err(r) => {
                // The metadata read before this message, as a sequential read leaves it.
                out.meta = messages[index].3.map(|k| metas.swap_remove(k));
                out.error = fail(format!("message[{index}]"), r);
                return out;
            }
        }
    }
    out.meta = metas.into_iter().next_back();
    if stopped.is_some() {
        out.error = stopped;
        return out;
    }
    out.error = error.map(|e| match e.kind {
        ScanErrorKind::Truncated => LogError::Truncated {
            path: path.to_path_buf(),
            offset: e.offset,
            len: bytes.len() as u64,
            reason: e.reason,
        },
        ScanErrorKind::Corrupt => LogError::Corrupt {
            path: path.to_path_buf(),
            offset: e.offset,
            reason: e.reason,
        },
    });
    if out.error.is_none() && out.meta.is_none() {
        out.error = fail("metadata.gpo".into(), "is missing: not a gpo log".into());
    }
    out
}

fn decode(
    data: &[u8],
    enc: Encoding,
    log_time: u64,
    meta: Option<&LogMeta>,
) -> Result<Step, String> {
    let mut s = match enc {
        Encoding::Json => step::decode_json(data),
        Encoding::Binary => step::decode_binary(data),
    }
    .map_err(|e| e.to_string())?;
    s.log_time = log_time;
    let meta = meta.ok_or("comes before the gpo metadata record")?;
    let check = |name: &str, got: usize, want: usize| {
        if got == want {
            Ok(())
        } else {
            Err(format!("{name} has {got} entries, metadata says {want}"))
        }
    };
    check("obs", s.obs.len(), meta.obs_dim)?;
    check("action", s.action.len(), meta.action_dim)?;
    if let Some(a) = &s.applied {
        check("applied", a.len(), meta.action_dim)?;
    }
    if let (Some(st), Some(d)) = (&s.state, meta.state_dim) {
        check("state", st.len(), d)?;
    }
    Ok(s)
}
