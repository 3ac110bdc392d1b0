//! The rig-faithful plant (issue 11): SYDFEE pump in closed loop with its
//! supervisory layer, 4WREE small-signal behaviour, port relief and make-up
//! valves, LuGre seal friction. Physics against physics: every bound is
//! derived in the test from an analytic steady state or a data-sheet figure
//! (docs/hydraulics.md names the sources).

use imstwin::hydraulics::testrig::Rig;
use imstwin::hydraulics::{
    orifice_flow, ActuatorParams, Circuit, CircuitParams, ConstantPressureParams, CylinderParams,
    FluidParams, FrictionParams, PumpParams, SupplyParams, ValveParams,
};

const LPM: f64 = 60_000.0;

fn pump_circuit(n: usize) -> CircuitParams {
    CircuitParams {
        supply: SupplyParams::Pump(PumpParams::default()),
        actuators: vec![ActuatorParams::default(); n],
        ..CircuitParams::default()
    }
}

fn constant_circuit(p: f64, actuator: ActuatorParams) -> CircuitParams {
    CircuitParams {
        supply: SupplyParams::ConstantPressure(ConstantPressureParams { pressure_pa: p }),
        actuators: vec![actuator],
        ..CircuitParams::default()
    }
}

/// Stand-by: after a lift the valves close; the spools overshoot through
/// zero as they close (2nd order, zeta 0.7), yet no port is fed by its
/// command, so the pump returns to its stand-by pressure (old model: it kept
/// the 9.7 MPa of a chamber the overshooting spool "fed").
#[test]
fn pump_returns_to_standby_with_all_valves_closed() {
    let pump = PumpParams::default();
    let circuit = Circuit::new(&pump_circuit(1)).unwrap();
    // A load whose holding pressure (1.3 MPa) is below the stand-by: a
    // higher one leaks back into the supply line through the closed
    // meter-in edge (the 4WREE has no load-holding check) and holds p_s
    // where that back-leak equals the pump's own leakage.
    let f_ext = -10e3;
    let mut rig = Rig::new(circuit, 3000.0, f_ext, 0.3);
    rig.circuit.set_holding_pressures(0, -f_ext, 0.5e6);
    let mut p_lift: f64 = 0.0;
    let mut min_spool: f64 = 0.0;
    rig.run_until(2.0, 1e-3, |r| {
        let moving = r.t_s < 0.5;
        let u = if moving { (0.6, -0.8) } else { (0.0, 0.0) };
        r.circuit.set_command(0, u.0, u.1);
        if moving {
            p_lift = p_lift.max(r.circuit.supply_state().pressure_pa);
        } else {
            min_spool = min_spool.min(r.circuit.actuator_state(0).spool_a);
        }
    });
    let s = rig.circuit.supply_state();
    let p_a = rig.circuit.actuator_state(0).p_a_pa;
    println!(
        "stand-by: lift at {:.2} MPa, after closing p_s {:.4} MPa (stand-by {:.2}), chamber A {:.2} MPa, spool A undershoot {min_spool:.4}, swivel {:.4}",
        p_lift / 1e6,
        s.pressure_pa / 1e6,
        pump.standby_pa / 1e6,
        p_a / 1e6,
        s.swivel
    );
    assert!(
        p_lift > p_a + 0.5 * pump.margin_pa,
        "the lift must have been load-sensed"
    );
    assert!(
        (s.pressure_pa - pump.standby_pa).abs() < 0.02 * pump.standby_pa,
        "p_s {} vs stand-by {}",
        s.pressure_pa,
        pump.standby_pa
    );
    // At stand-by the pump delivers only its own leakage plus the closed
    // edges' leak: far below 1 % of Q_max.
    assert!(s.pump_flow_m3_s < 0.01 * pump.max_flow_m3_s());
    assert_eq!(s.target_pa, pump.standby_pa);
}

