//! Fuzz target of the URDF loader: mutations of the built-in Panda's URDF load or fail
//! with an error naming the file; a robot that loads has finite kinematics at its home.

use nmf_core::fuzz::{config, mutations};
use nmf_robot::{PANDA_URDF, Robot, WorldSpheres};
use proptest::prelude::*;

proptest! {
    #![proptest_config(config())]

    #[test]
    fn urdf_files(bytes in mutations(PANDA_URDF.as_bytes().to_vec())) {
        let text = String::from_utf8_lossy(&bytes);
        match Robot::from_urdf_str(&text, "arm.urdf", Some("nmf_tcp")) {
            Ok(robot) => {
                let home = robot.home().to_vec();
                prop_assert!(robot.tcp(&home).translation.vector.iter().all(|v| v.is_finite()));
                let unbounded = robot
                    .joints()
                    .iter()
                    .any(|j| j.kind == nmf_robot::JointKind::Prismatic && !j.upper.is_finite());
                prop_assert!(robot.reach().is_finite() || unbounded);
                let mut spheres = WorldSpheres::default();
                robot.world_spheres(&home, &mut spheres);
                prop_assert!(spheres.centers().iter().all(|c| c.coords.iter().all(|v| v.is_finite())));
                let _ = robot.self_collides(&mut spheres);
            }
            Err(e) => prop_assert!(e.to_string().starts_with("arm.urdf"), "{e}"),
        }
    }
}
