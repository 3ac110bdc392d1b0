//! The messages of the twin's own channels (`/control/<joint>`,
//! `/hydraulics/<actuator>`, `/hydraulics/supply`, `/energy`) and
//! `/joint_states`, each built from a [`Sample`] and written with the
//! decimal places its signal carries.

use super::encode::{FlatField, FlatSchema, FlatValues};
use super::foxglove::Timestamp;
use super::precision::{self, round_decimals};
use crate::sim::{EnergySample, JointSample, Sample};
use serde::{Deserialize, Serialize, Serializer};

const M3S_TO_LPM: f64 = 60_000.0;

/// A flat message of numbers, each field written with the decimal places
/// the signal carries (`Some(d)`, see [`precision`]) or in full (`None`).
/// Generates the struct (plain `f64` fields, read back with serde), its
/// `DECIMALS` table, `values()` at full precision and a `Serialize` that
/// rounds as the table says.
macro_rules! number_message {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[doc = $doc:literal])* $field:ident : $dec:expr $(=> $int:ident)?, )*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Deserialize, Default, PartialEq)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            $( $(#[doc = $doc])* #[serde(deserialize_with = "null_is_nan")] pub $field: f64, )*
        }

        impl $name {
            /// Decimal places each field is written with (`None`: full
            /// precision), in serialisation order.
            pub const DECIMALS: &'static [(&'static str, Option<u32>)] =
                &[ $( (stringify!($field), $dec), )* ];

            /// Fields that are whole numbers (counts, codes): integers on
            /// the wire.
            pub const INTEGERS: &'static [&'static str] =
                &[ $( $( { let _ = stringify!($int); stringify!($field) }, )? )* ];

            /// `(field, value)` at full precision, in serialisation order.
            pub fn values(&self) -> Vec<(&'static str, f64)> {
                vec![ $( (stringify!($field), self.$field), )* ]
            }

            /// The message type for the encoders, named `schema`
            /// (`imstwin.Control`).
            pub fn flat_schema(schema: &'static str) -> FlatSchema {
                FlatSchema {
                    name: schema,
                    fields: Self::DECIMALS
                        .iter()
                        .map(|&(name, decimals)| FlatField {
                            name,
                            decimals,
                            integer: Self::INTEGERS.contains(&name),
                        })
                        .collect(),
                }
            }
        }

        impl FlatValues for $name {
            fn write_json(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
                serde_json::to_writer(out, self)
            }
            fn flat_values(&self) -> Vec<f64> {
                vec![ $( self.$field, )* ]
            }
        }

        impl Serialize for $name {
            fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                use serde::ser::SerializeStruct;
                let mut st = serializer.serialize_struct(stringify!($name), Self::DECIMALS.len())?;
                $( st.serialize_field(
                    stringify!($field),
                    &Written(self.$field, $dec, Self::INTEGERS.contains(&stringify!($field))),
                )?; )*
                st.end()
            }
        }
    };
}

/// A number as written: rounded to `Some(d)` decimals or in full, as an
/// integer when the field is one; NaN and infinities as `null`.
struct Written(f64, Option<u32>, bool);

impl Serialize for Written {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let x = match self.1 {
            Some(d) => round_decimals(self.0, d),
            None => self.0,
        };
        if !x.is_finite() {
            serializer.serialize_none()
        } else if self.2 {
            serializer.serialize_i64(x as i64)
        } else {
            serializer.serialize_f64(x)
        }
    }
}

/// A JSON number, or `null` (the writer's NaN: absent) as NaN.
fn null_is_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

const T: Option<u32> = Some(precision::TIME_S);
const MM: Option<u32> = Some(precision::POSITION_MM);
const MM_S: Option<u32> = Some(precision::VELOCITY_MM_S);
const MPA: Option<u32> = Some(precision::PRESSURE_MPA);
const N: Option<u32> = Some(precision::FORCE_N);
const FRAC: Option<u32> = Some(precision::FRACTION);
const DEG: Option<u32> = Some(precision::ANGLE_DEG);
const LPM: Option<u32> = Some(precision::FLOW_LPM);
const J: Option<u32> = Some(precision::ENERGY_J);
const KG: Option<u32> = Some(precision::MASS_KG);
const COUNT: Option<u32> = Some(precision::COUNT);

