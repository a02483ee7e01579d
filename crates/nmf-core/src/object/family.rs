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
    /// A cup with a handle.
    Mug,
}

impl ShapeKind {
    pub const ALL: [ShapeKind; 6] = [
        ShapeKind::Box,
        ShapeKind::Cylinder,
        ShapeKind::Bowl,
        ShapeKind::Cup,
        ShapeKind::LBlock,
        ShapeKind::Mug,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ShapeKind::Box => "box",
            ShapeKind::Cylinder => "cylinder",
            ShapeKind::Bowl => "bowl",
            ShapeKind::Cup => "cup",
            ShapeKind::LBlock => "l-block",
            ShapeKind::Mug => "mug",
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
    /// A straight-walled cup about z with a handle on its +x side: a bar of
    /// `handle_thickness` (vertical) by `handle_width` (around the wall, whole segments of
    /// the wall) bent in a half circle from the wall back to the wall, its two ends
    /// `handle_span` apart (centre to centre) about mid-height; it stands out
    /// (handle_span + handle_thickness) / 2 from the wall.
    Mug {
        radius: f64,
        height: f64,
        wall: f64,
        base: f64,
        handle_span: f64,
        handle_thickness: f64,
        handle_width: f64,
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
            Shape::Mug { .. } => ShapeKind::Mug,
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
            // A coffee mug's proportions: the cup's ranges, a handle of half to
            // three-fifths the height standing out about 3 cm.
            ShapeKind::Mug => {
                let height = u(0.07, 0.11);
                Shape::Mug {
                    radius: u(0.042, 0.058),
                    height,
                    wall: u(0.004, 0.008),
                    base: u(0.005, 0.01),
                    handle_span: height * u(0.45, 0.6),
                    handle_thickness: u(0.008, 0.012),
                    handle_width: u(0.012, 0.02),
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
            Shape::Mug {
                radius,
                height,
                wall,
                base,
                handle_span,
                handle_thickness,
                handle_width,
            } => (
                vec![
                    ("radius", radius),
                    ("height", height),
                    ("wall", wall),
                    ("base", base),
                    ("handle_span", handle_span),
                    ("handle_thickness", handle_thickness),
                    ("handle_width", handle_width),
                ],
                vec![
                    (("wall", wall), ("radius", radius)),
                    (("base", base), ("height", height)),
                    (
                        ("handle_thickness", handle_thickness),
                        ("handle_span", handle_span),
                    ),
                    (
                        (
                            "handle_span + handle_thickness",
                            handle_span + handle_thickness,
                        ),
                        ("height", height),
                    ),
                    (("handle_width", handle_width), ("radius", radius)),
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
            Shape::Mug {
                radius,
                height,
                wall,
                base,
                handle_span,
                handle_thickness,
                handle_width,
            } => mug(
                radius,
                height,
                wall,
                base,
                handle_span,
                handle_thickness,
                handle_width,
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

/// Segments of the handle's half circle.
const HANDLE_SEGMENTS: usize = 16;

/// The mug of [`Shape::Mug`]: the cup revolved with its outer wall cut into rows at the
/// handle's two ends; the wall's quads there are taken out and joined by the handle, a
/// tube whose cross-section is those quads' outline, swept in a half circle about the
/// horizontal axis between the ends (each outline point keeps its offset from the wall
/// and turns about the axis by its height above it, so the far end lands exactly on the
/// lower quads). One closed surface with one hole through it.
#[allow(clippy::too_many_arguments)]
fn mug(
    radius: f64,
    height: f64,
    wall: f64,
    base: f64,
    span: f64,
    thickness: f64,
    width: f64,
) -> RawMesh {
    let (upper, lower) = (height / 2.0 + span / 2.0, height / 2.0 - span / 2.0);
    let h = thickness / 2.0;
    // Rings 1–2 bound the lower end's row, rings 3–4 the upper end's.
    let profile = [
        (radius, 0.0),
        (radius, lower - h),
        (radius, lower + h),
        (radius, upper - h),
        (radius, upper + h),
        (radius, height),
        (radius - wall, height),
        (radius - wall, base),
    ];
    let (mut vertices, triangles) = revolve(&profile, SEGMENTS);
    let n = SEGMENTS as u32;
    let ring = |k: u32, j: u32| 1 + k * n + (j % n);
    // Whole wall segments about the +x axis.
    let step = std::f64::consts::TAU * radius / SEGMENTS as f64;
    let columns = ((width / step).round() as u32).max(1);
    let first = n - columns / 2;
    let cut: std::collections::HashSet<[u32; 2]> = (0..columns)
        .flat_map(|c| [[1, first + c], [3, first + c]])
        .map(|[k, j]| [k, j % n])
        .collect();
    // The revolved wall's quad (row k, column j) is its two triangles; keep the others.
    let mut triangles: Vec<[u32; 3]> = triangles
        .into_iter()
        .filter(|t| {
            !cut.iter().any(|&[k, j]| {
                let quad = [
                    ring(k, j),
                    ring(k, j + 1),
                    ring(k + 1, j + 1),
                    ring(k + 1, j),
                ];
                t.iter().all(|v| quad.contains(v))
            })
        })
        .collect();
    // The upper end's outline, round the quads: its lower edge left to right, its upper
    // edge back; the lower end's is the same points mirrored about the axis.
    let outline_up: Vec<u32> = (0..=columns)
        .map(|c| ring(3, first + c))
        .chain((0..=columns).rev().map(|c| ring(4, first + c)))
        .collect();
    let outline_down: Vec<u32> = (0..=columns)
        .map(|c| ring(2, first + c))
        .chain((0..=columns).rev().map(|c| ring(1, first + c)))
        .collect();
    let axis_z = height / 2.0;
    let mut rings = vec![outline_up.clone()];
    for m in 1..HANDLE_SEGMENTS {
        let phi = std::f64::consts::PI * m as f64 / HANDLE_SEGMENTS as f64;
        let next: Vec<u32> = outline_up
            .iter()
            .map(|&i| {
                let p = vertices[i as usize];
                let above = p.z - axis_z;
                vertices.push(Point3::new(
                    p.x + above * phi.sin(),
                    p.y,
                    axis_z + above * phi.cos(),
                ));
                vertices.len() as u32 - 1
            })
            .collect();
        rings.push(next);
    }
    rings.push(outline_down);
    // The tube's quads, each turned to face away from its section's centre.
    let len = outline_up.len();
    for pair in rings.windows(2) {
        let centre = |r: &[u32]| {
            r.iter()
                .map(|&i| vertices[i as usize].coords)
                .sum::<nalgebra::Vector3<f64>>()
                / r.len() as f64
        };
        let c = (centre(&pair[0]) + centre(&pair[1])) / 2.0;
        for i in 0..len {
            let (a, b) = (pair[0][i], pair[0][(i + 1) % len]);
            let (d, e) = (pair[1][i], pair[1][(i + 1) % len]);
            for mut t in [[a, b, e], [a, e, d]] {
                let [p, q, r] = t.map(|v| vertices[v as usize]);
                let normal = (q - p).cross(&(r - p));
                let out = (p.coords + q.coords + r.coords) / 3.0 - c;
                if normal.dot(&out) < 0.0 {
                    t.swap(1, 2);
                }
                triangles.push(t);
            }
        }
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
                Shape::Bowl { .. } | Shape::Mug { .. } => None,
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
                Shape::Bowl { wall, .. } | Shape::Cup { wall, .. } | Shape::Mug { wall, .. } => {
                    wall
                }
                Shape::LBlock { arm, .. } => arm,
                _ => e.min(),
            };
            assert!(narrow < 0.07, "{}: {e}", m.name);
        }
    }

    #[test]
    fn a_family_is_its_seed_and_its_sets_share_no_member() {
        let a = family(3, &ShapeKind::ALL, 12, 6);
        assert_eq!(a, family(3, &ShapeKind::ALL, 12, 6));
        assert_ne!(a, family(4, &ShapeKind::ALL, 12, 6));
        let names: std::collections::HashSet<_> = a.iter().map(|m| &m.name).collect();
        assert_eq!(names.len(), 18);
        assert_eq!(a.iter().filter(|m| m.held_out).count(), 6);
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
    fn a_mug_is_its_cup_and_a_handle_with_a_hole_through_it() {
        let (radius, height, wall, base) = (0.045, 0.09, 0.005, 0.008);
        let (span, thickness, width) = (0.05, 0.01, 0.015);
        let (v, t) = mug(radius, height, wall, base, span, thickness, width);
        let o = Object::from_triangles("mug", v, t).unwrap();
        assert!(
            o.is_watertight() && o.warnings().is_empty(),
            "{:?}",
            o.warnings()
        );
        let ring = SEGMENTS as f64 / 2.0 * (2.0 * PI / SEGMENTS as f64).sin();
        let cup = ring * (radius * radius * height - (radius - wall).powi(2) * (height - base));
        // The handle by Pappus: its section (whole wall segments by the thickness) swept
        // through a half circle of radius span / 2.
        let step = 2.0 * PI * radius / SEGMENTS as f64;
        let columns = (width / step).round();
        let handle = PI * span / 2.0 * columns * step * thickness;
        let extra = o.volume() - cup;
        assert!(
            (extra / handle - 1.0).abs() < 0.03,
            "handle {extra} against {handle}"
        );
        let z = height / 2.0;
        // In the bar at the top of its arc; in the hole between the bar and the wall;
        // in the wall; in the cavity.
        assert!(o.contains(&Point3::new(radius + span / 2.0, 0.0, z)));
        assert!(!o.contains(&Point3::new(radius + 0.3 * span, 0.0, z)));
        assert!(o.contains(&Point3::new(radius - wall / 2.0, 0.0, z)));
        assert!(!o.contains(&Point3::new(0.0, 0.0, z)));
        // It stands out (span + thickness) / 2 from the wall.
        let (_, hi) = o.bounds();
        assert!(
            (hi.x - (radius + (span + thickness) / 2.0)).abs() < 2e-3,
            "{}",
            hi.x
        );
        // A handle that would reach past the rim is refused.
        let e = Shape::Mug {
            radius,
            height,
            wall,
            base,
            handle_span: 0.085,
            handle_thickness: thickness,
            handle_width: width,
        }
        .mesh()
        .unwrap_err()
        .to_string();
        assert!(e.contains("handle_span + handle_thickness"), "{e}");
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
