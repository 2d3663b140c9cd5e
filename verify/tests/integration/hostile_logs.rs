//! Logs that are sound MCAP but lie: undefined channels, lost, duplicated or late records, statistics that disagree, lengths and chunk sizes that ask for more memory than the file holds. Each is bad input with an error that names what and where.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use std::path::Path;

use gpo_verify::log::{
    read_log_bytes, ActionKind, Driving, LogError, LogMeta, ReadOptions, Reference, Step,
};
use support::raw_mcap::{message_record, record, Raw};

fn meta() -> LogMeta {
    LogMeta {
        model_sha256: "0".repeat(64),
        task: "cartpole-stateless".into(),
        seed: 1,
        obs_dim: 2,
        action_dim: 1,
        state_dim: None,
        action: ActionKind::Continuous,
        reference: Reference::BitExact,
        driving: Driving::Deterministic,
        dt: 0.02,
        writer: "hostile_logs test".into(),
        source: "synthetic".into(),
    }
}

fn step(episode: u64, t: u64) -> Step {
    Step {
        log_time: (episode * 100 + t) * 20_000_000,
        episode,
        step: t,
        obs: vec![0.5, -0.25],
        action: vec![0.125],
        applied: None,
        state: None,
        reward: None,
        done: None,
    }
}

/// Two episodes of four steps, in order, as `(episode, step)`.
const GOOD: [(u64, u64); 8] = [
    (0, 0),
    (0, 1),
    (0, 2),
    (0, 3),
    (1, 0),
    (1, 1),
    (1, 2),
    (1, 3),
];

fn log_of(order: &[(u64, u64)], stats: Option<(u64, &[(u16, u64)])>) -> Vec<u8> {
    let mut r = Raw::new();
    r.gpo_preamble(1, &meta());
    for (i, (e, t)) in order.iter().enumerate() {
        r.step(1, i as u32, &step(*e, *t));
    }
    r.finish(stats)
}

fn read(bytes: &[u8]) -> gpo_verify::log::Partial {
    read_log_bytes(bytes, Path::new("hostile.mcap"), ReadOptions::default())
}

fn format_error(bytes: &[u8]) -> (String, String) {
    match read(bytes).error {
        Some(LogError::Format { field, reason, .. }) => (field, reason),
        other => panic!("expected a format error, got {other:?}"),
    }
}

#[test]
fn a_sound_log_reads_whole_with_or_without_statistics() {
    for stats in [None, Some((8, &[(1u16, 8u64)][..]))] {
        let p = read(&log_of(&GOOD, stats));
        assert!(p.error.is_none(), "{:?}", p.error);
        assert_eq!(p.steps.len(), 8);
    }
}

#[test]
fn a_message_on_an_undefined_channel_is_bad_input() {
    let mut r = Raw::new();
    r.gpo_preamble(1, &meta());
    for (i, (e, t)) in GOOD.iter().enumerate() {
        let ch = if i == 5 { 7 } else { 1 };
        r.step(ch, i as u32, &step(*e, *t));
    }
    let (field, reason) = format_error(&r.finish(None));
    assert_eq!(field, "channel[7]");
    assert!(reason.contains("no channel record defines"), "{reason}");
}

#[test]
fn a_channel_defined_after_its_messages_is_bad_input() {
    let mut r = Raw::new();
    r.schema(1, "gpo.Step", "jsonschema", b"{}");
    r.metadata("gpo", &meta().to_map());
    r.step(1, 0, &step(0, 0));
    r.channel(1, 1, "/gpo/step", "json");
    let (field, reason) = format_error(&r.finish(None));
    assert_eq!(field, "channel[1]");
    assert!(reason.contains("before it"), "{reason}");
}

#[test]
fn a_lost_step_within_an_episode_is_named() {
    let order: Vec<_> = GOOD.iter().copied().filter(|s| *s != (0, 2)).collect();
    let (field, reason) = format_error(&log_of(&order, None));
    assert_eq!(field, "message[2]");
    assert!(reason.contains("steps 2..3 are missing"), "{reason}");
}

#[test]
fn a_duplicated_step_is_named() {
    let mut order = GOOD.to_vec();
    order.insert(6, (1, 1));
    let (field, reason) = format_error(&log_of(&order, None));
    assert_eq!(field, "message[6]");
    assert!(reason.contains("duplicated"), "{reason}");
}

#[test]
fn an_episode_that_starts_late_is_named() {
    let order: Vec<_> = GOOD.iter().copied().filter(|s| *s != (1, 0)).collect();
    let (field, reason) = format_error(&log_of(&order, None));
    assert_eq!(field, "message[4]");
    assert!(reason.contains("episode 1 starts at step 1"), "{reason}");
}

#[test]
fn statistics_that_disagree_with_the_messages_are_bad_input() {
    let (field, reason) = format_error(&log_of(&GOOD, Some((9, &[(1, 9)]))));
    assert_eq!(field, "statistics.message_count");
    assert!(reason.contains("is 9, but the file holds 8"), "{reason}");
    let mut r = Raw::new();
    r.gpo_preamble(1, &meta());
    r.channel(2, 0, "/other", "json");
    for (i, (e, t)) in GOOD.iter().enumerate() {
        r.step(1, i as u32, &step(*e, *t));
    }
    r.message(2, 0, 0, b"{}");
    let (field, reason) = format_error(&r.finish(Some((9, &[(1, 9), (2, 0)]))));
    assert_eq!(field, "statistics.channel_message_counts[1]");
    assert!(reason.contains("is 9, but the file holds 8"), "{reason}");
}

