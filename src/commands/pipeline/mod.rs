//! `gpo pipeline`: train → evaluate → export → replay → firmware → certify on one task, with a summary table and a Markdown report.
//!
//! Every stage uses the same library calls as its own command (`gpo train`,
//! `export`, `rollout`, `verify replay`, `verify bounds`), and leaves the
//! files that command would, so each can be re-run by hand on the output.
//!
//! Layout of `--out DIR`:
//! ```text
//! train/        checkpoint.json metrics.jsonl curves.svg summary.json
//! controller/   the generated no_std crate (Cargo.toml, src/, model.json)
//! rollout.mcap  the frozen learner acting: the bit-exact reference log
//! replay-model.json replay-crate.json   gpo verify replay reports
//! firmware/     Cortex-M4F firmware around the controller, its QEMU output
//! spec.toml certificate.json            gpo verify bounds input and output
//! report.md *.svg                       the report and its plots
//! pipeline.json                         every figure of the summary
//! ```

mod firmware;
mod int8;
mod report;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Serialize;

use gpo_export::checkpoint::ActionSpace;
use gpo_export::codegen::{self, CodegenOptions, RuntimeDep};
use gpo_export::freeze;
use gpo_export::report::ExportReport;
use gpo_train::algo::Algo;
use gpo_train::env;
use gpo_train::env::physics::{cartpole, Level};
use gpo_verify::bounds::certificate::Certificate;
use gpo_verify::bounds::derive::Derivation;
use gpo_verify::bounds::{certify, spec, Status};
use gpo_verify::firmware::Core;
use gpo_verify::log::read_log;
use gpo_verify::replay::harness::CrateController;
use gpo_verify::replay::{replay, Controller, InterpreterController, Tolerance};

use super::export::{absolute, relative};
use super::rollout::{self, CompressionArg, EncodingArg, PolicyArg, RolloutArgs};
use super::train::{self, Ended, Summary};

/// The pipeline's task when neither `--task` nor the config names one.
const DEFAULT_TASK: &str = "cartpole-stateless";

/// The pipeline's configuration when neither `--task` nor `--config` is
/// given: cart-pole without its velocities, learnt by a feed-forward
/// learner on its last 4 observations, a controller that certifies over
/// the stacked box exactly. 10⁶ steps (about 30 s on 2 cores): at 5·10⁵ one
/// seed of five ended at 439/500 in a dip it recovers from (the measured
/// seeds are in README.md).
const DEFAULT_CONFIG: &str = "\
task = \"cartpole-stateless\"
algo = \"gpo-clip\"
learner = \"history\"
history = 4
shared = false
total_steps = 1000000
";
/// The pipeline's algorithm when neither `--algo` nor the config names one.
const DEFAULT_ALGO: Algo = Algo::GpoClip;

/// Marks a directory as a pipeline's output, which a later pipeline may replace.
const MARKER: &str = ".gpo-pipeline";

