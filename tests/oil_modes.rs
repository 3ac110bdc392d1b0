//! The closed-valve oil-column modes of the coupled twin against the
//! physical modes of the same machine: frequency and damping ratio of each
//! mode from a free decay (friction off, every valve closed, a small
//! initial velocity), fitted by the matrix-pencil method, against the
//! eigenvalues of the machine linearised at the pose (MuJoCo's mass matrix
//! through the four-bar chain, the oil stiffness `beta A^2 / V` of each
//! chamber, the pin damping, the closed edges' and the piston seal's
//! leakage conductances, gravity's and the moment arm's stiffness).

mod common;
use common::*;
use imstwin::hydraulics::{edge_openings, orifice_flow};
use imstwin::sim::Twin;
use nalgebra::{Complex, DMatrix};

/// Closed valves, no seal friction (viscous included), an ideal supply at
/// 16 MPa (a fixed boundary for the closed meter-in edges' leakage).
const PLANT: [&str; 21] = [
    "machine.boom.valve.leak_fraction=0",
    "machine.arm.valve.leak_fraction=0",
    "machine.bucket.valve.leak_fraction=0",
    "controller.open_loop.boom.port_a=[]",
    "controller.open_loop.boom.port_b=[]",
    "controller.open_loop.arm.port_a=[]",
    "controller.open_loop.arm.port_b=[]",
    "controller.open_loop.bucket.port_a=[]",
    "controller.open_loop.bucket.port_b=[]",
    "snapshots.times=[]",
    "supply.kind=\"constant_pressure\"",
    "supply.pressure_pa=16e6",
    "machine.boom.cylinder.friction.coulomb_n=0",
    "machine.boom.cylinder.friction.coulomb_per_pa=0",
    "machine.boom.cylinder.friction.viscous_n_s_per_m=0",
    "machine.arm.cylinder.friction.coulomb_n=0",
    "machine.arm.cylinder.friction.coulomb_per_pa=0",
    "machine.arm.cylinder.friction.viscous_n_s_per_m=0",
    "machine.bucket.cylinder.friction.coulomb_n=0",
    "machine.bucket.cylinder.friction.coulomb_per_pa=0",
    "machine.bucket.cylinder.friction.viscous_n_s_per_m=0",
];

const SUPPLY_PA: f64 = 16e6;

fn twin_of(set: &[&str]) -> Twin {
    use imstwin::app::{load_model, load_scenario};
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let loaded = load_scenario(&scenario("open-loop-step.toml"), &set, Some("open-loop")).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    Twin::new(
        &model,
        &loaded.scenario,
        "open-loop",
        &loaded.path.display().to_string(),
    )
    .unwrap()
}

/// One mode: damped frequency [Hz] and damping ratio [-].
#[derive(Debug, Clone, Copy)]
struct Mode {
    hz: f64,
    zeta: f64,
}

impl Mode {
    fn of(s: Complex<f64>) -> Mode {
        Mode {
            hz: s.im.abs() / (2.0 * std::f64::consts::PI),
            zeta: -s.re / s.norm(),
        }
    }
}

