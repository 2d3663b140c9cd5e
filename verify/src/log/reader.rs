//! Reads a `/gpo/step` log: every step in file order, checked against the `gpo` metadata, the channel records, the step sequence and the statistics record.

use std::collections::{BTreeMap, BTreeSet};
use std::ops::{ControlFlow, Range};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, Sender, SyncSender};
use std::sync::Arc;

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
/// stands. Step messages are copied into batches, and a second thread
/// decodes each full batch while the walk goes on (the walk decodes them
/// itself where no thread can be started); steps are kept in file order and
/// the first problem in file order is the one reported, as a sequential
/// read would find it. Besides the container's soundness, the log must hold
/// together:
///
/// - every message's channel is defined by a channel record before it;
/// - steps run `0, 1, 2, …` within an episode, and a later episode starts
///   at 0 (a gap is a lost message, a repeat a duplicated one);
/// - where the file has a statistics record, its message counts match what
///   was read;
/// - the decoded steps stay within [`ReadOptions::retained_limit`].
pub fn read_log_bytes(bytes: &[u8], path: &Path, opts: ReadOptions) -> Partial {
    read_bytes(bytes, path, opts, true)
}

/// [`read_log_bytes`], decoding on a second thread if `threaded` (and one
/// can be started), else in the walk.
fn read_bytes(bytes: &[u8], path: &Path, opts: ReadOptions, threaded: bool) -> Partial {
    let shared = Shared::default();
    let decoder = || Decoder {
        path,
        opts,
        shared: &shared,
        steps: Vec::new(),
        last: None,
        error: None,
    };
    std::thread::scope(|scope| {
        // One batch queued while one is decoded and one filled: the walk
        // runs at most two batches ahead of the decoder.
        let (to_decoder, batches) = mpsc::sync_channel::<Batch>(1);
        let (recycle, recycled) = mpsc::channel::<Batch>();
        let spawned = threaded.then(|| {
            std::thread::Builder::new()
                .name("gpo-log-decode".into())
                .spawn_scoped(scope, move || decoder().run(&batches, &recycle))
        });
        let sink = match spawned {
            Some(Ok(decoding)) => Sink::Thread {
                to: to_decoder,
                recycled,
                decoding,
            },
            // No thread to be had: the walk decodes each batch itself.
            Some(Err(_)) | None => Sink::Inline(Box::new(decoder())),
        };
        let mut r = StepReader::new(path, opts, &shared, sink);
        let scan_error = walk(bytes, opts, &mut |offset, record| r.visit(offset, record));
        r.send();
        r.finish(scan_error, bytes.len() as u64)
    })
}

/// Where the walk's full batches go.
enum Sink<'s, 'p> {
    /// To the decoding thread; decoded batches come back to be filled again.
    Thread {
        to: SyncSender<Batch>,
        recycled: Receiver<Batch>,
        decoding: std::thread::ScopedJoinHandle<'s, Decoded>,
    },
    /// Decoded by the walk itself, where no thread could be started.
    Inline(Box<Decoder<'p>>),
}

impl Sink<'_, '_> {
    /// Every step decoded: the thread's once the closed queue ends its loop.
    fn done(self) -> Decoded {
        match self {
            Sink::Inline(d) => d.done(),
            Sink::Thread { to, decoding, .. } => {
                drop(to);
                match decoding.join() {
                    Ok(d) => d,
                    Err(panic) => std::panic::resume_unwind(panic),
                }
            }
        }
    }
}

/// What the walk and the decoder both see.
#[derive(Default)]
struct Shared {
    /// Estimated bytes kept: the walk adds channels, schemas and metadata,
    /// the decoder the steps.
    kept: AtomicUsize,
    /// Set by the decoder when it finds a problem: the walk stops.
    stop: AtomicBool,
}

/// Step messages copied out of the file (or a chunk) and waiting to be decoded.
#[derive(Default)]
struct Batch {
    arena: Vec<u8>,
    items: Vec<Pending>,
    /// The metadata records the items name, in file order.
    metas: Vec<Arc<LogMeta>>,
}

impl Batch {
    fn clear(&mut self) {
        self.arena.clear();
        self.items.clear();
        self.metas.clear();
    }
}

struct Pending {
    bytes: Range<usize>,
    encoding: Encoding,
    log_time: u64,
    /// Offset of the message's top-level record (or chunk).
    offset: u64,
    /// Index into [`Batch::metas`] of the metadata in force.
    meta: Option<usize>,
}

/// The decoder's result: steps in file order up to the first problem, and
/// that problem with the metadata read before its message.
struct Decoded {
    steps: Vec<Step>,
    error: Option<(LogError, Option<LogMeta>)>,
}

/// Decodes batches in the order the walk sends them.
struct Decoder<'p> {
    path: &'p Path,
    opts: ReadOptions,
    shared: &'p Shared,
    steps: Vec<Step>,
    /// `(episode, step)` of the last step kept.
    last: Option<(u64, u64)>,
    error: Option<(LogError, Option<LogMeta>)>,
}

