//! SE(3) toolkit: the 6D rotation representation (Zhou et al. 2019), the 9-number pose
//! vector the networks take, geodesic rotation angles, uniform random rotations and
//! poses, and pose interpolation (lerp for translation, slerp for rotation).

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, RngExt};

use crate::{Error, Result};

/// A rigid pose; `Pose * p` maps a point from the local frame to the parent frame.
pub type Pose = Isometry3<f64>;

/// Builds a pose from a translation and a unit quaternion given as `[w, x, y, z]`.
pub fn pose_from_parts(translation: [f64; 3], quaternion_wxyz: [f64; 4]) -> Result<Pose> {
    let [w, x, y, z] = quaternion_wxyz;
    let q = nalgebra::Quaternion::new(w, x, y, z);
    let n = q.norm();
    if !(n.is_finite() && n > 1e-9) || translation.iter().any(|v| !v.is_finite()) {
        return Err(Error::param(
            "pose",
            format!(
                "translation {translation:?} / quaternion {quaternion_wxyz:?} is not a finite pose"
            ),
        ));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(translation[0], translation[1], translation[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// The 6D representation of a rotation: its first two columns, column-major
/// `[r11, r21, r31, r12, r22, r32]`.
pub fn rot6d_from_rotation(r: &UnitQuaternion<f64>) -> [f64; 6] {
    let m = r.to_rotation_matrix();
    let m = m.matrix();
    [
        m[(0, 0)],
        m[(1, 0)],
        m[(2, 0)],
        m[(0, 1)],
        m[(1, 1)],
        m[(2, 1)],
    ]
}

/// The rotation a 6D representation stands for, by Gram–Schmidt: the first column is
/// normalised, the second made orthogonal to it and normalised, the third is their cross
/// product. Any 6 numbers whose two 3-vectors are finite, non-zero and not parallel give
/// a rotation (this is what makes the representation continuous for learning).
pub fn rotation_from_rot6d(r6: &[f64; 6]) -> Result<UnitQuaternion<f64>> {
    let a1 = Vector3::new(r6[0], r6[1], r6[2]);
    let a2 = Vector3::new(r6[3], r6[4], r6[5]);
    if !(a1.iter().chain(a2.iter()).all(|v| v.is_finite())) {
        return Err(Error::DegenerateRotation(format!(
            "non-finite values {r6:?}"
        )));
    }
    let n1 = a1.norm();
    if n1 < 1e-12 {
        return Err(Error::DegenerateRotation("first column is zero".into()));
    }
    let b1 = a1 / n1;
    let u2 = a2 - b1 * b1.dot(&a2);
    let n2 = u2.norm();
    if n2 < 1e-12 * a2.norm().max(1.0) {
        return Err(Error::DegenerateRotation(
            "second column is zero or parallel to the first".into(),
        ));
    }
    let b2 = u2 / n2;
    let b3 = b1.cross(&b2);
    let m = Matrix3::from_columns(&[b1, b2, b3]);
    Ok(UnitQuaternion::from_rotation_matrix(
        &Rotation3::from_matrix_unchecked(m),
    ))
}

/// The 9-number network input of a pose: the 6D rotation representation followed by the
/// translation, `[r11, r21, r31, r12, r22, r32, tx, ty, tz]`.
pub fn pose_to_vec9(p: &Pose) -> [f64; 9] {
    let r = rot6d_from_rotation(&p.rotation);
    let t = p.translation.vector;
    [r[0], r[1], r[2], r[3], r[4], r[5], t.x, t.y, t.z]
}

/// The pose a 9-number vector stands for (rotation by Gram–Schmidt, see
/// [`rotation_from_rot6d`]).
pub fn pose_from_vec9(v: &[f64; 9]) -> Result<Pose> {
    let r6 = [v[0], v[1], v[2], v[3], v[4], v[5]];
    let rot = rotation_from_rot6d(&r6)?;
    if !(v[6].is_finite() && v[7].is_finite() && v[8].is_finite()) {
        return Err(Error::param(
            "pose",
            format!("non-finite translation in {v:?}"),
        ));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(v[6], v[7], v[8]),
        rot,
    ))
}

/// The homogeneous 4×4 matrix of a pose, row-major (`m[row][col]`), as the JSON files
/// write it.
pub fn pose_to_matrix(p: &Pose) -> [[f64; 4]; 4] {
    let m = p.to_homogeneous();
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

/// The pose of a row-major homogeneous 4×4 matrix; the rotation block must be a rotation
/// (orthonormal, determinant +1) to within 1e-6.
pub fn pose_from_matrix(m: &[[f64; 4]; 4]) -> Result<Pose> {
    let h = Matrix4::from_fn(|r, c| m[r][c]);
    if !h.iter().all(|v| v.is_finite()) {
        return Err(Error::param("pose matrix", "non-finite entries"));
    }
    let r: Matrix3<f64> = h.fixed_view::<3, 3>(0, 0).into_owned();
    let orth = (r.transpose() * r - Matrix3::identity()).abs().max();
    if orth > 1e-6
        || r.determinant() < 0.0
        || (h.row(3) - Matrix4::identity().row(3)).abs().max() > 1e-9
    {
        return Err(Error::param(
            "pose matrix",
            "the rotation block is not a rotation or the last row is not [0, 0, 0, 1]",
        ));
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok(Isometry3::from_parts(
        Translation3::new(h[(0, 3)], h[(1, 3)], h[(2, 3)]),
        rot,
    ))
}

/// `#[serde(serialize_with = "nmf_core::se3::serialize_pose")]`: a pose written as its
/// row-major 4×4 matrix, the form of every JSON file nmf writes.
pub fn serialize_pose<S: serde::Serializer>(
    p: &Pose,
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    serde::Serialize::serialize(&pose_to_matrix(p), s)
}

/// Geodesic angle (radians, in [0, π]) of the rotation taking `a` to `b`.
pub fn rotation_angle(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    // 2·atan2(|v|, |w|) of the relative quaternion is exact near 0 and near π, unlike
    // acos of the trace.
    let rel = a.inverse() * b;
    let q = rel.quaternion();
    2.0 * q.vector().norm().atan2(q.w.abs())
}

/// A rotation drawn uniformly from SO(3) (Shoemake's method: a uniform point on S³).
pub fn random_rotation<R: Rng + ?Sized>(rng: &mut R) -> UnitQuaternion<f64> {
    let u1: f64 = rng.random();
    let u2: f64 = rng.random();
    let u3: f64 = rng.random();
    let tau = std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let q = nalgebra::Quaternion::new(
        b * (tau * u3).cos(),
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
    );
    UnitQuaternion::from_quaternion(q)
}

/// A pose with a uniform random rotation and a translation uniform in the box
/// `[lo, hi]` (per axis; `lo[i] <= hi[i]`).
pub fn random_pose<R: Rng + ?Sized>(rng: &mut R, lo: [f64; 3], hi: [f64; 3]) -> Pose {
    let t = Translation3::new(
        lerp(lo[0], hi[0], rng.random()),
        lerp(lo[1], hi[1], rng.random()),
        lerp(lo[2], hi[2], rng.random()),
    );
    Isometry3::from_parts(t, random_rotation(rng))
}

fn lerp(a: f64, b: f64, t: f64) -> f64 {
    a + (b - a) * t
}

/// Interpolates from `a` (t = 0) to `b` (t = 1): translation linearly, rotation along the
/// shorter great arc (slerp), which is the planner's edge between two poses.
pub fn interpolate(a: &Pose, b: &Pose, t: f64) -> Pose {
    // nalgebra's slerp flips the sign of one quaternion when their dot product is
    // negative, so the two are never antipodal and slerp cannot fail.
    a.lerp_slerp(b, t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;

    fn quat() -> impl Strategy<Value = UnitQuaternion<f64>> {
        (-PI..PI, -PI..PI, -PI..PI).prop_map(|(r, p, y)| UnitQuaternion::from_euler_angles(r, p, y))
    }

    proptest! {
        #[test]
        fn rot6d_round_trip(q in quat()) {
            let back = rotation_from_rot6d(&rot6d_from_rotation(&q)).unwrap();
            prop_assert!(rotation_angle(&q, &back) < 1e-9);
        }

        #[test]
        fn gram_schmidt_gives_a_rotation(v in proptest::array::uniform6(-2.0f64..2.0)) {
            prop_assume!(Vector3::new(v[0], v[1], v[2]).norm() > 1e-3);
            prop_assume!(Vector3::new(v[0], v[1], v[2]).normalize()
                .cross(&Vector3::new(v[3], v[4], v[5])).norm() > 1e-3);
            let q = rotation_from_rot6d(&v).unwrap();
            let m = q.to_rotation_matrix().into_inner();
            prop_assert!((m.transpose() * m - Matrix3::identity()).abs().max() < 1e-9);
            prop_assert!((m.determinant() - 1.0).abs() < 1e-9);
            // The first column keeps the direction of the first 3-vector.
            let a1 = Vector3::new(v[0], v[1], v[2]).normalize();
            prop_assert!((m.column(0) - a1).norm() < 1e-9);
        }

        #[test]
        fn vec9_round_trip(q in quat(), t in proptest::array::uniform3(-1.0f64..1.0)) {
            let p = Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), q);
            let back = pose_from_vec9(&pose_to_vec9(&p)).unwrap();
            prop_assert!((back.translation.vector - p.translation.vector).norm() < 1e-12);
            prop_assert!(rotation_angle(&back.rotation, &p.rotation) < 1e-9);
        }

        #[test]
        fn matrix_round_trip(q in quat(), t in proptest::array::uniform3(-1.0f64..1.0)) {
            let p = Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), q);
            let back = pose_from_matrix(&pose_to_matrix(&p)).unwrap();
            prop_assert!((back.to_homogeneous() - p.to_homogeneous()).abs().max() < 1e-12);
        }

        #[test]
        fn geodesic_angle_matches_axis_angle(axis in proptest::array::uniform3(-1.0f64..1.0), angle in 0.0f64..PI) {
            let axis = Vector3::from(axis);
            prop_assume!(axis.norm() > 1e-3);
            let a = UnitQuaternion::from_euler_angles(0.2, 0.4, -0.7);
            let b = a * UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
            prop_assert!((rotation_angle(&a, &b) - angle).abs() < 1e-9);
            prop_assert!((rotation_angle(&b, &a) - angle).abs() < 1e-9);
        }

        #[test]
        fn interpolation_is_geodesic(qa in quat(), qb in quat(), t in 0.0f64..1.0) {
            let a = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.0), qa);
            let b = Isometry3::from_parts(Translation3::new(1.0, -2.0, 0.5), qb);
            let m = interpolate(&a, &b, t);
            let total = rotation_angle(&qa, &qb);
            prop_assert!((rotation_angle(&qa, &m.rotation) - t * total).abs() < 1e-7);
            prop_assert!((rotation_angle(&m.rotation, &qb) - (1.0 - t) * total).abs() < 1e-7);
            prop_assert!((m.translation.vector - Vector3::new(t, -2.0 * t, 0.5 * t)).norm() < 1e-12);
        }
    }

    #[test]
    fn degenerate_rot6d_is_an_error() {
        assert!(rotation_from_rot6d(&[0.0; 6]).is_err());
        assert!(rotation_from_rot6d(&[1.0, 0.0, 0.0, 2.0, 0.0, 0.0]).is_err());
        assert!(rotation_from_rot6d(&[f64::NAN, 0.0, 0.0, 0.0, 1.0, 0.0]).is_err());
        let q = rotation_from_rot6d(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]).unwrap();
        assert!(rotation_angle(&q, &UnitQuaternion::identity()) < 1e-12);
    }

    #[test]
    fn vec9_layout_is_column_major() {
        // 90° about z: x → y, so the first column is (0, 1, 0), the second (−1, 0, 0).
        let p = Isometry3::from_parts(
            Translation3::new(1.0, 2.0, 3.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI / 2.0),
        );
        let v = pose_to_vec9(&p);
        let want = [0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 1.0, 2.0, 3.0];
        for (a, b) in v.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{v:?}");
        }
    }

    #[test]
    fn flip_is_180_degrees_and_interpolates() {
        let a = Pose::identity();
        let b = Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI),
        );
        assert!((rotation_angle(&a.rotation, &b.rotation) - PI).abs() < 1e-12);
        let m = interpolate(&a, &b, 0.5);
        assert!((rotation_angle(&a.rotation, &m.rotation) - PI / 2.0).abs() < 1e-9);
    }

    #[test]
    fn random_rotations_are_uniform() {
        // For the Haar measure the rotation angle has density (1 − cos θ)/π, mean
        // π/2 + 2/π, and E[R] = 0.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 40_000;
        let mut mean_angle = 0.0;
        let mut mean_m = Matrix3::zeros();
        for _ in 0..n {
            let q = random_rotation(&mut rng);
            mean_angle += q.angle() / n as f64;
            mean_m += q.to_rotation_matrix().into_inner() / n as f64;
        }
        assert!(
            (mean_angle - (PI / 2.0 + 2.0 / PI)).abs() < 0.01,
            "{mean_angle}"
        );
        assert!(mean_m.abs().max() < 0.02, "{mean_m}");
    }

    #[test]
    fn random_pose_is_seeded_and_in_bounds() {
        let draw = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            (0..100)
                .map(|_| random_pose(&mut rng, [-1.0, 0.0, 2.0], [1.0, 0.5, 2.0]))
                .collect::<Vec<_>>()
        };
        let (a, b, c) = (draw(1), draw(1), draw(2));
        assert_eq!(a, b);
        assert_ne!(a, c);
        for p in &a {
            let t = p.translation.vector;
            assert!((-1.0..=1.0).contains(&t.x) && (0.0..=0.5).contains(&t.y) && t.z == 2.0);
        }
    }
}
