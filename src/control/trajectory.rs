//! References: joint-space waypoints, bucket-tip straight lines with a
//! bucket-orientation profile, a closed-form planar 3-link IK, and the
//! chain rule from joint angles to piston coordinates.
//!
//! Planar convention (the x-z plane of the MuJoCo world): every joint axis is
//! world +y, and a positive rotation about +y turns +x towards -z. An absolute
//! link angle `psi` is measured in the plane from +x towards +z
//! (`psi = atan2(dz, dx)`), so joint `i` *decreases* the absolute angle of
//! every link after it: `psi_1 = psi_1^0 - q1`, `psi_2 = psi_2^0 - q1 - q2`,
//! `psi_3 = psi_3^0 - q1 - q2 - q3`. The bucket orientation `phi` is `psi_3`,
//! the absolute angle of the line bucket pivot -> bucket tip.

#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` also rejects NaN, on purpose

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use super::{ControlError, Reference};

/// Position, velocity and acceleration of one joint.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// [rad]
    pub q: f64,
    /// [rad/s]
    pub qd: f64,
    /// [rad/s^2]
    pub qdd: f64,
}

/// Minimum-jerk blend `sigma(s)`, s in [0, 1], with `(sigma, dsigma/ds, d2sigma/ds2)`.
pub fn min_jerk(s: f64) -> (f64, f64, f64) {
    let s = s.clamp(0.0, 1.0);
    let (s2, s3) = (s * s, s * s * s);
    (
        10.0 * s3 - 15.0 * s3 * s + 6.0 * s3 * s2,
        30.0 * s2 - 60.0 * s3 + 30.0 * s2 * s2,
        60.0 * s - 180.0 * s2 + 120.0 * s3,
    )
}

/// Trapezoidal-velocity blend with acceleration phases of `fa` (in (0, 0.5]) of the duration each.
pub fn trapezoid(s: f64, fa: f64) -> (f64, f64, f64) {
    let s = s.clamp(0.0, 1.0);
    let fa = fa.clamp(1e-6, 0.5);
    let vmax = 1.0 / (1.0 - fa); // area under the velocity profile = 1
    let a = vmax / fa;
    if s < fa {
        (0.5 * a * s * s, a * s, a)
    } else if s <= 1.0 - fa {
        (0.5 * a * fa * fa + vmax * (s - fa), vmax, 0.0)
    } else {
        let r = 1.0 - s;
        (1.0 - 0.5 * a * r * r, a * r, -a)
    }
}

/// One waypoint of a joint trajectory.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    pub t_s: f64,
    pub q_rad: f64,
}

/// Interpolation between waypoints.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum JointProfile {
    /// Quintic (minimum jerk) per segment: rest-to-rest at every waypoint.
    #[default]
    MinimumJerk,
    /// Cubic spline through all waypoints, zero velocity at the two ends.
    CubicSpline,
}

/// A joint-space trajectory through waypoints; it holds the end values outside them.
#[derive(Clone, Debug, PartialEq)]
pub struct JointTrajectory {
    pub waypoints: Vec<Waypoint>,
    pub profile: JointProfile,
    /// Spline second derivatives at the knots (cubic spline only).
    m: Vec<f64>,
}

impl JointTrajectory {
    pub fn new(waypoints: Vec<Waypoint>, profile: JointProfile) -> Result<Self, ControlError> {
        if waypoints.is_empty() {
            return Err(ControlError::Trajectory {
                detail: "a joint trajectory needs at least one waypoint".into(),
            });
        }
        for (i, w) in waypoints.iter().enumerate() {
            if !w.t_s.is_finite() || !w.q_rad.is_finite() {
                return Err(ControlError::Trajectory {
                    detail: format!("waypoint {i} is not finite: {w:?}"),
                });
            }
            if i > 0 && w.t_s <= waypoints[i - 1].t_s {
                return Err(ControlError::Trajectory {
                    detail: format!(
                        "waypoint times must increase: waypoint {i} at t = {} s after {} s",
                        w.t_s,
                        waypoints[i - 1].t_s
                    ),
                });
            }
        }
        let m = if profile == JointProfile::CubicSpline {
            clamped_spline(&waypoints)
        } else {
            vec![0.0; waypoints.len()]
        };
        Ok(Self {
            waypoints,
            profile,
            m,
        })
    }

