//! The one place where nalgebra (our API types) meets glam (the math types of parry3d
//! since 0.26, and of rapier3d). Keep every conversion here.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::math::{Pose3, Rot3, Vec3};

pub fn vec(p: &Point3<f64>) -> Vec3 {
    Vec3::new(p.x, p.y, p.z)
}

pub fn vector(v: &Vector3<f64>) -> Vec3 {
    Vec3::new(v.x, v.y, v.z)
}

pub fn pose(iso: &Isometry3<f64>) -> Pose3 {
    let q = iso.rotation.quaternion();
    Pose3::from_parts(
        vector(&iso.translation.vector),
        Rot3::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// The inverse of [`pose`].
pub fn isometry(pose: &Pose3) -> Isometry3<f64> {
    let (t, r) = (pose.translation, pose.rotation);
    Isometry3::from_parts(
        Vector3::new(t.x, t.y, t.z).into(),
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

/// A glam vector as a nalgebra point.
pub fn point(v: Vec3) -> Point3<f64> {
    Point3::new(v.x, v.y, v.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn pose_conversion_maps_points_identically() {
        let iso = Isometry3::from_parts(
            Vector3::new(0.1, -0.2, 0.3).into(),
            UnitQuaternion::from_euler_angles(0.3, -1.1, 2.0),
        );
        let p = Point3::new(0.05, 0.07, -0.02);
        let a = iso * p;
        let b = pose(&iso).transform_point(vec(&p));
        assert!((a - point(b)).norm() < 1e-12);
        let back = isometry(&pose(&iso));
        assert!((back.to_homogeneous() - iso.to_homogeneous()).norm() < 1e-12);
    }
}
