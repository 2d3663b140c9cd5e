//! Corruption test: 10⁴ bit-flipped and truncated variants of a log → no panic, no abort, no silently wrong message.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use gpo_verify::log::{
    read_log, read_log_bytes, ActionKind, Compression, Driving, Encoding, LogError, LogMeta,
    LogWriter, ReadOptions, Reference, Step, WriterOptions,
};
use rand::{Rng, SeedableRng};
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
) -> (Vec<u8>, Vec<Step>) {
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
    (std::fs::read(&path).unwrap(), s)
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
}

fn check(bytes: &[u8], truth: &[Step], cut: Option<usize>, c: &mut Counts) {
    c.variants += 1;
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
            if p.steps == truth && p.meta == Some(meta()) {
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
        let (bytes, truth) = &files[i % files.len()];
        let mut v = bytes.clone();
        match rng.gen_range(0..10) {
            0..=2 => {
                let cut = rng.gen_range(0..v.len());
                v.truncate(cut);
                check(&v, truth, Some(cut), &mut c);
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
        check(&v, truth, None, &mut c);
    }
    eprintln!("{c:?}");
    assert_eq!(c.variants, 10_000);
    assert_eq!(c.panics, 0, "{c:?}");
    assert_eq!(c.silently_wrong, 0, "{c:?}");
    assert_eq!(c.bad_prefix, 0, "{c:?}");
    // Truncations must be recognised as such, not as generic corruption.
    assert!(c.truncated_errors > 2_500, "{c:?}");
}
