//! The robot model on the built-in Panda and on small URDFs written here.

use nalgebra::{UnitQuaternion, Vector3};
use nmf_robot::{IkOptions, PANDA_HOME, Robot, TcpBatch, WorldSpheres};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn close(a: Vector3<f64>, b: Vector3<f64>, tol: f64) {
    assert!((a - b).norm() < tol, "{a} vs {b}");
}

#[test]
fn panda_fk_at_zero_matches_the_dh_table() {
    // q = 0: every link stacks straight up except the offsets a4 = 0.0825, a5 = −0.0825
    // (which cancel) and a7 = 0.088. Joint 7 sits at z = 0.333 + 0.316 + 0.384 = 1.033;
    // the twists −90+90+90−90+90+90 = 180° turn link 7's z axis down, so the flange is
    // 0.107 below joint 7 and the TCP another 0.1034 below: (0.088, 0, 0.8226).
    let robot = Robot::panda();
    assert_eq!(robot.dof(), 7);
    let tcp = robot.tcp(&[0.0; 7]);
    close(
        tcp.translation.vector,
        Vector3::new(0.088, 0.0, 1.033 - 0.107 - 0.1034),
        1e-12,
    );
    // Gripper z (approach) points down; gripper x = Rx(180°)·Rz(45°)·x = (cos45, −sin45, 0).
    close(tcp.rotation * Vector3::z(), -Vector3::z(), 1e-12);
    let s = std::f64::consts::FRAC_1_SQRT_2;
    close(tcp.rotation * Vector3::x(), Vector3::new(s, -s, 0.0), 1e-12);
}

#[test]
fn panda_fk_at_home_matches_planar_geometry() {
    // Home = (0, −π/4, 0, −3π/4, 0, π/2, π/4): joints 1, 3, 5 at 0 keep the arm in the x–z
    // plane and joints 2, 4, 6 turn about ±y:
    //   J3 = J2 + 0.316·(sin q2, 0, cos q2)              = (−0.223446, 0, 0.556446)
    //   link 3 is R_y(q2); J4 = J3 + 0.0825·(cos q2, 0, −sin q2) = (−0.165110, 0, 0.614780)
    //   link 4 is R_y(q2 − q4)·Rx(90°) = R_y(90°)·Rx(90°); J5 = J4 + (0.384, 0, 0.0825)
    //   link 6 is R_y(90° − q6)·Rx(90°) = Rx(90°); J7 = J5 + (0.088, 0, 0)
    //   link 7 is Rx(180°)·Rz(q7): the flange is 0.107 below J7, the TCP 0.1034 lower still.
    // So the flange is at (0.306890, 0, 0.590280) — Franka's documented ready pose — and
    // the TCP at (0.306890, 0, 0.486880), approach straight down, fingers along world y.
    let robot = Robot::panda();
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let j7 = Vector3::new(
        -0.316 * h + 0.0825 * h + 0.384 + 0.088,
        0.0,
        0.333 + 0.316 * h + 0.0825 * h + 0.0825,
    );
    let tcp = robot.tcp(&PANDA_HOME);
    close(
        tcp.translation.vector,
        j7 - Vector3::new(0.0, 0.0, 0.107 + 0.1034),
        1e-12,
    );
    close(
        tcp.translation.vector,
        Vector3::new(0.306890, 0.0, 0.486880),
        1e-5,
    );
    close(tcp.rotation * Vector3::z(), -Vector3::z(), 1e-12);
    close(tcp.rotation * Vector3::x(), -Vector3::y(), 1e-12);
    // All link frames: the flange link is where the TCP is, 0.1034 higher.
    let frames = robot.link_frames(&PANDA_HOME);
    let flange = frames[robot.link_index("panda_link8").unwrap()];
    close(
        flange.translation.vector,
        tcp.translation.vector + Vector3::new(0.0, 0.0, 0.1034),
        1e-12,
    );
    assert_eq!(frames.len(), robot.links().len());
    assert_eq!(robot.tip(), "nmf_tcp");
}

