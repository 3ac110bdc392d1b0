//! The twin's side of the soil (`crate::terrain`, pure Rust): the bucket's
//! geometry read from the model, its pose each physics step, the payload
//! body following the fill, and the work metrics.
#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` also rejects NaN, on purpose

use super::disturbance::SoilCut;
use super::ledger::MechLedger;
use super::metrics::{CycleMetrics, MassMetrics, WorkMetrics, WorkTotals};
use crate::error::{Error, Result};
use crate::mujoco::{Data, GeomType, Model, ObjKind};
use crate::scenario::SoilConfig;
use crate::terrain::bucket::{BucketGeometry, BucketSpec, Plate};
use crate::terrain::{BucketPose, Payload, Soil};

/// Names of the bucket's side plates in the MJCF (their meshes give the
/// side thickness between the outer and the inner width).
const SIDE_MESHES: [&str; 2] = ["bucket_side_left", "bucket_side_right"];

/// Rotate `v` by the unit quaternion `q` (w, x, y, z).
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let m = quat_mat(q);
    [
        m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
        m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
        m[6] * v[0] + m[7] * v[1] + m[8] * v[2],
    ]
}

/// `Rot(a) r`: the rotation matrix `r` (row-major) turned by the rotation
/// vector `a` [rad] (world frame; Rodrigues).
fn rotate_by(a: [f64; 3], r: &[f64; 9]) -> [f64; 9] {
    let th = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    if th < 1e-15 {
        return *r;
    }
    let k = [a[0] / th, a[1] / th, a[2] / th];
    let (sh, ch) = (0.5 * th).sin_cos();
    let m = quat_mat([ch, k[0] * sh, k[1] * sh, k[2] * sh]);
    let mut out = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            out[3 * i + j] = (0..3).map(|l| m[3 * i + l] * r[3 * l + j]).sum();
        }
    }
    out
}

/// Row-major rotation matrix of a unit quaternion (w, x, y, z).
pub(super) fn quat_mat([w, x, y, z]: [f64; 4]) -> [f64; 9] {
    [
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    ]
}

/// The bucket as the MJCF builds it: its collision boxes are the plates of
/// its shell (top, back, floor), the site `bucket_tip` is the cutting
/// edge, the plates' half width the shell's, the side plates' meshes
/// (thinnest extent) the side thickness. Error: what is missing.
pub fn bucket_spec(model: &Model) -> std::result::Result<BucketSpec, String> {
    let bucket = model
        .id(ObjKind::Body, "bucket")
        .map_err(|e| format!("the soil needs the bucket: {e}"))?;
    let tip_site = model
        .id(ObjKind::Site, "bucket_tip")
        .map_err(|e| format!("the soil needs the cutting edge: {e}"))?;
    if model.site_bodyid()[tip_site] as usize != bucket {
        return Err("site bucket_tip is not on body bucket".into());
    }
    let t = model.site_pos()[tip_site];
    let mut plates = Vec::new();
    let mut half_width: f64 = 0.0;
    for g in 0..model.ngeom() {
        if model.geom_bodyid()[g] as usize != bucket {
            continue;
        }
        let Some((contype, conaffinity, _)) = model.geom_filter(g) else {
            continue;
        };
        if contype == 0 && conaffinity == 0 || model.geom_shape(g) != GeomType::Box {
            continue;
        }
        let (pos, q, size) = (
            model.geom_pos()[g],
            model.geom_quat()[g],
            model.geom_size()[g],
        );
        let (long, thick, axis) = if size[0] >= size[2] {
            (size[0], size[2], rotate(q, [1.0, 0.0, 0.0]))
        } else {
            (size[2], size[0], rotate(q, [0.0, 0.0, 1.0]))
        };
        if axis[1].abs() > 1e-6 || rotate(q, [0.0, 1.0, 0.0])[1].abs() < 1.0 - 1e-6 {
            return Err(format!(
                "bucket plate geom {} is not in the bucket's x-z plane",
                model.name(ObjKind::Geom, g)
            ));
        }
        let n = (axis[0] * axis[0] + axis[2] * axis[2]).sqrt();
        plates.push(Plate {
            center: [pos[0], pos[2]],
            axis: [axis[0] / n, axis[2] / n],
            half_length: long,
            half_thickness: thick,
        });
        half_width = half_width.max(size[1]);
    }
    let mut side: f64 = 0.0;
    for name in SIDE_MESHES {
        let Some(m) = model.mesh_id(name) else {
            continue;
        };
        if let Some(v) = model.mesh_vertices(m) {
            let ext = |k: usize| {
                let (lo, hi) = v
                    .iter()
                    .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| {
                        (a.min(p[k]), b.max(p[k]))
                    });
                (hi - lo) as f64
            };
            side = side.max(ext(0).min(ext(1)).min(ext(2)));
        }
    }
    Ok(BucketSpec {
        plates,
        tip: [t[0], t[2]],
        half_width_m: half_width,
        side_thickness_m: side,
    })
}

