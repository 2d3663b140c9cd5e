//! `gpo export`: checkpoint (or model.json) → model.json + generated controller crate.

use std::path::{Component, Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};

use gpo_export::codegen::{self, CodegenOptions, RuntimeDep};
use gpo_export::freeze;
use gpo_export::model::Model;
use gpo_export::qmodel::QModel;

/// Arguments of `gpo export`.
#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["checkpoint", "model"])))]
pub struct ExportArgs {
    /// Checkpoint written by `gpo train`; its learner is frozen (guider and critic dropped).
    #[arg(long, value_name = "FILE")]
    checkpoint: Option<PathBuf>,
    /// An existing frozen model (`model.json`) to generate code from instead.
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// Output directory: `Cargo.toml`, `src/lib.rs`, `src/weights.rs`, `model.json`.
    #[arg(long, value_name = "DIR", required_unless_present = "onnx")]
    out: Option<PathBuf>,
    /// Also (or only, without --out) write the learner as ONNX (opset 13): inputs `obs` and
    /// `h_in_K`, outputs `action`, `head_input` and `h_out_K`.
    #[arg(long, value_name = "FILE")]
    onnx: Option<PathBuf>,
    /// Cargo package name of the generated crate (default: the directory name, or `gpo-controller`).
    #[arg(long, value_name = "CRATE")]
    name: Option<String>,
    /// Path to the `gpo-runtime` crate, written relative to DIR (default: this build's `runtime_nostd/`).
    #[arg(long, value_name = "PATH", conflicts_with = "runtime_version")]
    runtime_path: Option<PathBuf>,
    /// Depend on `gpo-runtime` from a registry at this version requirement instead of a path.
    #[arg(long, value_name = "VERSION")]
    runtime_version: Option<String>,
    /// Replace DIR (and the --onnx file) if it exists (atomically: the old one is removed only once the new one is in place).
    #[arg(long)]
    force: bool,
    /// Generate an integer controller instead: int8 weights and activations, int32
    /// accumulators (`gpo_runtime::quant`), for cores without an FPU. Writes `qmodel.json`
    /// in DIR; needs --calibrate or --calibrate-box for the activation scales.
    #[arg(long, value_enum, value_name = "KIND", requires = "out")]
    quantize: Option<Quantize>,
    /// Activation scales from the observations of this step log (`gpo rollout`'s run.mcap).
    #[arg(
        long,
        value_name = "LOG",
        requires = "quantize",
        conflicts_with = "calibrate_box"
    )]
    calibrate: Option<PathBuf>,
    /// Activation scales from this observation box: `LO:HI` for every entry, or one
    /// `LO:HI` per entry, comma-separated (its corners and 4000 uniform draws).
    #[arg(
        long,
        value_name = "BOX",
        requires = "quantize",
        allow_hyphen_values = true
    )]
    calibrate_box: Option<String>,
    /// With --quantize: seconds to spend certifying how far the int8 actions can be from the
    /// float ones over the calibration box (0: skip; any budget gives a sound bound).
    #[arg(
        long,
        value_name = "SECS",
        default_value_t = 10.0,
        requires = "quantize"
    )]
    epsilon_budget: f64,
}

/// What `--quantize` makes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Quantize {
    /// Symmetric int8, per-output-channel weights (TFLite/CMSIS-NN's convention).
    Int8,
}

/// `LO:HI` or `LO:HI,LO:HI,…` → per-entry bounds for `dim` entries.
fn parse_box(text: &str, dim: usize) -> Result<(Vec<f32>, Vec<f32>)> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let mut low = Vec::new();
    let mut high = Vec::new();
    for (i, p) in parts.iter().enumerate() {
        let (lo, hi) = p.split_once(':').with_context(|| {
            format!("--calibrate-box entry {i} is {p:?}: expected LO:HI, e.g. -1.5:2")
        })?;
        let lo: f32 = lo
            .trim()
            .parse()
            .with_context(|| format!("--calibrate-box entry {i}: LO {lo:?} is not a number"))?;
        let hi: f32 = hi
            .trim()
            .parse()
            .with_context(|| format!("--calibrate-box entry {i}: HI {hi:?} is not a number"))?;
        anyhow::ensure!(
            lo.is_finite() && hi.is_finite() && lo <= hi,
            "--calibrate-box entry {i} is {lo}:{hi}: LO and HI must be finite with LO <= HI"
        );
        low.push(lo);
        high.push(hi);
    }
    match parts.len() {
        1 => Ok((vec![low[0]; dim], vec![high[0]; dim])),
        n if n == dim => Ok((low, high)),
        n => anyhow::bail!(
            "--calibrate-box has {n} entries, but the model has {dim} observation entries (give one LO:HI for all, or {dim})"
        ),
    }
}

