//! `gpo export`: checkpoint (or model.json) → model.json + generated controller crate.

use std::path::{Component, Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use gpo_export::codegen::{self, CodegenOptions, RuntimeDep};
use gpo_export::freeze;
use gpo_export::model::Model;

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
