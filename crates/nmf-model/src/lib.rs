//! The learned fields of Neural Motion Fields: for an object's point cloud and a gripper
//! pose, the **path-length field** predicts the remaining path length to a grasp and the
//! **collision field** the probability that the gripper collides with the object.
//!
//! Each field is a DGCNN encoder and an MLP head in burn ([`net`]; 8 × 128 heads by
//! default, the paper's 20 × 256 in the configuration); [`train()`] fits both on datasets
//! of `nmf-data` and writes checkpoints ([`checkpoint`]: safetensors weights + a JSON
//! description); [`ValueField`] is the controller's side: the cloud is encoded once,
//! folded into the first layer, and thousands of poses are evaluated (with the gradient
//! of the grasp cost) by a fused f32 kernel, which on the CPU also runs the heads'
//! training passes ([`backprop`]).

pub mod backprop;
pub mod checkpoint;
pub mod config;
pub mod data;
pub mod device;
mod flush;
pub mod infer;
mod kernel;
mod matmul;
pub mod metrics;
pub mod net;
pub mod train;
pub mod weights;

pub use checkpoint::Description;
pub use config::{LrSchedule, ModelConfig, PathOutput, TrainConfig};
pub use device::DeviceKind;
pub use infer::{Answer, Embedded, Precision, Prediction, ValueField, answer};
pub use train::{EpochMetrics, TrainOptions, train};

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An invalid architecture or recipe; names the key.
    #[error("{0}")]
    Config(String),
    /// A dataset that cannot be trained on.
    #[error("{0}")]
    Data(String),
    /// A missing, truncated or mismatched checkpoint.
    #[error("{0}")]
    Checkpoint(String),
    /// A pose the fields cannot take (beyond float32's range).
    #[error("{0}")]
    Pose(String),
    /// The loss became NaN or infinite.
    #[error("{0}")]
    Diverged(String),
    /// A model file that cannot be created, read or renamed (the I/O error, kept).
    #[error("{}: {source}", path.display())]
    File {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Weights that are not a safetensors file (safetensors' error, kept).
    #[error("{}: not a safetensors file: {source}", path.display())]
    Safetensors {
        path: std::path::PathBuf,
        #[source]
        source: safetensors::SafeTensorError,
    },
    /// Weights that safetensors cannot encode.
    #[error("cannot encode the weights: {0}")]
    Encode(#[source] safetensors::SafeTensorError),
    /// A `model.json` that does not parse (serde_json's error, kept).
    #[error("{}: not a model description: {source}", path.display())]
    Description {
        path: std::path::PathBuf,
        #[source]
        source: serde_json::Error,
    },
    /// An optimiser state burn cannot read or write (burn's error, kept).
    #[error("{}: not an optimiser state of this model: {source}", path.display())]
    OptimizerState {
        path: std::path::PathBuf,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A dataset that cannot be read (its own error, kept as the cause).
    #[error(transparent)]
    Dataset(#[from] nmf_data::Error),
    /// A file that cannot be written, or an output directory another run holds.
    #[error(transparent)]
    Core(#[from] nmf_core::Error),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
