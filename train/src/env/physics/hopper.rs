//! `hopper`: MuJoCo's one-legged Hopper on flat ground, in rapier2d.
//!
//! Original: Gymnasium `Hopper-v4` (`hopper.xml`), MuJoCo's z axis as y.
//! Capsules at density 1000: torso (0.4 m, r 0.05) centred 1.25 m up,
//! thigh (0.45 m, r 0.05), shin (0.5 m, r 0.04), foot (0.39 m along x from
//! −0.13 to 0.26, r 0.06). Free planar root (the torso); hinges at the hip,
//! knee and ankle with ranges [−150°, 0], [−150°, 0], [−45°, 45°], damping 1
//! and armature 1 (the XML's joint defaults; the root's are 0), gear 200 N·m
//! per unit action, friction 0.9, control step 0.008 s (0.002 × 4 frames).
//! Initial state: standing pose plus U(±0.005) on every coordinate and velocity.
//!
//! Reward: `1 (healthy) + forward velocity of the torso − 10⁻³·Σ a²`.
//! Termination when unhealthy: torso height ≤ 0.7 m, |torso angle| ≥ 0.2 rad,
//! or any coordinate (but x) or velocity beyond ±100. Truncation at 1000 steps.
//!
//! Layout (Gymnasium `qpos[1:]`, clipped `qvel`): positions `[y, angle, hip,
//! knee, ankle]`; velocities `[vx, vy, ω, hip, knee, ankle]` clipped to ±10.

use rand::Rng;
use rapier2d::prelude::*;
use serde::{Deserialize, Serialize};

use super::articulation::{capsule_mass, Articulation, Drive, Joint, MUJOCO_DENSITY};
use super::{Sim, SimInfo};

/// Control step (s).
pub const DT: f64 = 0.008;
/// Torque per unit action (N·m).
pub const GEAR: f64 = 200.0;
/// Torso centre height of the standing pose (m).
pub const TORSO_Y: f64 = 1.25;

const INFO: SimInfo = SimInfo {
    name: "hopper",
    description: "hop forward on one leg without falling (MuJoCo Hopper, ground contact)",
    positions: &[
        ("y", "m"),
        ("angle", "rad"),
        ("hip", "rad"),
        ("knee", "rad"),
        ("ankle", "rad"),
    ],
    velocities: &[
        ("vx", "m/s"),
        ("vy", "m/s"),
        ("omega", "rad/s"),
        ("hip_dot", "rad/s"),
        ("knee_dot", "rad/s"),
        ("ankle_dot", "rad/s"),
    ],
    actions: &[
        "hip torque (1 = 200 N·m)",
        "knee torque (1 = 200 N·m)",
        "ankle torque (1 = 200 N·m)",
    ],
    limit: 1.0,
    max_steps: 1000,
    dt: DT,
};

/// A MuJoCo capsule body of a planar walker: `half` is its half segment,
/// vertical (`along_x = false`) or horizontal, centred on the body frame.
fn capsule(body: &mut Articulation, link: usize, half: f64, r: f64, along_x: bool, friction: f64) {
    let h = half as Real;
    let (a, b) = if along_x {
        (Vector::new(-h, 0.0), Vector::new(h, 0.0))
    } else {
        (Vector::new(0.0, -h), Vector::new(0.0, h))
    };
    body.collider(
        link,
        ColliderBuilder::capsule_from_endpoints(a, b, r as Real).friction(friction as Real),
    );
}

/// The torso of hopper and walker2d: a free root at `root = [x, y, angle]`
/// above flat ground, with control step `dt`.
pub(crate) fn torso(root: [f64; 3], dt: f64) -> Articulation {
    let m = capsule_mass(Vector::ZERO, 0.4, 0.05, MUJOCO_DENSITY);
    let mut body = Articulation::new(
        9.81,
        dt,
        4,
        RigidBodyBuilder::dynamic()
            .translation(Vector::new(root[0] as Real, root[1] as Real))
            .rotation(root[2] as Real)
            .additional_mass_properties(m),
    );
    capsule(&mut body, 0, 0.2, 0.05, false, 0.9);
    // MuJoCo's floor: a plane at height 0 (here a wide, deep slab).
    body.world.insert(
        RigidBodyBuilder::fixed().translation(Vector::new(0.0, -1.0)),
        ColliderBuilder::cuboid(10_000.0, 1.0).friction(0.9),
    );
    body
}

