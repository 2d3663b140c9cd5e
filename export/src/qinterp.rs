//! Runs a `qmodel.json` on the host through `gpo_runtime::quant`'s kernels: the same integer arithmetic as a generated quantised controller, so the same actions.

use gpo_runtime::dense::tile_of;
use gpo_runtime::history::push_slice;
use gpo_runtime::quant::{argmax_i8, lookup, lut, qdense_tiled, quantize_input, QLANES};

use crate::error::ModelError;
use crate::interp::Action;
use crate::qmodel::{QHead, QLayer, QModel, TABLE_LEN};

/// One layer with its parameters flattened for the kernels.
#[derive(Debug, Clone)]
enum Step {
    Dense {
        /// `[out·in]`, tiled in blocks of `QLANES` (as the generated crate holds them).
        w: Vec<i8>,
        b: Vec<i32>,
        m0: Vec<i32>,
        shift: Vec<i8>,
    },
    Table(Box<[i8; TABLE_LEN]>),
}

/// A validated quantised model, ready to act.
#[derive(Debug, Clone)]
pub struct QInterpreter {
    /// Raw observation length.
    obs_dim: usize,
    /// A history model's window (`[k·obs_dim]`, oldest first), empty otherwise.
    window: Vec<f32>,
    /// The next observation starts an episode: it fills the window.
    fresh: bool,
    a: Vec<f32>,
    c: Vec<f32>,
    steps: Vec<Step>,
    /// Continuous heads' tables, `[A]`; empty for argmax.
    tables: Vec<[f32; TABLE_LEN]>,
    argmax: bool,
    cur: Vec<i8>,
    next: Vec<i8>,
}

impl QInterpreter {
    /// Validates `model` and prepares buffers.
    pub fn new(model: &QModel) -> Result<Self, ModelError> {
        model.validate()?;
        let steps = model
            .layers
            .iter()
            .map(|l| match l {
                QLayer::Dense {
                    weight,
                    bias,
                    multiplier,
                    shift,
                    ..
                } => Step::Dense {
                    w: {
                        let rows = weight.concat();
                        let mut w = vec![0i8; rows.len()];
                        let inputs = weight.first().map_or(0, Vec::len);
                        tile_of(QLANES, &rows, inputs, weight.len(), &mut w);
                        w
                    },
                    b: bias.clone(),
                    m0: multiplier.clone(),
                    shift: shift.clone(),
                },
                QLayer::Table { table, .. } => {
                    let mut t = Box::new([0i8; TABLE_LEN]);
                    t.copy_from_slice(table);
                    Step::Table(t)
                }
            })
            .collect();
        let (tables, argmax) = match &model.head {
            QHead::Argmax { .. } => (Vec::new(), true),
            QHead::Tables { tables, .. } => (
                tables
                    .iter()
                    .map(|t| {
                        let mut a = [0.0; TABLE_LEN];
                        a.copy_from_slice(t);
                        a
                    })
                    .collect(),
                false,
            ),
        };
        Ok(QInterpreter {
            obs_dim: model.obs_dim,
            window: if model.history.is_some() {
                vec![0.0; model.input_dim()]
            } else {
                Vec::new()
            },
            fresh: true,
            a: model.input.a.clone(),
            c: model.input.c.clone(),
            steps,
            tables,
            argmax,
            cur: Vec::new(),
            next: Vec::new(),
        })
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Starts an episode: a history model's next observation fills its
    /// window (a memoryless model has nothing to reset).
    pub fn reset(&mut self) {
        self.window.fill(0.0);
        self.fresh = true;
    }

    /// The int8 values the head reads (the last layer's output).
    pub fn head_input(&mut self, obs: &[f32]) -> Result<&[i8], ModelError> {
        self.run(obs)?;
        Ok(&self.cur)
    }

    /// One control step.
    pub fn act(&mut self, obs: &[f32]) -> Result<Action, ModelError> {
        self.run(obs)?;
        Ok(if self.argmax {
            Action::Discrete(argmax_i8(&self.cur))
        } else {
            Action::Continuous(
                self.cur
                    .iter()
                    .zip(&self.tables)
                    .map(|(q, t)| lookup(t, *q))
                    .collect(),
            )
        })
    }

    fn run(&mut self, obs: &[f32]) -> Result<(), ModelError> {
        if obs.len() != self.obs_dim {
            return Err(ModelError::DimMismatch {
                field: "obs".into(),
                expected: self.obs_dim,
                got: obs.len(),
            });
        }
        let input = if self.window.is_empty() {
            obs
        } else {
            push_slice(&mut self.window, obs, self.fresh);
            self.fresh = false;
            &self.window
        };
        self.cur.clear();
        self.cur.extend(
            input
                .iter()
                .zip(self.a.iter().zip(&self.c))
                .map(|(x, (a, c))| quantize_input(*x, *a, *c)),
        );
        for step in &self.steps {
            match step {
                Step::Dense { w, b, m0, shift } => {
                    self.next.clear();
                    self.next.resize(b.len(), 0);
                    qdense_tiled(w, b, m0, shift, &self.cur, &mut self.next);
                    std::mem::swap(&mut self.cur, &mut self.next);
                }
                Step::Table(t) => lut(&mut self.cur, t),
            }
        }
        Ok(())
    }
}
