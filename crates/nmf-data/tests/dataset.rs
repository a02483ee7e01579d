//! Datasets end to end on a small run: determinism across threads, shards, resume,
//! labels, corruption.

use std::path::Path;

use nmf_core::se3::pose_from_vec9;
use nmf_core::{Gripper, Object, remaining_path_lengths};
use nmf_data::files::{read_f32_column, read_i32_column, read_i64_column};
use nmf_data::{DatasetSpec, SceneConfig, Setup, Shard, generate, inspect, merge, read_manifest};
use nmf_robot::{IkOptions, Robot};

fn setup() -> Setup {
    let grasps = nmf_grasp::GraspConfig {
        samples: 200,
        ..Default::default()
    };
    let scene = SceneConfig {
        anchors: 4,
        ..Default::default()
    };
    Setup::new(
        Object::builtin("box_a").unwrap(),
        &scene,
        Gripper::default(),
        &grasps,
        Robot::panda(),
        IkOptions::default(),
        &|_, _| true,
    )
    .unwrap()
    .0
}

fn spec() -> DatasetSpec {
    DatasetSpec {
        object: "box_a".into(),
        scale: 1.0,
        seed: 7,
        trajectories: 12,
        retries: 4,
        chunk: 4,
        scene: SceneConfig {
            anchors: 4,
            ..Default::default()
        },
        planner: Default::default(),
        start: Default::default(),
        densify: Default::default(),
        collision: nmf_data::CollisionLabelConfig {
            per_trajectory: 6,
            ..Default::default()
        },
        roadmap: Default::default(),
        near_goal: Default::default(),
        config: serde_json::json!({ "test": true }),
    }
}

/// Every file of a directory with a digest of its bytes (readable when a test fails).
fn files(dir: &Path) -> Vec<(String, String)> {
    use std::hash::{Hash, Hasher};
    let mut out: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap();
            let mut h = std::collections::hash_map::DefaultHasher::new();
            bytes.hash(&mut h);
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, format!("{} bytes, {:016x}", bytes.len(), h.finish()))
        })
        .collect();
    out.sort();
    out
}

fn run(
    dir: &Path,
    setup: &Setup,
    threads: usize,
    shard: Shard,
    resume: bool,
) -> nmf_data::Manifest {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| generate(dir, setup, &spec(), shard, resume, &|_| {}).unwrap())
}

#[test]
fn same_seed_same_bytes_whatever_the_threads_and_shards() {
    let setup = setup();
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    let m = run(a.path(), &setup, 1, Shard::WHOLE, false);
    run(b.path(), &setup, 2, Shard::WHOLE, false);
    assert_eq!(files(a.path()), files(b.path()));
    assert_eq!(m.counts.slots, 12);
    assert!(m.counts.accepted >= 6, "{:?}", m.counts);
    assert_eq!(m.files.len(), 6);
    // Every goal is recorded: 4 anchors and their flips; trajectories per goal add up.
    assert_eq!(m.goals.len(), 8);
    assert_eq!(m.goal_records.len(), 8);
    for (i, r) in m.goal_records.iter().enumerate() {
        assert_eq!(r.anchor, i / 2);
        let kind = if i % 2 == 0 {
            nmf_grasp::GoalKind::Anchor
        } else {
            nmf_grasp::GoalKind::Flipped
        };
        assert_eq!(r.kind, kind);
    }
    assert_eq!(m.counts.per_goal.iter().sum::<u64>(), m.counts.accepted);
    // The table plane, in the object frame, touches the object's lowest point.
    let [nx, ny, nz, d] = m.table_plane.unwrap();
    let lowest = setup
        .scene
        .object()
        .vertices()
        .iter()
        .map(|v| nx * v.x + ny * v.y + nz * v.z)
        .fold(f64::INFINITY, f64::min);
    assert!((lowest - d).abs() < 1e-9, "{lowest} vs {d}");
    // Three shards, merged, equal the whole run byte for byte.
    for i in 0..3 {
        run(c.path(), &setup, 2, Shard { index: i, count: 3 }, false);
    }
    merge(c.path(), |_| Ok(setup.scene.clone())).unwrap();
    let whole: Vec<_> = files(a.path());
    let merged: Vec<_> = files(c.path())
        .into_iter()
        .filter(|(n, _)| !n.starts_with("manifest.shard-") && !n.starts_with(".nmf.shard-"))
        .collect();
    assert_eq!(whole, merged);
    // A finished dataset is not overwritten.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let err = pool
        .install(|| generate(a.path(), &setup, &spec(), Shard::WHOLE, false, &|_| {}))
        .unwrap_err();
    assert!(err.to_string().contains("exists"));
    // A second writer into a directory in use is refused at once, whole or sharded.
    let d = tempfile::tempdir().unwrap();
    let held = nmf_core::io::lock_dir(d.path()).unwrap();
    for shard in [Shard::WHOLE, Shard { index: 1, count: 3 }] {
        let err = pool
            .install(|| generate(d.path(), &setup, &spec(), shard, false, &|_| {}))
            .unwrap_err();
        assert!(
            matches!(err, nmf_data::Error::Core(nmf_core::Error::Busy { .. })),
            "{err}"
        );
    }
    drop(held);
    assert!(std::fs::read_dir(d.path()).unwrap().all(|e| {
        e.unwrap()
            .file_name()
            .to_string_lossy()
            .starts_with(".nmf.")
    }));
}

