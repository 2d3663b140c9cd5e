//! One ONNX node on the action path → layers: the per-operator conversions of the importer.
//!
//! [`Walk`] follows the value from the observation input node by node; each
//! method converts one operator family and returns the value the chain
//! continues from. Shapes are batch 1, one step: every value is a vector of
//! [`Chain::width`] numbers.

use std::collections::{HashMap, HashSet};

use super::graph::{attr, attr_f, attr_i, attr_s, broadcast, node_label, Ctx};
use super::proto::{attribute_type, GraphProto, NodeProto};
use super::{Const, ImportError, ImportReport, SUPPORTED_OPS};
use crate::model::ActionHead;
use crate::network::Layer;

/// Layers built so far, with what the next node may merge into.
#[derive(Debug)]
pub(super) struct Chain {
    /// The layers, first to last.
    pub layers: Vec<Layer>,
    /// Width of the current value.
    pub width: usize,
    /// The last layer is a `MatMul` dense whose bias a following `Add` sets.
    open_matmul: bool,
}

impl Chain {
    /// The last layer's scale and clip if it is a normalisation (a
    /// following `Mul`/`Div` or symmetric `Clip` may merge into it).
    fn last_normalize(&mut self) -> Option<(&mut Vec<f32>, &mut Option<f32>)> {
        match self.layers.last_mut() {
            Some(Layer::Normalize { inv_std, clip, .. }) => Some((inv_std, clip)),
            _ => None,
        }
    }
}

/// The state of the walk from the observation to the action output.
pub(super) struct Walk<'a> {
    pub ctx: Ctx<'a>,
    pub g: &'a GraphProto,
    pub consts: &'a HashMap<String, Const>,
    /// Nodes that lead to the output.
    pub on_path_nodes: HashSet<usize>,
    /// Values that lead to the output.
    pub on_path_values: HashSet<String>,
    /// The action output.
    pub output: String,
    pub chain: Chain,
    pub report: ImportReport,
    /// A head the graph ends in (`ArgMax`, a clamp).
    pub head_from_graph: Option<ActionHead>,
    /// Nodes converted.
    done: HashSet<usize>,
}

/// One node and what to say about it.
struct At<'n> {
    n: &'n NodeProto,
    label: String,
    /// The value on the chain (one of the node's inputs).
    data: String,
    /// The node's first output.
    out: String,
}

impl<'a> Walk<'a> {
    /// Marks what leads from `input` (`width` values wide) to `output`;
    /// an error if nothing does.
    pub fn new(
        ctx: Ctx<'a>,
        g: &'a GraphProto,
        consts: &'a HashMap<String, Const>,
        input: &str,
        output: String,
        width: usize,
    ) -> Result<Walk<'a>, ImportError> {
        let names = |v: &[super::proto::ValueInfoProto]| {
            v.iter()
                .map(|v| v.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        };
        let producer: HashMap<&str, usize> = g
            .node
            .iter()
            .enumerate()
            .flat_map(|(i, n)| n.output.iter().map(move |o| (o.as_str(), i)))
            .collect();
        if !producer.contains_key(output.as_str()) && output != input {
            let reason = format!("is produced by no node (outputs: {})", names(&g.output));
            return Err(ctx.err(format!("output {output:?}"), reason));
        }
        let (mut on_path_nodes, mut on_path_values) = (HashSet::new(), HashSet::new());
        let mut stack = vec![output.clone()];
        while let Some(v) = stack.pop() {
            if !on_path_values.insert(v.clone()) {
                continue;
            }
            if let Some(&i) = producer.get(v.as_str()) {
                if on_path_nodes.insert(i) {
                    stack.extend(g.node[i].input.iter().filter(|s| !s.is_empty()).cloned());
                }
            }
        }
        if !on_path_values.contains(input) {
            let reason = format!("does not depend on the input {input:?}");
            return Err(ctx.err(format!("output {output:?}"), reason));
        }
        let report = ImportReport {
            input: input.to_string(),
            output: output.clone(),
            state_inputs: Vec::new(),
            converted: Vec::new(),
            ignored: Vec::new(),
            notes: Vec::new(),
        };
        Ok(Walk {
            ctx,
            g,
            consts,
            on_path_nodes,
            on_path_values,
            output,
            chain: Chain {
                layers: Vec::new(),
                width,
                open_matmul: false,
            },
            report,
            head_from_graph: None,
            done: HashSet::new(),
        })
    }

