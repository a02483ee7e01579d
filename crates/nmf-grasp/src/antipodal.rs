//! Antipodal grasp sampling for the parallel-jaw gripper.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use nmf_core::check::{self, OutOfRange};
use nmf_core::gripper::{MAX_OPENING, TCP_Z};
use nmf_core::{CollisionChecker, Gripper, Object, Pose, SdfGrid};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use crate::{Error, Result};

/// Settings of [`sample_grasps`].
#[derive(Clone, Debug, PartialEq)]
pub struct GraspConfig {
    /// Coulomb friction coefficient μ of the finger pads; the friction cone's half angle
    /// is atan μ.
    pub friction: f64,
    /// Surface points sampled as first contacts.
    pub samples: usize,
    /// Approach directions tried about each grasp axis (evenly spaced, random offset).
    pub approaches: usize,
    /// How far the gripper is pushed onto the object past the centred grasp (m; positive
    /// brings the contacts nearer the palm); each must keep the contacts on the pads.
    pub depths: Vec<f64>,
    /// Narrowest accepted grasp (m).
    pub min_width: f64,
    /// The signed-distance grid used to skip exact checks.
    pub sdf: nmf_core::distance::GridSpec,
    pub seed: u64,
}

impl Default for GraspConfig {
    fn default() -> Self {
        GraspConfig {
            friction: 0.5,
            samples: 2000,
            approaches: 8,
            depths: vec![-0.005, 0.0, 0.005, 0.01, 0.015],
            min_width: 0.001,
            sdf: Default::default(),
            seed: 0,
        }
    }
}

/// A valid grasp: the gripper frame in the object frame.
#[derive(Clone, Debug, Serialize)]
pub struct Grasp {
    #[serde(serialize_with = "nmf_core::se3::serialize_pose")]
    pub pose: Pose,
    /// Distance between the two contacts (m).
    pub width: f64,
    /// Friction-cone margin in [0, 1]: 1 when both contact normals lie along the closing
    /// line, 0 at the edge of the cone.
    pub score: f64,
    /// The two contacts in the object frame (first: the finger at +x).
    pub contacts: [[f64; 3]; 2],
    /// How far the gripper is pushed onto the object (see [`GraspConfig::depths`]).
    pub depth: f64,
    /// Physics verdict (does the object stay in the hand when lifted?), filled in by the
    /// simulator; `None` until a trial ran.
    pub physics: Option<bool>,
}

/// The grasps found and what the sampler rejected on the way.
#[derive(Clone, Debug, Default, Serialize)]
pub struct GraspSet {
    pub grasps: Vec<Grasp>,
    /// Contact pairs tried, and rejected for width or friction.
    pub contact_pairs: usize,
    pub too_wide: usize,
    pub outside_friction_cone: usize,
    /// Gripper poses tried, and rejected for colliding with the object or the table.
    pub candidates: usize,
    pub object_collisions: usize,
    pub table_collisions: usize,
}

/// Samples antipodal grasps on `object` resting as `rest` (object pose in the world):
/// a surface point and its normal, the opposite contact where a ray through the object
/// (tilted randomly inside the friction cone) leaves it, both contacts inside the cone
/// and within the gripper's opening; then approach directions about the grasp axis and a
/// few depths, the closing line through both contacts between the finger pads; poses
/// where the open gripper hits the object (exact check) or the table are rejected.
///
/// Deterministic for a seed whatever the number of threads.
impl GraspConfig {
    /// Checks every value's range (the depths against the finger pads need the gripper:
    /// [`sample_grasps`] checks them).
    pub fn validate(&self) -> Result<(), OutOfRange> {
        check::real(
            "grasps.friction",
            self.friction,
            |v| v > 0.0 && v <= 10.0,
            "(0, 10]",
        )?;
        check::real(
            "grasps.min_width",
            self.min_width,
            |v| (0.0..MAX_OPENING).contains(&v),
            &format!("0 ..< {MAX_OPENING}"),
        )?;
        check::count("grasps.samples", self.samples, 1, 10_000_000)?;
        check::count("grasps.approaches", self.approaches, 1, 360)?;
        check::holds(
            !self.depths.is_empty() && self.depths.len() <= 1000,
            "grasps.depths",
            self.depths.len(),
            "1 ..= 1000 depths",
        )
    }
}

