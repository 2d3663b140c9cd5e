//! `gpo verify bounds` on a policy trained by `gpo train`: wide limits certified, limits inside the observed actions violated with a real counterexample, exit codes.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use std::path::Path;

use gpo_export::interp::Interpreter;
use gpo_export::model::Model;
use serde_json::Value;
use support::gpo;

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

#[test]
fn certifies_and_refutes_a_trained_policy() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = d.join("run");
    support::train_small_policy(&run);
    let ctl = d.join("ctl");
    let (code, _, err) = gpo(&[
        "export",
        "--checkpoint",
        p(&run.join("checkpoint.json")),
        "--out",
        p(&ctl),
    ]);
    assert_eq!(code, 0, "{err}");
    let log = d.join("run.mcap");
    let (code, _, err) = gpo(&[
        "rollout",
        "--checkpoint",
        p(&run.join("checkpoint.json")),
        "--episodes",
        "3",
        "--out",
        p(&log),
    ]);
    assert_eq!(code, 0, "{err}");
    let model_path = ctl.join("model.json");
    let model = Model::load(&model_path).unwrap();

    // The true range of the action over a small box, by dense sampling.
    let (lo, hi) = ([0.1f32, -0.05], [0.2f32, 0.05]);
    let mut interp = Interpreter::new(&model).unwrap();
    let (mut mn, mut mx) = (f32::INFINITY, f32::NEG_INFINITY);
    for i in 0..=40 {
        for j in 0..=40 {
            let o = [
                lo[0] + (hi[0] - lo[0]) * i as f32 / 40.0,
                lo[1] + (hi[1] - lo[1]) * j as f32 / 40.0,
            ];
            let a = interp.act(&o).unwrap().to_vec()[0];
            mn = mn.min(a);
            mx = mx.max(a);
        }
    }
    let spread = mx - mn;
    assert!(spread > 1e-3, "the box should move the action: {mn}..{mx}");
    let spec = d.join("spec.toml");
    std::fs::write(
        &spec,
        format!(
            "[[property]]\nname = \"wider than the true range\"\naction = 0\nlimits = [{}, {}]\nobs_low = [{}, {}]\nobs_high = [{}, {}]\n\n\
             [[property]]\nname = \"over the logged box\"\naction = 0\nlimits = [-1.0, 1.0]\nbox_from_log = \"run.mcap\"\n",
            mn - 0.25 * spread,
            mx + 0.25 * spread,
            lo[0],
            lo[1],
            hi[0],
            hi[1]
        ),
    )
    .unwrap();
    let cert = d.join("cert.json");
    let (code, out, err) = gpo(&[
        "verify",
        "bounds",
        "--model",
        p(&model_path),
        "--spec",
        p(&spec),
        "--json",
        p(&cert),
    ]);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(out.contains("2 of 2 properties certified"), "{out}");
    let c: Value = serde_json::from_slice(&std::fs::read(&cert).unwrap()).unwrap();
    assert_eq!(c["format"], "gpo-certificate");
    assert_eq!(c["all_certified"], true);
    assert_eq!(c["model_sha256"], Value::String(model.sha256().unwrap()));
    let first = &c["properties"][0];
    assert_eq!(first["status"], "certified");
    for m in ["ibp", "crown"] {
        assert!(first["bounds"][m]["action"].is_array(), "{first}");
    }
    // IBP did not decide it and the linear bounds did, so the LP (the
    // costly method) never ran.
    assert_eq!(first["by"], "crown", "{first}");
    assert!(first["bounds"]["lp"].is_null(), "{first}");
    assert_eq!(first["lp"]["solves"], 0, "{first}");

    // Each method alone, from the command line.
    for (m, shown) in [
        ("ibp", "crown —  lp —"),
        ("crown", "lp —"),
        ("lp", "crown —"),
    ] {
        let (code, out, err) = gpo(&[
            "verify",
            "bounds",
            "--model",
            p(&model_path),
            "--spec",
            p(&spec),
            "--methods",
            m,
        ]);
        assert!(matches!(code, 0 | 1 | 3), "{out}\n{err}");
        assert!(out.contains(shown), "--methods {m}: {out}");
    }

    // Limits inside the observed range of actions: violated, with a point that really violates.
    let tight = d.join("tight.toml");
    std::fs::write(
        &tight,
        format!(
            "[[property]]\naction = 0\nlimits = [{}, {}]\nobs_low = [{}, {}]\nobs_high = [{}, {}]\n",
            mn + 0.3 * spread,
            mx - 0.3 * spread,
            lo[0],
            lo[1],
            hi[0],
            hi[1]
        ),
    )
    .unwrap();
    let (code, out, err) = gpo(&[
        "verify",
        "bounds",
        "--model",
        p(&model_path),
        "--spec",
        p(&tight),
        "--json",
        p(&cert),
    ]);
    assert_eq!(code, 1, "{out}\n{err}");
    assert!(out.contains("VIOLATED"), "{out}");
    let c: Value = serde_json::from_slice(&std::fs::read(&cert).unwrap()).unwrap();
    let cx = &c["properties"][0]["counterexample"];
    let obs: Vec<f32> = cx["obs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect();
    let a = interp.act(&obs).unwrap().to_vec()[0];
    assert_eq!(a, cx["action"].as_f64().unwrap() as f32);
    assert!(
        f64::from(a) < mn as f64 + 0.3 * spread as f64
            || f64::from(a) > mx as f64 - 0.3 * spread as f64
    );
    for (i, v) in obs.iter().enumerate() {
        assert!(
            *v >= lo[i] && *v <= hi[i],
            "the counterexample lies in the box"
        );
    }

    // The same limits with neither the search nor branch and bound: nothing
    // refutes them and IBP alone cannot prove them, so the answer is unknown,
    // with its own exit code (3), not a violation's (1).
    let (code, out, err) = gpo(&[
        "verify",
        "bounds",
        "--model",
        p(&model_path),
        "--spec",
        p(&tight),
        "--methods",
        "ibp",
    ]);
    assert_eq!(code, 3, "{out}\n{err}");
    assert!(out.contains("UNKNOWN"), "{out}");

    // Logs with a non-finite observation, for box_from_log (binary: JSON cannot carry them).
    let read = gpo_verify::log::read_log(&log).unwrap();
    for (name, j, v) in [("inf.mcap", 0, f32::INFINITY), ("nan.mcap", 1, f32::NAN)] {
        let mut steps = read.steps.clone();
        steps[3].obs[j] = v;
        let opts = gpo_verify::log::WriterOptions {
            encoding: gpo_verify::log::Encoding::Binary,
            ..Default::default()
        };
        let mut w = gpo_verify::log::LogWriter::create(&d.join(name), &read.meta, opts).unwrap();
        for s in &steps {
            w.write(s).unwrap();
        }
        w.finish().unwrap();
    }
    // Bad specs exit 2 and name the field.
    for (body, field) in [
        ("[[property]]\naction = 0\nlimits = [-1.0, 1.0]\nobs_low = [0.0, 1.0]\nobs_high = [1.0, 0.0]\n", "property[0].obs_low[1]"),
        ("[[property]]\naction = 0\nlimits = [-1.0, 1.0]\nobs_low = [0.0]\nobs_high = [1.0]\n", "property[0].obs_low"),
        ("[[property]]\naction = 0\nlimits = [1.0, -1.0]\nobs_low = [0.0, 0.0]\nobs_high = [1.0, 1.0]\n", "property[0].limits"),
        ("[[property]]\naction = 3\nlimits = [-1.0, 1.0]\nobs_low = [0.0, 0.0]\nobs_high = [1.0, 1.0]\n", "property[0].action"),
        ("[[property]]\naction = 0\nlimit = [-1.0, 1.0]\n", "limit"),
        ("[options]\nmethods = []\n[[property]]\naction = 0\nlimits = [-1.0, 1.0]\nobs_low = [0.0, 0.0]\nobs_high = [1.0, 1.0]\n", "options.methods: is empty"),
        ("[[query]]\nname = \"q\"\ncase = []\n", "query[0].case: is empty"),
        ("[[property]]\naction = 0\nlimits = [-1.0, 1.0]\nbox_from_log = \"inf.mcap\"\n", "message[3] (episode 0, step 3) has obs[0] = inf"),
        ("[[property]]\naction = 0\nlimits = [-1.0, 1.0]\nbox_from_log = \"nan.mcap\"\n", "has obs[1] = NaN"),
    ] {
        let bad = d.join("bad.toml");
        std::fs::write(&bad, body).unwrap();
        let (code, _, err) = gpo(&["verify", "bounds", "--model", p(&model_path), "--spec", p(&bad)]);
        assert_eq!(code, 2, "{body}\n{err}");
        assert!(err.contains("bad.toml") && err.contains(field), "{field}: {err}");
    }
}
