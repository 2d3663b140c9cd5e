//! The pipeline's summary table and `report.md` with its plots (learning curves, KL and α, action traces under the proven bounds).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};

use gpo_report::plot::{self, Series};
use gpo_verify::log::Step;

use super::{PipelineResult, StageStatus};
use crate::commands::train::pm;

fn kib(b: u64) -> String {
    if b >= 10 * 1024 {
        format!("{:.1} KiB", b as f64 / 1024.0)
    } else {
        format!("{b} B")
    }
}

/// The Markdown table printed at the end and placed at the top of the report.
pub fn summary_table(r: &PipelineResult) -> String {
    let mut rows: Vec<(String, String)> = vec![(
        "task, algorithm, seed".into(),
        format!("{}, {}, {}", r.task, r.algo, r.seed),
    )];
    if let Some(e) = &r.eval {
        // Each return beside the task's best, where that is known.
        let of_best = |v: [f64; 2]| match r.best_return {
            Some(b) if b > 0.0 => format!("{} ({:.0} % of the best, {b})", pm(v), 100.0 * v[0] / b),
            _ => pm(v),
        };
        rows.push((
            format!("learner return ({} episodes, sampled)", e.episodes),
            of_best(e.learner_return),
        ));
        rows.push((
            "learner return (deployed action)".into(),
            of_best(e.learner_return_deterministic),
        ));
        rows.push((
            "guider return (privileged state, sampled)".into(),
            e.guider_return.map_or("— (no guider)".into(), of_best),
        ));
        rows.push(("environment steps trained".into(), e.env_steps.to_string()));
    }
    if let Some(x) = &r.export {
        rows.push((
            "controller (export report)".into(),
            format!(
                "{} layers, {} MACs, {} weights (flash), {} RAM",
                x.layers.len(),
                x.macs,
                kib(x.weight_bytes as u64),
                kib(x.ram_bytes as u64)
            ),
        ));
    }
    match (&r.firmware, r.stages.iter().find(|s| s.name == "firmware")) {
        (Some(f), _) => rows.push((
            "Cortex-M4F firmware (QEMU mps2-an386)".into(),
            format!(
                "{}/{} actions bit-identical to the log; {:.0} instructions per act ({:.2} per MAC); firmware flash {}, static RAM {}; {} panic symbols",
                f.compared - f.mismatches.min(f.compared),
                f.compared,
                f.instructions,
                f.instructions_per_mac,
                kib(f.flash_bytes),
                kib(f.static_ram_bytes),
                f.panic_symbols.len()
            ),
        )),
        (None, Some(s)) => rows.push((
            "Cortex-M4F firmware (QEMU mps2-an386)".into(),
            match &s.status {
                StageStatus::Skipped(why) => format!("skipped: {why}"),
                StageStatus::Failed(why) => format!("FAILED: {why}"),
                StageStatus::Passed => "passed".into(),
            },
        )),
        _ => {}
    }
    if let Some((episodes, steps, ret)) = r.rollout {
        rows.push((
            "rollout (deployed actions)".into(),
            format!(
                "{episodes} episodes, {steps} steps (an episode lasts at most {}), mean return {ret:.3}",
                r.max_episode_steps
            ),
        ));
    }
    let replay = |x: Option<(bool, usize, f64)>| {
        x.map_or("—".into(), |(ok, n, e)| {
            let e = if e == 0.0 {
                "0".into()
            } else {
                format!("{e:.2e}")
            };
            format!(
                "{} over {n} steps, largest error {e}",
                if ok { "bit-exact" } else { "FAILED" }
            )
        })
    };
    rows.push(("replay through model.json".into(), replay(r.replay_model)));
    rows.push((
        "replay through the compiled crate".into(),
        replay(r.replay_crate),
    ));
    if let Some((lo, hi)) = &r.obs_box {
        let b: Vec<String> = lo
            .iter()
            .zip(hi)
            .map(|(l, h)| format!("[{l:.3}, {h:.3}]"))
            .collect();
        rows.push(("certified observation box".into(), b.join(" × ")));
    }
    for c in &r.certified {
        rows.push((
            c.name.clone(),
            format!(
                "{}{}{}; proven range [{:.4}, {:.4}] vs limits [{}, {}]",
                c.status,
                if c.required {
                    ""
                } else {
                    " (a finding, not required)"
                },
                if c.by_construction {
                    " (holds by construction: the head keeps the action inside these limits whatever the network computes)"
                } else {
                    ""
                },
                c.bound[0],
                c.bound[1],
                c.limits[0],
                c.limits[1]
            ),
        ));
    }
    if let Some(s) = r.stages.iter().find(|s| s.name == "certify") {
        if let StageStatus::Skipped(why) = &s.status {
            rows.push(("certificate".into(), format!("skipped: {why}")));
        }
    }
    if let Some(q) = &r.int8 {
        rows.push((
            "int8 controller (`--quantize int8`)".into(),
            format!(
                "flash for parameters {} B ({:.2}x the f32 crate's {} B), RAM {} B, {} MACs",
                q.weight_bytes,
                q.weight_bytes as f64 / q.float_weight_bytes.max(1) as f64,
                q.float_weight_bytes,
                q.ram_bytes,
                q.macs
            ),
        ));
        if !q.epsilon.is_empty() {
            let v = |x: &[f64]| {
                x.iter()
                    .map(|e| format!("{e:.3e}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            rows.push((
                "certified \\|int8 − f32\\| over the box".into(),
                format!(
                    "[{}] per action (largest found [{}]; {:.1} s{})",
                    v(&q.epsilon),
                    v(&q.found),
                    q.epsilon_seconds,
                    if q.within_2x {
                        ", within 2x"
                    } else {
                        ", the budget ended before 2x"
                    }
                ),
            ));
        }
        if let Some((ok, n, e)) = q.replay {
            rows.push((
                "replay through the int8 controller".into(),
                format!(
                    "{} over {n} steps, largest \\|int8 − logged f32\\| {e:.3e}",
                    if ok {
                        "within the certified bound"
                    } else {
                        "FAILED"
                    }
                ),
            ));
        }
        if let Some(f) = &q.firmware_m3 {
            let soft = q.float_firmware_m3.as_ref().map_or(String::new(), |s| {
                format!(
                    "; the f32 crate in soft float: {:.0} ({:.1}x)",
                    s.instructions,
                    s.instructions / f.instructions.max(1.0)
                )
            });
            rows.push((
                "Cortex-M3 firmware, no FPU (QEMU mps2-an385)".into(),
                format!(
                    "int8: {}/{} actions bit-identical to the host's; {:.0} instructions per act ({:.2} per MAC){soft}; {} panic symbols",
                    f.compared - f.mismatches.min(f.compared),
                    f.compared,
                    f.instructions,
                    f.instructions_per_mac,
                    f.panic_symbols.len()
                ),
            ));
        }
    }
    let mut t = String::from("| | |\n|---|---|\n");
    for (k, v) in rows {
        let _ = writeln!(t, "| {k} | {v} |");
    }
    let _ = writeln!(t, "\n| stage | status | seconds |\n|---|---|---:|");
    for s in &r.stages {
        let status = match &s.status {
            StageStatus::Passed => "passed".to_owned(),
            StageStatus::Failed(why) => format!("FAILED: {why}"),
            StageStatus::Skipped(why) => format!("skipped: {why}"),
        };
        let _ = writeln!(t, "| {} | {status} | {:.1} |", s.name, s.seconds);
    }
    let _ = write!(t, "| total | | {:.1} |", r.seconds);
    t
}

/// `(env_steps, value)` of `key` in every line of `metrics.jsonl` that has it.
fn metric(lines: &[serde_json::Value], key: &str) -> Vec<(f64, f64)> {
    lines
        .iter()
        .filter_map(|v| Some((v["env_steps"].as_f64()?, v[key].as_f64()?)))
        .collect()
}

fn series(label: &str, points: Vec<(f64, f64)>) -> Series {
    Series {
        label: label.into(),
        points,
        band: None,
    }
}

/// Writes `report.md`, `learning.svg`, `kl.svg`, `alpha.svg` and `actions.svg` into `out`.
pub fn write(out: &Path, r: &PipelineResult, steps: &[Step], table: &str) -> Result<()> {
    let metrics_path = out.join("train/metrics.jsonl");
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&metrics_path)
        .with_context(|| format!("reading {}", metrics_path.display()))?
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let title = format!("{} on {} (seed {})", r.algo, r.task, r.seed);
    let mut curves = vec![series("learner", metric(&lines, "learner_return"))];
    let guider = metric(&lines, "guider_return");
    if !guider.is_empty() {
        curves.push(series("guider", guider));
    }
    plot::curves(&out.join("learning.svg"), &title, &curves)?;
    plot::chart(
        &out.join("kl.svg"),
        "KL(guider ‖ learner) on the rollout's observations",
        ("environment steps", "KL (nats)"),
        &[series("KL", metric(&lines, "kl"))],
    )?;
    plot::chart(
        &out.join("alpha.svg"),
        "α (GPO-penalty's KL weight; constant for other algorithms)",
        ("environment steps", "α"),
        &[series("α", metric(&lines, "alpha"))],
    )?;

    // Actions of the first logged episode, with the proven range and limits.
    let first: Vec<&Step> = steps
        .iter()
        .take_while(|s| s.episode == steps[0].episode)
        .collect();
    let dims = first.first().map_or(0, |s| s.action.len());
    let mut traces = vec![];
    let x_end = first.len().saturating_sub(1) as f64;
    for d in 0..dims {
        traces.push(series(
            &format!("action {d}"),
            first
                .iter()
                .filter_map(|s| Some((s.step as f64, f64::from(*s.action.get(d)?))))
                .collect(),
        ));
        if let Some(c) = r.certified.iter().find(|c| c.action == d && c.required) {
            for (label, v) in [
                (format!("proven low, action {d}"), c.bound[0]),
                (format!("proven high, action {d}"), c.bound[1]),
                (format!("limit low, action {d}"), c.limits[0]),
                (format!("limit high, action {d}"), c.limits[1]),
            ] {
                traces.push(series(
                    &label,
                    vec![(0.0, f64::from(v)), (x_end, f64::from(v))],
                ));
            }
        }
    }
    plot::chart(
        &out.join("actions.svg"),
        "deployed actions of the first logged episode, proven range over the box, limits",
        ("step", "action (actuator units)"),
        &traces,
    )?;

    let mut md = format!(
        "# gpo pipeline: {} with {} (seed {})\n\n{table}\n\n",
        r.task, r.algo, r.seed
    );
    md += "Regenerate: `gpo pipeline";
    md += &format!(" --task {} --algo {} --seed {}`", r.task, r.algo, r.seed);
    md += " (every figure is also in `pipeline.json`).\n\n";
    md += "## What the figures mean\n\n\
        - **Returns** are undiscounted episode returns of fresh evaluation episodes. The learner sees only the \
          task's noisy, partial observation; the guider also sees the privileged simulator state, so the gap between \
          them is what the observation costs.\n\
        - **Replay** feeds every logged observation to `controller/model.json` (the interpreter) and to the generated \
          crate compiled on this host, and compares the actions bit for bit with the log (`replay-*.json`).\n\
        - **Firmware** runs the same crate on a Cortex-M4F under QEMU (`firmware/`) over the first logged \
          observations; instructions come from SysTick under `-icount`, calibrated in the same run.\n\
        - **Certificate**: `spec.toml` states the task's actuator limits over the box of every logged observation \
          widened by the margin; `certificate.json` has each method's bounds. A tanh-squashed head keeps actions \
          inside the limits by construction, so for it the informative figure is the *proven range*: no observation \
          in the box can drive the action outside it. The saturation property asks whether the controller can come \
          within the stated fraction of a limit; a counterexample there is a finding about saturation, not a failure.\n\n\
        ## Learning curves\n\n![learner and guider return](learning.svg)\n\n\
        ## KL between guider and learner, and α\n\n![KL](kl.svg)\n\n![alpha](alpha.svg)\n\n\
        ## Actions under the proven bounds\n\n![actions](actions.svg)\n\n\
        ## Files\n\n\
        | file | what | re-check with |\n|---|---|---|\n\
        | `train/checkpoint.json` | the trained run | `gpo eval --checkpoint train/checkpoint.json` |\n\
        | `controller/` | the `no_std` crate to link into firmware | `cargo build` there; docs/firmware.md |\n\
        | `rollout.mcap` | the bit-exact reference log | `gpo verify replay --log rollout.mcap --crate controller` |\n\
        | `spec.toml`, `certificate.json` | the certified properties | `gpo verify bounds --model controller/model.json --spec spec.toml` |\n\
        | `firmware/` | Cortex-M4F firmware, `qemu-output.txt` | `cargo run --release` there |\n\
        | `controller-int8/`, `replay-int8.json` | with `--quantize int8`: the integer crate and its replay | `gpo verify replay --log rollout.mcap --model controller/model.json --quantized controller-int8/qmodel.json` |\n\
        | `firmware-m3-int8/`, `firmware-m3-f32/` | with `--quantize int8`: both crates on the Cortex-M3 | docs/firmware.md |\n";
    let path = out.join("report.md");
    std::fs::write(&path, md).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