/// Pressure cut-off: a cylinder driven into its end stop with the meter-in
/// edge wide open asks for load + margin above the cut-off; the pump holds
/// the cut-off (28 MPa, A10VSO nominal pressure) with the relief (30 MPa)
/// and the port relief (32 MPa) shut, delivering only the leakage.
#[test]
fn pump_holds_the_pressure_cut_off_at_dead_head() {
    let pump = PumpParams::default();
    let circuit = Circuit::new(&pump_circuit(1)).unwrap();
    let mut rig = Rig::new(circuit, 2000.0, 0.0, 0.78);
    rig.circuit.set_holding_pressures(0, 0.0, 1e6);
    rig.run_until(3.0, 1e-3, |r| r.circuit.set_command(0, 1.0, -1.0));
    let s = rig.circuit.supply_state();
    let st = rig.circuit.actuator_state(0);
    let l = rig.circuit.energy_ledger();
    println!(
        "cut-off: p_s {:.4} MPa, p_A {:.4} MPa, target {:.2} MPa, pump flow {:.3} L/min, relief {:.3e}, port relief {:?}",
        s.pressure_pa / 1e6,
        st.p_a_pa / 1e6,
        s.target_pa / 1e6,
        s.pump_flow_m3_s * LPM,
        s.relief_flow_m3_s,
        st.port_relief_m3_s
    );
    assert!(rig.x_m > 0.799, "the piston must sit in its end stop");
    assert_eq!(s.target_pa, pump.max_pressure_pa);
    assert!((s.pressure_pa - pump.max_pressure_pa).abs() < 0.05e6);
    assert!(s.relief_flow_m3_s.abs() < 1e-9);
    assert_eq!(st.port_relief_m3_s, [0.0, 0.0]);
    // Delivered flow = pump leakage + the open meter-in's flow into the
    // stalled chamber (zero) + closed-edge leaks: ~ c_l p_s.
    let leak = pump.leakage_m3_per_s_pa * pump.max_pressure_pa;
    assert!(s.pump_flow_m3_s < 3.0 * leak, "{}", s.pump_flow_m3_s);
    assert!(l.balance_error.abs() < 1e-3, "{}", l.balance_error);
}

/// Two cylinders on one pump move a light load; their meter-in demands add
/// up to more than Q_max. Documented rule: every meter-in opening is scaled
/// by k = (Q_max - c_l p_s) / sum Q_dem; each actuator then gets k Q_dem,i
/// and the shares add up to what the pump gives. Two masses, semi-implicit
/// Euler as in the rig.
#[test]
fn saturated_pump_shares_flow_in_proportion_to_demand() {
    let pump = PumpParams::default();
    let params = pump_circuit(2);
    let valve = ValveParams::default();
    let mut c = Circuit::new(&params).unwrap();
    let (m, f_ext) = (2000.0, [-10e3, -20e3]);
    let mut x = [0.05, 0.05];
    let mut v = [0.0, 0.0];
    let mut f = [0.0; 2];
    for i in 0..2 {
        c.set_position(i, x[i]);
        c.set_holding_pressures(i, -f_ext[i], 0.3e6);
    }
    let u = [1.0, 0.6];
    let dt = 1e-3;
    let mut t = 0.0;
    let mut samples = Vec::new();
    while t < 1.5 {
        for (i, &ui) in u.iter().enumerate() {
            c.set_command(i, ui, -1.0);
        }
        c.advance(dt, &x, &v, &mut f);
        for i in 0..2 {
            v[i] += dt * (f[i] + f_ext[i]) / m;
            x[i] += dt * v[i];
        }
        t += dt;
        if t > 1.0 {
            let s = c.supply_state();
            samples.push((
                s,
                c.actuator_state(0).flow_a_m3_s,
                c.actuator_state(1).flow_a_m3_s,
                [c.actuator_state(0).p_a_pa, c.actuator_state(1).p_a_pa],
            ));
        }
    }
    let n = samples.len() as f64;
    type Row = (imstwin::hydraulics::SupplyState, f64, f64, [f64; 2]);
    let mean = |g: &dyn Fn(&Row) -> f64| samples.iter().map(g).sum::<f64>() / n;
    let (q0, q1) = (mean(&|s| s.1), mean(&|s| s.2));
    let k = mean(&|s| s.0.share);
    let p_s = mean(&|s| s.0.pressure_pa);
    let target = mean(&|s| s.0.target_pa);
    let pa = [mean(&|s| s.3[0]), mean(&|s| s.3[1])];
    // Demands at the set point's drop, from the commands and nominal gains.
    let kv = valve.flow_gain();
    let dem = |i: usize| {
        orifice_flow(
            kv * valve.commanded_meter_in_opening(u[i]),
            target - pa[i],
            valve.transition_pressure_pa,
        )
        .0
    };
    let (d0, d1) = (dem(0), dem(1));
    let available = pump.max_flow_m3_s() - pump.leakage_m3_per_s_pa * p_s;
    let k_rule = available / (d0 + d1);
    let l = c.energy_ledger();
    println!(
        "sharing: demands {:.1} + {:.1} L/min > available {:.1}; k {k:.4} (rule {k_rule:.4}); flows {:.2} / {:.2} L/min (k Q_dem: {:.2} / {:.2}); p_s {:.3} vs set {:.3} MPa; saturated {:.3} s",
        d0 * LPM,
        d1 * LPM,
        available * LPM,
        q0 * LPM,
        q1 * LPM,
        k_rule * d0 * LPM,
        k_rule * d1 * LPM,
        p_s / 1e6,
        target / 1e6,
        l.saturated_s
    );
    assert!(d0 + d1 > 1.3 * available, "the test must saturate the pump");
    assert!((k / k_rule - 1.0).abs() < 0.01);
    assert!((q0 / (k_rule * d0) - 1.0).abs() < 0.03, "share 0");
    assert!((q1 / (k_rule * d1) - 1.0).abs() < 0.03, "share 1");
    assert!(((q0 + q1) / available - 1.0).abs() < 0.03, "sum of shares");
    assert!(l.saturated_s > 1.0, "saturated time {}", l.saturated_s);
    assert!(l.balance_error.abs() < 1e-3);
}

