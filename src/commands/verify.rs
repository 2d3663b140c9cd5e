//! `gpo verify replay` (does the exported controller act as the log says?) and `gpo verify bounds` (does every action stay within its limits?).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};

use gpo_export::model::Model;
use gpo_export::qmodel::QModel;
use gpo_verify::bounds::certificate::Certificate;
use gpo_verify::bounds::decimal::{exact, exact_nested};
use gpo_verify::bounds::quant::{self, QuantStatus};
use gpo_verify::bounds::query::{self, Answer};
use gpo_verify::bounds::robust::{self, RobustStatus};
use gpo_verify::bounds::{certify, spec, vnnlib, Status};
use gpo_verify::log::ros2::{read_ros2, JointField, Selection};
use gpo_verify::log::{read_log_with, LogError, ReadOptions, Reference};
use gpo_verify::replay::harness::CrateController;
use gpo_verify::replay::{
    replay, Controller, InterpreterController, QuantizedController, Report, Tolerance,
};

/// `gpo verify` subcommands.
#[derive(Debug, Subcommand)]
pub enum VerifyCommand {
    /// Replay a log's observations through a controller and compare its actions with the log's.
    Replay(ReplayArgs),
    /// Prove that actions stay within their limits for every observation in a box (spec.toml).
    ///
    /// Exit codes: 0 every required property certified (a VNNLIB query:
    /// unsat); 1 one of them refuted by a counterexample re-run on the
    /// interpreter (sat); 3 none refuted but one left unknown (the budget ran
    /// out, or a bound could not be finite); 2 bad input.
    Bounds(BoundsArgs),
}

/// Arguments of `gpo verify bounds`.
#[derive(Debug, Args)]
pub struct BoundsArgs {
    /// The frozen model (`model.json`).
    #[arg(long, value_name = "FILE")]
    model: PathBuf,
    /// The properties (see `gpo-verify`'s `bounds::spec` for the format).
    #[arg(
        long,
        value_name = "FILE",
        required_unless_present = "vnnlib",
        conflicts_with = "vnnlib"
    )]
    spec: Option<PathBuf>,
    /// A VNNLIB property instead of a spec: answers sat (with a counterexample), unsat or unknown.
    #[arg(long, value_name = "FILE")]
    vnnlib: Option<PathBuf>,
    /// With --vnnlib: write VNN-COMP's result file (`sat` and the counterexample, `unsat`, `unknown`).
    #[arg(long, value_name = "FILE", requires = "vnnlib")]
    result: Option<PathBuf>,
    /// With --vnnlib: the units the property is written in. Required for a model that records a
    /// folded normalisation (`gpo import nnet`): `normalised` poses it on the network without it.
    #[arg(long, value_name = "UNITS", requires = "vnnlib")]
    units: Option<UnitsArg>,
    /// Methods to run, overriding the spec's `options.methods` (any of ibp, crown, alpha-crown, lp, lp-tighten, bab, attack).
    #[arg(long, value_name = "LIST", value_delimiter = ',')]
    methods: Option<Vec<String>>,
    /// Time budget per property or query in seconds, overriding the spec's
    /// `options.time_limit_s` (VNN-COMP's per-instance timeout).
    #[arg(long, value_name = "SECS")]
    timeout: Option<f64>,
    /// Branch budget per property or query, overriding the spec's `options.max_branches`
    /// (with --vnnlib the default is no limit: the time budget governs).
    #[arg(long, value_name = "N")]
    max_branches: Option<usize>,
    /// The int8 controller (`qmodel.json`, from `gpo export --quantize int8`) that the spec's
    /// `epsilon` properties compare with the float --model.
    #[arg(long, value_name = "FILE")]
    quantized: Option<PathBuf>,
    /// Also write the certificate as JSON.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

