//! The 3-D view in Foxglove's terms (`foxglove.SceneUpdate`): the
//! hydraulic cylinders coloured by pressure, the soil bed with its cut and
//! the payload, the reference tip path, rounded to the display precision.

use super::foxglove::{
    Color, CubePrimitive, CylinderPrimitive, Duration, KeyValuePair, LinePrimitive, Pose,
    Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate, Timestamp, Vector3,
};
use super::precision::{self, round_decimals};
use crate::drawing::{SoilDrawing, PATH_COLOR, PAYLOAD_COLOR};

/// What the 3-D view needs to draw one hydraulic cylinder at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct CylinderDrawing {
    /// Entity id, e.g. `boom_cyl`.
    pub name: String,
    /// Barrel (cap-end) pin and rod-end pin in `world` [m] (MuJoCo `site_xpos`).
    pub barrel_pin_m: [f64; 3],
    pub rod_pin_m: [f64; 3],
    /// Pin-to-pin length fully retracted [m] and stroke [m] (the tendon range).
    pub retracted_m: f64,
    pub stroke_m: f64,
    /// Bore and rod diameters [m].
    pub bore_m: f64,
    pub rod_m: f64,
    /// Cap-side (A) and rod-side (B) chamber pressures [Pa].
    pub p_a_pa: f64,
    pub p_b_pa: f64,
}

/// Colour of a chamber at `p_pa` on a blue (0 Pa) -> red (`p_max_pa`) scale,
/// clamped; NaN is grey.
pub fn pressure_color(p_pa: f64, p_max_pa: f64) -> Color {
    if !p_pa.is_finite() || p_max_pa.is_nan() || p_max_pa <= 0.0 {
        return Color {
            r: 0.5,
            g: 0.5,
            b: 0.5,
            a: 1.0,
        };
    }
    let s = (p_pa / p_max_pa).clamp(0.0, 1.0);
    Color {
        r: 0.15 + 0.85 * s,
        g: 0.25 * (1.0 - s) + 0.15,
        b: 0.9 * (1.0 - s) + 0.1,
        a: 1.0,
    }
}

/// Distance from the rod-end pin to the barrel's mouth when fully
/// extended, and from the barrel pin to the barrel's cap, as a fraction of
/// the retracted length [-]: where the eyes and the gland sit.
pub const CYLINDER_EYE_FRACTION: f64 = 0.08;