/// The calibration inputs and what they were: observations, or for a
/// history model the windows it holds (a log's, episode by episode; a
/// box's, drawn over the box stacked `k` times).
fn calibration(args: &ExportArgs, model: &Model) -> Result<(Vec<Vec<f32>>, String)> {
    if let Some(log) = &args.calibrate {
        let steps = gpo_verify::log::read_log(log)?.steps;
        anyhow::ensure!(
            !steps.is_empty(),
            "{}: the log holds no steps to calibrate on",
            log.display()
        );
        let starts = gpo_verify::replay::episode_starts(&steps);
        let obs: Vec<Vec<f32>> = steps.into_iter().map(|s| s.obs).collect();
        let source = format!("{} observations of {}", obs.len(), log.display());
        let windows = gpo_export::quantize::windows(&obs, &starts, model.window());
        return Ok((windows, source));
    }
    let Some(text) = &args.calibrate_box else {
        anyhow::bail!(
            "--quantize needs --calibrate LOG or --calibrate-box LO:HI for the activation scales"
        );
    };
    let (low, high) = parse_box(text, model.obs_dim)?;
    let k = model.window();
    let obs = gpo_export::quantize::box_observations(&low.repeat(k), &high.repeat(k), 4000, 0);
    let source = if k > 1 {
        format!("box {text} in each of the {k} window slots: its corners (while at most 2^10) and 4000 uniform draws, seed 0")
    } else {
        format!("box {text}: its corners and 4000 uniform draws, seed 0")
    };
    Ok((obs, source))
}

