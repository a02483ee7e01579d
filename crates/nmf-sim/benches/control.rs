//! MPC control-step latency at the default settings (`MppiConfig::default()`: STORM's
//! 500 particles; `CostConfig::default()`) with the learned grasp cost of the default
//! architecture, along a real box_a reaching episode. Prints the median, p99 and the
//! model's share over 300 steps of one episode for an untrained field (with and without
//! the descent guide, `[cost] guide_speed`), for the same field with one head weight in
//! 30 made subnormal (as long training leaves them: the latency depends on the weights
//! only through such values), and for a trained model when `NMF_BENCH_MODEL` names its
//! directory; the same at 256 particles (the default before) and (on CPUs with AVX-512
//! BF16) with the fields' hidden layers in bfloat16; the fields' rate on one step's poses
//! beside the machine's GEMM rate measured in the same run; then criterion's estimate of
//! one step from a fixed state.

use criterion::{Criterion, criterion_group, criterion_main};
use nmf_core::Object;
use nmf_model::{Embedded, ModelConfig, Precision, ValueField};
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

/// The fastest of `runs` calls of `f` (seconds) after one warm-up: a rate's best
/// estimate on a machine whose neighbours slow it from time to time.
fn fastest_seconds(runs: usize, mut f: impl FnMut()) -> f64 {
    f();
    (0..runs)
        .map(|_| {
            let start = std::time::Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// The machine's single-precision GEMM rate (GFLOP/s): a 1,536³ product by the `gemm`
/// crate on all threads, the ceiling the fields' small layers are held against.
fn gemm_rate() -> f64 {
    let n = 1536;
    let a = vec![1.0f32; n * n];
    let b = vec![0.5f32; n * n];
    let mut c = vec![0.0f32; n * n];
    let threads = rayon::current_num_threads();
    let seconds = fastest_seconds(3, || {
        // SAFETY: three n × n row-major matrices.
        unsafe {
            gemm::gemm(
                n,
                n,
                n,
                c.as_mut_ptr(),
                1,
                n as isize,
                false,
                a.as_ptr(),
                1,
                n as isize,
                b.as_ptr(),
                1,
                n as isize,
                0.0,
                1.0,
                false,
                false,
                false,
                gemm::Parallelism::Rayon(threads),
            )
        }
    });
    2.0 * (n * n * n) as f64 / seconds / 1e9
}

/// One control step's poses for the fields: `particles` × the task steps of the
/// horizon.
fn step_poses(mpc: &Mppi) -> Vec<[f32; 9]> {
    (0..mpc.config().particles * mpc.task_count())
        .map(|i| std::array::from_fn(|j| ((i * 9 + j) as f32 * 0.618).fract() - 0.5))
        .collect()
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
    let trained = std::env::var_os("NMF_BENCH_MODEL").map(|dir| {
        let field = ValueField::load(std::path::Path::new(&dir)).unwrap();
        let name = format!("trained model {}", dir.to_string_lossy());
        (name, field.embed_object(&bench.object, 0).unwrap())
    });
    if let Some((name, trained)) = &trained {
        episode(name, &bench, &mut mpc, trained, &config, &spec);
    }

    // 256 particles, the default before STORM's 500 fitted a step's 20 ms: what the
    // particles cost.
    let fewer = MppiConfig {
        particles: 256,
        ..MppiConfig::default()
    };
    let mut mpc256 = Mppi::new(
        &bench.robot,
        &bench.acceleration_limits,
        fewer,
        costs.clone(),
    )
    .unwrap();
    episode(
        "untrained, 256 particles",
        &bench,
        &mut mpc256,
        &embedded,
        &config,
        &spec,
    );
    if let Some((name, trained)) = &trained {
        let name = format!("{name}, 256 particles");
        episode(&name, &bench, &mut mpc256, trained, &config, &spec);
    }
    // The default with the fields' hidden layers in bfloat16 (`[cost] precision`), where
    // this CPU has AVX-512 BF16.
    let bf16 = Precision::Bf16.on_this_cpu() == Precision::Bf16;
    if bf16 {
        let mut mpc_bf16 = Mppi::new(
            &bench.robot,
            &bench.acceleration_limits,
            MppiConfig::default(),
            CostConfig {
                precision: Precision::Bf16,
                ..costs.clone()
            },
        )
        .unwrap();
        let name = "untrained, bf16";
        episode(name, &bench, &mut mpc_bf16, &embedded, &config, &spec);
        if let Some((name, trained)) = &trained {
            let name = format!("{name}, bf16");
            episode(&name, &bench, &mut mpc_bf16, trained, &config, &spec);
        }
    }
    // The fields' rate on those poses (both heads; float32 multiply-adds, whatever the
    // arithmetic) against the GEMM rate: the fastest of five interleaved rounds of each,
    // so a slow spell of the machine hits both.
    let mut cases = vec![
        (&mpc, step_poses(&mpc), Precision::F32),
        (&mpc256, step_poses(&mpc256), Precision::F32),
    ];
    if bf16 {
        cases.push((&mpc, step_poses(&mpc), Precision::Bf16));
    }
    let (mut peak, mut fields) = (0.0f64, vec![f64::INFINITY; cases.len()]);
    for _ in 0..5 {
        peak = peak.max(gemm_rate());
        for (best, (_, poses, precision)) in fields.iter_mut().zip(&cases) {
            *best = best.min(fastest_seconds(20, || {
                std::hint::black_box(embedded.query_in(poses, *precision));
            }));
        }
    }
    for ((m, poses, precision), seconds) in cases.iter().zip(fields) {
        let rate = embedded.flops_per_pose() * poses.len() as f64 / seconds / 1e9;
        eprintln!(
            "fields, {} poses ({} particles), both heads, {precision:?}: {:.2} ms, {rate:.1} GFLOP/s = \
             {:.0} % of this machine's GEMM rate ({peak:.1} GFLOP/s, 1,536³ by gemm on {} threads)",
            poses.len(),
            m.config().particles,
            1e3 * seconds,
            100.0 * rate / peak,
            rayon::current_num_threads()
        );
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