/// Arguments of `gpo verify replay`.
#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("controller").required(true).args(["model", "crate_dir"])))]
pub struct ReplayArgs {
    /// The log (from `gpo rollout`, or any MCAP in the `/gpo/step` format).
    #[arg(long, value_name = "FILE")]
    log: PathBuf,
    /// Check a frozen `model.json` through the interpreter.
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// Check a generated crate (`gpo export`'s output directory), compiled into a harness with cargo.
    #[arg(long = "crate", value_name = "DIR")]
    crate_dir: Option<PathBuf>,
    /// With --model (the float model): check its int8 controller (`qmodel.json`) instead. The
    /// default tolerance is then the certified bound on |int8 − float| over the log's
    /// observation box (see `gpo verify bounds --quantized`).
    #[arg(
        long,
        value_name = "QMODEL",
        requires = "model",
        conflicts_with = "crate_dir"
    )]
    quantized: Option<PathBuf>,
    /// With --quantized: seconds to spend certifying that tolerance (any budget gives a sound
    /// bound, a larger one a tighter).
    #[arg(
        long,
        value_name = "SECS",
        default_value_t = 10.0,
        requires = "quantized"
    )]
    epsilon_budget: f64,
    /// `exact`, or bounds such as `abs=1e-5,rel=1e-4,ulp=4` (any one suffices). Default: exact for
    /// logs marked as bit-exact references, `abs=1e-5,rel=1e-5` for others.
    #[arg(long, value_name = "SPEC")]
    tolerance: Option<String>,
    /// Read a ROS 2 bag instead: the topic of the observations (`Float32MultiArray` or `JointState`).
    #[arg(long, value_name = "TOPIC", requires = "action_topic")]
    obs_topic: Option<String>,
    /// JointState fields that form the observation, in order.
    #[arg(
        long,
        value_name = "FIELDS",
        value_delimiter = ',',
        default_value = "position,velocity"
    )]
    obs_fields: Vec<JointField>,
    /// ROS 2 bag: the topic of the actions; each is paired with the latest observation before it.
    #[arg(long, value_name = "TOPIC", requires = "obs_topic")]
    action_topic: Option<String>,
    /// JointState fields that form the action, in order.
    #[arg(
        long,
        value_name = "FIELDS",
        value_delimiter = ',',
        default_value = "effort"
    )]
    action_fields: Vec<JointField>,
    /// Memory the log reader may use beyond the file itself (e.g. `512MiB`, `2GiB`): a quarter
    /// for one decompressed chunk, half for the decoded steps, 16× in total decompression. A
    /// larger log stops with exit 2 and says so.
    #[arg(long, value_name = "SIZE", default_value = "256MiB", value_parser = parse_size)]
    max_memory: u64,
    /// Also write the report as JSON.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Also write the report as JUnit XML (one test case).
    #[arg(long, value_name = "FILE")]
    junit: Option<PathBuf>,
}

/// Parses a byte count: digits with an optional `KiB`, `MiB` or `GiB` suffix.
fn parse_size(s: &str) -> std::result::Result<u64, String> {
    let t = s.trim();
    let (digits, unit) = match t.find(|c: char| !c.is_ascii_digit()) {
        Some(i) => t.split_at(i),
        None => (t, ""),
    };
    let shift = match unit.trim() {
        "" | "B" => 0,
        "KiB" => 10,
        "MiB" => 20,
        "GiB" => 30,
        other => {
            return Err(format!(
                "{s:?}: unit {other:?} is not one of B, KiB, MiB, GiB"
            ))
        }
    };
    let n: u64 = digits
        .parse()
        .map_err(|_| format!("{s:?} is not a byte count such as 512MiB"))?;
    n.checked_mul(1u64 << shift)
        .filter(|b| *b >= 1 << 20)
        .ok_or_else(|| format!("{s:?}: give between 1MiB and 16EiB"))
}

/// Parses `--tolerance`.
fn parse_tolerance(spec: &str) -> Result<Tolerance> {
    if spec == "exact" {
        return Ok(Tolerance::Exact);
    }
    let (mut abs, mut rel, mut ulp) = (0.0, 0.0, 0u32);
    for part in spec.split(',') {
        let (k, v) = part.split_once('=').with_context(|| {
            format!("--tolerance: {part:?} is not KEY=VALUE (keys abs, rel, ulp; or `exact`)")
        })?;
        let bad = || format!("--tolerance: {k}={v:?} is not a non-negative number");
        match k.trim() {
            "abs" => {
                abs = v
                    .trim()
                    .parse()
                    .ok()
                    .filter(|x: &f64| *x >= 0.0)
                    .with_context(bad)?
            }
            "rel" => {
                rel = v
                    .trim()
                    .parse()
                    .ok()
                    .filter(|x: &f64| *x >= 0.0)
                    .with_context(bad)?
            }
            "ulp" => ulp = v.trim().parse().ok().with_context(bad)?,
            other => bail!("--tolerance: unknown key {other:?} (abs, rel, ulp; or `exact`)"),
        }
    }
    Ok(Tolerance::Within { abs, rel, ulp })
}

