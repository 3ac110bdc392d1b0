//! Physics tests of the hydraulics against physics: analytic steady states,
//! the hydraulic natural frequency, leakage drift, the cavitation floor, the
//! energy balance, step-size convergence and stiffness at the stroke end.
//! Each prints its measured numbers (`cargo test --release -- --nocapture`).

use imstwin::hydraulics::testrig::Rig;
use imstwin::hydraulics::{
    edge_openings, orifice_flow, ActuatorParams, Circuit, CircuitParams, ConstantPressureParams,
    CylinderParams, EdgeLinearisation, Fluid, FluidParams, ForceOutput, FrictionParams, PumpParams,
    SupplyParams, ValveParams, P_ATM, P_FLOOR, P_VAPOUR,
};

fn constant_supply(pressure_pa: f64, actuator: ActuatorParams) -> CircuitParams {
    CircuitParams {
        supply: SupplyParams::ConstantPressure(ConstantPressureParams { pressure_pa }),
        actuators: vec![actuator],
        ..CircuitParams::default()
    }
}

/// Newton's method with a finite-difference Jacobian on 3 unknowns.
fn newton3(mut x: [f64; 3], scale: [f64; 3], f: impl Fn([f64; 3]) -> [f64; 3]) -> [f64; 3] {
    for _ in 0..100 {
        let r = f(x);
        let mut j = [[0.0; 3]; 3];
        for c in 0..3 {
            let mut xp = x;
            let d = 1e-7 * scale[c];
            xp[c] += d;
            let rp = f(xp);
            for row in 0..3 {
                j[row][c] = (rp[row] - r[row]) / d;
            }
        }
        // Cramer's rule.
        let det = |m: [[f64; 3]; 3]| {
            m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
        };
        let d0 = det(j);
        let mut step = [0.0; 3];
        for c in 0..3 {
            let mut m = j;
            for row in 0..3 {
                m[row][c] = -r[row];
            }
            step[c] = det(m) / d0;
        }
        let mut done = true;
        for c in 0..3 {
            x[c] += step[c];
            done &= step[c].abs() < 1e-12 * scale[c];
        }
        if done {
            break;
        }
    }
    x
}

/// Test 1. Constant load, fixed openings, constant-pressure supply: the steady
/// velocity and both pressures equal the solution of the two orifice
/// equations (with the closed-edge leaks and internal leakage) and the force
/// balance with friction.
#[test]
fn steady_velocity_matches_orifice_and_force_balance() {
    let actuator = ActuatorParams::default();
    let params = constant_supply(20e6, actuator.clone());
    let circuit = Circuit::new(&params).unwrap();
    let (aa, ab) = circuit.areas_m2(0);
    let (u_a, u_b) = (0.3, -0.6);
    let f_ext = -40e3;
    let mut rig = Rig::new(circuit, 2000.0, f_ext, 0.05);
    rig.circuit.set_holding_pressures(0, -f_ext, 1e6);
    rig.circuit.set_command(0, u_a, u_b);
    let dt = 1e-3;
    rig.run_until(1.2, dt, |_| {});
    let x_before = rig.x_m;
    rig.run_until(1.3, dt, |_| {});
    let v_sim = (rig.x_m - x_before) / 0.1;
    let state = rig.circuit.actuator_state(0);

    // Analytic steady state: unknowns (v, p_A, p_B).
    let p_s = 20e6;
    let p_t = params.tank_pressure_pa;
    let valve = &actuator.valve;
    let cyl = &actuator.cylinder;
    let k_v = valve.flow_gain();
    let p_cr = valve.transition_pressure_pa;
    let c = cyl.leakage_m3_per_s_pa;
    // Command -> OBE set point (overlap compensation) -> opening beyond the
    // lap (the spools have settled; the hysteresis play has moved past).
    let open = |u: f64| {
        let s = valve.spool_setpoint(u);
        valve.opening(s) * s.signum()
    };
    let (in_a, out_a) = edge_openings(open(u_a), valve.leak_fraction);
    let (in_b, out_b) = edge_openings(open(u_b), valve.leak_fraction);
    let q = |a: f64, dp: f64| orifice_flow(k_v * a, dp, p_cr).0;
    let residual = |x: [f64; 3]| {
        let [v, pa, pb] = x;
        [
            q(in_a, p_s - pa) - q(out_a, pa - p_t) - c * (pa - pb) - aa * v,
            q(in_b, p_s - pb) - q(out_b, pb - p_t) + c * (pa - pb) + ab * v,
            aa * pa - ab * pb - cyl.friction.force(v, pa, pb) + f_ext,
        ]
    };
    let [v_an, pa_an, pb_an] = newton3([0.2, 6e6, 1.5e6], [0.1, 1e6, 1e6], residual);
    let err_v = v_sim / v_an - 1.0;
    let err_pa = state.p_a_pa / pa_an - 1.0;
    let err_pb = state.p_b_pa / pb_an - 1.0;
    println!(
        "steady: v sim {v_sim:.6} m/s vs analytic {v_an:.6} ({:.2e}); p_A {:.4} vs {:.4} MPa ({:.2e}); p_B {:.4} vs {:.4} MPa ({:.2e})",
        err_v,
        state.p_a_pa / 1e6,
        pa_an / 1e6,
        err_pa,
        state.p_b_pa / 1e6,
        pb_an / 1e6,
        err_pb
    );
    assert!(v_an > 0.05, "scenario must move: {v_an}");
    assert!(err_v.abs() < 0.02);
    assert!(err_pa.abs() < 0.02);
    assert!(err_pb.abs() < 0.02);
}

