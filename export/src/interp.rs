//! The interpreter: runs a [`Model`] of run-time shape through the `gpo-runtime` kernels.
//!
//! It calls the same kernels as the generated code in the same order: dense
//! layers run `gpo-runtime`'s blocked kernel on weights tiled once in
//! [`Interpreter::new`], with a following activation fused into it as the
//! generated code does; GRU cells run `gru_unit`. Its actions are therefore
//! bit-identical to the generated controller's. It allocates its buffers
//! once, in [`Interpreter::new`].

use gpo_runtime::activation::{activate_slice, Activation};
use gpo_runtime::dense::{dense_act_tiled, tile};
use gpo_runtime::gru::gru_step_tiled;
use gpo_runtime::head::{argmax_slice, gaussian_mean_value, tanh_gaussian_mean_value};
use gpo_runtime::history::push_slice;
use gpo_runtime::normalize::normalize_slice;

use crate::error::ModelError;
use crate::model::{ActionHead, Model};
use crate::network::Layer;

/// A deployed action.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Actuator values, each inside its limits.
    Continuous(Vec<f32>),
    /// A discrete action index.
    Discrete(usize),
}

impl Action {
    /// The action as numbers (`[index as f32]` for a discrete action), the
    /// form logs store.
    pub fn to_vec(&self) -> Vec<f32> {
        self.clone().into_vec()
    }

    /// [`Action::to_vec`] without a copy of a continuous action.
    pub fn into_vec(self) -> Vec<f32> {
        match self {
            Action::Continuous(v) => v,
            Action::Discrete(i) => vec![i as f32],
        }
    }
}

#[derive(Debug, Clone)]
enum Step {
    /// `y = f(W x + b)`, `w` tiled (`gpo_runtime::dense::tile`), `f` the
    /// activation layer that followed it (`Identity` if none).
    Dense {
        w: Vec<f32>,
        b: Vec<f32>,
        f: Activation,
    },
    Activation(Activation),
    Normalize {
        mean: Vec<f32>,
        inv_std: Vec<f32>,
        clip: f32,
    },
    /// One GRU cell: `w_ih`, `w_hh` tiled (`3H` outputs, gates r, z, n).
    Gru {
        state: usize,
        w_ih: Vec<f32>,
        w_hh: Vec<f32>,
        b_ih: Vec<f32>,
        b_hh: Vec<f32>,
    },
}

/// Runs one model, step by step, keeping recurrent state (and a history
/// model's observation window) between calls.
#[derive(Debug, Clone)]
pub struct Interpreter {
    obs_dim: usize,
    /// A history model's window (`[k·obs_dim]`, oldest first), empty otherwise.
    window: Vec<f32>,
    /// The next observation starts an episode (fills the window).
    fresh: bool,
    steps: Vec<Step>,
    head: ActionHead,
    states: Vec<Vec<f32>>,
    cur: Vec<f32>,
    next: Vec<f32>,
    /// A GRU step's gate pre-activations (`6H`).
    gates: Vec<f32>,
}

