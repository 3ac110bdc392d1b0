//! Physical ranges: every number a scenario can hold, against the range a
//! real machine (or a controller of one) can have.
//!
//! The per-type checks (`validate` of the hydraulic, controller and sensor
//! parameters) say what the model needs (a positive bore, a rod thinner
//! than the bore); they accept any finite magnitude, so a leakage of 1e300
//! or a supply volume of 1e-300 passed and the run reported NaN energies.
//! This table bounds every numeric key by what no machine leaves, with a
//! margin of about ten beyond the largest and smallest hardware made
//! (sources in the notes), so a run never starts on a plant that cannot
//! exist.
//!
//! The check walks the resolved scenario's numbers ([`crate::numbers`]),
//! so a key added later without a row here is an error (the test
//! `every_numeric_key_has_a_physical_range` fails), never silently
//! unbounded. Patterns: segments joined by `.`; `*` is one segment (a
//! joint's name) or part of one (`port_*`, `*_deg`); `[]` is any array
//! element. The first matching row decides.

use super::Check;
use crate::numbers::{numbers, Found};

/// One row: key pattern, lowest and highest allowed value (`f64::INFINITY`
/// as the upper bound allows `inf` itself), and why.
pub struct Range {
    pub pattern: &'static str,
    pub lo: f64,
    pub hi: f64,
    pub why: &'static str,
}

const fn r(pattern: &'static str, lo: f64, hi: f64, why: &'static str) -> Range {
    Range {
        pattern,
        lo,
        hi,
        why,
    }
}

const INF: f64 = f64::INFINITY;
const GAIN: &str = "a controller gain";
const FILTER: &str = "a filter or loop frequency";
const TIME: &str = "a time constant or duration";

