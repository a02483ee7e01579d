//! Training data: the poses and labels of one or more datasets (one object each), split
//! into training and validation sets, and the normalisation the networks see.

use std::path::{Path, PathBuf};

use nmf_core::seed::mix;
use serde::{Deserialize, Serialize};

use nmf_data::files::{POSE_COLUMNS, read_bool_column, read_f32_column, read_i64_column};

use crate::{Error, Result};

/// Poses (9 numbers each: rotation columns 1 and 2, translation) with one label each.
#[derive(Clone, Debug, Default)]
pub struct Samples {
    pub poses: Vec<[f32; 9]>,
    pub labels: Vec<f32>,
}

impl Samples {
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    fn push(&mut self, pose: [f32; 9], label: f32) {
        self.poses.push(pose);
        self.labels.push(label);
    }
}

/// Where a dataset came from, recorded in a model's description.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetRef {
    pub dir: PathBuf,
    /// The object as the dataset names it (built-in name or mesh path) and its scale.
    pub object: String,
    pub scale: f64,
    /// SHA-256 of the dataset's `manifest.json`.
    pub manifest_sha256: String,
    /// The dataset's seed (its manifest's `spec.seed`), which drew its grasp set: the
    /// evaluations take their ground-truth grasps from the same draw, so that the goals
    /// the field learned are among them. None in models trained before it was recorded.
    #[serde(default)]
    pub seed: Option<u64>,
}

/// One object's samples, split.
pub struct ObjectData {
    pub source: DatasetRef,
    pub object: nmf_core::Object,
    /// The table's normal in the object's frame (from the manifest's table plane; +z
    /// for datasets made before it was recorded): training views look from above it.
    pub up: nalgebra::Vector3<f64>,
    pub path_train: Samples,
    pub path_val: Samples,
    pub collision_train: Samples,
    pub collision_val: Samples,
}

/// What the networks' inputs and outputs are scaled by; folded into the first layer at
/// inference.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalisation {
    /// Translation mean and standard deviation (object frame, metres).
    pub translation_mean: [f32; 3],
    pub translation_std: [f32; 3],
    /// Path lengths are predicted in units of this (the training mean).
    pub path_length_scale: f32,
    /// Smallest and largest translation of the training poses on each axis (object
    /// frame, m); models saved before it have none.
    #[serde(default)]
    pub translation_range: Option<[[f32; 3]; 2]>,
}

impl Normalisation {
    /// How far (m) past the box of the training poses a translation still counts as
    /// inside the training region.
    pub const TRAINING_REGION_MARGIN: f32 = 0.05;

    /// Whether a translation (object frame, m) lies in the region the training poses
    /// covered (their box, grown by [`Self::TRAINING_REGION_MARGIN`]; for a model saved
    /// without that box, three standard deviations about the mean); the fields' answers
    /// outside it are extrapolation.
    pub fn in_training_region(&self, translation: [f64; 3]) -> bool {
        let m = Self::TRAINING_REGION_MARGIN;
        (0..3).all(|k| {
            let v = translation[k] as f32;
            match self.translation_range {
                Some([lo, hi]) => v >= lo[k] - m && v <= hi[k] + m,
                None => ((v - self.translation_mean[k]) / self.translation_std[k]).abs() <= 3.0,
            }
        })
    }

    /// From the training path-length samples of all objects.
    pub fn fit(objects: &[ObjectData]) -> Normalisation {
        let mut n = 0f64;
        let mut sum = [0f64; 3];
        let mut sq = [0f64; 3];
        let mut label = 0f64;
        let mut range = [[f32::INFINITY; 3], [f32::NEG_INFINITY; 3]];
        for o in objects {
            for (p, &l) in o.path_train.poses.iter().zip(&o.path_train.labels) {
                for a in 0..3 {
                    let v = p[6 + a] as f64;
                    sum[a] += v;
                    sq[a] += v * v;
                    range[0][a] = range[0][a].min(p[6 + a]);
                    range[1][a] = range[1][a].max(p[6 + a]);
                }
                label += l as f64;
                n += 1.0;
            }
        }
        let n = n.max(1.0);
        let mean = sum.map(|s| s / n);
        let std = [0, 1, 2].map(|a| (sq[a] / n - mean[a] * mean[a]).max(1e-8).sqrt());
        Normalisation {
            translation_mean: mean.map(|v| v as f32),
            translation_std: std.map(|v| v as f32),
            path_length_scale: ((label / n) as f32).max(1e-6),
            translation_range: (range[0][0] <= range[1][0]).then_some(range),
        }
    }

