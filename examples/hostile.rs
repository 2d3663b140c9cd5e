//! Regenerates `docs/results/hostile/`: a mutation campaign against every reader of untrusted bytes, through the `gpo` binary as a user runs it.
//!
//! `cargo build --release && cargo run --release --example hostile [-- N [SEED]]`
//! (defaults: 300 mutants per reader, seed 1; `GPO_BIN` runs another build,
//! `GPO_HOSTILE_OUT` writes its table elsewhere). Each reader's inputs are a
//! valid fixture mutated by one of: a truncation, 1–8 bit flips, a random
//! byte burst, a 4- or 8-byte window set to a huge length (`0xFFFFFFF0…`),
//! a duplicated or deleted span, or (text formats) a number replaced by
//! `0`, `-1`, `1e308`, `nan`, `inf` or `9223372036854775807`. Every mutant is
//! run under a 512 MiB address-space limit and a 60 s timeout, through
//! `/usr/bin/time` (peak RSS); the table counts
//! exit 0 / 1 / 2 / 3, panics (a `panicked at` message or exit 101), aborts
//! (killed by a signal), timeouts, and the largest peak RSS. Anything but
//! exits 0–3 without a panic is a defect.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One reader: its name, the valid input, whether it is text, and the
/// command line (`{}` is the mutant's path, `{out}` a scratch output).
struct Reader {
    name: &'static str,
    input: &'static str,
    text: bool,
    args: &'static [&'static str],
}

const READERS: [Reader; 10] = [
    Reader {
        name: "MCAP /gpo/step log (verify replay)",
        input: "fixtures/logs/cartpole-hard/run.mcap",
        text: false,
        args: &[
            "verify",
            "replay",
            "--log",
            "{}",
            "--model",
            "fixtures/logs/cartpole-hard/model.json",
        ],
    },
    Reader {
        name: "MCAP, unchunked, no CRCs (verify replay)",
        input: "fuzz/seeds/mcap_log/good-unchunked.mcap",
        text: false,
        args: &[
            "verify",
            "replay",
            "--log",
            "{}",
            "--model",
            "fixtures/logs/cartpole-hard/model.json",
        ],
    },
    Reader {
        name: "ROS 2 bag (verify replay --obs-topic)",
        input: "fixtures/logs/ros2/policy.mcap",
        text: false,
        args: &[
            "verify",
            "replay",
            "--log",
            "{}",
            "--model",
            "fixtures/golden/mlp/model.json",
            "--obs-topic",
            "/joint_states",
            "--action-topic",
            "/policy/action",
        ],
    },
    Reader {
        name: "model.json (export --model)",
        input: "fixtures/golden/history/model.json",
        text: true,
        args: &["export", "--model", "{}", "--out", "{out}", "--force"],
    },
    Reader {
        name: "checkpoint.json (eval)",
        input: "fuzz/seeds/checkpoint/tigerdoor-train.json",
        text: true,
        args: &["eval", "--checkpoint", "{}", "--episodes", "2"],
    },
    Reader {
        name: "config TOML (config --check)",
        input: "docs/configs/tigerdoor-paper.toml",
        text: true,
        args: &["config", "--check", "{}"],
    },
    Reader {
        name: "spec TOML (verify bounds --spec)",
        input: "fuzz/seeds/spec_toml/property.toml",
        text: true,
        args: &[
            "verify",
            "bounds",
            "--model",
            "fixtures/golden/mlp/model.json",
            "--spec",
            "{}",
        ],
    },
    Reader {
        name: "VNNLIB (verify bounds --vnnlib)",
        input: "fuzz/seeds/vnnlib/box.vnnlib",
        text: true,
        args: &[
            "verify",
            "bounds",
            "--model",
            "fixtures/golden/mlp/model.json",
            "--vnnlib",
            "{}",
        ],
    },
    Reader {
        name: "ONNX (import onnx)",
        input: "fixtures/onnx/mlp_actor.onnx",
        text: false,
        args: &["import", "onnx", "{}", "--out", "{out}", "--force"],
    },
    Reader {
        name: ".nnet (import nnet)",
        input: "fixtures/onnx/small.nnet",
        text: true,
        args: &["import", "nnet", "{}", "--out", "{out}", "--force"],
    },
];

