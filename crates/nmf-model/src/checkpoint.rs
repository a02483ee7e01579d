//! A model directory: `model.safetensors` (both fields' weights, PyTorch layout, names in
//! [`crate::weights`]), `model.json` (the [`Description`]: architecture, normalisation,
//! datasets, training state and metrics, the weights' SHA-256), `optimizer.bin` (burn's
//! Adam state, for `--resume`) and `metrics.csv`.
//!
//! A save is all or nothing: the new weights and optimiser state are written in full
//! beside the old ones (`*.next`), then `model.json`, which names their checksums (and
//! carries its own), is renamed over the old one — the one rename that switches the
//! checkpoint — and only then do the `.next` files take their final names. A save that
//! fails before the switch (a full disk) leaves the previous checkpoint as it was; a
//! process killed after it leaves `.next` files that [`load`] and [`load_optimizer`]
//! finish moving into place.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use serde::{Deserialize, Serialize};

use crate::config::{ModelConfig, TrainConfig};
use crate::data::{DatasetRef, Normalisation};
use crate::train::EpochMetrics;
use crate::weights::{self, Array, Weights};
use crate::{Error, Result};
use nmf_data::files::sha256_hex as sha;

pub const FORMAT: &str = "nmf-model/1";
pub const WEIGHTS: &str = "model.safetensors";
pub const DESCRIPTION: &str = "model.json";
pub const OPTIMIZER: &str = "optimizer.bin";

/// `model.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Description {
    pub format: String,
    /// Checkpoints without `path_output` predate it and used softplus.
    #[serde(deserialize_with = "crate::config::checkpoint_model")]
    pub model: ModelConfig,
    /// Checkpoints without `lr_schedule` predate it and trained at a constant rate.
    #[serde(deserialize_with = "crate::config::checkpoint_train")]
    pub train: TrainConfig,
    pub seed: u64,
    pub normalisation: Normalisation,
    pub datasets: Vec<DatasetRef>,
    /// The depth camera whose views were among the training clouds
    /// (`train.partial_clouds` > 0); None for whole surfaces only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<nmf_core::camera::Camera>,
    /// Epochs and optimiser steps completed.
    pub epochs: usize,
    pub steps: u64,
    pub metrics: Vec<EpochMetrics>,
    pub weights_sha256: String,
    #[serde(default)]
    pub optimizer_sha256: Option<String>,
    /// SHA-256 of this description written with `sha256` empty; descriptions saved
    /// before it have none.
    #[serde(default)]
    pub sha256: Option<String>,
}

impl Description {
    /// The description of a model not yet trained (no epochs, metrics or checksums).
    pub fn untrained(
        model: ModelConfig,
        train: TrainConfig,
        seed: u64,
        normalisation: Normalisation,
        datasets: Vec<DatasetRef>,
    ) -> Description {
        Description {
            format: FORMAT.into(),
            model,
            train,
            seed,
            normalisation,
            datasets,
            camera: None,
            epochs: 0,
            steps: 0,
            metrics: Vec::new(),
            weights_sha256: String::new(),
            optimizer_sha256: None,
            sha256: None,
        }
    }

    /// The checksum [`save`] records in `sha256`.
    fn own_sha(&self) -> String {
        let blank = Description {
            sha256: Some(String::new()),
            ..self.clone()
        };
        sha(&serde_json::to_vec(&blank).expect("serialisable"))
    }
}

/// The checksum of `model.json` as stored: its text without the whitespace outside
/// strings (what `to_vec_pretty` adds to `to_vec`), the last `"sha256"` value (the
/// description's own, its last field) emptied. For the text [`save`] writes this is
/// [`Description::own_sha`]; unlike a checksum of the description read back, it does not
/// change when a later version adds a field with a default.
fn stored_sha(text: &[u8]) -> Option<String> {
    let (mut compact, mut in_string, mut escaped) = (Vec::with_capacity(text.len()), false, false);
    for &b in text {
        if in_string {
            if escaped {
                escaped = false;
            } else if b == b'\\' {
                escaped = true;
            } else if b == b'"' {
                in_string = false;
            }
        } else if b.is_ascii_whitespace() {
            continue;
        } else {
            in_string = b == b'"';
        }
        compact.push(b);
    }
    const KEY: &[u8] = b"\"sha256\":\"";
    let start = compact.windows(KEY.len()).rposition(|w| w == KEY)? + KEY.len();
    let end = start + compact[start..].iter().position(|&b| b == b'"')?;
    compact.drain(start..end);
    Some(sha(&compact))
}

/// The name a file of the next checkpoint has until the switch.
fn next_name(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}.next"))
}

