//! The fields on a tiny generated dataset: training reduces both losses, checkpoints
//! round-trip and are checked, resume equals an uninterrupted run, the folded inference
//! equals the plain forward, and the grasp-cost gradient is the true one.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use nmf_core::{Gripper, Object};
use nmf_data::{DatasetSpec, SceneConfig, Setup, Shard, generate};
use nmf_model::checkpoint;
use nmf_model::{DeviceKind, ModelConfig, TrainConfig, TrainOptions, ValueField, train};
use nmf_robot::{IkOptions, Robot};

/// A small box_a dataset, made once per test binary.
fn dataset() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("box_a");
        let scene = SceneConfig {
            anchors: 4,
            ..Default::default()
        };
        let grasps = nmf_grasp::GraspConfig {
            samples: 200,
            ..Default::default()
        };
        let (setup, _) = Setup::new(
            Object::builtin("box_a").unwrap(),
            &scene,
            Gripper::default(),
            &grasps,
            Robot::panda(),
            IkOptions::default(),
            &|_, _| true,
        )
        .unwrap();
        let spec = DatasetSpec {
            object: "box_a".into(),
            scale: 1.0,
            seed: 3,
            trajectories: 60,
            retries: 4,
            chunk: 30,
            scene,
            planner: Default::default(),
            start: Default::default(),
            densify: Default::default(),
            collision: nmf_data::CollisionLabelConfig {
                per_trajectory: 16,
                ..Default::default()
            },
            roadmap: Default::default(),
            near_goal: Default::default(),
            config: serde_json::json!({ "test": true }),
        };
        generate(&dir, &setup, &spec, Shard::WHOLE, false, &|_| {}).unwrap();
        (tmp, dir)
    })
    .1
}

fn tiny_model() -> ModelConfig {
    ModelConfig {
        points: 96,
        k: 8,
        edge_channels: vec![16, 16],
        feature: 32,
        layers: 5,
        hidden: 32,
        leaky_slope: 0.2,
        ..ModelConfig::default()
    }
}

fn options(out: &Path, epochs: usize) -> TrainOptions {
    TrainOptions {
        data: vec![dataset().to_path_buf()],
        out: out.to_path_buf(),
        model: tiny_model(),
        train: TrainConfig {
            epochs,
            clouds_per_step: 2,
            poses_per_cloud: 64,
            samples_per_epoch: 1024,
            validation_fraction: 0.2,
            ..Default::default()
        },
        seed: 11,
        camera: Default::default(),
        devices: vec![DeviceKind::Cpu],
        resume: false,
    }
}

#[test]
fn a_few_steps_reduce_both_losses() {
    let tmp = tempfile::tempdir().unwrap();
    let desc = train(&options(tmp.path(), 4), &mut |_| {}).unwrap();
    let (first, last) = (&desc.metrics[0], desc.metrics.last().unwrap());
    assert_eq!(desc.epochs, 4);
    assert_eq!(desc.steps, 32);
    assert!(
        last.train_path_l1 < 0.8 * first.train_path_l1,
        "path L1 {} -> {}",
        first.train_path_l1,
        last.train_path_l1
    );
    assert!(
        last.train_collision_bce < first.train_collision_bce,
        "BCE {} -> {}",
        first.train_collision_bce,
        last.train_collision_bce
    );
    assert!(last.val_path_l1.is_finite() && last.val_collision_auroc.is_finite());
    let csv = std::fs::read_to_string(tmp.path().join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "{csv}");
    // A second run into the same directory is refused (nothing is overwritten).
    let err = train(&options(tmp.path(), 1), &mut |_| {}).unwrap_err();
    assert!(err.to_string().contains("--resume"), "{err}");
}

