//! An int8 [`QModel`] → a `no_std` crate in `gpo_runtime::quant`'s integer arithmetic (`Cargo.toml`, `src/lib.rs`, `src/weights.rs`, `qmodel.json`).
//!
//! The crate has the float crate's shape: `OBS_DIM`, `ACTION_DIM`, the
//! resource constants, the actuator limits and names, and a `Controller`
//! implementing `gpo_runtime::Policy`, so firmware links either the same way.

use std::fmt::Write;
use std::path::PathBuf;

use super::{cargo_toml, check_crate_name, header, CodegenOptions};
use crate::error::{ExportError, Result};
use crate::qmodel::{QHead, QLayer, QModel};

/// Values per line in `weights.rs`.
const PER_LINE: usize = 16;

/// A generated quantised crate, in memory.
#[derive(Debug, Clone)]
pub struct GeneratedQuantCrate {
    /// Relative path and contents of each file.
    pub files: Vec<(PathBuf, Vec<u8>)>,
    /// sha256 of `qmodel.json` as written into the crate.
    pub qmodel_sha256: String,
    /// Bytes of parameters (flash), [`QModel::weight_bytes`].
    pub weight_bytes: usize,
    /// Multiply-accumulates per call.
    pub macs: usize,
    /// Bytes of RAM: activation buffers on the stack (int8, the two widest
    /// live) and a history controller's f32 window.
    pub ram_bytes: usize,
}

/// `values` as an array literal of right-aligned integer cells.
fn ints<T: std::fmt::Display>(out: &mut String, values: &[T], indent: usize, cell: usize) {
    let pad = " ".repeat(indent);
    out.push_str("[\n");
    for chunk in values.chunks(PER_LINE) {
        out.push_str(&pad);
        out.push_str("    ");
        for v in chunk {
            let _ = write!(out, "{:>cell$}", format!("{v},"));
        }
        out.push('\n');
    }
    out.push_str(&pad);
    out.push(']');
}

/// `values` as an f32 array literal (`{:?}`: shortest text, exact bits).
fn floats(out: &mut String, values: &[f32], indent: usize) {
    let pad = " ".repeat(indent);
    out.push_str("[\n");
    for chunk in values.chunks(8) {
        out.push_str(&pad);
        out.push_str("    ");
        for v in chunk {
            let _ = write!(out, "{:>16}", format!("{v:?},"));
        }
        out.push('\n');
    }
    out.push_str(&pad);
    out.push(']');
}

