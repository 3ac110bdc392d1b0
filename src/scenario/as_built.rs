//! The as-built machine: the plant is the machine of `[machine]` built to
//! tolerance, not the datasheet machine the controllers believe in.
//!
//! `[machine] build = "as-built"` (default) draws, from the scenario's seed,
//! each toleranced quantity of the plant uniformly within `[machine.tolerances]`
//! around its datasheet value (the value the file gives): the fluid's moduli
//! and air content, per cylinder its seal friction levels, dead volumes and
//! leakage, per valve its flow gain, lap and spool frequency, and the mass of
//! every moving link of the MJCF. `build = "datasheet"` builds the file's
//! values exactly. `[controller.nominal]` is frozen from the datasheet values
//! when the file is loaded, so what the controllers believe never follows a
//! draw. Ranges and their sources: docs/as-built.md.
//!
//! Each quantity has its own random stream, keyed by the seed and the
//! quantity's name (`boom.valve.rated_flow`, `body.arm.mass`): a draw does not
//! depend on the sensor noise (seeded from the same seed, but other streams),
//! on the order of the joints, or on the other tolerances. A tolerance of 0
//! gives the datasheet value exactly (the factor is exactly 1).

use super::{ActuatorConfig, Check};
use crate::hydraulics::FluidParams;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Which machine the plant is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Build {
    /// Every toleranced quantity drawn within `[machine.tolerances]` from
    /// the scenario's seed (default).
    #[default]
    AsBuilt,
    /// Exactly the values of the file (the datasheet machine).
    Datasheet,
}

/// `[machine.tolerances]`: half-widths of the uniform ranges the as-built
/// machine is drawn from. `*_rel` are relative (the value times `1 + r u`,
/// `u` uniform in [-1, 1)); `valve_lap_abs` is absolute (the lap plus
/// `a u`, in fractions of the spool stroke). Defaults and their basis:
/// docs/as-built.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Tolerances {
    /// Oil bulk modulus (temperature, oil grade) [-]. Default 0.10.
    pub oil_bulk_modulus_rel: f64,
    /// Equivalent modulus of hoses and walls (hose type, length) [-]. Default 0.25.
    pub hose_bulk_modulus_rel: f64,
    /// Free-air fraction (entrained air, bleeding) [-]. Default 0.5.
    pub air_fraction_rel: f64,
    /// Seal Coulomb levels, preload and pressure coefficient together, per
    /// cylinder [-]. Default 0.3.
    pub coulomb_rel: f64,
    /// Viscous seal friction per cylinder [-]. Default 0.3.
    pub viscous_rel: f64,
    /// Rated flow (flow gain) of each joint's valves [-]. Default 0.10.
    pub valve_flow_rel: f64,
    /// Spool lap of each joint's valves, absolute [-] of the spool stroke;
    /// the drawn lap is kept at or above the electronics' jump
    /// (`overlap_compensation`). Default 0.01.
    pub valve_lap_abs: f64,
    /// Spool natural frequency of each joint's valves [-]. Default 0.10.
    pub spool_frequency_rel: f64,
    /// Dead volume of each chamber (hose lengths, fittings) [-]. Default 0.2.
    pub dead_volume_rel: f64,
    /// Internal (piston seal) leakage coefficient per cylinder [-]. Default 0.5.
    pub leakage_rel: f64,
    /// Mass and inertia of every moving link of the MJCF [-]. Default 0.05.
    pub link_mass_rel: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            oil_bulk_modulus_rel: 0.10,
            hose_bulk_modulus_rel: 0.25,
            air_fraction_rel: 0.5,
            coulomb_rel: 0.3,
            viscous_rel: 0.3,
            valve_flow_rel: 0.10,
            valve_lap_abs: 0.01,
            spool_frequency_rel: 0.10,
            dead_volume_rel: 0.2,
            leakage_rel: 0.5,
            link_mass_rel: 0.05,
        }
    }
}

impl Tolerances {
    /// Every tolerance 0: the datasheet machine.
    pub fn none() -> Tolerances {
        Tolerances {
            oil_bulk_modulus_rel: 0.0,
            hose_bulk_modulus_rel: 0.0,
            air_fraction_rel: 0.0,
            coulomb_rel: 0.0,
            viscous_rel: 0.0,
            valve_flow_rel: 0.0,
            valve_lap_abs: 0.0,
            spool_frequency_rel: 0.0,
            dead_volume_rel: 0.0,
            leakage_rel: 0.0,
            link_mass_rel: 0.0,
        }
    }

