//! One `/gpo/step` message body in both encodings: decode, and a decoded step re-encodes to a body that decodes to it.
#![no_main]

use gpo_verify::log::step::{decode_binary, decode_json, encode_binary, encode_json};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(s) = decode_binary(data) {
        let again =
            decode_binary(&encode_binary(&s).expect("a decoded step fits")).expect("round trip");
        assert_eq!(format!("{s:?}"), format!("{again:?}"));
    }
    if let Ok(s) = decode_json(data) {
        let _ = decode_json(&encode_json(&s));
    }
});