#[test]
fn resume_equals_an_uninterrupted_run() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    train(&options(a.path(), 2), &mut |_| {}).unwrap();
    // The same run stopped after its first checkpoint (as a killed process would be),
    // so that the learning-rate schedule is the same curve over both runs.
    let stopped = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train(&options(b.path(), 2), &mut |e| {
            if let nmf_model::train::Event::EpochEnd(_) = e {
                panic!("stopped after the first checkpoint, as if killed");
            }
        })
    }));
    assert!(stopped.is_err());
    assert_eq!(checkpoint::read_description(b.path()).unwrap().epochs, 1);
    let mut resumed = options(b.path(), 2);
    resumed.resume = true;
    let desc = train(&resumed, &mut |_| {}).unwrap();
    assert_eq!(desc.epochs, 2);
    let read = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert!(
        read(a.path(), "model.safetensors") == read(b.path(), "model.safetensors"),
        "resumed weights differ"
    );
    // The optimiser state too is the same bytes (burn writes it in HashMap order; the
    // checkpoint writes it in name order).
    assert!(
        read(a.path(), "optimizer.bin") == read(b.path(), "optimizer.bin"),
        "optimiser states differ"
    );
    // Resuming with another recipe is refused.
    let mut other = options(b.path(), 3);
    other.resume = true;
    other.train.learning_rate = 1e-3;
    let err = train(&other, &mut |_| {}).unwrap_err();
    assert!(err.to_string().contains("cannot resume"), "{err}");
    // Another architecture's optimiser state, even under a description that names its
    // checksum, is an error, not a panic inside burn.
    let c = tempfile::tempdir().unwrap();
    let mut wide = options(c.path(), 1);
    wide.model.hidden = 48;
    train(&wide, &mut |_| {}).unwrap();
    let foreign = read(c.path(), "optimizer.bin");
    let j = b.path().join("model.json");
    let mut desc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
    desc["optimizer_sha256"] = nmf_data::files::sha256_hex(&foreign).into();
    desc["sha256"] = serde_json::Value::Null;
    std::fs::write(&j, serde_json::to_string(&desc).unwrap()).unwrap();
    std::fs::write(b.path().join("optimizer.bin"), &foreign).unwrap();
    let mut again = options(b.path(), 3);
    again.resume = true;
    let err = train(&again, &mut |_| {}).unwrap_err();
    assert!(
        err.to_string()
            .contains("not an optimiser state of this model"),
        "{err}"
    );
}

#[test]
fn two_devices_train_like_one() {
    // The multi-device path (here twice the CPU) splits each step's clouds and sums the
    // weighted gradients: the same updates as one device, up to rounding.
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let one = train(&options(a.path(), 1), &mut |_| {}).unwrap();
    let mut o = options(b.path(), 1);
    o.devices = vec![DeviceKind::Cpu, DeviceKind::Cpu];
    let two = train(&o, &mut |_| {}).unwrap();
    let (m1, m2) = (&one.metrics[0], &two.metrics[0]);
    assert!(
        (m1.train_path_l1 - m2.train_path_l1).abs() < 1e-4 * m1.train_path_l1,
        "{m1:?} vs {m2:?}"
    );
    assert!(
        (m1.val_path_l1 - m2.val_path_l1).abs() < 1e-3 * m1.val_path_l1,
        "{m1:?} vs {m2:?}"
    );
    let mut o = options(b.path(), 1);
    o.devices = vec![DeviceKind::Cpu; 3];
    let err = train(&o, &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("devices"), "{err}");
}

