//! `checkpoint.json` as every command reads it: decoding, the config's validation and every agreement check, on arbitrary bytes.
#![no_main]

use std::path::Path;

use gpo_train::checkpoint::Checkpoint;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = Checkpoint::from_bytes(data, Path::new("fuzz.json"));
    let _ = gpo_export::freeze::freeze_bytes(data, Path::new("fuzz.json"));
});
