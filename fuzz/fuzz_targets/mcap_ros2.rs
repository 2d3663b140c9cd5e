//! ROS 2 bags: the MCAP walk, topic resolution and the CDR decoders of both message types on arbitrary bytes.
#![no_main]

use std::path::Path;

use gpo_verify::log::ros2::{decode, read_ros2_bytes, JointField, Ros2Type, Selection};
use gpo_verify::log::ReadOptions;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let sel = |topic: &str, fields: &[JointField]| Selection {
        topic: topic.into(),
        fields: fields.to_vec(),
    };
    let _ = read_ros2_bytes(
        data,
        Path::new("fuzz.mcap"),
        &sel(
            "/joint_states",
            &[JointField::Position, JointField::Velocity],
        ),
        &sel("/policy/action", &[]),
        ReadOptions::with_max_memory(64 << 20),
    );
    let _ = decode(Ros2Type::Float32MultiArray, data, &[]);
    let _ = decode(
        Ros2Type::JointState,
        data,
        &[JointField::Effort, JointField::Position],
    );
});
