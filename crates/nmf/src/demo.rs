//! `nmf demo`: the whole pipeline on one object — grasps, a dataset, both fields, static
//! and moving-object reaching (learned and oracle), grasp trials, a cost map — and a
//! report (`report.md`, and `report.html` with the pictures inlined).
//!
//! Each stage is the CLI command a user would type, run in-process with the same
//! configuration, so the demo is also a worked example of the CLI. A stage whose output
//! is complete is skipped, and generation and training resume, so an interrupted demo
//! continues where it stopped.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use base64::Engine;
use clap::Args;
use nmf_sim::Summary;
use serde_json::json;

use crate::Output;
use crate::config::Config;

#[derive(Args)]
pub struct DemoArgs {
    /// Output directory (created; a demo there is continued).
    #[arg(long, value_name = "DIR", default_value = "nmf-demo")]
    out: PathBuf,
    /// The object: a built-in name or an OBJ/STL path.
    #[arg(long, default_value = "box_a")]
    object: String,
    /// Trajectories in the dataset.
    #[arg(long, default_value_t = 30_000)]
    trajectories: u64,
    /// Training epochs (of the config's train.samples_per_epoch each).
    #[arg(long, default_value_t = 2)]
    epochs: usize,
    /// Reaching episodes per setting (static, moving) and controller (learned, oracle).
    #[arg(long, default_value_t = 2)]
    episodes: usize,
    /// Steps per reaching episode (at the config's mpc.dt).
    #[arg(long, default_value_t = 500)]
    steps: usize,
    /// Grasp trials per grasp source (learned, oracle).
    #[arg(long, default_value_t = 3)]
    trials: usize,
    /// Random seed of every stage (default: the config's seed).
    #[arg(long)]
    seed: Option<u64>,
}