/// Flow against command across the overlap, and the hysteresis loop:
/// constant 10 MPa supply, chamber A a 10 m^3 volume at ~5 MPa (its pressure
/// moves < 1 % over the sweep), piston still. Slow triangle 0 -> 0.2 -> 0 in
/// 10 s per branch. Expected: leak only inside the residual dead band
/// `(d - c)/(1 - c)`; outside, `Q = K_v a(u -+ w/2) sqrt(p_s - p_A)` with a the
/// OBE + lap map; the rising and falling branches cross a flow level at
/// commands `w + 2 lag` apart, lag = 2 zeta / w_n x sweep rate (spool lag of
/// a 2nd-order system on a ramp).
#[test]
fn valve_flow_across_overlap_and_hysteresis_loop() {
    let valve = ValveParams {
        spool_rate_per_s: f64::INFINITY,
        ..ValveParams::default()
    };
    let actuator = ActuatorParams {
        cylinder: CylinderParams {
            dead_volume_a_m3: 10.0,
            leakage_m3_per_s_pa: 0.0,
            ..CylinderParams::default()
        },
        valve: valve.clone(),
        ..ActuatorParams::default()
    };
    let p_s = 10e6;
    let params = constant_circuit(p_s, actuator);
    let mut c = Circuit::new(&params).unwrap();
    c.set_position(0, 0.4);
    c.set_pressures(0, 5e6, 0.05e6);
    let (dt, branch, top) = (1e-3, 10.0, 0.2);
    let rate = top / branch;
    let mut t = 0.0;
    let (mut f, x, v) = ([0.0], [0.4], [0.0]);
    let mut rising = Vec::new();
    let mut falling = Vec::new();
    while t < 2.0 * branch {
        let u = if t < branch {
            rate * t
        } else {
            top - rate * (t - branch)
        };
        c.set_command(0, u, 0.0);
        c.advance(dt, &x, &v, &mut f);
        t += dt;
        let st = c.actuator_state(0);
        let rec = (u, st.flow_a_m3_s, st.p_a_pa);
        if t < branch {
            rising.push(rec);
        } else {
            falling.push(rec);
        }
    }
    let kv = valve.flow_gain();
    let w = valve.hysteresis_fraction;
    let omega = 2.0 * std::f64::consts::PI * valve.spool_frequency_hz;
    let lag = 2.0 * valve.spool_damping / omega * rate;
    let q_leak_max = kv * valve.leak_fraction * (p_s - 4.9e6).sqrt();
    let dead =
        (valve.overlap_fraction - valve.overlap_compensation) / (1.0 - valve.overlap_compensation);
    // Inside the residual dead band (minus the play and lag): leak only.
    for &(u, q, _) in &rising {
        if u < dead - w {
            assert!(q <= 1.01 * q_leak_max, "flow {q} at u {u} inside the lap");
        }
    }
    // Outside: the map, with the play and the lag.
    let mut worst: f64 = 0.0;
    for (branch_pts, sign) in [(&rising, -1.0), (&falling, 1.0)] {
        for &(u, q, pa) in branch_pts.iter() {
            if u > dead + 0.02 && u < top - 0.02 {
                let u_eff = u + sign * (0.5 * w + lag);
                let a = valve.opening(valve.spool_setpoint(u_eff));
                let open = valve.leak_fraction + (1.0 - valve.leak_fraction) * a;
                let q_an = orifice_flow(kv * open, p_s - pa, valve.transition_pressure_pa).0
                    - orifice_flow(
                        kv * valve.leak_fraction,
                        pa - 0.05e6,
                        valve.transition_pressure_pa,
                    )
                    .0;
                worst = worst.max((q / q_an - 1.0).abs());
            }
        }
    }
    // Loop width at an effective opening Q / (K_v sqrt(p_s - p_A)) of 0.1
    // (the drift of p_A over the sweep divided out).
    let level = 0.1;
    let cross = |pts: &[(f64, f64, f64)]| {
        let a: Vec<(f64, f64)> = pts
            .iter()
            .map(|&(u, q, pa)| (u, q / (kv * (p_s - pa).sqrt())))
            .collect();
        a.windows(2)
            .find(|p| (p[0].1 - level) * (p[1].1 - level) <= 0.0)
            .map(|p| p[0].0 + (level - p[0].1) / (p[1].1 - p[0].1) * (p[1].0 - p[0].0))
            .unwrap()
    };
    let width = cross(&rising) - cross(&falling);
    println!(
        "valve: residual dead band {dead:.4}, worst flow error outside {worst:.2e}; loop width {width:.5} (play {w} + 2 x lag {lag:.5})"
    );
    assert!(worst < 0.01, "flow map error {worst}");
    assert!(
        (width - (w + 2.0 * lag)).abs() < 0.1 * w,
        "loop width {width} vs {}",
        w + 2.0 * lag
    );
}

