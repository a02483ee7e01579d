//! The `nmf` binary end to end: outputs, JSON documents, and clear non-zero exits (never
//! a panic) on bad input.

use assert_cmd::Command;
use std::path::Path;

fn nmf() -> Command {
    Command::cargo_bin("nmf").unwrap()
}

/// Runs `nmf args…` expecting failure; returns stderr, checked for a clean error.
fn fails(args: &[&str]) -> String {
    let out = nmf().args(args).output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{args:?} should fail with exit code 1"
    );
    let err = String::from_utf8(out.stderr).unwrap();
    // Warnings may come first; then the error, which may span lines.
    assert!(err.lines().any(|l| l.starts_with("error: ")), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(out.stdout.is_empty());
    err
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = nmf().arg("--json").args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON document")
}

#[test]
fn every_command_has_help() {
    for args in [
        vec!["--help"],
        vec!["config", "--help"],
        vec!["gripper", "--help"],
        vec!["objects", "--help"],
        vec!["objects", "list", "--help"],
        vec!["objects", "info", "--help"],
        vec!["objects", "sample", "--help"],
        vec!["eval", "reach", "--help"],
        vec!["eval", "grasp", "--help"],
        vec!["demo", "--help"],
        vec!["experiment", "--help"],
    ] {
        let out = nmf().args(&args).output().unwrap();
        assert!(out.status.success(), "{args:?}");
        assert!(String::from_utf8(out.stdout).unwrap().contains("Usage"));
    }
}

#[test]
fn config_prints_a_valid_documented_default() {
    let out = nmf().arg("config").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("# ") && text.contains("opening = 0.08"));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nmf.toml");
    std::fs::write(&path, &text).unwrap();
    let doc = json(&["config", "--check", path.to_str().unwrap()]);
    assert_eq!(doc["gripper"]["opening"], 0.08);
    assert_eq!(doc["object"]["cloud_points"], 1024);
}

#[test]
fn bad_configs_name_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let unknown = write("unknown.toml", "[sdf]\nresolutoin = 0.01\n");
    let e = fails(&["--config", &unknown, "objects", "list"]);
    assert!(
        e.contains("resolutoin") && e.contains("unknown.toml"),
        "{e}"
    );
    let range = write("range.toml", "[gripper]\nopening = 0.5\n");
    assert!(fails(&["config", "--check", &range]).contains("gripper.opening"));
    let missing = dir.path().join("missing.toml");
    assert!(
        fails(&["--config", missing.to_str().unwrap(), "objects", "list"]).contains("missing.toml")
    );
}

#[test]
fn gripper_export_rebuilds_the_model() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gripper.json");
    let doc = json(&["gripper", "--export", path.to_str().unwrap()]);
    assert_eq!(doc["opening"], 0.08);
    let model: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(model["keypoints"].as_array().unwrap().len(), 6);
    assert_eq!(model["tcp"][2][3], 0.1034);
    assert_eq!(model["boxes"].as_array().unwrap().len(), 3);
    assert_eq!(
        model["spheres"].as_array().unwrap().len(),
        doc["spheres"].as_u64().unwrap() as usize
    );
    let narrow = json(&["gripper", "--opening", "0.02"]);
    assert_eq!(narrow["opening"], 0.02);
    assert!(fails(&["gripper", "--opening", "0.2"]).contains("opening"));
}

#[test]
fn objects_list_and_info() {
    let doc = json(&["objects", "list"]);
    let names: Vec<&str> = doc["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["box_a", "box_b", "box_c", "box_d", "bowl"]);
    let info = json(&["objects", "info", "bowl"]);
    assert_eq!(info["watertight"], true);
    assert!(info["warnings"].as_array().unwrap().is_empty());
}

#[test]
fn objects_family_writes_disjoint_sets_the_grasp_stage_accepts() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, seed: &str| {
        let out = dir.path().join(name);
        let doc = json(&[
            "objects",
            "family",
            "--seed",
            seed,
            "--train",
            "6",
            "--held-out",
            "6",
            "--out",
            out.to_str().unwrap(),
        ]);
        (out, doc)
    };
    let (a, doc) = write("a", "2");
    let members = doc["members"].as_array().unwrap();
    assert_eq!(members.len(), 12);
    let mut names = std::collections::HashSet::new();
    for held_out in [false, true] {
        let set: Vec<_> = members
            .iter()
            .filter(|m| m["held_out"] == held_out)
            .collect();
        assert_eq!(set.len(), 6);
        let kinds: std::collections::HashSet<_> = set
            .iter()
            .map(|m| m["shape"]["kind"].as_str().unwrap())
            .collect();
        assert_eq!(kinds.len(), 6, "every kind in each set: {kinds:?}");
        for m in set {
            assert!(names.insert(m["name"].as_str().unwrap().to_string()));
            assert!(a.join(m["file"].as_str().unwrap()).exists());
        }
    }
    // The same seed writes the same bytes; an existing family stays as it was.
    let (b, _) = write("b", "2");
    for m in members {
        let f = m["file"].as_str().unwrap();
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap()
        );
    }
    let list = std::fs::read(a.join("family.json")).unwrap();
    let e = fails(&[
        "objects",
        "family",
        "--seed",
        "3",
        "--out",
        a.to_str().unwrap(),
    ]);
    assert!(e.contains("family.json") && e.contains("already"), "{e}");
    assert_eq!(std::fs::read(a.join("family.json")).unwrap(), list);
    let e = fails(&[
        "objects",
        "family",
        "--train",
        "0",
        "--held-out",
        "0",
        "--out",
        dir.path().join("c").to_str().unwrap(),
    ]);
    assert!(e.contains("out of range"), "{e}");
    // Each held-out kind has anchor grasps, each holding in physics (grasps.anchors_hold).
    let config = dir.path().join("g.toml");
    std::fs::write(
        &config,
        "[grasps]\nsamples = 400\nanchors = 2\nanchors_robust = 0\n",
    )
    .unwrap();
    for m in members.iter().filter(|m| m["held_out"] == true) {
        let f = a.join(m["file"].as_str().unwrap());
        let g = json(&[
            "--config",
            config.to_str().unwrap(),
            "grasps",
            f.to_str().unwrap(),
            "--out",
            dir.path().join("g.json").to_str().unwrap(),
        ]);
        assert!(g["anchors"].as_u64().unwrap() >= 1, "{}: {g}", m["name"]);
    }
}