/// The `/cylinders` message: one entity per cylinder in frame `world`, a
/// barrel from the barrel pin and a rod from the rod pin, along the pin
/// line, the barrel coloured by the cap-side pressure and the rod by the
/// rod-side pressure ([`pressure_color`] up to `p_max_pa`).
///
/// Geometry: with `e = CYLINDER_EYE_FRACTION * retracted` the barrel spans
/// `[e, retracted - e]` from the barrel pin and the rod `[0, stroke + e]`
/// back from the rod pin, so the rod just reaches the barrel mouth at full
/// extension and sits inside it otherwise. A cylinder whose pins coincide
/// or are not finite is left out.
pub fn cylinder_scene(
    timestamp: Timestamp,
    cylinders: &[CylinderDrawing],
    p_max_pa: f64,
) -> SceneUpdate {
    let entities = cylinders
        .iter()
        .filter_map(|c| {
            let d = [
                c.rod_pin_m[0] - c.barrel_pin_m[0],
                c.rod_pin_m[1] - c.barrel_pin_m[1],
                c.rod_pin_m[2] - c.barrel_pin_m[2],
            ];
            let length = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if !(length.is_finite() && length > 1e-9) {
                return None;
            }
            let u = d.map(|v| v / length);
            let orientation = z_to(u);
            let eye = CYLINDER_EYE_FRACTION * c.retracted_m;
            let along = |from: [f64; 3], dir: f64, s: f64| Vector3 {
                x: from[0] + dir * s * u[0],
                y: from[1] + dir * s * u[1],
                z: from[2] + dir * s * u[2],
            };
            let barrel_len = (c.retracted_m - 2.0 * eye).max(0.0);
            let rod_len = c.stroke_m + eye;
            let barrel = CylinderPrimitive {
                pose: Pose {
                    position: along(c.barrel_pin_m, 1.0, eye + 0.5 * barrel_len),
                    orientation,
                },
                size: Vector3 {
                    x: c.bore_m * 1.25,
                    y: c.bore_m * 1.25,
                    z: barrel_len,
                },
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: pressure_color(c.p_a_pa, p_max_pa),
            };
            let rod = CylinderPrimitive {
                pose: Pose {
                    position: along(c.rod_pin_m, -1.0, 0.5 * rod_len),
                    orientation,
                },
                size: Vector3 {
                    x: c.rod_m,
                    y: c.rod_m,
                    z: rod_len,
                },
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: pressure_color(c.p_b_pa, p_max_pa),
            };
            Some(SceneEntity {
                timestamp,
                frame_id: "world".to_string(),
                id: c.name.clone(),
                lifetime: Duration::default(),
                frame_locked: false,
                metadata: vec![
                    KeyValuePair {
                        key: "p_a_mpa".into(),
                        value: format!("{:.3}", c.p_a_pa / 1e6),
                    },
                    KeyValuePair {
                        key: "p_b_mpa".into(),
                        value: format!("{:.3}", c.p_b_pa / 1e6),
                    },
                    KeyValuePair {
                        key: "length_m".into(),
                        value: format!("{length:.4}"),
                    },
                ],
                cylinders: vec![barrel, rod],
                ..SceneEntity::default()
            })
        })
        .collect();
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// The rotation taking +z onto the unit vector `u` (shortest arc).
fn z_to(u: [f64; 3]) -> Quaternion {
    // q = (1 + z.u, z x u), normalised; z x u = (-u_y, u_x, 0).
    let w = 1.0 + u[2];
    if w < 1e-12 {
        // u = -z: half a turn about x.
        return Quaternion {
            x: 1.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
    }
    let (x, y) = (-u[1], u[0]);
    let n = (w * w + x * x + y * y).sqrt();
    Quaternion {
        x: x / n,
        y: y / n,
        z: 0.0,
        w: w / n,
    }
}

/// The `/scene` message: the soil bed with the cut (entity `soil`, frame
/// `world`) and the payload as a box of its volume in the bucket (entity
/// `payload`, frame `payload`, frame-locked so it moves with the bucket;
/// deleted when the bucket is empty). `payload_size_m` all zero = empty.
pub fn work_scene(
    timestamp: Timestamp,
    soil: Option<&SoilDrawing>,
    payload_size_m: [f64; 3],
) -> SceneUpdate {
    let mut entities = Vec::new();
    let mut deletions = Vec::new();
    if let Some(s) = soil {
        let cubes = s
            .boxes()
            .into_iter()
            .map(|(c, size, part)| CubePrimitive {
                pose: Pose {
                    position: c.into(),
                    orientation: Quaternion::IDENTITY,
                },
                size: size.into(),
                color: part.color().into(),
            })
            .collect();
        entities.push(SceneEntity {
            timestamp,
            frame_id: "world".into(),
            id: "soil".into(),
            metadata: vec![KeyValuePair {
                key: "ground_z_m".into(),
                value: format!("{:.3}", s.ground_z_m),
            }],
            cubes,
            ..SceneEntity::default()
        });
    }
    if payload_size_m.iter().all(|v| *v > 0.0) {
        entities.push(SceneEntity {
            timestamp,
            frame_id: "payload".into(),
            id: "payload".into(),
            frame_locked: true,
            cubes: vec![CubePrimitive {
                pose: Pose::default(),
                size: payload_size_m.into(),
                color: PAYLOAD_COLOR.into(),
            }],
            ..SceneEntity::default()
        });
    } else {
        deletions.push(SceneEntityDeletion {
            timestamp,
            kind: 0,
            id: "payload".into(),
        });
    }
    SceneUpdate {
        deletions,
        entities,
    }
}

/// The `/reference_path` message: the reference bucket-tip path in
/// `world` as a line strip (entity `reference_tip_path`), drawn once.
pub fn path_scene(timestamp: Timestamp, points_m: &[[f64; 3]]) -> SceneUpdate {
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp,
            frame_id: "world".into(),
            id: "reference_tip_path".into(),
            lines: vec![LinePrimitive {
                kind: 0,
                pose: Pose::default(),
                thickness: 0.02,
                scale_invariant: false,
                points: points_m.iter().map(|&p| p.into()).collect(),
                color: PATH_COLOR.into(),
                colors: Vec::new(),
                indices: Vec::new(),
            }],
            ..SceneEntity::default()
        }],
    }
}

