//! `[soil]`: the terrain the bucket digs (`crate::terrain`). A soil class
//! gives every soil property a default; any of them can be set on its own.
//! Sources and the class table: docs/scenarios.md, "Soil model".
#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` also rejects NaN, on purpose

use super::Check;
use crate::terrain::{SoilParams, Surface, Target, TerrainSpec};
use serde::{Deserialize, Serialize};

/// Soil classes, loose sand to clay: the defaults of the soil's properties.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SoilClass {
    LooseSand,
    DenseSand,
    /// Sandy loam / common earth.
    #[default]
    Loam,
    Clay,
}

/// One class's properties (docs/scenarios.md gives the sources).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClassValues {
    pub density_kg_m3: f64,
    pub swell: f64,
    pub friction_deg: f64,
    pub tool_friction_deg: f64,
    pub cohesion_pa: f64,
    pub adhesion_pa: f64,
    pub repose_deg: f64,
    pub wall_deg: f64,
}

impl SoilClass {
    pub const ALL: [SoilClass; 4] = [
        SoilClass::LooseSand,
        SoilClass::DenseSand,
        SoilClass::Loam,
        SoilClass::Clay,
    ];
    pub fn name(self) -> &'static str {
        match self {
            SoilClass::LooseSand => "loose_sand",
            SoilClass::DenseSand => "dense_sand",
            SoilClass::Loam => "loam",
            SoilClass::Clay => "clay",
        }
    }
    pub fn values(self) -> ClassValues {
        match self {
            SoilClass::LooseSand => ClassValues {
                density_kg_m3: 1500.0,
                swell: 1.10,
                friction_deg: 30.0,
                tool_friction_deg: 20.0,
                cohesion_pa: 0.0,
                adhesion_pa: 0.0,
                repose_deg: 32.0,
                wall_deg: 32.0,
            },
            SoilClass::DenseSand => ClassValues {
                density_kg_m3: 1750.0,
                swell: 1.15,
                friction_deg: 38.0,
                tool_friction_deg: 25.0,
                cohesion_pa: 0.0,
                adhesion_pa: 0.0,
                repose_deg: 34.0,
                wall_deg: 34.0,
            },
            SoilClass::Loam => ClassValues {
                density_kg_m3: 1700.0,
                swell: 1.25,
                friction_deg: 30.0,
                tool_friction_deg: 20.0,
                cohesion_pa: 8.0e3,
                adhesion_pa: 2.0e3,
                repose_deg: 35.0,
                wall_deg: 70.0,
            },
            SoilClass::Clay => ClassValues {
                density_kg_m3: 1850.0,
                swell: 1.35,
                friction_deg: 15.0,
                tool_friction_deg: 10.0,
                cohesion_pa: 30.0e3,
                adhesion_pa: 10.0e3,
                repose_deg: 40.0,
                wall_deg: 85.0,
            },
        }
    }
}

/// The height map: extent, cell size, the ground before the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TerrainConfig {
    /// Extent along world x [m]: the default covers the front's reach at
    /// ground level (the tracks end at 1.3 m, the tip reaches 5.5 m).
    pub x_m: [f64; 2],
    /// Extent along world y [m], the bucket's plane at y = 0.
    pub y_m: [f64; 2],
    /// Cell side [m]: 5 cm, a fourteenth of the 0.70 m bucket.
    pub cell_m: f64,
    /// The ground before the run.
    pub initial: Surface,
}

impl Default for TerrainConfig {
    fn default() -> Self {
        TerrainConfig {
            x_m: [1.5, 6.5],
            y_m: [-1.5, 1.5],
            cell_m: 0.05,
            initial: Surface::Flat { z_m: 0.0 },
        }
    }
}

/// The soil the bucket digs: a height map with the earthmoving equation
/// for its resistance, the payload from the dig (docs/scenarios.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SoilConfig {
    pub enabled: bool,
    /// The class whose values the properties below take when not given.
    pub class: SoilClass,
    /// Bank (in-situ) density [kg/m^3].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub density_kg_m3: Option<f64>,
    /// Swell factor, loose volume over bank volume [-].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub swell: Option<f64>,
    /// Angle of internal friction [deg].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub friction_deg: Option<f64>,
    /// Soil-steel friction angle [deg].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tool_friction_deg: Option<f64>,
    /// Cohesion [Pa].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cohesion_pa: Option<f64>,
    /// Soil-steel adhesion [Pa].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adhesion_pa: Option<f64>,
    /// Angle of repose of loose soil [deg].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub repose_deg: Option<f64>,
    /// Steepest bank wall that stands [deg] (>= the repose angle).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_deg: Option<f64>,
    /// Surcharge on the soil surface from outside [Pa].
    pub surcharge_pa: f64,
    /// Speed over which the resistance builds from standstill [m/s]: the
    /// draft is `P v / sqrt(|v|^2 + v_s^2)`, whose slope at standstill,
    /// `P / v_s`, acts as a damper applied explicitly over the step; 0.05
    /// m/s keeps it below `2 m_eff / dt` for resistances up to ~15 kN at the
    /// tip's ~150 kg effective mass and 1 ms steps (and the draft at the
    /// dig cycle's 0.2-0.3 m/s within 3-6 % of the equation's).
    pub velocity_scale_m_s: f64,
    /// Viscous resistance per metre of depth [N s/m^2], for a bucket held
    /// still in the soil (not in the earthmoving equation).
    pub damping_n_s_m2: f64,
    /// Time constant of the pour over the rim [s]: soil above what the
    /// bucket holds at its attitude leaves at (excess / this).
    pub dump_time_constant_s: f64,
    /// Relaxation period [s].
    pub relax_period_s: f64,
    pub terrain: TerrainConfig,
    /// A plane the surface should reach over a region (grading, a trench
    /// floor): its RMS and worst deviation go into the metrics.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target: Option<Target>,
}

