//! Our `/gpo/step` logs read by mcap's Python reader: same metadata, same messages, same float bits.
//!
//! Runs where `python3` has the `mcap` package; CI sets
//! `GPO_REQUIRE_PYTHON_CHECKS=1`, which turns a missing package into a failure.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use gpo_verify::log::read_log;
use serde_json::{json, Value};
use support::{fixture, gpo};

#[test]
fn python_mcap_reader_sees_what_we_wrote() {
    let log = fixture("logs/cartpole-hard/run.mcap");
    let script = fixture("logs/read_gpo_log.py");
    let Some(stdout) = support::python(&script, &[&log], "mcap") else {
        return;
    };
    let py: Value = serde_json::from_slice(&stdout).unwrap();
    let ours = read_log(&log).unwrap();
    assert_eq!(py["encodings"], json!([["jsonschema", "json"]]));
    let meta = &py["metadata"]["gpo"];
    for (k, v) in ours.meta.to_map() {
        assert_eq!(meta[&k], json!(v), "metadata key {k}");
    }
    let steps = py["steps"].as_array().unwrap();
    assert_eq!(steps.len(), ours.steps.len());
    for (p, s) in steps.iter().zip(&ours.steps) {
        let bits = |v: &[f32]| json!(v.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
        assert_eq!(p["obs"], bits(&s.obs));
        assert_eq!(p["action"], bits(&s.action));
        assert_eq!(p["log_time"], json!(s.log_time));
        assert_eq!(
            (p["episode"].as_u64(), p["step"].as_u64()),
            (Some(s.episode), Some(s.step))
        );
    }
}

#[test]
fn fixture_log_replays_bit_exactly() {
    let log = fixture("logs/cartpole-hard/run.mcap");
    let model = fixture("logs/cartpole-hard/model.json");
    let (code, out, err) = gpo(&[
        "verify",
        "replay",
        "--log",
        log.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(
        out.contains("PASS: 97 steps, 3 episodes, bit-exact"),
        "{out}"
    );
}
