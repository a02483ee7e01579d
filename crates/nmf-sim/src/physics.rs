//! The physics grasp trial (rapier3d): the object resting on the table; the open Franka
//! hand follows its approach into the grasp — pushing, sliding or tipping whatever it meets
//! on the way —, the fingers close with a force limit, the hand lifts and holds. The trial
//! ends in one [`Outcome`]: held, or the first thing that went wrong.
//!
//! The hand is the exact box model of [`Gripper`]: the palm a kinematic body moved along
//! the approach and the lift, each finger a dynamic body on a prismatic joint whose motor
//! closes it at a set speed and pushes with at most `grip_force` — the hand's own force
//! limit, not a position servo, so a finger stops where the object stops it. The arm's
//! collision spheres that pass near the object ride along as kinematic balls, so an elbow
//! that sweeps the object moves it too.

use nalgebra::{Point3, Translation3, Vector3};
use nmf_core::bridge;
use nmf_core::gripper::MAX_OPENING;
use nmf_core::se3::rotation_angle;
use nmf_core::{CollisionChecker, Gripper, Object, Pose, TABLE_HEIGHT};
use rapier3d_f64::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// How a physics trial runs and is judged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsConfig {
    /// The physics grasp trial (rapier3d; also `nmf grasps --physics`): the object resting on
    /// the table, the open hand (and the arm's spheres near the object) following the reach in
    /// physics, then closing, lifting and holding. Time step (s): 1/240, PyBullet's and Isaac
    /// Gym's examples'.
    pub dt: f64,
    /// Coulomb friction coefficient of every contact (finger pads, object, table): the
    /// coefficient the grasp sampler's friction cones assume (grasps.friction).
    pub friction: f64,
    /// Object density (kg/m³): water, a filled carton or bottle; the load case, in which a grasp
    /// far from the centre of mass must resist a torque (box_a weighs 0.3 kg, box_b 0.47 kg).
    pub density: f64,
    /// Most force (N) each finger pushes with when closing: a grasp that does not crush a box
    /// (the Franka hand holds up to 70 N continuously; franka_gripper's Grasp action: 0-70 N).
    pub grip_force: f64,
    /// Closing speed of each finger (m/s; the Franka hand's maximum is 0.1).
    pub finger_speed: f64,
    /// Time (s) the fingers get to close.
    pub close_seconds: f64,
    /// The hand then lifts this far (m) ...
    pub lift: f64,
    /// ... over this time (s) ...
    pub lift_seconds: f64,
    /// ... and holds for this time (s).
    pub hold_seconds: f64,
    /// The hand comes in from the pre-grasp (trial.pregrasp back along its approach axis) at
    /// this speed (m/s): the set-point of a grasp trial's reach moves along that line at it
    /// (while the hand keeps within 1 cm and 10 deg of it), and `nmf grasps --physics` moves
    /// the hand straight in at it.
    pub approach_speed: f64,
    /// Held: the object's lowest point rose at least half the lift, both fingers still touch it,
    /// and between closing and the end of the hold it moved less than this (m, its centre of
    /// mass) ...
    pub tolerance_translation: f64,
    /// ... and turned less than this (degrees) in the hand's frame. The same bounds before the
    /// fingers close: beyond them the object was knocked.
    pub tolerance_rotation_deg: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        PhysicsConfig {
            dt: 1.0 / 240.0,
            friction: 0.5,
            density: 1000.0,
            grip_force: 20.0,
            finger_speed: 0.05,
            close_seconds: 1.0,
            lift: 0.15,
            lift_seconds: 1.5,
            hold_seconds: 2.0,
            approach_speed: 0.05,
            tolerance_translation: 0.01,
            tolerance_rotation_deg: 10.0,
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
        check("hold_seconds", self.hold_seconds, -1e-12, 60.0)?;
        check("approach_speed", self.approach_speed, 0.0, 10.0)?;
        check(
            "tolerance_translation",
            self.tolerance_translation,
            0.0,
            1.0,
        )?;
        check(
            "tolerance_rotation_deg",
            self.tolerance_rotation_deg,
            0.0,
            180.0,
        )
    }
}

