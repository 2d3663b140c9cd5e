//! int8 quantisation of the golden models: actions close to the float model's over the calibrated range, refusals named, documents that round-trip and validate.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;

use gpo_export::interp::{Action, Interpreter};
use gpo_export::model::Model;
use gpo_export::qinterp::QInterpreter;
use gpo_export::qmodel::{QLayer, QModel};
use gpo_export::quantize::{box_observations, quantize};

fn golden(name: &str) -> Model {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../fixtures/golden")
        .join(name)
        .join("model.json");
    Model::load(&p).unwrap()
}

/// `n` observations uniform in `[−4, 4)^dim` (and the corners), from `seed`.
fn observations(n: usize, dim: usize, seed: u64) -> Vec<Vec<f32>> {
    box_observations(&vec![-4.0; dim], &vec![4.0; dim], n, seed)
}

fn continuous(a: Action) -> Vec<f32> {
    match a {
        Action::Continuous(v) => v,
        Action::Discrete(_) => panic!("expected a continuous action"),
    }
}

#[test]
fn golden_mlp_quantised_acts_like_the_float_model() {
    let model = golden("mlp");
    let calib = observations(4000, model.obs_dim, 1);
    let q = quantize(&model, &calib, "uniform [-4, 4)^8, 4000 draws").unwrap();
    let mut fi = Interpreter::new(&model).unwrap();
    let mut qi = QInterpreter::new(&q).unwrap();
    let (low, high) = model.head.limits().unwrap();
    let (mut worst, mut sum, mut n) = (0f32, 0f64, 0usize);
    for o in observations(4000, model.obs_dim, 2) {
        let f = continuous(fi.act(&o).unwrap());
        let a = continuous(qi.act(&o).unwrap());
        for (k, (x, y)) in f.iter().zip(&a).enumerate() {
            assert!((low[k]..=high[k]).contains(y), "{y} outside the limits");
            let e = (x - y).abs() / (high[k] - low[k]);
            worst = worst.max(e);
            sum += f64::from(e);
            n += 1;
        }
    }
    let mean = sum / n as f64;
    // Each table is its function rounded to the output grid; on this net
    // that is within half a step (saturation at the ends could add more).
    for l in &q.layers {
        if let QLayer::Table {
            max_error,
            scale,
            function,
            ..
        } = l
        {
            assert!(
                *max_error <= 0.5 * f64::from(*scale) * (1.0 + 1e-6),
                "{function}: {max_error} vs step {scale}"
            );
            assert!(
                *max_error > 0.0,
                "{function}: a measured error of exactly 0 is implausible"
            );
        }
    }
    println!(
        "golden mlp int8: worst |a_q − a_f| {:.4} of the range, mean {:.5}",
        worst, mean
    );
    // int8 over a 2×64 tanh net: a few percent at worst, a fraction of one on average.
    assert!(worst < 0.05, "worst {worst}");
    assert!(mean < 0.01, "mean {mean}");
    // Flash: int8 weights, with int32 biases and multipliers, against f32 weights.
    let float_bytes = gpo_export::report::ExportReport::new(&model)
        .unwrap()
        .weight_bytes;
    println!(
        "flash: {} B int8 vs {} B f32",
        q.weight_bytes(),
        float_bytes
    );
    assert!(q.weight_bytes() * 2 < float_bytes);
}

#[test]
fn quantised_documents_round_trip_and_validate() {
    let model = golden("mlp");
    let q = quantize(&model, &observations(200, model.obs_dim, 7), "test").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("qmodel.json");
    q.save(&path, false).unwrap();
    assert_eq!(QModel::load(&path).unwrap(), q);
    assert!(
        q.save(&path, false).is_err(),
        "an existing file is not overwritten"
    );

    // A table of the wrong length, a multiplier outside Q31's range, an
    // accumulator that could wrap: each refused by name.
    let mut bad = q.clone();
    if let Some(QLayer::Table { table, .. }) = bad
        .layers
        .iter_mut()
        .find(|l| matches!(l, QLayer::Table { .. }))
    {
        table.pop();
    }
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("table") && e.contains("255"), "{e}");
    let mut bad = q.clone();
    if let QLayer::Dense { multiplier, .. } = &mut bad.layers[0] {
        multiplier[3] = 12;
    }
    let e = bad.validate().unwrap_err().to_string();
    assert!(
        e.contains("layers[0].multiplier[3]") && e.contains("12"),
        "{e}"
    );
    let mut bad = q;
    if let QLayer::Dense { bias, .. } = &mut bad.layers[0] {
        bias[0] = i32::MAX - 10;
    }
    let e = bad.validate().unwrap_err().to_string();
    assert!(
        e.contains("layers[0].weight[0]") && e.contains("wrap"),
        "{e}"
    );
}

#[test]
fn recurrent_models_and_empty_calibration_are_refused_by_name() {
    let gru = golden("gru");
    let e = quantize(&gru, &observations(10, gru.obs_dim, 3), "t")
        .unwrap_err()
        .to_string();
    assert!(e.contains("GRU") && e.contains("layers["), "{e}");
    let mlp = golden("mlp");
    let e = quantize(&mlp, &[], "t").unwrap_err().to_string();
    assert!(e.contains("calibration"), "{e}");
    let e = quantize(&mlp, &[vec![0.0; 3]], "t")
        .unwrap_err()
        .to_string();
    assert!(e.contains("calibration[0]") && e.contains('3'), "{e}");
    let e = quantize(&mlp, &[vec![f32::NAN; mlp.obs_dim]], "t")
        .unwrap_err()
        .to_string();
    assert!(e.contains("calibration[0][0]"), "{e}");
}