#[test]
fn camera_views_train_recorded_and_a_resume_keeps_the_camera() {
    let tmp = tempfile::tempdir().unwrap();
    let mut o = options(tmp.path(), 3);
    o.train.partial_clouds = 1.0;
    let desc = train(&o, &mut |_| {}).unwrap();
    assert_eq!(desc.camera.as_ref(), Some(&o.camera));
    let (first, last) = (&desc.metrics[0], desc.metrics.last().unwrap());
    assert!(
        last.train_path_l1 < first.train_path_l1,
        "path L1 {} -> {}",
        first.train_path_l1,
        last.train_path_l1
    );
    // The views are not the whole surface: another run without them trains otherwise.
    let whole = tempfile::tempdir().unwrap();
    let plain = train(&options(whole.path(), 3), &mut |_| {}).unwrap();
    assert!(plain.camera.is_none());
    assert_ne!(plain.metrics[0].train_path_l1, first.train_path_l1);
    // A resume with another camera is refused; an impossible camera is an error first.
    let mut other = options(tmp.path(), 4);
    other.train.partial_clouds = 1.0;
    other.camera.dropout = 0.5;
    other.resume = true;
    let err = train(&other, &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("camera"), "{err}");
    other.camera.dropout = 1.0;
    let err = train(&other, &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("camera.dropout"), "{err}");
}

#[test]
fn a_view_cloud_is_the_models_size_from_what_the_camera_sees() {
    let object = Object::builtin("box_a").unwrap();
    let camera = nmf_core::camera::Camera::default();
    let view = camera.views.draw(
        &object,
        &nalgebra::Vector3::z(),
        &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1),
    );
    let seen = camera.capture(&object, &view, 2).unwrap().points;
    for points in [256, seen.len() + 300] {
        let cloud = nmf_model::data::view_cloud(&object, &camera, &view, points, 2).unwrap();
        assert_eq!(cloud.len(), points);
        // Every point is one the camera saw.
        for p in &cloud {
            assert!(
                seen.iter()
                    .any(|s| (s.x as f32, s.y as f32, s.z as f32) == (p[0], p[1], p[2]))
            );
        }
        assert_eq!(
            cloud,
            nmf_model::data::view_cloud(&object, &camera, &view, points, 2).unwrap()
        );
    }
    // Too few points for the cloud: a clear error.
    let err = nmf_model::data::view_cloud(&object, &camera, &view, seen.len() * 8, 2)
        .unwrap_err()
        .to_string();
    assert!(err.contains("sees") && err.contains("box_a"), "{err}");
}

#[test]
fn a_data_fraction_trains_on_a_subset_and_keeps_the_validation_set() {
    let load = |f| nmf_model::data::load(dataset(), 11, 0.2, f).unwrap();
    let (full, part) = (load(1.0), load(0.3));
    assert_eq!(full.path_val.poses, part.path_val.poses);
    assert_eq!(full.collision_val.poses, part.collision_val.poses);
    for (a, b) in [
        (&full.path_train, &part.path_train),
        (&full.collision_train, &part.collision_train),
    ] {
        let share = b.len() as f64 / a.len() as f64;
        assert!(
            (0.1..0.5).contains(&share),
            "kept {share} of the training set"
        );
        assert!(b.poses.iter().all(|p| a.poses.contains(p)));
    }
}

fn trained() -> &'static (tempfile::TempDir, ValueField) {
    static MODEL: OnceLock<(tempfile::TempDir, ValueField)> = OnceLock::new();
    MODEL.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        train(&options(tmp.path(), 1), &mut |_| {}).unwrap();
        let field = ValueField::load(tmp.path()).unwrap();
        (tmp, field)
    })
}

fn random_poses(n: usize, seed: u64) -> Vec<[f32; 9]> {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            nmf_model::infer::pose9(&nmf_core::se3::random_pose(&mut rng, [-0.25; 3], [0.25; 3]))
        })
        .collect()
}

#[test]
fn save_load_gives_identical_outputs() {
    let (dir, field) = trained();
    let (desc, weights) = checkpoint::load(dir.path()).unwrap();
    let copy = tempfile::tempdir().unwrap();
    let mut d = desc.clone();
    checkpoint::save(copy.path(), &mut d, &weights, None).unwrap();
    let again = ValueField::load(copy.path()).unwrap();
    // The dataset's seed (3), which drew the grasp set its goals came from, travels with
    // the model; a description from before it was recorded has none.
    let trained = field.training_object().0;
    assert_eq!(
        (field.grasp_seed(&trained), again.grasp_seed(&trained)),
        (Some(3), Some(3))
    );
    assert_eq!(field.grasp_seed("box_c"), None);
    let cloud = nmf_model::data::cloud(&Object::builtin("box_a").unwrap(), 96, 5);
    let poses = random_poses(300, 1);
    let a = field.embed(&cloud).unwrap().query(&poses);
    let b = again.embed(&cloud).unwrap().query(&poses);
    assert_eq!(a, b);
    assert_eq!(checkpoint::load(copy.path()).unwrap().1, weights);
}

