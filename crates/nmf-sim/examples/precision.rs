//! What bfloat16 hidden layers ([`Precision::Bf16`]) change in a trained model's answers:
//! V̂ and p̂ against float32 on poses around the object's ground-truth grasps, at three
//! distances. `cargo run --release -p nmf-sim --example precision -- MODEL_DIR [OBJECT]`.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use nmf_core::Object;
use nmf_model::{Precision, ValueField};
use nmf_sim::Bench;
use rand::{RngExt, SeedableRng};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = args.next().ok_or("usage: precision MODEL_DIR [OBJECT]")?;
    let object = args.next().unwrap_or_else(|| "box_a".into());
    let bench = Bench::panda(Object::builtin(&object)?)?;
    let field = ValueField::load(std::path::Path::new(&dir))?;
    let embedded = field.embed_object(&bench.object, 0)?;
    if Precision::Bf16.on_this_cpu() != Precision::Bf16 {
        return Err("this CPU has no AVX-512 BF16: bfloat16 computes as float32 here".into());
    }
    let threshold = nmf_mpc::CostConfig::default().grasp_threshold as f32;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let direction = |rng: &mut rand_chacha::ChaCha8Rng| {
        Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize()
    };
    println!("{object}, {dir}: bfloat16 against float32, 20,000 poses a row (seed 1)");
    println!(
        "| grasps moved by at most | mean V̂ | abs(ΔV̂) median | p99 | max | abs(Δp̂) p99 | max | poses across p̂ = τ |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for (distance, angle) in [(0.01, 5.0f64), (0.05, 20.0), (0.25, 90.0)] {
        let poses: Vec<[f32; 9]> = (0..20_000)
            .map(|_| {
                let g = bench.grasps[rng.random_range(0..bench.grasps.len())];
                let shift = direction(&mut rng) * rng.random_range(0.0..distance);
                let turn = direction(&mut rng) * rng.random_range(0.0..angle.to_radians());
                let pose = Translation3::from(shift) * g * UnitQuaternion::from_scaled_axis(turn);
                nmf_model::infer::pose9(&pose)
            })
            .collect();
        let exact = embedded.query_in(&poses, Precision::F32);
        let rounded = embedded.query_in(&poses, Precision::Bf16);
        let sorted = |f: &dyn Fn(&nmf_model::Prediction, &nmf_model::Prediction) -> f32| {
            let mut v: Vec<f32> = exact.iter().zip(&rounded).map(|(a, b)| f(a, b)).collect();
            v.sort_by(f32::total_cmp);
            v
        };
        let dv = sorted(&|a, b| (a.path_length - b.path_length).abs());
        let dp = sorted(&|a, b| (a.collision - b.collision).abs());
        let across = exact
            .iter()
            .zip(&rounded)
            .filter(|(a, b)| (a.collision >= threshold) != (b.collision >= threshold))
            .count();
        let n = poses.len();
        let mean = exact.iter().map(|p| p.path_length as f64).sum::<f64>() / n as f64;
        println!(
            "| {:.0} mm, {angle:.0}° | {:.1} mm | {:.3} mm | {:.3} mm | {:.3} mm | {:.4} | {:.4} | {across} ({:.2} %) |",
            distance * 1e3,
            mean * 1e3,
            dv[n / 2] * 1e3,
            dv[n * 99 / 100] * 1e3,
            dv[n - 1] * 1e3,
            dp[n * 99 / 100],
            dp[n - 1],
            100.0 * across as f64 / n as f64,
        );
    }
    Ok(())
}
