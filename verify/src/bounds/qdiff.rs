//! The int8 controller's distance from its float model over a region, bounded jointly: the difference of the two networks carried through the layers as its own interval.
//!
//! Bounding each network over a region and subtracting gives at least the
//! width of the action's range there, however close the two networks are.
//! Here the difference is the quantity propagated (as ReluDiff does for two
//! copies of one network, [`super::diff`]), with the int8 network written
//! in real numbers: a code `y` of a stage with scale `s` stands for `y·s`.
//!
//! - Input: `q = round(x·a + c)` and the float normaliser's
//!   `n = (x − mean)·inv_std`; `q·s_in − n` is `x·(a·s_in − inv_std) +
//!   (c·s_in + mean·inv_std)` (both nearly zero) plus at most half a step
//!   of rounding, the f32 errors of `x·a + c` and of the normaliser, and
//!   the normaliser's clip (`n − clip(n)` over the float box).
//! - Dense: the accumulator `b_q + Σ w_q·q` times the layer's exact
//!   multiplier `M = m0·2^(shift−31)` and output scale is `b̂ + Σ Ŵ·(q·s)`
//!   with `Ŵ = w_q·M·s_out/s_in`, `b̂ = b_q·M·s_out`; so the pre-activation
//!   difference is `Σ Ŵ·Δ + Σ (Ŵ − W)·h + (b̂ − b) − ρ` (`h` the float
//!   input's box, `ρ` the float sum's f32 error), then the requantisation's
//!   rounding (half a step for `rounding_divide_by_pot`, half a unit of
//!   `rounding_doubling_high_mul`, `2^−right` of a step), then int8 saturation:
//!   `clamp(z + Δ) − z` is non-increasing in `z`, so its range over the
//!   float box is read at the box's ends.
//! - Table: `table[y]·s_t − f(z)` is the table's error against the exact
//!   `f` over the codes the unit can reach in the region (read off the
//!   table: its worst over all 256 codes includes saturated ends no region
//!   reaches) plus `f(fl(y·s)) − f(z) = f'(ξ)·(Δ + fl error)` with the slope
//!   between the least and largest derivative on the hull of both arguments
//!   ([`super::diff::slope_range`]), plus the runtime's f32 error of `f` on
//!   the float side.
//! - Head: the int8 head table holds the f32 head at `fl(y·s)`, so the
//!   action difference is the head's own difference, as for a table.
//!
//! Every f64 sum is widened by its own error bound ([`round::sum_error`]);
//! a case this does not cover (a multiplier above one whose left shift
//! could overflow) gives no joint bound at all, which the caller treats as
//! "separate bounds only".

use gpo_export::model::{ActionHead, Model};
use gpo_export::network::Layer;
use gpo_export::qmodel::{accumulator_bound, QLayer, QModel};

use nalgebra::DMatrix;

use super::diff::slope_range;
use super::ibp::{self, affine_rounding, Bounds};
use super::net::{Act, Net, Op, Segment, U32};
use super::round::{self, add_dn, add_up, mul_up};

/// A dense layer of the int8 model in real numbers.
#[derive(Debug, Clone)]
struct RealDense {
    /// `[out, in]`: `Ŵ = w_q·M·s_out/s_in`.
    w: DMatrix<f64>,
    /// `[out]`: `b̂ = b_q·M·s_out`.
    b: Vec<f64>,
    /// Real value of one output step.
    s_out: f64,
    /// `[out]`: the requantisation's largest rounding error, in steps:
    /// half a step for the final division by `2^right`, plus half a unit of
    /// the doubling high multiply, which is `2^−right` of a step.
    req: Vec<f64>,
}

/// What the joint bound needs of the pair, prepared once.
#[derive(Debug, Clone)]
pub struct Joint {
    /// The float network's operations (one feed-forward segment).
    ops: Vec<Op>,
    /// Whether `ops` starts with the normaliser (an affine map, then maybe a clip).
    normalised: bool,
    /// The float normaliser's `mean` and `inv_std` (0 and 1 without one).
    mean: Vec<f64>,
    inv_std: Vec<f64>,
    /// The int8 input quantisation.
    a: Vec<f64>,
    c: Vec<f64>,
    s_in: f64,
    /// The int8 layers in real numbers, in order.
    dense: Vec<RealDense>,
    /// The int8 tables, in order.
    tables: Vec<Table>,
    head: ActionHead,
}