/// How a trial ended: held, or the first thing that went wrong.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Rose with the hand (its lowest point too) and moved less than the tolerance in the
    /// hand from closing to the end of the hold, untouched before the fingers closed.
    Held,
    /// The hand or the arm moved it more than the tolerance before the fingers closed
    /// (however the trial went on).
    Knocked,
    /// The fingers closed without both touching the object.
    Missed,
    /// Touched by both fingers when closed, but not carried up: it fell out, or its lowest
    /// point stayed down (a slab pivoting about its far end).
    Dropped,
    /// Carried up, but it moved in the hand beyond the tolerance (turned or slid).
    Slipped,
}

impl Outcome {
    /// Every outcome, in the order tables list them.
    pub const ALL: [Outcome; 5] = [
        Outcome::Held,
        Outcome::Knocked,
        Outcome::Missed,
        Outcome::Dropped,
        Outcome::Slipped,
    ];

    /// The outcome's name as in the JSON files.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Held => "held",
            Outcome::Knocked => "knocked",
            Outcome::Missed => "missed",
            Outcome::Dropped => "dropped",
            Outcome::Slipped => "slipped",
        }
    }
}

/// One of the arm's collision spheres along an approach.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmSphere {
    pub radius: f64,
    /// Its centre (world) at each waypoint of the approach.
    pub centres: Vec<Point3<f64>>,
}

/// The hand's way into a grasp: its poses over time and the arm spheres moving with it.
/// The trial interpolates both at the physics step (linearly, the rotation by slerp).
#[derive(Clone, Debug, PartialEq)]
pub struct Approach {
    times: Vec<f64>,
    hand: Vec<Pose>,
    arm: Vec<ArmSphere>,
}

impl Approach {
    /// Waypoints at `times` (s, from 0, increasing), the hand (gripper frame, world) at
    /// each — the last is where the fingers close — and the arm spheres, each with one
    /// centre per waypoint.
    pub fn new(times: Vec<f64>, hand: Vec<Pose>, arm: Vec<ArmSphere>) -> Result<Approach> {
        let bad = |m: String| Err(Error::Setup(format!("approach: {m}")));
        if hand.is_empty() || times.len() != hand.len() {
            return bad(format!(
                "{} times for {} hand poses (at least one of each, as many times as poses)",
                times.len(),
                hand.len()
            ));
        }
        if times[0] != 0.0 || times.windows(2).any(|w| !(w[1] > w[0] && w[1].is_finite())) {
            return bad("the times must start at 0 and increase".into());
        }
        if let Some(s) = arm
            .iter()
            .find(|s| s.centres.len() != hand.len() || !(s.radius > 0.0 && s.radius.is_finite()))
        {
            return bad(format!(
                "an arm sphere of radius {} with {} centres for {} waypoints",
                s.radius,
                s.centres.len(),
                hand.len()
            ));
        }
        Ok(Approach { times, hand, arm })
    }

    /// The hand placed at the grasp with no motion before the fingers close.
    pub fn at(grasp: &Pose) -> Approach {
        Approach {
            times: vec![0.0],
            hand: vec![*grasp],
            arm: Vec::new(),
        }
    }

    /// The hand from `distance` back along its approach axis (+z of the gripper frame)
    /// straight into the grasp at `speed` (m/s), with no arm.
    pub fn straight(grasp: &Pose, distance: f64, speed: f64) -> Approach {
        if !(distance > 0.0 && speed > 0.0) {
            return Approach::at(grasp);
        }
        Approach {
            times: vec![0.0, distance / speed],
            hand: vec![grasp * Translation3::new(0.0, 0.0, -distance), *grasp],
            arm: Vec::new(),
        }
    }

    /// The same approach moved rigidly by `delta` (world frame): hand and arm alike.
    pub fn moved(&self, delta: &Pose) -> Approach {
        Approach {
            times: self.times.clone(),
            hand: self.hand.iter().map(|h| delta * h).collect(),
            arm: self
                .arm
                .iter()
                .map(|s| ArmSphere {
                    radius: s.radius,
                    centres: s.centres.iter().map(|c| delta * c).collect(),
                })
                .collect(),
        }
    }

    /// Seconds from the first waypoint to the last.
    pub fn duration(&self) -> f64 {
        *self.times.last().expect("an approach has a waypoint")
    }

