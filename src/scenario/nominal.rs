//! `[controller.nominal]`: what the controllers believe about the plant,
//! kept apart from the plant itself (`[machine]`, `[supply]`).
//!
//! Its default is the unperturbed scenario's plant: [`super::Scenario::freeze_nominal`]
//! copies it when the file is loaded (after the overrides, before any sweep
//! perturbation), so a sweep that perturbs the plant leaves the controller's
//! model where the scenario put it. The mismatch factors scale what the
//! controller believes on top of that.

use super::joints::{JointParams, NOMINAL_KEYS};
use super::{ActuatorConfig, Check, ScenarioError};
use crate::control::{NoiseShape, SensorParams};
use crate::hydraulics::{Fluid, FluidParams, SupplyParams, ValveParams};
use serde::de::{MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::collections::BTreeMap;

/// Pressure at which the plant's effective bulk modulus is read for the
/// nominal default [Pa] (the middle of the working range; what the twin
/// handed the controllers before this table existed).
pub const NOMINAL_BULK_MODULUS_AT_PA: f64 = 10.0e6;

/// What the controller believes about one joint's cylinder and valves.
/// Every key is in SI units; the factors are dimensionless.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default = "NominalJoint::unset")]
pub struct NominalJoint {
    /// Bore [m].
    pub bore_m: f64,
    /// Rod diameter [m].
    pub rod_m: f64,
    /// Dead volume of chamber A incl. hose [m^3].
    pub dead_volume_a_m3: f64,
    /// Dead volume of chamber B incl. hose [m^3].
    pub dead_volume_b_m3: f64,
    /// Rated flow of the port-A valve [L/min] at `rated_pressure_drop_pa`.
    pub rated_flow_a_lpm: f64,
    /// Rated flow of the port-B valve [L/min].
    pub rated_flow_b_lpm: f64,
    /// Pressure drop at which the rated flows hold [Pa] (two edges).
    pub rated_pressure_drop_pa: f64,
    /// Spool natural frequency [Hz].
    pub spool_frequency_hz: f64,
    /// Spool damping ratio [-].
    pub spool_damping: f64,
    /// Laminar-transition pressure of the valves' orifice law [Pa].
    pub transition_pressure_pa: f64,
    /// Spool overlap (lap) per control edge, fraction of the stroke [-].
    pub overlap_fraction: f64,
    /// The valve electronics' jump over the lap [-] (<= `overlap_fraction`).
    pub overlap_compensation: f64,
    /// Command range of the electronics' ramp into that jump [-].
    pub compensation_ramp: f64,
    /// Viscous friction [N s/m].
    pub viscous_n_s_per_m: f64,
    /// Coulomb preload [N].
    pub coulomb_n: f64,
    /// Pressure-proportional Coulomb coefficient [N/Pa].
    pub coulomb_per_pa: f64,
    /// Believed reflected mass / the one MuJoCo gives at the start [-].
    pub mass_factor: f64,
    /// Believed valve gain / the rated flows above [-].
    pub valve_gain_factor: f64,
    /// Believed bulk modulus / `[controller.nominal] bulk_modulus_pa` [-].
    pub bulk_modulus_factor: f64,
    /// Believed friction / the friction keys above [-].
    pub friction_factor: f64,
}

impl NominalJoint {
    /// Serde's filler for keys a partial table leaves out. NaN on purpose:
    /// the parser merges a partial table onto the plant's values before it
    /// deserializes, so a NaN here can only come from a table that was not
    /// merged, and validation refuses it.
    fn unset() -> Self {
        NominalJoint {
            bore_m: f64::NAN,
            rod_m: f64::NAN,
            dead_volume_a_m3: f64::NAN,
            dead_volume_b_m3: f64::NAN,
            rated_flow_a_lpm: f64::NAN,
            rated_flow_b_lpm: f64::NAN,
            rated_pressure_drop_pa: f64::NAN,
            spool_frequency_hz: f64::NAN,
            spool_damping: f64::NAN,
            transition_pressure_pa: f64::NAN,
            overlap_fraction: f64::NAN,
            overlap_compensation: f64::NAN,
            compensation_ramp: f64::NAN,
            viscous_n_s_per_m: f64::NAN,
            coulomb_n: f64::NAN,
            coulomb_per_pa: f64::NAN,
            mass_factor: 1.0,
            valve_gain_factor: 1.0,
            bulk_modulus_factor: 1.0,
            friction_factor: 1.0,
        }
    }

    /// The plant's values of one actuator, no mismatch.
    pub fn from_plant(a: &ActuatorConfig) -> Self {
        let c = &a.cylinder;
        let v = &a.valve;
        NominalJoint {
            bore_m: c.bore_m,
            rod_m: c.rod_m,
            dead_volume_a_m3: c.dead_volume_a_m3,
            dead_volume_b_m3: c.dead_volume_b_m3,
            rated_flow_a_lpm: v.rated_flow_lpm,
            rated_flow_b_lpm: v.rated_flow_lpm,
            rated_pressure_drop_pa: v.rated_pressure_drop_pa,
            spool_frequency_hz: v.spool_frequency_hz,
            spool_damping: v.spool_damping,
            transition_pressure_pa: v.transition_pressure_pa,
            overlap_fraction: v.overlap_fraction,
            overlap_compensation: v.overlap_compensation,
            compensation_ramp: v.compensation_ramp,
            viscous_n_s_per_m: c.friction.viscous_n_s_per_m,
            coulomb_n: c.friction.coulomb_n,
            coulomb_per_pa: c.friction.coulomb_per_pa,
            mass_factor: 1.0,
            valve_gain_factor: 1.0,
            bulk_modulus_factor: 1.0,
            friction_factor: 1.0,
        }
    }

    /// Piston area [m^2].
    pub fn area_a_m2(&self) -> f64 {
        std::f64::consts::FRAC_PI_4 * self.bore_m * self.bore_m
    }

    /// Annulus area [m^2].
    pub fn area_b_m2(&self) -> f64 {
        // The same expression as `CylinderParams::area_b_m2` (bit for bit).
        self.area_a_m2() - std::f64::consts::FRAC_PI_4 * self.rod_m * self.rod_m
    }

    fn kv(&self, rated_flow_lpm: f64) -> f64 {
        ValveParams {
            rated_flow_lpm,
            rated_pressure_drop_pa: self.rated_pressure_drop_pa,
            ..ValveParams::default()
        }
        .flow_gain()
            * self.valve_gain_factor
    }

    /// Believed flow gain of the port-A valve [m^3/s/sqrt(Pa)], the
    /// `valve_gain_factor` applied (same law as `ValveParams::flow_gain`).
    pub fn kv_a(&self) -> f64 {
        self.kv(self.rated_flow_a_lpm)
    }

    /// Believed flow gain of the port-B valve [m^3/s/sqrt(Pa)].
    pub fn kv_b(&self) -> f64 {
        self.kv(self.rated_flow_b_lpm)
    }

    /// Believed viscous friction [N s/m], `friction_factor` applied.
    pub fn viscous_believed_n_s_per_m(&self) -> f64 {
        self.viscous_n_s_per_m * self.friction_factor
    }

    /// Believed Coulomb preload [N], `friction_factor` applied.
    pub fn coulomb_believed_n(&self) -> f64 {
        self.coulomb_n * self.friction_factor
    }

    /// Believed pressure-proportional Coulomb coefficient [N/Pa].
    pub fn coulomb_per_pa_believed(&self) -> f64 {
        self.coulomb_per_pa * self.friction_factor
    }

    fn validate_at(&self, c: &mut Check, p: &str) {
        c.positive(&format!("{p}.bore_m"), self.bore_m, 100.0);
        c.positive(&format!("{p}.rod_m"), self.rod_m, 100.0);
        if self.bore_m.is_finite() && self.rod_m.is_finite() {
            c.require(
                self.rod_m < self.bore_m,
                &format!("{p}.rod_m"),
                self.rod_m,
                format!("must be below {p}.bore_m = {}", self.bore_m),
            );
        }
        c.positive(
            &format!("{p}.dead_volume_a_m3"),
            self.dead_volume_a_m3,
            100.0,
        );
        c.positive(
            &format!("{p}.dead_volume_b_m3"),
            self.dead_volume_b_m3,
            100.0,
        );
        c.positive(
            &format!("{p}.rated_flow_a_lpm"),
            self.rated_flow_a_lpm,
            1.0e4,
        );
        c.positive(
            &format!("{p}.rated_flow_b_lpm"),
            self.rated_flow_b_lpm,
            1.0e4,
        );
        c.positive(
            &format!("{p}.rated_pressure_drop_pa"),
            self.rated_pressure_drop_pa,
            1.0e9,
        );
        c.positive(
            &format!("{p}.spool_frequency_hz"),
            self.spool_frequency_hz,
            1.0e4,
        );
        c.positive(&format!("{p}.spool_damping"), self.spool_damping, 100.0);
        c.non_negative(
            &format!("{p}.transition_pressure_pa"),
            self.transition_pressure_pa,
            5.0e6,
        );
        c.range(
            &format!("{p}.overlap_fraction"),
            self.overlap_fraction,
            0.0,
            0.499,
        );
        if self.overlap_fraction.is_finite() {
            c.range(
                &format!("{p}.overlap_compensation"),
                self.overlap_compensation,
                0.0,
                self.overlap_fraction,
            );
        }
        c.positive(
            &format!("{p}.compensation_ramp"),
            self.compensation_ramp,
            0.1,
        );
        c.non_negative(
            &format!("{p}.viscous_n_s_per_m"),
            self.viscous_n_s_per_m,
            1.0e9,
        );
        c.non_negative(&format!("{p}.coulomb_n"), self.coulomb_n, 1.0e8);
        c.non_negative(&format!("{p}.coulomb_per_pa"), self.coulomb_per_pa, 1.0);
        for (k, v) in [
            ("mass_factor", self.mass_factor),
            ("valve_gain_factor", self.valve_gain_factor),
            ("bulk_modulus_factor", self.bulk_modulus_factor),
            ("friction_factor", self.friction_factor),
        ] {
            c.range(&format!("{p}.{k}"), v, 0.1, 10.0);
        }
    }
}

impl JointParams for NominalJoint {
    const KEY: &'static str = "controller.nominal";
    /// No built-in values: the nominal of a joint is its plant's, frozen
    /// by `Scenario::freeze_nominal`.
    fn defaults_of(_joint: &str) -> Option<Self> {
        None
    }
}

/// The assumptions the controllers share (supply, tank, oil).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NominalShared {
    /// Effective bulk modulus [Pa].
    pub bulk_modulus_pa: f64,
    /// Free-air fraction at atmospheric pressure [-].
    pub air_fraction: f64,
    /// Polytropic exponent of the air [-].
    pub polytropic_index: f64,
    /// Tank (return line) pressure [Pa gauge].
    pub tank_pressure_pa: f64,
    /// Supply pressure [Pa gauge].
    pub supply_pressure_pa: f64,
    /// Standard deviation of the position sensors' noise [m].
    pub position_noise_sigma_m: f64,
    /// Standard deviation of the pressure transducers' noise [Pa].
    pub pressure_noise_sigma_pa: f64,
    /// I/O latency between a sample and the tick that uses it [s].
    pub io_latency_s: f64,
}