number_message! {
    /// /control/JOINT: tracking in piston coordinates and joint angle, and
    /// what the controller saw and answered (held from its last tick).
    pub struct ControlMsg {
        t_s: T,
        /// Reference, measured and true piston position [mm].
        reference_mm: MM,
        measured_mm: MM,
        truth_mm: MM,
        /// Piston error, true - reference [mm] (docs/mcap.md, "Sign convention").
        error_mm: MM,
        funnel_upper_mm: MM,
        funnel_lower_mm: MM,
        velocity_estimate_mm_s: MM_S,
        velocity_true_mm_s: MM_S,
        reference_velocity_mm_s: MM_S,
        pressure_estimate_mpa: MPA,
        pressure_target_mpa: MPA,
        load_force_estimate_n: N,
        /// Valve commands [-1, 1] (dimensionless).
        u_a: None, // the plant's input: full, so that a log replays bit for bit
        u_b: None,
        q_ref_deg: DEG,
        q_deg: DEG,
        /// Joint angle error, true - reference [deg].
        error_deg: DEG,
        /// First error surface (dimensionless for C1, m for C2).
        s1: Some(precision::SURFACE),
        /// IMS mode code (see `Telemetry::mode`).
        mode: COUNT => integer,
        return_setpoint_mpa: MPA,
        return_pressure_mpa: MPA,
        /// Count so far (against the prescribed F(t), before any relaxation).
        funnel_violations: COUNT => integer,
        /// Relaxation R added to F(t) now [mm] (the barrier's edges are
        /// delta (F + R)), and the time so far with R > 0 [s].
        funnel_relaxation_mm: MM,
        relaxed_time_s: T,
    }
}

number_message! {
    /// /hydraulics/NAME_cyl: one cylinder and its two port valves.
    pub struct HydraulicsMsg {
        t_s: T,
        p_a_mpa: MPA,
        p_b_mpa: MPA,
        q_a_lpm: LPM,
        q_b_lpm: LPM,
        /// Spool positions [-1, 1] (dimensionless).
        spool_a: FRAC,
        spool_b: FRAC,
        /// Pin force, pressure force `A_A p_A - A_B p_B`, friction [N].
        force_n: N,
        pressure_force_n: N,
        friction_n: N,
        position_mm: MM,
        velocity_mm_s: MM_S,
    }
}

number_message! {
    /// /hydraulics/supply.
    pub struct SupplyMsg {
        t_s: T,
        p_s_mpa: MPA,
        q_pump_lpm: LPM,
        q_relief_lpm: LPM,
        target_mpa: MPA,
        payload_kg: KG,
    }
}

number_message! {
    /// /energy: the hydraulic ledger since the start [J].
    pub struct EnergyMsg {
        t_s: T,
        pump_j: J,
        useful_work_j: J,
        throttle_loss_j: J,
        relief_loss_j: J,
        leakage_loss_j: J,
        stored_change_j: J,
        /// Fraction of the pump energy (dimensionless), in full: a relative
        /// error near 0 needs its significant digits, not fixed decimals.
        balance_error: None,
    }
}

impl ControlMsg {
    /// The message of joint sample `j` at `t` [s].
    pub fn from_sample(t: f64, j: &JointSample) -> ControlMsg {
        let tel = &j.telemetry;
        ControlMsg {
            t_s: t,
            reference_mm: j.x_ref.position_m * 1e3,
            measured_mm: j.measurement.position_m * 1e3,
            truth_mm: j.x_m * 1e3,
            error_mm: (j.x_m - j.x_ref.position_m) * 1e3,
            funnel_upper_mm: tel.funnel_upper_m * 1e3,
            funnel_lower_mm: tel.funnel_lower_m * 1e3,
            velocity_estimate_mm_s: tel.velocity_estimate_m_s * 1e3,
            velocity_true_mm_s: j.v_m_s * 1e3,
            reference_velocity_mm_s: j.x_ref.velocity_m_s * 1e3,
            pressure_estimate_mpa: tel.pressure_estimate_pa / 1e6,
            pressure_target_mpa: tel.pressure_target_pa / 1e6,
            load_force_estimate_n: tel.load_force_estimate_n,
            u_a: j.command.u_a,
            u_b: j.command.u_b,
            q_ref_deg: j.q_ref_rad.to_degrees(),
            q_deg: j.q_rad.to_degrees(),
            error_deg: (j.q_rad - j.q_ref_rad).to_degrees(),
            s1: tel.s1,
            mode: tel.mode as f64,
            return_setpoint_mpa: tel.return_setpoint_pa / 1e6,
            return_pressure_mpa: tel.return_pressure_pa / 1e6,
            funnel_violations: tel.funnel_violations as f64,
            funnel_relaxation_mm: tel.funnel_relaxation_m * 1e3,
            relaxed_time_s: tel.relaxed_time_s,
        }
    }
}

