//! `src/weights.rs`: every parameter as a `static`, written by a fixed-column writer.
//!
//! The file is declared `#[rustfmt::skip] mod weights;` because formatters put
//! one float on a line; here a row is wrapped at [`PER_LINE`] values, each
//! right-aligned in a [`CELL`]-wide column, so rows line up and diff well.

use std::fmt::Write;

use crate::model::{Model, Shape};
use crate::network::Layer;

/// Values per line.
const PER_LINE: usize = 8;
/// Width of one value cell, including its comma.
const CELL: usize = 16;

/// `{:?}` of an f32 is the shortest literal that parses back to the same bits.
fn lit(v: f32) -> String {
    format!("{v:?}")
}

/// A 1-D array literal at `indent`, wrapped and column-aligned.
fn vector(out: &mut String, values: &[f32], indent: usize) {
    let pad = " ".repeat(indent);
    out.push_str("[\n");
    for chunk in values.chunks(PER_LINE) {
        out.push_str(&pad);
        out.push_str("    ");
        for v in chunk {
            let _ = write!(out, "{:>CELL$}", format!("{},", lit(*v)));
        }
        out.push('\n');
    }
    out.push_str(&pad);
    out.push(']');
}

/// A 2-D array literal `[rows][cols]`.
fn matrix(out: &mut String, rows: &[Vec<f32>], indent: usize) {
    let pad = " ".repeat(indent);
    out.push_str("[\n");
    for row in rows {
        out.push_str(&pad);
        out.push_str("    ");
        vector(out, row, indent + 4);
        out.push_str(",\n");
    }
    out.push_str(&pad);
    out.push(']');
}

fn field_vec(out: &mut String, name: &str, values: &[f32], indent: usize) {
    let _ = write!(out, "{}{name}: ", " ".repeat(indent));
    vector(out, values, indent);
    out.push_str(",\n");
}

fn field_mat(out: &mut String, name: &str, rows: &[Vec<f32>], indent: usize) {
    let _ = write!(out, "{}{name}: ", " ".repeat(indent));
    matrix(out, rows, indent);
    out.push_str(",\n");
}

pub(super) fn generate(model: &Model, shape: &Shape, crate_name: &str) -> String {
    let mut uses = Vec::new();
    let mut body = String::new();
    for (i, layer) in model.layers.iter().enumerate() {
        let (din, dout) = (shape.layer_inputs[i], shape.layer_outputs[i]);
        match layer {
            Layer::Dense { weight, bias } => {
                uses.push("use gpo_runtime::dense::Dense;");
                let _ = writeln!(
                    body,
                    "\n/// Layer {i}: dense {din} → {dout}; `w` is `[{dout}][{din}]`."
                );
                let _ = writeln!(body, "pub static L{i}: Dense<{din}, {dout}> = Dense {{");
                field_mat(&mut body, "w", weight, 4);
                field_vec(&mut body, "b", bias, 4);
                body.push_str("};\n");
            }
            Layer::Normalize {
                mean,
                inv_std,
                clip,
            } => {
                uses.push("use gpo_runtime::normalize::Normalize;");
                let _ = writeln!(
                    body,
                    "\n/// Layer {i}: normalise {din} features, `clip((x − mean)·inv_std, ±clip)`."
                );
                let _ = writeln!(body, "pub static L{i}: Normalize<{din}> = Normalize {{");
                field_vec(&mut body, "mean", mean, 4);
                field_vec(&mut body, "inv_std", inv_std, 4);
                let c = clip.map_or_else(|| "f32::INFINITY".to_owned(), lit);
                let _ = writeln!(body, "    clip: {c},");
                body.push_str("};\n");
            }
            Layer::Gru {
                weight_ih,
                weight_hh,
                bias_ih,
                bias_hh,
            } => {
                uses.push("use gpo_runtime::gru::{Gru, GruGate};");
                let h = dout;
                let _ = writeln!(
                    body,
                    "\n/// Layer {i}: GRU {din} → {h} (PyTorch gate order r, z, n; `w_i` is `[{h}][{din}]`, `w_h` is `[{h}][{h}]`)."
                );
                let _ = writeln!(body, "pub static L{i}: Gru<{din}, {h}> = Gru {{");
                for (g, name) in ["r", "z", "n"].iter().enumerate() {
                    let rows = g * h..(g + 1) * h;
                    let _ = writeln!(body, "    {name}: GruGate {{");
                    field_mat(&mut body, "w_i", &weight_ih[rows.clone()], 8);
                    field_vec(&mut body, "b_i", &bias_ih[rows.clone()], 8);
                    field_mat(&mut body, "w_h", &weight_hh[rows.clone()], 8);
                    field_vec(&mut body, "b_h", &bias_hh[rows], 8);
                    body.push_str("    },\n");
                }
                body.push_str("};\n");
            }
            _ => {}
        }
    }
    if let Some((low, high)) = model.head.limits() {
        let a = low.len();
        let _ = writeln!(body, "\n/// Lower actuator limits, `[{a}]`.");
        let _ = write!(body, "pub static ACTION_LOW: [f32; {a}] = ");
        vector(&mut body, low, 0);
        body.push_str(";\n");
        let _ = writeln!(body, "\n/// Upper actuator limits, `[{a}]`.");
        let _ = write!(body, "pub static ACTION_HIGH: [f32; {a}] = ");
        vector(&mut body, high, 0);
        body.push_str(";\n");
    }
    uses.sort_unstable();
    uses.dedup();
    let mut out = String::new();
    let _ = writeln!(out, "//! Parameters of `{crate_name}`, as frozen in `model.json` (f32; each literal reads back bit-exactly).");
    out.push_str("// Random weights can look like π or carry more digits than f32 keeps in\n");
    out.push_str("// clippy's view; they are exact as written.\n");
    out.push_str("#![allow(clippy::approx_constant, clippy::excessive_precision)]\n\n");
    for u in uses {
        out.push_str(u);
        out.push('\n');
    }
    out.push_str(&body);
    out
}