/// `[controller.nominal]`: shared keys and one `[controller.nominal.<joint>]`
/// table per joint. The shared keys are `None` only before
/// [`super::Scenario::freeze_nominal`] (which `parse` and `load` call).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NominalConfig {
    /// Effective bulk modulus the controllers assume [Pa] (default: the
    /// plant's `machine.fluid` at 10 MPa, air and hoses included).
    pub bulk_modulus_pa: Option<f64>,
    /// Free-air fraction the controllers assume [-] (default: the plant's).
    pub air_fraction: Option<f64>,
    /// Polytropic exponent the controllers assume [-] (default: the plant's).
    pub polytropic_index: Option<f64>,
    /// Tank pressure the controllers assume [Pa gauge] (default:
    /// `machine.tank_pressure_pa`).
    pub tank_pressure_pa: Option<f64>,
    /// Supply pressure the controllers assume [Pa gauge] (default: the
    /// constant source's pressure, or the pump's set point, else its
    /// cut-off).
    pub supply_pressure_pa: Option<f64>,
    /// Standard deviation of the position noise the controllers assume [m]
    /// (default: `[sensors]`, its band over 3 for `gaussian3_sigma`, over
    /// sqrt 3 for `uniform`).
    pub position_noise_sigma_m: Option<f64>,
    /// Standard deviation of the pressure noise the controllers assume [Pa]
    /// (default: from `[sensors]` as the position's).
    pub pressure_noise_sigma_pa: Option<f64>,
    /// I/O latency the controllers assume [s] (default: `sensors.latency_s`).
    pub io_latency_s: Option<f64>,
    /// The rated payload the controllers' margins are made for [kg]
    /// (default, `None`: the bucket's heaped capacity from the MJCF, ISO 7451 /
    /// SAE J296, filled with the densest loose soil class,
    /// [`rated_payload_density_kg_m3`]; 0 without a bucket).
    pub rated_payload_kg: Option<f64>,
    /// Per joint.
    pub joints: BTreeMap<String, NominalJoint>,
}

