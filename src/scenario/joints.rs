//! Per-joint tables: maps keyed by the joint's name in the MJCF
//! (`mjcf/README.md`), with the built-in defaults of the known joints.

use super::ScenarioError;
use crate::control::{C1Params, OpenLoopParams, PidParams};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The joints with built-in defaults: those of the built-in hardware
/// (the shipped excavator front's, `config.rs`), in its order. Another
/// joint needs complete tables in the scenario.
pub fn builtin_joints() -> impl Iterator<Item = &'static str> {
    super::config::BUILTIN_ACTUATORS
        .iter()
        .map(|(name, _)| *name)
}

fn is_builtin(joint: &str) -> bool {
    builtin_joints().any(|j| j == joint)
}

/// Keys of the machine table that are not joints (a joint may not be named
/// like one of them).
pub const MACHINE_KEYS: [&str; 7] = [
    "mjcf",
    "tank_pressure_pa",
    "edge_linearisation",
    "force_output",
    "fluid",
    "build",
    "tolerances",
];

/// Keys of `[controller.nominal]` that are not joints.
pub const NOMINAL_KEYS: [&str; 9] = [
    "bulk_modulus_pa",
    "air_fraction",
    "polytropic_index",
    "tank_pressure_pa",
    "supply_pressure_pa",
    "position_noise_sigma_m",
    "pressure_noise_sigma_pa",
    "io_latency_s",
    "rated_payload_kg",
];

/// A type that is kept per joint, with its table's key and the defaults
/// of each known joint.
pub trait JointParams: Clone + PartialEq + Serialize {
    /// The key of the map, e.g. `controller.c1`.
    const KEY: &'static str;
    /// The built-in defaults of `joint`, if it is a known joint.
    fn defaults_of(joint: &str) -> Option<Self>;
}

impl JointParams for C1Params {
    const KEY: &'static str = "controller.c1";
    /// Today the same gains on every known joint (the shipped scenarios tune
    /// them per joint); a joint-specific default goes here.
    fn defaults_of(joint: &str) -> Option<Self> {
        is_builtin(joint).then(C1Params::default)
    }
}

impl JointParams for PidParams {
    const KEY: &'static str = "controller.pid";
    fn defaults_of(joint: &str) -> Option<Self> {
        is_builtin(joint).then(PidParams::default)
    }
}

impl JointParams for OpenLoopParams {
    const KEY: &'static str = "controller.open_loop";
    /// No schedule (both ports closed).
    fn defaults_of(joint: &str) -> Option<Self> {
        is_builtin(joint).then(OpenLoopParams::default)
    }
}

/// One table per joint, keyed by joint name (`[controller.c1.boom]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Joints<T>(pub BTreeMap<String, T>);

impl<T: JointParams> Joints<T> {
    /// The built-in tables of every known joint.
    pub fn defaults() -> Self {
        Joints(
            builtin_joints()
                .filter_map(|j| T::defaults_of(j).map(|v| (j.to_string(), v)))
                .collect(),
        )
    }

    /// The parameters of `name`: the file's table merged onto that joint's
    /// defaults (the merge is done when the file is parsed). An error when
    /// the joint has neither a table nor defaults.
    pub fn joint(&self, name: &str) -> Result<T, ScenarioError> {
        self.0
            .get(name)
            .cloned()
            .ok_or_else(|| ScenarioError::Joint {
                key: format!("{}.{name}", T::KEY),
                message: format!(
                "joint `{name}` has no table and no built-in defaults (joints with defaults: {}); \
                 give a complete [{}.{name}] table",
                builtin_joints().collect::<Vec<_>>().join(", "),
                T::KEY
            ),
            })
    }

    /// The joint names with a table.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.0.keys().map(String::as_str)
    }
}

impl<T: JointParams> Default for Joints<T> {
    fn default() -> Self {
        Self::defaults()
    }
}