pub fn sample_grasps(
    object: &Object,
    rest: &Pose,
    gripper: &Gripper,
    config: &GraspConfig,
) -> Result<GraspSet> {
    let param = |name, message: String| Error::InvalidParameter { name, message };
    config.validate()?;
    let pad = (
        gripper.finger_pads()[0].center[2],
        gripper.finger_pads()[0].half_size[1],
    );
    if let Some(d) = config
        .depths
        .iter()
        .find(|d| ((TCP_Z - *d) - pad.0).abs() > pad.1)
    {
        return Err(param(
            "grasp depth",
            format!("{d} m moves the contacts off the finger pads"),
        ));
    }
    let grid = SdfGrid::with_spec(object, &config.sdf)?;
    let checker = CollisionChecker::new(gripper.clone());
    let cone = config.friction.atan();
    let contacts = object.sample_surface(config.samples, config.seed)?;
    let max_width = gripper.opening().min(MAX_OPENING);
    let parts: Vec<GraspSet> = (0..config.samples)
        .into_par_iter()
        .map(|i| {
            let mut rng = ChaCha8Rng::seed_from_u64(
                config.seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            );
            let mut out = GraspSet {
                contact_pairs: 1,
                ..Default::default()
            };
            let (p1, n1) = (contacts.points[i], contacts.normals[i]);
            // Closing direction: into the surface, tilted within half the cone.
            let axis = tilt(
                &-n1,
                rng.random_range(0.0..0.5 * cone),
                rng.random_range(0.0..std::f64::consts::TAU),
            );
            let start = p1 + axis * 1e-6;
            let Some((toi, n2)) = object.cast_ray(&start, &axis, 2.0 * MAX_OPENING) else {
                out.too_wide = 1;
                return out;
            };
            let p2 = start + axis * toi;
            let width = (p2 - p1).norm();
            if width > max_width || width < config.min_width {
                out.too_wide = 1;
                return out;
            }
            let Some(score) = cone_score(&axis, &n1, &n2, cone) else {
                out.outside_friction_cone = 1;
                return out;
            };
            let center = Point3::from((p1.coords + p2.coords) / 2.0);
            // The gripper's x (closing) axis runs from the second contact to the first,
            // so the +x finger touches p1.
            let x = -axis;
            let (e1, e2) = perpendiculars(&x);
            let offset: f64 = rng.random();
            for j in 0..config.approaches {
                let theta = std::f64::consts::TAU * (j as f64 + offset) / config.approaches as f64;
                let z = e1 * theta.cos() + e2 * theta.sin();
                let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                    Matrix3::from_columns(&[x, z.cross(&x), z]),
                ));
                for &depth in &config.depths {
                    out.candidates += 1;
                    let tcp = center + z * depth;
                    let pose = Isometry3::from_parts(Translation3::from(tcp.coords), rot)
                        * Gripper::tcp().inverse();
                    if let Some(c) = clash(object, &grid, &checker, rest, &pose) {
                        match c {
                            Clash::Object => out.object_collisions += 1,
                            Clash::Table => out.table_collisions += 1,
                        }
                        continue;
                    }
                    out.grasps.push(Grasp {
                        pose,
                        width,
                        score,
                        contacts: [p1.coords.into(), p2.coords.into()],
                        depth,
                        physics: None,
                    });
                }
            }
            out
        })
        .collect();
    let mut set = GraspSet::default();
    for p in parts {
        set.grasps.extend(p.grasps);
        set.contact_pairs += p.contact_pairs;
        set.too_wide += p.too_wide;
        set.outside_friction_cone += p.outside_friction_cone;
        set.candidates += p.candidates;
        set.object_collisions += p.object_collisions;
        set.table_collisions += p.table_collisions;
    }
    if set.grasps.is_empty() {
        return Err(Error::Object(format!(
            "{}: no grasp fits the gripper: of {} contact pairs, {} were wider than its {:.3} m opening (or had no opposite side), {} outside the friction cone (μ = {}); of {} gripper poses, {} hit the object and {} the table",
            object.name(),
            set.contact_pairs,
            set.too_wide,
            max_width,
            set.outside_friction_cone,
            config.friction,
            set.candidates,
            set.object_collisions,
            set.table_collisions
        )));
    }
    Ok(set)
}

