//! The one error type of the `facecap` crate. Every variant names the offending file, key or value.

use std::path::PathBuf;

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A text file (`.pts`, CSV manifest, ...) that does not parse; `line` is 1-based.
    #[error("{path}:{line}: {msg}")]
    Parse { path: PathBuf, line: usize, msg: String },
    #[error("{path}: cannot read image: {msg}")]
    Image { path: PathBuf, msg: String },
    /// A hyperparameter outside its valid range, caught by a `*Params::check`.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParam {
        name: &'static str,
        value: String,
        reason: String,
    },
    /// A configuration file error naming the key.
    #[error("{path}: key `{key}`: {msg}")]
    Config { path: PathBuf, key: String, msg: String },
    #[error("{path}: model file: {msg}")]
    ModelFile { path: PathBuf, msg: String },
    #[error("dataset {path}: {msg}")]
    Dataset { path: PathBuf, msg: String },
    /// Shapes or arrays whose sizes do not agree.
    #[error("dimension mismatch in {context}: expected {expected}, got {got}")]
    Dimension {
        context: String,
        expected: usize,
        got: usize,
    },
    /// A video or frame folder that cannot be opened or decoded (frame numbers are 0-based).
    #[error("{path}: video: {msg}")]
    Video { path: PathBuf, msg: String },
    /// A numerical routine that could not produce an answer (singular system, no convergence).
    #[error("numerical failure in {context}: {msg}")]
    Numerical { context: String, msg: String },
    /// Input the depth reconstruction cannot use (too few frames, no parallax, mixed sizes).
    #[error("depth reconstruction: {msg}")]
    Depth { msg: String },
}

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    pub fn parse(path: impl Into<PathBuf>, line: usize, msg: impl Into<String>) -> Self {
        Error::Parse {
            path: path.into(),
            line,
            msg: msg.into(),
        }
    }

    pub fn invalid(name: &'static str, value: impl std::fmt::Display, reason: impl Into<String>) -> Self {
        Error::InvalidParam {
            name,
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    pub fn numerical(context: impl Into<String>, msg: impl Into<String>) -> Self {
        Error::Numerical {
            context: context.into(),
            msg: msg.into(),
        }
    }
}
