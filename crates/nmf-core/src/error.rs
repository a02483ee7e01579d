use std::path::PathBuf;

/// Errors of the core crate. Every variant names what it is about (a file, a parameter)
/// so that the CLI can print it as it is.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {error}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        error: std::io::Error,
    },
    /// An output directory is locked by another run (see [`crate::io::lock_dir`]).
    #[error("{}: another run is writing into this directory; wait for it or choose another", path.display())]
    Busy { path: PathBuf },
    /// A mesh (file or built-in) is unusable.
    #[error("{source_name}: {message}")]
    Mesh {
        source_name: String,
        message: String,
    },
    /// A mesh file that its parser rejects (the parser's error, kept).
    #[error("{source_name}: malformed {format}: {source}")]
    Malformed {
        source_name: String,
        /// "OBJ" or "STL".
        format: &'static str,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A parameter is out of its valid range.
    #[error("invalid {name}: {message}")]
    InvalidParameter { name: &'static str, message: String },
    /// A rotation representation does not define a rotation (zero or parallel columns,
    /// non-finite numbers).
    #[error("degenerate rotation representation: {0}")]
    DegenerateRotation(String),
}

impl Error {
    pub(crate) fn mesh(source_name: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Mesh {
            source_name: source_name.into(),
            message: message.into(),
        }
    }

    pub(crate) fn param(name: &'static str, message: impl Into<String>) -> Self {
        Error::InvalidParameter {
            name,
            message: message.into(),
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
