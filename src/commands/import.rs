//! `gpo import`: actors from other stacks (ONNX, `.nnet`) become `model.json`; VNNLIB properties become `spec.toml`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Result};
use clap::{Args, Subcommand, ValueEnum};

use gpo_export::model::Model;
use gpo_export::nnet;
use gpo_export::onnx::import::{import_file, HeadChoice, ImportOptions};
use gpo_verify::bounds::vnnlib;

/// `gpo import` subcommands.
#[derive(Debug, Subcommand)]
pub enum ImportCommand {
    /// An ONNX actor (feed-forward or GRU, e.g. from `torch.onnx.export`) → model.json.
    Onnx(OnnxArgs),
    /// A `.nnet` network (ACAS Xu, Reluplex/Marabou benchmarks) → model.json with an identity head.
    Nnet(NnetArgs),
    /// A VNNLIB property → spec.toml for `gpo verify bounds`.
    Vnnlib(VnnlibArgs),
}

/// The action head to put on an imported network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Head {
    /// gpo's own (if the file came from `gpo export --onnx`), a trailing ArgMax or clamp, else identity.
    Auto,
    /// `low + (high − low)·(tanh(y) + 1)/2` (needs --low and --high).
    Tanh,
    /// `y` clipped to [low, high] (needs --low and --high).
    Clip,
    /// The index of the largest output (a discrete policy's logits).
    Argmax,
    /// The output as it is.
    Identity,
}

/// Arguments of `gpo import onnx`.
#[derive(Debug, Args)]
pub struct OnnxArgs {
    /// The `.onnx` file.
    model: PathBuf,
    /// Where to write model.json.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// The action head (ONNX does not say which one the policy had).
    #[arg(long, value_enum, default_value_t = Head::Auto)]
    head: Head,
    /// Lower actuator limits for --head tanh|clip: one value, or one per action, comma-separated.
    #[arg(
        long,
        value_name = "LIST",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    low: Option<Vec<f32>>,
    /// Upper actuator limits for --head tanh|clip.
    #[arg(
        long,
        value_name = "LIST",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    high: Option<Vec<f32>>,
    /// The observation input (default: the first graph input that is not a GRU state).
    #[arg(long, value_name = "NAME")]
    input: Option<String>,
    /// The output the action comes from (default: the first graph output; a std head is ignored).
    #[arg(long, value_name = "NAME")]
    output: Option<String>,
    /// Replace FILE if it exists.
    #[arg(long)]
    force: bool,
}

/// Arguments of `gpo import nnet`.
#[derive(Debug, Args)]
pub struct NnetArgs {
    /// The `.nnet` file.
    model: PathBuf,
    /// Where to write model.json.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Replace FILE if it exists.
    #[arg(long)]
    force: bool,
}

/// Arguments of `gpo import vnnlib`.
#[derive(Debug, Args)]
pub struct VnnlibArgs {
    /// The `.vnnlib` property.
    property: PathBuf,
    /// The model it is about (its input and output counts are checked).
    #[arg(long, value_name = "FILE")]
    model: PathBuf,
    /// Where to write spec.toml.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// The units the property is written in (recorded in spec.toml). Required for a model that
    /// records a folded normalisation (`gpo import nnet`).
    #[arg(long, value_name = "UNITS")]
    units: Option<super::verify::UnitsArg>,
    /// Replace FILE if it exists.
    #[arg(long)]
    force: bool,
}

/// Runs `gpo import`.
pub fn run(cmd: &ImportCommand) -> Result<ExitCode> {
    match cmd {
        ImportCommand::Onnx(a) => onnx(a),
        ImportCommand::Nnet(a) => nnet_cmd(a),
        ImportCommand::Vnnlib(a) => vnnlib_cmd(a),
    }
}

fn onnx(a: &OnnxArgs) -> Result<ExitCode> {
    let limits = || -> Result<(Vec<f32>, Vec<f32>)> {
        match (&a.low, &a.high) {
            (Some(l), Some(h)) => Ok((l.clone(), h.clone())),
            _ => bail!(
                "--head {} needs the actuator limits: give --low and --high (one value, or one per action)",
                if a.head == Head::Tanh { "tanh" } else { "clip" }
            ),
        }
    };
    let head = match a.head {
        Head::Auto | Head::Argmax | Head::Identity if a.low.is_some() || a.high.is_some() => {
            bail!("--low and --high apply to --head tanh or --head clip only")
        }
        Head::Auto => HeadChoice::Auto,
        Head::Tanh => {
            let (low, high) = limits()?;
            HeadChoice::Tanh { low, high }
        }
        Head::Clip => {
            let (low, high) = limits()?;
            HeadChoice::Clip { low, high }
        }
        Head::Argmax => HeadChoice::Argmax,
        Head::Identity => HeadChoice::Identity,
    };
    let opts = ImportOptions {
        head,
        input: a.input.clone(),
        output: a.output.clone(),
    };
    let (model, report) = import_file(&a.model, &opts)?;
    model.save(&a.out, a.force)?;
    say!(
        "imported {} ({} → {}): {} layers, {} observations → {} head, {} MACs",
        a.model.display(),
        report.input,
        report.output,
        model.layers.len(),
        model.obs_dim,
        model.head.type_name(),
        gpo_export::report::ExportReport::new(&model)?.macs
    );
    say!("converted: {}", report.converted.join(" → "));
    if !report.state_inputs.is_empty() {
        say!(
            "recurrent state inputs (kept inside the controller): {}",
            report.state_inputs.join(", ")
        );
    }
    if !report.ignored.is_empty() {
        say!(
            "ignored (not on the path to the action): {}",
            report.ignored.join(", ")
        );
    }
    for n in &report.notes {
        say!("note: {n}");
    }
    say!("wrote {}", a.out.display());
    Ok(ExitCode::SUCCESS)
}

fn nnet_cmd(a: &NnetArgs) -> Result<ExitCode> {
    let (model, bx) = nnet::import_file(&a.model)?;
    model.save(&a.out, a.force)?;
    say!(
        "imported {}: {} layers, {} inputs → {} outputs (identity head)",
        a.model.display(),
        model.layers.len(),
        model.obs_dim,
        model.head.input_dim()
    );
    say!(
        "the file's input box (the format clamps inputs to it; the model does not, so verify inside it): obs_low = {:?}, obs_high = {:?}",
        bx.low,
        bx.high
    );
    say!(
        "its normalisation is folded into the layers and recorded in model.json; a VNNLIB property needs --units normalised (the benchmark's units, as VNN-COMP's ACAS Xu) or --units raw"
    );
    say!("wrote {}", a.out.display());
    Ok(ExitCode::SUCCESS)
}

fn vnnlib_cmd(a: &VnnlibArgs) -> Result<ExitCode> {
    let file_model = Model::load(&a.model)?;
    let units = a.units.map(super::verify::UnitsArg::units);
    let model = vnnlib::model_in_units(&file_model, units, &a.property)?;
    let query = vnnlib::load(&a.property, &model)?;
    let text = vnnlib::to_spec_toml(&query, units);
    gpo_export::output::write_file(&a.out, text.as_bytes(), a.force)?;
    say!(
        "{}: {} case(s) (an input box and the output clause that is unsafe on it) → {}",
        a.property.display(),
        query.cases.len(),
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
