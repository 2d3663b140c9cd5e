//! One logged control step, `/gpo/step`: its JSON schema and its two encodings (JSON and compact binary).
//!
//! JSON is what Foxglove plots; `f32` fields are written with their shortest
//! round-trip digits and parsed back single-precision (serde_json's
//! `float_roundtrip`), so they come back bit for bit. JSON cannot carry NaN or
//! infinity, so the writer refuses them there; the binary encoding carries any
//! bits. Binary layout, little-endian:
//!
//! ```text
//! u64 episode, u64 step, u8 flags (1 state, 2 reward, 4 done present, 8 done, 16 applied),
//! u16 obs_len, u16 action_len, [u16 state_len], [u16 applied_len],
//! f32 obs[..], f32 action[..], [f32 state[..]], [f32 applied[..]], [f64 reward]
//! ```

use serde::{Deserialize, Serialize};

/// Message encoding of the JSON form (with the `jsonschema` schema below).
pub const JSON_ENCODING: &str = "json";
/// Message encoding of the compact binary form (schemaless).
pub const BINARY_ENCODING: &str = "gpo-step-le";
/// The topic every step is written to.
pub const TOPIC: &str = "/gpo/step";
/// The schema's name.
pub const SCHEMA_NAME: &str = "gpo.Step";

/// The JSON Schema of a step message (draft 2020-12, as Foxglove reads it).
pub const JSON_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "gpo.Step",
  "description": "One control step of a GPO controller: what it saw and what it did.",
  "type": "object",
  "properties": {
    "episode": {"type": "integer", "minimum": 0, "description": "episode index in this log"},
    "step": {"type": "integer", "minimum": 0, "description": "step within the episode; 0 starts an episode"},
    "obs": {"type": "array", "items": {"type": "number"}, "description": "learner observation, raw units, task order"},
    "action": {"type": "array", "items": {"type": "number"}, "description": "the controller's deployed action (a discrete action is its index)"},
    "applied": {"type": "array", "items": {"type": "number"}, "description": "the action sent to the simulator when it differs (sampled rollouts)"},
    "state": {"type": "array", "items": {"type": "number"}, "description": "privileged simulator state (what the guider saw)"},
    "reward": {"type": "number"},
    "done": {"type": "boolean", "description": "the episode ended after this step"}
  },
  "required": ["episode", "step", "obs", "action"]
}"#;

/// One step. `log_time` is the MCAP record time (simulated ns), not part of the body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Step {
    /// MCAP `log_time`: simulated time in nanoseconds since the rollout began.
    #[serde(skip)]
    pub log_time: u64,
    /// Episode index within the log.
    pub episode: u64,
    /// Step within the episode (0 at its start).
    pub step: u64,
    /// Learner observation `[O]`, raw units.
    pub obs: Vec<f32>,
    /// Deployed action `[A]` (`[index]` for a discrete action).
    pub action: Vec<f32>,
    /// The action sent to the simulator, if it was not `action` (sampled rollouts).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub applied: Option<Vec<f32>>,
    /// Privileged state `[S]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state: Option<Vec<f32>>,
    /// Reward received after the action.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward: Option<f64>,
    /// Whether the episode ended after this step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub done: Option<bool>,
}

impl Step {
    /// Every field's value as bits (floats by `to_bits`), for comparing two
    /// decodings exactly: `Debug` prints `-0.0` and `0.0` apart but every
    /// NaN alike. `log_time` is left out (it is not in the body).
    pub fn bit_pattern(&self) -> String {
        let f = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        format!(
            "{} {} {:?} {:?} {:?} {:?} {:?} {:?}",
            self.episode,
            self.step,
            f(&self.obs),
            f(&self.action),
            self.applied.as_deref().map(f),
            self.state.as_deref().map(f),
            self.reward.map(f64::to_bits),
            self.done
        )
    }
}

