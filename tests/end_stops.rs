//! The cylinders' end stops (MJCF tendon limits) against their documented
//! overrun: held by the highest force the circuit can make, each stop
//! yields what MuJoCo's soft-constraint law gives for it, and a piston
//! that arrives at speed sinks in by at most the critically damped
//! constraint's overshoot (mjcf/README.md, "End stops").

mod common;
use common::*;
use imstwin::mujoco::{Data, Model};
use imstwin::sim::{actuated_joints, kinematics::set_pose, ActuatedJoint};

fn model() -> Model {
    Model::from_xml(root().join("mjcf/excavator.xml")).unwrap()
}

/// The stop's constants for tendon `t` at step `dt`: the inverse weight
/// `A`, the impedance `d` (flat), `dmax`, the time constant after refsafe
/// and the damping ratio.
struct Stop {
    invweight: f64,
    d: f64,
    dmax: f64,
    timeconst: f64,
    ratio: f64,
}

impl Stop {
    fn of(m: &Model, t: usize, dt: f64) -> Stop {
        let [tc, ratio] = m.tendon_solref_limit()[t];
        let [dmin, dmax, ..] = m.tendon_solimp_limit()[t];
        assert_eq!(
            dmin, dmax,
            "the stop's impedance is flat (no width dependence)"
        );
        Stop {
            invweight: m.tendon_invweight0()[t],
            d: dmin,
            dmax,
            timeconst: tc.max(2.0 * dt),
            ratio,
        }
    }

    /// Static overrun [m] under a force `f` [N] pushing into the stop:
    /// MuJoCo's constraint force is `-(J qacc - aref) / R` with
    /// `R = (1 - d)/d A`, `aref = -B v - K d r`, `K = 1/(dmax T zeta)^2`; at
    /// rest the stop holds `f = K d r / R`, so `r = f A (1 - d)/d^2 (dmax T
    /// zeta)^2`.
    fn static_overrun_m(&self, f: f64) -> f64 {
        f.abs() * self.invweight * (1.0 - self.d) / (self.d * self.d)
            * (self.dmax * self.timeconst * self.ratio).powi(2)
    }

    /// Overshoot [m] of a piston arriving at speed `v`: the constraint
    /// residual obeys `r'' + B r' + K d r = 0` (critically damped at zeta
    /// = 1, natural rate `w = sqrt(K d)`), so `r = v t exp(-w t)` peaks at
    /// `v / (e w)`.
    fn impact_overrun_m(&self, v: f64) -> f64 {
        let k = 1.0 / (self.dmax * self.timeconst * self.ratio).powi(2);
        v.abs() / (std::f64::consts::E * (k * self.d).sqrt())
    }
}

/// The static overruns mjcf/README.md documents at the relief pressure
/// [m], per cylinder (boom, arm, bucket) when (extending, retracting).
const DOCUMENTED_STATIC_OVERRUN_M: [[f64; 2]; 3] = [[1e-6, 1e-6], [1e-6, 1e-6], [0.13e-3, 0.08e-3]];

/// The cylinder force the port reliefs allow [Pa]: cracking plus override
/// (the pressure at the relief's rated flow).
fn relief_pressure_pa() -> f64 {
    let pv = imstwin::hydraulics::PortValveParams::default();
    pv.relief_cracking_pa + pv.relief_override_pa
}

fn areas(name: &str) -> (f64, f64) {
    let c = imstwin::scenario::MachineConfig::default()
        .actuator(name)
        .unwrap()
        .cylinder;
    (c.area_a_m2(), c.area_b_m2())
}

/// Joint `j` at its stroke end (`extend`: the extended end), every other
/// joint at home, all at rest, loops closed.
fn at_stop(m: &Model, joints: &[ActuatedJoint], j: usize, extend: bool) -> Data<'static> {
    let mut d = Data::with_private_model(m).unwrap();
    let map = &joints[j].map;
    let (lo, hi) = (map.q_stroke[0], map.q_stroke[1]);
    let q = if extend == map.increasing() { hi } else { lo };
    let pose: Vec<(&str, f64)> = joints
        .iter()
        .enumerate()
        .map(|(k, jt)| (jt.name.as_str(), if k == j { q } else { 0.0 }))
        .collect();
    set_pose(m, &mut d, &pose).unwrap();
    d
}