    pub fn sample(&self, t: f64) -> JointState {
        let w = &self.waypoints;
        let n = w.len();
        if n == 1 || t <= w[0].t_s {
            return JointState {
                q: w[0].q_rad,
                qd: 0.0,
                qdd: 0.0,
            };
        }
        if t >= w[n - 1].t_s {
            return JointState {
                q: w[n - 1].q_rad,
                qd: 0.0,
                qdd: 0.0,
            };
        }
        let i = w
            .partition_point(|p| p.t_s <= t)
            .saturating_sub(1)
            .min(n - 2);
        let (a, b) = (w[i], w[i + 1]);
        let h = b.t_s - a.t_s;
        match self.profile {
            JointProfile::MinimumJerk => {
                let (s, sd, sdd) = min_jerk((t - a.t_s) / h);
                let dq = b.q_rad - a.q_rad;
                JointState {
                    q: a.q_rad + dq * s,
                    qd: dq * sd / h,
                    qdd: dq * sdd / (h * h),
                }
            }
            JointProfile::CubicSpline => {
                let (ma, mb) = (self.m[i], self.m[i + 1]);
                let (u, v) = ((b.t_s - t) / h, (t - a.t_s) / h);
                let q = ma * u * u * u * h * h / 6.0
                    + mb * v * v * v * h * h / 6.0
                    + (a.q_rad - ma * h * h / 6.0) * u
                    + (b.q_rad - mb * h * h / 6.0) * v;
                let qd = -ma * u * u * h / 2.0 + mb * v * v * h / 2.0 + (b.q_rad - a.q_rad) / h
                    - (mb - ma) * h / 6.0;
                let qdd = ma * u + mb * v;
                JointState { q, qd, qdd }
            }
        }
    }
}

/// Second derivatives of the cubic spline with zero end slopes (tridiagonal solve).
fn clamped_spline(w: &[Waypoint]) -> Vec<f64> {
    let n = w.len();
    if n < 2 {
        return vec![0.0; n];
    }
    let h: Vec<f64> = (0..n - 1).map(|i| w[i + 1].t_s - w[i].t_s).collect();
    let sl: Vec<f64> = (0..n - 1)
        .map(|i| (w[i + 1].q_rad - w[i].q_rad) / h[i])
        .collect();
    let (mut a, mut b, mut c, mut d) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    b[0] = h[0] / 3.0;
    c[0] = h[0] / 6.0;
    d[0] = sl[0]; // end slope 0
    for i in 1..n - 1 {
        a[i] = h[i - 1] / 6.0;
        b[i] = (h[i - 1] + h[i]) / 3.0;
        c[i] = h[i] / 6.0;
        d[i] = sl[i] - sl[i - 1];
    }
    a[n - 1] = h[n - 2] / 6.0;
    b[n - 1] = h[n - 2] / 3.0;
    d[n - 1] = -sl[n - 2];
    // Thomas algorithm.
    for i in 1..n {
        let k = a[i] / b[i - 1];
        b[i] -= k * c[i - 1];
        d[i] -= k * d[i - 1];
    }
    let mut m = vec![0.0; n];
    m[n - 1] = d[n - 1] / b[n - 1];
    for i in (0..n - 1).rev() {
        m[i] = (d[i] - c[i] * m[i + 1]) / b[i];
    }
    m
}

/// Piston reference from a joint state and the caller's map `(x_p, dx_p/dq, d2x_p/dq2)` at `q`:
/// `x_p' = x_p,q q'`, `x_p'' = x_p,qq q'^2 + x_p,q q''`.
pub fn piston_reference(js: &JointState, map: (f64, f64, f64)) -> Reference {
    let (x, dx, d2x) = map;
    Reference {
        position_m: x,
        velocity_m_s: dx * js.qd,
        accel_m_s2: d2x * js.qd * js.qd + dx * js.qdd,
    }
}

/// Which of the two elbow solutions the IK returns: the sign of the arm's angle
/// relative to the boom, `sin(psi_2 - psi_1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ElbowBranch {
    Positive,
    Negative,
}

/// Bucket-tip pose in the x-z plane.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TipPose {
    /// [m]
    pub x_m: f64,
    /// [m]
    pub z_m: f64,
    /// Absolute bucket angle (pivot -> tip) from +x towards +z [rad].
    pub phi_rad: f64,
}

