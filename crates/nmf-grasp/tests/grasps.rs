//! Grasps on the built-in objects and on meshes made here.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::{Point3, Vector3};
use nmf_core::gripper::TCP_Z;
use nmf_core::{CollisionChecker, Gripper, Object, step_length};
use nmf_grasp::{
    GoalKind, GraspConfig, anchor_grasps, grasp_distance, sample_grasps, stable_poses,
};

fn small_config() -> GraspConfig {
    GraspConfig {
        samples: 400,
        ..Default::default()
    }
}

/// A built-in object in its likeliest stable pose, a checker for the default hand, and
/// the object's grasps.
fn grasps_on(
    name: &str,
) -> (
    Object,
    nmf_core::Pose,
    CollisionChecker,
    nmf_grasp::GraspSet,
) {
    let object = Object::builtin(name).unwrap();
    let rest = stable_poses(&object).unwrap()[0].pose;
    let gripper = Gripper::default();
    let checker = CollisionChecker::new(gripper.clone());
    let set = sample_grasps(&object, &rest, &gripper, &small_config()).unwrap();
    (object, rest, checker, set)
}

#[test]
fn exported_grasps_are_valid() {
    let gripper = Gripper::default();
    let checker = CollisionChecker::new(gripper.clone());
    for name in nmf_core::object::BUILTIN_OBJECTS {
        let object = Object::builtin(name).unwrap();
        let rest = stable_poses(&object).unwrap()[0].pose;
        let set = sample_grasps(&object, &rest, &gripper, &small_config()).unwrap();
        assert!(set.grasps.len() >= 20, "{name}: {}", set.grasps.len());
        let pad = gripper.finger_pads()[0];
        for g in &set.grasps {
            assert!(!checker.collides_exact(&object, &g.pose), "{name}");
            assert!(!checker.hits_table_exact(&(rest * g.pose)), "{name}");
            assert!((0.0..=1.0).contains(&g.score));
            for (k, c) in g.contacts.iter().enumerate() {
                let c = Point3::from(*c);
                assert!(
                    object.signed_distance(&c).abs() < 0.002,
                    "{name}: contact off the surface"
                );
                // In the gripper frame the contact lies on the closing line, within the
                // pad's length, between the fingers, on the side of its finger.
                let local = g.pose.inverse() * c;
                assert!(local.y.abs() <= pad.half_size[0]);
                assert!(
                    (local.z - pad.center[2]).abs() <= pad.half_size[1],
                    "{name}: {local}"
                );
                assert!(local.x.abs() <= gripper.opening() / 2.0);
                assert_eq!(local.x > 0.0, k == 0);
            }
            assert!(
                (Point3::from(g.contacts[0]) - Point3::from(g.contacts[1])).norm() - g.width < 1e-9
            );
        }
    }
}

#[test]
fn the_bowl_is_grasped_at_its_rim() {
    let object = Object::builtin("bowl").unwrap();
    let rest = stable_poses(&object).unwrap()[0].pose;
    let set = sample_grasps(&object, &rest, &Gripper::default(), &small_config()).unwrap();
    let (_, hi) = object.bounds();
    for g in &set.grasps {
        // Both contacts within the top 3 cm of the 5.5 cm bowl, across its 5 mm wall.
        for c in &g.contacts {
            assert!(hi.z - c[2] < 0.03, "contact {c:?} is not at the rim");
        }
        assert!(g.width < 0.007);
        // Approaching from above.
        assert!((rest.rotation * (g.pose.rotation * Vector3::z())).z < 0.0);
    }
}

#[test]
fn sampling_is_deterministic_and_thread_independent() {
    let object = Object::builtin("box_c").unwrap();
    let rest = stable_poses(&object).unwrap()[0].pose;
    let gripper = Gripper::default();
    let run = || sample_grasps(&object, &rest, &gripper, &small_config()).unwrap();
    let a = run();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let b = one.install(run);
    assert_eq!(a.grasps.len(), b.grasps.len());
    for (x, y) in a.grasps.iter().zip(&b.grasps) {
        assert_eq!(x.pose, y.pose);
    }
    let other = sample_grasps(
        &object,
        &rest,
        &gripper,
        &GraspConfig {
            seed: 1,
            ..small_config()
        },
    )
    .unwrap();
    assert_ne!(other.grasps[0].pose, a.grasps[0].pose);
}