#[test]
fn a_killed_run_resumes_to_the_same_dataset() {
    let setup = setup();
    let (full, cut) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let m = run(full.path(), &setup, 2, Shard::WHOLE, false);
    // The state a kill while writing chunk 2 leaves: chunks 0 and 1 recorded in the
    // progress file, chunk 2 half-written under its temporary name, no manifest.
    run(cut.path(), &setup, 2, Shard::WHOLE, false);
    let mut progress = read_manifest(&cut.path().join("manifest.json")).unwrap();
    std::fs::remove_file(cut.path().join("manifest.json")).unwrap();
    progress.chunks.retain(|c, _| *c < 2);
    progress.files.retain(|_, e| e.chunk < 2);
    for name in ["trajectories-00002.parquet", "collisions-00002.parquet"] {
        std::fs::remove_file(cut.path().join(name)).unwrap();
    }
    std::fs::write(
        cut.path().join("trajectories-00002.parquet.tmp"),
        b"PAR1 half",
    )
    .unwrap();
    std::fs::write(
        cut.path().join("progress.shard-0-of-1.json"),
        serde_json::to_string(&progress).unwrap(),
    )
    .unwrap();
    // Without --resume the run refuses; with it, it completes to the same bytes.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    assert!(
        pool.install(|| generate(cut.path(), &setup, &spec(), Shard::WHOLE, false, &|_| {}))
            .is_err()
    );
    let resumed = run(cut.path(), &setup, 1, Shard::WHOLE, true);
    assert_eq!(resumed, m);
    let clean: Vec<_> = files(cut.path())
        .into_iter()
        .filter(|(n, _)| !n.ends_with(".tmp"))
        .collect();
    assert_eq!(files(full.path()), clean);
    // Resuming with another specification is refused.
    let other = DatasetSpec { seed: 8, ..spec() };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let err = pool
        .install(|| generate(cut.path(), &setup, &other, Shard::WHOLE, true, &|_| {}))
        .unwrap_err();
    assert!(err.to_string().contains("another specification"));
}

