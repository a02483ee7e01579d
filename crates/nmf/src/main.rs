//! `nmf`: the command-line front end of Neural Motion Fields. A thin layer: argument
//! parsing, configuration, output. Results go to stdout (human text, or one JSON
//! document with `--json`); logs, warnings and progress go to stderr.

mod costmap;
mod dataset;
mod demo;
mod eval;
mod experiment;
mod grasps;
mod model;
mod robot;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use clap::builder::TypedValueParser;
use clap::{Args, Parser, Subcommand, ValueEnum};
use nmf_core::Gripper;
use nmf_core::object::family::ShapeKind;
use serde::Serialize;
use serde_json::json;

use nmf_pipeline::config::{Config, documented_toml};

#[derive(Parser)]
#[command(
    name = "nmf",
    version,
    about = "Neural Motion Fields: reactive grasping with learned path-length and collision fields",
    long_about = None
)]
struct Cli {
    /// Configuration file (TOML; `nmf config` prints every field with its default).
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Print results as one JSON document on stdout instead of text.
    #[arg(long, global = true)]
    json: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print the default configuration with every field documented, or check a file.
    Config {
        /// Validate this configuration file and print the configuration it gives.
        #[arg(long, value_name = "FILE")]
        check: Option<PathBuf>,
    },
    /// Describe the gripper (Franka hand) and optionally export its model as JSON.
    Gripper {
        /// Opening between the finger pads in metres (default: the config's
        /// gripper.opening).
        #[arg(long)]
        opening: Option<f64>,
        /// Write keypoints, TCP, collision boxes, spheres and finger pads to this file.
        #[arg(long, value_name = "FILE")]
        export: Option<PathBuf>,
    },
    /// Built-in objects and mesh files.
    #[command(subcommand)]
    Objects(ObjectsCommand),
    /// The whole pipeline on the built-in default (grasps, dataset, training, reaching,
    /// grasp trials, cost map) and a report: the main job.
    Demo(demo::DemoArgs),
    /// Grasps on an object in a stable pose, and the anchor goal set (anchors + flips).
    Grasps(grasps::GraspsArgs),
    /// Generate a trajectory dataset (planning, IK, path-length and collision labels).
    /// OBJECT may be a directory of meshes (a set of `nmf objects family`): then a dataset
    /// of each, in OUT/<file stem>/, finished ones kept (train on them all with
    /// `--data OUT`).
    Generate(dataset::GenerateArgs),
    /// Inspect or merge datasets.
    #[command(subcommand)]
    Dataset(dataset::DatasetCommand),
    /// Train the path-length and collision fields on datasets (checkpoint every epoch).
    Train(model::TrainArgs),
    /// Predict path length and collision probability of gripper poses with a model.
    Query(model::QueryArgs),
    /// The robot arm: description, forward and inverse kinematics.
    #[command(subcommand)]
    Robot(robot::RobotCommand),
    /// The learned path length over the table plane for one grasp's orientation (PNG).
    Costmap(costmap::CostmapArgs),
    /// The paper's ablations: training-set fraction, anchor count, planner; each variant
    /// trained and evaluated in static and moving reaching, beside the oracle.
    Experiment(experiment::ExperimentArgs),
    /// Evaluate a model (or the oracle) in simulation.
    #[command(subcommand)]
    Eval(eval::EvalCommand),
}

#[derive(Subcommand)]
enum ObjectsCommand {
    /// List the built-in objects with their sizes.
    List,
    /// Load an object (built-in name or OBJ/STL/DAE path), validate it and describe it.
    Info(ObjectArg),
    /// Write an area-weighted surface sample (points and normals, object frame) as PLY.
    Sample {
        #[command(flatten)]
        object: ObjectArg,
        /// Number of points (default: the config's object.cloud_points).
        #[arg(long)]
        points: Option<usize>,
        /// Random seed (default: the config's seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Output PLY file.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        /// PLY encoding.
        #[arg(long, value_enum, default_value_t = Encoding::Binary)]
        format: Encoding,
        /// What the depth camera ([camera]) sees of the object standing in its stable
        /// pose at dataset.place, instead of a sample of its whole surface (--points is
        /// then ignored).
        #[arg(long)]
        camera: bool,
    },
    /// Draw a family of shapes from a seed (boxes, cylinders, bowls, cups, L-blocks, each
    /// graspable within the hand's opening) and write a training and a held-out set that
    /// share no object: OUT/train/*.obj, OUT/held-out/*.obj and OUT/family.json (every
    /// member's kind and parameters).
    Family {
        /// Training objects.
        #[arg(long, default_value_t = 40)]
        train: usize,
        /// Held-out objects (never trained on).
        #[arg(long, default_value_t = 10)]
        held_out: usize,
        /// The kinds, in turn (comma-separated).
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "box,cylinder,bowl,cup,l-block,mug",
            value_parser = clap::builder::PossibleValuesParser::new(ShapeKind::ALL.map(ShapeKind::name))
                .map(|k| k.parse::<ShapeKind>().expect("a listed kind")),
        )]
        kinds: Vec<ShapeKind>,
        /// Random seed (default: the config's seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Output directory.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
}

