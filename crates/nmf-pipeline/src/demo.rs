//! `nmf demo`: the whole pipeline on one object — grasps, a dataset, both fields, static
//! and moving-object reaching (learned and oracle), grasp trials, a cost map — and a
//! report (`report.md`, and `report.html` with the pictures inlined).
//!
//! Each stage is the library's stage function (the CLI command a user would type) with
//! the same configuration. A stage whose output is complete is skipped, and generation
//! and training resume, so an interrupted demo continues where it stopped.

use std::path::{Path, PathBuf};
use std::time::Instant;

use nmf_sim::{Mode, Summary};
use serde::Serialize;

use crate::ObjectRef;
use crate::config::Config;
use crate::costmap::{CostmapRequest, costmap};
use crate::error::{Context, Error, Result};
use crate::eval::{CloudSource, GraspRequest, GraspTable, grasp, rate_cell};
use crate::grasps::{GraspsRequest, grasps};
use crate::once::{self, Reacher};
use crate::report::{self, Block};

/// The demo's sizes; `seed` overrides the configuration's.
#[derive(Clone, Debug)]
pub struct DemoRequest {
    /// Output directory (created; a demo there is continued).
    pub out: PathBuf,
    /// The object (a built-in name or an OBJ/STL/DAE path, unscaled).
    pub object: String,
    /// Trajectories in the dataset.
    pub trajectories: u64,
    /// Training epochs (of train.samples_per_epoch each).
    pub epochs: usize,
    /// Reaching episodes per setting (static, moving) and controller (learned, oracle).
    pub episodes: usize,
    /// Steps per reaching episode (at mpc.dt).
    pub steps: usize,
    /// Grasp trials per grasp source (learned, oracle).
    pub trials: usize,
    /// Random seed of every stage (`seed`).
    pub seed: Option<u64>,
}

impl Default for DemoRequest {
    /// The demo of the README: box_a, about 10 minutes on two cores.
    fn default() -> DemoRequest {
        DemoRequest {
            out: PathBuf::from("nmf-demo"),
            object: "box_a".into(),
            trajectories: 15_000,
            epochs: 2,
            episodes: 2,
            steps: 300,
            trials: 3,
            seed: None,
        }
    }
}

/// Where the demo's report is, and how long it took.
#[derive(Clone, Debug, Serialize)]
pub struct DemoResult {
    pub report: PathBuf,
    pub html: PathBuf,
    pub seconds: f64,
}

/// The grasp-trial runs: directory, mode, and the setting as the report names it.
const GRASP_RUNS: [(&str, Mode, &str); 2] = [
    ("grasp", Mode::Static, "static"),
    ("grasp-moving", Mode::Dynamic, "moving"),
];

