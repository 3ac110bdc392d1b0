//! The run's reference motion in joint space, built once from the scenario
//! on the one trajectory stack of `control::trajectory` (joint waypoints
//! with minimum jerk, bucket-tip lines through the closed-form planar IK
//! with analytic Jacobians). Sampling allocates nothing.
//!
//! Joint-angle signs: the MJCF's joints grow when their cylinders extend
//! (`mjcf/README.md`); `control::trajectory` takes every axis as world +y.
//! Each joint's `axis_y` (+1 or -1) converts: `q_ik = axis_y q_mjcf`.

use super::machine::ActuatedJoint;
use crate::control::trajectory::TipState;
use crate::control::{JointProfile, JointState, JointTrajectory, PlanarArm, TipPath};
use crate::control::{TipPose, TipSegment, VelocityProfile, Waypoint};
use crate::scenario::TipWaypoint;

/// A reference that can be sampled at any time.
#[derive(Debug, Clone)]
pub enum Reference {
    /// Hold these angles [rad] (the scenario's initial pose).
    Hold(Vec<f64>),
    /// One trajectory per joint.
    Joint(Vec<JointTrajectory>),
    /// A tip path through the IK of a planar three-link front; `axis_y`
    /// are the three joints' signs against the IK's convention.
    Tip {
        path: TipPath,
        arm: PlanarArm,
        axis_y: [f64; 3],
    },
}

impl Reference {
    /// Hold `q` [rad].
    pub fn hold(q: Vec<f64>) -> Reference {
        Reference::Hold(q)
    }

    /// Per-joint waypoints `(t [s], q [rad])`, minimum jerk between them.
    pub fn joints(waypoints: Vec<Vec<(f64, f64)>>) -> Result<Reference, String> {
        waypoints
            .into_iter()
            .map(|w| {
                JointTrajectory::new(
                    w.into_iter()
                        .map(|(t_s, q_rad)| Waypoint { t_s, q_rad })
                        .collect(),
                    JointProfile::MinimumJerk,
                )
                .map_err(|e| e.to_string())
            })
            .collect::<Result<Vec<_>, _>>()
            .map(Reference::Joint)
    }

    /// A bucket-tip path through `waypoints` (pitch below horizontal, as
    /// the scenario gives it), minimum jerk along each straight line, for
    /// the three joints `front` (boom, arm, bucket) whose home geometry
    /// is in `home_xz` (world x-z of the boom, arm and bucket pivots and the
    /// bucket tip at qpos = 0).
    pub fn tip(
        waypoints: &[TipWaypoint],
        front: [&ActuatedJoint; 3],
        home_xz: [[f64; 2]; 4],
    ) -> Result<Reference, String> {
        let pose = |w: &TipWaypoint| TipPose {
            x_m: w.x_m,
            z_m: w.z_m,
            phi_rad: -w.pitch_deg.to_radians(),
        };
        let first = waypoints.first().ok_or("a tip path needs a waypoint")?;
        let segments = waypoints
            .windows(2)
            .map(|p| TipSegment {
                to: pose(&p[1]),
                duration_s: p[1].t - p[0].t,
                profile: VelocityProfile::MinimumJerk,
            })
            .collect();
        let path = TipPath {
            t0_s: first.t,
            start: pose(first),
            segments,
        };
        path.validate().map_err(|e| e.to_string())?;
        // The elbow branch is the home pose's (geometry only, sign-free).
        let arm = PlanarArm::from_sites(home_xz[0], home_xz[1], home_xz[2], home_xz[3])
            .map_err(|e| e.to_string())?;
        Ok(Reference::Tip {
            path,
            arm,
            axis_y: front.map(|j| j.axis_y),
        })
    }

    /// Number of joints this reference drives.
    pub fn len(&self) -> usize {
        match self {
            Reference::Hold(q) => q.len(),
            Reference::Joint(t) => t.len(),
            Reference::Tip { .. } => 3,
        }
    }

    /// Whether it drives no joint.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// As [`Reference::sample_into`], keeping in `memo` the last tip state
    /// and the joint states its inverse kinematics gave: where the tip path
    /// holds still it samples the same state (every number the same) step
    /// after step, and the IK is not redone.
    pub fn sample_into_memo(
        &self,
        t: f64,
        out: &mut [JointState],
        memo: &mut Option<(TipState, [JointState; 3])>,
    ) -> Result<(), String> {
        let Reference::Tip { path, arm, axis_y } = self else {
            return self.sample_into(t, out);
        };
        let s = path.sample(t);
        let js = match memo {
            Some((last, js)) if same_bits(last, &s) => *js,
            _ => {
                let js = arm.joint_states(&s).map_err(|e| {
                    format!(
                        "tip path at t = {t:.3} s, tip ({:.3}, {:.3}) m: {e}",
                        s.pose.x_m, s.pose.z_m
                    )
                })?;
                *memo = Some((s, js));
                js
            }
        };
        for ((o, j), sign) in out.iter_mut().zip(js).zip(axis_y) {
            *o = JointState {
                q: sign * j.q,
                qd: sign * j.qd,
                qdd: sign * j.qdd,
            };
        }
        Ok(())
    }

    /// Angle, rate and acceleration of every joint at `t` into `out`
    /// (MJCF signs). No allocation.
    pub fn sample_into(&self, t: f64, out: &mut [JointState]) -> Result<(), String> {
        match self {
            Reference::Hold(q) => {
                for (o, &qj) in out.iter_mut().zip(q) {
                    *o = JointState {
                        q: qj,
                        qd: 0.0,
                        qdd: 0.0,
                    };
                }
            }
            Reference::Joint(tr) => {
                for (o, tj) in out.iter_mut().zip(tr) {
                    *o = tj.sample(t);
                }
            }
            // The tip path's inverse kinematics, with nothing remembered.
            Reference::Tip { .. } => return self.sample_into_memo(t, out, &mut None),
        }
        Ok(())
    }
}

/// Whether two tip states are the same numbers, bit for bit.
fn same_bits(a: &TipState, b: &TipState) -> bool {
    let bits = |s: &TipState| {
        [
            s.pose.x_m,
            s.pose.z_m,
            s.pose.phi_rad,
            s.vel[0],
            s.vel[1],
            s.acc[0],
            s.acc[1],
            s.phid,
            s.phidd,
        ]
        .map(f64::to_bits)
    };
    bits(a) == bits(b)
}