/// The density of the rated payload [kg/m^3]: the densest loose soil of
/// the soil classes (`[soil] class`), bank density over swell.
pub fn rated_payload_density_kg_m3() -> f64 {
    super::soil::SoilClass::ALL
        .iter()
        .map(|c| {
            let v = c.values();
            v.density_kg_m3 / v.swell
        })
        .fold(0.0, f64::max)
}

/// The supply pressure a controller assumes from the supply's settings [Pa].
pub fn nominal_supply_pa(s: &SupplyParams) -> f64 {
    match s {
        SupplyParams::ConstantPressure(c) => c.pressure_pa,
        SupplyParams::Pump(p) => p.setpoint_pa.unwrap_or(p.max_pressure_pa),
    }
}

impl NominalConfig {
    /// What the controller believes about `name`.
    pub fn joint(&self, name: &str) -> Result<NominalJoint, ScenarioError> {
        self.joints.get(name).cloned().ok_or_else(|| ScenarioError::Joint {
            key: format!("controller.nominal.{name}"),
            message: format!(
                "no nominal model of joint `{name}` (it has no [machine.{name}] table to take it from)"
            ),
        })
    }

    /// The shared assumptions; an error before `freeze_nominal`.
    pub fn shared(&self) -> Result<NominalShared, ScenarioError> {
        let get = |k: &str, v: Option<f64>| {
            v.ok_or_else(|| ScenarioError::Joint {
                key: format!("controller.nominal.{k}"),
                message: "not resolved: call Scenario::freeze_nominal first".into(),
            })
        };
        Ok(NominalShared {
            bulk_modulus_pa: get("bulk_modulus_pa", self.bulk_modulus_pa)?,
            air_fraction: get("air_fraction", self.air_fraction)?,
            polytropic_index: get("polytropic_index", self.polytropic_index)?,
            tank_pressure_pa: get("tank_pressure_pa", self.tank_pressure_pa)?,
            supply_pressure_pa: get("supply_pressure_pa", self.supply_pressure_pa)?,
            position_noise_sigma_m: get("position_noise_sigma_m", self.position_noise_sigma_m)?,
            pressure_noise_sigma_pa: get("pressure_noise_sigma_pa", self.pressure_noise_sigma_pa)?,
            io_latency_s: get("io_latency_s", self.io_latency_s)?,
        })
    }

