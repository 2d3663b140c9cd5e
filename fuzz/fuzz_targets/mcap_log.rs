//! The MCAP container and `/gpo/step` reader (streamed, indexed and whole-file scans) on arbitrary bytes: an error or a log, never a panic, and memory within the read limits.
#![no_main]

use std::path::Path;

use gpo_verify::log::container::scan;
use gpo_verify::log::indexed::read_indexed;
use gpo_verify::log::{read_log_bytes, ReadOptions};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // Small limits: the fuzzer's own memory cap must catch any allocation
    // the limits do not justify.
    let opts = ReadOptions::with_max_memory(64 << 20);
    let p = read_log_bytes(data, Path::new("fuzz.mcap"), opts);
    if p.error.is_none() {
        assert!(p.meta.is_some() && p.encoding.is_some());
    }
    let _ = scan(data, opts);
    let _ = read_indexed(data, opts);
});
