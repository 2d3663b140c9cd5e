//! Regenerates `docs/results/teacher.md` and its plots: the teacher-first baselines against co-training, and the paper's ablations.
//!
//! `cargo run --release --example teacher [-- SEEDS [OUT_DIR [TASK[:N]…]]]`
//! (defaults: 5 seeds, `docs/results`, `cartpole-hard
//! inverted-double-pendulum-hard cartpole-easy inverted-double-pendulum-easy
//! ablations`; `:N` gives a task its own seed count, `:A..B` the seeds A to
//! B − 1, and the word `ablations` runs the ablation
//! configurations of `docs/configs/ablations/` on `cartpole-easy`).
//!
//! For each task's system and seed, a privileged teacher is trained first:
//! `ppo` on the full-observation task (whose observation is the student's
//! privileged state), with the students' own budget — the teacher's cost,
//! on top of the student's. Every student, teacher-first or co-training,
//! then trains for the task's default env steps (`TrainConfig::defaults`).
//!
//! Finished runs are cached as JSON under `target/teacher-runs/`, so
//! several invocations on disjoint tasks can run side by side and a last
//! one writes the report from the cache (`OUT_DIR/teacher.md`, so give
//! the partial invocations another OUT_DIR); delete the directory to start over.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use gpo_report::plot::{self, mean_series};
use gpo_report::stats::{mean_sd_cell, Summary};
use gpo_train::algo::Algo;
use gpo_train::config::{Learner, TrainConfig};
use gpo_train::env::physics::Level;
use support::cache::{Cache, Run};

mod support;

const CACHE: &str = "target/teacher-runs";
const ABLATION_TASK: &str = "cartpole-easy";

/// The comparison: the six teacher-first baselines. The co-training rows
/// on the same tasks (PPO, PPO-asym, GPO-naive, GPO-penalty, GPO-clip),
/// same configurations and seeds, are `continuous.md`'s.
const ALGOS: [Algo; 6] = Algo::TEACHER_FIRST;

/// The ablation rows: (label, algorithm, configuration file under
/// `docs/configs/ablations/`, or none for the defaults).
const ABLATIONS: [(&str, Algo, Option<&str>); 11] = [
    (
        "GPO-clip, RL off (supervision only)",
        Algo::GpoClip,
        Some("gpo-clip-rl-off.toml"),
    ),
    ("PPO+BC (supervision only)", Algo::PpoBc, None),
    ("PPO-asym (RL only)", Algo::PpoAsym, None),
    (
        "GPO-ablation (RL only, guider's data)",
        Algo::GpoAblation,
        None,
    ),
    (
        "GPO-penalty, d_targ 0.001 (default)",
        Algo::GpoPenalty,
        None,
    ),
    (
        "GPO-penalty, d_targ 0.01",
        Algo::GpoPenalty,
        Some("gpo-penalty-kl-0.01.toml"),
    ),
    (
        "GPO-penalty, d_targ 0.1",
        Algo::GpoPenalty,
        Some("gpo-penalty-kl-0.1.toml"),
    ),
    (
        "GPO-clip, δ 0.05",
        Algo::GpoClip,
        Some("gpo-clip-delta-0.05.toml"),
    ),
    ("GPO-clip, δ 0.1 (default)", Algo::GpoClip, None),
    (
        "GPO-clip, δ 0.3",
        Algo::GpoClip,
        Some("gpo-clip-delta-0.3.toml"),
    ),
    (
        "GPO-clip, separate networks",
        Algo::GpoClip,
        Some("gpo-clip-separate.toml"),
    ),
];

/// The teacher of `task`'s system for `seed`: PPO on the full observation,
/// the student task's budget. Returns the run and its checkpoint.
fn teacher(task: &str, seed: u64) -> (Run, PathBuf) {
    let (base, _) = Level::split(task);
    let student_steps = TrainConfig::defaults(task, Algo::Ppo).total_steps;
    let mut cfg = TrainConfig::defaults(base, Algo::Ppo);
    cfg.seed = seed;
    cfg.total_steps = student_steps;
    let ckpt = PathBuf::from(CACHE)
        .join("teachers")
        .join(base)
        .join(format!("seed-{seed}"))
        .join("checkpoint.json");
    (Cache::new(CACHE).train(cfg, "teacher", Some(&ckpt)), ckpt)
}