/// `gpo verify …`.
pub fn run(cmd: &VerifyCommand) -> Result<ExitCode> {
    match cmd {
        VerifyCommand::Replay(args) => run_replay(args),
        VerifyCommand::Bounds(args) => run_bounds(args),
    }
}

fn run_replay(args: &ReplayArgs) -> Result<ExitCode> {
    let given = args.tolerance.as_deref().map(parse_tolerance).transpose()?;
    let opts = ReadOptions::with_max_memory(args.max_memory);
    // The steps, the model the log names, its reference kind, and a note for the report.
    let (steps, log_sha, reference, note) = match (&args.obs_topic, &args.action_topic) {
        (Some(obs), Some(action)) => {
            let sel = |topic: &str, fields: &[JointField]| Selection {
                topic: topic.to_string(),
                fields: fields.to_vec(),
            };
            let bag = read_ros2(
                &args.log,
                &sel(obs, &args.obs_fields),
                &sel(action, &args.action_fields),
                opts,
            )?;
            let note = format!(
                "ROS 2 bag: {} observations on {obs}, {} actions on {action}, {} paired, {} actions without an observation",
                bag.obs_messages,
                bag.action_messages,
                bag.steps.len(),
                bag.unpaired_actions
            );
            (bag.steps, None, Reference::External, Some(note))
        }
        _ => {
            let log = read_log_with(&args.log, opts).map_err(|e| {
                let hint = matches!(&e, LogError::Format { field, .. } if field == "metadata.gpo");
                if hint {
                    anyhow::anyhow!("{e}\n  (for a ROS 2 bag, give --obs-topic and --action-topic)")
                } else {
                    anyhow::Error::from(e)
                }
            })?;
            (
                log.steps,
                Some(log.meta.model_sha256),
                log.meta.reference,
                None,
            )
        }
    };
    if let (Some(m), Some(qpath)) = (&args.model, &args.quantized) {
        return run_replay_quantized(
            args,
            m,
            qpath,
            &steps,
            log_sha.as_deref(),
            reference,
            given,
            note,
        );
    }
    let mut ctrl: Box<dyn Controller> = match (&args.model, &args.crate_dir) {
        (Some(m), _) => Box::new(InterpreterController::new(
            &Model::load(m)?,
            &m.display().to_string(),
        )?),
        (None, Some(dir)) => {
            eprintln!("building the replay harness for {} …", dir.display());
            Box::new(CrateController::build(dir)?)
        }
        (None, None) => bail!("give --model or --crate"),
    };
    let (tol, reason) = match (given, reference) {
        (Some(t), _) => (t, "given with --tolerance".to_string()),
        (None, Reference::BitExact) => {
            (Tolerance::Exact, "the log is a bit-exact reference".into())
        }
        (None, Reference::External) => (
            Tolerance::EXTERNAL,
            "the default for logs whose actions came from outside gpo-runtime".into(),
        ),
    };
    let mut report = replay(&steps, log_sha.as_deref(), ctrl.as_mut(), tol)?;
    report.log = args.log.display().to_string();
    report.tolerance_reason = reason;
    if let Some(n) = note {
        eprintln!("{n}");
    }
    finish(&report, args.json.as_ref(), args.junit.as_ref())
}

