//! The types every joint controller shares: what it knows of the plant,
//! what it measures, what it is asked to do and what it answers.
//!
//! Units are SI at this boundary, pressures gauge, `u` in `[-1, 1]` per port
//! (`u > 0` meter-in from supply, `u < 0` meter-out to tank). See
//! `docs/architecture.md`.

#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` also rejects NaN, on purpose

use serde::{Deserialize, Serialize};

/// Nominal plant data the controller may know (from the machine config), SI units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantNominal {
    /// Cap-side piston area A_A [m^2] (typical 5e-3 .. 3e-2).
    pub area_a_m2: f64,
    /// Rod-side annulus area A_B [m^2] (< A_A).
    pub area_b_m2: f64,
    /// Piston stroke [m].
    pub stroke_m: f64,
    /// Dead volume of chamber A incl. hoses at x_p = 0 [m^3] (typical 3e-4).
    pub dead_volume_a_m3: f64,
    /// Dead volume of chamber B incl. hoses at x_p = stroke [m^3].
    pub dead_volume_b_m3: f64,
    /// Effective bulk modulus the controller assumes [Pa] (typical 1.2e9).
    pub bulk_modulus_pa: f64,
    /// Flow gain of port A per edge at full opening, `Q = kv*u*sqrt(dp)` [m^3/s/sqrt(Pa)].
    pub kv_a: f64,
    /// Flow gain of port B per edge at full opening [m^3/s/sqrt(Pa)].
    pub kv_b: f64,
    /// Nominal supply pressure [Pa] (used when the measured one is implausible).
    pub supply_pressure_pa: f64,
    /// Tank pressure [Pa], gauge.
    pub tank_pressure_pa: f64,
    /// Load mass seen at the piston, nominal [kg].
    pub mass_eq_kg: f64,
    /// Load mass seen at the piston with the rated payload in the bucket
    /// [kg]: the slowest oil column the controller's margins are made for
    /// (a value below `mass_eq_kg` counts as `mass_eq_kg`).
    pub mass_eq_rated_kg: f64,
    /// Viscous friction coefficient [N s/m].
    pub viscous_n_s_per_m: f64,
    /// Spool bandwidth [Hz] (informative; the controllers do not invert it).
    pub spool_bandwidth_hz: f64,
    /// Known external force on the piston [N], positive pushes the pins apart
    /// (e.g. gravity at a nominal posture). 0 if unknown: the observer's
    /// pressure estimate then carries the unknown load as a bias of
    /// `F_unknown / A_in` (see `docs/controllers.md`).
    pub load_force_n: f64,
    /// Free-air volume fraction at atmospheric pressure [-] for the effective
    /// bulk modulus `beta(P) = (1 + x_g) / (1/beta + x_g/(n P))`,
    /// `x_g = a/(1-a) (P_atm/P)^(1/n)`, P absolute (0 = constant `bulk_modulus_pa`;
    /// typical 0.005). Matters at low pressures, where air makes oil soft.
    pub air_fraction: f64,
    /// Polytropic index n of the air [-] (1..2, typical 1.4).
    pub polytropic_index: f64,
    /// Spool damping ratio [-] (with `spool_bandwidth_hz`: the spool's lag
    /// `2 zeta / w_n` that the flow lead of C1 makes up for; typical 0.7).
    pub spool_damping: f64,
    /// Laminar-transition pressure `p_cr` of the valves' orifice law
    /// `Q = kv u dp / (dp^2 + p_cr^2)^(1/4)` [Pa] (0 = the plain square root).
    pub valve_transition_pressure_pa: f64,
    /// Spool overlap (lap) per control edge, fraction of the stroke [-]
    /// (0 = a zero-lap valve).
    pub valve_overlap_fraction: f64,
    /// Overlap compensation of the valve electronics, the jump of the spool
    /// set point at any non-zero command [-] (<= the overlap).
    pub valve_overlap_compensation: f64,
    /// Command range over which the electronics ramp that jump in [-].
    pub valve_compensation_ramp: f64,
    /// Standard deviation of the position sensor's noise [m] (0 = unknown
    /// or none).
    pub position_noise_sigma_m: f64,
    /// Standard deviation of the pressure transducers' noise [Pa].
    pub pressure_noise_sigma_pa: f64,
    /// Delay between a sample and the tick that uses it [s] (I/O latency).
    pub io_latency_s: f64,
}

