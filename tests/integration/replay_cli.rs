//! `gpo rollout` → `gpo export` → `gpo verify replay`, from the CLI, on a checkpoint from `gpo train`.
//!
//! The real controller passes bit-exactly, through the interpreter and through
//! the compiled generated crate; a controller with one weight moved by the
//! fewest ULPs that alter an action fails with exit code 1; bad input exits 2.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use std::path::Path;

use gpo_export::interp::Interpreter;
use gpo_export::model::Model;
use gpo_export::network::Layer;
use gpo_verify::log::read_log;
use gpo_verify::replay::episode_starts;
use serde_json::Value;
use support::gpo;

fn ok(args: &[&str]) -> String {
    let (code, out, err) = gpo(args);
    assert_eq!(code, 0, "gpo {args:?}\nstdout:\n{out}\nstderr:\n{err}");
    out
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// Writes `model` with one weight moved up by the fewest ULPs that changes
/// an action on the log's observations: 1, 2, 4, … ULPs, each tried on the
/// 400 largest weights (where one ULP is largest) before the next. A change
/// that alters no action is invisible to any replay, and most single-ULP
/// changes alter none: the tanh head's `tanh(loc) + 1` rounds away any change
/// of `loc` below about 6e-8, and a young policy's `loc` moves by less than
/// that when a weight moves one ULP. Returns the place and the ULPs.
fn perturb_fewest_ulps(model: &Path, log: &Path, out: &Path) -> (String, u32) {
    let steps = read_log(log).unwrap().steps;
    let starts = episode_starts(&steps);
    let base = Model::load(model).unwrap();
    let mut places: Vec<(f32, usize, usize, usize)> = Vec::new();
    for (l, layer) in base.layers.iter().enumerate() {
        if let Layer::Dense { weight, .. } = layer {
            for (o, row) in weight.iter().enumerate() {
                for (i, w) in row.iter().enumerate() {
                    places.push((w.abs(), l, o, i));
                }
            }
        }
    }
    places.sort_by(|a, b| b.0.total_cmp(&a.0));
    places.truncate(400);
    for k in (0..12).map(|e| 1u32 << e) {
        for &(_, l, o, i) in &places {
            let mut m = base.clone();
            let Layer::Dense { weight, .. } = &mut m.layers[l] else {
                unreachable!("a dense place");
            };
            weight[o][i] = f32::from_bits(weight[o][i].to_bits() + k);
            let mut interp = Interpreter::new(&m).unwrap();
            let differs = steps.iter().zip(&starts).any(|(s, start)| {
                if *start {
                    interp.reset();
                }
                let a = interp.act(&s.obs).unwrap().to_vec();
                a.iter()
                    .zip(&s.action)
                    .any(|(x, y)| x.to_bits() != y.to_bits())
            });
            if differs {
                m.save(out, false).unwrap();
                return (format!("/layers/{l}/weight/{o}/{i}"), k);
            }
        }
    }
    panic!("no weight alters an action on this log when moved up to 2048 ULPs");
}

#[test]
fn rollout_export_replay_chain() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ckpt = support::train_small_policy(&d.join("run"));
    let log = d.join("run.mcap");
    let out = ok(&[
        "rollout",
        "--checkpoint",
        p(&ckpt),
        "--episodes",
        "4",
        "--seed",
        "11",
        "--out",
        p(&log),
    ]);
    assert!(out.contains("4 episodes"), "{out}");
    // Nothing is overwritten without --force.
    let (code, _, err) = gpo(&["rollout", "--checkpoint", p(&ckpt), "--out", p(&log)]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("exists"), "{err}");

    let ctl = d.join("ctl");
    ok(&["export", "--checkpoint", p(&ckpt), "--out", p(&ctl)]);
    let model = ctl.join("model.json");
    let (json, junit) = (d.join("report.json"), d.join("report.xml"));
    let out = ok(&[
        "verify",
        "replay",
        "--log",
        p(&log),
        "--model",
        p(&model),
        "--json",
        p(&json),
        "--junit",
        p(&junit),
    ]);
    assert!(out.contains("PASS") && out.contains("bit-exact"), "{out}");
    let r: Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(r["passed"], true);
    assert_eq!(r["episodes"], 4);
    assert!(r["steps"].as_u64().unwrap() >= 4);
    assert_eq!(r["channels"][0]["max_ulp"], 0);
    assert_eq!(r["log_model_sha256"], r["model_sha256"]);
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert!(
        xml.contains("failures=\"0\"") && xml.contains("<testcase"),
        "{xml}"
    );

    // The code that goes into firmware: the generated crate, compiled.
    let out = ok(&["verify", "replay", "--log", p(&log), "--crate", p(&ctl)]);
    assert!(
        out.contains("PASS") && out.contains("generated crate"),
        "{out}"
    );

    // One weight a few ULPs off: both the model and its generated crate fail.
    let bad_model = d.join("bad-model.json");
    let (place, ulps) = perturb_fewest_ulps(&model, &log, &bad_model);
    eprintln!("perturbed {place} by {ulps} ULP");
    let bad = d.join("bad");
    ok(&["export", "--model", p(&bad_model), "--out", p(&bad)]);
    let (bj, bx) = (d.join("bad.json"), d.join("bad.xml"));
    for args in [
        vec![
            "verify",
            "replay",
            "--log",
            p(&log),
            "--model",
            p(&bad_model),
            "--json",
            p(&bj),
            "--junit",
            p(&bx),
        ],
        vec!["verify", "replay", "--log", p(&log), "--crate", p(&bad)],
    ] {
        let (code, out, err) = gpo(&args);
        assert_eq!(code, 1, "{args:?}\n{out}\n{err}");
        assert!(
            out.contains("FAIL") && out.contains("first divergence"),
            "{out}"
        );
        assert!(out.contains("the log names model"), "{out}");
    }
    let r: Value = serde_json::from_slice(&std::fs::read(&bj).unwrap()).unwrap();
    assert_eq!(r["passed"], false);
    let first = &r["first_divergence"];
    assert_eq!(first["obs"].as_array().unwrap().len(), 2);
    assert_ne!(first["expected"], first["got"]);
    let xml = std::fs::read_to_string(&bx).unwrap();
    assert!(
        xml.contains("failures=\"1\"") && xml.contains("<failure"),
        "{xml}"
    );
    // A stated tolerance accepts the one-ULP model.
    let out = ok(&[
        "verify",
        "replay",
        "--log",
        p(&log),
        "--model",
        p(&bad_model),
        "--tolerance",
        "abs=1e-5",
    ]);
    assert!(out.contains("PASS"), "{out}");

    // Sampled driving and the binary encoding are still bit-exact references.
    let sampled = d.join("sampled.mcap");
    ok(&[
        "rollout",
        "--checkpoint",
        p(&ckpt),
        "--episodes",
        "3",
        "--sample",
        "--encoding",
        "binary",
        "--compression",
        "lz4",
        "--out",
        p(&sampled),
    ]);
    let out = ok(&[
        "verify",
        "replay",
        "--log",
        p(&sampled),
        "--model",
        p(&model),
    ]);
    assert!(out.contains("PASS"), "{out}");

    // A log of the trainer's own f64 network is marked external: it passes
    // within the stated default tolerance and is not bit-exact.
    let trainer = d.join("trainer.mcap");
    ok(&[
        "rollout",
        "--checkpoint",
        p(&ckpt),
        "--episodes",
        "3",
        "--policy",
        "trainer",
        "--out",
        p(&trainer),
    ]);
    let out = ok(&[
        "verify",
        "replay",
        "--log",
        p(&trainer),
        "--model",
        p(&model),
    ]);
    assert!(out.contains("PASS") && out.contains("1e-5"), "{out}");
    let (code, out, _) = gpo(&[
        "verify",
        "replay",
        "--log",
        p(&trainer),
        "--model",
        p(&model),
        "--tolerance",
        "exact",
    ]);
    assert_eq!(code, 1, "{out}");

    // Bad input exits 2 and names the file.
    let (code, _, err) = gpo(&[
        "verify",
        "replay",
        "--log",
        p(&d.join("missing.mcap")),
        "--model",
        p(&model),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("missing.mcap"), "{err}");
    let bytes = std::fs::read(&log).unwrap();
    let cut = d.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let (code, _, err) = gpo(&["verify", "replay", "--log", p(&cut), "--model", p(&model)]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("cut.mcap") && err.contains("truncated at byte"),
        "{err}"
    );
    let (code, _, err) = gpo(&[
        "verify",
        "replay",
        "--log",
        p(&log),
        "--model",
        p(&model),
        "--tolerance",
        "abs=x",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--tolerance"), "{err}");
    let (code, _, err) = gpo(&["verify", "replay", "--log", p(&log), "--crate", p(d)]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("Cargo.toml"), "{err}");
}
