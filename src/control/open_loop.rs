//! Open-loop valve commands played from a schedule; measurements are ignored.
//!
//! Per port a list of segments. A segment starts at its `t_s` (step) or `t0_s`
//! (ramp); at any time the latest-started segment decides the command: a step
//! holds its `u`, a ramp interpolates from `u0` to `u1` over `[t0_s, t1_s]`
//! and holds `u1` after, a chirp sweeps a sine over `[t0_s, t1_s]` and holds
//! its `offset` after. Before the first segment the port is at 0. Times are
//! the measurement's `t` (simulation time) [s].

use serde::{Deserialize, Serialize};

use super::error::{check, join_key};
use super::{
    Command, ConfigError, ControlError, JointController, Measurement, Reference, Telemetry,
};

/// One schedule segment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Segment {
    /// From `t_s` on, command `u`.
    Step { t_s: f64, u: f64 },
    /// Linear from `u0` at `t0_s` to `u1` at `t1_s`, then `u1`.
    Ramp {
        t0_s: f64,
        t1_s: f64,
        u0: f64,
        u1: f64,
    },
    /// A linear frequency sweep from `f0_hz` at `t0_s` to `f1_hz` at `t1_s`:
    /// `offset + amplitude sin(2 pi (f0 tau + (f1 - f0) tau^2 / (2 T)))`,
    /// `tau = t - t0_s`, `T = t1_s - t0_s`; then `offset`. Excites the
    /// oil-column modes and, through the reversals, the seals' friction
    /// (the calibration's excitation, docs/calibration.md). A negative
    /// amplitude inverts the sine (port B against port A).
    Chirp {
        t0_s: f64,
        t1_s: f64,
        f0_hz: f64,
        f1_hz: f64,
        amplitude: f64,
        #[serde(default)]
        offset: f64,
    },
}

impl Segment {
    fn start(&self) -> f64 {
        match self {
            Segment::Step { t_s, .. } => *t_s,
            Segment::Ramp { t0_s, .. } | Segment::Chirp { t0_s, .. } => *t0_s,
        }
    }
    fn value(&self, t: f64) -> f64 {
        match *self {
            Segment::Step { u, .. } => u,
            Segment::Ramp { t0_s, t1_s, u0, u1 } => {
                if t >= t1_s {
                    u1
                } else {
                    u0 + (u1 - u0) * (t - t0_s) / (t1_s - t0_s)
                }
            }
            Segment::Chirp {
                t0_s,
                t1_s,
                f0_hz,
                f1_hz,
                amplitude,
                offset,
            } => {
                if t >= t1_s {
                    return offset;
                }
                let tau = t - t0_s;
                let phase = f0_hz * tau + (f1_hz - f0_hz) * tau * tau / (2.0 * (t1_s - t0_s));
                offset + amplitude * (std::f64::consts::TAU * phase).sin()
            }
        }
    }
}

/// Schedules of both ports (key `controller.open_loop`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpenLoopParams {
    /// Port A segments.
    pub port_a: Vec<Segment>,
    /// Port B segments.
    pub port_b: Vec<Segment>,
}

