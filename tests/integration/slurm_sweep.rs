//! `gpo sweep`'s Slurm array on a real one-node Slurm cluster: the array runs, a run preempted with `scancel --full -s TERM` resumes on resubmission to the uninterrupted run's checkpoint, the script's `--signal=B:TERM@120` reaches gpo, and `gpo report` merges the runs.
//!
//! Needs `sbatch`, `squeue`, `scancel` and a cluster that takes jobs
//! (`.ci/slurm-up` starts one as root). Without one the test says so and
//! passes, unless `GPO_REQUIRE_SLURM` is set, as CI sets it.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::Value;
use support::gpo;

/// 200 iterations of TigerDoor's 1024-step batch: long enough (seconds) to
/// be preempted mid-run, short enough to finish quickly.
const STEPS: u64 = 204_800;

fn run(cmd: &str, args: &[&str]) -> (bool, String) {
    match Command::new(cmd).args(args).output() {
        Ok(o) => (
            o.status.success(),
            String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr),
        ),
        Err(e) => (false, format!("{cmd}: {e}")),
    }
}

/// Whether a Slurm cluster here takes jobs.
fn slurm_available() -> bool {
    let (ok, out) = run("sinfo", &["-h", "-o", "%t"]);
    let up = ok
        && out
            .lines()
            .any(|l| ["idle", "mix", "alloc"].contains(&l.trim()));
    if !up {
        assert!(
            std::env::var_os("GPO_REQUIRE_SLURM").is_none(),
            "GPO_REQUIRE_SLURM is set but no Slurm cluster takes jobs (run .ci/slurm-up as root): {out}"
        );
        eprintln!("skipped: no Slurm cluster here (.ci/slurm-up starts one): {out}");
    }
    up
}

/// Cancels the jobs it holds when the test ends, passed or failed, so that
/// no job outlives the test's directory.
struct Jobs(Vec<String>);

impl Drop for Jobs {
    fn drop(&mut self) {
        for id in &self.0 {
            let _ = run("scancel", &[id]);
        }
    }
}

impl Jobs {
    fn sbatch(&mut self, args: &[&str]) -> String {
        let (ok, out) = run("sbatch", &[&["--parsable"], args].concat());
        assert!(ok, "sbatch {args:?}: {out}");
        let id = out.trim().split(';').next().unwrap().to_owned();
        self.0.push(id.clone());
        id
    }
}

