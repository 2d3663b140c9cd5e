//! ROS 2 bags: observations and actions read from `ros2msg`/`cdr` topics and paired by time into steps.
//!
//! Supported message types: `std_msgs/msg/Float32MultiArray` (its `data`)
//! and `sensor_msgs/msg/JointState` (chosen fields among `position`,
//! `velocity`, `effort`, concatenated in that order of choice; ROS stores them
//! as float64 and the controller reads f32, so each value is rounded to the
//! nearest f32, as a driver feeding the controller would). CDR payloads start
//! with a 4-byte encapsulation header (`00 01` little-endian, `00 00`
//! big-endian); the body is decoded by `cdr-encoding`.
//!
//! Pairing: each action message is matched with the latest observation
//! message at or before its `log_time` that no earlier action has taken (the
//! control loop: observe, act). Actions with no such observation are counted
//! and skipped. A bag has no episodes: the steps form one episode.

use std::path::Path;

use byteorder::{BigEndian, LittleEndian};
use mcap::records::Record;
use serde::Deserialize;

use std::ops::ControlFlow;

use super::container::{payload_len, walk, ReadOptions};
use super::error::LogError;
use super::step::{DecodeError, Step};

/// A ROS 2 message type this reader decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ros2Type {
    /// `std_msgs/msg/Float32MultiArray`.
    Float32MultiArray,
    /// `sensor_msgs/msg/JointState`.
    JointState,
}

impl Ros2Type {
    /// From a schema name (`std_msgs/msg/Float32MultiArray`; the ROS 1 style
    /// `std_msgs/Float32MultiArray` is accepted too).
    pub fn from_schema(name: &str) -> Option<Ros2Type> {
        match name {
            "std_msgs/msg/Float32MultiArray" | "std_msgs/Float32MultiArray" => {
                Some(Ros2Type::Float32MultiArray)
            }
            "sensor_msgs/msg/JointState" | "sensor_msgs/JointState" => Some(Ros2Type::JointState),
            _ => None,
        }
    }
}

/// A field of `sensor_msgs/msg/JointState`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointField {
    /// `position[]` (rad or m).
    Position,
    /// `velocity[]`.
    Velocity,
    /// `effort[]` (N·m or N).
    Effort,
}

impl std::str::FromStr for JointField {
    type Err = crate::UnknownName;
    fn from_str(s: &str) -> Result<Self, crate::UnknownName> {
        match s {
            "position" => Ok(JointField::Position),
            "velocity" => Ok(JointField::Velocity),
            "effort" => Ok(JointField::Effort),
            o => Err(crate::UnknownName::new(
                "a JointState field",
                o,
                &["position", "velocity", "effort"],
            )),
        }
    }
}

/// Which topic to read and, for `JointState`, which fields.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Selection {
    /// The topic, e.g. `/joint_states`.
    pub topic: String,
    /// JointState fields, in the order they are concatenated (ignored for
    /// Float32MultiArray).
    pub fields: Vec<JointField>,
}

#[derive(Debug, Deserialize)]
struct MultiArrayDimension {
    _label: String,
    _size: u32,
    _stride: u32,
}

#[derive(Debug, Deserialize)]
struct MultiArrayLayout {
    _dim: Vec<MultiArrayDimension>,
    _data_offset: u32,
}

#[derive(Debug, Deserialize)]
struct Float32MultiArray {
    _layout: MultiArrayLayout,
    data: Vec<f32>,
}

#[derive(Debug, Deserialize)]
struct Time {
    _sec: i32,
    _nanosec: u32,
}

#[derive(Debug, Deserialize)]
struct Header {
    _stamp: Time,
    _frame_id: String,
}

#[derive(Debug, Deserialize)]
struct JointState {
    _header: Header,
    _name: Vec<String>,
    position: Vec<f64>,
    velocity: Vec<f64>,
    effort: Vec<f64>,
}

fn cdr<'de, T: Deserialize<'de>>(data: &'de [u8]) -> Result<T, DecodeError> {
    let (head, body) = data
        .split_at_checked(4)
        .ok_or(DecodeError::CdrHeader { len: data.len() })?;
    let (value, _) = match (head[0], head[1]) {
        (0, 1) => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        (0, 0) => cdr_encoding::from_bytes::<T, BigEndian>(body),
        (a, b) => return Err(DecodeError::CdrEncapsulation { bytes: [a, b] }),
    }
    .map_err(|e| DecodeError::Cdr {
        message: e.to_string(),
    })?;
    Ok(value)
}

