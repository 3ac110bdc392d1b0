//! Errors of the control module. Each variant carries its context so the
//! message needs no guessing; no dependency's error type leaks out.

use thiserror::Error;

/// A configuration value outside its allowed range.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{key} must be {allowed}, got {got}")]
pub struct ConfigError {
    /// Full key path, e.g. `controller.c1.kappa`.
    pub key: String,
    /// Allowed range in words, e.g. `> 0`.
    pub allowed: String,
    /// The offending value, printed.
    pub got: String,
}

/// Everything that can go wrong when building or starting a controller or a trajectory.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControlError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("observer is not stable: {detail}")]
    ObserverUnstable { detail: String },
    #[error("initial tracking error {error_m} m is outside the funnel [{lower_m}, {upper_m}] m at t = {t_s} s; set controller.c1.l0_m = \"auto\" or a larger value")]
    InitialErrorOutsideFunnel {
        error_m: f64,
        lower_m: f64,
        upper_m: f64,
        t_s: f64,
    },
    #[error("point (x = {x_m} m, z = {z_m} m) is unreachable: wrist at distance {distance_m} m from the boom pivot, reachable [{min_m}, {max_m}] m")]
    Unreachable {
        x_m: f64,
        z_m: f64,
        distance_m: f64,
        min_m: f64,
        max_m: f64,
    },
    #[error("joint {joint} angle {q_rad} rad is outside its limits [{lo_rad}, {hi_rad}] rad at (x = {x_m} m, z = {z_m} m)")]
    JointLimit {
        joint: usize,
        q_rad: f64,
        lo_rad: f64,
        hi_rad: f64,
        x_m: f64,
        z_m: f64,
    },
    #[error("trajectory: {detail}")]
    Trajectory { detail: String },
}

/// Helper for `validate()`: fail with the key path if `ok` is false or `value` is not finite.
pub(crate) fn check(
    prefix: &str,
    key: &str,
    value: f64,
    ok: bool,
    allowed: &str,
) -> Result<(), ConfigError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ConfigError {
            key: join_key(prefix, key),
            allowed: allowed.to_string(),
            got: format!("{value}"),
        })
    }
}

pub(crate) fn join_key(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}
