//! Supply: the SYDFEE-20/071R electro-proportional pump in closed loop
//! (default), or an ideal constant-pressure source with a main relief.
//!
//! ## Pump: swivel-angle loop, pressure loop, supervisory flow matching
//!
//! State: supply pressure `p_s` [Pa], swivel angle `alpha` [-] in [0, 1]
//! (fraction of full displacement); delivered flow `Q_p = alpha Q_max`.
//!
//! Supervisory layer (the machine's electronics, as IMS machines do it):
//! - a port is *fed* when its command opens the meter-in edge beyond the
//!   spool lap ([`ValveParams::commanded_meter_in_opening`](super::ValveParams::commanded_meter_in_opening) > 0): real
//!   demand, not the spool's sign;
//! - pressure set point `p_set = max(p_fed) + margin`, at least the stand-by,
//!   at most the cut-off (`setpoint_pa` replaces it when given);
//! - demanded meter-in flow of a fed port, from its command and the valve's
//!   nominal gain at the drop the set point leaves it:
//!   `Q_dem = orifice(K_v a_cmd, p_set - p_c)`;
//! - flow set point `Q_set = (1 + f_m) sum Q_dem + Q_m + c_l p_s` (`f_m`,
//!   `Q_m` the flow margins, `c_l p_s` the pump's own leakage), at most `Q_max`;
//! - flow sharing: if `sum Q_dem > Q_max - c_l p_s` every meter-in opening is
//!   scaled by `k = (Q_max - c_l p_s) / sum Q_dem` (all fed ports in the same
//!   proportion, meter-out untouched), and the step counts as saturated.
//!
//! Pump electronics (SYDFEE p/Q compound control): the swivel-angle set
//! point is the smaller of the flow set point and the pressure controller's
//! output, `alpha_cmd = min(Q_set, Q_pc) / Q_max`, with
//! `Q_pc = Q_draw + c_l p_s + (p_set - p_s) Q_max / band` (feed-forward of
//! the flow drawn, proportional on the pressure error). With the flow margin
//! the pressure loop normally holds `p_s = p_set` exactly; when the demand
//! is under-estimated the flow set point limits and the pressure sags.
//!
//! Swivel-angle loop: `tau alpha' = alpha_cmd - alpha`, `|alpha'| <= 1 /
//! t_stroke` (exact first-order step, then the rate limit).
//!
//! `p_s' = beta(p_s)/V_s (Q_p - sum Q_meter-in - Q_relief - c_l p_s)`,
//! `Q_relief = K_r max(p_s - p_crack, 0)`, `K_r = Q_max / override`.
//!
//! ## Constant-pressure source
//!
//! An ideal pressure-compensated source at `pressure_pa` with its main relief
//! set at the same pressure: it delivers any meter-in flow at `p_s`, and a
//! net back-flow into it (chambers above `p_s` driving oil back through
//! meter-in edges) leaves over the relief, booked as relief loss `p_s Q`.

use serde::{Deserialize, Serialize};

use super::error::{check, non_negative, positive, ParamError};

/// Supply parameters (`[hydraulics.supply]`), tagged by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SupplyParams {
    /// `kind = "constant_pressure"`: ideal source at `pressure_pa` with its
    /// main relief at the same pressure.
    ConstantPressure(ConstantPressureParams),
    /// `kind = "pump"`: SYDFEE pump with supervisory flow matching.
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

/// Ideal constant-pressure supply with a main relief at its pressure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConstantPressureParams {
    /// Supply pressure (and main relief setting) [Pa gauge]. Default 20e6.
    pub pressure_pa: f64,
}

impl Default for ConstantPressureParams {
    fn default() -> Self {
        Self {
            pressure_pa: 20.0e6,
        }
    }
}

