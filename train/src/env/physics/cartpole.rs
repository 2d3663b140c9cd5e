//! `cartpole`: Gym's CartPole physics with a continuous force, in rapier2d.
//!
//! Original: Gym `CartPole-v1` (Barto, Sutton & Anderson). Same constants:
//! cart 1 kg, pole a uniform rod of 0.1 kg and length 1 m (half-length 0.5)
//! hinged at its end, g = 9.8, control step 0.02 s, initial state U(±0.05)
//! in every coordinate, reward 1 per step (the terminating one included),
//! termination when |x| > 2.4 m or |θ| > 12°, truncation at 500 steps.
//! Changed: the action is a continuous force `a ∈ [-1, 1]` × 10 N (Gym pushes
//! ±10 N), and θ is counter-clockwise from upright (Gym's is clockwise).
//!
//! Layout: positions `[x, θ]` (m, rad); velocities `[ẋ, θ̇]`.

use rand::Rng;
use rapier2d::prelude::*;
use serde::{Deserialize, Serialize};

use super::articulation::{Articulation, Drive, Joint};
use super::{Sim, SimInfo};

/// Cart mass (kg).
pub const CART_MASS: f64 = 1.0;
/// Pole mass (kg).
pub const POLE_MASS: f64 = 0.1;
/// Pole half-length (m); the centre of mass sits this far above the hinge.
pub const HALF_LENGTH: f64 = 0.5;
/// Gravity (m/s²).
pub const GRAVITY: f64 = 9.8;
/// Force per unit action (N).
pub const FORCE: f64 = 10.0;
/// Control step (s).
pub const DT: f64 = 0.02;
/// Rapier substeps per control step.
pub const SUBSTEPS: usize = 4;

const INFO: SimInfo = SimInfo {
    name: "cartpole",
    description: "balance a pole on a cart pushed by a continuous force (Gym CartPole physics)",
    positions: &[("x", "m"), ("theta", "rad")],
    velocities: &[("x_dot", "m/s"), ("theta_dot", "rad/s")],
    actions: &["cart force (1 = 10 N)"],
    limit: 1.0,
    max_steps: 500,
    dt: DT,
};

/// One cart-pole world.
#[derive(Debug, Serialize, Deserialize)]
pub struct CartPole {
    /// The multibody: ground (fixed root), cart (slider), pole (hinge).
    pub body: Articulation,
}

/// Link indices.
const CART: usize = 1;
#[cfg(test)]
const POLE: usize = 2;

impl CartPole {
    /// A world at `q = [x, θ]`, `qd = [ẋ, θ̇]`.
    pub fn at(q: [f64; 2], qd: [f64; 2]) -> Self {
        let mut body = Articulation::new(GRAVITY, DT, SUBSTEPS, RigidBodyBuilder::fixed());
        body.attach(
            0,
            RigidBodyBuilder::dynamic().additional_mass_properties(MassProperties::new(
                Vector::ZERO,
                CART_MASS as Real,
                0.0,
            )),
            Joint::SliderX,
        );
        let rod_inertia = POLE_MASS * (2.0 * HALF_LENGTH).powi(2) / 12.0;
        body.attach(
            CART,
            RigidBodyBuilder::dynamic().additional_mass_properties(MassProperties::new(
                Vector::new(0.0, HALF_LENGTH as Real),
                POLE_MASS as Real,
                rod_inertia as Real,
            )),
            Joint::Hinge {
                anchor_parent: Vector::ZERO,
                anchor_child: Vector::ZERO,
                limits: None,
            },
        );
        body.finish(&q, &qd, &[]);
        CartPole { body }
    }

    /// Applies a force (N) on the cart for one control step.
    pub fn push(&mut self, force: f64) {
        self.body.step(&Drive {
            sliders: &[CART],
            forces: &[force],
            ..Drive::default()
        });
    }
}