/// A string length flipped to ~4 GiB, in a record the data CRC would only
/// catch after it was parsed: refused by our layout check, by name, before
/// mcap's parser (which would allocate it) runs. (`tests/integration/hostile_input.rs`
/// runs the same under an address-space limit.)
#[test]
fn a_huge_declared_string_length_is_refused_before_parsing() {
    let good = log_of(&GOOD, None);
    // The channel record: magic (8), header record, schema record, then the
    // channel; its topic's length follows opcode, length, id and schema id.
    let mut at = 8;
    let mut channel = None;
    while at < good.len() {
        let len = u64::from_le_bytes(good[at + 1..at + 9].try_into().unwrap()) as usize;
        if good[at] == 0x04 {
            channel = Some(at);
            break;
        }
        at += 9 + len;
    }
    let topic_len = channel.unwrap() + 9 + 4;
    let mut bad = good.clone();
    bad[topic_len + 3] = 0xF0;
    let p = read(&bad);
    match p.error {
        Some(LogError::Corrupt { reason, offset, .. }) => {
            assert!(reason.contains("topic needs"), "{reason}");
            assert_eq!(offset, channel.unwrap() as u64);
        }
        other => panic!("{other:?}"),
    }
}

/// A chunk that declares more than the chunk limit is refused before any
/// decompression; one whose stream yields more than it declares is cut at
/// one byte past the declared size.
#[test]
fn chunk_sizes_are_checked_against_the_limit_and_the_stream() {
    let body = message_record(1, 0, 0, &encode(&step(0, 0)));
    let mut r = Raw::new();
    r.gpo_preamble(1, &meta());
    r.chunk_zstd(&body, 256 << 20);
    match read(&r.finish(None)).error {
        Some(LogError::Limit { reason, .. }) => {
            assert!(
                reason.contains("above the 67108864-byte chunk limit"),
                "{reason}"
            )
        }
        other => panic!("{other:?}"),
    }
    // 32 MiB of an unknown record, declared as 1 KiB.
    let padding = record(0x80, &vec![0u8; 32 << 20]);
    let mut r = Raw::new();
    r.gpo_preamble(1, &meta());
    r.chunk_zstd(&padding, 1024);
    match read(&r.finish(None)).error {
        Some(LogError::Corrupt { reason, .. }) => {
            assert!(
                reason.contains("decompressed to 1024 or more bytes"),
                "{reason}"
            )
        }
        other => panic!("{other:?}"),
    }
}

/// Chunks that together declare more than the total limit stop the read;
/// each alone is within the chunk limit.
#[test]
fn the_total_decompressed_is_bounded() {
    let padding = record(0x80, &vec![0u8; 1 << 20]);
    let mut r = Raw::new();
    r.gpo_preamble(1, &meta());
    for _ in 0..40 {
        r.chunk_zstd(&padding, padding.len() as u64);
    }
    let bytes = r.finish(None);
    let opts = ReadOptions {
        decompressed_limit: 16 << 20,
        ..ReadOptions::default()
    };
    match read_log_bytes(&bytes, Path::new("bomb.mcap"), opts).error {
        Some(LogError::Limit { reason, .. }) => {
            assert!(reason.contains("above the 16777216-byte limit"), "{reason}")
        }
        other => panic!("{other:?}"),
    }
    // Within the default limits the padding is read past and ignored.
    let p = read(&bytes);
    assert!(
        matches!(p.error, None | Some(LogError::Format { .. })),
        "{:?}",
        p.error
    );
}

fn encode(s: &Step) -> Vec<u8> {
    gpo_verify::log::step::encode_json(s)
}

/// Decoding runs on another thread, batches behind the walk; the problem
/// reported is still the first in file order, wherever the two kinds fall.
#[test]
fn the_first_problem_in_file_order_wins_across_batches() {
    const N: u64 = 40_000;
    // (lost step at, undefined channel at, expected field, steps kept)
    let cases: [(Option<u64>, Option<u64>, &str, usize); 4] = [
        (Some(20_000), Some(30_000), "message[20000]", 20_000),
        (Some(35_000), Some(10_000), "channel[7]", 10_000),
        (Some(1_000), Some(36_000), "message[1000]", 1_000),
        (None, Some(39_999), "channel[7]", 39_999),
    ];
    for (lost, undefined, field_want, kept) in cases {
        let mut r = Raw::new();
        r.gpo_preamble(1, &meta());
        let mut t = 0;
        for i in 0..N {
            if Some(i) == lost {
                t += 1;
            }
            let ch = if Some(i) == undefined { 7 } else { 1 };
            r.step(ch, i as u32, &step(0, t));
            t += 1;
        }
        let bytes = r.finish(None);
        let p = read(&bytes);
        match &p.error {
            Some(LogError::Format { field, .. }) => assert_eq!(field, field_want),
            other => panic!("expected a format error, got {other:?}"),
        }
        assert_eq!(p.steps.len(), kept, "{field_want}");
        assert_eq!(p.meta, Some(meta()), "{field_want}");
    }
}