    /// Fill what is missing from the plant (idempotent: what is there stays).
    pub(super) fn fill_from_plant(
        &mut self,
        fluid: &FluidParams,
        tank_pressure_pa: f64,
        supply: &SupplyParams,
        sensors: &SensorParams,
        actuators: &BTreeMap<String, ActuatorConfig>,
    ) {
        if self.bulk_modulus_pa.is_none() {
            let ok = fluid.validate().is_ok();
            // An invalid fluid is refused by validation; NaN keeps the
            // nominal from hiding that.
            self.bulk_modulus_pa = Some(if ok {
                Fluid::new(fluid).bulk_modulus(NOMINAL_BULK_MODULUS_AT_PA)
            } else {
                f64::NAN
            });
        }
        self.air_fraction.get_or_insert(fluid.air_fraction);
        self.polytropic_index.get_or_insert(fluid.polytropic_index);
        self.tank_pressure_pa.get_or_insert(tank_pressure_pa);
        self.supply_pressure_pa
            .get_or_insert(nominal_supply_pa(supply));
        let sigma = |band: f64| match sensors.noise_shape {
            NoiseShape::Gaussian3Sigma => band / 3.0,
            NoiseShape::Uniform => band / 3.0_f64.sqrt(),
        };
        self.position_noise_sigma_m
            .get_or_insert(sigma(sensors.position_noise_m));
        self.pressure_noise_sigma_pa
            .get_or_insert(sigma(sensors.pressure_noise_pa));
        self.io_latency_s.get_or_insert(sensors.latency_s);
        for (name, a) in actuators {
            self.joints
                .entry(name.clone())
                .or_insert_with(|| NominalJoint::from_plant(a));
        }
    }

