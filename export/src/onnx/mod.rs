//! ONNX in and out: actors trained elsewhere become `model.json`, and ours become `.onnx`.
//!
//! - [`proto`]: the protobuf messages, declared by hand.
//! - [`import`](mod@import): an ONNX graph → [`Model`](crate::model::Model), for
//!   feed-forward and GRU actors; anything else is an error that names the node.
//! - [`write`](mod@write): a model → ONNX (opset 13), with the head as ONNX
//!   operators and gpo's provenance in `metadata_props`, so that importing the
//!   file gives back the same `model.json` byte for byte.
//!
//! Supported operators are listed in [`SUPPORTED_OPS`] and, with what each
//! becomes, in `docs/onnx.md`.

mod convert;
mod fold;
mod graph;
pub mod import;
pub mod proto;
pub mod write;

use std::path::{Path, PathBuf};

use prost::Message;

use crate::error::ModelError;
use proto::{data_type, ModelProto, TensorProto};

/// What the import found besides the model.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportReport {
    /// The observation input's name.
    pub input: String,
    /// The output the chain ends at.
    pub output: String,
    /// GRU initial-state inputs, in layer order (the model keeps them as state).
    pub state_inputs: Vec<String>,
    /// Nodes converted, `op_type` each, in order.
    pub converted: Vec<String>,
    /// Nodes off the action path, ignored (`name (op)`).
    pub ignored: Vec<String>,
    /// Conversions that are not bit-exact, one sentence each.
    pub notes: Vec<String>,
}

/// The opset [`write`](mod@write) targets.
pub const OPSET: i64 = 13;
/// The IR version written with [`OPSET`].
pub const IR_VERSION: i64 = 8;

/// `metadata_props` keys gpo writes and reads back.
pub mod meta {
    /// The model's provenance, as JSON.
    pub const PROVENANCE: &str = "gpo.provenance";
    /// The action head, as JSON (`model.json`'s `head`).
    pub const HEAD: &str = "gpo.head";
    /// The graph output that carries the head's input.
    pub const HEAD_INPUT: &str = "gpo.head_input";
    /// The observation entries' names, as a JSON array (written only where
    /// the model has them).
    pub const OBS_NAMES: &str = "gpo.obs_names";
    /// The action entries' names, likewise.
    pub const ACTION_NAMES: &str = "gpo.action_names";
    /// A history controller's window `k` (a decimal integer): the graph's
    /// `obs` is the last `k` observations stacked oldest first, and the
    /// names above are one observation's.
    pub const HISTORY: &str = "gpo.history";
}

/// Operators the importer understands, by what they become.
pub const SUPPORTED_OPS: [&str; 29] = [
    "Gemm",
    "MatMul",
    "Add",
    "Sub",
    "Mul",
    "Div",
    "Relu",
    "LeakyRelu",
    "Tanh",
    "Sigmoid",
    "Elu",
    "Softplus",
    "GRU",
    "Clip",
    "Max",
    "Min",
    "ArgMax",
    "Identity",
    "Flatten",
    "Reshape",
    "Squeeze",
    "Unsqueeze",
    "Transpose",
    "Dropout",
    "Constant",
    "Sqrt",
    "Neg",
    "Reciprocal",
    "Cast",
];

/// Errors of ONNX and `.nnet` import; each names the file and the node,
/// tensor or line.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The bytes are not an ONNX protobuf.
    #[error("{}: not an ONNX model (protobuf decoding failed: {message})", path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// prost's description.
        message: String,
    },
    /// A part of the graph (or an option) that this importer cannot express.
    #[error("{}: {location}: {reason}", path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// E.g. `node 3 "/actor/Gemm_1" (Gemm), attribute transA`.
        location: String,
        /// What is wrong and what would work.
        reason: String,
    },
    /// A `.nnet` file is malformed.
    #[error("{}: line {line}: {reason}", path.display())]
    Nnet {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong, with the value.
        reason: String,
    },
    /// The imported network is not a valid model.
    #[error("{}: the imported network is invalid: {source}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        #[source]
        source: ModelError,
    },
}