impl Joint {
    /// Prepares a memoryless pair (`model` and `q` over the same inputs,
    /// checked by `quant::check_pair`); `None` for a shape this does not
    /// follow (then only the separate bounds apply).
    pub fn new(model: &Model, q: &QModel) -> Option<Joint> {
        let net = Net::from_model(model);
        let [Segment::Ops(ops)] = &net.segments[..] else {
            return None;
        };
        let n = model.obs_dim;
        let (normalised, mean, inv_std) = match model.layers.first() {
            Some(Layer::Normalize { mean, inv_std, .. }) => (
                true,
                mean.iter().map(|v| f64::from(*v)).collect(),
                inv_std.iter().map(|v| f64::from(*v)).collect(),
            ),
            _ => (false, vec![0.0; n], vec![1.0; n]),
        };
        let mut dense = Vec::new();
        let mut tables = Vec::new();
        let mut s = f64::from(q.input.scale);
        if s.is_nan() || s <= 0.0 || q.input.a.len() != n {
            return None;
        }
        for l in &q.layers {
            match l {
                QLayer::Dense {
                    weight,
                    bias,
                    multiplier,
                    shift,
                    scale,
                } => {
                    let s_out = f64::from(*scale);
                    // A hand-made document could hold any finite scale.
                    if s_out.is_nan() || s_out <= 0.0 {
                        return None;
                    }
                    let (mut rows, mut b, mut req) = (Vec::new(), Vec::new(), Vec::new());
                    for (o, row) in weight.iter().enumerate() {
                        // A left shift that could overflow i32 saturates the
                        // accumulator: not a rounding this bound follows.
                        if shift[o] > 0
                            && accumulator_bound(row, bias[o]) << shift[o] > i64::from(i32::MAX)
                        {
                            return None;
                        }
                        // Exact: a 31-bit mantissa times a power of two.
                        let m = f64::from(multiplier[o]) * 2f64.powi(i32::from(shift[o]) - 31);
                        let right = i32::from(shift[o]).min(0).abs();
                        req.push(0.5 + 0.5 * 2f64.powi(-right));
                        let k = m * s_out / s;
                        rows.push(row.iter().map(|w| f64::from(*w) * k).collect::<Vec<f64>>());
                        b.push(f64::from(bias[o]) * m * s_out);
                    }
                    let cols = rows.first().map_or(0, Vec::len);
                    dense.push(RealDense {
                        w: DMatrix::from_fn(rows.len(), cols, |o, i| rows[o][i]),
                        b,
                        s_out,
                        req,
                    });
                    s = s_out;
                }
                QLayer::Table { table, scale, .. } => {
                    if scale.is_nan() || *scale <= 0.0 || table.len() != 256 {
                        return None;
                    }
                    tables.push(Table {
                        values: table
                            .iter()
                            .map(|v| f64::from(*v) * f64::from(*scale))
                            .collect(),
                        s_in: s as f32,
                        s_out: f64::from(*scale),
                    });
                    s = f64::from(*scale);
                }
            }
        }
        Some(Joint {
            ops: ops.clone(),
            normalised,
            mean,
            inv_std,
            a: q.input.a.iter().map(|v| f64::from(*v)).collect(),
            c: q.input.c.iter().map(|v| f64::from(*v)).collect(),
            s_in: f64::from(q.input.scale),
            dense,
            tables,
            head: model.head.clone(),
        })
    }

    /// Per action, a bound on `|a_q(o) − a_f(o)|` over every f32 `o` in
    /// `region` (NaN: none).
    pub fn bound(&self, region: &Bounds) -> Vec<f64> {
        let n_act = self.head.input_dim();
        self.try_bound(region)
            .unwrap_or_else(|| vec![f64::NAN; n_act])
    }

    fn try_bound(&self, region: &Bounds) -> Option<Vec<f64>> {
        let boxes = ibp::propagate(&self.ops, region);
        let mut d = self.input(region, boxes.get(usize::from(self.normalised))?)?;
        let mut i = usize::from(self.normalised);
        let (mut dn, mut tn) = (0, 0);
        // The real value of one step of the current int8 stage.
        let mut s = self.s_in;
        while i < self.ops.len() {
            let (before, after) = (boxes.get(i)?, boxes.get(i + 1)?);
            match &self.ops[i] {
                Op::Act(Act::Clip(c)) => d = clip(d, before, *c),
                Op::Affine { w, b } => {
                    let q = self.dense.get(dn)?;
                    dn += 1;
                    d = dense(q, w, b, &d, before, after)?;
                    s = q.s_out;
                }
                Op::Act(f) => {
                    let t = self.tables.get(tn)?;
                    tn += 1;
                    d = table(*f, d, s, Some(t), before, after)?;
                    s = t.s_out;
                }
            }
            i += 1;
        }
        if dn != self.dense.len() || tn != self.tables.len() {
            return None;
        }
        let z = boxes.last()?;
        self.head_bound(&d, s, z)
    }