/// Planar boom-arm-bucket chain, fillable from the MuJoCo model's site positions at qpos = 0.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanarArm {
    /// Boom pivot (x, z) in the world [m].
    pub boom_pivot: [f64; 2],
    /// Boom pivot -> arm pivot [m].
    pub boom_len: f64,
    /// Arm pivot -> bucket pivot [m].
    pub arm_len: f64,
    /// Bucket pivot -> bucket tip [m].
    pub bucket_len: f64,
    /// Absolute link angles at q = 0 [rad] (the angle offsets).
    pub boom_angle0: f64,
    pub arm_angle0: f64,
    pub bucket_angle0: f64,
    /// Elbow branch returned by the IK (from_sites: the q = 0 branch).
    pub elbow: ElbowBranch,
    /// Optional joint limits [rad], `[lo, hi]` per joint, checked by the IK.
    pub joint_limits: Option<[[f64; 2]; 3]>,
}

/// Wrap an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let mut r = a.rem_euclid(tau);
    if r > std::f64::consts::PI {
        r -= tau;
    }
    r
}

fn unit(psi: f64) -> Vector2<f64> {
    Vector2::new(psi.cos(), psi.sin())
}
fn perp(psi: f64) -> Vector2<f64> {
    Vector2::new(-psi.sin(), psi.cos())
}

impl PlanarArm {
    /// From world (x, z) positions at qpos = 0 of the sites boom_pivot, arm_pivot, bucket_pivot, bucket_tip.
    pub fn from_sites(
        boom_pivot: [f64; 2],
        arm_pivot: [f64; 2],
        bucket_pivot: [f64; 2],
        bucket_tip: [f64; 2],
    ) -> Result<Self, ControlError> {
        let seg = |a: [f64; 2], b: [f64; 2]| {
            (
                (b[0] - a[0]).hypot(b[1] - a[1]),
                (b[1] - a[1]).atan2(b[0] - a[0]),
            )
        };
        let (l1, p1) = seg(boom_pivot, arm_pivot);
        let (l2, p2) = seg(arm_pivot, bucket_pivot);
        let (l3, p3) = seg(bucket_pivot, bucket_tip);
        for (name, l) in [("boom", l1), ("arm", l2), ("bucket", l3)] {
            if !(l > 1e-6) {
                return Err(ControlError::Trajectory {
                    detail: format!(
                        "{name} link has zero length ({l} m): check the site positions"
                    ),
                });
            }
        }
        let elbow = if (p2 - p1).sin() >= 0.0 {
            ElbowBranch::Positive
        } else {
            ElbowBranch::Negative
        };
        Ok(Self {
            boom_pivot,
            boom_len: l1,
            arm_len: l2,
            bucket_len: l3,
            boom_angle0: p1,
            arm_angle0: p2,
            bucket_angle0: p3,
            elbow,
            joint_limits: None,
        })
    }

    /// Same, from world (x, y, z) positions (y is dropped).
    pub fn from_sites_xyz(
        boom_pivot: [f64; 3],
        arm_pivot: [f64; 3],
        bucket_pivot: [f64; 3],
        bucket_tip: [f64; 3],
    ) -> Result<Self, ControlError> {
        let xz = |p: [f64; 3]| [p[0], p[2]];
        Self::from_sites(
            xz(boom_pivot),
            xz(arm_pivot),
            xz(bucket_pivot),
            xz(bucket_tip),
        )
    }

    /// Absolute link angles for joint angles q.
    pub fn link_angles(&self, q: [f64; 3]) -> [f64; 3] {
        [
            self.boom_angle0 - q[0],
            self.arm_angle0 - q[0] - q[1],
            self.bucket_angle0 - q[0] - q[1] - q[2],
        ]
    }

    /// Forward kinematics: tip pose for joint angles q.
    pub fn forward(&self, q: [f64; 3]) -> TipPose {
        let [p1, p2, p3] = self.link_angles(q);
        let tip = Vector2::new(self.boom_pivot[0], self.boom_pivot[1])
            + unit(p1) * self.boom_len
            + unit(p2) * self.arm_len
            + unit(p3) * self.bucket_len;
        TipPose {
            x_m: tip[0],
            z_m: tip[1],
            phi_rad: p3,
        }
    }