impl Default for SoilConfig {
    fn default() -> Self {
        SoilConfig {
            enabled: false,
            class: SoilClass::default(),
            density_kg_m3: None,
            swell: None,
            friction_deg: None,
            tool_friction_deg: None,
            cohesion_pa: None,
            adhesion_pa: None,
            repose_deg: None,
            wall_deg: None,
            surcharge_pa: 0.0,
            velocity_scale_m_s: 0.05,
            damping_n_s_m2: 2.0e4,
            dump_time_constant_s: 0.2,
            relax_period_s: 0.01,
            terrain: TerrainConfig::default(),
            target: None,
        }
    }
}

impl SoilConfig {
    /// The class's values with the file's on top.
    pub fn values(&self) -> ClassValues {
        let c = self.class.values();
        ClassValues {
            density_kg_m3: self.density_kg_m3.unwrap_or(c.density_kg_m3),
            swell: self.swell.unwrap_or(c.swell),
            friction_deg: self.friction_deg.unwrap_or(c.friction_deg),
            tool_friction_deg: self.tool_friction_deg.unwrap_or(c.tool_friction_deg),
            cohesion_pa: self.cohesion_pa.unwrap_or(c.cohesion_pa),
            adhesion_pa: self.adhesion_pa.unwrap_or(c.adhesion_pa),
            repose_deg: self.repose_deg.unwrap_or(c.repose_deg),
            wall_deg: self.wall_deg.unwrap_or(c.wall_deg),
        }
    }

    /// Bank density [kg/m^3] (what the soil is before it is dug).
    pub fn density_kg_m3(&self) -> f64 {
        self.values().density_kg_m3
    }

    /// The terrain module's parameters.
    pub fn params(&self) -> SoilParams {
        let v = self.values();
        SoilParams {
            density_kg_m3: v.density_kg_m3,
            swell: v.swell,
            cohesion_pa: v.cohesion_pa,
            adhesion_pa: v.adhesion_pa,
            friction_rad: v.friction_deg.to_radians(),
            tool_friction_rad: v.tool_friction_deg.to_radians(),
            repose_rad: v.repose_deg.to_radians(),
            wall_rad: v.wall_deg.to_radians(),
            surcharge_pa: self.surcharge_pa,
            velocity_scale_m_s: self.velocity_scale_m_s,
            damping_n_s_m2: self.damping_n_s_m2,
            dump_time_constant_s: self.dump_time_constant_s,
            relax_period_s: self.relax_period_s,
        }
    }

    pub fn terrain_spec(&self) -> TerrainSpec {
        TerrainSpec {
            x_m: self.terrain.x_m,
            y_m: self.terrain.y_m,
            cell_m: self.terrain.cell_m,
            initial: self.terrain.initial.clone(),
        }
    }