/// Measures the mean period from downward zero crossings of `signal`
/// sampled at `dt`; returns (period, number of periods).
fn mean_period(signal: &[f64], dt: f64) -> (f64, usize) {
    let mut crossings = Vec::new();
    for k in 1..signal.len() {
        if signal[k - 1] > 0.0 && signal[k] <= 0.0 {
            let frac = signal[k - 1] / (signal[k - 1] - signal[k]);
            crossings.push((k - 1) as f64 * dt + frac * dt);
        }
    }
    let n = crossings.len() - 1;
    ((crossings[n] - crossings[0]) / n as f64, n)
}

fn closed_valve_oscillator(force_output: ForceOutput) -> (Rig, f64) {
    let actuator = ActuatorParams {
        cylinder: CylinderParams {
            friction: FrictionParams {
                viscous_n_s_per_m: 0.0,
                coulomb_n: 0.0,
                coulomb_per_pa: 0.0,
                ..FrictionParams::default()
            },
            ..CylinderParams::default()
        },
        ..ActuatorParams::default()
    };
    let mut params = constant_supply(20e6, actuator);
    params.fluid = FluidParams {
        air_fraction: 0.0,
        ..FluidParams::default()
    };
    params.force_output = force_output;
    let circuit = Circuit::new(&params).unwrap();
    let m = 5000.0;
    let f_ext = -50e3;
    let x0 = 0.4;
    let mut rig = Rig::new(circuit, m, f_ext, x0);
    rig.circuit.set_holding_pressures(0, -f_ext, 5e6);
    rig.v_m_s = 0.01;
    // Analytic w_h at the mean position.
    let beta = params.fluid.liquid_bulk_modulus_pa();
    let (aa, ab) = rig.circuit.areas_m2(0);
    let (va, vb) = params.actuators[0].cylinder.volumes_m3(x0);
    let w = (beta * (aa * aa / va + ab * ab / vb) / m).sqrt();
    (rig, w)
}

