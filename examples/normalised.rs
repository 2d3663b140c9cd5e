//! Regenerates `docs/results/normalised/`: the paper's teacher-normalised continuous-control comparison on the six rapier tasks, for the paper's learner and the deployable one.
//!
//! `cargo run --release --example normalised [-- SEEDS [OUT_DIR [ITEM…]]]`
//! (defaults: 5 seeds, `docs/results/normalised`, every task of [`tasks`]
//! in both [`VARIANTS`] with both [`LEARNERS`]). An `ITEM` is
//! `TASK[/LEARNER][:A..B]`, e.g. `hopper-hard/history:0..3`: one task
//! variant, one learner (both when absent), seeds `A..B` (`0..SEEDS` when
//! absent), so one grid can be split between processes.
//!
//! Per base task and seed: the **teacher**, `ppo` on the full observation
//! for the task's budget ([`budget`], chosen where the teacher's curve has
//! flattened: see the report), and the **untrained** policy of the same
//! configuration (the floor of the normalisation). Per task variant,
//! learner, algorithm and seed: a student trained for the same budget with
//! `TrainConfig::defaults`, the learner switched by `set_learner`, and for
//! teacher-first algorithms that seed's teacher.
//!
//! Every finished run is cached as JSON under `OUT_DIR/runs/` (teachers'
//! checkpoints under `target/normalised-teachers/`, needed only to train a
//! teacher-first student that is not cached yet), so the grid spans
//! sittings; the report is always written over the whole grid from the
//! cache, naming every cell it lacks.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fmt::Write as _;
use std::ops::Range;
use std::path::{Path, PathBuf};

use gpo_report::plot::{self, Series};
use gpo_report::stats::Summary;
use gpo_train::algo::{Algo, Role};
use gpo_train::config::{Learner, TrainConfig};
use gpo_train::env::physics::{self, Level};
use gpo_train::eval::evaluate;
use gpo_train::trainer::Trainer;
use support::cache::{Cache, Run, EVAL_EPISODES};

mod support;

/// The six rapier tasks, in listing order.
fn tasks() -> [&'static str; 6] {
    physics::infos().map(|i| i.name)
}
/// The partially observed variants, by σ: velocities removed, then noise on the rest.
const VARIANTS: [Level; 2] = [Level::Stateless, Level::Hard];
/// The paper's learner (the current observation) and the deployable one.
const LEARNERS: [Learner; 2] = [Learner::Mlp, Learner::History];
/// The history learner's window: enough to difference out velocities.
const HISTORY: usize = 4;
const ALGOS: [Algo; 6] = [
    Algo::Ppo,
    Algo::PpoAsym,
    Algo::GpoClip,
    Algo::GpoPenalty,
    Algo::Advisor,
    Algo::Dagger,
];
/// In-training evaluations every this many iterations: students need only
/// their final return, and evaluation episodes cost as much as training ones.
const STUDENT_EVAL_EVERY: u64 = 25;

/// Env steps of every run on `base` (teacher and students alike): where a
/// 3·10⁶-step `ppo` run on the full observation (seed 0, 2026-12-17) had
/// flattened: cartpole 500 from 2.7·10⁵, inverted-double-pendulum ≈ 9300
/// from 4·10⁵, hopper ≈ 1000 and walker2d ≈ 1000 (noisy, no gain after
/// 6·10⁵), swimmer 290 at 6·10⁵ and 305 at 3·10⁶, reacher −7.3 at 10⁶ and
/// −6.0 at 3·10⁶ (hence its longer budget).
fn budget(base: &str) -> u64 {
    match base {
        "reacher" => 1_500_000,
        _ => 1_000_000,
    }
}

fn cache(out: &Path) -> Cache {
    Cache::new(out.join("runs"))
}

fn teacher_ckpt(base: &str, seed: u64) -> PathBuf {
    PathBuf::from("target/normalised-teachers")
        .join(base)
        .join(format!("seed-{seed}"))
        .join("checkpoint.json")
}

/// `ppo` on the full observation of `base`, the normaliser's top.
fn teacher(out: &Path, base: &str, seed: u64, need_ckpt: bool) -> Run {
    let mut cfg = TrainConfig::defaults(base, Algo::Ppo);
    cfg.seed = seed;
    cfg.total_steps = budget(base);
    let c = cache(out);
    if !need_ckpt {
        if let Some(r) = c.get(base, "teacher", seed) {
            return r;
        }
    }
    // Always kept: a teacher-first student trained later needs it.
    c.train(cfg, "teacher", Some(&teacher_ckpt(base, seed)))
}

