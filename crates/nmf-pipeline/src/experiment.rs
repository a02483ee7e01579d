//! The paper's ablations, each one call. A variant is the
//! configuration with one field changed — the training-set fraction
//! (`train.data_fraction`), the anchor count (`grasps.anchors`) or the planner of the
//! dataset — and gets its dataset, its training and learned static and moving reaching
//! episodes; the oracle runs once beside them. The experiment writes a table (Markdown
//! and JSON), the reaching curves of every variant and a report.
//!
//! Runs live under `DIR/runs/OBJECT/`, named by what they depend on, so the variants the
//! experiments have in common (the defaults: 100 %, 16 anchors, RRT-Connect) are made
//! once, and an interrupted experiment continues where it stopped.

use std::path::{Path, PathBuf};
use std::time::Instant;

use nmf_plan::PlannerKind;
use nmf_sim::Mode;
use serde::Serialize;
use serde_json::json;

use crate::ObjectRef;
use crate::config::Config;
use crate::error::{Error, Result, invalid};
use crate::once::{self, Reacher};
use crate::report::{self, Block};

/// The paper's ablations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Experiment {
    /// Training-set fraction: experiment.fractions of the trajectories.
    Fraction,
    /// Anchor count: experiment.anchors anchor grasps (goal sets of twice as many).
    Anchors,
    /// The dataset's planner: experiment.planners.
    Planner,
}

impl Experiment {
    pub fn name(self) -> &'static str {
        match self {
            Experiment::Fraction => "fraction",
            Experiment::Anchors => "anchors",
            Experiment::Planner => "planner",
        }
    }
}

/// One ablation on one object; `seed` overrides the configuration's.
#[derive(Clone, Debug)]
pub struct ExperimentRequest {
    /// Which ablation (`[experiment]` sizes it and lists the variants).
    pub experiment: Experiment,
    /// Output directory: results in OUT/EXPERIMENT/, runs in OUT/runs/ (shared by the
    /// experiments, so keep one for all three).
    pub out: PathBuf,
    /// The object: a built-in name or an OBJ/STL/DAE path (unscaled).
    pub object: String,
    /// Random seed of every stage (`seed`).
    pub seed: Option<u64>,
}

/// Where the experiment's report and table are, and how long it took.
#[derive(Clone, Debug, Serialize)]
pub struct ExperimentResult {
    pub report: PathBuf,
    pub table: PathBuf,
    /// The results table in Markdown.
    pub table_markdown: String,
    pub seconds: f64,
}

/// What one variant changes; the rest is the configuration.
#[derive(Clone, Debug, Serialize)]
struct Variant {
    label: String,
    anchors: usize,
    planner: PlannerKind,
    fraction: f64,
}

fn planner_name(p: PlannerKind) -> &'static str {
    match p {
        PlannerKind::Rrt => "rrt",
        PlannerKind::RrtConnect => "rrt-connect",
    }
}

impl Variant {
    /// The dataset's directory name: what generation depends on.
    fn dataset_key(&self) -> String {
        format!("anchors-{}_{}", self.anchors, planner_name(self.planner))
    }

    /// The model's directory name below the dataset's.
    fn model_key(&self) -> String {
        format!("fraction-{:.4}", self.fraction)
    }
}

fn variants(config: &Config, experiment: Experiment) -> Vec<Variant> {
    let base = Variant {
        label: String::new(),
        anchors: config.grasps.anchors,
        planner: config.planner.planner,
        fraction: config.train.data_fraction,
    };
    let e = &config.experiment;
    match experiment {
        Experiment::Fraction => e
            .fractions
            .iter()
            .map(|&fraction| Variant {
                label: format!("{} %", (fraction * 1e4).round() / 100.0),
                fraction,
                ..base.clone()
            })
            .collect(),
        Experiment::Anchors => e
            .anchors
            .iter()
            .map(|&anchors| Variant {
                label: format!("{anchors} anchors"),
                anchors,
                ..base.clone()
            })
            .collect(),
        Experiment::Planner => e
            .planners
            .iter()
            .map(|&planner| Variant {
                label: match planner {
                    PlannerKind::Rrt => "RRT".into(),
                    PlannerKind::RrtConnect => "RRT-Connect + shortcuts".into(),
                },
                planner,
                ..base.clone()
            })
            .collect(),
    }
}

/// Writes `text` to `path`, or checks that the file there already holds it: the runs in
/// a directory all come from one configuration and object.
fn pin(path: &Path, text: &str, what: &str) -> Result<()> {
    match std::fs::read_to_string(path) {
        Ok(old) if old == text => Ok(()),
        Ok(_) => invalid!(
            "{}: the runs there were made with another {what}; use that one or another --out",
            path.display()
        ),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            Ok(nmf_core::io::write_atomically(path, |w| {
                w.write_all(text.as_bytes())
            })?)
        }
        Err(e) => Err(Error::io(path, e)),
    }
}

