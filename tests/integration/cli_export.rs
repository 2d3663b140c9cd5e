//! `gpo export` end to end: it writes a crate that builds, and bad input exits 2 with a message naming file and field, touching nothing.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use support::gpo;

use std::path::{Path, PathBuf};
use std::process::Command;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A copy of a fixture checkpoint with `edit` applied to its JSON text.
fn edited_checkpoint(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(support::checkpoint_path("mlp")).unwrap();
    let path = dir.join("checkpoint.json");
    std::fs::write(&path, edit(text)).unwrap();
    path
}

/// Runs `gpo export` on a bad checkpoint and returns stderr, asserting exit 2 and no output.
fn rejects(dir: &Path, checkpoint: &Path) -> String {
    let out = dir.join("out");
    let (code, _, err) = gpo(&["export", "--checkpoint", s(checkpoint), "--out", s(&out)]);
    assert_eq!(code, 2, "stderr: {err}");
    assert!(
        err.contains(s(checkpoint)),
        "message must name the file: {err}"
    );
    assert!(!out.exists(), "nothing may be written on failure");
    err
}

#[test]
fn export_writes_a_crate_that_builds_and_matches_the_golden() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("my-controller");
    let (code, stdout, err) = gpo(&[
        "export",
        "--checkpoint",
        s(&support::checkpoint_path("mlp")),
        "--out",
        s(&out),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        stdout.contains("MACs per inference: 4736"),
        "report printed: {stdout}"
    );
    for f in ["Cargo.toml", "src/lib.rs", "src/weights.rs", "model.json"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // Same code as the golden (only the crate name and runtime path differ).
    let golden = std::fs::read(support::golden_dir("mlp").join("src/weights.rs")).unwrap();
    let weights = std::fs::read(out.join("src/weights.rs")).unwrap();
    let strip = |b: &[u8]| {
        String::from_utf8(b.to_vec())
            .unwrap()
            .replace("fixture-mlp", "X")
            .replace("my-controller", "X")
    };
    assert_eq!(strip(&golden), strip(&weights));
    // The default runtime path points back into this workspace, so it builds as is.
    let status = Command::new(env!("CARGO"))
        .args([
            "build",
            "--offline",
            "--quiet",
            "--manifest-path",
            s(&out.join("Cargo.toml")),
        ])
        .env(
            "CARGO_TARGET_DIR",
            support::root().join("target/generated-crates"),
        )
        .status()
        .unwrap();
    assert!(status.success());
}

#[test]
fn existing_output_is_not_overwritten_without_force() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    let ckpt = support::checkpoint_path("gru");
    let (code, _, err) = gpo(&["export", "--checkpoint", s(&ckpt), "--out", s(&out)]);
    assert_eq!(code, 2);
    assert!(
        err.contains("already exists") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("keep.txt")).unwrap(),
        "mine"
    );
    // A failing export with --force leaves the old directory alone too.
    let bad = edited_checkpoint(t.path(), |t| t.replace("\"version\": 1", "\"version\": 9"));
    let (code, _, _) = gpo(&[
        "export",
        "--checkpoint",
        s(&bad),
        "--out",
        s(&out),
        "--force",
    ]);
    assert_eq!(code, 2);
    assert_eq!(
        std::fs::read_to_string(out.join("keep.txt")).unwrap(),
        "mine"
    );
    // And a good one with --force replaces it whole.
    let (code, _, err) = gpo(&[
        "export",
        "--checkpoint",
        s(&ckpt),
        "--out",
        s(&out),
        "--force",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(!out.join("keep.txt").exists() && out.join("model.json").exists());
}

#[test]
fn truncated_checkpoint() {
    let t = tempfile::tempdir().unwrap();
    let bad = edited_checkpoint(t.path(), |t| t[..t.len() / 2].to_owned());
    let err = rejects(t.path(), &bad);
    assert!(err.contains("EOF while parsing"), "{err}");
}

#[test]
fn corrupt_checkpoint() {
    let t = tempfile::tempdir().unwrap();
    let bad = edited_checkpoint(t.path(), |t| t.replacen("\"weight\"", "\"weight\" ]]", 1));
    let err = rejects(t.path(), &bad);
    assert!(err.contains("line"), "{err}");
}

#[test]
fn nan_weight_is_named_by_layer_and_index() {
    let t = tempfile::tempdir().unwrap();
    // JSON has no NaN; a value beyond f32 range reads as infinity.
    let bad = edited_checkpoint(t.path(), |t| {
        let at = t.find("\"weight\"").unwrap();
        let first = at
            + t[at..]
                .find(|c: char| c == '-' || c.is_ascii_digit())
                .unwrap();
        let end = first + t[first..].find(',').unwrap();
        format!("{}1e39{}", &t[..first], &t[end..])
    });
    let err = rejects(t.path(), &bad);
    assert!(
        err.contains("policy.learner.network.layers[0].weight[0][0]") && err.contains("finite"),
        "{err}"
    );
    // A literal null where a weight should be is named by its path too.
    let bad = edited_checkpoint(t.path(), |t| {
        t.replacen("\"bias\": [\n", "\"bias\": [\n null,", 1)
    });
    let err = rejects(t.path(), &bad);
    assert!(
        err.contains("policy.learner.network.layers[0].bias[0]") && err.contains("null"),
        "{err}"
    );
}

#[test]
fn wrong_dimensions() {
    let t = tempfile::tempdir().unwrap();
    let bad = edited_checkpoint(t.path(), |t| {
        t.replacen("\"obs_dim\": 8", "\"obs_dim\": 9", 1)
    });
    let err = rejects(t.path(), &bad);
    assert!(
        err.contains("policy.learner.network.input_dim") && err.contains("expected 14"),
        "{err}"
    );
}

#[test]
fn unknown_version_and_format() {
    let t = tempfile::tempdir().unwrap();
    let bad = edited_checkpoint(t.path(), |t| {
        t.replacen("\"version\": 1", "\"version\": 2", 1)
    });
    let err = rejects(t.path(), &bad);
    assert!(
        err.contains("gpo-checkpoint version 2 is not supported") && err.contains("version 1"),
        "{err}"
    );
    let bad = edited_checkpoint(t.path(), |t| {
        t.replacen("\"gpo-checkpoint\"", "\"gpo-model\"", 1)
    });
    let err = rejects(t.path(), &bad);
    assert!(err.contains("field `format`"), "{err}");
}

#[test]
fn unknown_layer() {
    let t = tempfile::tempdir().unwrap();
    let bad = edited_checkpoint(t.path(), |t| {
        t.replacen("\"type\": \"tanh\"", "\"type\": \"swish\"", 1)
    });
    let err = rejects(t.path(), &bad);
    assert!(
        err.contains("policy.learner.network.layers[1].type") && err.contains("\"swish\""),
        "{err}"
    );
}

#[test]
fn bad_model_json() {
    let t = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(support::golden_dir("gru").join("model.json")).unwrap();
    for (edit, expect) in [
        (
            text.replacen("\"version\": 1", "\"version\": 3", 1),
            "gpo-model version 3",
        ),
        (text[..text.len() - 40].to_owned(), "EOF while parsing"),
        (
            text.replacen("\"actions\": 3", "\"actions\": 4", 1),
            "expected 4",
        ),
        (
            text.replacen("\"clip\": 5.0", "\"clip\": -5.0", 1),
            "layers[0].clip",
        ),
    ] {
        let path = t.path().join("model.json");
        std::fs::write(&path, edit).unwrap();
        let out = t.path().join("out");
        let (code, _, err) = gpo(&["export", "--model", s(&path), "--out", s(&out)]);
        assert_eq!(code, 2, "{err}");
        assert!(
            err.contains(s(&path)) && err.contains(expect),
            "want {expect:?} in: {err}"
        );
        assert!(!out.exists());
    }
}

#[test]
fn unwritable_output_directory() {
    let t = tempfile::tempdir().unwrap();
    let file = t.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let out = file.join("out");
    let (code, _, err) = gpo(&[
        "export",
        "--checkpoint",
        s(&support::checkpoint_path("mlp")),
        "--out",
        s(&out),
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains(s(&file)),
        "names the path it could not create: {err}"
    );
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");
}

#[test]
fn missing_file_and_bad_crate_name() {
    let t = tempfile::tempdir().unwrap();
    let (code, _, err) = gpo(&[
        "export",
        "--checkpoint",
        "/nonexistent/ckpt.json",
        "--out",
        s(&t.path().join("o")),
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("/nonexistent/ckpt.json"), "{err}");
    let ckpt = support::checkpoint_path("mlp");
    let (code, _, err) = gpo(&[
        "export",
        "--checkpoint",
        s(&ckpt),
        "--out",
        s(&t.path().join("o")),
        "--name",
        "Bad Name",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("\"Bad Name\""), "{err}");
}

/// `--quantize int8`: an integer crate whose qmodel.json is what the
/// quantiser makes from the same box, the measured difference printed; a
/// missing or malformed calibration and a recurrent model exit 2 naming what
/// is wrong, writing nothing.
#[test]
fn export_quantize_int8_writes_the_integer_crate_and_refuses_bad_calibration() {
    let t = tempfile::tempdir().unwrap();
    let model = support::golden_dir("mlp").join("model.json");
    let out = t.path().join("int8");
    let (code, stdout, err) = gpo(&[
        "export",
        "--model",
        s(&model),
        "--out",
        s(&out),
        "--quantize",
        "int8",
        "--calibrate-box",
        "-4:4",
        "--epsilon-budget",
        "0.5",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        stdout.contains("int8 crate") && stdout.contains("0.44x"),
        "{stdout}"
    );
    assert!(
        stdout.contains("largest |int8 action - float action|"),
        "{stdout}"
    );
    // The certified bound over the calibration box, at least what was measured.
    let line = stdout
        .lines()
        .find(|l| l.starts_with("certified over the calibration box"))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(line.contains("the budget ended first"), "{line}");
    for f in ["Cargo.toml", "src/lib.rs", "src/weights.rs", "qmodel.json"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let q = gpo_export::qmodel::QModel::load(&out.join("qmodel.json")).unwrap();
    let m = gpo_export::model::Model::load(&model).unwrap();
    let obs = gpo_export::quantize::box_observations(&[-4.0; 8], &[4.0; 8], 4000, 0);
    let want = gpo_export::quantize::quantize(&m, &obs, &q.calibration.source).unwrap();
    assert_eq!(q, want);

    for (args, says) in [
        (vec!["--calibrate-box", "-4:4,1:2"], "has 2 entries"),
        (vec!["--calibrate-box", "3:1"], "LO <= HI"),
        (vec!["--calibrate-box", "a:1"], "is not a number"),
        (vec![], "--calibrate LOG or --calibrate-box"),
    ] {
        let bad = t.path().join("bad");
        let mut argv = vec![
            "export",
            "--model",
            s(&model),
            "--out",
            s(&bad),
            "--quantize",
            "int8",
        ];
        argv.extend(args);
        let (code, _, err) = gpo(&argv);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains(says), "{err}");
        assert!(!bad.exists());
    }
    let gru = support::golden_dir("gru").join("model.json");
    let bad = t.path().join("bad");
    let (code, _, err) = gpo(&[
        "export",
        "--model",
        s(&gru),
        "--out",
        s(&bad),
        "--quantize",
        "int8",
        "--calibrate-box",
        "-1:1",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains(s(&gru)) && err.contains("GRU") && err.contains("layers[3]"),
        "{err}"
    );
    assert!(!bad.exists());
}
