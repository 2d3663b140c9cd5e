//! Adam (Kingma & Ba) over a list of parameters, with global gradient-norm clipping.

use serde::{Deserialize, Serialize};

use crate::nets::Param;

/// Adam state: one first and second moment per scalar, in the order the
/// parameters are passed to [`Adam::step`] (which must never change).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    /// Step size.
    pub lr: f64,
    /// First-moment decay (0.9).
    pub beta1: f64,
    /// Second-moment decay (0.999).
    pub beta2: f64,
    /// Denominator guard (1e-8, as PyTorch; added to √v̂).
    pub eps: f64,
    /// Steps taken.
    pub t: u64,
    m: Vec<Vec<f64>>,
    v: Vec<Vec<f64>>,
}

/// The global L2 norm of all gradients.
pub fn grad_norm<'a>(params: impl IntoIterator<Item = &'a Param>) -> f64 {
    params
        .into_iter()
        .map(|p| p.grad.iter().map(|g| g * g).sum::<f64>())
        .sum::<f64>()
        .sqrt()
}

impl Adam {
    /// PyTorch's defaults for everything but the step size.
    pub fn new(lr: f64) -> Self {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            t: 0,
            m: vec![],
            v: vec![],
        }
    }

    /// Checks restored moments against the parameters they step (`lens`:
    /// each parameter's length, in order): none before the first step, one
    /// of the right length per parameter after it.
    pub fn check_shapes(&self, lens: &[usize]) -> Result<(), String> {
        if self.m.len() != self.v.len() {
            return Err(format!(
                "holds {} first moments and {} second moments",
                self.m.len(),
                self.v.len()
            ));
        }
        if self.m.is_empty() {
            return if self.t == 0 {
                Ok(())
            } else {
                Err(format!("has taken {} steps but holds no moments", self.t))
            };
        }
        if self.m.len() != lens.len() {
            return Err(format!(
                "holds moments for {} parameters, the networks have {}",
                self.m.len(),
                lens.len()
            ));
        }
        for (i, ((m, v), n)) in self.m.iter().zip(&self.v).zip(lens).enumerate() {
            if m.len() != *n || v.len() != *n {
                return Err(format!(
                    "parameter {i} has {n} entries but its moments {} and {}",
                    m.len(),
                    v.len()
                ));
            }
        }
        if let Some(i) = self
            .v
            .iter()
            .flatten()
            .position(|x| !(*x >= 0.0 && x.is_finite()))
        {
            return Err(format!(
                "second moment {i} is {}; moments are finite and at least 0",
                self.v.iter().flatten().nth(i).copied().unwrap_or(f64::NAN)
            ));
        }
        Ok(())
    }

    /// Scales all gradients so that their global norm is at most `max_norm`
    /// (as `torch.nn.utils.clip_grad_norm_`); returns the norm before.
    pub fn clip_grad_norm(params: &mut [&mut Param], max_norm: f64) -> f64 {
        let norm = grad_norm(params.iter().map(|p| &**p));
        if norm > max_norm {
            let scale = max_norm / (norm + 1e-6);
            for p in params.iter_mut() {
                p.grad *= scale;
            }
        }
        norm
    }

    /// One update of every parameter from its gradient.
    pub fn step(&mut self, params: &mut [&mut Param]) {
        if self.m.len() != params.len() {
            self.m = params.iter().map(|p| vec![0.0; p.len()]).collect();
            self.v = self.m.clone();
        }
        self.t += 1;
        let t = self.t as i32;
        let bc1 = 1.0 - self.beta1.powi(t);
        let bc2 = 1.0 - self.beta2.powi(t);
        for ((p, m), v) in params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
            for (((x, g), m), v) in p
                .value
                .iter_mut()
                .zip(p.grad.iter())
                .zip(m.iter_mut())
                .zip(v.iter_mut())
            {
                *m = self.beta1 * *m + (1.0 - self.beta1) * g;
                *v = self.beta2 * *v + (1.0 - self.beta2) * g * g;
                let m_hat = *m / bc1;
                let v_hat = *v / bc2;
                *x -= self.lr * m_hat / (v_hat.sqrt() + self.eps);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn first_step_moves_each_scalar_by_lr() {
        // With bias correction, step 1 is x -= lr·g/(|g| + eps) ≈ lr·sign(g).
        let mut p = Param::new(DMatrix::from_row_slice(1, 2, &[1.0, 1.0]));
        p.grad = DMatrix::from_row_slice(1, 2, &[3.0, -0.5]);
        let mut adam = Adam::new(0.1);
        adam.step(&mut [&mut p]);
        assert!((p.value[0] - 0.9).abs() < 1e-8 && (p.value[1] - 1.1).abs() < 1e-8);
    }

    #[test]
    fn minimises_a_quadratic() {
        let mut p = Param::new(DMatrix::from_row_slice(1, 1, &[5.0]));
        let mut adam = Adam::new(0.1);
        for _ in 0..500 {
            p.grad = p.value.map(|x| 2.0 * (x - 2.0));
            adam.step(&mut [&mut p]);
        }
        assert!((p.value[0] - 2.0).abs() < 1e-3);
    }

    #[test]
    fn clipping_scales_to_the_global_norm() {
        // grads (3, 4) and (12): norm 13 → scaled by 1/13 to norm 1.
        let mut a = Param::new(DMatrix::zeros(1, 2));
        a.grad = DMatrix::from_row_slice(1, 2, &[3.0, 4.0]);
        let mut b = Param::new(DMatrix::zeros(1, 1));
        b.grad = DMatrix::from_row_slice(1, 1, &[12.0]);
        let before = Adam::clip_grad_norm(&mut [&mut a, &mut b], 1.0);
        assert_eq!(before, 13.0);
        assert!((grad_norm([&a, &b]) - 1.0).abs() < 1e-6);
        // Below the limit nothing changes.
        let before = Adam::clip_grad_norm(&mut [&mut a, &mut b], 5.0);
        assert!((before - 1.0).abs() < 1e-6 && (a.grad[0] - 3.0 / 13.0).abs() < 1e-6);
    }
}
