//! `model.json`: decoding and validation on arbitrary bytes; a model that validates also runs through the interpreter on a zero observation.
#![no_main]

use std::path::Path;

use gpo_export::interp::Interpreter;
use gpo_export::model::Model;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = Model::from_bytes(data, Path::new("fuzz.json")) {
        // Validated models must be runnable: no panic, whatever the weights.
        if m.obs_dim <= 4096 {
            if let Ok(mut it) = Interpreter::new(&m) {
                let _ = it.act(&vec![0.0; m.obs_dim]);
            }
        }
    }
});
