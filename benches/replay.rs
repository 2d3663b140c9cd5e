//! Replay throughput next to the raw mcap reader, in one process: `cargo bench --bench replay`.
//!
//! A 200 000-step log of the cartpole-hard fixture controller (JSON or binary
//! messages, zstd chunks) is read by (1) mcap's `MessageStream` at its
//! defaults, which checks nothing, (2) our CRC-verifying container scan, (3)
//! our log reader (scan + message decoding + checks against the metadata),
//! and (4) a full replay through the interpreter. Rounds are interleaved and
//! the best of five is reported, with each figure as a ratio to (1).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::hint::black_box;
use std::time::Instant;

use gpo_export::interp::Interpreter;
use gpo_export::model::Model;
use gpo_verify::log::container::{scan, ReadOptions};
use gpo_verify::log::{read_log_bytes, Encoding, LogWriter, Step, WriterOptions};
use gpo_verify::replay::{replay, InterpreterController, Tolerance};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const STEPS: u64 = 200_000;

fn make_log(model: &Model, encoding: Encoding, dir: &std::path::Path) -> Vec<u8> {
    let mut interp = Interpreter::new(model).expect("model");
    let meta = gpo_verify::log::LogMeta {
        model_sha256: model.sha256().expect("sha"),
        task: "cartpole-hard".into(),
        seed: 0,
        obs_dim: model.obs_dim,
        action_dim: 1,
        state_dim: Some(4),
        action: gpo_verify::log::ActionKind::Continuous,
        reference: gpo_verify::log::Reference::BitExact,
        driving: gpo_verify::log::Driving::Deterministic,
        dt: 0.02,
        writer: "bench".into(),
        source: "bench".into(),
    };
    let path = dir.join(format!("{encoding:?}.mcap"));
    let opts = WriterOptions {
        encoding,
        overwrite: true,
        ..WriterOptions::default()
    };
    let mut w = LogWriter::create(&path, &meta, opts).expect("create");
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for i in 0..STEPS {
        let obs: Vec<f32> = (0..model.obs_dim)
            .map(|_| rng.gen_range(-1.0..1.0))
            .collect();
        let action = interp.act(&obs).expect("act").to_vec();
        w.write(&Step {
            log_time: i * 20_000_000,
            episode: i / 500,
            step: i % 500,
            obs,
            action,
            applied: None,
            state: Some((0..4).map(|_| rng.gen_range(-1.0..1.0)).collect()),
            reward: Some(1.0),
            done: Some(i % 500 == 499),
        })
        .expect("write");
    }
    w.finish().expect("finish");
    std::fs::read(&path).expect("read")
}

fn best<F: FnMut() -> usize>(f: &mut F) -> (f64, usize) {
    let t = Instant::now();
    let n = f();
    (t.elapsed().as_secs_f64(), n)
}

fn main() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let model =
        Model::load(&root.join("fixtures/logs/cartpole-hard/model.json")).expect("fixture model");
    let dir = tempfile::tempdir().expect("tempdir");
    for encoding in [Encoding::Json, Encoding::Binary] {
        let bytes = make_log(&model, encoding, dir.path());
        let path = std::path::Path::new("bench.mcap");
        let mut raw = || {
            mcap::MessageStream::new(&bytes)
                .expect("stream")
                .map(|m| black_box(m.expect("message").data.len()))
                .sum::<usize>()
        };
        let mut ours_scan = || scan(&bytes, ReadOptions::default()).records.len();
        let mut ours_read = || {
            read_log_bytes(&bytes, path, ReadOptions::default())
                .steps
                .len()
        };
        let mut full = || {
            let p = read_log_bytes(&bytes, path, ReadOptions::default());
            let mut ctrl = InterpreterController::new(&model, "fixture").expect("ctrl");
            let r = replay(&p.steps, None, &mut ctrl, Tolerance::Exact).expect("replay");
            assert!(r.passed);
            r.steps
        };
        let mut times = [f64::INFINITY; 4];
        for _ in 0..5 {
            for (k, f) in [
                &mut raw as &mut dyn FnMut() -> usize,
                &mut ours_scan,
                &mut ours_read,
                &mut full,
            ]
            .into_iter()
            .enumerate()
            {
                let (t, _) = best(&mut || f());
                times[k] = times[k].min(t);
            }
        }
        let rate = |t: f64| STEPS as f64 / t;
        println!(
            "{encoding:?} log, {} steps, {:.1} MB:",
            STEPS,
            bytes.len() as f64 / 1e6
        );
        for (name, t) in [
            ("mcap MessageStream (no checks)", times[0]),
            ("our scan (CRCs verified)", times[1]),
            ("our log reader (+ decode, checks)", times[2]),
            ("replay through the interpreter", times[3]),
        ] {
            println!(
                "  {name:<36} {:>10.0} steps/s   {:.2}× the raw reader's time",
                rate(t),
                t / times[0]
            );
        }
    }
}
