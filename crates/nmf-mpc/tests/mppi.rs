//! MPPI on small real problems: the Panda reaching a fixed pose goal; NaN samples.

use nalgebra::Vector3;
use nmf_core::{Gripper, Pose};
use nmf_mpc::{CostConfig, Mppi, MppiConfig, PoseReaching, State, TaskCost, World};
use nmf_robot::Robot;

const ACC: [f64; 7] = nmf_robot::PANDA_ACCELERATION_LIMITS;

fn small() -> MppiConfig {
    MppiConfig {
        particles: 128,
        seed: 1,
        ..MppiConfig::default()
    }
}

/// Follows the controller for `steps` steps with a plain double integrator.
fn drive(
    mpc: &mut Mppi,
    robot: &Robot,
    task: &dyn TaskCost,
    q: &[f64],
    steps: usize,
) -> (State, usize) {
    let (world, mut s) = free_at_rest(robot, q);
    let mut discarded = 0;
    for _ in 0..steps {
        let r = mpc.step(&world, task, &s);
        discarded += r.discarded;
        for j in 0..7 {
            s.qd[j] += r.action[j] * 0.02;
            s.q[j] += s.qd[j] * 0.02;
        }
    }
    (s, discarded)
}

/// A world without an object, and the arm at rest at `q`.
fn free_at_rest<'a>(robot: &'a Robot, q: &[f64]) -> (World<'a>, State) {
    let world = World {
        robot,
        object: None,
        gripper_link: None,
    };
    let state = State {
        q: q.to_vec(),
        qd: vec![0.0; 7],
    };
    (world, state)
}

fn gripper_at(robot: &Robot, q: &[f64]) -> Pose {
    robot.tcp(q) * Gripper::tcp().inverse()
}

/// Pose reaching to the hand's pose with the joints moved `offsets` (rad) from home.
fn reaching_from_home(robot: &Robot, offsets: &[f64]) -> PoseReaching {
    let q: Vec<f64> = robot
        .home()
        .iter()
        .zip(offsets)
        .map(|(h, o)| h + o)
        .collect();
    PoseReaching {
        goals: vec![gripper_at(robot, &q)],
        velocity: Vector3::zeros(),
        rotation_weight: 1.0,
    }
}

#[test]
fn mppi_drives_the_tcp_to_a_pose_goal() {
    let robot = Robot::panda();
    let home = robot.home().to_vec();
    let task = reaching_from_home(&robot, &[0.3, 0.2, 0.0, 0.25, 0.0, 0.0, 0.0]);
    let goal = task.goals[0];
    let start_error = task.distance(&gripper_at(&robot, &home), &goal);
    let costs = CostConfig {
        task_every: 10,
        ..CostConfig::default()
    };
    let mut mpc = Mppi::new(&robot, &ACC, small(), costs).unwrap();
    let (s, discarded) = drive(&mut mpc, &robot, &task, &home, 250);
    let end_error = task.distance(&gripper_at(&robot, &s.q), &goal);
    assert_eq!(discarded, 0);
    assert!(start_error > 0.1, "{start_error}");
    assert!(
        end_error < 0.02,
        "from {start_error:.4} to {end_error:.4} m"
    );
}

/// A cost that is NaN for half the poses.
struct Poisoned(PoseReaching);

impl TaskCost for Poisoned {
    fn evaluate(&self, poses: &[Pose], times: &[f64], out: &mut [f64]) {
        self.0.evaluate(poses, times, out);
        for (i, o) in out.iter_mut().enumerate() {
            if i % 2 == 1 {
                *o = f64::NAN;
            }
        }
    }
}

