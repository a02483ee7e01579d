//! Object families: shapes drawn from a seed, each with its parameters, for training one
//! model on many objects and trying it on others. Every shape is a closed, consistently
//! oriented mesh centred on its bounding box, and each is graspable within the hand's
//! 0.08 m opening: across a box's or a cylinder's narrow sides, an L's arm, or a bowl's or
//! a cup's rim.

use nalgebra::Point3;
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::RawMesh;
use crate::{Error, Object, Result};

/// Segments around the axis of the surfaces of revolution.
const SEGMENTS: usize = 48;

/// The kinds of shape a family draws from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ShapeKind {
    Box,
    Cylinder,
    Bowl,
    Cup,
    /// An L-shaped block: an L extruded.
    LBlock,
}

impl ShapeKind {
    pub const ALL: [ShapeKind; 5] = [
        ShapeKind::Box,
        ShapeKind::Cylinder,
        ShapeKind::Bowl,
        ShapeKind::Cup,
        ShapeKind::LBlock,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ShapeKind::Box => "box",
            ShapeKind::Cylinder => "cylinder",
            ShapeKind::Bowl => "bowl",
            ShapeKind::Cup => "cup",
            ShapeKind::LBlock => "l-block",
        }
    }
}

impl std::str::FromStr for ShapeKind {
    type Err = String;

    /// A kind by its [`ShapeKind::name`].
    fn from_str(s: &str) -> std::result::Result<ShapeKind, String> {
        ShapeKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                format!(
                    "{s:?} is not a shape kind; the kinds are {:?}",
                    ShapeKind::ALL.map(ShapeKind::name)
                )
            })
    }
}

/// One shape and its parameters (m).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Shape {
    /// Side lengths x, y, z.
    Box { size: [f64; 3] },
    /// A solid cylinder about z.
    Cylinder { radius: f64, height: f64 },
    /// A bowl about z whose outer wall flares from the base and is vertical at the rim;
    /// `wall` is the horizontal wall thickness, `base` the base's.
    Bowl {
        rim_radius: f64,
        base_radius: f64,
        height: f64,
        wall: f64,
        base: f64,
    },
    /// A straight-walled cup about z.
    Cup {
        radius: f64,
        height: f64,
        wall: f64,
        base: f64,
    },
    /// An L in the x-y plane (outer sides `width` along x and `length` along y, arms
    /// `arm` thick) extruded `depth` along z.
    LBlock {
        width: f64,
        length: f64,
        arm: f64,
        depth: f64,
    },
}

impl Shape {
    pub fn kind(&self) -> ShapeKind {
        match self {
            Shape::Box { .. } => ShapeKind::Box,
            Shape::Cylinder { .. } => ShapeKind::Cylinder,
            Shape::Bowl { .. } => ShapeKind::Bowl,
            Shape::Cup { .. } => ShapeKind::Cup,
            Shape::LBlock { .. } => ShapeKind::LBlock,
        }
    }

    /// A shape of `kind` with parameters drawn uniformly from the family's ranges.
    pub fn draw<R: Rng + ?Sized>(kind: ShapeKind, rng: &mut R) -> Shape {
        let mut u = |lo: f64, hi: f64| rng.random_range(lo..hi);
        match kind {
            // Two sides within the opening (with room for the fingers' approach), so the
            // box is graspable whichever face it lies on.
            ShapeKind::Box => Shape::Box {
                size: [u(0.025, 0.065), u(0.025, 0.065), u(0.04, 0.18)],
            },
            ShapeKind::Cylinder => Shape::Cylinder {
                radius: u(0.015, 0.032),
                height: u(0.04, 0.18),
            },
            // The open hand pinches a rim with one finger in the cavity: a taller bowl
            // or a narrower cup leaves it no room (measured with `nmf grasps`: bowls
            // 0.068–0.08 m high and cups of 0.032–0.037 m radius gave at most two anchors).
            ShapeKind::Bowl => {
                let rim_radius = u(0.055, 0.08);
                Shape::Bowl {
                    rim_radius,
                    base_radius: rim_radius * u(0.5, 0.7),
                    height: u(0.04, 0.062),
                    wall: u(0.004, 0.008),
                    base: u(0.005, 0.008),
                }
            }
            ShapeKind::Cup => Shape::Cup {
                radius: u(0.042, 0.058),
                height: u(0.06, 0.11),
                wall: u(0.004, 0.008),
                base: u(0.005, 0.01),
            },
            ShapeKind::LBlock => {
                let arm = u(0.025, 0.045);
                Shape::LBlock {
                    width: u(arm + 0.03, 0.14),
                    length: u(arm + 0.03, 0.14),
                    arm,
                    depth: u(0.03, 0.06),
                }
            }
        }
    }

