//! ONNX import: protobuf decoding and the graph-to-model translation on arbitrary bytes.
#![no_main]

use std::path::Path;

use gpo_export::onnx::import::{import, ImportOptions};
use gpo_export::onnx::proto::ModelProto;
use libfuzzer_sys::fuzz_target;
use prost::Message;

fuzz_target!(|data: &[u8]| {
    if let Ok(proto) = ModelProto::decode(data) {
        let _ = import(
            &proto,
            Path::new("fuzz.onnx"),
            "0",
            &ImportOptions::default(),
        );
    }
});
