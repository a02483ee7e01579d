//! The simulated depth camera: one capture of each built-in object from the default
//! evaluation eye (object resting upright at (0.5, 0) on the table), in points a second —
//! the cost of a partial cloud in training (`train.partial_clouds`) and in evaluations.
//!
//! cargo bench -p nmf-core --bench camera

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nmf_core::Object;
use nmf_core::camera::Camera;

fn capture(c: &mut Criterion) {
    let camera = Camera::default();
    for name in nmf_core::object::BUILTIN_OBJECTS {
        let object = Object::builtin(name).unwrap();
        let (lo, _) = object.bounds();
        let pose = nalgebra::Isometry3::translation(0.5, 0.0, -lo.z);
        let view = camera.view_of(&object, &pose);
        let points = camera.capture(&object, &view, 0).unwrap().len();
        let mut g = c.benchmark_group(format!("camera/{name}"));
        g.throughput(Throughput::Elements(points as u64));
        g.bench_function("capture", |b| {
            b.iter(|| black_box(camera.capture(&object, &view, 0).unwrap().len()))
        });
        g.finish();
    }
}

criterion_group!(benches, capture);
criterion_main!(benches);