    /// Inverse kinematics (closed form) on the configured elbow branch.
    pub fn inverse(&self, pose: &TipPose) -> Result<[f64; 3], ControlError> {
        let (l1, l2) = (self.boom_len, self.arm_len);
        let w = Vector2::new(pose.x_m, pose.z_m) - unit(pose.phi_rad) * self.bucket_len;
        let d_vec = w - Vector2::new(self.boom_pivot[0], self.boom_pivot[1]);
        let d = d_vec.norm();
        let (dmin, dmax) = ((l1 - l2).abs(), l1 + l2);
        let tol = 1e-9 * dmax;
        if !d.is_finite() || d > dmax + tol || d < dmin - tol {
            return Err(ControlError::Unreachable {
                x_m: pose.x_m,
                z_m: pose.z_m,
                distance_m: d,
                min_m: dmin,
                max_m: dmax,
            });
        }
        let cg = ((d * d - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
        let gamma = match self.elbow {
            ElbowBranch::Positive => cg.acos(),
            ElbowBranch::Negative => -cg.acos(),
        };
        let psi1 = d_vec[1].atan2(d_vec[0]) - (l2 * gamma.sin()).atan2(l1 + l2 * gamma.cos());
        let psi2 = psi1 + gamma;
        let psi3 = pose.phi_rad;
        let q1 = wrap_angle(self.boom_angle0 - psi1);
        let q2 = wrap_angle((self.arm_angle0 - psi2) - (self.boom_angle0 - psi1));
        let q3 = wrap_angle((self.bucket_angle0 - psi3) - (self.arm_angle0 - psi2));
        let q = [q1, q2, q3];
        if let Some(lims) = self.joint_limits {
            for (j, (qj, l)) in q.iter().zip(lims).enumerate() {
                if *qj < l[0] || *qj > l[1] {
                    return Err(ControlError::JointLimit {
                        joint: j,
                        q_rad: *qj,
                        lo_rad: l[0],
                        hi_rad: l[1],
                        x_m: pose.x_m,
                        z_m: pose.z_m,
                    });
                }
            }
        }
        Ok(q)
    }

    /// Joint rates and accelerations for a tip state (pose, rates, accelerations
    /// of (x, z, phi)), via the wrist point and the boom-arm Jacobian.
    pub fn joint_states(&self, s: &TipState) -> Result<[JointState; 3], ControlError> {
        let q = self.inverse(&s.pose)?;
        let [p1, p2, p3] = self.link_angles(q);
        let (l1, l2, l3) = (self.boom_len, self.arm_len, self.bucket_len);
        // Wrist velocity/acceleration: w = tip - l3 u(phi).
        let wd = s.vel - perp(p3) * (l3 * s.phid);
        let wdd = s.acc - (perp(p3) * s.phidd - unit(p3) * (s.phid * s.phid)) * l3;
        let j = Matrix2::from_columns(&[perp(p1) * l1, perp(p2) * l2]);
        let det = j.determinant();
        if det.abs() < 1e-6 * l1 * l2 {
            return Err(ControlError::Trajectory {
                detail: format!(
                    "boom and arm are aligned (singular) at (x = {} m, z = {} m)",
                    s.pose.x_m, s.pose.z_m
                ),
            });
        }
        let ji = j.try_inverse().ok_or_else(|| ControlError::Trajectory {
            detail: "singular Jacobian".into(),
        })?;
        let psid = ji * wd;
        let psidd =
            ji * (wdd + unit(p1) * (l1 * psid[0] * psid[0]) + unit(p2) * (l2 * psid[1] * psid[1]));
        let (p1d, p2d, p3d) = (psid[0], psid[1], s.phid);
        let (p1dd, p2dd, p3dd) = (psidd[0], psidd[1], s.phidd);
        // q1 = psi10 - psi1, q2 = psi1 - psi2 + const, q3 = psi2 - psi3 + const.
        Ok([
            JointState {
                q: q[0],
                qd: -p1d,
                qdd: -p1dd,
            },
            JointState {
                q: q[1],
                qd: p1d - p2d,
                qdd: p1dd - p2dd,
            },
            JointState {
                q: q[2],
                qd: p2d - p3d,
                qdd: p2dd - p3dd,
            },
        ])
    }
}

/// Velocity profile along a tip segment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum VelocityProfile {
    #[default]
    MinimumJerk,
    /// Trapezoidal speed with acceleration phases of `accel_fraction` of the duration each (<= 0.5).
    Trapezoid { accel_fraction: f64 },
}

/// A straight tip segment from the previous pose to `to`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TipSegment {
    pub to: TipPose,
    pub duration_s: f64,
    #[serde(default)]
    pub profile: VelocityProfile,
}

