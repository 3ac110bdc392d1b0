//! Reference motion in joint space, from joint waypoints or a bucket-tip
//! path through the arm's inverse kinematics, built on the model's own
//! geometry (site positions at the home pose).
//!
//! Joint-angle signs (see `mjcf/README.md`): every joint angle grows when
//! its cylinder extends: boom up, arm crowding in, bucket curling. The
//! links' elevation angles in the arm's plane (from +x toward +z) are then
//! `phi_boom = phi_boom0 + q_boom`, `phi_arm = phi_arm0 + q_boom - q_arm`,
//! `phi_bucket = phi_bucket0 + q_boom - q_arm - q_bucket`.

use crate::scenario::{TipWaypoint, TrajectoryConfig};

/// Planar link geometry of the front, in the x-z plane of the world.
#[derive(Debug, Clone)]
pub struct PlanarArm {
    /// Boom pivot (x, z) [m].
    pub boom_pivot: [f64; 2],
    /// Link lengths: boom pivot -> arm pivot -> bucket pivot -> tip [m].
    pub lengths: [f64; 3],
    /// Elevation angles of the three links at the home pose [rad].
    pub phi0: [f64; 3],
}

impl PlanarArm {
    /// From the world (x, z) of the boom, arm and bucket pivots and the
    /// bucket tip at the home pose (q = 0).
    pub fn from_home_points(p: &[[f64; 2]; 4]) -> PlanarArm {
        let mut lengths = [0.0; 3];
        let mut phi0 = [0.0; 3];
        for k in 0..3 {
            let dx = p[k + 1][0] - p[k][0];
            let dz = p[k + 1][1] - p[k][1];
            lengths[k] = dx.hypot(dz);
            phi0[k] = dz.atan2(dx);
        }
        PlanarArm {
            boom_pivot: p[0],
            lengths,
            phi0,
        }
    }

    /// Elevation angles of the links for joint angles `q`.
    pub fn link_angles(&self, q: [f64; 3]) -> [f64; 3] {
        [
            self.phi0[0] + q[0],
            self.phi0[1] + q[0] - q[1],
            self.phi0[2] + q[0] - q[1] - q[2],
        ]
    }

    /// Tip (x, z) [m] and the bucket's pitch [rad] (angle of the
    /// pivot-to-tip line below horizontal) for joint angles `q`.
    pub fn forward(&self, q: [f64; 3]) -> ([f64; 2], f64) {
        let phi = self.link_angles(q);
        let mut p = self.boom_pivot;
        for k in 0..3 {
            p[0] += self.lengths[k] * phi[k].cos();
            p[1] += self.lengths[k] * phi[k].sin();
        }
        (p, -phi[2])
    }

    /// Joint angles that put the tip at `tip` with pitch `pitch` [rad],
    /// elbow of the arm below the boom-to-wrist line (an excavator's only
    /// working branch). Err with the distance that could not be reached.
    pub fn inverse(&self, tip: [f64; 2], pitch: f64) -> Result<[f64; 3], String> {
        let [l1, l2, l3] = self.lengths;
        let phi3 = -pitch;
        let wx = tip[0] - l3 * phi3.cos() - self.boom_pivot[0];
        let wz = tip[1] - l3 * phi3.sin() - self.boom_pivot[1];
        let r = wx.hypot(wz);
        let (rmin, rmax) = ((l1 - l2).abs(), l1 + l2);
        if r > rmax || r < rmin {
            return Err(format!(
                "the bucket pivot would be {r:.3} m from the boom pivot; reachable is [{rmin:.3}, {rmax:.3}] m"
            ));
        }
        // Angle at the boom pivot between the boom and the wrist line.
        let cos_a = ((l1 * l1 + r * r - l2 * l2) / (2.0 * l1 * r)).clamp(-1.0, 1.0);
        let phi1 = wz.atan2(wx) + cos_a.acos();
        let phi2 = (wz - l1 * phi1.sin()).atan2(wx - l1 * phi1.cos());
        let q1 = phi1 - self.phi0[0];
        let q2 = wrap(q1 + self.phi0[1] - phi2);
        let q3 = wrap(q1 - q2 + self.phi0[2] - phi3);
        Ok([q1, q2, q3])
    }
}

fn wrap(a: f64) -> f64 {
    use std::f64::consts::PI;
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a < -PI {
        a += 2.0 * PI;
    }
    a
}

/// Minimum-jerk blend s(tau) and its first two derivatives w.r.t. tau.
fn min_jerk(tau: f64) -> (f64, f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let (t2, t3) = (t * t, t * t * t);
    (
        10.0 * t3 - 15.0 * t3 * t + 6.0 * t3 * t2,
        30.0 * t2 - 60.0 * t3 + 30.0 * t3 * t,
        60.0 * t - 180.0 * t2 + 120.0 * t3,
    )
}

/// Joint angle, velocity and acceleration [rad, rad/s, rad/s^2] per joint.
pub type JointSample = [(f64, f64, f64); 3];

/// A reference that can be sampled at any time.
#[derive(Debug, Clone)]
pub enum Reference {
    Hold([f64; 3]),
    /// (t, q) waypoints, minimum-jerk between them.
    Joint(Vec<(f64, [f64; 3])>),
    /// Tip waypoints through the IK.
    Tip {
        arm: PlanarArm,
        waypoints: Vec<TipWaypoint>,
    },
}

