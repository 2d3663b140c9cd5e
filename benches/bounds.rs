//! Bound tightness and cost per method, in one run: `cargo bench --bench bounds`.
//!
//! Three random networks (the last on two boxes) (He-scaled weights, a box around a random point):
//! a 32→256→256→8 ReLU net (half-width 0.1; IBP, linear bounds, LP), an
//! 8→64→64→2 tanh net (0.1; also LP tightening of the hidden layers) and an
//! 8→64→64→2 ReLU net (0.02, the size issue 24 measures tightness on). For output 0
//! it prints each method's width, its ratio to the widest range of runtime
//! values seen (20 000 samples of the f32 runtime and the points the
//! input-splitting search tried: a lower bound of the exact width, so the
//! ratio bounds the ratio to exact from above), and its time per call
//! (cheap methods repeated for 0.3 s).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::Instant;

use gpo_export::interp::Interpreter;
use gpo_export::model::{ActionHead, Model, Provenance, MODEL_FORMAT, MODEL_VERSION};
use gpo_export::network::Layer;
use gpo_verify::bounds::ibp::Bounds;
use gpo_verify::bounds::lp::LpStats;
use gpo_verify::bounds::net::Net;
use gpo_verify::bounds::net::Segment;
use gpo_verify::bounds::split::{range, RangeBudget};
use gpo_verify::bounds::{bound, certify, Options, Property, Status};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn net(sizes: &[usize], act: &Layer, seed: u64) -> Model {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut layers = Vec::new();
    for (i, w) in sizes.windows(2).enumerate() {
        let s = (2.0 / w[0] as f32).sqrt();
        layers.push(Layer::Dense {
            weight: (0..w[1])
                .map(|_| (0..w[0]).map(|_| rng.gen_range(-1.0f32..1.0) * s).collect())
                .collect(),
            bias: (0..w[1]).map(|_| rng.gen_range(-0.1f32..0.1)).collect(),
        });
        if i + 2 < sizes.len() {
            layers.push(act.clone());
        }
    }
    let a = *sizes.last().unwrap();
    Model {
        format: MODEL_FORMAT.into(),
        version: MODEL_VERSION,
        provenance: Provenance {
            checkpoint_sha256: "0".repeat(64),
            task: "bench".into(),
            algo: "none".into(),
            seed,
            env_steps: 0,
        },
        obs_dim: sizes[0],
        layers,
        head: ActionHead::GaussianMean {
            low: vec![-1e6; a],
            high: vec![1e6; a],
        },
        obs_names: vec![],
        action_names: vec![],
        history: None,
        normalisation: None,
    }
}

