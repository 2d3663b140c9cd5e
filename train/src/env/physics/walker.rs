//! `walker2d`: MuJoCo's two-legged Walker2d on flat ground, in rapier2d.
//!
//! Original: Gymnasium `Walker2d-v4` (`walker2d.xml`), MuJoCo's z axis as y.
//! The torso as hopper's (centred 1.25 m up), two identical legs of thigh
//! (0.45 m), shin (0.5 m) and foot (0.2 m along x from the ankle, r 0.06);
//! the left foot has friction 1.9, everything else 0.9. Hinges at hips,
//! knees and ankles with ranges [−150°, 0], [−150°, 0], [−45°, 45°], damping
//! 0.1 and armature 0.01 (the XML's joint defaults), gear 100 N·m per unit
//! action, control step 0.008 s (0.002 × 4 frames). Legs do not collide with
//! each other (rapier self-contacts off; in the XML they do, rarely).
//! Initial state: standing pose plus U(±0.005).
//!
//! Reward: `1 (healthy) + forward velocity of the torso − 10⁻³·Σ a²`.
//! Termination when unhealthy: torso height outside (0.8, 2.0) m or |angle| ≥ 1 rad.
//! Truncation at 1000 steps.
//!
//! Layout (Gymnasium): positions `[y, angle, right hip, knee, ankle, left hip,
//! knee, ankle]`; velocities `[vx, vy, ω, six joint rates]` clipped to ±10.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::articulation::Articulation;
use super::hopper::{healthy, leg, observe_walker, torso, walk, TORSO_Y};
use super::{Sim, SimInfo};

/// Control step (s).
pub const DT: f64 = 0.008;
/// Torque per unit action (N·m).
pub const GEAR: f64 = 100.0;

const INFO: SimInfo = SimInfo {
    name: "walker2d",
    description: "walk forward on two legs without falling (MuJoCo Walker2d, ground contact)",
    positions: &[
        ("y", "m"),
        ("angle", "rad"),
        ("hip_r", "rad"),
        ("knee_r", "rad"),
        ("ankle_r", "rad"),
        ("hip_l", "rad"),
        ("knee_l", "rad"),
        ("ankle_l", "rad"),
    ],
    velocities: &[
        ("vx", "m/s"),
        ("vy", "m/s"),
        ("omega", "rad/s"),
        ("hip_r_dot", "rad/s"),
        ("knee_r_dot", "rad/s"),
        ("ankle_r_dot", "rad/s"),
        ("hip_l_dot", "rad/s"),
        ("knee_l_dot", "rad/s"),
        ("ankle_l_dot", "rad/s"),
    ],
    actions: &[
        "right hip torque (1 = 100 N·m)",
        "right knee torque (1 = 100 N·m)",
        "right ankle torque (1 = 100 N·m)",
        "left hip torque (1 = 100 N·m)",
        "left knee torque (1 = 100 N·m)",
        "left ankle torque (1 = 100 N·m)",
    ],
    limit: 1.0,
    max_steps: 1000,
    dt: DT,
};

/// One walker world.
#[derive(Debug, Serialize, Deserialize)]
pub struct Walker {
    /// Torso (free root), right leg, left leg; plus the ground.
    pub body: Articulation,
}

impl Walker {
    /// A world at root pose `[x, y, angle]`, joint angles `q` and velocities `qd` (root first).
    pub fn at(root: [f64; 3], q: [f64; 6], qd: [f64; 9]) -> Self {
        let mut body = torso(root, DT);
        leg(&mut body, (0.0, 0.2), 0.9);
        leg(&mut body, (0.0, 0.2), 1.9);
        body.finish(&q, &qd, &[0.1; 6]);
        body.set_armature(&[0.01; 6]);
        Walker { body }
    }
}

impl Sim for Walker {
    fn info() -> &'static SimInfo {
        &INFO
    }

    fn reset<R: Rng>(rng: &mut R) -> Self {
        let mut u = || rng.gen_range(-0.005..0.005);
        let root = [u(), TORSO_Y + u(), u()];
        let q = [(); 6].map(|_| u());
        let qd = [(); 9].map(|_| u());
        Walker::at(root, q, qd)
    }

    fn observe(&self, pos: &mut Vec<f64>, vel: &mut Vec<f64>) {
        observe_walker(&self.body, pos, vel);
    }

    fn step(&mut self, action: &[f64]) -> (f64, bool) {
        let r = walk(&mut self.body, &[1, 2, 3, 4, 5, 6], GEAR, DT, action);
        let ok = healthy(&self.body.q(), &self.body.qd(), (0.8, 2.0), 1.0);
        (1.0 + r, !ok)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_has_two_legs() {
        let w = Walker::at([0.0, TORSO_Y, 0.0], [0.0; 6], [0.0; 9]);
        let (mut p, mut v) = (vec![], vec![]);
        w.observe(&mut p, &mut v);
        assert_eq!((p.len(), v.len()), (8, 9));
        let _: &Articulation = &w.body;
        // Both feet 0.1 m up, 0.1 m forward of the ankle.
        for foot in [3, 6] {
            let f = w.body.point(foot, rapier2d::prelude::Vector::ZERO);
            assert!(
                (f.y - 0.1).abs() < 1e-4 && (f.x - 0.1).abs() < 1e-4,
                "{f:?}"
            );
        }
    }
}