#[test]
fn labels_are_the_path_length_of_the_stored_poses() {
    let setup = setup();
    let dir = tempfile::tempdir().unwrap();
    let m = run(dir.path(), &setup, 2, Shard::WHOLE, false);
    let mut checked = 0;
    let mut near_goal = vec![0u64; m.goals.len()];
    for name in m.files.keys().filter(|n| n.starts_with("trajectories-")) {
        let p = dir.path().join(name);
        let cols: Vec<Vec<f32>> = ["r11", "r21", "r31", "r12", "r22", "r32", "tx", "ty", "tz"]
            .iter()
            .map(|c| read_f32_column(&p, c).unwrap())
            .collect();
        let own = read_f32_column(&p, "trajectory_length").unwrap();
        let labels = read_f32_column(&p, "path_length").unwrap();
        let waypoint = read_i32_column(&p, "waypoint").unwrap();
        let id = read_i64_column(&p, "trajectory").unwrap();
        let goal = read_i32_column(&p, "goal").unwrap();
        let mut start = 0;
        for end in 1..=labels.len() {
            if end == labels.len() || waypoint[end] == 0 {
                let poses: Vec<_> = (start..end)
                    .map(|r| pose_from_vec9(&std::array::from_fn(|k| cols[k][r] as f64)).unwrap())
                    .collect();
                let recomputed = remaining_path_lengths(&poses);
                for (a, b) in recomputed.iter().zip(&own[start..end]) {
                    assert!((a - *b as f64).abs() < 2e-5, "{a} vs {b}");
                }
                assert_eq!(own[end - 1], 0.0);
                assert!(own[start] <= 1.0);
                // The roadmap label: never longer than the trajectory's own, and a
                // shortest path, so no longer than the next waypoint's plus the step.
                for r in start..end {
                    assert!(labels[r] <= own[r], "{} > {}", labels[r], own[r]);
                    assert!(labels[r] >= 0.0);
                }
                for r in start..end - 1 {
                    let step = nmf_core::step_length(&poses[r - start], &poses[r + 1 - start]);
                    assert!(labels[r] as f64 <= labels[r + 1] as f64 + step + 1e-5);
                }
                assert_eq!(labels[end - 1], 0.0);
                // A near-goal trajectory: from a pose drawn around its goal (σ 1 cm,
                // 0.1 rad), the goals taking turns.
                if id[start] as u64 >= spec().trajectories {
                    let turn = id[start] as u64 - spec().trajectories;
                    assert_eq!(goal[end - 1] as u64, turn % m.goals.len() as u64);
                    assert!(own[start] < 0.25, "{}", own[start]);
                    near_goal[goal[end - 1] as usize] += 1;
                }
                checked += 1;
                start = end;
            }
        }
    }
    assert_eq!(checked as u64, m.counts.accepted + m.counts.near_goal);
    // 4 near-goal trajectories a slot, every goal with its share of the 48.
    let per = nmf_data::NearGoalConfig::default().per_trajectory as u64;
    assert_eq!(m.counts.near_goal + m.counts.near_goal_failed, 12 * per);
    assert_eq!(near_goal.iter().sum::<u64>(), m.counts.near_goal);
    assert!(near_goal.iter().all(|&n| n >= 3), "{near_goal:?}");
    let rows = m.counts.waypoints + m.counts.near_goal_waypoints;
    let roadmap = m.roadmap.expect("the roadmap ran");
    assert_eq!(roadmap.waypoints, rows);
    assert!(roadmap.edges > 0 && roadmap.mean_after <= roadmap.mean_before);
    let info = inspect(dir.path(), 10).unwrap();
    assert!(info.corrupted.is_empty());
    assert_eq!(info.histogram.iter().sum::<u64>(), info.trajectory_rows);
    assert_eq!(info.trajectory_rows, rows);
    assert_eq!(info.collision_rows, m.counts.collision_samples);
    // The drawn labels are balanced; the near-goal trajectories' free starts come on top.
    assert!(
        m.counts.collision_positive * 3 >= m.counts.collision_samples - m.counts.near_goal,
        "collision labels are unbalanced: {:?}",
        m.counts
    );
    // Each accepted trajectory gives one of its last waypoints, free, as a label.
    let (mut approach, mut near_goal_free) = (0, 0);
    for name in m.files.keys().filter(|n| n.starts_with("collisions-")) {
        let p = dir.path().join(name);
        let source = read_i32_column(&p, "source").unwrap();
        let collides = nmf_data::files::read_bool_column(&p, "collides").unwrap();
        for (s, c) in source.iter().zip(&collides) {
            if *s == nmf_data::Source::Approach as i32 {
                assert!(!c, "a trajectory's own waypoint labelled colliding");
                approach += 1;
            }
            if *s == nmf_data::Source::NearGoal as i32 && !c {
                near_goal_free += 1;
            }
        }
    }
    assert_eq!(approach as u64, m.counts.accepted);
    // And each near-goal trajectory its start, free (densification checked it the same
    // way).
    assert_eq!(near_goal_free as u64, m.counts.near_goal);
}

