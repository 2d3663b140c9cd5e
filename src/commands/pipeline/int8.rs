//! The pipeline's int8 stages (`--quantize int8`): quantise the learner over the certified box, certify how far its actions can be from the float ones, replay the log within that bound, and run it (and the f32 crate in soft float) on the FPU-less Cortex-M3.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use serde::Serialize;

use gpo_export::codegen::{self, CodegenOptions, RuntimeDep};
use gpo_export::model::Model;
use gpo_export::qinterp::QInterpreter;
use gpo_export::qmodel::{QHead, QModel};
use gpo_verify::bounds::quant;
use gpo_verify::firmware::Core;
use gpo_verify::log::Step;
use gpo_verify::replay::{replay, QuantizedController, Tolerance};

use super::firmware::{self, FirmwareFigures};
use super::StageStatus;

/// Uniform draws over the (stacked) box that set the activation scales.
const CALIBRATION_DRAWS: usize = 4000;

/// What the int8 stages measured (`pipeline.json`'s `int8`).
#[derive(Debug, Clone, Serialize)]
pub struct Int8Figures {
    /// Bytes of parameters in flash, int8 crate.
    pub weight_bytes: usize,
    /// The same for the f32 crate.
    pub float_weight_bytes: usize,
    /// Bytes of RAM (activation buffers and a history window).
    pub ram_bytes: usize,
    /// Multiply-accumulates per act.
    pub macs: usize,
    /// The box it was calibrated on and certified over (per step), low.
    pub box_low: Vec<f64>,
    /// High side of that box.
    pub box_high: Vec<f64>,
    /// Per action, the certified bound on `|a_int8 − a_f32|` over the box
    /// (empty for an argmax head).
    pub epsilon: Vec<f64>,
    /// Per action, the largest difference the search measured.
    pub found: Vec<f64>,
    /// Seconds the certification took.
    pub epsilon_seconds: f64,
    /// Whether the bound came within 2× of the largest difference found.
    pub within_2x: bool,
    /// Replay of the log through the int8 controller: passed, steps, largest |Δ|.
    pub replay: Option<(bool, usize, f64)>,
    /// The int8 crate on the Cortex-M3.
    pub firmware_m3: Option<FirmwareFigures>,
    /// What `gpo export --quantize` estimates for it there (`gpo_export::mcu_cost`).
    pub estimated_m3_instructions: u64,
    /// The f32 crate on the Cortex-M3 (soft float), for comparison.
    pub float_firmware_m3: Option<FirmwareFigures>,
}

/// Stage 9: quantises `model` with scales from `box` (per-step sides; a
/// history model's windows are drawn over it stacked), writes the int8
/// crate to `out/controller-int8`, and certifies `ε` over the box within
/// `budget` seconds.
pub fn quantize(
    out: &Path,
    model: &Model,
    (low, high): (&[f64], &[f64]),
    budget: f64,
    crate_name: &str,
) -> Result<(QModel, Int8Figures, StageStatus)> {
    let k = model.window();
    // The calibration box is the certified one: f32 sides rounded outward,
    // so every observation of the box is inside the calibrated range.
    let (lo, hi): (Vec<f32>, Vec<f32>) = low
        .iter()
        .zip(high)
        .map(|(l, h)| gpo_verify::bounds::f32_outward(*l, *h))
        .unzip();
    let obs =
        gpo_export::quantize::box_observations(&lo.repeat(k), &hi.repeat(k), CALIBRATION_DRAWS, 0);
    let source = format!(
        "the pipeline's certified box{}: {} draws, seed 0",
        if k > 1 {
            format!(" in each of the {k} window slots")
        } else {
            String::new()
        },
        CALIBRATION_DRAWS
    );
    let q = gpo_export::quantize::quantize(model, &obs, &source)?;
    let dir = out.join("controller-int8");
    let builtin = Path::new(env!("CARGO_MANIFEST_DIR")).join("runtime_nostd");
    let generated = codegen::generate_quantized(
        &q,
        &CodegenOptions {
            crate_name: crate_name.into(),
            runtime: RuntimeDep::Path(
                super::relative(&dir, &builtin)
                    .to_string_lossy()
                    .into_owned(),
            ),
        },
    )?;
    codegen::write_quantized(&dir, &generated, true)?;
    let float_weight_bytes = gpo_export::report::ExportReport::new(model)?.weight_bytes;
    eprintln!(
        "    int8 crate {}: flash for parameters {} B ({:.2}x the f32 crate's {} B), {} MACs, RAM {} B",
        dir.display(),
        generated.weight_bytes,
        generated.weight_bytes as f64 / float_weight_bytes as f64,
        float_weight_bytes,
        generated.macs,
        generated.ram_bytes
    );
    let mut figures = Int8Figures {
        weight_bytes: generated.weight_bytes,
        float_weight_bytes,
        ram_bytes: generated.ram_bytes,
        macs: generated.macs,
        box_low: low.to_vec(),
        box_high: high.to_vec(),
        epsilon: vec![],
        found: vec![],
        epsilon_seconds: 0.0,
        within_2x: false,
        replay: None,
        firmware_m3: None,
        estimated_m3_instructions: 0,
        float_firmware_m3: None,
    };
    if matches!(q.head, QHead::Argmax { .. }) {
        return Ok((
            q,
            figures,
            StageStatus::Skipped(
                "the head is argmax: no action difference to bound; the replay compares choices"
                    .into(),
            ),
        ));
    }
    let e = quant::box_epsilon(model, &q, low, high, budget)?;
    eprintln!(
        "    certified |int8 - f32| <= {:?} per action over the box (largest found {:?}; {} regions, {:.1} s{})",
        e.epsilon,
        e.found,
        e.regions,
        e.seconds,
        if e.reached_target {
            ", within 2x"
        } else {
            ", the budget ended first"
        }
    );
    let finite = e.epsilon.iter().all(|v| v.is_finite());
    figures.epsilon = e.epsilon;
    figures.found = e.found;
    figures.epsilon_seconds = e.seconds;
    figures.within_2x = e.reached_target;
    let status = if finite {
        StageStatus::Passed
    } else {
        StageStatus::Failed("no finite bound on |int8 - f32| over the box".into())
    };
    Ok((q, figures, status))
}

