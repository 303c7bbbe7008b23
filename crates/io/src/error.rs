use std::path::{Path, PathBuf};

/// Result type of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What went wrong reading or writing a file. Every variant names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The operating system refused or failed an operation. The message already holds the
    /// cause, so it is not also chained as [`std::error::Error::source`] (a report that walks
    /// the chain would print it twice).
    #[error("{}: {error}", path.display())]
    Io {
        /// The file (the user's path, never a temporary's).
        path: PathBuf,
        /// The underlying error.
        error: std::io::Error,
    },
    /// The file is not a valid file of its format (bad magic, corrupt or truncated data).
    #[error("{}: {message}{}", path.display(), at.map(|o| format!(" (at byte {o})")).unwrap_or_default())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, in words.
        message: String,
        /// The byte offset where the problem was found, when known.
        at: Option<u64>,
    },
    /// The file is valid but uses a feature this build cannot decode or encode.
    #[error("{}: unsupported: {message}", path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// The feature, in words.
        message: String,
    },
    /// A size in the file exceeds a decode limit ([`crate::Limits`]).
    #[error("{}: {what} {value} exceeds the limit of {limit} (raise it with --limits)", path.display())]
    Limit {
        /// The file.
        path: PathBuf,
        /// Which limit: "width", "height", "pixel count" or "allocation (bytes)".
        what: &'static str,
        /// The value the file asks for.
        value: u64,
        /// The limit in force.
        limit: u64,
    },
    /// The caller passed inconsistent arguments (row length, channels, ...).
    #[error("{}: {message}", path.display())]
    Usage {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: &Path, error: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            error,
        }
    }

    /// The operating system's error, when this is an [`Error::Io`].
    pub fn io_error(&self) -> Option<&std::io::Error> {
        match self {
            Error::Io { error, .. } => Some(error),
            _ => None,
        }
    }

    /// A format error on `path`, optionally at byte offset `at`.
    pub fn format(path: &Path, message: impl Into<String>, at: Option<u64>) -> Self {
        Error::Format {
            path: path.to_path_buf(),
            message: message.into(),
            at,
        }
    }

    /// An unsupported-feature error on `path`.
    pub fn unsupported(path: &Path, message: impl Into<String>) -> Self {
        Error::Unsupported {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    /// A usage error about `path`.
    pub fn usage(path: &Path, message: impl Into<String>) -> Self {
        Error::Usage {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    /// A truncated-file error: the file ended at `at` while `what` was being read.
    pub fn truncated(path: &Path, what: &str, at: Option<u64>) -> Self {
        Error::format(
            path,
            format!("file is truncated: it ends inside {what}"),
            at,
        )
    }
}
