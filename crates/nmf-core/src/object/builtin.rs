//! The built-in objects: four boxes of clearly different proportions, each graspable
//! across at least one pair of faces within the 0.08 m opening, and a watertight bowl
//! with a wall thickness, graspable at its rim. Each is centred on its bounding box.

use nalgebra::Point3;

use super::RawMesh;

/// Names of the built-in objects.
pub const BUILTIN_OBJECTS: [&str; 5] = ["box_a", "box_b", "box_c", "box_d", "bowl"];

/// A built-in object's description for listings.
#[derive(Clone, Copy, Debug)]
pub struct BuiltinInfo {
    pub name: &'static str,
    pub description: &'static str,
}

/// Box side lengths (x, y, z) in metres. Two sides of each are within the opening, so
/// each box is graspable from above whichever face it lies on most often (its largest).
const BOXES: [(&str, [f64; 3], &str); 4] = [
    (
        "box_a",
        [0.05, 0.05, 0.12],
        "square prism, graspable across x or y (0.05 m)",
    ),
    (
        "box_b",
        [0.04, 0.065, 0.18],
        "long slab, graspable across x (0.04 m) or y (0.065 m)",
    ),
    (
        "box_c",
        [0.03, 0.065, 0.11],
        "thin book, graspable across x (0.03 m) or y (0.065 m)",
    ),
    (
        "box_d",
        [0.065, 0.065, 0.065],
        "cube, graspable across any pair of faces (0.065 m)",
    ),
];

/// Bowl: outer rim radius, base radius, height, horizontal wall thickness, base
/// thickness (m), and the number of segments around the axis.
const BOWL_RIM_RADIUS: f64 = 0.07;
const BOWL_BASE_RADIUS: f64 = 0.04;
const BOWL_HEIGHT: f64 = 0.055;
const BOWL_WALL: f64 = 0.005;
const BOWL_BASE: f64 = 0.006;
const BOWL_SEGMENTS: usize = 48;
const BOWL_PROFILE_STEPS: usize = 10;

impl BuiltinInfo {
    /// All built-ins in the order of [`BUILTIN_OBJECTS`].
    pub fn all() -> Vec<BuiltinInfo> {
        let mut out: Vec<BuiltinInfo> = BOXES
            .iter()
            .map(|&(name, _, description)| BuiltinInfo { name, description })
            .collect();
        out.push(BuiltinInfo {
            name: "bowl",
            description: "bowl, 0.14 m across and 0.055 m high, 5 mm wall; graspable at the rim",
        });
        out
    }
}

pub(super) fn mesh(name: &str) -> Option<RawMesh> {
    if name == "bowl" {
        return Some(bowl());
    }
    BOXES
        .iter()
        .find(|b| b.0 == name)
        .map(|&(_, size, _)| cuboid(size))
}

pub(super) fn cuboid(size: [f64; 3]) -> RawMesh {
    let h = size.map(|s| s / 2.0);
    // Vertex i has coordinate +h on axis k when bit k of i is set.
    let vertices = (0..8)
        .map(|i| {
            let s = |k: usize| if i & (1 << k) != 0 { h[k] } else { -h[k] };
            Point3::new(s(0), s(1), s(2))
        })
        .collect();
    // Faces as quads (v0, v1, v2, v3) counter-clockwise seen from outside.
    let quads = [
        [0, 4, 6, 2], // −x
        [1, 3, 7, 5], // +x
        [0, 1, 5, 4], // −y
        [2, 6, 7, 3], // +y
        [0, 2, 3, 1], // −z
        [4, 5, 7, 6], // +z
    ];
    let triangles = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    (vertices, triangles)
}

/// The family's bowl at the built-in's sizes, centred on its height.
fn bowl() -> RawMesh {
    let profile = super::family::bowl_profile(
        BOWL_RIM_RADIUS,
        BOWL_BASE_RADIUS,
        BOWL_HEIGHT,
        BOWL_WALL,
        BOWL_BASE,
        BOWL_PROFILE_STEPS,
    );
    let (mut vertices, triangles) = super::family::revolve(&profile, BOWL_SEGMENTS);
    let z0 = -BOWL_HEIGHT / 2.0;
    for p in &mut vertices {
        p.z += z0;
    }
    (vertices, triangles)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Object;

    #[test]
    fn builtins_are_clean_watertight_solids() {
        for name in BUILTIN_OBJECTS {
            let o = Object::builtin(name).unwrap();
            assert!(o.is_watertight(), "{name}");
            assert!(o.warnings().is_empty(), "{name}: {:?}", o.warnings());
            let (lo, hi) = o.bounds();
            assert!(
                (lo + hi.coords).coords.norm() < 1e-12,
                "{name} is not centred"
            );
            assert!(o.volume() > 0.0);
        }
    }

    #[test]
    fn boxes_fit_the_gripper_and_differ() {
        let mut ratios = Vec::new();
        for (name, size, _) in BOXES {
            let o = Object::builtin(name).unwrap();
            let e = o.extents();
            assert!((e - nalgebra::Vector3::from(size)).norm() < 1e-12);
            assert!(size.iter().any(|&s| s < 0.07), "{name} is not graspable");
            assert!((o.volume() - size.iter().product::<f64>()).abs() < 1e-12);
            let mut s = size;
            s.sort_by(f64::total_cmp);
            ratios.push([s[1] / s[0], s[2] / s[0]]);
        }
        for i in 0..ratios.len() {
            for j in 0..i {
                let d = (ratios[i][0] - ratios[j][0]).abs() + (ratios[i][1] - ratios[j][1]).abs();
                assert!(d > 0.5, "boxes {i} and {j} have similar proportions");
            }
        }
    }

    #[test]
    fn bowl_is_hollow_with_a_thin_rim() {
        let o = Object::builtin("bowl").unwrap();
        let z0 = -BOWL_HEIGHT / 2.0;
        // The centre of the cavity is outside the solid; the wall and the base are inside.
        assert!(!o.contains(&Point3::new(0.0, 0.0, z0 + 0.03)));
        assert!(o.contains(&Point3::new(0.0, 0.0, z0 + BOWL_BASE / 2.0)));
        // Mid-wall just below the rim: inside, half a wall deep.
        let z = BOWL_HEIGHT - 0.005;
        let outer = super::super::family::bowl_outer_radius(
            BOWL_RIM_RADIUS,
            BOWL_BASE_RADIUS,
            BOWL_HEIGHT,
            z,
        );
        let mid = Point3::new(outer - BOWL_WALL / 2.0, 0.0, z0 + z);
        assert!(o.contains(&mid));
        assert!(
            (o.signed_distance(&mid) + BOWL_WALL / 2.0).abs() < 2e-4,
            "{}",
            o.signed_distance(&mid)
        );
        assert!((o.extents().x - 2.0 * BOWL_RIM_RADIUS).abs() < 1e-9);
    }
}