/// `gpo verify replay --model F --quantized Q`: the log through the int8
/// controller, by default within the certified `ε` over the log's box.
#[allow(clippy::too_many_arguments)]
fn run_replay_quantized(
    args: &ReplayArgs,
    model_path: &std::path::Path,
    qpath: &std::path::Path,
    steps: &[gpo_verify::log::Step],
    log_sha: Option<&str>,
    reference: Reference,
    given: Option<Tolerance>,
    note: Option<String>,
) -> Result<ExitCode> {
    let model = Model::load(model_path)?;
    let q = QModel::load(qpath)?;
    anyhow::ensure!(
        q.float_sha256 == model.sha256()?,
        "{}: quantised from the model with sha256 {}, but --model {} has sha256 {}",
        qpath.display(),
        q.float_sha256,
        model_path.display(),
        model.sha256()?
    );
    let (tol, reason) = match given {
        Some(t) => (t, "given with --tolerance".to_string()),
        None => {
            anyhow::ensure!(
                !steps.is_empty(),
                "{}: the log holds no steps",
                args.log.display()
            );
            anyhow::ensure!(
                args.epsilon_budget.is_finite() && args.epsilon_budget > 0.0,
                "--epsilon-budget is {}: expected seconds > 0",
                args.epsilon_budget
            );
            let obs = steps.iter().map(|s| s.obs.as_slice());
            let e = quant::observed_epsilon(&model, &q, obs, args.epsilon_budget)
                .with_context(|| {
                    format!(
                        "{}: certifying the int8 tolerance over the log's observation box (give --tolerance to skip)",
                        args.log.display()
                    )
                })?;
            let eps = e.epsilon.iter().copied().fold(0.0, f64::max);
            anyhow::ensure!(
                eps.is_finite(),
                "{}: no finite bound on |int8 - float| over the log's box (give --tolerance)",
                args.log.display()
            );
            // A log from outside gpo-runtime is itself within EXTERNAL of the float model.
            let external = match (reference, Tolerance::EXTERNAL) {
                (Reference::External, Tolerance::Within { abs, .. }) => abs,
                _ => 0.0,
            };
            (
                Tolerance::Within {
                    abs: eps + external,
                    rel: 0.0,
                    ulp: 0,
                },
                format!(
                    "the certified bound on |int8 - float| over the log's observation box, {eps:.3e} (largest difference found {:.3e}; {} regions, {:.1} s){}",
                    e.found.iter().copied().fold(0.0, f64::max),
                    e.regions,
                    e.seconds,
                    if external > 0.0 { ", plus the default for logs from outside gpo-runtime" } else { "" }
                ),
            )
        }
    };
    let mut ctrl = QuantizedController::new(&q, &qpath.display().to_string())?;
    let mut report = replay(steps, log_sha, &mut ctrl, tol)?;
    report.log = args.log.display().to_string();
    report.tolerance_reason = reason;
    if let Some(n) = note {
        eprintln!("{n}");
    }
    finish(&report, args.json.as_ref(), args.junit.as_ref())
}