/// Generates the crate for `q` (validated first).
pub fn generate_quantized(q: &QModel, opts: &CodegenOptions) -> Result<GeneratedQuantCrate> {
    check_crate_name(&opts.crate_name)?;
    let action_dim = q.validate().map_err(ExportError::Model)?;
    let json = q.to_bytes()?;
    let sha = crate::document::sha256_hex(&json);
    let head_line = header(&sha);
    let name = &opts.crate_name;
    let p = &q.provenance;

    // Widths through the layers, and the MACs.
    let input_dim = q.input_dim();
    let mut width = input_dim;
    let mut widths = vec![width];
    let mut macs = 0;
    for l in &q.layers {
        if let QLayer::Dense { weight, .. } = l {
            macs += width * weight.len();
            width = weight.len();
        }
        widths.push(width);
    }
    let ram_bytes = {
        let mut w = widths.clone();
        w.sort_unstable();
        // A history controller also keeps its f32 window.
        w.iter().rev().take(2).sum::<usize>() + q.history.map_or(0, |_| input_dim * 4)
    };

    // weights.rs
    let mut w = String::new();
    let _ = writeln!(
        w,
        "//! Parameters of `{name}`, int8-quantised (`qmodel.json`): weights tiled in blocks of `gpo_runtime::quant::QLANES` outputs, int32 biases, Q31 multipliers, 256-entry tables."
    );
    w.push_str("\nuse gpo_runtime::quant::QDense;\n");
    let _ = writeln!(
        w,
        "\n/// Observation → int8: `round(x·INPUT_A + INPUT_C)` per entry (scale {:?} per step).",
        q.input.scale
    );
    let _ = write!(w, "pub static INPUT_A: [f32; {input_dim}] = ");
    floats(&mut w, &q.input.a, 0);
    w.push_str(";\n");
    let _ = writeln!(w, "\n/// Offsets of the input quantisation.");
    let _ = write!(w, "pub static INPUT_C: [f32; {input_dim}] = ");
    floats(&mut w, &q.input.c, 0);
    w.push_str(";\n");
    let (mut dense_n, mut table_n) = (0, 0);
    let mut width = input_dim;
    for (k, l) in q.layers.iter().enumerate() {
        match l {
            QLayer::Dense {
                weight,
                bias,
                multiplier,
                shift,
                scale,
            } => {
                let (i, o) = (width, weight.len());
                let _ = writeln!(
                    w,
                    "\n/// Layer {k}: dense {i} → {o}, output scale {scale:?} per step."
                );
                let _ = writeln!(
                    w,
                    "pub static QDENSE_{dense_n}: QDense<{i}, {o}, {}> = QDense {{",
                    i * o
                );
                w.push_str("    w: ");
                let rows = weight.concat();
                let mut tiled = vec![0i8; rows.len()];
                gpo_runtime::dense::tile_of(gpo_runtime::quant::QLANES, &rows, i, o, &mut tiled);
                ints(&mut w, &tiled, 4, 6);
                w.push_str(",\n    b: ");
                ints(&mut w, bias, 4, 12);
                w.push_str(",\n    m0: ");
                ints(&mut w, multiplier, 4, 12);
                w.push_str(",\n    shift: ");
                ints(&mut w, shift, 4, 6);
                w.push_str(",\n};\n");
                dense_n += 1;
                width = o;
            }
            QLayer::Table {
                function,
                table,
                scale,
                max_error,
            } => {
                let _ = writeln!(
                    w,
                    "\n/// Layer {k}: {function} as a table, output scale {scale:?} per step, largest error {max_error:.3e}."
                );
                let _ = write!(w, "pub static TABLE_{table_n}: [i8; 256] = ");
                ints(&mut w, table, 0, 6);
                w.push_str(";\n");
                table_n += 1;
            }
        }
    }
    if let QHead::Tables {
        head,
        tables,
        low,
        high,
    } = &q.head
    {
        let a = tables.len();
        let _ = writeln!(
            w,
            "\n/// The head ({head}) per action entry, at the last layer's int8 output + 128."
        );
        let _ = writeln!(w, "pub static HEAD: [[f32; 256]; {a}] = [");
        for t in tables {
            w.push_str("    ");
            floats(&mut w, t, 4);
            w.push_str(",\n");
        }
        w.push_str("];\n");
        if !low.is_empty() {
            let _ = writeln!(w, "\n/// Lower actuator limits, `[{a}]`.");
            let _ = write!(w, "pub static ACTION_LOW: [f32; {a}] = ");
            floats(&mut w, low, 0);
            w.push_str(";\n");
            let _ = writeln!(w, "\n/// Upper actuator limits, `[{a}]`.");
            let _ = write!(w, "pub static ACTION_HIGH: [f32; {a}] = ");
            floats(&mut w, high, 0);
            w.push_str(";\n");
        }
    }
    super::weights_rs::names(&mut w, &q.obs_names, &q.action_names);

    // lib.rs
    let continuous = matches!(q.head, QHead::Tables { .. });
    let limited = matches!(&q.head, QHead::Tables { low, .. } if !low.is_empty());
    let mut l = String::new();
    let _ = writeln!(
        l,
        "//! Frozen GPO learner `{name}`, int8-quantised: task `{}`, algorithm `{}`, seed {}, {} env steps.",
        p.task, p.algo, p.seed, p.env_steps
    );
    let _ = writeln!(
        l,
        "//!\n//! Generated from `qmodel.json` (sha256:{sha}), quantised from `model.json`\n//! sha256:{} with scales calibrated on {} observations ({}).",
        q.float_sha256, q.calibration.observations, q.calibration.source
    );
    l.push_str("//! Integer arithmetic (`gpo_runtime::quant`): the same actions as\n//! `gpo-export`'s quantised interpreter on every target, with or without an FPU\n//! (the input quantisation, a few f32 operations a call, is the only float work).\n");
    l.push_str("#![no_std]\n#![forbid(unsafe_code)]\n\n");
    let mut uses = vec!["qdense", "quantize_input"];
    if table_n > 0 {
        uses.push("lut");
    }
    uses.push(if continuous {
        "table_head"
    } else {
        "argmax_i8"
    });
    uses.sort_unstable();
    if q.history.is_some() {
        l.push_str("use gpo_runtime::history::Window;\n");
    }
    let _ = writeln!(l, "use gpo_runtime::quant::{{{}}};", uses.join(", "));
    l.push_str("use gpo_runtime::Policy;\n\n#[rustfmt::skip]\nmod weights;\n\n");
    let _ = writeln!(
        l,
        "/// Observation length.\npub const OBS_DIM: usize = {};\n",
        q.obs_dim
    );
    if let Some(k) = q.history {
        let _ = writeln!(
            l,
            "/// Observations the controller's window holds (it acts on the last `HISTORY`).\npub const HISTORY: usize = {k};\n\n/// Width of the network's input, `HISTORY · OBS_DIM`.\npub const INPUT_DIM: usize = {input_dim};\n"
        );
    }
    if continuous {
        let _ = writeln!(
            l,
            "/// Action length, in actuator units.\npub const ACTION_DIM: usize = {action_dim};\n"
        );
    } else {
        let _ = writeln!(
            l,
            "/// Number of discrete actions (`act` returns an index below it).\npub const ACTIONS: usize = {};\n",
            widths.last().copied().unwrap_or(0)
        );
    }
    let _ = writeln!(l, "/// sha256 of the `qmodel.json` this crate was generated from.\npub const QMODEL_SHA256: &str = \"{sha}\";\n");
    let _ = writeln!(l, "/// sha256 of the float `model.json` it was quantised from.\npub const FLOAT_MODEL_SHA256: &str =\n    \"{}\";\n", q.float_sha256);
    let _ = writeln!(
        l,
        "/// Bytes of parameters (flash).\npub const WEIGHT_BYTES: usize = {};\n",
        q.weight_bytes()
    );
    let _ = writeln!(
        l,
        "/// Bytes of RAM for activation buffers and the observation window.\npub const RAM_BYTES: usize = {ram_bytes};\n"
    );
    let _ = writeln!(l, "/// Multiply-accumulates per inference (int8 × int8 → int32).\npub const MACS: usize = {macs};\n");
    if limited {
        l.push_str("/// Lower actuator limits, `[ACTION_DIM]`: every action component is at least this.\npub use weights::ACTION_LOW;\n\n");
        l.push_str("/// Upper actuator limits, `[ACTION_DIM]`: every action component is at most this.\npub use weights::ACTION_HIGH;\n\n");
    }
    if !q.obs_names.is_empty() {
        l.push_str("/// What each observation entry is, with its unit, in `obs` order.\npub use weights::OBS_NAMES;\n\n");
    }
    if !q.action_names.is_empty() {
        l.push_str("/// What each action entry drives.\npub use weights::ACTION_NAMES;\n\n");
    }
    if q.history.is_some() {
        l.push_str("/// The quantised learner. `Controller::new()` is `const`, so it can live in a `static`.\n#[derive(Debug, Clone, Default)]\npub struct Controller {\n    /// The last `HISTORY` raw observations, oldest first (`[INPUT_DIM]`); the first `act` after `new` or `reset` fills every slot.\n    window: Window<INPUT_DIM>,\n}\n\nimpl Controller {\n    /// A controller ready for its first step.\n    pub const fn new() -> Self {\n        Self {\n            window: Window::new(),\n        }\n    }\n\n    /// The observation window as the last `act` left it (`[INPUT_DIM]`, oldest first).\n    pub const fn window(&self) -> &[f32; INPUT_DIM] {\n        &self.window.values\n    }\n}\n\n");
    } else {
        l.push_str("/// The quantised learner. `Controller::new()` is `const`, so it can live in a `static`.\n#[derive(Debug, Clone, Default)]\npub struct Controller {}\n\nimpl Controller {\n    /// A controller ready for its first step.\n    pub const fn new() -> Self {\n        Self {}\n    }\n}\n\n");
    }
    l.push_str("impl Policy<OBS_DIM> for Controller {\n");
    if continuous {
        l.push_str("    /// Action: read from the head's table, always inside the limits.\n    type Action = [f32; ACTION_DIM];\n");
    } else {
        l.push_str("    /// Action: the index of the largest int8 logit, lowest on ties.\n    type Action = usize;\n");
    }
    if q.history.is_some() {
        l.push_str("    /// Empties the observation window; call at every episode start.\n    fn reset(&mut self) {\n        self.window.reset();\n    }\n");
        l.push_str("    fn act(&mut self, obs: &[f32; OBS_DIM]) -> Self::Action {\n");
        l.push_str("        self.window.push(obs);\n        let mut x = [0i8; INPUT_DIM];\n        let window = &self.window.values;\n        let inputs = window.iter().zip(&weights::INPUT_A).zip(&weights::INPUT_C);\n");
    } else {
        l.push_str("    /// Feed-forward: nothing to reset.\n    fn reset(&mut self) {}\n");
        l.push_str("    fn act(&mut self, obs: &[f32; OBS_DIM]) -> Self::Action {\n");
        l.push_str("        let mut x = [0i8; OBS_DIM];\n        let inputs = obs.iter().zip(&weights::INPUT_A).zip(&weights::INPUT_C);\n");
    }
    l.push_str("        for (q, ((o, a), c)) in x.iter_mut().zip(inputs) {\n            *q = quantize_input(*o, *a, *c);\n        }\n");
    let (mut cur, mut dn, mut tn) = ("x".to_string(), 0, 0);
    for (k, layer) in q.layers.iter().enumerate() {
        match layer {
            QLayer::Dense { weight, .. } => {
                let next = format!("x{k}");
                let _ = writeln!(
                    l,
                    "        let mut {next} = [0i8; {}];\n        qdense(&weights::QDENSE_{dn}, &{cur}, &mut {next});",
                    weight.len()
                );
                cur = next;
                dn += 1;
            }
            QLayer::Table { .. } => {
                let _ = writeln!(l, "        lut(&mut {cur}, &weights::TABLE_{tn});");
                tn += 1;
            }
        }
    }
    if continuous {
        let _ = writeln!(l, "        table_head(&{cur}, &weights::HEAD)");
    } else {
        let _ = writeln!(l, "        argmax_i8(&{cur})");
    }
    l.push_str("    }\n}\n");

    Ok(GeneratedQuantCrate {
        files: vec![
            (
                PathBuf::from("Cargo.toml"),
                cargo_toml::generate(name, &opts.runtime, &q.provenance, &sha).into_bytes(),
            ),
            (
                PathBuf::from("src/lib.rs"),
                format!("{head_line}{l}").into_bytes(),
            ),
            (
                PathBuf::from("src/weights.rs"),
                format!("{head_line}{w}").into_bytes(),
            ),
            (PathBuf::from("qmodel.json"), json),
        ],
        qmodel_sha256: sha,
        weight_bytes: q.weight_bytes(),
        macs,
        ram_bytes,
    })
}