impl Decoder<'_> {
    fn run(mut self, batches: &Receiver<Batch>, recycle: &Sender<Batch>) -> Decoded {
        for mut batch in batches {
            self.take(&batch);
            batch.clear();
            // The walk may have finished: then nothing reuses it.
            let _ = recycle.send(batch);
        }
        self.done()
    }

    /// Decodes `batch` unless a problem has been found already.
    fn take(&mut self, batch: &Batch) {
        if self.error.is_none() {
            self.decode(batch);
        }
    }

    fn done(self) -> Decoded {
        Decoded {
            steps: self.steps,
            error: self.error,
        }
    }

    /// Decodes `batch` and keeps its steps, stopping at the first that is
    /// bad. One thread: the walk has the other core, and is the longer of
    /// the two (a pool here would take turns with it on a two-core machine).
    fn decode(&mut self, batch: &Batch) {
        let decoded = batch.items.iter().map(|p| {
            decode(
                &batch.arena[p.bytes.clone()],
                p.encoding,
                p.log_time,
                p.meta.and_then(|k| batch.metas.get(k)).map(|m| &**m),
            )
        });
        self.steps.reserve(batch.items.len());
        // What the batch's steps add to `kept`, published once at the end:
        // one write of the shared counter a batch, not one a step.
        let base = self.shared.kept.load(Ordering::Relaxed);
        let mut added = 0usize;
        for (d, item) in decoded.zip(&batch.items) {
            let index = self.steps.len();
            let error = match d.and_then(|s| check_order(self.last, &s).map(|()| s)) {
                Err(r) => Some(LogError::format(self.path, format!("message[{index}]"), r)),
                Ok(s) => {
                    added = added.saturating_add(step_bytes(&s));
                    if base.saturating_add(added) > self.opts.retained_limit {
                        Some(over_limit(self.path, self.opts, item.offset))
                    } else {
                        self.last = Some((s.episode, s.step));
                        self.steps.push(s);
                        None
                    }
                }
            };
            if let Some(e) = error {
                // The metadata read before this message, as a sequential read leaves it.
                let meta = item.meta.and_then(|k| batch.metas.get(k));
                self.error = Some((e, meta.map(|m| LogMeta::clone(m))));
                self.shared.stop.store(true, Ordering::Relaxed);
                break;
            }
        }
        self.shared.kept.fetch_add(added, Ordering::Relaxed);
    }
}

/// Bytes a kept channel, schema or metadata record costs beyond its strings.
const KEPT_OVERHEAD: usize = 64;

/// A batch is decoded once it holds this many bytes or messages.
const BATCH_BYTES: usize = 1 << 20;
const BATCH_MESSAGES: usize = 4096;

/// The walk's state.
struct StepReader<'s, 'p> {
    path: &'p Path,
    opts: ReadOptions,
    shared: &'p Shared,
    sink: Sink<'s, 'p>,
    encoding: Option<Encoding>,
    /// The walk's own problem (the decoder's, earlier in the file, wins).
    error: Option<LogError>,
    step_channel: Option<(u16, Encoding)>,
    /// Every channel id defined so far.
    channels: BTreeSet<u16>,
    /// Schema id to encoding.
    schemas: BTreeMap<u16, String>,
    /// Every metadata record read so far; a message names the one in force.
    metas: Vec<Arc<LogMeta>>,
    batch: Batch,
    /// Step messages met (decoded or pending).
    step_messages: u64,
    /// Messages met on any channel.
    messages: u64,
    statistics: Option<(u64, Statistics)>,
}

