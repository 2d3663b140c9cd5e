//! VNNLIB properties: tokenising, nesting, normal form and box extraction against the golden MLP on arbitrary text.
#![no_main]

use std::path::Path;

use gpo_verify::bounds::vnnlib::parse;
use libfuzzer_sys::fuzz_target;

mod model;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = parse(
        text,
        Path::new("fuzz.vnnlib"),
        model::golden_mlp(),
        "fuzz".into(),
    );
});
