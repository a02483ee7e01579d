//! The Franka hand as a parallel-jaw gripper, in the gripper frame of ARCHITECTURE.md:
//! origin at the flange, +z the approach direction, fingers closing along x.
//!
//! Two collision models of the same shape: the **exact** one — three boxes (palm and two
//! fingers at the current opening), used with parry3d for labels and validation — and a
//! **sphere** model whose union covers every box, for fast conservative checks against a
//! signed-distance grid. The dimensions approximate the real hand (franka_description's
//! `hand.urdf`: finger joints 0.0584 m past the flange; Franka datasheet: 0.08 m stroke,
//! hand about 0.2 m across); they are deliberately a little generous.

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use parry3d_f64::shape::Cuboid;
use serde::Serialize;

use crate::se3::{Pose, pose_to_matrix};
pub use crate::spheres::Sphere;
use crate::spheres::{self, enclosing};
use crate::{Error, Result};

/// Largest opening between the finger pads (m).
pub const MAX_OPENING: f64 = 0.08;
/// Distance of the grasp centre (tool centre point) from the flange along +z (m).
pub const TCP_Z: f64 = 0.1034;
/// Keypoints M of the gripper in its frame (ARCHITECTURE.md, as in 6-DOF GraspNet): the
/// flange, the palm centre, and the base and tip of each finger.
pub const KEYPOINTS: [[f64; 3]; 6] = [
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.066],
    [0.0527, 0.0, 0.0753],
    [-0.0527, 0.0, 0.0753],
    [0.0527, 0.0, 0.1053],
    [-0.0527, 0.0, 0.1053],
];

/// Palm (hand body): 0.205 m across x, 0.063 m deep in y, from the flange to the finger
/// joints at z = 0.0584.
const PALM_HALF: [f64; 3] = [0.1025, 0.0315, 0.0292];
const PALM_CENTER_Z: f64 = 0.0292;
/// Finger joints sit this far past the flange; fingertips end at `FINGER_TIP_Z`.
const FINGER_BASE_Z: f64 = 0.0584;
const FINGER_TIP_Z: f64 = 0.1122;
/// Finger thickness along x (outside the pad) and depth along y.
const FINGER_THICKNESS: f64 = 0.025;
const FINGER_HALF_DEPTH: f64 = 0.011;
/// The rubber pads cover the distal part of each finger's inner face.
const PAD_BASE_Z: f64 = 0.0844;
/// Spheres per axis tiling each box (see [`Gripper::spheres`]). Fingers get one sphere
/// across their thickness so the spheres stick out of the inner face by only ~2 mm.
const PALM_TILING: [usize; 3] = [6, 2, 2];
const FINGER_TILING: [usize; 3] = [1, 2, 5];

/// One box of the exact collision shape.
#[derive(Clone, Debug, Serialize)]
pub struct GripperBox {
    pub name: &'static str,
    /// Pose of the box centre in the gripper frame.
    #[serde(serialize_with = "crate::se3::serialize_pose")]
    pub pose: Pose,
    pub half_extents: [f64; 3],
}

/// A finger pad: the part of a finger's inner face that may touch a grasped object.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct FingerPad {
    /// Centre of the pad surface in the gripper frame.
    pub center: [f64; 3],
    /// Unit normal of the pad, pointing into the gap between the fingers.
    pub normal: [f64; 3],
    /// Half extent of the pad along y (depth) and z (length).
    pub half_size: [f64; 2],
}

/// The Franka hand at a given opening.
#[derive(Clone, Debug)]
pub struct Gripper {
    opening: f64,
    boxes: Vec<GripperBox>,
    cuboids: Vec<Cuboid>,
    spheres: Vec<Sphere>,
    clusters: Vec<SphereCluster>,
    bounding: Sphere,
}

/// A group of consecutive spheres (`spheres[first..first + count]`) with a sphere that
/// contains them all: the fast check skips the whole group when that one is free.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct SphereCluster {
    pub bound: Sphere,
    pub first: usize,
    pub count: usize,
}

impl Default for Gripper {
    /// The fully open hand (0.08 m).
    fn default() -> Self {
        Gripper::franka(MAX_OPENING).expect("the maximum opening is valid")
    }
}