    /// Whether every parameter is positive and finite and the shape is a solid (walls
    /// thinner than the radius, arms thinner than the sides, a bowl's base inside its
    /// rim).
    pub fn check(&self) -> std::result::Result<(), String> {
        // The lengths, and the pairs of them that must be in order (smaller first).
        type Named = (&'static str, f64);
        let (lengths, ordered): (Vec<Named>, Vec<(Named, Named)>) = match *self {
            Shape::Box { size } => (
                vec![
                    ("size x", size[0]),
                    ("size y", size[1]),
                    ("size z", size[2]),
                ],
                vec![],
            ),
            Shape::Cylinder { radius, height } => {
                (vec![("radius", radius), ("height", height)], vec![])
            }
            Shape::Bowl {
                rim_radius,
                base_radius,
                height,
                wall,
                base,
            } => (
                vec![
                    ("rim_radius", rim_radius),
                    ("base_radius", base_radius),
                    ("height", height),
                    ("wall", wall),
                    ("base", base),
                ],
                vec![
                    (("base_radius", base_radius), ("rim_radius", rim_radius)),
                    (("wall", wall), ("base_radius", base_radius)),
                    (("base", base), ("height", height)),
                ],
            ),
            Shape::Cup {
                radius,
                height,
                wall,
                base,
            } => (
                vec![
                    ("radius", radius),
                    ("height", height),
                    ("wall", wall),
                    ("base", base),
                ],
                vec![
                    (("wall", wall), ("radius", radius)),
                    (("base", base), ("height", height)),
                ],
            ),
            Shape::LBlock {
                width,
                length,
                arm,
                depth,
            } => (
                vec![
                    ("width", width),
                    ("length", length),
                    ("arm", arm),
                    ("depth", depth),
                ],
                vec![
                    (("arm", arm), ("width", width)),
                    (("arm", arm), ("length", length)),
                ],
            ),
        };
        if let Some((name, v)) = lengths.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
            return Err(format!("{name} = {v} must be a positive length"));
        }
        match ordered.iter().find(|((_, a), (_, b))| a >= b) {
            Some(((a, va), (b, vb))) => Err(format!("{a} = {va} must be less than {b} = {vb}")),
            None => Ok(()),
        }
    }

    /// The closed mesh, centred on its bounding box.
    pub fn mesh(&self) -> Result<RawMesh> {
        self.check()
            .map_err(|e| Error::param(self.kind().name(), e))?;
        let (mut vertices, triangles) = match *self {
            Shape::Box { size } => super::builtin::cuboid(size),
            Shape::Cylinder { radius, height } => {
                revolve(&[(radius, 0.0), (radius, height)], SEGMENTS)
            }
            Shape::Bowl {
                rim_radius,
                base_radius,
                height,
                wall,
                base,
            } => revolve(
                &bowl_profile(rim_radius, base_radius, height, wall, base, 10),
                SEGMENTS,
            ),
            Shape::Cup {
                radius,
                height,
                wall,
                base,
            } => revolve(
                &[
                    (radius, 0.0),
                    (radius, height),
                    (radius - wall, height),
                    (radius - wall, base),
                ],
                SEGMENTS,
            ),
            Shape::LBlock {
                width,
                length,
                arm,
                depth,
            } => extrude(
                &[
                    (0.0, 0.0),
                    (width, 0.0),
                    (width, arm),
                    (arm, arm),
                    (arm, length),
                    (0.0, length),
                ],
                depth,
            ),
        };
        let (lo, hi) = vertices.iter().fold(
            (
                Point3::from([f64::INFINITY; 3]),
                Point3::from([f64::NEG_INFINITY; 3]),
            ),
            |(lo, hi), p| (lo.inf(p), hi.sup(p)),
        );
        let centre = nalgebra::center(&lo, &hi).coords;
        for p in &mut vertices {
            *p -= centre;
        }
        Ok((vertices, triangles))
    }