#[test]
fn folded_inference_equals_the_plain_forward() {
    let (_, field) = trained();
    let cloud = nmf_model::data::cloud(&Object::builtin("box_a").unwrap(), 96, 9);
    let poses = random_poses(500, 2);
    let folded = field.embed(&cloud).unwrap().query(&poses);
    let plain = field.forward_plain(&cloud, &poses);
    for (f, p) in folded.iter().zip(&plain) {
        assert!((f.path_length - p.path_length).abs() <= 1e-4 * (1.0 + p.path_length.abs()));
        assert!((f.collision - p.collision).abs() <= 1e-4, "{f:?} vs {p:?}");
    }
}

/// A trained model whose small head weights (one in twenty) are set to `value` with
/// their sign: the weights long training leaves below f32's normal range.
fn with_tiny_head_weights(field: &ValueField, value: f32) -> ValueField {
    let mut weights = field.weights().clone();
    let mut changed = 0;
    for (name, array) in weights.iter_mut() {
        if name.contains(".head.") {
            for (i, w) in array.data.iter_mut().enumerate() {
                if i % 20 == 0 {
                    *w = value.copysign(*w);
                    changed += 1;
                }
            }
        }
    }
    assert!(changed > 100);
    ValueField::new(field.description.clone(), weights)
}

#[test]
fn subnormal_weights_answer_as_zeros_within_tolerance() {
    let (_, field) = trained();
    let subnormal = with_tiny_head_weights(field, 1e-39);
    let zero = with_tiny_head_weights(field, 0.0);
    assert!(1e-39f32.is_subnormal());
    let cloud = nmf_model::data::cloud(&Object::builtin("box_a").unwrap(), 96, 9);
    let poses = random_poses(500, 3);
    let fused = subnormal.embed(&cloud).unwrap().query(&poses);
    let as_zeros = zero.embed(&cloud).unwrap().query(&poses);
    // burn's forward computes with the subnormal weights as they are.
    let plain = subnormal.forward_plain(&cloud, &poses);
    for ((f, z), p) in fused.iter().zip(&as_zeros).zip(&plain) {
        assert!(
            (f.path_length - z.path_length).abs() <= 1e-6,
            "{f:?} vs {z:?}"
        );
        assert!((f.collision - z.collision).abs() <= 1e-6, "{f:?} vs {z:?}");
        assert!((f.path_length - p.path_length).abs() <= 1e-4 * (1.0 + p.path_length.abs()));
        assert!((f.collision - p.collision).abs() <= 1e-4, "{f:?} vs {p:?}");
    }
}

#[test]
fn grasp_cost_gradient_matches_finite_differences() {
    let (_, field) = trained();
    let emb = field
        .embed_object(&Object::builtin("box_a").unwrap(), 4)
        .unwrap();
    let poses = random_poses(20, 3);
    let costs = emb.grasp_cost(&poses, 1.0, 0.25);
    let v = |p: [f32; 9]| emb.query(&[p])[0].path_length as f64;
    // The field is piecewise linear (ReLU); a difference that straddles a kink is off,
    // so nearly all, not all, components must agree.
    let (mut agree, mut total) = (0, 0);
    for (p, c) in poses.iter().zip(&costs) {
        // Alone or in a batch, a pose gets the same prediction (to the kernels' rounding).
        let alone = emb.query(&[*p])[0];
        assert!((c.prediction.path_length - alone.path_length).abs() < 1e-5);
        assert!((c.prediction.collision - alone.collision).abs() < 1e-5);
        assert_eq!(
            c.cost,
            c.prediction.path_length
                + if c.prediction.collision >= 0.25 {
                    1.0
                } else {
                    0.0
                }
        );
        for j in 0..9 {
            let h = 1e-4f32;
            let (mut a, mut b) = (*p, *p);
            a[j] += h;
            b[j] -= h;
            let fd = (v(a) - v(b)) / (2.0 * h as f64);
            let g = c.gradient[j] as f64;
            total += 1;
            if (fd - g).abs() <= 1e-3 + 0.02 * g.abs() {
                agree += 1;
            }
        }
    }
    assert!(
        agree * 100 >= total * 95,
        "{agree} of {total} components agree"
    );
}