/// One piece of the report, rendered both as Markdown and as HTML.
enum Block {
    Heading(String),
    Text(String),
    Table(Vec<String>, Vec<Vec<String>>),
    /// A PNG next to the report, and its caption.
    Image(String, String),
    Code(String),
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn markdown(blocks: &[Block]) -> String {
    let mut s = String::from("# nmf demo report\n\n");
    for b in blocks {
        match b {
            Block::Heading(h) => s += &format!("## {h}\n\n"),
            Block::Text(t) => s += &format!("{t}\n\n"),
            Block::Table(head, rows) => {
                s += &format!("| {} |\n", head.join(" | "));
                s += &format!("|{}\n", "---|".repeat(head.len()));
                for r in rows {
                    s += &format!("| {} |\n", r.join(" | "));
                }
                s += "\n";
            }
            Block::Image(file, caption) => s += &format!("![{caption}]({file})\n\n*{caption}*\n\n"),
            Block::Code(c) => s += &format!("```toml\n{c}```\n\n"),
        }
    }
    s
}

fn html(blocks: &[Block], dir: &Path) -> Result<String> {
    let mut s = String::from(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>nmf demo report</title>\
         <style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}\
         table{border-collapse:collapse}td,th{border:1px solid #999;padding:4px 10px;text-align:right}\
         td:first-child,th:first-child{text-align:left}img{max-width:100%}\
         pre{background:#f4f4f4;padding:1em;overflow:auto;max-height:30em}</style></head><body>\n\
         <h1>nmf demo report</h1>\n",
    );
    for b in blocks {
        match b {
            Block::Heading(h) => s += &format!("<h2>{}</h2>\n", escape(h)),
            Block::Text(t) => s += &format!("<p>{}</p>\n", escape(t)),
            Block::Table(head, rows) => {
                s += "<table><tr>";
                for h in head {
                    s += &format!("<th>{}</th>", escape(h));
                }
                s += "</tr>\n";
                for r in rows {
                    s += "<tr>";
                    for c in r {
                        s += &format!("<td>{}</td>", escape(c));
                    }
                    s += "</tr>\n";
                }
                s += "</table>\n";
            }
            Block::Image(file, caption) => {
                let path = dir.join(file);
                let bytes =
                    std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
                let data = base64::engine::general_purpose::STANDARD.encode(bytes);
                s += &format!(
                    "<figure><img src=\"data:image/png;base64,{data}\" alt=\"{0}\"><figcaption>{0}</figcaption></figure>\n",
                    escape(caption)
                );
            }
            Block::Code(c) => {
                s += &format!(
                    "<details><summary>configuration</summary><pre>{}</pre></details>\n",
                    escape(c)
                )
            }
        }
    }
    s += "</body></html>\n";
    Ok(s)
}

/// Runs one CLI command in-process (`nmf --config C …`).
fn stage(config: &Path, quiet: bool, args: &[&str]) -> Result<()> {
    let mut argv = vec!["nmf", "--config", config.to_str().context("a UTF-8 path")?];
    argv.extend_from_slice(args);
    let cli = <crate::Cli as clap::Parser>::try_parse_from(&argv)
        .with_context(|| format!("demo stage {args:?}"))?;
    match crate::run(cli, quiet)? {
        0 => Ok(()),
        code => anyhow::bail!("demo stage `nmf {}` exited with {code}", args.join(" ")),
    }
}

fn read_summary(dir: &Path) -> Result<Summary> {
    let path = dir.join("summary.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let doc: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    serde_json::from_value(doc["summary"].clone())
        .with_context(|| format!("{}: no run summary", path.display()))
}

pub fn run(out: &Output, config: &Config, args: &DemoArgs) -> Result<()> {
    let started = Instant::now();
    let dir = &args.out;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut config = config.clone();
    if let Some(s) = args.seed {
        config.seed = s;
    }
    // The configuration every stage runs with, kept with the results.
    let config_path = dir.join("config.toml");
    let config_text = toml::to_string(&config)?;
    nmf_core::io::write_atomically(&config_path, |w| w.write_all(config_text.as_bytes()))?;
    let quiet = out.json;
    let p = |name: &str| {
        dir.join(name)
            .to_str()
            .map(str::to_owned)
            .context("a UTF-8 path")
    };
    let (data, model) = (p("data")?, p("model")?);
    let trajectories = args.trajectories.to_string();
    let epochs = args.epochs.to_string();
    let episodes = args.episodes.to_string();
    let steps = args.steps.to_string();
    let trials = args.trials.to_string();
    let object = args.object.as_str();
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
        anyhow::Ok(())
    };
    let exists = |name: &str| dir.join(name).exists();

    step(
        1,
        "grasps and anchor goals",
        exists("grasps.json"),
        &mut || {
            stage(
                &config_path,
                quiet,
                &["grasps", object, "--out", &p("grasps.json")?],
            )
        },
    )?;
    step(
        2,
        "trajectory dataset",
        exists("data/manifest.json"),
        &mut || {
            let mut a = vec![
                "generate",
                object,
                "--trajectories",
                &trajectories,
                "--out",
                &data,
            ];
            if Path::new(&data).exists() {
                a.push("--resume");
            }
            stage(&config_path, quiet, &a)
        },
    )?;
    let trained = nmf_model::ValueField::load(Path::new(&model))
        .is_ok_and(|f| f.description.epochs >= args.epochs);
    step(3, "training both fields", trained, &mut || {
        let mut a = vec![
            "train", "--data", &data, "--out", &model, "--epochs", &epochs,
        ];
        if Path::new(&model).join("model.json").exists() {
            a.push("--resume");
        }
        stage(&config_path, quiet, &a)
    })?;
    let runs = [
        ("reach-static", "static", false),
        ("reach-static-oracle", "static", true),
        ("reach-dynamic", "dynamic", false),
        ("reach-dynamic-oracle", "dynamic", true),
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
                if exists(&format!("{name}/summary.json")) {
                    continue;
                }
                let out_dir = p(name)?;
                let mut a = vec![
                    "eval",
                    "reach",
                    "--mode",
                    mode,
                    "--episodes",
                    &episodes,
                    "--steps",
                    &steps,
                    "--out",
                    &out_dir,
                ];
                if oracle {
                    a.extend(["--oracle", "--object", object]);
                } else {
                    a.extend(["--model", &model]);
                }
                stage(&config_path, quiet, &a)?;
            }
            Ok(())
        },
    )?;
    step(
        5,
        "grasp trials in physics (learned, oracle)",
        exists("grasp/table.json"),
        &mut || {
            stage(
                &config_path,
                quiet,
                &[
                    "eval",
                    "grasp",
                    "--model",
                    &model,
                    "--trials",
                    &trials,
                    "--out",
                    &p("grasp")?,
                ],
            )
        },
    )?;
    step(6, "cost map", exists("costmap.png"), &mut || {
        stage(
            &config_path,
            quiet,
            &["costmap", "--model", &model, "--out", &p("costmap.png")?],
        )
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
    let md = markdown(&blocks);
    nmf_core::io::write_atomically(&dir.join("report.md"), |w| w.write_all(md.as_bytes()))?;
    let page = html(&blocks, dir)?;
    nmf_core::io::write_atomically(&dir.join("report.html"), |w| w.write_all(page.as_bytes()))?;
    let seconds = started.elapsed().as_secs_f64();
    let report = dir.join("report.md");
    out.emit(
        &json!({ "report": report, "html": dir.join("report.html"), "seconds": seconds }),
        || {
            format!(
                "demo finished in {:.1} min; report: {} (and {})",
                seconds / 60.0,
                report.display(),
                dir.join("report.html").display()
            )
        },
    )
}

/// The report's sections from the stages' outputs; writes the combined figures.
fn report_blocks(dir: &Path, config: &Config, args: &DemoArgs) -> Result<Vec<Block>> {
    let mut b = Vec::new();
    b.push(Block::Text(format!(
        "The whole Neural Motion Fields pipeline on `{}`: {} trajectories, {} training epochs, {} reaching episodes of {} steps per setting and controller, {} grasp trials per grasp source, seed {}. Every stage is an `nmf` command; their outputs are in this directory.",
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
        let learned = read_summary(&dir.join(format!("reach-{mode}")))?;
        let oracle = read_summary(&dir.join(format!("reach-{mode}-oracle")))?;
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
    let table = std::fs::read_to_string(dir.join("grasp/table.md"))
        .with_context(|| format!("reading {}", dir.join("grasp/table.md").display()))?;
    let rows: Vec<Vec<String>> = table
        .lines()
        .skip(2)
        .map(|l| {
            l.trim_matches('|')
                .split('|')
                .map(|c| c.trim().to_string())
                .collect()
        })
        .collect();
    b.push(Block::Table(
        vec!["object".into(), "oracle".into(), "learned".into()],
        rows,
    ));
    b.push(Block::Text(format!(
        "Each trial: the object at a random place and yaw; the grasp from the learned cost (cross-entropy search over SE(3)) or the best reachable ground-truth grasp; pose-reaching MPC from home; then physics (rapier3d): the fingers close with at most {} N each, the hand lifts {} m and holds {} s; success if the object is still between both fingers.",
        config.physics.grip_force, config.physics.lift, config.physics.hold_seconds
    )));

    b.push(Block::Heading("Cost map".into()));
    b.push(Block::Image(
        "costmap.png".into(),
        "Predicted path length over the table plane, one grasp's orientation held (green short, red long; darkened: judged colliding)".into(),
    ));
    Ok(b)
}