fn newton3(mut x: [f64; 3], scale: [f64; 3], f: impl Fn([f64; 3]) -> [f64; 3]) -> [f64; 3] {
    for _ in 0..60 {
        let r = f(x);
        let mut j = [[0.0; 3]; 3];
        for c in 0..3 {
            let mut xp = x;
            xp[c] += 1e-7 * scale[c];
            let rp = f(xp);
            for r_ in 0..3 {
                j[r_][c] = (rp[r_] - r[r_]) / (1e-7 * scale[c]);
            }
        }
        // Cramer's rule.
        let det = |m: [[f64; 3]; 3]| {
            m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
        };
        let d = det(j);
        let mut dx = [0.0; 3];
        for c in 0..3 {
            let mut m = j;
            for r_ in 0..3 {
                m[r_][c] = -r[r_];
            }
            dx[c] = det(m) / d;
        }
        for c in 0..3 {
            x[c] += dx[c];
        }
    }
    x
}

/// Port relief and make-up: valves closed, a load pushes the piston in.
/// Below cracking the closed cylinder holds (no relief flow); 15 kN above
/// it, chamber A relieves to tank and B, expanding, is fed by its make-up
/// check. Steady state (unknowns v, p_A, p_B): relief `K_r (p_A - p_c)` plus
/// A's closed-edge leaks = `-A_A v`; make-up `orifice(K_m, p_T - p_o - p_B)`
/// plus B's closed-edge leaks = `-A_B v`; force balance with friction.
#[test]
fn port_relief_cracks_and_relieves_the_displaced_flow() {
    let actuator = ActuatorParams::default();
    let p_s = 16e6;
    let params = constant_circuit(p_s, actuator.clone());
    let cyl = &actuator.cylinder;
    let pv = &cyl.port_valves;
    let (aa, ab) = (cyl.area_a_m2(), cyl.area_b_m2());
    let p_t = params.tank_pressure_pa;
    // 1. Below cracking: held.
    let f_hold = -(aa * (pv.relief_cracking_pa - 1e6));
    let mut rig = Rig::new(Circuit::new(&params).unwrap(), 2000.0, f_hold, 0.7);
    rig.circuit.set_holding_pressures(0, -f_hold, 0.2e6);
    rig.run_until(1.0, 1e-3, |r| r.circuit.set_command(0, 0.0, 0.0));
    let held = rig.circuit.actuator_state(0);
    assert_eq!(held.port_relief_m3_s, [0.0, 0.0]);
    assert!(rig.v_m_s.abs() < 1e-3, "held: v {}", rig.v_m_s);
    // 2. Above cracking: relieves.
    let f_push = -(aa * pv.relief_cracking_pa + 15e3);
    let mut rig = Rig::new(Circuit::new(&params).unwrap(), 2000.0, f_push, 0.7);
    rig.circuit.set_holding_pressures(0, -f_push, 0.2e6);
    rig.run_until(1.5, 1e-3, |r| r.circuit.set_command(0, 0.0, 0.0));
    let st = rig.circuit.actuator_state(0);
    let valve = &actuator.valve;
    let kl = valve.flow_gain() * valve.leak_fraction;
    let pcr = valve.transition_pressure_pa;
    let q = |k: f64, dp: f64| orifice_flow(k, dp, pcr).0;
    let (kr, km) = (pv.relief_gain(), pv.makeup_gain());
    let residual = |x: [f64; 3]| {
        let [v, pa, pb] = x;
        let mu = (p_t - pv.makeup_opening_pa - pb).max(0.0);
        [
            q(kl, p_s - pa) - q(kl, pa - p_t) - kr * (pa - pv.relief_cracking_pa) - aa * v,
            q(kl, p_s - pb) - q(kl, pb - p_t) + q(km, mu) + ab * v,
            aa * pa - ab * pb - cyl.friction.force(v, pa, pb) + f_push,
        ]
    };
    let [v_an, pa_an, pb_an] = newton3([-0.1, 33e6, 0.0], [0.1, 1e6, 1e4], residual);
    let q_relief_an = kr * (pa_an - pv.relief_cracking_pa);
    println!(
        "relief: v {:.5} vs {:.5} m/s; p_A {:.4} vs {:.4} MPa; relief {:.2} vs {:.2} L/min; p_B {:.4} vs {:.4} MPa; make-up {:.2} L/min",
        rig.v_m_s,
        v_an,
        st.p_a_pa / 1e6,
        pa_an / 1e6,
        st.port_relief_m3_s[0] * LPM,
        q_relief_an * LPM,
        st.p_b_pa / 1e6,
        pb_an / 1e6,
        st.makeup_m3_s[1] * LPM
    );
    assert!((rig.v_m_s / v_an - 1.0).abs() < 0.01);
    assert!((st.p_a_pa - pa_an).abs() < 0.01e6);
    assert!((st.port_relief_m3_s[0] / q_relief_an - 1.0).abs() < 0.01);
    assert!((st.p_b_pa - pb_an).abs() < 2e3);
    assert!(st.makeup_m3_s[1] > 0.9 * ab * (-v_an));
    let l = rig.circuit.energy_ledger();
    assert!(l.port_relief_j > 0.0 && l.makeup_j > 0.0);
    assert!(l.balance_error.abs() < 1e-3, "balance {}", l.balance_error);
}

