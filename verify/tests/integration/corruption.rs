//! Corruption test: 10⁴ bit-flipped and truncated variants of logs → no panic, no abort, no silently wrong message.
//!
//! The logs: the committed `gpo rollout` fixture and four synthetic ones
//! covering both encodings and all three chunk compressions. Each variant is
//! a truncation (30 %), one bit flip (40 %), 2–8 bit flips (20 %) or a random
//! burst of up to 15 bytes (10 %). It must read back exactly, or report a
//! typed error; a truncation must return a correct prefix of the steps.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use gpo_verify::log::indexed::read_indexed;
use gpo_verify::log::{
    read_log, read_log_bytes, ActionKind, Compression, Driving, Encoding, LogError, LogMeta,
    LogWriter, ReadOptions, Reference, Step, WriterOptions,
};
use mcap::records::MessageHeader;
use rand::{Rng, SeedableRng};

thread_local! {
    /// The messages of the undamaged file being varied, as the indexed reader gives them.
    static INDEX_TRUTH: std::cell::RefCell<Vec<(MessageHeader, Vec<u8>)>> = const { std::cell::RefCell::new(Vec::new()) };
}
use rand_chacha::ChaCha8Rng;

fn meta() -> LogMeta {
    LogMeta {
        model_sha256: "0".repeat(64),
        task: "cartpole-hard".into(),
        seed: 1,
        obs_dim: 2,
        action_dim: 1,
        state_dim: Some(4),
        action: ActionKind::Continuous,
        reference: Reference::BitExact,
        driving: Driving::Deterministic,
        dt: 0.02,
        writer: "corruption test".into(),
        source: "synthetic".into(),
    }
}

fn steps(n: u64) -> Vec<Step> {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    (0..n)
        .map(|i| Step {
            log_time: i * 20_000_000,
            episode: i / 50,
            step: i % 50,
            obs: vec![rng.gen_range(-1.0..1.0), rng.gen_range(-3.0..3.0)],
            action: vec![rng.gen_range(-1.0..1.0)],
            applied: None,
            state: Some((0..4).map(|_| rng.gen_range(-2.0..2.0)).collect()),
            reward: Some(1.0),
            done: Some(i % 50 == 49),
        })
        .collect()
}

fn write(
    dir: &Path,
    name: &str,
    encoding: Encoding,
    compression: Compression,
) -> (Vec<u8>, Vec<Step>, LogMeta) {
    let path = dir.join(name);
    let s = steps(300);
    let opts = WriterOptions {
        encoding,
        compression,
        overwrite: false,
    };
    let mut w = LogWriter::create(&path, &meta(), opts).unwrap();
    for x in &s {
        w.write(x).unwrap();
    }
    assert_eq!(w.finish().unwrap(), 300);
    let log = read_log(&path).unwrap();
    assert_eq!(log.steps, s);
    assert_eq!(log.meta, meta());
    assert_eq!(log.encoding, encoding);
    (std::fs::read(&path).unwrap(), s, meta())
}

/// The committed `gpo rollout` log (fixtures/logs/README.md says how it is made).
fn fixture_log() -> (Vec<u8>, Vec<Step>, LogMeta) {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/logs/cartpole-hard/run.mcap");
    let log = read_log(&path).unwrap();
    (std::fs::read(&path).unwrap(), log.steps, log.meta)
}

#[derive(Debug, Default)]
struct Counts {
    variants: usize,
    read_correctly: usize,
    typed_errors: usize,
    truncated_errors: usize,
    panics: usize,
    silently_wrong: usize,
    bad_prefix: usize,
    indexed_correct: usize,
    indexed_errors: usize,
    indexed_panics: usize,
    indexed_wrong: usize,
}

/// The index-based reader on the same variant: exact, or an error.
fn check_indexed(bytes: &[u8], truth: &[(MessageHeader, Vec<u8>)], c: &mut Counts) {
    match catch_unwind(AssertUnwindSafe(|| {
        read_indexed(bytes, ReadOptions::default())
    })) {
        Err(_) => c.indexed_panics += 1,
        Ok(Err(_)) => c.indexed_errors += 1,
        Ok(Ok(ix)) if ix.messages == truth => c.indexed_correct += 1,
        Ok(Ok(_)) => c.indexed_wrong += 1,
    }
}

fn check(bytes: &[u8], truth: &[Step], truth_meta: &LogMeta, cut: Option<usize>, c: &mut Counts) {
    c.variants += 1;
    let index_truth = INDEX_TRUTH.with(|t| t.borrow().clone());
    check_indexed(bytes, &index_truth, c);
    let path = Path::new("variant.mcap");
    let r = catch_unwind(AssertUnwindSafe(|| {
        read_log_bytes(bytes, path, ReadOptions::default())
    }));
    let Ok(p) = r else {
        c.panics += 1;
        return;
    };
    match &p.error {
        None => {
            if p.steps == truth && p.meta.as_ref() == Some(truth_meta) {
                c.read_correctly += 1;
            } else {
                c.silently_wrong += 1;
            }
        }
        Some(e) => {
            c.typed_errors += 1;
            if let (Some(cut), LogError::Truncated { offset, .. }) = (cut, e) {
                c.truncated_errors += 1;
                assert!(*offset as usize <= cut, "{e}");
                // Everything before the cut comes back, and only that.
                if p.steps.len() > truth.len() || p.steps[..] != truth[..p.steps.len()] {
                    c.bad_prefix += 1;
                }
            }
        }
    }
}