#[test]
fn a_directory_of_objects_makes_a_dataset_each_and_one_model_of_them() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("tiny.toml");
    std::fs::write(&config, TINY_PIPELINE.to_string() + TINY_GRASP_TRIALS).unwrap();
    let c = config.to_str().unwrap();
    let fam = dir.path().join("fam");
    json(&[
        "objects",
        "family",
        "--seed",
        "4",
        "--train",
        "2",
        "--held-out",
        "1",
        "--kinds",
        "box",
        "--out",
        fam.to_str().unwrap(),
    ]);
    let (train_set, data) = (fam.join("train"), dir.path().join("data"));
    let generate = || {
        json(&[
            "--config",
            c,
            "generate",
            train_set.to_str().unwrap(),
            "--trajectories",
            "16",
            "--out",
            data.to_str().unwrap(),
        ])
    };
    let first = generate();
    assert_eq!(
        (first["objects"].as_u64(), first["generated"].as_u64()),
        (Some(2), Some(2))
    );
    let members = first["members"].as_array().unwrap();
    for m in members {
        assert!(m["accepted"].as_u64().unwrap() > 0, "{m}");
        let out = std::path::PathBuf::from(m["out"].as_str().unwrap());
        assert!(out.join("manifest.json").exists());
    }
    // A rerun keeps the finished datasets; another size into them is refused.
    let again = generate();
    assert_eq!(
        (again["generated"].as_u64(), again["kept"].as_u64()),
        (Some(0), Some(2))
    );
    let e = fails(&[
        "--config",
        c,
        "generate",
        train_set.to_str().unwrap(),
        "--trajectories",
        "17",
        "--out",
        data.to_str().unwrap(),
    ]);
    assert!(
        e.contains("holds a finished dataset of 16 trajectories"),
        "{e}"
    );
    // One model over the directory of datasets.
    let model = dir.path().join("model");
    let m = model.to_str().unwrap();
    let trained = json(&[
        "--config",
        c,
        "train",
        "--data",
        data.to_str().unwrap(),
        "--out",
        m,
        "--epochs",
        "1",
    ]);
    assert_eq!(trained["epochs"], 1);
    let desc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(model.join("model.json")).unwrap()).unwrap();
    assert_eq!(desc["datasets"].as_array().unwrap().len(), 2);
    // The held-out box: refused without --unseen, tried with it.
    let held_out = nmf_pipeline::generate::meshes_in(&fam.join("held-out")).unwrap();
    let h = held_out[0].to_str().unwrap();
    let trial = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec![
            "--config", c, "eval", "grasp", "--model", m, "--object", h, "--trials", "1", "--out",
        ];
        args.push(out.to_str().unwrap());
        args.extend_from_slice(extra);
        args.iter().map(|a| a.to_string()).collect::<Vec<_>>()
    };
    let refused = trial("g0", &[]);
    let refused: Vec<&str> = refused.iter().map(|a| a.as_str()).collect();
    assert!(fails(&refused).contains("--unseen"));
    let tried = trial("g1", &["--unseen"]);
    let tried: Vec<&str> = tried.iter().map(|a| a.as_str()).collect();
    let table = json(&tried);
    assert_eq!(table["table"][0]["learned"]["trials"], 1);
    // Without the oracle's trials: the learned cost's are the same ones.
    let alone = trial("g2", &["--unseen", "--no-oracle"]);
    let alone: Vec<&str> = alone.iter().map(|a| a.as_str()).collect();
    let alone_table = json(&alone);
    assert!(alone_table["table"][0]["oracle"].is_null());
    assert_eq!(
        alone_table["table"][0]["learned"],
        table["table"][0]["learned"]
    );
    let read_trials = |name: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(dir.path().join(name).join("trials.json")).unwrap())
            .unwrap()
    };
    let (all, learned) = (read_trials("g1"), read_trials("g2"));
    assert_eq!(learned.as_array().unwrap().len(), 1);
    assert_eq!(all[1], learned[0]);
    let both = trial("g3", &["--oracle", "--no-oracle"]);
    let both: Vec<&str> = both.iter().map(|a| a.as_str()).collect();
    assert!(fails(&both).contains("--no-oracle"));
    // A directory without meshes is a clear error.
    let e = fails(&[
        "generate",
        dir.path().to_str().unwrap(),
        "--out",
        dir.path().join("none").to_str().unwrap(),
    ]);
    assert!(e.contains("no .obj, .stl or .dae mesh"), "{e}");
}

