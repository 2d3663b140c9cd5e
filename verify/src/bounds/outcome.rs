//! What certification answers: per-method bounds on a region, how a property ended, and the per-property record.

use serde::Serialize;

use super::attack::Point;
use super::lp::{LpError, LpStats};
use super::Property;

/// Bounds on the pre-head value and on the action, from one method.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MethodBound {
    /// `[lo, hi]` of the head's input `k`.
    pub pre_head: [f64; 2],
    /// `[lo, hi]` of the action after the runtime's head.
    pub action: [f32; 2],
}

/// Per-method bounds on one region.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bounded {
    /// Interval bound propagation.
    pub ibp: MethodBound,
    /// Linear bounds, if run.
    pub crown: Option<MethodBound>,
    /// Linear bounds with optimised lower slopes (α-CROWN), if run.
    pub alpha_crown: Option<MethodBound>,
    /// LP, if run: a bound, or why there is none. In JSON
    /// `{"status": "solved", "pre_head", "action"}` or `{"status": "failed", "reason"}`.
    #[serde(serialize_with = "lp_json")]
    pub lp: Option<Result<MethodBound, LpError>>,
}

fn lp_json<S: serde::Serializer>(
    lp: &Option<Result<MethodBound, LpError>>,
    s: S,
) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    match lp {
        None => s.serialize_none(),
        Some(Ok(m)) => {
            let mut map = s.serialize_map(Some(3))?;
            map.serialize_entry("status", "solved")?;
            map.serialize_entry("pre_head", &m.pre_head)?;
            map.serialize_entry("action", &m.action)?;
            map.end()
        }
        Some(Err(reason)) => {
            let mut map = s.serialize_map(Some(2))?;
            map.serialize_entry("status", "failed")?;
            map.serialize_entry("reason", &reason.to_string())?;
            map.end()
        }
    }
}

impl Bounded {
    /// The tightest action interval over the methods that gave one.
    pub fn best(&self) -> [f32; 2] {
        let mut b = self.ibp.action;
        for m in [
            self.crown,
            self.alpha_crown,
            self.lp.clone().and_then(Result::ok),
        ]
        .into_iter()
        .flatten()
        {
            b = [b[0].max(m.action[0]), b[1].min(m.action[1])];
        }
        b
    }
}

/// How a property ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Status {
    /// Proved for every point of the box.
    Certified {
        /// The method that proved it (`ibp`, `crown`, `lp` or `bab`).
        by: String,
    },
    /// A point of the box where the controller's action leaves the limits
    /// (re-run through the interpreter).
    Violated {
        /// The point and the action there.
        counterexample: Point,
    },
    /// Neither proved nor refuted within the budget.
    Unknown {
        /// Why.
        reason: String,
    },
}

/// Branch-and-bound statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct BabStats {
    /// Regions bounded.
    pub branches: usize,
    /// Regions proved.
    pub certified: usize,
    /// Candidate counterexamples that did not reproduce on the interpreter
    /// (the search went on splitting their regions).
    pub unconfirmed: usize,
    /// Regions left open when the search stopped.
    pub open: usize,
    /// Deepest split.
    pub depth: usize,
}

/// The outcome for one property.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PropertyResult {
    /// The property.
    pub property: Property,
    /// The hidden-state box of a recurrent policy (`[−1, 1]` per unit), if any.
    pub hidden_box: Option<[f64; 2]>,
    /// Outcome.
    #[serde(flatten)]
    pub status: Status,
    /// Each method's bounds on the whole box.
    pub bounds: Bounded,
    /// Branch and bound, if it ran.
    pub bab: Option<BabStats>,
    /// Clarabel.
    pub lp: LpStats,
    /// Interpreter evaluations of the search.
    pub evaluations: usize,
    /// Wall time (s).
    pub seconds: f64,
}
