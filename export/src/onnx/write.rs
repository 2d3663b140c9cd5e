//! `model.json` → ONNX (opset 13): the learner as standard operators, for other runtimes.
//!
//! Inputs: `obs` `[1, obs_dim]`, then `h_in_K` `[1, 1, H]` per GRU layer
//! (zeros at an episode start). Outputs: `action` (`[1, A]` float, or `[1]`
//! int64 for an argmax head), `head_input` `[1, A]` (the head's input, the
//! logits of a discrete policy), then `h_out_K`. The head is written as the
//! runtime computes it (`low + (high − low)·(0.5·(tanh(y) + 1))`, clipped),
//! so other runtimes differ from gpo only by their `tanh` and summation order.
//! `metadata_props` carry the provenance and the head, so importing the file
//! gives back the same `model.json`. A history controller's graph reads its
//! window: `obs` is `[1, k·obs_dim]`, the last `k` observations stacked
//! oldest first (the caller keeps the window; `gpo.history` says `k`).

use std::path::Path;

use prost::Message;

use super::proto::{
    attribute_type, data_type, AttributeProto, Dimension, GraphProto, ModelProto, NodeProto,
    OperatorSetIdProto, StringStringEntryProto, TensorProto, TensorShapeProto, TensorTypeProto,
    TypeProto, ValueInfoProto,
};
use super::{float_tensor, int64_tensor, meta, IR_VERSION, OPSET};
use crate::error::{ExportError, Result};
use crate::model::{ActionHead, Model};
use crate::network::Layer;

fn value(name: &str, elem: i32, dims: &[usize]) -> ValueInfoProto {
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            tensor_type: Some(TensorTypeProto {
                elem_type: elem,
                shape: Some(TensorShapeProto {
                    dim: dims
                        .iter()
                        .map(|d| Dimension {
                            dim_value: *d as i64,
                            dim_param: String::new(),
                        })
                        .collect(),
                }),
            }),
        }),
        doc_string: String::new(),
    }
}

fn attr_f(name: &str, f: f32) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: attribute_type::FLOAT,
        f,
        ..Default::default()
    }
}

fn attr_i(name: &str, i: i64) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: attribute_type::INT,
        i,
        ..Default::default()
    }
}

/// Accumulates nodes and initializers with fresh names.
struct Builder {
    nodes: Vec<NodeProto>,
    init: Vec<TensorProto>,
    count: usize,
}

impl Builder {
    fn fresh(&mut self, what: &str) -> String {
        self.count += 1;
        format!("{what}_{}", self.count)
    }

    fn constant(&mut self, what: &str, dims: &[usize], v: &[f32]) -> String {
        let name = self.fresh(what);
        self.init.push(float_tensor(&name, dims, v));
        name
    }

    fn node(&mut self, op: &str, inputs: Vec<String>, attrs: Vec<AttributeProto>) -> String {
        let out = self.fresh(&op.to_lowercase());
        self.node_to(op, inputs, vec![out.clone()], attrs);
        out
    }

    fn node_to(
        &mut self,
        op: &str,
        inputs: Vec<String>,
        outputs: Vec<String>,
        attrs: Vec<AttributeProto>,
    ) {
        let name = format!("{op}_{}", self.nodes.len());
        self.nodes.push(NodeProto {
            input: inputs,
            output: outputs,
            name,
            op_type: op.into(),
            attribute: attrs,
            ..Default::default()
        });
    }
}

