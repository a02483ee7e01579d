//! The planning scene: object on the table, open gripper, workspace bounds.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use nmf_core::check::{self, OutOfRange};
use nmf_core::gripper::KEYPOINTS;
use nmf_core::se3::random_rotation;
use nmf_core::{CollisionChecker, Gripper, Object, Pose, SdfGrid};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

/// The object placed in the world and the free-flying open gripper around it.
#[derive(Clone)]
pub struct Scene {
    object: Object,
    grid: SdfGrid,
    object_pose: Pose,
    world_to_object: Pose,
    checker: CollisionChecker,
    lo: Point3<f64>,
    hi: Point3<f64>,
}

impl Scene {
    /// `object_pose` places the object in the world (e.g. a stable pose moved to its
    /// place on the table); `bounds` limit the gripper's TCP position (world frame).
    pub fn new(
        object: Object,
        object_pose: Pose,
        gripper: Gripper,
        grid: &nmf_core::distance::GridSpec,
        bounds: [[f64; 3]; 2],
    ) -> nmf_core::Result<Scene> {
        let grid = SdfGrid::with_spec(&object, grid)?;
        Ok(Scene::with_grid(object, grid, object_pose, gripper, bounds))
    }

    /// [`Scene::new`] with the object's grid already built.
    pub fn with_grid(
        object: Object,
        grid: SdfGrid,
        object_pose: Pose,
        gripper: Gripper,
        bounds: [[f64; 3]; 2],
    ) -> Scene {
        Scene {
            object,
            grid,
            world_to_object: object_pose.inverse(),
            object_pose,
            checker: CollisionChecker::new(gripper),
            lo: Point3::from(bounds[0]),
            hi: Point3::from(bounds[1]),
        }
    }

    pub fn object(&self) -> &Object {
        &self.object
    }

    pub fn grid(&self) -> &SdfGrid {
        &self.grid
    }

    /// The object frame in the world.
    pub fn object_pose(&self) -> &Pose {
        &self.object_pose
    }

    pub fn checker(&self) -> &CollisionChecker {
        &self.checker
    }

    /// A world pose expressed in the object frame.
    pub fn to_object(&self, pose: &Pose) -> Pose {
        self.world_to_object * pose
    }

    /// Whether the TCP of the gripper at `pose` lies inside the workspace bounds.
    pub fn in_bounds(&self, pose: &Pose) -> bool {
        let tcp = pose * Point3::new(0.0, 0.0, nmf_core::gripper::TCP_Z);
        (0..3).all(|k| tcp[k] >= self.lo[k] && tcp[k] <= self.hi[k])
    }

    /// Whether the open gripper at `pose` (world frame) is inside the bounds and clear of
    /// the table and of the object. The fast sphere checks decide when they can; a
    /// possible object collision is settled by the exact check, so the answer equals the
    /// exact one.
    pub fn is_valid(&self, pose: &Pose) -> bool {
        self.in_bounds(pose) && self.is_clear(pose)
    }

    /// Whether the straight SE(3) motion between `a` and `b` (object frame; the ends
    /// taken as valid) is valid at every `spacing` metres of keypoint distance along it.
    pub fn straight_is_clear(&self, a: &Pose, b: &Pose, spacing: f64) -> bool {
        let m = (nmf_core::step_length(a, b) / spacing).ceil().max(1.0) as usize;
        (1..m).all(|s| {
            let p = nmf_core::se3::interpolate(a, b, s as f64 / m as f64);
            self.is_valid(&(self.object_pose * p))
        })
    }

    /// Whether the open gripper at `pose` (world frame) is clear of the table and the
    /// object, bounds aside.
    pub fn is_clear(&self, pose: &Pose) -> bool {
        // The table check is exact and closed-form, as cheap as its sphere version.
        !self.checker.hits_table_exact(pose)
            && !self
                .checker
                .collides(&self.object, &self.grid, &(self.world_to_object * pose))
    }

