//! `src/lib.rs`: the readable part of a generated controller, built with `quote!` and printed by `prettyplease`.

use proc_macro2::{Literal, TokenStream};
use quote::{format_ident, quote};

use crate::error::{ExportError, Result};
use crate::model::{ActionHead, Model, Shape};
use crate::network::Layer;
use crate::report::ExportReport;
use gpo_runtime::activation::Activation;

fn usize_lit(n: usize) -> Literal {
    Literal::usize_unsuffixed(n)
}

/// An `f32` literal from `{:?}` (round-trips exactly; validation already
/// rejected NaN and ∞, which proc-macro2 cannot print).
fn f32_lit(v: f32) -> Result<TokenStream> {
    let text = format!("{v:?}f32");
    text.parse::<TokenStream>().map_err(|e| ExportError::Json {
        path: "<codegen>".into(),
        field: "literal".into(),
        message: format!("{text}: {e}"),
    })
}

fn activation_tokens(f: Activation) -> Result<TokenStream> {
    Ok(match f {
        Activation::Relu => quote!(Activation::Relu),
        Activation::LeakyRelu(a) => {
            let a = f32_lit(a)?;
            quote!(Activation::LeakyRelu(#a))
        }
        Activation::Tanh => quote!(Activation::Tanh),
        Activation::Sigmoid => quote!(Activation::Sigmoid),
        Activation::Silu => quote!(Activation::Silu),
        Activation::Elu(a) => {
            let a = f32_lit(a)?;
            quote!(Activation::Elu(#a))
        }
        Activation::Identity => quote!(Activation::Identity),
    })
}

/// Where the current activation vector lives while `act` runs.
enum Value {
    /// The caller's observation (`obs`, a reference).
    Obs,
    /// A local array `x{i}`.
    Local(proc_macro2::Ident),
    /// A recurrent state field `self.h{i}`.
    State(proc_macro2::Ident),
    /// A history controller's observation window, `self.window.values`.
    Window,
}

impl Value {
    fn by_ref(&self) -> TokenStream {
        match self {
            Value::Obs => quote!(obs),
            Value::Local(x) => quote!(&#x),
            Value::State(h) => quote!(&self.#h),
            Value::Window => quote!(&self.window.values),
        }
    }
}

pub(super) fn generate(
    model: &Model,
    shape: &Shape,
    report: &ExportReport,
    name: &str,
    sha: &str,
) -> Result<String> {
    let mut body = Vec::<TokenStream>::new();
    let mut fields = Vec::<TokenStream>::new();
    let mut inits = Vec::<TokenStream>::new();
    let mut resets = Vec::<TokenStream>::new();
    // Each GRU's state field, its length literal and its length.
    let mut states = Vec::<(proc_macro2::Ident, Literal, usize)>::new();
    let (mut uses_dense, mut uses_dense_act, mut uses_norm, mut uses_gru, mut uses_act) =
        (false, false, false, false, false);
    let mut cur = Value::Obs;
    if let Some(k) = model.history {
        let kn = usize_lit(model.input_dim());
        let doc = format!(
            " The last {k} observations, oldest first (`[HISTORY · OBS_DIM]`); the first `act` after `new` or `reset` fills every slot."
        );
        fields.push(quote!(#[doc = #doc] window: Window<#kn>));
        inits.push(quote!(window: Window::new()));
        resets.push(quote!(self.window.reset();));
        body.push(quote!(self.window.push(obs);));
        cur = Value::Window;
    }
    let mut fused_next = false;
    for (i, layer) in model.layers.iter().enumerate() {
        if std::mem::take(&mut fused_next) {
            continue;
        }
        let out = usize_lit(shape.layer_outputs[i]);
        let w = format_ident!("{}", super::layer_const(model, i).unwrap_or_default());
        match layer {
            Layer::Dense { .. } => {
                let x = format_ident!("x{}", i);
                let input = cur.by_ref();
                // A dense layer followed by an activation is one kernel call:
                // the activation runs on each block of outputs as soon as it is done.
                let next_act = model
                    .layers
                    .get(i + 1)
                    .and_then(Layer::activation)
                    .filter(|f| *f != Activation::Identity);
                if let Some(f) = next_act {
                    uses_dense_act = true;
                    fused_next = true;
                    let f = activation_tokens(f)?;
                    body.push(quote! {
                        let mut #x = [0.0f32; #out];
                        dense_act(&weights::#w, #input, &mut #x, #f);
                    });
                } else {
                    uses_dense = true;
                    body.push(quote! {
                        let mut #x = [0.0f32; #out];
                        dense(&weights::#w, #input, &mut #x);
                    });
                }
                cur = Value::Local(x);
            }
            Layer::Normalize { .. } => {
                uses_norm = true;
                let x = format_ident!("x{}", i);
                let input = cur.by_ref();
                body.push(quote! {
                    let mut #x = [0.0f32; #out];
                    normalize(&weights::#w, #input, &mut #x);
                });
                cur = Value::Local(x);
            }
            Layer::Gru { .. } => {
                uses_gru = true;
                let k = states.len();
                let h = format_ident!("gru_{}", k);
                let input = cur.by_ref();
                let doc = format!(
                    " Hidden state of `weights::GRU_{k}` (model layer {i}, {} units); stays in [−1, 1].",
                    shape.layer_outputs[i]
                );
                states.push((h.clone(), out.clone(), shape.layer_outputs[i]));
                fields.push(quote!(#[doc = #doc] #h: [f32; #out]));
                inits.push(quote!(#h: [0.0; #out]));
                resets.push(quote!(self.#h = [0.0; #out];));
                body.push(quote!(gru_step(&weights::#w, #input, &mut self.#h);));
                cur = Value::State(h);
            }
            Layer::Identity => {}
            other => {
                uses_act = true;
                let f = activation_tokens(other.activation().unwrap_or(Activation::Identity))?;
                let x = match &cur {
                    Value::Local(x) => x.clone(),
                    Value::Obs => {
                        let x = format_ident!("x{}", i);
                        body.push(quote!(let mut #x = *obs;));
                        x
                    }
                    Value::State(h) => {
                        let x = format_ident!("x{}", i);
                        body.push(quote!(let mut #x = self.#h;));
                        x
                    }
                    Value::Window => {
                        let x = format_ident!("x{}", i);
                        body.push(quote!(let mut #x = self.window.values;));
                        x
                    }
                };
                body.push(quote!(activate(&mut #x, #f);));
                cur = Value::Local(x);
            }
        }
    }
    let input = cur.by_ref();
    let (head_use, action_ty, head_call, action_doc) = match &model.head {
        ActionHead::TanhGaussianMean { .. } => (
            quote!(use gpo_runtime::head::tanh_gaussian_mean;),
            quote!([f32; ACTION_DIM]),
            quote!(tanh_gaussian_mean(#input, &weights::ACTION_LOW, &weights::ACTION_HIGH)),
            " Action: `low + (high − low)·(tanh(loc) + 1)/2` per dimension, always inside the limits.",
        ),
        ActionHead::GaussianMean { .. } => (
            quote!(use gpo_runtime::head::gaussian_mean;),
            quote!([f32; ACTION_DIM]),
            quote!(gaussian_mean(#input, &weights::ACTION_LOW, &weights::ACTION_HIGH)),
            " Action: the Gaussian mean clipped to `[low, high]` per dimension.",
        ),
        ActionHead::CategoricalArgmax { .. } => (
            quote!(use gpo_runtime::head::categorical_argmax;),
            quote!(usize),
            quote!(categorical_argmax(#input)),
            " Action: the index of the largest logit (lowest index on ties), in `0..ACTION_COUNT`.",
        ),
        ActionHead::Identity { .. } => (
            quote!(),
            quote!([f32; ACTION_DIM]),
            quote!(*#input),
            " Action: the network's output as it is (an identity head: no limits are applied).",
        ),
    };
    let mut uses = vec![];
    if uses_act {
        uses.push(quote!(
            use gpo_runtime::activation::activate;
        ));
    }
    if uses_act || uses_dense_act {
        uses.push(quote!(
            use gpo_runtime::activation::Activation;
        ));
    }
    match (uses_dense, uses_dense_act) {
        (true, true) => uses.push(quote!(
            use gpo_runtime::dense::{dense, dense_act};
        )),
        (true, false) => uses.push(quote!(
            use gpo_runtime::dense::dense;
        )),
        (false, true) => uses.push(quote!(
            use gpo_runtime::dense::dense_act;
        )),
        (false, false) => {}
    }
    if uses_gru {
        uses.push(quote!(
            use gpo_runtime::gru::gru_step;
        ));
    }
    uses.push(head_use);
    if model.history.is_some() {
        uses.push(quote!(
            use gpo_runtime::history::Window;
        ));
    }
    if uses_norm {
        uses.push(quote!(
            use gpo_runtime::normalize::normalize;
        ));
    }
    uses.push(quote!(
        use gpo_runtime::Policy;
    ));

    let obs_dim = usize_lit(model.obs_dim);
    let dims = match &model.head {
        ActionHead::CategoricalArgmax { actions } => {
            let n = usize_lit(*actions);
            quote! {
                /// Number of discrete actions.
                pub const ACTION_COUNT: usize = #n;
            }
        }
        head => {
            let a = usize_lit(head.input_dim());
            quote! {
                /// Action length, in actuator units.
                pub const ACTION_DIM: usize = #a;
            }
        }
    };
    let (wb, ram, macs) = (
        usize_lit(report.weight_bytes),
        usize_lit(report.ram_bytes),
        usize_lit(report.macs),
    );
    let p = &model.provenance;
    let crate_doc = [
        format!(
            " Frozen GPO learner `{name}`: task `{}`, algorithm `{}`, seed {}, {} env steps.",
            p.task, p.algo, p.seed, p.env_steps
        ),
        String::new(),
        format!(
            " Generated from `model.json` (sha256:{sha}), frozen from checkpoint sha256:{}.",
            p.checkpoint_sha256
        ),
        " Observations are raw task units in the task's order; normalisation is".to_owned(),
        " folded into the weights. Arithmetic is `gpo-runtime`'s, so this crate".to_owned(),
        " computes the same bits as `gpo-export`'s interpreter on every IEEE-754 target."
            .to_owned(),
    ];
    let reset_doc = match (model.history.is_some(), states.is_empty()) {
        (false, true) => " Feed-forward: nothing to reset.",
        (false, false) => " Zeroes the recurrent state; call at every episode start.",
        (true, true) => " Empties the observation window; call at every episode start.",
        (true, false) => {
            " Empties the observation window and zeroes the recurrent state; call at every episode start."
        }
    };
    let history = model.history.map(|k| {
        let k = usize_lit(k);
        let n = usize_lit(model.input_dim());
        quote! {
            /// Observations the controller's window holds (it acts on the last `HISTORY`).
            pub const HISTORY: usize = #k;
            /// Width of the network's input, `HISTORY · OBS_DIM`.
            pub const INPUT_DIM: usize = #n;
        }
    });
    // Read-only views of the recurrent state, for debugging on the board:
    // `state()` for a single GRU, `state_k()` for each of several.
    let mut accessors: Vec<TokenStream> = states
        .iter()
        .enumerate()
        .map(|(k, (h, n, units))| {
            let f = if states.len() == 1 {
                format_ident!("state")
            } else {
                format_ident!("state_{}", k)
            };
            let doc = format!(
                " The hidden state of `weights::GRU_{k}` ({units} units, each in [−1, 1]) as the last `act` left it; zero after `new` and `reset`."
            );
            quote! {
                #[doc = #doc]
                pub const fn #f(&self) -> &[f32; #n] {
                    &self.#h
                }
            }
        })
        .collect();
    if model.history.is_some() {
        accessors.push(quote! {
            /// The observation window as the last `act` left it (`[INPUT_DIM]`, oldest first).
            pub const fn window(&self) -> &[f32; INPUT_DIM] {
                &self.window.values
            }
        });
    }
    let limits = if model.head.limits().is_some() {
        quote! {
            /// Lower actuator limits, `[ACTION_DIM]`: every action component is at least this.
            pub use weights::ACTION_LOW;
            /// Upper actuator limits, `[ACTION_DIM]`: every action component is at most this.
            pub use weights::ACTION_HIGH;
        }
    } else {
        quote!()
    };
    // The names live in weights.rs (which rustfmt skips: it would lay a list
    // of short strings out several to a line), re-exported here.
    let names = {
        let obs_doc = " What each observation entry is, with its unit, in `obs` order.";
        let act_doc = match &model.head {
            ActionHead::CategoricalArgmax { .. } => " What each discrete action does, by index.",
            _ => " What each action entry drives, and what one unit of it is.",
        };
        let o = (!model.obs_names.is_empty()).then(|| {
            quote! {
                #[doc = #obs_doc]
                pub use weights::OBS_NAMES;
            }
        });
        let a = (!model.action_names.is_empty()).then(|| {
            quote! {
                #[doc = #act_doc]
                pub use weights::ACTION_NAMES;
            }
        });
        quote!(#o #a)
    };
    let (struct_doc, new_doc) = match (model.history.is_some(), states.is_empty()) {
        (true, true) => (
            " The frozen learner, with its observation window. `Controller::new()` is",
            " A controller at an episode start (its first `act` fills the window).",
        ),
        (true, false) => (
            " The frozen learner, with its window and recurrent state. `Controller::new()` is",
            " A controller at an episode start (zeroed recurrent state; its first `act` fills the window).",
        ),
        (false, _) => (
            " The frozen learner, with its recurrent state. `Controller::new()` is",
            " A controller with zeroed recurrent state.",
        ),
    };
    let controller = if fields.is_empty() {
        quote! {
            /// The frozen learner. `Controller::new()` is `const`, so it can live in a `static`.
            #[derive(Debug, Clone, Default)]
            pub struct Controller {}

            impl Controller {
                /// A controller ready for its first step.
                pub const fn new() -> Self {
                    Self {}
                }
            }
        }
    } else {
        quote! {
            #[doc = #struct_doc]
            /// `const`, so it can live in a `static`.
            #[derive(Debug, Clone)]
            pub struct Controller {
                #(#fields,)*
            }

            impl Controller {
                #[doc = #new_doc]
                pub const fn new() -> Self {
                    Self { #(#inits,)* }
                }

                #(#accessors)*
            }

            impl Default for Controller {
                fn default() -> Self {
                    Self::new()
                }
            }
        }
    };
    let file = quote! {
        #(#![doc = #crate_doc])*
        #![no_std]
        #![forbid(unsafe_code)]

        #(#uses)*

        #[rustfmt::skip]
        mod weights;

        /// Observation length.
        pub const OBS_DIM: usize = #obs_dim;
        #history
        #dims
        /// sha256 of the `model.json` this crate was generated from.
        pub const MODEL_SHA256: &str = #sha;
        /// Bytes of parameters (flash).
        pub const WEIGHT_BYTES: usize = #wb;
        /// Bytes of RAM: activation buffers plus recurrent state.
        pub const RAM_BYTES: usize = #ram;
        /// Multiply-accumulates per inference.
        pub const MACS: usize = #macs;
        #limits
        #names

        #controller

        impl Policy<OBS_DIM> for Controller {
            #[doc = #action_doc]
            type Action = #action_ty;

            #[doc = #reset_doc]
            fn reset(&mut self) {
                #(#resets)*
            }

            fn act(&mut self, obs: &[f32; OBS_DIM]) -> Self::Action {
                #(#body)*
                #head_call
            }
        }
    };
    let parsed: syn::File = syn::parse2(file).map_err(|e| ExportError::Json {
        path: "<codegen>".into(),
        field: "lib.rs".into(),
        message: e.to_string(),
    })?;
    Ok(wrap_struct_lits(&wrap_calls(&space_items(
        &prettyplease::unparse(&parsed),
    ))))
}

/// rustfmt puts a call's arguments one a line when they take more than 60
/// characters (`fn_call_width`) or the line more than 100; prettyplease does
/// not. Do the same to every call statement (`f(a, b);`, or `f(a, b)` as the
/// tail), so the generated crate stays rustfmt-clean.
fn wrap_calls(code: &str) -> String {
    let mut out = String::with_capacity(code.len() + 256);
    for line in code.lines() {
        match split_call(line) {
            Some((indent, callee, args, tail))
                if args.iter().map(|a| a.len() + 2).sum::<usize>() - 2 > 60
                    || line.chars().count() > 100 =>
            {
                out.push_str(&format!("{indent}{callee}(\n"));
                for a in &args {
                    out.push_str(&format!("{indent}    {a},\n"));
                }
                out.push_str(&format!("{indent}){tail}\n"));
            }
            _ => {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    out
}

/// `indent callee(arg, arg…)tail` for a line that is one call of a path
/// (`tail` is `;` or empty), with the arguments split at top-level commas.
fn split_call(line: &str) -> Option<(&str, &str, Vec<&str>, &str)> {
    let trimmed = line.trim_start();
    let indent = &line[..line.len() - trimmed.len()];
    let (body, tail) = match trimmed.strip_suffix(';') {
        Some(b) => (b, ";"),
        None => (trimmed, ""),
    };
    let open = body.find('(')?;
    let callee = &body[..open];
    if callee.is_empty()
        || !callee
            .chars()
            .all(|c| c.is_alphanumeric() || c == '_' || c == ':')
    {
        return None;
    }
    let inner = body[open + 1..].strip_suffix(')')?;
    let args = split_top_level(inner)?;
    (!args.is_empty()).then_some((indent, callee, args, tail))
}

/// `inner` split at its top-level commas, each part trimmed (a trailing
/// empty part dropped); `None` if a bracket closes that `inner` did not open.
fn split_top_level(inner: &str) -> Option<Vec<&str>> {
    let (mut depth, mut start, mut parts) = (0i32, 0usize, Vec::new());
    for (i, c) in inner.char_indices() {
        match c {
            '(' | '[' | '{' => depth += 1,
            ')' | ']' | '}' => {
                depth -= 1;
                if depth < 0 {
                    return None;
                }
            }
            ',' if depth == 0 => {
                parts.push(inner[start..i].trim());
                start = i + 1;
            }
            _ => {}
        }
    }
    if depth != 0 {
        return None;
    }
    let last = inner[start..].trim();
    if !last.is_empty() {
        parts.push(last);
    }
    Some(parts)
}

/// rustfmt lays a struct literal out one field a line when its fields take
/// more than 18 characters (`struct_lit_width`); prettyplease keeps it on
/// one line. Do the same to the one literal codegen writes, `Self { … }` in
/// `Controller::new` (a window, or several GRU states, exceed it).
fn wrap_struct_lits(code: &str) -> String {
    let mut out = String::with_capacity(code.len() + 128);
    for line in code.lines() {
        let trimmed = line.trim_start();
        let indent = &line[..line.len() - trimmed.len()];
        let fields = trimmed
            .strip_prefix("Self { ")
            .and_then(|r| r.strip_suffix(" }"))
            .filter(|inner| inner.chars().count() > 18)
            .and_then(split_top_level);
        match fields {
            Some(fields) if !fields.is_empty() => {
                out.push_str(&format!("{indent}Self {{\n"));
                for f in fields {
                    out.push_str(&format!("{indent}    {f},\n"));
                }
                out.push_str(&format!("{indent}}}\n"));
            }
            _ => {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    out
}

/// prettyplease separates nothing with blank lines; put one before every
/// item (and every method) that does not follow its own doc or attribute
/// lines, and after the inner attributes. rustfmt keeps single blank lines.
fn space_items(code: &str) -> String {
    let mut out = String::with_capacity(code.len() + 512);
    let mut prev = "";
    for line in code.lines() {
        let trimmed = line.trim_start();
        let indent = line.len() - trimmed.len();
        let starts_item = (indent == 0 || indent == 4)
            && !trimmed.starts_with(['}', ']', ')'])
            && !trimmed.starts_with("//!")
            && !trimmed.starts_with("#![");
        let prev_trimmed = prev.trim_start();
        let prev_is_lead = prev_trimmed.starts_with("///") || prev_trimmed.starts_with("#[");
        let prev_opens = prev.ends_with('{');
        let prev_is_use = prev_trimmed.starts_with("use ") && trimmed.starts_with("use ");
        let field = indent == 4
            && !prev_trimmed.starts_with('}')
            && !prev.is_empty()
            && !prev_trimmed.starts_with("#![");
        if starts_item && !prev.is_empty() && !prev_is_lead && !prev_opens && !prev_is_use && !field
        {
            out.push('\n');
        }
        out.push_str(line);
        out.push('\n');
        prev = line;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::{wrap_calls, wrap_struct_lits};

    #[test]
    fn struct_literals_break_where_rustfmt_breaks_them() {
        // 18 characters of fields stay on one line (one GRU state), more go one a line.
        let keep = "        Self { gru_0: [0.0; 16] }\n";
        assert_eq!(wrap_struct_lits(keep), keep);
        assert_eq!(
            wrap_struct_lits("        Self { window: Window::new(), gru_0: [0.0; 16] }\n"),
            "        Self {\n            window: Window::new(),\n            gru_0: [0.0; 16],\n        }\n"
        );
    }

    #[test]
    fn calls_break_where_rustfmt_breaks_them() {
        // 60 characters of arguments stay on one line, 61 go one a line.
        let keep = "    f(&weights::DENSE_0, &x0, &mut x1, Activation::LeakyRelu(0.f3));\n";
        assert_eq!(wrap_calls(keep), keep);
        let long = "    f(&weights::DENSE_0, &x0, &mut x1, Activation::LeakyRelu(0.1f3));\n";
        assert_eq!(
            wrap_calls(long),
            "    f(\n        &weights::DENSE_0,\n        &x0,\n        &mut x1,\n        Activation::LeakyRelu(0.1f3),\n    );\n"
        );
        // Not calls: items, attributes, comments and struct literals stay as they are.
        for line in [
            "#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize)]\n",
            "/// a (b, c, ddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddddd)\n",
            "    fn act(&mut self, obs: &[f32; OBS_DIM], another_long_argument_name: &[f32; 4]) {\n",
        ] {
            assert_eq!(wrap_calls(line), line);
        }
    }
}