/// Waits until no job of `id` (an array's every task) is pending or running.
fn wait_done(id: &str, limit: Duration) -> Duration {
    let start = Instant::now();
    loop {
        let (ok, out) = run("squeue", &["-h", "-j", id, "-o", "%i %T"]);
        if ok && out.trim().is_empty() {
            return start.elapsed();
        }
        assert!(
            start.elapsed() < limit,
            "job {id} still queued after {limit:?}: {out}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |s| s.lines().count())
}

/// The log files of array `id` (`%A_%a.out`), concatenated.
fn logs(out: &Path, id: &str) -> String {
    let mut text = String::new();
    for e in std::fs::read_dir(out.join("logs")).unwrap() {
        let p = e.unwrap().path();
        if p.file_name().unwrap().to_string_lossy().starts_with(id) {
            text += &std::fs::read_to_string(&p).unwrap();
        }
    }
    text
}

fn sweep(dir: &Path, name: &str, grid: &str) -> (std::path::PathBuf, Value) {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, grid).unwrap();
    let (code, _, err) = gpo(&["sweep", "--grid", path.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let out = dir.join(name);
    let sweep: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    (out, sweep)
}

#[test]
fn slurm_array_resumes_preempted_runs_bit_exactly_and_report_merges_them() {
    if !slurm_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let mut submitted = Jobs(Vec::new());

    // The time-limit path: with a two-minute limit the script's 120 s warning
    // is due at once, and Slurm's timer sends `B:TERM` within about a minute
    // (its resolution); the run is far too long to finish first. gpo, the
    // batch shell, must checkpoint and stop before the limit kills it.
    let (limit_out, _) = sweep(
        dir.path(),
        "limit",
        "out = \"limit\"\ntasks = [\"tigerdoor\"]\nalgos = [\"ppo\"]\nseeds = 1\nsteps = 100000000\n\n[slurm]\ntime = \"00:02:00\"\ncpus_per_task = 1\n",
    );
    let limit_job = submitted.sbatch(&[limit_out.join("slurm.sh").to_str().unwrap()]);

    // The array: 2 algorithms × 2 seeds, one CPU each.
    let (out, grid) = sweep(
        dir.path(),
        "array",
        &format!("out = \"array\"\ntasks = [\"tigerdoor\"]\nalgos = [\"ppo\", \"gpo-clip\"]\nseeds = 2\nsteps = {STEPS}\n\n[slurm]\ntime = \"00:10:00\"\ncpus_per_task = 1\n"),
    );
    let slurm = std::fs::read_to_string(out.join("slurm.sh")).unwrap();
    assert!(slurm.contains("#SBATCH --signal=B:TERM@120"), "{slurm}");
    let jobs = grid["jobs"].as_array().unwrap();
    assert_eq!(jobs.len(), 4);
    let first = Path::new(jobs[0]["dir"].as_str().unwrap()).to_path_buf();
    let array = submitted.sbatch(&[out.join("slurm.sh").to_str().unwrap()]);

    // Preempt index 0 by hand once it has logged a few iterations.
    let start = Instant::now();
    while lines(&first.join("metrics.jsonl")) < 3 {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "{array}_0 made no progress: {}",
            logs(&out, &array)
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // scancel's exit code is not the signal's fate (here it was sometimes
    // non-zero for a signal that was delivered): the log says what happened.
    let (_, msg) = run("scancel", &["--full", "-s", "TERM", &format!("{array}_0")]);
    wait_done(&array, Duration::from_secs(300));
    let log = logs(&out, &format!("{array}_0"));
    assert!(
        log.contains("checkpoint written") && log.contains("gpo train --resume"),
        "the preempted run did not checkpoint (scancel said {msg:?}):\n{log}"
    );
    assert!(
        !first.join("summary.json").exists(),
        "the preempted run finished anyway ({} iterations logged): preempt earlier",
        lines(&first.join("metrics.jsonl"))
    );
    let done_before = lines(&first.join("metrics.jsonl"));
    assert!(
        done_before < 200,
        "{done_before} iterations before the signal"
    );
    for j in &jobs[1..] {
        let d = Path::new(j["dir"].as_str().unwrap());
        assert!(
            d.join("summary.json").is_file(),
            "{}: {}",
            d.display(),
            logs(&out, &array)
        );
    }

    // Resubmitting the array's index 0 continues the run from its checkpoint.
    let again = submitted.sbatch(&["--array=0", out.join("slurm.sh").to_str().unwrap()]);
    wait_done(&again, Duration::from_secs(300));
    assert!(
        first.join("summary.json").is_file(),
        "{}",
        logs(&out, &again)
    );
    // Every iteration once, in order, across the preemption.
    let iterations = support::metrics_iterations(&first.join("metrics.jsonl"));
    assert_eq!(iterations, (1..=200).collect::<Vec<_>>());

    // The same job line, uninterrupted, into another directory.
    let reference = dir.path().join("reference");
    let line = jobs[0]["command"]
        .as_str()
        .unwrap()
        .replace(first.to_str().unwrap(), reference.to_str().unwrap());
    let (ok, msg) = run("bash", &["-c", &line]);
    assert!(ok, "{line}: {msg}");
    assert!(
        std::fs::read(first.join("checkpoint.json")).unwrap()
            == std::fs::read(reference.join("checkpoint.json")).unwrap(),
        "the preempted and resumed run's final checkpoint differs from the uninterrupted one"
    );

    let (code, stdout, err) = gpo(&["report", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("4 finished runs in 2 groups"), "{stdout}");

    // The time-limit run: stopped by gpo's own checkpoint on SIGTERM, before
    // the limit (120 s) would have ended it.
    let took = wait_done(&limit_job, Duration::from_secs(200));
    let log = logs(&limit_out, &limit_job);
    eprintln!("the time-limit run ended {took:?} after the array's checks");
    assert!(
        log.contains("checkpoint written") && !log.contains("DUE TO TIME LIMIT"),
        "--signal=B:TERM did not reach gpo ({took:?}):\n{log}"
    );
}
