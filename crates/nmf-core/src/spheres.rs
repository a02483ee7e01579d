//! Sphere coverings of simple solids, for the fast collision models (gripper, robot
//! links). Every covering contains its solid by construction; tests check it on sampled
//! points.

use nalgebra::{Point3, Vector3};
use serde::Serialize;

use crate::Pose;

/// A sphere (centre in some frame, radius in metres).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Sphere {
    pub center: [f64; 3],
    pub radius: f64,
}

/// Covers the box of `half_extents` centred at `pose` with a grid of `tiling[k]` equal
/// cells per axis; each cell gets its circumscribed sphere. Spheres of one x column come
/// out together (x is the outer loop).
pub fn cover_box(half_extents: [f64; 3], pose: &Pose, tiling: [usize; 3]) -> Vec<Sphere> {
    let h = Vector3::from(half_extents);
    let n = tiling.map(|t| t.max(1));
    let cell = Vector3::new(
        2.0 * h.x / n[0] as f64,
        2.0 * h.y / n[1] as f64,
        2.0 * h.z / n[2] as f64,
    );
    let radius = cell.norm() / 2.0;
    let mut out = Vec::with_capacity(n[0] * n[1] * n[2]);
    for i in 0..n[0] {
        for j in 0..n[1] {
            for k in 0..n[2] {
                let local = Point3::new(
                    -h.x + (i as f64 + 0.5) * cell.x,
                    -h.y + (j as f64 + 0.5) * cell.y,
                    -h.z + (k as f64 + 0.5) * cell.z,
                );
                out.push(Sphere {
                    center: (pose * local).coords.into(),
                    radius,
                });
            }
        }
    }
    out
}

/// Covers a cylinder of `radius` and `length` along the z axis of `pose` (centred on its
/// origin): the cylinder is cut into slabs no thicker than its radius, and each slab gets
/// the sphere through its rim, radius √(r² + (s/2)²) for slab thickness s (at most 1.12 r).
pub fn cover_cylinder(radius: f64, length: f64, pose: &Pose) -> Vec<Sphere> {
    let slabs = (length / radius).ceil().max(1.0) as usize;
    let s = length / slabs as f64;
    let r = (radius * radius + s * s / 4.0).sqrt();
    (0..slabs)
        .map(|k| {
            let z = -length / 2.0 + (k as f64 + 0.5) * s;
            Sphere {
                center: (pose * Point3::new(0.0, 0.0, z)).coords.into(),
                radius: r,
            }
        })
        .collect()
}

/// The smallest sphere about the centroid of `spheres` that contains them all.
pub fn enclosing(spheres: &[Sphere]) -> Sphere {
    let n = spheres.len().max(1) as f64;
    let c = spheres
        .iter()
        .map(|s| Vector3::from(s.center))
        .sum::<Vector3<f64>>()
        / n;
    let radius = spheres
        .iter()
        .map(|s| (Vector3::from(s.center) - c).norm() + s.radius)
        .fold(0.0, f64::max);
    Sphere {
        center: c.into(),
        radius,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, UnitQuaternion};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn covered(spheres: &[Sphere], p: &Point3<f64>) -> bool {
        spheres
            .iter()
            .any(|s| (p - Point3::from(s.center)).norm() <= s.radius + 1e-12)
    }

    #[test]
    fn cylinders_are_covered() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let pose = Isometry3::from_parts(
            Vector3::new(0.1, -0.2, 0.3).into(),
            UnitQuaternion::from_euler_angles(0.4, 1.0, -0.3),
        );
        for (radius, length) in [(0.06, 0.17), (0.05, 0.01), (0.02, 0.5)] {
            let spheres = cover_cylinder(radius, length, &pose);
            assert!(spheres.iter().all(|s| s.radius <= radius * 1.119));
            for _ in 0..3000 {
                // Points on the mantle and on the caps.
                let a = rng.random_range(0.0..std::f64::consts::TAU);
                let z = rng.random_range(-length / 2.0..=length / 2.0);
                let rr = if rng.random::<bool>() {
                    radius
                } else {
                    radius * rng.random::<f64>().sqrt()
                };
                let zz = if rr < radius {
                    if rng.random::<bool>() {
                        length / 2.0
                    } else {
                        -length / 2.0
                    }
                } else {
                    z
                };
                let p = pose * Point3::new(rr * a.cos(), rr * a.sin(), zz);
                assert!(covered(&spheres, &p), "r {radius} l {length}: {p}");
            }
        }
    }
}
