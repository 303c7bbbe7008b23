//! Python exceptions for the Rust error kinds.
//!
//! `hdrtm_io::Error::Format` and `Unsupported` become [`FormatError`], `Limit` becomes
//! [`LimitError`] (both `ValueError`s), `Io` becomes the `OSError` subclass for its errno
//! (`FileNotFoundError`, `PermissionError`, ...), and core errors, bad arguments and a
//! file-to-file run's own errors (`hdrtm_pipeline::Error`) become `ValueError`. Each exception
//! names the file in its message and, where there is one, in its `filename` attribute.

use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use std::path::Path;

pyo3::create_exception!(
    hdrtm,
    FormatError,
    PyValueError,
    "The file is not a valid file of its format (bad magic number, corrupt or truncated \
     data), or uses a feature this build cannot decode. `filename` names the file."
);
pyo3::create_exception!(
    hdrtm,
    LimitError,
    PyValueError,
    "A size in the file exceeds a decode limit (width, height, pixel count or allocation). \
     `filename` names the file."
);

fn with_filename(py: Python<'_>, err: PyErr, path: &Path) -> PyErr {
    // Best effort: the message already names the file.
    let _ = err
        .value(py)
        .setattr("filename", path.to_string_lossy().as_ref());
    err
}

/// The Python exception for an I/O-crate error.
pub fn io_error(py: Python<'_>, e: hdrtm_io::Error) -> PyErr {
    use hdrtm_io::Error;
    match &e {
        Error::Io {
            path,
            error: source,
        } => match source.raw_os_error() {
            // OSError(errno, strerror, filename) picks the subclass for the errno itself.
            Some(errno) => {
                let text = source.to_string();
                let strerror = text
                    .rsplit_once(" (os error")
                    .map_or(text.as_str(), |(s, _)| s)
                    .to_string();
                PyOSError::new_err((errno, strerror, path.to_string_lossy().into_owned()))
            }
            None => {
                let err: PyErr = std::io::Error::new(source.kind(), e.to_string()).into();
                with_filename(py, err, path)
            }
        },
        Error::Format { path, .. } | Error::Unsupported { path, .. } => {
            with_filename(py, FormatError::new_err(e.to_string()), path)
        }
        Error::Limit { path, .. } => with_filename(py, LimitError::new_err(e.to_string()), path),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// A `ValueError` for an invalid parameter or buffer.
pub fn core_error(e: hdrtm_core::CoreError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// What a computation that runs without the GIL can fail with; turned into a Python
/// exception once the GIL is held again.
#[derive(Debug)]
pub enum Failure {
    Core(hdrtm_core::CoreError),
    Io(hdrtm_io::Error),
    /// A file-to-file run's error (`hdrtm_pipeline`).
    Pipeline(hdrtm_pipeline::Error),
}

impl From<hdrtm_core::CoreError> for Failure {
    fn from(e: hdrtm_core::CoreError) -> Self {
        Failure::Core(e)
    }
}

impl From<hdrtm_io::Error> for Failure {
    fn from(e: hdrtm_io::Error) -> Self {
        Failure::Io(e)
    }
}

impl From<hdrtm_pipeline::Error> for Failure {
    fn from(e: hdrtm_pipeline::Error) -> Self {
        Failure::Pipeline(e)
    }
}

/// The Python exception for a file-to-file run's error: the I/O crate's as [`io_error`], any
/// other a `ValueError` (its message names the file).
pub fn pipeline_error(py: Python<'_>, e: hdrtm_pipeline::Error) -> PyErr {
    match e {
        hdrtm_pipeline::Error::Io(e) => io_error(py, e),
        e => PyValueError::new_err(e.to_string()),
    }
}

impl Failure {
    pub fn into_py(self, py: Python<'_>) -> PyErr {
        match self {
            Failure::Core(e) => core_error(e),
            Failure::Io(e) => io_error(py, e),
            Failure::Pipeline(e) => pipeline_error(py, e),
        }
    }
}