/// The configuration of one stage, kept (or checked) in `path`: the base with a
/// variant's changes. The variant lists are left out (set to their defaults), so adding
/// a variant to them keeps the runs made so far.
fn stage_config(path: &Path, config: &Config) -> Result<Config> {
    let mut c = config.clone();
    let d = crate::config::ExperimentConfig::default();
    (
        c.experiment.fractions,
        c.experiment.anchors,
        c.experiment.planners,
    ) = (d.fractions, d.anchors, d.planners);
    pin(path, &toml::to_string(&c)?, "configuration")?;
    Ok(c)
}

const MODES: [(Mode, &str); 2] = [(Mode::Static, "static"), (Mode::Dynamic, "moving")];

/// One row of the table.
#[derive(Serialize)]
struct Row {
    variant: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    settings: Option<Variant>,
    #[serde(skip_serializing_if = "Option::is_none")]
    dataset: Option<DatasetRow>,
    #[serde(skip_serializing_if = "Option::is_none")]
    training: Option<TrainingRow>,
    reach: Vec<ReachRow>,
}

#[derive(Serialize)]
struct DatasetRow {
    trajectories: u64,
    slots: u64,
    attempts: u64,
    waypoints: u64,
    mean_start_path_length: f64,
    training_waypoints: usize,
}

#[derive(Serialize)]
struct TrainingRow {
    epochs: usize,
    val_path_l1: f64,
    val_mean_predictor_l1: f64,
    val_collision_auroc: f64,
}

#[derive(Serialize)]
struct ReachRow {
    mode: String,
    episodes: usize,
    reached: usize,
    /// Wilson score interval of the reach rate at 95 %.
    reached_interval: [f64; 2],
    final_translation_median: f64,
    final_rotation_deg_median: f64,
    collisions_at_end: usize,
    run: PathBuf,
}

fn reach_row(mode: Mode, dir: &Path) -> Result<(ReachRow, nmf_sim::Summary)> {
    let s = report::read_summary(dir)?;
    let row = ReachRow {
        mode: mode_name(mode).into(),
        episodes: s.episodes,
        reached: s.reached,
        reached_interval: s.reached_interval,
        final_translation_median: s.final_translation_error.median,
        final_rotation_deg_median: s.final_rotation_error_deg.median,
        collisions_at_end: s.collisions_at_end,
        run: dir.to_path_buf(),
    };
    Ok((row, s))
}

/// The mean path length of the trajectories: each one's longest label, its start's.
fn mean_start_length(data: &Path) -> Result<f64> {
    let manifest = nmf_data::open(data)?;
    let mut longest = std::collections::HashMap::<i64, f32>::new();
    for name in manifest
        .files
        .keys()
        .filter(|n| n.starts_with("trajectories-"))
    {
        let path = data.join(name);
        let labels = nmf_data::files::read_f32_column(&path, "path_length")?;
        let traj = nmf_data::files::read_i64_column(&path, "trajectory")?;
        for (l, t) in labels.into_iter().zip(traj) {
            let m = longest.entry(t).or_insert(l);
            *m = m.max(l);
        }
    }
    Ok(longest.values().map(|&l| l as f64).sum::<f64>() / longest.len().max(1) as f64)
}

fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Static => "static",
        Mode::Dynamic => "dynamic",
    }
}

