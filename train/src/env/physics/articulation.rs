//! A planar articulated body in rapier2d, read and driven in generalized coordinates.
//!
//! The body is one multibody (rapier's reduced-coordinate joints, which were
//! markedly more accurate here than impulse joints). Three rapier defaults are
//! switched off where the body is built, because each silently changes the
//! dynamics: contacts between jointed links, self-contacts within the
//! multibody, and the 0.1 default damping rapier puts on every angular dof.
//! User forces persist across rapier steps, so [`Articulation::step`] clears
//! them before applying this step's torques.
//!
//! Coordinates: `q` lists, link by link in insertion order, the root pose
//! `[x, y, angle]` when the root is free, then each joint's free axes
//! (prismatic: its offset in m; revolute: its angle in rad, counter-clockwise
//! positive). `qd` is rapier's generalized velocity in the same order.

use rapier2d::prelude::*;
use serde::{Deserialize, Serialize};

/// Density of every MuJoCo body the tasks copy (kg/m³).
pub const MUJOCO_DENSITY: f64 = 1000.0;

/// Mass properties of a MuJoCo capsule (radius `r`, segment `len`, density
/// `rho`), reduced to the plane: mass of the 3-D solid, inertia about the axis
/// normal to the plane through `center` (cylinder formula; the caps add mass
/// at the ends, which the `len + 2r` length accounts for).
pub fn capsule_mass(center: Vector, len: f64, r: f64, rho: f64) -> MassProperties {
    let pi = std::f64::consts::PI;
    let m = rho * (pi * r * r * len + 4.0 / 3.0 * pi * r * r * r);
    let l = len + 2.0 * r;
    let inertia = m * (3.0 * r * r + l * l) / 12.0;
    MassProperties::new(center, m as Real, inertia as Real)
}

/// A planar multibody in its own world.
#[derive(Serialize, Deserialize)]
pub struct Articulation {
    /// The rapier world (bodies, colliders, joints, broad and narrow phase).
    pub world: PhysicsWorld,
    /// Link bodies in insertion order (`links[0]` is the root).
    pub links: Vec<RigidBodyHandle>,
    /// The joint that attaches `links[i + 1]` to its parent.
    pub joints: Vec<MultibodyJointHandle>,
    /// The root is a dynamic body with three free dofs (else it is fixed).
    pub free_root: bool,
    /// For each link, the index of its parent link (`None` for the root); set by `finish`.
    pub parents: Vec<Option<usize>>,
}

impl std::fmt::Debug for Articulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Articulation")
            .field("links", &self.links.len())
            .field("q", &self.q())
            .field("qd", &self.qd())
            .finish()
    }
}

/// What a joint is, for [`Articulation::attach`].
#[derive(Debug, Clone, Copy)]
pub enum Joint {
    /// Slides along the parent's x axis.
    SliderX,
    /// Hinge at `anchor_parent` (parent frame) = `anchor_child` (child frame),
    /// with optional limits on the relative angle (rad).
    Hinge {
        /// Anchor in the parent's frame.
        anchor_parent: Vector,
        /// Anchor in the child's frame.
        anchor_child: Vector,
        /// `[low, high]` of the relative angle.
        limits: Option<[f64; 2]>,
    },
}

impl Articulation {
    /// A world with gravity `g` (m/s², along −y) and control step `dt` (s)
    /// split into `substeps` solver substeps, whose root body is `root`.
    pub fn new(g: f64, dt: f64, substeps: usize, root: RigidBodyBuilder) -> Self {
        let mut world = PhysicsWorld {
            gravity: Vector::new(0.0, -g as Real),
            ..PhysicsWorld::default()
        };
        world.integration_parameters.dt = dt as Real;
        world.integration_parameters.num_solver_iterations = substeps.max(1);
        let free_root = root.build().is_dynamic();
        let root = world.insert_body(
            root.linear_damping(0.0)
                .angular_damping(0.0)
                .can_sleep(false),
        );
        Articulation {
            world,
            links: vec![root],
            joints: vec![],
            free_root,
            parents: vec![None],
        }
    }

