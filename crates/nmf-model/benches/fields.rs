//! The fields' speed at the paper's architecture (DGCNN k = 20 on 1,024 points, 512-d
//! feature; 20-layer heads of width 256 — the default heads are 8 × 128), beside
//! `benches/pytorch/bench.py`, which runs the same networks in PyTorch:
//! - MLP training: one Adam step of a head on 1,024 poses (2 clouds' features), L1 loss;
//! - DGCNN forward + backward on a batch of 8 clouds;
//! - inference of both fields for 15,000 poses with a fixed cloud: the fused kernel
//!   (folded embedding), burn's forward of the same heads, and the grasp cost with its
//!   gradient;
//! - and, for the controller's choice of head, the fused inference of 1,280 poses (one
//!   control step's) through both heads of several shapes.

use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Int, Tensor, TensorData};
use criterion::{Criterion, criterion_group, criterion_main};
use nmf_model::backprop::HeadPass;
use nmf_model::net::{Fields, Head};
use nmf_model::{ModelConfig, ValueField, weights};
use rand::{RngExt, SeedableRng};

fn random(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

fn bench(c: &mut Criterion) {
    let cfg = ModelConfig {
        layers: 20,
        hidden: 256,
        ..ModelConfig::default()
    };
    let w = weights::init(&cfg, 0);
    let mut g = c.benchmark_group("fields");
    g.sample_size(10);

    // MLP training step, batch 1,024.
    let ad = Device::flex().autodiff();
    let fields = Fields::from_weights(&w, &cfg, &ad);
    let mut head = Some(fields.path_length.head);
    let mut optim = AdamConfig::new()
        .with_epsilon(1e-8)
        .with_weight_decay(Some(WeightDecayConfig::new(1e-6)))
        .init();
    let feats = Tensor::<2>::from_data(TensorData::new(random(2 * 512, 1), [2, 512]), &ad);
    let cloud_of: Vec<i32> = (0..1024).map(|i| i / 512).collect();
    let cloud_of = Tensor::<1, Int>::from_data(TensorData::new(cloud_of, [1024]), &ad);
    let poses = Tensor::<2>::from_data(TensorData::new(random(1024 * 9, 2), [1024, 9]), &ad);
    let target = Tensor::<1>::from_data(TensorData::new(random(1024, 3), [1024]), &ad).abs();
    // Where the step's time goes: forward + backward alone, then the whole step (the
    // forward alone is measured on the plain device below).
    g.bench_function("mlp_forward_backward_1024", |b| {
        let h = head.as_ref().unwrap();
        b.iter(|| {
            let z = h.forward(feats.clone(), cloud_of.clone(), poses.clone());
            let pred = relu(z.clone()) + z.abs().neg().exp().log1p();
            let loss = (pred - target.clone()).abs().mean();
            GradientsParams::from_grads(loss.backward(), h)
        })
    });
    g.bench_function("mlp_train_step_1024", |b| {
        b.iter(|| {
            let h = head.take().unwrap();
            let z = h.forward(feats.clone(), cloud_of.clone(), poses.clone());
            let pred = relu(z.clone()) + z.abs().neg().exp().log1p();
            let loss = (pred - target.clone()).abs().mean();
            let grads = GradientsParams::from_grads(loss.backward(), &h);
            head = Some(optim.step(2e-3, h, grads));
        })
    });

    // The same step with the heads' own backward pass (`nmf_model::backprop`, what
    // training runs on the CPU): the loss's gradient from burn, the rest on the host.
    let feats_host = random(2 * 512, 1);
    let poses_host: Vec<[f32; 9]> = random(1024 * 9, 2)
        .chunks(9)
        .map(|c| std::array::from_fn(|i| c[i]))
        .collect();
    let inner = ad.clone().inner();
    let own = |h: &Head| {
        let pass = HeadPass::forward(h, &feats_host, poses_host.clone(), 512);
        let z = Tensor::<1>::from_data(TensorData::new(pass.outputs().to_vec(), [1024]), &ad)
            .require_grad();
        let pred = relu(z.clone()) + z.clone().abs().neg().exp().log1p();
        let loss = (pred - target.clone()).abs().mean();
        let dz = z
            .grad(&loss.backward())
            .unwrap()
            .into_data()
            .try_into_vec::<f32>()
            .unwrap();
        let mut grads = GradientsParams::new();
        pass.backward(&dz).register(h, &mut grads, &inner);
        grads
    };
    g.bench_function("mlp_forward_backward_1024_own", |b| {
        let h = head.as_ref().unwrap();
        b.iter(|| own(h))
    });
    g.bench_function("mlp_train_step_1024_own", |b| {
        b.iter(|| {
            let h = head.take().unwrap();
            let grads = own(&h);
            head = Some(optim.step(2e-3, h, grads));
        })
    });

    // DGCNN forward + backward, 8 clouds.
    let encoder = fields.path_length.encoder;
    let clouds =
        Tensor::<3>::from_data(TensorData::new(random(8 * 1024 * 3, 4), [8, 1024, 3]), &ad);
    g.bench_function("dgcnn_fwd_bwd_batch8", |b| {
        b.iter(|| {
            let f = encoder.forward(clouds.clone(), &cfg);
            let _ = f.sum().backward();
        })
    });

    // k-NN of the EdgeConv graphs: burn's topk vs the host selection (8 clouds, 64-d).
    let feats64 = Tensor::<3>::from_data(
        TensorData::new(random(8 * 1024 * 64, 7), [8, 1024, 64]),
        &Device::flex(),
    );
    g.bench_function("knn_topk_batch8_64d", |b| {
        b.iter(|| nmf_model::net::knn_topk(feats64.clone(), 20).into_data())
    });
    g.bench_function("knn_host_batch8_64d", |b| {
        b.iter(|| nmf_model::net::knn_host(feats64.clone(), 20).into_data())
    });

    // Inference, 15,000 poses, both fields.
    let field = ValueField::untrained(&cfg, 0);
    let object = nmf_core::Object::builtin("box_a").unwrap();
    let emb = field.embed_object(&object, 0).unwrap();
    let poses: Vec<[f32; 9]> = random(15_000 * 9, 5)
        .chunks(9)
        .map(|c| std::array::from_fn(|i| c[i]))
        .collect();
    g.bench_function("inference_15000_fused", |b| b.iter(|| emb.query(&poses)));
    g.bench_function("grasp_cost_gradient_15000_fused", |b| {
        b.iter(|| emb.grasp_cost(&poses, 1.0, 0.25))
    });
    let dev = Device::flex();
    let plain = Fields::from_weights(&w, &cfg, &dev);
    let feats = Tensor::<2>::from_data(TensorData::new(random(512, 6), [1, 512]), &dev);
    let zeros = Tensor::<1, Int>::zeros([15_000], &dev);
    let x: Vec<f32> = poses.iter().flatten().copied().collect();
    let x = Tensor::<2>::from_data(TensorData::new(x, [15_000, 9]), &dev);
    let feats2 = Tensor::<2>::from_data(TensorData::new(random(2 * 512, 1), [2, 512]), &dev);
    let cloud_of: Vec<i32> = (0..1024).map(|i| i / 512).collect();
    let cloud_of = Tensor::<1, Int>::from_data(TensorData::new(cloud_of, [1024]), &dev);
    let poses1024 = Tensor::<2>::from_data(TensorData::new(random(1024 * 9, 2), [1024, 9]), &dev);
    g.bench_function("mlp_forward_1024", |b| {
        b.iter(|| {
            plain
                .path_length
                .head
                .forward(feats2.clone(), cloud_of.clone(), poses1024.clone())
                .into_data()
        })
    });
    g.bench_function("inference_15000_burn", |b| {
        b.iter(|| {
            for h in [&plain.path_length.head, &plain.collision.head] {
                let _ = h
                    .forward(feats.clone(), zeros.clone(), x.clone())
                    .into_data();
            }
        })
    });
    // 1,280 poses (128 particles × 10 task steps; the default 500 particles make a step
    // about four times that) through heads of several shapes: what picked the default 8 × 128.
    let step: Vec<[f32; 9]> = poses[..1280].to_vec();
    for (layers, hidden) in [
        (20, 256),
        (10, 256),
        (6, 256),
        (20, 128),
        (10, 128),
        (8, 128),
    ] {
        let shape = ModelConfig {
            layers,
            hidden,
            ..ModelConfig::default()
        };
        let emb = ValueField::untrained(&shape, 0)
            .embed_object(&object, 0)
            .unwrap();
        g.bench_function(format!("inference_1280_heads_{layers}x{hidden}"), |b| {
            b.iter(|| emb.query(&step))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