impl HydraulicsMsg {
    /// The message of joint sample `j`'s cylinder at `t` [s].
    pub fn from_sample(t: f64, j: &JointSample) -> HydraulicsMsg {
        HydraulicsMsg {
            t_s: t,
            p_a_mpa: j.p_a_pa / 1e6,
            p_b_mpa: j.p_b_pa / 1e6,
            q_a_lpm: j.flow_a_m3_s * M3S_TO_LPM,
            q_b_lpm: j.flow_b_m3_s * M3S_TO_LPM,
            spool_a: j.spool_a,
            spool_b: j.spool_b,
            force_n: j.force_n,
            pressure_force_n: j.pressure_force_n,
            friction_n: j.friction_n,
            position_mm: j.x_m * 1e3,
            velocity_mm_s: j.v_m_s * 1e3,
        }
    }
}

impl SupplyMsg {
    /// The supply message of sample `s`.
    pub fn from_sample(s: &Sample) -> SupplyMsg {
        SupplyMsg {
            t_s: s.t_s,
            p_s_mpa: s.supply.pressure_pa / 1e6,
            q_pump_lpm: s.supply.pump_flow_m3_s * M3S_TO_LPM,
            q_relief_lpm: s.supply.relief_flow_m3_s * M3S_TO_LPM,
            target_mpa: s.supply.target_pa / 1e6,
            payload_kg: s.payload_kg,
        }
    }
}

impl EnergyMsg {
    /// The ledger `e` at `t` [s].
    pub fn from_sample(t: f64, e: &EnergySample) -> EnergyMsg {
        EnergyMsg {
            t_s: t,
            pump_j: e.pump_j,
            useful_work_j: e.useful_work_j,
            throttle_loss_j: e.throttle_loss_j,
            relief_loss_j: e.relief_loss_j,
            leakage_loss_j: e.leakage_loss_j,
            stored_change_j: e.stored_change_j,
            balance_error: e.balance_error,
        }
    }
}

/// ROS std_msgs/Header.
#[derive(Debug, Clone, Serialize, Deserialize, Default, PartialEq)]
pub struct Header {
    pub stamp: Timestamp,
    pub frame_id: String,
}

/// /joint_states, shaped like ROS sensor_msgs/JointState: per actuated
/// joint its name, position [rad], velocity [rad/s] and effort [N m] (the
/// cylinder's pin force about the joint), then the passive linkage hinges
/// (four-bar side link and H-link) with effort 0, so the message holds the
/// whole configuration.
#[derive(Debug, Clone, Serialize, Deserialize, Default, PartialEq)]
pub struct JointStateMsg {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

impl JointStateMsg {
    pub const NAME: &'static str = "sensor_msgs/JointState";
    pub const JSON_SCHEMA: &'static str = r#"{"title":"sensor_msgs/JointState","type":"object","properties":{"header":{"type":"object","properties":{"stamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"}}},"name":{"type":"array","items":{"type":"string"}},"position":{"type":"array","items":{"type":"number"},"description":"rad"},"velocity":{"type":"array","items":{"type":"number"},"description":"rad/s"},"effort":{"type":"array","items":{"type":"number"},"description":"N m"}}}"#;
}

/// The field names of a message type, in serialisation order.
pub fn fields<T: Serialize + Default>() -> Vec<String> {
    match serde_json::to_value(T::default()) {
        Ok(serde_json::Value::Object(m)) => m.keys().cloned().collect(),
        _ => Vec::new(),
    }
}

/// Nanoseconds of simulated time (MCAP log time starts at 0 = run start).
pub(crate) fn ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}
