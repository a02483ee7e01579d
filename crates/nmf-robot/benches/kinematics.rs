//! Batched forward kinematics (TCP only, configurations per second) and inverse
//! kinematics (solves per second) of the built-in Panda.
//!
//! cargo bench -p nmf-robot --bench kinematics

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nmf_robot::{IkOptions, Robot, TcpBatch};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn configurations(robot: &Robot, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| robot.random_configuration(&mut rng))
        .collect()
}

fn fk(c: &mut Criterion) {
    let robot = Robot::panda();
    let mut g = c.benchmark_group("fk/panda");
    for n in [15_000usize, 1_000_000] {
        let qs = configurations(&robot, n, 1);
        // Joint-major layout.
        let mut q = vec![0.0; robot.dof() * n];
        for (i, c) in qs.iter().enumerate() {
            for (j, v) in c.iter().enumerate() {
                q[j * n + i] = *v;
            }
        }
        let mut out = TcpBatch::default();
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(format!("tcp_batch/{n}"), |b| {
            b.iter(|| robot.tcp_batch(&q, n, &mut out))
        });
    }
    let qs = configurations(&robot, 1000, 2);
    g.throughput(Throughput::Elements(1000));
    g.bench_function("tcp_single/1000", |b| {
        b.iter(|| qs.iter().map(|q| robot.tcp(q).translation.x).sum::<f64>())
    });
    g.finish();
}

fn ik(c: &mut Criterion) {
    let robot = Robot::panda();
    let targets: Vec<_> = configurations(&robot, 200, 3)
        .iter()
        .map(|q| robot.tcp(q))
        .collect();
    let options = IkOptions::default();
    let home = nmf_robot::PANDA_HOME;
    let mut g = c.benchmark_group("ik/panda");
    g.throughput(Throughput::Elements(targets.len() as u64));
    g.sample_size(10);
    g.bench_function("random_reachable_from_home/200", |b| {
        b.iter(|| {
            targets
                .iter()
                .filter(|t| robot.ik(t, &home, &options).success)
                .count()
        })
    });
    g.finish();
    let ok = targets
        .iter()
        .filter(|t| robot.ik(t, &home, &options).success)
        .count();
    println!("ik/panda success rate: {ok}/{} from home", targets.len());
}

criterion_group!(benches, fk, ik);
criterion_main!(benches);