#[test]
fn batched_fk_equals_single_fk() {
    let robot = Robot::panda();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    // Not a multiple of the chunk or lane sizes, so partial groups are exercised.
    let n = 5003;
    let qs: Vec<Vec<f64>> = (0..n)
        .map(|_| robot.random_configuration(&mut rng))
        .collect();
    let mut q = vec![0.0; 7 * n];
    for (i, c) in qs.iter().enumerate() {
        for (j, v) in c.iter().enumerate() {
            q[j * n + i] = *v;
        }
    }
    let mut out = TcpBatch::default();
    robot.tcp_batch(&q, n, &mut out);
    assert_eq!(out.len(), n);
    for (i, c) in qs.iter().enumerate() {
        let single = robot.tcp(c);
        let batch = out.pose(i);
        assert!((single.translation.vector - batch.translation.vector).norm() < 1e-12);
        assert!(single.rotation.angle_to(&batch.rotation) < 1e-9);
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let robot = Robot::panda();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let h = 1e-6;
    for _ in 0..50 {
        let q = robot.random_configuration(&mut rng);
        let jac = robot.jacobian(&q);
        for k in 0..7 {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[k] += h;
            qm[k] -= h;
            let (tp, tm) = (robot.tcp(&qp), robot.tcp(&qm));
            let lin = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
            let ang = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
            close(jac.fixed_view::<3, 1>(0, k).into_owned(), lin, 1e-6);
            close(jac.fixed_view::<3, 1>(3, k).into_owned(), ang, 1e-6);
        }
    }
}

#[test]
fn the_tcp_and_jacobian_from_the_sphere_pass_equal_their_own_fk() {
    let robot = Robot::panda();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut world = WorldSpheres::default();
    for _ in 0..50 {
        let q = robot.random_configuration(&mut rng);
        robot.world_spheres(&q, &mut world);
        // Bit for bit: the controller takes either and must not depend on which.
        assert_eq!(robot.tcp_of(&world), robot.tcp(&q));
        assert_eq!(
            robot.tcp_and_jacobian_of(&world),
            robot.tcp_and_jacobian(&q)
        );
    }
}

#[test]
fn the_checks_on_the_spheres_they_place_answer_as_on_every_sphere() {
    // The checks place a link's spheres only where its bounding sphere comes close; the
    // answer must be that of testing every sphere, at every configuration.
    use rand::RngExt;
    let robot = Robot::panda();
    let object = nmf_core::Object::builtin("box_a").unwrap();
    let grid = nmf_core::SdfGrid::build(&object, 0.004, 0.05).unwrap();
    let m = robot.spheres();
    let links = robot.links().len();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let (mut all, mut lazy) = (WorldSpheres::default(), WorldSpheres::default());
    let mut seen = [[0usize; 2]; 3];
    for n in 0..2000 {
        let q = robot.random_configuration(&mut rng);
        robot.world_spheres(&q, &mut all);
        let c = all.centers();
        // The table anywhere from below the base to above the elbow; the object near a
        // random sphere, so that both answers of every check come up often.
        let table = rng.random_range(-0.2..0.8);
        let near = c[rng.random_range(0..c.len())].coords;
        let offset = Vector3::new(
            rng.random_range(-0.15..0.15),
            rng.random_range(-0.15..0.15),
            rng.random_range(-0.15..0.15),
        );
        let pose = nalgebra::Isometry3::from_parts(
            (near + offset).into(),
            UnitQuaternion::from_euler_angles(rng.random(), rng.random(), rng.random()),
        );
        let skip = (n % 2 == 0).then_some(links - 1);
        let spheres = |l: usize| (Some(l) != skip).then(|| m.range(l)).into_iter().flatten();
        let itself = m.self_collision_pairs().iter().any(|&(a, b)| {
            m.range(a).any(|i| {
                m.range(b).any(|k| {
                    let r = m.radius(i) + m.radius(k);
                    (c[i] - c[k]).norm_squared() < r * r
                })
            })
        });
        let on_table = (0..links)
            .filter(|&l| robot.links()[l].joint().is_some())
            .flat_map(spheres)
            .any(|i| c[i].z - m.radius(i) <= table);
        let in_object = (0..links)
            .flat_map(spheres)
            .any(|i| !grid.is_clear(&(pose.inverse() * c[i]), m.radius(i)));
        robot.world_frames(&q, &mut lazy);
        assert_eq!(robot.self_collides(&mut lazy), itself, "{q:?}");
        assert_eq!(robot.hits_table(&mut lazy, table, skip), on_table, "{q:?}");
        assert_eq!(
            robot.hits_object(&mut lazy, &pose, &grid, skip),
            in_object,
            "{q:?}"
        );
        for (s, hit) in seen.iter_mut().zip([itself, on_table, in_object]) {
            s[usize::from(hit)] += 1;
        }
    }
    assert!(seen.iter().flatten().all(|&k| k > 100), "{seen:?}");
}

/// A planar arm: three links of 0.3, 0.2 and 0.1 m along x, turning about z — written
/// with unusual axes (−z, 2z) and a fixed tool joint to exercise the general loader.
const PLANAR: &str = r#"<robot name="planar">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tool">
    <collision><origin xyz="0 0 0"/><geometry><sphere radius="0.02"/></geometry></collision>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 0 -1"/><limit velocity="1" effort="1"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.2 0 0"/><axis xyz="0 0 2"/><limit lower="-2" upper="2" velocity="1" effort="1"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="l3"/><child link="tool"/>
    <origin xyz="0.1 0 0"/></joint>
</robot>"#;

#[test]
fn a_planar_arm_loads_and_moves_as_computed_by_hand() {
    let robot = Robot::from_urdf_str(PLANAR, "planar.urdf", None).unwrap();
    assert_eq!(robot.dof(), 3);
    assert_eq!(robot.tip(), "tool");
    assert!(robot.joints()[1].lower.is_infinite());
    // Angles accumulate: θ1, θ1 − θ2 (axis −z), θ1 − θ2 + θ3.
    let q: [f64; 3] = [0.4, 0.9, -0.3];
    let a = [q[0], q[0] - q[1], q[0] - q[1] + q[2]];
    let want = Vector3::new(
        0.3 * a[0].cos() + 0.2 * a[1].cos() + 0.1 * a[2].cos(),
        0.3 * a[0].sin() + 0.2 * a[1].sin() + 0.1 * a[2].sin(),
        0.1,
    );
    let tcp = robot.tcp(&q);
    close(tcp.translation.vector, want, 1e-12);
    assert!(
        (tcp.rotation
            .angle_to(&UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a[2])))
            < 1e-12
    );
    // The tool sphere follows the tip.
    let mut world = WorldSpheres::default();
    robot.world_spheres(&q, &mut world);
    assert_eq!(world.centers().len(), 1);
    close(world.centers()[0].coords, want, 1e-12);
    // IK on a non-Panda chain: position and orientation of a reachable planar pose.
    let target = robot.tcp(&[1.0, -0.5, 0.7]);
    let r = robot.ik(&target, &[0.0; 3], &IkOptions::default());
    assert!(r.success, "{r:?}");
}

