//! The physics grasp trial on a box: a centred grasp holds it, a grasp beside it closes
//! on air.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use nmf_core::{Gripper, Object, Pose};
use nmf_sim::{Outcome, PhysicsConfig, PhysicsObject};

/// The hand pointing down, fingers closing along the object's x, TCP at `tcp` (world).
fn top_down(tcp: Vector3<f64>) -> Pose {
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    Translation3::from(tcp) * down * Gripper::tcp().inverse()
}

/// box_a (0.05 × 0.05 × 0.12 m) standing upright, its centre 0.06 m above the table.
fn upright() -> (PhysicsObject, Pose) {
    let object = Object::builtin("box_a").unwrap();
    (
        PhysicsObject::new(&object).unwrap(),
        Translation3::new(0.5, 0.0, 0.06) * UnitQuaternion::identity(),
    )
}

#[test]
fn a_centred_box_grasp_holds_the_box_when_lifted() {
    let (p, rest) = upright();
    // Fingers across the 0.05 m faces, 3 cm below the top.
    let grasp = top_down(Vector3::new(0.5, 0.0, 0.09));
    let r = p.trial(&grasp, &rest, &PhysicsConfig::default());
    assert_eq!(r.outcome, Outcome::Held, "{r:?}");
    assert!(r.success);
    assert!(!r.start_collision);
    assert!((r.closed_opening - 0.05).abs() < 3e-3, "{r:?}");
    assert!(r.lifted > 0.14, "{r:?}");
    assert!(r.slip < 0.01, "{r:?}");
}

#[test]
fn a_grasp_beside_the_box_closes_on_air() {
    let (p, rest) = upright();
    let grasp = top_down(Vector3::new(0.5, 0.12, 0.09));
    let r = p.trial(&grasp, &rest, &PhysicsConfig::default());
    assert_eq!(r.outcome, Outcome::Missed, "{r:?}");
    assert!(!r.success);
    assert!(r.closed_opening < 1e-3, "{r:?}");
    assert!(r.lifted.abs() < 1e-3, "{r:?}");
}

#[test]
fn a_weak_grip_drops_a_heavy_box() {
    let (p, rest) = upright();
    let grasp = top_down(Vector3::new(0.5, 0.0, 0.09));
    // 0.3 kg·(9.81 m/s²) needs ≥ 1.5 N per finger at μ = 1; 0.5 N cannot hold it.
    let weak = PhysicsConfig {
        grip_force: 0.5,
        density: 1000.0,
        ..Default::default()
    };
    let r = p.trial(&grasp, &rest, &weak);
    assert_eq!(r.outcome, Outcome::Dropped, "{r:?}");
}
