//! Small readers of ONNX graphs shared by the importer: attributes, shapes, broadcasting, error locations.

use std::path::Path;

use super::proto::{AttributeProto, NodeProto, ValueInfoProto};
use super::ImportError;

/// Where messages point.
pub(super) struct Ctx<'a> {
    /// The file.
    pub path: &'a Path,
}

impl Ctx<'_> {
    /// An [`ImportError::Unsupported`] at `location`.
    pub fn err(&self, location: impl Into<String>, reason: impl Into<String>) -> ImportError {
        ImportError::Unsupported {
            path: self.path.to_path_buf(),
            location: location.into(),
            reason: reason.into(),
        }
    }
}

/// `node 3 "name" (Op)`, for messages.
pub(super) fn node_label(i: usize, n: &NodeProto) -> String {
    if n.name.is_empty() {
        format!("node {i} ({})", n.op_type)
    } else {
        format!("node {i} {:?} ({})", n.name, n.op_type)
    }
}

/// The attribute `name` of a node.
pub(super) fn attr<'a>(n: &'a NodeProto, name: &str) -> Option<&'a AttributeProto> {
    n.attribute.iter().find(|a| a.name == name)
}

/// A float attribute, or its default.
pub(super) fn attr_f(n: &NodeProto, name: &str, default: f32) -> f32 {
    attr(n, name).map_or(default, |a| a.f)
}

/// An integer attribute, or its default.
pub(super) fn attr_i(n: &NodeProto, name: &str, default: i64) -> i64 {
    attr(n, name).map_or(default, |a| a.i)
}

/// A string attribute.
pub(super) fn attr_s(n: &NodeProto, name: &str) -> Option<String> {
    attr(n, name).map(|a| String::from_utf8_lossy(&a.s).into_owned())
}

/// The fixed last dimension of a value, and whether every other one is 1 or symbolic.
pub(super) fn vector_width(v: &ValueInfoProto) -> Option<usize> {
    let shape = v.r#type.as_ref()?.tensor_type.as_ref()?.shape.as_ref()?;
    let last = shape.dim.last()?;
    let fixed_ok = shape.dim[..shape.dim.len() - 1]
        .iter()
        .all(|d| d.dim_value <= 1 || !d.dim_param.is_empty());
    (last.dim_value > 0 && fixed_ok).then_some(last.dim_value as usize)
}

/// Broadcasts a constant to `n` values (a scalar or `[1]` repeats).
pub(super) fn broadcast(c: &[f32], n: usize) -> Option<Vec<f32>> {
    match c.len() {
        1 => Some(vec![c[0]; n]),
        m if m == n => Some(c.to_vec()),
        _ => None,
    }
}
