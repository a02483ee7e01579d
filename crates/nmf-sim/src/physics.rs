//! The physics grasp trial (rapier3d): the open Franka hand at a grasp pose around the
//! object resting on the table; the fingers close with a force limit, the hand lifts and
//! holds; the grasp succeeds if the object is still held between the fingers.
//!
//! The hand is the exact box model of [`Gripper`]: the palm a kinematic body moved along
//! a prescribed path, each finger a dynamic body on a prismatic joint whose motor closes
//! it at a set speed and pushes with at most `grip_force` — the hand's own force limit,
//! not a position servo, so a finger stops where the object stops it.

use nmf_core::bridge;
use nmf_core::gripper::MAX_OPENING;
use nmf_core::{CollisionChecker, Gripper, Object, Pose, TABLE_HEIGHT};
use rapier3d_f64::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// How a physics trial runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsConfig {
    /// Simulation time step (s).
    pub dt: f64,
    /// Coulomb friction coefficient of every contact (finger pads, object, table).
    pub friction: f64,
    /// Object density (kg/m³); the mass follows from the mesh's volume.
    pub density: f64,
    /// Most force each finger pushes with (N); the Franka hand holds 70 N continuously.
    pub grip_force: f64,
    /// Closing speed of each finger (m/s).
    pub finger_speed: f64,
    /// Time the fingers get to close before the lift (s).
    pub close_seconds: f64,
    /// How far the hand lifts (m), over `lift_seconds`, then holds for `hold_seconds`.
    pub lift: f64,
    pub lift_seconds: f64,
    pub hold_seconds: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        PhysicsConfig {
            dt: 1.0 / 240.0,
            friction: 1.0,
            density: 400.0,
            grip_force: 20.0,
            finger_speed: 0.05,
            close_seconds: 1.0,
            lift: 0.15,
            lift_seconds: 1.5,
            hold_seconds: 2.0,
        }
    }
}

impl PhysicsConfig {
    pub fn validate(&self) -> Result<()> {
        let check = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v > lo && v <= hi {
                Ok(())
            } else {
                Err(Error::Config(format!(
                    "physics.{name} = {v} must be in ({lo}, {hi}]"
                )))
            }
        };
        check("dt", self.dt, 0.0, 0.02)?;
        check("friction", self.friction, 0.0, 10.0)?;
        check("density", self.density, 0.0, 100_000.0)?;
        check("grip_force", self.grip_force, 0.0, 10_000.0)?;
        check("finger_speed", self.finger_speed, 0.0, 10.0)?;
        check("close_seconds", self.close_seconds, 0.0, 60.0)?;
        check("lift", self.lift, 0.0, 2.0)?;
        check("lift_seconds", self.lift_seconds, 0.0, 60.0)?;
        check("hold_seconds", self.hold_seconds, -1e-12, 60.0)
    }
}

/// How a trial ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Lifted and still between both fingers at the end of the hold.
    Held,
    /// The fingers closed without both touching the object.
    Missed,
    /// Touched by both fingers when closed, but slipped out or was not lifted.
    Dropped,
}

/// A physics trial's result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrialResult {
    pub success: bool,
    pub outcome: Outcome,
    /// The open hand intersected the object or the table at the start (the trial still
    /// runs: the contact solver pushes them apart, as a real hand would push).
    pub start_collision: bool,
    /// Opening between the finger pads once closed (m).
    pub closed_opening: f64,
    /// How far the object's centre of mass rose (m).
    pub lifted: f64,
    /// How far the object moved in the hand's frame between closing and the end (m).
    pub slip: f64,
}

/// An object ready for physics trials: its collision shape (the convex hull when the
/// mesh is convex, a V-HACD convex decomposition otherwise) built once.
pub struct PhysicsObject {
    object: Object,
    shape: SharedShape,
    checker: CollisionChecker,
}