    /// The keys and values, in the table's order.
    fn entries(&self) -> [(&'static str, f64, f64); 11] {
        [
            ("oil_bulk_modulus_rel", self.oil_bulk_modulus_rel, 0.5),
            ("hose_bulk_modulus_rel", self.hose_bulk_modulus_rel, 0.9),
            ("air_fraction_rel", self.air_fraction_rel, 0.99),
            ("coulomb_rel", self.coulomb_rel, 0.9),
            ("viscous_rel", self.viscous_rel, 0.9),
            ("valve_flow_rel", self.valve_flow_rel, 0.5),
            ("valve_lap_abs", self.valve_lap_abs, 0.2),
            ("spool_frequency_rel", self.spool_frequency_rel, 0.5),
            ("dead_volume_rel", self.dead_volume_rel, 0.9),
            ("leakage_rel", self.leakage_rel, 0.99),
            ("link_mass_rel", self.link_mass_rel, 0.5),
        ]
    }

    pub(super) fn validate(&self, c: &mut Check) {
        for (k, v, hi) in self.entries() {
            c.range(&format!("machine.tolerances.{k}"), v, 0.0, hi);
        }
    }
}

/// What one joint's cylinder and valves were built with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointDraw {
    pub rated_flow_lpm: f64,
    pub overlap_fraction: f64,
    pub spool_frequency_hz: f64,
    pub dead_volume_a_m3: f64,
    pub dead_volume_b_m3: f64,
    pub viscous_n_s_per_m: f64,
    pub coulomb_n: f64,
    pub coulomb_per_pa: f64,
    pub leakage_m3_per_s_pa: f64,
}

impl JointDraw {
    fn of(a: &ActuatorConfig) -> JointDraw {
        let c = &a.cylinder;
        JointDraw {
            rated_flow_lpm: a.valve.rated_flow_lpm,
            overlap_fraction: a.valve.overlap_fraction,
            spool_frequency_hz: a.valve.spool_frequency_hz,
            dead_volume_a_m3: c.dead_volume_a_m3,
            dead_volume_b_m3: c.dead_volume_b_m3,
            viscous_n_s_per_m: c.friction.viscous_n_s_per_m,
            coulomb_n: c.friction.coulomb_n,
            coulomb_per_pa: c.friction.coulomb_per_pa,
            leakage_m3_per_s_pa: c.leakage_m3_per_s_pa,
        }
    }
}

/// What the fluid was built with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FluidDraw {
    pub oil_bulk_modulus_pa: f64,
    pub hose_bulk_modulus_pa: f64,
    pub air_fraction: f64,
}

/// One link's mass: the MJCF's (datasheet) and the built one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BodyDraw {
    pub datasheet_mass_kg: f64,
    pub mass_kg: f64,
}

impl BodyDraw {
    /// Built over datasheet mass (the factor on the mass and the inertia).
    pub fn scale(&self) -> f64 {
        self.mass_kg / self.datasheet_mass_kg
    }
}

/// The machine a run simulates: which build, from which seed, and every
/// drawn value (for the datasheet build: the file's values). Carried in the
/// metrics JSON (`machine`) and the MCAP metadata (`machine_build`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct MachineDraw {
    pub build: Build,
    /// The seed the draws come from (the scenario's).
    pub seed: u64,
    pub fluid: Option<FluidDraw>,
    pub joints: BTreeMap<String, JointDraw>,
    /// Links by MJCF body name.
    pub bodies: BTreeMap<String, BodyDraw>,
}

/// SplitMix64 finaliser.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// FNV-1a of a key.
fn fnv(key: &str) -> u64 {
    key.bytes().fold(0xCBF2_9CE4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01B3)
    })
}

/// Domain tag of the machine streams (the sensors use `seed` with a stream
/// number per joint; these never coincide with them).
const MACHINE_STREAM: u64 = 0x6D61_6368_696E_6521; // "machine!"

/// Uniform in [-1, 1) from the stream of (`seed`, `key`).
pub fn unit_draw(seed: u64, key: &str) -> f64 {
    let s = mix(seed ^ MACHINE_STREAM ^ mix(fnv(key)));
    ChaCha8Rng::seed_from_u64(s).random_range(-1.0..1.0)
}