fn run_bounds(args: &BoundsArgs) -> Result<ExitCode> {
    let file_model = Model::load(&args.model)?;
    let (mut spec, spec_path) = match (&args.spec, &args.vnnlib) {
        (Some(s), _) => (spec::load(s, &file_model)?, s),
        (None, Some(v)) => {
            let units = args.units.map(UnitsArg::units);
            let model = vnnlib::model_in_units(&file_model, units, v)?;
            (
                spec::Spec {
                    options: gpo_verify::bounds::Options {
                        max_branches: usize::MAX,
                        ..gpo_verify::bounds::Options::default()
                    },
                    properties: vec![],
                    queries: vec![vnnlib::load(v, &model)?],
                    robustness: vec![],
                    quantization: vec![],
                    units: units.or(Some(vnnlib::Units::Raw)),
                },
                v,
            )
        }
        (None, None) => bail!("give --spec or --vnnlib"),
    };
    // The spec's units pick the network its properties speak of.
    let model = match spec.units {
        Some(u) => vnnlib::model_in_units(&file_model, Some(u), spec_path)?,
        None => file_model.clone(),
    };
    if spec.units == Some(vnnlib::Units::Normalised) {
        say!("in normalised units: the network without its recorded input normalisation and output scaling");
    }
    if let Some(m) = &args.methods {
        spec.options = spec
            .options
            .select(m)
            .map_err(|r| anyhow::anyhow!("--methods: {r}"))?;
    }
    if let Some(t) = args.timeout {
        if !(t.is_finite() && t > 0.0) {
            bail!("--timeout: must be a positive number of seconds, got {t}");
        }
        spec.options.time_limit_s = t;
    }
    if let Some(n) = args.max_branches {
        spec.options.max_branches = n;
    }
    let start = std::time::Instant::now();
    let mut results = Vec::new();
    for p in &spec.properties {
        let r = certify(&model, p, &spec.options)
            .with_context(|| format!("{}: cannot certify {:?}", args.model.display(), p.name))?;
        let fmt = |b: Option<[f32; 2]>| {
            b.map_or("—".to_string(), |b| format!("[{:.6}, {:.6}]", b[0], b[1]))
        };
        let lp = match &r.bounds.lp {
            Some(Ok(m)) => fmt(Some(m.action)),
            Some(Err(e)) => format!("({e})"),
            None => "—".into(),
        };
        say!("{}: action {} in [{}, {}]", p.name, p.action, p.low, p.high);
        say!(
            "  ibp {}  crown {}  lp {}",
            fmt(Some(r.bounds.ibp.action)),
            fmt(r.bounds.crown.map(|c| c.action)),
            lp
        );
        if let Some(b) = &r.bab {
            say!(
                "  branch and bound: {} branches, {} proved, {} open, depth {}, {} unconfirmed candidates",
                b.branches,
                b.certified,
                b.open,
                b.depth,
                b.unconfirmed
            );
        }
        match &r.status {
            Status::Certified { by } => say!("  CERTIFIED by {by} ({:.2} s)", r.seconds),
            Status::Violated { counterexample: c } => say!(
                "  VIOLATED: obs {:?}{} gives action {} ({:.2} s)",
                exact(&c.obs),
                if c.hidden.is_empty() {
                    String::new()
                } else {
                    format!(" with hidden state {:?}", exact_nested(&c.hidden))
                },
                c.action,
                r.seconds
            ),
            Status::Unknown { reason } => say!("  UNKNOWN: {reason}"),
        }
        if !r.property.required && !matches!(r.status, Status::Certified { .. }) {
            say!(
                "  (a finding: this property has required = false, so it does not fail the check)"
            );
        }
        results.push(r);
    }
    let mut query_results = Vec::new();
    for q in &spec.queries {
        let r = query::check(&model, q, &spec.options)
            .with_context(|| format!("{}: cannot certify {:?}", args.model.display(), q.name))?;
        say!("{}: {} case(s)", q.name, q.cases.len());
        match &r.answer {
            Answer::Unsat { by } => {
                let mut methods = by.clone();
                methods.dedup();
                say!(
                    "  unsat: CERTIFIED (no case reachable), by {} ({:.2} s)",
                    methods.join(", "),
                    r.seconds
                )
            }
            Answer::Sat { witness: w } => say!(
                "  sat: VIOLATED in case {}: obs {:?}{} gives y = {:?} ({:.2} s)",
                w.case,
                exact(&w.obs),
                if w.hidden.is_empty() {
                    String::new()
                } else {
                    format!(" with hidden state {:?}", exact_nested(&w.hidden))
                },
                w.y,
                r.seconds
            ),
            Answer::Unknown { reason } => say!("  unknown: {reason}"),
        }
        say_bab(&r.bab)?;
        if let (Some(path), Some(_)) = (&args.result, &args.vnnlib) {
            Report::write(path, &vnnlib::result_text(&r.answer))
                .with_context(|| format!("{}: writing the result", path.display()))?;
        }
        query_results.push(r);
    }
    let mut robust_results = Vec::new();
    for p in &spec.robustness {
        let r = robust::check(&model, p, &spec.options)
            .with_context(|| format!("{}: cannot certify {:?}", args.model.display(), p.name))?;
        let short = |v: &[f64]| super::list(v, |x| format!("{x:.6}"));
        say!(
            "{}: a sensor error of at most δ = [{}] moves each action by at most η = [{}]",
            p.name,
            short(&p.delta),
            short(&p.eta)
        );
        say!(
            "  proved over the whole box [{}]; largest change found [{}]",
            short(&r.whole_box),
            short(&r.found)
        );
        say_bab(&r.bab)?;
        match &r.status {
            RobustStatus::Certified => say!(
                "  CERTIFIED: every action moves by at most [{}] ({:.2} s)",
                short(&r.bound),
                r.seconds
            ),
            RobustStatus::Violated { witness: w } => say!(
                "  VIOLATED: obs {:?} read as {:?} moves action {} from {} to {} ({:.2} s)",
                exact(&w.obs),
                exact(&w.reading),
                w.action,
                w.values[0],
                w.values[1],
                r.seconds
            ),
            RobustStatus::Unknown { reason } => say!("  UNKNOWN: {reason}"),
        }
        if !p.required && !r.certified() {
            say!(
                "  (a finding: this property has required = false, so it does not fail the check)"
            );
        }
        robust_results.push(r);
    }
    let quantized = match (&args.quantized, spec.quantization.is_empty()) {
        (Some(path), false) => Some((path, QModel::load(path)?)),
        (Some(path), true) => bail!(
            "--quantized {}: the spec has no epsilon property to check it against",
            path.display()
        ),
        (None, false) => bail!(
            "{}: the spec has epsilon properties: give the int8 controller with --quantized qmodel.json",
            spec_path.display()
        ),
        (None, true) => None,
    };
    let mut quant_results = Vec::new();
    if let Some((qpath, q)) = &quantized {
        for p in &spec.quantization {
            let r = quant::check(&model, q, p, &spec.options).with_context(|| {
                format!(
                    "{} against {}: cannot certify {:?}",
                    args.model.display(),
                    qpath.display(),
                    p.name
                )
            })?;
            let short = |v: &[f64]| super::list(v, |x| format!("{x:.6}"));
            let b = &r.bounds;
            say!(
                "{}: the int8 controller's actions within ε = [{}] of the float model's",
                p.name,
                short(&p.epsilon)
            );
            say!(
                "  bound [{}]; largest difference found [{}] ({} regions, {} cells)",
                short(&b.epsilon),
                short(&b.found),
                b.regions,
                b.cells
            );
            match &r.status {
                QuantStatus::Certified => say!("  CERTIFIED ({:.2} s)", b.seconds),
                QuantStatus::Violated { obs, action, values } => say!(
                    "  VIOLATED: obs {:?} gives action {action} = {} (float) and {} (int8) ({:.2} s)",
                    exact(obs),
                    values[0],
                    values[1],
                    b.seconds
                ),
                QuantStatus::Unknown { reason } => say!("  UNKNOWN: {reason}"),
            }
            quant_results.push(r);
        }
    }
    let mut cert = Certificate::new(
        model.sha256()?,
        args.model.display().to_string(),
        spec_path.display().to_string(),
        spec.options,
        results,
        start.elapsed().as_secs_f64(),
    );
    cert.set_queries(query_results);
    cert.set_robustness(robust_results);
    let quantized_id = match &quantized {
        Some((path, q)) => Some([
            path.display().to_string(),
            gpo_export::document::sha256_hex(&q.to_bytes()?),
        ]),
        None => None,
    };
    cert.set_quantization(quantized_id, quant_results);
    if let Some(p) = &args.json {
        Report::write(p, &cert.to_json())
            .with_context(|| format!("{}: writing the certificate", p.display()))?;
    }
    let n = cert.properties.len()
        + cert.queries.len()
        + cert.robustness.len()
        + cert.quantization.len();
    let ok = cert
        .properties
        .iter()
        .filter(|p| matches!(p.status, Status::Certified { .. }))
        .count()
        + cert
            .queries
            .iter()
            .filter(|q| matches!(q.answer, Answer::Unsat { .. }))
            .count()
        + cert.robustness.iter().filter(|r| r.certified()).count()
        + cert.quantization.iter().filter(|r| r.certified()).count();
    say!("{ok} of {n} properties certified");
    Ok(if cert.all_certified {
        ExitCode::SUCCESS
    } else if cert.any_violated() {
        ExitCode::from(1)
    } else {
        ExitCode::from(UNKNOWN_EXIT)
    })
}

