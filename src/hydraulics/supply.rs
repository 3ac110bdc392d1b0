//! Supply: an ideal constant-pressure source, or a pressure-flow compound
//! (load-sensing) variable pump with a supply volume and a relief valve.
//!
//! Pump model (state: supply pressure `p_s`, delivered flow `Q_p`):
//!
//! `p_target = setpoint`, or `max(p_LS + margin, standby)`, capped at
//!  `max_pressure`, with `p_LS` the highest chamber pressure among the
//!  chambers whose spool is on the meter-in side (`s > 0`)            \[Pa\]
//!
//! `Q_ref = clamp(Q_draw + (p_target - p_s) Q_max / band, 0, Q_max)` \[m^3/s\]
//!
//! `tau_c Q_p' = Q_ref - Q_p`                                       \[m^3/s\]
//!
//! `p_s' = beta(p_s)/V_s (Q_p - sum Q_meter-in - Q_relief - c_l p_s)` \[Pa/s\]
//!
//! `Q_relief = K_r max(p_s - p_crack, 0)`, `K_r = Q_max / override` \[m^3/s\]
//!
//! `Q_draw` is the meter-in flow of the previous sub-step (flow matching, as
//! the electro-proportional SYDFEE's p/Q electronics do: no steady droop);
//! the proportional band sets how hard the swash plate is driven to fix a
//! pressure error (a full-flow swing per `band`). `c_l p_s` is the pump's
//! internal leakage (volumetric efficiency), which also lets a dead-headed
//! supply relax.
//!
//! Dynamics: with every valve closed the loop `beta/(V_s s)` through the lag
//! has `w_n = sqrt(K beta/(V_s tau_c))`, `K = Q_max/band`, and damping
//! `0.5 sqrt(V_s/(beta K tau_c))`: about 23 Hz and 0.11 with the defaults, a
//! lightly damped ring at dead head as small-volume load-sensing supplies
//! show. An open meter-in edge of conductance `K_L` adds `K_L tau_c` to the
//! damping term (0.6 open at 2 MPa: damping > 1). A closing valve leaves
//! the pump's `Q tau_c` in the supply volume: spikes that the relief clips.

use serde::{Deserialize, Serialize};

use super::error::{positive, ParamError};

/// Supply parameters (`[hydraulics.supply]`), tagged by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SupplyParams {
    /// `kind = "constant_pressure"`: ideal source at `pressure_pa`.
    ConstantPressure(ConstantPressureParams),
    /// `kind = "pump"`: load-sensing pump with supply volume and relief.
    Pump(PumpParams),
}

impl Default for SupplyParams {
    fn default() -> Self {
        SupplyParams::Pump(PumpParams::default())
    }
}

impl SupplyParams {
    /// Checks every value; keys are `supply.<field>`.
    pub fn validate(&self) -> Result<(), ParamError> {
        match self {
            SupplyParams::ConstantPressure(c) => positive("pressure_pa", c.pressure_pa),
            SupplyParams::Pump(p) => p.check(),
        }
        .map_err(|e| e.prefixed("supply"))
    }
}

/// Ideal constant-pressure supply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConstantPressureParams {
    /// Supply pressure [Pa gauge]. Default 20e6.
    pub pressure_pa: f64,
}

impl Default for ConstantPressureParams {
    fn default() -> Self {
        Self {
            pressure_pa: 20.0e6,
        }
    }
}