    /// `q·s_in − n` per input entry, `n` the float's normalised input (or
    /// the observation itself), over the region.
    fn input(&self, region: &Bounds, z: &Bounds) -> Option<Diff> {
        let n = region.len();
        let (bottom, top) = (-128.0 * self.s_in, 127.0 * self.s_in);
        let mut lo = vec![0.0; n];
        let mut hi = vec![0.0; n];
        let mut code = vec![0.0; n];
        for j in 0..n {
            let (xl, xh) = (region.lo[j], region.hi[j]);
            let (a, c) = (self.a[j], self.c[j]);
            // The code's real argument x·a + c over the region: inside the
            // int8 range rounding moves it at most half a step; past it the
            // code saturates (as the float side's clip does).
            let (tl, th) = {
                let (p, q) = (xl * a, xh * a);
                (add_dn(p.min(q), c), add_up(p.max(q), c))
            };
            let saturates = !(tl >= -128.4 && th <= 127.4);
            let xm = xl.abs().max(xh.abs());
            // round_to_i8(fl(fl(x·a) + c)): half a step, the f32 sum's and
            // product's errors, and fl(v ± 0.5)'s (an ulp of 128).
            let e_code = 0.5 + 2.0 * 128.0 * U32 + 1.01 * U32 * (2.0 * xm * a.abs() + c.abs());
            // x·(a·s_in − inv_std) + (c·s_in + mean·inv_std): products of
            // f32 values are exact in f64, the differences charged below.
            let alpha = a * self.s_in - self.inv_std[j];
            let beta = c * self.s_in + self.mean[j] * self.inv_std[j];
            let (p, q) = (alpha * xl, alpha * xh);
            let mut l = p.min(q) + beta;
            let mut h = p.max(q) + beta;
            let mag = xm * (a * self.s_in).abs().max(self.inv_std[j].abs()) * 2.0
                + (c * self.s_in).abs()
                + (self.mean[j] * self.inv_std[j]).abs();
            // The float normaliser's own f32 rounding (γ₂ on its magnitudes).
            let norm_err = if self.normalised {
                mul_up(
                    super::net::gamma(2),
                    add_up(
                        (self.mean[j] * self.inv_std[j]).abs(),
                        xm * self.inv_std[j].abs(),
                    ),
                )
            } else {
                0.0
            };
            let e = add_up(round::sum_error(4, mag), norm_err);
            l = add_dn(l, -e);
            h = add_up(h, e);
            if saturates {
                // clamp(z + Δ) − z over the float value's box z (see `dense`).
                let r = mul_up(e_code, self.s_in);
                let (dl, dh) = (add_dn(l, -r), add_up(h, r));
                let (zl, zh) = (z.lo[j], z.hi[j]);
                lo[j] = add_dn(add_dn(zh, dl).clamp(bottom, top), -zh);
                hi[j] = add_up(add_up(zl, dh).clamp(bottom, top), -zl);
                continue;
            }
            lo[j] = l;
            hi[j] = h;
            code[j] = mul_up(e_code, self.s_in);
        }
        // Each entry's rounding is its own noise symbol: the layers above
        // see the same error through every path, so paths can cancel.
        Some(Diff::intervals(lo, hi).fresh(&code))
    }