    /// Where the fingers close (the last hand pose).
    pub fn grasp(&self) -> &Pose {
        self.hand.last().expect("an approach has a waypoint")
    }

    pub fn arm(&self) -> &[ArmSphere] {
        &self.arm
    }

    /// The segment holding time `t` and the fraction of the way through it; `cursor`
    /// only moves forward, as the trial's time does.
    fn segment(&self, t: f64, cursor: &mut usize) -> (usize, f64) {
        let last = self.times.len() - 1;
        while *cursor < last && self.times[*cursor + 1] <= t {
            *cursor += 1;
        }
        if *cursor == last {
            return (last, 0.0);
        }
        let (a, b) = (self.times[*cursor], self.times[*cursor + 1]);
        (*cursor, ((t - a) / (b - a)).clamp(0.0, 1.0))
    }

    fn hand_at(&self, k: usize, s: f64) -> Pose {
        let a = &self.hand[k];
        let Some(b) = self.hand.get(k + 1).filter(|_| s > 0.0) else {
            return *a;
        };
        let t = a.translation.vector.lerp(&b.translation.vector, s);
        let r = a
            .rotation
            .try_slerp(&b.rotation, s, 1e-12)
            .unwrap_or_else(|| a.rotation.nlerp(&b.rotation, s));
        Pose::from_parts(Translation3::from(t), r)
    }

    fn arm_at(&self, sphere: usize, k: usize, s: f64) -> Point3<f64> {
        let c = &self.arm[sphere].centres;
        match c.get(k + 1) {
            Some(b) if s > 0.0 => c[k] + (b - c[k]) * s,
            _ => c[k],
        }
    }
}

/// What touches the object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Part {
    /// The palm or a finger.
    Hand,
    /// One of the arm's spheres.
    Arm,
}

/// A first touch on the approach: seconds into it, and by what.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Contact {
    pub seconds: f64,
    pub part: Part,
}

/// A physics trial's result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrialResult {
    pub success: bool,
    pub outcome: Outcome,
    /// The object moved more than the tolerance before the fingers closed.
    pub knocked: bool,
    /// The object ended risen with the hand and steady in it, knocked before or not (a
    /// knocked trial fails however it ends; this says whether it would have held).
    pub carried: bool,
    /// How far the object's centre of mass moved (m) and how much it turned (degrees)
    /// between the start and the moment the fingers began to close.
    pub moved_before_close: f64,
    pub turned_before_close_deg: f64,
    /// When the hand or the arm first touched the object on the approach; none if nothing
    /// did before the fingers closed.
    pub first_contact: Option<Contact>,
    /// The open hand at the grasp pose intersects the object as placed, or the table
    /// (exact check): the path ended where the object is.
    pub grasp_collision: bool,
    /// Opening between the finger pads once closed (m).
    pub closed_opening: f64,
    /// How far the object's lowest point rose (m).
    pub lifted: f64,
    /// How far the object's centre of mass moved (m) and how much it turned (degrees) in
    /// the hand's frame between closing and the end of the hold.
    pub slip: f64,
    pub slip_deg: f64,
}

/// An object ready for physics trials: its collision shape (the convex hull when the
/// mesh is convex, a V-HACD convex decomposition otherwise) built once.
pub struct PhysicsObject {
    object: Object,
    shape: SharedShape,
    /// Massless pieces inside `shape` that spread its large faces' contacts (see
    /// [`face_supports`]).
    supports: Vec<SharedShape>,
    checker: CollisionChecker,
}

