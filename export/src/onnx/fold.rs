//! Constant folding: initializers, `Constant` nodes and arithmetic on them (such as `std + eps`) become values.

use std::collections::HashMap;

use super::graph::{attr, attr_i, broadcast, node_label, Ctx};
use super::proto::GraphProto;
use super::{decode_tensor, Const, ImportError, Values};

/// Folds nodes whose inputs are all constants; returns the constants by name.
pub(super) fn fold_constants(
    ctx: &Ctx<'_>,
    g: &GraphProto,
) -> Result<HashMap<String, Const>, ImportError> {
    let mut consts = HashMap::new();
    for t in &g.initializer {
        let c = decode_tensor(t).map_err(|r| ctx.err(format!("initializer {:?}", t.name), r))?;
        consts.insert(t.name.clone(), c);
    }
    for (i, n) in g.node.iter().enumerate() {
        let label = || node_label(i, n);
        if n.op_type == "Constant" {
            let c = if let Some(t) = attr(n, "value").and_then(|a| a.t.as_ref()) {
                decode_tensor(t).map_err(|r| ctx.err(label(), r))?
            } else if let Some(a) = attr(n, "value_float") {
                Const::f32(vec![], vec![a.f])
            } else if let Some(a) = attr(n, "value_floats") {
                Const::f32(vec![a.floats.len()], a.floats.clone())
            } else if let Some(a) = attr(n, "value_int") {
                Const {
                    dims: vec![],
                    values: Values::I64(vec![a.i]),
                }
            } else if let Some(a) = attr(n, "value_ints") {
                Const {
                    dims: vec![a.ints.len()],
                    values: Values::I64(a.ints.clone()),
                }
            } else {
                return Err(ctx.err(
                    label(),
                    "a Constant without a value, value_float(s) or value_int(s) attribute",
                ));
            };
            if let Some(o) = n.output.first() {
                consts.insert(o.clone(), c);
            }
            continue;
        }
        let ins: Vec<&str> = n
            .input
            .iter()
            .map(String::as_str)
            .filter(|s| !s.is_empty())
            .collect();
        if ins.is_empty() || !ins.iter().all(|s| consts.contains_key(*s)) {
            continue;
        }
        let a = &consts[ins[0]];
        let folded = match n.op_type.as_str() {
            "Identity" | "Reshape" | "Flatten" | "Squeeze" | "Unsqueeze" | "Cast" => {
                let values = match (&a.values, n.op_type.as_str()) {
                    (Values::I64(v), "Cast") if attr_i(n, "to", 1) == 1 => {
                        Values::F32(v.iter().map(|x| *x as f32).collect())
                    }
                    (v, _) => v.clone(),
                };
                Some(Const {
                    dims: vec![a.len()],
                    values,
                })
            }
            "Neg" | "Sqrt" | "Reciprocal" => a.floats().map(|v| {
                let f = |x: f32| match n.op_type.as_str() {
                    "Neg" => -x,
                    "Sqrt" => x.sqrt(),
                    _ => 1.0 / x,
                };
                Const::f32(a.dims.clone(), v.iter().map(|x| f(*x)).collect())
            }),
            "Transpose" if a.dims.len() == 2 => a.floats().map(|v| {
                let (r, c) = (a.dims[0], a.dims[1]);
                let t = (0..c)
                    .flat_map(|j| (0..r).map(move |i| v[i * c + j]))
                    .collect();
                Const::f32(vec![c, r], t)
            }),
            "Add" | "Sub" | "Mul" | "Div" if ins.len() == 2 => {
                let b = &consts[ins[1]];
                match (a.floats(), b.floats()) {
                    (Some(x), Some(y)) => {
                        let n_out = x.len().max(y.len());
                        match (broadcast(x, n_out), broadcast(y, n_out)) {
                            (Some(x), Some(y)) => {
                                let f = |p: f32, q: f32| match n.op_type.as_str() {
                                    "Add" => p + q,
                                    "Sub" => p - q,
                                    "Mul" => p * q,
                                    _ => p / q,
                                };
                                let dims = if x.len() >= y.len() && a.len() == n_out {
                                    a.dims.clone()
                                } else {
                                    b.dims.clone()
                                };
                                Some(Const::f32(
                                    dims,
                                    x.iter().zip(&y).map(|(p, q)| f(*p, *q)).collect(),
                                ))
                            }
                            _ => None,
                        }
                    }
                    _ => None,
                }
            }
            _ => None,
        };
        match folded {
            Some(c) => {
                if let Some(o) = n.output.first() {
                    consts.insert(o.clone(), c);
                }
            }
            None => {
                return Err(ctx.err(
                    label(),
                    "an operation on constants that cannot be folded (supported: Identity, Reshape, Flatten, Squeeze, Unsqueeze, Cast, Neg, Sqrt, Reciprocal, 2-D Transpose, and Add/Sub/Mul/Div of equal or scalar shapes)",
                ))
            }
        }
    }
    Ok(consts)
}
