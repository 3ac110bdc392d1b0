//! Valve layer: turn a desired port flow (or a pressure-rate command) into a
//! spool command by inverting the orifice law `Q = kv u sqrt(dp)`.
//!
//! A 3-way port valve uses its supply edge for `Q > 0` (meter-in, `dp = p_s - p`)
//! and its tank edge for `Q < 0` (meter-out, `dp = p - p_t`). The two inverse
//! gains are blended by `w = (1 + tanh(Q / q_blend)) / 2`, so `u(Q)` is smooth,
//! has no deadband and `u(0) = 0`. Each `dp` is floored at `dp_floor` so the
//! inverse gain stays finite, and `u` saturates at +-1.
//!
//! The edge law inverted is the valve data sheet's orifice law with its
//! laminar transition, `Q = kv u dp / (dp^2 + p_cr^2)^(1/4)` (`p_cr` =
//! `transition_pressure_pa`, 0 = the plain `sqrt(dp)`): at the 0.1-0.15 MPa
//! drops of a return edge the plain square root overestimates the flow by ~10 %.

#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` also rejects NaN, on purpose

use serde::{Deserialize, Serialize};

use super::error::check;
use super::ConfigError;

/// Valve-layer settings (key `controller.c1.valve`).
///
/// The tuning of the layer is in the file; the facts of the valve it inverts
/// (the orifice law's transition pressure, the residual dead band from the
/// spool's lap and the electronics' jump, the ramp of that jump) are not
/// file keys: [`ValveLayerParams::with_valve_of`] takes them from the
/// controller's nominal model (`[controller.nominal.<joint>]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ValveLayerParams {
    /// Floor on each edge's pressure drop in the inversion [Pa] (typical 0.05e6).
    pub dp_floor_pa: f64,
    /// Flow scale of the smooth supply/tank edge blend [m^3/s] (typical 1e-6 = 0.06 L/min).
    pub flow_blend_m3_s: f64,
    /// Cut-off of the low-pass on measured pressures used by the inversion [Hz] (typical 30).
    pub pressure_filter_hz: f64,
    /// Laminar-transition pressure p_cr of the valve's orifice law [Pa]
    /// (fact: `PlantNominal::valve_transition_pressure_pa`). 0 = pure
    /// square-root law.
    #[serde(skip)]
    pub transition_pressure_pa: f64,
    /// Residual command dead band of the valve the controller believes in
    /// [-], in [0, 0.5): the part of the command that opens no edge after
    /// the valve electronics' own overlap compensation, `(d - c)/(1 - c)`
    /// for a spool lap `d` and an OBE jump `c` (fact:
    /// `PlantNominal::command_deadband`; the 4WREE's nominal 0.10 and 0.08
    /// give 0.0217, docs/controllers.md, "Valve dead band"). The layer
    /// adds it back (`u -> sign(u)(b + (1 - b)|u|)`, ramped in over
    /// `deadband_ramp`), so that the opening is linear in the flow command
    /// again.
    #[serde(skip)]
    pub command_deadband: f64,
    /// Command range over which the dead-band jump is ramped in [-], in
    /// (0, 0.1] (fact: the electronics' own ramp,
    /// `PlantNominal::valve_compensation_ramp`).
    #[serde(skip)]
    pub deadband_ramp: f64,
}

impl Default for ValveLayerParams {
    fn default() -> Self {
        Self {
            dp_floor_pa: 0.05e6,
            flow_blend_m3_s: 1.0e-6,
            pressure_filter_hz: 200.0,
            transition_pressure_pa: 1.0e5,
            command_deadband: 0.0,
            deadband_ramp: 0.01,
        }
    }
}

impl ValveLayerParams {
    /// These settings with the facts of the valve taken from the
    /// controller's nominal model: its orifice law's transition pressure,
    /// its residual dead band and the ramp of its electronics' jump.
    pub fn with_valve_of(&self, n: &super::PlantNominal) -> ValveLayerParams {
        ValveLayerParams {
            transition_pressure_pa: n.valve_transition_pressure_pa,
            command_deadband: n.command_deadband(),
            deadband_ramp: n.valve_compensation_ramp,
            ..self.clone()
        }
    }