impl PhysicsObject {
    pub fn new(object: &Object) -> Result<PhysicsObject> {
        let bad = |e: &str| Error::Setup(format!("{}: physics shape: {e}", object.name()));
        let vertices: Vec<Vector> = object.vertices().iter().map(bridge::vec).collect();
        let hull = SharedShape::convex_hull(&vertices).ok_or_else(|| bad("no convex hull"))?;
        let hull_volume = hull.mass_properties(1.0).mass();
        let volume = object.volume();
        // A mesh whose volume fills its hull is convex: the hull is then exact.
        let shape = if volume.is_finite() && volume > 0.0 && volume >= 0.995 * hull_volume {
            hull
        } else {
            SharedShape::convex_decomposition(&vertices, object.triangles())
        };
        Ok(PhysicsObject {
            object: object.clone(),
            shape,
            checker: CollisionChecker::new(Gripper::default()),
        })
    }

    pub fn object(&self) -> &Object {
        &self.object
    }

    /// Runs one trial: the object (resting) at `object_pose` on the table, the open hand
    /// at `gripper_pose` (gripper frame, both in the world).
    pub fn trial(
        &self,
        gripper_pose: &Pose,
        object_pose: &Pose,
        config: &PhysicsConfig,
    ) -> TrialResult {
        let in_object = object_pose.inverse() * gripper_pose;
        let start_collision = self.checker.collides_exact(&self.object, &in_object)
            || self.checker.hits_table_exact(gripper_pose);
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -9.81);
        world.integration_parameters.dt = config.dt;
        // Tolerances scaled for hand-sized objects (rapier's defaults suit ~1 m bodies).
        world.integration_parameters.length_unit = 0.1;
        world.integration_parameters.num_solver_iterations = 8;
        // Stiff contacts: at rapier's 30 Hz a 20 N squeeze sinks a 30 g finger ~2 cm into
        // the object (soft contacts scale with mass); at 1 kHz it is a fraction of a mm.
        world.integration_parameters.contact_softness = SpringCoefficients::new(1000.0, 1.0);
        world.integration_parameters.static_contact_softness = SpringCoefficients::new(2000.0, 1.0);

        let table = ColliderBuilder::cuboid(2.0, 2.0, 0.05)
            .translation(Vector::new(0.0, 0.0, TABLE_HEIGHT - 0.05))
            .friction(config.friction);
        world.insert_collider(table, None);

        let body = RigidBodyBuilder::dynamic()
            .pose(bridge::pose(object_pose))
            .can_sleep(false);
        let collider = ColliderBuilder::new(self.shape.clone())
            .density(config.density)
            .friction(config.friction);
        let (object_body, object_collider) = world.insert(body, collider);

        let gripper = self.checker.gripper();
        let boxes = gripper.boxes();
        let cuboid = |b: &nmf_core::gripper::GripperBox| {
            let h = b.half_extents;
            ColliderBuilder::cuboid(h[0], h[1], h[2]).friction(config.friction)
        };
        let palm_pose = bridge::pose(gripper_pose);
        let palm = world.insert_body(RigidBodyBuilder::kinematic_position_based().pose(palm_pose));
        world.insert_collider(
            cuboid(&boxes[0]).position(bridge::pose(&boxes[0].pose)),
            Some(palm),
        );
        // Each finger travels from the open position to the centre line.
        let travel = MAX_OPENING / 2.0;
        let factor = 10.0 * config.grip_force / config.finger_speed;
        let mut fingers = Vec::new();
        for (b, sign) in [(&boxes[1], 1.0), (&boxes[2], -1.0)] {
            let body = RigidBodyBuilder::dynamic()
                .pose(bridge::pose(&(gripper_pose * b.pose)))
                .can_sleep(false);
            let (finger, finger_collider) = world.insert(body, cuboid(b).density(1000.0));
            let limits = if sign > 0.0 {
                [-travel, 0.0]
            } else {
                [0.0, travel]
            };
            let joint = PrismaticJointBuilder::new(Vector::X)
                .local_anchor1(bridge::vector(&b.pose.translation.vector))
                .local_anchor2(Vector::ZERO)
                .limits(limits)
                .motor_model(MotorModel::ForceBased)
                .motor_velocity(-sign * config.finger_speed, factor)
                .motor_max_force(config.grip_force)
                .contacts_enabled(false);
            world.insert_impulse_joint(palm, finger, joint);
            fingers.push((finger, finger_collider));
        }

