//! A decimated in-memory trace of a run, for `compare`'s plots only (the
//! MCAP is the full record and is streamed to disk).

use crate::sim::Twin;

/// Samples per second kept.
const TRACE_HZ: f64 = 50.0;

/// One joint's signals over time.
#[derive(Debug, Clone, Default)]
pub struct JointTrace {
    pub q_ref_deg: Vec<f64>,
    pub q_deg: Vec<f64>,
    /// Piston tracking error and the controller's funnel [mm].
    pub error_mm: Vec<f64>,
    pub funnel_upper_mm: Vec<f64>,
    pub funnel_lower_mm: Vec<f64>,
    pub p_a_mpa: Vec<f64>,
    pub p_b_mpa: Vec<f64>,
    /// Pressure of the chamber being emptied (the return side) [MPa].
    pub p_return_mpa: Vec<f64>,
}

#[derive(Debug, Clone, Default)]
pub struct Trace {
    pub t: Vec<f64>,
    pub joints: [JointTrace; 3],
    pub p_s_mpa: Vec<f64>,
    next_t: f64,
}

impl Trace {
    pub fn record(&mut self, twin: &Twin) {
        let t = twin.time();
        if t + 1e-9 < self.next_t {
            return;
        }
        self.next_t += 1.0 / TRACE_HZ;
        self.t.push(t);
        for (j, jt) in self.joints.iter_mut().enumerate() {
            let s = twin.joint(j);
            let ids = twin.joint_ids(j);
            let map = twin.cylinder_map(j);
            let q = twin.data().qpos()[ids.qpos];
            jt.q_ref_deg.push(s.q_ref.to_degrees());
            jt.q_deg.push(q.to_degrees());
            let x = twin.data().ten_length()[ids.tendon] - map.retracted_m;
            let x_ref = map.piston(s.q_ref).0;
            jt.error_mm.push((x - x_ref) * 1e3);
            jt.funnel_upper_mm.push(s.telemetry.funnel_upper_m * 1e3);
            jt.funnel_lower_mm.push(s.telemetry.funnel_lower_m * 1e3);
            let a = twin.actuator_state(j);
            jt.p_a_mpa.push(a.p_a_pa / 1e6);
            jt.p_b_mpa.push(a.p_b_pa / 1e6);
            let v = twin.data().ten_velocity()[ids.tendon];
            jt.p_return_mpa.push(if v > 2e-3 {
                a.p_b_pa / 1e6
            } else if v < -2e-3 {
                a.p_a_pa / 1e6
            } else {
                f64::NAN
            });
        }
        self.p_s_mpa.push(twin.supply_state().pressure_pa / 1e6);
    }
}
