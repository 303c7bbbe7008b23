/// Errors of the core: invalid parameters or buffers. The pixel math itself never fails.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CoreError {
    /// A parameter is outside its valid range.
    #[error("invalid parameter {name} = {}: {expected}", short(*value))]
    InvalidParam {
        /// The parameter's name, as in [`crate::Params`] and the CLI flag.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// The valid range, in words.
        expected: &'static str,
    },
    /// A buffer does not match the stated width, height, channels or stride.
    #[error("invalid image buffer: {0}")]
    InvalidBuffer(String),
    /// A reference operator's own parameter is unknown or out of range.
    #[error(transparent)]
    OperatorParam(#[from] crate::operators::ParamError),
}

/// A value as a person reads it: `1e308`, not 309 digits.
fn short(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}