/// The oscillatory modes of the machine linearised at the twin's initial
/// state (the holding equilibrium), lowest first.
fn physical_modes(twin: &Twin) -> Vec<Mode> {
    let data = twin.data();
    let model = data.model();
    let nv = model.nv();
    let n = twin.joints().len();
    let full = data.full_inertia();
    // Chain weights: column j maps joint j's rate onto every dof.
    let mut t = DMatrix::<f64>::zeros(nv, n);
    for (j, joint) in twin.joints().iter().enumerate() {
        for (k, w) in twin.cylinder_map(j).chain_weights(data, joint.ids.dof) {
            t[(k, j)] = w;
        }
    }
    let m = DMatrix::from_row_slice(nv, nv, &full);
    let m_r = t.transpose() * &m * &t;
    let c_r = t.transpose()
        * DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(model.dof_damping()))
        * &t;
    // Gravity's stiffness: d(reduced bias)/dq by central differences on a
    // scratch copy, each pose closed (set_pose), and the moment arm's
    // F dm/dq at the holding force.
    let q0: Vec<f64> = twin
        .joints()
        .iter()
        .map(|j| data.qpos()[j.ids.qpos])
        .collect();
    let reduced_bias = |q: &[f64]| -> Vec<f64> {
        let mut d = imstwin::mujoco::Data::with_private_model(model).unwrap();
        let pose: Vec<(&str, f64)> = twin
            .joints()
            .iter()
            .zip(q)
            .map(|(j, &v)| (j.name.as_str(), v))
            .collect();
        imstwin::sim::kinematics::set_pose(model, &mut d, &pose).unwrap();
        twin.joints()
            .iter()
            .enumerate()
            .map(|(j, joint)| {
                twin.cylinder_map(j)
                    .reduced_force(&d, joint.ids.dof, d.qfrc_bias())
            })
            .collect()
    };
    let eps = 1e-5;
    let mut k_g = DMatrix::<f64>::zeros(n, n);
    for c in 0..n {
        let mut qp = q0.clone();
        let mut qm = q0.clone();
        qp[c] += eps;
        qm[c] -= eps;
        let (bp, bm) = (reduced_bias(&qp), reduced_bias(&qm));
        for r in 0..n {
            k_g[(r, c)] = (bp[r] - bm[r]) / (2.0 * eps);
        }
    }
    let circuit = twin.circuit();
    let fluid = circuit.fluid();
    let p_t = circuit.tank_pressure_pa();
    let mut moment = vec![0.0; n];
    // State: dq (n), dqd (n), dp_A (n), dp_B (n).
    let ns = 4 * n;
    let mut a = DMatrix::<f64>::zeros(ns, ns);
    let m_inv = m_r.clone().try_inverse().unwrap();
    let mut b_force = DMatrix::<f64>::zeros(n, 2 * n); // joint torque per dp
    for j in 0..n {
        let q = q0[j];
        let (_, dl, d2l) = twin.cylinder_map(j).piston(q);
        moment[j] = dl;
        let st = circuit.actuator_state(j);
        let force = circuit.areas_m2(j).0 * st.p_a_pa - circuit.areas_m2(j).1 * st.p_b_pa;
        k_g[(j, j)] -= force * d2l;
        let (aa, ab) = circuit.areas_m2(j);
        b_force[(j, j)] = dl * aa;
        b_force[(j, n + j)] = -dl * ab;
        let cyl = circuit.cylinder(j);
        let valve = circuit.valve(j);
        let (va, vb) = cyl.volumes_m3(st.position_m);
        let (ka, kb) = (
            fluid.state(st.p_a_pa).beta_pa / va,
            fluid.state(st.p_b_pa).beta_pa / vb,
        );
        // Closed spool: both edges at their leak opening.
        let (a_in, a_out) = edge_openings(0.0, valve.leak_fraction);
        let kv = valve.flow_gain();
        let g = |p: f64| {
            orifice_flow(kv * a_in, SUPPLY_PA - p, valve.transition_pressure_pa).1
                + orifice_flow(kv * a_out, p - p_t, valve.transition_pressure_pa).1
        };
        let c = cyl.leakage_m3_per_s_pa;
        let (ia, ib) = (2 * n + j, 3 * n + j);
        a[(ia, n + j)] = -ka * aa * dl;
        a[(ia, ia)] = -ka * (g(st.p_a_pa) + c);
        a[(ia, ib)] = ka * c;
        a[(ib, n + j)] = kb * ab * dl;
        a[(ib, ib)] = -kb * (g(st.p_b_pa) + c);
        a[(ib, ia)] = kb * c;
    }
    for r in 0..n {
        a[(r, n + r)] = 1.0;
    }
    let acc_q = -&m_inv * &k_g;
    let acc_qd = -&m_inv * &c_r;
    let acc_p = &m_inv * &b_force;
    for r in 0..n {
        for c in 0..n {
            a[(n + r, c)] = acc_q[(r, c)];
            a[(n + r, n + c)] = acc_qd[(r, c)];
        }
        for c in 0..2 * n {
            a[(n + r, 2 * n + c)] = acc_p[(r, c)];
        }
    }
    let mut modes: Vec<Mode> = a
        .complex_eigenvalues()
        .iter()
        .filter(|s| s.im > 1.0)
        .map(|s| Mode::of(*s))
        .collect();
    modes.sort_by(|x, y| x.hz.total_cmp(&y.hz));
    modes
}