#[test]
fn sample_is_deterministic_and_atomic() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, seed: &str, format: &str| {
        let p = dir.path().join(name);
        let args = [
            "objects", "sample", "box_b", "--points", "256", "--seed", seed, "--format", format,
            "--out",
        ];
        nmf().args(args).arg(&p).assert().success();
        std::fs::read(&p).unwrap()
    };
    let a = run("a.ply", "7", "binary");
    assert_eq!(a, run("b.ply", "7", "binary"));
    assert_ne!(a, run("c.ply", "8", "binary"));
    let ascii = String::from_utf8(run("d.ply", "7", "ascii")).unwrap();
    assert_eq!(ascii.lines().count(), 11 + 256);
    // Nothing but the finished files is left behind.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 4);
    let doc = json(&[
        "objects",
        "sample",
        "bowl",
        "--points",
        "10",
        "--out",
        dir.path().join("e.ply").to_str().unwrap(),
    ]);
    assert_eq!(doc["points"], 10);
    // The depth camera's view of the bowl on the table: its own points, the same for a
    // seed; a camera that sees nothing is an error.
    let view = |name: &str, seed: &str| {
        let p = dir.path().join(name);
        let doc = json(&[
            "objects",
            "sample",
            "bowl",
            "--camera",
            "--seed",
            seed,
            "--out",
            p.to_str().unwrap(),
        ]);
        (doc["points"].as_u64().unwrap(), std::fs::read(&p).unwrap())
    };
    let (n, v1) = view("v1.ply", "3");
    assert!(n > 1024, "{n} points in view");
    assert_eq!(v1, view("v2.ply", "3").1);
    assert_ne!(v1, view("v3.ply", "4").1);
    let blind = dir.path().join("blind.toml");
    std::fs::write(&blind, "[camera]\neye = [30.0, 0.0, 0.5]\n").unwrap();
    let e = fails(&[
        "--config",
        blind.to_str().unwrap(),
        "objects",
        "sample",
        "bowl",
        "--camera",
        "--out",
        dir.path().join("v4.ply").to_str().unwrap(),
    ]);
    assert!(e.contains("sees none of bowl"), "{e}");
    // An unwritable destination is an error, not a partial file.
    let bad = Path::new("/nonexistent-dir/cloud.ply").to_str().unwrap();
    assert!(fails(&["objects", "sample", "bowl", "--out", bad]).contains("nonexistent-dir"));
    assert!(
        fails(&["objects", "sample", "bowl", "--points", "0", "--out", bad]).contains("points")
    );
    // Sizes that would abort on their allocation are errors naming the flag.
    let ok_dir = dir.path().join("big.ply");
    let big = ok_dir.to_str().unwrap();
    // A negative count names its flag; a usage error exits 1 like every other error.
    let e = fails(&["generate", "box_a", "--trajectories", "-1", "--out", big]);
    assert!(e.contains("'--trajectories"), "{e}");
    assert!(fails(&["objects", "smaple"]).contains("smaple"));
    let e = fails(&[
        "eval", "reach", "--oracle", "--object", "box_a", "--steps", "0", "--out", big,
    ]);
    assert!(e.contains("--steps = 0"), "{e}");
    let e = fails(&[
        "objects",
        "sample",
        "bowl",
        "--points",
        "2000000000",
        "--out",
        big,
    ]);
    assert!(e.contains("--points") && e.contains("out of range"), "{e}");
    assert!(!ok_dir.exists());
    let e = fails(&[
        "dataset",
        "info",
        dir.path().to_str().unwrap(),
        "--bins",
        "100000000000",
    ]);
    assert!(e.contains("--bins") && e.contains("out of range"), "{e}");
}

#[test]
fn bad_meshes_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str, bytes: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p.to_str().unwrap().to_string()
    };
    let malformed = path("broken.obj", b"v 0 0 0\nv 1 0 zero\nf 1 2 3\n");
    assert!(fails(&["objects", "info", &malformed]).contains("broken.obj: malformed OBJ"));
    let empty = path("empty.stl", b"");
    assert!(fails(&["objects", "info", &empty]).contains("empty.stl"));
    let missing = dir.path().join("nothere.stl");
    let e = fails(&[
        "objects",
        "sample",
        missing.to_str().unwrap(),
        "--out",
        "x.ply",
    ]);
    assert!(e.contains("nothere.stl"), "{e}");
    assert!(fails(&["objects", "info", "teapot"]).contains("built-ins"));
    // Open meshes load with a warning on stderr.
    let open = path(
        "open.obj",
        b"v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\n",
    );
    let out = nmf().args(["objects", "info", &open]).output().unwrap();
    assert!(out.status.success());
    assert!(
        String::from_utf8(out.stderr)
            .unwrap()
            .contains("not watertight")
    );
}