/// Runs one ablation: every variant's dataset, training and learned reaching (static and
/// moving), the oracle beside them; the table (Markdown and JSON), the reaching curves
/// and a report in OUT/EXPERIMENT/.
pub fn experiment(config: &Config, args: &ExperimentRequest) -> Result<ExperimentResult> {
    config.validate()?;
    let started = Instant::now();
    let mut config = config.clone();
    if let Some(s) = args.seed {
        config.seed = s;
    }
    let e = config.experiment.clone();
    let name = args.experiment.name();
    let object = args.object.as_str();
    let object_ref = ObjectRef::new(object, 1.0);
    let Some(stem) = Path::new(object).file_stem().and_then(|s| s.to_str()) else {
        invalid!("--object {object}: no file name");
    };
    let runs = args.out.join("runs").join(stem);
    let results = args.out.join(name);
    std::fs::create_dir_all(&runs).map_err(|e| Error::io(&runs, e))?;
    // The runs are shared between experiments: one experiment at a time makes them.
    let _lock = nmf_core::io::lock_dir(&runs)?;
    pin(&runs.join("object.txt"), &format!("{object}\n"), "object")?;
    let base = stage_config(&runs.join("config.toml"), &config)?;
    std::fs::create_dir_all(&results).map_err(|e| Error::io(&results, e))?;
    let variants = variants(&config, args.experiment);
    let total = variants.len() + 1;

    eprintln!("[{name} 1/{total}] oracle: reaching episodes (static, moving)");
    let mut oracle = Row {
        variant: "oracle (pose reaching to the closest true grasp)".into(),
        settings: None,
        dataset: None,
        training: None,
        reach: Vec::new(),
    };
    let mut curves: Vec<Vec<(String, nmf_sim::Summary)>> = vec![Vec::new(); MODES.len()];
    for (k, (mode, _)) in MODES.iter().enumerate() {
        let dir = runs
            .join("oracle")
            .join(format!("reach-{}", mode_name(*mode)));
        once::reaching(
            &base,
            Reacher::Oracle(&object_ref),
            *mode,
            e.episodes,
            base.reach.steps,
            &dir,
        )?;
        let (row, s) = reach_row(*mode, &dir)?;
        oracle.reach.push(row);
        curves[k].push(("oracle".into(), s));
    }

    let mut rows = Vec::new();
    for (i, v) in variants.iter().enumerate() {
        let say = |what: &str| eprintln!("[{name} {}/{total}] {}: {what}", i + 2, v.label);
        let data_root = runs.join(v.dataset_key());
        let model_root = data_root.join(v.model_key());
        std::fs::create_dir_all(&model_root).map_err(|e| Error::io(&model_root, e))?;
        let mut c = config.clone();
        c.grasps.anchors = v.anchors;
        let data_config = stage_config(&data_root.join("config.toml"), &c)?;
        let data = data_root.join("data");
        say("dataset");
        once::dataset(
            &data_config,
            &object_ref,
            e.trajectories,
            Some(v.planner),
            &data,
        )?;
        c.train.data_fraction = v.fraction;
        let model_config = stage_config(&model_root.join("config.toml"), &c)?;
        let model = model_root.join("model");
        say("training both fields");
        once::model(&model_config, &data, &model, model_config.train.epochs)?;

        let info = nmf_data::inspect(&data, 10)?;
        let training_waypoints = nmf_model::data::load(
            &data,
            c.seed,
            c.train.validation_fraction,
            c.train.data_fraction,
        )?
        .path_train
        .len();
        let field = nmf_model::ValueField::load(&model)?;
        let Some(last) = field.description.metrics.last() else {
            invalid!("{}: no training metrics", model.display());
        };
        let mut row = Row {
            variant: v.label.clone(),
            settings: Some(v.clone()),
            dataset: Some(DatasetRow {
                trajectories: info.counts.accepted,
                slots: info.counts.slots,
                attempts: info.counts.attempts,
                waypoints: info.trajectory_rows,
                mean_start_path_length: mean_start_length(&data)?,
                training_waypoints,
            }),
            training: Some(TrainingRow {
                epochs: field.description.epochs,
                val_path_l1: last.val_path_l1,
                val_mean_predictor_l1: last.val_mean_predictor_l1,
                val_collision_auroc: last.val_collision_auroc,
            }),
            reach: Vec::new(),
        };
        for (k, (mode, what)) in MODES.iter().enumerate() {
            say(&format!("{what} reaching episodes"));
            let dir = model_root.join(format!("reach-{}", mode_name(*mode)));
            once::reaching(
                &model_config,
                Reacher::Model(&model),
                *mode,
                e.episodes,
                model_config.reach.steps,
                &dir,
            )?;
            let (r, s) = reach_row(*mode, &dir)?;
            row.reach.push(r);
            curves[k].push((v.label.clone(), s));
        }
        rows.push(row);
    }
    rows.push(oracle);

    let blocks = blocks(&config, args, &rows, &curves, &results)?;
    let table = json!({
        "experiment": name,
        "object": object,
        "seed": config.seed,
        "experiment_config": e,
        "command": command_line(args),
        "rows": rows,
    });
    report::write(&results, &format!("nmf experiment {name}"), &blocks)?;
    let table_path = results.join("table.json");
    let text =
        serde_json::to_string_pretty(&table).map_err(|e| Error::json(&table_path, e))? + "\n";
    nmf_core::io::write_atomically(&table_path, |w| w.write_all(text.as_bytes()))?;
    Ok(ExperimentResult {
        report: results.join("report.md"),
        table: table_path,
        table_markdown: report::markdown(&format!("experiment {name}"), &[table_block(&rows)]),
        seconds: started.elapsed().as_secs_f64(),
    })
}

fn command_line(args: &ExperimentRequest) -> String {
    let mut s = format!(
        "nmf experiment {} --out {} --object {}",
        args.experiment.name(),
        args.out.display(),
        args.object
    );
    if let Some(seed) = args.seed {
        s += &format!(" --seed {seed}");
    }
    s
}

