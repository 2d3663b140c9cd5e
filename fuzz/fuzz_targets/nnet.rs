//! `.nnet` import (the ACAS Xu text format) on arbitrary text.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = gpo_export::nnet::parse(text, Path::new("fuzz.nnet"), "0");
});