/// A value that must be finite for JSON, and where it is.
pub(crate) fn first_non_finite(step: &Step) -> Option<(String, f64)> {
    let arrays: [(&str, Option<&Vec<f32>>); 4] = [
        ("obs", Some(&step.obs)),
        ("action", Some(&step.action)),
        ("applied", step.applied.as_ref()),
        ("state", step.state.as_ref()),
    ];
    for (name, v) in arrays {
        if let Some((i, x)) = v
            .into_iter()
            .flatten()
            .enumerate()
            .find(|(_, x)| !x.is_finite())
        {
            return Some((format!("{name}[{i}]"), f64::from(*x)));
        }
    }
    step.reward
        .filter(|r| !r.is_finite())
        .map(|r| ("reward".to_string(), r))
}

/// Why a message body did not decode or encode (the reader adds file and message index).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The JSON body does not parse as a step.
    #[error("{field}: {message}")]
    Json {
        /// Path of the field where parsing stopped (`.` for the document).
        field: String,
        /// serde's description.
        message: String,
    },
    /// The binary body ends inside a field.
    #[error("body ends inside {field}")]
    Truncated {
        /// The field being read.
        field: &'static str,
    },
    /// The binary body's flags byte sets bits the format does not define
    /// (or `done` without `done present`).
    #[error("flags is {flags:#04x}, which has undefined bits")]
    Flags {
        /// The byte found.
        flags: u8,
    },
    /// Bytes follow the last field of a binary body.
    #[error("{count} bytes after the last field")]
    Trailing {
        /// How many.
        count: usize,
    },
    /// A CDR message (ROS 2) is shorter than its 4-byte encapsulation header.
    #[error("{len} bytes: too short for the CDR encapsulation header")]
    CdrHeader {
        /// The message's length.
        len: usize,
    },
    /// A CDR message's encapsulation is not plain CDR.
    #[error("encapsulation {:02x} {:02x} is not plain CDR (00 00 or 00 01)", bytes[0], bytes[1])]
    CdrEncapsulation {
        /// The first two header bytes.
        bytes: [u8; 2],
    },
    /// A CDR body does not decode as the message type.
    #[error("CDR: {message}")]
    Cdr {
        /// The decoder's description.
        message: String,
    },
    /// An array is too long for the binary encoding.
    #[error("{field} has {len} entries, at most 65535 fit")]
    TooLong {
        /// The array.
        field: String,
        /// Its length.
        len: usize,
    },
}

/// The JSON body.
pub fn encode_json(step: &Step) -> Vec<u8> {
    // Serialising a struct of numbers, strings and bools cannot fail.
    serde_json::to_vec(step).unwrap_or_default()
}

/// Parses a JSON body.
pub fn decode_json(data: &[u8]) -> Result<Step, DecodeError> {
    // The one-pass parser for the form writers produce, then serde_json's
    // plain parser: tracking the path costs about as much as the parse
    // itself, and is needed only to name the field of a bad body.
    if let Some(step) = super::json_fast::parse(data) {
        return Ok(step);
    }
    if let Ok(step) = serde_json::from_slice::<Step>(data) {
        return Ok(step);
    }
    let mut de = serde_json::Deserializer::from_slice(data);
    let step: Step = serde_path_to_error::deserialize(&mut de).map_err(|e| DecodeError::Json {
        field: e.path().to_string(),
        message: e.inner().to_string(),
    })?;
    de.end().map_err(|e| DecodeError::Json {
        field: ".".into(),
        message: e.to_string(),
    })?;
    Ok(step)
}

const F_STATE: u8 = 1;
const F_REWARD: u8 = 2;
const F_DONE_PRESENT: u8 = 4;
const F_DONE: u8 = 8;
const F_APPLIED: u8 = 16;