    /// The action difference from the last layer's difference `d` (its
    /// codes of step `s`) and the float head input's box `z`.
    fn head_bound(&self, d: &Diff, s: f64, z: &Bounds) -> Option<Vec<f64>> {
        // fl(y·s) − y·s: at most an ulp of the largest code's value.
        let ulp = mul_up(128.0 * s, U32);
        let (lo, hi) = d.ranges();
        let arg: Vec<(f64, f64)> = lo
            .iter()
            .zip(&hi)
            .map(|(l, h)| (add_dn(*l, -ulp), add_up(*h, ulp)))
            .collect();
        let mag = |(l, h): (f64, f64)| {
            if l.is_nan() || h.is_nan() {
                f64::NAN
            } else {
                l.abs().max(h.abs())
            }
        };
        Some(match &self.head {
            ActionHead::Identity { .. } | ActionHead::CategoricalArgmax { .. } => {
                arg.into_iter().map(mag).collect()
            }
            ActionHead::TanhGaussianMean { low, high } => {
                let out_z = ibp::activation(Act::Tanh, z);
                let (tl, th) = table(Act::Tanh, d.clone(), s, None, z, &out_z)?.ranges();
                (0..tl.len())
                    .map(|k| {
                        let (l, h) = (f64::from(low[k]), f64::from(high[k]));
                        let half_span = mul_up(0.5, add_up(h, -l));
                        // `low + span·0.5·(t + 1)` in f32 on each side.
                        let slack = 2.0 * 8.0 * U32 * 2.0 * l.abs().max(h.abs());
                        add_up(mul_up(half_span, mag((tl[k], th[k]))), slack)
                    })
                    .collect()
            }
            ActionHead::GaussianMean { low, high } => arg
                .into_iter()
                .enumerate()
                .map(|(k, (dl, dh))| {
                    // clamp is 1-Lipschitz and exact in f32; both sides pinned
                    // to the same limit do not differ at all.
                    let (l, h) = (f64::from(low[k]), f64::from(high[k]));
                    let a = z.lo[k].min(add_dn(z.lo[k], dl.min(0.0)));
                    let b = z.hi[k].max(add_up(z.hi[k], dh.max(0.0)));
                    if a >= h || b <= l {
                        0.0
                    } else {
                        mag((dl, dh))
                    }
                })
                .collect(),
        })
    }
}

