//! Gripper collision checks against an object and the table, each in two forms:
//! **exact** (parry3d boxes against the mesh; for labels and validation) and **fast**
//! (the gripper's spheres against an [`SdfGrid`]; for planning). The fast checks are
//! conservative: they never report "free" where the exact check reports a collision.
//! Touching counts as a collision in both.

use nalgebra::{Point3, Vector3};
use parry3d_f64::bounding_volume::BoundingVolume;
use parry3d_f64::math::Pose3;
use parry3d_f64::query;
use parry3d_f64::shape::{Cuboid, Shape, TriMesh};

use crate::gripper::Sphere;
use crate::{Gripper, Object, Pose, SdfGrid, bridge};

/// Height of the table top in the world frame (m); the table fills z ≤ 0.
pub const TABLE_HEIGHT: f64 = 0.0;

/// A margin (m) at or below which a clearance certifies nothing: far above the rounding
/// of the transforms, so that a pose a clearance covers is one the checks clear.
pub const CLEARANCE_MARGIN: f64 = 1e-9;

/// The share of a motion that a clearance `margin` (m) covers when the bodies it is
/// measured for move at most `rate` (m over the whole motion, each part of it in
/// proportion): 0 for none. The checks clear every pose within that share.
pub fn share(margin: f64, rate: f64) -> f64 {
    if margin > CLEARANCE_MARGIN {
        (margin - CLEARANCE_MARGIN) / rate
    } else {
        0.0
    }
}

/// A separation (m) past which a box's own face planes settle a triangle as apart: far
/// above the rounding of the two computations, so the answer is parry's.
const APART: f64 = 1e-9;

/// parry's `intersection_test` of the cuboid at `box_pose` (mesh frame) with `mesh`, the
/// same candidates (the mesh's triangles whose bounding boxes meet the box's) asked the
/// same per-triangle test with the same poses, so the same answer; but a triangle wholly
/// beyond one of the box's face planes is settled apart before parry's test, whose first
/// stage looks for that very separation through a support map for each face (most of
/// the exact check's time against a fine mesh).
fn box_meets_mesh(box_pose: &Pose3, cuboid: &Cuboid, mesh: &TriMesh) -> bool {
    // The poses parry's dispatch derives: the box in the mesh's frame as
    // `intersection_test` forms it, inverted as the composite-shape test inverts it.
    let box_to_mesh = box_pose.inv_mul(&Pose3::IDENTITY).inverse();
    let mesh_to_box = box_pose.inverse();
    // The rotation as a matrix: three dot products a vertex instead of two cross products.
    let (turn, shift) = (
        parry3d_f64::math::Mat3::from_quat(mesh_to_box.rotation),
        mesh_to_box.translation,
    );
    let aabb = cuboid.compute_aabb(&box_to_mesh);
    let h = cuboid.half_extents;
    mesh.bvh()
        .leaves(|node| node.aabb().intersects(&aabb))
        .any(|leaf| {
            let tri = mesh.triangle(leaf);
            let [a, b, c] = [tri.a, tri.b, tri.c].map(|v| turn * v + shift);
            let apart = (0..3).any(|k| {
                let lo = a[k].min(b[k]).min(c[k]);
                let hi = a[k].max(b[k]).max(c[k]);
                lo > h[k] + APART || hi < -h[k] - APART
            });
            !apart && query::details::intersection_test_triangle_cuboid(&box_to_mesh, &tri, cuboid)
        })
}

/// Collision checks of one gripper; the object and the grid are passed per call so one
/// checker serves many objects.
#[derive(Clone, Debug)]
pub struct CollisionChecker {
    gripper: Gripper,
}

impl CollisionChecker {
    pub fn new(gripper: Gripper) -> Self {
        CollisionChecker { gripper }
    }

    pub fn gripper(&self) -> &Gripper {
        &self.gripper
    }

    /// Whether the gripper at `pose` (gripper frame in the object frame) intersects the
    /// solid object: a box crosses the surface, or lies wholly inside (its centre is
    /// inside). A box wholly enclosing the object crosses every triangle, so that case
    /// is caught by the first test.
    pub fn collides_exact(&self, object: &Object, pose: &Pose) -> bool {
        let mesh = object.trimesh();
        self.gripper
            .boxes()
            .iter()
            .zip(self.gripper.cuboids())
            .any(|(b, cuboid)| {
                let box_pose = pose * b.pose;
                box_meets_mesh(&bridge::pose(&box_pose), cuboid, mesh)
                    || object.contains(&Point3::from(box_pose.translation.vector))
            })
    }

