use std::path::{Path, PathBuf};

/// Result type of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Why a run failed. Every variant names the file. As in [`hdrtm_io::Error`], a message that
/// already holds its cause does not also chain it as [`std::error::Error::source`] (a report
/// that walks the chain would print it twice).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Reading or writing a file failed.
    #[error(transparent)]
    Io(#[from] hdrtm_io::Error),
    /// The parameters, or the estimate made from the file, are invalid.
    #[error("{}: {error}", path.display())]
    Core {
        /// The input.
        path: PathBuf,
        /// The core's error.
        error: hdrtm_core::CoreError,
    },
    /// The job asks for something this input cannot do (`--supersample` with a size that
    /// is not a multiple of it).
    #[error("{}: {message}", path.display())]
    Usage {
        /// The input.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The file changed between two passes over it.
    #[error("{}: the file changed between {passes} passes ({}×{} became {}×{})", path.display(), was.0, was.1, now.0, now.1)]
    Changed {
        /// The input.
        path: PathBuf,
        /// "the two" (the default operator) or "two" (the others, which may take more).
        passes: &'static str,
        /// Width and height in the earlier pass.
        was: (usize, usize),
        /// Width and height now.
        now: (usize, usize),
    },
    /// A parameter file could not be read or holds no parameters.
    #[error("{}: {message}", path.display())]
    ParamsFile {
        /// The parameter file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// ffmpeg or ffprobe could not read or write a video (or is missing).
    #[error("{}: {message}", path.display())]
    Video {
        /// The video (input or output).
        path: PathBuf,
        /// What went wrong, with ffmpeg's last messages.
        message: String,
    },
    /// A stage of the run stopped without saying why (a bug, not a property of the file).
    #[error("{}: {message}", path.display())]
    Internal {
        /// The input.
        path: PathBuf,
        /// What happened.
        message: String,
    },
}

impl Error {
    /// A core error about `path`.
    pub fn core(path: &Path, error: hdrtm_core::CoreError) -> Self {
        Error::Core {
            path: path.to_path_buf(),
            error,
        }
    }

    /// A usage error about `path`.
    pub fn usage(path: &Path, message: impl Into<String>) -> Self {
        Error::Usage {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    /// The operating system's error, when reading or writing failed with one.
    pub fn io_error(&self) -> Option<&std::io::Error> {
        match self {
            Error::Io(e) => e.io_error(),
            _ => None,
        }
    }
}
