//! `certificate.json`: per property the status, each method's bounds, solver statistics and time, for one model.

use serde::Serialize;

use super::quant::{QuantResult, QuantStatus};
use super::query::{Answer, QueryResult};
use super::robust::{RobustResult, RobustStatus};
use super::{Options, PropertyResult, Status};

/// The document `gpo verify bounds --json` writes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Certificate {
    /// `"gpo-certificate"`.
    pub format: &'static str,
    /// `1`.
    pub version: u32,
    /// sha256 of the `model.json` certified.
    pub model_sha256: String,
    /// The model file.
    pub model: String,
    /// The spec file.
    pub spec: String,
    /// Methods and budgets used.
    pub options: Options,
    /// In spec order.
    pub properties: Vec<PropertyResult>,
    /// Output properties and queries, in spec order (absent when none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub queries: Vec<QueryResult>,
    /// Sensor-noise robustness properties, in spec order (absent when none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub robustness: Vec<RobustResult>,
    /// The quantised model the `epsilon` properties were checked against (its file and sha256).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quantized: Option<[String; 2]>,
    /// int8-versus-float properties, in spec order (absent when none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub quantization: Vec<QuantResult>,
    /// Every required property certified (every query `unsat`); findings
    /// (`required = false`) do not count.
    pub all_certified: bool,
    /// Wall time (s).
    pub seconds: f64,
}

impl Certificate {
    /// Assembles the document.
    pub fn new(
        model_sha256: String,
        model: String,
        spec: String,
        options: Options,
        properties: Vec<PropertyResult>,
        seconds: f64,
    ) -> Self {
        let all = properties
            .iter()
            .filter(|p| p.property.required)
            .all(|p| matches!(p.status, Status::Certified { .. }));
        Certificate {
            format: "gpo-certificate",
            version: 1,
            model_sha256,
            model,
            spec,
            options,
            properties,
            queries: Vec::new(),
            robustness: Vec::new(),
            quantized: None,
            quantization: Vec::new(),
            all_certified: all,
            seconds,
        }
    }

    /// Adds the output properties' and queries' results.
    pub fn set_queries(&mut self, queries: Vec<QueryResult>) {
        self.all_certified &= queries
            .iter()
            .all(|q| matches!(q.answer, Answer::Unsat { .. }));
        self.queries = queries;
    }

    /// Adds the robustness properties' results (findings, `required =
    /// false`, do not count).
    pub fn set_robustness(&mut self, robustness: Vec<RobustResult>) {
        self.all_certified &= robustness
            .iter()
            .filter(|r| r.property.required)
            .all(RobustResult::certified);
        self.robustness = robustness;
    }

    /// Adds the `epsilon` properties' results and the quantised model they
    /// were checked against (`[file, sha256]`).
    pub fn set_quantization(&mut self, quantized: Option<[String; 2]>, results: Vec<QuantResult>) {
        self.all_certified &= results
            .iter()
            .filter(|r| r.property.required)
            .all(QuantResult::certified);
        self.quantized = quantized;
        self.quantization = results;
    }

    /// Whether a required property or a query was refuted by a confirmed
    /// counterexample (as opposed to left unknown when the budget ran out).
    pub fn any_violated(&self) -> bool {
        self.properties
            .iter()
            .any(|p| p.property.required && matches!(p.status, Status::Violated { .. }))
            || self
                .queries
                .iter()
                .any(|q| matches!(q.answer, Answer::Sat { .. }))
            || self
                .robustness
                .iter()
                .any(|r| r.property.required && matches!(r.status, RobustStatus::Violated { .. }))
            || self
                .quantization
                .iter()
                .any(|r| r.property.required && matches!(r.status, QuantStatus::Violated { .. }))
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }
}