/// The untrained policy of the teacher's configuration, the normaliser's floor.
fn untrained(out: &Path, base: &str, seed: u64) -> Run {
    let c = cache(out);
    if let Some(r) = c.get(base, "untrained", seed) {
        return r;
    }
    let mut cfg = TrainConfig::defaults(base, Algo::Ppo);
    cfg.seed = seed;
    let t = Trainer::new(cfg).unwrap();
    let eval = |deterministic| {
        evaluate(
            &t.agent,
            t.cfg.task_ref(),
            Role::Learner,
            EVAL_EPISODES,
            1_000 + seed,
            deterministic,
        )
        .map(|r| r.mean)
    };
    let run = Run {
        task: base.to_owned(),
        label: "untrained".to_owned(),
        seed,
        learner: eval(false).unwrap(),
        deployed: eval(true),
        guider: None,
        curve: vec![],
        kl: vec![],
        steps: 0,
        seconds: 0.0,
    };
    c.put(&run);
    run
}

fn label(learner: Learner, algo: Algo) -> String {
    format!("{}/{}", learner.name(), algo.name())
}

fn student(out: &Path, task: &str, learner: Learner, algo: Algo, seed: u64) -> Run {
    let key = label(learner, algo);
    if let Some(r) = cache(out).get(task, &key, seed) {
        return r;
    }
    let (base, _) = Level::split(task);
    let mut cfg = TrainConfig::defaults(task, algo);
    cfg.seed = seed;
    cfg.total_steps = budget(base);
    cfg.eval_every = STUDENT_EVAL_EVERY;
    // Always set: a partially observed task may default to either learner
    // (`gpo_train::config::history_by_default`).
    cfg.set_learner(learner, (learner == Learner::History).then_some(HISTORY));
    if algo.needs_teacher() {
        teacher(out, base, seed, true);
        cfg.teacher = Some(teacher_ckpt(base, seed));
    }
    cache(out).train(cfg, &key, None)
}

/// One `ITEM` of the command line.
struct Item {
    task: String,
    learners: Vec<Learner>,
    seeds: Range<u64>,
}

fn parse_item(s: &str, seeds: u64) -> Item {
    let (head, range) = match s.split_once(':') {
        Some((h, r)) => {
            let (a, b) = r.split_once("..").expect("seeds as A..B");
            (h, a.parse().unwrap()..b.parse().unwrap())
        }
        None => (s, 0..seeds),
    };
    let (task, learners) = match head.split_once('/') {
        Some((t, l)) => (
            t,
            vec![*LEARNERS
                .iter()
                .find(|x| x.name() == l)
                .expect("learner mlp or history")],
        ),
        None => (head, LEARNERS.to_vec()),
    };
    Item {
        task: task.to_owned(),
        learners,
        seeds: range,
    }
}

/// Every task variant of the grid, in table order.
fn grid_tasks() -> Vec<String> {
    tasks()
        .iter()
        .flat_map(|b| VARIANTS.iter().map(move |l| format!("{b}{}", l.suffix())))
        .collect()
}

/// The normalisation of one base task: `(R − floor) / (top − floor)`.
struct Norm {
    floor: Summary,
    top: Summary,
    /// The teachers' curves, for the plateau figure.
    curves: Vec<Vec<(f64, f64)>>,
}

impl Norm {
    fn of(&self, r: f64) -> f64 {
        (r - self.floor.mean) / (self.top.mean - self.floor.mean)
    }
}

fn norms(out: &Path, seeds: u64) -> Vec<(String, Option<Norm>)> {
    let c = cache(out);
    tasks()
        .iter()
        .map(|&b| {
            let tops: Vec<Run> = (0..seeds).filter_map(|s| c.get(b, "teacher", s)).collect();
            let floors: Vec<f64> = (0..seeds)
                .filter_map(|s| c.get(b, "untrained", s))
                .map(|r| r.learner)
                .collect();
            let n = (!tops.is_empty() && !floors.is_empty()).then(|| Norm {
                floor: Summary::of(&floors),
                top: Summary::of(&tops.iter().map(|r| r.learner).collect::<Vec<_>>()),
                curves: tops.iter().map(|r| r.curve.clone()).collect(),
            });
            (b.to_owned(), n)
        })
        .collect()
}

