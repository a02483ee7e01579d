//! Stages the demo and the experiments run once: each is skipped when its output is
//! complete, and generation and training resume a run that was cut off.

use std::path::Path;

use nmf_plan::PlannerKind;
use nmf_sim::Mode;

use crate::ObjectRef;
use crate::config::Config;
use crate::error::Result;
use crate::eval::{ReachRequest, reach};
use crate::generate::{GenerateRequest, generate};
use crate::train::{TrainRequest, train};

/// A dataset of `object` in `data` unless a finished one is there; resumes a partial one.
pub(crate) fn dataset(
    config: &Config,
    object: &ObjectRef,
    trajectories: u64,
    planner: Option<PlannerKind>,
    data: &Path,
) -> Result<()> {
    if data.join("manifest.json").exists() {
        return Ok(());
    }
    let mut request = GenerateRequest::new(object.clone(), data);
    request.trajectories = Some(trajectories);
    request.planner = planner;
    request.resume = data.exists();
    generate(config, &request).map(|_| ())
}

/// The model in `model` trained on `data` up to `epochs`, unless it has them; resumes from
/// its last checkpoint.
pub(crate) fn model(config: &Config, data: &Path, model: &Path, epochs: usize) -> Result<()> {
    if nmf_model::ValueField::load(model).is_ok_and(|f| f.description.epochs >= epochs) {
        return Ok(());
    }
    let request = TrainRequest {
        data: vec![data.to_path_buf()],
        out: model.to_path_buf(),
        epochs: Some(epochs),
        resume: model.join(nmf_model::checkpoint::DESCRIPTION).exists(),
        devices: Vec::new(),
        seed: None,
    };
    train(config, &request).map(|_| ())
}

/// Who reaches: the learned cost of a model, or the oracle on an object.
pub(crate) enum Reacher<'a> {
    Model(&'a Path),
    Oracle(&'a ObjectRef),
}

/// Reaching episodes into `out` unless its summary is there.
pub(crate) fn reaching(
    config: &Config,
    reacher: Reacher<'_>,
    mode: Mode,
    episodes: usize,
    steps: usize,
    out: &Path,
) -> Result<()> {
    if out.join("summary.json").exists() {
        return Ok(());
    }
    let (model, object) = match reacher {
        Reacher::Model(m) => (Some(m.to_path_buf()), None),
        Reacher::Oracle(o) => (None, Some(o.clone())),
    };
    let request = ReachRequest {
        oracle: model.is_none(),
        model,
        object,
        mode,
        episodes,
        steps: Some(steps),
        seed: None,
        out: out.to_path_buf(),
        cloud: crate::eval::CloudSource::Surface,
        record: false,
    };
    reach(config, &request).map(|_| ())
}
