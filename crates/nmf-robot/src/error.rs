/// Errors of the robot crate; each names its source (a URDF file, a joint, a link).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The URDF cannot be read, parsed, or does not form a usable serial chain.
    #[error("{source_name}: {message}")]
    Urdf {
        source_name: String,
        message: String,
    },
    /// The URDF text does not parse (urdf-rs's error, kept).
    #[error("{source_name}: malformed URDF: {source}")]
    Malformed {
        source_name: String,
        #[source]
        source: urdf_rs::UrdfError,
    },
    /// A mesh a URDF's collision geometry names cannot be used (nmf-core's error, kept).
    #[error("{source_name}: {what}: {source}")]
    Mesh {
        source_name: String,
        what: String,
        #[source]
        source: nmf_core::Error,
    },
    /// The URDF file cannot be read.
    #[error("{source_name}: {source}")]
    Read {
        source_name: String,
        #[source]
        source: std::io::Error,
    },
    /// A configuration or parameter is unusable.
    #[error("invalid {name}: {message}")]
    InvalidParameter { name: &'static str, message: String },
}

impl Error {
    pub(crate) fn urdf(source_name: &str, message: impl Into<String>) -> Self {
        Error::Urdf {
            source_name: source_name.to_string(),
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
