//! The one place where nalgebra (our API types) meets glam (parry3d's math types since
//! parry 0.26). Keep every conversion here.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::math::{Pose3, Rot3, Vec3};

pub(crate) fn vec(p: &Point3<f64>) -> Vec3 {
    Vec3::new(p.x, p.y, p.z)
}

pub(crate) fn vector(v: &Vector3<f64>) -> Vec3 {
    Vec3::new(v.x, v.y, v.z)
}

pub(crate) fn pose(iso: &Isometry3<f64>) -> Pose3 {
    let q = iso.rotation.quaternion();
    Pose3::from_parts(
        vector(&iso.translation.vector),
        Rot3::from_xyzw(q.i, q.j, q.k, q.w),
    )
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
        assert!((a - Point3::new(b.x, b.y, b.z)).norm() < 1e-12);
    }
}