    /// Adds a link (built at `pose`, which the joint then overrides) joined
    /// to `parent` (an index into `links`); returns the new link's index.
    pub fn attach(&mut self, parent: usize, body: RigidBodyBuilder, joint: Joint) -> usize {
        let child = self.world.insert_body(
            body.linear_damping(0.0)
                .angular_damping(0.0)
                .can_sleep(false),
        );
        let data: GenericJoint = match joint {
            Joint::SliderX => PrismaticJointBuilder::new(Vector::X)
                .contacts_enabled(false)
                .into(),
            Joint::Hinge {
                anchor_parent,
                anchor_child,
                limits,
            } => {
                let mut b = RevoluteJointBuilder::new()
                    .local_anchor1(anchor_parent)
                    .local_anchor2(anchor_child)
                    .contacts_enabled(false);
                if let Some([lo, hi]) = limits {
                    b = b.limits([lo as Real, hi as Real]);
                }
                b.into()
            }
        };
        let parent = self.links[parent];
        if let Some(h) = self
            .world
            .multibody_joints
            .insert(parent, child, data, true)
        {
            self.joints.push(h);
        }
        self.links.push(child);
        self.links.len() - 1
    }

    /// Adds a collider to link `link`. Its density is zero: link masses are
    /// set on the bodies, MuJoCo-style, not derived from 2-D areas.
    pub fn collider(&mut self, link: usize, collider: ColliderBuilder) {
        let body = self.links[link];
        let world = &mut self.world;
        world
            .colliders
            .insert_with_parent(collider.density(0.0), body, &mut world.bodies);
    }

    fn multibody_mut(&mut self) -> Option<&mut Multibody> {
        let h = *self.joints.first()?;
        self.world.multibody_joints.get_mut(h).map(|(mb, _)| mb)
    }

    fn multibody(&self) -> Option<&Multibody> {
        let h = *self.joints.first()?;
        self.world.multibody_joints.get(h).map(|(mb, _)| mb)
    }

    /// Finishes construction: lets rapier settle the root type (a
    /// zero-length step, which changes no state), removes its default
    /// damping (replaced by `damping`, one value per joint dof, root
    /// excluded), and sets the joint coordinates (`q` without the root pose)
    /// and the generalized velocity `qd` (root included).
    pub fn finish(&mut self, joint_q: &[f64], qd: &[f64], damping: &[f64]) {
        let dt = self.world.integration_parameters.dt;
        self.world.integration_parameters.dt = 0.0;
        self.world.step();
        self.world.integration_parameters.dt = dt;
        self.parents = self.parent_indices();
        let free = self.free_root;
        let bodies = &mut self.world.bodies;
        let Some(h) = self.joints.first().copied() else {
            return;
        };
        let Some((mb, _)) = self.world.multibody_joints.get_mut(h) else {
            return;
        };
        let n = mb.ndofs();
        let root = if free { 3 } else { 0 };
        mb.set_self_contacts_enabled(false);
        mb.damping_mut().fill(0.0);
        for (i, d) in damping.iter().enumerate().take(n.saturating_sub(root)) {
            mb.damping_mut()[root + i] = *d as Real;
        }
        let mut disp = vec![0.0; n];
        for (i, q) in joint_q.iter().enumerate().take(n.saturating_sub(root)) {
            disp[root + i] = *q as Real;
        }
        mb.apply_displacements(&disp);
        for (i, v) in qd.iter().enumerate().take(n) {
            mb.generalized_velocity_mut()[i] = *v as Real;
        }
        mb.forward_kinematics(bodies, true);
        mb.update_rigid_bodies(bodies, true);
    }

    /// Generalized coordinates (see the module docs).
    pub fn q(&self) -> Vec<f64> {
        let mut q = vec![];
        if self.free_root {
            let p = self.world.bodies[self.links[0]].position();
            q.extend([
                f64::from(p.translation.x),
                f64::from(p.translation.y),
                f64::from(p.rotation.angle()),
            ]);
        }
        if let Some(mb) = self.multibody() {
            for link in mb.links().skip(1) {
                let j = link.joint();
                let c = j.coords();
                let locked = j.data.locked_axes.bits();
                for (axis, v) in [c.x, c.y, c.z].into_iter().enumerate() {
                    if locked & (1 << axis) == 0 {
                        q.push(f64::from(v));
                    }
                }
            }
        }
        q
    }