    /// The network input for a raw pose.
    pub fn input(&self, p: &[f32; 9]) -> [f32; 9] {
        let mut x = *p;
        for a in 0..3 {
            x[6 + a] = (p[6 + a] - self.translation_mean[a]) / self.translation_std[a];
        }
        x
    }

    pub fn validate(&self) -> Result<()> {
        let ok = self.translation_mean.iter().all(|v| v.is_finite())
            && self
                .translation_std
                .iter()
                .all(|v| v.is_finite() && *v > 0.0)
            && self.path_length_scale.is_finite()
            && self.path_length_scale > 0.0
            && self.translation_range.is_none_or(|[lo, hi]| {
                (0..3).all(|k| lo[k].is_finite() && hi[k].is_finite() && lo[k] <= hi[k])
            });
        if ok {
            Ok(())
        } else {
            Err(Error::Checkpoint(
                "normalisation holds non-finite or non-positive scales".into(),
            ))
        }
    }
}

fn held_out(seed: u64, key: u64, fraction: f64) -> bool {
    ((mix(seed ^ mix(key)) >> 11) as f64 / (1u64 << 53) as f64) < fraction
}

fn read_poses(path: &Path) -> Result<Vec<[f32; 9]>> {
    let cols: Vec<Vec<f32>> = POSE_COLUMNS
        .iter()
        .map(|c| read_f32_column(path, c))
        .collect::<std::result::Result<_, _>>()?;
    let n = cols[0].len();
    if cols.iter().any(|c| c.len() != n) {
        return Err(Error::Data(format!(
            "{}: pose columns of different lengths",
            path.display()
        )));
    }
    Ok((0..n)
        .map(|i| std::array::from_fn(|c| cols[c][i]))
        .collect())
}

fn finite(path: &Path, pose: &[f32; 9], label: f32) -> Result<()> {
    if pose.iter().all(|v| v.is_finite()) && label.is_finite() {
        Ok(())
    } else {
        Err(Error::Data(format!(
            "{}: a row holds NaN or infinite values",
            path.display()
        )))
    }
}

/// Salt of the training-subset draw, so it is independent of the validation split.
const SUBSET_SALT: u64 = 0x7261_696e_5f73_6574;

/// Reads a dataset directory: trajectories split by trajectory id, collision samples by
/// row, both with `seed`; of what is not held out, `data_fraction` is kept for training
/// (drawn by the same keys, so a smaller fraction is a subset of a larger one and the
/// validation set is the same for every fraction).
pub fn load(
    dir: &Path,
    seed: u64,
    validation_fraction: f64,
    data_fraction: f64,
) -> Result<ObjectData> {
    let subset =
        |key: u64| data_fraction >= 1.0 || held_out(seed ^ SUBSET_SALT, key, data_fraction);
    let manifest_path = dir.join("manifest.json");
    let manifest = nmf_data::open(dir)?;
    let bytes = std::fs::read(&manifest_path)
        .map_err(|e| Error::Data(format!("{}: {e}", manifest_path.display())))?;
    let object =
        nmf_core::Object::resolve(&manifest.spec.object, manifest.spec.scale).map_err(|e| {
            Error::Data(format!(
                "{}: object {:?}: {e}",
                manifest_path.display(),
                manifest.spec.object
            ))
        })?;
    let mut data = ObjectData {
        source: DatasetRef {
            dir: dir.to_path_buf(),
            object: manifest.spec.object.clone(),
            scale: manifest.spec.scale,
            manifest_sha256: nmf_data::files::sha256_hex(&bytes),
            seed: Some(manifest.spec.seed),
        },
        object,
        up: manifest
            .table_plane
            .map_or_else(nalgebra::Vector3::z, |[x, y, z, _]| {
                nalgebra::Vector3::new(x, y, z)
            }),
        path_train: Samples::default(),
        path_val: Samples::default(),
        collision_train: Samples::default(),
        collision_val: Samples::default(),
    };
    for name in manifest.files.keys() {
        let path = dir.join(name);
        if name.starts_with("trajectories-") {
            let poses = read_poses(&path)?;
            let labels = read_f32_column(&path, "path_length")?;
            let traj = read_i64_column(&path, "trajectory")?;
            if labels.len() != poses.len() || traj.len() != poses.len() {
                return Err(Error::Data(format!(
                    "{}: columns of different lengths",
                    path.display()
                )));
            }
            for ((p, l), t) in poses.into_iter().zip(labels).zip(traj) {
                finite(&path, &p, l)?;
                if held_out(seed, t as u64, validation_fraction) {
                    data.path_val.push(p, l);
                } else if subset(t as u64) {
                    data.path_train.push(p, l);
                }
            }
        } else if name.starts_with("collisions-") {
            let poses = read_poses(&path)?;
            let collides = read_bool_column(&path, "collides")?;
            if collides.len() != poses.len() {
                return Err(Error::Data(format!(
                    "{}: columns of different lengths",
                    path.display()
                )));
            }
            let file_key = mix(hash_str(name));
            for (i, (p, c)) in poses.into_iter().zip(collides).enumerate() {
                let l = if c { 1.0 } else { 0.0 };
                finite(&path, &p, l)?;
                let key = file_key ^ i as u64;
                if held_out(seed, key, validation_fraction) {
                    data.collision_val.push(p, l);
                } else if subset(key) {
                    data.collision_train.push(p, l);
                }
            }
        }
    }
    for (what, s) in [
        ("path-length training", &data.path_train),
        ("path-length validation", &data.path_val),
        ("collision training", &data.collision_train),
        ("collision validation", &data.collision_val),
    ] {
        if s.is_empty() {
            return Err(Error::Data(format!(
                "{}: the dataset has no {what} samples (too small to train on)",
                dir.display()
            )));
        }
    }
    Ok(data)
}