/// Observations from which only a push toward −x keeps the pole up: the
/// pole leans to θ ≈ 0.11 rad (its top toward −x, see the tests) and falls
/// further at 0.3–0.8 rad/s, the cart near the middle. Any controller that
/// balances must answer them with an action ≤ 0, and one with the wrong
/// sign answers them with a push the other way: the property `gpo
/// pipeline` certifies beside the actuator limits.
///
/// The box is in the learner's observation layout: `[x, θ, ẋ, θ̇]` with
/// velocities (`full`), else `[x, θ]`; for a positions-only learner with a
/// window of `k > 1` steps it is a window box (`k·2` values, oldest step
/// first) along which θ grows by 0.01 rad a step (0.5 rad/s), each step
/// within ±0.003 rad, so the window shows the fall.
pub fn falling_box(full: bool, k: usize) -> (Vec<f64>, Vec<f64>) {
    if full {
        return (vec![-0.1, 0.09, -0.5, 0.3], vec![0.1, 0.13, 0.5, 0.8]);
    }
    if k <= 1 {
        return (vec![-0.1, 0.09], vec![0.1, 0.13]);
    }
    let (mut lo, mut hi) = (Vec::with_capacity(2 * k), Vec::with_capacity(2 * k));
    for age in (0..k).rev() {
        let theta = 0.12 - 0.01 * age as f64;
        lo.extend([-0.02, theta - 0.003]);
        hi.extend([0.02, theta + 0.003]);
    }
    (lo, hi)
}

impl Sim for CartPole {
    fn info() -> &'static SimInfo {
        &INFO
    }

    fn reset<R: Rng>(rng: &mut R) -> Self {
        let mut u = || rng.gen_range(-0.05..0.05);
        CartPole::at([u(), u()], [u(), u()])
    }

    fn observe(&self, pos: &mut Vec<f64>, vel: &mut Vec<f64>) {
        pos.extend(self.body.q());
        vel.extend(self.body.qd());
    }

    fn step(&mut self, action: &[f64]) -> (f64, bool) {
        self.push(FORCE * action.first().copied().unwrap_or(0.0));
        let q = self.body.q();
        let done = q[0].abs() > 2.4 || q[1].abs() > 12f64.to_radians();
        (1.0, done)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_x_theta_then_velocities() {
        let c = CartPole::at([0.3, -0.1], [0.5, 0.2]);
        let (mut p, mut v) = (vec![], vec![]);
        c.observe(&mut p, &mut v);
        assert_eq!(p.len(), 2);
        assert_eq!(v.len(), 2);
        assert!(
            (p[0] - 0.3).abs() < 1e-6 && (p[1] + 0.1).abs() < 1e-6,
            "{p:?}"
        );
        assert!(
            (v[0] - 0.5).abs() < 1e-6 && (v[1] - 0.2).abs() < 1e-6,
            "{v:?}"
        );
        // The pole's centre of mass is left of the hinge when θ > 0.
        let c = CartPole::at([0.0, 0.2], [0.0, 0.0]);
        let com = c.body.point(POLE, Vector::new(0.0, HALF_LENGTH as Real));
        assert!(com.x < 0.0 && com.y > 0.0, "{com:?}");
    }

    #[test]
    fn a_linear_state_feedback_balances_for_a_whole_episode() {
        // LQR-like gains for Gym's constants (θ counter-clockwise here).
        let mut c = CartPole::at([0.1, 0.05], [0.0, 0.0]);
        for t in 0..500 {
            let (mut p, mut v) = (vec![], vec![]);
            c.observe(&mut p, &mut v);
            let a = (1.0 * p[0] + 1.6 * v[0] - 18.0 * p[1] - 3.5 * v[1]) / FORCE;
            let (_, done) = c.step(&[a.clamp(-1.0, 1.0)]);
            assert!(!done, "fell at step {t}: {p:?} {v:?}");
        }
        // The falling box's physics: from its centre, a push toward −x
        // (action −1) slows the fall, one toward +x speeds it; and the
        // balancing feedback above pushes toward −x at every corner.
        let falling = |a: f64| {
            let mut c = CartPole::at([0.0, 0.11], [0.0, 0.55]);
            for _ in 0..5 {
                c.step(&[a]);
            }
            let (mut p, mut v) = (vec![], vec![]);
            c.observe(&mut p, &mut v);
            v[1]
        };
        assert!(falling(-1.0) < falling(0.0) && falling(0.0) < falling(1.0));
        let (lo, hi) = falling_box(true, 1);
        for corner in 0..16 {
            let s: Vec<f64> = (0..4)
                .map(|i| if (corner >> i) & 1 == 1 { hi[i] } else { lo[i] })
                .collect();
            let a = (1.0 * s[0] + 1.6 * s[2] - 18.0 * s[1] - 3.5 * s[3]) / FORCE;
            assert!(a < 0.0, "{s:?}: {a}");
        }
        // Pushing the cart one way tips the pole the other way.
        let mut c = CartPole::at([0.0, 0.0], [0.0, 0.0]);
        c.step(&[1.0]);
        let (mut p, mut v) = (vec![], vec![]);
        c.observe(&mut p, &mut v);
        assert!(v[0] > 0.0 && v[1] > 0.0, "{v:?}");
    }
}