    /// How far (m), up to `need`, any point of the open gripper at `pose` (world frame)
    /// may move with [`Scene::is_clear`] still clearing it (by the table's exact test,
    /// and by the object's bounding box alone); 0 or less where that does not show it.
    pub fn clearance(&self, pose: &Pose, need: f64) -> f64 {
        let table = self.checker.table_clearance(pose).min(need);
        self.checker
            .box_clearance(&self.grid, &(self.world_to_object * pose), table)
    }

    /// The largest keypoint distance between two poses of the space: the diagonal of the
    /// TCP bounds plus twice the farthest keypoint's distance from the TCP (a half turn).
    pub fn extent(&self) -> f64 {
        let tcp = Vector3::new(0.0, 0.0, nmf_core::gripper::TCP_Z);
        let reach = KEYPOINTS
            .iter()
            .map(|k| (Vector3::from(*k) - tcp).norm())
            .fold(0.0, f64::max);
        (self.hi - self.lo).norm() + 2.0 * reach
    }

    /// A uniformly random pose: TCP uniform in the bounds, uniform rotation.
    pub fn random_pose<R: Rng + ?Sized>(&self, rng: &mut R) -> Pose {
        let rot = random_rotation(rng);
        let tcp = Vector3::new(
            rng.random_range(self.lo.x..=self.hi.x),
            rng.random_range(self.lo.y..=self.hi.y),
            rng.random_range(self.lo.z..=self.hi.z),
        );
        Isometry3::from_parts(Translation3::from(tcp), rot) * Gripper::tcp().inverse()
    }
}

/// How starts are drawn around a goal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct StartConfig {
    /// Range of the start TCP's distance from the goal's TCP (m).
    pub translation: [f64; 2],
    /// Largest rotation of the start about the TCP away from the goal's orientation (rad).
    pub rotation: f64,
    /// Draws of a valid start before the attempt gives up.
    pub attempts: usize,
    /// Goals nearest the start (mean keypoint distance) that each attempt plans to; the
    /// shortest plan that densifies is kept, so every label is a path length to the
    /// nearest goal. 1 is the paper's: one plan, to the goal the start was drawn around,
    /// which labels nearby poses with lengths to different goals (see BENCHMARKS.md).
    #[serde(default = "one_goal")]
    pub goals: usize,
}

impl StartConfig {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), OutOfRange> {
        let [lo, hi] = self.translation;
        check::holds(
            lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo <= hi && hi <= 2.0,
            "start.translation",
            self.translation,
            "[min, max] with 0 <= min <= max <= 2",
        )?;
        check::real(
            "start.rotation",
            self.rotation,
            |v| (0.0..=std::f64::consts::PI).contains(&v),
            "0 ..= pi",
        )?;
        check::count("start.attempts", self.attempts, 1, 1_000_000)?;
        check::count("start.goals", self.goals, 1, 1000)
    }
}

fn one_goal() -> usize {
    1
}

impl Default for StartConfig {
    fn default() -> Self {
        StartConfig {
            translation: [0.05, 0.3],
            rotation: std::f64::consts::FRAC_PI_2,
            attempts: 100,
            goals: 4,
        }
    }
}

/// "A gripper pose sampled with respect to one of the goal poses": the goal's TCP moved
/// in a uniformly random direction by a distance in `translation`, turned about a random
/// axis through the TCP by up to `rotation`; the first such pose that is valid (clear,
/// above the table, in bounds), or `None` after `attempts` draws.
pub fn sample_start<R: Rng + ?Sized>(
    goal: &Pose,
    scene: &Scene,
    config: &StartConfig,
    rng: &mut R,
) -> Option<Pose> {
    let tcp = goal * Gripper::tcp();
    for _ in 0..config.attempts {
        let dir = loop {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let n = v.norm();
            if n > 1e-3 && n <= 1.0 {
                break v / n;
            }
        };
        let dist = rng.random_range(config.translation[0]..=config.translation[1]);
        let axis = nalgebra::Unit::new_normalize(random_rotation(rng) * Vector3::z());
        let angle = rng.random_range(0.0..=config.rotation);
        let moved =
            Translation3::from(dir * dist) * tcp * UnitQuaternion::from_axis_angle(&axis, angle);
        let start = moved * Gripper::tcp().inverse();
        if scene.is_valid(&start) {
            return Some(start);
        }
    }
    None
}