/// Keeps an I/O error with the file it happened to.
fn file(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |source| Error::File {
        path: path.to_path_buf(),
        source,
    }
}

/// Keeps burn's error with the optimiser state it concerns.
pub(crate) fn optimizer_error<E: std::error::Error + Send + Sync + 'static>(
    path: &Path,
) -> impl Fn(E) -> Error + '_ {
    move |source| Error::OptimizerState {
        path: path.to_path_buf(),
        source: Box::new(source),
    }
}

fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    nmf_core::io::write_atomically(path, |w| w.write_all(bytes)).map_err(Error::from)
}

/// The safetensors bytes of `w`.
pub fn encode_weights(w: &Weights) -> Result<Vec<u8>> {
    let bytes: Vec<(String, Vec<u8>, Vec<usize>)> = w
        .iter()
        .map(|(k, a)| {
            let b = a.data.iter().flat_map(|v| v.to_le_bytes()).collect();
            (k.clone(), b, a.shape.clone())
        })
        .collect();
    let views = bytes
        .iter()
        .map(|(k, b, s)| {
            TensorView::new(Dtype::F32, s.clone(), b)
                .map(|v| (k.clone(), v))
                .map_err(Error::Encode)
        })
        .collect::<Result<Vec<_>>>()?;
    let mut info = HashMap::new();
    info.insert("format".to_string(), FORMAT.to_string());
    safetensors::serialize(views, Some(info)).map_err(Error::Encode)
}

/// Parses safetensors bytes into weights (any names; [`weights::check`] validates them).
pub fn decode_weights(bytes: &[u8], path: &Path) -> Result<Weights> {
    let st = SafeTensors::deserialize(bytes).map_err(|source| Error::Safetensors {
        path: path.to_path_buf(),
        source,
    })?;
    let mut out = Weights::new();
    for (name, view) in st.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(Error::Checkpoint(format!(
                "{}: tensor {name:?} is {:?}, expected F32",
                path.display(),
                view.dtype()
            )));
        }
        let data = view
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        out.insert(
            name,
            Array {
                shape: view.shape().to_vec(),
                data,
            },
        );
    }
    Ok(out)
}

/// Writes a model directory (created if needed), all or nothing (see the module's
/// documentation).
pub fn save(
    dir: &Path,
    desc: &mut Description,
    w: &Weights,
    optimizer: Option<&[u8]>,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(file(dir))?;
    let bytes = encode_weights(w)?;
    desc.weights_sha256 = sha(&bytes);
    desc.optimizer_sha256 = optimizer.map(sha);
    desc.sha256 = Some(desc.own_sha());
    let mut files = vec![(WEIGHTS, bytes.as_slice())];
    files.extend(optimizer.map(|o| (OPTIMIZER, o)));
    let staged = (|| {
        for (name, b) in &files {
            write_atomically(&next_name(dir, name), b)?;
        }
        let json = serde_json::to_vec_pretty(desc).expect("serialisable");
        write_atomically(&dir.join(DESCRIPTION), &json)
    })();
    if let Err(e) = staged {
        for (name, _) in &files {
            let _ = std::fs::remove_file(next_name(dir, name));
        }
        return Err(e);
    }
    for (name, _) in &files {
        std::fs::rename(next_name(dir, name), dir.join(name)).map_err(file(&dir.join(name)))?;
    }
    if optimizer.is_none() {
        let _ = std::fs::remove_file(dir.join(OPTIMIZER));
    }
    Ok(())
}

/// The bytes of `name` in `dir` that have checksum `want`: the file itself, or its
/// `.next` copy when a save was cut off after the switch (that copy is then moved into
/// place).
fn read_checked(dir: &Path, name: &str, want: &str, what: &str) -> Result<Option<Vec<u8>>> {
    let path = dir.join(name);
    let next = next_name(dir, name);
    if let Ok(bytes) = std::fs::read(&next)
        && sha(&bytes) == want
    {
        std::fs::rename(&next, &path).map_err(file(&path))?;
        return Ok(Some(bytes));
    }
    let bytes = read(&path, what)?;
    Ok((sha(&bytes) == want).then_some(bytes))
}

fn read(path: &Path, what: &str) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            Error::Checkpoint(format!("{}: missing ({what})", path.display()))
        } else {
            file(path)(e)
        }
    })
}

