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

/// An error and its causes, outermost first, joined by ": ", as a person reads them; a
/// cause whose text its parent already includes (an error that names its source in its
/// own message) is not said twice.
pub fn explain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut parent = out.clone();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !parent.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
        parent = text;
        cause = c.source();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("outer: {0}")]
    struct Says(#[source] std::io::Error);

    #[derive(Debug, thiserror::Error)]
    #[error("outer")]
    struct Keeps(#[source] std::io::Error);

    #[test]
    fn explain_says_each_cause_once() {
        let io = || std::io::Error::other("disk full");
        assert_eq!(explain(&Says(io())), "outer: disk full");
        assert_eq!(explain(&Keeps(io())), "outer: disk full");
    }
}
