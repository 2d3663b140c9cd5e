//! Counterexample search: sampling, then projected gradient ascent on the runtime itself.
//!
//! Every evaluation is the interpreter (the f32 arithmetic of the generated
//! code), so a reported counterexample is one the controller really produces.
//! Gradients are central differences of that function, which also works
//! through GRU cells; steps are projected back into the box.

use gpo_export::interp::{Action, Interpreter};
use gpo_export::model::ActionHead;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::ibp::Bounds;

/// A point of the input box: observation and (recurrent nets) hidden state.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Point {
    /// Observation, raw units (serialised as exact decimals: [`super::decimal`]).
    #[serde(serialize_with = "super::decimal::vec")]
    pub obs: Vec<f32>,
    /// Hidden state per GRU layer, if any.
    #[serde(serialize_with = "super::decimal::nested")]
    pub hidden: Vec<Vec<f32>>,
    /// The controller's action `k` there.
    pub action: f32,
}

/// Evaluates action `k` of the runtime at a point of the box.
#[derive(Debug)]
pub struct Probe<'a> {
    /// The frozen model's interpreter.
    pub interp: &'a mut Interpreter,
    /// Action index.
    pub k: usize,
    /// Instead of action `k`: `max_i (a_i·y − b_i)` over these rows, in f64
    /// and then rounded to f32, with `y` the action (continuous and identity
    /// heads) or the logits (argmax). Output properties search with it.
    pub rows: Option<Vec<(Vec<f64>, f64)>>,
    /// Hidden sizes (empty for feed-forward).
    pub hidden: Vec<usize>,
    /// Evaluations done.
    pub evaluations: usize,
}

impl Probe<'_> {
    /// Action `k` at `(obs, hidden)` (`x` holds obs then every hidden state).
    pub fn eval(&mut self, x: &[f64]) -> (f32, Vec<f32>, Vec<Vec<f32>>) {
        self.evaluations += 1;
        let n_obs = x.len() - self.hidden.iter().sum::<usize>();
        let obs: Vec<f32> = x[..n_obs].iter().map(|v| *v as f32).collect();
        self.interp.reset();
        let mut at = n_obs;
        let mut hidden = Vec::new();
        for (s, size) in self.interp.state_mut().iter_mut().zip(&self.hidden) {
            for (d, v) in s.iter_mut().zip(&x[at..at + size]) {
                *d = *v as f32;
            }
            hidden.push(s.clone());
            at += size;
        }
        let a = match &self.rows {
            Some(rows) => match outputs(self.interp, &obs) {
                Some(y) => rows
                    .iter()
                    .map(|(a, b)| margin(a, *b, &y))
                    .fold(f64::NEG_INFINITY, f64::max) as f32,
                None => f32::NAN,
            },
            None => match self.interp.act(&obs) {
                Ok(Action::Continuous(v)) => v.get(self.k).copied().unwrap_or(f32::NAN),
                Ok(Action::Discrete(i)) => i as f32,
                Err(_) => f32::NAN,
            },
        };
        (a, obs, hidden)
    }
}

/// `y` of an output property: the action of a continuous or identity head,
/// the logits of an argmax head. Advances recurrent state.
pub fn outputs(interp: &mut Interpreter, obs: &[f32]) -> Option<Vec<f32>> {
    if matches!(interp.head(), ActionHead::CategoricalArgmax { .. }) {
        interp.head_input(obs).ok().map(<[f32]>::to_vec)
    } else {
        match interp.act(obs).ok()? {
            Action::Continuous(v) => Some(v),
            Action::Discrete(_) => None,
        }
    }
}

/// `a·y − b`, exactly enough (f64 sums of f32 products).
pub fn margin(a: &[f64], b: f64, y: &[f32]) -> f64 {
    a.iter().zip(y).map(|(a, y)| a * f64::from(*y)).sum::<f64>() - b
}

