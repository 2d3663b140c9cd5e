//! Peak memory of a replay: a 10 MB-class file whose chunks decompress to gigabytes stays below 256 MiB resident.
//!
//! One test in its own binary, so the process's peak RSS (`VmHWM` in
//! `/proc/self/status`, reset through `/proc/self/clear_refs` after the file
//! is built) is the read's and the replay's alone.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod support;

use std::path::{Path, PathBuf};

use gpo_export::model::Model;
use gpo_verify::log::{read_log, read_log_bytes, LogError, ReadOptions, DEFAULT_MAX_MEMORY};
use gpo_verify::replay::{replay, InterpreterController, Tolerance};
use support::raw_mcap::{message_record, record, Raw};

fn fixture(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../fixtures")
        .join(p)
}

fn status_kib(key: &str) -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = s.lines().find(|l| l.starts_with(key)).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

#[test]
fn a_decompression_bomb_replays_below_256_mib() {
    let log = read_log(&fixture("logs/cartpole-hard/run.mcap")).unwrap();
    // The fixture's steps, with 48 chunks of padding between them: each
    // chunk within the 64 MiB chunk limit, 2.3 GiB in all, half of it an
    // unknown record and half messages on another topic.
    const CHUNK: usize = 48 << 20;
    let unknown = record(0x80, &vec![0u8; CHUNK - 9]);
    let other = message_record(2, 0, 0, &vec![0u8; CHUNK - 9 - 22]);
    let mut r = Raw::new();
    r.gpo_preamble(1, &log.meta);
    r.channel(2, 0, "/padding", "raw");
    let n = log.steps.len();
    for (i, s) in log.steps.iter().enumerate() {
        r.step(1, i as u32, s);
        if i * 48 / n != (i + 1) * 48 / n {
            r.chunk_zstd(if i % 2 == 0 { &unknown } else { &other }, CHUNK as u64);
        }
    }
    drop((unknown, other));
    let bytes = r.finish(None);
    assert!(bytes.len() < 10 << 20, "{} bytes", bytes.len());
    let model = Model::load(&fixture("logs/cartpole-hard/model.json")).unwrap();

    std::fs::write("/proc/self/clear_refs", "5").expect("resetting the peak RSS");
    let before = status_kib("VmHWM:");
    let p = read_log_bytes(&bytes, Path::new("bomb.mcap"), ReadOptions::default());
    assert!(p.error.is_none(), "{:?}", p.error);
    assert_eq!(p.steps, log.steps);
    let mut ctrl = InterpreterController::new(&model, "model.json").unwrap();
    let report = replay(&p.steps, None, &mut ctrl, Tolerance::Exact).unwrap();
    assert!(
        report.passed && report.steps == log.steps.len(),
        "{report:?}"
    );
    let peak_mib = status_kib("VmHWM:") / 1024;
    eprintln!(
        "peak RSS {peak_mib} MiB (before the read {} MiB) for a {}-byte file of {} steps",
        before / 1024,
        bytes.len(),
        p.steps.len()
    );
    assert!(peak_mib < 256, "peak RSS {peak_mib} MiB");

    // The same file under a budget smaller than one chunk stops by name.
    let small = ReadOptions::with_max_memory(DEFAULT_MAX_MEMORY / 8);
    match read_log_bytes(&bytes, Path::new("bomb.mcap"), small).error {
        Some(LogError::Limit { reason, .. }) => assert!(reason.contains("chunk limit"), "{reason}"),
        other => panic!("{other:?}"),
    }
}