fn mutate(rng: &mut ChaCha8Rng, v: &[u8], text: bool) -> (Vec<u8>, &'static str) {
    let mut m = v.to_vec();
    let n = m.len().max(1);
    let kinds = if text { 8 } else { 7 };
    let kind = match rng.gen_range(0..kinds) {
        0 => {
            m.truncate(rng.gen_range(0..n));
            "truncation"
        }
        1 => {
            for _ in 0..rng.gen_range(1..=8) {
                let i = rng.gen_range(0..n).min(m.len().saturating_sub(1));
                if !m.is_empty() {
                    m[i] ^= 1 << rng.gen_range(0..8);
                }
            }
            "bit flips"
        }
        2 => {
            let at = rng.gen_range(0..n);
            let end = (at + rng.gen_range(1..16)).min(m.len());
            rng.fill(&mut m[at.min(end)..end]);
            "byte burst"
        }
        3 | 4 => {
            let w = if rng.gen_bool(0.5) { 4 } else { 8 };
            if m.len() > w {
                let at = rng.gen_range(0..m.len() - w);
                for (k, b) in m[at..at + w].iter_mut().enumerate() {
                    *b = if k == 0 { 0xF0 } else { 0xFF };
                }
            }
            "huge length"
        }
        5 => {
            let at = rng.gen_range(0..n).min(m.len());
            let end = (at + rng.gen_range(1..4096)).min(m.len());
            let span = m[at..end].to_vec();
            let to = rng.gen_range(0..=m.len());
            for _ in 0..rng.gen_range(1..50) {
                m.splice(to..to, span.iter().copied());
            }
            "duplicated span"
        }
        6 => {
            let at = rng.gen_range(0..n).min(m.len());
            let end = (at + rng.gen_range(1..256)).min(m.len());
            m.drain(at..end);
            "deleted span"
        }
        _ => {
            // A number in the text replaced by an extreme.
            let s = String::from_utf8_lossy(&m).into_owned();
            let starts: Vec<usize> = s
                .char_indices()
                .filter(|(i, c)| {
                    c.is_ascii_digit() && (*i == 0 || !s.as_bytes()[i - 1].is_ascii_digit())
                })
                .map(|(i, _)| i)
                .collect();
            if starts.is_empty() {
                return (m, "number");
            }
            let at = starts[rng.gen_range(0..starts.len())];
            let end = s[at..]
                .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'))
                .map_or(s.len(), |k| at + k);
            let with = [
                "0",
                "-1",
                "1e308",
                "nan",
                "inf",
                "9223372036854775807",
                "1e-320",
            ][rng.gen_range(0..7)];
            m = format!("{}{}{}", &s[..at], with, &s[end..]).into_bytes();
            "number"
        }
    };
    (m, kind)
}

#[derive(Default)]
struct Counts {
    exits: [usize; 4],
    panics: usize,
    aborts: usize,
    timeouts: usize,
    other: usize,
    peak_kib: u64,
    first_defect: Option<String>,
}

/// Address space each run may use (KiB): a normal replay needs under 40
/// MiB, so an allocation that a declared length asks for (not the bytes)
/// aborts here instead of passing unseen because its pages are never touched.
const ADDRESS_SPACE_KIB: u64 = 512 * 1024;