/// Test 2. Closed valves, loaded mass: the oscillation frequency equals
/// sqrt(beta (A_A^2/V_A + A_B^2/V_B) / m) / (2 pi).
#[test]
fn closed_valve_frequency_matches_hydraulic_stiffness() {
    let (mut rig, w) = closed_valve_oscillator(ForceOutput::End);
    let dt = 1e-3;
    let mut v = Vec::new();
    rig.run_until(1.0, dt, |r| v.push(r.v_m_s));
    let (period, n) = mean_period(&v, dt);
    let f_sim = 1.0 / period;
    let f_an = w / (2.0 * std::f64::consts::PI);
    let err = f_sim / f_an - 1.0;
    // Amplitude over the run (no damping but leakage: should stay ~1).
    let first = v[..100].iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    let last = v[v.len() - 100..]
        .iter()
        .fold(0.0_f64, |m, x| m.max(x.abs()));
    println!(
        "frequency: sim {f_sim:.4} Hz over {n} periods vs analytic {f_an:.4} Hz (err {err:.2e}); amplitude ratio last/first {:.4}",
        last / first
    );
    assert!(n >= 8);
    assert!(err.abs() < 0.05);
    assert!(
        (last / first - 1.0).abs() < 0.05,
        "end-force coupling must not pump energy"
    );

    // The same with the time-mean force: it lags the end force by
    // h (n_sub - 1)/(2 n_sub) and pumps energy in (see ForceOutput): the
    // amplitude grows by exp(pi w h (n_sub - 1)/(2 n_sub)) per period,
    // exp(pi w h / 4) with the two sub-steps of 1 ms.
    let (mut rig, _) = closed_valve_oscillator(ForceOutput::Mean);
    let mut v = Vec::new();
    rig.run_until(1.0, dt, |r| v.push(r.v_m_s));
    let first_m = v[..100].iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    let last_m = v[v.len() - 100..]
        .iter()
        .fold(0.0_f64, |m, x| m.max(x.abs()));
    let growth = last_m / first_m;
    // The windows are 0.9 s apart.
    let predicted = (std::f64::consts::PI * w * dt / 4.0 * f_sim * 0.9).exp();
    println!(
        "frequency (time-mean force): amplitude ratio last/first {growth:.4}, predicted {predicted:.4}"
    );
    assert!(growth > 1.2, "the mean force must pump energy in: {growth}");
    assert!(
        (growth.ln() / predicted.ln() - 1.0).abs() < 0.3,
        "growth {growth} vs predicted {predicted}"
    );
}

/// Test 3. Closed valves hold the load: the drift velocity equals what the
/// closed-edge and internal leakage predict at the present pressures, with
/// the piston quasi-static (`A_A p_A' = A_B p_B'`):
/// `v = (A_A k_A q_A - A_B k_B q_B) / (A_A^2 k_A + A_B^2 k_B)`, `k = beta/V`.
#[test]
fn closed_valves_drift_at_the_leakage_rate() {
    // Without seal stiction: with it the seal holds the slow drift
    // (tests/rig_plant.rs covers stiction).
    let mut actuator = ActuatorParams::default();
    actuator.cylinder.friction.coulomb_n = 0.0;
    actuator.cylinder.friction.coulomb_per_pa = 0.0;
    let params = constant_supply(20e6, actuator.clone());
    let circuit = Circuit::new(&params).unwrap();
    let fluid = Fluid::new(&params.fluid);
    let (aa, ab) = circuit.areas_m2(0);
    let f_ext = -60e3;
    let mut rig = Rig::new(circuit, 3000.0, f_ext, 0.4);
    rig.circuit.set_holding_pressures(0, -f_ext, 1e6);
    let dt = 1e-3;
    rig.run_until(1.0, dt, |_| {});

    let valve = &actuator.valve;
    let cyl = &actuator.cylinder;
    let (p_s, p_t) = (20e6, params.tank_pressure_pa);
    let k_leak = valve.flow_gain() * valve.leak_fraction;
    let q = |dp: f64| orifice_flow(k_leak, dp, valve.transition_pressure_pa).0;
    let predict = |r: &Rig| {
        let s = r.circuit.actuator_state(0);
        let (pa, pb) = (s.p_a_pa, s.p_b_pa);
        let leak = cyl.leakage_m3_per_s_pa * (pa - pb);
        let qa = q(p_s - pa) - q(pa - p_t) - leak;
        let qb = q(p_s - pb) - q(pb - p_t) + leak;
        let (va, vb) = cyl.volumes_m3(r.x_m);
        let ka = fluid.bulk_modulus(pa) / va;
        let kb = fluid.bulk_modulus(pb) / vb;
        (aa * ka * qa - ab * kb * qb) / (aa * aa * ka + ab * ab * kb)
    };
    let x0 = rig.x_m;
    let t0 = rig.t_s;
    let mut predicted = Vec::new();
    rig.run_until(5.0, dt, |r| predicted.push(predict(r)));
    let v_sim = (rig.x_m - x0) / (rig.t_s - t0);
    let v_pred = predicted.iter().sum::<f64>() / predicted.len() as f64;
    let err = v_sim / v_pred - 1.0;
    let s = rig.circuit.actuator_state(0);
    println!(
        "drift: sim {:.4e} m/s vs leakage prediction {:.4e} m/s (err {err:.2e}); p_A {:.3} MPa, p_B {:.3} MPa at the end",
        v_sim,
        v_pred,
        s.p_a_pa / 1e6,
        s.p_b_pa / 1e6
    );
    assert!(v_pred.abs() > 1e-6, "prediction should not vanish");
    assert!(v_sim.abs() < 1e-3, "drift must be tiny");
    assert!(err.abs() < 0.10);
}