#[test]
fn robot_fk_and_ik() {
    // The Panda's ready pose puts the TCP at (0.30689, 0, 0.48688) (see nmf-robot's tests).
    let fk = json(&[
        "robot",
        "fk",
        "--q",
        "0,-0.7853981633974483,0,-2.356194490192345,0,1.5707963267948966,0.7853981633974483",
    ]);
    let p = &fk["tcp"]["position"];
    assert!(
        (p[0].as_f64().unwrap() - 0.30689).abs() < 1e-5
            && (p[2].as_f64().unwrap() - 0.48688).abs() < 1e-5
    );
    assert_eq!(fk["tcp"]["quaternion"].as_array().unwrap().len(), 4);
    assert_eq!(fk["tcp"]["matrix"][3][3], 1.0);
    // IK to a pose in front of the robot, gripper pointing down.
    let ik = json(&["robot", "ik", "--pose", "0.45,0.1,0.25,0,1,0,0"]);
    assert_eq!(ik["success"], true);
    assert!(ik["position_error"].as_f64().unwrap() <= 1e-3);
    assert_eq!(ik["q"].as_array().unwrap().len(), 7);
    // Unreachable: an explicit failure with status 3 and the best attempt.
    let out = nmf()
        .args(["--json", "robot", "ik", "--pose", "3,0,0,1,0,0,0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(doc["success"], false);
    // Bad input.
    assert!(fails(&["robot", "fk", "--q", "1,2"]).contains("7 joints"));
    assert!(fails(&["robot", "ik", "--pose", "1,2,3"]).contains("7 numbers"));
    assert!(fails(&["robot", "ik", "--pose", "0.4,0,0.3,0,0,0,0"]).contains("quaternion"));
}

#[test]
fn robot_info_and_bad_urdfs() {
    let info = json(&["robot", "info"]);
    assert_eq!(info["dof"], 7);
    assert_eq!(info["tip"], "nmf_tcp");
    assert_eq!(info["joints"][3]["upper"], -0.0698);
    assert_eq!(info["joints"][1]["jerk"], 3750.0);
    assert!(info["spheres"].as_u64().unwrap() > 44);
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let planar = write(
        "planar.urdf",
        r#"<robot name="planar"><link name="a"/><link name="b"/>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.3 0 0"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>"#,
    );
    let small = json(&["robot", "info", &planar]);
    assert_eq!(small["dof"], 1);
    let fk = json(&["robot", "fk", "--urdf", &planar, "--q", "0.5"]);
    assert!((fk["tcp"]["position"][0].as_f64().unwrap() - 0.3).abs() < 1e-12);
    // The Franka hand mounted on its tip: the TCP moves 0.1034 m along the hand's z.
    let mounted = write(
        "mounted.toml",
        &format!(
            "[robot]\nurdf = {planar:?}\ngripper_mount = [0, 0, 0, 1, 0, 0, 0]\nacceleration_limits = [5.0]\njerk_limits = [100.0]\n"
        ),
    );
    let info = json(&["--config", &mounted, "robot", "info"]);
    assert_eq!(info["tip"], "nmf_tcp");
    let fk = json(&["--config", &mounted, "robot", "fk", "--q", "0"]);
    let z = fk["tcp"]["position"][2].as_f64().unwrap();
    assert!(
        (z - nmf_core::Gripper::tcp().translation.vector.z).abs() < 1e-12,
        "{z}"
    );
    let bad = write("bad-mount.toml", "[robot]\ngripper_mount = [0, 0, 0]\n");
    assert!(fails(&["--config", &bad, "robot", "info"]).contains("robot.gripper_mount"));
    // A package:// mesh found through [robot] packages (the package is not above the URDF).
    let package = dir.path().join("elsewhere").join("arm_description");
    std::fs::create_dir_all(package.join("meshes")).unwrap();
    let cube = nmf_core::Object::builtin("box_a").unwrap();
    let mut stl = String::from("solid cube\n");
    for t in cube.triangles() {
        stl += "facet normal 0 0 0\nouter loop\n";
        for &i in t {
            let v = cube.vertices()[i as usize];
            stl += &format!("vertex {} {} {}\n", v.x, v.y, v.z);
        }
        stl += "endloop\nendfacet\n";
    }
    std::fs::write(package.join("meshes/link.stl"), stl + "endsolid cube\n").unwrap();
    let meshed = write(
        "meshed.urdf",
        r#"<robot name="meshed"><link name="a"/><link name="b"><collision><geometry>
        <mesh filename="package://arm_description/meshes/link.stl"/></geometry></collision></link>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.3 0 0"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>"#,
    );
    let err = fails(&["robot", "info", &meshed]);
    assert!(err.contains("arm_description"), "{err}");
    let found = write(
        "packages.toml",
        &format!(
            "[robot]\npackages = [{:?}]\n",
            dir.path().join("elsewhere").to_str().unwrap()
        ),
    );
    let info = json(&["--config", &found, "robot", "info", &meshed]);
    assert!(
        info["links"][1]["spheres"].as_array().unwrap().len() > 1,
        "{info}"
    );
    let broken = write("broken.urdf", "<robot name=\"x\"><link");
    let err = fails(&["robot", "info", &broken]);
    assert!(err.contains("broken.urdf: malformed URDF"), "{err}");
    // The parser's error is kept as the cause and said once.
    let cause = err.rsplit("malformed URDF: ").next().unwrap().trim();
    assert!(
        !cause.is_empty() && err.matches(cause).count() == 1,
        "{err}"
    );
    let missing = write(
        "missing.urdf",
        r#"<robot name="x"><link name="a"/><joint name="j" type="fixed"><parent link="a"/><child link="zz"/></joint></robot>"#,
    );
    assert!(fails(&["robot", "info", &missing]).contains("missing link"));
    assert!(fails(&["robot", "info", "/no/such.urdf"]).contains("/no/such.urdf"));
}

#[test]
fn grasps_writes_grasps_and_goals() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("grasps.json");
    let p = path.to_str().unwrap();
    let summary = json(&[
        "grasps",
        "box_a",
        "--anchors",
        "4",
        "--seed",
        "3",
        "--out",
        p,
    ]);
    assert_eq!(summary["goals"], 8);
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(doc["object"]["name"], "box_a");
    assert_eq!(doc["stable_pose"]["index"], 0);
    let grasps = doc["grasps"].as_array().unwrap();
    assert_eq!(grasps.len() as u64, summary["grasps"].as_u64().unwrap());
    let g = &grasps[0];
    assert_eq!(g["pose"].as_array().unwrap().len(), 4);
    assert!(g["width"].as_f64().unwrap() < 0.08 && g["score"].as_f64().is_some());
    assert!(g["physics"].is_null());
    let goals = doc["goals"].as_array().unwrap();
    assert_eq!(goals[0]["kind"], "anchor");
    assert_eq!(goals[1]["kind"], "flipped");
    assert_eq!(goals[1]["anchor"], 0);
    // Same seed, same bytes.
    let again = dir.path().join("again.json");
    nmf()
        .args(["grasps", "box_a", "--anchors", "4", "--seed", "3", "--out"])
        .arg(&again)
        .assert()
        .success();
    assert_eq!(
        std::fs::read(&path).unwrap(),
        std::fs::read(&again).unwrap()
    );
    // Errors: no such stable pose; an object too wide for the gripper.
    assert!(fails(&["grasps", "bowl", "--stable-pose", "9", "--out", p]).contains("stable pose 9"));
    let mut cube = String::new();
    for i in 0..8 {
        let c = |b: i32| if i & b != 0 { 0.06 } else { -0.06 };
        cube += &format!("v {} {} {}\n", c(1), c(2), c(4));
    }
    cube += "f 1 5 7 3\nf 2 4 8 6\nf 1 2 6 5\nf 3 7 8 4\nf 1 3 4 2\nf 5 6 8 7\n";
    let wide = dir.path().join("wide.obj");
    std::fs::write(&wide, cube).unwrap();
    let e = fails(&["grasps", wide.to_str().unwrap(), "--out", p]);
    assert!(e.contains("no grasp fits") && e.contains("wide.obj"), "{e}");
    // Physics validation: every grasp gets a verdict and a trial, the outcome counts add
    // up; most box_a grasps hold, but not every grasp of the long box_b: near its ends
    // the slab pivots in the pads.
    let config = dir.path().join("few.toml");
    std::fs::write(&config, "[grasps]\nsamples = 100\n").unwrap();
    let checked = dir.path().join("checked.json");
    let check = |object: &str| {
        let summary = json(&[
            "--config",
            config.to_str().unwrap(),
            "grasps",
            object,
            "--physics",
            "--out",
            checked.to_str().unwrap(),
        ]);
        let doc: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&checked).unwrap()).unwrap();
        let grasps = doc["grasps"].as_array().unwrap().clone();
        assert!(grasps.iter().all(|g| g["physics"].is_boolean()));
        let held = grasps.iter().filter(|g| g["physics"] == true).count();
        assert_eq!(summary["physics_held"], held);
        let trials = doc["physics_trials"].as_array().unwrap();
        assert_eq!(trials.len(), grasps.len());
        let outcomes = summary["physics_outcomes"].as_object().unwrap();
        let total: u64 = outcomes.values().map(|v| v.as_u64().unwrap()).sum();
        assert_eq!(total as usize, grasps.len());
        assert_eq!(outcomes["held"], held);
        (held, grasps.len(), outcomes.clone())
    };
    let (held, n, _) = check("box_a");
    assert!(held * 10 >= n * 8, "box_a: {held} of {n}");
    let (held, n, outcomes) = check("box_b");
    assert!(held < n, "box_b: {held} of {n}");
    let pivoted = outcomes["dropped"].as_u64().unwrap() + outcomes["slipped"].as_u64().unwrap();
    assert!(pivoted > 0, "box_b: {outcomes:?}");
    // The anchors are picked among the grasps that hold (grasps.anchors_hold, default).
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&checked).unwrap()).unwrap();
    let goals = doc["goals"].as_array().unwrap();
    assert!(!goals.is_empty());
    for goal in goals {
        let grasp = goal["grasp"].as_u64().unwrap() as usize;
        assert_eq!(doc["grasps"][grasp]["physics"], true, "{goal}");
    }
}