/// The table (module doc).
pub const RANGES: &[Range] = &[
    r("duration", 0.0, 3600.0, "an hour of simulated time"),
    r("seed", 0.0, u64::MAX as f64, "any 64-bit seed"),
    // Steps and rates.
    r("sim.physics_dt", 1e-5, 0.01, "MuJoCo step"),
    r("sim.control_dt", 1e-4, 0.1, "controller period"),
    r("sim.hydraulic_substep", 1e-6, 0.01, "hydraulic sub-step"),
    r("sim.log_hz", 1.0, 10_000.0, "log rate"),
    r("sim.tf_hz", 1.0, 1000.0, "3-D view rate"),
    // The plant.
    r(
        "machine.tank_pressure_pa",
        0.0,
        2.0e6,
        "return lines run at 0-1 MPa gauge",
    ),
    r(
        "machine.fluid.oil_bulk_modulus_pa",
        1.0e8,
        1.0e10,
        "mineral oils 1.2-2 GPa, water 2.2 GPa; no liquid reaches 10 GPa",
    ),
    r(
        "machine.fluid.hose_bulk_modulus_pa",
        1.0e7,
        INF,
        "rubber hoses 0.1-1 GPa, steel lines 30-100 GPa; inf = rigid",
    ),
    r(
        "machine.fluid.air_fraction",
        0.0,
        0.5,
        "entrained air in oil is a few percent",
    ),
    r(
        "machine.fluid.polytropic_index",
        1.0,
        2.0,
        "isothermal 1 to adiabatic 1.4",
    ),
    r(
        "machine.*.cylinder.bore_m",
        0.01,
        1.0,
        "the largest mining-shovel cylinders have ~0.5 m bores",
    ),
    r("machine.*.cylinder.rod_m", 0.005, 1.0, "below the bore"),
    r(
        "machine.*.cylinder.dead_volume_*_m3",
        1e-7,
        0.1,
        "0.1 mL (a port bore) to 100 L (a long hose of a large machine)",
    ),
    r(
        "machine.*.cylinder.leakage_m3_per_s_pa",
        0.0,
        1e-9,
        "1e-9 leaks 600 L/min at 10 MPa; worn seals leak ~1e-12",
    ),
    r(
        "machine.*.cylinder.friction.breakaway_ratio",
        1.0,
        10.0,
        "static over Coulomb friction",
    ),
    r(
        "machine.*.cylinder.friction.bristle_damping_n_s_per_m",
        0.0,
        1e9,
        "LuGre micro-damping",
    ),
    r(
        "machine.*.cylinder.friction.bristle_stiffness_n_per_m",
        1e3,
        1e12,
        "LuGre bristle stiffness",
    ),
    r(
        "machine.*.cylinder.friction.coulomb_n",
        0.0,
        1e6,
        "seal preload of a large cylinder ~1e4 N",
    ),
    r(
        "machine.*.cylinder.friction.coulomb_per_pa",
        0.0,
        1e-2,
        "pressure-proportional seal friction",
    ),
    r(
        "machine.*.cylinder.friction.stribeck_velocity_m_s",
        1e-5,
        1.0,
        "Stribeck velocity",
    ),
    r(
        "machine.*.cylinder.friction.viscous_n_s_per_m",
        0.0,
        1e7,
        "viscous seal friction",
    ),
    r(
        "machine.*.cylinder.port_valves.makeup_opening_pa",
        0.0,
        1e6,
        "anti-cavitation check valve cracking",
    ),
    r(
        "machine.*.cylinder.port_valves.makeup_rated_drop_pa",
        1e3,
        1e7,
        "check valve rated drop",
    ),
    r(
        "machine.*.cylinder.port_valves.*_rated_flow_lpm",
        0.0,
        1e4,
        "port valve flow",
    ),
    r(
        "machine.*.cylinder.port_valves.relief_cracking_pa",
        1e5,
        1e8,
        "relief settings are 15-50 MPa",
    ),
    r(
        "machine.*.cylinder.port_valves.relief_override_pa",
        1e3,
        5e7,
        "relief pressure override",
    ),
    r(
        "machine.*.valve.compensation_ramp",
        0.0,
        0.1,
        "fraction of the command",
    ),
    r(
        "machine.*.valve.hysteresis_fraction",
        0.0,
        0.1,
        "fraction of the stroke",
    ),
    r(
        "machine.*.valve.leak_fraction",
        0.0,
        0.2,
        "closed-spool leakage",
    ),
    r(
        "machine.*.valve.overlap_*",
        0.0,
        0.5,
        "fraction of the stroke",
    ),
    r(
        "machine.*.valve.rated_flow_lpm",
        0.1,
        1e4,
        "the largest mobile valves pass ~2000 L/min",
    ),
    r(
        "machine.*.valve.rated_pressure_drop_pa",
        1e4,
        1e7,
        "data sheets rate at 0.5-3.5 MPa per edge",
    ),
    r(
        "machine.*.valve.spool_damping",
        0.01,
        10.0,
        "spool damping ratio",
    ),
    r(
        "machine.*.valve.spool_frequency_hz",
        0.1,
        1000.0,
        "servo valves reach ~200 Hz",
    ),
    r(
        "machine.*.valve.spool_rate_per_s",
        0.01,
        INF,
        "inf = no rate limit",
    ),
    r(
        "machine.*.valve.transition_pressure_pa",
        1.0,
        1e7,
        "laminar-turbulent transition",
    ),
    // Supply.
    r("supply.pressure_pa", 1e5, 1e8, "constant supply pressure"),
    r(
        "supply.displacement_cm3_per_rev",
        0.1,
        5000.0,
        "the largest axial piston pumps are ~1000 cm^3/rev",
    ),
    r("supply.speed_rpm", 10.0, 10_000.0, "pump drive speed"),
    r("supply.margin_pa", 0.0, 1e7, "load-sensing margin"),
    r("supply.standby_pa", 1e4, 1e8, "stand-by pressure"),
    r("supply.setpoint_pa", 1e4, 1e8, "fixed pressure set point"),
    r(
        "supply.max_pressure_pa",
        1e5,
        1e8,
        "pump cut-off, at most the 100 MPa bound",
    ),
    r(
        "supply.flow_margin_fraction",
        0.0,
        1.0,
        "relative flow margin",
    ),
    r(
        "supply.flow_margin_lpm",
        0.0,
        1000.0,
        "absolute flow margin",
    ),
    r(
        "supply.swivel_time_constant_s",
        1e-4,
        10.0,
        "swivel-angle loop",
    ),
    r(
        "supply.swivel_stroke_time_s",
        1e-4,
        60.0,
        "swivel-angle full stroke",
    ),
    r(
        "supply.pressure_band_pa",
        1e4,
        1e9,
        "pressure controller band",
    ),
    r(
        "supply.leakage_m3_per_s_pa",
        0.0,
        1e-9,
        "1e-9 leaks 600 L/min at 10 MPa; pumps leak ~1e-12",
    ),
    r(
        "supply.volume_m3",
        1e-5,
        1.0,
        "10 mL to 1000 L between the pump and the valves",
    ),
    r("supply.relief_cracking_pa", 1e5, 1e8, "main relief"),
    r(
        "supply.relief_override_pa",
        1e3,
        5e7,
        "main relief override",
    ),
    // Sensors.
    r("sensors.latency_s", 0.0, 1.0, "sensor latency"),
    r(
        "sensors.position_noise_m",
        0.0,
        0.1,
        "position sensor noise",
    ),
    r(
        "sensors.position_quantum_m",
        0.0,
        0.1,
        "position resolution",
    ),
    r(
        "sensors.pressure_noise_pa",
        0.0,
        1e7,
        "pressure transducer noise",
    ),
    r(
        "sensors.pressure_quantum_pa",
        0.0,
        1e7,
        "pressure resolution",
    ),
    r("sensors.sample_period_s", 0.0, 1.0, "sensor sampling"),
    // Payload and soil.
    r("payload.dump_s", -3600.0, 3600.0, "negative: never dumped"),
    r("payload.mass_kg", 0.0, 5000.0, "payload"),
    r("payload.point.[]", -2.0, 2.0, "in the bucket frame"),
    r("payload.ramp_s", 0.0, 3600.0, TIME),
    r("payload.start_s", 0.0, 3600.0, TIME),
    r("soil.ground_z_m", -5.0, 5.0, "ground height"),
    r("soil.width_m", 0.0, 5.0, "cutting width"),
    r(
        "soil.density_kg_m3",
        0.0,
        3000.0,
        "soils are 1200-2200 kg/m^3",
    ),
    r("soil.cohesion_pa", 0.0, 1e6, "soil cohesion"),
    r("soil.surcharge_pa", 0.0, 1e6, "surcharge"),
    r("soil.n_*", 0.0, 100.0, "bearing-capacity factors"),
    r(
        "soil.normal_ratio",
        0.0,
        5.0,
        "normal over tangential force",
    ),
    r("soil.velocity_scale_m_s", 0.0, 1.0, "rate scale"),
    r("soil.damping_n_s_m2", 0.0, 1e7, "soil damping"),
    r(
        "soil.dump_time_constant_s",
        1e-3,
        10.0,
        "pour rate time constant",
    ),
    r("soil.relax_period_s", 1e-3, 1.0, "repose relaxation period"),
    r("soil.terrain.cell_m", 0.01, 0.5, "height-map cell"),
    r("soil.terrain.x_m.[]", -50.0, 50.0, "terrain extent"),
    r("soil.terrain.y_m.[]", -50.0, 50.0, "terrain extent"),
    r(
        "soil.terrain.initial.z_m",
        -10.0,
        10.0,
        "initial surface height",
    ),
    r("soil.terrain.initial.x0_m", -50.0, 50.0, "slope origin"),
    r(
        "soil.terrain.initial.slope_deg",
        -45.0,
        45.0,
        "initial slope",
    ),
    r("soil.terrain.initial.x_m.[]", -50.0, 50.0, "trench extent"),
    r("soil.terrain.initial.width_m", 0.0, 20.0, "trench width"),
    r("soil.terrain.initial.depth_m", 0.0, 5.0, "trench depth"),
    r(
        "soil.terrain.initial.points.[].[]",
        -50.0,
        50.0,
        "profile points [x, z] (z within 10 m)",
    ),
    r("soil.target.z_m", -10.0, 10.0, "target plane height"),
    r("soil.target.slope_deg", -45.0, 45.0, "target plane slope"),
    r(
        "soil.target.x_m.[]",
        -50.0,
        50.0,
        "target region (within the terrain)",
    ),
    r(
        "soil.target.y_m.[]",
        -50.0,
        50.0,
        "target region (within the terrain)",
    ),
    // Pictures, sweep, start and reference.
    r("snapshots.times.[]", 0.0, 3600.0, TIME),
    r("snapshots.width", 16.0, 1280.0, "pixels"),
    r("snapshots.height", 16.0, 960.0, "pixels"),
    r("sweep.payload_kg.[]", 0.0, 5000.0, "payload"),
    r("sweep.*_rel", 0.0, 0.9, "relative spread"),
    r("sweep.noise_scale.[]", 0.0, 100.0, "noise scale"),
    r("initial.pose_deg.[]", -180.0, 180.0, "joint angle"),
    r("trajectory.waypoints.[].t", 0.0, 3600.0, TIME),
    r(
        "trajectory.waypoints.[].pitch_deg",
        -360.0,
        360.0,
        "bucket pitch",
    ),
    r(
        "trajectory.waypoints.[].*_deg",
        -180.0,
        180.0,
        "joint angle",
    ),
    r("trajectory.waypoints.[].x_m", -20.0, 20.0, "tip position"),
    r("trajectory.waypoints.[].z_m", -20.0, 20.0, "tip position"),
    // Open-loop schedules.
    r("controller.open_loop.*.port_*.[].t*_s", 0.0, 3600.0, TIME),
    r(
        "controller.open_loop.*.port_*.[].u*",
        -1.0,
        1.0,
        "valve command",
    ),
    // The controllers' model of the plant: the plant's ranges.
    r(
        "controller.nominal.bulk_modulus_pa",
        1e6,
        INF,
        "believed bulk modulus",
    ),
    r("controller.nominal.air_fraction", 0.0, 0.5, "entrained air"),
    r(
        "controller.nominal.polytropic_index",
        1.0,
        2.0,
        "polytropic index",
    ),
    r(
        "controller.nominal.tank_pressure_pa",
        -1e5,
        2e6,
        "return line",
    ),
    r("controller.nominal.supply_pressure_pa", 1e5, 1e8, "supply"),
    r("controller.nominal.*.bore_m", 0.01, 1.0, "bore"),
    r("controller.nominal.*.rod_m", 0.005, 1.0, "rod"),
    r(
        "controller.nominal.*.dead_volume_*_m3",
        1e-7,
        0.1,
        "dead volume",
    ),
    r(
        "controller.nominal.*.rated_flow_*_lpm",
        0.1,
        1e4,
        "valve flow",
    ),
    r(
        "controller.nominal.*.rated_pressure_drop_pa",
        1e4,
        1e7,
        "valve rated drop",
    ),
    r(
        "controller.nominal.*.spool_frequency_hz",
        0.1,
        1000.0,
        "spool bandwidth",
    ),
    r(
        "controller.nominal.*.viscous_n_s_per_m",
        0.0,
        1e7,
        "viscous friction",
    ),
    r(
        "controller.nominal.*.coulomb_n",
        0.0,
        1e6,
        "Coulomb friction",
    ),
    r(
        "controller.nominal.*.coulomb_per_pa",
        0.0,
        1e-2,
        "seal friction",
    ),
    r(
        "controller.nominal.*.*_factor",
        0.0,
        100.0,
        "believed / true",
    ),
    r(
        "controller.nominal.*.overlap_fraction",
        0.0,
        0.5,
        "believed spool lap, fraction of the stroke",
    ),
    r(
        "controller.nominal.*.overlap_compensation",
        0.0,
        0.5,
        "believed electronics jump, fraction of the command",
    ),
    r(
        "controller.nominal.*.compensation_ramp",
        0.0,
        0.5,
        "believed jump ramp, fraction of the command",
    ),
    r(
        "controller.nominal.*.spool_damping",
        0.01,
        10.0,
        "believed spool damping ratio",
    ),
    r(
        "controller.nominal.*.transition_pressure_pa",
        1.0,
        1e7,
        "believed orifice law transition",
    ),
    r(
        "controller.nominal.rated_payload_kg",
        0.0,
        1.0e5,
        "believed rated payload",
    ),
    r(
        "controller.nominal.io_latency_s",
        0.0,
        1.0,
        "believed sensor-to-valve latency",
    ),
    r(
        "controller.nominal.position_noise_sigma_m",
        0.0,
        0.1,
        "believed stroke noise",
    ),
    r(
        "controller.nominal.pressure_noise_sigma_pa",
        0.0,
        1e7,
        "believed pressure noise",
    ),
    r(
        "machine.tolerances.valve_lap_abs",
        0.0,
        0.5,
        "half-width of the lap's spread, fraction of the stroke",
    ),
    r(
        "machine.tolerances.*_rel",
        0.0,
        1.0,
        "half-width of a relative tolerance (each key's own bound: docs/as-built.md)",
    ),
    // C1 (and C2) per joint.
    r(
        "controller.c1.*.reference_delay_s",
        1e-4,
        1.0,
        "the loop delay the gains are tuned at",
    ),
    r("controller.c1.*.c1", 0.0, 1e6, GAIN),
    r("controller.c1.*.c2", 0.0, 1e6, GAIN),
    r("controller.c1.*.c3", 0.0, 1e6, GAIN),
    r("controller.c1.*.c2_error_scale_m", 0.0, 10.0, "error scale"),
    r("controller.c1.*.delta_*", 0.0, 100.0, "funnel shape"),
    r("controller.c1.*.edge_margin", 0.0, 0.5, "funnel edge"),
    r(
        "controller.c1.*.*velocity_limit_m_s",
        0.0,
        10.0,
        "piston speeds stay below ~1 m/s",
    ),
    r("controller.c1.*.flow_lead_s", 0.0, 10.0, TIME),
    r("controller.c1.*.force_input_weight", 0.0, 100.0, "weight"),
    r(
        "controller.c1.*.fuzzy_adapt_error_m",
        0.0,
        10.0,
        "error scale",
    ),
    r("controller.c1.*.fuzzy_gamma", 0.0, 1e9, GAIN),
    r(
        "controller.c1.*.fuzzy_init_weights.[]",
        -1e6,
        1e6,
        "fuzzy weights",
    ),
    r(
        "controller.c1.*.fuzzy_input_scale",
        0.0,
        1e6,
        "fuzzy input scale",
    ),
    r(
        "controller.c1.*.fuzzy_max_weight",
        0.0,
        1e6,
        "fuzzy weights",
    ),
    r("controller.c1.*.fuzzy_sigma", 0.0, 1e6, "fuzzy width"),
    r("controller.c1.*.kappa", 0.0, 1e4, "funnel decay rate"),
    r("controller.c1.*.l0_auto_margin", 0.0, 1e3, "funnel margin"),
    r("controller.c1.*.l0_m", 0.0, 10.0, "funnel width"),
    r("controller.c1.*.l_inf_m", 0.0, 10.0, "funnel width"),
    r(
        "controller.c1.*.observer_poles.[]",
        -1e4,
        0.0,
        "observer poles",
    ),
    r(
        "controller.c1.*.observer_substeps",
        1.0,
        1000.0,
        "sub-steps",
    ),
    r("controller.c1.*.paper_observer_gains.[]", 0.0, 1e12, GAIN),
    r("controller.c1.*.ppc_gain_cap", 0.0, 1e6, GAIN),
    r("controller.c1.*.ppc_gain_filter_hz", 0.0, 1e5, FILTER),
    r("controller.c1.*.robust_gain", 0.0, 1e6, GAIN),
    r("controller.c1.*.saturation_relax_tau_s", 0.0, 100.0, TIME),
    r("controller.c1.*.saturation_threshold", 0.0, 1.0, "fraction"),
    r("controller.c1.*.smooth_eps", 0.0, 1e3, "smoothing width"),
    r("controller.c1.*.tau*_s", 0.0, 10.0, TIME),
    r(
        "controller.c1.*.ims.velocity_hysteresis_m_s",
        0.0,
        10.0,
        "speed",
    ),
    r("controller.c1.*.ims.*_s", 0.0, 100.0, TIME),
    r("controller.c1.*.ims.load_filter_hz", 0.0, 1e5, FILTER),
    r(
        "controller.c1.*.ims.load_hysteresis_fraction",
        0.0,
        10.0,
        "fraction",
    ),
    r(
        "controller.c1.*.ims.load_hysteresis_min_n",
        0.0,
        1e8,
        "force",
    ),
    r(
        "controller.c1.*.return_pressure.robust_pa_s",
        0.0,
        1e10,
        GAIN,
    ),
    r(
        "controller.c1.*.return_pressure.flow_error_max_m3_s",
        0.0,
        1.0,
        "a flow",
    ),
    r("controller.c1.*.return_pressure.*_hz", 0.0, 1e5, FILTER),
    r("controller.c1.*.return_pressure.*_s", 0.0, 100.0, TIME),
    r(
        "controller.c1.*.return_pressure.*_pa",
        -1e5,
        1e8,
        "a pressure",
    ),
    r(
        "controller.c1.*.return_pressure.bulk_ratio_*",
        0.0,
        100.0,
        "believed / true",
    ),
    r(
        "controller.c1.*.return_pressure.flow_opening",
        0.0,
        10.0,
        "opening",
    ),
    r("controller.c1.*.return_pressure.gamma_*", 0.0, 1e9, GAIN),
    r("controller.c1.*.return_pressure.kp", 0.0, 1e6, GAIN),
    r(
        "controller.c1.*.valve.command_deadband",
        0.0,
        0.5,
        "fraction",
    ),
    r("controller.c1.*.valve.deadband_ramp", 0.0, 1.0, "fraction"),
    r("controller.c1.*.valve.*_pa", 0.0, 1e8, "a pressure"),
    r("controller.c1.*.valve.flow_blend_m3_s", 0.0, 1.0, "a flow"),
    r("controller.c1.*.valve.pressure_filter_hz", 0.0, 1e5, FILTER),
    // PID per joint.
    r("controller.pid.*.k*", 0.0, 1e8, GAIN),
    r("controller.pid.*.*_s", 0.0, 100.0, TIME),
    r("controller.pid.*.*_hz", 0.0, 1e5, FILTER),
    r("controller.pid.*.ff_dp_pa", 0.0, 1e8, "a pressure"),
    r("controller.pid.*.integral_limit", 0.0, 100.0, "command"),
    r("controller.pid.*.velocity_ff_s_per_m", 0.0, 1e6, GAIN),
];

