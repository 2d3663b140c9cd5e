//! `reacher`: MuJoCo's two-link Reacher in rapier2d.
//!
//! Original: Gymnasium `Reacher-v4` (`reacher.xml`). A planar arm in a
//! horizontal plane (no gravity): link 1 of 0.1 m, link 2 of 0.11 m with a
//! fingertip, capsules of radius 0.01 at density 1000; both hinges with
//! damping 1 and armature 1 (the XML's joint defaults, which dominate the
//! links' own inertia), gear 200 N·m per unit action, control step 0.02 s
//! (0.01 × 2 frames). Joint 2's ±3 rad range is not modelled (it is not
//! reached within an episode's 50 steps from the small initial angles
//! except by a policy that spins in place, which the reward punishes).
//! Target uniform in the disc of radius 0.2 (rejection sampling, as
//! Gymnasium); initial angles U(±0.1), velocities U(±0.005).
//!
//! Reward: `−‖fingertip − target‖ − Σ a²`. No termination; 50 steps.
//!
//! Layout (Gymnasium, without its constant zero): positions `[cos q₁, cos q₂,
//! sin q₁, sin q₂, target_x, target_y, tip_x − target_x, tip_y − target_y]`;
//! velocities `[q̇₁, q̇₂]`.

use rand::Rng;
use rapier2d::prelude::*;
use serde::{Deserialize, Serialize};

use super::articulation::{capsule_mass, Articulation, Drive, Joint, MUJOCO_DENSITY};
use super::{Sim, SimInfo};

/// Link lengths (m).
pub const LINKS: [f64; 2] = [0.1, 0.11];
/// Torque per unit action (N·m).
pub const GEAR: f64 = 200.0;

const INFO: SimInfo = SimInfo {
    name: "reacher",
    description: "move a two-link arm's fingertip to a random target (MuJoCo Reacher)",
    positions: &[
        ("cos_q1", ""),
        ("cos_q2", ""),
        ("sin_q1", ""),
        ("sin_q2", ""),
        ("target_x", "m"),
        ("target_y", "m"),
        ("dx", "m"),
        ("dy", "m"),
    ],
    velocities: &[("q1_dot", "rad/s"), ("q2_dot", "rad/s")],
    actions: &[
        "joint 1 torque (1 = 200 N·m)",
        "joint 2 torque (1 = 200 N·m)",
    ],
    limit: 1.0,
    max_steps: 50,
    dt: 0.02,
};

/// One reacher world.
#[derive(Debug, Serialize, Deserialize)]
pub struct Reacher {
    /// Base (fixed root), link 1, link 2.
    pub body: Articulation,
    /// Target position (m).
    pub target: [f64; 2],
}

impl Reacher {
    /// A world at joint angles `q`, velocities `qd`, with `target`.
    pub fn at(q: [f64; 2], qd: [f64; 2], target: [f64; 2]) -> Self {
        let mut body = Articulation::new(0.0, 0.02, 4, RigidBodyBuilder::fixed());
        let mut parent = 0;
        let mut anchor = 0.0;
        for len in LINKS {
            let m = capsule_mass(
                Vector::new((len / 2.0) as Real, 0.0),
                len,
                0.01,
                MUJOCO_DENSITY,
            );
            parent = body.attach(
                parent,
                RigidBodyBuilder::dynamic().additional_mass_properties(m),
                Joint::Hinge {
                    anchor_parent: Vector::new(anchor as Real, 0.0),
                    anchor_child: Vector::ZERO,
                    limits: None,
                },
            );
            anchor = len;
        }
        body.finish(&q, &qd, &[1.0, 1.0]);
        body.set_armature(&[1.0, 1.0]);
        Reacher { body, target }
    }

    /// Fingertip position (m).
    pub fn tip(&self) -> [f64; 2] {
        let p = self.body.point(2, Vector::new(LINKS[1] as Real, 0.0));
        [f64::from(p.x), f64::from(p.y)]
    }
}

impl Sim for Reacher {
    fn info() -> &'static SimInfo {
        &INFO
    }

    fn reset<R: Rng>(rng: &mut R) -> Self {
        let q = [(); 2].map(|_| rng.gen_range(-0.1..0.1));
        let target = loop {
            let t = [(); 2].map(|_| rng.gen_range(-0.2..0.2));
            if t[0] * t[0] + t[1] * t[1] < 0.04 {
                break t;
            }
        };
        let qd = [(); 2].map(|_| rng.gen_range(-0.005..0.005));
        Reacher::at(q, qd, target)
    }

    fn observe(&self, pos: &mut Vec<f64>, vel: &mut Vec<f64>) {
        let q = self.body.q();
        let tip = self.tip();
        pos.extend([
            q[0].cos(),
            q[1].cos(),
            q[0].sin(),
            q[1].sin(),
            self.target[0],
            self.target[1],
            tip[0] - self.target[0],
            tip[1] - self.target[1],
        ]);
        vel.extend(self.body.qd());
    }

    fn step(&mut self, action: &[f64]) -> (f64, bool) {
        // Gymnasium's reward uses the distance before the step.
        let tip = self.tip();
        let dist = ((tip[0] - self.target[0]).powi(2) + (tip[1] - self.target[1]).powi(2)).sqrt();
        let ctrl: f64 = action.iter().map(|a| a * a).sum();
        let torques: Vec<f64> = action.iter().map(|a| GEAR * a).collect();
        self.body.step(&Drive {
            hinges: &[1, 2],
            torques: &torques,
            ..Drive::default()
        });
        (-dist - ctrl, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_and_fingertip() {
        let r = Reacher::at([0.0, 0.0], [0.0, 0.0], [0.1, 0.05]);
        let (mut p, mut v) = (vec![], vec![]);
        r.observe(&mut p, &mut v);
        let want = [1.0, 1.0, 0.0, 0.0, 0.1, 0.05, 0.21 - 0.1, -0.05];
        for (a, b) in p.iter().zip(want) {
            assert!((a - b).abs() < 1e-5, "{p:?}");
        }
        assert_eq!(v.len(), 2);
        let r = Reacher::at([std::f64::consts::FRAC_PI_2, 0.0], [0.0, 0.0], [0.0; 2]);
        let t = r.tip();
        assert!(t[0].abs() < 1e-5 && (t[1] - 0.21).abs() < 1e-5, "{t:?}");
    }
}
