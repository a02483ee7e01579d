//! `nmf robot …`: describe the arm, forward and inverse kinematics.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use nmf_core::se3::{pose_from_parts, pose_to_matrix};
use nmf_core::{Gripper, Pose};
use nmf_robot::{JointKind, PANDA_URDF, Robot};
use serde_json::json;

use crate::Output;
use crate::config::Config;

#[derive(Subcommand)]
pub enum RobotCommand {
    /// Joints, limits, links and collision spheres of the arm.
    Info {
        /// A URDF file (default: the config's robot.urdf, else the built-in Panda).
        urdf: Option<PathBuf>,
        #[command(flatten)]
        tip: TipArg,
    },
    /// TCP pose (world frame) of a joint configuration.
    Fk {
        /// Joint values, comma-separated (rad or m), e.g. 0,-0.785,0,-2.356,0,1.571,0.785.
        #[arg(
            long,
            value_delimiter = ',',
            allow_hyphen_values = true,
            required = true
        )]
        q: Vec<f64>,
        #[command(flatten)]
        robot: RobotArg,
    },
    /// A configuration whose TCP reaches a pose (world frame). Exits with status 3 when
    /// no solution within the tolerances was found (the best attempt is still printed).
    Ik {
        /// Target TCP pose: x,y,z,qw,qx,qy,qz (metres; a unit quaternion, normalised).
        #[arg(
            long,
            value_delimiter = ',',
            allow_hyphen_values = true,
            required = true
        )]
        pose: Vec<f64>,
        /// Starting configuration, comma-separated (default: the robot's home).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        seed_q: Option<Vec<f64>>,
        /// Seed of the random restarts (default: the config's seed).
        #[arg(long)]
        seed: Option<u64>,
        #[command(flatten)]
        robot: RobotArg,
    },
}

#[derive(Args)]
pub struct TipArg {
    /// Tip link of the chain (default: the config's robot.tip, else the only leaf).
    #[arg(long)]
    tip: Option<String>,
}

#[derive(Args)]
pub struct RobotArg {
    /// A URDF file (default: the config's robot.urdf, else the built-in Panda).
    #[arg(long)]
    urdf: Option<PathBuf>,
    #[command(flatten)]
    tip: TipArg,
}

/// Exit status of `nmf robot ik` when no solution was found.
pub const IK_FAILED: u8 = 3;

/// Runs a robot command; returns the process exit status.
pub fn run(out: &Output, config: &Config, command: RobotCommand) -> Result<u8> {
    match command {
        RobotCommand::Info { urdf, tip } => {
            let robot = load(config, urdf.as_deref(), tip.tip.as_deref())?;
            info(out, config, &robot).map(|_| 0)
        }
        RobotCommand::Fk { q, robot } => {
            let robot = load(config, robot.urdf.as_deref(), robot.tip.tip.as_deref())?;
            robot.check_configuration(&q)?;
            if !robot.within_limits(&q) {
                log::warn!("the configuration is outside the joint limits");
            }
            let tcp = robot.tcp(&q);
            out.emit(
                &json!({ "tcp": pose_json(&tcp), "within_limits": robot.within_limits(&q) }),
                || pose_text(&tcp),
            )?;
            Ok(0)
        }
        RobotCommand::Ik {
            pose,
            seed_q,
            seed,
            robot,
        } => {
            let robot = load(config, robot.urdf.as_deref(), robot.tip.tip.as_deref())?;
            if pose.len() != 7 {
                bail!(
                    "--pose needs 7 numbers x,y,z,qw,qx,qy,qz; {} given",
                    pose.len()
                );
            }
            let target = pose_from_parts(
                [pose[0], pose[1], pose[2]],
                [pose[3], pose[4], pose[5], pose[6]],
            )?;
            let seed_q = seed_q.unwrap_or_else(|| robot.home().to_vec());
            robot.check_configuration(&seed_q).context("--seed-q")?;
            let options = config.ik.options(seed.unwrap_or(config.seed));
            let r = robot.ik(&target, &seed_q, &options);
            let doc = json!({
                "success": r.success,
                "q": r.q,
                "position_error": r.position_error,
                "rotation_error": r.rotation_error,
                "iterations": r.iterations,
                "tcp": pose_json(&robot.tcp(&r.q)),
            });
            out.emit(&doc, || {
                format!(
                    "{}\nq = [{}]\nposition error {:.3e} m, rotation error {:.3e} rad ({:.4}°), {} iterations",
                    if r.success { "solved" } else { "NOT SOLVED within the tolerances; best attempt:" },
                    r.q.iter().map(|v| format!("{v:.6}")).collect::<Vec<_>>().join(", "),
                    r.position_error,
                    r.rotation_error,
                    r.rotation_error.to_degrees(),
                    r.iterations
                )
            })?;
            Ok(if r.success { 0 } else { IK_FAILED })
        }
    }
}

