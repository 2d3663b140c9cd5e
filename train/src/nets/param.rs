//! A trainable tensor with its gradient accumulator.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// A parameter matrix and the gradient accumulated into it since the last
/// [`Param::zero_grad`]. Vectors (biases, log-std) are `[n, 1]` matrices.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Param {
    /// Current value.
    pub value: DMatrix<f64>,
    /// Accumulated gradient of the loss, same shape; not checkpointed.
    #[serde(skip, default = "empty")]
    pub grad: DMatrix<f64>,
}

fn empty() -> DMatrix<f64> {
    DMatrix::zeros(0, 0)
}

impl Param {
    /// A parameter with a zero gradient.
    pub fn new(value: DMatrix<f64>) -> Self {
        let grad = DMatrix::zeros(value.nrows(), value.ncols());
        Param { value, grad }
    }

    /// Resets the gradient (re-allocating it after deserialisation).
    pub fn zero_grad(&mut self) {
        if self.grad.shape() == self.value.shape() {
            self.grad.fill(0.0);
        } else {
            self.grad = DMatrix::zeros(self.value.nrows(), self.value.ncols());
        }
    }

    /// Number of scalars.
    pub fn len(&self) -> usize {
        self.value.len()
    }

    /// Whether the parameter has no scalars.
    pub fn is_empty(&self) -> bool {
        self.value.is_empty()
    }
}