#[test]
fn anchors_spread_out_and_flips_swap_the_fingers() {
    let (object, rest, checker, set) = grasps_on("box_a");
    let k = 16;
    let goals = anchor_grasps(&set, k, &object, &rest, &checker, |_| true, |_, _| true);
    assert_eq!(goals.len(), 2 * k);
    let anchors: Vec<_> = goals
        .iter()
        .filter(|g| g.kind == GoalKind::Anchor)
        .collect();
    assert_eq!(anchors.len(), k);
    let mean_pairwise = |poses: &[nmf_core::Pose]| {
        let mut sum = 0.0;
        let mut n = 0;
        for i in 0..poses.len() {
            for j in 0..i {
                sum += step_length(&poses[i], &poses[j]);
                n += 1;
            }
        }
        sum / n as f64
    };
    let anchor_poses: Vec<_> = anchors.iter().map(|g| g.pose).collect();
    // Average over many random subsets of the same size (every 7th grasp from offsets).
    let mut random = 0.0;
    let trials = 20;
    for t in 0..trials {
        let subset: Vec<_> = (0..k)
            .map(|i| set.grasps[(t * 31 + i * 97) % set.grasps.len()].pose)
            .collect();
        random += mean_pairwise(&subset) / trials as f64;
    }
    assert!(
        mean_pairwise(&anchor_poses) > random,
        "{} vs {random}",
        mean_pairwise(&anchor_poses)
    );
    for pair in goals.chunks(2) {
        let (a, f) = (&pair[0], &pair[1]);
        assert_eq!(
            (a.kind, f.kind, a.anchor),
            (GoalKind::Anchor, GoalKind::Flipped, f.anchor)
        );
        assert!(
            !checker.collides_exact(&object, &a.pose) && !checker.collides_exact(&object, &f.pose)
        );
        // Same TCP, same approach, fingers swapped.
        let tcp = |p: &nmf_core::Pose| p * Point3::new(0.0, 0.0, TCP_Z);
        assert!((tcp(&a.pose) - tcp(&f.pose)).norm() < 1e-12);
        assert!((a.pose.rotation * Vector3::z() - f.pose.rotation * Vector3::z()).norm() < 1e-12);
        assert!((a.pose.rotation * Vector3::x() + f.pose.rotation * Vector3::x()).norm() < 1e-12);
    }
}

#[test]
fn anchors_are_spread_over_grasps_up_to_the_flip() {
    // A grasp and its flip are one grasp of the symmetric hand: the anchors, picked by
    // farthest point sampling under that distance, lie farther from each other than any
    // grasp lies from its nearest anchor — which fails when an anchor sits next to
    // another's flip.
    let (object, rest, checker, set) = grasps_on("box_a");
    let goals = anchor_grasps(&set, 16, &object, &rest, &checker, |_| true, |_, _| true);
    let anchors: Vec<_> = goals
        .iter()
        .filter(|g| g.kind == GoalKind::Anchor)
        .map(|g| g.pose)
        .collect();
    let mut closest_pair = f64::INFINITY;
    for i in 0..anchors.len() {
        for j in 0..i {
            closest_pair = closest_pair.min(grasp_distance(&anchors[i], &anchors[j]));
        }
    }
    let cover = set
        .grasps
        .iter()
        .map(|g| {
            anchors
                .iter()
                .map(|a| grasp_distance(&g.pose, a))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max);
    assert!(closest_pair >= cover - 1e-12, "{closest_pair} < {cover}");
    assert!(closest_pair > 0.01, "{closest_pair}");
}

#[test]
fn anchors_and_their_flips_are_all_reachable() {
    // Only grasps whose TCP is on the object's +x side, and whose flip the "arm" takes
    // too: the anchors are picked among those, not dropped after picking.
    let (object, rest, checker, set) = grasps_on("box_b");
    let tcp = |p: &nmf_core::Pose| p * Point3::new(0.0, 0.0, TCP_Z);
    let asked = AtomicUsize::new(0);
    let goals = anchor_grasps(
        &set,
        8,
        &object,
        &rest,
        &checker,
        |p| {
            asked.fetch_add(1, Ordering::Relaxed);
            tcp(p).x > 0.0
        },
        |_, _| true,
    );
    assert_eq!(goals.len(), 16);
    assert!(goals.iter().all(|g| tcp(&g.pose).x > 0.0));
    let asked = asked.into_inner();
    assert!(asked < set.grasps.len(), "{asked} of {}", set.grasps.len());
    // Nothing reachable: no goals.
    assert!(anchor_grasps(&set, 8, &object, &rest, &checker, |_| false, |_, _| true).is_empty());
}

#[test]
fn anchors_are_picked_among_the_grasps_that_hold() {
    // "Holds" (a physics trial in nmf generate): only grasps whose TCP is on the object's
    // +y side; asked once per grasp, after the grasp and its flip passed the other checks,
    // with the rest pose the anchors are picked in.
    let (object, rest, checker, set) = grasps_on("box_b");
    let tcp = |p: &nmf_core::Pose| p * Point3::new(0.0, 0.0, TCP_Z);
    let (reached, asked) = (AtomicUsize::new(0), Mutex::new(Vec::new()));
    let goals = anchor_grasps(
        &set,
        8,
        &object,
        &rest,
        &checker,
        |_| {
            reached.fetch_add(1, Ordering::Relaxed);
            true
        },
        |p, r| {
            assert_eq!(*r, rest);
            asked.lock().unwrap().push(*p);
            tcp(p).y > 0.0
        },
    );
    let (reached, asked) = (reached.into_inner(), asked.into_inner().unwrap());
    assert_eq!(goals.len(), 16);
    assert!(goals.iter().all(|g| tcp(&g.pose).y > 0.0));
    assert_eq!(reached, 2 * asked.len());
    for (i, a) in asked.iter().enumerate() {
        assert!(!asked[..i].contains(a), "grasp {a:?} asked twice");
    }
    assert!(anchor_grasps(&set, 8, &object, &rest, &checker, |_| true, |_, _| false).is_empty());
}

#[test]
fn an_object_too_wide_everywhere_has_no_grasp() {
    // A 0.12 m cube: wider than the 0.08 m opening across every pair of faces.
    let object = Object::cuboid("big_cube", [0.12; 3]).unwrap();
    let rest = stable_poses(&object).unwrap()[0].pose;
    let err = sample_grasps(&object, &rest, &Gripper::default(), &small_config())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("big_cube: no grasp fits") && err.contains("wider"),
        "{err}"
    );
}