/// Tip pose with its first and second time derivatives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TipState {
    pub pose: TipPose,
    /// (x', z') [m/s] and (x'', z'') [m/s^2]
    pub vel: Vector2<f64>,
    pub acc: Vector2<f64>,
    /// phi' [rad/s], phi'' [rad/s^2]
    pub phid: f64,
    pub phidd: f64,
}

/// A tip path: straight segments in the x-z plane, each with its own speed
/// profile; the bucket angle follows the same profile between segment ends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TipPath {
    /// Start time [s].
    pub t0_s: f64,
    pub start: TipPose,
    pub segments: Vec<TipSegment>,
}

impl TipPath {
    pub fn validate(&self) -> Result<(), ControlError> {
        for (i, s) in self.segments.iter().enumerate() {
            if !(s.duration_s > 0.0) {
                return Err(ControlError::Trajectory {
                    detail: format!(
                        "tip segment {i}: duration_s must be > 0, got {}",
                        s.duration_s
                    ),
                });
            }
            if let VelocityProfile::Trapezoid { accel_fraction } = s.profile {
                if !(accel_fraction > 0.0 && accel_fraction <= 0.5) {
                    return Err(ControlError::Trajectory { detail: format!("tip segment {i}: accel_fraction must be in (0, 0.5], got {accel_fraction}") });
                }
            }
        }
        Ok(())
    }

    /// End time [s].
    pub fn end_time(&self) -> f64 {
        self.t0_s + self.segments.iter().map(|s| s.duration_s).sum::<f64>()
    }

    pub fn sample(&self, t: f64) -> TipState {
        let mut from = self.start;
        let mut ts = self.t0_s;
        for seg in &self.segments {
            if t < ts + seg.duration_s {
                let tau = ((t - ts) / seg.duration_s).max(0.0);
                let (s, sd, sdd) = match seg.profile {
                    VelocityProfile::MinimumJerk => min_jerk(tau),
                    VelocityProfile::Trapezoid { accel_fraction } => trapezoid(tau, accel_fraction),
                };
                let (sd, sdd) = if t < ts {
                    (0.0, 0.0)
                } else {
                    (sd / seg.duration_s, sdd / (seg.duration_s * seg.duration_s))
                };
                let d = Vector2::new(seg.to.x_m - from.x_m, seg.to.z_m - from.z_m);
                let dphi = seg.to.phi_rad - from.phi_rad;
                return TipState {
                    pose: TipPose {
                        x_m: from.x_m + d[0] * s,
                        z_m: from.z_m + d[1] * s,
                        phi_rad: from.phi_rad + dphi * s,
                    },
                    vel: d * sd,
                    acc: d * sdd,
                    phid: dphi * sd,
                    phidd: dphi * sdd,
                };
            }
            ts += seg.duration_s;
            from = seg.to;
        }
        TipState {
            pose: from,
            vel: Vector2::zeros(),
            acc: Vector2::zeros(),
            phid: 0.0,
            phidd: 0.0,
        }
    }

    /// Joint states at `t` through the arm's IK.
    pub fn joint_states(&self, t: f64, arm: &PlanarArm) -> Result<[JointState; 3], ControlError> {
        arm.joint_states(&self.sample(t))
    }

    /// Piston references at `t`: IK, then the caller's joint -> piston map
    /// `map(joint_index, q) = (x_p, dx_p/dq, d2x_p/dq2)` and the chain rule.
    pub fn piston_references(
        &self,
        t: f64,
        arm: &PlanarArm,
        map: &dyn Fn(usize, f64) -> (f64, f64, f64),
    ) -> Result<[Reference; 3], ControlError> {
        let js = self.joint_states(t, arm)?;
        Ok([0, 1, 2].map(|j| piston_reference(&js[j], map(j, js[j].q))))
    }
}
