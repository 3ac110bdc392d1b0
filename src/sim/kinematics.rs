//! The machine's kinematics as the rest of the twin needs them, taken from
//! the MuJoCo model itself: each joint's cylinder length as a function of
//! the joint angle (sampled with MuJoCo's own tendon computation, then a
//! cubic Hermite interpolant with the chain's moment arms as slopes), the
//! closed four-bar bucket linkage (solved on MuJoCo's site kinematics), and
//! the planar link geometry for the bucket-tip inverse kinematics.
//!
//! A joint whose cylinder drives it through a linkage (the bucket) has two
//! passive hinges `<joint>_link` (side link, on the parent body) and
//! `<joint>_hlink` (H-link, on the joint's body), whose pins must meet:
//! the sites `<joint>_cyl_rod` (on the side link) and `<joint>_hlink_rod`
//! (on the H-link) coincide when the loop is closed; the MJCF closes it
//! with a `connect` equality at the same point (mjcf/README.md). The
//! cylinder tendon then spans only the side-link hinge, and its length as a
//! function of the joint angle goes through the closed chain.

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

/// One hinge of the model: ids and where it sits in qpos / qvel.
#[derive(Debug, Clone, Copy)]
pub struct Hinge {
    pub joint: usize,
    pub qpos: usize,
    pub dof: usize,
    pub body: usize,
}

impl Hinge {
    fn find(model: &Model, name: &str) -> Result<Hinge, MjError> {
        let joint = model.id(ObjKind::Joint, name)?;
        Ok(Hinge {
            joint,
            qpos: model.jnt_qposadr()[joint] as usize,
            dof: model.jnt_dofadr()[joint] as usize,
            body: model.jnt_bodyid()[joint] as usize,
        })
    }
}

/// Largest loop residual [m] a closed pose may keep (Newton reaches about
/// 1e-15 m; this only guards against a loop that cannot close).
pub const CLOSURE_TOL_M: f64 = 1e-10;

/// A planar four-bar loop driven through joint `actuated`: the passive
/// hinges `passive[0]` (side link) and `passive[1]` (H-link) take the angles
/// that make the sites `site_a` and `site_b` coincide.
#[derive(Debug, Clone)]
pub struct Linkage {
    pub actuated: Hinge,
    pub passive: [Hinge; 2],
    pub site_a: usize,
    pub site_b: usize,
}

impl Linkage {
    /// The linkage of joint `name` if the model has one (joint
    /// `<name>_link` exists); then `<name>_hlink`, `<name>_cyl_rod` and
    /// `<name>_hlink_rod` must exist too.
    pub fn find(model: &Model, name: &str) -> Result<Option<Linkage>, MjError> {
        let link = match Hinge::find(model, &format!("{name}_link")) {
            Ok(h) => h,
            Err(MjError::NotFound { .. }) => return Ok(None),
            Err(e) => return Err(e),
        };
        Ok(Some(Linkage {
            actuated: Hinge::find(model, name)?,
            passive: [link, Hinge::find(model, &format!("{name}_hlink"))?],
            site_a: model.id(ObjKind::Site, &format!("{name}_cyl_rod"))?,
            site_b: model.id(ObjKind::Site, &format!("{name}_hlink_rod"))?,
        }))
    }

    /// Every linkage in the model (one per actuated joint that has one).
    pub fn all(model: &Model) -> Result<Vec<Linkage>, MjError> {
        let mut out = Vec::new();
        for j in 0..model.njnt() {
            let name = model.name(ObjKind::Joint, j);
            if name.is_empty() {
                continue;
            }
            if let Some(l) = Linkage::find(model, &name)? {
                out.push(l);
            }
        }
        Ok(out)
    }