/// The binary body. Arrays longer than `u16::MAX` are an error.
pub fn encode_binary(step: &Step) -> Result<Vec<u8>, DecodeError> {
    let len16 = |name: &str, v: &[f32]| {
        u16::try_from(v.len()).map_err(|_| DecodeError::TooLong {
            field: name.to_owned(),
            len: v.len(),
        })
    };
    let mut flags = 0;
    flags |= if step.state.is_some() { F_STATE } else { 0 };
    flags |= if step.reward.is_some() { F_REWARD } else { 0 };
    flags |= match step.done {
        None => 0,
        Some(false) => F_DONE_PRESENT,
        Some(true) => F_DONE_PRESENT | F_DONE,
    };
    flags |= if step.applied.is_some() { F_APPLIED } else { 0 };
    let floats = step.obs.len()
        + step.action.len()
        + step.state.as_ref().map_or(0, Vec::len)
        + step.applied.as_ref().map_or(0, Vec::len);
    let mut out = Vec::with_capacity(25 + 8 + 4 * floats + 8);
    out.extend_from_slice(&step.episode.to_le_bytes());
    out.extend_from_slice(&step.step.to_le_bytes());
    out.push(flags);
    out.extend_from_slice(&len16("obs", &step.obs)?.to_le_bytes());
    out.extend_from_slice(&len16("action", &step.action)?.to_le_bytes());
    if let Some(s) = &step.state {
        out.extend_from_slice(&len16("state", s)?.to_le_bytes());
    }
    if let Some(a) = &step.applied {
        out.extend_from_slice(&len16("applied", a)?.to_le_bytes());
    }
    let arrays = [
        Some(&step.obs),
        Some(&step.action),
        step.state.as_ref(),
        step.applied.as_ref(),
    ];
    for x in arrays.into_iter().flatten().flatten() {
        out.extend_from_slice(&x.to_le_bytes());
    }
    if let Some(r) = step.reward {
        out.extend_from_slice(&r.to_le_bytes());
    }
    Ok(out)
}

/// Reads fixed-size little-endian fields off the front of a byte slice.
struct Cursor<'a>(&'a [u8]);

impl Cursor<'_> {
    fn take<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], DecodeError> {
        if self.0.len() < N {
            return Err(DecodeError::Truncated { field: what });
        }
        let (head, rest) = self.0.split_at(N);
        self.0 = rest;
        let mut a = [0; N];
        a.copy_from_slice(head);
        Ok(a)
    }

    fn floats(&mut self, n: usize, what: &'static str) -> Result<Vec<f32>, DecodeError> {
        if self.0.len() < 4 * n {
            return Err(DecodeError::Truncated { field: what });
        }
        let (head, rest) = self.0.split_at(4 * n);
        self.0 = rest;
        Ok(head
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }
}