/// How far tendon `t` is outside its range [m] (0 inside).
fn overrun(m: &Model, d: &Data<'_>, t: usize) -> f64 {
    let [lo, hi] = m.tendon_range()[t];
    let l = d.ten_length()[t];
    (l - hi).max(lo - l).max(0.0)
}

/// Each cylinder at each of its stops, at rest, pushed into it with the
/// relief pressure on the driving area (34 MPa: cap side extending, rod
/// side retracting) while every joint's gravity is held by its cylinder:
/// the stop settles at the static overrun of its soft-constraint law
/// within 5 % and never goes further than 10 % past it.
#[test]
fn every_stop_holds_the_relief_pressure_within_its_static_overrun() {
    let m = model();
    let joints = actuated_joints(&m, "mjcf/excavator.xml").unwrap();
    let dt = m.timestep();
    let p = relief_pressure_pa();
    let mut checks = Vec::new();
    for (j, joint) in joints.iter().enumerate() {
        let t = joint.ids.tendon;
        let stop = Stop::of(&m, t, dt);
        let (aa, ab) = areas(&joint.name);
        for extend in [true, false] {
            let mut d = at_stop(&m, &joints, j, extend);
            let holding: Vec<f64> = joints
                .iter()
                .map(|jt| jt.map.holding_force_n(&d, &jt.ids))
                .collect();
            let push = if extend { p * aa } else { -p * ab };
            let (mut worst, mut last) = (0.0f64, 0.0);
            let steps = (0.5 / dt) as usize;
            for s in 0..steps {
                // The push ramps in over the first 0.1 s from the holding force.
                let ramp = (s as f64 * dt / 0.1).min(1.0);
                for (k, jt) in joints.iter().enumerate() {
                    d.ctrl_mut()[jt.ids.actuator] = if k == j {
                        holding[k] + ramp * (push - holding[k])
                    } else {
                        holding[k]
                    };
                }
                d.step().unwrap();
                last = overrun(&m, &d, t);
                worst = worst.max(last);
            }
            // The stop carries the push less the part gravity takes.
            let expect = stop.static_overrun_m(push - holding[j]);
            println!(
                "{} {}: {:.1} kN into the stop, overrun {:.5} mm (max {:.5} mm), law {:.5} mm",
                joint.cylinder_name(),
                if extend { "extended" } else { "retracted" },
                push / 1e3,
                last * 1e3,
                worst * 1e3,
                expect * 1e3
            );
            let documented = DOCUMENTED_STATIC_OVERRUN_M[j][usize::from(!extend)];
            checks.push((
                joint.cylinder_name(),
                extend,
                last,
                worst,
                expect,
                documented,
            ));
        }
    }
    for (name, extend, last, worst, expect, documented) in checks {
        assert!(
            last <= documented,
            "{name} (extended {extend}): {last} m past its stop, documented {documented} m"
        );
        assert!(
            (last / expect - 1.0).abs() < 0.05,
            "{name} (extended {extend}) settles {last} m past its stop; the law says {expect} m"
        );
        // The pose starts at the stroke end to the cylinder map's
        // interpolation accuracy (under 1 um).
        assert!(
            worst <= 1.1 * expect + 1e-6,
            "{name} (extended {extend}): peak {worst} m, law {expect} m"
        );
    }
}

