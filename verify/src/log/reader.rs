//! Reads a `/gpo/step` log: every step in file order, checked against the `gpo` metadata, the channel records, the step sequence and the statistics record.

use std::collections::{BTreeMap, BTreeSet};
use std::ops::{ControlFlow, Range};
use std::path::Path;

use mcap::records::{Record, Statistics};

use super::container::{payload_len, walk, ReadOptions, ScanError};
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

/// Reads a whole log within the default [`ReadOptions`]; any damage is an error.
pub fn read_log(path: &Path) -> Result<Log, LogError> {
    read_log_with(path, ReadOptions::default())
}

/// Reads a whole log within `opts`; any damage, or passing a limit, is an error.
pub fn read_log_with(path: &Path, opts: ReadOptions) -> Result<Log, LogError> {
    let bytes = std::fs::read(path).map_err(|source| LogError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let p = read_log_bytes(&bytes, path, opts);
    if let Some(e) = p.error {
        return Err(e);
    }
    let meta = p
        .meta
        .ok_or_else(|| LogError::format(path, "metadata.gpo", "is missing: not a gpo log"))?;
    let encoding = p
        .encoding
        .ok_or_else(|| LogError::format(path, format!("channel[{TOPIC}]"), "is missing"))?;
    Ok(Log {
        meta,
        encoding,
        steps: p.steps,
    })
}

/// Reads as much of a log as is sound. `path` is only used in messages.
///
/// Records are walked once, in file order ([`walk`]: chunks one at a time);
/// each step message is decoded against the metadata in force where it
/// stands. Step messages are copied into a batch and decoded (most of the
/// work) on every core when the batch fills; the first problem in file order
/// is the one reported, as a sequential read would find it. Besides the
/// container's soundness, the log must hold together:
///
/// - every message's channel is defined by a channel record before it;
/// - steps run `0, 1, 2, …` within an episode, and a later episode starts
///   at 0 (a gap is a lost message, a repeat a duplicated one);
/// - where the file has a statistics record, its message counts match what
///   was read;
/// - the decoded steps stay within [`ReadOptions::retained_limit`].
pub fn read_log_bytes(bytes: &[u8], path: &Path, opts: ReadOptions) -> Partial {
    let mut r = StepReader::new(path, opts);
    let scan_error = walk(bytes, opts, &mut |offset, record| r.visit(offset, record));
    r.flush();
    r.finish(scan_error, bytes.len() as u64)
}

/// Step messages copied out of the file (or a chunk) and waiting to be decoded.
#[derive(Default)]
struct Batch {
    arena: Vec<u8>,
    items: Vec<Pending>,
}

struct Pending {
    bytes: Range<usize>,
    encoding: Encoding,
    log_time: u64,
    /// Offset of the message's top-level record (or chunk).
    offset: u64,
    /// Index into `StepReader::metas` of the metadata in force.
    meta: Option<usize>,
}

/// Bytes a kept channel, schema or metadata record costs beyond its strings.
const KEPT_OVERHEAD: usize = 64;

/// A batch is decoded once it holds this many bytes or messages.
const BATCH_BYTES: usize = 4 << 20;
const BATCH_MESSAGES: usize = 16_384;

/// The step reader's state through one walk.
struct StepReader<'p> {
    path: &'p Path,
    opts: ReadOptions,
    out: Partial,
    step_channel: Option<(u16, Encoding)>,
    /// Every channel id defined so far.
    channels: BTreeSet<u16>,
    /// Schema id to encoding.
    schemas: BTreeMap<u16, String>,
    /// Every metadata record read so far; a message names the one in force.
    metas: Vec<LogMeta>,
    batch: Batch,
    /// Step messages met (decoded or pending).
    step_messages: u64,
    /// Messages met on any channel.
    messages: u64,
    statistics: Option<(u64, Statistics)>,
    /// `(episode, step)` of the last step kept.
    last: Option<(u64, u64)>,
    /// Estimated bytes of `out.steps`.
    kept: usize,
}

impl<'p> StepReader<'p> {
    fn new(path: &'p Path, opts: ReadOptions) -> Self {
        StepReader {
            path,
            opts,
            out: Partial {
                meta: None,
                encoding: None,
                steps: Vec::new(),
                error: None,
            },
            step_channel: None,
            channels: BTreeSet::new(),
            schemas: BTreeMap::new(),
            metas: Vec::new(),
            batch: Batch::default(),
            step_messages: 0,
            messages: 0,
            statistics: None,
            last: None,
            kept: 0,
        }
    }

    fn fail(&mut self, field: String, reason: String) -> ControlFlow<()> {
        // Pending messages come first in file order: their problem wins.
        self.flush();
        if self.out.error.is_none() {
            self.out.error = Some(LogError::format(self.path, field, reason));
        }
        ControlFlow::Break(())
    }