/// `seg` matches `pat`: `*` alone is any segment but an array index,
/// `[]` any index, `a*b` a segment starting with `a` and ending with `b`.
fn segment_matches(pat: &str, seg: &str) -> bool {
    let index = seg.starts_with('[');
    match pat {
        "[]" => index,
        "*" => !index,
        _ if index => false,
        _ => match pat.split_once('*') {
            Some((a, b)) => {
                seg.len() >= a.len() + b.len() && seg.starts_with(a) && seg.ends_with(b)
            }
            None => pat == seg,
        },
    }
}

/// The row for a number at `path`, if any.
pub fn range_of(path: &[String]) -> Option<&'static Range> {
    RANGES.iter().find(|r| {
        let segs: Vec<&str> = r.pattern.split('.').collect();
        segs.len() == path.len() && segs.iter().zip(path).all(|(p, s)| segment_matches(p, s))
    })
}

fn within(v: f64, r: &Range) -> bool {
    if v == INF && r.hi == INF {
        return true;
    }
    v.is_finite() && v >= r.lo && v <= r.hi
}

/// Check every number of `scenario` against its row; a number without a
/// row must still be finite.
pub fn check<T: serde::Serialize>(scenario: &T, c: &mut Check) {
    for Found { path, value } in numbers(scenario) {
        let key = crate::numbers::dotted(&path);
        match range_of(&path) {
            Some(r) if !within(value, r) => c.fail(
                &key,
                crate::numbers::shown(value),
                format!(
                    "outside the physical range [{}, {}] ({})",
                    crate::numbers::shown(r.lo),
                    crate::numbers::shown(r.hi),
                    r.why
                ),
            ),
            None if !value.is_finite() => c.fail(&key, value, "must be finite"),
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    #[test]
    fn patterns_match_segments() {
        let p = |s: &str| -> Vec<String> {
            let mut v = Vec::new();
            for part in s.split('.') {
                match part.split_once('[') {
                    Some((a, b)) => {
                        v.push(a.to_string());
                        v.push(format!("[{b}"));
                    }
                    None => v.push(part.to_string()),
                }
            }
            v
        };
        let row = |s: &str| range_of(&p(s)).map(|r| r.pattern);
        assert_eq!(
            row("machine.arm.cylinder.bore_m"),
            Some("machine.*.cylinder.bore_m")
        );
        assert_eq!(
            row("trajectory.waypoints[3].pitch_deg"),
            Some("trajectory.waypoints.[].pitch_deg")
        );
        assert_eq!(
            row("trajectory.waypoints[3].boom_deg"),
            Some("trajectory.waypoints.[].*_deg")
        );
        assert_eq!(
            row("controller.open_loop.arm.port_b[0].t1_s"),
            Some("controller.open_loop.*.port_*.[].t*_s")
        );
        assert_eq!(row("machine.arm.cylinder"), None);
    }

    #[test]
    fn the_shipped_defaults_are_inside_their_ranges() {
        let mut c = Check::new("defaults");
        check(&Scenario::minimal(), &mut c);
        assert!(c.is_ok(), "{:?}", c.finish());
    }
}