impl<'s, 'p> StepReader<'s, 'p> {
    fn new(path: &'p Path, opts: ReadOptions, shared: &'p Shared, sink: Sink<'s, 'p>) -> Self {
        StepReader {
            path,
            opts,
            shared,
            sink,
            encoding: None,
            error: None,
            step_channel: None,
            channels: BTreeSet::new(),
            schemas: BTreeMap::new(),
            metas: Vec::new(),
            batch: Batch::default(),
            step_messages: 0,
            messages: 0,
            statistics: None,
        }
    }

    /// Counts `bytes` more kept by the walk.
    fn keep(&self, bytes: usize) {
        self.shared.kept.fetch_add(bytes, Ordering::Relaxed);
    }

    fn fail(&mut self, field: String, reason: String) -> ControlFlow<()> {
        // Pending messages come first in file order: the decoder's problem
        // with them, if any, wins (see `finish`).
        if self.error.is_none() {
            self.error = Some(LogError::format(self.path, field, reason));
        }
        ControlFlow::Break(())
    }

    fn visit(&mut self, offset: u64, record: Record<'_>) -> ControlFlow<()> {
        if self.shared.stop.load(Ordering::Relaxed) {
            return ControlFlow::Break(());
        }
        match record {
            Record::Schema { header, .. } => {
                self.keep(KEPT_OVERHEAD + header.encoding.len());
                self.schemas.insert(header.id, header.encoding.clone());
            }
            Record::Channel(c) => {
                self.keep(KEPT_OVERHEAD);
                self.channels.insert(c.id);
                if c.topic == TOPIC {
                    return self.step_channel(c.id, c.schema_id, &c.message_encoding);
                }
            }
            Record::Metadata(ref m) if m.name == METADATA_NAME => {
                self.keep(KEPT_OVERHEAD + payload_len(&record));
                match LogMeta::from_map(&m.metadata) {
                    Ok(meta) => self.metas.push(Arc::new(meta)),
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
                        let meta = self.meta_in_force();
                        let start = self.batch.arena.len();
                        self.batch.arena.extend_from_slice(&data);
                        self.batch.items.push(Pending {
                            bytes: start..self.batch.arena.len(),
                            encoding,
                            log_time: header.log_time,
                            offset,
                            meta,
                        });
                        if self.batch.arena.len() >= BATCH_BYTES
                            || self.batch.items.len() >= BATCH_MESSAGES
                        {
                            self.send();
                        }
                    }
                    _ => {}
                }
            }
            Record::Statistics(s) => self.statistics = Some((offset, s)),
            _ => {}
        }
        if self.shared.kept.load(Ordering::Relaxed) > self.opts.retained_limit
            && self.error.is_none()
        {
            self.error = Some(over_limit(self.path, self.opts, offset));
        }
        if self.error.is_some() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }

    /// The batch's index of the last metadata record read, adding it to
    /// the batch if it is not there yet.
    fn meta_in_force(&mut self) -> Option<usize> {
        let current = self.metas.last()?;
        let metas = &mut self.batch.metas;
        if !metas.last().is_some_and(|m| Arc::ptr_eq(m, current)) {
            metas.push(Arc::clone(current));
        }
        metas.len().checked_sub(1)
    }

    /// Hands the pending batch to the decoder and starts another.
    fn send(&mut self) {
        if self.batch.items.is_empty() {
            return;
        }
        match &mut self.sink {
            Sink::Thread { to, recycled, .. } => {
                let next = recycled.try_recv().unwrap_or_default();
                let full = std::mem::replace(&mut self.batch, next);
                // A send fails only if the decoder panicked, which
                // `Sink::done` passes on when it joins it.
                let _ = to.send(full);
            }
            Sink::Inline(d) => {
                d.take(&self.batch);
                self.batch.clear();
            }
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
                self.encoding = Some(e);
                ControlFlow::Continue(())
            }
        }
    }

    /// The result: the decoder's steps, and the first problem in file
    /// order (the decoder's, whose messages all come before the point where
    /// the walk stopped, then the walk's, then the checks at the end).
    fn finish(mut self, scan_error: Option<ScanError>, len: u64) -> Partial {
        let decoded = self.sink.done();
        let mut out = Partial {
            meta: None,
            encoding: self.encoding,
            steps: decoded.steps,
            error: None,
        };
        if let Some((e, meta)) = decoded.error {
            out.meta = meta;
            out.error = Some(e);
            return out;
        }
        out.meta = self.metas.pop().map(Arc::unwrap_or_clone);
        if let Some(e) = self.error.take() {
            out.error = Some(e);
            return out;
        }
        if let Some(e) = scan_error {
            out.error = Some(LogError::from_scan(self.path, e, len));
            return out;
        }
        if out.meta.is_none() {
            out.error = Some(LogError::format(
                self.path,
                "metadata.gpo",
                "is missing: not a gpo log",
            ));
            return out;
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
                out.error = Some(LogError::format(self.path, field, reason));
            }
        }
        out
    }
}