fn config(task: &str, algo: Algo, seed: u64, file: Option<&str>) -> TrainConfig {
    let mut cfg = match file {
        Some(f) => {
            let path = Path::new("docs/configs/ablations").join(f);
            let text = std::fs::read_to_string(&path).unwrap();
            TrainConfig::resolve(
                Some((&text, &path.display().to_string())),
                Some(task),
                Some(algo),
            )
            .unwrap()
        }
        None => TrainConfig::defaults(task, algo),
    };
    // The paper's learner, as `teacher.md` was measured, where a partially
    // observed physics task now defaults to a history window.
    if cfg.learner_kind() == Learner::History {
        cfg.set_learner(Learner::Mlp, None);
    }
    cfg.seed = seed;
    cfg
}

fn cell<'a>(runs: &'a [Run], task: &str, label: &str) -> Vec<&'a Run> {
    runs.iter()
        .filter(|r| r.task == task && r.label == label)
        .collect()
}

fn values(runs: &[&Run], f: impl Fn(&Run) -> Option<f64>) -> Vec<f64> {
    runs.iter().filter_map(|r| f(r)).collect()
}

/// A task's table, return plot and KL plot.
fn section(md: &mut String, out: &Path, task: &str, runs: &[Run], teachers: &[Run]) {
    let steps = cell(runs, task, ALGOS[0].name())
        .first()
        .map_or(0, |r| r.steps);
    let seeds = cell(runs, task, ALGOS[0].name()).len();
    let (base, _) = Level::split(task);
    // This section's seeds' teachers (cartpole's serve both cart-pole tasks).
    let t: Vec<&Run> = cell(teachers, base, "teacher")
        .into_iter()
        .filter(|r| (r.seed as usize) < seeds)
        .collect();
    let t_ret = values(&t, |r| Some(r.learner));
    let t_mean = Summary::of(&t_ret).mean;
    let t_steps = t.first().map_or(0, |r| r.steps);
    writeln!(
        md,
        "## `{task}` ({steps} env steps per student, {seeds} seeds)\n"
    )
    .unwrap();
    writeln!(
        md,
        "Teacher: `ppo` on `{base}` (full observation), {t_steps} env steps each — the teacher-first \
         rows' extra cost — return {} on `{base}`.\n",
        mean_sd_cell(&t_ret, 1)
    )
    .unwrap();
    writeln!(
        md,
        "| algorithm | learner | ÷ teacher | guider (teacher-first: the teacher, on `{task}`) | final KL(μ ‖ π) | env steps incl. teacher | wall s |"
    )
    .unwrap();
    writeln!(md, "|---|---|---|---|---|---|---|").unwrap();
    for algo in ALGOS {
        let c = cell(runs, task, algo.name());
        let l = values(&c, |r| Some(r.learner));
        let ratio: Vec<f64> = l.iter().map(|v| v / t_mean).collect();
        let g = values(&c, |r| r.guider);
        let kl = values(&c, |r| r.kl.last().map(|p| p.1));
        let total = steps + t_steps;
        let secs = Summary::of(&values(&c, |r| Some(r.seconds))).mean;
        writeln!(
            md,
            "| `{}` | {} | {} | {} | {} | {total} | {secs:.0} |",
            algo.name(),
            mean_sd_cell(&l, 1),
            mean_sd_cell(&ratio, 2),
            mean_sd_cell(&g, 1),
            mean_sd_cell(&kl, 3),
        )
        .unwrap();
    }
    writeln!(
        md,
        "\n![{task} returns](teacher-{task}.svg)\n\n![{task} KL](teacher-kl-{task}.svg)\n"
    )
    .unwrap();
    let series = |metric: fn(&Run) -> &[(f64, f64)], algos: &[Algo]| -> Vec<plot::Series> {
        algos
            .iter()
            .map(|a| {
                let c = cell(runs, task, a.name());
                let curves: Vec<&[(f64, f64)]> = c.iter().map(|r| metric(r)).collect();
                mean_series(a.name(), &curves)
            })
            .collect()
    };
    plot::curves(
        &out.join(format!("teacher-{task}.svg")),
        &format!("{task}: learner return (mean ± sd (n − 1), {seeds} seeds)"),
        &series(|r| &r.curve, &ALGOS),
    )
    .unwrap();
    plot::chart(
        &out.join(format!("teacher-kl-{task}.svg")),
        &format!(
            "{task}: KL(teacher ‖ student) during training (mean ± sd (n − 1), {seeds} seeds)"
        ),
        ("environment steps", "mean KL(μ ‖ π) on the batch"),
        &series(|r| &r.kl, &ALGOS),
    )
    .unwrap();
}