#[test]
fn bad_checkpoints_are_clear_errors() {
    let (dir, _) = trained();
    let copy = tempfile::tempdir().unwrap();
    for f in ["model.safetensors", "model.json"] {
        std::fs::copy(dir.path().join(f), copy.path().join(f)).unwrap();
    }
    // Truncated weights.
    let w = copy.path().join("model.safetensors");
    let bytes = std::fs::read(&w).unwrap();
    std::fs::write(&w, &bytes[..bytes.len() / 2]).unwrap();
    let err = ValueField::load(copy.path()).err().unwrap().to_string();
    assert!(
        err.contains("model.safetensors") && err.contains("does not match"),
        "{err}"
    );
    // Weights that parse but belong to another architecture.
    std::fs::write(&w, &bytes).unwrap();
    let j = copy.path().join("model.json");
    let mut desc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
    // An edit its own checksum catches; without the checksum (a description saved
    // before it), the weights' shapes still do.
    let original = desc.clone();
    desc["model"]["hidden"] = 48.into();
    std::fs::write(&j, serde_json::to_string(&desc).unwrap()).unwrap();
    let err = ValueField::load(copy.path()).err().unwrap().to_string();
    assert!(
        err.contains("model.json") && err.contains("sha256"),
        "{err}"
    );
    desc["sha256"] = serde_json::Value::Null;
    std::fs::write(&j, serde_json::to_string(&desc).unwrap()).unwrap();
    let err = ValueField::load(copy.path()).err().unwrap().to_string();
    assert!(err.contains("shape"), "{err}");
    // A size that would abort on its allocation.
    let mut huge = original.clone();
    huge["model"]["points"] = 10_000_000.into();
    huge["sha256"] = serde_json::Value::Null;
    std::fs::write(&j, serde_json::to_string(&huge).unwrap()).unwrap();
    let err = ValueField::load(copy.path()).err().unwrap().to_string();
    assert!(
        err.contains("model.json") && err.contains("model.points"),
        "{err}"
    );
    // No dataset named (the object is unknown): an error, not an index out of bounds.
    let mut desc = original;
    desc["datasets"] = serde_json::json!([]);
    desc["sha256"] = serde_json::Value::Null;
    std::fs::write(&j, serde_json::to_string(&desc).unwrap()).unwrap();
    let err = ValueField::load(copy.path()).err().unwrap().to_string();
    assert!(
        err.contains("model.json") && err.contains("names no dataset"),
        "{err}"
    );
    // Not a description; no description.
    std::fs::write(&j, "{ not json").unwrap();
    let err = ValueField::load(copy.path()).err().unwrap().to_string();
    assert!(err.contains("model.json"), "{err}");
    std::fs::remove_file(&j).unwrap();
    let err = ValueField::load(copy.path()).err().unwrap().to_string();
    assert!(err.contains("missing"), "{err}");
    // A dataset directory that is not one.
    let mut o = options(copy.path(), 1);
    o.data = vec![copy.path().to_path_buf()];
    let err = train(&o, &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("manifest.json"), "{err}");
    // A dataset with a flipped byte: refused before training, not trained on.
    let data = tempfile::tempdir().unwrap();
    for e in std::fs::read_dir(dataset()).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), data.path().join(e.file_name())).unwrap();
    }
    let victim = data.path().join("collisions-00001.parquet");
    let mut bytes = std::fs::read(&victim).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x01;
    std::fs::write(&victim, bytes).unwrap();
    let out = tempfile::tempdir().unwrap();
    let mut o = options(out.path(), 1);
    o.data = vec![data.path().to_path_buf()];
    let err = train(&o, &mut |_| {}).unwrap_err().to_string();
    assert!(
        err.contains("do not match the manifest") && err.contains("collisions-00001.parquet"),
        "{err}"
    );
    assert!(!out.path().join("model.json").exists());
}