/// Decodes one CDR message of type `ty` into the selected values.
pub fn decode(ty: Ros2Type, data: &[u8], fields: &[JointField]) -> Result<Vec<f32>, DecodeError> {
    match ty {
        Ros2Type::Float32MultiArray => Ok(cdr::<Float32MultiArray>(data)?.data),
        Ros2Type::JointState => {
            let js: JointState = cdr(data)?;
            let mut out = Vec::new();
            for f in fields {
                let v = match f {
                    JointField::Position => &js.position,
                    JointField::Velocity => &js.velocity,
                    JointField::Effort => &js.effort,
                };
                out.extend(v.iter().map(|x| *x as f32));
            }
            Ok(out)
        }
    }
}

/// Steps paired from a bag, and what pairing left out.
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2Steps {
    /// Paired steps (episode 0, `step` counting up, `log_time` of the action).
    pub steps: Vec<Step>,
    /// Observation messages read.
    pub obs_messages: usize,
    /// Action messages read.
    pub action_messages: usize,
    /// Actions without an untaken observation before them.
    pub unpaired_actions: usize,
}

/// Reads the two topics of a bag and pairs them into steps.
pub fn read_ros2(
    path: &Path,
    obs: &Selection,
    action: &Selection,
    opts: ReadOptions,
) -> Result<Ros2Steps, LogError> {
    let bytes = std::fs::read(path).map_err(|source| LogError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_ros2_bytes(&bytes, path, obs, action, opts)
}

/// [`read_ros2`] on bytes in memory (`path` names them in errors).
pub fn read_ros2_bytes(
    bytes: &[u8],
    path: &Path,
    obs: &Selection,
    action: &Selection,
    opts: ReadOptions,
) -> Result<Ros2Steps, LogError> {
    let mut schemas = std::collections::BTreeMap::new();
    let mut channels = std::collections::BTreeMap::new();
    // The two topics' messages, `(channel, log_time, body)`, copied out in file order.
    let mut kept_msgs: Vec<(u16, u64, Vec<u8>)> = Vec::new();
    let mut kept = 0usize;
    let mut problem = None;
    let wanted = |topic: &str| topic == obs.topic || topic == action.topic;
    let scan_error = walk(bytes, opts, &mut |offset, r| {
        kept = kept.saturating_add(64 + payload_len(&r));
        match r {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, (header.name.clone(), header.encoding.clone()));
            }
            Record::Channel(c) => {
                channels.insert(c.id, c);
            }
            Record::Message { header, data } => match channels.get(&header.channel_id) {
                None => {
                    problem = Some(LogError::format(
                        path,
                        format!("channel[{}]", header.channel_id),
                        format!(
                            "the message at byte {offset} is on channel {}, which no channel record defines before it",
                            header.channel_id
                        ),
                    ));
                    return ControlFlow::Break(());
                }
                Some(c) if wanted(&c.topic) => {
                    kept_msgs.push((header.channel_id, header.log_time, data.into_owned()));
                }
                Some(_) => kept -= 64 + data.len(),
            },
            _ => {}
        }
        if kept > opts.retained_limit {
            problem = Some(LogError::Limit {
                path: path.to_path_buf(),
                offset,
                reason: format!(
                    "the bag's channels and the messages of its two topics would pass the {}-byte limit",
                    opts.retained_limit
                ),
            });
            return ControlFlow::Break(());
        }
        ControlFlow::Continue(())
    });
    if let Some(e) = problem {
        return Err(e);
    }
    if let Some(e) = scan_error {
        return Err(LogError::from_scan(path, e, bytes.len() as u64));
    }
    let resolve = |sel: &Selection| -> Result<(u16, Ros2Type), LogError> {
        let field = format!("topic[{}]", sel.topic);
        let c = channels
            .values()
            .find(|c| c.topic == sel.topic)
            .ok_or_else(|| {
                let topics: Vec<&str> = channels.values().map(|c| c.topic.as_str()).collect();
                LogError::format(
                    path,
                    &field,
                    format!("is not in the bag (topics: {})", topics.join(", ")),
                )
            })?;
        if c.message_encoding != "cdr" {
            return Err(LogError::format(
                path,
                &field,
                format!(
                    "message encoding is {:?}, expected \"cdr\"",
                    c.message_encoding
                ),
            ));
        }
        let (name, enc) = schemas.get(&c.schema_id).ok_or_else(|| {
            LogError::format(path, &field, format!("schema {} is missing", c.schema_id))
        })?;
        if enc != "ros2msg" {
            return Err(LogError::format(
                path,
                &field,
                format!("schema encoding is {enc:?}, expected \"ros2msg\""),
            ));
        }
        let ty = Ros2Type::from_schema(name).ok_or_else(|| {
            LogError::format(
                path,
                &field,
                format!("type {name} is not supported (std_msgs/msg/Float32MultiArray, sensor_msgs/msg/JointState)"),
            )
        })?;
        if ty == Ros2Type::JointState && sel.fields.is_empty() {
            return Err(LogError::format(
                path,
                &field,
                "is a JointState: choose fields (position, velocity, effort)",
            ));
        }
        Ok((c.id, ty))
    };
    let (obs_id, obs_ty) = resolve(obs)?;
    let (act_id, act_ty) = resolve(action)?;
    // (log_time, values) per topic, in log-time order (stable: file order on ties).
    let mut obs_msgs: Vec<(u64, Vec<f32>)> = Vec::new();
    let mut act_msgs: Vec<(u64, Vec<f32>)> = Vec::new();
    // Log-time order (stable: file order on ties), as an indexed reader delivers them.
    kept_msgs.sort_by_key(|(_, t, _)| *t);
    for (channel_id, log_time, data) in &kept_msgs {
        let (target, ty, sel, n) = if *channel_id == obs_id {
            (&mut obs_msgs, obs_ty, obs, 0)
        } else if *channel_id == act_id {
            (&mut act_msgs, act_ty, action, 1)
        } else {
            continue;
        };
        let index = target.len();
        let values = decode(ty, data, &sel.fields).map_err(|e| {
            let kind = if n == 0 { "obs" } else { "action" };
            LogError::format(
                path,
                format!("topic[{}].message[{index}]", sel.topic),
                format!("{kind}: {e}"),
            )
        })?;
        target.push((*log_time, values));
    }
    let mut steps = Vec::new();
    let (mut next_obs, mut taken, mut unpaired) = (0usize, None::<usize>, 0usize);
    for (t, a) in &act_msgs {
        while next_obs < obs_msgs.len() && obs_msgs[next_obs].0 <= *t {
            next_obs += 1;
        }
        let latest = next_obs.checked_sub(1);
        match latest {
            Some(i) if taken != Some(i) => {
                taken = Some(i);
                steps.push(Step {
                    log_time: *t,
                    episode: 0,
                    step: steps.len() as u64,
                    obs: obs_msgs[i].1.clone(),
                    action: a.clone(),
                    applied: None,
                    state: None,
                    reward: None,
                    done: None,
                });
            }
            _ => unpaired += 1,
        }
    }
    Ok(Ros2Steps {
        steps,
        obs_messages: obs_msgs.len(),
        action_messages: act_msgs.len(),
        unpaired_actions: unpaired,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use proptest::prelude::*;

    /// A hand-built Float32MultiArray: no dims, offset 0, data `[1.5, -2.0]`.
    fn multi_array(big: bool) -> Vec<u8> {
        let u = |x: u32| {
            if big {
                x.to_be_bytes()
            } else {
                x.to_le_bytes()
            }
        };
        let f = |x: f32| u(x.to_bits());
        let mut v = vec![0, if big { 0 } else { 1 }, 0, 0];
        for w in [u(0), u(0), u(2), f(1.5), f(-2.0)] {
            v.extend_from_slice(&w);
        }
        v
    }

    #[test]
    fn both_byte_orders() {
        for big in [false, true] {
            assert_eq!(
                decode(Ros2Type::Float32MultiArray, &multi_array(big), &[]).unwrap(),
                vec![1.5, -2.0]
            );
        }
    }

    #[test]
    fn bad_payloads_are_errors() {
        let mut v = multi_array(false);
        v[1] = 3;
        assert_eq!(
            decode(Ros2Type::Float32MultiArray, &v, &[]),
            Err(DecodeError::CdrEncapsulation { bytes: [0, 3] })
        );
        let v = multi_array(false);
        assert!(decode(Ros2Type::Float32MultiArray, &v[..v.len() - 2], &[]).is_err());
        assert_eq!(
            decode(Ros2Type::JointState, &v[..3], &[JointField::Effort]),
            Err(DecodeError::CdrHeader { len: 3 })
        );
    }

    proptest! {
        // Any bytes (including huge declared lengths) decode or fail; never panic or over-allocate.
        #[test]
        fn decoder_is_total(tail in proptest::collection::vec(any::<u8>(), 0..96), big in any::<bool>()) {
            let mut v = vec![0, u8::from(!big), 0, 0];
            v.extend(tail);
            let _ = decode(Ros2Type::Float32MultiArray, &v, &[]);
            let _ = decode(Ros2Type::JointState, &v, &[JointField::Position, JointField::Effort]);
        }
    }
}
