//! The errors a new user meets first say what to do: files of another version say which gpo to use, a spec's box of the wrong length says what the model wants, missing tools say how to install them.
//!
//! Typos in task and algorithm names (the closest name is suggested) and
//! unknown config keys are tested with the rest of `gpo train` in `train_cli.rs`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use support::{fixture, gpo};

#[test]
fn a_checkpoint_from_a_newer_gpo_says_to_update() {
    let dir = tempfile::tempdir().unwrap();
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("checkpoints/mlp.json")).unwrap())
            .unwrap();
    v["version"] = 99.into();
    let path = dir.path().join("checkpoint.json");
    std::fs::write(&path, v.to_string()).unwrap();
    let out = dir.path().join("c");
    for args in [
        vec![
            "export",
            "--checkpoint",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        vec!["eval", "--checkpoint", path.to_str().unwrap()],
    ] {
        let (code, _, err) = gpo(&args);
        assert_eq!(code, 2, "{args:?}");
        assert!(
            err.contains("checkpoint.json")
                && err.contains("version 99")
                && err.contains("newer gpo")
                && err.contains("update"),
            "{err}"
        );
    }
    v["version"] = 0.into();
    std::fs::write(&path, v.to_string()).unwrap();
    let (code, _, err) = gpo(&["eval", "--checkpoint", path.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(
        err.contains("older gpo") && err.contains("re-train"),
        "{err}"
    );
}

#[test]
fn a_spec_box_of_the_wrong_length_says_what_the_model_observes() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("spec.toml");
    std::fs::write(
        &spec,
        "[[property]]\naction = 0\nlimits = [-2.0, 2.0]\nobs_low = [-1.0, -1.0, -1.0]\nobs_high = [1.0, 1.0, 1.0]\n",
    )
    .unwrap();
    let model = support::golden_dir("mlp").join("model.json");
    let (code, _, err) = gpo(&[
        "verify",
        "bounds",
        "--model",
        model.to_str().unwrap(),
        "--spec",
        spec.to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains("spec.toml")
            && err.contains("property[0].obs_low")
            && err.contains("has 3 entries, but the model observes 8")
            && err.contains("box_from_log"),
        "{err}"
    );
}

#[test]
fn missing_firmware_tools_say_how_to_install_them() {
    use gpo_verify::firmware::FirmwareError;
    let target = FirmwareError::MissingTarget {
        target: gpo_verify::firmware::TARGET,
    }
    .to_string();
    assert!(
        target.contains("rustup target add thumbv7em-none-eabihf"),
        "{target}"
    );
    let qemu = FirmwareError::MissingQemu {
        reason: "not found".into(),
    }
    .to_string();
    assert!(
        qemu.contains("apt-get install -y qemu-system-arm") && qemu.contains("GPO_QEMU"),
        "{qemu}"
    );
}
