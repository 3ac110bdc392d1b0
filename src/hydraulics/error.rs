//! Parameter validation errors.
//!
//! Every variant names the configuration key it is about, written as a path
//! relative to the `\[hydraulics\]` table (`actuators[1].cylinder.bore_m`,
//! `supply.relief_cracking_pa`), so the message needs no guessing.

/// A hydraulic parameter that is out of its allowed range or inconsistent
/// with another one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A single value outside its allowed range (NaN and infinities are out
    /// of every range unless `allowed` says otherwise).
    #[error("{key} = {value} is out of range (allowed: {allowed})")]
    OutOfRange {
        key: String,
        value: f64,
        allowed: &'static str,
    },
    /// Two values that are each fine but do not fit together.
    #[error("{key} = {value} {detail}")]
    Inconsistent {
        key: String,
        value: f64,
        detail: String,
    },
    /// A list that must not be empty.
    #[error("{key}: {detail}")]
    Missing { key: String, detail: &'static str },
}

impl ParamError {
    /// The configuration key the error is about.
    pub fn key(&self) -> &str {
        match self {
            ParamError::OutOfRange { key, .. }
            | ParamError::Inconsistent { key, .. }
            | ParamError::Missing { key, .. } => key,
        }
    }

    /// The same error with `prefix.` put in front of its key.
    pub(crate) fn prefixed(self, prefix: &str) -> Self {
        let join = |key: String| format!("{prefix}.{key}");
        match self {
            ParamError::OutOfRange {
                key,
                value,
                allowed,
            } => ParamError::OutOfRange {
                key: join(key),
                value,
                allowed,
            },
            ParamError::Inconsistent { key, value, detail } => ParamError::Inconsistent {
                key: join(key),
                value,
                detail,
            },
            ParamError::Missing { key, detail } => ParamError::Missing {
                key: join(key),
                detail,
            },
        }
    }
}

/// `value` must be finite and > 0.
pub(crate) fn positive(key: &str, value: f64) -> Result<(), ParamError> {
    check(key, value, value.is_finite() && value > 0.0, "> 0, finite")
}

/// `value` must be finite and >= 0.
pub(crate) fn non_negative(key: &str, value: f64) -> Result<(), ParamError> {
    check(
        key,
        value,
        value.is_finite() && value >= 0.0,
        ">= 0, finite",
    )
}

/// `value` must lie in `[0, 1)`.
pub(crate) fn fraction(key: &str, value: f64) -> Result<(), ParamError> {
    check(key, value, (0.0..1.0).contains(&value), "[0, 1)")
}

/// `ok` must hold for `value`; otherwise report `allowed`.
pub(crate) fn check(
    key: &str,
    value: f64,
    ok: bool,
    allowed: &'static str,
) -> Result<(), ParamError> {
    if ok {
        Ok(())
    } else {
        Err(ParamError::OutOfRange {
            key: key.to_string(),
            value,
            allowed,
        })
    }
}