/// Atmospheric pressure [Pa abs]; gauge zero.
pub const P_ATM: f64 = 101_325.0;

impl Default for PlantNominal {
    fn default() -> Self {
        // 100/56 mm cylinder, 0.5 m stroke, 0.5 L hoses, a 75 L/min (5 bar/edge) valve.
        let kv = 75.0 / 60_000.0 / (5.0e5_f64).sqrt();
        Self {
            area_a_m2: std::f64::consts::PI * 0.1 * 0.1 / 4.0,
            area_b_m2: std::f64::consts::PI * (0.1 * 0.1 - 0.056 * 0.056) / 4.0,
            stroke_m: 0.5,
            dead_volume_a_m3: 5.0e-4,
            dead_volume_b_m3: 5.0e-4,
            bulk_modulus_pa: 1.2e9,
            kv_a: kv,
            kv_b: kv,
            supply_pressure_pa: 16.0e6,
            tank_pressure_pa: 0.0,
            mass_eq_kg: 5000.0,
            mass_eq_rated_kg: 5000.0,
            viscous_n_s_per_m: 5.0e3,
            spool_bandwidth_hz: 30.0,
            load_force_n: 0.0,
            air_fraction: 0.0,
            polytropic_index: 1.4,
            spool_damping: 0.7,
            valve_transition_pressure_pa: 1.0e5,
            valve_overlap_fraction: 0.0,
            valve_overlap_compensation: 0.0,
            valve_compensation_ramp: 0.01,
            position_noise_sigma_m: 0.0,
            pressure_noise_sigma_pa: 0.0,
            io_latency_s: 0.0,
        }
    }
}

impl PlantNominal {
    /// Chamber A volume at piston position `x_p` [m^3], floored at the dead volume.
    pub fn volume_a_m3(&self, x_p: f64) -> f64 {
        self.dead_volume_a_m3 + self.area_a_m2 * x_p.clamp(0.0, self.stroke_m)
    }
    /// Chamber B volume at piston position `x_p` [m^3].
    pub fn volume_b_m3(&self, x_p: f64) -> f64 {
        self.dead_volume_b_m3 + self.area_b_m2 * (self.stroke_m - x_p.clamp(0.0, self.stroke_m))
    }

    /// The residual command dead band of the valve [-]: the part of the
    /// command that opens no edge after the electronics' jump over the lap,
    /// `(d - c)/(1 - c)` for a lap `d` and a jump `c` (the 4WREE's 0.10 and
    /// 0.08: 0.0217; 0 for a zero-lap or fully compensated valve).
    pub fn command_deadband(&self) -> f64 {
        let (d, c) = (self.valve_overlap_fraction, self.valve_overlap_compensation);
        if !(d > c) || !(c < 1.0) {
            return 0.0;
        }
        (d - c) / (1.0 - c)
    }

    /// The spool's small-signal lag `2 zeta / w_n` [s] (second-order spool
    /// at `spool_bandwidth_hz`, damping `spool_damping`).
    pub fn spool_lag_s(&self) -> f64 {
        2.0 * self.spool_damping / (2.0 * std::f64::consts::PI * self.spool_bandwidth_hz)
    }

    /// Effective bulk modulus the controller assumes at gauge pressure `p` [Pa].
    pub fn bulk_modulus_at(&self, p_gauge_pa: f64) -> f64 {
        if !(self.air_fraction > 0.0) {
            return self.bulk_modulus_pa;
        }
        let p_abs = (if p_gauge_pa.is_finite() {
            p_gauge_pa
        } else {
            0.0
        } + P_ATM)
            .max(2.0e3);
        let n = self.polytropic_index;
        let a = self.air_fraction;
        let xg = a / (1.0 - a) * (P_ATM / p_abs).powf(1.0 / n);
        (1.0 + xg) / (1.0 / self.bulk_modulus_pa + xg / (n * p_abs))
    }

