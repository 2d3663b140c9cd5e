//! The replay report: what was compared, the largest error per action channel, the first divergence, pass or fail.

use std::fmt;
use std::path::Path;

use serde::Serialize;

use super::tolerance::{ulps, Tolerance};
use crate::log::Step;

/// The largest error seen on one action channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ChannelStats {
    /// Largest `|expected − got|`.
    pub max_abs_error: f64,
    /// Largest distance in f32 ULPs (`u64::MAX` if a NaN appeared).
    pub max_ulp: u64,
    /// Steps on which this channel was outside the tolerance.
    pub mismatches: usize,
}

/// The first step at which the controller left the tolerance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Divergence {
    /// Position in the log (0-based, over the compared steps).
    pub index: usize,
    /// The step's `episode`.
    pub episode: u64,
    /// The step's `step`.
    pub step: u64,
    /// The step's `log_time` (ns).
    pub log_time: u64,
    /// First channel outside the tolerance.
    pub channel: usize,
    /// The observation the controller was given.
    pub obs: Vec<f32>,
    /// The logged action.
    pub expected: Vec<f32>,
    /// The controller's action.
    pub got: Vec<f32>,
}

/// The first observation with a NaN or infinite entry. The controller's
/// action there is its head's documented fallback (a continuous action's
/// midpoint, a categorical's first index), not a decision on data; the log
/// matching it says nothing about the sensor that produced it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NonFiniteObs {
    /// Position in the log.
    pub index: usize,
    /// The step's `episode`.
    pub episode: u64,
    /// The step's `step`.
    pub step: u64,
    /// The observation entry.
    pub entry: usize,
    /// Its value, `NaN`, `inf` or `-inf` (JSON has no number for them).
    pub value: String,
}

/// The outcome of one replay.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// `"gpo-replay-report"`.
    pub format: &'static str,
    /// `1`.
    pub version: u32,
    /// The log replayed.
    pub log: String,
    /// What was checked.
    pub controller: String,
    /// The comparison rule.
    pub tolerance: Tolerance,
    /// The rule in words.
    pub tolerance_text: String,
    /// Why this rule was chosen (given, or the default for the log's kind).
    pub tolerance_reason: String,
    /// Steps compared.
    pub steps: usize,
    /// Episodes (controller resets).
    pub episodes: usize,
    /// Per action channel.
    pub channels: Vec<ChannelStats>,
    /// Steps with any channel outside the tolerance.
    pub mismatched_steps: usize,
    /// The first such step.
    pub first_divergence: Option<Divergence>,
    /// The model hash the log names.
    pub log_model_sha256: Option<String>,
    /// The hash of the model replayed.
    pub model_sha256: Option<String>,
    /// Seconds the controller spent producing all actions.
    pub controller_seconds: f64,
    /// Steps whose observation has a NaN or infinite entry.
    pub non_finite_obs: usize,
    /// The first of them.
    pub first_non_finite: Option<NonFiniteObs>,
    /// Every step within the tolerance (and at least one step compared).
    pub passed: bool,
}

impl Report {
    /// Compares `actions` with the logged ones (`starts`: episode starts).
    pub fn compare(
        steps: &[Step],
        actions: &[Vec<f32>],
        starts: &[bool],
        tol: Tolerance,
    ) -> Report {
        let width = steps.first().map_or(0, |s| s.action.len());
        let mut channels = vec![
            ChannelStats {
                max_abs_error: 0.0,
                max_ulp: 0,
                mismatches: 0
            };
            width
        ];
        let (mut mismatched, mut first) = (0, None);
        for (i, (s, got)) in steps.iter().zip(actions).enumerate() {
            let mut bad = None;
            for (c, stats) in channels.iter_mut().enumerate() {
                let (e, g) = (s.action[c], got.get(c).copied().unwrap_or(f32::NAN));
                let d = (f64::from(e) - f64::from(g)).abs();
                stats.max_abs_error = if d.is_nan() {
                    f64::INFINITY
                } else {
                    stats.max_abs_error.max(d)
                };
                stats.max_ulp = stats.max_ulp.max(ulps(e, g));
                if !tol.accepts(e, g) || got.len() != width {
                    stats.mismatches += 1;
                    bad = bad.or(Some(c));
                }
            }
            if let Some(channel) = bad {
                mismatched += 1;
                first = first.or_else(|| {
                    Some(Divergence {
                        index: i,
                        episode: s.episode,
                        step: s.step,
                        log_time: s.log_time,
                        channel,
                        obs: s.obs.clone(),
                        expected: s.action.clone(),
                        got: got.clone(),
                    })
                });
            }
        }
        let compared = steps.len().min(actions.len());
        let mut bad_obs = steps[..compared].iter().enumerate().filter_map(|(i, s)| {
            let entry = s.obs.iter().position(|v| !v.is_finite())?;
            Some(NonFiniteObs {
                index: i,
                episode: s.episode,
                step: s.step,
                entry,
                value: s.obs[entry].to_string(),
            })
        });
        let first_non_finite = bad_obs.next();
        let non_finite_obs = first_non_finite.iter().count() + bad_obs.count();
        Report {
            format: "gpo-replay-report",
            version: 1,
            log: String::new(),
            controller: String::new(),
            tolerance: tol,
            tolerance_text: tol.describe(),
            tolerance_reason: String::new(),
            steps: compared,
            episodes: starts.iter().take(compared).filter(|s| **s).count(),
            channels,
            mismatched_steps: mismatched,
            first_divergence: first,
            log_model_sha256: None,
            model_sha256: None,
            controller_seconds: 0.0,
            non_finite_obs,
            first_non_finite,
            passed: mismatched == 0
                && compared > 0
                && compared == steps.len()
                && actions.len() == steps.len(),
        }
    }

