//! MPC control-step latency at the default settings (`MppiConfig::default()`,
//! `CostConfig::default()`) with the learned grasp cost of the default architecture,
//! along a real box_a reaching episode. Prints the median, p99 and the model's share over
//! 300 steps of one episode for an untrained field (with and without the descent guide,
//! `[cost] guide_speed`), for the same field with one head weight in 30 made subnormal
//! (as long training leaves them: the latency depends on the weights only through such
//! values), and for a trained model when `NMF_BENCH_MODEL` names its directory; then
//! criterion's estimate of one step from a fixed state.

use criterion::{Criterion, criterion_group, criterion_main};
use nmf_core::Object;
use nmf_model::{Embedded, ModelConfig, ValueField};
use nmf_mpc::{CostConfig, Mppi, MppiConfig, State, World};
use nmf_sim::{Bench, Controller, EpisodeSpec, Mode, ReachConfig};

/// One episode's control steps: prints their median, p99 and the model's share.
fn episode(
    name: &str,
    bench: &Bench,
    mpc: &mut Mppi,
    embedded: &Embedded,
    config: &ReachConfig,
    spec: &EpisodeSpec,
) {
    let r = bench.run_episode(
        config,
        mpc,
        &Controller::Learned(embedded),
        spec,
        &mut |_| {},
    );
    let mut t: Vec<f64> = r.steps.iter().map(|s| s.control_seconds).collect();
    let model: f64 = r.steps.iter().map(|s| s.task_seconds).sum();
    let total: f64 = t.iter().sum();
    t.sort_by(f64::total_cmp);
    eprintln!(
        "control step, {name}, over {} steps ({} threads): median {:.2} ms, p99 {:.2} ms, \
         model share {:.0} %",
        t.len(),
        rayon::current_num_threads(),
        1e3 * t[t.len() / 2],
        1e3 * t[(t.len() * 99) / 100],
        100.0 * model / total
    );
}

/// `field` with one head weight in 30 set to ±1e-39, below f32's normal range.
fn with_subnormal_head_weights(field: &ValueField) -> ValueField {
    let mut weights = field.weights().clone();
    for (name, array) in weights.iter_mut() {
        if name.contains(".head.") {
            for w in array.data.iter_mut().step_by(30) {
                *w = 1e-39f32.copysign(*w);
            }
        }
    }
    ValueField::new(field.description.clone(), weights)
}

fn bench(c: &mut Criterion) {
    let bench = Bench::panda(Object::builtin("box_a").unwrap()).unwrap();
    let field = ValueField::untrained(&ModelConfig::default(), 0);
    let embedded = field.embed_object(&bench.object, 0).unwrap();
    let costs = CostConfig::default();
    let mut mpc = Mppi::new(
        &bench.robot,
        &bench.acceleration_limits,
        MppiConfig::default(),
        costs.clone(),
    )
    .unwrap();
    let config = ReachConfig {
        steps: 300,
        ..ReachConfig::default()
    };
    let spec = bench
        .draw_episode(&config, Mode::Static, mpc.config().dt, 0, 0)
        .unwrap();
    episode("untrained", &bench, &mut mpc, &embedded, &config, &spec);
    // The same without the descent guide: what its one extra plan a step costs.
    let mut unguided = Mppi::new(
        &bench.robot,
        &bench.acceleration_limits,
        MppiConfig::default(),
        CostConfig {
            guide_speed: 0.0,
            ..costs.clone()
        },
    )
    .unwrap();
    let name = "untrained, noise samples only (cost.guide_speed = 0)";
    episode(name, &bench, &mut unguided, &embedded, &config, &spec);
    let subnormal = with_subnormal_head_weights(&field)
        .embed_object(&bench.object, 0)
        .unwrap();
    let name = "untrained, 1 head weight in 30 subnormal";
    episode(name, &bench, &mut mpc, &subnormal, &config, &spec);
    if let Some(dir) = std::env::var_os("NMF_BENCH_MODEL") {
        let trained = ValueField::load(std::path::Path::new(&dir))
            .unwrap()
            .embed_object(&bench.object, 0)
            .unwrap();
        let name = format!("trained model {}", dir.to_string_lossy());
        episode(&name, &bench, &mut mpc, &trained, &config, &spec);
    }

    let world = World {
        robot: &bench.robot,
        object: Some((&bench.grid, spec.object_pose)),
        gripper_link: bench.gripper_link,
    };
    let task = bench.grasp_cost(
        &embedded,
        spec.object_pose,
        nalgebra::Vector3::zeros(),
        &costs,
    );
    let state = State {
        q: spec.start.clone(),
        qd: vec![0.0; 7],
    };
    let mut g = c.benchmark_group("control");
    g.sample_size(30);
    g.bench_function("mppi_step_learned_default", |b| {
        b.iter(|| mpc.step(&world, &task, &state))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
