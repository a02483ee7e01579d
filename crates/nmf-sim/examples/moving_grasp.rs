//! A 50 Hz grasp-reaching loop on a simulated Panda with an object sliding on the table,
//! through the library (the Rust side of `examples/moving_grasp.py`):
//!
//! ```sh
//! cargo run --release -p nmf-sim --example moving_grasp -- MODEL_DIR   # the learned cost
//! cargo run --release -p nmf-sim --example moving_grasp -- oracle box_a
//! ```
//!
//! The arm follows the controller's command exactly (a position-controlled arm); on a
//! real robot `state` comes from the joint encoders and `object_pose` from the tracker.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use nmf_core::Object;
use nmf_model::ValueField;
use nmf_mpc::{CostConfig, Mppi, MppiConfig, State};
use nmf_sim::{Bench, Controller};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let source = args.first().map_or("oracle", String::as_str);
    let field = match source {
        "oracle" => None,
        dir => Some(ValueField::load(std::path::Path::new(dir))?),
    };
    let object = match (args.get(1), &field) {
        (Some(o), _) => o.clone(),
        (None, Some(f)) => f.training_object().0,
        (None, None) => "box_a".to_string(),
    };
    let bench = Bench::panda(Object::resolve(&object, 1.0)?)?;
    let mppi = MppiConfig {
        seed: 0,
        ..Default::default()
    };
    let dt = mppi.dt;
    let mut mpc = Mppi::new(
        &bench.robot,
        &bench.acceleration_limits,
        mppi,
        CostConfig::default(),
    )?;
    let embedded = match &field {
        Some(f) => Some(f.embed_object(&bench.object, 0)?),
        None => None,
    };
    let controller = match &embedded {
        Some(e) => Controller::Learned(e),
        None => Controller::Oracle,
    };

    // The object 0.5 m in front of the robot, turned 30°, sliding sideways at 1 cm/s.
    let mut object_pose = Translation3::new(0.5, -0.05, 0.0)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians())
        * bench.rest;
    let velocity = Vector3::new(0.0, 0.01, 0.0);
    // The hand starts 25 cm above the object.
    let home = bench.robot.home().to_vec();
    let mut start = bench.robot.tcp(&home);
    start.translation.vector = object_pose.translation.vector + Vector3::new(0.0, 0.0, 0.25);
    let ik = bench.robot.ik(&start, &home, &bench.ik);
    let mut state = State {
        qd: vec![0.0; ik.q.len()],
        q: ik.q,
    };

    let steps = (10.0 / dt).round() as usize;
    let every = (0.5 / dt).round() as usize;
    let mut times = Vec::with_capacity(steps);
    for k in 0..=steps {
        if k % every == 0 {
            let e = bench.grasp_error(&state.q, &object_pose, &nmf_sim::ReachConfig::default());
            println!(
                "t = {:4.1} s  TCP to grasp {:3}: {:6.1} mm, {:5.1}°",
                k as f64 * dt,
                e.grasp,
                1000.0 * e.translation,
                e.rotation_deg
            );
        }
        if k == steps {
            break;
        }
        let command = bench.control(&mut mpc, &controller, &state, &object_pose, &velocity);
        times.push(command.seconds * 1000.0);
        state = State {
            q: command.q,
            qd: command.qd,
        };
        object_pose = Translation3::from(velocity * dt) * object_pose;
    }
    times.sort_by(f64::total_cmp);
    println!(
        "control step: median {:.1} ms, p99 {:.1} ms over {} steps",
        times[times.len() / 2],
        times[(times.len() * 99) / 100],
        times.len()
    );
    Ok(())
}