/// What the logs get of the soil at one instant.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SoilSample {
    /// Soil in the bucket, pushed ahead of it, in the air [kg].
    pub bucket_kg: f64,
    pub heap_kg: f64,
    pub in_air_kg: f64,
    /// Depth of the cutting edge below the surface ahead [m].
    pub depth_m: f64,
    /// Rake and failure angle [deg] the earthmoving equation used.
    pub rake_deg: f64,
    pub beta_deg: f64,
    /// The soil's force on the cutting edge [N] (world).
    pub force_n: [f64; 3],
    /// Soil cut at this step [kg].
    pub cut_kg: f64,
    /// Counts the terrain's changes (a drawing is stale when it moved).
    pub terrain_revision: u64,
}

/// The soil of a run and what ties it to MuJoCo.
pub struct SoilLink {
    pub soil: Soil,
    pub bucket_body: usize,
    pub payload_body_pos: [f64; 3],
    /// The payload last put into the payload body.
    pub set: Payload,
    /// Pump energy [J] when each cycle started (the first
    /// `n_cycle_pump`; fixed: the step allocates nothing).
    pub cycle_pump_j: [f64; crate::terrain::MAX_CYCLES],
    pub n_cycle_pump: usize,
    /// The terrain's centre row, for the pictures (`SoilCut`).
    pub cut: SoilCut,
    cut_revision: u64,
    pub class: String,
    /// The last step's time [s] and pose handed to the soil (a bench
    /// replays them).
    pub last_pose: Option<(f64, BucketPose)>,
}

impl SoilLink {
    /// The soil of `cfg` on the bucket of `model`.
    pub fn new(model: &Model, cfg: &SoilConfig, gravity: f64, file: &str) -> Result<SoilLink> {
        let bad = |message: String| Error::Inconsistent {
            file: file.to_string(),
            message: format!("soil: {message}"),
        };
        let spec = bucket_spec(model).map_err(bad)?;
        let geometry = BucketGeometry::new(&spec).map_err(bad)?;
        let soil = Soil::new(cfg.params(), &cfg.terrain_spec(), geometry, gravity).map_err(bad)?;
        let bucket_body = model
            .id(ObjKind::Body, "bucket")
            .map_err(|e| bad(e.to_string()))?;
        let payload = model
            .id(ObjKind::Body, "payload")
            .map_err(|e| bad(e.to_string()))?;
        if model.body_parent()[payload] as usize != bucket_body {
            return Err(bad("body payload must be a child of body bucket".into()));
        }
        let cut = SoilCut::from_grid(soil.grid(), soil.bucket.cut_width_m, 0.0);
        Ok(SoilLink {
            payload_body_pos: model.body_pos()[payload],
            bucket_body,
            set: Payload::default(),
            cycle_pump_j: [0.0; crate::terrain::MAX_CYCLES],
            n_cycle_pump: 0,
            cut_revision: soil.grid().revision,
            cut,
            soil,
            class: cfg.class.name().to_string(),
            last_pose: None,
        })
    }

    /// The bucket's pose now (after `mj_step1`).
    pub fn pose(&self, data: &Data<'_>, tip_site: usize) -> Result<BucketPose> {
        Ok(BucketPose {
            origin: data.xpos()[self.bucket_body],
            rot: quat_mat(data.xquat()[self.bucket_body]),
            tip_velocity: data.site_velocity(tip_site)?,
        })
    }