#[test]
fn generate_and_inspect_a_small_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("small.toml");
    std::fs::write(
        &config,
        "[grasps]\nsamples = 200\nanchors = 4\n[dataset]\nchunk = 3\n[collision_labels]\nper_trajectory = 4\n",
    )
    .unwrap();
    let out = dir.path().join("data");
    let (c, o) = (config.to_str().unwrap(), out.to_str().unwrap());
    let summary = json(&[
        "--config",
        c,
        "generate",
        "box_d",
        "--trajectories",
        "6",
        "--threads",
        "1",
        "--out",
        o,
    ]);
    assert_eq!(summary["counts"]["slots"], 6);
    assert!(summary["counts"]["accepted"].as_u64().unwrap() >= 3);
    let info = json(&["dataset", "info", o]);
    assert!(info["corrupted"].as_array().unwrap().is_empty());
    let counts = &summary["counts"];
    let rows =
        counts["waypoints"].as_u64().unwrap() + counts["near_goal_waypoints"].as_u64().unwrap();
    assert_eq!(info["trajectory_rows"].as_u64().unwrap(), rows);
    assert!(counts["near_goal"].as_u64().unwrap() > 0);
    // Running again into the finished dataset is refused; nothing is overwritten.
    assert!(
        fails(&[
            "--config",
            c,
            "generate",
            "box_d",
            "--trajectories",
            "6",
            "--out",
            o
        ])
        .contains("exists")
    );
    // Corrupt a file: `dataset info` names it and exits non-zero.
    let victim = out.join("trajectories-00001.parquet");
    let mut bytes = std::fs::read(&victim).unwrap();
    bytes[10] ^= 1;
    std::fs::write(&victim, bytes).unwrap();
    let r = nmf().args(["dataset", "info", o]).output().unwrap();
    assert_eq!(r.status.code(), Some(1));
    assert!(
        String::from_utf8(r.stdout)
            .unwrap()
            .contains("trajectories-00001.parquet")
    );
    // Bad input.
    assert!(fails(&["generate", "box_d", "--shard", "3/2", "--out", o]).contains("--shard"));
    assert!(fails(&["dataset", "info", dir.path().to_str().unwrap()]).contains("no manifest.json"));
}