/// Each cylinder driven into each stop at speed `v` (initial joint
/// velocity, every cylinder holding gravity): the limit engages once the
/// piston is past its stop, at most one step of travel `v dt` in, and the
/// critically damped constraint (`r'' + B r' + K d r = 0`, rate `w`) adds
/// at most `v / (e w)` to it; so the peak overrun is at most
/// `v (dt + 1 / (e w))` plus the static overrun under the holding force.
#[test]
fn a_piston_arriving_at_speed_sinks_in_by_at_most_a_step_and_the_constraints_overshoot() {
    let m = model();
    let joints = actuated_joints(&m, "mjcf/excavator.xml").unwrap();
    let dt = m.timestep();
    let mut worst_ratio = 0.0f64;
    for (j, joint) in joints.iter().enumerate() {
        let t = joint.ids.tendon;
        let stop = Stop::of(&m, t, dt);
        for extend in [true, false] {
            for v in [0.05, 0.13, 0.2, 0.37, 0.5, 0.61] {
                let mut d = at_stop(&m, &joints, j, extend);
                let holding: Vec<f64> = joints
                    .iter()
                    .map(|jt| jt.map.holding_force_n(&d, &jt.ids))
                    .collect();
                // Back off 2 mm and arrive at v (through the chain).
                let q = d.qpos()[joint.ids.qpos];
                let dl = joint.map.piston(q).1;
                let sign = if extend { 1.0 } else { -1.0 };
                let back = q - sign * 0.002 / dl;
                let pose: Vec<(&str, f64)> = joints
                    .iter()
                    .enumerate()
                    .map(|(k, jt)| (jt.name.as_str(), if k == j { back } else { 0.0 }))
                    .collect();
                set_pose(&m, &mut d, &pose).unwrap();
                for (k, wk) in joint.map.chain_weights(&d, joint.ids.dof) {
                    d.qvel_mut()[k] = wk * sign * v / dl;
                }
                d.forward().unwrap();
                let mut worst = 0.0f64;
                for _ in 0..(0.1 / dt) as usize {
                    for (k, jt) in joints.iter().enumerate() {
                        d.ctrl_mut()[jt.ids.actuator] = holding[k];
                    }
                    d.step().unwrap();
                    worst = worst.max(overrun(&m, &d, t));
                }
                let bound = v * dt + stop.impact_overrun_m(v) + stop.static_overrun_m(holding[j]);
                println!(
                    "{} {} at {v} m/s: peak overrun {:.4} mm, bound {:.4} mm",
                    joint.cylinder_name(),
                    if extend { "extended" } else { "retracted" },
                    worst * 1e3,
                    bound * 1e3,
                );
                assert!(
                    worst <= bound,
                    "{} at {v} m/s: {worst} m past the stop, bound {bound} m",
                    joint.name
                );
                worst_ratio = worst_ratio.max(worst / bound);
            }
        }
    }
    println!("largest peak over bound: {worst_ratio:.3}");
}