    /// Generalized velocity (see the module docs).
    pub fn qd(&self) -> Vec<f64> {
        self.multibody()
            .map(|mb| {
                mb.generalized_velocity()
                    .iter()
                    .map(|v| f64::from(*v))
                    .collect()
            })
            .unwrap_or_default()
    }

    /// World position of a point given in link `link`'s frame.
    pub fn point(&self, link: usize, local: Vector) -> Vector {
        self.world.bodies[self.links[link]].position() * local
    }

    /// World-frame linear velocity of link `link`'s centre of mass and its angular velocity.
    pub fn link_velocity(&self, link: usize) -> (Vector, f64) {
        let b = &self.world.bodies[self.links[link]];
        (b.linvel(), f64::from(b.angvel()))
    }

    /// One control step: clears last step's user forces, applies `torques`
    /// (N·m) across the hinges listed in `hinges` (link indices; +τ on the
    /// child, −τ on the parent), a force `slider_force` (N) along x on the
    /// links in `sliders`, and any extra world forces, then advances `dt`.
    pub fn step(&mut self, drive: &Drive<'_>) {
        for h in &self.links {
            if let Some(b) = self.world.bodies.get_mut(*h) {
                b.reset_forces(false);
                b.reset_torques(false);
            }
        }
        for (link, tau) in drive.hinges.iter().zip(drive.torques) {
            let tau = *tau as Real;
            self.world.bodies[self.links[*link]].add_torque(tau, false);
            if let Some(Some(p)) = self.parents.get(*link) {
                self.world.bodies[self.links[*p]].add_torque(-tau, false);
            }
        }
        for (link, f) in drive.sliders.iter().zip(drive.forces) {
            self.world.bodies[self.links[*link]].add_force(Vector::new(*f as Real, 0.0), false);
        }
        for (link, f, tau) in drive.extra {
            let b = &mut self.world.bodies[self.links[*link]];
            b.add_force(*f, false);
            b.add_torque(*tau, false);
        }
        self.world.step();
    }

    /// For each link, the index of its parent link (`None` for the root).
    fn parent_indices(&self) -> Vec<Option<usize>> {
        let Some(mb) = self.multibody() else {
            return vec![None; self.links.len()];
        };
        self.links
            .iter()
            .map(|h| {
                let id = self.world.multibody_joints.rigid_body_link(*h)?;
                let parent_body = mb.link(id.id)?.parent_id().and_then(|p| mb.link(p))?;
                let pb = parent_body.rigid_body_handle();
                self.links.iter().position(|l| *l == pb)
            })
            .collect()
    }

    /// Sets the armature (rotor inertia added to the dof's diagonal, kg·m² or
    /// kg; MuJoCo's `armature`), one value per joint dof, root excluded.
    pub fn set_armature(&mut self, armature: &[f64]) {
        let root = if self.free_root { 3 } else { 0 };
        if let Some(mb) = self.multibody_mut() {
            let n = mb.ndofs();
            for (i, a) in armature.iter().enumerate().take(n.saturating_sub(root)) {
                mb.armature_mut()[root + i] = *a as Real;
            }
        }
    }
}

/// The inputs of one control step.
#[derive(Debug, Default)]
pub struct Drive<'a> {
    /// Links whose hinge to the parent is driven.
    pub hinges: &'a [usize],
    /// Torques (N·m), one per entry of `hinges`.
    pub torques: &'a [f64],
    /// Links pushed along x.
    pub sliders: &'a [usize],
    /// Forces (N), one per entry of `sliders`.
    pub forces: &'a [f64],
    /// Extra (link, world force at the centre of mass, torque) triples, e.g. fluid drag.
    pub extra: &'a [(usize, Vector, Real)],
}
