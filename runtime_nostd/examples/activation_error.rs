//! Measures the runtime's activations against the exact functions over every f32 in their non-trivial ranges.
//!
//! `cargo run --release -p gpo-runtime --example activation_error` (about
//! three minutes on 2 cores). Prints, per function, the largest absolute error
//! (and where), the largest step down between neighbouring floats (0 for a
//! monotone function) and the output range; the `*_MAX_ERROR` constants in
//! `src/activation.rs` are these figures rounded up.

use std::thread;

use gpo_runtime::activation::{expm1_neg, sigmoid, tanh};

struct Stats {
    max_err: f64,
    at: f32,
    max_drop: f64,
    lo: f32,
    hi: f32,
}

/// Walks the floats from `a` up to `b` (both finite, `a < b`), in order.
fn scan(a: f32, b: f32, f: fn(f32) -> f32, exact: fn(f64) -> f64) -> Stats {
    let mut s = Stats {
        max_err: 0.0,
        at: a,
        max_drop: 0.0,
        lo: f32::INFINITY,
        hi: f32::NEG_INFINITY,
    };
    let mut prev = f(a);
    let mut x = a;
    loop {
        let y = f(x);
        let e = (f64::from(y) - exact(f64::from(x))).abs();
        if e > s.max_err {
            s.max_err = e;
            s.at = x;
        }
        s.max_drop = s.max_drop.max(f64::from(prev) - f64::from(y));
        s.lo = s.lo.min(y);
        s.hi = s.hi.max(y);
        prev = y;
        if x >= b {
            return s;
        }
        x = next_up(x);
    }
}

fn next_up(x: f32) -> f32 {
    if x == 0.0 {
        return f32::from_bits(1);
    }
    let b = x.to_bits();
    f32::from_bits(if x > 0.0 { b + 1 } else { b - 1 })
}

/// `scan` split over two threads at `mid`.
fn scan2(a: f32, mid: f32, b: f32, f: fn(f32) -> f32, exact: fn(f64) -> f64) -> Stats {
    let left = thread::spawn(move || scan(a, mid, f, exact));
    let r = scan(mid, b, f, exact);
    let Ok(l) = left.join() else {
        eprintln!("a scan thread panicked");
        std::process::exit(1);
    };
    let (max_err, at) = if l.max_err >= r.max_err {
        (l.max_err, l.at)
    } else {
        (r.max_err, r.at)
    };
    Stats {
        max_err,
        at,
        max_drop: l.max_drop.max(r.max_drop),
        lo: l.lo.min(r.lo),
        hi: l.hi.max(r.hi),
    }
}

fn report(name: &str, range: &str, s: &Stats) {
    println!(
        "{name:<10} {range:<14} max |error| {:.3e} at {:e}; largest step down {:.3e}; outputs in [{:e}, {:e}]",
        s.max_err, s.at, s.max_drop, s.lo, s.hi
    );
}

fn main() {
    // Odd (tanh) and point-symmetric (sigmoid) by construction, but scanned on
    // both sides anyway: the whole non-saturated range plus some saturation.
    let t = scan2(-9.0, 0.0, 9.0, tanh, f64::tanh);
    report("tanh", "[-9, 9]", &t);
    let s = scan2(-17.0, 0.0, 17.0, sigmoid, |x| 1.0 / (1.0 + (-x).exp()));
    report("sigmoid", "[-17, 17]", &s);
    let e = scan2(-19.0, -1.0, 0.0, expm1_neg, f64::exp_m1);
    report("expm1_neg", "[-19, 0]", &e);
}