    /// Range checks (whether `enabled` or not: a value is never silently
    /// ignored).
    pub fn validate(&self, c: &mut Check) {
        let v = self.values();
        c.range("soil.density_kg_m3", v.density_kg_m3, 500.0, 3000.0);
        c.range("soil.swell", v.swell, 1.0, 2.0);
        c.range("soil.friction_deg", v.friction_deg, 0.0, 60.0);
        c.range("soil.tool_friction_deg", v.tool_friction_deg, 0.0, 45.0);
        c.non_negative("soil.cohesion_pa", v.cohesion_pa, 1e6);
        c.non_negative("soil.adhesion_pa", v.adhesion_pa, 1e6);
        c.range("soil.repose_deg", v.repose_deg, 10.0, 60.0);
        c.range(
            "soil.wall_deg",
            v.wall_deg,
            v.repose_deg.clamp(10.0, 60.0),
            90.0,
        );
        c.non_negative("soil.surcharge_pa", self.surcharge_pa, 1e6);
        c.positive("soil.velocity_scale_m_s", self.velocity_scale_m_s, 1.0);
        c.non_negative("soil.damping_n_s_m2", self.damping_n_s_m2, 1e7);
        c.range(
            "soil.dump_time_constant_s",
            self.dump_time_constant_s,
            1e-3,
            10.0,
        );
        c.range("soil.relax_period_s", self.relax_period_s, 1e-3, 1.0);
        let t = &self.terrain;
        c.range("soil.terrain.cell_m", t.cell_m, 0.01, 0.5);
        for (key, r) in [("soil.terrain.x_m", t.x_m), ("soil.terrain.y_m", t.y_m)] {
            c.range(&format!("{key}[0]"), r[0], -50.0, 50.0);
            c.range(&format!("{key}[1]"), r[1], -50.0, 50.0);
            if r[0].is_finite() && r[1].is_finite() && t.cell_m.is_finite() && t.cell_m > 0.0 {
                c.require(
                    r[1] - r[0] >= 3.0 * t.cell_m,
                    &format!("{key}[1]"),
                    r[1],
                    format!(
                        "must be at least 3 cells (3 x soil.terrain.cell_m) above {key}[0] = {}",
                        r[0]
                    ),
                );
                let cells = (r[1] - r[0]) / t.cell_m;
                c.require(
                    (cells - cells.round()).abs() < 1e-6,
                    &format!("{key}[1]"),
                    r[1],
                    format!(
                        "the extent {} m must be a whole number of cells of soil.terrain.cell_m = {} m",
                        r[1] - r[0],
                        t.cell_m
                    ),
                );
            }
        }
        if t.cell_m.is_finite() && t.cell_m > 0.0 {
            let n = ((t.x_m[1] - t.x_m[0]) / t.cell_m) * ((t.y_m[1] - t.y_m[0]) / t.cell_m);
            c.require(
                !(n > 4.0e6),
                "soil.terrain.cell_m",
                t.cell_m,
                format!("gives {n:.0} cells: at most 4e6 (a larger cell or a smaller extent)"),
            );
        }
        match &t.initial {
            Surface::Flat { z_m } => c.range("soil.terrain.initial.z_m", *z_m, -10.0, 10.0),
            Surface::Slope {
                z_m,
                x0_m,
                slope_deg,
            } => {
                c.range("soil.terrain.initial.z_m", *z_m, -10.0, 10.0);
                c.range("soil.terrain.initial.x0_m", *x0_m, -50.0, 50.0);
                c.range("soil.terrain.initial.slope_deg", *slope_deg, -45.0, 45.0);
            }
            Surface::Profile { points } => {
                if points.len() < 2 {
                    c.fail(
                        "soil.terrain.initial.points",
                        points.len(),
                        "needs at least 2 points [x, z]",
                    );
                }
                for (i, p) in points.iter().enumerate() {
                    c.range(
                        &format!("soil.terrain.initial.points[{i}][0]"),
                        p[0],
                        -50.0,
                        50.0,
                    );
                    c.range(
                        &format!("soil.terrain.initial.points[{i}][1]"),
                        p[1],
                        -10.0,
                        10.0,
                    );
                    if i > 0 && !(p[0] > points[i - 1][0]) {
                        c.fail(
                            &format!("soil.terrain.initial.points[{i}][0]"),
                            p[0],
                            format!("x must increase (previous is {})", points[i - 1][0]),
                        );
                    }
                }
            }
            Surface::Trench {
                z_m,
                x_m,
                width_m,
                depth_m,
            } => {
                c.range("soil.terrain.initial.z_m", *z_m, -10.0, 10.0);
                c.range("soil.terrain.initial.x_m[0]", x_m[0], -50.0, 50.0);
                c.range(
                    "soil.terrain.initial.x_m[1]",
                    x_m[1],
                    x_m[0].clamp(-50.0, 50.0),
                    50.0,
                );
                c.positive("soil.terrain.initial.width_m", *width_m, 20.0);
                c.positive("soil.terrain.initial.depth_m", *depth_m, 5.0);
            }
        }
        if let Some(g) = &self.target {
            c.range("soil.target.z_m", g.z_m, -10.0, 10.0);
            c.range("soil.target.slope_deg", g.slope_deg, -45.0, 45.0);
            c.range("soil.target.x_m[0]", g.x_m[0], t.x_m[0], t.x_m[1]);
            c.range(
                "soil.target.x_m[1]",
                g.x_m[1],
                g.x_m[0].max(t.x_m[0]),
                t.x_m[1],
            );
            c.range("soil.target.y_m[0]", g.y_m[0], t.y_m[0], t.y_m[1]);
            c.range(
                "soil.target.y_m[1]",
                g.y_m[1],
                g.y_m[0].max(t.y_m[0]),
                t.y_m[1],
            );
        }
    }
}