fn main() {
    let (seeds, out, tasks) = support::seeds_out_tasks(
        5,
        &[
            "cartpole-hard",
            "inverted-double-pendulum-hard",
            "cartpole-easy",
            "inverted-double-pendulum-easy",
            "ablations",
        ],
    );
    std::fs::create_dir_all(&out).unwrap();
    let (mut runs, mut teachers, mut ablations) = (vec![], vec![], vec![]);
    // `TASK:N` runs seeds 0..N of TASK instead of 0..SEEDS, `TASK:A..B` seeds A..B
    // (to split one task between two processes).
    let tasks: Vec<(String, std::ops::Range<u64>)> = tasks
        .iter()
        .map(|t| match t.split_once(':') {
            Some((name, r)) => {
                let range = match r.split_once("..") {
                    Some((a, b)) => a.parse().unwrap()..b.parse().unwrap(),
                    None => 0..r.parse().unwrap(),
                };
                (name.to_owned(), range)
            }
            None => (t.clone(), 0..seeds),
        })
        .collect();
    let mut ablation_seeds = 0;
    for (task, seeds) in &tasks {
        let seeds = seeds.clone();
        if task == "ablations" {
            ablation_seeds = seeds.end - seeds.start;
            for (label, algo, file) in ABLATIONS {
                // A row at the defaults is the comparison's own run (cached under the algorithm's name).
                let key = if file.is_none() { algo.name() } else { label };
                for seed in seeds.clone() {
                    let mut r =
                        Cache::new(CACHE).train(config(ABLATION_TASK, algo, seed, file), key, None);
                    r.label = label.to_owned();
                    ablations.push(r);
                }
            }
            continue;
        }
        for seed in seeds {
            let (t, ckpt) = teacher(task, seed);
            if !teachers
                .iter()
                .any(|x: &Run| x.task == t.task && x.seed == t.seed)
            {
                teachers.push(t);
            }
            for algo in ALGOS {
                let mut cfg = config(task, algo, seed, None);
                if algo.needs_teacher() {
                    cfg.teacher = Some(ckpt.clone());
                }
                runs.push(Cache::new(CACHE).train(cfg, algo.name(), None));
            }
        }
    }
    let mut md = String::new();
    writeln!(
        md,
        "# Teacher-first baselines against co-training, and GPO's ablations\n"
    )
    .unwrap();
    // The command as it was given, so a partial re-run names itself.
    let args: Vec<String> = std::env::args().skip(1).collect();
    let given = if args.is_empty() {
        String::new()
    } else {
        format!(" -- {}", args.join(" "))
    };
    writeln!(
        md,
        "Learner return at the end of training (mean ± sd (n − 1) over the seeds each section states; 100 sampled episodes per run). \
         `÷ teacher`: learner return over the teacher's mean return on the full-observation task, the paper's \
         normalisation. KL(μ ‖ π) is the mean over the last iteration's batch. Equal env steps for every \
         student; teacher-first rows also spent the teacher's steps.\n\n\
         Regenerate: `cargo run --release --example teacher{given}` (runs cached in `{CACHE}/`).\n"
    )
    .unwrap();
    for (task, _) in tasks.iter().filter(|(t, _)| t != "ablations") {
        section(&mut md, &out, task, &runs, &teachers);
    }
    if !ablations.is_empty() {
        writeln!(md, "## Ablations on `{ABLATION_TASK}`\n").unwrap();
        writeln!(
            md,
            "{} seeds per row; each row is `gpo train --task {ABLATION_TASK} --algo A [--config docs/configs/ablations/F] --seed S`.\n",
            ablation_seeds
        )
        .unwrap();
        writeln!(
            md,
            "| configuration | algorithm | config | learner | guider | final KL(μ ‖ π) |"
        )
        .unwrap();
        writeln!(md, "|---|---|---|---|---|---|").unwrap();
        for (label, algo, file) in ABLATIONS {
            let c = cell(&ablations, ABLATION_TASK, label);
            writeln!(
                md,
                "| {label} | `{}` | {} | {} | {} | {} |",
                algo.name(),
                file.map_or("—".to_owned(), |f| format!("`{f}`")),
                mean_sd_cell(&values(&c, |r| Some(r.learner)), 1),
                mean_sd_cell(&values(&c, |r| r.guider), 1),
                mean_sd_cell(&values(&c, |r| r.kl.last().map(|p| p.1)), 3),
            )
            .unwrap();
        }
    }
    std::fs::write(out.join("teacher.md"), &md).unwrap();
    print!("{md}");
}
