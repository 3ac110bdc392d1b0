//! The units a log's columns may be in, and their factors to SI.
//!
//! A unit is one of the names below (case as written); pressures are gauge
//! unless the unit ends in ` abs` (then `P_ATM` is subtracted after the
//! factor). Commands are fractions of full spool travel (`1`) or percent.

use crate::control::P_ATM;

/// What a column measures: decides which units it may have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    Time,
    Length,
    Angle,
    Pressure,
    Command,
}

impl Quantity {
    /// The units allowed for this quantity, for messages.
    pub fn allowed(self) -> &'static str {
        match self {
            Quantity::Time => "s, ms, us, ns",
            Quantity::Length => "m, cm, mm, um, in",
            Quantity::Angle => "rad, mrad, deg",
            Quantity::Pressure => {
                "Pa, kPa, MPa, bar, psi (gauge; add \" abs\" for absolute, e.g. \"bar abs\")"
            }
            Quantity::Command => {
                "1 (fraction of full spool travel, in [-1, 1]), % (in [-100, 100])"
            }
        }
    }

    /// The unit the twin reports this quantity in (its fit tables and plots).
    pub fn report_unit(self) -> &'static str {
        match self {
            Quantity::Time => "s",
            Quantity::Length => "mm",
            Quantity::Angle => "deg",
            Quantity::Pressure => "MPa",
            Quantity::Command => "1",
        }
    }

    /// SI value -> report unit.
    pub fn to_report(self, si: f64) -> f64 {
        match self {
            Quantity::Length => si * 1e3,
            Quantity::Angle => si.to_degrees(),
            Quantity::Pressure => si * 1e-6,
            _ => si,
        }
    }
}

/// A parsed unit: `si = raw * factor + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unit {
    pub factor: f64,
    pub offset: f64,
}

impl Unit {
    pub fn to_si(self, raw: f64) -> f64 {
        raw * self.factor + self.offset
    }
}

/// Parse `text` as a unit of `q`; the error lists the allowed units.
pub fn parse(q: Quantity, text: &str) -> Result<Unit, String> {
    let t = text.trim();
    let plain = |factor: f64| {
        Some(Unit {
            factor,
            offset: 0.0,
        })
    };
    let unit = match q {
        Quantity::Time => match t {
            "s" => plain(1.0),
            "ms" => plain(1e-3),
            "us" | "µs" => plain(1e-6),
            "ns" => plain(1e-9),
            _ => None,
        },
        Quantity::Length => match t {
            "m" => plain(1.0),
            "cm" => plain(1e-2),
            "mm" => plain(1e-3),
            "um" | "µm" => plain(1e-6),
            "in" => plain(0.0254),
            _ => None,
        },
        Quantity::Angle => match t {
            "rad" => plain(1.0),
            "mrad" => plain(1e-3),
            "deg" => plain(std::f64::consts::PI / 180.0),
            _ => None,
        },
        Quantity::Pressure => {
            let (name, absolute) = match t.strip_suffix(" abs") {
                Some(n) => (n.trim_end(), true),
                None => (t, false),
            };
            let factor = match name {
                "Pa" => Some(1.0),
                "kPa" => Some(1e3),
                "MPa" => Some(1e6),
                "bar" => Some(1e5),
                "psi" => Some(6_894.757_293_168_361),
                _ => None,
            };
            factor.map(|factor| Unit {
                factor,
                offset: if absolute { -P_ATM } else { 0.0 },
            })
        }
        Quantity::Command => match t {
            "1" | "" => plain(1.0),
            "%" => plain(0.01),
            _ => None,
        },
    };
    unit.ok_or_else(|| format!("unit \"{text}\" does not parse; allowed: {}", q.allowed()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_convert_to_si_and_unknown_ones_are_refused() {
        let bar = parse(Quantity::Pressure, "bar").unwrap();
        assert_eq!(bar.to_si(10.0), 1.0e6);
        let abs = parse(Quantity::Pressure, "bar abs").unwrap();
        assert!((abs.to_si(1.01325) - 0.0).abs() < 1e-9);
        assert_eq!(parse(Quantity::Length, "mm").unwrap().to_si(2.0), 2e-3);
        assert_eq!(parse(Quantity::Command, "%").unwrap().to_si(50.0), 0.5);
        assert!(
            (parse(Quantity::Angle, "deg").unwrap().to_si(180.0) - std::f64::consts::PI).abs()
                < 1e-15
        );
        let e = parse(Quantity::Pressure, "atm").unwrap_err();
        assert!(e.contains("\"atm\"") && e.contains("MPa"), "{e}");
        assert!(parse(Quantity::Length, "deg").is_err());
    }
}
