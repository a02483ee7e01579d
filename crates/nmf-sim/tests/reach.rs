//! Reaching episodes on the built-in box with the oracle controller (no model needed).

use nmf_core::Object;
use nmf_mpc::{CostConfig, Mppi, MppiConfig};
use nmf_sim::{Bench, Controller, Mode, ReachConfig, summarise};

fn bench() -> Bench {
    Bench::panda(Object::builtin("box_a").unwrap()).unwrap()
}

fn mpc(bench: &Bench) -> Mppi {
    let config = MppiConfig {
        particles: 64,
        seed: 5,
        ..MppiConfig::default()
    };
    let costs = CostConfig {
        task_every: 10,
        ..CostConfig::default()
    };
    Mppi::new(&bench.robot, &bench.acceleration_limits, config, costs).unwrap()
}

#[test]
fn oracle_episodes_approach_a_grasp_within_the_limits() {
    let bench = bench();
    let config = ReachConfig {
        steps: 200,
        ..ReachConfig::default()
    };
    let mut mpc = mpc(&bench);
    let mut results = Vec::new();
    for (i, mode) in [Mode::Static, Mode::Dynamic].into_iter().enumerate() {
        let spec = bench.draw_episode(&config, mode, 0.02, 3, i).unwrap();
        assert_eq!(spec, bench.draw_episode(&config, mode, 0.02, 3, i).unwrap());
        if mode == Mode::Dynamic {
            let speed = (spec.velocity[0].powi(2) + spec.velocity[1].powi(2)).sqrt();
            assert!(speed >= config.speed[0] - 1e-12 && speed <= config.speed[1] + 1e-12);
        }
        let mut seen = 0;
        let r = bench.run_episode(&config, &mut mpc, &Controller::Oracle, &spec, &mut |_| {
            seen += 1
        });
        assert_eq!(seen, 200);
        assert_eq!(r.steps.len(), 200);
        // Never outside the joint limits, nothing discarded.
        assert!(r.steps.iter().all(|s| !s.limit_violation));
        assert!(r.steps.iter().all(|s| s.discarded == 0));
        let first = r.steps[0].translation_error;
        let last = r.steps[199].translation_error;
        assert!(last < 0.5 * first, "{mode:?}: {first:.3} -> {last:.3} m");
        results.push(r);
    }
    let s = summarise(&results, &config, 0.02);
    assert_eq!(s.episodes, 2);
    assert_eq!(s.translation_error.mean.len(), 200);
    assert_eq!(s.limit_violation_steps, 0);
    assert!(s.final_translation_error.mean < s.translation_error.mean[0]);
}

#[test]
fn bad_reach_parameters_are_errors() {
    let c = ReachConfig {
        speed: [0.1, 0.01],
        ..ReachConfig::default()
    };
    assert!(
        c.validate()
            .unwrap_err()
            .to_string()
            .contains("reach.speed")
    );
    let c = ReachConfig {
        steps: 0,
        ..ReachConfig::default()
    };
    assert!(
        c.validate()
            .unwrap_err()
            .to_string()
            .contains("reach.steps")
    );
    let c = ReachConfig {
        closest_plans: 5000,
        ..ReachConfig::default()
    };
    assert!(
        c.validate()
            .unwrap_err()
            .to_string()
            .contains("reach.closest_plans")
    );
}

/// A robot base far from the table is found at once (the reach bound), not after a
/// thousand draws of IK; the Panda's bound covers what FK gives.
#[test]
fn an_unreachable_placement_is_an_error_at_once() {
    let mut bench = bench();
    let reach = bench.robot.reach();
    for q in [[0.0; 7], nmf_robot::PANDA_HOME] {
        let d = bench.robot.tcp(&q).translation.vector.norm();
        assert!(d <= reach, "{d} > {reach}");
    }
    assert!(reach < 1.5, "{reach}");
    bench
        .robot
        .set_base(nalgebra::Isometry3::translation(100.0, 100.0, 0.0));
    let err = bench
        .draw_episode(&ReachConfig::default(), Mode::Static, 0.02, 3, 0)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("no grasp can be reached") && err.contains("robot.base"),
        "{err}"
    );
}

#[test]
fn the_closest_grasp_is_the_one_of_least_path_length() {
    use nalgebra::{Isometry3, Vector3};
    use nmf_sim::ClosestGrasp;
    use rand::{RngExt, SeedableRng};
    let bench = bench();
    let by_path = ReachConfig::default();
    let by_keypoints = ReachConfig {
        closest: ClosestGrasp::Keypoints,
        ..ReachConfig::default()
    };
    assert_eq!(by_path.closest, ClosestGrasp::PathLength);
    let object = bench.rest;
    // At a grasp, that grasp, with no way to go.
    let g = object * bench.grasps[7];
    let e = bench.grasp_error_at(&g, &object, &by_path);
    assert_eq!(e.grasp, 7);
    assert!(e.path_length < 1e-12 && e.translation < 1e-9 && e.rotation_deg < 1e-6);
    // Hands all around the object: the path is never shorter than the straight-line
    // distance to the nearest grasp, equals it where that grasp is the answer, and some
    // hands have the object between them and it.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let (mut longer, mut elsewhere) = (0, 0);
    for _ in 0..200 {
        let tcp = Vector3::new(
            rng.random_range(-0.12..0.12),
            rng.random_range(-0.12..0.12),
            rng.random_range(0.0..0.25),
        );
        let rotation = nmf_core::se3::random_rotation(&mut rng);
        let hand = Isometry3::from_parts(tcp.into(), rotation) * nmf_core::Gripper::tcp().inverse();
        let k = bench.grasp_error_at(&hand, &object, &by_keypoints);
        let p = bench.grasp_error_at(&hand, &object, &by_path);
        assert!(p.path_length >= k.path_length - 1e-12, "{p:?} {k:?}");
        if p.grasp == k.grasp && p.path_length > k.path_length + 1e-9 {
            longer += 1;
        }
        if p.grasp != k.grasp {
            elsewhere += 1;
            assert!(p.path_length > k.path_length);
        }
        if p.path_length <= k.path_length + 1e-12 {
            assert_eq!(p.grasp, k.grasp);
        }
    }
    assert!(longer + elsewhere > 0, "no hand had the object in the way");
    assert!(
        elsewhere > 0,
        "no hand's closest grasp by path was another grasp"
    );
}
