//! The planning scene of the benches: a built-in object at its first stable pose, 0.5 m in
//! front of the robot, and its 16 anchor grasps there as goals.

use nalgebra::Isometry3;
use nmf_core::{CollisionChecker, Gripper, Object, Pose};
use nmf_grasp::{anchor_grasps, sample_grasps, stable_poses};
use nmf_plan::Scene;

pub fn setup(name: &str) -> (Scene, Vec<Pose>) {
    let object = Object::builtin(name).unwrap();
    let rest = stable_poses(&object).unwrap()[0].pose;
    let place = Isometry3::translation(0.5, 0.0, 0.0) * rest;
    let gripper = Gripper::default();
    let set = sample_grasps(&object, &rest, &gripper, &Default::default()).unwrap();
    let goals = anchor_grasps(
        &set,
        16,
        &object,
        &rest,
        &CollisionChecker::new(gripper.clone()),
        |_| true,
        |_, _| true,
    )
    .into_iter()
    .map(|g| place * g.pose)
    .collect();
    (
        Scene::new(
            object,
            place,
            gripper,
            &Default::default(),
            [[0.2, -0.35, 0.0], [0.8, 0.35, 0.6]],
        )
        .unwrap(),
        goals,
    )
}