/// The link that carries the gripper's spheres: `robot.gripper_link`, or nmf_gripper.
pub fn gripper_link_name(config: &Config) -> &str {
    if config.robot.gripper_link.is_empty() {
        "nmf_gripper"
    } else {
        &config.robot.gripper_link
    }
}

/// The robot the configuration describes, with `urdf` / `tip` overriding it.
pub fn load(config: &Config, urdf: Option<&Path>, tip: Option<&str>) -> Result<Robot> {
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
        (Some(p), t) => Robot::from_urdf_file(p, t)?,
    };
    if let [x, y, z, qw, qx, qy, qz] = rc.gripper_mount[..] {
        if builtin {
            bail!("robot.gripper_mount is for a URDF arm; the built-in Panda has its hand");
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
            bail!(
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

fn pose_json(p: &Pose) -> serde_json::Value {
    let q = p.rotation.quaternion();
    let t = p.translation.vector;
    json!({
        "position": [t.x, t.y, t.z],
        "quaternion": [q.w, q.i, q.j, q.k],
        "matrix": pose_to_matrix(p),
    })
}

fn pose_text(p: &Pose) -> String {
    let q = p.rotation.quaternion();
    let t = p.translation.vector;
    let m = pose_to_matrix(p);
    let rows: String = m
        .iter()
        .map(|r| {
            format!(
                "  [{:+.6}, {:+.6}, {:+.6}, {:+.6}]\n",
                r[0], r[1], r[2], r[3]
            )
        })
        .collect();
    format!(
        "TCP position   {:+.6} {:+.6} {:+.6} m\nTCP quaternion {:+.6} {:+.6} {:+.6} {:+.6} (w x y z)\nmatrix:\n{}",
        t.x,
        t.y,
        t.z,
        q.w,
        q.i,
        q.j,
        q.k,
        rows.trim_end()
    )
}

fn info(out: &Output, config: &Config, robot: &Robot) -> Result<()> {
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
    let joints: Vec<_> = robot
        .joints()
        .iter()
        .enumerate()
        .map(|(i, j)| {
            json!({
                "name": j.name,
                "type": match j.kind { JointKind::Revolute => "revolute", JointKind::Prismatic => "prismatic" },
                "lower": finite_or_null(j.lower),
                "upper": finite_or_null(j.upper),
                "velocity": j.velocity,
                "acceleration": acc.as_ref().map(|a| a[i]),
                "jerk": jerk.as_ref().map(|a| a[i]),
            })
        })
        .collect();
    let m = robot.spheres();
    let links: Vec<_> = robot
        .links()
        .iter()
        .enumerate()
        .map(|(i, l)| json!({ "name": l.name, "spheres": m.link_spheres(i) }))
        .collect();
    let pairs: Vec<_> = m
        .self_collision_pairs()
        .iter()
        .map(|&(a, b)| [robot.links()[a].name.clone(), robot.links()[b].name.clone()])
        .collect();
    let doc = json!({
        "name": robot.name(),
        "dof": dof,
        "tip": robot.tip(),
        "base": pose_json(robot.base()),
        "home": robot.home(),
        "joints": joints,
        "links": links,
        "spheres": m.len(),
        "self_collision_pairs": pairs,
        "warnings": robot.warnings(),
    });
    out.emit(&doc, || {
        let mut s = format!("{}: {dof} joints, tip {}\n", robot.name(), robot.tip());
        s += &format!(
            "{:<14} {:<9} {:>9} {:>9} {:>8} {:>8} {:>8}\n",
            "joint", "type", "lower", "upper", "vel", "acc", "jerk"
        );
        for (i, j) in robot.joints().iter().enumerate() {
            let opt =
                |a: &Option<Vec<f64>>| a.as_ref().map_or("-".to_string(), |a| format!("{}", a[i]));
            s += &format!(
                "{:<14} {:<9} {:>9.4} {:>9.4} {:>8.3} {:>8} {:>8}\n",
                j.name,
                if j.kind == JointKind::Revolute {
                    "revolute"
                } else {
                    "prismatic"
                },
                j.lower,
                j.upper,
                j.velocity,
                opt(&acc),
                opt(&jerk)
            );
        }
        s += "links (collision spheres):\n";
        for (i, l) in robot.links().iter().enumerate() {
            s += &format!("  {:<14} {}\n", l.name, m.link_spheres(i).len());
        }
        s += &format!(
            "{} spheres, {} self-collision link pairs",
            m.len(),
            pairs.len()
        );
        s
    })
}

fn finite_or_null(v: f64) -> serde_json::Value {
    if v.is_finite() {
        json!(v)
    } else {
        serde_json::Value::Null
    }
}
