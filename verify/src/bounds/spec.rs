//! `spec.toml`: the properties `gpo verify bounds` proves, validated against the model.
//!
//! ```toml
//! [options]                      # optional; these are the defaults
//! methods = ["ibp", "crown", "alpha-crown", "lp", "bab", "attack"]   # or "lp-tighten"
//! lp_tighten = false             # LP-tighten every intermediate layer
//! max_branches = 4000
//! time_limit_s = 60.0
//! seed = 0
//!
//! [[property]]
//! name = "cart force"
//! action = 0                     # action index
//! limits = [-0.9, 0.9]           # the action must stay inside
//! obs_low = [-2.4, -0.3]         # raw observation units, the model's order
//! obs_high = [2.4, 0.3]          # (a history model of window k also takes a
//!                                # window box: k·obs_dim values, oldest slot first)
//!
//! [[property]]
//! name = "force over the logged range"
//! action = 0
//! limits = [-1.0, 1.0]
//! box_from_log = "run.mcap"      # relative to this file
//! margin = 0.1                   # fraction of each observed range added on both sides
//! required = false               # a finding: reported, but does not fail the check
//!
//! [[property]]
//! name = "lean and cart together"
//! linear = [{ c = [1.0, -0.5], d = 0.8 }]   # every c·y ≤ d must hold (y: the action)
//! box_from_log = "run.mcap"
//!
//! [[property]]                   # sensor noise: every reading within δ of an
//! name = "noise"                 # observation in the box moves each action
//! robustness = { delta = [0.01, 0.005], eta = [0.05] }   # by at most η
//! obs_low = [-2.4, -0.3]
//! obs_high = [2.4, 0.3]
//!
//! [[property]]                   # with `gpo verify bounds --quantized qmodel.json`:
//! name = "int8 error"            # the int8 controller's actions stay within
//! epsilon = [0.02]               # ε of this (float) model's, per action
//! obs_low = [-2.4, -0.3]
//! obs_high = [2.4, 0.3]
//!
//! [[property]]                   # discrete controllers
//! name = "keeps pushing left"
//! argmax = 0                     # the chosen action stays 0 (y: the logits)
//! obs_low = [-0.1, -0.1]
//! obs_high = [0.1, 0.1]
//!
//! units = "raw"                  # (top level) or "normalised": a benchmark's units, undone
//!                                # by the model's recorded normalisation (`gpo import nnet`)
//! [[query]]                      # VNN-COMP style (`gpo import vnnlib` writes these):
//! name = "prop"                  # sat if some case's box reaches its clause
//! [[query.case]]
//! obs_low = [-1.0, -1.0]
//! obs_high = [1.0, 1.0]
//! clause = [{ a = [1.0, -1.0], b = 0.0, strict = false }]   # a·y ≤ b, all of them
//! ```

use std::path::{Path, PathBuf};

use gpo_export::model::{ActionHead, Model};
use serde::Deserialize;

use super::quant::QuantProperty;
use super::query::{output_dim, Case, Ineq, Query};
use super::robust::{self, Robustness};
use super::vnnlib::Units;
use super::{Options, Property};
use crate::log::read_log;