    /// Check every field is physical; the error names the key.
    pub fn validate_at(&self, prefix: &str) -> Result<(), super::ConfigError> {
        use super::error::check;
        check(
            prefix,
            "area_a_m2",
            self.area_a_m2,
            self.area_a_m2 > 0.0,
            "> 0",
        )?;
        check(
            prefix,
            "area_b_m2",
            self.area_b_m2,
            self.area_b_m2 > 0.0 && self.area_b_m2 <= self.area_a_m2,
            "in (0, area_a_m2]",
        )?;
        check(
            prefix,
            "stroke_m",
            self.stroke_m,
            self.stroke_m > 0.0,
            "> 0",
        )?;
        check(
            prefix,
            "dead_volume_a_m3",
            self.dead_volume_a_m3,
            self.dead_volume_a_m3 > 0.0,
            "> 0",
        )?;
        check(
            prefix,
            "dead_volume_b_m3",
            self.dead_volume_b_m3,
            self.dead_volume_b_m3 > 0.0,
            "> 0",
        )?;
        check(
            prefix,
            "bulk_modulus_pa",
            self.bulk_modulus_pa,
            self.bulk_modulus_pa > 1.0e6,
            "> 1e6",
        )?;
        check(prefix, "kv_a", self.kv_a, self.kv_a > 0.0, "> 0")?;
        check(prefix, "kv_b", self.kv_b, self.kv_b > 0.0, "> 0")?;
        check(
            prefix,
            "supply_pressure_pa",
            self.supply_pressure_pa,
            self.supply_pressure_pa > self.tank_pressure_pa,
            "> tank_pressure_pa",
        )?;
        check(
            prefix,
            "tank_pressure_pa",
            self.tank_pressure_pa,
            self.tank_pressure_pa >= -1.0e5,
            ">= -1e5 (gauge)",
        )?;
        check(
            prefix,
            "mass_eq_kg",
            self.mass_eq_kg,
            self.mass_eq_kg > 0.0,
            "> 0",
        )?;

        check(
            prefix,
            "viscous_n_s_per_m",
            self.viscous_n_s_per_m,
            self.viscous_n_s_per_m >= 0.0,
            ">= 0",
        )?;
        check(
            prefix,
            "spool_bandwidth_hz",
            self.spool_bandwidth_hz,
            self.spool_bandwidth_hz > 0.0,
            "> 0",
        )?;
        check(prefix, "load_force_n", self.load_force_n, true, "finite")?;
        check(
            prefix,
            "air_fraction",
            self.air_fraction,
            (0.0..0.5).contains(&self.air_fraction),
            "in [0, 0.5)",
        )?;
        check(
            prefix,
            "polytropic_index",
            self.polytropic_index,
            (1.0..=2.0).contains(&self.polytropic_index),
            "in [1, 2]",
        )?;
        check(
            prefix,
            "spool_damping",
            self.spool_damping,
            self.spool_damping > 0.0 && self.spool_damping.is_finite(),
            "> 0",
        )?;
        check(
            prefix,
            "valve_transition_pressure_pa",
            self.valve_transition_pressure_pa,
            (0.0..5.0e6).contains(&self.valve_transition_pressure_pa),
            "in [0, 5e6)",
        )?;
        check(
            prefix,
            "valve_overlap_fraction",
            self.valve_overlap_fraction,
            (0.0..0.5).contains(&self.valve_overlap_fraction),
            "in [0, 0.5)",
        )?;
        check(
            prefix,
            "valve_overlap_compensation",
            self.valve_overlap_compensation,
            self.valve_overlap_compensation >= 0.0
                && self.valve_overlap_compensation <= self.valve_overlap_fraction,
            "in [0, valve_overlap_fraction]",
        )?;
        check(
            prefix,
            "valve_compensation_ramp",
            self.valve_compensation_ramp,
            self.valve_compensation_ramp > 0.0 && self.valve_compensation_ramp <= 0.1,
            "in (0, 0.1]",
        )?;
        check(
            prefix,
            "position_noise_sigma_m",
            self.position_noise_sigma_m,
            (0.0..1.0).contains(&self.position_noise_sigma_m),
            "in [0, 1)",
        )?;
        check(
            prefix,
            "io_latency_s",
            self.io_latency_s,
            (0.0..1.0).contains(&self.io_latency_s),
            "in [0, 1)",
        )?;
        check(
            prefix,
            "pressure_noise_sigma_pa",
            self.pressure_noise_sigma_pa,
            (0.0..1.0e8).contains(&self.pressure_noise_sigma_pa),
            "in [0, 1e8)",
        )?;
        Ok(())
    }
}