/// The smallest configuration the whole pipeline runs on: a few grasps, a tiny network,
/// a few training samples. Tests add their own sections after it.
const TINY_PIPELINE: &str = "[grasps]\nsamples = 200\nanchors = 4\n[collision_labels]\nper_trajectory = 8\n\
     [model]\npoints = 64\nk = 8\nedge_channels = [8, 8]\nfeature = 16\nlayers = 3\nhidden = 16\n\
     [train]\nclouds_per_step = 1\nposes_per_cloud = 64\nsamples_per_epoch = 256\nvalidation_fraction = 0.25\n";

/// Grasp trials shortened to a fraction of a simulated second.
const TINY_GRASP_TRIALS: &str = "[trial]\nsamples = 40\niterations = 2\nelites = 4\nreach_seconds = 0.6\n\
     [physics]\nclose_seconds = 0.3\nlift_seconds = 0.3\nhold_seconds = 0.2\n";

#[test]
fn train_and_query_a_tiny_model() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("tiny.toml");
    std::fs::write(&config, TINY_PIPELINE).unwrap();
    let (data, model) = (dir.path().join("data"), dir.path().join("model"));
    let (c, d, m) = (
        config.to_str().unwrap(),
        data.to_str().unwrap(),
        model.to_str().unwrap(),
    );
    json(&[
        "--config",
        c,
        "generate",
        "box_a",
        "--trajectories",
        "16",
        "--out",
        d,
    ]);
    let trained = json(&[
        "--config", c, "train", "--data", d, "--out", m, "--epochs", "2",
    ]);
    assert_eq!(trained["epochs"], 2);
    assert!(
        trained["metrics"]["val_path_l1"]
            .as_f64()
            .unwrap()
            .is_finite()
    );
    let q = json(&[
        "query",
        "--model",
        m,
        "--pose",
        "0,0,0.1,0,1,0,0",
        "--pose",
        "0.3,0,0.2,1,0,0,0",
    ]);
    let preds = q["predictions"].as_array().unwrap();
    assert_eq!(preds.len(), 2);
    for p in preds {
        assert!(p["path_length"].as_f64().unwrap() >= 0.0);
        let c = p["collision_probability"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&c));
        assert!(p["in_training_region"].is_boolean());
    }
    // Just above the object, where the tiny dataset's trajectories end, is inside.
    assert_eq!(preds[0]["in_training_region"], true);
    // Far outside the workspace: answered, and said to be outside; past float32: an error.
    let far = json(&["query", "--model", m, "--pose=1e3,0,0,1,0,0,0"]);
    assert_eq!(far["predictions"][0]["in_training_region"], false);
    assert!(fails(&["query", "--model", m, "--pose=1e300,0,0,1,0,0,0"]).contains("overflows"));
    // Reaching episodes with the tiny model and with the oracle: same seed, same bytes.
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec![
            "--config",
            c,
            "eval",
            "reach",
            "--episodes",
            "1",
            "--steps",
            "30",
            "--seed",
            "2",
            "--out",
        ];
        args.push(out.to_str().unwrap());
        args.extend_from_slice(extra);
        let doc = json(&args);
        (out, doc)
    };
    let (r1, doc) = run("reach1", &["--model", m, "--mode", "dynamic"]);
    assert_eq!(doc["episodes"], 1);
    assert!(
        doc["final_translation_error"]["mean"]
            .as_f64()
            .unwrap()
            .is_finite()
    );
    let (r2, _) = run("reach2", &["--model", m, "--mode", "dynamic"]);
    // A directory another run is writing into is refused at once.
    let busy = dir.path().join("busy");
    let _held = nmf_core::io::lock_dir(&busy).unwrap();
    let e = fails(&[
        "--config",
        c,
        "eval",
        "reach",
        "--model",
        m,
        "--episodes",
        "1",
        "--steps",
        "5",
        "--out",
        busy.to_str().unwrap(),
    ]);
    assert!(
        e.contains("another run is writing into this directory"),
        "{e}"
    );
    for f in ["steps.csv", "summary.json", "episodes.json"] {
        assert_eq!(
            std::fs::read(r1.join(f)).unwrap(),
            std::fs::read(r2.join(f)).unwrap(),
            "{f}"
        );
    }
    let steps = std::fs::read_to_string(r1.join("steps.csv")).unwrap();
    assert_eq!(steps.lines().count(), 31);
    assert!(
        std::fs::read(r1.join("curves.png"))
            .unwrap()
            .starts_with(b"\x89PNG")
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(r1.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["controller"], "learned");
    assert_eq!(summary["mode"], "dynamic");
    assert_eq!(
        summary["summary"]["translation_error"]["mean"]
            .as_array()
            .unwrap()
            .len(),
        30
    );
    let (_, oracle) = run("oracle", &["--oracle", "--object", "box_a"]);
    assert_eq!(oracle["limit_violation_steps"], 0);
    // The learned cost from the depth camera's view: its own bytes, the camera recorded;
    // a camera that cannot see the object is a clear error.
    let (v1, _) = run("view1", &["--model", m, "--cloud", "camera"]);
    let (v2, _) = run("view2", &["--model", m, "--cloud", "camera"]);
    let (s1, _) = run("surface1", &["--model", m]);
    let bytes = |d: &std::path::Path| std::fs::read(d.join("steps.csv")).unwrap();
    assert_eq!(bytes(&v1), bytes(&v2));
    assert_ne!(bytes(&v1), bytes(&s1));
    let viewed: serde_json::Value =
        serde_json::from_slice(&std::fs::read(v1.join("summary.json")).unwrap()).unwrap();
    assert_eq!(viewed["cloud"], "camera");
    assert_eq!(viewed["camera"]["eye"].as_array().unwrap().len(), 3);
    let blind = dir.path().join("blind.toml");
    std::fs::write(
        &blind,
        std::fs::read_to_string(&config).unwrap() + "\n[camera]\neye = [30.0, 0.0, 0.5]\n",
    )
    .unwrap();
    let e = fails(&[
        "--config",
        blind.to_str().unwrap(),
        "eval",
        "reach",
        "--model",
        m,
        "--cloud",
        "camera",
        "--episodes",
        "1",
        "--out",
        dir.path().join("blind").to_str().unwrap(),
    ]);
    assert!(
        e.contains("the camera at") && e.contains("sees 0 points"),
        "{e}"
    );
    // A finished run is not overwritten; the oracle needs an object or a model.
    assert!(
        fails(&["eval", "reach", "--model", m, "--out", r1.to_str().unwrap()])
            .contains("finished run")
    );
    let none = dir.path().join("none");
    let none = none.to_str().unwrap();
    assert!(fails(&["eval", "reach", "--oracle", "--out", none]).contains("--object"));
    #[cfg(not(feature = "rerun"))]
    assert!(
        fails(&[
            "eval", "reach", "--oracle", "--object", "box_a", "--record", "--out", none
        ])
        .contains("--features rerun")
    );
    assert!(fails(&["eval", "reach", "--model", d, "--out", none]).contains("model.json"));
    // Grasp trials, learned and oracle, shortened: both rows, same bytes for one seed.
    let short = dir.path().join("short.toml");
    std::fs::write(
        &short,
        std::fs::read_to_string(&config).unwrap() + TINY_GRASP_TRIALS,
    )
    .unwrap();
    let grasp = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec![
            "--config",
            short.to_str().unwrap(),
            "eval",
            "grasp",
            "--trials",
            "2",
            "--seed",
            "4",
            "--out",
        ];
        args.push(out.to_str().unwrap());
        args.extend_from_slice(extra);
        (json(&args), out)
    };
    let (table, g1) = grasp("grasp1", &["--model", m]);
    let row = &table["table"][0];
    assert_eq!(row["object"], "box_a");
    assert_eq!(row["oracle"]["trials"], 2);
    assert_eq!(row["learned"]["trials"], 2);
    let (_, g2) = grasp("grasp2", &["--model", m]);
    for f in ["trials.json", "table.md", "table.json"] {
        assert_eq!(
            std::fs::read(g1.join(f)).unwrap(),
            std::fs::read(g2.join(f)).unwrap(),
            "{f}"
        );
    }
    let md = std::fs::read_to_string(g1.join("table.md")).unwrap();
    assert!(
        md.starts_with("| object | oracle (95 % interval) | learned (95 % interval) |")
            && md.contains("| box_a | learned |"),
        "{md}"
    );
    // Each trial records the pose reached, its physics and its perturbations.
    let trials: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(g1.join("trials.json")).unwrap()).unwrap();
    let t = &trials[0]["trial"];
    assert_eq!(t["reached"].as_array().unwrap().len(), 4);
    assert!(t["physics"]["outcome"].is_string());
    assert_eq!(t["perturbations"].as_array().unwrap().len(), 6);
    let s = &row["learned"];
    let counted: u64 = ["held", "knocked", "missed", "dropped", "slipped"]
        .iter()
        .map(|k| s[k].as_u64().unwrap())
        .sum();
    assert_eq!(counted, 2);
    let [lo, hi] =
        [&s["success_interval"][0], &s["success_interval"][1]].map(|v| v.as_f64().unwrap());
    assert!(0.0 <= lo && lo <= s["success_rate"].as_f64().unwrap() && hi <= 1.0);
    let (viewed, _) = grasp("grasp-camera", &["--model", m, "--cloud", "camera"]);
    assert_eq!(viewed["cloud"], "camera");
    assert_eq!(viewed["table"][0]["learned"]["trials"], 2);
    let (oracle_only, _) = grasp("grasp3", &["--oracle", "--object", "box_a"]);
    assert!(oracle_only["table"][0]["learned"].is_null());
    let g1 = g1.to_str().unwrap();
    assert!(fails(&["eval", "grasp", "--model", m, "--out", g1]).contains("finished run"));
    assert!(
        fails(&[
            "eval", "grasp", "--model", m, "--object", "box_b", "--out", none
        ])
        .contains("no --model was trained on box_b")
    );
    assert!(fails(&["eval", "grasp", "--out", none]).contains("--model"));
    // Bad input: no model, a corrupted one, a malformed pose, training over a model.
    assert!(fails(&["query", "--model", d, "--pose", "0,0,0,1,0,0,0"]).contains("model.json"));
    assert!(fails(&["query", "--model", m, "--pose", "0,0,0,0,0,0,0"]).contains("quaternion"));
    assert!(
        fails(&[
            "--config", c, "train", "--data", d, "--out", m, "--epochs", "1"
        ])
        .contains("--resume")
    );
    let w = model.join("model.safetensors");
    let bytes = std::fs::read(&w).unwrap();
    std::fs::write(&w, &bytes[..100]).unwrap();
    assert!(
        fails(&["query", "--model", m, "--pose", "0,0,0,1,0,0,0"]).contains("model.safetensors")
    );
}

