//! `swimmer`: MuJoCo's three-link Swimmer in a viscous fluid, in rapier2d.
//!
//! Original: Gymnasium `Swimmer-v4` (`swimmer.xml`). Three capsules of
//! length 1 and radius 0.1 at density 1000 (35.6 kg each) in a horizontal
//! plane (no gravity), a free planar root (the front link), two hinges of
//! range ±100° with armature 0.1, gear 150 N·m per unit action, control step
//! 0.04 s (0.01 × 4 frames). Initial state: every coordinate and velocity
//! U(±0.1).
//!
//! Fluid: rapier has none, so each link gets MuJoCo's inertia-box forces
//! (fluid density 4000, viscosity 0.1), with the box `[1.2, 0.2, 0.2]` m the
//! capsule spans: in the link frame, linear drag
//! `−3π·μ·d̄·v − ½ρ·(area ⟂ axis)·|vᵢ|·vᵢ` per axis (`d̄` the mean side) and
//! rotational drag `−π·μ·d̄³·ω − ρ·s_z·(s_x⁴ + s_y⁴)/64·|ω|·ω`. The quadratic
//! term's anisotropy (0.24 m² across, 0.04 m² along) is what makes
//! swimming possible.
//!
//! Reward: forward velocity of the front link's centre of mass (Gymnasium uses
//! its body origin, which differs only by the rotation's contribution) minus
//! `10⁻⁴·Σ a²`. No termination; 1000 steps.
//!
//! Layout (Gymnasium `qpos[2:]`, `qvel`): positions `[angle, q₁, q₂]`;
//! velocities `[vx, vy, ω, q̇₁, q̇₂]`.

use rand::Rng;
use rapier2d::prelude::*;
use serde::{Deserialize, Serialize};

use super::articulation::{capsule_mass, Articulation, Drive, Joint, MUJOCO_DENSITY};
use super::{Sim, SimInfo};

/// Control step (s).
pub const DT: f64 = 0.04;
/// Torque per unit action (N·m).
pub const GEAR: f64 = 150.0;
/// Fluid density (kg/m³) and viscosity (Pa·s), as in the XML.
pub const FLUID: (f64, f64) = (4000.0, 0.1);
/// The inertia box of each link (m).
const BOX: [f64; 3] = [1.2, 0.2, 0.2];

const INFO: SimInfo = SimInfo {
    name: "swimmer",
    description: "swim forward with three links in a viscous fluid (MuJoCo Swimmer)",
    positions: &[("angle", "rad"), ("q1", "rad"), ("q2", "rad")],
    velocities: &[
        ("vx", "m/s"),
        ("vy", "m/s"),
        ("omega", "rad/s"),
        ("q1_dot", "rad/s"),
        ("q2_dot", "rad/s"),
    ],
    actions: &[
        "joint 1 torque (1 = 150 N·m)",
        "joint 2 torque (1 = 150 N·m)",
    ],
    limit: 1.0,
    max_steps: 1000,
    dt: DT,
};

/// One swimmer world.
#[derive(Debug, Serialize, Deserialize)]
pub struct Swimmer {
    /// Front link (free root), middle, back.
    pub body: Articulation,
}

/// Fluid force (world frame) and torque on a link moving at `v` (world) and `w`.
pub fn fluid_force(angle: f64, v: [f64; 2], w: f64) -> ([f64; 2], f64) {
    let (rho, mu) = FLUID;
    let (c, s) = (angle.cos(), angle.sin());
    let local = [c * v[0] + s * v[1], -s * v[0] + c * v[1]];
    let d = (BOX[0] + BOX[1] + BOX[2]) / 3.0;
    let area = [BOX[1] * BOX[2], BOX[0] * BOX[2]];
    let mut f = [0.0; 2];
    for i in 0..2 {
        f[i] = -3.0 * std::f64::consts::PI * mu * d * local[i]
            - 0.5 * rho * area[i] * local[i].abs() * local[i];
    }
    let tau = -std::f64::consts::PI * mu * d.powi(3) * w
        - rho * BOX[2] * (BOX[0].powi(4) + BOX[1].powi(4)) / 64.0 * w.abs() * w;
    ([c * f[0] - s * f[1], s * f[0] + c * f[1]], tau)
}