    /// The object, called `name`.
    pub fn object(&self, name: &str) -> Result<Object> {
        let (v, t) = self.mesh()?;
        Object::from_triangles(name, v, t)
    }
}

/// The outer wall's radius at height `z` above the base of a bowl: it flares from the
/// base and is vertical at the rim, so the rim is a wall of constant thickness that the
/// fingers can pinch.
pub(super) fn bowl_outer_radius(rim_radius: f64, base_radius: f64, height: f64, z: f64) -> f64 {
    let s = z / height;
    base_radius + (rim_radius - base_radius) * (2.0 * s - s * s)
}

/// The bowl's profile (radius, height) from the outer base edge up the outer wall, over
/// the rim and down the inner wall to the inner base, `steps` segments a wall.
pub(super) fn bowl_profile(
    rim_radius: f64,
    base_radius: f64,
    height: f64,
    wall: f64,
    base: f64,
    steps: usize,
) -> Vec<(f64, f64)> {
    let outer = |z: f64| bowl_outer_radius(rim_radius, base_radius, height, z);
    let mut profile = vec![(base_radius, 0.0)];
    for i in 1..=steps {
        let z = height * i as f64 / steps as f64;
        profile.push((outer(z), z));
    }
    for i in (0..=steps).rev() {
        let z = base + (height - base) * i as f64 / steps as f64;
        profile.push((outer(z) - wall, z));
    }
    profile
}

/// The closed surface of revolution about z of a profile (radius, height) that starts on
/// the base (z = 0): a pole on the axis below its first point and one level with its last
/// closes it. Not centred.
pub(super) fn revolve(profile: &[(f64, f64)], segments: usize) -> RawMesh {
    let n = segments as u32;
    let mut vertices = vec![Point3::new(0.0, 0.0, 0.0)];
    for &(r, z) in profile {
        for j in 0..segments {
            let a = std::f64::consts::TAU * j as f64 / segments as f64;
            vertices.push(Point3::new(r * a.cos(), r * a.sin(), z));
        }
    }
    let top_pole = vertices.len() as u32;
    vertices.push(Point3::new(0.0, 0.0, profile[profile.len() - 1].1));
    let ring = |k: usize, j: u32| 1 + k as u32 * n + (j % n);
    let mut triangles = Vec::new();
    for j in 0..n {
        triangles.push([0, ring(0, j + 1), ring(0, j)]);
        for k in 0..profile.len() - 1 {
            triangles.push([ring(k, j), ring(k, j + 1), ring(k + 1, j + 1)]);
            triangles.push([ring(k, j), ring(k + 1, j + 1), ring(k + 1, j)]);
        }
        let last = profile.len() - 1;
        triangles.push([ring(last, j), ring(last, j + 1), top_pole]);
    }
    (vertices, triangles)
}

/// A simple polygon (counter-clockwise in x-y) extruded from z = 0 to `depth`: its caps
/// by ear clipping, a quad a side. Not centred.
fn extrude(polygon: &[(f64, f64)], depth: f64) -> RawMesh {
    let n = polygon.len() as u32;
    let vertices = [0.0, depth]
        .iter()
        .flat_map(|&z| polygon.iter().map(move |&(x, y)| Point3::new(x, y, z)))
        .collect();
    let mut triangles = Vec::new();
    for [a, b, c] in ear_clip(polygon) {
        triangles.push([a, c, b]); // the bottom faces −z
        triangles.push([a + n, b + n, c + n]);
    }
    for i in 0..n {
        let j = (i + 1) % n;
        triangles.push([i, j, j + n]);
        triangles.push([i, j + n, i + n]);
    }
    (vertices, triangles)
}

