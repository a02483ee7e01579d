//! Grasps found per second for each built-in object (default settings, most likely
//! stable pose).
//!
//! cargo bench -p nmf-grasp --bench grasps

use criterion::{Criterion, criterion_group, criterion_main};
use nmf_core::{Gripper, Object};
use nmf_grasp::{GraspConfig, sample_grasps, stable_poses};

fn grasps(c: &mut Criterion) {
    let gripper = Gripper::default();
    let config = GraspConfig::default();
    let mut g = c.benchmark_group("grasps");
    g.sample_size(10);
    for name in nmf_core::object::BUILTIN_OBJECTS {
        let object = Object::builtin(name).unwrap();
        let rest = stable_poses(&object).unwrap()[0].pose;
        let found = sample_grasps(&object, &rest, &gripper, &config)
            .unwrap()
            .grasps
            .len();
        println!("grasps/{name}: {found} valid grasps per run");
        g.bench_function(name, |b| {
            b.iter(|| sample_grasps(&object, &rest, &gripper, &config).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, grasps);
criterion_main!(benches);