/// Parses a binary body; every length is checked against the bytes present.
pub fn decode_binary(data: &[u8]) -> Result<Step, DecodeError> {
    let mut c = Cursor(data);
    let episode = u64::from_le_bytes(c.take("episode")?);
    let step = u64::from_le_bytes(c.take("step")?);
    let [flags] = c.take::<1>("flags")?;
    if flags & !(F_STATE | F_REWARD | F_DONE_PRESENT | F_DONE | F_APPLIED) != 0
        || (flags & F_DONE != 0 && flags & F_DONE_PRESENT == 0)
    {
        return Err(DecodeError::Flags { flags });
    }
    let obs_len = usize::from(u16::from_le_bytes(c.take("obs_len")?));
    let action_len = usize::from(u16::from_le_bytes(c.take("action_len")?));
    let state_len = if flags & F_STATE != 0 {
        Some(usize::from(u16::from_le_bytes(c.take("state_len")?)))
    } else {
        None
    };
    let applied_len = if flags & F_APPLIED != 0 {
        Some(usize::from(u16::from_le_bytes(c.take("applied_len")?)))
    } else {
        None
    };
    let obs = c.floats(obs_len, "obs")?;
    let action = c.floats(action_len, "action")?;
    let state = state_len.map(|n| c.floats(n, "state")).transpose()?;
    let applied = applied_len.map(|n| c.floats(n, "applied")).transpose()?;
    let reward = if flags & F_REWARD != 0 {
        Some(f64::from_le_bytes(c.take("reward")?))
    } else {
        None
    };
    if !c.0.is_empty() {
        return Err(DecodeError::Trailing { count: c.0.len() });
    }
    Ok(Step {
        log_time: 0,
        episode,
        step,
        obs,
        action,
        applied,
        state,
        reward,
        done: (flags & F_DONE_PRESENT != 0).then_some(flags & F_DONE != 0),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use proptest::prelude::*;

    fn step(obs: Vec<f32>, action: Vec<f32>, reward: Option<f64>) -> Step {
        Step {
            log_time: 0,
            episode: 3,
            step: 7,
            obs,
            action,
            applied: None,
            state: Some(vec![1.0, -2.5]),
            reward,
            done: Some(true),
        }
    }

    proptest! {
        // Any finite f32/f64 bits survive JSON; any bits at all survive binary.
        #[test]
        fn json_round_trips_bits(obs in proptest::collection::vec(any::<u32>(), 0..8),
                                 r in any::<u64>()) {
            let obs: Vec<f32> = obs.into_iter().map(f32::from_bits).filter(|x| x.is_finite()).collect();
            let r = Some(f64::from_bits(r)).filter(|x| x.is_finite());
            let s = step(obs.clone(), vec![0.1, -0.0, f32::MIN_POSITIVE / 3.0], r);
            let back = decode_json(&encode_json(&s)).unwrap();
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(&back.obs), bits(&s.obs));
            prop_assert_eq!(bits(&back.action), bits(&s.action));
            prop_assert_eq!(back.reward.map(f64::to_bits), s.reward.map(f64::to_bits));
        }

        #[test]
        fn binary_round_trips_bits(obs in proptest::collection::vec(any::<u32>(), 0..8),
                                   r in proptest::option::of(any::<u64>())) {
            let obs: Vec<f32> = obs.into_iter().map(f32::from_bits).collect();
            let mut s = step(obs, vec![f32::NAN, f32::INFINITY], r.map(f64::from_bits));
            s.applied = Some(vec![0.5]);
            let back = decode_binary(&encode_binary(&s).unwrap()).unwrap();
            prop_assert_eq!(encode_binary(&back).unwrap(), encode_binary(&s).unwrap());
        }

        // Any byte string either decodes or is an error; never a panic.
        #[test]
        fn binary_decoder_total(data in proptest::collection::vec(any::<u8>(), 0..64)) {
            let _ = decode_binary(&data);
        }
    }

    #[test]
    fn json_rejects_unknown_and_missing_fields() {
        let e =
            decode_json(br#"{"episode":0,"step":0,"obs":[],"action":[],"extra":1}"#).unwrap_err();
        assert!(e.to_string().contains("extra"), "{e}");
        let e = decode_json(br#"{"episode":0,"step":0,"obs":[1]}"#).unwrap_err();
        assert!(e.to_string().contains("action"), "{e}");
        let e = decode_json(br#"{"episode":0,"step":0,"obs":[1,"x"],"action":[]}"#).unwrap_err();
        assert!(
            matches!(&e, DecodeError::Json { field, .. } if field == "obs[1]"),
            "{e}"
        );
    }

    #[test]
    fn non_finite_values_are_found() {
        let mut s = step(vec![1.0, f32::NAN], vec![0.0], None);
        assert_eq!(first_non_finite(&s).unwrap().0, "obs[1]");
        s.obs[1] = 0.0;
        s.reward = Some(f64::INFINITY);
        assert_eq!(first_non_finite(&s).unwrap().0, "reward");
        s.reward = None;
        assert!(first_non_finite(&s).is_none());
    }

    #[test]
    fn binary_rejects_trailing_and_short_bodies() {
        let s = step(vec![1.0], vec![2.0], Some(0.5));
        let mut b = encode_binary(&s).unwrap();
        b.push(0);
        assert_eq!(decode_binary(&b), Err(DecodeError::Trailing { count: 1 }));
        b.truncate(b.len() - 3);
        assert_eq!(
            decode_binary(&b),
            Err(DecodeError::Truncated { field: "reward" })
        );
    }
}