#[test]
fn demo_runs_the_pipeline_and_writes_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("tiny.toml");
    std::fs::write(&config, format!("{TINY_PIPELINE}{TINY_GRASP_TRIALS}")).unwrap();
    let out = dir.path().join("demo");
    let args = [
        "--config",
        config.to_str().unwrap(),
        "demo",
        "--out",
        out.to_str().unwrap(),
        "--trajectories",
        "16",
        "--epochs",
        "1",
        "--episodes",
        "1",
        "--steps",
        "10",
        "--trials",
        "1",
    ];
    let doc = json(&args);
    assert!(doc["report"].as_str().unwrap().ends_with("report.md"));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for section in [
        "## Dataset",
        "## Training",
        "## Reaching",
        "## Grasp success",
        "## Cost map",
        "## Configuration",
    ] {
        assert!(md.contains(section), "{section} missing");
    }
    for png in [
        "training.png",
        "reach-static.png",
        "reach-dynamic.png",
        "costmap.png",
    ] {
        assert!(md.contains(png), "{png}");
        assert!(
            std::fs::read(out.join(png))
                .unwrap()
                .starts_with(b"\x89PNG")
        );
    }
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert_eq!(html.matches("data:image/png;base64,").count(), 4);
    // A second run keeps the finished stages and writes the report again.
    let before = std::fs::read(out.join("grasp/trials.json")).unwrap();
    let again = nmf().args(args).output().unwrap();
    assert!(again.status.success());
    let log = String::from_utf8(again.stderr).unwrap();
    assert!(log.contains("done earlier, kept"), "{log}");
    assert_eq!(
        std::fs::read(out.join("grasp/trials.json")).unwrap(),
        before
    );
    // A garbage grasps.json is not a finished stage: it is made again. A corrupted
    // dataset is an error, not regenerated over.
    std::fs::write(out.join("grasps.json"), b"garbage").unwrap();
    let again = nmf().args(args).output().unwrap();
    assert!(again.status.success());
    let log = String::from_utf8(again.stderr).unwrap();
    assert!(log.contains("not a complete result"), "{log}");
    let grasps = std::fs::read(out.join("grasps.json")).unwrap();
    serde_json::from_slice::<serde_json::Value>(&grasps).unwrap();
    let victim = out.join("data/collisions-00000.parquet");
    let mut bytes = std::fs::read(&victim).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 1;
    std::fs::write(&victim, bytes).unwrap();
    let e = fails(&args);
    assert!(
        e.contains("do not match the manifest") && e.contains("to generate it again"),
        "{e}"
    );
}