impl GraspConfig {
    /// The grasp at `pose` itself, if it is one (`pose`: gripper frame in the object frame,
    /// the object resting as `rest`): the fingers close along the gripper's x axis, on a
    /// line through the pads at any of the sampler's depths (its range, every millimetre),
    /// each until it meets the surface, and the gripper is centred between the two
    /// contacts. A grasp passes [`sample_grasps`]'s tests — both contacts inside the
    /// friction cone, their distance within the opening and `min_width`, the open gripper
    /// clear of the object and the table; of the depths that pass, the one that moves the
    /// gripper least is returned, `None` if none does. The sampler steps the approach
    /// about each grasp axis and the depth in a few discrete values; this is the grasp of
    /// the continuous family between them that shares `pose`'s orientation, so the
    /// distance from `pose` to it is how far `pose` is from being a grasp.
    pub fn grasp_through(
        &self,
        object: &Object,
        grid: &SdfGrid,
        checker: &CollisionChecker,
        rest: &Pose,
        pose: &Pose,
    ) -> Option<Grasp> {
        let reach = checker.gripper().opening().min(MAX_OPENING);
        let tcp = pose * Gripper::tcp();
        let (x, z) = (tcp.rotation * Vector3::x(), tcp.rotation * Vector3::z());
        // The contacts of the fingers closing along x on the line `depth` back from the
        // TCP (the sampler's `tcp = centre + z · depth`): the finger at +x moves along -x
        // and touches p1, the other touches p2; and the shift along x that centres them.
        let contacts = |origin: Point3<f64>, depth: f64| {
            let centre = origin - z * depth;
            let (t1, n1) = object.cast_ray(&(centre + x * (reach / 2.0)), &-x, reach)?;
            let (t2, n2) = object.cast_ray(&(centre - x * (reach / 2.0)), &x, reach)?;
            let p1 = centre + x * (reach / 2.0 - t1);
            let p2 = centre - x * (reach / 2.0 - t2);
            let shift = ((p1.coords + p2.coords) / 2.0 - centre.coords).dot(&x);
            Some((p1, n1, p2, n2, shift))
        };
        let (lo, hi) = self
            .depths
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), d| {
                (l.min(*d), h.max(*d))
            });
        let steps = ((hi - lo) / 0.001).round() as usize;
        let depths = (0..=steps).map(|i| lo + (hi - lo) * i as f64 / steps.max(1) as f64);
        let cone = self.friction.atan();
        let origin = Point3::from(tcp.translation.vector);
        depths
            .filter_map(|depth| {
                let (.., shift) = contacts(origin, depth)?;
                let grasp = Translation3::from(x * shift) * pose;
                // From the centred gripper the fingers must meet the same two contacts (a
                // surface between a finger's old and new start would be met first).
                let (p1, n1, p2, n2, off) = contacts(origin + x * shift, depth)?;
                let width = (p1 - p2).dot(&x);
                if off.abs() > 1e-6 || width > reach || width < self.min_width {
                    return None;
                }
                // The outward normal at p1 faces the finger coming from +x.
                let n1 = if n1.dot(&x) < 0.0 { -n1 } else { n1 };
                let score = cone_score(&-x, &n1, &n2, cone)?;
                if clash(object, grid, checker, rest, &grasp).is_some() {
                    return None;
                }
                Some(Grasp {
                    pose: grasp,
                    width,
                    score,
                    contacts: [p1.coords.into(), p2.coords.into()],
                    depth,
                    physics: None,
                })
            })
            .min_by(|a, b| {
                let moved =
                    |g: &Grasp| (g.pose.translation.vector - pose.translation.vector).norm();
                moved(a).total_cmp(&moved(b))
            })
    }
}

/// The antipodal score of contacts with outward normals `n1` (where the closing
/// direction `axis` enters) and `n2` (where it leaves): 1 − the larger angle to the
/// closing line over the cone's half angle; `None` outside the cone.
fn cone_score(axis: &Vector3<f64>, n1: &Vector3<f64>, n2: &Vector3<f64>, cone: f64) -> Option<f64> {
    // The exit normal is outward when it points along the closing direction.
    let n2 = if n2.dot(axis) < 0.0 { -n2 } else { *n2 };
    let (a1, a2) = (axis.angle(&-n1), axis.angle(&n2));
    (a1 <= cone && a2 <= cone).then(|| 1.0 - a1.max(a2) / cone)
}

enum Clash {
    Object,
    Table,
}

/// What the open gripper at `pose` (object frame) hits: the object (exact check past
/// the grid) or the table under the object resting as `rest`.
fn clash(
    object: &Object,
    grid: &SdfGrid,
    checker: &CollisionChecker,
    rest: &Pose,
    pose: &Pose,
) -> Option<Clash> {
    if checker.collides(object, grid, pose) {
        Some(Clash::Object)
    } else if checker.hits_table_exact(&(rest * pose)) {
        Some(Clash::Table)
    } else {
        None
    }
}

/// `v` turned by `angle` towards a direction at `azimuth` about it.
fn tilt(v: &Vector3<f64>, angle: f64, azimuth: f64) -> Vector3<f64> {
    let (e1, e2) = perpendiculars(v);
    let side = e1 * azimuth.cos() + e2 * azimuth.sin();
    (v * angle.cos() + side * angle.sin()).normalize()
}

/// Two unit vectors completing `v` (unit) to an orthonormal basis.
fn perpendiculars(v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if v.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = v.cross(&helper).normalize();
    (e1, v.cross(&e1))
}