#[test]
fn a_prismatic_joint_slides_along_its_axis() {
    let urdf = r#"<robot name="slider">
      <link name="rail"/><link name="carriage"/>
      <joint name="slide" type="prismatic"><parent link="rail"/><child link="carriage"/>
        <origin xyz="0 0 0.5" rpy="0 0 1.5707963267948966"/><axis xyz="1 0 0"/>
        <limit lower="0" upper="1" velocity="0.5" effort="1"/></joint>
    </robot>"#;
    let robot = Robot::from_urdf_str(urdf, "slider.urdf", None).unwrap();
    // The axis is the origin's x, which the 90° yaw turns to world y.
    close(
        robot.tcp(&[0.25]).translation.vector,
        Vector3::new(0.0, 0.25, 0.5),
        1e-12,
    );
    let jac = robot.jacobian(&[0.25]);
    close(
        jac.fixed_view::<3, 1>(0, 0).into_owned(),
        Vector3::y(),
        1e-12,
    );
}

#[test]
fn bad_urdfs_are_clear_errors() {
    let err = |text: &str, tip: Option<&str>| {
        Robot::from_urdf_str(text, "arm.urdf", tip)
            .unwrap_err()
            .to_string()
    };
    assert!(err("<robot name=\"x\"><link name=", None).contains("arm.urdf: malformed URDF"));
    // The parser's own error stays reachable as the cause.
    let e = Robot::from_urdf_str("<robot", "arm.urdf", None).unwrap_err();
    assert!(std::error::Error::source(&e).is_some(), "{e}");
    let missing = r#"<robot name="x"><link name="a"/>
      <joint name="j" type="revolute"><parent link="a"/><child link="b"/><limit lower="0" upper="1" velocity="1" effort="1"/></joint></robot>"#;
    let e = err(missing, None);
    assert!(e.contains("missing link") && e.contains("\"b\""), "{e}");
    let branching = r#"<robot name="x"><link name="a"/><link name="b"/><link name="c"/>
      <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="0" upper="1" velocity="1" effort="1"/></joint>
      <joint name="j2" type="revolute"><parent link="a"/><child link="c"/><axis xyz="0 0 1"/><limit lower="0" upper="1" velocity="1" effort="1"/></joint></robot>"#;
    assert!(err(branching, None).contains("name the tip link"));
    let ok = Robot::from_urdf_str(branching, "arm.urdf", Some("c")).unwrap();
    assert_eq!((ok.dof(), ok.tip()), (1, "c"));
    assert!(ok.warnings().iter().any(|w| w.contains("ignored")));
    assert!(err(branching, Some("d")).contains("not in the URDF"));
    let floating = PLANAR.replace("type=\"continuous\"", "type=\"floating\"");
    assert!(err(&floating, None).contains("unsupported type"));
    let bad_limits = PLANAR.replace("lower=\"-2\" upper=\"2\"", "lower=\"2\" upper=\"-2\"");
    assert!(err(&bad_limits, None).contains("invalid limits"));
    assert!(
        Robot::from_urdf_file(std::path::Path::new("/no/such/robot.urdf"), None)
            .unwrap_err()
            .to_string()
            .contains("/no/such/robot.urdf")
    );
}

