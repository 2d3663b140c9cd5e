//! `gpo verify bounds` with linear and argmax properties and VNNLIB, and `gpo import vnnlib`, on imported networks.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use gpo_export::interp::Interpreter;
use gpo_export::model::Model;

fn s(p: &std::path::Path) -> &str {
    p.to_str().unwrap()
}

/// The value of `(NAME value)` in a VNN-COMP result file.
fn result_value(text: &str, name: &str) -> f32 {
    let at = text.find(&format!("({name} ")).unwrap() + name.len() + 2;
    text[at..].split(')').next().unwrap().parse().unwrap()
}

#[test]
fn vnnlib_on_an_imported_nnet_answers_sat_with_a_real_counterexample_and_unsat() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model.json");
    let (code, _, err) = support::gpo(&[
        "import",
        "nnet",
        s(&support::fixture("onnx/small.nnet")),
        "--out",
        s(&model),
    ]);
    assert_eq!(code, 0, "{err}");

    // The import records the normalisation it folded in, and a VNNLIB
    // property's units are then a stated choice, never a guess.
    let imported = Model::load(&model).unwrap();
    let n = imported.normalisation.clone().unwrap();
    assert_eq!(
        (n.input_mean.clone(), n.output_range),
        (vec![0.0, 0.25, -0.5], 4.0)
    );
    let result = dir.path().join("result.txt");
    let sat = support::fixture("vnnlib/small_sat.vnnlib");
    let (code, _, err) = support::gpo(&[
        "verify",
        "bounds",
        "--model",
        s(&model),
        "--vnnlib",
        s(&sat),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--units normalised or --units raw"), "{err}");
    // In normalised units the property is about the network without its
    // normalisation (what VNN-COMP's ONNX files hold); a witness replays there.
    let (code, out, err) = support::gpo(&[
        "verify",
        "bounds",
        "--model",
        s(&model),
        "--vnnlib",
        s(&sat),
        "--units",
        "normalised",
        "--result",
        s(&result),
    ]);
    assert!(code == 0 || code == 1, "{out}{err}");
    assert!(out.contains("in normalised units"), "{out}");
    let text = std::fs::read_to_string(&result).unwrap();
    if text.starts_with("sat") {
        let value = |name: &str| result_value(&text, name);
        let y = Interpreter::new(&imported.normalised().unwrap())
            .unwrap()
            .act(&[value("X_0"), value("X_1"), value("X_2")])
            .unwrap()
            .to_vec();
        assert_eq!(y, vec![value("Y_0"), value("Y_1")], "{text}");
    }
    // These fixtures are written in raw units.
    let (code, out, err) = support::gpo(&[
        "verify",
        "bounds",
        "--model",
        s(&model),
        "--vnnlib",
        s(&sat),
        "--units",
        "raw",
        "--result",
        s(&result),
    ]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(out.contains("sat: VIOLATED in case 0"), "{out}");
    // VNN-COMP's result file: parse X_i, re-run, check Y_0 ≤ Y_1 in the corner.
    let text = std::fs::read_to_string(&result).unwrap();
    assert!(text.starts_with("sat\n"), "{text}");
    let value = |name: &str| result_value(&text, name);
    let x = [value("X_0"), value("X_1"), value("X_2")];
    assert!(
        (0.5..=1.0).contains(&x[0])
            && (-1.0..=-0.5).contains(&x[1])
            && (0.0..=0.25).contains(&x[2])
    );
    let y = Interpreter::new(&Model::load(&model).unwrap())
        .unwrap()
        .act(&x)
        .unwrap()
        .to_vec();
    assert!(y[0] <= y[1], "{y:?}");
    assert_eq!(y, vec![value("Y_0"), value("Y_1")]);

    let unsat = support::fixture("vnnlib/small_unsat.vnnlib");
    let (code, out, err) = support::gpo(&[
        "verify",
        "bounds",
        "--model",
        s(&model),
        "--vnnlib",
        s(&unsat),
        "--units",
        "raw",
        "--result",
        s(&result),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(std::fs::read_to_string(&result).unwrap(), "unsat\n");

    // gpo import vnnlib writes a spec that gives the same answer, and a certificate with the query.
    let spec = dir.path().join("spec.toml");
    let (code, _, err) = support::gpo(&[
        "import",
        "vnnlib",
        s(&unsat),
        "--model",
        s(&model),
        "--units",
        "raw",
        "--out",
        s(&spec),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::read_to_string(&spec)
        .unwrap()
        .contains("units = \"raw\"\n"));
    let cert = dir.path().join("cert.json");
    let (code, out, err) = support::gpo(&[
        "verify",
        "bounds",
        "--model",
        s(&model),
        "--spec",
        s(&spec),
        "--json",
        s(&cert),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cert).unwrap()).unwrap();
    assert_eq!(doc["queries"][0]["answer"], "unsat");
    assert_eq!(doc["all_certified"], true);

    // A property about outputs the model does not have names the line.
    let bad = dir.path().join("bad.vnnlib");
    std::fs::write(&bad, "(declare-const X_0 Real)\n(declare-const Y_5 Real)\n").unwrap();
    let (code, _, err) = support::gpo(&[
        "verify",
        "bounds",
        "--model",
        s(&model),
        "--vnnlib",
        s(&bad),
        "--units",
        "raw",
    ]);
    assert_ne!(code, 0);
    assert!(
        err.contains("bad.vnnlib: line 2") && err.contains("Y_5"),
        "{err}"
    );
}

#[test]
fn linear_and_argmax_properties_from_a_spec() {
    let dir = tempfile::tempdir().unwrap();
    // The GRU actor imported from PyTorch, argmax head (fixtures/golden/onnx-gru).
    let gru = support::golden_dir("onnx-gru").join("model.json");
    let spec = dir.path().join("spec.toml");
    std::fs::write(
        &spec,
        "[[property]]\nname = \"logit bound\"\nlinear = [{ c = [1.0, 0.0, 0.0], d = 1000.0 }]\nobs_low = [-1, -1, -1, -1, -1]\nobs_high = [1, 1, 1, 1, 1]\n\n\
         [[property]]\nname = \"stays 0\"\nargmax = 0\nobs_low = [-3, -3, -3, -3, -3]\nobs_high = [3, 3, 3, 3, 3]\n",
    )
    .unwrap();
    let cert = dir.path().join("cert.json");
    let (code, out, err) = support::gpo(&[
        "verify",
        "bounds",
        "--model",
        s(&gru),
        "--spec",
        s(&spec),
        "--json",
        s(&cert),
    ]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(
        out.contains("logit bound: 1 case(s)\n  unsat: CERTIFIED"),
        "{out}"
    );
    assert!(out.contains("stays 0: 2 case(s)\n  sat: VIOLATED"), "{out}");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cert).unwrap()).unwrap();
    let w = &doc["queries"][1]["witness"];
    assert_eq!(
        w["hidden"].as_array().unwrap().len(),
        1,
        "a GRU counterexample carries its hidden state"
    );

    // Action limits do not apply to a discrete policy: the message says what does.
    std::fs::write(&spec, "[[property]]\naction = 0\nlimits = [0, 1]\nobs_low = [0, 0, 0, 0, 0]\nobs_high = [1, 1, 1, 1, 1]\n").unwrap();
    let (code, _, err) =
        support::gpo(&["verify", "bounds", "--model", s(&gru), "--spec", s(&spec)]);
    assert_ne!(code, 0);
    assert!(
        err.contains("property[0].limits") && err.contains("argmax = K"),
        "{err}"
    );
    // A linear row of the wrong length.
    std::fs::write(&spec, "[[property]]\nlinear = [{ c = [1.0], d = 0.0 }]\nobs_low = [0, 0, 0, 0, 0]\nobs_high = [1, 1, 1, 1, 1]\n").unwrap();
    let (code, _, err) =
        support::gpo(&["verify", "bounds", "--model", s(&gru), "--spec", s(&spec)]);
    assert_ne!(code, 0);
    assert!(
        err.contains("property[0].linear[0].c") && err.contains("3 values (the logits)"),
        "{err}"
    );
}
