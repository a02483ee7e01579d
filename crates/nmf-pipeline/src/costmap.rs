//! The cost map: the learned path length over the table plane for one grasp's
//! orientation (paper Fig. 3).

use std::path::PathBuf;

use nalgebra::{Point3, Translation3};
use nmf_core::{Gripper, Pose};
use nmf_model::ValueField;
use serde::Serialize;

use crate::ObjectRef;
use crate::config::Config;
use crate::error::{Result, invalid};

/// A cost map of a model's learned path length.
#[derive(Clone, Debug)]
pub struct CostmapRequest {
    /// Model directory written by `train`.
    pub model: PathBuf,
    /// The object (default: the model's first dataset's).
    pub object: Option<ObjectRef>,
    /// The grasp whose orientation and height the map keeps: an index into the object's
    /// grasp set in the configuration's stable pose, best score first (0: the best).
    pub grasp: usize,
    /// Half-width of the map around the object's centre (m).
    pub extent: f64,
    /// Cells along each axis.
    pub cells: usize,
    /// Seed of the cloud's surface sample and the grasp sampler (`seed`).
    pub seed: Option<u64>,
    /// Output PNG.
    pub out: PathBuf,
}

impl CostmapRequest {
    /// The map of the best grasp, ±0.25 m in 100 × 100 cells.
    pub fn new(model: impl Into<PathBuf>, out: impl Into<PathBuf>) -> CostmapRequest {
        CostmapRequest {
            model: model.into(),
            object: None,
            grasp: 0,
            extent: 0.25,
            cells: 100,
            seed: None,
            out: out.into(),
        }
    }
}

/// What the map shows.
#[derive(Clone, Debug, Serialize)]
pub struct CostmapResult {
    pub object: String,
    pub grasp: usize,
    pub extent: f64,
    /// The TCP of the grasp in the world (the object resting at the origin).
    pub tcp: [f64; 3],
    pub path_length_range: [f64; 2],
    pub path_length_at_grasp: f32,
    pub colliding_cells: usize,
    pub cells: usize,
    pub out: PathBuf,
}

/// The convex hull of points in the plane (Andrew's monotone chain), counter-clockwise.
fn hull_2d(mut points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    points.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(2 * points.len());
    for pass in [false, true] {
        let start = hull.len();
        let it: Box<dyn Iterator<Item = &(f64, f64)>> = if pass {
            Box::new(points.iter().rev())
        } else {
            Box::new(points.iter())
        };
        for &p in it {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// The learned path length over the table plane for one grasp's orientation (paper Fig.
/// 3), as a PNG.
pub fn costmap(config: &Config, args: &CostmapRequest) -> Result<CostmapResult> {
    config.validate()?;
    if !(args.extent.is_finite() && args.extent > 0.0 && args.extent <= 2.0) {
        invalid!("--extent = {} must be in (0, 2] m", args.extent);
    }
    if !(2..=1000).contains(&args.cells) {
        invalid!("--cells = {} must be in 2 ..= 1000", args.cells);
    }
    let field = ValueField::load(&args.model)?;
    let object_ref = ObjectRef::or_trained(args.object.as_ref(), &field);
    let name = object_ref.name.clone();
    let object = nmf_core::Object::resolve(&name, object_ref.scale)?;
    let seed = args.seed.unwrap_or(config.seed);
    let rest = nmf_grasp::stable_pose(&object, config.grasps.stable_pose)?;
    let gripper = Gripper::franka(config.gripper.opening)?;
    let set = nmf_grasp::sample_grasps(
        &object,
        &rest.pose,
        &gripper,
        &config.grasps.sampler(config.sdf, seed),
    )?;
    let mut order: Vec<usize> = (0..set.grasps.len()).collect();
    order.sort_by(|&a, &b| set.grasps[b].score.total_cmp(&set.grasps[a].score));
    let Some(&chosen) = order.get(args.grasp) else {
        invalid!(
            "--grasp {} does not exist: {name} has {} grasps",
            args.grasp,
            set.grasps.len()
        );
    };
    // The world: the object resting at the origin; the grasp in the world.
    let grasp: Pose = rest.pose * set.grasps[chosen].pose;
    let tcp = grasp * Gripper::tcp();
    let centre = rest.pose.translation.vector;
    let (x, y) = (
        [centre.x - args.extent, centre.x + args.extent],
        [centre.y - args.extent, centre.y + args.extent],
    );
    let n = args.cells;
    let step = 2.0 * args.extent / n as f64;
    let to_object = rest.pose.inverse();
    let cells: Vec<[f32; 9]> = (0..n * n)
        .map(|k| {
            let (i, j) = (k % n, k / n);
            let at = Translation3::new(
                x[0] + (i as f64 + 0.5) * step,
                y[0] + (j as f64 + 0.5) * step,
                tcp.translation.z,
            );
            let g = Pose::from_parts(at, tcp.rotation) * Gripper::tcp().inverse();
            nmf_model::infer::pose9(&(to_object * g))
        })
        .collect();
    let embedded = field.embed_object(&object, seed)?;
    let predictions = embedded.query(&cells);
    let path_length: Vec<f64> = predictions
        .iter()
        .map(|p| f64::from(p.path_length))
        .collect();
    let threshold = config.cost.grasp_threshold;
    let collision: Vec<bool> = predictions
        .iter()
        .map(|p| f64::from(p.collision) >= threshold)
        .collect();
    let outline = hull_2d(
        object
            .vertices()
            .iter()
            .map(|v| {
                let w: Point3<f64> = rest.pose * v;
                (w.x, w.y)
            })
            .collect(),
    );
    let closing = grasp.rotation * nalgebra::Vector3::x();
    let flat = closing.xy();
    let closing = if flat.norm() > 1e-9 {
        let u = flat.normalize();
        (u.x, u.y)
    } else {
        (0.0, 0.0)
    };
    let map = nmf_viz::CostMap {
        x,
        y,
        nx: n,
        ny: n,
        path_length: &path_length,
        collision: &collision,
        outline: &outline,
        grasp: (tcp.translation.x, tcp.translation.y),
        closing,
    };
    nmf_viz::cost_map(
        &args.out,
        &format!(
            "{name}: predicted path length, TCP at z = {:.3} m in grasp {}'s orientation",
            tcp.translation.z, args.grasp
        ),
        &map,
    )?;
    let (lo, hi) = path_length
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let at_grasp = embedded.query(&[nmf_model::infer::pose9(&set.grasps[chosen].pose)])[0];
    Ok(CostmapResult {
        object: name,
        grasp: args.grasp,
        extent: args.extent,
        tcp: [tcp.translation.x, tcp.translation.y, tcp.translation.z],
        path_length_range: [lo, hi],
        path_length_at_grasp: at_grasp.path_length,
        colliding_cells: collision.iter().filter(|c| **c).count(),
        cells: n * n,
        out: args.out.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::hull_2d;

    #[test]
    fn hull_of_a_square_with_inner_points() {
        let h = hull_2d(vec![
            (0.0, 0.0),
            (1.0, 0.0),
            (0.5, 0.5),
            (1.0, 1.0),
            (0.0, 1.0),
            (0.2, 0.7),
        ]);
        assert_eq!(h, vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]);
    }
}