/// Discrete poles of the channels `y` (each sampled every `dt`) by the
/// matrix pencil with `order` poles.
fn pencil(y: &[Vec<f64>], order: usize) -> Vec<Complex<f64>> {
    let n = y[0].len();
    let l = n / 3;
    let rows = n - l;
    let mut h = DMatrix::<f64>::zeros(rows * y.len(), l + 1);
    for (c, ch) in y.iter().enumerate() {
        let scale = ch.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
        for r in 0..rows {
            for k in 0..=l {
                h[(c * rows + r, k)] = ch[r + k] / scale;
            }
        }
    }
    let svd = h.svd(false, true);
    let vt = svd.v_t.unwrap();
    // Order singular values (nalgebra sorts them descending).
    let v = vt.rows(0, order).transpose(); // (l+1) x order
    let v1 = v.rows(0, l).into_owned();
    let v2 = v.rows(1, l).into_owned();
    let p = v1.pseudo_inverse(1e-12).unwrap() * v2;
    p.complex_eigenvalues().iter().copied().collect()
}

/// Free decay of the twin after an initial joint velocity `qd0` [rad/s]
/// per joint (through the chain for the four-bar), `t_s` long; the piston
/// positions every `every` steps.
fn decay(set: &[&str], qd0: &[f64], t_s: f64, every: usize) -> (Vec<Vec<f64>>, f64) {
    let mut twin = twin_of(set);
    {
        let weights: Vec<Vec<(usize, f64)>> = (0..twin.joints().len())
            .map(|j| {
                twin.cylinder_map(j)
                    .chain_weights(twin.data(), twin.joints()[j].ids.dof)
            })
            .collect();
        let d = twin.data_mut();
        for (j, w) in weights.iter().enumerate() {
            for &(k, wk) in w {
                d.qvel_mut()[k] += wk * qd0[j];
            }
        }
        d.forward().unwrap();
    }
    let dt = twin.physics_dt();
    let steps = (t_s / dt).round() as usize;
    let n = twin.joints().len();
    let mut y = vec![Vec::with_capacity(steps / every + 1); n];
    for k in 0..steps {
        twin.step().unwrap();
        if k % every == 0 {
            for (yj, s) in y.iter_mut().zip(&twin.sample().joints) {
                yj.push(s.x_m);
            }
        }
    }
    (y, dt * every as f64)
}

fn fitted_modes(y: &[Vec<f64>], dt: f64, order: usize) -> Vec<Mode> {
    let mut m: Vec<Mode> = pencil(y, order)
        .iter()
        .map(|z| z.ln() / dt)
        .filter(|s| s.im > 1.0)
        .map(Mode::of)
        .collect();
    m.sort_by(|x, y| x.hz.total_cmp(&y.hz));
    m
}

/// The oscillatory modes the twin shows at `set` (its coupling and step),
/// each matched to the physical mode nearest in frequency.
fn measured_modes(set: &[&str], phys: &[Mode]) -> Vec<Mode> {
    // Initial joint velocities [rad/s]: a few tens of um of piston motion
    // on every cylinder, so every mode is excited and the oscillation stays
    // linear (pressure swings of a few kPa).
    let (y, dt) = decay(set, &[0.002, 0.002, 0.02], 1.5, 2);
    let fit = fitted_modes(&y, dt, 14);
    phys.iter()
        .map(|p| {
            *fit.iter()
                .min_by(|a, b| (a.hz - p.hz).abs().total_cmp(&(b.hz - p.hz).abs()))
                .unwrap()
        })
        .collect()
}

const NAMES: [&str; 3] = ["boom", "arm", "bucket"];

fn table(label: &str, phys: &[Mode], got: &[Mode]) {
    for ((name, p), g) in NAMES.iter().zip(phys).zip(got) {
        println!(
            "{label} {name}-led mode: {:.4} Hz (physical {:.4} Hz, {:+.3} %), damping ratio {:.5} (physical {:.5}, {:+.5})",
            g.hz,
            p.hz,
            100.0 * (g.hz / p.hz - 1.0),
            g.zeta,
            p.zeta,
            g.zeta - p.zeta
        );
    }
}

