//! A decimated in-memory trace of a run, for `compare`'s plots only (the
//! MCAP is the full record and is streamed to disk). Built from the twin's
//! per-step [`Sample`]s.

use crate::sim::Sample;

/// Samples per second kept.
const TRACE_HZ: f64 = 50.0;

/// One joint's signals over time.
#[derive(Debug, Clone, Default)]
pub struct JointTrace {
    pub q_ref_deg: Vec<f64>,
    pub q_deg: Vec<f64>,
    /// Piston tracking error (true - reference) and the controller's funnel [mm].
    pub error_mm: Vec<f64>,
    pub funnel_upper_mm: Vec<f64>,
    pub funnel_lower_mm: Vec<f64>,
    pub p_a_mpa: Vec<f64>,
    pub p_b_mpa: Vec<f64>,
    /// Return pressure [MPa] as the metrics count it (NaN where none).
    pub p_return_mpa: Vec<f64>,
}

#[derive(Debug, Clone, Default)]
pub struct Trace {
    pub t: Vec<f64>,
    /// The actuated joints' names, in the machine's order, their
    /// cylinders' ...
    pub names: Vec<String>,
    pub cylinders: Vec<String>,
    /// ... and their signals, in the same order.
    pub joints: Vec<JointTrace>,
    pub p_s_mpa: Vec<f64>,
    next_t: f64,
}

impl Trace {
    /// An empty trace of the joints `names` (the machine's order, the
    /// order of `Sample::joints`).
    pub fn new(names: Vec<String>, cylinders: Vec<String>) -> Trace {
        Trace {
            joints: vec![JointTrace::default(); names.len()],
            names,
            cylinders,
            ..Trace::default()
        }
    }

    /// The signals of joint `name`.
    pub fn joint(&self, name: &str) -> Option<&JointTrace> {
        let k = self.names.iter().position(|n| n == name)?;
        self.joints.get(k)
    }

    /// The cylinder of joint `name`.
    pub fn cylinder(&self, name: &str) -> Option<&str> {
        let k = self.names.iter().position(|n| n == name)?;
        self.cylinders.get(k).map(String::as_str)
    }

    pub fn record(&mut self, s: &Sample) {
        let t = s.t_s;
        if t + 1e-9 < self.next_t {
            return;
        }
        self.next_t += 1.0 / TRACE_HZ;
        self.t.push(t);
        self.joints.resize_with(s.joints.len(), JointTrace::default);
        for (jt, j) in self.joints.iter_mut().zip(&s.joints) {
            jt.q_ref_deg.push(j.q_ref_rad.to_degrees());
            jt.q_deg.push(j.q_rad.to_degrees());
            jt.error_mm.push((j.x_m - j.x_ref.position_m) * 1e3);
            jt.funnel_upper_mm.push(j.telemetry.funnel_upper_m * 1e3);
            jt.funnel_lower_mm.push(j.telemetry.funnel_lower_m * 1e3);
            jt.p_a_mpa.push(j.p_a_pa / 1e6);
            jt.p_b_mpa.push(j.p_b_pa / 1e6);
            jt.p_return_mpa
                .push(j.return_pressure_pa.map_or(f64::NAN, |p| p / 1e6));
        }
        self.p_s_mpa.push(s.supply.pressure_pa / 1e6);
    }
}