/// Runs the whole pipeline on one object into `request.out` — grasps, a dataset, both
/// fields, static and moving reaching (learned and oracle), grasp trials, a cost map —
/// and writes the report (`report.md`, and `report.html` with the pictures inlined).
pub fn demo(config: &Config, args: &DemoRequest) -> Result<DemoResult> {
    config.validate()?;
    let started = Instant::now();
    let dir = &args.out;
    std::fs::create_dir_all(dir)
        .map_err(|e| Error::io(dir, e))
        .context("cannot create the demo's directory")?;
    // One demo at a time in a directory: it resumes from what a run left there.
    let _lock = nmf_core::io::lock_dir(dir)?;
    let mut config = config.clone();
    if let Some(s) = args.seed {
        config.seed = s;
    }
    // The configuration every stage runs with, kept with the results.
    let config_path = dir.join("config.toml");
    let config_text = toml::to_string(&config)?;
    nmf_core::io::write_atomically(&config_path, |w| w.write_all(config_text.as_bytes()))?;
    let path = |name: &str| dir.join(name);
    let (data, model) = (path("data"), path("model"));
    let object = ObjectRef::new(&args.object, 1.0);
    let total = 8;
    let mut timings: Vec<(String, f64)> = Vec::new();
    let mut step = |k: usize, what: &str, done: bool, f: &mut dyn FnMut() -> Result<()>| {
        let t = Instant::now();
        if done {
            eprintln!("[{k}/{total}] {what}: done earlier, kept");
        } else {
            eprintln!("[{k}/{total}] {what}");
            f()?;
        }
        timings.push((what.to_string(), t.elapsed().as_secs_f64()));
        Ok::<(), Error>(())
    };
    // A stage is done when its output is there and whole: JSON that parses, a PNG
    // with its signature. A file a user or another tool left there in another form
    // is not taken for a result; the stage runs again and replaces it.
    let exists = |name: &str| {
        let path = dir.join(name);
        let Ok(bytes) = std::fs::read(&path) else {
            return false;
        };
        let whole = if name.ends_with(".json") {
            serde_json::from_slice::<serde_json::Value>(&bytes).is_ok()
        } else if name.ends_with(".png") {
            bytes.starts_with(b"\x89PNG\r\n\x1a\n")
        } else {
            true
        };
        if !whole {
            log::warn!(
                "{} is not a complete result; its stage runs again",
                path.display()
            );
        }
        whole
    };

    step(
        1,
        "grasps and anchor goals",
        exists("grasps.json"),
        &mut || {
            let request = GraspsRequest {
                object: object.clone(),
                stable_pose: None,
                anchors: None,
                seed: None,
                out: path("grasps.json"),
                physics: false,
            };
            grasps(&config, &request).map(|_| ())
        },
    )?;
    let dataset_done = exists("data/manifest.json");
    if dataset_done {
        // A dataset is not regenerated over (nothing a user made is lost): a corrupted one
        // is an error that says so.
        nmf_data::open(&data)
            .with_context(|| format!("remove {} to generate it again", data.display()))?;
    }
    step(2, "trajectory dataset", dataset_done, &mut || {
        once::dataset(&config, &object, args.trajectories, None, &data)
    })?;
    let trained =
        nmf_model::ValueField::load(&model).is_ok_and(|f| f.description.epochs >= args.epochs);
    step(3, "training both fields", trained, &mut || {
        once::model(&config, &data, &model, args.epochs)
    })?;
    let runs = [
        ("reach-static", Mode::Static, false),
        ("reach-static-oracle", Mode::Static, true),
        ("reach-dynamic", Mode::Dynamic, false),
        ("reach-dynamic-oracle", Mode::Dynamic, true),
    ];
    let done = runs
        .iter()
        .all(|r| exists(&format!("{}/summary.json", r.0)));
    step(
        4,
        "reaching episodes (static, moving; learned, oracle)",
        done,
        &mut || {
            for (name, mode, oracle) in runs {
                let reacher = if oracle {
                    Reacher::Oracle(&object)
                } else {
                    Reacher::Model(&model)
                };
                once::reaching(
                    &config,
                    reacher,
                    mode,
                    args.episodes,
                    args.steps,
                    &path(name),
                )?;
            }
            Ok(())
        },
    )?;
    step(
        5,
        "grasp trials in physics (static, moving; learned, oracle)",
        GRASP_RUNS
            .iter()
            .all(|(name, _, _)| exists(&format!("{name}/table.json"))),
        &mut || {
            for (name, mode, _) in GRASP_RUNS {
                if exists(&format!("{name}/table.json")) {
                    continue;
                }
                let request = GraspRequest {
                    models: vec![model.clone()],
                    objects: Vec::new(),
                    trials: args.trials,
                    seed: None,
                    out: path(name),
                    oracle: false,
                    no_oracle: false,
                    mode,
                    cloud: CloudSource::Surface,
                    unseen: false,
                };
                grasp(&config, &request)?;
            }
            Ok(())
        },
    )?;
    step(6, "cost map", exists("costmap.png"), &mut || {
        costmap(&config, &CostmapRequest::new(&model, path("costmap.png"))).map(|_| ())
    })?;
    let mut blocks = Vec::new();
    step(7, "figures", false, &mut || {
        blocks = report_blocks(dir, &config, args)?;
        Ok(())
    })?;
    eprintln!("[{total}/{total}] report");
    blocks.push(Block::Heading("Stage times".into()));
    let rows = timings
        .iter()
        .map(|(s, t)| vec![s.clone(), format!("{t:.0} s")])
        .collect();
    blocks.push(Block::Table(
        vec!["stage".into(), "wall time (this run)".into()],
        rows,
    ));
    blocks.push(Block::Heading("Configuration".into()));
    blocks.push(Block::Text(
        "config.toml, which every stage ran with (`nmf --config config.toml …` repeats any of them):".into(),
    ));
    blocks.push(Block::Code(config_text));
    report::write(dir, "nmf demo report", &blocks)?;
    Ok(DemoResult {
        report: dir.join("report.md"),
        html: dir.join("report.html"),
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// The report's sections from the stages' outputs; writes the combined figures.
fn report_blocks(dir: &Path, config: &Config, args: &DemoRequest) -> Result<Vec<Block>> {
    let mut b = Vec::new();
    b.push(Block::Text(format!(
        "The whole Neural Motion Fields pipeline on `{}`: {} trajectories, {} training epochs, {} reaching episodes of {} steps per setting and controller, {} grasp trials per grasp source, seed {}. Every stage is an `nmf` command (and a function of the nmf-pipeline library); their outputs are in this directory.",
        args.object, args.trajectories, args.epochs, args.episodes, args.steps, args.trials, config.seed
    )));
    b.push(Block::Heading("Dataset".into()));
    let info = nmf_data::inspect(&dir.join("data"), 10)?;
    let c = &info.counts;
    b.push(Block::Table(
        vec![
            "trajectories".into(),
            "slots".into(),
            "attempts".into(),
            "waypoints".into(),
            "collision labels (colliding)".into(),
            "files intact".into(),
        ],
        vec![vec![
            c.accepted.to_string(),
            c.slots.to_string(),
            c.attempts.to_string(),
            info.trajectory_rows.to_string(),
            format!("{} ({})", info.collision_rows, c.collision_positive),
            if info.corrupted.is_empty() {
                "all".into()
            } else {
                format!("{} corrupted", info.corrupted.len())
            },
        ]],
    ));
    let rows = info
        .histogram
        .iter()
        .enumerate()
        .map(|(i, n)| {
            vec![
                format!(
                    "{:.2} – {:.2}",
                    info.histogram_edges[i],
                    info.histogram_edges[i + 1]
                ),
                n.to_string(),
            ]
        })
        .collect();
    b.push(Block::Text("Path-length labels of the waypoints:".into()));
    b.push(Block::Table(
        vec!["path length (m)".into(), "waypoints".into()],
        rows,
    ));

    b.push(Block::Heading("Training".into()));
    let field = nmf_model::ValueField::load(&dir.join("model"))?;
    let m = &field.description.metrics;
    let line = |label: &str, f: &dyn Fn(&nmf_model::EpochMetrics) -> f64| nmf_viz::Line {
        label: label.into(),
        points: m.iter().map(|e| (e.epoch as f64, f(e))).collect(),
    };
    nmf_viz::line_panels(
        &dir.join("training.png"),
        "training curves",
        "epoch",
        &[
            nmf_viz::Panel {
                y_label: "path length L1 (m)".into(),
                lines: vec![
                    line("train", &|e| e.train_path_l1),
                    line("validation", &|e| e.val_path_l1),
                    line("validation median", &|e| e.val_path_l1_p50),
                    line("mean predictor", &|e| e.val_mean_predictor_l1),
                ],
            },
            nmf_viz::Panel {
                y_label: "collision field".into(),
                lines: vec![
                    line("train BCE", &|e| e.train_collision_bce),
                    line("validation BCE", &|e| e.val_collision_bce),
                    line("validation AUROC", &|e| e.val_collision_auroc),
                    line("validation accuracy", &|e| e.val_collision_accuracy),
                ],
            },
        ],
    )?;
    b.push(Block::Image(
        "training.png".into(),
        "Training curves per epoch".into(),
    ));
    let rows = m
        .iter()
        .map(|e| {
            vec![
                e.epoch.to_string(),
                format!("{:.4}", e.val_path_l1),
                format!("{:.4}", e.val_path_l1_p50),
                format!("{:.4}", e.val_mean_predictor_l1),
                format!("{:.2}", e.val_path_l1 / e.val_mean_predictor_l1),
                format!("{:.3}", e.val_collision_auroc),
                format!("{:.3}", e.val_collision_accuracy),
                format!("{:.0} s", e.seconds),
            ]
        })
        .collect();
    b.push(Block::Table(
        [
            "epoch",
            "val L1 (m)",
            "val L1 median",
            "mean predictor L1",
            "ratio",
            "AUROC",
            "accuracy",
            "time",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    ));

    b.push(Block::Heading("Reaching".into()));
    let mut rows = Vec::new();
    for (mode, title) in [("static", "static object"), ("dynamic", "moving object")] {
        let learned = report::read_summary(&dir.join(format!("reach-{mode}")))?;
        let oracle = report::read_summary(&dir.join(format!("reach-{mode}-oracle")))?;
        let series = |pick: fn(&Summary) -> &nmf_sim::Curve| {
            [
                nmf_viz::Series {
                    label: "learned",
                    curve: pick(&learned),
                },
                nmf_viz::Series {
                    label: "oracle",
                    curve: pick(&oracle),
                },
            ]
        };
        let file = format!("reach-{mode}.png");
        nmf_viz::reach_curves(
            &dir.join(&file),
            &format!(
                "{}, {title}: error to the closest grasp (mean, 25-75 % band)",
                args.object
            ),
            learned.dt,
            &series(|s| &s.translation_error),
            &series(|s| &s.rotation_error_deg),
        )?;
        b.push(Block::Image(
            file,
            format!("Reaching a grasp, {title}: learned vs oracle"),
        ));
        for (who, s) in [("learned", &learned), ("oracle", &oracle)] {
            rows.push(vec![
                format!("{title}, {who}"),
                format!("{}/{}", s.reached, s.episodes),
                format!("{:.4}", s.final_translation_error.median),
                format!("{:.1}", s.final_rotation_error_deg.median),
                s.collisions_at_end.to_string(),
                s.limit_violation_steps.to_string(),
            ]);
        }
    }
    b.push(Block::Table(
        [
            "run",
            "reached",
            "final error median (m)",
            "(deg)",
            "collisions at end",
            "limit-violation steps",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    ));
    b.push(Block::Text(format!(
        "Reached: within {} m and {}° of a grasp at the last step, with no collision there.",
        config.reach.reach_translation, config.reach.reach_rotation_deg
    )));

    b.push(Block::Heading("Grasp success".into()));
    let mut rows = Vec::new();
    let mut outcomes = Vec::new();
    for (name, _, setting) in GRASP_RUNS {
        let table = GraspTable::read(&dir.join(name))?;
        for row in &table.table {
            let mut cells = vec![row.object.clone(), setting.to_string()];
            for (source, summary) in [("oracle", &row.oracle), ("learned", &row.learned)] {
                let Some(s) = summary else {
                    cells.push("—".into());
                    continue;
                };
                cells.push(rate_cell(s));
                outcomes.push(vec![
                    row.object.clone(),
                    setting.to_string(),
                    source.to_string(),
                    s.held.to_string(),
                    s.knocked.to_string(),
                    s.missed.to_string(),
                    s.dropped.to_string(),
                    s.slipped.to_string(),
                    s.no_grasp.to_string(),
                    format!("{}/{}", s.perturbations_held, s.perturbations),
                ]);
            }
            rows.push(cells);
        }
    }
    b.push(Block::Table(
        vec![
            "object".into(),
            "object at rest or moving".into(),
            "oracle (95 % interval)".into(),
            "learned (95 % interval)".into(),
        ],
        rows,
    ));
    b.push(Block::Table(
        [
            "object",
            "setting",
            "source",
            "held",
            "knocked",
            "missed",
            "dropped",
            "slipped",
            "no grasp",
            "perturbations held",
        ]
        .map(String::from)
        .to_vec(),
        outcomes,
    ));
    b.push(Block::Text(format!(
        "Each trial: the object at a random place and yaw; the grasp from the learned cost (cross-entropy search over SE(3)) or the best reachable ground-truth grasp; pose-reaching MPC from home through a pre-grasp until the hand settles there (within the tolerance and no longer closing in over {} s); then physics (rapier3d) replays that reach with the object resting on the table — a finger or the arm that meets the object pushes it —, the fingers close with at most {} N each, the hand lifts {} m and holds {} s. Held: the object rose with the hand and moved less than {} m and {}° in it; knocked: moved beyond that before the fingers closed; the same again at {} perturbations of the reached pose (±{} m, ±{}°). Moving: the object rides a conveyor belt at {}–{} m/s; the learned cost drives the arm itself (no search, no pre-grasp), the oracle reaches its grasp as it moves, and the fingers close once the cost (V̂, or the oracle's distance to its grasp) is at most {} m, the hand moves less than {} m/s relative to the object and the cost has fallen less than {} m over the last {} s; the hand then moves with the belt while it closes and lifts. The paper's Table I (Isaac Gym, 10 trials an object) has the oracle at 40 % (bowl), 100 % (box A), 40 %, 30 %, 50 % (boxes B–D) and its learned cost at 30 %, 80 %, 40 %, 40 %, 30 %, failing mostly where the fingertips hit the object; BENCHMARKS.md sets nmf's 20-trial table beside it.",
        config.trial.close_window,
        config.physics.grip_force,
        config.physics.lift,
        config.physics.hold_seconds,
        config.physics.tolerance_translation,
        config.physics.tolerance_rotation_deg,
        config.trial.perturbations,
        config.trial.perturb_translation,
        config.trial.perturb_rotation_deg,
        config.reach.speed[0],
        config.reach.speed[1],
        config.trial.close_cost,
        config.trial.close_speed,
        config.trial.close_fall,
        config.trial.close_window
    )));

    b.push(Block::Heading("Cost map".into()));
    b.push(Block::Image(
        "costmap.png".into(),
        "Predicted path length over the table plane, one grasp's orientation held (green short, red long; darkened: judged colliding)".into(),
    ));
    Ok(b)
}