/// At the shipped step (1 ms) and coupling, each closed-valve mode of the
/// twin has the machine's frequency within 0.5 % and its damping ratio
/// within 0.002. The staggered coupling steps the oil spring as a
/// leapfrog: no numerical damping and a frequency high by `(w dt)^2 / 24`
/// (0.15 % at 30 Hz). Physical values (friction off, closed edges that do
/// not leak): 5.98 / 10.16 / 30.74 Hz with damping ratios 0.0004 / 0.0011 /
/// 0.0063, all of it the pins' damping (MJCF) and the piston seals'
/// leakage. The valves' closed edges are set not to leak here: with their
/// 3e-4 leak opening the chambers fill from the 16 MPa supply toward the
/// leak balance (some MPa above the holding pressures, in about a second),
/// so there is no equilibrium to have modes about; at the holding state
/// their conductance would add 0.0012 / 0.0007 / 0.0002 of damping.
#[test]
fn closed_valve_modes_have_the_machines_frequency_and_damping() {
    let twin = twin_of(&PLANT);
    let phys = physical_modes(&twin);
    assert_eq!(phys.len(), 3, "{phys:?}");
    let got = measured_modes(&PLANT, &phys);
    table("default (staggered), 1 ms:", &phys, &got);
    within_bounds(&phys, &got);
}

/// The held coupling (chambers displaced at v_n, the hydraulics ahead of
/// MuJoCo) steps the closed-valve oil spring with the same symplectic map
/// as the staggered one (`F_n = -K x_n`): it does not damp these modes
/// either; its first-order error is in the valve flows, which a closed
/// valve does not have (the PID's step convergence shows it).
#[test]
fn the_held_coupling_leaves_the_closed_valve_modes_undamped_too() {
    let twin = twin_of(&PLANT);
    let phys = physical_modes(&twin);
    let mut set = PLANT.to_vec();
    set.push("sim.coupling=\"held\"");
    let got = measured_modes(&set, &phys);
    table("held, 1 ms:", &phys, &got);
    within_bounds(&phys, &got);
}

fn within_bounds(phys: &[Mode], got: &[Mode]) {
    for ((name, p), g) in NAMES.iter().zip(phys).zip(got) {
        assert!(
            (g.hz / p.hz - 1.0).abs() < 0.005,
            "{name}-led mode at {} Hz, physical {} Hz",
            g.hz,
            p.hz
        );
        assert!(
            (g.zeta - p.zeta).abs() < 0.002,
            "{name}-led mode damping ratio {}, physical {}",
            g.zeta,
            p.zeta
        );
    }
}

/// The predicted coupling (`2 v_n - v_n-1`, the hydraulics ahead of MuJoCo)
/// sends the oil spring's force one step early, `-K (x_n + dt v_n)`: per
/// step the discrete map `v' = v - w^2 dt (x + dt v)`, `x' = x + dt v'` has
/// determinant `1 - (w dt)^2`, so every mode decays with an extra damping
/// ratio `w dt / 2` (0.019 at 6 Hz, 0.097 at 31 Hz). The twin shows it to
/// 10 %, and fails the physical bound of the test above.
#[test]
fn the_predicted_coupling_adds_the_damping_its_discrete_map_predicts() {
    let twin = twin_of(&PLANT);
    let dt = twin.physics_dt();
    let phys = physical_modes(&twin);
    let mut set = PLANT.to_vec();
    set.push("sim.coupling=\"predicted\"");
    let got = measured_modes(&set, &phys);
    table("predicted, 1 ms:", &phys, &got);
    for ((name, p), g) in NAMES.iter().zip(&phys).zip(&got) {
        let w = 2.0 * std::f64::consts::PI * p.hz;
        let extra = 0.5 * w * dt;
        println!(
            "{name}: extra damping ratio {:.5}, w dt / 2 = {extra:.5}",
            g.zeta - p.zeta
        );
        assert!(
            ((g.zeta - p.zeta) / extra - 1.0).abs() < 0.1,
            "{name}: extra damping {} against w dt / 2 = {extra}",
            g.zeta - p.zeta
        );
        assert!(g.zeta - p.zeta > 0.002, "{name}");
    }
}
