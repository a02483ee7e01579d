//! The physics grasp trial on hand-made cases, one for each way a grasp ends: a centred
//! grasp holds; a fingertip that comes down on the top face knocks the box; a hand beside
//! the box closes on air; a grasp near the end of a long box lets it pivot in the pads,
//! turned in the hand (slipped) or, further out, with its far end left on the table
//! (dropped); a weak grip lets a heavy box fall; an elbow that sweeps the box knocks it.

use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
use nmf_core::{Gripper, Object, Pose};
use nmf_sim::{Approach, ArmSphere, Outcome, Part, PhysicsConfig, PhysicsObject, TrialResult};

/// The hand pointing down (approach −z), turned `yaw` about the vertical (0: fingers
/// closing along world x), TCP at `tcp` (world).
fn top_down(tcp: Vector3<f64>, yaw: f64) -> Pose {
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    Translation3::from(tcp) * turn * down * Gripper::tcp().inverse()
}

/// The hand coming straight down from 8 cm above the grasp at 5 cm/s.
fn from_above(grasp: &Pose) -> Approach {
    Approach::straight(grasp, 0.08, 0.05)
}

/// box_a (0.05 × 0.05 × 0.12 m) standing upright, its centre 0.06 m above the table.
fn upright() -> (PhysicsObject, Pose) {
    let object = Object::builtin("box_a").unwrap();
    (
        PhysicsObject::new(&object).unwrap(),
        Translation3::new(0.5, 0.0, 0.06) * UnitQuaternion::identity(),
    )
}

/// `name` lying with its long (z) side along world x and its x side vertical, centred at
/// (0.5, 0) on the table.
fn lying(name: &str) -> (PhysicsObject, Pose, [f64; 3]) {
    let object = Object::builtin(name).unwrap();
    let e: [f64; 3] = object.extents().into();
    let pose = Translation3::new(0.5, 0.0, e[0] / 2.0)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
    (PhysicsObject::new(&object).unwrap(), pose, e)
}

fn trial(p: &PhysicsObject, approach: &Approach, rest: &Pose) -> TrialResult {
    p.trial(approach, rest, &PhysicsConfig::default())
}

#[test]
fn a_centred_box_grasp_holds_the_box_when_lifted() {
    let (p, rest) = upright();
    // Fingers across the 0.05 m faces, 3 cm below the top.
    let grasp = top_down(Vector3::new(0.5, 0.0, 0.09), 0.0);
    let r = trial(&p, &from_above(&grasp), &rest);
    assert_eq!(r.outcome, Outcome::Held, "{r:?}");
    assert!(r.success && !r.knocked && !r.grasp_collision, "{r:?}");
    // The fingers pass beside the box on the way down: nothing touches it before closing.
    assert!(r.first_contact.is_none(), "{r:?}");
    assert!((r.closed_opening - 0.05).abs() < 3e-3, "{r:?}");
    assert!(r.lifted > 0.14, "{r:?}");
    assert!(r.slip < 0.01 && r.slip_deg < 10.0, "{r:?}");
}

#[test]
fn a_fingertip_coming_down_on_the_top_face_knocks_the_box() {
    let (p, rest) = upright();
    // 3.5 cm off centre: the right finger (its pad at x = −0.005 m from the box's centre)
    // comes down on the top face.
    let grasp = top_down(Vector3::new(0.535, 0.0, 0.09), 0.0);
    let r = trial(&p, &from_above(&grasp), &rest);
    assert!(
        matches!(r.outcome, Outcome::Knocked | Outcome::Missed),
        "{r:?}"
    );
    assert!(!r.success, "{r:?}");
    let touch = r.first_contact.expect("the fingertip meets the top face");
    // The fingertip is 0.9 cm below the TCP and the top 3 cm above it: contact about
    // (8 - 3 - 0.9 cm) / 5 cm/s ≈ 0.8 s into the 1.6 s descent.
    assert!((0.6..1.0).contains(&touch.seconds), "{r:?}");
    assert_eq!(touch.part, Part::Hand);
    // The same grasp placed there without an approach (the kinematic reach of old) does
    // not see the collision: the hand starts inside the box.
    assert!(r.grasp_collision, "{r:?}");
}

#[test]
fn a_grasp_beside_the_box_closes_on_air() {
    let (p, rest) = upright();
    let grasp = top_down(Vector3::new(0.5, 0.12, 0.09), 0.0);
    let r = trial(&p, &from_above(&grasp), &rest);
    assert_eq!(r.outcome, Outcome::Missed, "{r:?}");
    assert!(!r.success && !r.knocked, "{r:?}");
    assert!(r.closed_opening < 1e-3, "{r:?}");
    assert!(r.lifted.abs() < 1e-3, "{r:?}");
}