/// The as-built drawer of one scenario.
pub struct Drawer {
    pub seed: u64,
    pub tol: Tolerances,
}

impl Drawer {
    /// `value (1 + rel u)`, exactly `value` for `rel = 0`.
    fn rel(&self, key: &str, value: f64, rel: f64) -> f64 {
        if rel == 0.0 {
            return value;
        }
        value * (1.0 + rel * unit_draw(self.seed, key))
    }

    /// The fluid as built.
    pub fn fluid(&self, f: &FluidParams) -> FluidParams {
        let t = &self.tol;
        FluidParams {
            oil_bulk_modulus_pa: self.rel(
                "fluid.oil_bulk_modulus",
                f.oil_bulk_modulus_pa,
                t.oil_bulk_modulus_rel,
            ),
            hose_bulk_modulus_pa: self.rel(
                "fluid.hose_bulk_modulus",
                f.hose_bulk_modulus_pa,
                t.hose_bulk_modulus_rel,
            ),
            air_fraction: self.rel("fluid.air_fraction", f.air_fraction, t.air_fraction_rel),
            ..f.clone()
        }
    }

    /// Joint `name`'s cylinder and valves as built.
    pub fn actuator(&self, name: &str, a: &ActuatorConfig) -> ActuatorConfig {
        let t = &self.tol;
        let mut b = a.clone();
        let key = |k: &str| format!("{name}.{k}");
        let c = &mut b.cylinder;
        let coulomb = self.rel(&key("cylinder.coulomb"), 1.0, t.coulomb_rel);
        c.friction.coulomb_n *= coulomb;
        c.friction.coulomb_per_pa *= coulomb;
        c.friction.viscous_n_s_per_m = self.rel(
            &key("cylinder.viscous"),
            c.friction.viscous_n_s_per_m,
            t.viscous_rel,
        );
        c.dead_volume_a_m3 = self.rel(
            &key("cylinder.dead_volume_a"),
            c.dead_volume_a_m3,
            t.dead_volume_rel,
        );
        c.dead_volume_b_m3 = self.rel(
            &key("cylinder.dead_volume_b"),
            c.dead_volume_b_m3,
            t.dead_volume_rel,
        );
        c.leakage_m3_per_s_pa = self.rel(
            &key("cylinder.leakage"),
            c.leakage_m3_per_s_pa,
            t.leakage_rel,
        );
        let v = &mut b.valve;
        v.rated_flow_lpm = self.rel(&key("valve.rated_flow"), v.rated_flow_lpm, t.valve_flow_rel);
        v.spool_frequency_hz = self.rel(
            &key("valve.spool_frequency"),
            v.spool_frequency_hz,
            t.spool_frequency_rel,
        );
        if t.valve_lap_abs != 0.0 {
            let lap =
                v.overlap_fraction + t.valve_lap_abs * unit_draw(self.seed, &key("valve.lap"));
            v.overlap_fraction = lap.clamp(v.overlap_compensation, 0.49);
        }
        b
    }

    /// A link's mass as built.
    pub fn body_mass(&self, name: &str, mass_kg: f64) -> f64 {
        self.rel(
            &format!("body.{name}.mass"),
            mass_kg,
            self.tol.link_mass_rel,
        )
    }
}

impl MachineDraw {
    /// The record of a plant built with `fluid` and `joints` (the values
    /// used) and the link masses `bodies` (name, datasheet, built).
    pub fn record(
        build: Build,
        seed: u64,
        fluid: &FluidParams,
        joints: &BTreeMap<String, ActuatorConfig>,
        bodies: &[(String, f64, f64)],
    ) -> MachineDraw {
        MachineDraw {
            build,
            seed,
            fluid: Some(FluidDraw {
                oil_bulk_modulus_pa: fluid.oil_bulk_modulus_pa,
                hose_bulk_modulus_pa: fluid.hose_bulk_modulus_pa,
                air_fraction: fluid.air_fraction,
            }),
            joints: joints
                .iter()
                .map(|(n, a)| (n.clone(), JointDraw::of(a)))
                .collect(),
            bodies: bodies
                .iter()
                .map(|(n, d, m)| {
                    (
                        n.clone(),
                        BodyDraw {
                            datasheet_mass_kg: *d,
                            mass_kg: *m,
                        },
                    )
                })
                .collect(),
        }
    }
}