#[derive(Args)]
pub(crate) struct ObjectArg {
    /// A built-in object (box_a, box_b, box_c, box_d, bowl) or a path to an OBJ/STL/DAE mesh.
    object: String,
    /// Multiply mesh coordinates by this factor (0.001 for a mesh in millimetres).
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
}

impl ObjectArg {
    pub(crate) fn to_ref(&self) -> nmf_pipeline::ObjectRef {
        nmf_pipeline::ObjectRef::new(&self.object, self.scale)
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum Encoding {
    Ascii,
    Binary,
}

/// The command line, with negative numbers taken as values in every subcommand:
/// `--trajectories -1` is a bad value for the flag, not an unknown flag `-1`.
fn parse_cli() -> Cli {
    use clap::{CommandFactory, FromArgMatches};
    fn numbers(c: clap::Command) -> clap::Command {
        c.allow_negative_numbers(true).mut_subcommands(numbers)
    }
    // Every failure exits with status 1, a usage error too (clap's own is 2); help and
    // version exit 0.
    let usage = |e: clap::Error| -> ! {
        if e.use_stderr() {
            let _ = e.print();
            std::process::exit(1)
        }
        e.exit()
    };
    let matches = numbers(Cli::command())
        .try_get_matches()
        .unwrap_or_else(|e| usage(e));
    Cli::from_arg_matches(&matches).unwrap_or_else(|e| usage(e))
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn"))
        .format_timestamp(None)
        .init();
    let cli = parse_cli();
    match run(cli) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("error: {}", nmf_core::explain(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}

/// Runs the command; returns the exit status (0, or a command's documented status).
fn run(cli: Cli) -> Result<u8> {
    let config = match &cli.config {
        Some(path) => Config::load(path)?,
        None => Config::default(),
    };
    let out = Output { json: cli.json };
    let done = |r: Result<()>| r.map(|()| 0);
    match cli.command {
        Command::Config { check } => done(match check {
            None if out.json => out.json_doc(&config),
            None => {
                print!("{}", documented_toml());
                Ok(())
            }
            Some(path) => {
                let checked = Config::load(&path)?;
                out.emit(&checked, || {
                    format!(
                        "{} is valid; the configuration it gives:\n\n{}",
                        path.display(),
                        toml::to_string(&checked).unwrap_or_default()
                    )
                })
            }
        }),
        Command::Gripper { opening, export } => done(gripper(
            &out,
            opening.unwrap_or(config.gripper.opening),
            export.as_deref(),
        )),
        Command::Objects(ObjectsCommand::List) => done(objects_list(&out)),
        Command::Objects(ObjectsCommand::Info(arg)) => done(objects_info(&out, &arg)),
        Command::Objects(ObjectsCommand::Sample {
            object,
            points,
            seed,
            out: path,
            format,
            camera,
        }) => {
            let request = nmf_pipeline::objects::SampleRequest {
                object: object.to_ref(),
                points,
                seed,
                out: path,
                ascii: matches!(format, Encoding::Ascii),
                camera,
            };
            let r = nmf_pipeline::objects::sample(&config, &request)?;
            done(out.emit(&r, || {
                format!(
                    "wrote {} {} points with normals of {} (seed {}) to {}",
                    r.points,
                    if camera { "camera-view" } else { "surface" },
                    r.object,
                    r.seed,
                    r.out.display()
                )
            }))
        }
        Command::Objects(ObjectsCommand::Family {
            train,
            held_out,
            kinds,
            seed,
            out: dir,
        }) => {
            let request = nmf_pipeline::objects::FamilyRequest {
                seed: seed.unwrap_or(config.seed),
                kinds,
                train,
                held_out,
                out: dir,
            };
            let f = nmf_pipeline::objects::family(&request)?;
            done(out.emit(&f, || {
                let held = f.members.iter().filter(|m| m.member.held_out).count();
                format!(
                    "wrote {} training and {held} held-out objects (seed {}) to {}",
                    f.members.len() - held,
                    f.seed,
                    request.out.display()
                )
            }))
        }
        Command::Demo(args) => done(demo::run(&out, &config, &args)),
        Command::Grasps(args) => done(grasps::run(&out, &config, &args)),
        Command::Generate(args) => done(dataset::run_generate(&out, &config, &args)),
        Command::Dataset(command) => dataset::run_dataset(&out, &command),
        Command::Train(args) => done(model::run_train(&out, &config, &args)),
        Command::Query(args) => done(model::run_query(&out, &config, &args)),
        Command::Robot(command) => robot::run(&out, &config, command),
        Command::Costmap(args) => done(costmap::run(&out, &config, &args)),
        Command::Eval(command) => done(eval::run(&out, &config, &command)),
        Command::Experiment(args) => done(experiment::run(&out, &config, &args)),
    }
}

/// Where results go: text for people, or one JSON document.
struct Output {
    json: bool,
}

impl Output {
    fn emit<T: Serialize>(&self, value: &T, text: impl FnOnce() -> String) -> Result<()> {
        if self.json {
            self.json_doc(value)
        } else {
            println!("{}", text());
            Ok(())
        }
    }

    fn json_doc<T: Serialize>(&self, value: &T) -> Result<()> {
        println!("{}", serde_json::to_string_pretty(value)?);
        Ok(())
    }
}

fn gripper(out: &Output, opening: f64, export: Option<&Path>) -> Result<()> {
    let g = Gripper::franka(opening)?;
    let model = g.export();
    if let Some(path) = export {
        let text = serde_json::to_string_pretty(&model)?;
        nmf_core::io::write_atomically(path, |w| w.write_all(text.as_bytes()))?;
        log::info!("wrote {}", path.display());
    }
    let summary = json!({
        "opening": model.opening,
        "max_opening": model.max_opening,
        "tcp": model.tcp,
        "keypoints": model.keypoints,
        "boxes": model.boxes,
        "spheres": model.spheres.len(),
        "bounding_sphere_radius": g.bounding_sphere().radius,
        "export": export.map(|p| p.display().to_string()),
    });
    out.emit(&summary, || {
        let mut s = format!(
            "Franka hand, opening {:.4} m (max {:.2} m); frame: origin at the flange, +z approach, fingers close along x\n",
            model.opening, model.max_opening
        );
        s += &format!("TCP: z = {} m\nkeypoints M:\n", nmf_core::gripper::TCP_Z);
        for k in model.keypoints {
            s += &format!("  ({:+.4}, {:+.4}, {:+.4})\n", k[0], k[1], k[2]);
        }
        s += "collision boxes (centre; half extents):\n";
        for b in &model.boxes {
            let c = b.pose.translation.vector;
            let h = b.half_extents;
            s += &format!(
                "  {:<13} ({:+.4}, {:+.4}, {:+.4}); ({:.4}, {:.4}, {:.4})\n",
                b.name, c.x, c.y, c.z, h[0], h[1], h[2]
            );
        }
        s += &format!("spheres: {} covering the boxes", model.spheres.len());
        if let Some(p) = export {
            s += &format!("\nwrote {}", p.display());
        }
        s
    })
}

fn objects_list(out: &Output) -> Result<()> {
    let rows = nmf_pipeline::objects::builtins()?;
    out.emit(&json!({ "objects": rows }), || {
        let mut s = format!("{:<7} {:<23} description\n", "name", "size x × y × z (m)");
        for r in &rows {
            let e = r.size;
            let size = format!("{:.3} × {:.3} × {:.3}", e[0], e[1], e[2]);
            s += &format!("{:<7} {size:<23} {}\n", r.name, r.description);
        }
        s += "Any OBJ, STL or COLLADA mesh (in metres, or with --scale) can be given by path instead.";
        s
    })
}

fn objects_info(out: &Output, arg: &ObjectArg) -> Result<()> {
    let o = nmf_pipeline::objects::describe(&arg.to_ref())?;
    out.emit(&o, || {
        let e = o.size;
        format!(
            "{}\n  {} vertices, {} triangles\n  size {:.4} × {:.4} × {:.4} m, area {:.5} m², volume {:.3e} m³\n  watertight: {}{}",
            o.name,
            o.vertices,
            o.triangles,
            e[0],
            e[1],
            e[2],
            o.area,
            o.volume,
            if o.watertight { "yes" } else { "no" },
            o.warnings.iter().map(|w| format!("\n  warning: {w}")).collect::<String>()
        )
    })
}
