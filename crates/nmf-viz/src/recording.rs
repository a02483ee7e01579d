//! 3D recordings for the Rerun viewer (`.rrd`, feature `rerun`): a reaching episode —
//! the object, the arm's collision spheres, the open hand and the closest grasp over
//! time, with the errors as plots — and a dataset's trajectories coloured by path length.
//! Open one with `rerun FILE.rrd` and scrub along the `time` timeline.

use std::path::Path;

use nmf_core::{Gripper, Object, Pose};
use nmf_robot::{Robot, WorldSpheres};
use nmf_sim::EpisodeResult;

use crate::{Error, Result};

fn err(path: &Path, e: &dyn std::fmt::Display) -> Error {
    Error::Plot {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

fn transform(pose: &Pose) -> rerun::Transform3D {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    rerun::Transform3D::from_translation([t.x as f32, t.y as f32, t.z as f32]).with_quaternion(
        rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]),
    )
}

fn mesh(object: &Object) -> rerun::Mesh3D {
    rerun::Mesh3D::new(
        object
            .vertices()
            .iter()
            .map(|v| [v.x as f32, v.y as f32, v.z as f32]),
    )
    .with_triangle_indices(object.triangles().iter().copied())
    .with_albedo_factor(rerun::datatypes::Rgba32::from_rgb(200, 160, 90))
}

fn hand(gripper: &Gripper, colour: rerun::Color) -> rerun::Boxes3D {
    let boxes = gripper.boxes();
    rerun::Boxes3D::from_centers_and_half_sizes(
        boxes.iter().map(|b| {
            let c = b.pose.translation.vector;
            [c.x as f32, c.y as f32, c.z as f32]
        }),
        boxes.iter().map(|b| b.half_extents.map(|h| h as f32)),
    )
    .with_colors([colour])
}

/// Green (short) to red (long) for `t` in [0, 1].
fn traffic(t: f64) -> rerun::Color {
    let c = crate::traffic(t);
    rerun::Color::from_rgb(c.0, c.1, c.2)
}

/// Writes to a temporary name and renames when complete, like every output.
fn save(
    path: &Path,
    name: &str,
    log: impl FnOnce(&rerun::RecordingStream) -> rerun::RecordingStreamResult<()>,
) -> Result<()> {
    let mut tmp_name = path.file_name().unwrap_or_default().to_os_string();
    tmp_name.push(".tmp");
    let tmp = path.with_file_name(tmp_name);
    let rec = rerun::RecordingStreamBuilder::new(name)
        .save(&tmp)
        .map_err(|e| err(path, &e))?;
    log(&rec).map_err(|e| err(path, &e))?;
    rec.flush_blocking().map_err(|e| err(path, &e))?;
    drop(rec);
    std::fs::rename(&tmp, path).map_err(|e| err(path, &e))
}