/// `Δ = A·ε + [lo, hi]` per unit, each noise symbol `ε_s` in `[−1, 1]`
/// (an affine form, as in zonotope domains): a rounding or slope error
/// gets a symbol of its own, so the layers above add its paths before
/// taking magnitudes.
#[derive(Debug, Clone)]
struct Diff {
    /// `[units, symbols]`.
    a: DMatrix<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Diff {
    /// Intervals only, no symbols.
    fn intervals(lo: Vec<f64>, hi: Vec<f64>) -> Diff {
        Diff {
            a: DMatrix::zeros(lo.len(), 0),
            lo,
            hi,
        }
    }

    /// Appends one symbol per unit, unit `i`'s with coefficient `coef[i]`.
    fn fresh(self, coef: &[f64]) -> Diff {
        let (m, s) = self.a.shape();
        let mut a = DMatrix::zeros(m, s + m);
        a.view_mut((0, 0), (m, s)).copy_from(&self.a);
        for (i, c) in coef.iter().enumerate().take(m) {
            a[(i, s + i)] = *c;
        }
        Diff { a, ..self }
    }

    /// `Σ_s |A_is|` per unit, rounded up.
    fn radius(&self) -> Vec<f64> {
        let s = self.a.ncols();
        (0..self.a.nrows())
            .map(|i| {
                let r: f64 = self.a.row(i).iter().map(|v| v.abs()).sum();
                add_up(r, round::sum_error(s, r))
            })
            .collect()
    }

    /// Each unit's range over every value of the symbols, outward.
    fn ranges(&self) -> (Vec<f64>, Vec<f64>) {
        let r = self.radius();
        (
            self.lo
                .iter()
                .zip(&r)
                .map(|(l, r)| add_dn(*l, -r))
                .collect(),
            self.hi
                .iter()
                .zip(&r)
                .map(|(h, r)| add_up(*h, *r))
                .collect(),
        )
    }

    /// Unit `i` as the interval `[l, h]`, its symbols dropped.
    fn set_interval(&mut self, i: usize, l: f64, h: f64) {
        self.a.row_mut(i).fill(0.0);
        self.lo[i] = l;
        self.hi[i] = h;
    }
}

/// The float side clips its normalised input to `[−c, c]`, the int8 side
/// does not: `q·s − clip(n) = (q·s − n) + (n − clip(n))`.
fn clip(mut d: Diff, before: &Bounds, c: f64) -> Diff {
    for i in 0..d.lo.len() {
        d.lo[i] = add_dn(d.lo[i], add_dn(before.lo[i], c).min(0.0));
        d.hi[i] = add_up(d.hi[i], add_up(before.hi[i], -c).max(0.0));
    }
    d
}

/// Through a dense layer: the float map `(w, b)` from the box `before` to
/// `after` (f32 rounding included), the int8 one as `q`.
fn dense(
    q: &RealDense,
    w: &DMatrix<f64>,
    b: &[f64],
    d: &Diff,
    before: &Bounds,
    after: &Bounds,
) -> Option<Diff> {
    let rho = affine_rounding(w, b, before);
    let k = w.ncols();
    let rows = w.nrows();
    if q.w.nrows() != rows || q.w.ncols() != k || d.lo.len() != k {
        return None;
    }
    let radius = d.radius();
    let symbols = d.a.ncols();
    let a = &q.w * &d.a;
    let mut lo = vec![0.0; rows];
    let mut hi = vec![0.0; rows];
    for o in 0..rows {
        let (mut l, mut h) = (q.b[o] - b[o], q.b[o] - b[o]);
        let mut mag = q.b[o].abs() + b[o].abs();
        for i in 0..k {
            let wq = q.w[(o, i)];
            let dw = wq - w[(o, i)];
            // Ŵ·[lo, hi], sign-aware.
            let (x, y) = if wq >= 0.0 {
                (wq * d.lo[i], wq * d.hi[i])
            } else {
                (wq * d.hi[i], wq * d.lo[i])
            };
            // (Ŵ − W)·h over the float input's box.
            let (u, v) = if dw >= 0.0 {
                (dw * before.lo[i], dw * before.hi[i])
            } else {
                (dw * before.hi[i], dw * before.lo[i])
            };
            l += x + u;
            h += y + v;
            let hm = before.lo[i].abs().max(before.hi[i].abs());
            // The terms of Ŵ·A's row as well as the interval's.
            mag += wq.abs() * (radius[i] + d.lo[i].abs().max(d.hi[i].abs()))
                + (wq.abs() + w[(o, i)].abs()) * hm;
        }
        if rho[o].is_nan() || l.is_nan() || h.is_nan() || mag.is_nan() {
            return None;
        }
        // This evaluation's f64 error (Ŵ·A's too) and the float sum's f32 error.
        let e = add_up(round::sum_error(k * (symbols + 3) + 3, mag), rho[o]);
        lo[o] = add_dn(l, -e);
        hi[o] = add_up(h, e);
    }
    // The requantisation's rounding: a symbol per output.
    let req: Vec<f64> = q.req.iter().map(|r| mul_up(*r, q.s_out)).collect();
    let mut d = Diff { a, lo, hi }.fresh(&req);
    // Saturation: where the int8 value can reach a limit, the unit becomes
    // an interval. g(z, Δ) = clamp(z + Δ) − z is non-decreasing in Δ and
    // non-increasing in z, so its range is [g(zh, dl), g(zl, dh)] (the
    // clamp is monotone: rounded arguments keep each end outside).
    let (bottom, top) = (-128.0 * q.s_out, 127.0 * q.s_out);
    let (dl, dh) = d.ranges();
    for o in 0..rows {
        let (zl, zh) = (after.lo[o], after.hi[o]);
        if add_dn(zl, dl[o]) >= bottom && add_up(zh, dh[o]) <= top {
            continue;
        }
        let l = add_dn(add_dn(zh, dl[o]).clamp(bottom, top), -zh);
        let h = add_up(add_up(zl, dh[o]).clamp(bottom, top), -zl);
        d.set_interval(o, l, h);
    }
    Some(d)
}

/// An int8 activation table in real numbers.
#[derive(Debug, Clone)]
struct Table {
    /// `table[k]·s_out`, `k = code + 128` (exact in f64).
    values: Vec<f64>,
    /// The step of its input codes, as the quantiser multiplied by it.
    s_in: f32,
    /// The step of its output.
    s_out: f64,
}

impl Table {
    /// The largest `|table[y]·s_out − f(fl(y·s_in))|` over the codes
    /// `y` of `[lo, hi]` (real values), against the exact `f` (the table
    /// was made at `fl(y·s_in)` in f32, as here).
    fn error(&self, f: Act, lo: f64, hi: f64) -> f64 {
        let s = f64::from(self.s_in);
        let c0 = ((lo / s).floor() as i64).clamp(-128, 127);
        let c1 = ((hi / s).ceil() as i64).clamp(-128, 127);
        let mut e = 0f64;
        for c in c0..=c1 {
            let x = f64::from(c as f32 * self.s_in);
            let k = (c + 128) as usize;
            e = e.max((self.values[k] - f.f(x)).abs());
        }
        // f64's own error in f and in the difference, far below this.
        add_up(e, 1e-12 * (1.0 + e))
    }
}

/// Through an activation `f`, read from an int8 table (`Some`) at codes of
/// step `s` or, for the head, evaluated by the runtime at `fl(y·s)`
/// (`None`): `z` in `before` is the float side's argument, `after` its
/// result's box.
fn table(
    f: Act,
    mut d: Diff,
    s: f64,
    t: Option<&Table>,
    before: &Bounds,
    after: &Bounds,
) -> Option<Diff> {
    let m = d.lo.len();
    // fl(y·s) − y·s.
    let ulp = mul_up(128.0 * s, U32);
    let (rl, rh) = d.ranges();
    let radius = d.radius();
    let mut noise = vec![0.0; m];
    for i in 0..m {
        let (zl, zh) = (before.lo[i], before.hi[i]);
        let (dl, dh) = (add_dn(rl[i], -ulp), add_up(rh[i], ulp));
        let (hl, hh) = (zl.min(add_dn(zl, dl)), zh.max(add_up(zh, dh)));
        let (s_lo, s_hi) = slope_range(f, hl, hh)?;
        if dl.is_nan() || dh.is_nan() {
            return None;
        }
        // f(a) − f(z) = ξ·(Δ + fl error), ξ in [s_lo, s_hi]: the mid slope
        // scales the form, the spread and the fl error become a symbol.
        let c = 0.5 * s_lo + 0.5 * s_hi;
        let r = round::up(s_hi - c).max(round::up(c - s_lo));
        d.a.row_mut(i).scale_mut(c);
        let (x, y) = round::scale(d.lo[i], d.hi[i], c);
        let out = ibp::activation(
            f,
            &Bounds {
                lo: vec![hl],
                hi: vec![hh],
            },
        );
        // The int8 side against the exact f: the table's own error over the
        // codes this unit can reach (or the runtime's f32 error of f), and
        // the float side's f32 error of f.
        let e_q = match t {
            Some(t) => t.error(f, add_dn(zl, dl), add_up(zh, dh)),
            None => f.f32_error(hl, hh, out.lo[0], out.hi[0]),
        };
        let e_f = f.f32_error(zl, zh, after.lo[i], after.hi[i]);
        let spread = add_up(
            mul_up(r, dl.abs().max(dh.abs())),
            mul_up(s_lo.abs().max(s_hi.abs()), ulp),
        );
        noise[i] = add_up(spread, add_up(e_q, e_f));
        // c·A's rounding (relative u per entry) and the scaling's.
        let e = add_up(
            mul_up(2.0 * round::U64, mul_up(c.abs(), radius[i])),
            round::underflow(4),
        );
        d.lo[i] = add_dn(x, -e);
        d.hi[i] = add_up(y, e);
    }
    Some(d.fresh(&noise))
}

#[cfg(test)]
pub(crate) mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use gpo_export::interp::Interpreter;
    use gpo_export::qinterp::QInterpreter;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// An `n`-input MLP (widths 6, 5, 2 actions; activation `act` of tanh,
    /// ReLU, SiLU, sigmoid, ELU, leaky ReLU; head `head` of tanh-squashed,
    /// clamped, identity), with or without a clipping normaliser, and its
    /// int8 form calibrated on `[−2, 2]ⁿ`.
    pub(crate) fn pair(
        act: usize,
        head: usize,
        norm: bool,
        n: usize,
        seed: u64,
    ) -> (Model, QModel) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let dense = |i: usize, o: usize, rng: &mut ChaCha8Rng| Layer::Dense {
            weight: (0..o)
                .map(|_| (0..i).map(|_| rng.gen_range(-1.5f32..1.5)).collect())
                .collect(),
            bias: (0..o).map(|_| rng.gen_range(-0.5f32..0.5)).collect(),
        };
        let f = || {
            [
                Layer::Tanh,
                Layer::Relu,
                Layer::Silu,
                Layer::Sigmoid,
                Layer::Elu { alpha: 1.0 },
                Layer::LeakyRelu { alpha: 0.1 },
            ][act]
                .clone()
        };
        let mut layers = Vec::new();
        if norm {
            layers.push(Layer::Normalize {
                mean: (0..n).map(|_| rng.gen_range(-0.5f32..0.5)).collect(),
                inv_std: (0..n).map(|_| rng.gen_range(0.3f32..3.0)).collect(),
                clip: Some(rng.gen_range(1.0f32..5.0)),
            });
        }
        layers.extend([
            dense(n, 6, &mut rng),
            f(),
            dense(6, 5, &mut rng),
            f(),
            dense(5, 2, &mut rng),
        ]);
        let head = match head {
            0 => ActionHead::TanhGaussianMean {
                low: vec![-1.0, -2.0],
                high: vec![1.0, 0.5],
            },
            1 => ActionHead::GaussianMean {
                low: vec![-0.5, -1.0],
                high: vec![0.5, 1.0],
            },
            _ => ActionHead::Identity { outputs: 2 },
        };
        let provenance = crate::bounds::test_provenance();
        let m = Model::new(provenance, n, layers, head);
        let obs = gpo_export::quantize::box_observations(&vec![-2.0; n], &vec![2.0; n], 300, seed);
        let q = gpo_export::quantize::quantize(&m, &obs, "test").unwrap();
        (m, q)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