    /// Conservative version of [`collides_exact`] on the object's grid: a collision is
    /// reported when any sphere's centre has a distance lower bound within its radius.
    ///
    /// [`collides_exact`]: CollisionChecker::collides_exact
    #[inline]
    pub fn collides_fast(&self, grid: &SdfGrid, pose: &Pose) -> bool {
        // Rotate with the matrix (9 multiply-adds a point) rather than the quaternion.
        let r = pose.rotation.to_rotation_matrix();
        let t = pose.translation.vector;
        let free =
            |s: &Sphere| grid.is_clear(&Point3::from(r * Vector3::from(s.center) + t), s.radius);
        if free(&self.gripper.bounding_sphere()) {
            return false;
        }
        let spheres = self.gripper.spheres();
        self.gripper.sphere_clusters().iter().any(|c| {
            !free(&c.bound) && spheres[c.first..c.first + c.count].iter().any(|s| !free(s))
        })
    }

    /// The exact answer of [`collides_exact`] at the cost of [`collides_fast`] wherever the
    /// fast check can decide: a pose the (conservative) fast check clears is free; only
    /// the others go to the exact check. `grid` must be `object`'s.
    ///
    /// [`collides_exact`]: CollisionChecker::collides_exact
    /// [`collides_fast`]: CollisionChecker::collides_fast
    #[inline]
    pub fn collides(&self, object: &Object, grid: &SdfGrid, pose: &Pose) -> bool {
        self.collides_fast(grid, pose) && self.collides_exact(object, pose)
    }

    /// Whether the gripper at `pose` (gripper frame in the world frame) reaches into the
    /// table: the lowest corner of some box is at or below the table top.
    pub fn hits_table_exact(&self, pose: &Pose) -> bool {
        self.table_clearance(pose) <= 0.0
    }