/// Every number of a URDF that reaches the kinematics or the sphere model is checked
/// where it is read: a NaN, an infinity, a zero or an absurd size is an error naming the
/// element, never a panic, an aborting allocation or a silent NaN later.
#[test]
fn urdf_numbers_that_are_not_finite_or_absurd_are_clear_errors() {
    let with = |from: &str, to: &str| {
        assert!(PLANAR.contains(from), "{from}");
        PLANAR.replace(from, to)
    };
    let err = |text: String| {
        Robot::from_urdf_str(&text, "arm.urdf", None)
            .map(|_| ())
            .unwrap_err()
            .to_string()
    };
    let sphere = "<sphere radius=\"0.02\"/>";
    for (geometry, want) in [
        (
            "<sphere radius=\"0\"/>",
            "sphere radius must be finite and positive",
        ),
        (
            "<sphere radius=\"NaN\"/>",
            "sphere radius must be finite and positive",
        ),
        ("<cylinder radius=\"0\" length=\"0.1\"/>", "radius must be"),
        ("<capsule radius=\"0\" length=\"0.1\"/>", "radius must be"),
        (
            "<cylinder radius=\"0.05\" length=\"inf\"/>",
            "length must be",
        ),
        (
            "<cylinder radius=\"1e-9\" length=\"0.1\"/>",
            "collision spheres",
        ),
        ("<box size=\"1e9 0.001 0.001\"/>", "collision spheres"),
        ("<box size=\"0.1 -0.1 0.1\"/>", "box size in y"),
    ] {
        let e = err(with(sphere, geometry));
        assert!(
            e.starts_with("arm.urdf: link \"tool\" collision 1") && e.contains(want),
            "{geometry}: {e}"
        );
    }
    for (from, to, want) in [
        ("upper=\"3\"", "upper=\"NaN\"", "invalid limits"),
        ("lower=\"-3\"", "lower=\"-inf\"", "invalid limits"),
        (
            "<origin xyz=\"0.3 0 0\"/>",
            "<origin xyz=\"NaN 0 0\"/>",
            "joint \"j2\": origin",
        ),
        (
            "<origin xyz=\"0.2 0 0\"/>",
            "<origin xyz=\"0.2 0 0\" rpy=\"0 inf 0\"/>",
            "joint \"j3\": origin",
        ),
        (
            "<origin xyz=\"0.1 0 0\"/>",
            "<origin xyz=\"inf 0 0\"/>",
            "joint \"tool_joint\": origin",
        ),
        (
            "<origin xyz=\"0.1 0 0\"/>",
            "<origin xyz=\"1e300 0 0\"/>",
            "beyond ±1000 m",
        ),
        ("lower=\"-3\"", "lower=\"-1e300\"", "beyond ±1000"),
        (
            "upper=\"3\" velocity=\"1\"",
            "upper=\"3\" velocity=\"-1\"",
            "velocity limit -1",
        ),
        (
            "upper=\"3\" velocity=\"1\"",
            "upper=\"3\" velocity=\"NaN\"",
            "velocity limit NaN",
        ),
        (
            "<origin xyz=\"0 0 0\"/><geometry>",
            "<origin xyz=\"0 NaN 0\"/><geometry>",
            "collision 1: origin",
        ),
    ] {
        let e = err(with(from, to));
        assert!(e.starts_with("arm.urdf: ") && e.contains(want), "{to}: {e}");
    }
    // Sizes at the limit's safe side load.
    for geometry in [
        "<cylinder radius=\"0.01\" length=\"0.5\"/>",
        "<capsule radius=\"0.01\" length=\"0.5\"/>",
        "<box size=\"0.3 0.3 0.005\"/>",
    ] {
        Robot::from_urdf_str(&with(sphere, geometry), "arm.urdf", None).unwrap();
    }
}

