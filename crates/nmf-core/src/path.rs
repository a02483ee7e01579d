//! Path length of a gripper trajectory (paper eq. 1): the sum over consecutive poses of
//! the mean distance the gripper keypoints move.

use crate::{Pose, gripper::KEYPOINTS};
use nalgebra::Point3;

/// Mean keypoint displacement between two gripper poses: (1/m) Σ_{x∈M} ‖(R_a x + T_a) −
/// (R_b x + T_b)‖. This is also the planner's distance and the anchor-grasp distance.
pub fn step_length(a: &Pose, b: &Pose) -> f64 {
    KEYPOINTS
        .iter()
        .map(|k| {
            let x = Point3::from(*k);
            (a * x - b * x).norm()
        })
        .sum::<f64>()
        / KEYPOINTS.len() as f64
}

/// Total path length of a pose sequence (0 for fewer than two poses).
pub fn path_length(poses: &[Pose]) -> f64 {
    poses.windows(2).map(|w| step_length(&w[0], &w[1])).sum()
}

/// The remaining path length at every waypoint of a trajectory that runs from its start
/// to the grasp (the last pose): `out[k]` is the length from `poses[k]` to the end, so
/// the grasp gets 0 and the start gets the whole length. In the paper's indexing (g_0
/// the grasp, g_t the start) this is V(g_{t−k}).
pub fn remaining_path_lengths(poses: &[Pose]) -> Vec<f64> {
    let mut out = vec![0.0; poses.len()];
    for k in (0..poses.len().saturating_sub(1)).rev() {
        out[k] = out[k + 1] + step_length(&poses[k], &poses[k + 1]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Gripper, se3::interpolate};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    use std::f64::consts::PI;

    /// Rotation by `angle` about axis `axis` through the TCP of the gripper at `base`.
    fn about_tcp(base: &Pose, axis: nalgebra::Unit<Vector3<f64>>, angle: f64) -> Pose {
        base * Gripper::tcp()
            * Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&axis, angle),
            )
            * Gripper::tcp().inverse()
    }

    #[test]
    fn pure_translation_moves_every_keypoint_by_its_length() {
        let a = Isometry3::from_parts(
            Translation3::new(0.1, 0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.3, 0.2, 0.1),
        );
        let b = Isometry3::translation(0.3, 0.0, 0.0) * a;
        assert!((step_length(&a, &b) - 0.3).abs() < 1e-12);
        // Split into steps the lengths add up.
        let path: Vec<Pose> = (0..=10)
            .map(|i| interpolate(&a, &b, i as f64 / 10.0))
            .collect();
        assert!((path_length(&path) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn rotation_about_the_tcp_z_axis() {
        // Keypoints on the z axis stay put; the four finger keypoints are 0.0527 m from
        // the axis. One step of angle θ moves them by the chord 2·0.0527·sin(θ/2); many
        // small steps approach the arc 0.0527·θ. The mean is over 6 keypoints.
        let a = Pose::identity();
        let flip = about_tcp(&a, Vector3::z_axis(), PI);
        assert!((step_length(&a, &flip) - 4.0 / 6.0 * 2.0 * 0.0527).abs() < 1e-12);
        let n = 1000;
        let arc: Vec<Pose> = (0..=n)
            .map(|i| about_tcp(&a, Vector3::z_axis(), PI * i as f64 / n as f64))
            .collect();
        let want = 4.0 / 6.0 * 0.0527 * PI;
        assert!(
            (path_length(&arc) - want).abs() < 1e-6,
            "{}",
            path_length(&arc)
        );
        // The flip about z is how anchor grasps get their twins: a 180° rotation about
        // the gripper z axis through the flange moves the same keypoints the same way.
        let flip_flange = a * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI);
        assert!((step_length(&a, &flip_flange) - step_length(&a, &flip)).abs() < 1e-12);
    }

    #[test]
    fn rotation_about_the_tcp_x_axis() {
        // About the x axis through the TCP each keypoint (x, 0, z) turns on a circle of
        // radius |z − 0.1034|: chords 2·r·sin(θ/2).
        let theta = 0.7;
        let a = Pose::identity();
        let b = about_tcp(&a, Vector3::x_axis(), theta);
        let want = crate::gripper::KEYPOINTS
            .iter()
            .map(|k| 2.0 * (k[2] - crate::gripper::TCP_Z).abs() * (theta / 2.0).sin())
            .sum::<f64>()
            / 6.0;
        assert!((step_length(&a, &b) - want).abs() < 1e-12);
    }

    #[test]
    fn remaining_lengths_count_down_to_the_grasp() {
        let poses: Vec<Pose> = [0.0, 0.1, 0.3, 0.6]
            .iter()
            .map(|&x| Isometry3::translation(x, 0.0, 0.0))
            .collect();
        let r = remaining_path_lengths(&poses);
        let want = [0.6, 0.5, 0.3, 0.0];
        for (a, b) in r.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{r:?}");
        }
        assert!((r[0] - path_length(&poses)).abs() < 1e-12);
        assert!(remaining_path_lengths(&[]).is_empty());
        assert_eq!(remaining_path_lengths(&poses[..1]), vec![0.0]);
    }
}