    /// How far (m) any point of the gripper at `pose` (gripper frame in the world frame)
    /// may move with [`hits_table_exact`] still finding it clear of the table: the lowest
    /// box corner's height above the table top (0 or less: it touches).
    ///
    /// [`hits_table_exact`]: CollisionChecker::hits_table_exact
    pub fn table_clearance(&self, pose: &Pose) -> f64 {
        let r = pose.rotation.to_rotation_matrix();
        let row = r.matrix().row(2);
        self.gripper
            .boxes()
            .iter()
            .map(|b| {
                let box_pose = pose * b.pose;
                let reach: f64 = (0..3).map(|k| row[k].abs() * b.half_extents[k]).sum();
                box_pose.translation.z - reach - TABLE_HEIGHT
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// How far (m), up to `need`, any point of the gripper at `pose` (object frame) may
    /// move with [`collides_fast`] still clearing it by the object's bounding box alone
    /// ([`SdfGrid::box_gap_within`]): its bounding sphere's gap to the box, or where that
    /// touches it, the least over the clusters of each one's bound's gap, or where that
    /// touches, of its spheres' gaps. 0 or less where the box alone does not clear it (the
    /// check may still, nearer the object). Gaps of `need` or more are told by squared
    /// distances, as the check tells its own.
    ///
    /// [`collides_fast`]: CollisionChecker::collides_fast
    pub fn box_clearance(&self, grid: &SdfGrid, pose: &Pose, need: f64) -> f64 {
        let r = pose.rotation.to_rotation_matrix();
        let t = pose.translation.vector;
        let centre = |s: &Sphere| Point3::from(r * Vector3::from(s.center) + t);
        // The gap to the box of the sphere of `radius` about `c`, `need` if it is at
        // least that.
        let gap = |c: &Point3<f64>, radius: f64, need: f64| {
            grid.box_gap_within(c, radius, radius + need)
                .map_or(need, |g| need.min(g))
        };
        let whole = self.gripper.bounding_sphere();
        let at = centre(&whole);
        if grid.box_clear(&at, whole.radius) {
            return gap(&at, whole.radius, need);
        }
        let spheres = self.gripper.spheres();
        self.gripper.sphere_clusters().iter().fold(need, |need, c| {
            let at = centre(&c.bound);
            if grid.box_clear(&at, c.bound.radius) {
                gap(&at, c.bound.radius, need)
            } else {
                spheres[c.first..c.first + c.count]
                    .iter()
                    .fold(need, |need, s| gap(&centre(s), s.radius, need))
            }
        })
    }

    /// Sphere version of [`hits_table_exact`] (conservative, as the spheres cover the
    /// boxes).
    ///
    /// [`hits_table_exact`]: CollisionChecker::hits_table_exact
    #[inline]
    pub fn hits_table_fast(&self, pose: &Pose) -> bool {
        let r = pose.rotation.to_rotation_matrix();
        let row = r.matrix().row(2);
        let t = pose.translation.vector.z;
        let low = |s: &Sphere| {
            row.dot(&Vector3::from(s.center).transpose()) + t - s.radius <= TABLE_HEIGHT
        };
        if !low(&self.gripper.bounding_sphere()) {
            return false;
        }
        let spheres = self.gripper.spheres();
        self.gripper
            .sphere_clusters()
            .iter()
            .any(|c| low(&c.bound) && spheres[c.first..c.first + c.count].iter().any(low))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::se3::random_pose;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Gripper pointing straight down (+z of the gripper = −z of the object) with its TCP
    /// at `tcp`.
    fn top_down(tcp: Vector3<f64>) -> Pose {
        let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        Isometry3::from_parts(Translation3::from(tcp), rot) * Gripper::tcp().inverse()
    }

    #[test]
    fn a_top_grasp_is_free_and_a_deep_one_hits_the_palm() {
        let o = Object::builtin("box_a").unwrap(); // 0.05 × 0.05 × 0.12
        let grid = SdfGrid::build(&o, 0.004, 0.05).unwrap();
        let c = CollisionChecker::new(Gripper::default());
        let grasp = top_down(Vector3::new(0.0, 0.0, 0.04));
        assert!(
            (grasp * Point3::new(0.0, 0.0, crate::gripper::TCP_Z) - Point3::new(0.0, 0.0, 0.04))
                .norm()
                < 1e-12
        );
        assert!(!c.collides_exact(&o, &grasp));
        assert!(!c.collides_fast(&grid, &grasp));
        let deep = top_down(Vector3::new(0.0, 0.0, 0.0));
        assert!(c.collides_exact(&o, &deep));
        assert!(c.collides_fast(&grid, &deep));
        // Turned 90° about the approach axis the fingers still straddle the square box.
        let turned = grasp
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        assert!(!c.collides_exact(&o, &turned));
        // A closed gripper at the same place crushes the box.
        let closed = CollisionChecker::new(Gripper::franka(0.03).unwrap());
        assert!(closed.collides_exact(&o, &grasp));
        assert!(closed.collides_fast(&grid, &grasp));
        // Far away: free.
        let far = Isometry3::translation(1.0, 0.0, 0.0);
        assert!(!c.collides_exact(&o, &far) && !c.collides_fast(&grid, &far));
    }

    #[test]
    fn a_gripper_wholly_inside_a_large_object_collides() {
        // No gripper box touches the surface of a 0.4 m cube around it: only the
        // inside test can catch this.
        let o = Object::cuboid("big", [0.4; 3]).unwrap();
        let c = CollisionChecker::new(Gripper::default());
        let pose = Isometry3::translation(0.0, 0.0, -0.05);
        assert!(c.collides_exact(&o, &pose));
        let grid = SdfGrid::build(&o, 0.01, 0.05).unwrap();
        assert!(c.collides_fast(&grid, &pose));
    }

    #[test]
    fn the_gripper_clearances_hold_for_every_move_within_them() {
        // Poses about each object, moved rigidly (a translation and a turn about the
        // bounding sphere's centre) by less than their clearance: the checks the clearance
        // stands for still find the gripper clear, and the capped clearance is the
        // uncapped one up to the cap.
        use rand::RngExt;
        let c = CollisionChecker::new(Gripper::default());
        let b = c.gripper().bounding_sphere();
        let centre = Point3::from(b.center);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for name in crate::object::BUILTIN_OBJECTS {
            let o = Object::builtin(name).unwrap();
            let grid = SdfGrid::build(&o, 0.004, 0.05).unwrap();
            let (mut boxed, mut tabled) = (0, 0);
            for _ in 0..3000 {
                let pose = random_pose(&mut rng, [-0.25; 3], [0.25; 3]);
                let margin = c.box_clearance(&grid, &pose, f64::INFINITY);
                let capped = c.box_clearance(&grid, &pose, 0.01);
                assert!(
                    (capped - margin.min(0.01)).abs() < 1e-12,
                    "{capped} {margin}"
                );
                let table = c.table_clearance(&pose);
                // A move of at most `reach` for every point of the gripper.
                let mut moved = |reach: f64| {
                    let angle = rng.random_range(0.0..reach / (2.0 * b.radius)).min(0.5);
                    let spin = 2.0 * b.radius * (angle / 2.0).sin();
                    let axis = nalgebra::Unit::new_normalize(Vector3::new(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                    ));
                    let dir = Vector3::new(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                    )
                    .normalize();
                    let shift = dir * (0.999 * reach - spin).max(0.0);
                    let c_world = pose * centre;
                    let turn = nalgebra::Isometry3::rotation_wrt_point(
                        UnitQuaternion::from_axis_angle(&axis, angle),
                        c_world,
                    );
                    nalgebra::Isometry3::translation(shift.x, shift.y, shift.z) * turn * pose
                };
                if margin > 0.0 {
                    boxed += 1;
                    assert!(!c.collides_fast(&grid, &moved(margin)), "{name}: {pose}");
                }
                if table > 0.0 {
                    tabled += 1;
                    assert!(!c.hits_table_exact(&moved(table)), "{name}: {pose}");
                }
            }
            // Both clearances certify often, and not always.
            assert!(boxed > 300 && boxed < 2900, "{name}: {boxed}");
            assert!(tabled > 300 && tabled < 2900, "{name}: {tabled}");
        }
    }

    #[test]
    fn the_filtered_box_test_answers_as_parrys() {
        // The gripper's boxes at random poses in and about each object: the face-plane
        // filter never changes parry's answer, and both answers come up often.
        let c = CollisionChecker::new(Gripper::default());
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for name in crate::object::BUILTIN_OBJECTS {
            let o = Object::builtin(name).unwrap();
            let mesh = o.trimesh();
            let mut hits = 0;
            for n in 0..4000 {
                let tcp = random_pose(&mut rng, [-0.12; 3], [0.12; 3]);
                let pose = tcp * Gripper::tcp().inverse();
                for (b, cuboid) in c.gripper().boxes().iter().zip(c.gripper().cuboids()) {
                    let box_pose = bridge::pose(&(pose * b.pose));
                    let parry = query::intersection_test(&box_pose, cuboid, &Pose3::IDENTITY, mesh)
                        .unwrap()
                        .intersecting;
                    assert_eq!(box_meets_mesh(&box_pose, cuboid, mesh), parry, "{name} {n}");
                    hits += usize::from(parry);
                }
            }
            assert!(hits > 1000 && hits < 11000, "{name}: {hits}");
        }
    }

    #[test]
    fn fast_checks_are_conservative() {
        let c = CollisionChecker::new(Gripper::default());
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        for name in crate::object::BUILTIN_OBJECTS {
            let o = Object::builtin(name).unwrap();
            let grid = SdfGrid::build(&o, 0.004, 0.05).unwrap();
            let (mut exact_hits, mut fast_only) = (0, 0);
            let n = 3000;
            for _ in 0..n {
                // Gripper TCPs in and around the object, any orientation.
                let tcp = random_pose(&mut rng, [-0.15; 3], [0.15; 3]);
                let pose = tcp * Gripper::tcp().inverse();
                let exact = c.collides_exact(&o, &pose);
                let fast = c.collides_fast(&grid, &pose);
                assert!(
                    fast || !exact,
                    "{name}: fast says free, exact collides at {pose}"
                );
                exact_hits += exact as usize;
                fast_only += (fast && !exact) as usize;
            }
            // Both outcomes occur, and the fast check is not wildly pessimistic.
            assert!(
                exact_hits > n / 10 && exact_hits < n * 9 / 10,
                "{name}: {exact_hits}"
            );
            assert!(
                fast_only < (n - exact_hits) / 2,
                "{name}: {fast_only} false alarms"
            );
        }
    }

    #[test]
    fn table_checks() {
        let c = CollisionChecker::new(Gripper::default());
        let above = top_down(Vector3::new(0.0, 0.0, 0.03));
        assert!(!c.hits_table_exact(&above) && !c.hits_table_fast(&above));
        let low = top_down(Vector3::new(0.0, 0.0, 0.0));
        assert!(c.hits_table_exact(&low) && c.hits_table_fast(&low));
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut hits = 0;
        for _ in 0..5000 {
            let pose = random_pose(&mut rng, [-0.1, -0.1, -0.05], [0.1, 0.1, 0.25]);
            let exact = c.hits_table_exact(&pose);
            assert!(c.hits_table_fast(&pose) || !exact);
            hits += exact as usize;
            // The exact check agrees with the corners of the boxes.
            let lowest = c
                .gripper()
                .boxes()
                .iter()
                .flat_map(|b| {
                    let h = b.half_extents;
                    (0..8).map(move |k| {
                        let s = |bit: i32| if k & (1 << bit) != 0 { 1.0 } else { -1.0 };
                        (pose * b.pose * Point3::new(s(0) * h[0], s(1) * h[1], s(2) * h[2])).z
                    })
                })
                .fold(f64::INFINITY, f64::min);
            assert_eq!(exact, lowest <= TABLE_HEIGHT);
        }
        assert!(hits > 500 && hits < 4500, "{hits}");
    }
}