/// What the sensors give at a control tick (already noisy + sampled).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// Time of the tick [s].
    pub t: f64,
    /// Piston position x_p in [0, stroke] [m].
    pub position_m: f64,
    /// Chamber A pressure, gauge [Pa].
    pub p_a_pa: f64,
    /// Chamber B pressure, gauge [Pa].
    pub p_b_pa: f64,
    /// Supply pressure, gauge [Pa].
    pub p_s_pa: f64,
}

/// Reference in piston coordinates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    /// [m]
    pub position_m: f64,
    /// [m/s]
    pub velocity_m_s: f64,
    /// [m/s^2]
    pub accel_m_s2: f64,
}

/// Valve commands, one per chamber port, each in [-1, 1].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Command {
    pub u_a: f64,
    pub u_b: f64,
}

/// What a controller reports after each update (all fields finite).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Telemetry {
    /// Observer's piston velocity [m/s].
    pub velocity_estimate_m_s: f64,
    /// The controller's value of the load-holding chamber's pressure, its x3 [Pa]
    /// (C1/C2: the low-passed measurement; PID: the fed chamber's measurement).
    pub pressure_estimate_pa: f64,
    /// Load-chamber pressure the motion loop asks for, alpha3_bar [Pa] (C1/C2; 0 otherwise).
    pub pressure_target_pa: f64,
    /// Observer's unknown force on the piston, m_eq d_hat [N] (C1/C2 with the
    /// force input: gravity, soil, friction, mass error; kinematic observer: the
    /// whole m_eq x2'). 0 for PID and open loop.
    pub load_force_estimate_n: f64,
    /// Upper funnel edge `+delta_hi*F(t)` on e_y [m], the prescribed F(t)
    /// before any relaxation (C1; 0 in open loop; NaN, absent, for PID,
    /// which has no funnel).
    pub funnel_upper_m: f64,
    /// Lower funnel edge `-delta_lo*F(t)` on e_y [m] (negative).
    pub funnel_lower_m: f64,
    /// Relaxation R added to F(t) while the loop is saturated [m] (C1): the
    /// barrier uses the edges `delta (F + R)`; 0 when not relaxed.
    #[serde(default)]
    pub funnel_relaxation_m: f64,
    /// First error surface (C1: transformed error, dimensionless; C2: e_y [m]).
    pub s1: f64,
    /// IMS mode: +1 extend, A drives; -1 retract, B drives; +2 extend overrunning
    /// (B meters out, A fed); -2 retract overrunning (A meters out, B fed); 0 none.
    pub mode: i8,
    /// Set point of the low-pressure (return / anti-cavitation) chamber [Pa]; NaN never: 0 if none.
    pub return_setpoint_pa: f64,
    /// Measured pressure of the low-pressure chamber [Pa] (PID: the meter-out side).
    pub return_pressure_pa: f64,
    /// Observer's piston position [m].
    pub position_estimate_m: f64,
    /// Measured tracking error e_y = y - y_d [m].
    pub error_m: f64,
    /// Second and third error surfaces (internal scaled units: mm/s, MPa).
    pub s2: f64,
    pub s3: f64,
    /// Pressure-rate command of the driving chamber [Pa/s].
    pub pressure_rate_cmd_pa_s: f64,
    /// Flow asked of the driving port [m^3/s] and of the low-pressure port.
    pub flow_drive_m3_s: f64,
    pub flow_return_m3_s: f64,
    /// Return-pressure controller's bulk-modulus estimate [Pa] and lumped flow error [m^3/s].
    pub bulk_modulus_estimate_pa: f64,
    pub flow_error_estimate_m3_s: f64,
    /// Fuzzy compensation term W^T phi [1/s].
    pub fuzzy_output: f64,
    /// Load-holding chamber: 0 = A, 1 = B.
    pub load_chamber: u8,
    /// Mode blend weight in [0, 1] (1 = settled in the current mode).
    pub blend: f64,
    /// Times a non-finite internal value forced a re-initialisation.
    pub numeric_resets: u64,
    /// Funnel violations so far: control ticks with the error (the
    /// controller's, `ppc_error_source`) at or beyond the prescribed F(t)'s
    /// edges, before any relaxation.
    pub funnel_violations: u64,
    /// saturation: time so far with the load chamber's valve or the supply saturated [s] (C1/C2).
    pub saturated_time_s: f64,
    /// saturation: funnel violations counted while saturated (included in `funnel_violations`).
    pub saturated_violations: u64,
    /// Ticks with the error outside the funnel as relaxed, the one the
    /// barrier acted on (<= `funnel_violations`; C1).
    #[serde(default)]
    pub relaxed_funnel_violations: u64,
    /// Time so far with the funnel relaxed (R > 0) [s] (C1).
    #[serde(default)]
    pub relaxed_time_s: f64,
    /// Largest relaxation R so far [m] (C1).
    #[serde(default)]
    pub max_funnel_relaxation_m: f64,
}