#[test]
fn ik_reaches_random_reachable_poses() {
    let robot = Robot::panda();
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let options = IkOptions::default();
    let n = 1000;
    let mut ok = 0;
    for _ in 0..n {
        let target = robot.tcp(&robot.random_configuration(&mut rng));
        let r = robot.ik(&target, &PANDA_HOME, &options);
        if r.success {
            ok += 1;
            assert!(robot.within_limits(&r.q));
            let reached = robot.tcp(&r.q);
            assert!(
                (reached.translation.vector - target.translation.vector).norm()
                    <= options.position_tolerance
            );
            assert!(reached.rotation.angle_to(&target.rotation) <= options.rotation_tolerance);
        } else {
            assert!(
                r.position_error > options.position_tolerance
                    || r.rotation_error > options.rotation_tolerance
            );
        }
    }
    assert!(ok >= 990, "{ok}/{n}");
}

#[test]
fn ik_along_a_path_is_continuous() {
    let robot = Robot::panda();
    let qa = PANDA_HOME;
    let qb = [0.6, 0.1, -0.3, -1.9, 0.4, 2.1, 0.2];
    let options = IkOptions::default();
    let mut q = qa.to_vec();
    let steps = 50;
    for s in 1..=steps {
        let t = s as f64 / steps as f64;
        let qt: Vec<f64> = qa.iter().zip(&qb).map(|(a, b)| a + (b - a) * t).collect();
        let r = robot.ik(&robot.tcp(&qt), &q, &options);
        assert!(r.success);
        let jump =
            r.q.iter()
                .zip(&q)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
        // The path moves each joint by at most 0.03 rad a step; the solution follows.
        assert!(jump < 0.1, "step {s}: jump {jump}");
        q = r.q;
    }
}

#[test]
fn panda_collision_model() {
    let robot = Robot::panda();
    let mut world = WorldSpheres::default();
    // Home: free of itself and of the table.
    robot.world_spheres(&PANDA_HOME, &mut world);
    assert!(
        !robot.self_collides(&mut world),
        "{:?}",
        robot.colliding_pairs(&PANDA_HOME)
    );
    assert!(!robot.hits_table(&mut world, 0.0, None));
    // Folded into itself: the elbow fully bent brings the hand back onto the upper arm.
    let folded = [0.0, 0.3, 0.0, -3.0, 0.0, 0.5, 0.0];
    robot.world_spheres(&folded, &mut world);
    assert!(
        robot.self_collides(&mut world),
        "folded config does not collide"
    );
    // Reaching forward and down through the table top.
    let through = [0.0, 1.7, 0.0, -0.1, 0.0, 1.5, 0.0];
    assert!(robot.tcp(&through).translation.z < 0.0);
    robot.world_spheres(&through, &mut world);
    assert!(robot.hits_table(&mut world, 0.0, None));
    // The hand carries nmf-core's gripper spheres.
    let hand = robot.link_index("nmf_gripper").unwrap();
    assert_eq!(
        robot.spheres().link_spheres(hand),
        nmf_core::Gripper::default().spheres()
    );
    // Against an object: box_a (0.05 × 0.05 × 0.12) standing between the open fingers,
    // its top 15 mm above the TCP, is a grasp, not a collision; pushed up into the palm
    // it is hit; far away it is free.
    let object = nmf_core::Object::builtin("box_a").unwrap();
    let grid = nmf_core::SdfGrid::build(&object, 0.004, 0.05).unwrap();
    robot.world_spheres(&PANDA_HOME, &mut world);
    let tcp = robot.tcp(&PANDA_HOME).translation.vector;
    let grasp = nalgebra::Isometry3::translation(tcp.x, tcp.y, tcp.z - 0.045);
    assert!(!robot.hits_object(&mut world, &grasp, &grid, None));
    let palm = nalgebra::Isometry3::translation(tcp.x, tcp.y, tcp.z + 0.01);
    assert!(robot.hits_object(&mut world, &palm, &grid, None));
    let far = nalgebra::Isometry3::translation(-0.6, 0.6, 0.06);
    assert!(!robot.hits_object(&mut world, &far, &grid, None));
}