/// A save that fails before its switch (here the optimiser state cannot be written)
/// leaves the previous checkpoint whole; one killed after the switch is completed by the
/// next load.
#[test]
fn a_checkpoint_is_all_or_nothing() {
    let (dir, _) = trained();
    let (desc, weights) = checkpoint::load(dir.path()).unwrap();
    let optimizer = checkpoint::load_optimizer(dir.path(), &desc).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let m = tmp.path();
    let mut first = desc.clone();
    checkpoint::save(m, &mut first, &weights, Some(&optimizer)).unwrap();
    let listing = || {
        let mut v: Vec<String> = std::fs::read_dir(m)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let before = listing();
    // The next epoch's weights differ; its optimiser state cannot be written.
    let mut changed = weights.clone();
    changed.values_mut().next().unwrap().data[0] += 1.0;
    let mut second = desc.clone();
    second.epochs += 1;
    std::fs::create_dir(m.join("optimizer.bin.next")).unwrap();
    assert!(checkpoint::save(m, &mut second, &changed, Some(b"state")).is_err());
    std::fs::remove_dir(m.join("optimizer.bin.next")).unwrap();
    assert_eq!(listing(), before);
    let (d, w) = checkpoint::load(m).unwrap();
    assert_eq!((d.epochs, &w), (desc.epochs, &weights));
    assert_eq!(checkpoint::load_optimizer(m, &d).unwrap(), optimizer);
    // Killed after the switch: model.json is the new one, the files still wait as .next.
    checkpoint::save(m, &mut second, &changed, Some(b"state")).unwrap();
    for name in ["model.safetensors", "optimizer.bin"] {
        std::fs::rename(m.join(name), m.join(format!("{name}.next"))).unwrap();
    }
    std::fs::copy(
        dir.path().join("model.safetensors"),
        m.join("model.safetensors"),
    )
    .unwrap();
    let (d, w) = checkpoint::load(m).unwrap();
    assert_eq!((d.epochs, &w), (desc.epochs + 1, &changed));
    assert_eq!(checkpoint::load_optimizer(m, &d).unwrap(), b"state");
    assert_eq!(listing(), before);
}

#[test]
fn divergence_is_a_clear_error() {
    // Adam's steps are about the learning rate in size: 1e30 sends the weights past f32.
    let tmp = tempfile::tempdir().unwrap();
    let mut o = options(tmp.path(), 1);
    o.train.learning_rate = 1e30;
    let err = train(&o, &mut |_| {}).unwrap_err();
    assert!(matches!(err, nmf_model::Error::Diverged(_)), "{err}");
    assert!(err.to_string().contains("diverged"), "{err}");
    assert!(
        err.to_string().contains("no checkpoint was written"),
        "{err}"
    );
    // A second training into a directory in use is refused at once.
    let _held = nmf_core::io::lock_dir(tmp.path()).unwrap();
    let err = train(&options(tmp.path(), 1), &mut |_| {}).unwrap_err();
    assert!(err.to_string().contains("another run"), "{err}");
    // Nothing that looks like a finished model was written.
    assert!(!tmp.path().join("model.json").exists());
}

#[test]
fn reader_errors_keep_their_cause() {
    let path = Path::new("model.safetensors");
    let e = checkpoint::decode_weights(b"not safetensors", path).unwrap_err();
    assert!(matches!(e, nmf_model::Error::Safetensors { .. }), "{e}");
    assert!(
        e.to_string()
            .contains("model.safetensors: not a safetensors file"),
        "{e}"
    );
    assert!(std::error::Error::source(&e).is_some(), "{e}");
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("model.json"), b"{").unwrap();
    let e = checkpoint::read_description(dir.path()).unwrap_err();
    assert!(matches!(e, nmf_model::Error::Description { .. }), "{e}");
    assert!(std::error::Error::source(&e).is_some(), "{e}");
}

