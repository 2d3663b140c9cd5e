//! `gpo`: the command line of the GPO toolkit (glue only; the work is in the library crates).
//!
//! Exit codes: 0 success, 1 a check failed, 2 bad input (the message names
//! the file and the field).

mod commands;

// Training allocates matrices of a few hundred KiB per minibatch; glibc
// serves those with mmap/munmap pairs and page faults (about a tenth of the
// time in a profile), mimalloc from reused pages.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Train, export, replay and certify learned controllers for microcontrollers.
#[derive(Debug, Parser)]
#[command(name = "gpo", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train, evaluate, export, replay, run on the Cortex-M4F and certify, on one task (start here).
    Pipeline(commands::pipeline::PipelineArgs),
    /// Train a learner (and guider) with an algorithm of the PPO/GPO family.
    Train(commands::train::TrainArgs),
    /// Print a commented default training configuration, or check one.
    Config(commands::config::ConfigArgs),
    /// Evaluate a checkpoint's learner and guider.
    Eval(commands::train::EvalArgs),
    /// Record the frozen learner acting in simulation to an MCAP log.
    Rollout(commands::rollout::RolloutArgs),
    /// Freeze a checkpoint's learner and generate a `no_std` controller crate.
    Export(commands::export::ExportArgs),
    /// Check an exported controller: replay logs through it, certify its action limits.
    #[command(subcommand)]
    Verify(commands::verify::VerifyCommand),
    /// Expand a grid of tasks × algorithms × seeds into jobs for GNU parallel and a Slurm array.
    Sweep(commands::sweep::SweepArgs),
    /// Merge finished runs into results tables and plots; list the unfinished ones.
    Report(commands::report::ReportArgs),
    /// List the tasks.
    Tasks,
    /// List the algorithms.
    Algos,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Pipeline(args) => commands::pipeline::run(&args),
        Command::Train(args) => commands::train::run(&args),
        Command::Config(args) => commands::config::run(&args),
        Command::Eval(args) => commands::train::eval(&args),
        Command::Rollout(args) => commands::rollout::run(&args),
        Command::Export(args) => commands::export::run(&args),
        Command::Verify(cmd) => commands::verify::run(&cmd),
        Command::Sweep(args) => commands::sweep::run(&args),
        Command::Report(args) => commands::report::run(&args),
        Command::Tasks => commands::train::tasks(),
        Command::Algos => commands::train::algos(),
    };
    match result {
        Ok(code) => code,
        // The reader of our output went away (`| head`): end as a process
        // killed by SIGPIPE would (128 + 13), without claiming success.
        Err(e)
            if e.root_cause()
                .downcast_ref::<std::io::Error>()
                .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            ExitCode::from(141)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
