//! nmf's RRT-Connect with shortcutting against OMPL 1.5's RRTConnect with
//! `reduceVertices`, on the plan bench's queries (starts drawn as `nmf generate` draws
//! them around the anchor goals of box_a and the bowl), in one scene and one metric: OMPL
//! plans in SE(3) with nmf's keypoint distance, uniform sampler, validity check, extent
//! and motion-check spacing (`ompl/harness.cpp`), so the two differ only in the planners.
//! Per query: the wall time of planning with simplification, and the validity checks
//! both spend (counted in the one check they share), over all queries and over those
//! whose direct edge is blocked.
//!
//! cargo bench -p nmf-plan --features ompl --bench ompl   (Debian: libompl-dev)

mod common;

use std::ffi::{c_ulong, c_void};
use std::time::Instant;

use common::setup;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use nmf_core::{Pose, path_length, step_length};
use nmf_plan::{PlannerConfig, Scene, StartConfig, plan, sample_start};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

type Valid = extern "C" fn(*mut c_void, *const f64) -> bool;
type Distance = extern "C" fn(*mut c_void, *const f64, *const f64) -> f64;
type Sample = extern "C" fn(*mut c_void, *mut f64);

unsafe extern "C" {
    fn nmf_ompl_seed(seed: c_ulong);
    #[allow(clippy::too_many_arguments)]
    fn nmf_ompl_plan(
        start: *const f64,
        goal: *const f64,
        extent: f64,
        range_fraction: f64,
        spacing: f64,
        timeout: f64,
        ctx: *mut c_void,
        valid: Valid,
        distance: Distance,
        sample: Sample,
        path: *mut f64,
        capacity: usize,
        waypoints: *mut usize,
        seconds: *mut f64,
    ) -> bool;
}

/// What OMPL's callbacks reach: the scene, the sampler's generator, the checks spent.
struct Context<'a> {
    scene: &'a Scene,
    rng: ChaCha8Rng,
    checks: usize,
}

fn to_pose(p: &[f64]) -> Pose {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(p[6], p[3], p[4], p[5])),
    )
}

fn to_array(p: &Pose) -> [f64; 7] {
    let (t, q) = (p.translation.vector, p.rotation.coords);
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
}

/// # Safety (of the three callbacks)
/// OMPL calls them with the `Context` pointer it was given and 7-number poses.
extern "C" fn valid(ctx: *mut c_void, p: *const f64) -> bool {
    let ctx = unsafe { &mut *(ctx as *mut Context) };
    ctx.checks += 1;
    ctx.scene
        .is_valid(&to_pose(unsafe { std::slice::from_raw_parts(p, 7) }))
}

extern "C" fn distance(_: *mut c_void, a: *const f64, b: *const f64) -> f64 {
    let (a, b) = unsafe {
        (
            std::slice::from_raw_parts(a, 7),
            std::slice::from_raw_parts(b, 7),
        )
    };
    step_length(&to_pose(a), &to_pose(b))
}

extern "C" fn sample(ctx: *mut c_void, out: *mut f64) {
    let ctx = unsafe { &mut *(ctx as *mut Context) };
    let p = to_array(&ctx.scene.random_pose(&mut ctx.rng));
    unsafe { std::slice::from_raw_parts_mut(out, 7) }.copy_from_slice(&p);
}

/// One planner's answer to one query.
struct Answer {
    solved: bool,
    micros: f64,
    checks: usize,
    length: f64,
}

fn ompl(scene: &Scene, ctx: &mut Context, start: &Pose, goal: &Pose) -> Answer {
    let config = PlannerConfig::default();
    let extent = scene.extent();
    let capacity = 4096;
    let mut path = vec![0.0; 7 * capacity];
    let (mut waypoints, mut seconds) = (0usize, [0.0f64; 2]);
    ctx.checks = 0;
    let solved = unsafe {
        nmf_ompl_plan(
            to_array(start).as_ptr(),
            to_array(goal).as_ptr(),
            extent,
            config.range,
            config.resolution * extent,
            1.0,
            ctx as *mut Context as *mut c_void,
            valid,
            distance,
            sample,
            path.as_mut_ptr(),
            capacity,
            &mut waypoints,
            seconds.as_mut_ptr(),
        )
    };
    let poses: Vec<Pose> = path[..7 * waypoints].chunks(7).map(to_pose).collect();
    Answer {
        solved,
        micros: (seconds[0] + seconds[1]) * 1e6,
        checks: ctx.checks,
        length: path_length(&poses),
    }
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    unsafe { nmf_ompl_seed(3) };
    let config = PlannerConfig::default();
    println!(
        "| object, queries | planner | solved | µs median | p90 | mean | checks median | p90 | mean | path length median (m) |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for name in ["box_a", "bowl"] {
        let (scene, goals) = setup(name);
        let mut starts = ChaCha8Rng::seed_from_u64(1);
        let mut nmf_rng = ChaCha8Rng::seed_from_u64(2);
        let mut ctx = Context {
            scene: &scene,
            rng: ChaCha8Rng::seed_from_u64(4),
            checks: 0,
        };
        // (direct edge blocked, [nmf, OMPL]) per query.
        let mut rows = Vec::new();
        for i in 0..400 {
            let goal = &goals[i % goals.len()];
            let Some(start) = sample_start(goal, &scene, &StartConfig::default(), &mut starts)
            else {
                continue;
            };
            let t = Instant::now();
            let result = plan(&start, goal, &scene, &config, &mut nmf_rng);
            let micros = t.elapsed().as_secs_f64() * 1e6;
            // nmf tries the direct edge first: a query it needs a tree for is blocked.
            let blocked = result.as_ref().map_or(true, |p| p.iterations > 0);
            let ours = match result {
                Ok(p) => Answer {
                    solved: true,
                    micros,
                    checks: p.checks,
                    length: path_length(&p.poses),
                },
                Err(_) => Answer {
                    solved: false,
                    micros,
                    checks: 0,
                    length: f64::NAN,
                },
            };
            let theirs = ompl(&scene, &mut ctx, &start, goal);
            rows.push((blocked, [ours, theirs]));
        }
        for (which, only_blocked) in [("all", false), ("direct edge blocked", true)] {
            let picked: Vec<_> = rows.iter().filter(|r| !only_blocked || r.0).collect();
            for (k, planner) in [
                "nmf RRT-Connect + 50 shortcuts",
                "OMPL RRTConnect + reduceVertices",
            ]
            .iter()
            .enumerate()
            {
                let answers: Vec<&Answer> = picked.iter().map(|r| &r.1[k]).collect();
                let mut micros: Vec<f64> = answers.iter().map(|a| a.micros).collect();
                let mut checks: Vec<f64> = answers.iter().map(|a| a.checks as f64).collect();
                let mut lengths: Vec<f64> = answers
                    .iter()
                    .filter(|a| a.solved)
                    .map(|a| a.length)
                    .collect();
                let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
                let (mt, mc) = (mean(&micros), mean(&checks));
                println!(
                    "| {name}, {which} ({}) | {planner} | {} | {:.0} | {:.0} | {mt:.0} | {:.0} | {:.0} | {mc:.0} | {:.3} |",
                    answers.len(),
                    lengths.len(),
                    quantile(&mut micros, 0.5),
                    quantile(&mut micros, 0.9),
                    quantile(&mut checks, 0.5),
                    quantile(&mut checks, 0.9),
                    quantile(&mut lengths, 0.5),
                );
            }
        }
    }
}