/// A spec that cannot be used, naming the file, the field and the value.
#[derive(Debug, thiserror::Error)]
#[error("{}: {field}: {reason}", path.display())]
pub struct SpecError {
    /// The spec file.
    pub path: PathBuf,
    /// E.g. `property[1].obs_low[3]`.
    pub field: String,
    /// What is wrong, with the value.
    pub reason: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOptions {
    methods: Option<Vec<String>>,
    lp_tighten: Option<bool>,
    max_branches: Option<usize>,
    time_limit_s: Option<f64>,
    seed: Option<u64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawProperty {
    name: Option<String>,
    action: Option<usize>,
    limits: Option<[f64; 2]>,
    linear: Option<Vec<RawRow>>,
    argmax: Option<usize>,
    obs_low: Option<Vec<f64>>,
    obs_high: Option<Vec<f64>>,
    box_from_log: Option<PathBuf>,
    margin: Option<f64>,
    required: Option<bool>,
    robustness: Option<RawRobustness>,
    epsilon: Option<Vec<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobustness {
    delta: Vec<f64>,
    eta: Vec<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRow {
    c: Vec<f64>,
    d: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawIneq {
    a: Vec<f64>,
    b: f64,
    #[serde(default)]
    strict: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCase {
    obs_low: Vec<f64>,
    obs_high: Vec<f64>,
    clause: Vec<RawIneq>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawQuery {
    name: Option<String>,
    case: Vec<RawCase>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    units: Option<String>,
    options: Option<RawOptions>,
    #[serde(default)]
    property: Vec<RawProperty>,
    #[serde(default)]
    query: Vec<RawQuery>,
}

/// A parsed, validated spec.
#[derive(Debug, Clone, PartialEq)]
pub struct Spec {
    /// Methods and budgets.
    pub options: Options,
    /// The action-limit properties, boxes resolved.
    pub properties: Vec<Property>,
    /// Output properties (`linear`, `argmax`) and `[[query]]` tables.
    pub queries: Vec<Query>,
    /// Sensor-noise robustness properties (`robustness = { delta, eta }`).
    pub robustness: Vec<Robustness>,
    /// int8-versus-float properties (`epsilon = [...]`), checked against
    /// the quantised model `gpo verify bounds --quantized` names.
    pub quantization: Vec<QuantProperty>,
    /// `units = "normalised"`: every box and output is in the benchmark's
    /// normalised units, posed on the model without its recorded
    /// normalisation ([`super::vnnlib::model_in_units`]); absent or
    /// `"raw"`: the model's own units.
    pub units: Option<Units>,
}

/// Reads and validates `path` against `model`.
pub fn load(path: &Path, model: &Model) -> Result<Spec, SpecError> {
    let text = std::fs::read_to_string(path).map_err(|e| SpecError {
        path: path.to_path_buf(),
        field: "(file)".into(),
        reason: e.to_string(),
    })?;
    parse(&text, path, model)
}

/// Validates spec text against `model`; `path` names it in errors and
/// anchors `box_from_log` paths.
pub fn parse(text: &str, path: &Path, model: &Model) -> Result<Spec, SpecError> {
    let err = |field: &str, reason: String| SpecError {
        path: path.to_path_buf(),
        field: field.to_string(),
        reason,
    };
    let de = toml::Deserializer::new(text);
    let raw: RawSpec = serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        err(&field, e.into_inner().message().trim().to_string())
    })?;
    let mut options = Options::default();
    if let Some(o) = raw.options {
        if let Some(m) = o.methods {
            if m.is_empty() {
                return Err(err(
                    "options.methods",
                    format!(
                        "is empty: give at least one of {}",
                        super::METHODS.join(", ")
                    ),
                ));
            }
            options = options
                .select(&m)
                .map_err(|r| err("options.methods", r.to_string()))?;
        }
        if o.lp_tighten == Some(true) {
            options.lp_tighten = true;
            options.lp = true;
        }
        options.max_branches = o.max_branches.unwrap_or(options.max_branches);
        if let Some(t) = o.time_limit_s {
            if !(t.is_finite() && t > 0.0) {
                return Err(err(
                    "options.time_limit_s",
                    format!("is {t}, expected a positive number of seconds"),
                ));
            }
            options.time_limit_s = t;
        }
        options.seed = o.seed.unwrap_or(0);
    }
    if raw.property.is_empty() && raw.query.is_empty() {
        return Err(err(
            "property",
            "is empty: give at least one [[property]] (or [[query]])".into(),
        ));
    }
    let discrete = matches!(model.head, ActionHead::CategoricalArgmax { .. });
    let n_out = output_dim(&model.head);
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut properties = Vec::new();
    let mut queries = Vec::new();
    let mut robustness = Vec::new();
    let mut quantization = Vec::new();
    for (i, p) in raw.property.into_iter().enumerate() {
        let f = |x: &str| format!("property[{i}].{x}");
        let (obs_low, obs_high) = resolve_box(
            &err,
            &f,
            dir,
            model,
            p.obs_low,
            p.obs_high,
            p.box_from_log.as_deref(),
            p.margin,
        )?;
        let others =
            p.action.is_some() || p.limits.is_some() || p.linear.is_some() || p.argmax.is_some();
        if let Some(eps) = p.epsilon {
            if others || p.robustness.is_some() {
                return Err(err(
                    &f("epsilon"),
                    "give exactly one of: action + limits, linear, argmax, robustness, epsilon"
                        .into(),
                ));
            }
            if eps.len() != n_out {
                return Err(err(
                    &f("epsilon"),
                    format!(
                        "has {} entries, but the model has {n_out} actions",
                        eps.len()
                    ),
                ));
            }
            if let Some(j) = eps.iter().position(|e| !(e.is_finite() && *e >= 0.0)) {
                return Err(err(
                    &f(&format!("epsilon[{j}]")),
                    format!("is {}, expected a finite number ≥ 0", eps[j]),
                ));
            }
            quantization.push(QuantProperty {
                name: p
                    .name
                    .unwrap_or_else(|| format!("int8 within ε, property {i}")),
                obs_low,
                obs_high,
                epsilon: eps,
                required: p.required.unwrap_or(true),
            });
            continue;
        }
        if let Some(rb) = p.robustness {
            if others {
                return Err(err(
                    &f("robustness"),
                    "give exactly one of: action + limits, linear, argmax, robustness, epsilon"
                        .into(),
                ));
            }
            let r = Robustness {
                name: p.name.unwrap_or_else(|| format!("robustness property {i}")),
                obs_low,
                obs_high,
                delta: rb.delta,
                eta: rb.eta,
                required: p.required.unwrap_or(true),
            };
            robust::check_property(&r, model).map_err(|e| err(&f("robustness"), e.to_string()))?;
            robustness.push(r);
            continue;
        }
        match (p.action, p.limits, p.linear, p.argmax) {
            (Some(action), Some([lo, hi]), None, None) => {
                if discrete {
                    return Err(err(
                        &f("limits"),
                        "the model's actions are discrete (argmax): action limits do not apply; use argmax = K (the chosen action stays K) or linear = [...] on the logits".into(),
                    ));
                }
                if action >= n_out {
                    return Err(err(
                        &f("action"),
                        format!("is {action}, but the model has {n_out} actions"),
                    ));
                }
                if !(lo.is_finite() && hi.is_finite()) || lo > hi {
                    return Err(err(
                        &f("limits"),
                        format!("is [{lo}, {hi}]: need finite low ≤ high"),
                    ));
                }
                properties.push(Property {
                    name: p
                        .name
                        .unwrap_or_else(|| format!("action {action} in [{lo}, {hi}]")),
                    action,
                    low: lo as f32,
                    high: hi as f32,
                    obs_low,
                    obs_high,
                    required: p.required.unwrap_or(true),
                });
            }
            (None, None, Some(rows), None) => {
                if rows.is_empty() {
                    return Err(err(
                        &f("linear"),
                        "is empty: give at least one { c, d }".into(),
                    ));
                }
                let mut out = Vec::new();
                for (r, row) in rows.into_iter().enumerate() {
                    if row.c.len() != n_out {
                        return Err(err(
                            &f(&format!("linear[{r}].c")),
                            format!(
                                "has {} coefficients, but y has {n_out} values (the {})",
                                row.c.len(),
                                if discrete { "logits" } else { "actions" }
                            ),
                        ));
                    }
                    if let Some(j) = row.c.iter().position(|v| !v.is_finite()) {
                        return Err(err(
                            &f(&format!("linear[{r}].c[{j}]")),
                            format!("is {}, expected a finite number", row.c[j]),
                        ));
                    }
                    if !row.d.is_finite() {
                        return Err(err(
                            &f(&format!("linear[{r}].d")),
                            format!("is {}, expected a finite number", row.d),
                        ));
                    }
                    out.push((row.c, row.d));
                }
                let name = p.name.unwrap_or_else(|| format!("linear property {i}"));
                queries.push(Query::all_hold(name, obs_low, obs_high, &out));
            }
            (None, None, None, Some(k)) => {
                if !discrete {
                    return Err(err(
                        &f("argmax"),
                        "applies to discrete (argmax) controllers; this model's actions are continuous (use action + limits, or linear)".into(),
                    ));
                }
                if k >= n_out {
                    return Err(err(
                        &f("argmax"),
                        format!("is {k}, but the model has {n_out} actions"),
                    ));
                }
                let name = p
                    .name
                    .unwrap_or_else(|| format!("the chosen action stays {k}"));
                queries.push(Query::argmax_stays(name, obs_low, obs_high, k, n_out));
            }
            (Some(_), None, None, None) | (None, Some(_), None, None) => {
                return Err(err(&f("limits"), "give both action and limits".into()));
            }
            _ => {
                return Err(err(
                    &f("action"),
                    "give exactly one of: action + limits, linear, argmax, robustness, epsilon"
                        .into(),
                ));
            }
        }
    }
    for (qi, q) in raw.query.into_iter().enumerate() {
        let f = |x: &str| format!("query[{qi}].{x}");
        if q.case.is_empty() {
            return Err(err(
                &f("case"),
                "is empty: give at least one [[query.case]] (an input box and the clause its unsafe outputs satisfy)".into(),
            ));
        }
        let mut cases = Vec::new();
        for (ci, c) in q.case.into_iter().enumerate() {
            let g = |x: &str| f(&format!("case[{ci}].{x}"));
            let (obs_low, obs_high) = resolve_box(
                &err,
                &g,
                dir,
                model,
                Some(c.obs_low),
                Some(c.obs_high),
                None,
                None,
            )?;
            let mut clause = Vec::new();
            for (k, q) in c.clause.into_iter().enumerate() {
                if q.a.len() != n_out {
                    return Err(err(
                        &g(&format!("clause[{k}].a")),
                        format!("has {} coefficients, but y has {n_out} values", q.a.len()),
                    ));
                }
                if !(q.b.is_finite() && q.a.iter().all(|v| v.is_finite())) {
                    return Err(err(
                        &g(&format!("clause[{k}]")),
                        "has a value that is not finite".into(),
                    ));
                }
                clause.push(Ineq {
                    a: q.a,
                    b: q.b,
                    strict: q.strict,
                });
            }
            cases.push(Case {
                obs_low,
                obs_high,
                clause,
            });
        }
        queries.push(Query {
            name: q.name.unwrap_or_else(|| format!("query {qi}")),
            cases,
        });
    }
    let units = match raw.units.as_deref() {
        None => None,
        Some("raw") => Some(Units::Raw),
        Some("normalised") => Some(Units::Normalised),
        Some(other) => {
            return Err(err(
                "units",
                format!("is {other:?}, expected \"raw\" or \"normalised\""),
            ))
        }
    };
    Ok(Spec {
        options,
        properties,
        queries,
        robustness,
        quantization,
        units,
    })
}

/// An observation box from `obs_low`/`obs_high` or a log, checked against the model.
#[allow(clippy::too_many_arguments)]
fn resolve_box(
    err: &dyn Fn(&str, String) -> SpecError,
    f: &dyn Fn(&str) -> String,
    dir: &Path,
    model: &Model,
    obs_low: Option<Vec<f64>>,
    obs_high: Option<Vec<f64>>,
    box_from_log: Option<&Path>,
    margin: Option<f64>,
) -> Result<(Vec<f64>, Vec<f64>), SpecError> {
    let (obs_low, obs_high) = match (obs_low, obs_high, box_from_log) {
        (Some(l), Some(h), None) => (l, h),
        (None, None, Some(log)) => {
            let log_path = dir.join(log);
            let log = read_log(&log_path).map_err(|e| err(&f("box_from_log"), e.to_string()))?;
            if log.steps.is_empty() {
                return Err(err(
                    &f("box_from_log"),
                    format!("{} has no steps", log_path.display()),
                ));
            }
            let margin = margin.unwrap_or(0.1);
            if !(margin.is_finite() && margin >= 0.0) {
                return Err(err(&f("margin"), format!("is {margin}, expected ≥ 0")));
            }
            let d = log.steps[0].obs.len();
            let (mut l, mut h) = (vec![f64::INFINITY; d], vec![f64::NEG_INFINITY; d]);
            for (i, s) in log.steps.iter().enumerate() {
                for (j, v) in s.obs.iter().enumerate().take(d) {
                    // min/max would skip a NaN silently and an infinity
                    // would become a box no bound can use.
                    if !v.is_finite() {
                        return Err(err(
                            &f("box_from_log"),
                            format!(
                                "{}: message[{i}] (episode {}, step {}) has obs[{j}] = {v}; a box from a log needs finite observations",
                                log_path.display(),
                                s.episode,
                                s.step
                            ),
                        ));
                    }
                    l[j] = l[j].min(f64::from(*v));
                    h[j] = h[j].max(f64::from(*v));
                }
            }
            widen(&mut l, &mut h, margin);
            (l, h)
        }
        (_, _, Some(_)) => {
            return Err(err(
                &f("box_from_log"),
                "give either box_from_log or obs_low and obs_high, not both".into(),
            ))
        }
        _ => {
            return Err(err(
                &f("obs_low"),
                "give obs_low and obs_high (or box_from_log)".into(),
            ))
        }
    };
    // A history model also takes a window box: one side per slot, oldest first.
    let window = model.history.map_or(0, |k| k * model.obs_dim);
    for (name, v) in [("obs_low", &obs_low), ("obs_high", &obs_high)] {
        if v.len() != model.obs_dim && !(v.len() == window && obs_low.len() == obs_high.len()) {
            return Err(err(
                &f(name),
                format!(
                    "has {} entries, but the model observes {} values: give one bound per observation, in the model's order (model.json `obs_dim` = {}), or take the box from a log with box_from_log = \"run.mcap\"",
                    v.len(),
                    model.obs_dim,
                    model.obs_dim
                ),
            ));
        }
        if let Some(j) = v.iter().position(|x| !x.is_finite()) {
            return Err(err(
                &format!("{}[{j}]", f(name)),
                format!("is {}, expected a finite number", v[j]),
            ));
        }
    }
    if let Some(j) = (0..obs_low.len()).find(|j| obs_low[*j] > obs_high[*j]) {
        return Err(err(
            &format!("{}[{j}]", f("obs_low")),
            format!(
                "is {} > obs_high[{j}] = {}: the box is empty",
                obs_low[j], obs_high[j]
            ),
        ));
    }
    Ok((obs_low, obs_high))
}

/// Widens the box `[low, high]` by `margin` of each side's range on both
/// sides (a range of zero counts as 10⁻³ of the entry's magnitude, at
/// least 10⁻³): how `box_from_log` and `margin` make a spec's box.
pub fn widen(low: &mut [f64], high: &mut [f64], margin: f64) {
    for (l, h) in low.iter_mut().zip(high.iter_mut()) {
        let pad = margin * (*h - *l).max(1e-3 * l.abs().max(h.abs()).max(1.0));
        *l -= pad;
        *h += pad;
    }
}