/// The model as an ONNX protobuf.
pub fn to_onnx(history_model: &Model) -> Result<ModelProto> {
    // The graph is the memoryless model over the window; the names stay one
    // observation's, for the import to rebuild the history model.
    let model = &history_model.windowed();
    let shape = model.validate()?;
    let mut b = Builder {
        nodes: Vec::new(),
        init: Vec::new(),
        count: 0,
    };
    let mut inputs = vec![value("obs", data_type::FLOAT, &[1, model.obs_dim])];
    let mut state_outputs = Vec::new();
    let mut cur = "obs".to_string();
    for (i, layer) in model.layers.iter().enumerate() {
        let width = shape.layer_inputs[i];
        cur = match layer {
            Layer::Dense { weight, bias } => {
                let w = b.constant("weight", &[bias.len(), width], &weight.concat());
                let c = b.constant("bias", &[bias.len()], bias);
                b.node("Gemm", vec![cur, w, c], vec![attr_i("transB", 1)])
            }
            Layer::Normalize {
                mean,
                inv_std,
                clip,
            } => {
                let m = b.constant("mean", &[width], mean);
                let s = b.constant("inv_std", &[width], inv_std);
                let x = b.node("Sub", vec![cur, m], vec![]);
                let y = b.node("Mul", vec![x, s], vec![]);
                match clip {
                    Some(c) => {
                        let lo = b.constant("clip_min", &[], &[-c]);
                        let hi = b.constant("clip_max", &[], &[*c]);
                        b.node("Clip", vec![y, lo, hi], vec![])
                    }
                    None => y,
                }
            }
            Layer::Gru {
                weight_ih,
                weight_hh,
                bias_ih,
                bias_hh,
            } => {
                let h = bias_ih.len() / 3;
                // gpo's gate blocks r, z, n → ONNX's z, r, h.
                let order = [1usize, 0, 2];
                let blocks = |m: &[Vec<f32>]| -> Vec<f32> {
                    order
                        .iter()
                        .flat_map(|g| m[g * h..(g + 1) * h].concat())
                        .collect()
                };
                let bias: Vec<f32> = [bias_ih, bias_hh]
                    .iter()
                    .flat_map(|v| {
                        order
                            .iter()
                            .flat_map(move |g| v[g * h..(g + 1) * h].to_vec())
                    })
                    .collect();
                let w = b.constant("gru_w", &[1, 3 * h, width], &blocks(weight_ih));
                let r = b.constant("gru_r", &[1, 3 * h, h], &blocks(weight_hh));
                let bb = b.constant("gru_b", &[1, 6 * h], &bias);
                let k = state_outputs.len();
                let h_in = format!("h_in_{k}");
                let h_out = format!("h_out_{k}");
                inputs.push(value(&h_in, data_type::FLOAT, &[1, 1, h]));
                state_outputs.push(value(&h_out, data_type::FLOAT, &[1, 1, h]));
                let axes0 = b.fresh("axes");
                b.init.push(int64_tensor(&axes0, &[1], &[0]));
                let x = b.node("Unsqueeze", vec![cur, axes0], vec![]);
                let y = b.fresh("gru_y");
                b.node_to(
                    "GRU",
                    vec![x, w, r, bb, String::new(), h_in],
                    vec![y.clone(), h_out],
                    vec![
                        attr_i("hidden_size", h as i64),
                        attr_i("linear_before_reset", 1),
                    ],
                );
                let axes = b.fresh("axes");
                b.init.push(int64_tensor(&axes, &[2], &[0, 1]));
                b.node("Squeeze", vec![y, axes], vec![])
            }
            Layer::Relu => b.node("Relu", vec![cur], vec![]),
            Layer::LeakyRelu { alpha } => {
                b.node("LeakyRelu", vec![cur], vec![attr_f("alpha", *alpha)])
            }
            Layer::Tanh => b.node("Tanh", vec![cur], vec![]),
            Layer::Sigmoid => b.node("Sigmoid", vec![cur], vec![]),
            Layer::Silu => {
                let s = b.node("Sigmoid", vec![cur.clone()], vec![]);
                b.node("Mul", vec![cur, s], vec![])
            }
            Layer::Elu { alpha } => b.node("Elu", vec![cur], vec![attr_f("alpha", *alpha)]),
            Layer::Identity => b.node("Identity", vec![cur], vec![]),
        };
    }
    let a = model.head.input_dim();
    // The last node's output is renamed, so that no Identity node (which
    // would import as an identity layer) stands between it and the head.
    match b
        .nodes
        .last_mut()
        .filter(|n| n.output.first() == Some(&cur))
    {
        Some(last) => last.output[0] = "head_input".into(),
        None => b.node_to("Identity", vec![cur], vec!["head_input".into()], vec![]),
    }
    let clip = |b: &mut Builder, x: String, low: &[f32], high: &[f32]| {
        let lo = b.constant("low", &[a], low);
        let hi = b.constant("high", &[a], high);
        let y = b.node("Max", vec![x, lo], vec![]);
        b.node_to("Min", vec![y, hi], vec!["action".into()], vec![]);
    };
    let action = match &model.head {
        ActionHead::TanhGaussianMean { low, high } => {
            let t = b.node("Tanh", vec!["head_input".into()], vec![]);
            let one = b.constant("one", &[], &[1.0]);
            let half = b.constant("half", &[], &[0.5]);
            let span: Vec<f32> = low.iter().zip(high).map(|(l, h)| h - l).collect();
            let span = b.constant("span", &[a], &span);
            let lo = b.constant("low", &[a], low);
            let u = b.node("Add", vec![t, one], vec![]);
            let v = b.node("Mul", vec![half, u], vec![]);
            let w = b.node("Mul", vec![span, v], vec![]);
            let x = b.node("Add", vec![lo, w], vec![]);
            clip(&mut b, x, low, high);
            value("action", data_type::FLOAT, &[1, a])
        }
        ActionHead::GaussianMean { low, high } => {
            clip(&mut b, "head_input".into(), low, high);
            value("action", data_type::FLOAT, &[1, a])
        }
        ActionHead::CategoricalArgmax { .. } => {
            b.node_to(
                "ArgMax",
                vec!["head_input".into()],
                vec!["action".into()],
                vec![attr_i("axis", 1), attr_i("keepdims", 0)],
            );
            value("action", data_type::INT64, &[1])
        }
        ActionHead::Identity { .. } => {
            b.node_to(
                "Identity",
                vec!["head_input".into()],
                vec!["action".into()],
                vec![],
            );
            value("action", data_type::FLOAT, &[1, a])
        }
    };
    let mut outputs = vec![action, value("head_input", data_type::FLOAT, &[1, a])];
    outputs.extend(state_outputs);
    let head_json = json(&model.head)?;
    let prov_json = json(&model.provenance)?;
    // Names travel as metadata too, so the round trip gives the same model.json.
    let mut names = Vec::new();
    for (key, list) in [
        (meta::OBS_NAMES, &history_model.obs_names),
        (meta::ACTION_NAMES, &model.action_names),
    ] {
        if !list.is_empty() {
            names.push((key, json(list)?));
        }
    }
    Ok(ModelProto {
        ir_version: IR_VERSION,
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: OPSET,
        }],
        producer_name: "gpo".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        graph: Some(GraphProto {
            node: b.nodes,
            name: "gpo_learner".into(),
            initializer: b.init,
            input: inputs,
            output: outputs,
            ..Default::default()
        }),
        metadata_props: [
            (meta::PROVENANCE, prov_json),
            (meta::HEAD, head_json),
            (meta::HEAD_INPUT, "head_input".to_string()),
        ]
        .into_iter()
        .chain(names)
        .chain(
            history_model
                .history
                .map(|k| (meta::HISTORY, k.to_string())),
        )
        .map(|(k, v)| StringStringEntryProto {
            key: k.into(),
            value: v,
        })
        .collect(),
        ..Default::default()
    })
}

/// A metadata value: compact JSON.
fn json<T: serde::Serialize>(v: &T) -> Result<String> {
    serde_json::to_string(v).map_err(|e| ExportError::Json {
        path: "<onnx metadata>".into(),
        field: ".".into(),
        message: e.to_string(),
    })
}

/// The model's ONNX bytes.
pub fn to_bytes(model: &Model) -> Result<Vec<u8>> {
    Ok(to_onnx(model)?.encode_to_vec())
}

/// Writes `path` (refusing to replace a file unless `overwrite`).
pub fn write_file(model: &Model, path: &Path, overwrite: bool) -> Result<()> {
    let bytes = to_bytes(model).map_err(|e| match e {
        ExportError::Model(source) => ExportError::invalid(path, source),
        e => e,
    })?;
    crate::output::write_file(path, &bytes, overwrite)
}