fn run(name: &str, model: &Model, tighten: bool, half_width: f64) {
    let d = model.obs_dim;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let centre: Vec<f64> = (0..d).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let region = Bounds {
        lo: centre.iter().map(|c| c - half_width).collect(),
        hi: centre.iter().map(|c| c + half_width).collect(),
    };
    let mut interp = Interpreter::new(model).unwrap();
    let t = Instant::now();
    let (mut mn, mut mx) = (f64::INFINITY, f64::NEG_INFINITY);
    for _ in 0..20_000 {
        let x: Vec<f32> = (0..d)
            .map(|i| rng.gen_range(region.lo[i]..=region.hi[i]) as f32)
            .collect();
        let y = f64::from(interp.head_input(&x).unwrap()[0]);
        mn = mn.min(y);
        mx = mx.max(y);
    }
    let sampled = mx - mn;
    println!(
        "{name}: sampled width {sampled:.4} ({:.2} s for 20 000 samples)",
        t.elapsed().as_secs_f64()
    );
    let net = Net::from_model(model);
    // Input-splitting branch and bound on output 0 first, each end until it
    // is within 0.5 % of the sampled width of a value the runtime gave, or
    // 1 s: the values it saw widen the samples' range, and the widest range
    // of runtime values seen is a lower bound of the exact width, so each
    // method's width over it bounds that method's ratio to exact from above.
    let mut exact_lo = sampled;
    let mut split_line = None;
    if let [Segment::Ops(ops)] = net.segments.as_slice() {
        let t = Instant::now();
        let budget = RangeBudget {
            tol: 0.005 * sampled,
            max_branches: usize::MAX,
            seconds: 1.0,
        };
        let mut c = vec![0.0; model.head.input_dim()];
        c[0] = 1.0;
        let r = range(model, ops, &region, &c, &budget);
        exact_lo = r.seen[1].max(mx) - r.seen[0].min(mn);
        let cw = r.certified[1] - r.certified[0];
        split_line = Some(format!(
            "  {:<16} width {cw:>10.4}  {:>8.4}× exact  {:>10.3} ms  {} regions",
            "input-split bab",
            cw / exact_lo,
            1e3 * t.elapsed().as_secs_f64(),
            r.branches,
        ));
    }
    println!("  (\"× exact\": over {exact_lo:.4}, the widest range of runtime values seen, a lower bound of the exact width)");
    let only = |crown, lp, lp_tighten| Options {
        crown,
        alpha: false,
        lp,
        lp_tighten,
        bab: false,
        attack: false,
        ..Options::default()
    };
    let mut methods = vec![
        ("ibp", only(false, false, false)),
        ("crown", only(true, false, false)),
        (
            "alpha-crown",
            Options {
                alpha: true,
                ..only(false, false, false)
            },
        ),
        ("lp", only(false, true, false)),
    ];
    if tighten {
        methods.push(("lp + tightening", only(false, true, true)));
    }
    let mut crown_range = [0.0f32; 2];
    for (label, opts) in methods {
        // Cheap methods repeat until 0.3 s have passed: the time is per call.
        let t = Instant::now();
        let mut reps = 0u32;
        let (b, stats) = loop {
            let mut stats = LpStats::default();
            let b = bound(&net, &region, 0, &opts, &mut stats);
            reps += 1;
            if t.elapsed().as_secs_f64() > 0.3 {
                break (b, stats);
            }
        };
        let ms = 1e3 * t.elapsed().as_secs_f64() / f64::from(reps);
        let w = match label {
            "ibp" => b.ibp.pre_head,
            "crown" => b.crown.unwrap().pre_head,
            "alpha-crown" => match b.alpha_crown {
                Some(a) => a.pre_head,
                None => {
                    println!("  {label:<16} (no unstable ReLU: nothing to optimise)");
                    continue;
                }
            },
            _ => b.lp.unwrap().unwrap().pre_head,
        };
        let width = w[1] - w[0];
        if label == "crown" {
            crown_range = b.crown.unwrap().action;
        }
        println!(
            "  {label:<16} width {width:>10.4}  {:>8.4}× exact  {ms:>10.3} ms  {} LPs, {} variables, {} constraints",
            width / exact_lo,
            stats.solves,
            stats.variables,
            stats.constraints
        );
    }
    if let Some(line) = split_line {
        println!("{line}");
    }
    // A whole `certify` (search and branch and bound off) of limits 5 %
    // outside the linear bounds' range: IBP does not decide, the linear
    // bounds do, and the LP is never built.
    let pad = 0.05 * (crown_range[1] - crown_range[0]);
    let p = Property {
        name: "limits".into(),
        action: 0,
        low: crown_range[0] - pad,
        high: crown_range[1] + pad,
        obs_low: region.lo.clone(),
        obs_high: region.hi.clone(),
        required: true,
    };
    let opts = Options {
        attack: false,
        bab: false,
        ..Options::default()
    };
    let t = Instant::now();
    let r = certify(model, &p, &opts).unwrap();
    println!(
        "  certify, limits 5 % outside the linear bounds: {} in {:.3} ms ({} LPs)",
        match r.status {
            Status::Certified { by } => format!("certified by {by}"),
            other => format!("{other:?}"),
        },
        1e3 * t.elapsed().as_secs_f64(),
        r.lp.solves
    );
}

fn main() {
    run(
        "32→256→256→8 ReLU",
        &net(&[32, 256, 256, 8], &Layer::Relu, 7),
        false,
        0.1,
    );
    run(
        "8→64→64→2 tanh",
        &net(&[8, 64, 64, 2], &Layer::Tanh, 8),
        true,
        0.1,
    );
    // Issue 24's tightness network: 8-64-64-2 ReLU, box x₀ ± 0.02.
    run(
        "8→64→64→2 ReLU, ±0.02",
        &net(&[8, 64, 64, 2], &Layer::Relu, 9),
        true,
        0.02,
    );
    // The same network on a box five times wider, where many more ReLUs are unstable.
    run(
        "8→64→64→2 ReLU, ±0.1",
        &net(&[8, 64, 64, 2], &Layer::Relu, 9),
        false,
        0.1,
    );
}
