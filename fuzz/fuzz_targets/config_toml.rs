//! `gpo train --config` TOML: parsing, defaults and the one validation (ranges and memory budget) on arbitrary text.
#![no_main]

use gpo_train::config::TrainConfig;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(cfg) = TrainConfig::resolve(Some((text, "fuzz.toml")), None, None) {
        // What resolves is valid and prints back as TOML that resolves alike.
        let again = cfg.to_commented_toml().expect("a valid config prints");
        let back =
            TrainConfig::resolve(Some((&again, "again.toml")), None, None).expect("round trip");
        assert_eq!(format!("{cfg:?}"), format!("{back:?}"));
    }
});