fn run(gpo: &Path, args: &[String]) -> (Option<i32>, bool, u64, bool) {
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v {ADDRESS_SPACE_KIB} && exec /usr/bin/time -f 'GPO-PEAK-KIB %M' \"$@\""
        ))
        .arg("sh")
        .arg(gpo)
        .args(args)
        // glibc reserves 64 MiB of address space per thread arena; two
        // arenas keep that reservation from counting as use.
        .env("MALLOC_ARENA_MAX", "2")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let timed_out = loop {
        if child.try_wait().unwrap().is_some() {
            break false;
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            break true;
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let peak = err
        .lines()
        .find_map(|l| l.strip_prefix("GPO-PEAK-KIB "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(0);
    // /usr/bin/time reports a child killed by a signal as such.
    let signalled = err.contains("Command terminated by signal");
    let code = out.status.code().filter(|_| !signalled);
    (
        code,
        err.contains("panicked at") || code == Some(101),
        peak,
        timed_out,
    )
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args.first().map_or(300, |a| a.parse().expect("N"));
    let seed: u64 = args.get(1).map_or(1, |a| a.parse().expect("SEED"));
    // GPO_BIN runs the campaign against another build (e.g. an older commit's).
    let gpo = std::env::var_os("GPO_BIN")
        .map_or_else(|| PathBuf::from("target/release/gpo"), PathBuf::from);
    assert!(gpo.exists(), "build it first: cargo build --release");
    assert!(
        Path::new("/usr/bin/time").exists(),
        "needs GNU time (apt-get install time)"
    );
    let scratch = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut table = String::new();
    writeln!(table, "| reader | mutants | exit 0 | exit 1 | exit 2 | exit 3 | panics | aborts | timeouts | peak RSS |").unwrap();
    writeln!(table, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|").unwrap();
    let mut defects = Vec::new();
    let started = Instant::now();
    for (ri, r) in READERS.iter().enumerate() {
        let valid = std::fs::read(r.input).unwrap_or_else(|e| panic!("{}: {e}", r.input));
        let ext = Path::new(r.input)
            .extension()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        let mut c = Counts::default();
        // The unmutated input must pass, or the campaign measures nothing.
        let path = scratch.path().join(format!("valid.{ext}"));
        std::fs::write(&path, &valid).unwrap();
        let argv = |path: &Path| -> Vec<String> {
            r.args
                .iter()
                .map(|a| match *a {
                    "{}" => path.display().to_string(),
                    "{out}" => scratch
                        .path()
                        .join(format!("out-{ri}"))
                        .display()
                        .to_string(),
                    a => a.to_string(),
                })
                .collect()
        };
        let (code, ..) = run(&gpo, &argv(&path));
        assert!(
            matches!(code, Some(0 | 1 | 3)),
            "{}: the valid input exits {code:?}",
            r.name
        );
        for i in 0..n {
            let (m, kind) = mutate(&mut rng, &valid, r.text);
            let path = scratch.path().join(format!("mutant.{ext}"));
            std::fs::write(&path, &m).unwrap();
            let (code, panicked, peak, timed_out) = run(&gpo, &argv(&path));
            c.peak_kib = c.peak_kib.max(peak);
            let defect = match (code, panicked, timed_out) {
                (_, _, true) => {
                    c.timeouts += 1;
                    true
                }
                (_, true, _) => {
                    c.panics += 1;
                    true
                }
                (Some(k @ 0..=3), _, _) => {
                    c.exits[k as usize] += 1;
                    false
                }
                (None, _, _) => {
                    c.aborts += 1;
                    true
                }
                (Some(_), _, _) => {
                    c.other += 1;
                    true
                }
            };
            if defect && c.first_defect.is_none() {
                let keep = scratch
                    .path()
                    .join(format!("defect-{}-{i}.{ext}", defects.len()));
                std::fs::write(&keep, &m).unwrap();
                c.first_defect = Some(format!("{} mutant {i} ({kind}): {code:?}", r.name));
                defects.push(c.first_defect.clone().unwrap());
            }
        }
        writeln!(
            table,
            "| {} | {n} | {} | {} | {} | {} | {} | {} | {} | {:.0} MiB |",
            r.name,
            c.exits[0],
            c.exits[1],
            c.exits[2],
            c.exits[3],
            c.panics,
            c.aborts + c.other,
            c.timeouts,
            c.peak_kib as f64 / 1024.0
        )
        .unwrap();
        eprintln!("{} done ({:.0} s)", r.name, started.elapsed().as_secs_f64());
    }
    let mut doc = String::new();
    writeln!(doc, "# Hostile-input campaign: {}\n", gpo.display()).unwrap();
    writeln!(doc, "Regenerate: `cargo build --release && cargo run --release --example hostile -- {n} {seed}` ({:.0} s on this machine).\n", started.elapsed().as_secs_f64()).unwrap();
    writeln!(doc, "Each reader's valid fixture (which itself passes), mutated {n} times (seed {seed}) by a truncation, bit flips, a byte burst, a length field set to 0xFFFFFFF0…, a duplicated or deleted span, or a number replaced by an extreme; each mutant run through the `gpo` command shown in the first column under a 512 MiB address-space limit (`ulimit -v`, `MALLOC_ARENA_MAX=2`), 60 s timeout, peak RSS from GNU time. Exit 0 is success (the mutation left the input valid or harmless), 1 a failed check (a replay mismatch, a violated property), 2 bad input, 3 an unknown certificate; panics, aborts and timeouts are defects.\n").unwrap();
    doc.push_str(&table);
    if defects.is_empty() {
        writeln!(
            doc,
            "\nNo defect: every mutant ended with exit 0–3 and no panic."
        )
        .unwrap();
    } else {
        writeln!(doc, "\nDefects (first per reader):\n").unwrap();
        for d in &defects {
            writeln!(doc, "- {d}").unwrap();
        }
    }
    // GPO_HOSTILE_OUT writes elsewhere (the table of another build).
    let out = std::env::var_os("GPO_HOSTILE_OUT").map_or_else(
        || PathBuf::from("docs/results/hostile/README.md"),
        PathBuf::from,
    );
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).unwrap();
    }
    std::fs::write(&out, &doc).unwrap();
    print!("{doc}");
    if !defects.is_empty() {
        let keep = PathBuf::from("target/hostile-defects");
        std::fs::create_dir_all(&keep).unwrap();
        for e in std::fs::read_dir(scratch.path()).unwrap() {
            let e = e.unwrap();
            if e.file_name().to_string_lossy().starts_with("defect-") {
                std::fs::copy(e.path(), keep.join(e.file_name())).unwrap();
            }
        }
        eprintln!("defect inputs kept in {}", keep.display());
    }
}