/// A leg of hopper and walker2d hung from the torso's bottom: thigh (0.45 m),
/// shin (0.5 m), and a foot from `foot.0` to `foot.1` along x at the ankle;
/// returns the link indices of thigh, shin and foot.
pub(crate) fn leg(body: &mut Articulation, foot: (f64, f64), friction: f64) -> [usize; 3] {
    let limits = [
        [-150f64.to_radians(), 0.0],
        [-150f64.to_radians(), 0.0],
        [-45f64.to_radians(), 45f64.to_radians()],
    ];
    let thigh = body.attach(
        0,
        RigidBodyBuilder::dynamic().additional_mass_properties(capsule_mass(
            Vector::ZERO,
            0.45,
            0.05,
            MUJOCO_DENSITY,
        )),
        Joint::Hinge {
            anchor_parent: Vector::new(0.0, -0.2),
            anchor_child: Vector::new(0.0, 0.225),
            limits: Some(limits[0]),
        },
    );
    capsule(body, thigh, 0.225, 0.05, false, friction);
    let shin = body.attach(
        thigh,
        RigidBodyBuilder::dynamic().additional_mass_properties(capsule_mass(
            Vector::ZERO,
            0.5,
            0.04,
            MUJOCO_DENSITY,
        )),
        Joint::Hinge {
            anchor_parent: Vector::new(0.0, -0.225),
            anchor_child: Vector::new(0.0, 0.25),
            limits: Some(limits[1]),
        },
    );
    capsule(body, shin, 0.25, 0.04, false, friction);
    let len = foot.1 - foot.0;
    let centre = (foot.0 + foot.1) / 2.0;
    let f = body.attach(
        shin,
        RigidBodyBuilder::dynamic().additional_mass_properties(capsule_mass(
            Vector::ZERO,
            len,
            0.06,
            MUJOCO_DENSITY,
        )),
        Joint::Hinge {
            anchor_parent: Vector::new(0.0, -0.25),
            anchor_child: Vector::new(-centre as Real, 0.0),
            limits: Some(limits[2]),
        },
    );
    capsule(body, f, len / 2.0, 0.06, true, friction);
    [thigh, shin, f]
}

/// Gymnasium's health check on `q = [x, y, angle, joints…]`, `qd`.
pub(crate) fn healthy(q: &[f64], qd: &[f64], height: (f64, f64), angle: f64) -> bool {
    let in_range = q[1..].iter().chain(qd).all(|v| v.abs() < 100.0);
    in_range && q[1] > height.0 && q[1] < height.1 && q[2].abs() < angle
}

/// Gymnasium's walker observation: `qpos[1:]`, then `qvel` clipped to ±10.
pub(crate) fn observe_walker(body: &Articulation, pos: &mut Vec<f64>, vel: &mut Vec<f64>) {
    pos.extend(&body.q()[1..]);
    vel.extend(body.qd().iter().map(|v| v.clamp(-10.0, 10.0)));
}

/// One control step of a planar walker; returns the reward before the health bonus.
pub(crate) fn walk(
    body: &mut Articulation,
    hinges: &[usize],
    gear: f64,
    dt: f64,
    action: &[f64],
) -> f64 {
    let x0 = body.q()[0];
    let torques: Vec<f64> = action.iter().map(|a| gear * a).collect();
    body.step(&Drive {
        hinges,
        torques: &torques,
        ..Drive::default()
    });
    let x1 = body.q()[0];
    let ctrl: f64 = action.iter().map(|a| a * a).sum();
    (x1 - x0) / dt - 1e-3 * ctrl
}

/// One hopper world.
#[derive(Debug, Serialize, Deserialize)]
pub struct Hopper {
    /// Torso (free root), thigh, shin, foot; plus the ground.
    pub body: Articulation,
}

impl Hopper {
    /// A world at root pose `[x, y, angle]`, joint angles `q` and velocities `qd` (root first).
    pub fn at(root: [f64; 3], q: [f64; 3], qd: [f64; 6]) -> Self {
        let mut body = torso(root, DT);
        leg(&mut body, (-0.13, 0.26), 0.9);
        body.finish(&q, &qd, &[1.0; 3]);
        body.set_armature(&[1.0; 3]);
        Hopper { body }
    }
}

impl Sim for Hopper {
    fn info() -> &'static SimInfo {
        &INFO
    }

    fn reset<R: Rng>(rng: &mut R) -> Self {
        let mut u = || rng.gen_range(-0.005..0.005);
        Hopper::at(
            [u(), TORSO_Y + u(), u()],
            [u(), u(), u()],
            [u(), u(), u(), u(), u(), u()],
        )
    }

    fn observe(&self, pos: &mut Vec<f64>, vel: &mut Vec<f64>) {
        observe_walker(&self.body, pos, vel);
    }

    fn step(&mut self, action: &[f64]) -> (f64, bool) {
        let r = walk(&mut self.body, &[1, 2, 3], GEAR, DT, action);
        let ok = healthy(&self.body.q(), &self.body.qd(), (0.7, f64::INFINITY), 0.2);
        (1.0 + r, !ok)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_and_standing_geometry() {
        let h = Hopper::at([0.0, TORSO_Y, 0.0], [0.0; 3], [0.0; 6]);
        let (mut p, mut v) = (vec![], vec![]);
        h.observe(&mut p, &mut v);
        assert_eq!((p.len(), v.len()), (5, 6));
        assert!(
            (p[0] - TORSO_Y).abs() < 1e-5 && p[1..].iter().all(|x| x.abs() < 1e-5),
            "{p:?}"
        );
        // The foot's centre is 0.1 m up, 0.065 m forward of the ankle.
        let foot = h.body.point(3, Vector::ZERO);
        assert!(
            (foot.y - 0.1).abs() < 1e-4 && (foot.x - 0.065).abs() < 1e-4,
            "{foot:?}"
        );
        // Standing still on the ground for a second: the foot holds the body up.
        let mut h = h;
        for _ in 0..125 {
            h.step(&[0.0; 3]);
        }
        let y = h.body.q()[1];
        assert!(y > 1.0 && y < 1.3, "torso at {y}");
    }
}
