//! One plain record per physics step: everything the metrics, the in-memory
//! trace, the MCAP recorder and the plots read about the run, all at the
//! instant `t_s` (the start of the step, after `mj_step1` and the control
//! tick, before the hydraulics advance). Nothing downstream reads MuJoCo or
//! the twin's internals.

use super::disturbance::SoilCut;
use crate::control::{Command, Measurement, Reference as PistonRef, Telemetry};

/// Piston speed above which a chamber counts as being emptied [m/s].
pub const MOVING_M_S: f64 = 2.0e-3;

/// One actuated joint and its cylinder at `Sample::t_s`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JointSample {
    /// Joint angle and rate [rad, rad/s] (MuJoCo's state at t).
    pub q_rad: f64,
    pub qd_rad_s: f64,
    /// Reference joint angle and rate at t [rad, rad/s].
    pub q_ref_rad: f64,
    pub qd_ref_rad_s: f64,
    /// Piston position x_p = L - L_retracted and extension speed [m, m/s].
    pub x_m: f64,
    pub v_m_s: f64,
    /// The reference at t in piston coordinates (position, velocity,
    /// acceleration) through the cylinder's length map.
    pub x_ref: PistonRef,
    /// Chamber pressures [Pa gauge].
    pub p_a_pa: f64,
    pub p_b_pa: f64,
    /// Net valve flows into chamber A / B [m^3/s].
    pub flow_a_m3_s: f64,
    pub flow_b_m3_s: f64,
    /// Spool positions [-], > 0 meter-in.
    pub spool_a: f64,
    pub spool_b: f64,
    /// Pressure force `A_A p_A - A_B p_B` [N] and friction force [N] at t.
    pub pressure_force_n: f64,
    pub friction_n: f64,
    /// Pin force `pressure - friction` [N] at t.
    pub force_n: f64,
    /// The pin force about the joint, `force_n dL/dq` [N m].
    pub effort_n_m: f64,
    /// World positions of the cylinder's barrel (cap-end) pin and rod-end
    /// pin [m] (MuJoCo `site_xpos` of `<cyl>_barrel` / `<cyl>_rod` at t).
    pub barrel_pin_m: [f64; 3],
    pub rod_pin_m: [f64; 3],
    /// Return pressure [Pa]: the emptied chamber while the cylinder drives
    /// its load (see [`return_pressure`]); `None` when it does not.
    pub return_pressure_pa: Option<f64>,
    /// Pressure of the emptied chamber whenever the piston moves [Pa].
    pub outlet_pressure_pa: Option<f64>,
    /// What the controller saw, was asked and answered at its last tick
    /// (zero-order hold between ticks; `measurement.t` is the tick time).
    pub measurement: Measurement,
    /// The measured piston position as a joint angle [rad] (last tick).
    pub q_measured_rad: f64,
    /// The piston reference the controller got at its last tick.
    pub controller_reference: PistonRef,
    pub command: Command,
    pub telemetry: Telemetry,
}

/// The supply at t.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SupplySample {
    pub pressure_pa: f64,
    pub pump_flow_m3_s: f64,
    pub relief_flow_m3_s: f64,
    pub target_pa: f64,
}

/// The hydraulic energy ledger from the start of the run to t [J].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EnergySample {
    pub pump_j: f64,
    pub useful_work_j: f64,
    pub throttle_loss_j: f64,
    pub relief_loss_j: f64,
    pub leakage_loss_j: f64,
    pub stored_change_j: f64,
    pub balance_error: f64,
}

/// World pose of one body at t: position [m] and unit quaternion (w, x, y, z).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BodyPose {
    pub pos_m: [f64; 3],
    pub quat_wxyz: [f64; 4],
}

/// The state of the whole twin at one instant.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Sample {
    /// Simulated time [s].
    pub t_s: f64,
    /// One entry per actuated joint, in the machine's order.
    pub joints: Vec<JointSample>,
    /// Angle [rad] and rate [rad/s] of every passive linkage hinge, in the
    /// order of `MachineInfo::passive_joint_names` (MuJoCo's state: the
    /// four-bar loop is a soft equality, so these are not exactly the
    /// closed-loop angles of `joints`).
    pub passive_q_rad: Vec<f64>,
    pub passive_qd_rad_s: Vec<f64>,
    pub supply: SupplySample,
    /// Payload in the bucket [kg].
    pub payload_kg: f64,
    /// World position of the bucket tip (site `bucket_tip`) [m].
    pub tip_m: [f64; 3],
    /// The cut the bucket has made so far (display state of the soil
    /// model), `None` without soil.
    pub soil_cut: Option<SoilCut>,
    /// World pose of every body, indexed by MuJoCo body id (0 = world).
    pub bodies: Vec<BodyPose>,
    /// Whether the controllers ran at this instant.
    pub control_tick: bool,
    /// The hydraulic ledger, filled at the log rate only (it is not free):
    /// `Some` on the samples where it was evaluated.
    pub energy: Option<EnergySample>,
}

/// Sizes of one hydraulic cylinder for drawing it (fixed over a run).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CylinderDims {
    /// `<joint>_cyl`.
    pub name: String,
    /// Pin-to-pin length fully retracted [m] and stroke [m] (tendon range).
    pub retracted_m: f64,
    pub stroke_m: f64,
    /// Bore and rod diameters [m].
    pub bore_m: f64,
    pub rod_m: f64,
}

