//! `nmf robot …`: describe the arm, forward and inverse kinematics.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use nmf_core::Pose;
use nmf_core::se3::{pose_from_parts, pose_to_matrix};
use nmf_pipeline::robot::{PoseParts, describe_robot};
use nmf_pipeline::{Config, load_robot};
use nmf_robot::Robot;
use serde_json::json;

use crate::Output;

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
            let robot = load_robot(config, urdf.as_deref(), tip.tip.as_deref())?;
            info(out, config, &robot).map(|_| 0)
        }
        RobotCommand::Fk { q, robot } => {
            let robot = load_robot(config, robot.urdf.as_deref(), robot.tip.tip.as_deref())?;
            robot.check_configuration(&q)?;
            if !robot.within_limits(&q) {
                log::warn!("the configuration is outside the joint limits");
            }
            let tcp = robot.tcp(&q);
            out.emit(
                &json!({ "tcp": PoseParts::from(&tcp), "within_limits": robot.within_limits(&q) }),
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
            let robot = load_robot(config, robot.urdf.as_deref(), robot.tip.tip.as_deref())?;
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
                "tcp": PoseParts::from(&robot.tcp(&r.q)),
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
    let info = describe_robot(config, robot);
    out.emit(&info, || {
        let mut s = format!("{}: {} joints, tip {}\n", info.name, info.dof, info.tip);
        s += &format!(
            "{:<14} {:<9} {:>9} {:>9} {:>8} {:>8} {:>8}\n",
            "joint", "type", "lower", "upper", "vel", "acc", "jerk"
        );
        let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v}"));
        for (j, joint) in info.joints.iter().zip(robot.joints()) {
            s += &format!(
                "{:<14} {:<9} {:>9.4} {:>9.4} {:>8.3} {:>8} {:>8}\n",
                j.name,
                j.kind,
                joint.lower,
                joint.upper,
                j.velocity,
                opt(j.acceleration),
                opt(j.jerk)
            );
        }
        s += "links (collision spheres):\n";
        for l in &info.links {
            s += &format!("  {:<14} {}\n", l.name, l.spheres.len());
        }
        s += &format!(
            "{} spheres, {} self-collision link pairs",
            info.spheres,
            info.self_collision_pairs.len()
        );
        s
    })
}