impl Interpreter {
    /// Validates `model` and prepares buffers.
    pub fn new(model: &Model) -> Result<Self, ModelError> {
        let shape = model.validate()?;
        let mut states = Vec::new();
        let mut steps: Vec<Step> = model
            .layers
            .iter()
            .map(|layer| match layer {
                Layer::Dense { weight, bias } => Step::Dense {
                    w: tiled(weight, bias.len()),
                    b: bias.clone(),
                    f: Activation::Identity,
                },
                Layer::Normalize {
                    mean,
                    inv_std,
                    clip,
                } => Step::Normalize {
                    mean: mean.clone(),
                    inv_std: inv_std.clone(),
                    clip: clip.unwrap_or(f32::INFINITY),
                },
                Layer::Gru {
                    weight_ih,
                    weight_hh,
                    bias_ih,
                    bias_hh,
                } => {
                    let hidden = weight_hh.first().map_or(0, Vec::len);
                    states.push(vec![0.0; hidden]);
                    Step::Gru {
                        state: states.len() - 1,
                        w_ih: tiled(weight_ih, bias_ih.len()),
                        w_hh: tiled(weight_hh, bias_hh.len()),
                        b_ih: bias_ih.clone(),
                        b_hh: bias_hh.clone(),
                    }
                }
                other => Step::Activation(other.activation().unwrap_or(Activation::Identity)),
            })
            .collect();
        // Fuse each activation into the dense layer before it, as codegen does
        // (the same function on the same values: the bits do not change).
        let mut fused: Vec<Step> = Vec::with_capacity(steps.len());
        for step in steps.drain(..) {
            match (fused.last_mut(), step) {
                (Some(Step::Dense { f, .. }), Step::Activation(g))
                    if *f == Activation::Identity =>
                {
                    *f = g;
                }
                (_, step) => fused.push(step),
            }
        }
        let steps = fused;
        let widest = shape
            .layer_outputs
            .iter()
            .copied()
            .chain([model.input_dim()])
            .max()
            .unwrap_or(0);
        Ok(Interpreter {
            obs_dim: model.obs_dim,
            window: if model.history.is_some() {
                vec![0.0; model.input_dim()]
            } else {
                vec![]
            },
            fresh: true,
            steps,
            head: model.head.clone(),
            states,
            cur: Vec::with_capacity(widest),
            next: Vec::with_capacity(widest),
            gates: Vec::with_capacity(6 * widest),
        })
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// The model's head.
    pub fn head(&self) -> &ActionHead {
        &self.head
    }

    /// Clears recurrent state and the observation window (call at every
    /// episode start).
    pub fn reset(&mut self) {
        for s in &mut self.states {
            s.fill(0.0);
        }
        self.window.fill(0.0);
        self.fresh = true;
    }

    /// A history model's window as the last `act` left it (`[k·obs_dim]`,
    /// oldest first); empty for other models.
    pub fn window(&self) -> &[f32] {
        &self.window
    }

    /// Recurrent state, one vector per GRU layer.
    pub fn state(&self) -> &[Vec<f32>] {
        &self.states
    }

    /// Recurrent state, writable: certification re-runs a counterexample from
    /// the hidden state it was found at.
    pub fn state_mut(&mut self) -> &mut [Vec<f32>] {
        &mut self.states
    }

    /// Runs the layers and returns the head's input (pre-squash values or
    /// logits). Advances recurrent state.
    pub fn head_input(&mut self, obs: &[f32]) -> Result<&[f32], ModelError> {
        self.run(obs)?;
        Ok(&self.cur)
    }

    /// One control step: layers, then the head. Advances recurrent state.
    pub fn act(&mut self, obs: &[f32]) -> Result<Action, ModelError> {
        self.run(obs)?;
        Ok(apply_head(&self.head, &self.cur))
    }

    /// Runs the layers, leaving the head input in `self.cur`.
    fn run(&mut self, obs: &[f32]) -> Result<(), ModelError> {
        if obs.len() != self.obs_dim {
            return Err(ModelError::DimMismatch {
                field: "obs".into(),
                expected: self.obs_dim,
                got: obs.len(),
            });
        }
        self.cur.clear();
        if self.window.is_empty() {
            self.cur.extend_from_slice(obs);
        } else {
            push_slice(&mut self.window, obs, self.fresh);
            self.fresh = false;
            self.cur.extend_from_slice(&self.window);
        }
        for step in &self.steps {
            match step {
                Step::Activation(f) => activate_slice(&mut self.cur, *f),
                Step::Dense { w, b, f } => {
                    self.next.clear();
                    self.next.resize(b.len(), 0.0);
                    dense_act_tiled(w, b, &self.cur, &mut self.next, *f);
                    std::mem::swap(&mut self.cur, &mut self.next);
                }
                Step::Normalize {
                    mean,
                    inv_std,
                    clip,
                } => {
                    self.next.clear();
                    self.next.resize(self.cur.len(), 0.0);
                    normalize_slice(mean, inv_std, *clip, &self.cur, &mut self.next);
                    std::mem::swap(&mut self.cur, &mut self.next);
                }
                Step::Gru {
                    state,
                    w_ih,
                    w_hh,
                    b_ih,
                    b_hh,
                } => {
                    let h = &mut self.states[*state];
                    let hd = h.len();
                    self.next.clear();
                    self.next.resize(hd, 0.0);
                    self.gates.clear();
                    self.gates.resize(6 * hd, 0.0);
                    gru_step_tiled(
                        w_ih,
                        b_ih,
                        w_hh,
                        b_hh,
                        &self.cur,
                        h,
                        &mut self.gates,
                        &mut self.next,
                    );
                    h.copy_from_slice(&self.next);
                    std::mem::swap(&mut self.cur, &mut self.next);
                }
            }
        }
        Ok(())
    }
}

/// Row-major `[outputs][inputs]` weights in the runtime's tiled layout.
fn tiled(rows: &[Vec<f32>], outputs: usize) -> Vec<f32> {
    let row_major = rows.concat();
    let mut w = vec![0.0; row_major.len()];
    tile(
        &row_major,
        rows.first().map_or(0, Vec::len),
        outputs,
        &mut w,
    );
    w
}

/// The deployed action for head input `y` (the runtime's head functions).
pub fn apply_head(head: &ActionHead, y: &[f32]) -> Action {
    match head {
        ActionHead::TanhGaussianMean { low, high } => Action::Continuous(
            y.iter()
                .zip(low.iter().zip(high))
                .map(|(x, (l, h))| tanh_gaussian_mean_value(*x, *l, *h))
                .collect(),
        ),
        ActionHead::GaussianMean { low, high } => Action::Continuous(
            y.iter()
                .zip(low.iter().zip(high))
                .map(|(x, (l, h))| gaussian_mean_value(*x, *l, *h))
                .collect(),
        ),
        ActionHead::CategoricalArgmax { .. } => Action::Discrete(argmax_slice(y)),
        ActionHead::Identity { .. } => Action::Continuous(y.to_vec()),
    }
}