/// Test 4. Cavitation: pull the mass outward hard with chamber A closed (and,
/// second case, open to tank): A goes to the vapour floor, never below,
/// stays finite, and pulls with at most (P_ATM - P_VAPOUR) A_A.
#[test]
fn cavitating_chamber_does_not_pull_beyond_vacuum() {
    for u_a in [0.0, -1.0] {
        let params = constant_supply(20e6, ActuatorParams::default());
        let circuit = Circuit::new(&params).unwrap();
        let (aa, _) = circuit.areas_m2(0);
        let mut rig = Rig::new(circuit, 1000.0, 100e3, 0.1);
        rig.circuit.set_command(0, u_a, -1.0);
        let mut min_abs = f64::INFINITY;
        let mut all_finite = true;
        rig.run_until(0.3, 1e-3, |r| {
            let s = r.circuit.actuator_state(0);
            for p in [s.p_a_pa, s.p_b_pa] {
                min_abs = min_abs.min(p + P_ATM);
                all_finite &= p.is_finite();
            }
            all_finite &= s.force_n.is_finite() && r.v_m_s.is_finite();
        });
        let s = rig.circuit.actuator_state(0);
        let pull = aa * s.p_a_pa;
        let ledger = rig.circuit.energy_ledger();
        println!(
            "cavitation (u_A = {u_a}): v {:.3} m/s, p_A {:.1} kPa gauge, min abs {:.1} Pa, A-side force {:.1} N vs -P_ATM A_A = {:.1} N, cavitation loss {:.1} J, balance {:.2e}",
            rig.v_m_s,
            s.p_a_pa / 1e3,
            min_abs,
            pull,
            -P_ATM * aa,
            ledger.cavitation_j,
            ledger.balance_error
        );
        assert!(all_finite);
        assert!(min_abs >= P_VAPOUR * (1.0 - 1e-12));
        assert!(s.p_a_pa < P_FLOOR + 5e3, "chamber A should be empty");
        assert!((pull / (-P_ATM * aa) - 1.0).abs() < 0.03);
        assert!(rig.v_m_s > 0.5, "the mass must be moving out");
        assert!(ledger.cavitation_j > 0.0);
        assert!(ledger.balance_error.abs() < 0.01);
    }
}

/// The valve-step scenario on the pump supply used by tests 5 and 6:
/// lift a 20 kN load into the end stop (the relief opens while stalled,
/// and the supply spikes when the valves close), close, lower about 0.17 m,
/// close and ring out. Relief cracking is lowered to 25 MPa (below the
/// 28 MPa cut-off) so that it certainly opens.
fn pump_scenario(dt: f64) -> Rig {
    let params = CircuitParams {
        supply: SupplyParams::Pump(PumpParams {
            relief_cracking_pa: 25e6,
            ..PumpParams::default()
        }),
        actuators: vec![ActuatorParams::default()],
        ..CircuitParams::default()
    };
    let circuit = Circuit::new(&params).unwrap();
    let f_ext = -20e3;
    let mut rig = Rig::new(circuit, 2000.0, f_ext, 0.5);
    rig.circuit.set_holding_pressures(0, -f_ext, 1e6);
    // The piston reaches its end stop at ~1.9 s (0.19 m/s at the 2 MPa
    // margin); the stall lasts 0.7 s so that the pump climbs to its cut-off
    // and the relief (25 MPa) opens.
    rig.run_until(4.2, dt, |r| {
        let t = r.t_s + 1e-9;
        let (ua, ub) = if t < 0.05 {
            (0.0, 0.0)
        } else if t < 2.6 {
            (0.6, -0.8)
        } else if t < 2.9 {
            (0.0, 0.0)
        } else if t < 3.6 {
            (-0.7, 0.5)
        } else {
            (0.0, 0.0)
        };
        r.circuit.set_command(0, ua, ub);
    });
    rig
}