/// Rexroth SYDFEE-20/071R (A10VSO 71 with electro-proportional p/Q
/// control) and its supervisory flow matching. Sources: docs/hydraulics.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PumpParams {
    /// Displacement \[cm^3/rev\]. Default 71 (SYDFEE-20/071R, A10VSO 71).
    pub displacement_cm3_per_rev: f64,
    /// Drive speed \[rpm\]. Default 1500 (gives Q_max = 106.5 L/min).
    pub speed_rpm: f64,
    /// Pressure margin over the highest fed chamber \[Pa\]. Default 2e6
    /// (CAT 374D load-sensing margin 1.96 MPa, rig-datasheets R7).
    pub margin_pa: f64,
    /// Stand-by pressure with no port fed \[Pa\]. Default 2.5e6 (assumed; not
    /// in the data sheets: just above the margin so a port that opens finds
    /// it at once).
    pub standby_pa: f64,
    /// Fixed pressure set point \[Pa\]; replaces load sensing when given.
    pub setpoint_pa: Option<f64>,
    /// Pressure cut-off \[Pa\]: the set point never exceeds it. Default 28e6
    /// (A10VSO series 31 nominal pressure 280 bar, M1).
    pub max_pressure_pa: f64,
    /// Relative flow margin `f_m` of the flow set point \[-\]. Default 0.10
    /// (assumed: covers the demand estimate's error so that the pressure
    /// loop, not the flow set point, normally limits).
    pub flow_margin_fraction: f64,
    /// Absolute flow margin `Q_m` \[L/min\]. Default 3 (assumed: the
    /// closed-edge leakage of six valves and the pressure loop's authority
    /// at stand-by).
    pub flow_margin_lpm: f64,
    /// Swivel-angle loop time constant `tau` \[s\] (small signal). Default
    /// 0.015: a 10.6 Hz swivel-angle bandwidth of a valve-controlled
    /// adjusting piston with angle feedback (assumed; the SYDFEE data sheet
    /// is not public, rig-datasheets section 2).
    pub swivel_time_constant_s: f64,
    /// Shortest full stroke 0 -> 100 % of the swivel angle \[s\] (rate limit
    /// of the adjusting piston). Default 0.06 (assumed, see above).
    pub swivel_stroke_time_s: f64,
    /// Proportional band of the pressure controller \[Pa\]: a pressure error
    /// of one band commands Q_max. Default 35e6: the electronic pressure
    /// loop tuned for a dead-head damping ratio of 0.7,
    /// `zeta = 0.5 sqrt(V_s / (beta K tau))`, `K = Q_max / band`, at beta =
    /// 1 GPa (7.5 Hz); steady state needs no gain (flow feed-forward).
    /// With 2 MPa the loop rang at 23 Hz, zeta 0.11, and the meter-in loops
    /// saw that ringing (docs/hydraulics.md).
    pub pressure_band_pa: f64,
    /// Internal leakage `c_l` of the pump \[m^3/s/Pa\]. Default 2e-12:
    /// 3.4 L/min at 28 MPa, a volumetric efficiency of ~97 % at Q_max
    /// (typical of axial piston pumps; assumed).
    pub leakage_m3_per_s_pa: f64,
    /// Supply volume (pump outlet, hoses to the valves) \[m^3\]. Default
    /// 1.5e-3 (assumed).
    pub volume_m3: f64,
    /// Relief cracking pressure \[Pa\]. Default 30e6 (above the 28 MPa
    /// cut-off, below the pump's 35 MPa maximum, M1).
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
            flow_margin_fraction: 0.10,
            flow_margin_lpm: 3.0,
            swivel_time_constant_s: 0.015,
            swivel_stroke_time_s: 0.06,
            pressure_band_pa: 35.0e6,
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
        non_negative("margin_pa", self.margin_pa)?;
        positive("standby_pa", self.standby_pa)?;
        if let Some(sp) = self.setpoint_pa {
            positive("setpoint_pa", sp)?;
        }
        positive("max_pressure_pa", self.max_pressure_pa)?;
        check(
            "standby_pa",
            self.standby_pa,
            self.standby_pa <= self.max_pressure_pa,
            "<= max_pressure_pa",
        )?;
        non_negative("flow_margin_fraction", self.flow_margin_fraction)?;
        non_negative("flow_margin_lpm", self.flow_margin_lpm)?;
        positive("swivel_time_constant_s", self.swivel_time_constant_s)?;
        positive("swivel_stroke_time_s", self.swivel_stroke_time_s)?;
        positive("pressure_band_pa", self.pressure_band_pa)?;
        non_negative("leakage_m3_per_s_pa", self.leakage_m3_per_s_pa)?;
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

    /// Pressure set point for the highest fed chamber pressure `p_ls`
    /// (`None`: no port is fed) \[Pa\].
    pub fn target_pressure(&self, p_ls: Option<f64>) -> f64 {
        let target = match (self.setpoint_pa, p_ls) {
            (Some(sp), _) => sp,
            (None, Some(p)) => (p + self.margin_pa).max(self.standby_pa),
            (None, None) => self.standby_pa,
        };
        target.min(self.max_pressure_pa)
    }

    /// Flow set point for a total demanded meter-in flow `demand_m3_s` at
    /// supply pressure `p_s_pa` \[m^3/s\] (see the module doc).
    pub fn flow_setpoint(&self, demand_m3_s: f64, p_s_pa: f64) -> f64 {
        ((1.0 + self.flow_margin_fraction) * demand_m3_s
            + self.flow_margin_lpm / 60_000.0
            + self.leakage_m3_per_s_pa * p_s_pa.max(0.0))
        .min(self.max_flow_m3_s())
    }
}