/// `"m ± h"` with the 95 % t-interval's half-width, and `n` when short of `seeds`.
fn ci_cell(v: &[f64], digits: usize, seeds: u64) -> String {
    if v.is_empty() {
        return "—".to_owned();
    }
    let s = Summary::of(v);
    let short = if (v.len() as u64) < seeds {
        format!(" (n={})", v.len())
    } else {
        String::new()
    };
    match s.ci95 {
        Some(h) => format!("{:.digits$} ± {:.digits$}{short}", s.mean, h),
        None => format!("{:.digits$}{short}", s.mean),
    }
}

/// Mean of the teacher's curves over the fraction `[a, b)` of training.
fn window_mean(curves: &[Vec<(f64, f64)>], steps: f64, a: f64, b: f64) -> f64 {
    let v: Vec<f64> = curves
        .iter()
        .flat_map(|c| c.iter())
        .filter(|(s, _)| *s >= a * steps && *s < b * steps)
        .map(|(_, r)| *r)
        .collect();
    v.iter().sum::<f64>() / v.len() as f64
}

fn report(out: &Path, seeds: u64, given: &str) {
    let c = cache(out);
    let norms = norms(out, seeds);
    let mut md = String::new();
    writeln!(
        md,
        "# Teacher-normalised continuous control under partial observability (rapier2d)\n"
    )
    .unwrap();
    writeln!(
        md,
        "The paper's Brax comparison redone on the six rapier tasks. Each run's learner is evaluated on \
         {EVAL_EPISODES} sampled episodes at the end of training; its **normalised return** is \
         `(R − R₀) / (R_T − R₀)`, where `R_T` is the mean return of the full-observation teacher (`ppo` on \
         the task without its suffix, trained for the same budget) and `R₀` that of the same configuration \
         untrained: 0 is a random policy, 1 the teacher. (The paper divides by `R_T` alone; with `R₀` \
         the score stays meaningful on tasks whose returns are negative, such as reacher.) \
         `-stateless`: velocities removed from the learner's view (σ = 0); `-hard`: also Gaussian noise σ \
         0.3 on the rest. The guider and the privileged critic see the full noiseless state. Cells are mean \
         ± the 95 % t-interval's half-width (sample sd, n − 1) over {seeds} seeds; `n=` marks a cell with \
         fewer.\n\n\
         Learners: **mlp**, the paper's setting (a feed-forward network on the current observation); \
         **history**, the deployable one (a feed-forward network on the last {HISTORY} observations, \
         exported with its window). Algorithms: `ppo`, `ppo-asym`, `gpo-clip`, `gpo-penalty` (co-training \
         or none), `advisor` and `dagger` (teacher-first: they also spent the teacher's budget). \
         Hyperparameters: `TrainConfig::defaults` of each task (`gpo config --task T --algo A \
         --print-default`), the budget below, `set_learner(history, {HISTORY})` for history rows.\n\n\
         Regenerate: `cargo run --release --example normalised{given}` (runs cached in `{}`; delete a \
         file to re-run that run).\n",
        c.root.display()
    )
    .unwrap();

    // How much of the grid the cache holds, so a partial report says so.
    let total = tasks().len() * VARIANTS.len() * LEARNERS.len() * ALGOS.len() * seeds as usize;
    let done = grid_tasks()
        .iter()
        .flat_map(|t| {
            LEARNERS
                .iter()
                .flat_map(move |&l| ALGOS.iter().map(move |&a| (t.clone(), label(l, a))))
        })
        .map(|(t, l)| (0..seeds).filter(|&s| c.get(&t, &l, s).is_some()).count())
        .sum::<usize>();
    writeln!(
        md,
        "**Progress:** {done} of the grid's {total} student runs are cached{}.\n",
        if done < total {
            "; cells with fewer than the stated seeds say `n=`, and averages over tasks need every task"
        } else {
            ""
        }
    )
    .unwrap();

    // Teachers and floors.
    writeln!(md, "## Normalisers\n").unwrap();
    writeln!(
        md,
        "| task | budget (env steps) | R₀ untrained | R_T teacher | teacher, 60–80 % of training | teacher, 80–100 % |"
    )
    .unwrap();
    writeln!(md, "|---|---|---|---|---|---|").unwrap();
    for (b, n) in &norms {
        match n {
            Some(n) => {
                let steps = budget(b) as f64;
                writeln!(
                    md,
                    "| `{b}` | {} | {:.1} | {} | {:.1} | {:.1} |",
                    budget(b),
                    n.floor.mean,
                    ci_cell(
                        &(0..seeds)
                            .filter_map(|s| c.get(b, "teacher", s))
                            .map(|r| r.learner)
                            .collect::<Vec<_>>(),
                        1,
                        seeds
                    ),
                    window_mean(&n.curves, steps, 0.6, 0.8),
                    window_mean(&n.curves, steps, 0.8, 1.01),
                )
                .unwrap();
            }
            None => writeln!(md, "| `{b}` | {} | — | — | — | — |", budget(b)).unwrap(),
        }
    }
    writeln!(
        md,
        "\nThe last two columns are the teachers' in-training evaluations (16 episodes each, every 10 \
         iterations, all seeds) over the last two fifths of training: where they agree, the teacher had \
         plateaued at this budget.\n\n![teachers](teachers.svg)\n"
    )
    .unwrap();
    let teacher_series: Vec<Series> = norms
        .iter()
        .filter_map(|(b, n)| {
            let n = n.as_ref()?;
            let curves: Vec<&[(f64, f64)]> = n.curves.iter().map(Vec::as_slice).collect();
            let mut s = plot::mean_series(b, &curves);
            // Normalised so that every task fits one axis.
            let f = |v: f64| n.of(v);
            s.points = s.points.iter().map(|&(x, y)| (x, f(y))).collect();
            s.band = s.band.map(|band| {
                band.iter()
                    .map(|h| h / (n.top.mean - n.floor.mean))
                    .collect()
            });
            Some(s)
        })
        .collect();
    if !teacher_series.is_empty() {
        plot::chart(
            &out.join("teachers.svg"),
            "Full-observation teachers (ppo): normalised return during training (mean ± sd)",
            ("environment steps", "(R − R₀) / (R_T − R₀)"),
            &teacher_series,
        )
        .unwrap();
    }

    // Averages over tasks, the paper's figure.
    writeln!(md, "## Averaged over the six tasks\n").unwrap();
    writeln!(
        md,
        "Per seed, the mean over tasks of the normalised learner return; then mean ± 95 % interval over \
         the seeds that have every task. Columns by σ (`-stateless` σ 0, `-hard` σ 0.3).\n"
    )
    .unwrap();
    let norm_of = |base: &str| {
        norms
            .iter()
            .find(|(b, _)| b == base)
            .and_then(|(_, n)| n.as_ref())
    };
    // Per-seed task-averages of (learner, level, algo), sampled or deployed.
    let averaged = |learner: Learner, level: Level, algo: Algo, deployed: bool| -> Vec<f64> {
        (0..seeds)
            .filter_map(|s| {
                let v: Option<Vec<f64>> = tasks()
                    .iter()
                    .map(|b| {
                        let n = norm_of(b)?;
                        let r =
                            c.get(&format!("{b}{}", level.suffix()), &label(learner, algo), s)?;
                        let ret = if deployed { r.deployed? } else { r.learner };
                        Some(n.of(ret))
                    })
                    .collect();
                v.map(|v| v.iter().sum::<f64>() / v.len() as f64)
            })
            .collect()
    };
    let mut head = String::from("| learner | algorithm |");
    let mut rule = String::from("|---|---|");
    for level in VARIANTS {
        write!(
            head,
            " σ {} sampled | σ {} deployed |",
            level.noise(),
            level.noise()
        )
        .unwrap();
        rule.push_str("---|---|");
    }
    writeln!(md, "{head}\n{rule}").unwrap();
    for learner in LEARNERS {
        for algo in ALGOS {
            let mut row = format!("| {} | `{}` |", learner.name(), algo.name());
            for level in VARIANTS {
                write!(
                    row,
                    " {} | {} |",
                    ci_cell(&averaged(learner, level, algo, false), 2, seeds),
                    ci_cell(&averaged(learner, level, algo, true), 2, seeds)
                )
                .unwrap();
            }
            writeln!(md, "{row}").unwrap();
        }
    }
    for learner in LEARNERS {
        let name = learner.name();
        writeln!(md, "\n![{name} learner](normalised-{name}.svg)").unwrap();
        let series: Vec<Series> = ALGOS
            .iter()
            .map(|&algo| {
                let (mut points, mut band) = (vec![], vec![]);
                for level in VARIANTS {
                    let s = Summary::of(&averaged(learner, level, algo, false));
                    if s.n > 0 {
                        points.push((level.noise(), s.mean));
                        band.push(s.ci95.unwrap_or(0.0));
                    }
                }
                Series {
                    label: algo.name().to_owned(),
                    points,
                    band: Some(band),
                }
            })
            .collect();
        plot::chart(
            &out.join(format!("normalised-{name}.svg")),
            &format!("{name} learner: normalised return averaged over tasks (mean ± 95 % CI)"),
            ("observation noise σ", "(R − R₀) / (R_T − R₀)"),
            &series,
        )
        .unwrap();
    }
    writeln!(md).unwrap();

    // Per task.
    for b in tasks() {
        writeln!(md, "## `{b}`\n").unwrap();
        writeln!(
            md,
            "Learner return (sampled), then normalised in brackets; the guider's return for GPO rows \
             (the teacher's for teacher-first rows) after the slash. {} env steps per run.\n",
            budget(b)
        )
        .unwrap();
        let mut head = String::from("| algorithm |");
        let mut rule = String::from("|---|");
        for level in VARIANTS {
            for learner in LEARNERS {
                write!(head, " `{b}{}` {} |", level.suffix(), learner.name()).unwrap();
                rule.push_str("---|");
            }
        }
        writeln!(md, "{head}\n{rule}").unwrap();
        for algo in ALGOS {
            let mut row = format!("| `{}` |", algo.name());
            for level in VARIANTS {
                for learner in LEARNERS {
                    let task = format!("{b}{}", level.suffix());
                    let runs: Vec<Run> = (0..seeds)
                        .filter_map(|s| c.get(&task, &label(learner, algo), s))
                        .collect();
                    let l: Vec<f64> = runs.iter().map(|r| r.learner).collect();
                    let normed = match norm_of(b) {
                        Some(n) if !l.is_empty() => {
                            let v: Vec<f64> = l.iter().map(|&r| n.of(r)).collect();
                            format!(" ({:.2})", Summary::of(&v).mean)
                        }
                        _ => String::new(),
                    };
                    let g: Vec<f64> = runs.iter().filter_map(|r| r.guider).collect();
                    let guider = if g.is_empty() {
                        String::new()
                    } else {
                        format!(" / {:.1}", Summary::of(&g).mean)
                    };
                    write!(row, " {}{normed}{guider} |", ci_cell(&l, 1, seeds)).unwrap();
                }
            }
            writeln!(md, "{row}").unwrap();
        }
        writeln!(md).unwrap();
    }
    std::fs::write(out.join("normalised.md"), &md).unwrap();
    print!("{md}");
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seeds: u64 = args.first().map_or(5, |s| s.parse().unwrap());
    let out = PathBuf::from(
        args.get(1)
            .map_or("docs/results/normalised", String::as_str),
    );
    let items: Vec<Item> = if args.len() > 2 {
        args[2..].iter().map(|s| parse_item(s, seeds)).collect()
    } else {
        grid_tasks().iter().map(|t| parse_item(t, seeds)).collect()
    };
    std::fs::create_dir_all(&out).unwrap();
    for item in &items {
        let (base, _) = Level::split(&item.task);
        for seed in item.seeds.clone() {
            teacher(&out, base, seed, false);
            untrained(&out, base, seed);
        }
        for &learner in &item.learners {
            for algo in ALGOS {
                for seed in item.seeds.clone() {
                    student(&out, &item.task, learner, algo, seed);
                }
            }
        }
    }
    let given = if args.is_empty() {
        String::new()
    } else if args.len() <= 2 {
        format!(" -- {}", args.join(" "))
    } else {
        // A partial invocation regenerates only part; the report covers the grid.
        format!(" -- {seeds} {}", out.display())
    };
    report(&out, seeds, &given);
}
