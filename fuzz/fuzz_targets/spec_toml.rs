//! `spec.toml` of `gpo verify bounds`: parsing and validation against the golden MLP on arbitrary text.
#![no_main]

use std::path::Path;

use gpo_verify::bounds::spec::parse;
use libfuzzer_sys::fuzz_target;

mod model;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    // Paths in the spec (box_from_log) resolve inside an empty directory.
    let _ = parse(
        text,
        Path::new("/nonexistent-gpo-fuzz/spec.toml"),
        model::golden_mlp(),
    );
});