impl Telemetry {
    /// True if every float field is finite.
    pub fn all_finite(&self) -> bool {
        [
            self.velocity_estimate_m_s,
            self.pressure_estimate_pa,
            self.pressure_target_pa,
            self.load_force_estimate_n,
            self.funnel_upper_m,
            self.funnel_lower_m,
            self.funnel_relaxation_m,
            self.relaxed_time_s,
            self.max_funnel_relaxation_m,
            self.s1,
            self.return_setpoint_pa,
            self.return_pressure_pa,
            self.position_estimate_m,
            self.error_m,
            self.s2,
            self.s3,
            self.pressure_rate_cmd_pa_s,
            self.flow_drive_m3_s,
            self.flow_return_m3_s,
            self.bulk_modulus_estimate_pa,
            self.flow_error_estimate_m3_s,
            self.fuzzy_output,
            self.blend,
        ]
        .iter()
        .all(|v| v.is_finite())
    }
}

/// One joint's controller, called every control period (zero-order hold).
pub trait JointController: Send {
    fn update(&mut self, m: &Measurement, r: &Reference) -> Command;
    fn telemetry(&self) -> Telemetry;
    fn funnel_violations(&self) -> u64;
    fn name(&self) -> &'static str;
}

/// The checks every model-based controller makes on construction: a
/// physical plant and a control period in (0, 1) s.
pub(crate) fn check_plant_and_period(
    nominal: &PlantNominal,
    dt_control: f64,
) -> Result<(), super::ControlError> {
    nominal.validate_at("plant")?;
    super::error::check(
        "controller",
        "dt_control",
        dt_control,
        dt_control > 0.0 && dt_control < 1.0,
        "in (0, 1)",
    )?;
    Ok(())
}

/// Clamp to [-1, 1]; a non-finite command becomes 0 (valve closed).
pub fn sanitize_command(c: Command) -> Command {
    let f = |u: f64| {
        if u.is_finite() {
            u.clamp(-1.0, 1.0)
        } else {
            0.0
        }
    };
    Command {
        u_a: f(c.u_a),
        u_b: f(c.u_b),
    }
}