#[test]
fn ten_thousand_damaged_variants_never_read_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let files = [
        fixture_log(),
        write(
            dir.path(),
            "json-zstd.mcap",
            Encoding::Json,
            Compression::Zstd,
        ),
        write(
            dir.path(),
            "json-none.mcap",
            Encoding::Json,
            Compression::None,
        ),
        write(
            dir.path(),
            "bin-lz4.mcap",
            Encoding::Binary,
            Compression::Lz4,
        ),
        write(
            dir.path(),
            "bin-none.mcap",
            Encoding::Binary,
            Compression::None,
        ),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let mut c = Counts::default();
    for i in 0..10_000 {
        let (bytes, truth, truth_meta) = &files[i % files.len()];
        let ix = read_indexed(bytes, ReadOptions::default())
            .unwrap()
            .messages;
        assert_eq!(ix.len(), truth.len());
        INDEX_TRUTH.with(|t| *t.borrow_mut() = ix);
        let mut v = bytes.clone();
        match rng.gen_range(0..10) {
            0..=2 => {
                let cut = rng.gen_range(0..v.len());
                v.truncate(cut);
                check(&v, truth, truth_meta, Some(cut), &mut c);
                continue;
            }
            3..=6 => {
                let bit = rng.gen_range(0..8 * v.len());
                v[bit / 8] ^= 1 << (bit % 8);
            }
            7..=8 => {
                for _ in 0..rng.gen_range(2..9) {
                    let bit = rng.gen_range(0..8 * v.len());
                    v[bit / 8] ^= 1 << (bit % 8);
                }
            }
            _ => {
                let at = rng.gen_range(0..v.len());
                let end = (at + rng.gen_range(1..16)).min(v.len());
                rng.fill(&mut v[at..end]);
            }
        }
        check(&v, truth, truth_meta, None, &mut c);
    }
    eprintln!("{c:?}");
    assert_eq!(c.variants, 10_000);
    assert_eq!(c.panics, 0, "{c:?}");
    assert_eq!(c.silently_wrong, 0, "{c:?}");
    assert_eq!(c.bad_prefix, 0, "{c:?}");
    assert_eq!((c.indexed_panics, c.indexed_wrong), (0, 0), "{c:?}");
    // Truncations must be recognised as such, not as generic corruption.
    assert!(c.truncated_errors > 2_500, "{c:?}");
}

/// A gpo log written with mcap's own writer at the given chunking.
fn write_with(opts: mcap::WriteOptions, s: &[Step]) -> Vec<u8> {
    use gpo_verify::log::step::{encode_json, JSON_SCHEMA, SCHEMA_NAME, TOPIC};
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut w = mcap::Writer::with_options(&mut buf, opts).unwrap();
        let schema = w
            .add_schema(SCHEMA_NAME, "jsonschema", JSON_SCHEMA.as_bytes())
            .unwrap();
        let ch = w
            .add_channel(schema, TOPIC, "json", &Default::default())
            .unwrap();
        w.write_metadata(&mcap::records::Metadata {
            name: "gpo".into(),
            metadata: meta().to_map(),
        })
        .unwrap();
        for (i, x) in s.iter().enumerate() {
            let h = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: i as u32,
                log_time: x.log_time,
                publish_time: x.log_time,
            };
            w.write_to_known_channel(&h, &encode_json(x)).unwrap();
        }
        w.finish().unwrap();
    }
    buf.into_inner()
}

/// Cutting a file at every byte returns exactly the steps whose top-level
/// record (message, or the chunk holding it) ended before the cut.
#[test]
fn truncation_at_every_byte_returns_every_complete_record() {
    use gpo_verify::log::container::scan;
    use mcap::records::Record;
    let s = steps(40);
    let files = [
        write_with(mcap::WriteOptions::new().use_chunks(false), &s),
        write_with(
            mcap::WriteOptions::new()
                .compression(None)
                .chunk_size(Some(600)),
            &s,
        ),
        write_with(mcap::WriteOptions::new().chunk_size(Some(900)), &s),
    ];
    for bytes in &files {
        let full = scan(bytes, ReadOptions::default());
        assert!(full.error.is_none());
        let mut starts: Vec<u64> = full.records.iter().map(|(o, _)| *o).collect();
        starts.dedup();
        let end_of = |o: u64| {
            starts
                .iter()
                .copied()
                .find(|x| *x > o)
                .unwrap_or(bytes.len() as u64)
        };
        let message_ends: Vec<u64> = full
            .records
            .iter()
            .filter(|(_, r)| matches!(r, Record::Message { .. }))
            .map(|(o, _)| end_of(*o))
            .collect();
        assert_eq!(message_ends.len(), 40);
        for cut in 0..bytes.len() {
            let p = read_log_bytes(&bytes[..cut], Path::new("cut.mcap"), ReadOptions::default());
            let want = message_ends.iter().filter(|e| **e <= cut as u64).count();
            assert_eq!(p.steps.len(), want, "cut at {cut} of {}", bytes.len());
            assert_eq!(p.steps[..], s[..want]);
            match p.error {
                Some(LogError::Truncated { offset, len, .. }) => {
                    assert!(
                        offset as usize <= cut && len as usize == cut,
                        "cut {cut}: offset {offset}"
                    );
                }
                other => panic!("cut at {cut}: {other:?}"),
            }
        }
        assert!(
            read_log_bytes(bytes, Path::new("whole.mcap"), ReadOptions::default())
                .error
                .is_none()
        );
    }
}