    pub(super) fn validate(&self, c: &mut Check) {
        let p = "controller.nominal";
        let opt = |c: &mut Check, k: &str, v: Option<f64>, lo: f64, hi: f64| match v {
            Some(v) => c.range(&format!("{p}.{k}"), v, lo, hi),
            None => c.fail(
                &format!("{p}.{k}"),
                "(missing)",
                "not resolved (Scenario::freeze_nominal)",
            ),
        };
        opt(
            c,
            "bulk_modulus_pa",
            self.bulk_modulus_pa,
            1.0e6,
            f64::INFINITY,
        );
        opt(c, "air_fraction", self.air_fraction, 0.0, 0.999);
        opt(c, "polytropic_index", self.polytropic_index, 1.0, 2.0);
        opt(c, "tank_pressure_pa", self.tank_pressure_pa, 0.0, 2.0e6);
        opt(
            c,
            "supply_pressure_pa",
            self.supply_pressure_pa,
            1.0e5,
            1.0e8,
        );
        opt(
            c,
            "position_noise_sigma_m",
            self.position_noise_sigma_m,
            0.0,
            0.1,
        );
        opt(
            c,
            "pressure_noise_sigma_pa",
            self.pressure_noise_sigma_pa,
            0.0,
            1.0e7,
        );
        opt(c, "io_latency_s", self.io_latency_s, 0.0, 0.1);
        if let Some(v) = self.rated_payload_kg {
            c.range(&format!("{p}.rated_payload_kg"), v, 0.0, 1.0e5);
        }
        for (name, j) in &self.joints {
            j.validate_at(c, &format!("{p}.{name}"));
        }
    }
}

impl Serialize for NominalConfig {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(None)?;
        for (k, v) in [
            ("bulk_modulus_pa", self.bulk_modulus_pa),
            ("air_fraction", self.air_fraction),
            ("polytropic_index", self.polytropic_index),
            ("tank_pressure_pa", self.tank_pressure_pa),
            ("supply_pressure_pa", self.supply_pressure_pa),
            ("position_noise_sigma_m", self.position_noise_sigma_m),
            ("pressure_noise_sigma_pa", self.pressure_noise_sigma_pa),
            ("io_latency_s", self.io_latency_s),
            ("rated_payload_kg", self.rated_payload_kg),
        ] {
            if let Some(v) = v {
                m.serialize_entry(k, &v)?;
            }
        }
        for (k, v) in &self.joints {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

impl<'de> Deserialize<'de> for NominalConfig {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = NominalConfig;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(
                    f,
                    "the [controller.nominal] table: {} and one table per joint",
                    NOMINAL_KEYS.join(", ")
                )
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<NominalConfig, A::Error> {
                let mut n = NominalConfig::default();
                while let Some(k) = map.next_key::<String>()? {
                    let slot = match k.as_str() {
                        "bulk_modulus_pa" => &mut n.bulk_modulus_pa,
                        "air_fraction" => &mut n.air_fraction,
                        "polytropic_index" => &mut n.polytropic_index,
                        "tank_pressure_pa" => &mut n.tank_pressure_pa,
                        "supply_pressure_pa" => &mut n.supply_pressure_pa,
                        "position_noise_sigma_m" => &mut n.position_noise_sigma_m,
                        "pressure_noise_sigma_pa" => &mut n.pressure_noise_sigma_pa,
                        "io_latency_s" => &mut n.io_latency_s,
                        "rated_payload_kg" => &mut n.rated_payload_kg,
                        _ => {
                            let j: NominalJoint = map.next_value()?;
                            n.joints.insert(k, j);
                            continue;
                        }
                    };
                    *slot = Some(map.next_value()?);
                }
                Ok(n)
            }
        }
        d.deserialize_map(V)
    }
}