    fn visit(&mut self, offset: u64, record: Record<'_>) -> ControlFlow<()> {
        match record {
            Record::Schema { header, .. } => {
                self.kept = self
                    .kept
                    .saturating_add(KEPT_OVERHEAD + header.encoding.len());
                self.schemas.insert(header.id, header.encoding.clone());
            }
            Record::Channel(c) => {
                self.kept = self.kept.saturating_add(KEPT_OVERHEAD);
                self.channels.insert(c.id);
                if c.topic == TOPIC {
                    return self.step_channel(c.id, c.schema_id, &c.message_encoding);
                }
            }
            Record::Metadata(ref m) if m.name == METADATA_NAME => {
                self.kept = self
                    .kept
                    .saturating_add(KEPT_OVERHEAD + payload_len(&record));
                match LogMeta::from_map(&m.metadata) {
                    Ok(meta) => self.metas.push(meta),
                    Err((key, reason)) => return self.fail(format!("metadata.gpo.{key}"), reason),
                }
            }
            Record::Message { header, data } => {
                self.messages += 1;
                if !self.channels.contains(&header.channel_id) {
                    return self.fail(
                        format!("channel[{}]", header.channel_id),
                        format!(
                            "the message at byte {offset} is on channel {}, which no channel record defines before it",
                            header.channel_id
                        ),
                    );
                }
                match self.step_channel {
                    Some((id, encoding)) if id == header.channel_id => {
                        self.step_messages += 1;
                        let start = self.batch.arena.len();
                        self.batch.arena.extend_from_slice(&data);
                        self.batch.items.push(Pending {
                            bytes: start..self.batch.arena.len(),
                            encoding,
                            log_time: header.log_time,
                            offset,
                            meta: self.metas.len().checked_sub(1),
                        });
                        if self.batch.arena.len() >= BATCH_BYTES
                            || self.batch.items.len() >= BATCH_MESSAGES
                        {
                            self.flush();
                        }
                    }
                    _ => {}
                }
            }
            Record::Statistics(s) => self.statistics = Some((offset, s)),
            _ => {}
        }
        if self.kept > self.opts.retained_limit {
            self.flush();
            if self.out.error.is_none() {
                self.out.error = Some(self.over_limit(offset));
            }
        }
        if self.out.error.is_some() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }

    fn over_limit(&self, offset: u64) -> LogError {
        LogError::Limit {
            path: self.path.to_path_buf(),
            offset,
            reason: format!(
                "what the reader keeps (steps, channels, schemas, metadata) would pass its {}-byte limit (a larger --max-memory reads on)",
                self.opts.retained_limit
            ),
        }
    }

    fn step_channel(&mut self, id: u16, schema_id: u16, encoding: &str) -> ControlFlow<()> {
        let enc = match encoding {
            JSON_ENCODING => match self.schemas.get(&schema_id) {
                Some(e) if e == "jsonschema" => Ok(Encoding::Json),
                Some(e) => Err(format!(
                    "json messages need a jsonschema schema, schema {schema_id} is {e:?}"
                )),
                None => Err(format!(
                    "schema {schema_id} is not defined before the channel"
                )),
            },
            BINARY_ENCODING => Ok(Encoding::Binary),
            other => Err(format!(
                "message encoding is {other:?}, expected {JSON_ENCODING:?} or {BINARY_ENCODING:?}"
            )),
        };
        match (enc, self.step_channel) {
            (Err(r), _) => self.fail(format!("channel[{TOPIC}]"), r),
            (Ok(e), Some((prev_id, prev))) if prev_id != id || prev != e => self.fail(
                format!("channel[{TOPIC}]"),
                "is defined twice, differently".into(),
            ),
            (Ok(e), _) => {
                self.step_channel = Some((id, e));
                self.out.encoding = Some(e);
                ControlFlow::Continue(())
            }
        }
    }

    /// Decodes the pending batch on every core and keeps its steps, stopping
    /// at the first that is bad.
    fn flush(&mut self) {
        use rayon::prelude::*;
        if self.out.error.is_some() || self.batch.items.is_empty() {
            self.batch.items.clear();
            self.batch.arena.clear();
            return;
        }
        let arena = &self.batch.arena;
        let metas = &self.metas;
        let decoded: Vec<Result<Step, String>> = self
            .batch
            .items
            .par_iter()
            .map(|p| {
                decode(
                    &arena[p.bytes.clone()],
                    p.encoding,
                    p.log_time,
                    p.meta.map(|k| &metas[k]),
                )
            })
            .collect();
        let first = self.out.steps.len();
        for (i, d) in decoded.into_iter().enumerate() {
            let index = first + i;
            let item = &self.batch.items[i];
            let problem = d.and_then(|s| {
                check_order(self.last, &s)?;
                self.kept = self.kept.saturating_add(step_bytes(&s));
                self.last = Some((s.episode, s.step));
                self.out.steps.push(s);
                Ok(())
            });
            let error = match problem {
                Err(r) => Some(LogError::format(self.path, format!("message[{index}]"), r)),
                Ok(()) if self.kept > self.opts.retained_limit => {
                    self.out.steps.pop();
                    Some(self.over_limit(item.offset))
                }
                Ok(()) => None,
            };
            if let Some(e) = error {
                // The metadata read before this message, as a sequential read leaves it.
                self.out.meta = item.meta.map(|k| self.metas[k].clone());
                self.out.error = Some(e);
                break;
            }
        }
        self.batch.items.clear();
        self.batch.arena.clear();
    }

