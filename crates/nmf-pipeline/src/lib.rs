//! The Neural Motion Fields pipeline as a library. [`Config`] is the one configuration
//! file of nmf (every section validated here, so a library caller gets the CLI's errors);
//! each stage is a function that takes it and a typed request and returns a typed result
//! that the next stage takes:
//!
//! | stage | function | result |
//! |---|---|---|
//! | grasps and anchor goals | [`grasps::grasps`] | [`grasps::GraspsResult`] |
//! | trajectory dataset | [`generate::generate`] | [`nmf_data::Manifest`] |
//! | training both fields | [`train::train`] | [`nmf_model::Description`] |
//! | field queries | [`train::query`] | [`train::QueryResult`] |
//! | reaching episodes | [`eval::reach`] | [`eval::ReachResult`] |
//! | grasp trials | [`eval::grasp`] | [`eval::GraspResult`] |
//! | the cost's basins at its goals | [`eval::basins`] | [`eval::BasinsResult`] |
//! | cost map | [`costmap::costmap`] | [`costmap::CostmapResult`] |
//! | the whole pipeline and its report | [`demo::demo`] | [`demo::DemoResult`] |
//! | the paper's ablations | [`experiment::experiment`] | [`experiment::ExperimentResult`] |
//!
//! Every stage writes its files atomically and marks a finished run by the file it
//! writes last; long stages show progress on stderr.
//!
//! A dataset and a model of a built-in object, then a moving-object reaching run:
//!
//! ```no_run
//! use nmf_pipeline::eval::{CloudSource, ReachRequest, reach};
//! use nmf_pipeline::generate::{GenerateRequest, generate};
//! use nmf_pipeline::train::{TrainRequest, train};
//! use nmf_pipeline::{Config, Mode, ObjectRef};
//!
//! # fn main() -> nmf_pipeline::Result<()> {
//! let config = Config::default(); // or Config::load(path), as `nmf --config`
//! let mut data = GenerateRequest::new(ObjectRef::new("box_a", 1.0), "data");
//! data.trajectories = Some(2_000);
//! let dataset = generate(&config, &data)?;
//! println!("{} trajectories", dataset.manifest.counts.accepted);
//! let model = train(
//!     &config,
//!     &TrainRequest {
//!         data: vec!["data".into()],
//!         out: "model".into(),
//!         epochs: Some(2),
//!         resume: false,
//!         devices: Vec::new(),
//!         seed: None,
//!     },
//! )?;
//! println!("validation L1 {:?}", model.metrics.last().map(|m| m.val_path_l1));
//! let run = reach(
//!     &config,
//!     &ReachRequest {
//!         model: Some("model".into()),
//!         object: None,
//!         mode: Mode::Dynamic,
//!         episodes: 5,
//!         steps: None,
//!         seed: None,
//!         out: "reach".into(),
//!         oracle: false,
//!         cloud: CloudSource::Surface,
//!         record: false,
//!     },
//! )?;
//! println!("reached {}/{}", run.summary.reached, run.summary.episodes);
//! # Ok(())
//! # }
//! ```

pub mod config;
pub mod costmap;
pub mod demo;
mod error;
pub mod eval;
pub mod experiment;
pub mod generate;
pub mod grasps;
pub mod objects;
mod once;
pub mod report;
pub mod robot;
pub mod train;

pub use config::Config;
pub use error::{Context, Error, Result};
/// Static object, or one moving (reaching runs, grasp trials).
pub use nmf_sim::Mode;
pub use robot::load_robot;

/// The error of a recording asked of a build without the Rerun SDK.
pub const NO_RERUN: &str = "this nmf was built without Rerun recordings; rebuild it with `cargo build --release --features rerun`";

/// An object as a user names it: a built-in name or an OBJ/STL/DAE path, and the factor its
/// mesh coordinates are multiplied by (0.001 for a mesh in millimetres).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObjectRef {
    pub name: String,
    pub scale: f64,
}

impl ObjectRef {
    pub fn new(name: impl Into<String>, scale: f64) -> ObjectRef {
        ObjectRef {
            name: name.into(),
            scale,
        }
    }

    /// The object, its mesh checked; its warnings (not watertight, …) are logged.
    pub fn load(&self) -> Result<nmf_core::Object> {
        let object = nmf_core::Object::resolve(&self.name, self.scale)?;
        for w in object.warnings() {
            log::warn!("{}: {w}", object.name());
        }
        Ok(object)
    }

    /// The object given, else the one the model was trained on (its first dataset's).
    pub fn or_trained(given: Option<&ObjectRef>, field: &nmf_model::ValueField) -> ObjectRef {
        match given {
            Some(o) => o.clone(),
            None => {
                let (name, scale) = field.training_object();
                ObjectRef { name, scale }
            }
        }
    }
}

/// Reads a JSON result file.
pub(crate) fn read_json<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::json(path, e))
}
