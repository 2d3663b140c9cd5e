//! Regenerates `docs/results/acasxu/`: VNN-COMP 2021's ACAS Xu category (186 instances) answered by `gpo verify bounds --vnnlib`, with the competition's answers and times beside ours.
//!
//! `cargo run --release --example acasxu -- BENCH_DIR [OUT_DIR [TIMEOUT_S [RESULTS_DIR]]]`
//!
//! - `BENCH_DIR`: `benchmarks/acasxu` of `stanleybak/vnncomp2021` (45 ONNX
//!   networks, `prop_1..10.vnnlib`, `acasxu_instances.csv`).
//! - `OUT_DIR`: default `docs/results/acasxu`. Every finished instance is
//!   cached as `OUT_DIR/runs/NET__PROP.json` (delete one to re-run it), so
//!   the table can be built over several sittings.
//! - `TIMEOUT_S`: per instance, default the CSV's (116 s).
//! - `RESULTS_DIR`: `results_csv` of `stanleybak/vnncomp2021_results`, for
//!   α,β-CROWN's and nnenum's answers and times; without it the report has
//!   no reference columns and cannot count wrong answers.
//!
//! Each instance is imported (`gpo import onnx`, identity head) and answered
//! in this process with the default methods (IBP, linear bounds, α-CROWN and
//! the LP at the root, the counterexample search, then batched input-split
//! branch and bound); a `sat` answer's counterexample was re-run on the
//! interpreter. Time is wall time of import plus answer.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use gpo_export::onnx::import::{import_file, ImportOptions};
use gpo_verify::bounds::query::{self, Answer};
use gpo_verify::bounds::{vnnlib, Options};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Run {
    network: String,
    property: String,
    /// `sat`, `unsat` or `unknown`.
    answer: String,
    seconds: f64,
    branches: usize,
    /// Why, for `unknown`.
    reason: Option<String>,
    timeout: f64,
}

/// Another tool's answer and time (s, the competition's wall time including its start-up).
#[derive(Debug, Clone)]
struct Reference {
    answer: String,
    seconds: f64,
}

fn stem(p: &str) -> String {
    Path::new(p)
        .file_stem()
        .map_or(p.to_string(), |s| s.to_string_lossy().into_owned())
}

fn run(bench: &Path, onnx: &str, prop: &str, timeout: f64) -> Run {
    let start = Instant::now();
    let (model, _) = import_file(&bench.join(onnx), &ImportOptions::default())
        .unwrap_or_else(|e| panic!("{onnx}: {e}"));
    let model = vnnlib::model_in_units(&model, None, &bench.join(prop)).unwrap();
    let q = vnnlib::load(&bench.join(prop), &model).unwrap_or_else(|e| panic!("{prop}: {e}"));
    let opts = Options {
        max_branches: usize::MAX,
        time_limit_s: timeout,
        ..Options::default()
    };
    let r = query::check(&model, &q, &opts).unwrap();
    let (answer, reason) = match &r.answer {
        Answer::Sat { .. } => ("sat", None),
        Answer::Unsat { .. } => ("unsat", None),
        Answer::Unknown { reason } => ("unknown", Some(reason.clone())),
    };
    Run {
        network: stem(onnx),
        property: stem(prop),
        answer: answer.into(),
        seconds: start.elapsed().as_secs_f64(),
        branches: r.bab.branches,
        reason,
        timeout,
    }
}

