//! Stable resting poses of an object on the table: the facets of its convex hull on
//! which the centre of mass is supported, with the quasi-static probability of coming to
//! rest on each.

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use nmf_core::{Object, Pose};
use serde::Serialize;

use crate::{Error, Result};

/// Directions sampled (a Fibonacci sphere, so no seed is involved) for the probabilities.
const DIRECTIONS: usize = 20_000;

/// One way the object can rest on the table.
#[derive(Clone, Debug, Serialize)]
pub struct StablePose {
    /// Outward normal of the supporting hull facet in the object frame (it faces down).
    pub normal: [f64; 3],
    /// Probability of coming to rest this way when dropped in a uniformly random
    /// orientation and settling quasi-statically.
    pub probability: f64,
    /// Pose of the object frame in the world: the facet on the table plane z = 0 and the
    /// centre of mass above the world origin.
    #[serde(serialize_with = "nmf_core::se3::serialize_pose")]
    pub pose: Pose,
}

/// A facet: coplanar hull triangles merged.
struct Facet {
    normal: Vector3<f64>,
    offset: f64,
    triangles: Vec<[u32; 3]>,
}

/// Stable pose `index` of [`stable_poses`] (0: the most likely), or an error naming the
/// object and how many it has.
pub fn stable_pose(object: &Object, index: usize) -> Result<StablePose> {
    let mut poses = stable_poses(object)?;
    let count = poses.len();
    if index >= count {
        return Err(Error::Object(format!(
            "{}: stable pose {index} does not exist (it has {count})",
            object.name()
        )));
    }
    Ok(poses.swap_remove(index))
}

/// Stable poses ordered by decreasing probability (ties by facet order).
///
/// Probabilities follow the usual quasi-static model: a uniformly random direction from
/// the centre of mass picks the hull facet it passes through; an unstable facet (its
/// support polygon does not contain the projected centre of mass) tips over the edge the
/// projection lies beyond onto the neighbouring facet, until a stable one is reached.
pub fn stable_poses(object: &Object) -> Result<Vec<StablePose>> {
    let (points, triangles) = object.convex_hull()?;
    let com = object.center_of_mass();
    let facets = merge_facets(&points, &triangles, &com);
    if facets.is_empty() {
        return Err(Error::Object(format!(
            "{}: the convex hull is flat",
            object.name()
        )));
    }
    // Facet adjacency across boundary edges.
    let mut edge_owner: HashMap<(u32, u32), usize> = HashMap::new();
    for (f, facet) in facets.iter().enumerate() {
        for t in &facet.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                edge_owner.insert((a, b), f);
            }
        }
    }
    let projections: Vec<Point3<f64>> = facets
        .iter()
        .map(|f| com - f.normal * (f.normal.dot(&com.coords) - f.offset))
        .collect();
    // A facet supports the object when the projected centre of mass is strictly inside
    // every boundary edge (the facet is convex); otherwise it tips over the edge the
    // projection lies farthest beyond, onto the facet across it.
    let edges: Vec<Option<(f64, usize)>> = facets
        .iter()
        .enumerate()
        .map(|(f, facet)| farthest_edge(&points, facet, &projections[f], &edge_owner, f))
        .collect();
    let stable: Vec<bool> = edges
        .iter()
        .map(|e| e.is_some_and(|(beyond, _)| beyond < -1e-9))
        .collect();
    let mut counts = vec![0usize; facets.len()];
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    for i in 0..DIRECTIONS {
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / DIRECTIONS as f64;
        let r = (1.0 - z * z).sqrt();
        let d = Vector3::new(
            r * (golden * i as f64).cos(),
            r * (golden * i as f64).sin(),
            z,
        );
        let mut f = hit_facet(&facets, &com, &d);
        // Tipping lowers the centre of mass, so it ends; the bound guards degenerate hulls.
        for _ in 0..facets.len() {
            match edges[f] {
                Some((_, next)) if !stable[f] => f = next,
                _ => break,
            }
        }
        if stable[f] {
            counts[f] += 1;
        }
    }
    let total: usize = counts.iter().sum();
    let mut poses: Vec<(usize, StablePose)> = facets
        .iter()
        .enumerate()
        .filter(|(f, _)| stable[*f])
        .map(|(f, facet)| {
            (
                f,
                StablePose {
                    normal: facet.normal.into(),
                    probability: counts[f] as f64 / total.max(1) as f64,
                    pose: resting_pose(facet, &com),
                },
            )
        })
        .collect();
    poses.sort_by(|a, b| {
        b.1.probability
            .total_cmp(&a.1.probability)
            .then(a.0.cmp(&b.0))
    });
    Ok(poses.into_iter().map(|(_, p)| p).collect())
}

