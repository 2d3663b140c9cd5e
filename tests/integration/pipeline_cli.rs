//! `gpo pipeline` runs every stage to the end on a small budget, leaves the files it names, and guards its output directory.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use std::process::Command;

use serde_json::Value;
use support::gpo;

fn stage<'a>(result: &'a Value, name: &str) -> &'a Value {
    result["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == name)
        .unwrap_or_else(|| panic!("no stage {name}"))
}

/// `DIR/pipeline.json`.
fn pipeline_json(out: &std::path::Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("pipeline.json")).unwrap()).unwrap()
}

fn status(result: &Value, name: &str) -> String {
    stage(result, name)["status"].as_str().unwrap().to_owned()
}

#[test]
fn continuous_pipeline_runs_every_stage_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p");
    // The README's first command as it is: the built-in run, trained in full,
    // so that its behavioural certificate has a controller worth certifying.
    let (code, stdout, err) = gpo(&[
        "pipeline",
        "--episodes",
        "2",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{err}");
    for f in [
        "train/checkpoint.json",
        "train/summary.json",
        "controller/Cargo.toml",
        "controller/model.json",
        "rollout.mcap",
        "replay-model.json",
        "replay-crate.json",
        "spec.toml",
        "certificate.json",
        "report.md",
        "learning.svg",
        "kl.svg",
        "alpha.svg",
        "actions.svg",
        "pipeline.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // The built-in run: a history learner on cart-pole without velocities,
    // whose crate keeps the window (reset at episode starts).
    let result = pipeline_json(&out);
    assert_eq!(result["task"], "cartpole-stateless");
    let model = gpo_export::model::Model::load(&out.join("controller/model.json")).unwrap();
    assert_eq!((model.history, model.obs_dim), (Some(4), 2));
    // The task's names and limits reach the firmware crate's root.
    let lib = std::fs::read_to_string(out.join("controller/src/lib.rs")).unwrap();
    assert!(
        lib.contains("pub const HISTORY: usize = 4;") && lib.contains("self.window.reset();"),
        "{lib}"
    );
    let weights = std::fs::read_to_string(out.join("controller/src/weights.rs")).unwrap();
    for (file, text, line) in [
        ("lib.rs", &lib, "pub use weights::OBS_NAMES;"),
        ("lib.rs", &lib, "pub use weights::ACTION_NAMES;"),
        ("lib.rs", &lib, "pub use weights::ACTION_LOW;"),
        (
            "weights.rs",
            &weights,
            "pub const OBS_NAMES: [&str; 2] = [\n    \"x (m)\",\n    \"theta (rad)\",\n];",
        ),
        (
            "weights.rs",
            &weights,
            "pub const ACTION_NAMES: [&str; 1] = [\n    \"cart force (1 = 10 N)\",\n];",
        ),
    ] {
        assert!(text.contains(line), "{file}: {line}\n{text}");
    }
    for s in [
        "train",
        "evaluate",
        "export",
        "rollout",
        "replay-model",
        "replay-crate",
        "certify",
    ] {
        assert_eq!(status(&result, s), "passed", "{s}: {}", stage(&result, s));
    }
    // Firmware: run where the target and QEMU are (CI installs both and
    // requires them), else skipped saying how to get them.
    if support::firmware_available() {
        assert_eq!(
            status(&result, "firmware"),
            "passed",
            "{}",
            stage(&result, "firmware")
        );
        let f = &result["firmware"];
        assert_eq!(f["mismatches"], 0);
        assert!(f["compared"].as_u64().unwrap() >= 32, "{f}");
        assert!(f["instructions_per_mac"].as_f64().unwrap() > 1.0, "{f}");
        // The export report's M4F cost model was fitted on the four golden
        // fixtures; this controller (other widths, trained) was not among
        // them, and the estimate holds to the same 15 % (the pipeline's
        // firmware enables `arm-asm`: estimate index 1).
        let model = gpo_export::model::Model::load(&out.join("controller/model.json")).unwrap();
        let estimate = gpo_export::report::ExportReport::new(&model)
            .unwrap()
            .m4f_total[1] as f64;
        let measured = f["instructions"].as_f64().unwrap();
        assert!(
            (estimate / measured - 1.0).abs() <= 0.15,
            "export report estimates {estimate:.0} instructions per act, QEMU counted {measured:.0}"
        );
        // The firmware ran across an episode boundary: the window's reset is exercised.
        let qemu = std::fs::read_to_string(out.join("firmware/qemu-output.txt")).unwrap();
        assert!(qemu.contains("done"), "{qemu}");
        assert!(qemu.matches("act reset").count() >= 2, "{qemu}");
    } else {
        let detail = stage(&result, "firmware")["detail"]
            .as_str()
            .unwrap()
            .to_owned();
        assert!(
            detail.contains("rustup target add") || detail.contains("apt-get install"),
            "{detail}"
        );
    }
    // The replay is bit-exact through both controllers.
    assert_eq!(result["replay_model"][0], true);
    assert_eq!(result["replay_crate"][2], 0.0);
    // The actuator limits are certified; the spec says where its box came from.
    let spec = std::fs::read_to_string(out.join("spec.toml")).unwrap();
    assert!(
        spec.contains("box_from_log = \"rollout.mcap\"") && spec.contains("limits = [-1.0, 1.0]"),
        "{spec}"
    );
    let required: Vec<&Value> = result["certified"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["required"] == true)
        .collect();
    // The limits (which the tanh head keeps by construction, and the summary
    // says so) and the falling pole (which only a controller that balances keeps).
    assert_eq!(required.len(), 2, "{required:?}");
    assert_eq!(required[0]["by_construction"], true);
    assert_eq!(required[1]["name"], "falling pole: push toward -x");
    assert_eq!(required[1]["by_construction"], false);
    assert!(
        required[1]["status"]
            .as_str()
            .unwrap()
            .starts_with("certified"),
        "{:?}",
        required[1]
    );
    assert!(stdout.contains("holds by construction"), "{stdout}");
    // Certified over the window: the logged box once per slot (4 × 2 values).
    let cert: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("certificate.json")).unwrap())
            .unwrap();
    let first = &cert["properties"][0]["property"]["obs_low"];
    assert_eq!(first.as_array().map(Vec::len), Some(8), "{cert}");
    assert!(
        required[0]["status"]
            .as_str()
            .unwrap()
            .starts_with("certified"),
        "{:?}",
        required[0]
    );
    // Returns are stated beside the task's best (500 on cart-pole).
    assert!(stdout.contains("% of the best, 500)"), "{stdout}");
    assert_eq!(result["best_return"], 500.0);
    // The printed table and the report carry the same summary.
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in [
        "learner return",
        "guider return",
        "replay through the compiled crate",
        "proven range",
        "| stage | status | seconds |",
    ] {
        assert!(
            stdout.contains(needle) && report.contains(needle),
            "{needle}:\n{stdout}"
        );
    }
    assert!(report.contains("![actions](actions.svg)"));
    let actions = std::fs::read_to_string(out.join("actions.svg")).unwrap();
    assert!(actions.contains("proven high, action 0") && actions.contains("limit low, action 0"));
    // The files it leaves re-check by hand with the commands the report names.
    let (code, _, err) = gpo(&[
        "verify",
        "bounds",
        "--model",
        out.join("controller/model.json").to_str().unwrap(),
        "--spec",
        out.join("spec.toml").to_str().unwrap(),
        "--methods",
        "ibp",
    ]);
    assert!(matches!(code, 0 | 1 | 3), "{err}");

    // The same spec fails a controller with the wrong sign: the falling pole
    // is refuted with a window where the flipped controller pushes toward +x,
    // while the limits still hold (by construction).
    let mut flipped = gpo_export::model::Model::load(&out.join("controller/model.json")).unwrap();
    match flipped.layers.last_mut() {
        Some(gpo_export::network::Layer::Dense { weight, bias }) => {
            weight.iter_mut().flatten().for_each(|w| *w = -*w);
            bias.iter_mut().for_each(|b| *b = -*b);
        }
        other => panic!("the last layer is {other:?}"),
    }
    let flipped_path = out.join("flipped.json");
    std::fs::write(&flipped_path, serde_json::to_string(&flipped).unwrap()).unwrap();
    let (code, stdout, err) = gpo(&[
        "verify",
        "bounds",
        "--model",
        flipped_path.to_str().unwrap(),
        "--spec",
        out.join("spec.toml").to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{stdout}\n{err}");
    let falling = stdout
        .split("falling pole: push toward -x")
        .nth(1)
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(falling.contains("VIOLATED"), "{stdout}");
    assert!(
        stdout.contains("action 0 within the actuator limits"),
        "{stdout}"
    );

    // A second pipeline into the same directory replaces the first's output …
    // (on cart-pole with noise, whose falling-pole property is only a
    // finding: 2048 steps do not train a controller that balances).
    let (code, _, err) = gpo(&[
        "pipeline",
        "--task",
        "cartpole-hard",
        "--steps",
        "2048",
        "--episodes",
        "1",
        "--quiet",
        "--no-firmware",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("replacing the previous pipeline output"),
        "{err}"
    );
    let result = pipeline_json(&out);
    assert_eq!(stage(&result, "firmware")["detail"], "--no-firmware");
    assert!(!out.join("firmware").exists());
}

#[test]
fn pipeline_refuses_a_directory_that_is_not_its_own() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("notes.txt"), "mine").unwrap();
    let (code, _, err) = gpo(&[
        "pipeline",
        "--steps",
        "2048",
        "--quiet",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains("not a gpo pipeline's output") && err.contains("nothing was changed"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(dir.path().join("notes.txt")).unwrap(),
        "mine"
    );
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    // Bad input fails before the directory is touched.
    let fresh = dir.path().join("fresh");
    let (code, _, err) = gpo(&[
        "pipeline",
        "--task",
        "cartpole-hrad",
        "--out",
        fresh.to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("cartpole-hard"), "{err}");
    assert!(!fresh.exists());
    let (code, _, err) = gpo(&["pipeline", "--resume", "--out", fresh.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("no interrupted pipeline"), "{err}");
    // A resumed pipeline's settings are its checkpoint's.
    let (code, _, err) = gpo(&["pipeline", "--resume", "--seed", "3"]);
    assert_eq!(code, 2);
    assert!(err.contains("--seed") && err.contains("--resume"), "{err}");
}

#[test]
fn a_gru_learner_is_one_flag_away_and_goes_through_every_stage() {
    // `--learner gru` on a rapier task: a continuous recurrent controller,
    // trained, exported, replayed through model and crate, run on the M4F
    // across an episode boundary, and certified over its hidden-state box.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p");
    let (code, stdout, err) = gpo(&[
        "pipeline",
        "--task",
        "cartpole-stateless",
        "--learner",
        "gru",
        "--steps",
        "4096",
        "--episodes",
        "2",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{err}");
    let result = pipeline_json(&out);
    let mut stages = vec![
        "train",
        "evaluate",
        "export",
        "rollout",
        "replay-model",
        "replay-crate",
        "certify",
    ];
    if support::firmware_available() {
        stages.push("firmware");
    }
    for s in stages {
        assert_eq!(status(&result, s), "passed", "{s}: {}", stage(&result, s));
    }
    let model = gpo_export::model::Model::load(&out.join("controller/model.json")).unwrap();
    assert!(
        model.layers.iter().any(|l| l.type_name() == "gru") && model.history.is_none(),
        "{:?}",
        model
            .layers
            .iter()
            .map(|l| l.type_name())
            .collect::<Vec<_>>()
    );
    // Certified over every hidden state in [-1, 1]^H, as the certificate says.
    let cert: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("certificate.json")).unwrap())
            .unwrap();
    assert_eq!(
        cert["properties"][0]["hidden_box"],
        serde_json::json!([-1.0, 1.0]),
        "{cert}"
    );
}

#[test]
fn discrete_memory_pipeline_runs_firmware_and_explains_the_skipped_certificate() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p");
    let (code, stdout, err) = gpo(&[
        "pipeline",
        "--task",
        "repeat-previous-easy",
        "--steps",
        "4096",
        "--episodes",
        "2",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{err}");
    let result = pipeline_json(&out);
    assert_eq!(status(&result, "replay-crate"), "passed");
    let certify = stage(&result, "certify");
    assert_eq!(certify["status"], "skipped");
    assert!(
        certify["detail"].as_str().unwrap().contains("discrete"),
        "{certify}"
    );
    if support::firmware_available() {
        // A GRU controller with resets at episode starts, discrete actions, on the M4F.
        assert_eq!(
            status(&result, "firmware"),
            "passed",
            "{}",
            stage(&result, "firmware")
        );
        let qemu = std::fs::read_to_string(out.join("firmware/qemu-output.txt")).unwrap();
        assert!(qemu.contains("act reset"), "{qemu}");
    }
}

#[test]
fn missing_qemu_skips_the_firmware_stage_with_the_install_command() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p");
    let o = Command::new(env!("CARGO_BIN_EXE_gpo"))
        .args([
            "pipeline",
            "--task",
            "cartpole-hard",
            "--steps",
            "2048",
            "--episodes",
            "1",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ])
        .env("GPO_QEMU", dir.path().join("no-such-qemu"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(
        err.contains("apt-get install -y qemu-system-arm")
            || err.contains("rustup target add thumbv7em-none-eabihf"),
        "{err}"
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("skipped: "));
}

#[test]
fn an_interrupted_pipeline_resumes_where_training_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p");
    let mut child = Command::new(env!("CARGO_BIN_EXE_gpo"))
        .args([
            "pipeline",
            "--task",
            "cartpole-hard",
            "--steps",
            "61440",
            "--episodes",
            "1",
            "--quiet",
            "--no-firmware",
            "--out",
        ])
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let metrics = out.join("train/metrics.jsonl");
    let start = std::time::Instant::now();
    while std::fs::read_to_string(&metrics).map_or(0, |s| s.lines().count()) < 2 {
        assert!(start.elapsed().as_secs() < 120, "no progress");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the pipeline ended before it was interrupted"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert!(Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    let hint = format!("gpo pipeline --resume --out {}", out.display());
    assert!(
        err.contains(&hint) && !err.contains("gpo train --resume"),
        "{err}"
    );
    assert!(!out.join("pipeline.json").exists());
    let stopped = gpo_train::checkpoint::Checkpoint::load(&out.join("train/checkpoint.json"))
        .unwrap()
        .state
        .iteration;

    let (code, _, err) = gpo(&[
        "pipeline",
        "--resume",
        "--quiet",
        "--no-firmware",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("replacing"), "{err}");
    let result = pipeline_json(&out);
    let steps = result["eval"]["env_steps"].as_u64().unwrap();
    assert!(steps >= 61_440, "{steps}");
    let iterations: Vec<u64> = support::metrics_iterations(&metrics);
    assert!(
        stopped >= 2 && iterations == (1..=iterations.len() as u64).collect::<Vec<_>>(),
        "{stopped} {iterations:?}"
    );
}

#[test]
fn a_config_file_names_the_pipelines_task_unless_the_command_line_does() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(&cfg, "task = \"tigerdoor\"\ntotal_steps = 2048\nseed = 5\n").unwrap();
    let out = dir.path().join("p");
    let (code, _, err) = gpo(&[
        "pipeline",
        "--config",
        cfg.to_str().unwrap(),
        "--quiet",
        "--no-firmware",
        "--episodes",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let result = pipeline_json(&out);
    assert_eq!(
        (result["task"].as_str(), result["algo"].as_str()),
        (Some("tigerdoor"), Some("gpo-clip"))
    );
    assert_eq!(result["eval"]["env_steps"], 2048);
    assert_eq!(result["seed"], 5);
    let (code, _, err) = gpo(&[
        "pipeline",
        "--config",
        cfg.to_str().unwrap(),
        "--task",
        "tigerdoor-alt",
        "--algo",
        "ppo",
        "--quiet",
        "--no-firmware",
        "--episodes",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let result = pipeline_json(&out);
    assert_eq!(
        (result["task"].as_str(), result["algo"].as_str()),
        (Some("tigerdoor-alt"), Some("ppo"))
    );
}

/// `--quantize int8`: the int8 controller is calibrated on the certified
/// box, its distance from the f32 one certified there (never below what the
/// search measured), the log replayed within that bound, and on the M3 its
/// actions are the host's bits, in far fewer instructions than soft float.
#[test]
fn quantized_pipeline_certifies_replays_and_runs_the_int8_controller_on_the_m3() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("q");
    // A bad budget is refused before anything is trained or written.
    let (code, _, err) = gpo(&[
        "pipeline",
        "--quantize",
        "int8",
        "--epsilon-budget",
        "0",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(err.contains("--epsilon-budget"), "{err}");
    assert!(!out.exists());
    let (code, stdout, err) = gpo(&[
        "pipeline",
        "--steps",
        "20000",
        "--episodes",
        "2",
        "--quantize",
        "int8",
        "--epsilon-budget",
        "2",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{err}");
    let result = pipeline_json(&out);
    for s in ["quantize", "replay-int8"] {
        assert_eq!(status(&result, s), "passed", "{s}: {}", stage(&result, s));
    }
    let q = gpo_export::qmodel::QModel::load(&out.join("controller-int8/qmodel.json")).unwrap();
    let model = gpo_export::model::Model::load(&out.join("controller/model.json")).unwrap();
    assert_eq!(q.float_sha256, model.sha256().unwrap());
    assert_eq!(q.history, model.history);
    let lib = std::fs::read_to_string(out.join("controller-int8/src/lib.rs")).unwrap();
    assert!(lib.contains("self.window.reset();"), "{lib}");
    let f = &result["int8"];
    let (eps, found) = (&f["epsilon"][0], &f["found"][0]);
    assert!(
        eps.as_f64().unwrap() >= found.as_f64().unwrap(),
        "ε {eps} below the found {found}"
    );
    assert!(found.as_f64().unwrap() > 0.0, "{f}");
    let replay = &f["replay"];
    assert_eq!(replay[0], true, "{replay}");
    assert!(replay[2].as_f64().unwrap() <= eps.as_f64().unwrap(), "{f}");
    assert!(
        f["weight_bytes"].as_u64().unwrap() * 2 < f["float_weight_bytes"].as_u64().unwrap(),
        "{f}"
    );
    if support::firmware_available_for(gpo_verify::firmware::Core::M3) {
        assert_eq!(
            status(&result, "firmware-m3"),
            "passed",
            "{}",
            stage(&result, "firmware-m3")
        );
        let (int8, float) = (&f["firmware_m3"], &f["float_firmware_m3"]);
        assert_eq!(
            (&int8["core"], &int8["mismatches"]),
            (&"M3".into(), &0.into())
        );
        assert!(int8["compared"].as_u64().unwrap() >= 32, "{int8}");
        assert!(int8["panic_symbols"].as_array().unwrap().is_empty());
        assert_eq!(float["mismatches"], 0);
        let ratio =
            float["instructions"].as_f64().unwrap() / int8["instructions"].as_f64().unwrap();
        assert!(ratio >= 5.0, "soft-float f32 / int8 instructions {ratio}");
        // The export report's estimate, fitted on the golden controllers, holds on this one.
        let (estimate, measured) = (
            f["estimated_m3_instructions"].as_f64().unwrap(),
            int8["instructions"].as_f64().unwrap(),
        );
        assert!(
            (estimate / measured - 1.0).abs() <= 0.15,
            "estimated {estimate} vs {measured} instructions"
        );
    } else {
        assert_eq!(status(&result, "firmware-m3"), "skipped");
    }
}
