//! The machine's kinematics as the rest of the twin needs them, taken from
//! the MuJoCo model itself: each joint's cylinder length as a function of
//! the joint angle (sampled with MuJoCo's own tendon computation, then a
//! cubic Hermite interpolant with MuJoCo's moment arms as slopes), and the
//! planar link geometry for the bucket-tip inverse kinematics.

use crate::mujoco::{Data, MjError, Model, ObjKind};

/// Names in the MJCF for one joint and its cylinder.
#[derive(Debug, Clone)]
pub struct JointIds {
    pub joint: usize,
    pub qpos: usize,
    pub dof: usize,
    pub tendon: usize,
    pub actuator: usize,
    pub barrel_site: usize,
    pub rod_site: usize,
}

impl JointIds {
    /// Look up joint `name`, tendon and actuator `<name>_cyl` and the pin
    /// sites `<name>_cyl_barrel` / `<name>_cyl_rod`.
    pub fn find(model: &Model, name: &str) -> Result<JointIds, MjError> {
        let joint = model.id(ObjKind::Joint, name)?;
        let cyl = format!("{name}_cyl");
        Ok(JointIds {
            joint,
            qpos: model.jnt_qposadr()[joint] as usize,
            dof: model.jnt_dofadr()[joint] as usize,
            tendon: model.id(ObjKind::Tendon, &cyl)?,
            actuator: model.id(ObjKind::Actuator, &cyl)?,
            barrel_site: model.id(ObjKind::Site, &format!("{cyl}_barrel"))?,
            rod_site: model.id(ObjKind::Site, &format!("{cyl}_rod"))?,
        })
    }
}

/// Cylinder pin-to-pin length as a function of one joint angle.
#[derive(Debug, Clone)]
pub struct CylinderMap {
    /// Joint angle samples [rad], increasing, uniform.
    q: Vec<f64>,
    /// Tendon length [m] at each sample.
    len: Vec<f64>,
    /// dL/dq [m/rad] at each sample (MuJoCo's tendon Jacobian).
    slope: Vec<f64>,
    /// Retracted length and stroke [m] (the tendon range).
    pub retracted_m: f64,
    pub stroke_m: f64,
    /// Joint angle range the stroke allows [rad] (ordered).
    pub q_stroke: [f64; 2],
}

impl CylinderMap {
    /// Sample joint `ids.joint` over its range with MuJoCo's kinematics.
    pub fn build(model: &Model, ids: &JointIds, samples: usize) -> Result<CylinderMap, MjError> {
        let mut data = Data::new(model)?;
        let range = if model.jnt_limited()[ids.joint] != 0 {
            model.jnt_range()[ids.joint]
        } else {
            [-std::f64::consts::PI, std::f64::consts::PI]
        };
        let n = samples.max(16);
        let mut q = Vec::with_capacity(n);
        let mut len = Vec::with_capacity(n);
        let mut slope = Vec::with_capacity(n);
        for k in 0..n {
            let qk = range[0] + (range[1] - range[0]) * k as f64 / (n - 1) as f64;
            data.qpos_mut()[ids.qpos] = qk;
            data.kinematics()?;
            q.push(qk);
            len.push(data.ten_length()[ids.tendon]);
            slope.push(data.ten_moment(ids.tendon)[ids.dof]);
        }
        let [retracted_m, extended] = model.tendon_range()[ids.tendon];
        let mut map = CylinderMap {
            q,
            len,
            slope,
            retracted_m,
            stroke_m: extended - retracted_m,
            q_stroke: [0.0, 0.0],
        };
        let a = map.joint_angle(retracted_m);
        let b = map.joint_angle(extended);
        map.q_stroke = [a.min(b), a.max(b)];
        Ok(map)
    }

    /// Whether the length grows with the joint angle.
    pub fn increasing(&self) -> bool {
        self.len[self.len.len() - 1] > self.len[0]
    }