/// `tool → (network, property) → reference`, from VNN-COMP 2021's result CSVs.
fn references(dir: &Path) -> BTreeMap<&'static str, BTreeMap<(String, String), Reference>> {
    let mut out = BTreeMap::new();
    for (tool, file) in [("α,β-CROWN", "a-b-CROWN.csv"), ("nnenum", "nnenum.csv")] {
        let Ok(text) = std::fs::read_to_string(dir.join(file)) else {
            continue;
        };
        let mut m = BTreeMap::new();
        for line in text.lines().filter(|l| l.starts_with("acasxu,")) {
            let f: Vec<&str> = line.split(',').collect();
            if f.len() < 6 {
                continue;
            }
            let answer = match f[4].to_ascii_lowercase().as_str() {
                "unsat" | "holds" => "unsat",
                "sat" | "violated" => "sat",
                _ => "unknown",
            };
            m.insert(
                (stem(f[1]), stem(f[2])),
                Reference {
                    answer: answer.into(),
                    seconds: f[5].parse().unwrap_or(f64::NAN),
                },
            );
        }
        out.insert(tool, m);
    }
    out
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let bench = PathBuf::from(
        args.first()
            .expect("usage: acasxu BENCH_DIR [OUT_DIR [TIMEOUT_S [RESULTS_DIR]]]"),
    );
    let out = PathBuf::from(args.get(1).map_or("docs/results/acasxu", String::as_str));
    let timeout: Option<f64> = args
        .get(2)
        .filter(|t| !t.is_empty())
        .map(|t| t.parse().expect("TIMEOUT_S"));
    let refs = args
        .get(3)
        .map(|d| references(Path::new(d)))
        .unwrap_or_default();
    let runs_dir = out.join("runs");
    std::fs::create_dir_all(&runs_dir).unwrap();
    let csv = std::fs::read_to_string(bench.join("acasxu_instances.csv")).unwrap();
    let mut runs = Vec::new();
    for line in csv.lines().filter(|l| !l.trim().is_empty()) {
        let f: Vec<&str> = line.trim().split(',').collect();
        let (onnx, prop) = (f[0], f[1]);
        let limit = timeout.unwrap_or_else(|| f[2].parse().expect("timeout column"));
        let path = runs_dir.join(format!("{}__{}.json", stem(onnx), stem(prop)));
        let cached: Option<Run> = std::fs::read(&path)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            // An answer found under a shorter limit stands; an unknown is re-run under a longer one.
            .filter(|r: &Run| r.answer != "unknown" || r.timeout >= limit);
        let r = cached.unwrap_or_else(|| {
            let r = run(&bench, onnx, prop, limit);
            std::fs::write(&path, serde_json::to_vec_pretty(&r).unwrap()).unwrap();
            eprintln!(
                "{} {}: {} in {:.2} s ({} branches)",
                r.network, r.property, r.answer, r.seconds, r.branches
            );
            r
        });
        runs.push(r);
    }
    std::fs::write(out.join("acasxu.md"), report(&runs, &refs, timeout)).unwrap();
    eprintln!("wrote {}", out.join("acasxu.md").display());
}

