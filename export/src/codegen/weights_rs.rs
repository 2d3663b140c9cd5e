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
    lines(out, values, &pad);
    out.push_str(&pad);
    out.push(']');
}

/// `values` as lines of [`PER_LINE`] column-aligned cells, each line at `pad` + 4.
fn lines(out: &mut String, values: &[f32], pad: &str) {
    for chunk in values.chunks(PER_LINE) {
        out.push_str(pad);
        out.push_str("    ");
        for v in chunk {
            let _ = write!(out, "{:>CELL$}", format!("{},", lit(*v)));
        }
        out.push('\n');
    }
}

/// Row-major `rows` (`[outputs][inputs]`) in `gpo-runtime`'s tiled layout,
/// as a flat array literal with one line per (block, input): that input's
/// weights for the block's outputs.
fn tiled(out: &mut String, rows: &[Vec<f32>], indent: usize) {
    let outputs = rows.len();
    let inputs = rows.first().map_or(0, Vec::len);
    let flat: Vec<f32> = rows.iter().flatten().copied().collect();
    let mut w = vec![0.0f32; flat.len()];
    gpo_runtime::dense::tile(&flat, inputs, outputs, &mut w);
    let pad = " ".repeat(indent);
    out.push_str("[\n");
    let mut rest = w.as_slice();
    for (block, width) in gpo_runtime::dense::blocks(outputs).enumerate() {
        let _ = writeln!(out, "{pad}    // block {block}: {width} outputs");
        for _ in 0..inputs {
            let (line, tail) = rest.split_at(width.min(rest.len()));
            rest = tail;
            lines(out, line, &pad);
        }
    }
    out.push_str(&pad);
    out.push(']');
}

/// `OBS_NAMES` and `ACTION_NAMES` as `&str` array constants, where given.
pub(super) fn names(body: &mut String, obs_names: &[String], action_names: &[String]) {
    for (name, doc, list) in [
        (
            "OBS_NAMES",
            "Observation entries, with their units",
            obs_names,
        ),
        ("ACTION_NAMES", "Action entries", action_names),
    ] {
        if !list.is_empty() {
            let _ = writeln!(body, "\n/// {doc}, `[{}]`.", list.len());
            let _ = writeln!(body, "pub const {name}: [&str; {}] = [", list.len());
            for n in list {
                // `{:?}` of a str is a Rust string literal, escapes included.
                let _ = writeln!(body, "    {n:?},");
            }
            body.push_str("];\n");
        }
    }
}

fn field_vec(out: &mut String, name: &str, values: &[f32], indent: usize) {
    let _ = write!(out, "{}{name}: ", " ".repeat(indent));
    vector(out, values, indent);
    out.push_str(",\n");
}

/// `Dense { w, b }` at `indent` for row-major `rows` and `bias`.
fn dense_literal(out: &mut String, rows: &[Vec<f32>], bias: &[f32], indent: usize) {
    let pad = " ".repeat(indent);
    let _ = write!(out, "{pad}    w: ");
    tiled(out, rows, indent + 4);
    out.push_str(",\n");
    field_vec(out, "b", bias, indent + 4);
}

pub(super) fn generate(model: &Model, shape: &Shape, crate_name: &str) -> String {
    let mut uses = Vec::new();
    let mut body = String::new();
    for (i, layer) in model.layers.iter().enumerate() {
        let (din, dout) = (shape.layer_inputs[i], shape.layer_outputs[i]);
        let name = super::layer_const(model, i).unwrap_or_default();
        match layer {
            Layer::Dense { weight, bias } => {
                uses.push("use gpo_runtime::dense::Dense;");
                let n = din * dout;
                let _ = writeln!(
                    body,
                    "\n/// Model layer {i}: dense {din} → {dout}; `w` holds W `[{dout}][{din}]` tiled (see `gpo_runtime::dense`)."
                );
                let _ = writeln!(
                    body,
                    "pub static {name}: Dense<{din}, {dout}, {n}> = Dense {{"
                );
                dense_literal(&mut body, weight, bias, 0);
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
                    "\n/// Model layer {i}: normalise {din} features, `clip((x − mean)·inv_std, ±clip)`."
                );
                let _ = writeln!(body, "pub static {name}: Normalize<{din}> = Normalize {{");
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
                uses.push("use gpo_runtime::dense::Dense;");
                uses.push("use gpo_runtime::gru::Gru;");
                let h = dout;
                let g = 3 * h;
                let _ = writeln!(
                    body,
                    "\n/// Model layer {i}: GRU {din} → {h}; gates r, z, n stacked: `wi` is W_i `[{g}][{din}]`, `wh` is W_h `[{g}][{h}]`, both tiled."
                );
                let _ = writeln!(
                    body,
                    "pub static {name}: Gru<{din}, {h}, {g}, {}, {}> = Gru {{",
                    g * din,
                    g * h
                );
                body.push_str("    wi: Dense {\n");
                dense_literal(&mut body, weight_ih, bias_ih, 4);
                body.push_str("    },\n    wh: Dense {\n");
                dense_literal(&mut body, weight_hh, bias_hh, 4);
                body.push_str("    },\n");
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
    names(&mut body, &model.obs_names, &model.action_names);
    uses.sort_unstable();
    uses.dedup();
    let mut out = String::new();
    let _ = writeln!(out, "//! Parameters of `{crate_name}`, as frozen in `model.json` (f32; each literal reads back bit-exactly).");
    out.push_str(
        "//!\n//! Each layer with parameters is a `static` named by its kind and its index among\n",
    );
    out.push_str(
        "//! the layers of that kind (`DENSE_0`, `DENSE_1`, `GRU_0`, …); its doc gives its\n",
    );
    out.push_str("//! index in `model.json`'s `layers`, where activations count too.\n");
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