/// Records one reaching episode: per step (timeline `time`, simulated seconds) the
/// object's pose, the arm's collision spheres, the hand and the closest grasp, the TCP's
/// path so far, and both errors as scalars.
pub fn record_episode(
    path: &Path,
    robot: &Robot,
    object: &Object,
    grasps: &[Pose],
    gripper: &Gripper,
    result: &EpisodeResult,
) -> Result<()> {
    save(path, "nmf_episode", |rec| {
        rec.log_static("world/object/mesh", &mesh(object))?;
        rec.log_static(
            "world/table",
            &rerun::Boxes3D::from_centers_and_half_sizes(
                [[0.5f32, 0.0, -0.005]],
                [[0.6f32, 0.6, 0.005]],
            )
            .with_colors([rerun::Color::from_rgb(150, 150, 150)]),
        )?;
        rec.log_static(
            "world/hand/boxes",
            &hand(gripper, rerun::Color::from_rgb(60, 120, 220)),
        )?;
        rec.log_static(
            "world/grasp/boxes",
            &hand(gripper, rerun::Color::from_rgb(60, 200, 90)),
        )?;
        let radii: Vec<f32> = (0..robot.spheres().len())
            .map(|i| robot.spheres().radius(i) as f32)
            .collect();
        let mut spheres = WorldSpheres::default();
        let mut trace: Vec<[f32; 3]> = Vec::new();
        let v = nalgebra::Vector3::from(result.spec.velocity);
        for s in &result.steps {
            rec.set_duration_secs("time", s.time);
            let object_pose = nalgebra::Translation3::from(v * s.time) * result.spec.object_pose;
            rec.log("world/object", &transform(&object_pose))?;
            robot.world_spheres(&s.q, &mut spheres);
            rec.log(
                "world/arm",
                &rerun::Points3D::new(
                    spheres
                        .centers()
                        .iter()
                        .map(|c| [c.x as f32, c.y as f32, c.z as f32]),
                )
                .with_radii(radii.iter().copied())
                .with_colors([rerun::Color::from_unmultiplied_rgba(120, 120, 140, 120)]),
            )?;
            let gripper_pose = robot.tcp(&s.q) * Gripper::tcp().inverse();
            rec.log("world/hand", &transform(&gripper_pose))?;
            if let Some(g) = grasps.get(s.grasp) {
                rec.log("world/grasp", &transform(&(object_pose * g)))?;
            }
            let tcp = robot.tcp(&s.q).translation.vector;
            trace.push([tcp.x as f32, tcp.y as f32, tcp.z as f32]);
            rec.log(
                "world/tcp_path",
                &rerun::LineStrips3D::new([trace.clone()])
                    .with_colors([rerun::Color::from_rgb(60, 120, 220)]),
            )?;
            rec.log(
                "errors/translation_m",
                &rerun::Scalars::single(s.translation_error),
            )?;
            rec.log(
                "errors/rotation_deg",
                &rerun::Scalars::single(s.rotation_error_deg),
            )?;
        }
        Ok(())
    })
}

/// One trajectory of a dataset: TCP positions (object frame) and their path-length
/// labels.
pub struct Trajectory {
    pub tcp: Vec<[f32; 3]>,
    pub path_length: Vec<f32>,
}

/// Records a dataset's trajectories in the object frame: the object, and each
/// trajectory's TCP path as segments coloured by the remaining path length (green near
/// the grasp, red far), with its grasp (the last pose) as a point.
pub fn record_dataset(path: &Path, object: &Object, trajectories: &[Trajectory]) -> Result<()> {
    let longest = trajectories
        .iter()
        .flat_map(|t| t.path_length.iter().copied())
        .fold(0.0f32, f32::max)
        .max(1e-6);
    save(path, "nmf_dataset", |rec| {
        rec.log_static("object", &mesh(object))?;
        for (i, t) in trajectories.iter().enumerate() {
            let segments: Vec<Vec<[f32; 3]>> = t.tcp.windows(2).map(|w| vec![w[0], w[1]]).collect();
            let colours: Vec<rerun::Color> = t
                .path_length
                .iter()
                .map(|l| traffic(f64::from(*l / longest)))
                .collect();
            rec.log_static(
                format!("trajectories/{i}"),
                &rerun::LineStrips3D::new(segments)
                    .with_colors(colours.iter().copied().take(t.tcp.len().saturating_sub(1)))
                    .with_radii([rerun::Radius::new_scene_units(0.001)]),
            )?;
            if let Some(goal) = t.tcp.last() {
                rec.log_static(
                    format!("trajectories/{i}/grasp"),
                    &rerun::Points3D::new([*goal])
                        .with_radii([0.003f32])
                        .with_colors([rerun::Color::from_rgb(40, 200, 60)]),
                )?;
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_a_dataset_atomically() {
        let object = Object::builtin("box_a").unwrap();
        let t = Trajectory {
            tcp: vec![[0.0, 0.0, 0.3], [0.0, 0.0, 0.2], [0.0, 0.0, 0.1]],
            path_length: vec![0.2, 0.1, 0.0],
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("data.rrd");
        record_dataset(&path, &object, &[t]).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..3], b"RRF");
        assert!(bytes.len() > 1_000);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