/// Reads and decodes an `.onnx` file.
pub fn read_proto(path: &Path) -> Result<ModelProto, ImportError> {
    let bytes = std::fs::read(path).map_err(|source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    ModelProto::decode(bytes.as_slice()).map_err(|e| ImportError::Decode {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Values of a constant tensor.
#[derive(Debug, Clone, PartialEq)]
pub enum Values {
    /// `FLOAT` (and `DOUBLE`, rounded to nearest).
    F32(Vec<f32>),
    /// `INT32` and `INT64`.
    I64(Vec<i64>),
}

/// A constant: shape and row-major values.
#[derive(Debug, Clone, PartialEq)]
pub struct Const {
    /// Shape (empty for a scalar).
    pub dims: Vec<usize>,
    /// Values, `dims.iter().product()` of them.
    pub values: Values,
}

impl Const {
    /// A float constant.
    pub fn f32(dims: Vec<usize>, v: Vec<f32>) -> Self {
        Const {
            dims,
            values: Values::F32(v),
        }
    }

    /// The float values, `None` for an integer tensor.
    pub fn floats(&self) -> Option<&[f32]> {
        match &self.values {
            Values::F32(v) => Some(v),
            Values::I64(_) => None,
        }
    }

    /// The values as integers (floats that are whole numbers too).
    pub fn ints(&self) -> Option<Vec<i64>> {
        match &self.values {
            Values::I64(v) => Some(v.clone()),
            Values::F32(v) => v
                .iter()
                .map(|x| (x.fract() == 0.0).then_some(*x as i64))
                .collect(),
        }
    }

    /// Number of values.
    pub fn len(&self) -> usize {
        match &self.values {
            Values::F32(v) => v.len(),
            Values::I64(v) => v.len(),
        }
    }

    /// No values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Decodes a tensor's values (`raw_data` little-endian, or the typed field).
pub(crate) fn decode_tensor(t: &TensorProto) -> Result<Const, String> {
    if t.data_location == 1 {
        return Err("its data is stored in an external file, which is not supported: re-export with the weights inside the model (`torch.onnx.export` does so below 2 GiB)".into());
    }
    let dims: Vec<usize> = t
        .dims
        .iter()
        .map(|d| usize::try_from(*d).map_err(|_| format!("has dimension {d}")))
        .collect::<Result<_, _>>()?;
    let n: usize = dims.iter().product();
    let raw = &t.raw_data;
    let values = match t.data_type {
        data_type::FLOAT => Values::F32(if raw.is_empty() {
            t.float_data.clone()
        } else {
            raw.chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()
        }),
        data_type::DOUBLE => Values::F32(if raw.is_empty() {
            t.double_data.iter().map(|v| *v as f32).collect()
        } else {
            raw.chunks_exact(8)
                .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32)
                .collect()
        }),
        data_type::INT64 => Values::I64(if raw.is_empty() {
            t.int64_data.clone()
        } else {
            raw.chunks_exact(8)
                .map(|c| i64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
                .collect()
        }),
        data_type::INT32 => Values::I64(if raw.is_empty() {
            t.int32_data.iter().map(|v| i64::from(*v)).collect()
        } else {
            raw.chunks_exact(4)
                .map(|c| i64::from(i32::from_le_bytes([c[0], c[1], c[2], c[3]])))
                .collect()
        }),
        other => {
            return Err(format!(
                "has data type {other}; only FLOAT (1), DOUBLE (11), INT32 (6) and INT64 (7) are supported"
            ))
        }
    };
    let c = Const { dims, values };
    if c.len() != n {
        return Err(format!(
            "holds {} values but its shape {:?} needs {n}",
            c.len(),
            t.dims
        ));
    }
    Ok(c)
}

/// A float tensor with its values in `raw_data` (what PyTorch writes).
pub fn float_tensor(name: &str, dims: &[usize], values: &[f32]) -> TensorProto {
    TensorProto {
        dims: dims.iter().map(|d| *d as i64).collect(),
        data_type: data_type::FLOAT,
        name: name.into(),
        raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..Default::default()
    }
}

/// An int64 tensor.
pub fn int64_tensor(name: &str, dims: &[usize], values: &[i64]) -> TensorProto {
    TensorProto {
        dims: dims.iter().map(|d| *d as i64).collect(),
        data_type: data_type::INT64,
        name: name.into(),
        raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..Default::default()
    }
}