/// Massless colliders that spread the contact of each large flat face of `shape` over
/// the face. parry's contact manifolds take at most 4 vertices of a face — the first 4 of
/// its polygon —, so a cylinder's many-sided cap rests on a sliver at one side of it: the
/// object rocks on the sliver and walks across the table untouched. For each convex
/// piece with a face those 4 vertices cover less than two thirds of, one support: the hull
/// of the piece's centre and of a large quad inscribed in each such face. It lies inside
/// the piece (the shape is unchanged) and gives those faces well-spread corners.
fn face_supports(shape: &SharedShape) -> Vec<SharedShape> {
    let pieces: Vec<(Pose3, &ConvexPolyhedron)> = match shape.as_compound() {
        Some(c) => c
            .shapes()
            .iter()
            .filter_map(|(pose, s)| s.as_convex_polyhedron().map(|p| (*pose, p)))
            .collect(),
        None => shape
            .as_convex_polyhedron()
            .map(|p| vec![(Pose3::IDENTITY, p)])
            .unwrap_or_default(),
    };
    let mut out = Vec::new();
    for (pose, piece) in pieces {
        let points = piece.points();
        let mut corners = Vec::new();
        for face in piece.faces() {
            let first = face.first_vertex_or_edge as usize;
            let n = face.num_vertices_or_edges as usize;
            if n <= 4 {
                continue;
            }
            let polygon: Vec<Vector> = piece.vertices_adj_to_face()[first..first + n]
                .iter()
                .map(|&v| points[v as usize])
                .collect();
            let contact = polygon_area(&polygon[..4], face.normal);
            if contact < 2.0 / 3.0 * polygon_area(&polygon, face.normal) {
                corners.extend(inscribed_quad(&polygon, face.normal));
            }
        }
        if corners.is_empty() {
            continue;
        }
        corners.push(points.iter().copied().sum::<Vector>() / points.len() as Real);
        for c in &mut corners {
            *c = pose.transform_point(*c);
        }
        out.extend(SharedShape::convex_hull(&corners));
    }
    out
}

/// The area of a convex polygon (vertices in order around `normal`).
fn polygon_area(polygon: &[Vector], normal: Vector) -> Real {
    let a = polygon[0];
    let twice: Real = polygon
        .windows(2)
        .skip(1)
        .map(|w| (w[0] - a).cross(w[1] - a).dot(normal))
        .sum();
    twice.abs() / 2.0
}

/// A large quadrilateral on a convex polygon's vertices (normal `normal`): its diameter
/// and, on each side of it, the vertex farthest from it.
fn inscribed_quad(polygon: &[Vector], normal: Vector) -> [Vector; 4] {
    let mut diameter = (0, 1, -1.0);
    for i in 0..polygon.len() {
        for j in i + 1..polygon.len() {
            let d = (polygon[i] - polygon[j]).length_squared();
            if d > diameter.2 {
                diameter = (i, j, d);
            }
        }
    }
    let (a, b) = (polygon[diameter.0], polygon[diameter.1]);
    // Signed distance from the chord a-b within the face's plane.
    let side = normal.cross(b - a);
    let farthest = |sign: Real| {
        polygon
            .iter()
            .copied()
            .max_by(|p, q| (sign * side.dot(*p - a)).total_cmp(&(sign * side.dot(*q - a))))
            .expect("a face has vertices")
    };
    [a, farthest(1.0), b, farthest(-1.0)]
}

/// The bodies of one trial's world.
struct Scene {
    world: PhysicsWorld,
    object: RigidBodyHandle,
    object_collider: ColliderHandle,
    palm: RigidBodyHandle,
    palm_collider: ColliderHandle,
    /// Finger bodies, their colliders, their joints, and each one's closing sign.
    fingers: Vec<(RigidBodyHandle, ColliderHandle, ImpulseJointHandle, f64)>,
    arm: Vec<RigidBodyHandle>,
    arm_colliders: Vec<ColliderHandle>,
}

impl Scene {
    /// Both fingers touch the object.
    fn grasping(&self) -> bool {
        self.fingers.iter().all(|&(_, c, _, _)| {
            self.world
                .contact_pair(c, self.object_collider)
                .is_some_and(|p| p.has_any_active_contact())
        })
    }

    /// What touches the object, if anything but the table does: the hand before the arm.
    fn touching(&self) -> Option<Part> {
        let touches = |c: ColliderHandle| {
            self.world
                .contact_pair(c, self.object_collider)
                .is_some_and(|p| p.has_any_active_contact())
        };
        if std::iter::once(self.palm_collider)
            .chain(self.fingers.iter().map(|f| f.1))
            .any(touches)
        {
            Some(Part::Hand)
        } else if self.arm_colliders.iter().copied().any(touches) {
            Some(Part::Arm)
        } else {
            None
        }
    }

