//! IMS mode logic: which chamber holds the load (and is controlled by the
//! motion loop) and which is held at a low pressure, and whether the load
//! chamber is filled (driving) or emptied (overrunning).
//!
//! The motion loop always controls the pressure of the **load chamber**: the
//! chamber on the side the load pushes against. The other chamber is the
//! **low chamber**, held at a low set point by the return-pressure controller
//! through its own valve, metering out when it empties (driving modes) and
//! metering in from supply when it fills (overrunning modes: anti-cavitation).
//! The direction of motion then only decides the edges and the set point:
//!
//! | load chamber | v_ref | mode | load-chamber port | low-chamber port |
//! |---|---|---|---|---|
//! | A | > 0 | +1 extend, driving | meter-in (supply) | B meter-out at `setpoint_pa` |
//! | B | < 0 | -1 retract, driving | meter-in (supply) | A meter-out at `setpoint_pa` |
//! | B | > 0 | +2 extend, overrunning | meter-out (tank) | A meter-in at `anticavitation_setpoint_pa` |
//! | A | < 0 | -2 retract, overrunning (boom lowering) | meter-out (tank) | B meter-in at `anticavitation_setpoint_pa` |
//!
//! Direction: from the reference velocity with hysteresis `+-velocity_hysteresis_m_s`
//! (inside the band the last direction is kept).
//! Load chamber: from a low-passed net force `F`, by default the force the motion
//! loop asks for (`SwitchForce::Desired`, step 2 of C1), else the measured
//! `A_A p_A - A_B p_B`. With both chambers at the low set point `p_l` the force
//! is `F* = (A_A - A_B) p_l`; the load chamber becomes B when `F < F* - F_h` and A
//! when `F > F* + F_h`, each for at least `dwell_s`.
//! `F_h = load_hysteresis_fraction * A_B (p_l - p_t)`, at least `load_hysteresis_min_n`
//! with the desired force: above zero it cannot chatter; with the measured force
//! it must stay below `A_B (p_l - p_t)` to be reachable (the load chamber can fall
//! to tank pressure while the low chamber is held at `p_l`), the desired force
//! reaches any band.
//! Saturation: when the load chamber meters out at full opening while the piston
//! lags (set by the controller in `ModeManager::saturated`), the chambers swap
//! after `dwell_s` too: an overrunning mode whose outflow cannot keep up becomes
//! a driving one, the other chamber pushes.

use serde::{Deserialize, Serialize};

use super::error::check;
use super::valve_layer::LowPass;
use super::{ConfigError, PlantNominal};

/// Which force decides the load chamber.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SwitchForce {
    /// The net force the motion loop asks for (step 2 of C1), low-passed: the
    /// chamber swaps when the *needed* force crosses over, also when the load
    /// chamber cannot follow (e.g. a meter-out edge saturated at full opening).
    #[default]
    Desired,
    /// The measured net force `A_A p_A - A_B p_B`, low-passed.
    Measured,
}

/// Mode-logic settings (key `controller.c1.ims`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImsModeParams {
    /// Hysteresis band on the reference velocity [m/s] (typical 2e-3).
    pub velocity_hysteresis_m_s: f64,
    /// Load-side hysteresis as a fraction of `A_B (p_l - p_t)` [-], in (0, 1) (typical 0.5).
    pub load_hysteresis_fraction: f64,
    /// Cut-off of the low-pass on the measured net force [Hz] (typical 5).
    pub load_filter_hz: f64,
    /// Time a switching condition must hold [s] (typical 0.05).
    pub dwell_s: f64,
    /// Blend time of the port commands after a load-chamber swap [s] (typical 0.05).
    pub blend_s: f64,
    /// Force that decides the load chamber: "desired" (default) or "measured".
    pub switch_force: SwitchForce,
    /// Lower bound of the load-side hysteresis F_h [N] (typical 500; with the desired
    /// force any band is reachable).
    pub load_hysteresis_min_n: f64,
    /// Swap the load chamber when its meter-out edge is saturated while the piston
    /// lags the desired velocity (held `dwell_s`): the overrunning mode becomes a
    /// driving one, the other chamber pushes (typical true).
    pub swap_on_saturation: bool,
}