#[test]
fn a_corrupted_file_is_reported() {
    let setup = setup();
    let dir = tempfile::tempdir().unwrap();
    run(dir.path(), &setup, 2, Shard::WHOLE, false);
    let victim = dir.path().join("collisions-00001.parquet");
    let mut bytes = std::fs::read(&victim).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    std::fs::write(&victim, bytes).unwrap();
    std::fs::remove_file(dir.path().join("trajectories-00002.parquet")).unwrap();
    let info = inspect(dir.path(), 10).unwrap();
    assert_eq!(
        info.corrupted,
        vec![
            "collisions-00001.parquet".to_string(),
            "trajectories-00002.parquet".to_string()
        ]
    );
}

/// `merge` checks every shard's files against its manifest before joining them (it
/// rewrites the trajectory files under fresh checksums, so it would otherwise launder a
/// corruption), and a shard manifest whose index is out of range is an error.
#[test]
fn merge_refuses_corrupted_shards() {
    let setup = setup();
    let dir = tempfile::tempdir().unwrap();
    for i in 0..2 {
        run(dir.path(), &setup, 2, Shard { index: i, count: 2 }, false);
    }
    let victim = dir.path().join("trajectories-00001.parquet");
    let good = std::fs::read(&victim).unwrap();
    let mut bytes = good.clone();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x01;
    std::fs::write(&victim, &bytes).unwrap();
    let err = merge(dir.path(), |_| Ok(setup.scene.clone()))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("do not match the manifest") && err.contains("trajectories-00001.parquet"),
        "{err}"
    );
    assert!(!dir.path().join("manifest.json").exists());
    std::fs::write(&victim, &good).unwrap();
    let shard = dir.path().join("manifest.shard-1-of-2.json");
    let text = std::fs::read_to_string(&shard).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&text).unwrap();
    m["shard"]["index"] = 5.into();
    std::fs::write(&shard, serde_json::to_string(&m).unwrap()).unwrap();
    let err = merge(dir.path(), |_| Ok(setup.scene.clone()))
        .unwrap_err()
        .to_string();
    assert!(err.contains("shard 5 of 2"), "{err}");
    std::fs::write(&shard, text).unwrap();
    merge(dir.path(), |_| Ok(setup.scene.clone())).unwrap();
    assert!(inspect(dir.path(), 10).unwrap().corrupted.is_empty());
}