/// Arguments of `gpo pipeline`.
#[derive(Debug, Args)]
pub struct PipelineArgs {
    /// Task (`gpo tasks`) [default: the config's `task`; with neither --task
    /// nor --config, the built-in run: cartpole-stateless (no velocities) with
    /// a history learner on the last 4 observations, 10⁶ steps].
    #[arg(long)]
    task: Option<String>,
    /// The learner's network, replacing the config's: mlp, gru, or history
    /// (a feed-forward network on the last `--history` observations).
    #[arg(long, value_enum)]
    learner: Option<train::LearnerArg>,
    /// Window of a history learner [default: the config's `history`, else 4].
    #[arg(long, value_name = "K")]
    history: Option<usize>,
    /// Algorithm (`gpo algos`) [default: the config's `algo`, else gpo-clip].
    #[arg(long)]
    algo: Option<String>,
    /// Seed of training [default: the config's `seed`, else 0] (the rollout uses seed + 1).
    #[arg(long)]
    seed: Option<u64>,
    /// Environment steps [default: the task's, `gpo config --print-default --task T`].
    #[arg(long)]
    steps: Option<u64>,
    /// Hyperparameters (TOML, as `gpo train --config`).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Output directory (a previous pipeline's output there is replaced; anything else is refused).
    #[arg(long, value_name = "DIR", default_value = "runs/pipeline")]
    out: PathBuf,
    /// Episodes to record for replay and for the certified observation box.
    #[arg(long, default_value_t = 5)]
    episodes: usize,
    /// Widen the logged observation range by this fraction of it on each side for the certified box.
    #[arg(long, default_value_t = 0.1)]
    margin: f64,
    /// Also try to prove that each action stays this fraction of its range
    /// away from the limits (reported, not required: a finding about saturation).
    #[arg(long, default_value_t = 0.05, value_name = "FRACTION")]
    saturation: f64,
    /// Continue an interrupted pipeline's training from DIR/train, then run the
    /// rest (task, algorithm, seed and config come from its checkpoint).
    #[arg(long, conflicts_with_all = ["task", "algo", "seed", "config", "learner", "history"])]
    resume: bool,
    /// Skip the Cortex-M4F stage even if the target and QEMU are installed.
    #[arg(long)]
    no_firmware: bool,
    /// Also make an integer controller (`gpo export --quantize`) calibrated on the
    /// certified box, certify how far its actions can be from the f32 ones there, replay
    /// the log within that bound, and run it on the FPU-less Cortex-M3 in QEMU (beside
    /// the f32 crate in soft float).
    #[arg(long, value_enum, value_name = "KIND")]
    quantize: Option<super::export::Quantize>,
    /// With --quantize: seconds to spend certifying the int8-vs-f32 bound (any budget
    /// gives a sound bound; a longer one a tighter bound).
    #[arg(
        long,
        value_name = "SECS",
        default_value_t = 10.0,
        requires = "quantize"
    )]
    epsilon_budget: f64,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// How a stage ended.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "snake_case", tag = "status", content = "detail")]
pub enum StageStatus {
    /// Ran and its check (if any) passed.
    Passed,
    /// Ran and its check failed.
    Failed(String),
    /// Did not run, and why (with what to do).
    Skipped(String),
}

/// One stage's outcome and wall time.
#[derive(Debug, Clone, Serialize)]
pub struct Stage {
    /// Name.
    pub name: &'static str,
    /// Outcome (`"status"` and, unless passed, `"detail"`).
    #[serde(flatten)]
    pub status: StageStatus,
    /// Wall time (s).
    pub seconds: f64,
}

/// One proven action range.
#[derive(Debug, Clone, Serialize)]
pub struct ProvenRange {
    /// Property name.
    pub name: String,
    /// Action index.
    pub action: usize,
    /// Limits the property states.
    pub limits: [f32; 2],
    /// The tightest of the methods' root bounds (IBP, linear bounds, LP).
    pub bound: [f32; 2],
    /// `certified by …`, `violated at …` or `unknown: …`.
    pub status: String,
    /// Whether the property is required (the actuator limits) or a finding.
    pub required: bool,
    /// Whether it holds whatever the network computes: the head clamps or
    /// squashes the action inside these limits, so its certificate says
    /// nothing about the controller.
    pub by_construction: bool,
}

/// Every figure the pipeline reports (`pipeline.json`).
#[derive(Debug, Clone, Serialize)]
pub struct PipelineResult {
    /// Task, algorithm, seed.
    pub task: String,
    /// Algorithm.
    pub algo: String,
    /// Seed.
    pub seed: u64,
    /// Final evaluation.
    pub eval: Option<Summary>,
    /// Export report of the frozen learner.
    pub export: Option<ExportReport>,
    /// Rollout: episodes, steps, mean return.
    pub rollout: Option<(usize, u64, f64)>,
    /// The task's episode length limit.
    pub max_episode_steps: usize,
    /// The best episode return the task allows, where it is known
    /// (`gpo_train::env::best_return`).
    pub best_return: Option<f64>,
    /// Replay through model.json: passed, steps, largest |Δ|.
    pub replay_model: Option<(bool, usize, f64)>,
    /// Replay through the compiled crate.
    pub replay_crate: Option<(bool, usize, f64)>,
    /// Firmware figures.
    pub firmware: Option<firmware::FirmwareFigures>,
    /// With `--quantize int8`: the int8 controller's figures.
    pub int8: Option<int8::Int8Figures>,
    /// Observation box certified over: low, high.
    pub obs_box: Option<(Vec<f64>, Vec<f64>)>,
    /// Proven ranges.
    pub certified: Vec<ProvenRange>,
    /// Stages in order.
    pub stages: Vec<Stage>,
    /// Total wall time (s).
    pub seconds: f64,
}

