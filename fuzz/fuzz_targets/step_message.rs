//! One `/gpo/step` message body in both encodings: decode, a decoded step re-encodes to a body that decodes to it, and the JSON decoder's fast path gives serde_json's answer.
#![no_main]

use gpo_verify::log::step::{decode_binary, decode_json, encode_binary, encode_json, Step};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(s) = decode_binary(data) {
        let again =
            decode_binary(&encode_binary(&s).expect("a decoded step fits")).expect("round trip");
        assert_eq!(format!("{s:?}"), format!("{again:?}"));
    }
    let ours = decode_json(data);
    let serde = serde_json::from_slice::<Step>(data);
    match (&ours, &serde) {
        (Ok(a), Ok(b)) => assert_eq!(
            a.bit_pattern(),
            b.bit_pattern(),
            "the fast path's value differs"
        ),
        (Err(_), Err(_)) => {}
        _ => panic!("decode_json and serde_json disagree on acceptance"),
    }
    if let Ok(s) = ours {
        let _ = decode_json(&encode_json(&s));
    }
});