    pub fn validate_at(&self, p: &str) -> Result<(), ConfigError> {
        check(
            p,
            "dp_floor_pa",
            self.dp_floor_pa,
            self.dp_floor_pa > 0.0 && self.dp_floor_pa < 5.0e6,
            "in (0, 5e6)",
        )?;
        check(
            p,
            "flow_blend_m3_s",
            self.flow_blend_m3_s,
            self.flow_blend_m3_s > 0.0 && self.flow_blend_m3_s < 1.0e-3,
            "in (0, 1e-3)",
        )?;
        check(
            p,
            "pressure_filter_hz",
            self.pressure_filter_hz,
            self.pressure_filter_hz > 0.0,
            "> 0",
        )?;
        check(
            p,
            "transition_pressure_pa",
            self.transition_pressure_pa,
            self.transition_pressure_pa >= 0.0 && self.transition_pressure_pa < 5.0e6,
            "in [0, 5e6)",
        )?;
        check(
            p,
            "command_deadband",
            self.command_deadband,
            (0.0..0.5).contains(&self.command_deadband),
            "in [0, 0.5)",
        )?;
        check(
            p,
            "deadband_ramp",
            self.deadband_ramp,
            self.deadband_ramp > 0.0 && self.deadband_ramp <= 0.1,
            "in (0, 0.1]",
        )?;
        Ok(())
    }

    /// The spool command that gives the opening `u` [-] through the
    /// residual dead band `command_deadband` (`b`): `sign(u) (b j + (1 - b)
    /// |u|)`, `j = min(|u| / deadband_ramp, 1)`; odd, monotone, `0 -> 0`,
    /// `+-1 -> +-1`, the identity for `b = 0`.
    pub fn compensate_deadband(&self, u: f64) -> f64 {
        let b = self.command_deadband;
        if b <= 0.0 || u == 0.0 || !u.is_finite() {
            return u;
        }
        let mag = u.abs().min(1.0);
        let jump = b * (mag / self.deadband_ramp).min(1.0);
        u.signum() * (jump + (1.0 - b) * mag).min(1.0)
    }

    /// The edge drop [Pa] at which an opening `u` in (0, 1] passes the flow `q`
    /// [m^3/s] (inverse of [`ValveLayerParams::edge_root`]).
    pub fn edge_drop_for(&self, q: f64, kv: f64, u: f64) -> f64 {
        let r = q.abs() / (kv * u.clamp(1e-3, 1.0));
        if !r.is_finite() {
            return 0.0;
        }
        let pc = self.transition_pressure_pa;
        let r4 = r * r * r * r;
        // r^4 (dp^2 + pc^2) = dp^4
        (0.5 * (r4 + (r4 * r4 + 4.0 * r4 * pc * pc).sqrt())).sqrt()
    }

    /// Effective root of an edge drop: `dp / (dp^2 + p_cr^2)^(1/4)` [sqrt(Pa)].
    pub fn edge_root(&self, dp: f64) -> f64 {
        let pc = self.transition_pressure_pa;
        if pc > 0.0 {
            dp / (dp * dp + pc * pc).sqrt().sqrt()
        } else {
            dp.sqrt()
        }
    }
}

/// Pressures around one port at a control tick [Pa].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PortPressures {
    pub chamber_pa: f64,
    pub supply_pa: f64,
    pub tank_pa: f64,
}

/// Spool command for a desired flow `q` into the chamber [m^3/s].
/// Returns `(u, q_achieved)`: `u` in [-1, 1] and the flow that `u` passes
/// under the same model (equal to `q` unless `u` saturated).
pub fn flow_to_spool(q: f64, kv: f64, pr: PortPressures, vp: &ValveLayerParams) -> (f64, f64) {
    if !q.is_finite() || !(kv > 0.0) {
        return (0.0, 0.0);
    }
    let dp_in = (pr.supply_pa - pr.chamber_pa).max(vp.dp_floor_pa);
    let dp_out = (pr.chamber_pa - pr.tank_pa).max(vp.dp_floor_pa);
    let w = 0.5 * (1.0 + (q / vp.flow_blend_m3_s).tanh());
    // Inverse gain [1/(m^3/s)], finite thanks to the floors.
    let g = w / (kv * vp.edge_root(dp_in)) + (1.0 - w) / (kv * vp.edge_root(dp_out));
    let u = q * g;
    if !u.is_finite() {
        return (0.0, 0.0);
    }
    let us = u.clamp(-1.0, 1.0);
    (us, if us == u { q } else { us / g })
}

/// First-order low-pass (exact discretisation for a held input).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowPass {
    pub cutoff_hz: f64,
    pub value: Option<f64>,
}

impl LowPass {
    pub fn new(cutoff_hz: f64) -> Self {
        Self {
            cutoff_hz,
            value: None,
        }
    }
    /// Filter `x` over `dt`; the first finite sample initialises the state; a
    /// non-finite sample is ignored.
    pub fn step(&mut self, x: f64, dt: f64) -> f64 {
        if !x.is_finite() {
            return self.value.unwrap_or(0.0);
        }
        let y = match self.value {
            None => x,
            Some(y) => {
                let a = 1.0 - (-2.0 * std::f64::consts::PI * self.cutoff_hz * dt.max(0.0)).exp();
                y + a * (x - y)
            }
        };
        self.value = Some(y);
        y
    }
    pub fn get(&self) -> f64 {
        self.value.unwrap_or(0.0)
    }
}