/// `gpo export --quantize`: the int8 crate, and how far its actions are
/// from the float model's on the calibration observations.
fn run_quantized(
    args: &ExportArgs,
    model: &Model,
    out: &Path,
    opts: &CodegenOptions,
) -> Result<ExitCode> {
    let (obs, source) = calibration(args, model)?;
    let from = args.model.as_ref().or(args.checkpoint.as_ref());
    let q = gpo_export::quantize::quantize(model, &obs, &source)
        .with_context(|| from.map_or_else(|| "quantising".into(), |p| p.display().to_string()))?;
    let generated = codegen::generate_quantized(&q, opts)?;
    codegen::write_quantized(out, &generated, args.force)?;
    // The calibration inputs are what the layers read (windows for a
    // history model): compare the memoryless pair over them.
    let mut fi = gpo_export::interp::Interpreter::new(&model.windowed())?;
    let mut qi = gpo_export::qinterp::QInterpreter::new(&q.windowed())?;
    let (mut worst, mut disagree) = (0f32, 0usize);
    for o in &obs {
        fi.reset();
        match (fi.act(o)?, qi.act(o)?) {
            (
                gpo_export::interp::Action::Continuous(a),
                gpo_export::interp::Action::Continuous(b),
            ) => {
                worst = a
                    .iter()
                    .zip(&b)
                    .fold(worst, |m, (x, y)| m.max((x - y).abs()));
            }
            (a, b) => disagree += usize::from(a != b),
        }
    }
    say!(
        "wrote {} (int8 crate `{}`, qmodel sha256:{}, from model sha256:{})",
        out.display(),
        opts.crate_name,
        generated.qmodel_sha256,
        q.float_sha256
    );
    let float_report = gpo_export::report::ExportReport::new(model)?;
    let float_bytes = float_report.weight_bytes;
    {
        use gpo_export::mcu_cost::{int8_instructions, soft_float_instructions, Mcu};
        let inputs = q.input_dim();
        let per_core: Vec<String> = Mcu::ALL
            .iter()
            .map(|&mcu| {
                let f32_count = soft_float_instructions(float_report.macs, mcu)
                    .map_or(format!("{} with its FPU", float_report.m4f_total[0]), |n| {
                        format!("{n} in soft float")
                    });
                format!(
                    "{} {} (f32: {f32_count})",
                    mcu.name(),
                    int8_instructions(generated.macs, inputs, mcu),
                )
            })
            .collect();
        say!(
            "instructions per act, estimated (fitted to QEMU counts, docs/firmware.md): {}",
            per_core.join("; ")
        );
    }
    say!(
        "flash for parameters {} B (the f32 crate's: {} B, {:.2}x); {} MACs; activation buffers {} B",
        generated.weight_bytes,
        float_bytes,
        generated.weight_bytes as f64 / float_bytes as f64,
        generated.macs,
        generated.ram_bytes
    );
    for (k, layer) in q.layers.iter().enumerate() {
        if let gpo_export::qmodel::QLayer::Table {
            function,
            max_error,
            scale,
            ..
        } = layer
        {
            say!(
                "layer {k}: {function} as a table, largest error over its 256 inputs {max_error:.3e} ({:.2} of an output step)",
                max_error / f64::from(*scale)
            );
        }
    }
    if matches!(q.head, gpo_export::qmodel::QHead::Argmax { .. }) {
        say!(
            "on the {} calibration observations the int8 action differs from the float one on {disagree}",
            obs.len()
        );
    } else {
        say!(
            "on the {} calibration observations the largest |int8 action - float action| is {worst:e} (measured, not certified)",
            obs.len()
        );
        certify_epsilon(args, model, &q, &obs)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// Prints the certified bound on `|int8 action − float action|` over the
/// calibration observations' box, within `--epsilon-budget`.
fn certify_epsilon(args: &ExportArgs, model: &Model, q: &QModel, obs: &[Vec<f32>]) -> Result<()> {
    let budget = args.epsilon_budget;
    anyhow::ensure!(
        budget.is_finite() && budget >= 0.0,
        "--epsilon-budget is {budget}: expected seconds ≥ 0"
    );
    if budget == 0.0 {
        return Ok(());
    }
    let e = gpo_verify::bounds::quant::observed_epsilon(
        model,
        q,
        obs.iter().map(Vec::as_slice),
        budget,
    )?;
    let short = |v: &[f64]| super::list(v, |x| format!("{x:.3e}"));
    say!(
        "certified over the calibration box: |int8 action - float action| <= [{}] per action (largest found [{}]; {} regions, {:.1} s{})",
        short(&e.epsilon),
        short(&e.found),
        e.regions,
        e.seconds,
        if e.reached_target {
            ", within 2x of the largest found"
        } else {
            ", the budget ended first: a larger --epsilon-budget tightens it"
        }
    );
    Ok(())
}

pub(crate) fn absolute(p: &Path) -> Result<PathBuf> {
    let p = if p.is_absolute() {
        p.to_owned()
    } else {
        std::env::current_dir()?.join(p)
    };
    // Normalise `.` and `..` lexically: the output need not exist yet.
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    Ok(out)
}

/// `to` written relative to the directory `from` (both absolute).
pub(crate) fn relative(from: &Path, to: &Path) -> PathBuf {
    let (f, t): (Vec<_>, Vec<_>) = (from.components().collect(), to.components().collect());
    let common = f.iter().zip(&t).take_while(|(a, b)| a == b).count();
    let mut rel = PathBuf::new();
    for _ in common..f.len() {
        rel.push("..");
    }
    for c in &t[common..] {
        rel.push(c);
    }
    rel
}

fn default_name(out: &Path) -> String {
    let candidate: String = out
        .file_name()
        .map(|n| {
            n.to_string_lossy()
                .to_lowercase()
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
                .collect()
        })
        .unwrap_or_default();
    if candidate.starts_with(|c: char| c.is_ascii_lowercase()) {
        candidate
    } else {
        "gpo-controller".into()
    }
}

/// A checkpoint `gpo train` wrote carries its training state beside the
/// policy: before the policy is frozen, the two must agree (and the rest
/// pass [`gpo_train::checkpoint::Checkpoint::check`]). An export-only
/// checkpoint (format, task and policy alone) says nothing twice.
fn check_training_state(path: &Path) -> Result<()> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let has_state = serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .is_some_and(|v| v.get("state").is_some() || v.get("config").is_some());
    if has_state {
        gpo_train::checkpoint::Checkpoint::load(path)?;
    }
    Ok(())
}

/// Runs `gpo export`.
pub fn run(args: &ExportArgs) -> Result<ExitCode> {
    let model = match (&args.checkpoint, &args.model) {
        (Some(c), _) => {
            check_training_state(c)?;
            freeze::freeze_file(c)?
        }
        (None, Some(m)) => Model::load(m)?,
        (None, None) => anyhow::bail!("give --checkpoint or --model"),
    };
    if let Some(path) = &args.onnx {
        gpo_export::onnx::write::write_file(&model, path, args.force)?;
        say!(
            "wrote {} (ONNX opset {}, model sha256:{})",
            path.display(),
            gpo_export::onnx::OPSET,
            model.sha256()?
        );
    }
    let Some(out) = &args.out else {
        return Ok(ExitCode::SUCCESS);
    };
    let out = absolute(out).with_context(|| format!("resolving {}", out.display()))?;
    let runtime = match (&args.runtime_version, &args.runtime_path) {
        (Some(v), _) => RuntimeDep::Version(v.clone()),
        (None, Some(p)) => {
            RuntimeDep::Path(relative(&out, &absolute(p)?).to_string_lossy().into_owned())
        }
        (None, None) => {
            let builtin = Path::new(env!("CARGO_MANIFEST_DIR")).join("runtime_nostd");
            RuntimeDep::Path(relative(&out, &builtin).to_string_lossy().into_owned())
        }
    };
    let opts = CodegenOptions {
        crate_name: args.name.clone().unwrap_or_else(|| default_name(&out)),
        runtime,
    };
    if args.quantize.is_some() {
        return run_quantized(args, &model, &out, &opts);
    }
    let generated = codegen::generate(&model, &opts)?;
    codegen::write(&out, &generated, args.force)?;
    say!(
        "wrote {} (crate `{}`, model sha256:{})",
        out.display(),
        opts.crate_name,
        generated.model_sha256
    );
    say!("{}", generated.report);
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths() {
        assert_eq!(
            relative(Path::new("/a/b/out"), Path::new("/a/runtime")),
            PathBuf::from("../../runtime")
        );
        assert_eq!(
            relative(Path::new("/a"), Path::new("/a/b")),
            PathBuf::from("b")
        );
    }

    #[test]
    fn default_crate_names() {
        assert_eq!(
            default_name(Path::new("/tmp/My_Controller")),
            "my-controller"
        );
        assert_eq!(default_name(Path::new("/tmp/9lives")), "gpo-controller");
    }
}
