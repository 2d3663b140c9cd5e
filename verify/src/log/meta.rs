//! The `gpo` metadata record of a log: what produced it and whether its actions are a bit-exact reference.

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

/// Metadata record name.
pub const METADATA_NAME: &str = "gpo";
/// `format` value.
pub const LOG_FORMAT: &str = "gpo-log";
/// `version` this build reads and writes.
pub const LOG_VERSION: u32 = 1;

/// Where a log's `action` values came from, which decides the default replay tolerance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reference {
    /// Computed by the frozen learner with `gpo-runtime` arithmetic (the
    /// interpreter): the generated controller must reproduce every bit.
    BitExact,
    /// Produced elsewhere (the trainer's batched f64 forward pass, a robot, a
    /// ROS 2 stack): compared within a tolerance.
    External,
}

/// How the simulator was driven during the rollout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Driving {
    /// The deployed action itself.
    Deterministic,
    /// A sample from the learner's distribution (logged as `applied`);
    /// `action` is still the deployed action for that observation.
    Sampled,
}

/// The kind of action the log stores.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionKind {
    /// Actuator values.
    Continuous,
    /// `[index]`.
    Discrete,
}

macro_rules! names {
    ($t:ty, $($v:path => $s:literal),+) => {
        impl fmt::Display for $t {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(match self { $($v => $s),+ })
            }
        }
        impl FromStr for $t {
            type Err = crate::UnknownName;
            fn from_str(s: &str) -> Result<Self, crate::UnknownName> {
                match s {
                    $($s => Ok($v),)+
                    other => Err(crate::UnknownName::new(concat!("a ", stringify!($t)), other, &[$($s),+])),
                }
            }
        }
    };
}
/// `is "x", expected one of a, b`: the message after the field's name.
fn expected_one_of(e: crate::UnknownName) -> String {
    format!("is {:?}, expected one of {}", e.name, e.known.join(", "))
}

names!(Reference, Reference::BitExact => "bit-exact", Reference::External => "external");
names!(Driving, Driving::Deterministic => "deterministic", Driving::Sampled => "sampled");
names!(ActionKind, ActionKind::Continuous => "continuous", ActionKind::Discrete => "discrete");

/// The `gpo` metadata record (MCAP metadata is a string map; numbers are decimal).
#[derive(Debug, Clone, PartialEq)]
pub struct LogMeta {
    /// sha256 of the `model.json` whose learner acted (hex).
    pub model_sha256: String,
    /// Task name.
    pub task: String,
    /// Rollout seed.
    pub seed: u64,
    /// Observation length `O`.
    pub obs_dim: usize,
    /// Action length (`1` for a discrete action).
    pub action_dim: usize,
    /// Privileged state length, if the log carries it.
    pub state_dim: Option<usize>,
    /// Continuous or discrete.
    pub action: ActionKind,
    /// Whether `action` is a bit-exact reference.
    pub reference: Reference,
    /// How the simulator was driven.
    pub driving: Driving,
    /// Seconds per step.
    pub dt: f64,
    /// The program that wrote the log, e.g. `gpo rollout 0.1.0`.
    pub writer: String,
    /// How the actions were computed, in words.
    pub source: String,
}

impl LogMeta {
    /// The metadata map.
    pub fn to_map(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        let mut put = |k: &str, v: String| {
            m.insert(k.to_string(), v);
        };
        put("format", LOG_FORMAT.into());
        put("version", LOG_VERSION.to_string());
        put("model_sha256", self.model_sha256.clone());
        put("task", self.task.clone());
        put("seed", self.seed.to_string());
        put("obs_dim", self.obs_dim.to_string());
        put("action_dim", self.action_dim.to_string());
        if let Some(s) = self.state_dim {
            put("state_dim", s.to_string());
        }
        put("action", self.action.to_string());
        put("reference", self.reference.to_string());
        put("actions", self.driving.to_string());
        put("dt", format!("{:?}", self.dt));
        put("writer", self.writer.clone());
        put("source", self.source.clone());
        m
    }

