//! Floats written with the precision the signals carry.
//!
//! Decimal places per kind of logged signal, in the unit of its field name.
//! Each is finer than what the signal carries (sensor noise and resolution,
//! `/work/shared/spec/rig-datasheets.md`), so rounding never hides a real
//! change, but drops the 10-12 digits of float noise beyond it; the
//! rounding itself ([`round_decimals`]) and a serde wrapper ([`Fixed`]).

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Piston positions [mm]: 1 um, 100 x finer than the 0.1 mm step of an
/// encoder draw-wire sensor and 500 x finer than the cable sensors'
/// ±0.5 mm noise.
pub const POSITION_MM: u32 = 3;
/// Piston speeds [mm/s]: 1 um/s.
pub const VELOCITY_MM_S: u32 = 3;
/// Lengths and speeds in metres [m], [m/s]: 1 um, 1 um/s.
pub const POSITION_M: u32 = 6;
/// Joint angles [deg]: 1e-4 deg = 1.7 urad, 5 um at the 3 m boom.
pub const ANGLE_DEG: u32 = 4;
/// Pressures [MPa]: 100 Pa, 10 x finer than the 1 kPa quantum of the
/// pressure sensor model and 700 x finer than the ±0.07 MPa noise.
pub const PRESSURE_MPA: u32 = 4;
/// Flows [L/min]: 1 mL/min (a closed edge leaks ~0.1 L/min).
pub const FLOW_LPM: u32 = 3;
/// Spool positions and valve commands [-1, 1]: 1e-4 of full stroke.
pub const FRACTION: u32 = 4;
/// Forces [kN]: 1 N.
pub const FORCE_KN: u32 = 3;
/// Forces [N]: 1 N (100 Pa, the pressure step, on the 0.01 m^2 of a
/// 110 mm bore is 1 N).
pub const FORCE_N: u32 = 0;
/// Dimensionless error surfaces (`s1`): 1e-6 (1 um for C2's metres).
pub const SURFACE: u32 = 6;
/// Counts and mode codes: whole numbers.
pub const COUNT: u32 = 0;
/// Positions in the 3-D view [m]: 1 mm (drawn geometry; /tf and
/// /joint_states keep full precision).
pub const DRAWING_M: u32 = crate::drawing::DECIMALS_M;
/// Quaternion components and colours in the 3-D view: 1e-4.
pub const DRAWING_UNIT: u32 = 4;
/// Energies [J]: 0.01 J (a dig cycle moves ~1e5 J).
pub const ENERGY_J: u32 = 2;
/// Masses [kg]: 1 g.
pub const MASS_KG: u32 = 3;
/// Times [s]: 1 us (the physics step is 1 ms).
pub const TIME_S: u32 = 6;

pub use crate::decimal::round_decimals;

/// A number serialised with `D` decimal places (see [`round_decimals`]);
/// NaN and infinities as `null`. Use as a field type,
/// `pressure_a_mpa: Fixed<{ precision::PRESSURE_MPA }>`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Fixed<const D: u32>(pub f64);

impl<const D: u32> Serialize for Fixed<D> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let x = round_decimals(self.0, D);
        if x.is_finite() {
            serializer.serialize_f64(x)
        } else {
            serializer.serialize_none()
        }
    }
}

impl<'de, const D: u32> Deserialize<'de> for Fixed<D> {
    fn deserialize<De: Deserializer<'de>>(deserializer: De) -> Result<Self, De::Error> {
        Ok(Fixed(
            Option::<f64>::deserialize(deserializer)?.unwrap_or(f64::NAN),
        ))
    }
}

/// `serialize_with` helpers for plain `f64` fields:
/// `#[serde(serialize_with = "crate::log::precision::fixed::<3, _>")]`.
pub fn fixed<const D: u32, S: Serializer>(x: &f64, serializer: S) -> Result<S::Ok, S::Error> {
    Fixed::<D>(*x).serialize(serializer)
}

// ---------------------------------------------------------------------------
// The hydraulic cylinders in the 3-D view (`foxglove.SceneUpdate`).

#[cfg(test)]
mod tests {
    use super::*;

    /// Logged values round-trip within the precision they are written with:
    /// |parse(json(Fixed<D>(x))) - x| <= 0.5e-D (plus one ulp of x), and
    /// the JSON has at most D decimals.
    #[test]
    fn fixed_precision_round_trips_within_half_a_step() {
        let mut x = 0.123_456_789_f64;
        for d in [2u32, 3, 4, 6] {
            for k in 0..2000 {
                // Deterministic spread over signs and magnitudes 1e-3 .. 1e4.
                x = (x * 7919.0 + 0.271_3).fract();
                let v = (x - 0.5) * 10f64.powi((k % 8) - 3);
                let text = match d {
                    2 => serde_json::to_string(&Fixed::<2>(v)),
                    3 => serde_json::to_string(&Fixed::<3>(v)),
                    4 => serde_json::to_string(&Fixed::<4>(v)),
                    _ => serde_json::to_string(&Fixed::<6>(v)),
                }
                .unwrap();
                let back: f64 = text.parse().unwrap();
                let step = 10f64.powi(-(d as i32));
                assert!(
                    (back - v).abs() <= 0.5 * step + 2.0 * f64::EPSILON * v.abs(),
                    "{v} with {d} decimals wrote {text}"
                );
                // No longer than the number printed with d decimals.
                let fixed_text = format!("{:.*}", d as usize, round_decimals(v, d));
                assert!(
                    text.len() <= fixed_text.len().max(3),
                    "{v} with {d} decimals wrote {text}, longer than {fixed_text}"
                );
            }
        }
        assert_eq!(
            serde_json::to_string(&Fixed::<3>(f64::NAN)).unwrap(),
            "null"
        );
        assert_eq!(
            serde_json::to_string(&Fixed::<1>(0.1 + 0.2)).unwrap(),
            "0.3"
        );
        assert_eq!(round_decimals(-0.0004, 3), 0.0);
    }
}