/// Triangles (counter-clockwise) of a simple counter-clockwise polygon.
fn ear_clip(polygon: &[(f64, f64)]) -> Vec<[u32; 3]> {
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let inside =
        |p, a, b, c| cross(a, b, p) >= 0.0 && cross(b, c, p) >= 0.0 && cross(c, a, p) >= 0.0;
    let mut left: Vec<u32> = (0..polygon.len() as u32).collect();
    let mut out = Vec::new();
    while left.len() > 3 {
        let m = left.len();
        let ear = (0..m).find(|&i| {
            let (a, b, c) = (left[(i + m - 1) % m], left[i], left[(i + 1) % m]);
            let [pa, pb, pc] = [a, b, c].map(|k| polygon[k as usize]);
            cross(pa, pb, pc) > 0.0
                && left
                    .iter()
                    .filter(|&&k| k != a && k != b && k != c)
                    .all(|&k| !inside(polygon[k as usize], pa, pb, pc))
        });
        // A simple polygon always has an ear; a degenerate one stops here.
        let Some(i) = ear else { break };
        out.push([left[(i + m - 1) % m], left[i], left[(i + 1) % m]]);
        left.remove(i);
    }
    if left.len() == 3 {
        out.push([left[0], left[1], left[2]]);
    }
    out
}

/// One member of a family: its name, its split and its shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Member {
    pub name: String,
    /// Whether it is in the held-out set (never trained on) rather than the training set.
    pub held_out: bool,
    pub shape: Shape,
}

/// `train` training and `held_out` held-out shapes drawn from `seed`, the kinds in turn
/// (so each set holds every kind when it is at least as large as `kinds`). Each name is
/// its kind and its index in the family, so no two members share one.
pub fn family(seed: u64, kinds: &[ShapeKind], train: usize, held_out: usize) -> Vec<Member> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..train + held_out)
        .map(|i| {
            let split = if i < train { i } else { i - train };
            let kind = kinds[split % kinds.len()];
            Member {
                name: format!("{}-{i:03}", kind.name()),
                held_out: i >= train,
                shape: Shape::draw(kind, &mut rng),
            }
        })
        .collect()
}

