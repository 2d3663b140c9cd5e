//! A bound property (action `k` within limits over an observation box) and its check against the model it is posed on.

use gpo_export::model::Model;
use serde::Serialize;

/// One property: action `k` within `[low, high]` for every observation in the box.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Property {
    /// Name for reports.
    pub name: String,
    /// Action index (an index into the head's input: a continuous action,
    /// or a logit of a categorical head).
    pub action: usize,
    /// Limits.
    pub low: f32,
    /// Limits.
    pub high: f32,
    /// Observation box, raw units: one entry per observation, or for a
    /// history model with window `k` optionally one per window slot
    /// (`k·obs_dim`, oldest slot first: a *window box*, which can say that
    /// a value moves across the window).
    pub obs_low: Vec<f64>,
    /// Observation box, raw units.
    pub obs_high: Vec<f64>,
    /// Whether a property that is not certified fails the check (exit 1);
    /// `false` makes it a finding that is reported but does not fail.
    pub required: bool,
}

/// Why a property cannot be posed on a model. Each names the property, the
/// field and the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PropertyError {
    /// `action` is not an output of the model.
    #[error("property {property:?}: action {action} does not exist (the model has {actions})")]
    Action {
        /// The property's name.
        property: String,
        /// The index given.
        action: usize,
        /// How many the model has.
        actions: usize,
    },
    /// A box side has the wrong length.
    #[error("property {property:?}: {field} has {len} entries, expected {expected} (a box: one per observation, or per window slot of a history model; a clause row: one per output)")]
    Length {
        /// The property's name.
        property: String,
        /// `obs_low` or `obs_high` (of a query: `case[i].obs_low`, `case[i].clause[j].a`).
        field: String,
        /// Entries given.
        len: usize,
        /// The model's `obs_dim` (or its window's length).
        expected: usize,
    },
    /// A value is NaN or infinite.
    #[error("property {property:?}: {field} is {value}, which is not a finite number")]
    NotFinite {
        /// The property's name.
        property: String,
        /// The field and entry, e.g. `obs_low[2]`.
        field: String,
        /// The value.
        value: f64,
    },
    /// A value that must be non-negative (and finite) is not.
    #[error("property {property:?}: {field} is {value}, expected a finite number ≥ 0")]
    Negative {
        /// The property's name.
        property: String,
        /// The field and entry, e.g. `robustness.delta[1]`.
        field: String,
        /// The value.
        value: f64,
    },
    /// A box side reaches outside the range a model can stand for.
    #[error("property {property:?}: {field} is [{low}, {high}], outside the quantised model's calibrated input range [{range_low}, {range_high}] (int8 inputs saturate there; calibrate on a box that contains it)")]
    Outside {
        /// The property's name.
        property: String,
        /// `obs box [i]`.
        field: String,
        /// The box side.
        low: f64,
        /// The box side.
        high: f64,
        /// Where the range starts.
        range_low: f64,
        /// Where it ends.
        range_high: f64,
    },
    /// The property cannot be posed on this kind of model.
    #[error("property {property:?}: {reason}")]
    Unsupported {
        /// The property's name.
        property: String,
        /// Why.
        reason: String,
    },
    /// An interval is empty.
    #[error("property {property:?}: {field} is empty ({low} > {high})")]
    Empty {
        /// The property's name.
        property: String,
        /// `limits` or `obs box [i]`.
        field: String,
        /// Its lower end.
        low: f64,
        /// Its upper end.
        high: f64,
    },
}

impl Property {
    /// Checks this property against `model`: the action exists, the box has
    /// one finite, non-empty side per observation and the limits are finite
    /// and ordered. Everything a bound method indexes or divides by is
    /// checked here, so none of them can panic on a property.
    pub fn check(&self, model: &Model) -> Result<(), PropertyError> {
        let property = || self.name.clone();
        let actions = model.head.input_dim();
        if self.action >= actions {
            return Err(PropertyError::Action {
                property: property(),
                action: self.action,
                actions,
            });
        }
        check_box(&self.name, &self.obs_low, &self.obs_high, model, "")?;
        for (field, x) in [("low", self.low), ("high", self.high)] {
            if !x.is_finite() {
                return Err(PropertyError::NotFinite {
                    property: property(),
                    field: field.into(),
                    value: f64::from(x),
                });
            }
        }
        if self.low > self.high {
            return Err(PropertyError::Empty {
                property: property(),
                field: "limits".into(),
                low: f64::from(self.low),
                high: f64::from(self.high),
            });
        }
        Ok(())
    }
}

/// Checks an observation box (fields named `{prefix}obs_low`, …): one
/// finite, non-empty side per observation, or per window slot of a history
/// model.
pub(crate) fn check_box(
    name: &str,
    obs_low: &[f64],
    obs_high: &[f64],
    model: &Model,
    prefix: &str,
) -> Result<(), PropertyError> {
    let d = model.obs_dim;
    let window = model.history.unwrap_or(1) * d;
    let expected = if obs_low.len() == window { window } else { d };
    for (field, v) in [("obs_low", obs_low), ("obs_high", obs_high)] {
        if v.len() != expected {
            return Err(PropertyError::Length {
                property: name.into(),
                field: format!("{prefix}{field}"),
                len: v.len(),
                expected,
            });
        }
        if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(PropertyError::NotFinite {
                property: name.into(),
                field: format!("{prefix}{field}[{i}]"),
                value: *x,
            });
        }
    }
    if let Some(i) = (0..expected).find(|&i| obs_low[i] > obs_high[i]) {
        return Err(PropertyError::Empty {
            property: name.into(),
            field: format!("{prefix}obs box [{i}]"),
            low: obs_low[i],
            high: obs_high[i],
        });
    }
    Ok(())
}

/// Checks a query's cases against `model` as [`Property::check`] does a
/// property's box, and every clause row's length and finiteness.
pub fn check_query(q: &super::query::Query, model: &Model) -> Result<(), PropertyError> {
    let outputs = super::query::output_dim(&model.head);
    for (i, c) in q.cases.iter().enumerate() {
        check_box(
            &q.name,
            &c.obs_low,
            &c.obs_high,
            model,
            &format!("case[{i}]."),
        )?;
        for (j, row) in c.clause.iter().enumerate() {
            let field = format!("case[{i}].clause[{j}].a");
            if row.a.len() != outputs {
                return Err(PropertyError::Length {
                    property: q.name.clone(),
                    field,
                    len: row.a.len(),
                    expected: outputs,
                });
            }
            if let Some(v) = row.a.iter().chain([&row.b]).find(|v| !v.is_finite()) {
                return Err(PropertyError::NotFinite {
                    property: q.name.clone(),
                    field: format!("case[{i}].clause[{j}]"),
                    value: *v,
                });
            }
        }
    }
    Ok(())
}