/// The results table.
fn table_block(rows: &[Row]) -> Block {
    let mut head: Vec<String> = [
        "variant",
        "trajectories",
        "mean start path length (m)",
        "training waypoints",
        "val L1 (m)",
        "÷ mean predictor",
        "AUROC",
    ]
    .map(String::from)
    .to_vec();
    for (_, what) in MODES {
        head.push(format!("{what}: reached"));
        head.push(format!("{what}: final error median (m, °)"));
    }
    let body = rows
        .iter()
        .map(|r| {
            let mut cells = vec![r.variant.clone()];
            match &r.dataset {
                Some(d) => cells.extend([
                    format!("{} / {}", d.trajectories, d.slots),
                    format!("{:.3}", d.mean_start_path_length),
                    d.training_waypoints.to_string(),
                ]),
                None => cells.extend(["–".into(), "–".into(), "–".into()]),
            }
            match &r.training {
                Some(t) => cells.extend([
                    format!("{:.4}", t.val_path_l1),
                    format!("{:.2}", t.val_path_l1 / t.val_mean_predictor_l1),
                    format!("{:.3}", t.val_collision_auroc),
                ]),
                None => cells.extend(["–".into(), "–".into(), "–".into()]),
            }
            for m in &r.reach {
                let [lo, hi] = m.reached_interval;
                cells.push(format!(
                    "{}/{} ({:.0}–{:.0} %)",
                    m.reached,
                    m.episodes,
                    100.0 * lo,
                    100.0 * hi
                ));
                cells.push(format!(
                    "{:.3}, {:.1}",
                    m.final_translation_median, m.final_rotation_deg_median
                ));
            }
            cells
        })
        .collect();
    Block::Table(head, body)
}

fn blocks(
    config: &Config,
    args: &ExperimentRequest,
    rows: &[Row],
    curves: &[Vec<(String, nmf_sim::Summary)>],
    results: &Path,
) -> Result<Vec<Block>> {
    let e = &config.experiment;
    let what = match args.experiment {
        Experiment::Fraction => {
            "the share of the dataset's training trajectories the fields are trained on (train.data_fraction; the validation set is the same for all)"
        }
        Experiment::Anchors => {
            "the number of anchor grasps whose goal set (each anchor and its flip) the dataset's trajectories plan to (grasps.anchors)"
        }
        Experiment::Planner => {
            "the planner of the dataset: plain RRT with goal bias and no shortcutting (the paper's) or RRT-Connect with shortcutting (nmf's default)"
        }
    };
    let mut b = vec![
        Block::Text(format!(
            "On `{}`, seed {}: the variants change {what}; everything else is the configuration below. Each variant: a dataset of {} trajectory slots, {} training epochs of {} poses per field, then {} learned reaching episodes of {} steps ({} s) per setting. The oracle (pose reaching to the closest true grasp, recomputed each step) runs the same episodes.",
            args.object,
            config.seed,
            e.trajectories,
            config.train.epochs,
            config.train.samples_per_epoch,
            e.episodes,
            config.reach.steps,
            config.reach.steps as f64 * config.mpc.dt,
        )),
        Block::Text(format!("Command: `{}`", command_line(args))),
        Block::Heading("Results".into()),
    ];
    b.push(table_block(rows));
    b.push(Block::Text(format!(
        "Reached: within {} m and {}° of a grasp at the last step, with no collision there, with its 95 % Wilson interval. Final error: median over the episodes of the last step's distance to the closest grasp. Val L1: path-length error on the held-out trajectories of the variant's own dataset (so across planners the labels differ); ÷ mean predictor: that L1 over the L1 of predicting the mean label.",
        config.reach.reach_translation, config.reach.reach_rotation_deg
    )));
    for (k, (mode, title)) in MODES.iter().enumerate() {
        let series: Vec<(&str, &nmf_sim::Summary)> =
            curves[k].iter().map(|(l, s)| (l.as_str(), s)).collect();
        let file = format!("reach-{}.png", mode_name(*mode));
        let pick = |f: fn(&nmf_sim::Summary) -> &nmf_sim::Curve| {
            series
                .iter()
                .map(|(label, s)| nmf_viz::Series { label, curve: f(s) })
                .collect::<Vec<_>>()
        };
        nmf_viz::reach_curves(
            &results.join(&file),
            &format!(
                "{}, {title} object: error to the closest grasp (mean, 25-75 % band)",
                args.object
            ),
            config.mpc.dt,
            &pick(|s| &s.translation_error),
            &pick(|s| &s.rotation_error_deg),
        )?;
        b.push(Block::Image(
            file,
            format!("Reaching a grasp, {title} object: every variant and the oracle"),
        ));
    }
    b.push(Block::Heading("Configuration".into()));
    b.push(Block::Text(
        "The base configuration (each variant's own is next to its run under runs/):".into(),
    ));
    b.push(Block::Code(toml::to_string(config)?));
    Ok(b)
}