    fn finish(mut self, scan_error: Option<ScanError>, len: u64) -> Partial {
        if self.out.error.is_some() {
            return self.out;
        }
        self.out.meta = self.metas.pop();
        if let Some(e) = scan_error {
            self.out.error = Some(LogError::from_scan(self.path, e, len));
            return self.out;
        }
        if self.out.meta.is_none() {
            self.out.error = Some(LogError::format(
                self.path,
                "metadata.gpo",
                "is missing: not a gpo log",
            ));
            return self.out;
        }
        if let Some((offset, st)) = &self.statistics {
            let step_count = self
                .step_channel
                .and_then(|(id, _)| st.channel_message_counts.get(&id).map(|n| (id, *n)));
            let problem = if st.message_count != self.messages {
                Some((
                    "statistics.message_count".to_string(),
                    format!(
                        "is {}, but the file holds {} messages (statistics record at byte {offset})",
                        st.message_count, self.messages
                    ),
                ))
            } else {
                step_count
                    .filter(|(_, n)| *n != self.step_messages)
                    .map(|(id, n)| {
                        (
                            format!("statistics.channel_message_counts[{id}]"),
                            format!(
                                "is {n}, but the file holds {} {TOPIC} messages (statistics record at byte {offset})",
                                self.step_messages
                            ),
                        )
                    })
            };
            if let Some((field, reason)) = problem {
                self.out.error = Some(LogError::format(self.path, field, reason));
            }
        }
        self.out
    }
}

/// Where `s` may follow the step kept before it: the next step of its
/// episode, or step 0 of a later episode.
fn check_order(last: Option<(u64, u64)>, s: &Step) -> Result<(), String> {
    let (e, t) = (s.episode, s.step);
    match last {
        None if t != 0 => Err(format!(
            "the log's first step is step {t} of episode {e}: an episode starts at step 0, so steps 0..{t} are missing"
        )),
        None => Ok(()),
        Some((pe, pt)) if pe == e && t == pt.saturating_add(1) => Ok(()),
        Some((pe, pt)) if pe == e && t <= pt => Err(format!(
            "step {t} of episode {e} comes after step {pt}: a duplicated or reordered message"
        )),
        Some((pe, pt)) if pe == e => Err(format!(
            "step {t} of episode {e} follows step {pt}: steps {}..{t} are missing",
            pt + 1
        )),
        Some((pe, _)) if e > pe && t == 0 => Ok(()),
        Some((pe, _)) if e > pe => Err(format!(
            "episode {e} starts at step {t}: steps 0..{t} are missing"
        )),
        Some((pe, _)) => Err(format!(
            "episode {e} comes after episode {pe}: a duplicated or reordered message"
        )),
    }
}

/// Estimated heap and inline bytes of a decoded step (the allocator's
/// per-allocation overhead included), for [`ReadOptions::retained_limit`].
fn step_bytes(s: &Step) -> usize {
    let vec = |n: usize| 16 + 4 * n;
    std::mem::size_of::<Step>()
        + vec(s.obs.len())
        + vec(s.action.len())
        + s.applied.as_ref().map_or(0, |a| vec(a.len()))
        + s.state.as_ref().map_or(0, |a| vec(a.len()))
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn st(episode: u64, step: u64) -> Step {
        Step {
            log_time: 0,
            episode,
            step,
            obs: vec![],
            action: vec![],
            applied: None,
            state: None,
            reward: None,
            done: None,
        }
    }

    #[test]
    fn step_order_names_gaps_duplicates_and_bad_starts() {
        assert!(check_order(None, &st(3, 0)).is_ok());
        assert!(check_order(Some((3, 0)), &st(3, 1)).is_ok());
        assert!(check_order(Some((3, 9)), &st(5, 0)).is_ok());
        let e = check_order(None, &st(0, 2)).unwrap_err();
        assert!(e.contains("steps 0..2 are missing"), "{e}");
        let e = check_order(Some((0, 4)), &st(0, 7)).unwrap_err();
        assert!(e.contains("steps 5..7 are missing"), "{e}");
        let e = check_order(Some((0, 4)), &st(0, 4)).unwrap_err();
        assert!(e.contains("duplicated"), "{e}");
        let e = check_order(Some((2, 4)), &st(1, 0)).unwrap_err();
        assert!(e.contains("episode 1 comes after episode 2"), "{e}");
        let e = check_order(Some((1, 4)), &st(2, 3)).unwrap_err();
        assert!(e.contains("episode 2 starts at step 3"), "{e}");
    }
}