/// Every cylinder driven open loop into both of its stops at full valve
/// opening on the SYDFEE pump (flow shared between the three), held there
/// against the pump's cut-off, then the other way (the machine without a
/// floor, so the bucket can go where the stroke lets it): each piston stays
/// within the stop's bound for the speed it arrived at, and both ledgers
/// close through the overruns, the chamber volumes following the pistons.
#[test]
fn the_ledgers_close_while_the_cylinders_sit_on_their_stops() {
    let dir = temp_dir("end-stops");
    let mjcf = root().join("mjcf/excavator.xml").display().to_string();
    let ports = |extend_s: f64, retract_s: f64, stop_s: f64| {
        format!(
            "port_a = [{{ kind = \"step\", t_s = {extend_s}, u = 1.0 }}, {{ kind = \"step\", t_s = {retract_s}, u = -1.0 }}, {{ kind = \"step\", t_s = {stop_s}, u = 0.0 }}]\n\
             port_b = [{{ kind = \"step\", t_s = {extend_s}, u = -1.0 }}, {{ kind = \"step\", t_s = {retract_s}, u = 1.0 }}, {{ kind = \"step\", t_s = {stop_s}, u = 0.0 }}]\n"
        )
    };
    let body = format!(
        "description = \"every cylinder into both of its end stops\"\nduration = 14.0\nseed = 1\n\
         [machine]\nmjcf = \"{mjcf}\"\n[sim]\nphysics_dt = 0.001\ncontrol_dt = 0.01\n\
         [controller]\nkind = \"open-loop\"\n\
         [controller.open_loop.boom]\n{}\
         [controller.open_loop.arm]\n{}\
         [controller.open_loop.bucket]\n{}\
         [snapshots]\ntimes = []\n",
        ports(0.2, 6.5, 13.5),
        ports(0.2, 6.5, 13.5),
        ports(0.2, 6.5, 13.5),
    );
    let path = write_scenario(&dir, "stops.toml", &body);
    use imstwin::app::{load_model, load_scenario};
    let loaded = load_scenario(&path, &[], None).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let mut twin = imstwin::sim::Twin::new(
        &model,
        &loaded.scenario,
        "open-loop",
        &path.display().to_string(),
    )
    .unwrap();
    let n = twin.joints().len();
    let dt = twin.physics_dt();
    let p_relief = relief_pressure_pa();
    let mut worst = vec![[0.0f64; 2]; n];
    let mut bound = vec![[0.0f64; 2]; n];
    let mut inside_speed = vec![0.0f64; n];
    let mut peak_p = vec![0.0f64; n];
    while twin.time() < loaded.scenario.duration - 0.5 * dt {
        twin.step().unwrap();
        for j in 0..n {
            let s = twin.sample().joints[j];
            let stroke = twin.cylinder_map(j).stroke_m;
            let stop = Stop::of(twin.data().model(), twin.joints()[j].ids.tendon, dt);
            let (aa, ab) = twin.circuit().areas_m2(j);
            peak_p[j] = peak_p[j].max(s.p_a_pa.max(s.p_b_pa));
            let over = (-s.x_m).max(s.x_m - stroke);
            if over <= 0.0 {
                inside_speed[j] = s.v_m_s.abs();
                continue;
            }
            let end = usize::from(s.x_m < 0.0);
            let area = if end == 0 { aa } else { ab };
            let v = inside_speed[j];
            let b = v * dt + stop.impact_overrun_m(v) + stop.static_overrun_m(p_relief * area);
            worst[j][end] = worst[j][end].max(over);
            bound[j][end] = bound[j][end].max(b);
        }
    }
    let m = twin.metrics("stops", 0.0);
    for (j, joint) in twin.joints().iter().enumerate() {
        println!(
            "{}: overrun extended {:.4} mm (bound {:.4}), retracted {:.4} mm (bound {:.4}), peak pressure {:.2} MPa",
            joint.cylinder_name(),
            worst[j][0] * 1e3,
            bound[j][0] * 1e3,
            worst[j][1] * 1e3,
            bound[j][1] * 1e3,
            peak_p[j] / 1e6
        );
        for end in 0..2 {
            assert!(worst[j][end] > 0.0, "{} reached its stop {end}", joint.name);
            assert!(
                worst[j][end] <= bound[j][end],
                "{}: {} m past stop {end}, bound {} m",
                joint.name,
                worst[j][end],
                bound[j][end]
            );
        }
    }
    println!(
        "hydraulic balance {:.2e}, mechanical balance {:.2e}, coupling {:.2e}, stop work {:.1} J of cylinder work {:.1} J",
        m.energy.balance_error,
        m.mechanical.balance_error,
        m.mechanical.coupling_error,
        m.mechanical.end_stop_work_j,
        m.mechanical.cylinder_work_j
    );
    assert!(
        m.energy.balance_error.abs() < 1e-3,
        "{}",
        m.energy.balance_error
    );
    assert!(
        m.mechanical.balance_error.abs() < 1e-3,
        "{}",
        m.mechanical.balance_error
    );
    assert!(
        m.mechanical.coupling_error.abs() < 1e-3,
        "{}",
        m.mechanical.coupling_error
    );
}