/// The mesh as Wavefront OBJ text (vertices at full precision, faces 1-based).
pub fn encode_obj(mesh: &RawMesh, w: &mut dyn std::io::Write) -> std::io::Result<()> {
    for p in &mesh.0 {
        writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
    }
    for t in &mesh.1 {
        writeln!(w, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn every_kind_is_a_clean_centred_solid_of_the_right_volume() {
        for m in family(7, &ShapeKind::ALL, 40, 10) {
            let o = m.shape.object(&m.name).unwrap();
            assert!(o.is_watertight(), "{}", m.name);
            assert!(o.warnings().is_empty(), "{}: {:?}", m.name, o.warnings());
            let (lo, hi) = o.bounds();
            assert!(
                (lo.coords + hi.coords).norm() < 1e-12,
                "{} is not centred",
                m.name
            );
            // The polygon of revolution's area is n/2 sin(2π/n) r² against π r².
            let ring = SEGMENTS as f64 / 2.0 * (2.0 * PI / SEGMENTS as f64).sin();
            let expected = match m.shape {
                Shape::Box { size } => Some(size.iter().product::<f64>()),
                Shape::Cylinder { radius, height } => Some(ring * radius * radius * height),
                Shape::Cup {
                    radius,
                    height,
                    wall,
                    base,
                } => Some(
                    ring * (radius * radius * height - (radius - wall).powi(2) * (height - base)),
                ),
                Shape::LBlock {
                    width,
                    length,
                    arm,
                    depth,
                } => Some((width * arm + (length - arm) * arm) * depth),
                Shape::Bowl { .. } => None,
            };
            assert!(o.volume() > 0.0, "{}", m.name);
            if let Some(v) = expected {
                assert!(
                    (o.volume() - v).abs() < 1e-9 * v.max(1e-6) + 1e-12,
                    "{}: {} against {v}",
                    m.name,
                    o.volume()
                );
            }
            // Graspable: some width within the 0.08 m opening.
            let e = o.extents();
            let narrow = match m.shape {
                Shape::Bowl { wall, .. } | Shape::Cup { wall, .. } => wall,
                Shape::LBlock { arm, .. } => arm,
                _ => e.min(),
            };
            assert!(narrow < 0.07, "{}: {e}", m.name);
        }
    }

    #[test]
    fn a_family_is_its_seed_and_its_sets_share_no_member() {
        let a = family(3, &ShapeKind::ALL, 10, 5);
        assert_eq!(a, family(3, &ShapeKind::ALL, 10, 5));
        assert_ne!(a, family(4, &ShapeKind::ALL, 10, 5));
        let names: std::collections::HashSet<_> = a.iter().map(|m| &m.name).collect();
        assert_eq!(names.len(), 15);
        assert_eq!(a.iter().filter(|m| m.held_out).count(), 5);
        // Every kind in both sets.
        for held_out in [false, true] {
            let kinds: std::collections::HashSet<_> = a
                .iter()
                .filter(|m| m.held_out == held_out)
                .map(|m| m.shape.kind())
                .collect();
            assert_eq!(kinds.len(), ShapeKind::ALL.len());
        }
    }

    #[test]
    fn a_cup_is_hollow_and_an_l_is_not_its_hull() {
        let cup = Shape::Cup {
            radius: 0.04,
            height: 0.1,
            wall: 0.005,
            base: 0.008,
        }
        .object("cup")
        .unwrap();
        assert!(!cup.contains(&Point3::new(0.0, 0.0, 0.0)));
        assert!(cup.contains(&Point3::new(0.0, 0.0, -0.05 + 0.004)));
        assert!(cup.contains(&Point3::new(0.0375, 0.0, 0.0)));
        let l = Shape::LBlock {
            width: 0.1,
            length: 0.08,
            arm: 0.03,
            depth: 0.04,
        }
        .object("l")
        .unwrap();
        // The L's inner corner region (x, y beyond the arms) is outside.
        assert!(!l.contains(&Point3::new(0.03, 0.03, 0.0)));
        assert!(l.contains(&Point3::new(-0.04, -0.03, 0.0)));
    }

    #[test]
    fn impossible_shapes_are_refused() {
        let e = Shape::Cup {
            radius: 0.03,
            height: 0.1,
            wall: 0.04,
            base: 0.01,
        }
        .mesh()
        .unwrap_err()
        .to_string();
        assert!(e.contains("wall"), "{e}");
        assert!(
            Shape::Box {
                size: [0.1, f64::NAN, 0.1]
            }
            .mesh()
            .is_err()
        );
    }

    #[test]
    fn the_obj_text_reads_back_as_the_mesh() {
        let mesh = Shape::draw(ShapeKind::LBlock, &mut ChaCha8Rng::seed_from_u64(1))
            .mesh()
            .unwrap();
        let mut text = Vec::new();
        encode_obj(&mesh, &mut text).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("l.obj");
        std::fs::write(&path, &text).unwrap();
        // The OBJ reader keeps single precision: the same solid to a few nanometres.
        let o = Object::load(&path, 1.0).unwrap();
        let m = Object::from_triangles("l", mesh.0, mesh.1).unwrap();
        assert!(o.is_watertight() && o.warnings().is_empty());
        assert_eq!(o.triangles().len(), m.triangles().len());
        assert!((o.volume() - m.volume()).abs() < 1e-6 * m.volume());
        assert!((o.extents() - m.extents()).norm() < 1e-8);
    }
}