/// `generate` validates its specification itself: a library caller with a zero spacing
/// or an infinite bound gets the command line's error naming the key, at once, instead
/// of a run that never ends or a manifest holding `null`.
#[test]
fn generate_validates_its_specification() {
    let setup = setup();
    let dir = tempfile::tempdir().unwrap();
    type Change = fn(&mut DatasetSpec);
    let cases: [(&str, Change); 6] = [
        ("planner.resolution", |s| s.planner.resolution = 0.0),
        ("densify.waypoint_spacing", |s| {
            s.densify.waypoint_spacing = 0.0
        }),
        ("roadmap.check_spacing", |s| s.roadmap.check_spacing = 0.0),
        ("roadmap.stride", |s| s.roadmap.stride = 0),
        ("dataset.bounds", |s| s.scene.bounds[1][2] = f64::INFINITY),
        ("near_goal.rotation_sigma", |s| {
            s.near_goal.rotation_sigma = f64::NAN
        }),
    ];
    for (key, change) in cases {
        let mut s = spec();
        change(&mut s);
        let err = generate(dir.path(), &setup, &s, Shard::WHOLE, false, &|_| {}).unwrap_err();
        assert!(
            matches!(err, nmf_data::Error::Config(ref e) if e.key == key),
            "{key}: {err}"
        );
        assert!(err.to_string().starts_with(&format!("{key} = ")), "{err}");
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    // The set-up checks its scene and IK settings too.
    let ik = IkOptions {
        position_tolerance: 0.0,
        ..IkOptions::default()
    };
    let e = Setup::new(
        Object::builtin("box_a").unwrap(),
        &SceneConfig::default(),
        Gripper::default(),
        &nmf_grasp::GraspConfig::default(),
        Robot::panda(),
        ik,
        &|_, _| true,
    )
    .err()
    .unwrap();
    assert!(e.to_string().starts_with("ik.position_tolerance = "), "{e}");
}

/// A small complete dataset, made once for the fuzz targets.
fn fuzz_dataset() -> &'static Path {
    static DIR: std::sync::OnceLock<tempfile::TempDir> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        run(dir.path(), &setup(), 2, Shard::WHOLE, false);
        dir
    })
    .path()
}

#[test]
fn reader_errors_keep_their_cause() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trajectories-00000.parquet");
    std::fs::write(&path, b"not parquet").unwrap();
    let e = nmf_data::files::row_count(&path).unwrap_err();
    assert!(matches!(e, nmf_data::Error::Parquet { .. }), "{e}");
    assert!(e.to_string().contains("trajectories-00000.parquet"), "{e}");
    assert!(std::error::Error::source(&e).is_some(), "{e}");
    let e = nmf_data::files::row_count(&dir.path().join("absent.parquet")).unwrap_err();
    assert!(matches!(e, nmf_data::Error::Io { .. }), "{e}");
}

/// Fuzz targets of the dataset readers: a mutated manifest or Parquet file is read
/// (manifest, `inspect`, `verify`, the column readers) to a clean error or a valid
/// result, never a panic or an abort.
mod fuzz {
    use super::*;
    use nmf_core::fuzz::{config, mutations};
    use nmf_data::files::{read_bool_column, row_count};
    use proptest::prelude::*;

    /// A copy of the fuzz dataset, for one target to overwrite a file of.
    fn copy() -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        for e in std::fs::read_dir(fuzz_dataset()).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), dir.path().join(e.file_name())).unwrap();
        }
        dir
    }

    fn valid(name: &str) -> Vec<u8> {
        std::fs::read(fuzz_dataset().join(name)).unwrap()
    }

    proptest! {
        #![proptest_config(config())]

        #[test]
        fn manifests(bytes in mutations(valid("manifest.json"))) {
            let dir = copy();
            let path = dir.path().join("manifest.json");
            std::fs::write(&path, &bytes).unwrap();
            if let Ok(m) = read_manifest(&path) {
                let _ = nmf_data::verify(dir.path(), &m);
            }
            let _ = inspect(dir.path(), 10);
        }

        #[test]
        fn trajectory_files(bytes in mutations(valid("trajectories-00000.parquet"))) {
            let dir = copy();
            let path = dir.path().join("trajectories-00000.parquet");
            std::fs::write(&path, &bytes).unwrap();
            let _ = row_count(&path);
            let _ = read_f32_column(&path, "path_length");
            let _ = read_i64_column(&path, "trajectory");
            let _ = read_i32_column(&path, "goal");
            let info = inspect(dir.path(), 10).unwrap();
            prop_assert!(bytes == valid("trajectories-00000.parquet")
                || info.corrupted == vec!["trajectories-00000.parquet".to_string()]);
        }

        #[test]
        fn collision_files(bytes in mutations(valid("collisions-00000.parquet"))) {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("collisions-00000.parquet");
            std::fs::write(&path, &bytes).unwrap();
            let _ = row_count(&path);
            let _ = read_bool_column(&path, "collides");
            let _ = read_i32_column(&path, "source");
        }
    }
}