#[test]
fn experiments_share_runs_and_write_their_tables() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("tiny.toml");
    std::fs::write(
        &config,
        format!(
            "{TINY_PIPELINE}epochs = 1\n[reach]\nsteps = 10\n[experiment]\ntrajectories = 24\nepisodes = 1\nfractions = [0.5, 1.0]\nanchors = [4]\n",
        ),
    )
    .unwrap();
    let out = dir.path().join("exp");
    let run = |name: &str| {
        json(&[
            "--config",
            config.to_str().unwrap(),
            "experiment",
            name,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let doc = run("fraction");
    assert!(
        doc["report"]
            .as_str()
            .unwrap()
            .ends_with("fraction/report.md")
    );
    let table: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("fraction/table.json")).unwrap()).unwrap();
    let rows = table["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3, "two variants and the oracle");
    let waypoints = |r: &serde_json::Value| r["dataset"]["training_waypoints"].as_u64().unwrap();
    assert!(waypoints(&rows[0]) < waypoints(&rows[1]));
    // Both fractions train on the one dataset; every run reports both settings.
    let data = out.join("runs/box_a/anchors-4_rrt-connect");
    assert!(data.join("data/manifest.json").exists());
    assert!(data.join("fraction-0.5000/model/model.json").exists());
    for r in rows {
        assert_eq!(r["reach"].as_array().unwrap().len(), 2);
    }
    let md = std::fs::read_to_string(out.join("fraction/report.md")).unwrap();
    for png in ["reach-static.png", "reach-dynamic.png"] {
        assert!(md.contains(png));
        assert!(
            std::fs::read(out.join("fraction").join(png))
                .unwrap()
                .starts_with(b"\x89PNG")
        );
    }
    // The anchors experiment's one variant is the fraction experiment's 100 %: its
    // model is reused, not trained again.
    let model = data.join("fraction-1.0000/model/model.json");
    let before = std::fs::read(&model).unwrap();
    let anchors = run("anchors");
    assert!(
        anchors["table"]
            .as_str()
            .unwrap()
            .ends_with("anchors/table.json")
    );
    assert_eq!(std::fs::read(&model).unwrap(), before);
    // Runs of one base configuration only: another seed is refused.
    let err = fails(&[
        "--config",
        config.to_str().unwrap(),
        "experiment",
        "planner",
        "--out",
        out.to_str().unwrap(),
        "--seed",
        "9",
    ]);
    assert!(err.contains("another configuration"), "{err}");
}