/// Reads and checks `model.json` alone.
pub fn read_description(dir: &Path) -> Result<Description> {
    let path = dir.join(DESCRIPTION);
    let text = read(&path, "not a model directory")?;
    let d: Description = serde_json::from_slice(&text).map_err(|source| Error::Description {
        path: path.clone(),
        source,
    })?;
    if d.format != FORMAT {
        return Err(Error::Checkpoint(format!(
            "{}: unknown format {:?} (expected {FORMAT})",
            path.display(),
            d.format
        )));
    }
    if let Some(want) = &d.sha256
        && Some(want) != stored_sha(&text).as_ref()
    {
        return Err(Error::Checkpoint(format!(
            "{}: its contents do not match its sha256 (altered after it was saved)",
            path.display()
        )));
    }
    d.model
        .validate()
        .and_then(|_| d.normalisation.validate())
        .map_err(|e| Error::Checkpoint(format!("{}: {e}", path.display())))?;
    if d.datasets.is_empty() {
        return Err(Error::Checkpoint(format!(
            "{}: names no dataset (the object the model was trained on)",
            path.display()
        )));
    }
    if let Some(r) = d
        .datasets
        .iter()
        .find(|r| !(r.scale.is_finite() && r.scale > 0.0))
    {
        return Err(Error::Checkpoint(format!(
            "{}: dataset {} has scale {}, not a finite positive factor",
            path.display(),
            r.dir.display(),
            r.scale
        )));
    }
    Ok(d)
}

/// Reads a model directory: description and weights, checked against each other.
pub fn load(dir: &Path) -> Result<(Description, Weights)> {
    let d = read_description(dir)?;
    let path = dir.join(WEIGHTS);
    let Some(bytes) = read_checked(dir, WEIGHTS, &d.weights_sha256, "the weights")? else {
        return Err(Error::Checkpoint(format!(
            "{}: does not match {} (truncated, altered, or from another save)",
            path.display(),
            DESCRIPTION
        )));
    };
    let w = decode_weights(&bytes, &path)?;
    weights::check(&w, &d.model)
        .map_err(|e| Error::Checkpoint(format!("{}: {e}", path.display())))?;
    Ok((d, w))
}

/// burn's Adam state (`optimizer.bin`), checked against the architecture and in a
/// canonical form: every state tensor must have the shape of the parameter its id names
/// (ids follow the layout order, [`crate::net`]), so another model's state is an error
/// here rather than a panic in burn's first step; and the tensors are written in name
/// order, since burn writes them in the order of a `HashMap` and the same training would
/// otherwise give other bytes on every run.
pub fn canonical_optimizer(bytes: Vec<u8>, cfg: &ModelConfig, path: &Path) -> Result<Vec<u8>> {
    let bad = |e: &dyn std::fmt::Display| {
        Error::Checkpoint(format!(
            "{}: not an optimiser state of this model: {e}",
            path.display()
        ))
    };
    let reader = burn_pack::Reader::from_bytes(burn_pack::Bytes::from_bytes_vec(bytes))
        .map_err(optimizer_error(path))?;
    let metadata = reader.metadata().clone();
    let scalars = reader.scalars().clone();
    let tensors = reader.into_tensors().map_err(optimizer_error(path))?;
    // burn's parameters hold the PyTorch layout's 2-D weights transposed.
    let shapes: Vec<Vec<usize>> = weights::layout(cfg)
        .into_iter()
        .map(|(_, mut s)| {
            s.reverse();
            s
        })
        .collect();
    for t in &tensors {
        let Some(id) = t.param_id else { continue };
        let want = (id as usize)
            .checked_sub(1)
            .and_then(|i| shapes.get(i))
            .ok_or_else(|| {
                bad(&format!(
                    "state {:?} names parameter {id}, which the model has not",
                    t.name
                ))
            })?;
        let got: Vec<usize> = t.shape.iter().copied().collect();
        if &got != want {
            return Err(bad(&format!(
                "state {:?} has shape {got:?}, its parameter {want:?}",
                t.name
            )));
        }
    }
    let mut writer = burn_pack::Writer::new(tensors);
    for (k, v) in &metadata {
        writer = writer.with_metadata(k, v);
    }
    for (k, v) in &scalars {
        writer = writer.with_scalar(k, *v);
    }
    let out = writer.into_bytes().map_err(optimizer_error(path))?;
    Ok(out.to_vec())
}

/// The optimiser state of a model directory, checked against its description.
pub fn load_optimizer(dir: &Path, d: &Description) -> Result<Vec<u8>> {
    let path: PathBuf = dir.join(OPTIMIZER);
    let mismatch = || {
        Error::Checkpoint(format!(
            "{}: does not match {DESCRIPTION} (truncated or altered)",
            path.display()
        ))
    };
    let want = d.optimizer_sha256.as_deref().ok_or_else(mismatch)?;
    read_checked(dir, OPTIMIZER, want, "optimiser state, needed to resume")?.ok_or_else(mismatch)
}