fn over_limit(path: &Path, opts: ReadOptions, offset: u64) -> LogError {
    LogError::Limit {
        path: path.to_path_buf(),
        offset,
        reason: format!(
            "what the reader keeps (steps, channels, schemas, metadata) would pass its {}-byte limit (a larger --max-memory reads on)",
            opts.retained_limit
        ),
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

    /// A log of `n` steps (episodes of 700) in `encoding`, uncompressed, as bytes.
    fn log_bytes(n: u64, encoding: Encoding) -> Vec<u8> {
        use crate::log::{ActionKind, Compression, Driving, LogWriter, Reference, WriterOptions};
        let meta = LogMeta {
            model_sha256: "0".repeat(64),
            task: "cartpole-hard".into(),
            seed: 0,
            obs_dim: 2,
            action_dim: 1,
            state_dim: Some(1),
            action: ActionKind::Continuous,
            reference: Reference::BitExact,
            driving: Driving::Deterministic,
            dt: 0.02,
            writer: "reader unit test".into(),
            source: "synthetic".into(),
        };
        let path = std::env::temp_dir().join(format!(
            "gpo-reader-{}-{encoding:?}.mcap",
            std::process::id()
        ));
        let opts = WriterOptions {
            encoding,
            compression: Compression::None,
            overwrite: true,
        };
        let mut w = LogWriter::create(&path, &meta, opts).unwrap();
        for i in 0..n {
            let x = i as f32 * 1e-3;
            w.write(&Step {
                log_time: i,
                obs: vec![x, -x],
                action: vec![x * 0.5],
                state: Some(vec![x]),
                reward: Some(1.0),
                done: Some(i % 700 == 699),
                ..st(i / 700, i % 700)
            })
            .unwrap();
        }
        w.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        bytes
    }

    /// The reader with and without its decoding thread gives the same
    /// steps, metadata and problem, whole and cut anywhere (the cuts land
    /// in every batch, so the thread is behind the walk by varying amounts).
    #[test]
    fn the_decoding_thread_changes_nothing_but_speed() {
        for encoding in [Encoding::Json, Encoding::Binary] {
            let bytes = log_bytes(10_000, encoding);
            let path = Path::new("cut.mcap");
            let opts = ReadOptions::default();
            let mut cuts: Vec<usize> = (1..40).map(|k| bytes.len() * k / 40).collect();
            cuts.push(bytes.len());
            for cut in cuts {
                let a = read_bytes(&bytes[..cut], path, opts, true);
                let b = read_bytes(&bytes[..cut], path, opts, false);
                assert_eq!(a.steps, b.steps, "{encoding:?} cut at {cut}");
                assert_eq!(a.meta, b.meta, "{encoding:?} cut at {cut}");
                assert_eq!(a.encoding, b.encoding, "{encoding:?} cut at {cut}");
                assert_eq!(
                    a.error.as_ref().map(ToString::to_string),
                    b.error.as_ref().map(ToString::to_string),
                    "{encoding:?} cut at {cut}"
                );
                if cut == bytes.len() {
                    assert!(a.error.is_none(), "{:?}", a.error);
                    assert_eq!(a.steps.len(), 10_000);
                } else {
                    assert!(a.error.is_some(), "cut at {cut} read as whole");
                }
            }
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