impl PipelineResult {
    fn passed(&self) -> bool {
        !self
            .stages
            .iter()
            .any(|s| matches!(s.status, StageStatus::Failed(_)))
    }
}

/// Times one stage, prints its outcome, and records it.
struct Stages {
    done: Vec<Stage>,
    total: usize,
}

impl Stages {
    fn begin(&self, name: &str) {
        eprintln!("==> [{}/{}] {name}", self.done.len() + 1, self.total);
    }

    fn end(&mut self, name: &'static str, start: Instant, status: StageStatus) {
        let seconds = start.elapsed().as_secs_f64();
        match &status {
            StageStatus::Passed => eprintln!("    ok ({seconds:.1} s)"),
            StageStatus::Failed(why) => eprintln!("    FAILED: {why} ({seconds:.1} s)"),
            StageStatus::Skipped(why) => eprintln!("    skipped: {why}"),
        }
        self.done.push(Stage {
            name,
            status,
            seconds,
        });
    }
}

fn max_error(r: &gpo_verify::replay::Report) -> f64 {
    r.channels
        .iter()
        .map(|c| c.max_abs_error)
        .fold(0.0, f64::max)
}

/// Prepares `out`: refuses a directory that is not a pipeline's, replaces one that is.
fn prepare(out: &Path, resume: bool) -> Result<()> {
    let ours = out.join(MARKER).exists();
    if resume {
        if !ours || !out.join("train/checkpoint.json").exists() {
            bail!(
                "{}: no interrupted pipeline to resume here (no {MARKER} and train/checkpoint.json)",
                out.display()
            );
        }
        return Ok(());
    }
    let empty = std::fs::read_dir(out).map_or(true, |mut d| d.next().is_none());
    if !empty && !ours {
        bail!(
            "{}: exists and is not a gpo pipeline's output; choose another --out (nothing was changed)",
            out.display()
        );
    }
    if ours {
        eprintln!(
            "replacing the previous pipeline output in {}",
            out.display()
        );
        std::fs::remove_dir_all(out).with_context(|| format!("removing {}", out.display()))?;
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    std::fs::write(
        out.join(MARKER),
        "written by `gpo pipeline`; a later pipeline with this --out replaces this directory\n",
    )
    .with_context(|| format!("writing {}", out.join(MARKER).display()))?;
    Ok(())
}

/// Runs `gpo pipeline`.
pub fn run(args: &PipelineArgs) -> Result<ExitCode> {
    let wall = Instant::now();
    if !(args.margin >= 0.0 && args.margin.is_finite()) {
        bail!("--margin must be a fraction ≥ 0, got {}", args.margin);
    }
    if !(0.0..0.5).contains(&args.saturation) {
        bail!("--saturation must be in [0, 0.5), got {}", args.saturation);
    }
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    if !(args.epsilon_budget.is_finite() && args.epsilon_budget > 0.0) {
        bail!(
            "--epsilon-budget must be seconds > 0, got {}",
            args.epsilon_budget
        );
    }
    let out = absolute(&args.out)?;
    // Fail on a bad task, algorithm or config before touching the directory.
    let fresh = if args.resume {
        None
    } else {
        let run = train::NewRun {
            task: args.task.as_deref(),
            algo: args.algo.as_deref(),
            config: args.config.as_deref(),
            seed: args.seed,
            steps: args.steps,
            noise: None,
            learner: args.learner,
            history: args.history,
            teacher: None,
            fallback: (DEFAULT_TASK, DEFAULT_ALGO),
            builtin: (args.task.is_none() && args.config.is_none())
                .then_some((DEFAULT_CONFIG, "<gpo pipeline's built-in config>")),
        };
        Some(run.trainer()?)
    };
    prepare(&out, args.resume)?;
    let train_dir = out.join("train");
    let mut trainer = match fresh {
        Some(t) => t,
        None => train::resume_trainer(&train_dir, args.steps)?,
    };
    let task = trainer.cfg.task.clone();
    let mut stages = Stages {
        done: vec![],
        total: if args.quantize.is_some() { 11 } else { 8 },
    };
    let mut result = PipelineResult {
        task: task.clone(),
        algo: trainer.cfg.algo.name().into(),
        seed: trainer.cfg.seed,
        eval: None,
        export: None,
        rollout: None,
        max_episode_steps: trainer.spec.max_steps,
        best_return: env::best_return(&task, trainer.spec.max_steps),
        replay_model: None,
        replay_crate: None,
        firmware: None,
        int8: None,
        obs_box: None,
        certified: vec![],
        stages: vec![],
        seconds: 0.0,
    };

    // 1. Train.
    stages.begin(&format!(
        "train {} on {task} for {} env steps",
        result.algo, trainer.cfg.total_steps
    ));
    let t = Instant::now();
    let resume = format!("gpo pipeline --resume --out {}", out.display());
    if train::train_loop(
        &mut trainer,
        &train_dir,
        !args.resume,
        10,
        args.quiet,
        &resume,
    )? == Ended::Interrupted
    {
        return Ok(ExitCode::from(130));
    }
    stages.end("train", t, StageStatus::Passed);

    // 2. Evaluate learner and guider.
    stages.begin("evaluate the learner and the guider");
    let t = Instant::now();
    let summary = train::summarize(&trainer, &train_dir)?;
    eprintln!(
        "    learner {} (deployed action {}), guider {}",
        train::pm(summary.learner_return),
        train::pm(summary.learner_return_deterministic),
        summary.guider_return.map_or("n/a".into(), train::pm)
    );
    result.eval = Some(summary);
    stages.end("evaluate", t, StageStatus::Passed);

    // 3. Export.
    stages.begin("freeze the learner and generate the no_std crate");
    let t = Instant::now();
    let ckpt = train_dir.join("checkpoint.json");
    let model = freeze::freeze_file(&ckpt)?;
    let controller_dir = out.join("controller");
    let crate_name = format!("{task}-controller");
    let builtin = Path::new(env!("CARGO_MANIFEST_DIR")).join("runtime_nostd");
    let generated = codegen::generate(
        &model,
        &CodegenOptions {
            crate_name: crate_name.clone(),
            runtime: RuntimeDep::Path(
                relative(&controller_dir, &builtin)
                    .to_string_lossy()
                    .into_owned(),
            ),
        },
    )?;
    codegen::write(&controller_dir, &generated, true)?;
    eprintln!(
        "    {}",
        generated.report.to_string().replace('\n', "\n    ")
    );
    let macs = generated.report.macs;
    result.export = Some(generated.report.clone());
    stages.end("export", t, StageStatus::Passed);

    // 4. Rollout.
    stages.begin(&format!(
        "record {} episodes of the frozen learner",
        args.episodes
    ));
    let t = Instant::now();
    let log_path = out.join("rollout.mcap");
    let recorded = rollout::record(&RolloutArgs {
        checkpoint: ckpt.clone(),
        episodes: args.episodes,
        seed: trainer.cfg.seed + 1,
        out: log_path.clone(),
        sample: false,
        policy: PolicyArg::Frozen,
        no_state: false,
        encoding: EncodingArg::Json,
        compression: CompressionArg::Zstd,
        force: true,
    })?;
    result.rollout = Some((args.episodes, recorded.steps, recorded.mean_return));
    stages.end("rollout", t, StageStatus::Passed);
    let log = read_log(&log_path)?;

    // 5–6. Replay through the model, then through the compiled crate.
    let sha = model.sha256()?;
    for (name, kind) in [
        ("replay (model.json)", "model"),
        ("compile the crate and replay", "crate"),
    ] {
        stages.begin(name);
        let t = Instant::now();
        let mut ctrl: Box<dyn Controller> = if kind == "model" {
            Box::new(InterpreterController::new(
                &model,
                &controller_dir.join("model.json").display().to_string(),
            )?)
        } else {
            Box::new(CrateController::build(&controller_dir)?)
        };
        let mut report = replay(&log.steps, Some(&sha), ctrl.as_mut(), Tolerance::Exact)?;
        report.log = log_path.display().to_string();
        report.tolerance_reason = "the log is a bit-exact reference".into();
        let path = out.join(format!("replay-{kind}.json"));
        gpo_verify::replay::Report::write(&path, &report.to_json())
            .with_context(|| format!("writing {}", path.display()))?;
        let figures = (report.passed, report.steps, max_error(&report));
        let status = if report.passed {
            StageStatus::Passed
        } else {
            StageStatus::Failed(format!(
                "{} of {} steps differ; see {}",
                report.mismatched_steps,
                report.steps,
                path.display()
            ))
        };
        if kind == "model" {
            result.replay_model = Some(figures);
            stages.end("replay-model", t, status);
        } else {
            result.replay_crate = Some(figures);
            stages.end("replay-crate", t, status);
        }
    }

    // 7. Firmware.
    stages.begin("build the Cortex-M4F firmware and run it in QEMU");
    let t = Instant::now();
    let status = match (args.no_firmware, firmware::available(Core::M4F)) {
        (true, _) => StageStatus::Skipped("--no-firmware".into()),
        (false, Err(e)) => StageStatus::Skipped(e.to_string()),
        (false, Ok(qemu)) => {
            match firmware::run(
                &firmware::Run {
                    dir: &out.join("firmware"),
                    controller: &controller_dir,
                    name: &crate_name,
                    core: Core::M4F,
                    macs,
                },
                &log.steps,
                |s, _| Ok(s.action.clone()),
                qemu,
            ) {
                Ok(f) => {
                    let status = if f.mismatches > 0 {
                        StageStatus::Failed(format!(
                            "{} of {} firmware actions differ from the log's bits",
                            f.mismatches, f.compared
                        ))
                    } else if !f.panic_symbols.is_empty() {
                        StageStatus::Failed(format!(
                            "panic machinery linked: {:?}",
                            f.panic_symbols
                        ))
                    } else {
                        StageStatus::Passed
                    };
                    eprintln!(
                        "    {} actions bit-identical to the host's; {:.0} instructions per act ({:.2} per MAC)",
                        f.compared - f.mismatches.min(f.compared),
                        f.instructions,
                        f.instructions_per_mac
                    );
                    result.firmware = Some(f);
                    status
                }
                Err(e) => StageStatus::Failed(format!("{e:#}")),
            }
        }
    };
    stages.end("firmware", t, status);

    // 8. Certify.
    stages.begin(
        "derive a spec (the action limits, and the task's behaviour where known) and certify it",
    );
    let t = Instant::now();
    // The learner's noise: the config's override, else the task variant's.
    let noise = trainer
        .cfg
        .noise
        .unwrap_or_else(|| Level::split(&task).1.noise());
    let status = certify_stage(args, &out, &model, (&task, noise), &mut result)?;
    stages.end("certify", t, status);

    if args.quantize.is_some() {
        int8_stages(
            args,
            &out,
            &model,
            (&controller_dir, &crate_name),
            macs,
            (&log_path, &log.steps),
            &mut stages,
            &mut result,
        )?;
    }

    result.stages = stages.done;
    result.seconds = wall.elapsed().as_secs_f64();
    let json = serde_json::to_string_pretty(&result)? + "\n";
    gpo_export::output::write_file(&out.join("pipeline.json"), json.as_bytes(), true)?;
    let table = report::summary_table(&result);
    report::write(&out, &result, &log.steps, &table)?;
    say!("\n{table}");
    say!(
        "\nreport: {}\ncontroller crate: {} (add it to your firmware: docs/firmware.md)",
        out.join("report.md").display(),
        controller_dir.display()
    );
    Ok(if result.passed() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// Stages 9–11 (`--quantize int8`): quantise over the certified box (the
/// logged box plus the margin, as the spec's), certify `ε`, replay the log
/// within it, and run the int8 and the f32 crate on the Cortex-M3.
#[allow(clippy::too_many_arguments)]
fn int8_stages(
    args: &PipelineArgs,
    out: &Path,
    model: &gpo_export::model::Model,
    (controller_dir, crate_name): (&Path, &str),
    macs: usize,
    (log_path, steps): (&Path, &[gpo_verify::log::Step]),
    stages: &mut Stages,
    result: &mut PipelineResult,
) -> Result<()> {
    stages.begin("quantise to int8 over the certified box and certify |int8 - f32| there");
    let t = Instant::now();
    let (low, high) = match &result.obs_box {
        Some((l, h)) if l.len() == model.obs_dim => (l.clone(), h.clone()),
        _ => {
            let obs = steps.iter().map(|s| s.obs.as_slice());
            let (mut l, mut h) = gpo_verify::bounds::quant::observed_box(obs, model.obs_dim);
            gpo_verify::bounds::spec::widen(&mut l, &mut h, args.margin);
            (l, h)
        }
    };
    let int8_name = format!("{crate_name}-int8");
    let (q, mut figures, status) =
        int8::quantize(out, model, (&low, &high), args.epsilon_budget, &int8_name)?;
    stages.end("quantize", t, status);

    stages.begin("replay the log through the int8 controller within the certified bound");
    let t = Instant::now();
    let status = int8::replay_stage(out, log_path, steps, &model.sha256()?, &q, &mut figures)?;
    stages.end("replay-int8", t, status);

    stages
        .begin("build the int8 and the f32 crate for the Cortex-M3 (no FPU) and run them in QEMU");
    let t = Instant::now();
    let status = match (args.no_firmware, firmware::available(Core::M3)) {
        (true, _) => StageStatus::Skipped("--no-firmware".into()),
        (false, Err(e)) => StageStatus::Skipped(e.to_string()),
        (false, Ok(qemu)) => int8::firmware_stage(
            out,
            (controller_dir, crate_name),
            &int8_name,
            macs,
            steps,
            &q,
            &mut figures,
            qemu,
        )
        .unwrap_or_else(|e| StageStatus::Failed(format!("{e:#}"))),
    };
    stages.end("firmware-m3", t, status);
    result.int8 = Some(figures);
    Ok(())
}

/// Writes `spec.toml` (actuator limits from the task, the logged box plus
/// the margin, and for cart-pole the falling-pole property), certifies it
/// and records the proven ranges. `(task, noise)`: the task and the
/// learner's observation noise σ.
fn certify_stage(
    args: &PipelineArgs,
    out: &Path,
    model: &gpo_export::model::Model,
    (task, noise): (&str, f64),
    result: &mut PipelineResult,
) -> Result<StageStatus> {
    let sim = env::make(task, 1, 0, None).with_context(|| format!("unknown task {task:?}"))?;
    let (low, high) = match &sim.spec().action {
        ActionSpace::Continuous { low, high } => (low.clone(), high.clone()),
        ActionSpace::Discrete { .. } => {
            return Ok(StageStatus::Skipped(
                "the controller is discrete (argmax); `gpo verify bounds` certifies continuous action limits".into(),
            ))
        }
    };
    let mut spec_text = gpo_verify::bounds::derive::actuator_spec(&Derivation {
        task,
        low: &low,
        high: &high,
        log: "rollout.mcap",
        margin: args.margin,
        saturation: args.saturation,
        time_limit_s: 30.0,
    })?;
    let (base, level) = Level::split(task);
    if base == "cartpole" {
        spec_text += &falling_pole(model, level == Level::Full, noise, low[0]);
    }
    let spec_path = out.join("spec.toml");
    std::fs::write(&spec_path, &spec_text)
        .with_context(|| format!("writing {}", spec_path.display()))?;
    let spec = spec::load(&spec_path, model)?;
    if let Some(p) = spec.properties.first() {
        result.obs_box = Some((p.obs_low.clone(), p.obs_high.clone()));
    }
    let start = Instant::now();
    let mut results = vec![];
    let mut failed = vec![];
    for p in &spec.properties {
        let r = certify(model, p, &spec.options)?;
        let bound = r.bounds.best();
        let required = p.required;
        let status = match &r.status {
            Status::Certified { by } => format!("certified by {by}"),
            Status::Violated { counterexample } => format!(
                "violated: {} {:?} gives {}",
                if model.history.is_some() {
                    "window (oldest first)"
                } else {
                    "obs"
                },
                gpo_verify::bounds::decimal::exact(&counterexample.obs),
                counterexample.action
            ),
            Status::Unknown { reason } => format!("unknown: {reason}"),
        };
        let by_construction = saturates_inside(&model.head, p);
        eprintln!(
            "    {}: {status}{}; proven range [{:.4}, {:.4}]",
            p.name,
            if by_construction {
                " (holds by construction: the head saturates inside these limits)"
            } else {
                ""
            },
            bound[0],
            bound[1]
        );
        if required && !matches!(r.status, Status::Certified { .. }) {
            failed.push(format!("{}: {status}", p.name));
        }
        result.certified.push(ProvenRange {
            name: p.name.clone(),
            action: p.action,
            limits: [p.low, p.high],
            bound,
            status,
            required,
            by_construction,
        });
        results.push(r);
    }
    let cert = Certificate::new(
        model.sha256()?,
        "controller/model.json".into(),
        "spec.toml".into(),
        spec.options,
        results,
        start.elapsed().as_secs_f64(),
    );
    let cert_path = out.join("certificate.json");
    gpo_verify::replay::Report::write(&cert_path, &cert.to_json())
        .with_context(|| format!("writing {}", cert_path.display()))?;
    Ok(if failed.is_empty() {
        StageStatus::Passed
    } else {
        StageStatus::Failed(failed.join("; "))
    })
}

/// Cart-pole's behavioural property: over [`cartpole::falling_box`] in the
/// learner's layout (its window for a history learner), the force pushes
/// toward −x. Required where the learner can see the fall (no noise, no
/// hidden state that the certificate ranges over); otherwise a finding.
fn falling_pole(model: &gpo_export::model::Model, full: bool, noise: f64, low: f32) -> String {
    let k = model.history.unwrap_or(1);
    let (lo, hi) = cartpole::falling_box(full, k);
    let recurrent = model
        .layers
        .iter()
        .any(|l| matches!(l, gpo_export::network::Layer::Gru { .. }));
    let required = noise == 0.0 && !recurrent;
    let mut why = String::from(
        "The pole leans to theta ~ 0.11 rad (its top toward -x) and falls further:\n\
         only a push toward -x can catch it, so a controller that balances answers\n\
         with force <= 0, and one with the wrong sign does not.",
    );
    if k > 1 && !full {
        why.push_str("\nA window box (oldest step first): theta grows 0.01 rad a step.");
    }
    if !required {
        why.push_str(if recurrent {
            "\nA finding only: a GRU's certificate ranges over every hidden state."
        } else {
            "\nA finding only: the learner sees theta through noise."
        });
    }
    gpo_verify::bounds::derive::box_property(
        "falling pole: push toward -x",
        0,
        [f64::from(low), 0.0],
        (&lo, &hi),
        required,
        &why,
    )
}

/// Whether the head keeps action `p.action` inside `p`'s limits whatever
/// its input: a squashing or clamping head whose own limits lie inside.
fn saturates_inside(
    head: &gpo_export::model::ActionHead,
    p: &gpo_verify::bounds::Property,
) -> bool {
    use gpo_export::model::ActionHead;
    match head {
        ActionHead::TanhGaussianMean { low, high } | ActionHead::GaussianMean { low, high } => {
            low.get(p.action).is_some_and(|l| *l >= p.low)
                && high.get(p.action).is_some_and(|h| *h <= p.high)
        }
        ActionHead::CategoricalArgmax { .. } | ActionHead::Identity { .. } => false,
    }
}