    /// Put the fill into the payload body if it changed; the change of
    /// its energy (potential, translational and rotational, at the bucket's
    /// motion now) goes into `ledger` as energy brought in.
    pub fn update_payload(
        &mut self,
        data: &mut Data<'static>,
        payload_body: usize,
        payload_site: usize,
        ledger: &mut MechLedger,
        gravity: f64,
        booked: bool,
    ) -> Result<()> {
        let new = self.soil.payload();
        if new == self.set {
            return Ok(());
        }
        if booked {
            // Between mj_step2 and the next mj_step1 the kinematics are the
            // last step's: move them on by one step at the velocities there
            // (first order), so the booking is at the state MuJoCo's
            // energies will see.
            let (w, v) = data.site_spatial_velocity(payload_site)?; // wrap: checked id
            let dt = data.model().timestep();
            let s0 = data.site_xpos()[payload_site];
            let site = [s0[0] + v[0] * dt, s0[1] + v[1] * dt, s0[2] + v[2] * dt];
            let r = rotate_by(
                [w[0] * dt, w[1] * dt, w[2] * dt],
                &quat_mat(data.xquat()[self.bucket_body]),
            );
            let energy = |p: &Payload| {
                if !(p.mass_kg > 0.0) {
                    return 0.0;
                }
                let c = self.local(p.com_m);
                let cw = [
                    r[0] * c[0] + r[1] * c[1] + r[2] * c[2],
                    r[3] * c[0] + r[4] * c[1] + r[5] * c[2],
                    r[6] * c[0] + r[7] * c[1] + r[8] * c[2],
                ];
                let vc = [
                    v[0] + w[1] * cw[2] - w[2] * cw[1],
                    v[1] + w[2] * cw[0] - w[0] * cw[2],
                    v[2] + w[0] * cw[1] - w[1] * cw[0],
                ];
                // omega in the body frame, then through the body inertia.
                let wb = [
                    r[0] * w[0] + r[3] * w[1] + r[6] * w[2],
                    r[1] * w[0] + r[4] * w[1] + r[7] * w[2],
                    r[2] * w[0] + r[5] * w[1] + r[8] * w[2],
                ];
                let q = quat_mat(p.quat_wxyz);
                let mut rot = 0.0;
                for k in 0..3 {
                    // principal-frame component of wb along axis k.
                    let a = q[k] * wb[0] + q[3 + k] * wb[1] + q[6 + k] * wb[2];
                    rot += p.principal_kg_m2[k] * a * a;
                }
                let v2 = vc[0] * vc[0] + vc[1] * vc[1] + vc[2] * vc[2];
                p.mass_kg * (gravity * (site[2] + cw[2]) + 0.5 * v2) + 0.5 * rot
            };
            let de = energy(&new) - energy(&self.set);
            ledger.payload_energy += de;
        }
        data.set_body_inertial_frame(
            payload_body,
            new.mass_kg.max(1e-6),
            self.local(new.com_m),
            if new.mass_kg > 0.0 {
                new.quat_wxyz
            } else {
                [1.0, 0.0, 0.0, 0.0]
            },
            new.principal_kg_m2.map(|i| i.max(1e-9)),
        )?;
        self.set = new;
        Ok(())
    }

    /// A bucket-frame point in the payload body's frame.
    fn local(&self, p: [f64; 3]) -> [f64; 3] {
        let o = self.payload_body_pos;
        [p[0] - o[0], p[1] - o[1], p[2] - o[2]]
    }

    /// The sample's view of the soil; the drawing's slice follows the
    /// terrain when it changed.
    pub fn sample(&mut self) -> SoilSample {
        let rev = self.soil.grid().revision;
        if rev != self.cut_revision {
            self.cut.update_from(self.soil.grid(), 0.0);
            self.cut_revision = rev;
        }
        let e = self.soil.edge();
        SoilSample {
            bucket_kg: self.soil.bucket_kg(),
            heap_kg: self.soil.heap_kg(),
            in_air_kg: self.soil.flight().mass_kg(),
            depth_m: e.depth_m,
            rake_deg: e.rake_rad.to_degrees(),
            beta_deg: e.beta_rad.to_degrees(),
            force_n: e.force_n,
            cut_kg: e.cut_kg,
            terrain_revision: rev,
        }
    }