/// The load-sensing pump in steady extension: supply pressure = fed
/// chamber + margin (flow matching leaves no droop) and pump flow = the
/// meter-in flows it feeds plus its own leakage, well below Q_max.
#[test]
fn pump_holds_load_sensing_margin_in_steady_motion() {
    let pump = PumpParams::default();
    let params = CircuitParams {
        supply: SupplyParams::Pump(pump.clone()),
        actuators: vec![ActuatorParams::default()],
        ..CircuitParams::default()
    };
    let circuit = Circuit::new(&params).unwrap();
    let f_ext = -20e3;
    let mut rig = Rig::new(circuit, 2000.0, f_ext, 0.3);
    rig.circuit.set_holding_pressures(0, -f_ext, 1e6);
    rig.circuit.set_command(0, 0.6, -0.8);
    rig.run_until(1.0, 1e-3, |_| {});
    let s = rig.circuit.actuator_state(0);
    let sup = rig.circuit.supply_state();
    let margin = sup.pressure_pa - s.p_a_pa;
    // Net valve flow into A (meter-in minus its closed-edge leak) plus
    // the pump's own leakage; B's meter-in leak is the small remainder.
    let demand = s.flow_a_m3_s + pump.leakage_m3_per_s_pa * sup.pressure_pa;
    println!(
        "pump: p_s {:.3} MPa, p_A {:.3} MPa, margin {:.3} MPa (set {:.1}); pump flow {:.2} L/min vs chamber A flow + pump leakage {:.2} L/min; v {:.4} m/s",
        sup.pressure_pa / 1e6,
        s.p_a_pa / 1e6,
        margin / 1e6,
        pump.margin_pa / 1e6,
        sup.pump_flow_m3_s * 6e4,
        demand * 6e4,
        rig.v_m_s
    );
    assert!((margin - pump.margin_pa).abs() < 0.05e6);
    assert!((sup.pump_flow_m3_s / demand - 1.0).abs() < 0.02);
    assert!(sup.pump_flow_m3_s < pump.max_flow_m3_s());
    assert!(sup.relief_flow_m3_s == 0.0);
}

/// Test 5. Energy ledger closes on a run with valve steps and the pump supply,
/// relief opening at the end stop.
#[test]
fn energy_ledger_closes_with_pump_and_relief() {
    let rig = pump_scenario(1e-3);
    let l = rig.circuit.energy_ledger();
    println!("ledger: {l:#?}");
    let without_transport = (l.pump_j
        - (l.useful_work_j
            + l.throttle_j
            + l.relief_j
            + l.leakage_j
            + l.stored_change_j
            + l.cavitation_j))
        / l.pump_j;
    println!(
        "balance error {:.3e} (without the compression-transport term it would be {:.3e}); final x {:.4} m",
        l.balance_error, without_transport, rig.x_m
    );
    assert!(l.relief_j > 0.01 * l.pump_j, "relief should open");
    assert!(l.useful_work_j.abs() > 0.0 && l.throttle_j > 0.0);
    assert!(l.balance_error.abs() < 0.01);
}