/// Breakaway: both ports open to tank (no pressure force), an external force
/// ramped at 2 kN/s. The piston stays in pre-sliding (|x - x0| <= F_s /
/// sigma_0) until the force reaches the breakaway level `F_s = r_brk (F_pre +
/// c_p 2 p_T)`, then accelerates.
#[test]
fn seal_breaks_away_at_the_static_friction_level() {
    let actuator = ActuatorParams::default();
    let fr = actuator.cylinder.friction.clone();
    let params = constant_circuit(16e6, actuator);
    let mut rig = Rig::new(Circuit::new(&params).unwrap(), 2000.0, 0.0, 0.4);
    let p_t = params.tank_pressure_pa;
    rig.circuit.set_pressures(0, p_t, p_t);
    let x0 = rig.x_m;
    let rate = 2e3;
    let mut peak: f64 = 0.0;
    let mut moved_at = None;
    rig.run_until(3.0, 1e-3, |r| {
        r.circuit.set_command(0, -1.0, -1.0);
        r.external_force_n = rate * r.t_s;
        peak = peak.max(r.circuit.actuator_state(0).friction_n);
        if moved_at.is_none() && r.v_m_s > 2e-2 {
            moved_at = Some(r.external_force_n);
        }
    });
    let f_s = fr.breakaway_force(p_t, p_t);
    let moved_at = moved_at.expect("the seal never broke away");
    println!(
        "breakaway: peak seal force {peak:.1} N vs F_s {f_s:.1} N; sliding (v > 20 mm/s) from an applied {moved_at:.1} N"
    );
    // The peak friction is the breakaway level (LuGre: the bristles saturate
    // at g(0) = F_s); the sliding force drops toward F_c after it.
    assert!((peak / f_s - 1.0).abs() < 0.02, "{peak} vs {f_s}");
    // Reaching 20 mm/s after breakaway takes m 0.02 / (F_s - F_c) under the
    // friction drop alone, while the ramp goes on: a bound of twice that.
    let f_c = fr.coulomb_level(p_t, p_t);
    let bound = f_s + rate * 2.0 * 2000.0 * 0.02 / (f_s - f_c);
    assert!(
        moved_at > 0.97 * f_s && moved_at < bound,
        "{moved_at} vs {bound}"
    );
    // Before breakaway: pre-sliding only, with the force ramped to 0.9 F_s
    // and held (a sudden 0.9 F_s would overshoot the bristle mode past F_s
    // and slide on, since it exceeds F_c).
    let mut rig = Rig::new(Circuit::new(&params).unwrap(), 2000.0, 0.0, 0.4);
    rig.circuit.set_pressures(0, p_t, p_t);
    rig.run_until(2.0, 1e-3, |r| {
        r.circuit.set_command(0, -1.0, -1.0);
        r.external_force_n = (rate * r.t_s).min(0.9 * f_s);
    });
    // LuGre pre-sliding: dx = dz / (1 - sigma_0 z / F_s) integrates to
    // (F_s / sigma_0) ln(1 / (1 - F / F_s)) quasi-statically (0.26 mm at 0.9
    // F_s); the bristle mode's ringing on the ramp adds to it: allow twice.
    let presliding = f_s / fr.bristle_stiffness_n_per_m * (1.0f64 / 0.1).ln();
    println!(
        "pre-sliding at 0.9 F_s: {:.4} mm (quasi-static {:.4} mm)",
        (rig.x_m - x0) * 1e3,
        presliding * 1e3
    );
    assert!(
        (rig.x_m - x0).abs() <= 2.0 * presliding,
        "moved {} at 0.9 F_s",
        rig.x_m - x0
    );
    assert!(
        rig.v_m_s.abs() < 1e-4,
        "still sliding at 0.9 F_s: {}",
        rig.v_m_s
    );
}