/// The swivel-angle loop: first-order lag with a stroking-rate limit,
/// stepped exactly for its linear part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwivelLoop {
    tau_s: f64,
    rate_per_s: f64,
    step_s: f64,
    alpha_gain: f64,
}

impl SwivelLoop {
    /// From valid pump parameters.
    pub fn new(params: &PumpParams) -> Self {
        let mut s = Self {
            tau_s: params.swivel_time_constant_s,
            rate_per_s: 1.0 / params.swivel_stroke_time_s,
            step_s: f64::NAN,
            alpha_gain: 0.0,
        };
        s.prepare(1e-3);
        s
    }

    /// Caches `1 - exp(-h / tau)` for step `h` \[s\].
    pub fn prepare(&mut self, h: f64) {
        if h != self.step_s {
            self.step_s = h;
            self.alpha_gain = 1.0 - (-h / self.tau_s).exp();
        }
    }

    /// Swivel angle after one prepared step from `alpha` toward `command`
    /// (both in [0, 1]) \[-\].
    #[inline]
    pub fn step(&self, alpha: f64, command: f64) -> f64 {
        let max_move = self.rate_per_s * self.step_s;
        let cmd = command.clamp(0.0, 1.0);
        (alpha + (self.alpha_gain * (cmd - alpha)).clamp(-max_move, max_move)).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Small-signal step (no rate limit active): 63.2 % at tau, 10-90 % rise
    /// in tau ln 9; the exact step makes this independent of h.
    #[test]
    fn swivel_small_step_is_first_order() {
        let p = PumpParams::default();
        for h in [1e-3, 2.5e-4] {
            let mut l = SwivelLoop::new(&p);
            l.prepare(h);
            let (mut a, mut t) = (0.2, 0.0);
            let (mut t10, mut t63, mut t90) = (None, None, None);
            while t < 0.3 {
                a = l.step(a, 0.3);
                t += h;
                let f = (a - 0.2) / 0.1;
                if t10.is_none() && f >= 0.1 {
                    t10 = Some(t);
                }
                if t63.is_none() && f >= 1.0 - (-1.0f64).exp() {
                    t63 = Some(t);
                }
                if t90.is_none() && f >= 0.9 {
                    t90 = Some(t);
                }
            }
            let tau = p.swivel_time_constant_s;
            let t63 = t63.unwrap();
            let rise = t90.unwrap() - t10.unwrap();
            assert!((t63 - tau).abs() <= 1.01 * h, "t63 {t63} vs tau {tau}");
            assert!((rise - tau * 9f64.ln()).abs() <= 2.0 * h, "rise {rise}");
        }
    }

    /// Full step 0 -> 100 %: rate-limited at 1/t_stroke until the lag's own
    /// rate falls below it (at 1 - alpha = tau / t_stroke), then exponential.
    #[test]
    fn swivel_full_step_is_rate_limited() {
        let p = PumpParams::default();
        let h = 1e-4;
        let mut l = SwivelLoop::new(&p);
        l.prepare(h);
        let (mut a, mut t) = (0.0, 0.0);
        let mut t99 = None;
        while t < 0.5 {
            let prev = a;
            a = l.step(a, 1.0);
            t += h;
            assert!((a - prev) / h <= 1.0 / p.swivel_stroke_time_s * (1.0 + 1e-9));
            if t99.is_none() && a >= 0.99 {
                t99 = Some(t);
            }
        }
        let (tau, ts) = (p.swivel_time_constant_s, p.swivel_stroke_time_s);
        // Rate-limited to alpha = 1 - tau/ts, then 1 - alpha decays with tau.
        let a_switch = 1.0 - tau / ts;
        let t_an = a_switch * ts + tau * ((tau / ts) / 0.01).ln();
        let t99 = t99.unwrap();
        assert!((t99 - t_an).abs() < 0.03 * t_an, "t99 {t99} vs {t_an}");
    }

    #[test]
    fn set_points_follow_the_supervisory_rules() {
        let p = PumpParams::default();
        assert_eq!(p.target_pressure(None), p.standby_pa);
        assert_eq!(p.target_pressure(Some(10e6)), 12e6);
        assert_eq!(p.target_pressure(Some(27e6)), p.max_pressure_pa);
        let q = 50.0 / 60_000.0;
        let qs = p.flow_setpoint(q, 10e6);
        let expect = 1.1 * q + 3.0 / 60_000.0 + 2e-12 * 10e6;
        assert!((qs - expect).abs() < 1e-12);
        assert_eq!(p.flow_setpoint(1.0, 10e6), p.max_flow_m3_s());
    }
}