    /// Drives every finger's motor: toward closed with `force` at most, or held open.
    fn drive_fingers(&mut self, close: bool, speed: f64, force: f64) {
        for &(_, _, joint, sign) in &self.fingers {
            let j = self
                .world
                .impulse_joints
                .get_mut(joint, true)
                .expect("the finger's joint exists");
            let v = if close { -sign * speed } else { sign * speed };
            j.data
                .set_motor_velocity(JointAxis::LinX, v, 10.0 * force / speed)
                .set_motor_max_force(JointAxis::LinX, force);
        }
    }

    fn object_pose(&self) -> Pose {
        bridge::isometry(self.world.bodies[self.object].position())
    }

    /// Couples the fingers as the Franka hand's one motor and symmetric linkage do: a
    /// stiff spring-damper on their common-mode offset from the hand's centre line, so
    /// they stay symmetric while the motors' force limit bounds the squeeze. (Two
    /// independent force-limited fingers are in neutral balance once both press on the
    /// object, and the pair with the object between them drifts across the hand.)
    fn couple_fingers(&mut self, hand: &Pose) {
        const STIFFNESS: f64 = 2000.0; // N/m: 0.01 mm of offset per 20 mN of imbalance
        const DAMPING: f64 = 5.0; // N·s/m: stable at the 1/240 s step for a 30 g finger
        let axis = hand.rotation * Vector3::x();
        let palm_v = bridge::point(self.world.bodies[self.palm].linvel()).coords;
        let (mut offset, mut speed) = (0.0, 0.0);
        for &(f, _, _, _) in &self.fingers {
            let b = &self.world.bodies[f];
            let p = bridge::point(b.translation()) - hand.translation.vector;
            offset += axis.dot(&p.coords) / 2.0;
            speed += axis.dot(&(bridge::point(b.linvel()).coords - palm_v)) / 2.0;
        }
        let force = bridge::vector(&(axis * -(STIFFNESS * offset + DAMPING * speed)));
        for &(f, _, _, _) in &self.fingers {
            let b = &mut self.world.bodies[f];
            b.reset_forces(true);
            b.add_force(force, true);
        }
    }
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
            supports: face_supports(&shape),
            shape,
            checker: CollisionChecker::new(Gripper::default()),
        })
    }

    pub fn object(&self) -> &Object {
        &self.object
    }

    /// The object's lowest point (world z) at `pose`.
    fn lowest(&self, pose: &Pose) -> f64 {
        self.object
            .vertices()
            .iter()
            .map(|v| (pose * v).z)
            .fold(f64::INFINITY, f64::min)
    }

    fn scene(
        &self,
        approach: &Approach,
        object_pose: &Pose,
        belt: &Vector3<f64>,
        config: &PhysicsConfig,
    ) -> Scene {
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

        // The table, or a conveyor belt moving with it: its top carries the object by
        // friction at the belt's velocity (the object starts at that velocity too).
        let table = ColliderBuilder::cuboid(2.0, 2.0, 0.05)
            .translation(Vector::new(0.0, 0.0, TABLE_HEIGHT - 0.05))
            .friction(config.friction);
        if *belt == Vector3::zeros() {
            world.insert_collider(table, None);
        } else {
            let body = world.insert_body(
                RigidBodyBuilder::kinematic_velocity_based().linvel(bridge::vector(belt)),
            );
            world.insert_collider(table, Some(body));
        }

        let body = RigidBodyBuilder::dynamic()
            .pose(bridge::pose(object_pose))
            .linvel(bridge::vector(belt))
            .can_sleep(false);
        let collider = ColliderBuilder::new(self.shape.clone())
            .density(config.density)
            .friction(config.friction);
        let (object, object_collider) = world.insert(body, collider);
        for support in &self.supports {
            let c = ColliderBuilder::new(support.clone())
                .density(0.0)
                .friction(config.friction);
            world.insert_collider(c, Some(object));
        }

        let start = approach.hand[0];
        let gripper = self.checker.gripper();
        let boxes = gripper.boxes();
        let cuboid = |b: &nmf_core::gripper::GripperBox| {
            let h = b.half_extents;
            ColliderBuilder::cuboid(h[0], h[1], h[2]).friction(config.friction)
        };
        let palm = world
            .insert_body(RigidBodyBuilder::kinematic_position_based().pose(bridge::pose(&start)));
        let palm_collider = world.insert_collider(
            cuboid(&boxes[0]).position(bridge::pose(&boxes[0].pose)),
            Some(palm),
        );
        // Each finger travels from the open position to the centre line.
        let travel = MAX_OPENING / 2.0;
        let mut fingers = Vec::new();
        for (b, sign) in [(&boxes[1], 1.0), (&boxes[2], -1.0)] {
            let body = RigidBodyBuilder::dynamic()
                .pose(bridge::pose(&(start * b.pose)))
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
                .contacts_enabled(false);
            let joint = world.insert_impulse_joint(palm, finger, joint);
            fingers.push((finger, finger_collider, joint, sign));
        }
        let (arm, arm_colliders) = approach
            .arm
            .iter()
            .map(|s| {
                let body = RigidBodyBuilder::kinematic_position_based()
                    .translation(bridge::vec(&s.centres[0]));
                world.insert(
                    body,
                    ColliderBuilder::ball(s.radius).friction(config.friction),
                )
            })
            .unzip();
        Scene {
            world,
            object,
            object_collider,
            palm,
            palm_collider,
            fingers,
            arm,
            arm_colliders,
        }
    }

    /// Runs one trial: the object (resting) at `object_pose` on the table, the open hand
    /// following `approach` into the grasp, then closing, lifting and holding.
    pub fn trial(
        &self,
        approach: &Approach,
        object_pose: &Pose,
        config: &PhysicsConfig,
    ) -> TrialResult {
        self.trial_on_belt(approach, object_pose, &Vector3::zeros(), config)
    }

    /// The trial of grasp `grasp` (gripper pose in the object frame) with the object
    /// resting at `rest`, the hand coming straight in along its approach axis from
    /// `pregrasp` back at `config.approach_speed`: whether the grasp itself works, the
    /// test of `nmf grasps --physics`, of the oracle's grasps and of the anchors.
    pub fn straight_trial(
        &self,
        grasp: &Pose,
        rest: &Pose,
        pregrasp: f64,
        config: &PhysicsConfig,
    ) -> TrialResult {
        let approach = Approach::straight(&(rest * grasp), pregrasp, config.approach_speed);
        self.trial(&approach, rest, config)
    }

    /// [`PhysicsObject::trial`] with the object on a conveyor belt moving at `belt` (m/s,
    /// world, in the table's plane; zero: the table): the object starts at `object_pose`
    /// moving with the belt; knocked means moved against the belt's motion. From the
    /// moment the fingers start to close the hand (and the arm with it) keeps the belt's
    /// velocity — closing, lifting and holding as a controller tracking the object would —,
    /// so a hold is judged in the moving hand.
    pub fn trial_on_belt(
        &self,
        approach: &Approach,
        object_pose: &Pose,
        belt: &Vector3<f64>,
        config: &PhysicsConfig,
    ) -> TrialResult {
        let grasp = *approach.grasp();
        // The belt's carry from the start to the moment the fingers start to close.
        let carried = Translation3::from(belt * approach.duration());
        let grasp_collision = self
            .checker
            .collides_exact(&self.object, &((carried * object_pose).inverse() * grasp))
            || self.checker.hits_table_exact(&grasp);
        let mut scene = self.scene(approach, object_pose, belt, config);
        let steps = |seconds: f64| (seconds / config.dt).round().max(1.0) as usize;
        // The fingers are held open through the approach: the Franka hand's spindle drive
        // is not backdriven by a push on a finger.
        scene.drive_fingers(false, config.finger_speed, 10.0 * config.grip_force);
        let start = scene.object_pose();
        let start_lowest = self.lowest(&start);
        let mut first_contact = None;
        if approach.duration() > 0.0 {
            let mut cursor = 0;
            let n = (approach.duration() / config.dt).ceil() as usize;
            for i in 1..=n {
                let t = (i as f64 * config.dt).min(approach.duration());
                let (k, s) = approach.segment(t, &mut cursor);
                let hand = approach.hand_at(k, s);
                scene.world.bodies[scene.palm].set_next_kinematic_position(bridge::pose(&hand));
                for (j, &b) in scene.arm.iter().enumerate() {
                    let c = approach.arm_at(j, k, s);
                    scene.world.bodies[b]
                        .set_next_kinematic_position(Pose3::from_translation(bridge::vec(&c)));
                }
                scene.couple_fingers(&hand);
                scene.world.step();
                if first_contact.is_none() {
                    first_contact = scene.touching().map(|part| Contact { seconds: t, part });
                }
            }
        }
        let before_close = scene.object_pose();
        let expected = carried * start;
        let moved_before_close =
            (before_close.translation.vector - expected.translation.vector).norm();
        let turned_before_close_deg =
            rotation_angle(&before_close.rotation, &start.rotation).to_degrees();
        let knocked = moved_before_close > config.tolerance_translation
            || turned_before_close_deg > config.tolerance_rotation_deg;

        // The hand and the arm from the close on: carried `belt · s` from where they were
        // after `s` seconds, and `up` higher.
        let arm_rest: Vec<Point3<f64>> = approach
            .arm
            .iter()
            .map(|a| *a.centres.last().expect("one centre a waypoint"))
            .collect();
        let mut since_close = 0.0;
        let move_hand = |scene: &mut Scene, up: f64, since_close: f64| {
            let shift = belt * since_close + Vector3::new(0.0, 0.0, up);
            let hand = Translation3::from(shift) * grasp;
            scene.world.bodies[scene.palm].set_next_kinematic_position(bridge::pose(&hand));
            for (j, &b) in scene.arm.iter().enumerate() {
                scene.world.bodies[b].set_next_kinematic_position(Pose3::from_translation(
                    bridge::vec(&(arm_rest[j] + shift)),
                ));
            }
            scene.couple_fingers(&hand);
            scene.world.step();
            hand
        };
        scene.drive_fingers(true, config.finger_speed, config.grip_force);
        let mut hand = grasp;
        for _ in 0..steps(config.close_seconds) {
            since_close += config.dt;
            hand = move_hand(&mut scene, 0.0, since_close);
        }
        let palm_pose = bridge::pose(&hand);
        let xs: Vec<f64> = scene
            .fingers
            .iter()
            .map(|&(f, _, _, _)| {
                palm_pose
                    .inverse_transform_point(scene.world.bodies[f].translation())
                    .x
            })
            .collect();
        let finger_width = self.checker.gripper().boxes()[1].half_extents[0] * 2.0;
        let closed_opening = (xs[0] - xs[1] - finger_width).max(0.0);
        let grasped = scene.grasping();
        let in_hand = |scene: &Scene, hand: &Pose| hand.inverse() * scene.object_pose();
        let held_at = in_hand(&scene, &hand);

        if grasped {
            let lift_steps = steps(config.lift_seconds);
            for i in 1..=lift_steps {
                // A smooth (cosine) profile: no jerk at the start and the end of the lift.
                let s = 0.5 - 0.5 * (std::f64::consts::PI * i as f64 / lift_steps as f64).cos();
                since_close += config.dt;
                hand = move_hand(&mut scene, config.lift * s, since_close);
            }
            for _ in 0..steps(config.hold_seconds) {
                since_close += config.dt;
                hand = move_hand(&mut scene, config.lift, since_close);
            }
        }
        let end = scene.object_pose();
        let lifted = self.lowest(&end) - start_lowest;
        let moved = in_hand(&scene, &hand);
        let slip = (moved.translation.vector - held_at.translation.vector).norm();
        let slip_deg = rotation_angle(&moved.rotation, &held_at.rotation).to_degrees();
        let risen = grasped && scene.grasping() && lifted >= 0.5 * config.lift;
        let steady =
            slip <= config.tolerance_translation && slip_deg <= config.tolerance_rotation_deg;
        let carried = risen && steady;
        // A knock fails the trial even when the object is carried all the same: the grasp
        // then closed on an object no longer where it was aimed at, and holding it was luck.
        let outcome = if knocked {
            Outcome::Knocked
        } else if carried {
            Outcome::Held
        } else if !grasped {
            Outcome::Missed
        } else if !risen {
            Outcome::Dropped
        } else {
            Outcome::Slipped
        };
        TrialResult {
            success: outcome == Outcome::Held,
            outcome,
            knocked,
            carried,
            moved_before_close,
            turned_before_close_deg,
            first_contact,
            grasp_collision,
            closed_opening,
            lifted,
            slip,
            slip_deg,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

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
    fn approaches_interpolate_and_move_rigidly() {
        let g = top_down(Vector3::new(0.5, 0.0, 0.1));
        let a = Approach::straight(&g, 0.08, 0.04);
        assert!((a.duration() - 2.0).abs() < 1e-12);
        let mut cursor = 0;
        let (k, s) = a.segment(1.0, &mut cursor);
        let mid = a.hand_at(k, s);
        // Halfway: 4 cm short of the grasp along the approach axis (world −z here).
        let d = mid.translation.vector - g.translation.vector;
        assert!((d - Vector3::new(0.0, 0.0, 0.04)).norm() < 1e-9, "{d}");
        let (k, s) = a.segment(5.0, &mut cursor);
        assert_eq!(a.hand_at(k, s), g);
        let shift = Pose::from_parts(
            Translation3::new(0.0, 0.003, 0.0),
            UnitQuaternion::identity(),
        );
        assert!((a.moved(&shift).grasp().translation.y - 0.003).abs() < 1e-12);
        assert!(Approach::new(vec![0.0, 0.0], vec![g, g], Vec::new()).is_err());
        let sphere = ArmSphere {
            radius: 0.05,
            centres: vec![Point3::origin()],
        };
        assert!(Approach::new(vec![0.0, 1.0], vec![g, g], vec![sphere]).is_err());
    }

    #[test]
    fn a_box_resting_on_the_table_stays_put_untouched() {
        let object = Object::builtin("box_d").unwrap();
        let p = PhysicsObject::new(&object).unwrap();
        let rest = Translation3::new(0.0, 0.0, 0.0325) * UnitQuaternion::identity();
        // The hand far above: the fingers close on air.
        let r = p.trial(
            &Approach::straight(&top_down(Vector3::new(0.0, 0.0, 0.5)), 0.08, 0.05),
            &rest,
            &PhysicsConfig::default(),
        );
        assert_eq!(r.outcome, Outcome::Missed);
        assert!(!r.knocked && r.first_contact.is_none(), "{r:?}");
        assert!(r.lifted.abs() < 1e-3, "{r:?}");
        assert!(r.closed_opening < 1e-3, "{r:?}");
    }

    #[test]
    fn a_cylinder_resting_on_its_cap_stays_put_untouched() {
        // cylinder-041 of `nmf objects family --seed 1`: with only parry's 4-vertex contact
        // its 48-sided cap rests on a sliver at one side and the cylinder walks.
        let shape = nmf_core::object::family::Shape::Cylinder {
            radius: 0.0229,
            height: 0.0495,
        };
        let p = PhysicsObject::new(&shape.object("cylinder").unwrap()).unwrap();
        assert!(p.shape.as_convex_polyhedron().is_some());
        assert_eq!(p.supports.len(), 1, "one for both caps");
        let config = PhysicsConfig::default();
        for (i, turn) in [0.0, 0.7, 2.0].into_iter().enumerate() {
            let rest = Translation3::new(0.1 * i as f64, 0.0, 0.0495 / 2.0)
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn);
            // Six seconds with the hand far above.
            let hand = top_down(Vector3::new(0.0, 0.0, 0.5));
            let r = p.trial(&Approach::straight(&hand, 0.3, 0.05), &rest, &config);
            assert!(r.moved_before_close < 1e-3, "{turn}: {r:?}");
            assert_eq!(r.outcome, Outcome::Missed, "{turn}: {r:?}");
        }
        // A box's faces are quads: nothing to add.
        for name in ["box_a", "box_b", "box_c", "box_d"] {
            let b = PhysicsObject::new(&Object::builtin(name).unwrap()).unwrap();
            assert!(b.supports.is_empty(), "{name}");
        }
        let bowl = PhysicsObject::new(&Object::builtin("bowl").unwrap()).unwrap();
        assert!(!bowl.supports.is_empty());
    }
}
