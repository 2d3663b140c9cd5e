//! `gpo rollout`: the frozen learner acts in simulation and every step is logged to MCAP.
//!
//! The action in the log is computed by `gpo-export`'s interpreter on the
//! frozen `model.json` — the same `gpo-runtime` arithmetic, in the same order,
//! as the generated controller — so the log is a bit-exact reference for it.
//! With `--sample`, the simulator is driven by a sample from the learner's
//! distribution (the trainer's f64 network, logged as `applied`) to visit
//! more states; `action` is still the deployed action for each observation.
//! `--policy trainer` logs the trainer's own f64 network instead, marked as
//! an external (tolerance-compared) log.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use gpo_export::freeze;
use gpo_export::interp::{Action, Interpreter};
use gpo_train::algo::Role;
use gpo_train::checkpoint::Checkpoint;
use gpo_verify::log::{
    ActionKind, Compression, Driving, Encoding, LogMeta, LogWriter, Reference, Step, WriterOptions,
};

/// Message encoding on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum EncodingArg {
    /// JSON with a jsonschema schema (Foxglove plots it).
    Json,
    /// Compact little-endian binary, for large logs.
    Binary,
}

/// Chunk compression on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum CompressionArg {
    /// zstd.
    Zstd,
    /// lz4.
    Lz4,
    /// None.
    None,
}

/// Which network computes the logged `action`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PolicyArg {
    /// The frozen learner through the interpreter: a bit-exact reference for the generated code.
    Frozen,
    /// The trainer's own f64 learner network: the log is marked `external`
    /// and replays within a tolerance (what a log from the training stack looks like).
    Trainer,
}

/// Arguments of `gpo rollout`.
#[derive(Debug, Args)]
pub struct RolloutArgs {
    /// Checkpoint written by `gpo train`.
    #[arg(long, value_name = "FILE")]
    pub(crate) checkpoint: PathBuf,
    /// Episodes to record.
    #[arg(long, default_value_t = 10)]
    pub(crate) episodes: usize,
    /// Seed of the environment (and of `--sample`'s draws).
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Output log.
    #[arg(long, value_name = "FILE")]
    pub(crate) out: PathBuf,
    /// Drive the simulator with sampled actions (logged as `applied`) instead of the deployed ones.
    #[arg(long)]
    pub(crate) sample: bool,
    /// Which network computes the logged action.
    #[arg(long, value_enum, default_value_t = PolicyArg::Frozen)]
    pub(crate) policy: PolicyArg,
    /// Leave the privileged state out of the log.
    #[arg(long)]
    pub(crate) no_state: bool,
    /// Message encoding.
    #[arg(long, value_enum, default_value_t = EncodingArg::Json)]
    pub(crate) encoding: EncodingArg,
    /// Chunk compression.
    #[arg(long, value_enum, default_value_t = CompressionArg::Zstd)]
    pub(crate) compression: CompressionArg,
    /// Replace the output if it exists.
    #[arg(long)]
    pub(crate) force: bool,
}

/// `gpo rollout`.
pub fn run(args: &RolloutArgs) -> Result<ExitCode> {
    let r = record(args)?;
    say!(
        "wrote {} steps of {} episodes to {} (learner return {:.3} mean, actions {})",
        r.steps,
        args.episodes,
        args.out.display(),
        r.mean_return,
        r.driving
    );
    Ok(ExitCode::SUCCESS)
}

/// What [`record`] wrote.
#[derive(Debug, Clone)]
pub(crate) struct Recorded {
    /// Steps logged.
    pub steps: u64,
    /// Mean episode return.
    pub mean_return: f64,
    /// How the simulator was driven.
    pub driving: Driving,
}