fn hash_str(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x1000_0000_01b3)
    })
}

/// The fewest points a camera view must hold, as a share of the cloud's size: below it,
/// repeating the points up to the size would give the encoder a few points many times.
pub const MIN_VIEW_SHARE: f64 = 0.25;

/// What `camera` sees of `object` from `view` as an `[N, 3]` f32 cloud of `points` points:
/// a random subset of the view's points, or all of them and random repeats where it holds
/// fewer. An error when the view holds fewer than [`MIN_VIEW_SHARE`] of `points`.
pub fn view_cloud(
    object: &nmf_core::Object,
    camera: &nmf_core::camera::Camera,
    view: &nmf_core::camera::View,
    points: usize,
    seed: u64,
) -> Result<Vec<[f32; 3]>> {
    use rand::{RngExt, SeedableRng};
    let seen = camera.capture(object, view, seed)?.points;
    let need = (points as f64 * MIN_VIEW_SHARE).ceil() as usize;
    if seen.len() < need.max(1) {
        return Err(Error::Data(format!(
            "{}: the camera at {:?} (object frame) sees {} points of it; a cloud of {points} \
             needs at least {need} (move the camera closer, or widen its image)",
            object.name(),
            view.eye,
            seen.len()
        )));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(mix(seed ^ 0x7669_6577));
    let picks: Vec<usize> = if seen.len() >= points {
        rand::seq::index::sample(&mut rng, seen.len(), points).into_vec()
    } else {
        (0..seen.len())
            .chain((seen.len()..points).map(|_| rng.random_range(0..seen.len())))
            .collect()
    };
    Ok(picks
        .into_iter()
        .map(|i| [seen[i].x as f32, seen[i].y as f32, seen[i].z as f32])
        .collect())
}

/// What `camera` sees of `o`'s object from a random view of `camera.views`, as in
/// [`view_cloud`]; a view that holds too few points is drawn again, up to 8 times, and
/// None if none holds enough (the caller samples the whole surface instead).
pub fn random_view_cloud(
    o: &ObjectData,
    camera: &nmf_core::camera::Camera,
    points: usize,
    seed: u64,
) -> Option<Vec<[f32; 3]>> {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..8u64).find_map(|i| {
        let view = camera.views.draw(&o.object, &o.up, &mut rng);
        view_cloud(&o.object, camera, &view, points, mix(seed ^ i)).ok()
    })
}

/// A fresh surface sample of `object` as an `[N, 3]` f32 cloud.
pub fn cloud(object: &nmf_core::Object, points: usize, seed: u64) -> Vec<[f32; 3]> {
    object
        .sample_surface(points, seed)
        .expect("at least one point (model.points is validated)")
        .points
        .iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect()
}