    /// Parses the map; the error names the key (`Err((key, reason))`).
    pub fn from_map(m: &BTreeMap<String, String>) -> Result<LogMeta, (String, String)> {
        let get = |k: &str| {
            m.get(k)
                .ok_or_else(|| (k.to_string(), "is missing".to_string()))
        };
        let parse = |k: &str| -> Result<u64, (String, String)> {
            let v = get(k)?;
            v.parse::<u64>().map_err(|_| {
                (
                    k.to_string(),
                    format!("is {v:?}, expected a non-negative integer"),
                )
            })
        };
        let named = |k: &str| get(k).map(String::as_str);
        let fmt_ = named("format")?;
        if fmt_ != LOG_FORMAT {
            return Err((
                "format".into(),
                format!("is {fmt_:?}, expected {LOG_FORMAT:?}"),
            ));
        }
        let version = parse("version")?;
        if version != u64::from(LOG_VERSION) {
            return Err((
                "version".into(),
                format!(
                    "is {version}; this build reads version {LOG_VERSION} (format {LOG_FORMAT})"
                ),
            ));
        }
        let dim = |k: &str| parse(k).map(|v| v as usize);
        let dt_s = named("dt")?;
        let dt = dt_s
            .parse::<f64>()
            .ok()
            .filter(|d| d.is_finite() && *d > 0.0)
            .ok_or_else(|| {
                (
                    "dt".to_string(),
                    format!("is {dt_s:?}, expected a positive number"),
                )
            })?;
        Ok(LogMeta {
            model_sha256: get("model_sha256")?.clone(),
            task: get("task")?.clone(),
            seed: parse("seed")?,
            obs_dim: dim("obs_dim")?,
            action_dim: dim("action_dim")?,
            state_dim: if m.contains_key("state_dim") {
                Some(dim("state_dim")?)
            } else {
                None
            },
            action: named("action")?
                .parse()
                .map_err(|r| ("action".to_string(), expected_one_of(r)))?,
            reference: named("reference")?
                .parse()
                .map_err(|r| ("reference".to_string(), expected_one_of(r)))?,
            driving: named("actions")?
                .parse()
                .map_err(|r| ("actions".to_string(), expected_one_of(r)))?,
            dt,
            writer: get("writer")?.clone(),
            source: get("source")?.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn meta() -> LogMeta {
        LogMeta {
            model_sha256: "ab".repeat(32),
            task: "cartpole-hard".into(),
            seed: 7,
            obs_dim: 2,
            action_dim: 1,
            state_dim: Some(4),
            action: ActionKind::Continuous,
            reference: Reference::BitExact,
            driving: Driving::Deterministic,
            dt: 0.02,
            writer: "test".into(),
            source: "test".into(),
        }
    }

    #[test]
    fn round_trips() {
        assert_eq!(LogMeta::from_map(&meta().to_map()).unwrap(), meta());
    }

    #[test]
    fn errors_name_the_key() {
        let mut m = meta().to_map();
        m.insert("version".into(), "9".into());
        let (k, r) = LogMeta::from_map(&m).unwrap_err();
        assert_eq!(k, "version");
        assert!(r.contains('9') && r.contains("version 1"), "{r}");
        let mut m = meta().to_map();
        m.insert("reference".into(), "maybe".into());
        let (k, r) = LogMeta::from_map(&m).unwrap_err();
        assert_eq!(k, "reference");
        assert!(r.contains("bit-exact"), "{r}");
        let mut m = meta().to_map();
        m.remove("obs_dim");
        assert_eq!(LogMeta::from_map(&m).unwrap_err().0, "obs_dim");
        let mut m = meta().to_map();
        m.insert("dt".into(), "-1".into());
        assert_eq!(LogMeta::from_map(&m).unwrap_err().0, "dt");
    }
}