/// A `model.json` written before `train.lr_schedule` existed (a box_b model of
/// 2026-12-18) still passes its checksum and reads as trained at a constant rate; an
/// edit of it does not pass.
#[test]
fn a_description_from_before_a_new_field_still_loads() {
    let old = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/description-before-lr-schedule.json");
    let text = std::fs::read_to_string(&old).unwrap();
    assert!(!text.contains("lr_schedule"));
    let dir = tempfile::tempdir().unwrap();
    let j = dir.path().join("model.json");
    std::fs::write(&j, &text).unwrap();
    let d = checkpoint::read_description(dir.path()).unwrap();
    assert_eq!(d.train.lr_schedule, nmf_model::LrSchedule::Constant);
    assert_eq!(d.epochs, 10);
    assert_eq!(d.datasets[0].seed, None);
    std::fs::write(&j, text.replacen("\"epochs\": 10", "\"epochs\": 11", 1)).unwrap();
    let e = checkpoint::read_description(dir.path()).unwrap_err();
    assert!(e.to_string().contains("sha256"), "{e}");
}

/// Fuzz targets of the model readers: a mutated `model.safetensors` (read past its
/// checksum, as a caller of `decode_weights` does) or `model.json` gives a clean error or
/// a valid model, never a panic or an abort.
mod fuzz {
    use super::*;
    use nmf_core::fuzz::{config, mutations};
    use proptest::prelude::*;

    fn valid(name: &str) -> Vec<u8> {
        std::fs::read(trained().0.path().join(name)).unwrap()
    }

    proptest! {
        #![proptest_config(config())]

        #[test]
        fn weight_files(bytes in mutations(valid("model.safetensors"))) {
            let desc = checkpoint::read_description(trained().0.path()).unwrap();
            let path = Path::new("model.safetensors");
            if let Ok(w) = checkpoint::decode_weights(&bytes, path)
                && nmf_model::weights::check(&w, &desc.model).is_ok()
            {
                // Weights that pass the check give finite answers.
                let field = ValueField::new(desc, w);
                let embedded = field.embed_object(&Object::builtin("box_a").unwrap(), 0).unwrap();
                let p = embedded.query(&random_poses(4, 1));
                prop_assert!(p.iter().all(|p| p.path_length.is_finite() && p.collision.is_finite()));
            }
        }

        #[test]
        fn optimizer_states(bytes in mutations(valid("optimizer.bin"))) {
            let desc = checkpoint::read_description(trained().0.path()).unwrap();
            let _ = checkpoint::canonical_optimizer(bytes, &desc.model, Path::new("optimizer.bin"));
        }

        #[test]
        fn descriptions(bytes in mutations(valid("model.json"))) {
            let dir = tempfile::tempdir().unwrap();
            for f in ["model.safetensors", "optimizer.bin"] {
                std::fs::copy(trained().0.path().join(f), dir.path().join(f)).unwrap();
            }
            std::fs::write(dir.path().join("model.json"), &bytes).unwrap();
            match ValueField::load(dir.path()) {
                Ok(field) => {
                    let p = field.embed_object(&Object::builtin("box_a").unwrap(), 0);
                    prop_assert!(p.is_ok());
                }
                Err(e) => prop_assert!(e.to_string().contains(&dir.path().display().to_string()), "{e}"),
            }
        }
    }
}
