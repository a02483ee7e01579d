//! The arm a configuration describes: the built-in Panda, or a URDF with its tip, the
//! gripper's link or mount, and the base pose; and its description.

use std::path::{Path, PathBuf};

use nmf_core::se3::{pose_from_parts, pose_to_matrix};
use nmf_core::{Gripper, Pose};
use nmf_robot::{JointKind, MeshPaths, PANDA_URDF, Robot};
use serde::Serialize;

use crate::config::Config;
use crate::error::{Result, invalid};

/// The link that carries the gripper's spheres: `robot.gripper_link`, or nmf_gripper.
pub fn gripper_link_name(config: &Config) -> &str {
    if config.robot.gripper_link.is_empty() {
        "nmf_gripper"
    } else {
        &config.robot.gripper_link
    }
}

/// The robot `[robot]` describes, with `urdf` / `tip` overriding its file and tip link.
pub fn load_robot(config: &Config, urdf: Option<&Path>, tip: Option<&str>) -> Result<Robot> {
    let rc = &config.robot;
    let path = urdf
        .map(Path::to_path_buf)
        .or_else(|| (!rc.urdf.is_empty()).then(|| PathBuf::from(&rc.urdf)));
    let tip = tip.or((!rc.tip.is_empty()).then_some(rc.tip.as_str()));
    // Robot::panda() comes with the gripper spheres and the ready pose as home.
    let builtin = path.is_none() && tip.is_none();
    let mut robot = match (&path, tip) {
        (None, None) => Robot::panda(),
        (None, Some(t)) => Robot::from_urdf_str(PANDA_URDF, "panda.urdf (built-in)", Some(t))?,
        (Some(p), t) => {
            let packages: Vec<PathBuf> = rc.packages.iter().map(PathBuf::from).collect();
            Robot::from_urdf_file_in(p, t, &MeshPaths::for_urdf(p, &packages))?
        }
    };
    if let [x, y, z, qw, qx, qy, qz] = rc.gripper_mount[..] {
        if builtin {
            invalid!("robot.gripper_mount is for a URDF arm; the built-in Panda has its hand");
        }
        robot.mount_gripper(
            pose_from_parts([x, y, z], [qw, qx, qy, qz])?,
            &Gripper::default(),
        )?;
    }
    // A mounted hand brings its spheres; otherwise they go on the gripper link.
    if !builtin && rc.gripper_mount.is_empty() {
        let explicit = !rc.gripper_link.is_empty();
        let link = gripper_link_name(config);
        if robot.link_index(link).is_some() {
            robot.attach_spheres(link, Gripper::default().spheres())?;
        } else if explicit {
            invalid!(
                "robot.gripper_link = {link:?} is not a link of the chain to {:?}",
                robot.tip()
            );
        }
    }
    let b = rc.base;
    robot.set_base(pose_from_parts(
        [b[0], b[1], b[2]],
        [b[3], b[4], b[5], b[6]],
    )?);
    for w in robot.warnings() {
        log::warn!("{}: {w}", robot.name());
    }
    Ok(robot)
}

/// A pose as the CLI prints it: position, quaternion (w, x, y, z) and the 4 × 4 matrix.
#[derive(Clone, Debug, Serialize)]
pub struct PoseParts {
    pub position: [f64; 3],
    pub quaternion: [f64; 4],
    pub matrix: [[f64; 4]; 4],
}

impl From<&Pose> for PoseParts {
    fn from(p: &Pose) -> PoseParts {
        let (q, t) = (p.rotation.quaternion(), p.translation.vector);
        PoseParts {
            position: [t.x, t.y, t.z],
            quaternion: [q.w, q.i, q.j, q.k],
            matrix: pose_to_matrix(p),
        }
    }
}

/// One joint with its limits (`None`: unbounded, or not given for this robot).
#[derive(Clone, Debug, Serialize)]
pub struct JointInfo {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: &'static str,
    pub lower: Option<f64>,
    pub upper: Option<f64>,
    pub velocity: f64,
    pub acceleration: Option<f64>,
    pub jerk: Option<f64>,
}

/// One link and the spheres that stand for it in collision checks.
#[derive(Clone, Debug, Serialize)]
pub struct LinkInfo {
    pub name: String,
    pub spheres: Vec<nmf_core::spheres::Sphere>,
}

/// The arm as `nmf robot info` describes it.
#[derive(Clone, Debug, Serialize)]
pub struct RobotInfo {
    pub name: String,
    pub dof: usize,
    pub tip: String,
    pub base: PoseParts,
    pub home: Vec<f64>,
    pub joints: Vec<JointInfo>,
    pub links: Vec<LinkInfo>,
    pub spheres: usize,
    pub self_collision_pairs: Vec<[String; 2]>,
    pub warnings: Vec<String>,
}

/// The robot's joints (with `[robot]`'s acceleration and jerk limits where they have
/// one value a joint), links, collision spheres and checked link pairs.
pub fn describe_robot(config: &Config, robot: &Robot) -> RobotInfo {
    let dof = robot.dof();
    let limits_for = |key: &str, v: &Vec<f64>| {
        if v.len() == dof {
            Some(v.clone())
        } else {
            log::warn!(
                "{key} has {} values but the robot has {dof} joints; not shown",
                v.len()
            );
            None
        }
    };
    let acc = limits_for(
        "robot.acceleration_limits",
        &config.robot.acceleration_limits,
    );
    let jerk = limits_for("robot.jerk_limits", &config.robot.jerk_limits);
    let finite = |v: f64| v.is_finite().then_some(v);
    let joints = robot
        .joints()
        .iter()
        .enumerate()
        .map(|(i, j)| JointInfo {
            name: j.name.clone(),
            kind: match j.kind {
                JointKind::Revolute => "revolute",
                JointKind::Prismatic => "prismatic",
            },
            lower: finite(j.lower),
            upper: finite(j.upper),
            velocity: j.velocity,
            acceleration: acc.as_ref().map(|a| a[i]),
            jerk: jerk.as_ref().map(|a| a[i]),
        })
        .collect();
    let m = robot.spheres();
    let links = robot
        .links()
        .iter()
        .enumerate()
        .map(|(i, l)| LinkInfo {
            name: l.name.clone(),
            spheres: m.link_spheres(i).to_vec(),
        })
        .collect();
    let name = |l: usize| robot.links()[l].name.clone();
    RobotInfo {
        name: robot.name().to_string(),
        dof,
        tip: robot.tip().to_string(),
        base: PoseParts::from(robot.base()),
        home: robot.home().to_vec(),
        joints,
        links,
        spheres: m.len(),
        self_collision_pairs: m
            .self_collision_pairs()
            .iter()
            .map(|&(a, b)| [name(a), name(b)])
            .collect(),
        warnings: robot.warnings().to_vec(),
    }
}