    /// The work metrics with the pump energy now `pump_j` [J] and the run
    /// ending at `t_end` [s]; `target` is the scenario's grading plane.
    pub fn metrics(&self, pump_j: f64, t_end: f64, cfg: &SoilConfig) -> WorkMetrics {
        let s = &self.soil;
        let rho_b = s.params.density_kg_m3;
        let rho_l = s.params.loose_density_kg_m3();
        let rated = s.bucket.heaped_m3;
        // A cycle that never carried the empty-bucket share (a graze of
        // the heap on the way back, say) belongs to the one before it.
        let negligible = crate::terrain::EMPTY_SHARE * s.rated_kg();
        let mut merged: Vec<(crate::terrain::Cycle, f64)> = Vec::new();
        for (k, c) in s.cycles().iter().enumerate() {
            let e0 = self.cycle_pump_j[..self.n_cycle_pump]
                .get(k)
                .copied()
                .unwrap_or(0.0);
            match merged.last_mut() {
                Some((m, _)) if c.payload_kg < negligible => {
                    m.dug_kg += c.dug_kg;
                    m.spill_kg = m.spill_kg.max(c.spill_kg);
                    m.dumped_kg += c.dumped_kg;
                    m.payload_kg = m.payload_kg.max(c.payload_kg);
                }
                _ => merged.push((*c, e0)),
            }
        }
        let mut out = Vec::with_capacity(merged.len());
        for (k, (c, e0)) in merged.iter().enumerate() {
            let (end, e1) = merged
                .get(k + 1)
                .map_or((t_end, pump_j), |(n, e)| (n.start_s, *e));
            let e = e1 - e0;
            out.push(CycleMetrics {
                start_s: c.start_s,
                time_s: end - c.start_s,
                dug_volume_m3: c.dug_kg / rho_b,
                dug_mass_kg: c.dug_kg,
                payload_kg: c.payload_kg,
                fill_factor: c.payload_kg / rho_l / rated,
                spill_kg: c.spill_kg,
                dumped_kg: c.dumped_kg,
                pump_energy_j: e,
                energy_per_tonne_kj_t: per_tonne(e, c.payload_kg),
            });
        }
        let n = out.len();
        let sum = |f: fn(&CycleMetrics) -> f64| out.iter().map(f).sum::<f64>();
        let payload = sum(|c| c.payload_kg);
        let ledger = s.ledger();
        WorkMetrics {
            soil_class: self.class.clone(),
            bank_density_kg_m3: rho_b,
            loose_density_kg_m3: rho_l,
            struck_capacity_m3: s.bucket.struck_m3,
            heaped_capacity_m3: rated,
            total: WorkTotals {
                cycles: n,
                dug_volume_m3: sum(|c| c.dug_volume_m3),
                dug_mass_kg: sum(|c| c.dug_mass_kg),
                payload_kg: payload,
                mean_fill_factor: if n > 0 {
                    sum(|c| c.fill_factor) / n as f64
                } else {
                    0.0
                },
                spill_kg: sum(|c| c.spill_kg),
                dumped_kg: sum(|c| c.dumped_kg),
                mean_cycle_time_s: if n > 0 {
                    sum(|c| c.time_s) / n as f64
                } else {
                    0.0
                },
                pump_energy_j: pump_j,
                energy_per_tonne_kj_t: per_tonne(pump_j, payload),
            },
            cycles: out,
            target: cfg.target.map(|t| s.deviation(&t)),
            mass: MassMetrics {
                balance_error: ledger.balance_error(),
                ledger,
            },
            soil_work_j: s.work_taken_j(),
        }
    }
}

/// Energy per tonne carried [kJ/t] (0 when nothing was carried).
fn per_tonne(energy_j: f64, mass_kg: f64) -> f64 {
    if mass_kg > 1e-9 {
        energy_j / mass_kg
    } else {
        0.0
    }
}