/// Test 6. Convergence: quartering the step changes the final position, pump
/// energy and work by < 1 %.
#[test]
fn quartering_the_step_changes_results_little() {
    let a = pump_scenario(1e-3);
    let b = pump_scenario(2.5e-4);
    let (la, lb) = (a.circuit.energy_ledger(), b.circuit.energy_ledger());
    let rel = |x: f64, y: f64| (x - y).abs() / y.abs();
    let dx = rel(a.x_m, b.x_m);
    let dpump = rel(la.pump_j, lb.pump_j);
    let dwork = rel(la.useful_work_j, lb.useful_work_j);
    println!(
        "convergence 1 ms vs 0.25 ms: x {:.5} vs {:.5} m ({dx:.2e}), pump {:.1} vs {:.1} J ({dpump:.2e}), work {:.1} vs {:.1} J ({dwork:.2e}); balance {:.2e} / {:.2e}",
        a.x_m, b.x_m, la.pump_j, lb.pump_j, la.useful_work_j, lb.useful_work_j, la.balance_error, lb.balance_error
    );
    assert!(dx < 0.01 && dpump < 0.01 && dwork < 0.01);
}

/// Test 7. Stiffness at the stroke end: chamber B at its 0.05 L dead volume,
/// meter-in fully open, one 2 ms step per advance. The implicit update stays
/// bounded and converges to the analytic pressure; explicit Euler on the
/// same equation, started 1 kPa from that pressure, explodes since
/// h = 2 ms >> 2 / pole.
fn stiff_end_of_stroke(lin: EdgeLinearisation) -> (f64, f64, f64) {
    let actuator = ActuatorParams {
        cylinder: CylinderParams {
            dead_volume_b_m3: 5e-5,
            ..CylinderParams::default()
        },
        ..ActuatorParams::default()
    };
    let mut params = constant_supply(20e6, actuator.clone());
    params.max_substep_s = 2e-3;
    params.edge_linearisation = lin;
    let mut circuit = Circuit::new(&params).unwrap();
    let stroke = actuator.cylinder.stroke_m;
    circuit.set_position(0, stroke);
    circuit.set_spools(0, 0.0, 1.0);
    circuit.set_command(0, 0.0, 1.0);
    let h = 2e-3;
    let mut forces = [0.0];
    let mut max_p: f64 = 0.0;
    let mut history = Vec::new();
    for _ in 0..100 {
        circuit.advance(h, &[stroke], &[0.0], &mut forces);
        let s = circuit.actuator_state(0);
        assert!(s.p_b_pa.is_finite() && s.p_b_pa >= P_FLOOR);
        max_p = max_p.max(s.p_b_pa);
        history.push(s.p_b_pa);
    }
    let s = circuit.actuator_state(0);

    // Analytic steady state of chamber B at the present p_A.
    let valve = &actuator.valve;
    let cyl = &actuator.cylinder;
    let (p_s, p_t) = (20e6, params.tank_pressure_pa);
    let k_v = valve.flow_gain();
    let p_cr = valve.transition_pressure_pa;
    let c = cyl.leakage_m3_per_s_pa;
    let (a_in, a_out) = edge_openings(1.0, valve.leak_fraction);
    let net = |pb: f64| {
        orifice_flow(k_v * a_in, p_s - pb, p_cr).0 - orifice_flow(k_v * a_out, pb - p_t, p_cr).0
            + c * (s.p_a_pa - pb)
    };
    let (mut lo, mut hi) = (p_t, p_s);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if net(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let pb_an = 0.5 * (lo + hi);

    // The pole at that pressure, and explicit Euler on the same ODE.
    let fluid = Fluid::new(&params.fluid);
    let vb = cyl.dead_volume_b_m3;
    let kc = orifice_flow(k_v * a_in, p_s - pb_an, p_cr).1
        + orifice_flow(k_v * a_out, pb_an - p_t, p_cr).1
        + c;
    let pole = fluid.bulk_modulus(pb_an) * kc / vb;
    let mut p_explicit = pb_an - 1e3;
    let mut explicit_steps = 0;
    while explicit_steps < 20 && (p_explicit - pb_an).abs() < 1e9 {
        p_explicit += h * fluid.bulk_modulus(p_explicit) / vb * net(p_explicit);
        explicit_steps += 1;
    }
    println!(
        "stiff end of stroke ({lin:?}): p_B {:.6} MPa vs analytic {:.6} MPa (diff {:.1} Pa), max {:.4} MPa; pole {:.3e} 1/s, h*pole = {:.0} (explicit Euler needs h < {:.2e} s); explicit Euler from 1 kPa off: |error| {:.2e} Pa after {explicit_steps} steps",
        s.p_b_pa / 1e6,
        pb_an / 1e6,
        s.p_b_pa - pb_an,
        max_p / 1e6,
        pole,
        h * pole,
        2.0 / pole,
        (p_explicit - pb_an).abs()
    );
    assert!(h * pole > 2.0, "the test must be in the stiff regime");
    assert!(
        p_explicit.is_nan() || (p_explicit - pb_an).abs() >= 1e6,
        "explicit Euler should have diverged"
    );
    (max_p, s.p_b_pa - pb_an, history[10] - pb_an)
}

#[test]
fn stiff_end_of_stroke_is_stable_at_2ms() {
    let p_s = 20e6;
    let (max_p, err_end, err_10) = stiff_end_of_stroke(EdgeLinearisation::Chord);
    assert!(max_p <= p_s, "implicit update overshoots the supply");
    assert!(err_end.abs() < 1e3);
    // Converged early, not just at the end: after 10 steps (20 ms).
    assert!(err_10.abs() < 1e4);
    // The tangent Jacobian is bounded and converges too (it overshoots on
    // the first, far-from-equilibrium step; printed above).
    let (max_p, err_end, _) = stiff_end_of_stroke(EdgeLinearisation::Tangent);
    assert!(max_p < 1.5 * p_s);
    assert!(err_end.abs() < 1e3);
}

/// Valve- and config-level checks: TOML parsing with defaults, unknown
/// keys, key paths in validation errors, holding pressures.
#[test]
fn config_parses_validates_and_holds() {
    let text = r#"
        tank_pressure_pa = 3e5
        [supply]
        kind = "pump"
        margin_pa = 1.5e6
        [[actuators]]
        name = "boom"
        [actuators.cylinder]
        bore_m = 0.12
        [actuators.cylinder.friction]
        coulomb_n = 500.0
        [[actuators]]
        name = "arm"
    "#;
    let params: CircuitParams = toml::from_str(text).unwrap();
    assert_eq!(params.actuators.len(), 2);
    assert_eq!(params.actuators[0].cylinder.bore_m, 0.12);
    assert_eq!(params.actuators[0].cylinder.rod_m, 0.06);
    assert_eq!(params.actuators[0].cylinder.friction.coulomb_n, 500.0);
    match &params.supply {
        SupplyParams::Pump(p) => {
            assert_eq!(p.margin_pa, 1.5e6);
            assert_eq!(p.setpoint_pa, None);
        }
        other => panic!("wrong supply {other:?}"),
    }
    params.validate().unwrap();

    let constant: CircuitParams = toml::from_str(
        "[supply]\nkind = \"constant_pressure\"\npressure_pa = 1.5e7\n[[actuators]]\n",
    )
    .unwrap();
    assert_eq!(
        constant.supply,
        SupplyParams::ConstantPressure(ConstantPressureParams { pressure_pa: 1.5e7 })
    );

    for bad in [
        "[[actuators]]\n[actuators.cylinder]\nbore_mm = 1.0\n",
        "[supply]\nkind = \"pump\"\nmargin = 1.0\n[[actuators]]\n",
        "[supply]\nkind = \"turbine\"\n[[actuators]]\n",
    ] {
        assert!(
            toml::from_str::<CircuitParams>(bad).is_err(),
            "accepted: {bad}"
        );
    }

    let mut params = params;
    params.actuators[1].cylinder.rod_m = 0.2;
    let err = params.validate().unwrap_err();
    assert_eq!(err.key(), "actuators[1].cylinder.rod_m");
    println!("validation message: {err}");
    params.actuators[1].cylinder.rod_m = 0.06;
    params.actuators[0].valve = ValveParams {
        leak_fraction: 1.5,
        ..ValveParams::default()
    };
    assert_eq!(
        params.validate().unwrap_err().key(),
        "actuators[0].valve.leak_fraction"
    );
    let empty = CircuitParams::default();
    assert_eq!(empty.validate().unwrap_err().key(), "actuators");

    // Holding pressures reproduce the force, both signs.
    let mut circuit = Circuit::new(&constant).unwrap();
    let (aa, ab) = circuit.areas_m2(0);
    for f in [50e3, -30e3] {
        let (pa, pb) = circuit.set_holding_pressures(0, f, 1e6);
        assert!((aa * pa - ab * pb - f).abs() < 1e-6);
        assert_eq!(pa.min(pb), 1e6);
        let s = circuit.actuator_state(0);
        assert!((s.force_n - f).abs() < 1e-6);
    }
}

/// Past an end stop the chamber follows the piston: a closed cylinder
/// driven 0.2 mm beyond its extended stop (the stop yielding, as the
/// MJCF's does under load) keeps compressing its rod chamber, to the closed
/// chamber's `p = p_0 + beta ln(V_0 / V)` over the whole 0.4 mm of travel
/// (a chamber clamped at the stroke would stop at half of that rise), and
/// the ledger's piston work is the stored energy the chambers gained.
#[test]
fn past_a_stop_the_chamber_follows_the_piston() {
    let actuator = ActuatorParams {
        cylinder: CylinderParams {
            leakage_m3_per_s_pa: 0.0,
            friction: FrictionParams {
                viscous_n_s_per_m: 0.0,
                coulomb_n: 0.0,
                coulomb_per_pa: 0.0,
                ..FrictionParams::default()
            },
            ..CylinderParams::default()
        },
        valve: ValveParams {
            leak_fraction: 0.0,
            ..ValveParams::default()
        },
        ..ActuatorParams::default()
    };
    let mut params = constant_supply(20e6, actuator);
    params.fluid = FluidParams {
        air_fraction: 0.0,
        ..FluidParams::default()
    };
    let beta = params.fluid.liquid_bulk_modulus_pa();
    let cyl = params.actuators[0].cylinder.clone();
    let mut c = Circuit::new(&params).unwrap();
    let (x0, x1) = (cyl.stroke_m - 0.2e-3, cyl.stroke_m + 0.2e-3);
    c.set_position(0, x0);
    c.set_pressures(0, 10e6, 10e6);
    let (dt, steps) = (1e-3, 40);
    let v = (x1 - x0) / (dt * steps as f64);
    let mut f = [0.0];
    for k in 0..steps {
        c.advance(dt, &[x0 + v * dt * k as f64], &[v], &mut f);
    }
    let st = c.actuator_state(0);
    let (va0, vb0) = cyl.volumes_m3(x0);
    let (va1, vb1) = cyl.volumes_m3(x1);
    let pb = 10e6 + beta * (vb0 / vb1).ln();
    let pa = 10e6 + beta * (va0 / va1).ln();
    let clamped = 10e6 + beta * (vb0 / cyl.volumes_m3(cyl.stroke_m).1).ln();
    let e = c.energy_ledger();
    println!(
        "rod chamber {:.4} MPa (closed-chamber law {:.4}, clamped at the stroke {:.4}); cap {:.4} MPa ({:.4}); piston work {:.4} J, stored change {:.4} J, balance {:.1e}",
        st.p_b_pa / 1e6,
        pb / 1e6,
        clamped / 1e6,
        st.p_a_pa / 1e6,
        pa / 1e6,
        e.useful_work_j,
        e.stored_change_j,
        e.balance_error
    );
    assert!(
        (st.p_b_pa - pb).abs() < 1e-3 * (pb - 10e6),
        "rod chamber {} Pa, law {pb} Pa",
        st.p_b_pa
    );
    assert!(
        (st.p_a_pa - pa).abs() < 1e-3 * (10e6 - pa),
        "cap chamber {} Pa, law {pa} Pa",
        st.p_a_pa
    );
    assert!(
        (e.useful_work_j + e.stored_change_j - e.transport_j).abs()
            < 1e-3 * e.stored_change_j.abs(),
        "work {} J against stored change {} J",
        e.useful_work_j,
        e.stored_change_j
    );
}
