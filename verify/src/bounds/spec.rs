//! `spec.toml`: the properties `gpo verify bounds` proves, validated against the model.
//!
//! ```toml
//! [options]                      # optional; these are the defaults
//! methods = ["ibp", "crown", "lp", "bab", "attack"]   # or "lp-tighten"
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
//! obs_high = [2.4, 0.3]
//!
//! [[property]]
//! name = "force over the logged range"
//! action = 0
//! limits = [-1.0, 1.0]
//! box_from_log = "run.mcap"      # relative to this file
//! margin = 0.1                   # fraction of each observed range added on both sides
//! ```

use std::path::{Path, PathBuf};

use gpo_export::model::{ActionHead, Model};
use serde::Deserialize;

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
    action: usize,
    limits: [f64; 2],
    obs_low: Option<Vec<f64>>,
    obs_high: Option<Vec<f64>>,
    box_from_log: Option<PathBuf>,
    margin: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    options: Option<RawOptions>,
    property: Vec<RawProperty>,
}

/// A parsed, validated spec.
#[derive(Debug, Clone, PartialEq)]
pub struct Spec {
    /// Methods and budgets.
    pub options: Options,
    /// The properties, boxes resolved.
    pub properties: Vec<Property>,
}

/// Reads and validates `path` against `model`.
pub fn load(path: &Path, model: &Model) -> Result<Spec, SpecError> {
    let err = |field: &str, reason: String| SpecError {
        path: path.to_path_buf(),
        field: field.to_string(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err("(file)", e.to_string()))?;
    let de = toml::Deserializer::new(&text);
    let raw: RawSpec = serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        err(&field, e.into_inner().message().trim().to_string())
    })?;
    let mut options = Options::default();
    if let Some(o) = raw.options {
        if let Some(m) = o.methods {
            options = options.select(&m).map_err(|r| err("options.methods", r))?;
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
    if raw.property.is_empty() {
        return Err(err(
            "property",
            "is empty: give at least one [[property]]".into(),
        ));
    }
    let (low, _) = match &model.head {
        ActionHead::TanhGaussianMean { low, high } | ActionHead::GaussianMean { low, high } => {
            (low, high)
        }
        ActionHead::CategoricalArgmax { .. } => {
            return Err(err(
                "property",
                "the model's actions are discrete (argmax): action limits do not apply".into(),
            ))
        }
    };
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut properties = Vec::new();
    for (i, p) in raw.property.into_iter().enumerate() {
        let f = |x: &str| format!("property[{i}].{x}");
        if p.action >= low.len() {
            return Err(err(
                &f("action"),
                format!("is {}, but the model has {} actions", p.action, low.len()),
            ));
        }
        let [lo, hi] = p.limits;
        if !(lo.is_finite() && hi.is_finite()) || lo > hi {
            return Err(err(
                &f("limits"),
                format!("is [{lo}, {hi}]: need finite low ≤ high"),
            ));
        }
        let (obs_low, obs_high) = match (p.obs_low, p.obs_high, &p.box_from_log) {
            (Some(l), Some(h), None) => (l, h),
            (None, None, Some(log)) => {
                let log_path = dir.join(log);
                let log =
                    read_log(&log_path).map_err(|e| err(&f("box_from_log"), e.to_string()))?;
                if log.steps.is_empty() {
                    return Err(err(
                        &f("box_from_log"),
                        format!("{} has no steps", log_path.display()),
                    ));
                }
                let margin = p.margin.unwrap_or(0.1);
                if !(margin.is_finite() && margin >= 0.0) {
                    return Err(err(&f("margin"), format!("is {margin}, expected ≥ 0")));
                }
                let d = log.steps[0].obs.len();
                let (mut l, mut h) = (vec![f64::INFINITY; d], vec![f64::NEG_INFINITY; d]);
                for s in &log.steps {
                    for (j, v) in s.obs.iter().enumerate().take(d) {
                        l[j] = l[j].min(f64::from(*v));
                        h[j] = h[j].max(f64::from(*v));
                    }
                }
                for j in 0..d {
                    let pad =
                        margin * (h[j] - l[j]).max(1e-3 * l[j].abs().max(h[j].abs()).max(1.0));
                    l[j] -= pad;
                    h[j] += pad;
                }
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
        for (name, v) in [("obs_low", &obs_low), ("obs_high", &obs_high)] {
            if v.len() != model.obs_dim {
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
        properties.push(Property {
            name: p
                .name
                .unwrap_or_else(|| format!("action {} in [{lo}, {hi}]", p.action)),
            action: p.action,
            low: lo as f32,
            high: hi as f32,
            obs_low,
            obs_high,
        });
    }
    Ok(Spec {
        options,
        properties,
    })
}