impl Default for ImsModeParams {
    fn default() -> Self {
        Self {
            velocity_hysteresis_m_s: 2e-3,
            load_hysteresis_fraction: 0.5,
            load_filter_hz: 5.0,
            dwell_s: 0.05,
            blend_s: 0.05,
            switch_force: SwitchForce::Desired,
            load_hysteresis_min_n: 500.0,
            swap_on_saturation: true,
        }
    }
}

impl ImsModeParams {
    pub fn validate_at(&self, p: &str) -> Result<(), ConfigError> {
        check(
            p,
            "velocity_hysteresis_m_s",
            self.velocity_hysteresis_m_s,
            self.velocity_hysteresis_m_s >= 0.0,
            ">= 0",
        )?;
        check(
            p,
            "load_hysteresis_fraction",
            self.load_hysteresis_fraction,
            self.load_hysteresis_fraction > 0.0 && self.load_hysteresis_fraction < 1.0,
            "in (0, 1)",
        )?;
        check(
            p,
            "load_filter_hz",
            self.load_filter_hz,
            self.load_filter_hz > 0.0,
            "> 0",
        )?;
        check(p, "dwell_s", self.dwell_s, self.dwell_s >= 0.0, ">= 0")?;
        check(p, "blend_s", self.blend_s, self.blend_s >= 0.0, ">= 0")?;
        check(
            p,
            "load_hysteresis_min_n",
            self.load_hysteresis_min_n,
            self.load_hysteresis_min_n >= 0.0,
            ">= 0",
        )?;
        Ok(())
    }
}

/// A cylinder chamber.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Chamber {
    A,
    B,
}

impl Chamber {
    pub fn other(self) -> Chamber {
        match self {
            Chamber::A => Chamber::B,
            Chamber::B => Chamber::A,
        }
    }
    /// Signed area: `+A_A` for A, `-A_B` for B (so the chamber volume rate is `a x'`).
    pub fn signed_area(self, n: &PlantNominal) -> f64 {
        match self {
            Chamber::A => n.area_a_m2,
            Chamber::B => -n.area_b_m2,
        }
    }
    pub fn volume(self, n: &PlantNominal, x_p: f64) -> f64 {
        match self {
            Chamber::A => n.volume_a_m3(x_p),
            Chamber::B => n.volume_b_m3(x_p),
        }
    }
    pub fn kv(self, n: &PlantNominal) -> f64 {
        match self {
            Chamber::A => n.kv_a,
            Chamber::B => n.kv_b,
        }
    }
    pub fn pick(self, p_a: f64, p_b: f64) -> f64 {
        match self {
            Chamber::A => p_a,
            Chamber::B => p_b,
        }
    }
}

/// Mode code of (load chamber, direction), see the table in the module doc.
pub fn mode_code(load: Chamber, direction: i8) -> i8 {
    match (load, direction >= 0) {
        (Chamber::A, true) => 1,
        (Chamber::B, false) => -1,
        (Chamber::B, true) => 2,
        (Chamber::A, false) => -2,
    }
}

/// True for the overrunning modes (+-2).
pub fn is_overrunning(load: Chamber, direction: i8) -> bool {
    mode_code(load, direction).abs() == 2
}

/// What changed at an update.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ModeEvent {
    pub load_switched: bool,
    pub direction_switched: bool,
}

/// The mode state machine.
#[derive(Clone, Debug, PartialEq)]
pub struct ModeManager {
    pub params: ImsModeParams,
    pub load: Chamber,
    pub direction: i8,
    force_lpf: LowPass,
    pending_since: Option<f64>,
    last_switch_t: Option<f64>,
    initialised: bool,
    /// Set by the controller before an update: the load chamber's meter-out edge is
    /// saturated and the piston lags (see `ImsModeParams::swap_on_saturation`).
    pub saturated: bool,
}