/// The sampler validates its own configuration: a library caller gets the command
/// line's error naming the key, before any work (an absurd sample count is an error, not
/// an allocation that aborts).
#[test]
fn the_sampler_validates_its_configuration() {
    let object = Object::builtin("box_a").unwrap();
    let rest = nalgebra::Isometry3::identity();
    let cases: [(&str, GraspConfig); 4] = [
        (
            "grasps.friction",
            GraspConfig {
                friction: f64::NAN,
                ..Default::default()
            },
        ),
        (
            "grasps.samples",
            GraspConfig {
                samples: usize::MAX,
                ..Default::default()
            },
        ),
        (
            "grasps.approaches",
            GraspConfig {
                approaches: 0,
                ..Default::default()
            },
        ),
        (
            "grasps.depths",
            GraspConfig {
                depths: vec![],
                ..Default::default()
            },
        ),
    ];
    for (key, config) in cases {
        let e = sample_grasps(&object, &rest, &Gripper::default(), &config).unwrap_err();
        assert!(
            matches!(e, nmf_grasp::Error::Config(ref c) if c.key == key),
            "{key}: {e}"
        );
    }
}

#[test]
fn a_pose_is_a_grasp_along_its_own_closing_line() {
    use nalgebra::{Translation3, UnitQuaternion};
    let (object, rest, checker, set) = grasps_on("box_a");
    let config = small_config();
    let grid = nmf_core::SdfGrid::with_spec(&object, &config.sdf).unwrap();
    let through =
        |pose: &nmf_core::Pose| config.grasp_through(&object, &grid, &checker, &rest, pose);
    let tcp = |pose: &nmf_core::Pose| (pose * Gripper::tcp()).translation.vector;
    assert!(set.grasps.len() >= 100, "{}", set.grasps.len());
    for g in &set.grasps {
        // A sampled grasp, at whatever depth, is its own grasp.
        let same = through(&g.pose).expect("a sampled grasp passes");
        assert!((tcp(&same.pose) - tcp(&g.pose)).norm() < 1e-6);
        for c in &same.contacts {
            assert!(object.signed_distance(&Point3::from(*c)).abs() < 1e-6);
        }
        // Off centre along the closing line: the fingers centre it again, moving it along
        // that line only, to a grasp that is its own.
        let x = g.pose.rotation * Vector3::x();
        let off = Translation3::from(x * 0.004) * g.pose;
        let back = through(&off).expect("an off-centre grasp is centred");
        let moved = tcp(&back.pose) - tcp(&off);
        assert!((moved - x * moved.dot(&x)).norm() < 1e-9);
        assert!(back.pose.rotation.angle_to(&off.rotation) < 1e-12);
        let again = through(&back.pose).expect("a centred grasp passes");
        assert!((tcp(&again.pose) - tcp(&back.pose)).norm() < 1e-6);
        // Backed off 10 cm along the approach, the fingers close on air.
        let z = g.pose.rotation * Vector3::z();
        assert!(through(&(Translation3::from(-z * 0.1) * g.pose)).is_none());
        // Turned 50 degrees about the approach, the closing line leaves the friction
        // cone (half angle atan 0.5 = 26.6 degrees; the sampler tilts it up to half that).
        let turned =
            g.pose * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 50f64.to_radians());
        let turned = Translation3::from(tcp(&g.pose) - tcp(&turned)) * turned;
        assert!(through(&turned).is_none());
    }
}