impl Gripper {
    /// The Franka hand with `opening` metres between the finger pads (0 ..= 0.08).
    pub fn franka(opening: f64) -> Result<Self> {
        if !(0.0..=MAX_OPENING).contains(&opening) {
            return Err(Error::param(
                "gripper opening",
                format!("{opening} m is outside 0 ..= {MAX_OPENING} m"),
            ));
        }
        let finger_half = [
            FINGER_THICKNESS / 2.0,
            FINGER_HALF_DEPTH,
            (FINGER_TIP_Z - FINGER_BASE_Z) / 2.0,
        ];
        let finger_z = (FINGER_TIP_Z + FINGER_BASE_Z) / 2.0;
        let finger_x = opening / 2.0 + FINGER_THICKNESS / 2.0;
        let at = |x, z| Isometry3::from_parts(Translation3::new(x, 0.0, z), Default::default());
        let boxes = vec![
            GripperBox {
                name: "palm",
                pose: at(0.0, PALM_CENTER_Z),
                half_extents: PALM_HALF,
            },
            GripperBox {
                name: "finger_left",
                pose: at(finger_x, finger_z),
                half_extents: finger_half,
            },
            GripperBox {
                name: "finger_right",
                pose: at(-finger_x, finger_z),
                half_extents: finger_half,
            },
        ];
        let cuboids = boxes
            .iter()
            .map(|b| Cuboid::new(crate::bridge::vector(&Vector3::from(b.half_extents))))
            .collect();
        // Clusters: the fingers, and the palm in three blocks of two sphere columns
        // (cover_box emits the spheres of one x column together).
        let palm = cover_box(&boxes[0], PALM_TILING);
        let column = PALM_TILING[1] * PALM_TILING[2];
        let mut groups: Vec<Vec<Sphere>> =
            palm.chunks(2 * column).map(<[Sphere]>::to_vec).collect();
        groups.push(cover_box(&boxes[1], FINGER_TILING));
        groups.push(cover_box(&boxes[2], FINGER_TILING));
        let mut spheres = Vec::new();
        let mut clusters = Vec::new();
        for g in groups {
            clusters.push(SphereCluster {
                bound: enclosing(&g),
                first: spheres.len(),
                count: g.len(),
            });
            spheres.extend(g);
        }
        let bounding = enclosing(&spheres);
        Ok(Gripper {
            opening,
            boxes,
            cuboids,
            spheres,
            clusters,
            bounding,
        })
    }

    /// Opening between the finger pads (m).
    pub fn opening(&self) -> f64 {
        self.opening
    }

    /// The keypoints M (see [`KEYPOINTS`]).
    pub fn keypoints() -> [Point3<f64>; 6] {
        KEYPOINTS.map(Point3::from)
    }

    /// The tool centre point frame in the gripper frame: the grasp centre between the
    /// finger pads, same orientation as the gripper frame.
    pub fn tcp() -> Pose {
        Isometry3::translation(0.0, 0.0, TCP_Z)
    }

    /// The boxes of the exact collision shape.
    pub fn boxes(&self) -> &[GripperBox] {
        &self.boxes
    }

    pub(crate) fn cuboids(&self) -> &[Cuboid] {
        &self.cuboids
    }

    /// Spheres whose union covers every box: each box is cut into a grid of equal cells
    /// and every cell gets its circumscribed sphere, so coverage holds by construction.
    pub fn spheres(&self) -> &[Sphere] {
        &self.spheres
    }

    /// A sphere in the gripper frame that contains all of [`spheres`].
    ///
    /// [`spheres`]: Gripper::spheres
    pub fn bounding_sphere(&self) -> Sphere {
        self.bounding
    }

    /// The spheres in groups, each with an enclosing sphere (a two-level sphere tree
    /// under [`bounding_sphere`]).
    ///
    /// [`bounding_sphere`]: Gripper::bounding_sphere
    pub fn sphere_clusters(&self) -> &[SphereCluster] {
        &self.clusters
    }

    /// The two finger pads (left finger at +x first).
    pub fn finger_pads(&self) -> [FingerPad; 2] {
        let z = (PAD_BASE_Z + FINGER_TIP_Z) / 2.0;
        let half = [FINGER_HALF_DEPTH, (FINGER_TIP_Z - PAD_BASE_Z) / 2.0];
        let x = self.opening / 2.0;
        [
            FingerPad {
                center: [x, 0.0, z],
                normal: [-1.0, 0.0, 0.0],
                half_size: half,
            },
            FingerPad {
                center: [-x, 0.0, z],
                normal: [1.0, 0.0, 0.0],
                half_size: half,
            },
        ]
    }

    /// Everything an outside tool needs to rebuild this gripper.
    pub fn export(&self) -> GripperExport {
        GripperExport {
            frame: "Franka hand: origin at the flange, +z approach, fingers close along x; metres",
            opening: self.opening,
            max_opening: MAX_OPENING,
            tcp: pose_to_matrix(&Self::tcp()),
            keypoints: KEYPOINTS,
            boxes: self.boxes.clone(),
            spheres: self.spheres.clone(),
            finger_pads: self.finger_pads(),
        }
    }
}