impl ModeManager {
    pub fn new(params: &ImsModeParams) -> Self {
        Self {
            params: params.clone(),
            load: Chamber::A,
            direction: 1,
            force_lpf: LowPass::new(params.load_filter_hz),
            pending_since: None,
            last_switch_t: None,
            initialised: false,
            saturated: false,
        }
    }

    /// Filtered net force [N].
    pub fn net_force_n(&self) -> f64 {
        self.force_lpf.get()
    }

    /// Load-side thresholds `(F* - F_h, F* + F_h)` [N] for a low set point `p_low` [Pa].
    pub fn thresholds(&self, n: &PlantNominal, p_low: f64) -> (f64, f64) {
        let f_star = (n.area_a_m2 - n.area_b_m2) * p_low;
        let mut f_h = self.params.load_hysteresis_fraction
            * n.area_b_m2
            * (p_low - n.tank_pressure_pa).max(0.01e6);
        if self.params.switch_force == SwitchForce::Desired {
            f_h = f_h.max(self.params.load_hysteresis_min_n);
        }
        (f_star - f_h, f_star + f_h)
    }

    /// Update with the reference velocity, measured chamber pressures and the low set point.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        t: f64,
        dt: f64,
        v_ref: f64,
        p_a: f64,
        p_b: f64,
        p_low: f64,
        n: &PlantNominal,
    ) -> ModeEvent {
        self.update_with_force(
            t,
            dt,
            v_ref,
            n.area_a_m2 * p_a - n.area_b_m2 * p_b,
            p_low,
            n,
        )
    }

    /// Update with the reference velocity, the deciding net force `force_n` [N]
    /// (measured or desired, see [`SwitchForce`]) and the low set point.
    pub fn update_with_force(
        &mut self,
        t: f64,
        dt: f64,
        v_ref: f64,
        force_n: f64,
        p_low: f64,
        n: &PlantNominal,
    ) -> ModeEvent {
        let mut ev = ModeEvent::default();
        let f = self.force_lpf.step(force_n, dt);
        let (lo, hi) = self.thresholds(n, p_low);
        if !self.initialised {
            self.initialised = true;
            self.load = if f >= 0.5 * (lo + hi) {
                Chamber::A
            } else {
                Chamber::B
            };
            self.direction = if v_ref < 0.0 { -1 } else { 1 };
            return ev;
        }
        // Direction with hysteresis on the reference velocity.
        let h = self.params.velocity_hysteresis_m_s;
        let new_dir = if v_ref > h {
            1
        } else if v_ref < -h {
            -1
        } else {
            self.direction
        };
        if new_dir != self.direction {
            self.direction = new_dir;
            ev.direction_switched = true;
        }
        // Load chamber with hysteresis and dwell.
        let want_switch = match self.load {
            Chamber::A => f < lo,
            Chamber::B => f > hi,
        } || (self.params.swap_on_saturation && self.saturated);
        if want_switch {
            let since = *self.pending_since.get_or_insert(t);
            if t - since + 1e-12 >= self.params.dwell_s {
                self.load = self.load.other();
                self.pending_since = None;
                self.last_switch_t = Some(t);
                ev.load_switched = true;
            }
        } else {
            self.pending_since = None;
        }
        ev
    }

    /// Mode code now.
    pub fn mode(&self) -> i8 {
        mode_code(self.load, self.direction)
    }

    /// Blend weight of the new port roles in [0, 1] (smoothstep over `blend_s` after a swap).
    pub fn blend(&self, t: f64) -> f64 {
        match self.last_switch_t {
            None => 1.0,
            Some(ts) if self.params.blend_s <= 0.0 => {
                let _ = ts;
                1.0
            }
            Some(ts) => {
                let s = ((t - ts) / self.params.blend_s).clamp(0.0, 1.0);
                s * s * (3.0 - 2.0 * s)
            }
        }
    }
}