impl Reference {
    /// Build from the scenario's trajectory (angles in degrees there).
    pub fn new(cfg: &TrajectoryConfig, arm: &PlanarArm) -> Reference {
        match cfg {
            TrajectoryConfig::Hold => Reference::Hold([0.0; 3]),
            TrajectoryConfig::Joint { waypoints } => Reference::Joint(
                waypoints
                    .iter()
                    .map(|w| {
                        (
                            w.t,
                            [
                                w.boom_deg.to_radians(),
                                w.arm_deg.to_radians(),
                                w.bucket_deg.to_radians(),
                            ],
                        )
                    })
                    .collect(),
            ),
            TrajectoryConfig::Tip { waypoints } => Reference::Tip {
                arm: arm.clone(),
                waypoints: waypoints.clone(),
            },
        }
    }

    /// Joint angles at time `t` (IK for tip paths).
    pub fn angles(&self, t: f64) -> Result<[f64; 3], String> {
        match self {
            Reference::Hold(q) => Ok(*q),
            Reference::Joint(w) => {
                let (a, b, s) = segment(w.iter().map(|p| p.0), w.len(), t);
                let (s, _, _) = min_jerk(s);
                let (qa, qb) = (w[a].1, w[b].1);
                Ok([0, 1, 2].map(|k| qa[k] + (qb[k] - qa[k]) * s))
            }
            Reference::Tip { arm, waypoints: w } => {
                let (a, b, s) = segment(w.iter().map(|p| p.t), w.len(), t);
                let (s, _, _) = min_jerk(s);
                let x = w[a].x_m + (w[b].x_m - w[a].x_m) * s;
                let z = w[a].z_m + (w[b].z_m - w[a].z_m) * s;
                let pitch = (w[a].pitch_deg + (w[b].pitch_deg - w[a].pitch_deg) * s).to_radians();
                arm.inverse([x, z], pitch)
                    .map_err(|e| format!("tip path at t = {t:.3} s, tip ({x:.3}, {z:.3}) m: {e}"))
            }
        }
    }

    /// Angles, velocities and accelerations at `t`: analytic for joint
    /// waypoints, central differences of the IK (step 1e-4 s, smooth
    /// minimum-jerk input) for tip paths.
    pub fn sample(&self, t: f64) -> Result<JointSample, String> {
        match self {
            Reference::Hold(q) => Ok([0, 1, 2].map(|k| (q[k], 0.0, 0.0))),
            Reference::Joint(w) => {
                let (a, b, s) = segment(w.iter().map(|p| p.0), w.len(), t);
                let span = (w[b].0 - w[a].0).max(1e-12);
                let (s0, s1, s2) = min_jerk(s);
                let moving = a != b && t > w[a].0 && t < w[b].0;
                let (s1, s2) = if moving {
                    (s1 / span, s2 / (span * span))
                } else {
                    (0.0, 0.0)
                };
                let (qa, qb) = (w[a].1, w[b].1);
                Ok([0, 1, 2].map(|k| {
                    let d = qb[k] - qa[k];
                    (qa[k] + d * s0, d * s1, d * s2)
                }))
            }
            Reference::Tip { .. } => {
                let h = 1e-4;
                let q0 = self.angles(t)?;
                let qp = self.angles(t + h)?;
                let qm = self.angles(t - h)?;
                Ok([0, 1, 2].map(|k| {
                    (
                        q0[k],
                        (qp[k] - qm[k]) / (2.0 * h),
                        (qp[k] - 2.0 * q0[k] + qm[k]) / (h * h),
                    )
                }))
            }
        }
    }
}

/// The segment (a, b) holding `t` and the fraction through it; before the
/// first waypoint and after the last, a degenerate segment that holds.
fn segment(times: impl Iterator<Item = f64>, n: usize, t: f64) -> (usize, usize, f64) {
    let times: Vec<f64> = times.collect();
    if n == 1 || t <= times[0] {
        return (0, 0, 0.0);
    }
    if t >= times[n - 1] {
        return (n - 1, n - 1, 1.0);
    }
    let b = times.iter().position(|&x| x > t).unwrap_or(n - 1);
    let a = b - 1;
    (a, b, (t - times[a]) / (times[b] - times[a]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm() -> PlanarArm {
        PlanarArm::from_home_points(&[[0.4, 1.1], [3.0, 2.26], [3.3, 0.7], [3.9, 0.05]])
    }

    #[test]
    fn inverse_kinematics_round_trips() {
        let a = arm();
        for q in [
            [0.0, 0.0, 0.0],
            [0.3, -0.4, 0.5],
            [-0.5, 0.6, -0.3],
            [0.7, 0.2, 1.0],
        ] {
            let (tip, pitch) = a.forward(q);
            let back = a.inverse(tip, pitch).unwrap();
            for k in 0..3 {
                assert!((back[k] - q[k]).abs() < 1e-9, "{q:?} -> {back:?}");
            }
        }
        assert!(a
            .inverse([20.0, 0.0], 0.0)
            .unwrap_err()
            .contains("reachable"));
    }

    #[test]
    fn joint_reference_derivatives_match_finite_differences() {
        let r = Reference::Joint(vec![
            (0.0, [0.0; 3]),
            (2.0, [0.5, -0.3, 0.2]),
            (3.0, [0.1, 0.1, 0.1]),
        ]);
        let h = 1e-5;
        for t in [0.3, 1.1, 1.9, 2.4] {
            let s = r.sample(t).unwrap();
            let p = r.sample(t + h).unwrap();
            let m = r.sample(t - h).unwrap();
            for k in 0..3 {
                let v = (p[k].0 - m[k].0) / (2.0 * h);
                let acc = (p[k].1 - m[k].1) / (2.0 * h);
                assert!((s[k].1 - v).abs() < 1e-6, "velocity at {t}");
                assert!((s[k].2 - acc).abs() < 1e-4, "acceleration at {t}");
            }
        }
        // Holds at the ends.
        assert_eq!(r.sample(5.0).unwrap()[0], (0.1, 0.0, 0.0));
    }
}
