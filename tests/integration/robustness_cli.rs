//! `gpo verify bounds` with a robustness property on the fixture controller: certified with its bound, refuted with a pair the interpreter reproduces, and bad δ or η named with exit 2.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use std::path::Path;

use gpo_export::interp::Interpreter;
use gpo_export::model::Model;
use serde_json::Value;
use support::gpo;

const MODEL: &str = "fixtures/logs/cartpole-hard/model.json";

fn model_path() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(MODEL)
}

/// Runs `gpo verify bounds` on a spec with one robustness property.
fn run(dir: &Path, robustness: &str) -> (i32, String, String, Option<Value>) {
    let spec = dir.join("spec.toml");
    std::fs::write(
        &spec,
        format!(
            "[[property]]\nname = \"noise\"\nrobustness = {robustness}\nobs_low = [-0.5, -0.5]\nobs_high = [0.5, 0.5]\n"
        ),
    )
    .unwrap();
    let json = dir.join("certificate.json");
    let _ = std::fs::remove_file(&json);
    let (code, out, err) = gpo(&[
        "verify",
        "bounds",
        "--model",
        model_path().to_str().unwrap(),
        "--spec",
        spec.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    let cert = std::fs::read_to_string(&json)
        .ok()
        .map(|t| serde_json::from_str(&t).unwrap());
    (code, out, err, cert)
}

#[test]
fn robustness_is_certified_refuted_and_checked() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();

    let (code, out, err, cert) = run(d, "{ delta = [0.01, 0.01], eta = [0.005] }");
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("CERTIFIED: every action moves by at most"),
        "{out}"
    );
    let r = &cert.unwrap()["robustness"][0];
    assert_eq!(r["status"]["status"], "certified", "{r}");
    let (bound, found) = (
        r["bound"][0].as_f64().unwrap(),
        r["found"][0].as_f64().unwrap(),
    );
    assert!(found > 0.0 && found <= bound && bound <= 0.005, "{r}");

    // η below what the search finds: a pair that the interpreter reproduces.
    let (code, out, err, cert) = run(d, "{ delta = [0.01, 0.01], eta = [0.0001] }");
    assert_eq!(code, 1, "{out}{err}");
    assert!(out.contains("VIOLATED: obs"), "{out}");
    let w = &cert.unwrap()["robustness"][0]["status"]["witness"];
    let f32s = |v: &Value| -> Vec<f32> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| {
                x.as_str()
                    .map_or_else(|| x.as_f64().unwrap() as f32, |s| s.parse().unwrap())
            })
            .collect()
    };
    let (obs, reading) = (f32s(&w["obs"]), f32s(&w["reading"]));
    for (o, r) in obs.iter().zip(&reading) {
        assert!(
            (f64::from(*r) - f64::from(*o)).abs() <= 0.01,
            "{obs:?} {reading:?}"
        );
        assert!((-0.5..=0.5).contains(o));
    }
    let model = Model::load(&model_path()).unwrap();
    let mut interp = Interpreter::new(&model).unwrap();
    let a = interp.act(&obs).unwrap().to_vec()[0];
    interp.reset();
    let b = interp.act(&reading).unwrap().to_vec()[0];
    assert!((f64::from(b) - f64::from(a)).abs() > 0.0001, "{a} {b}");

    // Bad input: named, exit 2, no certificate.
    for (robustness, field, says) in [
        (
            "{ delta = [0.01], eta = [0.1] }",
            "property[0].robustness",
            "robustness.delta has 1 entries, expected 2",
        ),
        (
            "{ delta = [0.01, 0.01], eta = [-1.0] }",
            "property[0].robustness",
            "robustness.eta[0] is -1",
        ),
        (
            "{ delta = [0.01, 0.01], eta = [0.1, 0.1] }",
            "property[0].robustness",
            "robustness.eta has 2 entries, expected 1",
        ),
        (
            "{ delta = [0.01, 0.01] }",
            "property[0].robustness",
            "missing field `eta`",
        ),
    ] {
        let (code, out, err, cert) = run(d, robustness);
        assert_eq!(code, 2, "{robustness}: {out}{err}");
        assert!(
            err.contains(field) && err.contains(says),
            "{robustness}: {err}"
        );
        assert!(cert.is_none());
    }
}

