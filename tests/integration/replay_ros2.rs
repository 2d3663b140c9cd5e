//! ROS 2 bags: CDR decoding checked against independent writers and readers, and replay of a bag through a controller.
//!
//! `fixtures/logs/ros2/policy.mcap` was written by mcap-ros2-support's CDR
//! serialiser (`make_bag.py`) from `inputs.json`, which this test produces:
//! observations drawn here and the golden MLP's actions through the interpreter.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use gpo_export::interp::Interpreter;
use gpo_export::model::Model;
use gpo_verify::log::ros2::{read_ros2, JointField, Selection};
use gpo_verify::log::ReadOptions;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};
use support::{fixture, gpo, update_golden};

const STEPS: usize = 100;

/// 100 observations (4 positions, 4 velocities) and the golden MLP's actions, as f32 bits.
fn inputs() -> Value {
    let model = Model::load(&fixture("golden/mlp/model.json")).unwrap();
    let mut interp = Interpreter::new(&model).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (mut obs, mut act) = (Vec::new(), Vec::new());
    for _ in 0..STEPS {
        let o: Vec<f32> = (0..8)
            .map(|i| rng.gen_range(-1.0f32..1.0) * if i < 4 { 1.0 } else { 3.0 })
            .collect();
        let a = interp.act(&o).unwrap().to_vec();
        obs.push(o.iter().map(|x| x.to_bits()).collect::<Vec<u32>>());
        act.push(a.iter().map(|x| x.to_bits()).collect::<Vec<u32>>());
    }
    json!({"model": "fixtures/golden/mlp/model.json", "obs_bits": obs, "action_bits": act})
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn sel(topic: &str, fields: &[JointField]) -> Selection {
    Selection {
        topic: topic.into(),
        fields: fields.to_vec(),
    }
}

#[test]
fn inputs_fixture_is_current() {
    let path = fixture("logs/ros2/inputs.json");
    let want = inputs();
    if update_golden() {
        std::fs::write(&path, serde_json::to_string(&want).unwrap() + "\n").unwrap();
    }
    let have: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    assert_eq!(have, want, "regenerate: see fixtures/logs/ros2/make_bag.py");
}

#[test]
fn decodes_float32_multi_array_and_joint_state_bit_exactly() {
    let want = inputs();
    let bag = fixture("logs/ros2/policy.mcap");
    use JointField::*;
    for (obs, act) in [
        (
            sel("/joint_states", &[Position, Velocity]),
            sel("/policy/action", &[]),
        ),
        (sel("/policy/obs", &[]), sel("/joint_commands", &[Effort])),
    ] {
        let r = read_ros2(&bag, &obs, &act, ReadOptions::default()).unwrap();
        assert_eq!(
            (r.obs_messages, r.action_messages, r.unpaired_actions),
            (STEPS, STEPS, 0)
        );
        assert_eq!(r.steps.len(), STEPS);
        for (i, s) in r.steps.iter().enumerate() {
            assert_eq!(json!(bits(&s.obs)), want["obs_bits"][i], "{obs:?} step {i}");
            assert_eq!(
                json!(bits(&s.action)),
                want["action_bits"][i],
                "{act:?} step {i}"
            );
            assert_eq!(s.step, i as u64);
        }
    }
    // Typed errors name the topic and what is wrong.
    let e = read_ros2(
        &bag,
        &sel("/nope", &[]),
        &sel("/policy/action", &[]),
        ReadOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("/nope") && e.contains("/joint_states"), "{e}");
    let e = read_ros2(
        &bag,
        &sel("/joint_states", &[]),
        &sel("/policy/action", &[]),
        ReadOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("choose fields"), "{e}");
}

#[test]
fn pairing_skips_actions_without_a_fresh_observation() {
    // Actions paired with observations: the reversed selection pairs each
    // observation message with the latest action before it; the first
    // observation has none.
    use JointField::*;
    let r = read_ros2(
        &fixture("logs/ros2/policy.mcap"),
        &sel("/policy/action", &[]),
        &sel("/joint_states", &[Position]),
        ReadOptions::default(),
    )
    .unwrap();
    assert_eq!(r.unpaired_actions, 1);
    assert_eq!(r.steps.len(), STEPS - 1);
}

#[test]
fn independent_python_reader_agrees() {
    let bag = fixture("logs/ros2/policy.mcap");
    let script = fixture("logs/ros2/read_bag.py");
    let Some(stdout) = support::python(&script, &[&bag], "mcap rosbags") else {
        return;
    };
    let py: Value = serde_json::from_slice(&stdout).unwrap();
    use JointField::*;
    let js = read_ros2(
        &bag,
        &sel("/joint_states", &[Position, Velocity]),
        &sel("/joint_commands", &[Effort]),
        ReadOptions::default(),
    )
    .unwrap();
    let fa = read_ros2(
        &bag,
        &sel("/policy/obs", &[]),
        &sel("/policy/action", &[]),
        ReadOptions::default(),
    )
    .unwrap();
    for i in 0..STEPS {
        let p = &py["/joint_states"][i];
        let cat: Vec<Value> = [
            p["position"].as_array().unwrap().clone(),
            p["velocity"].as_array().unwrap().clone(),
        ]
        .concat();
        assert_eq!(json!(bits(&js.steps[i].obs)), Value::Array(cat));
        assert_eq!(
            json!(bits(&js.steps[i].action)),
            py["/joint_commands"][i]["effort"]
        );
        assert_eq!(json!(bits(&fa.steps[i].obs)), py["/policy/obs"][i]["data"]);
        assert_eq!(
            json!(bits(&fa.steps[i].action)),
            py["/policy/action"][i]["data"]
        );
        assert_eq!(
            json!(fa.steps[i].log_time),
            py["/policy/action"][i]["log_time"]
        );
    }
}

#[test]
fn replays_a_ros2_bag_through_model_and_crate() {
    let bag = fixture("logs/ros2/policy.mcap");
    let model = fixture("golden/mlp/model.json");
    let dir = tempfile::tempdir().unwrap();
    let ctl = dir.path().join("ctl");
    let (code, _, err) = gpo(&[
        "export",
        "--model",
        model.to_str().unwrap(),
        "--out",
        ctl.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let base = ["verify", "replay", "--log", bag.to_str().unwrap()];
    for (topics, controller) in [
        (
            [
                "--obs-topic",
                "/joint_states",
                "--action-topic",
                "/policy/action",
            ],
            ["--model", model.to_str().unwrap()],
        ),
        (
            [
                "--obs-topic",
                "/policy/obs",
                "--action-topic",
                "/joint_commands",
            ],
            ["--crate", ctl.to_str().unwrap()],
        ),
    ] {
        let (code, out, err) = gpo(&[&base[..], &topics[..], &controller[..]].concat());
        assert_eq!(code, 0, "{out}\n{err}");
        assert!(
            out.contains("PASS: 100 steps") && out.contains("1e-5"),
            "{out}"
        );
        assert!(err.contains("100 paired"), "{err}");
    }
    // Without topics the bag is not a gpo log, and the message says what to do.
    let (code, _, err) = gpo(&[&base[..], &["--model", model.to_str().unwrap()]].concat());
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("metadata.gpo") && err.contains("--obs-topic"),
        "{err}"
    );
    // Velocities left out: the controller sees the wrong input length.
    let (code, _, err) = gpo(&[
        &base[..],
        &[
            "--obs-topic",
            "/joint_states",
            "--obs-fields",
            "position",
            "--action-topic",
            "/policy/action",
        ],
        &["--model", model.to_str().unwrap()],
    ]
    .concat());
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("obs_dim"), "{err}");
}