        let steps = |seconds: f64| (seconds / config.dt).round().max(1.0) as usize;
        for _ in 0..steps(config.close_seconds) {
            world.step();
        }
        let touching = |world: &PhysicsWorld| {
            fingers.iter().all(|&(_, c)| {
                world
                    .contact_pair(c, object_collider)
                    .is_some_and(|p| p.has_any_active_contact())
            })
        };
        let finger_x = |world: &PhysicsWorld, palm_pose: &Pose3| {
            fingers
                .iter()
                .map(|&(f, _)| {
                    palm_pose
                        .inverse_transform_point(world.bodies[f].translation())
                        .x
                })
                .collect::<Vec<_>>()
        };
        let xs = finger_x(&world, &palm_pose);
        let closed_opening = (xs[0] - xs[1] - gripper.boxes()[1].half_extents[0] * 2.0).max(0.0);
        let start_com = world.bodies[object_body].center_of_mass();
        let in_hand = |world: &PhysicsWorld, palm_pose: &Pose3| {
            palm_pose.inverse_transform_point(world.bodies[object_body].center_of_mass())
        };
        let held_at = in_hand(&world, &palm_pose);
        let grasped = touching(&world);

        let mut palm_now = palm_pose;
        if grasped {
            let lift_steps = steps(config.lift_seconds);
            for i in 1..=lift_steps {
                // A smooth (cosine) profile: no jerk at the start and the end of the lift.
                let s = 0.5 - 0.5 * (std::f64::consts::PI * i as f64 / lift_steps as f64).cos();
                palm_now = palm_pose;
                palm_now.translation.z += config.lift * s;
                world.bodies[palm].set_next_kinematic_position(palm_now);
                world.step();
            }
            for _ in 0..steps(config.hold_seconds) {
                world.step();
            }
        }
        let lifted = world.bodies[object_body].center_of_mass().z - start_com.z;
        let slip = (in_hand(&world, &palm_now) - held_at).length();
        let outcome = if !grasped {
            Outcome::Missed
        } else if touching(&world) && lifted >= 0.5 * config.lift {
            Outcome::Held
        } else {
            Outcome::Dropped
        };
        TrialResult {
            success: outcome == Outcome::Held,
            outcome,
            start_collision,
            closed_opening,
            lifted,
            slip,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    /// The hand pointing down (approach −z), fingers closing along world x, with its TCP
    /// at `tcp` (world).
    fn top_down(tcp: Vector3<f64>) -> Pose {
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        Translation3::from(tcp) * down * Gripper::tcp().inverse()
    }

    #[test]
    fn config_errors_name_the_key() {
        let c = PhysicsConfig {
            grip_force: f64::NAN,
            ..Default::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("physics.grip_force")
        );
        PhysicsConfig::default().validate().unwrap();
    }

    #[test]
    fn bowl_gets_a_decomposition_and_boxes_their_hull() {
        let b = PhysicsObject::new(&Object::builtin("box_a").unwrap()).unwrap();
        assert!(b.shape.as_convex_polyhedron().is_some());
        let bowl = PhysicsObject::new(&Object::builtin("bowl").unwrap()).unwrap();
        assert!(bowl.shape.as_compound().is_some());
    }

    #[test]
    fn a_box_resting_on_the_table_stays_put_untouched() {
        let object = Object::builtin("box_d").unwrap();
        let p = PhysicsObject::new(&object).unwrap();
        let rest = Translation3::new(0.0, 0.0, 0.0325) * UnitQuaternion::identity();
        // The hand far above: the fingers close on air.
        let r = p.trial(
            &top_down(Vector3::new(0.0, 0.0, 0.5)),
            &rest,
            &PhysicsConfig::default(),
        );
        assert_eq!(r.outcome, Outcome::Missed);
        assert!(r.lifted.abs() < 1e-3, "{r:?}");
        assert!(r.closed_opening < 1e-3, "{r:?}");
    }
}
