//! Planning and densification on built-in objects in front of the Panda.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};
use nmf_core::se3::interpolate;
use nmf_core::{CollisionChecker, Gripper, Object, Pose, path_length, step_length};
use nmf_grasp::{anchor_grasps, sample_grasps, stable_poses};
use nmf_plan::{
    DensifyConfig, DensifyFailure, PlanFailure, PlannerConfig, PlannerKind, Scene, StartConfig,
    densify, goal_configuration, plan, sample_start,
};
use nmf_robot::{IkOptions, Robot};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const BOUNDS: [[f64; 3]; 2] = [[0.2, -0.35, 0.0], [0.8, 0.35, 0.6]];

/// The object in its likeliest stable pose at (0.5, 0) on the table, and its goals in
/// the world frame.
fn setup(name: &str) -> (Scene, Vec<Pose>) {
    let object = Object::builtin(name).unwrap();
    let rest = stable_poses(&object).unwrap()[0].pose;
    let place = Isometry3::translation(0.5, 0.0, 0.0) * rest;
    let gripper = Gripper::default();
    let set = sample_grasps(
        &object,
        &rest,
        &gripper,
        &nmf_grasp::GraspConfig {
            samples: 300,
            ..Default::default()
        },
    )
    .unwrap();
    let goals = anchor_grasps(
        &set,
        8,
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
        Scene::new(object, place, gripper, &Default::default(), BOUNDS).unwrap(),
        goals,
    )
}

fn exact_free(scene: &Scene, pose: &Pose) -> bool {
    let c = scene.checker();
    !c.collides_exact(scene.object(), &scene.to_object(pose)) && !c.hits_table_exact(pose)
}

#[test]
fn planned_paths_are_exactly_collision_free_at_the_resolution() {
    for name in ["box_a", "bowl"] {
        let (scene, goals) = setup(name);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for kind in [PlannerKind::RrtConnect, PlannerKind::Rrt] {
            let config = PlannerConfig {
                planner: kind,
                ..Default::default()
            };
            let resolution = config.resolution * scene.extent();
            let mut planned = 0;
            for goal in goals.iter().cycle().take(12) {
                let Some(start) = sample_start(goal, &scene, &StartConfig::default(), &mut rng)
                else {
                    continue;
                };
                let Ok(path) = plan(&start, goal, &scene, &config, &mut rng) else {
                    continue;
                };
                planned += 1;
                assert_eq!(path.poses[0], start);
                assert_eq!(path.poses[path.poses.len() - 1], *goal);
                for pair in path.poses.windows(2) {
                    let n = (step_length(&pair[0], &pair[1]) / resolution)
                        .ceil()
                        .max(1.0) as usize;
                    for i in 0..=n {
                        let p = interpolate(&pair[0], &pair[1], i as f64 / n as f64);
                        assert!(
                            exact_free(&scene, &p),
                            "{name} {kind:?}: collision on a planned edge"
                        );
                        assert!(scene.in_bounds(&p));
                    }
                }
            }
            assert!(
                planned >= 9,
                "{name} {kind:?}: only {planned} of 12 queries planned"
            );
        }
    }
}

#[test]
fn densified_trajectories_reach_the_grasp_with_correct_labels() {
    let (scene, goals) = setup("box_a");
    let robot = Robot::panda();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut accepted = 0;
    let ik = IkOptions::default();
    let (goals, goal_qs): (Vec<Pose>, Vec<Vec<f64>>) = goals
        .into_iter()
        .filter_map(|g| goal_configuration(&g, &scene, &robot, &ik).map(|q| (g, q)))
        .unzip();
    for i in 0..40 {
        let goal = &goals[i % goals.len()];
        let Some(start) = sample_start(goal, &scene, &StartConfig::default(), &mut rng) else {
            continue;
        };
        let Ok(path) = plan(&start, goal, &scene, &PlannerConfig::default(), &mut rng) else {
            continue;
        };
        let Ok(t) = densify(
            &path.poses,
            &goal_qs[i % goal_qs.len()],
            &scene,
            &robot,
            &IkOptions::default(),
            &DensifyConfig::default(),
        ) else {
            continue;
        };
        accepted += 1;
        assert_eq!(t.poses.len(), t.joints.len());
        assert_eq!(t.remaining.len(), t.poses.len());
        // Labels are the path length of the stored poses from each waypoint on.
        for k in 0..t.poses.len() {
            assert!((t.remaining[k] - path_length(&t.poses[k..])).abs() < 1e-9);
        }
        assert_eq!(*t.remaining.last().unwrap(), 0.0);
        assert!(t.remaining[0] <= 1.0);
        // The trajectory ends at the grasp (within IK tolerance) in the object frame.
        let grasp = scene.to_object(goal);
        assert!(step_length(t.poses.last().unwrap(), &grasp) < 0.003);
        // Joint steps respect the interpolation limit.
        for pair in t.joints.windows(2) {
            assert!(
                pair[0]
                    .iter()
                    .zip(&pair[1])
                    .all(|(a, b)| (a - b).abs() <= 0.05 + 1e-12)
            );
        }
    }
    assert!(
        accepted >= 15,
        "only {accepted} of 40 trajectories accepted"
    );
}

