//! Collision checks (exact parry3d boxes vs. fast spheres on the SDF grid) and grid
//! lookups, in checks per second. Poses are TCPs drawn uniformly in a 0.3 m cube around
//! each object with uniform rotations — the mix the planner and the label sampler see.
//!
//! cargo bench -p nmf-core --bench collision

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Point3;
use nmf_core::se3::random_pose;
use nmf_core::{CollisionChecker, Gripper, Object, Pose, SdfGrid};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const POSES: usize = 1000;

fn poses(seed: u64) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..POSES)
        .map(|_| random_pose(&mut rng, [-0.15; 3], [0.15; 3]) * Gripper::tcp().inverse())
        .collect()
}

fn collision(c: &mut Criterion) {
    let checker = CollisionChecker::new(Gripper::default());
    let poses = poses(1);
    for name in nmf_core::object::BUILTIN_OBJECTS {
        let object = Object::builtin(name).unwrap();
        let grid = SdfGrid::build(&object, 0.004, 0.05).unwrap();
        let mut g = c.benchmark_group(format!("collision/{name}"));
        g.throughput(Throughput::Elements(POSES as u64));
        g.bench_function("exact", |b| {
            b.iter(|| {
                poses
                    .iter()
                    .filter(|p| checker.collides_exact(&object, p))
                    .count()
            })
        });
        g.bench_function("fast", |b| {
            b.iter(|| {
                poses
                    .iter()
                    .filter(|p| checker.collides_fast(&grid, p))
                    .count()
            })
        });
        g.bench_function("table_exact", |b| {
            b.iter(|| poses.iter().filter(|p| checker.hits_table_exact(p)).count())
        });
        g.bench_function("table_fast", |b| {
            b.iter(|| poses.iter().filter(|p| checker.hits_table_fast(p)).count())
        });
        g.finish();
    }
}

fn grid(c: &mut Criterion) {
    let object = Object::builtin("bowl").unwrap();
    let grid = SdfGrid::build(&object, 0.004, 0.05).unwrap();
    let points: Vec<Point3<f64>> = poses(2)
        .iter()
        .map(|p| p.translation.vector.into())
        .collect();
    let mut g = c.benchmark_group("sdf/bowl");
    g.throughput(Throughput::Elements(POSES as u64));
    g.bench_function("grid_lookup", |b| {
        b.iter(|| {
            points
                .iter()
                .map(|p| grid.distance(black_box(p)))
                .sum::<f64>()
        })
    });
    g.bench_function("exact_distance", |b| {
        b.iter(|| {
            points
                .iter()
                .map(|p| object.signed_distance(black_box(p)))
                .sum::<f64>()
        })
    });
    g.finish();
    let box_a = Object::builtin("box_a").unwrap();
    c.bench_function("sdf/build/box_a_4mm", |b| {
        b.iter(|| SdfGrid::build(&box_a, 0.004, 0.05).unwrap())
    });
}

criterion_group!(benches, collision, grid);
criterion_main!(benches);
