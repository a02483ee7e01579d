//! The pipeline's error: the stage crates' errors kept as causes, bad requests and
//! configuration values named by their key, and what a stage was doing when it failed.

use std::path::{Path, PathBuf};

/// Errors of the pipeline's stages.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A configuration value or a request's argument is out of range, or the inputs do
    /// not fit together; the message names the key or argument.
    #[error("{0}")]
    Invalid(String),
    /// A configuration value out of its range, as a stage crate's validation says.
    #[error(transparent)]
    OutOfRange(#[from] nmf_core::check::OutOfRange),
    #[error(transparent)]
    Core(#[from] nmf_core::Error),
    #[error(transparent)]
    Robot(#[from] nmf_robot::Error),
    #[error(transparent)]
    Grasp(#[from] nmf_grasp::Error),
    #[error(transparent)]
    Data(#[from] nmf_data::Error),
    #[error(transparent)]
    Model(#[from] nmf_model::Error),
    #[error(transparent)]
    Mpc(#[from] nmf_mpc::Error),
    #[error(transparent)]
    Sim(#[from] nmf_sim::Error),
    #[error(transparent)]
    Viz(#[from] nmf_viz::Error),
    /// A file or directory could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A JSON result file that does not parse, or a value that does not serialise.
    #[error("{}: {source}", path.display())]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    /// A configuration file's TOML.
    #[error("{0}")]
    Toml(#[from] toml::de::Error),
    /// A configuration that does not serialise as TOML.
    #[error("the configuration does not serialise as TOML: {0}")]
    TomlWrite(#[from] toml::ser::Error),
    /// What the stage was doing, and why it failed.
    #[error("{context}")]
    Context {
        context: String,
        #[source]
        source: Box<Error>,
    },
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Error {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn json(path: &Path, source: serde_json::Error) -> Error {
        Error::Json {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// What a stage was doing when an error happened, kept above it as its context.
pub trait Context<T> {
    fn context(self, context: impl Into<String>) -> Result<T>;
    fn with_context<S: Into<String>>(self, context: impl FnOnce() -> S) -> Result<T>;
}

impl<T, E: Into<Error>> Context<T> for std::result::Result<T, E> {
    fn context(self, context: impl Into<String>) -> Result<T> {
        self.map_err(|e| Error::Context {
            context: context.into(),
            source: Box::new(e.into()),
        })
    }

    fn with_context<S: Into<String>>(self, context: impl FnOnce() -> S) -> Result<T> {
        self.map_err(|e| Error::Context {
            context: context().into(),
            source: Box::new(e.into()),
        })
    }
}

/// Returns an [`Error::Invalid`] with a formatted message.
macro_rules! invalid {
    ($($t:tt)*) => {
        return Err($crate::Error::Invalid(format!($($t)*)))
    };
}
pub(crate) use invalid;