#[test]
fn the_motion_between_waypoints_is_checked() {
    // The open hand, pointing down with its fingers along world y, swept sideways through
    // the cube at mid-height: both ends are clear, the sweep is not.
    let (scene, _) = setup("box_d");
    let robot = Robot::panda();
    let ik = IkOptions::default();
    let c = scene.object_pose().translation.vector;
    let down = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0),
    ));
    let at = |y: f64| {
        Isometry3::from_parts(Translation3::new(c.x, c.y + y, c.z), down) * Gripper::tcp().inverse()
    };
    let path = [at(-0.15), at(0.15)];
    assert!(exact_free(&scene, &path[0]) && exact_free(&scene, &path[1]));
    let goal_q = goal_configuration(&path[1], &scene, &robot, &ik).unwrap();
    // One edge, one joint-space step: without the motion check (a resolution longer
    // than the sweep) the two clear waypoints pass.
    let coarse = DensifyConfig {
        waypoint_spacing: 1.0,
        max_joint_step: 1.0,
        max_ik_jump: 10.0,
        motion_resolution: 1.0,
        ..Default::default()
    };
    let t = densify(&path, &goal_q, &scene, &robot, &ik, &coarse).unwrap();
    assert_eq!(t.poses.len(), 2);
    let fine = DensifyConfig {
        motion_resolution: 0.002,
        ..coarse
    };
    assert_eq!(
        densify(&path, &goal_q, &scene, &robot, &ik, &fine).unwrap_err(),
        DensifyFailure::MotionCollision(0)
    );
}

#[test]
fn planning_is_deterministic_for_a_seed() {
    let (scene, goals) = setup("box_d");
    let run = |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let start = sample_start(&goals[0], &scene, &StartConfig::default(), &mut rng).unwrap();
        plan(
            &start,
            &goals[0],
            &scene,
            &PlannerConfig::default(),
            &mut rng,
        )
        .unwrap()
        .poses
    };
    assert_eq!(run(5), run(5));
}

#[test]
fn a_goal_whose_arm_meets_the_table_has_no_configuration() {
    let (scene, _) = setup("box_a");
    let robot = Robot::panda();
    let ik = IkOptions::default();
    // The hand pointing straight up, its flange 4 cm above the table and 25 cm from the
    // box: the hand is clear, the wrist below it is not.
    let up = Isometry3::from_parts(
        Translation3::new(0.5, 0.25, 0.04),
        UnitQuaternion::identity(),
    );
    let solved = robot.ik(&(up * Gripper::tcp()), robot.home(), &ik);
    assert!(solved.success, "the pose is within the arm's reach");
    assert!(exact_free(&scene, &up) && scene.is_clear(&up));
    let mut world = nmf_robot::WorldSpheres::default();
    robot.world_spheres(&solved.q, &mut world);
    let gripper_link = robot.link_index("nmf_gripper");
    assert!(robot.hits_table(&mut world, nmf_core::TABLE_HEIGHT, gripper_link));
    assert_eq!(goal_configuration(&up, &scene, &robot, &ik), None);
    // The same hand pointing down over the box's side is a goal.
    let down = Isometry3::from_parts(
        Translation3::new(0.5, 0.25, 0.25),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::new(
            0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0,
        ))),
    );
    assert!(goal_configuration(&down, &scene, &robot, &ik).is_some());
}

/// The planner and densification check their configurations themselves: a library
/// caller with a zero resolution or spacing gets an error naming the key at once, not a
/// loop without end.
#[test]
fn plan_and_densify_check_their_configurations() {
    let (scene, goals) = setup("box_d");
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let planner = PlannerConfig {
        resolution: 0.0,
        ..Default::default()
    };
    let e = plan(&goals[0], &goals[1], &scene, &planner, &mut rng).unwrap_err();
    assert!(
        matches!(e, PlanFailure::Config(ref c) if c.key == "planner.resolution"),
        "{e}"
    );
    let robot = Robot::panda();
    let ik = IkOptions::default();
    let spacing = DensifyConfig {
        waypoint_spacing: 0.0,
        ..Default::default()
    };
    let e = densify(&goals[..1], robot.home(), &scene, &robot, &ik, &spacing).unwrap_err();
    assert!(
        e.to_string().starts_with("densify.waypoint_spacing = "),
        "{e}"
    );
}