impl Swimmer {
    /// A world with root pose `[x, y, angle]`, joint angles `q`, and
    /// velocities `qd = [vx, vy, ω, q̇₁, q̇₂]`.
    pub fn at(root: [f64; 3], q: [f64; 2], qd: [f64; 5]) -> Self {
        let m = capsule_mass(Vector::ZERO, 1.0, 0.1, MUJOCO_DENSITY);
        let mut body = Articulation::new(
            0.0,
            DT,
            4,
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(root[0] as Real, root[1] as Real))
                .rotation(root[2] as Real)
                .additional_mass_properties(m),
        );
        let mut parent = 0;
        for _ in 0..2 {
            parent = body.attach(
                parent,
                RigidBodyBuilder::dynamic().additional_mass_properties(m),
                Joint::Hinge {
                    anchor_parent: Vector::new(-0.5, 0.0),
                    anchor_child: Vector::new(0.5, 0.0),
                    limits: Some([-100f64.to_radians(), 100f64.to_radians()]),
                },
            );
        }
        body.finish(&q, &qd, &[0.0, 0.0]);
        body.set_armature(&[0.1, 0.1]);
        Swimmer { body }
    }
}

impl Sim for Swimmer {
    fn info() -> &'static SimInfo {
        &INFO
    }

    fn reset<R: Rng>(rng: &mut R) -> Self {
        let mut u = || rng.gen_range(-0.1..0.1);
        Swimmer::at([u(), u(), u()], [u(), u()], [u(), u(), u(), u(), u()])
    }

    fn observe(&self, pos: &mut Vec<f64>, vel: &mut Vec<f64>) {
        pos.extend(&self.body.q()[2..]);
        vel.extend(self.body.qd());
    }

    fn step(&mut self, action: &[f64]) -> (f64, bool) {
        let x0 = self.body.q()[0];
        let q = self.body.q();
        let mut angle = q[2];
        let mut extra = Vec::with_capacity(3);
        for link in 0..3 {
            if link > 0 {
                angle += q[2 + link];
            }
            let (v, w) = self.body.link_velocity(link);
            let (f, tau) = fluid_force(angle, [f64::from(v.x), f64::from(v.y)], w);
            extra.push((link, Vector::new(f[0] as Real, f[1] as Real), tau as Real));
        }
        let torques: Vec<f64> = action.iter().map(|a| GEAR * a).collect();
        self.body.step(&Drive {
            hinges: &[1, 2],
            torques: &torques,
            extra: &extra,
            ..Drive::default()
        });
        let x1 = self.body.q()[0];
        let ctrl: f64 = action.iter().map(|a| a * a).sum();
        ((x1 - x0) / DT - 1e-4 * ctrl, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_and_drag_opposes_motion() {
        let s = Swimmer::at([0.0, 0.0, 0.2], [0.1, -0.1], [0.3, 0.0, 0.0, 0.0, 0.0]);
        let (mut p, mut v) = (vec![], vec![]);
        s.observe(&mut p, &mut v);
        assert_eq!((p.len(), v.len()), (3, 5));
        assert!(
            (p[0] - 0.2).abs() < 1e-5 && (p[1] - 0.1).abs() < 1e-5,
            "{p:?}"
        );
        assert!((v[0] - 0.3).abs() < 1e-5, "{v:?}");
        // Sideways motion is resisted six times harder than motion along the link.
        let (along, _) = fluid_force(0.0, [1.0, 0.0], 0.0);
        let (across, _) = fluid_force(0.0, [0.0, 1.0], 0.0);
        assert!(
            along[0] < 0.0 && across[1] < 5.0 * along[0],
            "{along:?} {across:?}"
        );
        let (_, tau) = fluid_force(0.0, [0.0, 0.0], 2.0);
        assert!(tau < 0.0);
    }
}