impl OpenLoopParams {
    pub const PREFIX: &'static str = "controller.open_loop";
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.validate_at(Self::PREFIX)
    }
    pub fn validate_at(&self, p: &str) -> Result<(), ConfigError> {
        for (port, segs) in [("port_a", &self.port_a), ("port_b", &self.port_b)] {
            for (i, s) in segs.iter().enumerate() {
                let k = join_key(p, &format!("{port}[{i}]"));
                match *s {
                    Segment::Step { t_s, u } => {
                        check(&k, "t_s", t_s, t_s >= 0.0, ">= 0")?;
                        check(&k, "u", u, (-1.0..=1.0).contains(&u), "in [-1, 1]")?;
                    }
                    Segment::Ramp { t0_s, t1_s, u0, u1 } => {
                        check(&k, "t0_s", t0_s, t0_s >= 0.0, ">= 0")?;
                        check(&k, "t1_s", t1_s, t1_s > t0_s, "> t0_s")?;
                        check(&k, "u0", u0, (-1.0..=1.0).contains(&u0), "in [-1, 1]")?;
                        check(&k, "u1", u1, (-1.0..=1.0).contains(&u1), "in [-1, 1]")?;
                    }
                    Segment::Chirp {
                        t0_s,
                        t1_s,
                        f0_hz,
                        f1_hz,
                        amplitude,
                        offset,
                    } => {
                        check(&k, "t0_s", t0_s, t0_s >= 0.0, ">= 0")?;
                        check(&k, "t1_s", t1_s, t1_s > t0_s, "> t0_s")?;
                        check(
                            &k,
                            "f0_hz",
                            f0_hz,
                            f0_hz > 0.0 && f0_hz <= 100.0,
                            "in (0, 100]",
                        )?;
                        check(
                            &k,
                            "f1_hz",
                            f1_hz,
                            f1_hz > 0.0 && f1_hz <= 100.0,
                            "in (0, 100]",
                        )?;
                        check(
                            &k,
                            "offset",
                            offset,
                            (-1.0..=1.0).contains(&offset),
                            "in [-1, 1]",
                        )?;
                        check(
                            &k,
                            "amplitude",
                            amplitude,
                            offset.abs() + amplitude.abs() <= 1.0,
                            "in [-(1 - |offset|), 1 - |offset|] (negative: the sine inverted)",
                        )?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// Value of a schedule at `t`.
pub fn schedule_value(segs: &[Segment], t: f64) -> f64 {
    let mut best: Option<&Segment> = None;
    for s in segs {
        #[allow(clippy::unnecessary_map_or)] // is_none_or needs Rust 1.82; the crate targets 1.80
        if s.start() <= t && best.map_or(true, |b| s.start() >= b.start()) {
            best = Some(s);
        }
    }
    best.map_or(0.0, |s| s.value(t))
}

/// Open-loop "controller".
#[derive(Clone, Debug)]
pub struct OpenLoopController {
    pub params: OpenLoopParams,
    tel: Telemetry,
}

impl OpenLoopController {
    pub fn new(params: &OpenLoopParams) -> Result<Self, ControlError> {
        params.validate()?;
        Ok(Self {
            params: params.clone(),
            tel: Telemetry::default(),
        })
    }
    /// Command at time `t`.
    pub fn command_at(&self, t: f64) -> Command {
        Command {
            u_a: schedule_value(&self.params.port_a, t),
            u_b: schedule_value(&self.params.port_b, t),
        }
    }
}

impl JointController for OpenLoopController {
    fn update(&mut self, m: &Measurement, _r: &Reference) -> Command {
        let c = self.command_at(m.t);
        self.tel = Telemetry {
            blend: 1.0,
            ..Telemetry::default()
        };
        c
    }
    fn telemetry(&self) -> Telemetry {
        self.tel
    }
    fn funnel_violations(&self) -> u64 {
        0
    }
    fn name(&self) -> &'static str {
        "open_loop"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chirp starts at its offset, sweeps its frequency linearly (the
    /// count of zero crossings of `u - offset` over the sweep is
    /// `(f0 + f1) T` within one) and holds its offset after `t1_s`.
    #[test]
    fn a_chirp_sweeps_between_its_frequencies_and_then_holds_its_offset() {
        let c = Segment::Chirp {
            t0_s: 1.0,
            t1_s: 5.0,
            f0_hz: 0.5,
            f1_hz: 4.5,
            amplitude: 0.3,
            offset: 0.1,
        };
        let segs = [c];
        assert!((schedule_value(&segs, 1.0) - 0.1).abs() < 1e-12);
        assert_eq!(schedule_value(&segs, 0.5), 0.0);
        assert!((schedule_value(&segs, 6.0) - 0.1).abs() < 1e-12);
        let n = 40_000;
        let mut crossings = 0;
        let mut last = 0.0;
        for k in 1..n {
            let t = 1.0 + 4.0 * k as f64 / n as f64;
            let v = schedule_value(&segs, t) - 0.1;
            if k > 1 && v * last < 0.0 {
                crossings += 1;
            }
            last = v;
            assert!(v.abs() <= 0.3 + 1e-12);
        }
        // Phase advance (f0 + f1)/2 * T = 10 cycles: 20 half-cycle crossings.
        assert!((crossings as i64 - 20).abs() <= 1, "{crossings}");
        let bad = OpenLoopParams {
            port_a: vec![Segment::Chirp {
                t0_s: 0.0,
                t1_s: 1.0,
                f0_hz: 1.0,
                f1_hz: 2.0,
                amplitude: 0.8,
                offset: 0.5,
            }],
            port_b: vec![],
        };
        let e = bad.validate().unwrap_err();
        assert!(e.key.contains("port_a[0]"), "{}", e.key);
    }
}