        /// No sampled `|a_q − a_f|` in a region exceeds the joint bound
        /// there (regions from a point to most of the calibrated box; the
        /// clip and int8 saturation reached on the wide ones).
        #[test]
        fn no_sampled_difference_exceeds_the_joint_bound(
            act in 0usize..6, head in 0usize..3, norm in any::<bool>(), seed in 0u64..10_000,
            c in prop::array::uniform3(-1.8f64..1.8), w in prop::array::uniform3(0.0f64..1.5),
        ) {
            let (m, q) = pair(act, head, norm, 3, seed);
            let lo: Vec<f64> = (0..3).map(|i| (c[i] - w[i]).max(-1.99)).collect();
            let hi: Vec<f64> = (0..3).map(|i| (c[i] + w[i]).min(1.99)).collect();
            let region = Bounds { lo: lo.clone(), hi: hi.clone() };
            let j = Joint::new(&m, &q).expect("a feed-forward pair");
            let bound = j.bound(&region);
            let mut fi = Interpreter::new(&m).unwrap();
            let mut qi = QInterpreter::new(&q).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
            for k in 0..300 {
                let o: Vec<f32> = (0..3)
                    .map(|i| {
                        // Corners first, then uniform draws, each f32 inside the region.
                        let x = if k < 8 {
                            if (k >> i) & 1 == 1 { hi[i] } else { lo[i] }
                        } else {
                            rng.gen_range(lo[i]..=hi[i])
                        };
                        let (a, b) = super::super::f32_outward(x, x);
                        if f64::from(a) >= lo[i] { a } else { b }
                    })
                    .collect();
                if o.iter().enumerate().any(|(i, v)| f64::from(*v) < lo[i] || f64::from(*v) > hi[i]) {
                    continue;
                }
                let a = fi.act(&o).unwrap().to_vec();
                let b = qi.act(&o).unwrap().to_vec();
                for k in 0..2 {
                    let d = (f64::from(b[k]) - f64::from(a[k])).abs();
                    prop_assert!(
                        bound[k].is_nan() || d <= bound[k],
                        "action {k}: |{} − {}| = {d} at {o:?} above the bound {}", b[k], a[k], bound[k]
                    );
                }
            }
        }
    }

    /// On a region a few codes wide the joint bound is small and finite (it
    /// follows the quantisation error, not the region), and it grows with
    /// the region through the slopes' spread.
    #[test]
    fn the_joint_bound_follows_the_quantisation_error() {
        let (m, q) = pair(0, 2, true, 3, 7);
        let j = Joint::new(&m, &q).unwrap();
        let at = |w: f64| {
            j.bound(&Bounds {
                lo: vec![0.3 - w, -0.2 - w, 0.1 - w],
                hi: vec![0.3 + w, -0.2 + w, 0.1 + w],
            })
        };
        let (narrow, wide) = (at(1e-3), at(0.5));
        for k in 0..2 {
            assert!(
                narrow[k].is_finite() && narrow[k] < wide[k],
                "{narrow:?} {wide:?}"
            );
            assert!(wide[k].is_finite(), "{wide:?}");
            assert!(narrow[k] < 0.5, "{narrow:?}");
        }
    }
}