/// Round every drawn number of a scene to the display precision:
/// positions and sizes to [`precision::DRAWING_M`], quaternions and colours
/// to [`precision::DRAWING_UNIT`].
pub fn round_scene(scene: &mut SceneUpdate) {
    round_scene_with(scene, round_decimals);
}

/// As [`round_scene`], with `round(x, decimals)` (the encoding's rounding,
/// [`crate::log::encode::rounder`]).
pub fn round_scene_with(scene: &mut SceneUpdate, round: fn(f64, u32) -> f64) {
    let m = |x: &mut f64| *x = round(*x, precision::DRAWING_M);
    let u = |x: &mut f64| *x = round(*x, precision::DRAWING_UNIT);
    let v3 = |v: &mut Vector3| {
        m(&mut v.x);
        m(&mut v.y);
        m(&mut v.z);
    };
    let pose = |p: &mut Pose| {
        v3(&mut p.position);
        let q = &mut p.orientation;
        for c in [&mut q.x, &mut q.y, &mut q.z, &mut q.w] {
            u(c);
        }
    };
    let color = |c: &mut Color| {
        for k in [&mut c.r, &mut c.g, &mut c.b, &mut c.a] {
            u(k);
        }
    };
    for e in &mut scene.entities {
        for c in &mut e.cylinders {
            pose(&mut c.pose);
            v3(&mut c.size);
            color(&mut c.color);
        }
        for c in &mut e.cubes {
            pose(&mut c.pose);
            v3(&mut c.size);
            color(&mut c.color);
        }
        for l in &mut e.lines {
            pose(&mut l.pose);
            l.points.iter_mut().for_each(v3);
            color(&mut l.color);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The barrel starts an eye from the barrel pin, the rod ends at the rod
    /// pin, both along the pin line (the quaternion turns +z onto it).
    #[test]
    fn cylinder_scene_puts_barrel_and_rod_on_the_pin_line() {
        let c = CylinderDrawing {
            name: "boom_cyl".into(),
            barrel_pin_m: [0.7, 0.0, 0.58],
            rod_pin_m: [1.9, 0.0, 1.6],
            retracted_m: 1.21,
            stroke_m: 0.8,
            bore_m: 0.11,
            rod_m: 0.06,
            p_a_pa: 20e6,
            p_b_pa: 1e6,
        };
        let scene = cylinder_scene(Timestamp::from_ns(5), std::slice::from_ref(&c), 28e6);
        let e = &scene.entities[0];
        assert_eq!((e.id.as_str(), e.frame_id.as_str()), ("boom_cyl", "world"));
        let d: Vec<f64> = (0..3).map(|k| c.rod_pin_m[k] - c.barrel_pin_m[k]).collect();
        let len = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        let u: Vec<f64> = d.iter().map(|v| v / len).collect();
        for cyl in &e.cylinders {
            let q = cyl.pose.orientation;
            // R(q) * z = third column of the rotation matrix.
            let z = [
                2.0 * (q.x * q.z + q.w * q.y),
                2.0 * (q.y * q.z - q.w * q.x),
                1.0 - 2.0 * (q.x * q.x + q.y * q.y),
            ];
            for k in 0..3 {
                assert!((z[k] - u[k]).abs() < 1e-12, "axis {z:?} vs {u:?}");
            }
        }
        let rod = &e.cylinders[1];
        let p = rod.pose.position;
        let end = [p.x, p.y, p.z]
            .iter()
            .zip(&u)
            .map(|(p, u)| p + u * 0.5 * rod.size.z)
            .collect::<Vec<_>>();
        for (e, pin) in end.iter().zip(c.rod_pin_m) {
            assert!((e - pin).abs() < 1e-12);
        }
        assert!((rod.size.z - (c.stroke_m + CYLINDER_EYE_FRACTION * c.retracted_m)).abs() < 1e-12);
        // High cap pressure is redder than the low rod pressure.
        assert!(e.cylinders[0].color.r > e.cylinders[1].color.r);
    }
}