/// `--quantized`: the int8 controller `gpo export --quantize int8` made from
/// the fixture is within a generous ε (certified, with the bound and the
/// largest difference found), not within ε = 0 (a re-run observation), and
/// a box past its calibrated range, a missing --quantized or a wrong ε
/// length are named, exit 2.
#[test]
fn int8_against_float_is_certified_refuted_and_checked() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let q = d.join("int8");
    let (code, out, err) = gpo(&[
        "export",
        "--model",
        model_path().to_str().unwrap(),
        "--out",
        q.to_str().unwrap(),
        "--quantize",
        "int8",
        "--calibrate-box",
        "-0.5:0.5",
        "--epsilon-budget",
        "1",
    ]);
    assert!(out.contains("certified over the calibration box"), "{out}");
    assert_eq!(code, 0, "{out}{err}");
    let qmodel = q.join("qmodel.json");
    let run = |spec_body: &str, quantized: bool| {
        let spec = d.join("q.toml");
        std::fs::write(&spec, spec_body).unwrap();
        let json = d.join("q.json");
        let _ = std::fs::remove_file(&json);
        let mut argv = vec![
            "verify".to_string(),
            "bounds".into(),
            "--model".into(),
            model_path().to_str().unwrap().into(),
            "--spec".into(),
            spec.to_str().unwrap().into(),
            "--json".into(),
            json.to_str().unwrap().into(),
        ];
        if quantized {
            argv.extend(["--quantized".into(), qmodel.to_str().unwrap().into()]);
        }
        let refs: Vec<&str> = argv.iter().map(String::as_str).collect();
        let (code, out, err) = gpo(&refs);
        let cert: Option<Value> = std::fs::read_to_string(&json)
            .ok()
            .map(|t| serde_json::from_str(&t).unwrap());
        (code, out, err, cert)
    };
    let prop = |eps: &str, half: f64| {
        format!("[options]\ntime_limit_s = 20.0\nmax_branches = 1000000\n[[property]]\nname = \"int8\"\nepsilon = {eps}\nobs_low = [-{half}, -{half}]\nobs_high = [{half}, {half}]\n")
    };

    let (code, out, err, cert) = run(&prop("[0.01]", 0.25), true);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("CERTIFIED"), "{out}");
    let r = &cert.as_ref().unwrap()["quantization"][0];
    let (bound, found) = (
        r["bounds"]["epsilon"][0].as_f64().unwrap(),
        r["bounds"]["found"][0].as_f64().unwrap(),
    );
    assert!(found > 0.0 && found <= bound && bound <= 0.01, "{r}");
    assert_eq!(cert.unwrap()["quantized"][0], qmodel.to_str().unwrap());

    let (code, out, err, cert) = run(&prop("[0.0]", 0.25), true);
    assert_eq!(code, 1, "{out}{err}");
    let v = &cert.unwrap()["quantization"][0]["status"];
    assert_eq!(v["status"], "violated", "{v}");
    assert_ne!(v["values"][0], v["values"][1], "{v}");

    for (body, quantized, says) in [
        (prop("[0.01]", 0.75), true, "calibrated input range"),
        (
            prop("[0.01]", 0.25),
            false,
            "give the int8 controller with --quantized",
        ),
        (
            prop("[0.01, 0.01]", 0.25),
            true,
            "property[0].epsilon: has 2 entries",
        ),
        (
            prop("[-0.01]", 0.25),
            true,
            "property[0].epsilon[0]: is -0.01",
        ),
    ] {
        let (code, out, err, cert) = run(&body, quantized);
        assert_eq!(code, 2, "{says}: {out}{err}");
        assert!(err.contains(says), "{says}: {err}");
        assert!(cert.is_none());
    }

    // Replay of the float log through an int8 controller calibrated on it:
    // within the certified ε by default, not bit-exact.
    let log = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/logs/cartpole-hard/run.mcap");
    let q2 = d.join("int8-log");
    let (code, out, err) = gpo(&[
        "export",
        "--model",
        model_path().to_str().unwrap(),
        "--out",
        q2.to_str().unwrap(),
        "--quantize",
        "int8",
        "--calibrate",
        log.to_str().unwrap(),
        "--epsilon-budget",
        "1",
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let replay = |extra: &[&str]| {
        let qm = q2.join("qmodel.json");
        let mut argv: Vec<String> = vec![
            "verify".into(),
            "replay".into(),
            "--log".into(),
            log.to_str().unwrap().into(),
            "--model".into(),
            model_path().to_str().unwrap().into(),
            "--quantized".into(),
            qm.to_str().unwrap().into(),
        ];
        argv.extend(extra.iter().map(|s| s.to_string()));
        let refs: Vec<&str> = argv.iter().map(String::as_str).collect();
        gpo(&refs)
    };
    let (code, out, err) = replay(&["--epsilon-budget", "2"]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("certified bound on |int8 - float| over the log's observation box"),
        "{out}"
    );
    let (code, out, err) = replay(&["--tolerance", "exact"]);
    assert_eq!(code, 1, "{out}{err}");
}