/// Moves every coordinate to an f32 value inside the region (the controller
/// reads f32, and rounding to nearest could leave the box by half an ulp).
pub(super) fn snap(x: &mut [f64], region: &Bounds) {
    for (i, v) in x.iter_mut().enumerate() {
        let (lo, hi) = (region.lo[i], region.hi[i]);
        let mut f = v.clamp(lo, hi) as f32;
        if f64::from(f) < lo {
            f = f32::from_bits(if f >= 0.0 {
                f.to_bits() + 1
            } else {
                f.to_bits() - 1
            });
        }
        if f64::from(f) > hi {
            f = f32::from_bits(if f > 0.0 {
                f.to_bits() - 1
            } else {
                f.to_bits() + 1
            });
        }
        if f64::from(f) >= lo && f64::from(f) <= hi {
            *v = f64::from(f);
        }
    }
}

/// Searches `region` (obs dims then hidden dims) for an action outside `[low, high]`.
pub fn search(
    probe: &mut Probe<'_>,
    region: &Bounds,
    low: f32,
    high: f32,
    samples: usize,
    pgd_steps: usize,
    seed: u64,
) -> Option<Point> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let d = region.len();
    let violates = |a: f32| !(a >= low && a <= high);
    let point = |p: &mut Probe<'_>, x: &[f64]| {
        let (a, obs, hidden) = p.eval(x);
        Point {
            obs,
            hidden,
            action: a,
        }
    };
    // Centre, corners (all of them in low dimension) and uniform samples.
    let mut starts: Vec<Vec<f64>> = vec![region
        .lo
        .iter()
        .zip(&region.hi)
        .map(|(l, h)| 0.5 * l + 0.5 * h)
        .collect()];
    let corners = if d <= 10 { 1usize << d } else { 64 };
    for c in 0..corners {
        starts.push(
            (0..d)
                .map(|i| {
                    let bit = if d <= 10 {
                        (c >> i) & 1 == 1
                    } else {
                        rng.gen_bool(0.5)
                    };
                    if bit {
                        region.hi[i]
                    } else {
                        region.lo[i]
                    }
                })
                .collect(),
        );
    }
    for _ in 0..samples {
        starts.push(
            (0..d)
                .map(|i| rng.gen_range(region.lo[i]..=region.hi[i]))
                .collect(),
        );
    }
    let mut scored: Vec<(f32, Vec<f64>)> = Vec::with_capacity(starts.len());
    for mut x in starts {
        snap(&mut x, region);
        let (a, _, _) = probe.eval(&x);
        if violates(a) {
            return Some(point(probe, &x));
        }
        scored.push((a, x));
    }
    // PGD from the points closest to each limit.
    for upward in [true, false] {
        scored.sort_by(|a, b| {
            if upward {
                b.0.total_cmp(&a.0)
            } else {
                a.0.total_cmp(&b.0)
            }
        });
        for (_, start) in scored.iter().take(4) {
            let mut x = start.clone();
            let mut step: Vec<f64> = (0..d)
                .map(|i| 0.1 * (region.hi[i] - region.lo[i]))
                .collect();
            for _ in 0..pgd_steps {
                let mut grad = vec![0.0; d];
                for i in 0..d {
                    let e = 1e-3 * (region.hi[i] - region.lo[i]).max(1e-6);
                    let mut xp = x.clone();
                    let mut xm = x.clone();
                    xp[i] = (x[i] + e).min(region.hi[i]);
                    xm[i] = (x[i] - e).max(region.lo[i]);
                    let (ap, _, _) = probe.eval(&xp);
                    let (am, _, _) = probe.eval(&xm);
                    grad[i] = f64::from(ap - am) / (xp[i] - xm[i]).max(1e-12);
                }
                for i in 0..d {
                    let dir = if upward {
                        grad[i].signum()
                    } else {
                        -grad[i].signum()
                    };
                    x[i] = (x[i] + dir * step[i]).clamp(region.lo[i], region.hi[i]);
                    step[i] *= 0.9;
                }
                let (a, _, _) = probe.eval(&x);
                if violates(a) {
                    return Some(point(probe, &x));
                }
            }
        }
    }
    None
}