/// A unit cube as OBJ text.
const CUBE_OBJ: &str = "v -0.5 -0.5 -0.5\nv 0.5 -0.5 -0.5\nv 0.5 0.5 -0.5\nv -0.5 0.5 -0.5\n\
    v -0.5 -0.5 0.5\nv 0.5 -0.5 0.5\nv 0.5 0.5 0.5\nv -0.5 0.5 0.5\n\
    f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";

#[test]
fn mesh_collision_geometry_is_covered_by_spheres() {
    // A package laid out as ROS does: pkg/urdf/arm.urdf and pkg/meshes/cube.obj.
    let dir = tempfile::tempdir().unwrap();
    let pkg = dir.path().join("pkg");
    std::fs::create_dir_all(pkg.join("urdf")).unwrap();
    std::fs::create_dir_all(pkg.join("meshes")).unwrap();
    std::fs::write(pkg.join("meshes/cube.obj"), CUBE_OBJ).unwrap();
    let urdf = |first: &str, second: &str| {
        format!(
            r#"<robot name="arm"><link name="a"/>
            <link name="b"><collision><origin xyz="0.1 0 0"/><geometry><mesh filename="{first}" scale="0.1 0.05 0.2"/></geometry></collision></link>
            <link name="c"><collision><geometry><mesh filename="{second}" scale="0.04 0.04 0.04"/></geometry></collision></link>
            <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
            <joint name="j2" type="revolute"><parent link="b"/><child link="c"/><origin xyz="0.3 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>"#
        )
    };
    let path = pkg.join("urdf/arm.urdf");
    let load = |first: &str, second: &str| {
        std::fs::write(&path, urdf(first, second)).unwrap();
        Robot::from_urdf_file(&path, None)
    };
    let robot = load("package://pkg/meshes/cube.obj", "../meshes/cube.obj").unwrap();
    assert!(
        robot.warnings().iter().all(|w| !w.contains("mesh")),
        "{:?}",
        robot.warnings()
    );
    let spheres = |link: &str| {
        robot
            .spheres()
            .link_spheres(robot.link_index(link).unwrap())
            .to_vec()
    };
    // Every point of each scaled, placed box lies in one of its link's spheres, and the
    // covering is not much larger than the box.
    for (link, half, offset) in [
        ("b", [0.05, 0.025, 0.1], [0.1, 0.0, 0.0]),
        ("c", [0.02; 3], [0.0; 3]),
    ] {
        let s = spheres(link);
        assert!(
            !s.is_empty() && s.len() <= 216,
            "{link}: {} spheres",
            s.len()
        );
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..2000 {
            use rand::RngExt;
            let p: [f64; 3] =
                std::array::from_fn(|k| offset[k] + rng.random_range(-half[k]..=half[k]));
            assert!(
                s.iter().any(|c| (0..3)
                    .map(|k| (p[k] - c.center[k]).powi(2))
                    .sum::<f64>()
                    .sqrt()
                    <= c.radius + 1e-12),
                "{link}: {p:?} is outside the covering"
            );
        }
        let reach = s
            .iter()
            .map(|c| {
                (0..3)
                    .map(|k| (c.center[k] - offset[k]).abs() - half[k])
                    .fold(f64::MIN, f64::max)
                    + c.radius
            })
            .fold(f64::MIN, f64::max);
        let size = half.iter().cloned().fold(0.0, f64::max) * 2.0;
        assert!(
            reach <= 0.3 * size,
            "{link}: the covering reaches {reach} m beyond the box"
        );
    }
    // A mesh that is not there, or a package that is not found: errors naming both.
    let e = load("package://pkg/meshes/absent.obj", "../meshes/cube.obj")
        .unwrap_err()
        .to_string();
    assert!(e.contains("arm.urdf") && e.contains("absent.obj"), "{e}");
    let e = load("package://other/cube.obj", "../meshes/cube.obj")
        .unwrap_err()
        .to_string();
    assert!(e.contains("package \"other\" not found"), "{e}");
    // A relative path in URDF text has nothing to be relative to.
    let e = Robot::from_urdf_str(
        &urdf("../meshes/cube.obj", "../meshes/cube.obj"),
        "arm.urdf",
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("relative mesh path"), "{e}");
    // A malformed mesh keeps the mesh reader's error as the cause.
    std::fs::write(pkg.join("meshes/cube.obj"), "v 0 0 zero\nf 1 2 3\n").unwrap();
    let e = load("package://pkg/meshes/cube.obj", "../meshes/cube.obj").unwrap_err();
    assert!(
        e.to_string().contains("cube.obj") && std::error::Error::source(&e).is_some(),
        "{e}"
    );
}