    /// The report as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }

    /// The report as a JUnit XML document: one suite, one test case, failed
    /// with the first divergence as its message.
    pub fn to_junit(&self) -> Result<String, super::ReplayError> {
        use quick_junit::{NonSuccessKind, Report as JReport, TestCase, TestCaseStatus, TestSuite};
        let name = format!("replay {}", self.log);
        let status = if self.passed {
            TestCaseStatus::success()
        } else {
            let mut s = TestCaseStatus::non_success(NonSuccessKind::Failure);
            s.set_message(self.verdict());
            s.set_type("replay mismatch");
            s.set_description(self.to_string());
            s
        };
        let mut case = TestCase::new(name.clone(), status);
        case.set_classname("gpo.verify.replay");
        case.set_time(std::time::Duration::from_secs_f64(
            self.controller_seconds.max(0.0),
        ));
        case.set_assertions(self.steps * self.channels.len().max(1));
        case.set_system_out(self.to_string());
        let mut suite = TestSuite::new("gpo verify replay");
        suite.add_test_case(case);
        let mut report = JReport::new("gpo");
        report.add_test_suite(suite);
        report.to_string().map_err(|e| super::ReplayError::Junit {
            message: e.to_string(),
        })
    }

    /// One line: passed or where it failed, and any non-finite observations.
    pub fn verdict(&self) -> String {
        let base = self.verdict_of_actions();
        match &self.first_non_finite {
            None => base,
            Some(n) => format!(
                "{base}; WARNING: {} step(s) had a non-finite observation, first at step {} (episode {}, step {}): obs[{}] = {}, where the action is the head's fallback, not a decision",
                self.non_finite_obs, n.index, n.episode, n.step, n.entry, n.value
            ),
        }
    }

    fn verdict_of_actions(&self) -> String {
        match (&self.first_divergence, self.passed) {
            (_, true) => format!("PASS: {} steps, {} episodes, {}", self.steps, self.episodes, self.tolerance_text),
            (Some(d), false) => format!(
                "FAIL: {} of {} steps outside {}; first at step {} (episode {}, step {}), channel {}: expected {:?}, got {:?}",
                self.mismatched_steps, self.steps, self.tolerance_text, d.index, d.episode, d.step, d.channel,
                d.expected[d.channel], d.got.get(d.channel).copied().unwrap_or(f32::NAN)
            ),
            (None, false) => format!("FAIL: {} steps compared, nothing to compare or actions missing", self.steps),
        }
    }

    /// Writes `text` to `path` atomically.
    pub fn write(path: &Path, text: &str) -> std::io::Result<()> {
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let (mut tmp, _token) = gpo_export::temporaries::create(|| {
            let t = tempfile::NamedTempFile::new_in(dir)?;
            let p = t.path().to_owned();
            Ok((t, p))
        })?;
        std::io::Write::write_all(&mut tmp, text.as_bytes())?;
        tmp.persist(path).map_err(|e| e.error)?;
        Ok(())
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "log:        {}", self.log)?;
        writeln!(f, "controller: {}", self.controller)?;
        writeln!(
            f,
            "tolerance:  {} ({})",
            self.tolerance_text, self.tolerance_reason
        )?;
        match (&self.log_model_sha256, &self.model_sha256) {
            (Some(a), Some(b)) if a != b => {
                writeln!(f, "note:       the log names model {a}, this is {b}")?;
            }
            _ => {}
        }
        writeln!(
            f,
            "steps:      {} in {} episodes",
            self.steps, self.episodes
        )?;
        for (c, s) in self.channels.iter().enumerate() {
            let ulp = if s.max_ulp == u64::MAX {
                "NaN".to_string()
            } else {
                s.max_ulp.to_string()
            };
            writeln!(
                f,
                "action[{c}]:  max |Δ| {:.3e}, max {ulp} ULP, {} mismatched",
                s.max_abs_error, s.mismatches
            )?;
        }
        if let Some(d) = &self.first_divergence {
            writeln!(
                f,
                "first divergence: step {} (episode {}, step {}, t = {} ns)",
                d.index, d.episode, d.step, d.log_time
            )?;
            writeln!(f, "  obs      {:?}", d.obs)?;
            writeln!(f, "  expected {:?}", d.expected)?;
            writeln!(f, "  got      {:?}", d.got)?;
        }
        write!(f, "{}", self.verdict())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn step(i: u64, obs: Vec<f32>, action: f32) -> Step {
        Step {
            log_time: i,
            episode: 0,
            step: i,
            obs,
            action: vec![action],
            applied: None,
            state: None,
            reward: None,
            done: None,
        }
    }

    #[test]
    fn non_finite_observations_are_reported_even_when_the_actions_match() {
        let steps = vec![
            step(0, vec![0.5, 1.0], 0.25),
            step(1, vec![f32::NAN, 1.0], 0.0),
            step(2, vec![0.5, f32::INFINITY], 0.0),
        ];
        let actions: Vec<Vec<f32>> = steps.iter().map(|s| s.action.clone()).collect();
        let r = Report::compare(&steps, &actions, &[true, false, false], Tolerance::Exact);
        assert!(r.passed);
        assert_eq!(r.non_finite_obs, 2);
        let n = r.first_non_finite.as_ref().unwrap();
        assert_eq!((n.index, n.entry, n.value.as_str()), (1, 0, "NaN"));
        let v = r.verdict();
        assert!(
            v.starts_with("PASS") && v.contains("WARNING: 2 step(s)"),
            "{v}"
        );
        assert!(r.to_json().contains("\"non_finite_obs\": 2"));
        let clean = Report::compare(&steps[..1], &actions[..1], &[true], Tolerance::Exact);
        assert!(!clean.verdict().contains("WARNING") && clean.first_non_finite.is_none());
    }
}