#[test]
fn a_grasp_near_the_end_of_a_long_box_pivots_it_out() {
    let (p, rest, e) = lying("box_b");
    // Across the 0.065 m side (world y), 1.5 cm below the top face, at `offset` (m) from
    // the centre along the 0.18 m slab.
    let depth = e[0] - 0.015;
    let at = |offset: f64| {
        let g = top_down(
            Vector3::new(0.5 + offset, 0.0, depth),
            std::f64::consts::FRAC_PI_2,
        );
        trial(&p, &from_above(&g), &rest)
    };
    let r = at(0.0);
    assert_eq!(r.outcome, Outcome::Held, "centred: {r:?}");
    assert!(r.slip_deg < 2.0, "centred: {r:?}");
    // 6.5 cm out the slab's weight (0.47 kg) turns it about the pads' axis past 10°, but
    // it hangs clear of the table: carried up, turned in the hand.
    let r = at(0.065);
    assert_eq!(r.outcome, Outcome::Slipped, "6.5 cm out: {r:?}");
    assert!(r.lifted > 0.075 && r.slip_deg > 10.0 && !r.knocked, "{r:?}");
    // 7.8 cm out (the pads at the end) it turns further and its far end stays down on
    // the table: judged by its lowest point, it did not rise.
    let r = at(0.078);
    assert_eq!(r.outcome, Outcome::Dropped, "7.8 cm out: {r:?}");
    assert!(r.lifted < 0.075 && r.slip_deg > 30.0, "{r:?}");
}

#[test]
fn a_weak_grip_drops_a_heavy_box() {
    let (p, rest) = upright();
    let grasp = top_down(Vector3::new(0.5, 0.0, 0.09), 0.0);
    // 0.3 kg·(9.81 m/s²) needs ≥ 2.9 N per finger at μ = 0.5; 0.5 N cannot hold it.
    let weak = PhysicsConfig {
        grip_force: 0.5,
        ..Default::default()
    };
    let r = p.trial(&from_above(&grasp), &rest, &weak);
    assert_eq!(r.outcome, Outcome::Dropped, "{r:?}");
}

#[test]
fn an_arm_sphere_sweeping_the_box_knocks_it() {
    let (p, rest) = upright();
    let grasp = top_down(Vector3::new(0.5, 0.0, 0.09), 0.0);
    let hand = from_above(&grasp);
    // The same descent, and a 4 cm sphere (an elbow) passing through the box's upper
    // half along world y during it.
    let times = vec![0.0, 1.6];
    let elbow = ArmSphere {
        radius: 0.04,
        centres: vec![Point3::new(0.5, -0.15, 0.05), Point3::new(0.5, 0.15, 0.05)],
    };
    let swept = Approach::new(
        times,
        vec![grasp * Translation3::new(0.0, 0.0, -0.08), grasp],
        vec![elbow],
    )
    .unwrap();
    assert_eq!(trial(&p, &hand, &rest).outcome, Outcome::Held);
    let r = trial(&p, &swept, &rest);
    assert_eq!(r.outcome, Outcome::Knocked, "{r:?}");
    assert_eq!(r.first_contact.map(|c| c.part), Some(Part::Arm), "{r:?}");
}

#[test]
fn on_a_belt_a_hand_that_moves_with_the_box_holds_it_and_a_still_one_knocks_it() {
    let (p, rest) = upright();
    // Along the fingers' closing axis: a hand left behind meets the box with a finger.
    let belt = Vector3::new(0.015, 0.0, 0.0);
    let config = PhysicsConfig::default();
    // The same centred descent as above, carried along with the box: the hand's poses at
    // 0, 0.8 and 1.6 s shifted by the belt's travel then.
    let grasp = top_down(Vector3::new(0.5, 0.0, 0.09), 0.0);
    let times = vec![0.0, 0.8, 1.6];
    let tracking: Vec<Pose> = times
        .iter()
        .map(|&t| {
            Translation3::from(belt * t) * grasp * Translation3::new(0.0, 0.0, -0.05 * (1.6 - t))
        })
        .collect();
    let r = p.trial_on_belt(
        &Approach::new(times.clone(), tracking, Vec::new()).unwrap(),
        &rest,
        &belt,
        &config,
    );
    assert_eq!(r.outcome, Outcome::Held, "{r:?}");
    // The box rode the belt: its motion against the belt's is what counts as a knock.
    assert!(r.moved_before_close < 2e-3, "{r:?}");
    // A hand that comes down where the box was, not where it is: the belt carries the box
    // 24 mm on, into a finger 15 mm away, before it closes.
    let still: Vec<Pose> = times
        .iter()
        .map(|&t| grasp * Translation3::new(0.0, 0.0, -0.05 * (1.6 - t)))
        .collect();
    let r = p.trial_on_belt(
        &Approach::new(times, still, Vec::new()).unwrap(),
        &rest,
        &belt,
        &config,
    );
    assert!(
        matches!(r.outcome, Outcome::Knocked | Outcome::Missed),
        "{r:?}"
    );
    assert!(r.first_contact.is_some(), "{r:?}");
}