fn report(
    runs: &[Run],
    refs: &BTreeMap<&'static str, BTreeMap<(String, String), Reference>>,
    timeout: Option<f64>,
) -> String {
    let mut s = String::new();
    let solved: Vec<&Run> = runs.iter().filter(|r| r.answer != "unknown").collect();
    let count = |a: &str| runs.iter().filter(|r| r.answer == a).count();
    let key = |r: &Run| (r.network.clone(), r.property.clone());
    // Wrong: our definite answer differs from a reference's definite answer.
    let wrong: Vec<&Run> = runs
        .iter()
        .filter(|r| r.answer != "unknown")
        .filter(|r| {
            refs.values().any(|m| {
                m.get(&key(r))
                    .is_some_and(|x| x.answer != "unknown" && x.answer != r.answer)
            })
        })
        .collect();
    let _ = writeln!(s, "# ACAS Xu (VNN-COMP 2021): 186 instances\n");
    let _ = writeln!(
        s,
        "Networks and properties: `benchmarks/acasxu` of [stanleybak/vnncomp2021](https://github.com/stanleybak/vnncomp2021) (props 1–4 on all 45 networks, 5–10 on one each). Per instance: `gpo import onnx` then the default methods of `gpo verify bounds --vnnlib` in one process on 2 cores, time limit {} per instance; time is import plus answer (wall). A `sat` answer's counterexample was re-run on the interpreter. Reference columns: the competition's published results ([stanleybak/vnncomp2021_results](https://github.com/stanleybak/vnncomp2021_results), `results_csv`), whose times include each tool's start-up (α,β-CROWN's is several seconds of Python and GPU initialisation; the competition ran it on a GPU instance, nnenum on a CPU one).\n",
        timeout.map_or("the CSV's (116 s)".to_string(), |t| format!("{t} s"))
    );
    let _ = writeln!(
        s,
        "Regenerate: `cargo run --release --example acasxu -- BENCH_DIR docs/results/acasxu '' RESULTS_DIR` (runs cached in `docs/results/acasxu/runs`; delete one to re-run it).\n"
    );
    let _ = writeln!(s, "## Summary\n");
    let _ = writeln!(s, "| tool | solved | sat | unsat | unknown | median time of solved (s) | median over all 186, unknown at the limit (s) | wrong |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    let all_times: Vec<f64> = runs
        .iter()
        .map(|r| {
            if r.answer == "unknown" {
                r.timeout
            } else {
                r.seconds
            }
        })
        .collect();
    let _ = writeln!(
        s,
        "| gpo (this run) | {} of {} | {} | {} | {} | {:.2} | {:.2} | {} |",
        solved.len(),
        runs.len(),
        count("sat"),
        count("unsat"),
        count("unknown"),
        median(solved.iter().map(|r| r.seconds).collect()),
        median(all_times),
        if refs.is_empty() {
            "— (no reference)".to_string()
        } else {
            wrong.len().to_string()
        }
    );
    for (tool, m) in refs {
        let mine: Vec<&Reference> = runs.iter().filter_map(|r| m.get(&key(r))).collect();
        let c = |a: &str| mine.iter().filter(|x| x.answer == a).count();
        let solved: Vec<f64> = mine
            .iter()
            .filter(|x| x.answer != "unknown")
            .map(|x| x.seconds)
            .collect();
        let _ = writeln!(
            s,
            "| {tool} (VNN-COMP 2021) | {} of {} | {} | {} | {} | {:.2} | — | — |",
            solved.len(),
            mine.len(),
            c("sat"),
            c("unsat"),
            mine.len() - solved.len(),
            median(solved)
        );
    }
    if !wrong.is_empty() {
        let _ = writeln!(s, "\n**Wrong answers:**");
        for r in &wrong {
            let _ = writeln!(s, "- {} {}: {}", r.network, r.property, r.answer);
        }
    }
    let _ = writeln!(s, "\n## Per property\n");
    let _ = writeln!(
        s,
        "| property | instances | solved | unknown | median time (s) | slowest solved (s) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    let mut props: Vec<String> = runs.iter().map(|r| r.property.clone()).collect();
    props.sort_by_key(|p| p.trim_start_matches("prop_").parse::<u32>().unwrap_or(0));
    props.dedup();
    for p in &props {
        let rs: Vec<&Run> = runs.iter().filter(|r| &r.property == p).collect();
        let ok: Vec<f64> = rs
            .iter()
            .filter(|r| r.answer != "unknown")
            .map(|r| r.seconds)
            .collect();
        let (med, slowest) = if ok.is_empty() {
            ("—".to_string(), "—".to_string())
        } else {
            (
                format!("{:.2}", median(ok.clone())),
                format!("{:.2}", ok.iter().copied().fold(0.0, f64::max)),
            )
        };
        let _ = writeln!(
            s,
            "| {p} | {} | {} | {} | {med} | {slowest} |",
            rs.len(),
            ok.len(),
            rs.len() - ok.len(),
        );
    }
    let _ = writeln!(s, "\n## Every instance\n");
    let mut head = "| network | property | gpo | time (s) | branches |".to_string();
    let mut rule = "|---|---|---|---|---|".to_string();
    for tool in refs.keys() {
        let _ = write!(head, " {tool} | time (s) |");
        rule.push_str("---|---|");
    }
    let _ = writeln!(s, "{head}\n{rule}");
    for r in runs {
        let _ = write!(
            s,
            "| {} | {} | {} | {:.2} | {} |",
            r.network, r.property, r.answer, r.seconds, r.branches
        );
        for m in refs.values() {
            match m.get(&key(r)) {
                Some(x) => {
                    let _ = write!(s, " {} | {:.2} |", x.answer, x.seconds);
                }
                None => s.push_str(" — | — |"),
            }
        }
        s.push('\n');
    }
    s
}