    /// Converts every node from `data` to the output.
    pub fn run(&mut self, mut data: String) -> Result<(), ImportError> {
        while data != self.output {
            data = self.step(&data)?;
        }
        Ok(())
    }

    fn err(&self, at: &At<'_>, reason: impl Into<String>) -> ImportError {
        self.ctx.err(&at.label, reason)
    }

    /// The one node that consumes `data` next (or SiLU's two), converted.
    fn step(&mut self, data: &str) -> Result<String, ImportError> {
        let g = self.g;
        let consumers: Vec<usize> = (0..g.node.len())
            .filter(|i| {
                self.on_path_nodes.contains(i)
                    && !self.done.contains(i)
                    && g.node[*i].input.iter().any(|s| s == data)
            })
            .collect();
        let labels = |ids: &[usize]| {
            ids.iter()
                .map(|i| node_label(*i, &g.node[*i]))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let i = match consumers.as_slice() {
            [] => {
                return Err(self.ctx.err(
                    format!("value {data:?}"),
                    format!("is not consumed on the way to output {:?}", self.output),
                ))
            }
            [i] => *i,
            [a, b] => return self.silu(data, *a, *b),
            more => {
                return Err(self.ctx.err(
                    format!("value {data:?}"),
                    format!(
                        "feeds {} nodes ({}): only chains are supported",
                        more.len(),
                        labels(more)
                    ),
                ))
            }
        };
        self.done.insert(i);
        let n = &g.node[i];
        let label = node_label(i, n);
        let out = n
            .output
            .first()
            .cloned()
            .ok_or_else(|| self.ctx.err(&label, "has no output"))?;
        let at = At {
            n,
            label,
            data: data.to_string(),
            out,
        };
        if !n.domain.is_empty() && n.domain != "ai.onnx" {
            let reason = format!(
                "is in domain {:?}; only standard ONNX operators are supported",
                n.domain
            );
            return Err(self.err(&at, reason));
        }
        self.report.converted.push(n.op_type.clone());
        let was_open = std::mem::replace(&mut self.chain.open_matmul, false);
        let next = match n.op_type.as_str() {
            "Gemm" => self.gemm(&at)?,
            "MatMul" => self.matmul(&at)?,
            "Add" | "Sub" | "Mul" | "Div" => self.elementwise(&at, was_open)?,
            "Clip" | "Max" | "Min" => self.clamp(&at)?,
            "Relu" => self.push(&at, Layer::Relu),
            "LeakyRelu" => self.push(
                &at,
                Layer::LeakyRelu {
                    alpha: attr_f(n, "alpha", 0.01),
                },
            ),
            "Tanh" => self.push(&at, Layer::Tanh),
            "Sigmoid" => self.push(&at, Layer::Sigmoid),
            "Elu" => self.push(
                &at,
                Layer::Elu {
                    alpha: attr_f(n, "alpha", 1.0),
                },
            ),
            "Identity" => self.push(&at, Layer::Identity),
            "Softplus" => {
                let reason = format!(
                    "Softplus is on the path to the action output {:?}; it is supported only \
                     where it feeds a std head (choose the mean's output with --output)",
                    self.output
                );
                return Err(self.err(&at, reason));
            }
            "Flatten" | "Reshape" | "Squeeze" | "Unsqueeze" | "Transpose" | "Dropout" => {
                self.shape_op(&at)?
            }
            "GRU" => self.gru(&at)?,
            "ArgMax" => self.argmax(&at)?,
            other => {
                let reason = format!(
                    "operator {other} is not supported (supported: {})",
                    SUPPORTED_OPS.join(", ")
                );
                return Err(self.err(&at, reason));
            }
        };
        Ok(next)
    }

    fn push(&mut self, at: &At<'_>, layer: Layer) -> String {
        self.chain.layers.push(layer);
        at.out.clone()
    }

    /// SiLU as PyTorch writes it: `Mul(x, Sigmoid(x))`.
    fn silu(&mut self, data: &str, a: usize, b: usize) -> Result<String, ImportError> {
        let g = self.g;
        let (s, m) = if g.node[a].op_type == "Sigmoid" {
            (a, b)
        } else {
            (b, a)
        };
        let (sn, mn) = (&g.node[s], &g.node[m]);
        let sig_out = sn.output.first().cloned().unwrap_or_default();
        if sn.op_type == "Sigmoid" && mn.op_type == "Mul" && mn.input.contains(&sig_out) {
            self.chain.layers.push(Layer::Silu);
            self.chain.open_matmul = false;
            self.report.converted.push("Sigmoid+Mul".into());
            self.done.insert(s);
            self.done.insert(m);
            return Ok(mn.output.first().cloned().unwrap_or_default());
        }
        Err(self.ctx.err(
            format!("value {data:?}"),
            format!(
                "feeds two nodes ({} and {}): only chains (and SiLU's Sigmoid+Mul) are supported",
                node_label(a, &g.node[a]),
                node_label(b, &g.node[b])
            ),
        ))
    }

    /// A constant input of the node, by position.
    fn constant(&self, at: &At<'_>, k: usize, what: &str) -> Result<&'a Const, ImportError> {
        at.n.input
            .get(k)
            .filter(|s| !s.is_empty())
            .and_then(|s| self.consts.get(s))
            .ok_or_else(|| self.err(at, format!("input {what} is missing or not a constant")))
    }

    fn floats<'c>(&self, at: &At<'_>, c: &'c Const, what: &str) -> Result<&'c [f32], ImportError> {
        c.floats()
            .ok_or_else(|| self.err(at, format!("{what} is an integer tensor")))
    }

    /// A constant broadcast to the chain's width.
    fn vector(&self, at: &At<'_>, c: &Const, what: &str) -> Result<Vec<f32>, ImportError> {
        let v = self.floats(at, c, what)?;
        let width = self.chain.width;
        broadcast(v, width).ok_or_else(|| {
            let reason = format!(
                "{what} has {} values, expected 1 or {width} (the width here)",
                v.len()
            );
            self.err(at, reason)
        })
    }

    /// `Gemm`: `alpha·A·B' + beta·C` with the chain as `A`.
    fn gemm(&mut self, at: &At<'_>) -> Result<String, ImportError> {
        let n = at.n;
        if n.input.first() != Some(&at.data) || attr_i(n, "transA", 0) != 0 {
            return Err(self.err(at, "the observation path must be input A with transA = 0"));
        }
        let b = self.constant(at, 1, "B")?;
        let w = self.floats(at, b, "input B")?;
        if b.dims.len() != 2 {
            let reason = format!("input B has shape {:?}, expected 2-D", b.dims);
            return Err(self.err(at, reason));
        }
        let trans_b = attr_i(n, "transB", 0) != 0;
        let (rows, cols) = if trans_b {
            (b.dims[0], b.dims[1])
        } else {
            (b.dims[1], b.dims[0])
        };
        let width = self.chain.width;
        if cols != width {
            let reason = format!("input B takes {cols} inputs, but the value here has {width}");
            return Err(self.err(at, reason));
        }
        let (alpha, beta) = (attr_f(n, "alpha", 1.0), attr_f(n, "beta", 1.0));
        let scale = |k: f32, v: f32| if k == 1.0 { v } else { k * v };
        let weight: Vec<Vec<f32>> = (0..rows)
            .map(|r| {
                (0..cols)
                    .map(|c| {
                        scale(
                            alpha,
                            if trans_b {
                                w[r * cols + c]
                            } else {
                                w[c * rows + r]
                            },
                        )
                    })
                    .collect()
            })
            .collect();
        let bias = match n.input.get(2).filter(|s| !s.is_empty()) {
            None => vec![0.0; rows],
            Some(_) => {
                let c = self.constant(at, 2, "C")?;
                let v = self.floats(at, c, "input C")?;
                let v = broadcast(v, rows).ok_or_else(|| {
                    let reason = format!("input C has {} values, expected 1 or {rows}", v.len());
                    self.err(at, reason)
                })?;
                v.into_iter().map(|x| scale(beta, x)).collect()
            }
        };
        if alpha != 1.0 || beta != 1.0 {
            let note = format!("{}: alpha/beta folded into the weights in f32", at.label);
            self.report.notes.push(note);
        }
        self.chain.layers.push(Layer::Dense { weight, bias });
        self.chain.width = rows;
        Ok(at.out.clone())
    }

    /// `MatMul(x, W)`: a dense layer whose bias a following `Add` sets.
    fn matmul(&mut self, at: &At<'_>) -> Result<String, ImportError> {
        let (k, first) = self.binary_constant(at)?;
        let w = self.floats(at, k, "the weight")?;
        let width = self.chain.width;
        if !first || k.dims.len() != 2 || k.dims[0] != width {
            let reason = format!(
                "expected x·W with W of shape [{width}, out], got {}W of shape {:?}",
                if first { "" } else { "W·x, " },
                k.dims
            );
            return Err(self.err(at, reason));
        }
        let rows = k.dims[1];
        let weight = (0..rows)
            .map(|r| (0..width).map(|c| w[c * rows + r]).collect())
            .collect();
        let bias = vec![0.0; rows];
        self.chain.layers.push(Layer::Dense { weight, bias });
        self.chain.width = rows;
        self.chain.open_matmul = true;
        Ok(at.out.clone())
    }

    /// The constant operand of a binary node, and whether the chain is the first operand.
    fn binary_constant(&self, at: &At<'_>) -> Result<(&'a Const, bool), ImportError> {
        let ins: Vec<&String> = at.n.input.iter().filter(|s| !s.is_empty()).collect();
        if ins.len() != 2 {
            let reason = format!("has {} inputs, expected 2", ins.len());
            return Err(self.err(at, reason));
        }
        let (c, first) = if *ins[0] == at.data {
            (ins[1], true)
        } else {
            (ins[0], false)
        };
        let k = self.consts.get(c.as_str()).ok_or_else(|| {
            let reason = format!(
                "operand {c:?} is not a constant: only operations with constants \
                 are supported on the action path"
            );
            self.err(at, reason)
        })?;
        Ok((k, first))
    }

    /// `Add`/`Sub`/`Mul`/`Div` by a constant: a `MatMul`'s bias, or a normalisation.
    fn elementwise(&mut self, at: &At<'_>, after_matmul: bool) -> Result<String, ImportError> {
        let (k, first) = self.binary_constant(at)?;
        let v = self.vector(at, k, "the constant")?;
        let width = self.chain.width;
        let op = at.n.op_type.as_str();
        if op == "Add" && after_matmul {
            if let Some(Layer::Dense { bias, .. }) = self.chain.layers.last_mut() {
                *bias = v;
            }
            return Ok(at.out.clone());
        }
        if op == "Div" && !first {
            return Err(self.err(at, "c / x is not supported (only x / c)"));
        }
        let scale: Option<Vec<f32>> = match op {
            "Mul" => Some(v.clone()),
            "Div" => {
                let note = format!(
                    "{}: division by a constant becomes a multiply by its f32 reciprocal (≤ 1 ulp)",
                    at.label
                );
                self.report.notes.push(note);
                Some(v.iter().map(|x| 1.0 / x).collect())
            }
            _ => None,
        };
        // A scale right after a centring is that normalisation's scale.
        if let (Some(s), Some((inv, clip))) = (&scale, self.chain.last_normalize()) {
            if clip.is_none() && inv.iter().all(|x| *x == 1.0) {
                *inv = s.clone();
                return Ok(at.out.clone());
            }
        }
        let ones = vec![1.0; width];
        let layer = match (op, first) {
            ("Sub", true) => Layer::Normalize {
                mean: v,
                inv_std: ones,
                clip: None,
            },
            // c − x = (x − c)·(−1), exactly.
            ("Sub", false) => Layer::Normalize {
                mean: v,
                inv_std: vec![-1.0; width],
                clip: None,
            },
            // x + c = x − (−c), exactly.
            ("Add", _) => Layer::Normalize {
                mean: v.iter().map(|x| -x).collect(),
                inv_std: ones,
                clip: None,
            },
            _ => Layer::Normalize {
                mean: vec![0.0; width],
                inv_std: scale.unwrap_or(ones),
                clip: None,
            },
        };
        self.chain.layers.push(layer);
        Ok(at.out.clone())
    }

    /// `Clip`, or `Max` followed by `Min`: a normalisation's symmetric clip,
    /// or, on the last node(s) before the output, the clip head.
    fn clamp(&mut self, at: &At<'_>) -> Result<String, ImportError> {
        let width = self.chain.width;
        let (lo, hi) = clip_bounds(&self.ctx, &at.label, at.n, &at.data, self.consts, width)?;
        let symmetric = match (&lo, &hi) {
            (Some(l), Some(h)) => {
                let c = h[0];
                (c > 0.0 && h.iter().all(|x| *x == c) && l.iter().all(|x| *x == -c)).then_some(c)
            }
            _ => None,
        };
        if let (Some(c), Some((_, clip))) = (symmetric, self.chain.last_normalize()) {
            if clip.is_none() {
                *clip = Some(c);
                return Ok(at.out.clone());
            }
        }
        let g = self.g;
        let tail_min = g.node.iter().enumerate().find(|(j, m)| {
            at.n.op_type == "Max"
                && self.on_path_nodes.contains(j)
                && m.op_type == "Min"
                && m.input.contains(&at.out)
                && m.output.first() == Some(&self.output)
        });
        let (limits, next) = match (at.n.op_type.as_str(), tail_min) {
            ("Clip", _) if at.out == self.output => (lo.zip(hi), at.out.clone()),
            ("Max", Some((j, m))) => {
                let label = node_label(j, m);
                let (_, h) = clip_bounds(&self.ctx, &label, m, &at.out, self.consts, width)?;
                self.done.insert(j);
                self.report.converted.push("Min".into());
                (lo.zip(h), self.output.clone())
            }
            _ => (None, at.out.clone()),
        };
        match limits {
            Some((low, high)) => {
                self.head_from_graph = Some(ActionHead::GaussianMean { low, high });
                Ok(next)
            }
            None => Err(self.err(
                at,
                "a clamp is supported as a normalisation's symmetric clip (min = −max) \
                 or as the last node before the output (it becomes the clip head)",
            )),
        }
    }

    /// Shape operators are no-ops on a vector; a `Reshape` must keep its size.
    fn shape_op(&mut self, at: &At<'_>) -> Result<String, ImportError> {
        let n = at.n;
        let width = self.chain.width;
        if n.op_type == "Reshape" {
            let shape = n.input.get(1).and_then(|s| self.consts.get(s));
            if let Some(shape) = shape.and_then(Const::ints) {
                let fixed: i64 = shape.iter().filter(|d| **d > 0).product();
                if !shape.contains(&-1) && !shape.contains(&0) && fixed != width as i64 {
                    let reason = format!("reshapes a vector of {width} to {shape:?}");
                    return Err(self.err(at, reason));
                }
            }
        }
        if n.op_type == "Dropout" && n.input.get(2).is_some_and(|s| !s.is_empty()) {
            return Err(self.err(at, "Dropout with a training_mode input is not supported"));
        }
        Ok(at.out.clone())
    }

    /// `GRU`: its initial state must be a graph input (the controller keeps it).
    fn gru(&mut self, at: &At<'_>) -> Result<String, ImportError> {
        let width = self.chain.width;
        let gru = gru_layer(&self.ctx, &at.label, at.n, &at.data, self.consts, width)?;
        let hidden = gru.gru_hidden().unwrap_or(0);
        match at.n.input.get(5).filter(|s| !s.is_empty()) {
            Some(h) if self.g.input.iter().any(|v| &v.name == h) => {
                self.report.state_inputs.push(h.clone());
            }
            Some(h) => {
                let reason = format!(
                    "initial_h {h:?} is not a graph input: the model's state must come in \
                     as an input (h_in) and go out as an output (h_out)"
                );
                return Err(self.err(at, reason));
            }
            None => {
                return Err(self.err(
                    at,
                    "has no initial_h input, so the ONNX model carries no state from one call \
                     to the next; export it with the hidden state as an input and Y_h as an output",
                ))
            }
        }
        self.chain.layers.push(gru);
        self.chain.width = hidden;
        // Y or Y_h, whichever leads to the output (equal for one step).
        Ok(at
            .n
            .output
            .iter()
            .find(|o| !o.is_empty() && self.on_path_values.contains(*o))
            .cloned()
            .unwrap_or(at.out.clone()))
    }

    /// A trailing `ArgMax`: the argmax head.
    fn argmax(&mut self, at: &At<'_>) -> Result<String, ImportError> {
        if at.out != self.output {
            return Err(self.err(
                at,
                "ArgMax is supported only as the last node (it becomes the argmax head)",
            ));
        }
        if attr_i(at.n, "select_last_index", 0) != 0 {
            return Err(self.err(
                at,
                "select_last_index = 1 picks the last of equal logits; gpo's argmax picks the first",
            ));
        }
        let actions = self.chain.width;
        self.head_from_graph = Some(ActionHead::CategoricalArgmax { actions });
        Ok(at.out.clone())
    }
}

/// Lower and upper bounds of a clamp, each absent or one per value.
type ClampBounds = (Option<Vec<f32>>, Option<Vec<f32>>);

/// The bounds of `Clip` (inputs or, before opset 11, attributes), `Max`
/// (lower) or `Min` (upper), broadcast to `width`.
fn clip_bounds(
    ctx: &Ctx<'_>,
    label: &str,
    n: &NodeProto,
    data: &str,
    consts: &HashMap<String, Const>,
    width: usize,
) -> Result<ClampBounds, ImportError> {
    let get = |s: Option<&String>| -> Result<Option<Vec<f32>>, ImportError> {
        match s.filter(|s| !s.is_empty() && s.as_str() != data) {
            None => Ok(None),
            Some(s) => {
                let c = consts
                    .get(s)
                    .ok_or_else(|| ctx.err(label, format!("bound {s:?} is not a constant")))?;
                let v = c
                    .floats()
                    .ok_or_else(|| ctx.err(label, "a bound is an integer tensor"))?;
                broadcast(v, width).map(Some).ok_or_else(|| {
                    let reason = format!("a bound has {} values, expected 1 or {width}", v.len());
                    ctx.err(label, reason)
                })
            }
        }
    };
    let other = n.input.iter().find(|s| s.as_str() != data);
    Ok(match n.op_type.as_str() {
        "Max" => (get(other)?, None),
        "Min" => (None, get(other)?),
        _ => {
            let (mut lo, mut hi) = (get(n.input.get(1))?, get(n.input.get(2))?);
            if let Some(a) = attr(n, "min") {
                lo = Some(vec![a.f; width]);
            }
            if let Some(a) = attr(n, "max") {
                hi = Some(vec![a.f; width]);
            }
            (lo, hi)
        }
    })
}

/// A `GRU` node → [`Layer::Gru`]: checks the attributes, reorders gates z r h → r z n.
fn gru_layer(
    ctx: &Ctx<'_>,
    label: &str,
    n: &NodeProto,
    data: &str,
    consts: &HashMap<String, Const>,
    width: usize,
) -> Result<Layer, ImportError> {
    let attr_err =
        |name: &str, reason: String| ctx.err(format!("{label}, attribute {name}"), reason);
    if n.input.first().map(String::as_str) != Some(data) {
        return Err(ctx.err(label, "the observation path must be input X"));
    }
    if attr_i(n, "linear_before_reset", 0) != 1 {
        return Err(attr_err(
            "linear_before_reset",
            "is 0: the reset gate is applied before the hidden-state product, which PyTorch's \
             GRU (and gpo's) does not do; only linear_before_reset = 1 is supported"
                .into(),
        ));
    }
    if let Some(d) = attr_s(n, "direction").filter(|d| d != "forward") {
        return Err(attr_err(
            "direction",
            format!("is {d:?}; only \"forward\" is supported"),
        ));
    }
    if let Some(a) = attr(n, "activations") {
        let names: Vec<String> = a
            .strings
            .iter()
            .map(|s| String::from_utf8_lossy(s).to_lowercase())
            .collect();
        if names != ["sigmoid", "tanh"] {
            let reason = format!("is {names:?}; only the default [Sigmoid, Tanh] is supported");
            return Err(attr_err("activations", reason));
        }
    }
    if attr(n, "clip").is_some() {
        return Err(attr_err("clip", "cell clipping is not supported".into()));
    }
    if attr_i(n, "layout", 0) != 0 {
        return Err(attr_err("layout", "only layout 0 is supported".into()));
    }
    if let Some(lens) = n
        .input
        .get(4)
        .filter(|s| !s.is_empty())
        .and_then(|s| consts.get(s))
        .and_then(Const::ints)
    {
        if lens.iter().any(|l| *l != 1) {
            let reason = format!("sequence_lens is {lens:?}; one step per call is supported");
            return Err(ctx.err(label, reason));
        }
    }
    let get = |k: usize, what: &str| -> Result<&Const, ImportError> {
        n.input
            .get(k)
            .filter(|s| !s.is_empty())
            .and_then(|s| consts.get(s))
            .ok_or_else(|| ctx.err(label, format!("input {what} is missing or not a constant")))
    };
    let (w, r) = (get(1, "W")?, get(2, "R")?);
    let hidden = r.dims.last().copied().unwrap_or(0);
    if hidden == 0 || w.dims != [1, 3 * hidden, width] || r.dims != [1, 3 * hidden, hidden] {
        let reason = format!(
            "W has shape {:?} and R {:?}; expected [1, {}, {width}] and [1, {}, {hidden}]",
            w.dims,
            r.dims,
            3 * hidden,
            3 * hidden
        );
        return Err(ctx.err(label, reason));
    }
    if let Some(hs) = attr(n, "hidden_size").filter(|a| a.r#type == attribute_type::INT) {
        if hs.i != hidden as i64 {
            let reason = format!("is {}, but R has {hidden} columns", hs.i);
            return Err(attr_err("hidden_size", reason));
        }
    }
    let bias = match n.input.get(3).filter(|s| !s.is_empty()) {
        Some(_) => {
            let b = get(3, "B")?;
            let v = b
                .floats()
                .ok_or_else(|| ctx.err(label, "B is an integer tensor"))?
                .to_vec();
            if v.len() != 6 * hidden {
                let reason = format!("B has {} values, expected {}", v.len(), 6 * hidden);
                return Err(ctx.err(label, reason));
            }
            v
        }
        None => vec![0.0; 6 * hidden],
    };
    let (Some(wv), Some(rv)) = (w.floats(), r.floats()) else {
        return Err(ctx.err(label, "W or R is an integer tensor"));
    };
    // ONNX blocks z, r, h; PyTorch's (and gpo's) r, z, n.
    let order = [1usize, 0, 2];
    let rows = |m: &[f32], cols: usize| -> Vec<Vec<f32>> {
        order
            .iter()
            .flat_map(|g| (0..hidden).map(move |j| (g * hidden + j) * cols))
            .map(|start| m[start..start + cols].to_vec())
            .collect()
    };
    let reorder = |b: &[f32]| -> Vec<f32> {
        order
            .iter()
            .flat_map(|g| b[g * hidden..(g + 1) * hidden].to_vec())
            .collect()
    };
    Ok(Layer::Gru {
        weight_ih: rows(wv, width),
        weight_hh: rows(rv, hidden),
        bias_ih: reorder(&bias[..3 * hidden]),
        bias_hh: reorder(&bias[3 * hidden..]),
    })
}
