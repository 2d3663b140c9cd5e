//! `gpo config`: print a commented default configuration, or check one.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use gpo_train::config::TrainConfig;
use gpo_train::env;

use super::train::parse_algo;

/// Arguments of `gpo config`.
#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("what").required(true).args(["print_default", "check"])))]
pub struct ConfigArgs {
    /// Print every hyperparameter and task option with its documentation and
    /// default, as a TOML file that `gpo train --config` reads.
    #[arg(long)]
    print_default: bool,
    /// Read FILE as `gpo train --config FILE` would and print the full
    /// configuration it gives (exit 2 naming the key if it is invalid).
    #[arg(long, value_name = "FILE")]
    check: Option<PathBuf>,
    /// Task whose defaults to use (`gpo tasks`) [default: the file's `task`, else tigerdoor-alt].
    #[arg(long)]
    task: Option<String>,
    /// Algorithm whose defaults to use (`gpo algos`) [default: the file's `algo`, else gpo-penalty].
    #[arg(long)]
    algo: Option<String>,
}

/// Runs `gpo config`.
pub fn run(args: &ConfigArgs) -> Result<ExitCode> {
    let algo = args.algo.as_deref().map(parse_algo).transpose()?;
    let text = args
        .check
        .as_ref()
        .map(|p| std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display())))
        .transpose()?;
    let path = args.check.as_ref().map(|p| p.display().to_string());
    let cfg = TrainConfig::resolve(
        text.as_deref().zip(path.as_deref()),
        args.task.as_deref(),
        algo,
    )?;
    if env::make(&cfg.task, 1, 0, None).is_none() {
        let hint = env::suggest(&cfg.task)
            .map(|s| format!(" (did you mean {s:?}?)"))
            .unwrap_or_default();
        anyhow::bail!("unknown task {:?}{hint}; `gpo tasks` lists them", cfg.task);
    }
    say!("{}", cfg.to_commented_toml()?.trim_end());
    Ok(ExitCode::SUCCESS)
}