fn merge_facets(points: &[Point3<f64>], triangles: &[[u32; 3]], com: &Point3<f64>) -> Vec<Facet> {
    let mut facets: Vec<Facet> = Vec::new();
    for t in triangles {
        let [a, b, c] = t.map(|i| points[i as usize]);
        let cross = (b - a).cross(&(c - a));
        if cross.norm() < 1e-14 {
            continue;
        }
        let mut n = cross.normalize();
        let mut tri = *t;
        // Orient outwards (the centre of mass is inside the hull).
        if n.dot(&(a - com)) < 0.0 {
            n = -n;
            tri.swap(1, 2);
        }
        let offset = n.dot(&a.coords);
        match facets
            .iter_mut()
            .find(|f| f.normal.dot(&n) > 1.0 - 1e-9 && (f.offset - offset).abs() < 1e-7)
        {
            Some(f) => f.triangles.push(tri),
            None => facets.push(Facet {
                normal: n,
                offset,
                triangles: vec![tri],
            }),
        }
    }
    facets
}

fn hit_facet(facets: &[Facet], com: &Point3<f64>, d: &Vector3<f64>) -> usize {
    let mut best = (f64::INFINITY, 0);
    for (i, f) in facets.iter().enumerate() {
        let along = f.normal.dot(d);
        if along > 1e-12 {
            let t = (f.offset - f.normal.dot(&com.coords)) / along;
            if t < best.0 {
                best = (t, i);
            }
        }
    }
    best.1
}

/// The boundary edge that the projected centre of mass `q` lies farthest beyond (negative:
/// inside), as that distance and the facet across the edge.
fn farthest_edge(
    points: &[Point3<f64>],
    f: &Facet,
    q: &Point3<f64>,
    edge_owner: &HashMap<(u32, u32), usize>,
    me: usize,
) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for t in &f.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            // A boundary edge: its twin belongs to another facet.
            let Some(&other) = edge_owner.get(&(b, a)) else {
                continue;
            };
            if other == me {
                continue;
            }
            let (pa, pb) = (points[a as usize], points[b as usize]);
            let outward = (pb - pa).cross(&f.normal).normalize();
            let beyond = outward.dot(&(q - pa));
            if best.is_none_or(|(d, _)| beyond > d) {
                best = Some((beyond, other));
            }
        }
    }
    best
}

fn resting_pose(f: &Facet, com: &Point3<f64>) -> Pose {
    let rot = UnitQuaternion::rotation_between(&f.normal, &-Vector3::z()).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    let c = rot * com;
    // The facet plane n·p = offset maps to z = −offset; lift it to z = 0.
    Isometry3::from_parts(Translation3::new(-c.x, -c.y, f.offset), rot)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_have_six_stable_faces_in_pairs() {
        for name in ["box_a", "box_b", "box_c", "box_d"] {
            let o = Object::builtin(name).unwrap();
            let poses = stable_poses(&o).unwrap();
            assert_eq!(poses.len(), 6, "{name}");
            let total: f64 = poses.iter().map(|p| p.probability).sum();
            assert!((total - 1.0).abs() < 1e-9);
            // Opposite faces pair up with equal probability.
            for p in &poses {
                let opposite = poses
                    .iter()
                    .find(|q| (Vector3::from(p.normal) + Vector3::from(q.normal)).norm() < 1e-9)
                    .expect("opposite face");
                assert!(
                    (p.probability - opposite.probability).abs() < 0.01,
                    "{name}"
                );
            }
            for p in &poses {
                // Resting: the lowest vertex touches the table, and the facet faces down.
                let lowest = o
                    .vertices()
                    .iter()
                    .map(|v| (p.pose * v).z)
                    .fold(f64::INFINITY, f64::min);
                assert!(lowest.abs() < 1e-9);
                assert!((p.pose.rotation * Vector3::from(p.normal) + Vector3::z()).norm() < 1e-9);
            }
        }
        // The largest faces are the most likely: box_b (0.04 × 0.065 × 0.18) lies flat on
        // its 0.065 × 0.18 faces, whose normal is x.
        let poses = stable_poses(&Object::builtin("box_b").unwrap()).unwrap();
        assert!(poses[0].normal[0].abs() > 0.99);
    }

    #[test]
    fn the_bowl_rests_on_its_base() {
        let o = Object::builtin("bowl").unwrap();
        let poses = stable_poses(&o).unwrap();
        let base = poses
            .iter()
            .position(|p| p.normal[2] < -0.999)
            .expect("the base is a stable pose");
        assert_eq!(
            base,
            0,
            "the base is the most likely pose: {:?}",
            poses
                .iter()
                .map(|p| (p.normal, p.probability))
                .collect::<Vec<_>>()
        );
    }
}