/// Pressure-flow compound pump (Rexroth SYDFEE-20/071R class).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PumpParams {
    /// Displacement \[cm^3/rev\]. Default 71 (SYDFEE-20/071R).
    pub displacement_cm3_per_rev: f64,
    /// Drive speed \[rpm\]. Default 1500 (gives Q_max = 106.5 L/min).
    pub speed_rpm: f64,
    /// Load-sensing margin over the highest fed chamber \[Pa\]. Default 2e6.
    pub margin_pa: f64,
    /// Stand-by pressure with no chamber fed \[Pa\]. Default 2.5e6 (assumed).
    pub standby_pa: f64,
    /// Fixed pressure set point \[Pa\]; replaces load sensing when given.
    pub setpoint_pa: Option<f64>,
    /// Pressure cut-off of the controller \[Pa\]. Default 28e6 (280 bar
    /// nominal).
    pub max_pressure_pa: f64,
    /// Swash-plate/controller lag `tau_c` on the flow \[s\]. Default 0.03
    /// (notes: 20-50 ms).
    pub controller_time_constant_s: f64,
    /// Proportional band of the pressure controller \[Pa\]: a pressure error
    /// of one band commands Q_max. Default 2e6 (assumed).
    pub pressure_band_pa: f64,
    /// Internal leakage `c_l` of the pump \[m^3/s/Pa\]. Default 2e-12:
    /// 3.4 L/min at 28 MPa, a volumetric efficiency of ~97 % at Q_max
    /// (typical of axial piston pumps; assumed).
    pub leakage_m3_per_s_pa: f64,
    /// Supply volume (pump outlet, hoses to the valves) \[m^3\]. Default
    /// 1.5e-3 (assumed).
    pub volume_m3: f64,
    /// Relief cracking pressure \[Pa\]. Default 30e6 (above the 28 MPa
    /// cut-off, below the pump's 35 MPa maximum).
    pub relief_cracking_pa: f64,
    /// Pressure rise above cracking at which the relief passes Q_max \[Pa\]
    /// (linear characteristic). Default 2e6 (assumed).
    pub relief_override_pa: f64,
}

impl Default for PumpParams {
    fn default() -> Self {
        Self {
            displacement_cm3_per_rev: 71.0,
            speed_rpm: 1500.0,
            margin_pa: 2.0e6,
            standby_pa: 2.5e6,
            setpoint_pa: None,
            max_pressure_pa: 28.0e6,
            controller_time_constant_s: 0.03,
            pressure_band_pa: 2.0e6,
            leakage_m3_per_s_pa: 2.0e-12,
            volume_m3: 1.5e-3,
            relief_cracking_pa: 30.0e6,
            relief_override_pa: 2.0e6,
        }
    }
}

impl PumpParams {
    /// Checks every value; keys are `supply.<field>`.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.check().map_err(|e| e.prefixed("supply"))
    }

    fn check(&self) -> Result<(), ParamError> {
        positive("displacement_cm3_per_rev", self.displacement_cm3_per_rev)?;
        positive("speed_rpm", self.speed_rpm)?;
        super::error::non_negative("margin_pa", self.margin_pa)?;
        positive("standby_pa", self.standby_pa)?;
        if let Some(sp) = self.setpoint_pa {
            positive("setpoint_pa", sp)?;
        }
        positive("max_pressure_pa", self.max_pressure_pa)?;
        positive(
            "controller_time_constant_s",
            self.controller_time_constant_s,
        )?;
        positive("pressure_band_pa", self.pressure_band_pa)?;
        super::error::non_negative("leakage_m3_per_s_pa", self.leakage_m3_per_s_pa)?;
        positive("volume_m3", self.volume_m3)?;
        positive("relief_cracking_pa", self.relief_cracking_pa)?;
        positive("relief_override_pa", self.relief_override_pa)
    }

    /// Displacement limit `Q_max` \[m^3/s\].
    pub fn max_flow_m3_s(&self) -> f64 {
        self.displacement_cm3_per_rev * 1e-6 * self.speed_rpm / 60.0
    }

    /// Relief gain `K_r = Q_max / override` \[m^3/s/Pa\].
    pub fn relief_gain(&self) -> f64 {
        self.max_flow_m3_s() / self.relief_override_pa
    }

    /// Controller target pressure for load-sensing pressure `p_ls`
    /// (`None`: no chamber is being fed) \[Pa\].
    pub fn target_pressure(&self, p_ls: Option<f64>) -> f64 {
        let target = match (self.setpoint_pa, p_ls) {
            (Some(sp), _) => sp,
            (None, Some(p)) => (p + self.margin_pa).max(self.standby_pa),
            (None, None) => self.standby_pa,
        };
        target.min(self.max_pressure_pa)
    }
}