#[test]
fn nan_samples_are_discarded_and_counted() {
    let robot = Robot::panda();
    let home = robot.home().to_vec();
    let task = Poisoned(reaching_from_home(
        &robot,
        &[0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ));
    let goal = task.0.goals[0];
    let config = MppiConfig {
        horizon: 10,
        ..small()
    };
    let costs = CostConfig {
        task_every: 10,
        ..CostConfig::default()
    };
    let mut mpc = Mppi::new(&robot, &ACC, config, costs).unwrap();
    let (s, discarded) = drive(&mut mpc, &robot, &task, &home, 60);
    // One task pose per sample: every odd sample is NaN each step.
    assert_eq!(discarded, 60 * 64);
    assert!(s.q.iter().chain(&s.qd).all(|v| v.is_finite()));
    let before = task.0.distance(&gripper_at(&robot, &home), &goal);
    let after = task.0.distance(&gripper_at(&robot, &s.q), &goal);
    assert!(after < before, "{before} -> {after}");
}

#[test]
fn bad_parameters_are_errors() {
    let robot = Robot::panda();
    let bad = MppiConfig {
        particles: 1,
        ..small()
    };
    let e = Mppi::new(&robot, &ACC, bad, CostConfig::default())
        .err()
        .unwrap();
    assert!(e.to_string().contains("mpc.particles"), "{e}");
    let e = Mppi::new(&robot, &[1.0; 3], small(), CostConfig::default())
        .err()
        .unwrap();
    assert!(e.to_string().contains("acceleration limits"), "{e}");
}

#[test]
fn a_moving_goal_is_costed_where_it_will_be() {
    let robot = Robot::panda();
    let goal = gripper_at(&robot, robot.home());
    let velocity = Vector3::new(0.01, -0.02, 0.0);
    let task = PoseReaching {
        goals: vec![goal],
        velocity,
        rotation_weight: 1.0,
    };
    let later = nalgebra::Translation3::from(velocity * 2.0) * goal;
    let mut out = [0.0; 3];
    task.evaluate(&[goal, later, later], &[0.0, 2.0, 0.0], &mut out);
    assert!(out[0] < 1e-9 && out[1] < 1e-9, "{out:?}");
    // Where it is now is not where it will be.
    assert!((out[2] - velocity.norm() * 2.0).abs() < 1e-9, "{out:?}");
}

#[test]
fn a_set_covariance_holds_until_the_next_reset() {
    let robot = Robot::panda();
    let home = robot.home().to_vec();
    let task = reaching_from_home(&robot, &[0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let (world, state) = free_at_rest(&robot, &home);
    let costs = CostConfig::default();
    let mut plain = Mppi::new(&robot, &ACC, small(), costs.clone()).unwrap();
    let mut fine = Mppi::new(&robot, &ACC, small(), costs).unwrap();
    for bad in [0.0, -1.0, f64::NAN, 1e3] {
        assert!(fine.set_covariance(bad).is_err(), "{bad}");
    }
    fine.set_covariance(0.0001).unwrap();
    let a = plain.step(&world, &task, &state).action;
    let b = fine.step(&world, &task, &state).action;
    // The same samples, scaled down: a smaller first move.
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!(norm(&b) < 0.5 * norm(&a), "{b:?} vs {a:?}");
    plain.reset();
    fine.reset();
    assert_eq!(
        plain.step(&world, &task, &state).action,
        fine.step(&world, &task, &state).action
    );
}

#[test]
fn a_guide_that_reaches_the_goal_is_taken_and_a_malformed_one_refused() {
    let robot = Robot::panda();
    let home = robot.home().to_vec();
    let task = reaching_from_home(&robot, &[0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    // Noise too fine to find the goal within the horizon on its own.
    let config = MppiConfig {
        covariance: 1e-6,
        ..small()
    };
    let dts = config.step_lengths();
    let horizon: f64 = dts.iter().sum();
    // Bang-bang on the first joint: 0.3 rad in the horizon, at rest at its end.
    let a = 0.3 / (horizon / 2.0).powi(2);
    let mut guide = vec![0.0; dts.len() * 7];
    let mut start = 0.0;
    for (t, dt) in dts.iter().enumerate() {
        guide[t * 7] = if start + dt / 2.0 < horizon / 2.0 {
            a
        } else {
            -a
        };
        start += dt;
    }
    let (world, state) = free_at_rest(&robot, &home);
    let mut plain = Mppi::new(&robot, &ACC, config.clone(), CostConfig::default()).unwrap();
    let alone = plain.step(&world, &task, &state).action;
    let mut guided = Mppi::new(&robot, &ACC, config.clone(), CostConfig::default()).unwrap();
    guided.set_guide(guide.clone()).unwrap();
    let taken = guided.step(&world, &task, &state).action;
    assert!(alone[0].abs() < 0.1 * a, "{alone:?}");
    assert!(taken[0] > 0.5 * a, "{taken:?} against a guide of {a}");
    assert!(taken[1..].iter().all(|v| v.abs() < 0.1 * a), "{taken:?}");
    assert!(guided.set_guide(vec![0.0; 7]).is_err());
    guide[3] = f64::NAN;
    assert!(guided.set_guide(guide).is_err());
}