/// Stage 10: the log through the int8 controller, within the certified
/// `ε` (the largest over the actions); a discrete head's choices must agree.
pub fn replay_stage(
    out: &Path,
    log_path: &Path,
    steps: &[Step],
    float_sha: &str,
    q: &QModel,
    figures: &mut Int8Figures,
) -> Result<StageStatus> {
    let (tol, reason) = if figures.epsilon.is_empty() {
        (
            Tolerance::Exact,
            "a discrete head: the same choices".to_string(),
        )
    } else {
        let eps = figures.epsilon.iter().copied().fold(0.0, f64::max);
        (
            Tolerance::Within {
                abs: eps,
                rel: 0.0,
                ulp: 0,
            },
            format!("the certified bound on |int8 - f32| over the pipeline's box, {eps:.3e}"),
        )
    };
    let qpath = out.join("controller-int8/qmodel.json");
    let mut ctrl = QuantizedController::new(q, &qpath.display().to_string())?;
    let mut report = replay(steps, Some(float_sha), &mut ctrl, tol)?;
    report.log = log_path.display().to_string();
    report.tolerance_reason = reason;
    let path = out.join("replay-int8.json");
    gpo_verify::replay::Report::write(&path, &report.to_json())
        .with_context(|| format!("writing {}", path.display()))?;
    let worst = super::max_error(&report);
    eprintln!(
        "    {} steps, largest |int8 - logged f32| {worst:.3e}",
        report.steps
    );
    figures.replay = Some((report.passed, report.steps, worst));
    Ok(if report.passed {
        StageStatus::Passed
    } else {
        StageStatus::Failed(format!(
            "{} of {} steps outside the tolerance; see {}",
            report.mismatched_steps,
            report.steps,
            path.display()
        ))
    })
}

/// Stage 11: the int8 crate on the Cortex-M3, every action's bits against
/// the host's quantised interpreter, and the f32 crate there in soft float
/// (its actions against the log's bits) for the instruction ratio.
#[allow(clippy::too_many_arguments)]
pub fn firmware_stage(
    out: &Path,
    (controller_dir, float_name): (&Path, &str),
    crate_name: &str,
    float_macs: usize,
    steps: &[Step],
    q: &QModel,
    figures: &mut Int8Figures,
    qemu: String,
) -> Result<StageStatus> {
    let t = Instant::now();
    let mut interp = QInterpreter::new(q)?;
    let int8 = firmware::run(
        &firmware::Run {
            dir: &out.join("firmware-m3-int8"),
            controller: &out.join("controller-int8"),
            name: crate_name,
            core: Core::M3,
            macs: figures.macs,
        },
        steps,
        |s, reset| {
            if reset {
                interp.reset();
            }
            Ok(interp.act(&s.obs)?.into_vec())
        },
        qemu.clone(),
    )?;
    figures.estimated_m3_instructions = gpo_export::mcu_cost::int8_instructions(
        figures.macs,
        q.input_dim(),
        gpo_export::mcu_cost::Mcu::M3,
    );
    eprintln!(
        "    int8 on the M3: {} of {} actions bit-identical to the host's; {:.0} instructions per act ({:.2} per MAC; the export report estimates {}) ({:.1} s)",
        int8.compared - int8.mismatches.min(int8.compared),
        int8.compared,
        int8.instructions,
        int8.instructions_per_mac,
        figures.estimated_m3_instructions,
        t.elapsed().as_secs_f64()
    );
    let float = firmware::run(
        &firmware::Run {
            dir: &out.join("firmware-m3-f32"),
            controller: controller_dir,
            name: float_name,
            core: Core::M3,
            macs: float_macs,
        },
        steps,
        |s, _| Ok(s.action.clone()),
        qemu,
    )
    .map_err(|e| e.context("the f32 crate on the Cortex-M3 (soft float)"));
    let mut failed = vec![];
    match &float {
        Ok(f) => {
            eprintln!(
                "    f32 on the M3 (soft float): {:.0} instructions per act, {:.1}x the int8 controller's",
                f.instructions,
                f.instructions / int8.instructions.max(1.0)
            );
            if f.mismatches > 0 {
                failed.push(format!(
                    "{} of {} soft-float f32 actions differ from the log's bits",
                    f.mismatches, f.compared
                ));
            }
        }
        Err(e) => failed.push(format!("{e:#}")),
    }
    if int8.mismatches > 0 {
        failed.push(format!(
            "{} of {} int8 firmware actions differ from the host's",
            int8.mismatches, int8.compared
        ));
    }
    if !int8.panic_symbols.is_empty() {
        failed.push(format!("panic machinery linked: {:?}", int8.panic_symbols));
    }
    figures.firmware_m3 = Some(int8);
    figures.float_firmware_m3 = float.ok();
    Ok(if failed.is_empty() {
        StageStatus::Passed
    } else {
        StageStatus::Failed(failed.join("; "))
    })
}