/// Records the log that `args` describes.
pub(crate) fn record(args: &RolloutArgs) -> Result<Recorded> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let ckpt = Checkpoint::load(&args.checkpoint)?;
    let model = freeze::freeze_file(&args.checkpoint)?;
    let sha = model.sha256()?;
    let mut interp = Interpreter::new(&model).with_context(|| {
        format!(
            "{}: the frozen learner is invalid",
            args.checkpoint.display()
        )
    })?;
    let task = ckpt.config.task_ref();
    // A history learner's env shows the trainer's network the window; the
    // log and the frozen controller get the newest observation of it.
    let mut sim = task.make(1, args.seed).with_context(|| {
        format!(
            "{}: task {:?} is not known to this build",
            args.checkpoint.display(),
            task.name
        )
    })?;
    let spec = sim.spec().clone();
    let raw_obs_dim = sim.task_info().obs_dim;
    let agent = &ckpt.state.agent;
    let discrete = matches!(
        spec.action,
        gpo_export::checkpoint::ActionSpace::Discrete { .. }
    );
    let meta = LogMeta {
        model_sha256: sha,
        task: spec.name.clone(),
        seed: args.seed,
        obs_dim: raw_obs_dim,
        action_dim: if discrete { 1 } else { agent.dist.action_dim() },
        state_dim: (!args.no_state).then_some(spec.state_dim),
        action: if discrete {
            ActionKind::Discrete
        } else {
            ActionKind::Continuous
        },
        reference: match args.policy {
            PolicyArg::Frozen => Reference::BitExact,
            PolicyArg::Trainer => Reference::External,
        },
        driving: if args.sample {
            Driving::Sampled
        } else {
            Driving::Deterministic
        },
        dt: spec.dt,
        writer: concat!("gpo rollout ", env!("CARGO_PKG_VERSION")).into(),
        source: match args.policy {
            PolicyArg::Frozen => {
                "action: the frozen learner (model.json) through gpo-export's interpreter, \
                 gpo-runtime arithmetic in the generated code's order: a bit-exact reference"
                    .into()
            }
            PolicyArg::Trainer => "action: the trainer's f64 learner network (nalgebra), \
                 deterministic head, rounded to f32: not bit-exact"
                .into(),
        },
    };
    let opts = WriterOptions {
        encoding: match args.encoding {
            EncodingArg::Json => Encoding::Json,
            EncodingArg::Binary => Encoding::Binary,
        },
        compression: match args.compression {
            CompressionArg::Zstd => Compression::Zstd,
            CompressionArg::Lz4 => Compression::Lz4,
            CompressionArg::None => Compression::None,
        },
        overwrite: args.force,
    };
    let mut log = LogWriter::create(&args.out, &meta, opts)?;
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed ^ 0x726f_6c6c_6f75_7400);
    let dt_ns = spec.dt * 1e9;
    let (mut steps, mut returns) = (0u64, Vec::with_capacity(args.episodes));
    for episode in 0..args.episodes as u64 {
        interp.reset();
        // The trainer's recurrent state starts each episode at zero, as the frozen one does.
        let mut mem = agent.memory(1);
        let mut ret = 0.0;
        for t in 0.. {
            let (o, s) = sim.observe();
            let newest = o.nrows() - raw_obs_dim;
            let obs: Vec<f32> = o.column(0).iter().skip(newest).map(|x| *x as f32).collect();
            let frozen = interp.act(&obs)?;
            // The trainer's network runs only when its output is used.
            let p = (args.sample || args.policy == PolicyArg::Trainer)
                .then(|| agent.params_of(Role::Learner, &o, &s, &mut mem))
                .flatten();
            let params = || p.as_ref().context("the checkpoint has no learner");
            let column = |x: Vec<f64>| DMatrix::from_column_slice(x.len(), 1, &x);
            let (deployed, deployed_env) = match args.policy {
                PolicyArg::Frozen => {
                    let a: Vec<f64> = match &frozen {
                        Action::Continuous(v) => v.iter().map(|x| f64::from(*x)).collect(),
                        Action::Discrete(i) => vec![*i as f64],
                    };
                    (frozen.to_vec(), column(a))
                }
                PolicyArg::Trainer => {
                    let a = agent.env_actions(&column(agent.dist.mode(params()?, 0)), &spec.action);
                    (a.iter().map(|v| *v as f32).collect(), a)
                }
            };
            let (applied, env_action) = if args.sample {
                let x = agent.dist.sample(params()?, 0, &mut rng);
                let a = agent.env_actions(&column(x), &spec.action);
                (Some(a.iter().map(|v| *v as f32).collect::<Vec<f32>>()), a)
            } else {
                (None, deployed_env)
            };
            let out = sim.step(&env_action);
            let done = out.terminated[0] || out.truncated[0];
            ret += out.reward[0];
            log.write(&Step {
                log_time: (steps as f64 * dt_ns).round() as u64,
                episode,
                step: t,
                obs,
                action: deployed,
                applied,
                state: (!args.no_state).then(|| s.column(0).iter().map(|x| *x as f32).collect()),
                reward: Some(out.reward[0]),
                done: Some(done),
            })?;
            steps += 1;
            if done {
                break;
            }
        }
        returns.push(ret);
    }
    let written = log.finish()?;
    Ok(Recorded {
        steps: written,
        mean_return: returns.iter().sum::<f64>() / returns.len() as f64,
        driving: meta.driving,
    })
}