/// Stick-slip: a small constant meter-in flow fills chamber A (a long hose:
/// large dead volume, so the oil column is a soft spring `k = beta A_A^2 /
/// V_A`), B open to tank, a 2 t mass. While stuck, the force rises at `k
/// v_f` (`v_f = Q / A_A`, the mean velocity); at `F_s` the piston slips and,
/// with kinetic friction `F_c`, overshoots symmetrically to `2 F_c - F_s`
/// (undamped spring-mass): each slip advances `2 (F_s - F_c) / k` and a
/// cycle lasts `2 (F_s - F_c) / (k v_f) + pi sqrt(m / k)`.
#[test]
fn seal_friction_sticks_and_slips_with_the_analytic_period() {
    let friction = FrictionParams {
        viscous_n_s_per_m: 0.0,
        stribeck_velocity_m_s: 1e-3,
        ..FrictionParams::default()
    };
    let actuator = ActuatorParams {
        cylinder: CylinderParams {
            dead_volume_a_m3: 0.02,
            leakage_m3_per_s_pa: 0.0,
            friction: friction.clone(),
            ..CylinderParams::default()
        },
        valve: ValveParams {
            overlap_fraction: 0.0,
            overlap_compensation: 0.0,
            hysteresis_fraction: 0.0,
            leak_fraction: 0.0,
            ..ValveParams::default()
        },
        ..ActuatorParams::default()
    };
    let mut params = constant_circuit(20e6, actuator.clone());
    params.fluid = FluidParams {
        air_fraction: 0.0,
        ..FluidParams::default()
    };
    let beta = params.fluid.liquid_bulk_modulus_pa();
    let cyl = &actuator.cylinder;
    let (aa, m, f_ext) = (cyl.area_a_m2(), 8000.0, -30e3);
    let mut rig = Rig::new(Circuit::new(&params).unwrap(), m, f_ext, 0.3);
    rig.circuit
        .set_holding_pressures(0, -f_ext, params.tank_pressure_pa);
    let u = 2.0e-3;
    let dt = 1e-3;
    let mut xs = Vec::new();
    let mut vs = Vec::new();
    let mut pa_sum = (0.0, 0.0);
    rig.run_until(6.0, dt, |r| {
        r.circuit.set_command(0, u, -1.0);
        if r.t_s > 1.0 {
            xs.push(r.x_m);
            vs.push(r.v_m_s);
            let s = r.circuit.actuator_state(0);
            pa_sum.0 += s.p_a_pa;
            pa_sum.1 += s.p_b_pa;
        }
    });
    let n = xs.len() as f64;
    let (pa, pb) = (pa_sum.0 / n, pa_sum.1 / n);
    let v_f = (xs[xs.len() - 1] - xs[0]) / (n * dt);
    // Slip events: velocity rising through 20 % of its peak.
    let v_peak = vs.iter().cloned().fold(0.0, f64::max);
    let starts: Vec<usize> = (1..vs.len())
        .filter(|&k| vs[k - 1] < 0.2 * v_peak && vs[k] >= 0.2 * v_peak)
        .collect();
    assert!(starts.len() >= 3, "no stick-slip: {} slips", starts.len());
    let period = (starts[starts.len() - 1] - starts[0]) as f64 * dt / (starts.len() - 1) as f64;
    let va = cyl.volumes_m3(xs[xs.len() / 2]).0;
    let k = beta * aa * aa / va;
    let f_c = friction.coulomb_level(pa, pb);
    let f_s = friction.breakaway_force(pa, pb);
    let jump_an = 2.0 * (f_s - f_c) / k;
    let period_an = jump_an / v_f + std::f64::consts::PI * (m / k).sqrt();
    let jump = v_f * period;
    // Stuck fraction: velocity below 5 % of the peak.
    let stuck = vs.iter().filter(|v| v.abs() < 0.05 * v_peak).count() as f64 / n;
    println!(
        "stick-slip: {} slips, period {period:.4} s vs analytic {period_an:.4} s; slip {:.4} mm vs {:.4} mm; mean v {:.3} mm/s; peak v {:.2} mm/s; stuck {:.0} %",
        starts.len(),
        jump * 1e3,
        jump_an * 1e3,
        v_f * 1e3,
        v_peak * 1e3,
        stuck * 100.0
    );
    // The classical cycle assumes friction drops at once to F_c; with a
    // finite Stribeck drop and the bristle damping the slip is shorter and
    // slower, so the period lies between the stick time alone and stick +
    // a half period of the mass on the oil spring.
    let t_stick = jump_an / v_f;
    assert!(
        period > 0.95 * t_stick && period < 1.02 * period_an,
        "period {period} outside [{t_stick}, {period_an}]"
    );
    assert!(
        (jump / jump_an - 1.0).abs() < 0.15,
        "slip {jump} vs {jump_an}"
    );
    assert!(stuck > 0.0, "the piston must stop between slips");
}
