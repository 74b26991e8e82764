//! Errors of the engine. Every fallible call returns [`Error`]; the bindings turn
//! [`Error::InvalidArgument`] into `ValueError` naming the argument, so no panic and no
//! anonymous failure ever reaches Python.

/// What went wrong, with the name of the argument at fault where there is one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// An argument has the wrong shape, a non-finite value, or a value out of range.
    #[error("{name}: {msg}")]
    InvalidArgument { name: String, msg: String },
    /// Bytes that are not a saved learner of a format this build reads.
    #[error("cannot load state: {0}")]
    Decode(String),
    /// The call was interrupted (a signal arrived, see [`crate::interrupt`]); the learner is
    /// as it was before the call.
    #[error("interrupted")]
    Interrupted,
}

/// Shorthand for the engine's results.
pub type Result<T> = std::result::Result<T, Error>;

/// Builds an [`Error::InvalidArgument`].
pub fn invalid(name: impl Into<String>, msg: impl Into<String>) -> Error {
    Error::InvalidArgument {
        name: name.into(),
        msg: msg.into(),
    }
}

/// Checks that `values` has `expected` entries, all finite.
pub fn check_vector(name: &str, values: &[f64], expected: usize) -> Result<()> {
    if values.len() != expected {
        return Err(invalid(
            name,
            format!("expected {expected} values, got {}", values.len()),
        ));
    }
    check_finite(name, values)
}

/// Checks that every entry of `values` is finite.
pub fn check_finite(name: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(invalid(
            name,
            format!("expected finite values, got {} at index {i}", values[i]),
        )),
        None => Ok(()),
    }
}
