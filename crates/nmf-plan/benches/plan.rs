//! One trajectory end to end on one core (start sampling, planning, IK, densification,
//! labels) for box_a and the bowl with each planner, plus planning time per query
//! (median, p90) and validity checks per plan; and densification alone, of the same
//! 200 planned paths each iteration (IK, and the checks of every dense waypoint and of
//! the motion between them: the motion's clearance certificates are what it measures).
//!
//! cargo bench -p nmf-plan --bench plan

mod common;

use std::time::Instant;

use common::setup;
use criterion::{Criterion, criterion_group, criterion_main};
use nmf_core::Pose;
use nmf_plan::{
    DensifyConfig, PlannerConfig, PlannerKind, StartConfig, densify, goal_configuration, plan,
    sample_start,
};
use nmf_robot::{IkOptions, Robot};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn trajectories(c: &mut Criterion) {
    let robot = Robot::panda();
    let ik = IkOptions::default();
    for name in ["box_a", "bowl"] {
        let (scene, goals) = setup(name);
        let (goals, goal_qs): (Vec<Pose>, Vec<Vec<f64>>) = goals
            .into_iter()
            .filter_map(|g| goal_configuration(&g, &scene, &robot, &ik).map(|q| (g, q)))
            .unzip();
        let densify_path = |i: usize, path: &[Pose]| {
            let goal_q = &goal_qs[i % goal_qs.len()];
            densify(path, goal_q, &scene, &robot, &ik, &DensifyConfig::default())
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let paths: Vec<(usize, Vec<Pose>)> = (0..400)
            .filter_map(|i| {
                let goal = &goals[i % goals.len()];
                let start = sample_start(goal, &scene, &StartConfig::default(), &mut rng)?;
                let path = plan(&start, goal, &scene, &PlannerConfig::default(), &mut rng).ok()?;
                Some((i, path.poses))
            })
            .take(200)
            .collect();
        let ok = paths
            .iter()
            .filter(|(i, p)| densify_path(*i, p).is_ok())
            .count();
        println!("densify/{name}: {} paths, {ok} densified", paths.len());
        c.bench_function(&format!("densify/{name}"), |b| {
            b.iter(|| {
                paths
                    .iter()
                    .filter(|(i, p)| densify_path(*i, p).is_ok())
                    .count()
            })
        });
        for kind in [PlannerKind::RrtConnect, PlannerKind::Rrt] {
            let config = match kind {
                PlannerKind::Rrt => PlannerConfig {
                    planner: kind,
                    shortcut_attempts: 0,
                    ..Default::default()
                },
                PlannerKind::RrtConnect => PlannerConfig::default(),
            };
            // Statistics over 400 queries.
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            let (mut times, mut checks, mut accepted, mut planned) = (Vec::new(), Vec::new(), 0, 0);
            let mut failures = std::collections::BTreeMap::new();
            let queries = 400;
            for i in 0..queries {
                let goal = &goals[i % goals.len()];
                let Some(start) = sample_start(goal, &scene, &StartConfig::default(), &mut rng)
                else {
                    continue;
                };
                let t = Instant::now();
                let Ok(path) = plan(&start, goal, &scene, &config, &mut rng) else {
                    continue;
                };
                times.push(t.elapsed().as_secs_f64() * 1e6);
                checks.push(path.checks);
                planned += 1;
                match densify_path(i, &path.poses) {
                    Ok(_) => accepted += 1,
                    Err(e) => {
                        *failures
                            .entry(format!("{e:?}").split('(').next().unwrap().to_string())
                            .or_insert(0) += 1
                    }
                }
            }
            times.sort_by(f64::total_cmp);
            checks.sort();
            println!(
                "plan/{name}/{kind:?}: planned {planned}/{queries}, accepted {accepted} (rejected: {failures:?}); planning µs median {:.0} p90 {:.0}; checks median {} p90 {}",
                times[times.len() / 2],
                times[times.len() * 9 / 10],
                checks[checks.len() / 2],
                checks[checks.len() * 9 / 10]
            );
            let mut rng = ChaCha8Rng::seed_from_u64(2);
            let mut i = 0;
            c.bench_function(&format!("trajectory/{name}/{kind:?}"), |b| {
                b.iter(|| {
                    i += 1;
                    let goal = &goals[i % goals.len()];
                    let start = sample_start(goal, &scene, &StartConfig::default(), &mut rng)?;
                    let path = plan(&start, goal, &scene, &config, &mut rng).ok()?;
                    densify_path(i, &path.poses).ok()
                })
            });
        }
    }
}

criterion_group!(benches, trajectories);
criterion_main!(benches);