    /// Length [m], dL/dq [m/rad] and d2L/dq2 [m/rad^2] at angle `q` [rad]
    /// (cubic Hermite; clamped to the sampled range).
    pub fn length(&self, q: f64) -> (f64, f64, f64) {
        let n = self.q.len();
        let h = self.q[1] - self.q[0];
        let u = ((q - self.q[0]) / h).clamp(0.0, (n - 1) as f64 - 1e-12);
        let k = (u.floor() as usize).min(n - 2);
        let s = u - k as f64;
        let (p0, p1) = (self.len[k], self.len[k + 1]);
        let (m0, m1) = (self.slope[k] * h, self.slope[k + 1] * h);
        let h00 = 2.0 * s * s * s - 3.0 * s * s + 1.0;
        let h10 = s * s * s - 2.0 * s * s + s;
        let h01 = -2.0 * s * s * s + 3.0 * s * s;
        let h11 = s * s * s - s * s;
        let value = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1;
        let d1 = (6.0 * s * s - 6.0 * s) * p0
            + (3.0 * s * s - 4.0 * s + 1.0) * m0
            + (-6.0 * s * s + 6.0 * s) * p1
            + (3.0 * s * s - 2.0 * s) * m1;
        let d2 = (12.0 * s - 6.0) * p0
            + (6.0 * s - 4.0) * m0
            + (-12.0 * s + 6.0) * p1
            + (6.0 * s - 2.0) * m1;
        (value, d1 / h, d2 / (h * h))
    }

    /// Piston position x_p = L - L_retracted [m] and its first two
    /// derivatives with respect to the joint angle.
    pub fn piston(&self, q: f64) -> (f64, f64, f64) {
        let (l, d1, d2) = self.length(q);
        (l - self.retracted_m, d1, d2)
    }

    /// The joint angle [rad] at which the cylinder has length `l` [m]
    /// (Newton on the interpolant from a bracketing sample; the map is
    /// monotone over the stroke).
    pub fn joint_angle(&self, l: f64) -> f64 {
        let inc = self.increasing();
        let n = self.len.len();
        // Bracket by bisection on the monotone samples.
        let below = |x: f64| if inc { x < l } else { x > l };
        let k = self.len[1..n - 1].partition_point(|&x| below(x)).min(n - 2);
        let mut q = self.q[k] + 0.5 * (self.q[1] - self.q[0]);
        for _ in 0..20 {
            let (v, d, _) = self.length(q);
            if d.abs() < 1e-12 {
                break;
            }
            let step = (v - l) / d;
            q -= step;
            if step.abs() < 1e-14 {
                break;
            }
        }
        q.clamp(self.q[0], self.q[n - 1])
    }
}

/// World positions (x, z) at qpos = 0 of the named sites, for the planar
/// inverse kinematics.
pub fn site_xz_at_home(model: &Model, names: &[&str]) -> Result<Vec<[f64; 2]>, MjError> {
    let mut data = Data::new(model)?;
    data.kinematics()?;
    names
        .iter()
        .map(|n| {
            let id = model.id(ObjKind::Site, n)?;
            let p = data.site_xpos()[id];
            Ok([p[0], p[2]])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The inverse map finds the angle of any length on the stroke, and the
    /// interpolant's slope matches its own finite difference.
    #[test]
    fn length_map_inverts_and_differentiates() {
        let model =
            Model::from_xml(concat!(env!("CARGO_MANIFEST_DIR"), "/mjcf/scene.xml")).unwrap();
        for name in ["boom", "arm", "bucket"] {
            let ids = JointIds::find(&model, name).unwrap();
            let map = CylinderMap::build(&model, &ids, 721).unwrap();
            let [lo, hi] = map.q_stroke;
            for k in 0..=20 {
                let q = lo + (hi - lo) * k as f64 / 20.0;
                let (l, d1, d2) = map.length(q);
                assert!(
                    (map.joint_angle(l) - q).abs() < 1e-9,
                    "{name}: inverse at {q}"
                );
                let h = 1e-5;
                let fd1 = (map.length(q + h).0 - map.length(q - h).0) / (2.0 * h);
                let fd2 = (map.length(q + h).1 - map.length(q - h).1) / (2.0 * h);
                assert!((d1 - fd1).abs() < 1e-6, "{name}: slope at {q}");
                assert!(
                    (d2 - fd2).abs() < 1e-3 * (1.0 + d2.abs()),
                    "{name}: curvature at {q}"
                );
            }
        }
    }
}
