//! Golden fixtures: the checkpoints and generated crates under `fixtures/` are exactly what the generator and codegen produce now.
//!
//! `UPDATE_GOLDEN=1 cargo test --test golden` rewrites them. The golden crates
//! are workspace members, so a golden that does not compile (or trips clippy)
//! fails CI as well.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod support;

use gpo_export::codegen::{self, CodegenOptions, RuntimeDep};
use gpo_export::freeze;

fn check_or_update(path: &std::path::Path, want: &[u8], stale: &mut Vec<String>) {
    if support::update_golden() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, want).unwrap();
    } else if std::fs::read(path).ok().as_deref() != Some(want) {
        stale.push(path.display().to_string());
    }
}

/// Generates the crate `fixture-NAME` from `model` and compares it with
/// `fixtures/golden/NAME`, file by file, with no extra files there.
fn check_crate(name: &str, model: &gpo_export::model::Model, stale: &mut Vec<String>) {
    let opts = CodegenOptions {
        crate_name: format!("fixture-{name}"),
        runtime: RuntimeDep::Path("../../../runtime_nostd".into()),
    };
    let generated = codegen::generate(model, &opts).unwrap();
    let dir = support::golden_dir(name);
    for (rel, bytes) in &generated.files {
        check_or_update(&dir.join(rel), bytes, stale);
    }
    let expected: Vec<_> = generated.files.iter().map(|(p, _)| p.clone()).collect();
    let extra: Vec<_> = support::list_files(&dir)
        .into_iter()
        .filter(|p| !expected.contains(p) && p.file_name().is_some_and(|n| n != "Cargo.lock"))
        .collect();
    assert!(
        extra.is_empty(),
        "unexpected files in {}: {extra:?}",
        dir.display()
    );
}

#[test]
fn golden_fixtures_are_current() {
    let mut stale = vec![];
    for (name, view) in support::fixtures() {
        let ckpt = support::checkpoint_path(name);
        check_or_update(&ckpt, &support::checkpoint_bytes(&view), &mut stale);

        let model = freeze::freeze_file(&ckpt).unwrap();
        check_crate(name, &model, &mut stale);
    }
    assert!(
        stale.is_empty(),
        "golden files differ from what the generator and codegen produce now:\n  {}\nrerun with UPDATE_GOLDEN=1 and review the diff",
        stale.join("\n  ")
    );
}

/// The PyTorch-made ONNX actors (`fixtures/onnx/make_fixtures.py`) as
/// imported by `gpo import onnx`, and the crates generated from them (run on
/// the Cortex-M4F by `tests/integration/firmware_qemu.rs`).
#[test]
fn imported_onnx_goldens_are_current() {
    use gpo_export::onnx::import::{import_file, HeadChoice, ImportOptions};
    let mut stale = vec![];
    let cases = [
        (
            "onnx-mlp",
            "onnx/mlp_actor.onnx",
            HeadChoice::Tanh {
                low: vec![-2.0],
                high: vec![2.0],
            },
        ),
        ("onnx-gru", "onnx/gru_actor.onnx", HeadChoice::Argmax),
    ];
    for (name, file, head) in cases {
        let opts = ImportOptions {
            head,
            ..Default::default()
        };
        let (model, _) = import_file(&support::fixture(file), &opts).unwrap();
        check_crate(name, &model, &mut stale);
    }
    assert!(
        stale.is_empty(),
        "imported goldens differ from what import and codegen produce now:\n  {}\nrerun with UPDATE_GOLDEN=1 and review the diff",
        stale.join("\n  ")
    );
}

/// The golden MLP and history controller quantised to int8
/// ([`support::quantized_mlp`], [`support::quantized_history`]) and the
/// crates generated from them (run on every core by
/// `tests/integration/firmware_qemu.rs`).
#[test]
fn quantized_goldens_are_current() {
    let mut stale = vec![];
    for (name, q) in [
        ("mlp-int8", support::quantized_mlp()),
        ("history-int8", support::quantized_history()),
    ] {
        let opts = CodegenOptions {
            crate_name: format!("fixture-{name}"),
            runtime: RuntimeDep::Path("../../../runtime_nostd".into()),
        };
        let generated = codegen::generate_quantized(&q, &opts).unwrap();
        let dir = support::golden_dir(name);
        for (rel, bytes) in &generated.files {
            check_or_update(&dir.join(rel), bytes, &mut stale);
        }
    }
    assert!(
        stale.is_empty(),
        "quantised goldens differ from what quantize and codegen produce now:\n  {}\nrerun with UPDATE_GOLDEN=1 and review the diff",
        stale.join("\n  ")
    );
}

#[test]
fn codegen_is_deterministic() {
    let model = freeze::freeze(&support::mlp_checkpoint(), "00").unwrap();
    let opts = CodegenOptions {
        crate_name: "x".into(),
        runtime: RuntimeDep::Version("0.1".into()),
    };
    let a = codegen::generate(&model, &opts).unwrap();
    let b = codegen::generate(&model.clone(), &opts).unwrap();
    assert_eq!(a.files, b.files);
}
