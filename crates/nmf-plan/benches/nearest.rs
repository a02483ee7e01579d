//! Nearest neighbour in the planner's 18 keypoint coordinates: the linear scan the trees
//! use against kiddo's k-d tree, for tree sizes from what queries see (tens of nodes) to
//! far beyond.
//!
//! cargo bench -p nmf-plan --bench nearest

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use kiddo::{MutableKdTree, SquaredEuclidean};
use nmf_core::gripper::KEYPOINTS;
use nmf_core::se3::random_pose;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn keys(n: usize, seed: u64) -> Vec<[f64; 18]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let p = random_pose(&mut rng, [0.2, -0.35, 0.0], [0.8, 0.35, 0.6]);
            let mut k = [0.0; 18];
            for (i, kp) in KEYPOINTS.iter().enumerate() {
                let q = p * nalgebra::Point3::from(*kp);
                k[3 * i..3 * i + 3].copy_from_slice(&[q.x, q.y, q.z]);
            }
            k
        })
        .collect()
}

fn linear(keys: &[[f64; 18]], q: &[f64; 18]) -> usize {
    let mut best = (f64::INFINITY, 0);
    for (i, key) in keys.iter().enumerate() {
        let d: f64 = key.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
        if d < best.0 {
            best = (d, i);
        }
    }
    best.1
}

fn nearest(c: &mut Criterion) {
    let queries = keys(1000, 99);
    let mut g = c.benchmark_group("nearest");
    for n in [30usize, 300, 3000] {
        let nodes = keys(n, 1);
        let mut tree: MutableKdTree<f64, 18> = Default::default();
        for (i, k) in nodes.iter().enumerate() {
            tree.add(k, i as u32).unwrap();
        }
        // Same answers.
        for q in &queries[..50] {
            let a = tree
                .query(q)
                .nearest_one::<SquaredEuclidean<f64>>()
                .execute();
            assert_eq!(a.item as usize, linear(&nodes, q));
        }
        g.bench_with_input(BenchmarkId::new("linear", n), &n, |b, _| {
            b.iter(|| {
                queries
                    .iter()
                    .map(|q| linear(black_box(&nodes), q))
                    .sum::<usize>()
            })
        });
        g.bench_with_input(BenchmarkId::new("kiddo", n), &n, |b, _| {
            b.iter(|| {
                queries
                    .iter()
                    .map(|q| {
                        black_box(&tree)
                            .query(q)
                            .nearest_one::<SquaredEuclidean<f64>>()
                            .execute()
                            .item
                    })
                    .map(|i| i as u64)
                    .sum::<u64>()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, nearest);
criterion_main!(benches);