/// The branch-and-bound line of a query or robustness property, if it branched.
fn say_bab(b: &gpo_verify::bounds::BabStats) -> Result<()> {
    if b.branches > 0 {
        say!(
            "  branch and bound: {} branches, {} proved, {} open, depth {}",
            b.branches,
            b.certified,
            b.open,
            b.depth
        );
    }
    Ok(())
}

/// `--units`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum UnitsArg {
    /// The model's own units (raw observations).
    Raw,
    /// The benchmark's normalised units, undone by the model's recorded normalisation.
    Normalised,
}

impl UnitsArg {
    /// The library's value.
    pub fn units(self) -> vnnlib::Units {
        match self {
            UnitsArg::Raw => vnnlib::Units::Raw,
            UnitsArg::Normalised => vnnlib::Units::Normalised,
        }
    }
}

/// `gpo verify bounds`'s exit code when nothing required was refuted but
/// something was left unknown (the budget ran out, or a bound was NaN).
pub const UNKNOWN_EXIT: u8 = 3;

/// Prints the report, writes the requested files, and picks the exit code.
fn finish(report: &Report, json: Option<&PathBuf>, junit: Option<&PathBuf>) -> Result<ExitCode> {
    say!("{report}");
    if let Some(p) = json {
        Report::write(p, &report.to_json())
            .with_context(|| format!("{}: writing the JSON report", p.display()))?;
    }
    if let Some(p) = junit {
        let xml = report.to_junit().map_err(anyhow::Error::msg)?;
        Report::write(p, &xml)
            .with_context(|| format!("{}: writing the JUnit report", p.display()))?;
    }
    Ok(if report.passed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
