//! `inverted-double-pendulum`: MuJoCo's InvertedDoublePendulum in rapier2d.
//!
//! Original: Gymnasium `InvertedDoublePendulum-v4` (`inverted_double_pendulum.xml`)
//! as Brax lays out its observation. Bodies as in the XML with density
//! 1000: cart a capsule (r 0.1, length 0.2) → 10.5 kg; two poles, capsules
//! of r 0.045 and length 0.6 → 4.2 kg each, the second hinged at the tip of
//! the first. Joint damping 0.05 on all three joints (the XML's default),
//! slider gear 500 N per unit action, control step 0.05 s (0.01 × 5 frames).
//! Initial state: positions U(±0.1), velocities N(0, 0.1²).
//!
//! Reward (Gymnasium): `10 − (0.01·x_tip² + (y_tip − 2)²) − (10⁻³·θ̇₁² + 5·10⁻³·θ̇₂²)`.
//! Termination: the height of the second pole's tip above the rail,
//! `y_tip = 0.6·cos θ₁ + 0.6·cos(θ₁ + θ₂)`, falls to 1 m or below. This is the
//! corrected check: Brax's original tested the second pole's body origin,
//! which sits at most 0.6 m high, so its episodes ended at once. Truncation
//! at 1000 steps.
//!
//! Layout (Brax): positions `[x, sin θ₁, sin θ₂, cos θ₁, cos θ₂]` (θ₂ relative
//! to the first pole, both counter-clockwise from upright); velocities
//! `[ẋ, θ̇₁, θ̇₂]` clipped to ±10 as Brax does. Brax's constraint-force block
//! is left out.

use rand::Rng;
use rapier2d::prelude::*;
use serde::{Deserialize, Serialize};

use super::articulation::{capsule_mass, Articulation, Drive, Joint, MUJOCO_DENSITY};
use super::{Sim, SimInfo};
use crate::nets::mlp::rand_distr_normal::standard_normal;

/// Pole length (m).
pub const POLE: f64 = 0.6;
/// Slider force per unit action (N).
pub const GEAR: f64 = 500.0;
/// Control step (s).
pub const DT: f64 = 0.05;
/// Joint damping (N·s/m on the slider, N·m·s/rad on the hinges).
pub const DAMPING: f64 = 0.05;

const INFO: SimInfo = SimInfo {
    name: "inverted-double-pendulum",
    description:
        "keep a double pendulum upright on a cart (MuJoCo InvertedDoublePendulum, Brax layout)",
    positions: &[
        ("x", "m"),
        ("sin_theta1", ""),
        ("sin_theta2", ""),
        ("cos_theta1", ""),
        ("cos_theta2", ""),
    ],
    velocities: &[
        ("x_dot", "m/s"),
        ("theta1_dot", "rad/s"),
        ("theta2_dot", "rad/s"),
    ],
    actions: &["slider force (1 = 500 N)"],
    limit: 1.0,
    max_steps: 1000,
    dt: DT,
};

/// One double-pendulum world.
#[derive(Debug, Serialize, Deserialize)]
pub struct DoublePendulum {
    /// Ground (fixed root), cart (slider), pole 1, pole 2 (hinges).
    pub body: Articulation,
}

const CART: usize = 1;

impl DoublePendulum {
    /// A world at `q = [x, θ₁, θ₂]`, `qd = [ẋ, θ̇₁, θ̇₂]`.
    pub fn at(q: [f64; 3], qd: [f64; 3]) -> Self {
        let mut body = Articulation::new(9.81, DT, 8, RigidBodyBuilder::fixed());
        let cart = capsule_mass(Vector::ZERO, 0.2, 0.1, MUJOCO_DENSITY);
        body.attach(
            0,
            RigidBodyBuilder::dynamic().additional_mass_properties(cart),
            Joint::SliderX,
        );
        let pole = capsule_mass(
            Vector::new(0.0, (POLE / 2.0) as Real),
            POLE,
            0.045,
            MUJOCO_DENSITY,
        );
        let p1 = body.attach(
            CART,
            RigidBodyBuilder::dynamic().additional_mass_properties(pole),
            Joint::Hinge {
                anchor_parent: Vector::ZERO,
                anchor_child: Vector::ZERO,
                limits: None,
            },
        );
        body.attach(
            p1,
            RigidBodyBuilder::dynamic().additional_mass_properties(pole),
            Joint::Hinge {
                anchor_parent: Vector::new(0.0, POLE as Real),
                anchor_child: Vector::ZERO,
                limits: None,
            },
        );
        body.finish(&q, &qd, &[DAMPING; 3]);
        DoublePendulum { body }
    }

    /// Tip position relative to the rail (m): `(x_tip, y_tip)`.
    pub fn tip(&self) -> (f64, f64) {
        let q = self.body.q();
        let (t1, t12) = (q[1], q[1] + q[2]);
        (
            q[0] - POLE * t1.sin() - POLE * t12.sin(),
            POLE * t1.cos() + POLE * t12.cos(),
        )
    }
}

impl Sim for DoublePendulum {
    fn info() -> &'static SimInfo {
        &INFO
    }

    fn reset<R: Rng>(rng: &mut R) -> Self {
        let q = [(); 3].map(|_| rng.gen_range(-0.1..0.1));
        let qd = [(); 3].map(|_| 0.1 * standard_normal(rng));
        DoublePendulum::at(q, qd)
    }

    fn observe(&self, pos: &mut Vec<f64>, vel: &mut Vec<f64>) {
        let q = self.body.q();
        pos.extend([q[0], q[1].sin(), q[2].sin(), q[1].cos(), q[2].cos()]);
        vel.extend(self.body.qd().iter().map(|v| v.clamp(-10.0, 10.0)));
    }

    fn step(&mut self, action: &[f64]) -> (f64, bool) {
        self.body.step(&Drive {
            sliders: &[CART],
            forces: &[GEAR * action.first().copied().unwrap_or(0.0)],
            ..Drive::default()
        });
        let (x, y) = self.tip();
        let qd = self.body.qd();
        let dist = 0.01 * x * x + (y - 2.0).powi(2);
        let vel = 1e-3 * qd[1] * qd[1] + 5e-3 * qd[2] * qd[2];
        (10.0 - dist - vel, y <= 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_and_tip_height() {
        let d = DoublePendulum::at([0.2, 0.1, -0.3], [0.5, 1.0, -20.0]);
        let (mut p, mut v) = (vec![], vec![]);
        d.observe(&mut p, &mut v);
        let want = [
            0.2,
            0.1f64.sin(),
            (-0.3f64).sin(),
            0.1f64.cos(),
            0.3f64.cos(),
        ];
        for (a, b) in p.iter().zip(want) {
            assert!((a - b).abs() < 1e-5, "{p:?}");
        }
        assert!((v[0] - 0.5).abs() < 1e-5 && (v[1] - 1.0).abs() < 1e-5);
        assert_eq!(v[2], -10.0, "velocities are clipped to ±10");
        // Upright: the tip is 1.2 m up; the rapier body agrees with the formula.
        let d = DoublePendulum::at([0.0, 0.3, 0.4], [0.0; 3]);
        let (x, y) = d.tip();
        let tip = d.body.point(3, Vector::new(0.0, POLE as Real));
        assert!((f64::from(tip.x) - x).abs() < 1e-5 && (f64::from(tip.y) - y).abs() < 1e-5);
        let (_, y0) = DoublePendulum::at([0.0; 3], [0.0; 3]).tip();
        assert!((y0 - 1.2).abs() < 1e-9);
    }
}