/// What the pictures and the 3-D view draw that does not change over a
/// run: the cylinders' sizes, the reference tip path, the soil and how the
/// payload is sized. From [`Twin::scene_setup`](super::Twin::scene_setup).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SceneSetup {
    /// One per actuated joint, in the machine's order.
    pub cylinders: Vec<CylinderDims>,
    /// Chamber pressure at the red end of the cylinders' colour scale [Pa]
    /// (the highest port relief setting: no chamber goes above it).
    pub p_max_pa: f64,
    /// The reference bucket-tip path in world [m], sampled at
    /// [`REFERENCE_PATH_HZ`] over the run (forward kinematics of the
    /// reference joint angles).
    pub reference_tip_path_m: Vec<[f64; 3]>,
    /// Soil density [kg/m^3] (payload volume = mass / density).
    pub soil_density_kg_m3: f64,
    /// Proportions of the payload box (x, y, z in the payload frame) [m].
    pub payload_box_m: [f64; 3],
    /// The undisturbed soil (`None` without soil): what is drawn before the
    /// first step's sample has a cut.
    pub soil_uncut: Option<SoilCut>,
}

/// Sampling rate of the reference tip path drawn in the pictures [Hz]:
/// 20 Hz puts the points ~1-3 cm apart at the dig cycle's 0.2-0.6 m/s tip
/// speeds.
pub const REFERENCE_PATH_HZ: f64 = 20.0;

/// What a snapshot draws besides the model at sample `s`: the soil bed
/// with the cut, the payload box, the reference tip path (the same
/// geometry as the MCAP's `/scene` and `/reference_path`). With soil, the
/// renderer leaves the floor plane out (the soil bed takes its place, and
/// the cut lies below it).
pub fn render_overlay(setup: &SceneSetup, s: &Sample) -> crate::mujoco::render::Overlay {
    use crate::drawing::{Rgba, SoilPart, PATH_COLOR, PAYLOAD_COLOR};
    use crate::mujoco::render::{Overlay, OverlayBox};
    let rgba = |c: Rgba| c.map(|v| v as f32);
    let cut = setup
        .soil_uncut
        .as_ref()
        .and_then(|uncut| s.soil_cut.as_ref().or(Some(uncut)));
    // The flanks beside the cut band are cut away on the camera's side.
    let world_boxes = match cut {
        Some(cut) => cut
            .drawing()
            .boxes()
            .into_iter()
            .map(|(center_m, size_m, part)| OverlayBox {
                center_m,
                size_m,
                rgba: rgba(part.color()),
                cutaway: part == SoilPart::Flank,
            })
            .collect(),
        None => Vec::new(),
    };
    let size = super::disturbance::payload_box_m(
        s.payload_kg,
        setup.soil_density_kg_m3,
        setup.payload_box_m,
    );
    Overlay {
        world_boxes,
        cutaway_y_m: cut.map_or(0.0, |c| c.y_m),
        payload: size.iter().all(|v| *v > 0.0).then_some(OverlayBox {
            center_m: [0.0; 3],
            size_m: size,
            rgba: rgba(PAYLOAD_COLOR),
            cutaway: false,
        }),
        path_m: setup.reference_tip_path_m.clone(),
        path_rgba: rgba(PATH_COLOR),
        path_radius_m: 0.02,
    }
}

/// The one definition of return pressure: when the piston moves
/// (|v| > [`MOVING_M_S`]), the pressure of the chamber being emptied (B when
/// extending, A when retracting) is the outlet pressure; it is a return
/// pressure while the cylinder drives its load (pressure force along v).
/// When the load overruns (boom lowering) the emptied chamber holds the load
/// and meters the motion, so its pressure is the load's, not a return
/// pressure. Returns (return, outlet) [Pa].
pub fn return_pressure(
    v_m_s: f64,
    p_a_pa: f64,
    p_b_pa: f64,
    area_a_m2: f64,
    area_b_m2: f64,
) -> (Option<f64>, Option<f64>) {
    if v_m_s.abs() <= MOVING_M_S {
        return (None, None);
    }
    let outlet = if v_m_s > 0.0 { p_b_pa } else { p_a_pa };
    let driving = (area_a_m2 * p_a_pa - area_b_m2 * p_b_pa) * v_m_s > 0.0;
    (driving.then_some(outlet), Some(outlet))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn return_pressure_is_the_emptied_chamber_while_driving() {
        let (aa, ab) = (1e-2, 5e-3);
        // Extending, A drives (10 MPa x A_A > 1 MPa x A_B): B is the return.
        assert_eq!(
            return_pressure(0.01, 10e6, 1e6, aa, ab),
            (Some(1e6), Some(1e6))
        );
        // Retracting under an overrunning load (A holds it): outlet only.
        assert_eq!(
            return_pressure(-0.01, 10e6, 1e6, aa, ab),
            (None, Some(10e6))
        );
        // Retracting, B drives: A is the return.
        assert_eq!(
            return_pressure(-0.01, 0.5e6, 8e6, aa, ab),
            (Some(0.5e6), Some(0.5e6))
        );
        // At rest: none.
        assert_eq!(return_pressure(0.001, 10e6, 1e6, aa, ab), (None, None));
    }
}