    /// Loop residual x_a - x_b [m] in world coordinates, from the site
    /// positions of the last kinematics pass.
    pub fn residual(&self, data: &Data<'_>) -> [f64; 3] {
        let a = data.site_xpos()[self.site_a];
        let b = data.site_xpos()[self.site_b];
        [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
    }

    /// |residual| [m].
    pub fn residual_norm(&self, data: &Data<'_>) -> f64 {
        let r = self.residual(data);
        (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt()
    }

    /// d(residual)/dq of hinge `h` at the current kinematics.
    fn residual_jacobian(&self, model: &Model, data: &Data<'_>, h: &Hinge) -> [f64; 3] {
        let ja = hinge_point_jacobian(model, data, h, self.site_a);
        let jb = hinge_point_jacobian(model, data, h, self.site_b);
        [ja[0] - jb[0], ja[1] - jb[1], ja[2] - jb[2]]
    }

    /// Close the loop: Gauss-Newton on the residual over the two passive
    /// angles, starting from their values in `data`, with the Jacobians of
    /// MuJoCo's site kinematics. Leaves `data` with the closed pose and its
    /// kinematics (site positions, tendon lengths and Jacobians) computed.
    /// Returns the remaining residual [m].
    pub fn close(&self, model: &Model, data: &mut Data<'_>) -> Result<f64, MjError> {
        data.kinematics()?;
        let mut norm = self.residual_norm(data);
        for _ in 0..60 {
            if norm < 1e-14 {
                break;
            }
            let r = self.residual(data);
            let j0 = self.residual_jacobian(model, data, &self.passive[0]);
            let j1 = self.residual_jacobian(model, data, &self.passive[1]);
            let (a, b, c) = (dot3(j0, j0), dot3(j0, j1), dot3(j1, j1));
            let (g0, g1) = (dot3(j0, r), dot3(j1, r));
            let det = a * c - b * b;
            if det.is_nan() || det.abs() <= 1e-12 * (a * c).max(1e-30) {
                break;
            }
            let d0 = -(c * g0 - b * g1) / det;
            let d1 = -(a * g1 - b * g0) / det;
            // A step of at most 0.3 rad keeps Newton on the branch it started on.
            let s = (0.3 / d0.abs().max(d1.abs())).min(1.0);
            data.qpos_mut()[self.passive[0].qpos] += s * d0;
            data.qpos_mut()[self.passive[1].qpos] += s * d1;
            data.kinematics()?;
            let next = self.residual_norm(data);
            if s == 1.0 && next >= norm && norm < 1e-12 {
                norm = next;
                break;
            }
            norm = next;
        }
        if norm.is_nan() || norm >= CLOSURE_TOL_M {
            return Err(MjError::Fatal(format!(
                "the linkage of joint '{}' does not close at {:.3} deg (pins {:.3e} m apart): \
                 the angle is outside the range the four-bar can reach",
                model.name(ObjKind::Joint, self.actuated.joint),
                data.qpos()[self.actuated.qpos].to_degrees(),
                norm
            )));
        }
        Ok(norm)
    }

    /// dq_passive/dq_actuated [-] at the current (closed) kinematics, by
    /// the implicit function theorem on the residual.
    pub fn chain(&self, model: &Model, data: &Data<'_>) -> [f64; 2] {
        let ja = self.residual_jacobian(model, data, &self.actuated);
        let j0 = self.residual_jacobian(model, data, &self.passive[0]);
        let j1 = self.residual_jacobian(model, data, &self.passive[1]);
        let (a, b, c) = (dot3(j0, j0), dot3(j0, j1), dot3(j1, j1));
        let (g0, g1) = (dot3(j0, ja), dot3(j1, ja));
        let det = a * c - b * b;
        [-(c * g0 - b * g1) / det, -(a * g1 - b * g0) / det]
    }
}

fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn quat_rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = q;
    let r = [x, y, z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(r, v);
    let t = [t[0] + w * v[0], t[1] + w * v[1], t[2] + w * v[2]];
    let u = cross(r, t);
    [v[0] + 2.0 * u[0], v[1] + 2.0 * u[1], v[2] + 2.0 * u[2]]
}

/// Whether `body` is `root` or one of its descendants.
fn in_subtree(model: &Model, mut body: usize, root: usize) -> bool {
    let parent = model.body_parent();
    loop {
        if body == root {
            return true;
        }
        if body == 0 {
            return false;
        }
        body = parent[body] as usize;
    }
}

/// d(site position)/dq of hinge `h` [m/rad] in world coordinates:
/// axis x (site - anchor) if the site moves with the hinge, else zero
/// (MuJoCo's joint anchor and axis from its body's frame).
fn hinge_point_jacobian(model: &Model, data: &Data<'_>, h: &Hinge, site: usize) -> [f64; 3] {
    let sb = model.site_bodyid()[site] as usize;
    if !in_subtree(model, sb, h.body) {
        return [0.0; 3];
    }
    let q = data.xquat()[h.body];
    let p = data.xpos()[h.body];
    let a = quat_rotate(q, model.jnt_pos()[h.joint]);
    let anchor = [p[0] + a[0], p[1] + a[1], p[2] + a[2]];
    let e = quat_rotate(q, model.jnt_axis()[h.joint]);
    let x = data.site_xpos()[site];
    let r = [x[0] - anchor[0], x[1] - anchor[1], x[2] - anchor[2]];
    [
        e[1] * r[2] - e[2] * r[1],
        e[2] * r[0] - e[0] * r[2],
        e[0] * r[1] - e[1] * r[0],
    ]
}

/// Put the machine at rest at the given joint angles [rad] (by joint name)
/// with every linkage closed: qvel = 0, each passive hinge at the angle
/// that closes its loop, reached by continuation from the current pose in
/// steps of at most 5 deg (so Newton stays on the assembled branch), then
/// `mj_forward`. Returns the largest loop residual left [m].
pub fn set_pose(
    model: &Model,
    data: &mut Data<'_>,
    angles: &[(&str, f64)],
) -> Result<f64, MjError> {
    let linkages = Linkage::all(model)?;
    data.qvel_mut().fill(0.0);
    let mut worst: f64 = 0.0;
    for (name, q) in angles {
        let h = Hinge::find(model, name)?;
        match linkages.iter().find(|l| l.actuated.joint == h.joint) {
            None => data.qpos_mut()[h.qpos] = *q,
            Some(l) => {
                // Start from a closed pose at the current angle.
                l.close(model, data)?;
                let q_from = data.qpos()[h.qpos];
                let n = ((q - q_from).abs() / 5f64.to_radians()).ceil().max(1.0) as usize;
                for k in 1..=n {
                    let qk = q_from + (q - q_from) * k as f64 / n as f64;
                    // Predict the passive angles along the chain, then correct.
                    let dq = qk - data.qpos()[h.qpos];
                    let c = l.chain(model, data);
                    data.qpos_mut()[h.qpos] = qk;
                    data.qpos_mut()[l.passive[0].qpos] += c[0] * dq;
                    data.qpos_mut()[l.passive[1].qpos] += c[1] * dq;
                    l.close(model, data)?;
                }
            }
        }
    }
    data.kinematics()?;
    for l in &linkages {
        worst = worst.max(l.close(model, data)?);
    }
    data.forward()?;
    Ok(worst)
}

/// Cylinder pin-to-pin length as a function of one joint angle.
#[derive(Debug, Clone)]
pub struct CylinderMap {
    /// Joint angle samples [rad], increasing, uniform.
    q: Vec<f64>,
    /// Tendon length [m] at each sample.
    len: Vec<f64>,
    /// dL/dq [m/rad] at each sample (MuJoCo's tendon Jacobian through the
    /// closed chain).
    slope: Vec<f64>,
    /// The linkage the cylinder drives the joint through, if any.
    linkage: Option<Linkage>,
    /// Retracted length and stroke [m] (the tendon range).
    pub retracted_m: f64,
    pub stroke_m: f64,
    /// Joint angle range the stroke allows [rad] (ordered).
    pub q_stroke: [f64; 2],
}

impl CylinderMap {
    /// Sample joint `ids.joint` over its range with MuJoCo's kinematics;
    /// through its linkage (closed at every sample) if it has one.
    pub fn build(model: &Model, ids: &JointIds, samples: usize) -> Result<CylinderMap, MjError> {
        let mut data = Data::new(model)?;
        let range = if model.jnt_limited()[ids.joint] != 0 {
            model.jnt_range()[ids.joint]
        } else {
            [-std::f64::consts::PI, std::f64::consts::PI]
        };
        let linkage = Linkage::find(model, &model.name(ObjKind::Joint, ids.joint))?;
        let n = samples.max(16);
        let q: Vec<f64> = (0..n)
            .map(|k| range[0] + (range[1] - range[0]) * k as f64 / (n - 1) as f64)
            .collect();
        let mut len = vec![0.0; n];
        let mut slope = vec![0.0; n];
        // Sweep outwards from the sample nearest qpos0 (where the MJCF is
        // assembled), so each closure starts from its neighbour's.
        let k0 = q
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
            .map(|(k, _)| k)
            .unwrap_or(0);
        let order = (k0..n).chain((0..k0).rev());
        for k in order {
            if k + 1 == k0 {
                // Back to the home closure before sweeping down.
                data.qpos_mut().fill(0.0);
                if let Some(l) = &linkage {
                    data.qpos_mut()[ids.qpos] = q[k0];
                    l.close(model, &mut data)?;
                }
            }
            match &linkage {
                None => {
                    data.qpos_mut()[ids.qpos] = q[k];
                    data.kinematics()?;
                    len[k] = data.ten_length()[ids.tendon];
                    slope[k] = data.ten_moment(ids.tendon)[ids.dof];
                }
                Some(l) => {
                    data.kinematics()?;
                    let dq = q[k] - data.qpos()[ids.qpos];
                    let c = l.chain(model, &data);
                    data.qpos_mut()[ids.qpos] = q[k];
                    data.qpos_mut()[l.passive[0].qpos] += c[0] * dq;
                    data.qpos_mut()[l.passive[1].qpos] += c[1] * dq;
                    l.close(model, &mut data)?;
                    len[k] = data.ten_length()[ids.tendon];
                    slope[k] = chain_slope(model, &data, l, ids.tendon);
                }
            }
        }
        let [retracted_m, extended] = model.tendon_range()[ids.tendon];
        let mut map = CylinderMap {
            q,
            len,
            slope,
            linkage,
            retracted_m,
            stroke_m: extended - retracted_m,
            q_stroke: [0.0, 0.0],
        };
        let a = map.joint_angle(retracted_m);
        let b = map.joint_angle(extended);
        map.q_stroke = [a.min(b), a.max(b)];
        Ok(map)
    }

    /// The linkage the cylinder drives its joint through, if any.
    pub fn linkage(&self) -> Option<&Linkage> {
        self.linkage.as_ref()
    }

    /// Whether the length grows with the joint angle.
    pub fn increasing(&self) -> bool {
        self.len[self.len.len() - 1] > self.len[0]
    }

    /// Weights w_k = dq_k/dq of every dof that moves with the joint (the
    /// joint itself 1, its passive linkage hinges their chain derivative),
    /// at the closed pose in `data` (kinematics computed).
    pub fn chain_weights(&self, data: &Data<'_>, dof: usize) -> Vec<(usize, f64)> {
        let mut w = vec![(dof, 1.0)];
        if let Some(l) = &self.linkage {
            let c = l.chain(data.model(), data);
            w.push((l.passive[0].dof, c[0]));
            w.push((l.passive[1].dof, c[1]));
        }
        w
    }

    /// A generalized force `qfrc` (nv) reduced onto the joint through its
    /// chain, sum w_k qfrc_k [N m]: what the joint "feels" of it.
    pub fn reduced_force(&self, data: &Data<'_>, dof: usize, qfrc: &[f64]) -> f64 {
        self.chain_weights(data, dof)
            .iter()
            .map(|(k, w)| w * qfrc[*k])
            .sum()
    }

    /// The joint's inertia through its chain, w^T M w [kg m^2], from the
    /// full mass matrix `inertia` (nv x nv, row-major).
    pub fn reduced_inertia(&self, data: &Data<'_>, dof: usize, inertia: &[f64]) -> f64 {
        let nv = data.model().nv();
        let w = self.chain_weights(data, dof);
        let mut s = 0.0;
        for (i, wi) in &w {
            for (k, wk) in &w {
                s += wi * wk * inertia[i * nv + k];
            }
        }
        s
    }

    /// Cylinder force [N] (> 0 pushes the pins apart) that holds the pose in
    /// `data` (after `mj_forward`) against gravity: reduced bias / (dL/dq).
    pub fn holding_force_n(&self, data: &Data<'_>, ids: &JointIds) -> f64 {
        let q = data.qpos()[ids.qpos];
        self.reduced_force(data, ids.dof, data.qfrc_bias()) / self.length(q).1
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

/// dL/dq of `tendon` through the closed linkage: the tendon Jacobian row
/// (MuJoCo's ten_J) along the chain's dof weights.
fn chain_slope(model: &Model, data: &Data<'_>, l: &Linkage, tendon: usize) -> f64 {
    let row = data.ten_moment(tendon);
    let c = l.chain(model, data);
    row[l.actuated.dof] + row[l.passive[0].dof] * c[0] + row[l.passive[1].dof] * c[1]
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

    /// The map's length and slope against MuJoCo itself between the samples
    /// (each joint at angles that are not sample points, its loop closed by
    /// `set_pose`): the Hermite interpolant of 721 samples is within 1e-9 m
    /// and 1e-6 m/rad of MuJoCo's tendon length and of a central finite
    /// difference of MuJoCo's tendon length; the inverse is exact to 1e-9.
    #[test]
    fn length_map_matches_mujoco_between_samples() {
        let model =
            Model::from_xml(concat!(env!("CARGO_MANIFEST_DIR"), "/mjcf/scene.xml")).unwrap();
        let mut data = Data::new(&model).unwrap();
        let mut length_at = |name: &str, q: f64, tendon: usize| {
            data.reset();
            set_pose(&model, &mut data, &[(name, q)]).unwrap();
            data.ten_length()[tendon]
        };
        for name in ["boom", "arm", "bucket"] {
            let ids = JointIds::find(&model, name).unwrap();
            let map = CylinderMap::build(&model, &ids, 721).unwrap();
            let [lo, hi] = map.q_stroke;
            for k in 0..=20 {
                // Off the sample grid: a third of a sample spacing away.
                let q = lo + (hi - lo) * (k as f64 + 0.37) / 21.0;
                let (l, d1, _) = map.length(q);
                let truth = length_at(name, q, ids.tendon);
                assert!(
                    (l - truth).abs() < 1e-9,
                    "{name}: length at {q}: {l} vs {truth}"
                );
                let h = 1e-5;
                let fd = (length_at(name, q + h, ids.tendon) - length_at(name, q - h, ids.tendon))
                    / (2.0 * h);
                assert!((d1 - fd).abs() < 1e-6, "{name}: slope at {q}: {d1} vs {fd}");
                assert!(
                    (map.joint_angle(l) - q).abs() < 1e-9,
                    "{name}: inverse at {q}"
                );
            }
        }
    }
}