/// The serialisable description written by `nmf gripper --export`.
#[derive(Clone, Debug, Serialize)]
pub struct GripperExport {
    pub frame: &'static str,
    pub opening: f64,
    pub max_opening: f64,
    /// Row-major 4×4 pose of the TCP in the gripper frame.
    pub tcp: [[f64; 4]; 4],
    pub keypoints: [[f64; 3]; 6],
    /// Boxes of the exact collision shape; `pose` is the row-major 4×4 pose of the box
    /// centre in the gripper frame.
    pub boxes: Vec<GripperBox>,
    pub spheres: Vec<Sphere>,
    pub finger_pads: [FingerPad; 2],
}

fn cover_box(b: &GripperBox, tiling: [usize; 3]) -> Vec<Sphere> {
    spheres::cover_box(b.half_extents, &b.pose, tiling)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A point on the surface of box `b`, uniform per face area, in the gripper frame.
    fn surface_point(b: &GripperBox, rng: &mut ChaCha8Rng) -> Point3<f64> {
        let h = b.half_extents;
        let areas = [h[1] * h[2], h[0] * h[2], h[0] * h[1]];
        let total: f64 = areas.iter().sum();
        let mut pick = rng.random::<f64>() * total;
        let mut axis = 0;
        while axis < 2 && pick > areas[axis] {
            pick -= areas[axis];
            axis += 1;
        }
        let mut p = [0.0; 3];
        for (i, v) in p.iter_mut().enumerate() {
            *v = if i == axis {
                if rng.random::<bool>() { h[i] } else { -h[i] }
            } else {
                rng.random_range(-h[i]..=h[i])
            };
        }
        b.pose * Point3::from(p)
    }

    #[test]
    fn spheres_cover_the_exact_shape() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for opening in [0.0, 0.03, MAX_OPENING] {
            let g = Gripper::franka(opening).unwrap();
            for b in g.boxes() {
                // Surface points and corners (the hardest points to cover).
                let h = b.half_extents;
                let corners = (0..8).map(|c| {
                    let s = |bit: i32| if c & (1 << bit) != 0 { 1.0 } else { -1.0 };
                    b.pose * Point3::new(s(0) * h[0], s(1) * h[1], s(2) * h[2])
                });
                let samples = (0..5000).map(|_| surface_point(b, &mut rng));
                for p in corners.chain(samples) {
                    let covered = g
                        .spheres()
                        .iter()
                        .any(|s| (p - Point3::from(s.center)).norm() <= s.radius + 1e-12);
                    assert!(
                        covered,
                        "{} point {p} at opening {opening} not covered",
                        b.name
                    );
                }
            }
            let contains = |outer: &Sphere, s: &Sphere| {
                (Point3::from(s.center) - Point3::from(outer.center)).norm() + s.radius
                    <= outer.radius + 1e-12
            };
            let b = g.bounding_sphere();
            let mut counted = 0;
            for c in g.sphere_clusters() {
                assert_eq!(c.first, counted);
                counted += c.count;
                for s in &g.spheres()[c.first..c.first + c.count] {
                    assert!(contains(&c.bound, s) && contains(&b, s));
                }
            }
            assert_eq!(counted, g.spheres().len());
        }
    }

    #[test]
    fn finger_spheres_barely_enter_the_gap() {
        let g = Gripper::default();
        let inner = g
            .spheres()
            .iter()
            .filter(|s| s.center[2] > FINGER_BASE_Z)
            .map(|s| s.center[0].abs() - s.radius)
            .fold(f64::INFINITY, f64::min);
        assert!(inner > MAX_OPENING / 2.0 - 0.003, "{inner}");
    }

    #[test]
    fn geometry_matches_the_conventions() {
        let g = Gripper::default();
        assert_eq!(Gripper::tcp().translation.vector.z, TCP_Z);
        // The TCP lies between the pads and the pads face each other across the opening.
        let [l, r] = g.finger_pads();
        assert!((l.center[0] - r.center[0] - MAX_OPENING).abs() < 1e-12);
        let z = (l.center[2] - l.half_size[1], l.center[2] + l.half_size[1]);
        assert!(z.0 < TCP_Z && TCP_Z < z.1);
        // Fingers start at the palm and do not overlap the gap.
        let f = &g.boxes()[1];
        assert!((f.pose.translation.x - f.half_extents[0] - MAX_OPENING / 2.0).abs() < 1e-12);
        assert!(Gripper::franka(0.09).is_err());
        assert!(Gripper::franka(-0.01).is_err());
        assert!(Gripper::franka(f64::NAN).is_err());
    }
}
