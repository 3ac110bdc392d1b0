//! The paper's position-only C1 (`c1-output`: the K-filters from the
//! measured position alone, the surfaces on the filter states, `u` into the
//! last filter state, the paper's k = [101, 9501, 2.2e5] and c1 = c2 = 1,
//! c3 = 1000) and the evidence of why it cannot hold on the twin: the
//! eigenvalues of its sampled closed loop on the linearised joint, the unit
//! reading of `h`, and the noise its pressure estimate carries. The
//! linear model below mirrors `src/control/c1/output.rs` step by step; the
//! first test checks that it predicts what the real controller does on a
//! plant that is exactly that linear model.
//!
//! `cargo test --release --test paper_output -- --nocapture` prints the
//! tables of docs/reproduction.md, "The paper's position-only C1".

#[path = "rig/mod.rs"]
mod common;
use common::*;
use imstwin::app::{load_model, load_scenario};
use imstwin::control::*;
use imstwin::sim::{nominal_for_joint, Twin};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// One joint, linearised about a holding pose.
#[derive(Clone, Copy, Debug)]
struct Joint {
    /// Reflected mass [kg], the load chamber's signed area [m^2] and volume [m^3].
    m: f64,
    a: f64,
    v: f64,
    /// Viscous friction [N s/m].
    b: f64,
    /// The plant's effective bulk modulus at the operating pressure [Pa] and
    /// the one the controller's model uses (the paper's beta_e) [Pa].
    beta_plant: f64,
    beta_model: f64,
    /// Spool: natural frequency [rad/s] (0 = the paper's static valve) and damping.
    wn: f64,
    zeta: f64,
}

/// The controller as `c1-output` runs it.
#[derive(Clone, Copy, Debug)]
struct Law {
    k: [f64; 3],
    /// Input gain h = a / m [m/s^2 per MPa] (signed with the area).
    h: f64,
    /// Step 1's small-signal position gain c1 + X^2/eps [1/s].
    g1: f64,
    /// Step 2 and 3 gains as the law applies them: c2 + 3/2, c3 + |h|/2.
    g2: f64,
    g3: f64,
    tau2: f64,
    tau3: f64,
    nsub: usize,
    dt: f64,
    /// Sensor latency in whole ticks.
    latency: usize,
}

impl Law {
    fn paper(j: &Joint, dt: f64, latency: usize) -> Law {
        let p = C1Params::default();
        let h = j.a / j.m * 1e6;
        let k3 = 2.2e5 * h.signum();
        Law {
            k: [101.0, 9501.0, k3],
            h,
            g1: 1.0 + p.robust_gain * p.robust_gain / p.smooth_eps,
            g2: 1.0 + 1.5,
            g3: 1000.0 + 0.5 * h.abs(),
            tau2: 0.05,
            tau3: 1.0 / 1500.0,
            nsub: 100,
            dt,
            latency,
        }
    }
}

const NP: usize = 5; // plant: x [m], v [m/s], p [MPa], q [m^3/s], q' [m^3/s^2]
const NC: usize = 11; // controller: xi, lambda, omega (3 each), alpha2_bar, alpha3_bar

/// The state after one control tick from `x` (deviations from the holding
/// equilibrium), the sampled position carrying the noise `noise` [m].
fn one_tick(j: &Joint, l: &Law, x: &DVector<f64>, noise: f64) -> DVector<f64> {
    let n = x.len();
    let mut out = DVector::zeros(n);
    // The sample the controller gets: the plant's position `latency` ticks ago.
    let y = if l.latency == 0 {
        x[0]
    } else {
        x[NP + NC + l.latency - 1]
    } + noise;
    let a0 = Matrix3::new(-l.k[0], 1.0, 0.0, -l.k[1], 0.0, l.h, -l.k[2], 0.0, 0.0);
    let kv = Vector3::new(l.k[0], l.k[1], l.k[2]);
    let mut xi = Vector3::new(x[NP], x[NP + 1], x[NP + 2]);
    let mut la = Vector3::new(x[NP + 3], x[NP + 4], x[NP + 5]);
    let mut om = Vector3::new(x[NP + 6], x[NP + 7], x[NP + 8]);
    let (mut a2b, mut a3b) = (x[NP + 9], x[NP + 10]);
    let f2l = -j.b / j.m;
    let f3l = -j.beta_model / j.v * j.a * 1e-6;
    // Step 1 at the tick on the observer's position (y_d = 0, F' = 0).
    let v_fb = -l.g1 * (xi + la + om)[0];
    let hs = l.dt / l.nsub as f64;
    let (k2f, k3f) = (1.0 - (-hs / l.tau2).exp(), 1.0 - (-hs / l.tau3).exp());
    let mut u_sum = 0.0;
    for _ in 0..l.nsub {
        let alpha2 = v_fb - xi[1] - om[1];
        let old2 = a2b;
        a2b += (alpha2 - a2b) * k2f;
        let a2d = (a2b - old2) / hs;
        let s2 = la[1] - a2b;
        let alpha3 = (a2d + l.k[1] * la[0] - l.g2 * s2) / l.h;
        let old3 = a3b;
        a3b += (alpha3 - a3b) * k3f;
        let a3d = (a3b - old3) / hs;
        let s3 = la[2] - a3b;
        let u = l.k[2] * la[0] - l.g3 * s3 + a3d;
        let x2h = (xi + la + om)[1];
        let dxi = a0 * xi + kv * y;
        let dla = a0 * la + Vector3::new(0.0, 0.0, u);
        let dom = a0 * om + Vector3::new(0.0, f2l * x2h, f3l * x2h);
        xi += dxi * hs;
        la += dla * hs;
        om += dom * hs;
        u_sum += u;
    }
    let u_mean = u_sum / l.nsub as f64;
    // The valve passes Q = V u / beta_model (the controller's inversion, exact
    // on this plant), through the spool's dynamics.
    let q_cmd = j.v * u_mean * 1e6 / j.beta_model;
    let f = |z: &[f64; NP]| -> [f64; NP] {
        let qd = if j.wn > 0.0 {
            j.wn * j.wn * (q_cmd - z[3]) - 2.0 * j.zeta * j.wn * z[4]
        } else {
            0.0
        };
        let q = if j.wn > 0.0 { z[3] } else { q_cmd };
        [
            z[1],
            (j.a * z[2] * 1e6 - j.b * z[1]) / j.m,
            j.beta_plant / j.v * (q - j.a * z[1]) * 1e-6,
            if j.wn > 0.0 { z[4] } else { 0.0 },
            qd,
        ]
    };
    let mut z = [x[0], x[1], x[2], x[3], x[4]];
    let nrk = 400;
    let hp = l.dt / nrk as f64;
    for _ in 0..nrk {
        let add = |a: &[f64; NP], b: &[f64; NP], c: f64| {
            let mut r = *a;
            for i in 0..NP {
                r[i] += b[i] * c;
            }
            r
        };
        let k1 = f(&z);
        let k2 = f(&add(&z, &k1, hp / 2.0));
        let k3 = f(&add(&z, &k2, hp / 2.0));
        let k4 = f(&add(&z, &k3, hp));
        for i in 0..NP {
            z[i] += hp / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    for i in 0..NP {
        out[i] = z[i];
    }
    if j.wn <= 0.0 {
        // A static valve has no spool states.
        out[3] = 0.0;
        out[4] = 0.0;
    }
    for i in 0..3 {
        out[NP + i] = xi[i];
        out[NP + 3 + i] = la[i];
        out[NP + 6 + i] = om[i];
    }
    out[NP + 9] = a2b;
    out[NP + 10] = a3b;
    // Latency line: the newest sample is the plant's position at this tick's start.
    if l.latency > 0 {
        out[NP + NC] = x[0];
        for i in 1..l.latency {
            out[NP + NC + i] = x[NP + NC + i - 1];
        }
    }
    out
}

/// The one-tick map Phi and the noise column G (the map is linear).
fn closed_loop(j: &Joint, l: &Law) -> (DMatrix<f64>, DVector<f64>) {
    let n = NP + NC + l.latency;
    let mut phi = DMatrix::zeros(n, n);
    for c in 0..n {
        let mut e = DVector::zeros(n);
        e[c] = 1.0;
        phi.set_column(c, &one_tick(j, l, &e, 0.0));
    }
    let g = one_tick(j, l, &DVector::zeros(n), 1.0);
    (phi, g)
}

fn spectral_radius(phi: &DMatrix<f64>) -> (f64, f64) {
    // The eigenvalue of largest modulus and its frequency [Hz] at the tick.
    let ev = phi.clone().complex_eigenvalues();
    let mut best = (0.0, 0.0);
    for z in ev.iter() {
        if z.norm() > best.0 {
            best = (z.norm(), z.im.atan2(z.re).abs());
        }
    }
    best
}

/// The stationary rms of `row . X` under white sampled noise of rms `sigma`
/// (the discrete Lyapunov equation, iterated), for a stable loop.
fn noise_rms(phi: &DMatrix<f64>, g: &DVector<f64>, rows: &[DVector<f64>], sigma: f64) -> Vec<f64> {
    let n = phi.nrows();
    let mut p = DMatrix::<f64>::zeros(n, n);
    let q = g * g.transpose() * (sigma * sigma);
    for _ in 0..20_000 {
        p = phi * &p * phi.transpose() + &q;
    }
    rows.iter()
        .map(|r| (r.transpose() * &p * r)[(0, 0)].max(0.0).sqrt())
        .collect()
}

/// The K-filter xi alone driven by sampled white position noise of rms
/// `sigma` [m], held over each tick of `l.dt`: the stationary rms of its
/// velocity [m/s] and pressure [MPa] states (what the noise alone puts into
/// x_hat, whatever the loop does).
fn observer_noise(l: &Law, sigma: f64) -> (f64, f64) {
    let a0 = Matrix3::new(-l.k[0], 1.0, 0.0, -l.k[1], 0.0, l.h, -l.k[2], 0.0, 0.0);
    let kv = Vector3::new(l.k[0], l.k[1], l.k[2]);
    let hs = l.dt / l.nsub as f64;
    let step = |xi: Vector3<f64>, y: f64| {
        let mut x = xi;
        for _ in 0..l.nsub {
            x += (a0 * x + kv * y) * hs;
        }
        x
    };
    let mut m = Matrix3::zeros();
    for c in 0..3 {
        let mut e = Vector3::zeros();
        e[c] = 1.0;
        m.set_column(c, &step(e, 0.0));
    }
    let g = step(Vector3::zeros(), 1.0);
    let mut p = Matrix3::zeros();
    for _ in 0..20_000 {
        p = m * p * m.transpose() + g * g.transpose() * (sigma * sigma);
    }
    (p[(1, 1)].sqrt(), p[(2, 2)].sqrt())
}

/// A plant that is exactly `Joint`'s model, with its constant forces (the
/// load, the low chamber at its set point), for the real controller.
struct LinPlant {
    j: Joint,
    n: PlantNominal,
    x: f64,
    v: f64,
    pa: f64,
    pb: f64,
    q: f64,
    qd: f64,
    f_ext: f64,
    ps: f64,
}

impl Plant for LinPlant {
    fn truth(&self) -> TrueSignals {
        TrueSignals {
            position_m: self.x,
            p_a_pa: self.pa,
            p_b_pa: self.pb,
            p_s_pa: self.ps,
        }
    }
    fn x(&self) -> f64 {
        self.x
    }
    fn v(&self) -> f64 {
        self.v
    }
    fn friction_n(&self) -> f64 {
        0.0
    }
    fn step(&mut self, cmd: Command, dt: f64) {
        // The controller's own orifice law on chamber A's port, so that its
        // inversion is exact: Q = u kv root(dp).
        let vp = ValveLayerParams::default();
        let edge = if cmd.u_a >= 0.0 {
            vp.edge_root((self.ps - self.pa).max(0.0))
        } else {
            vp.edge_root((self.pa - self.n.tank_pressure_pa).max(0.0))
        };
        let q_cmd = cmd.u_a * self.n.kv_a * edge;
        let nsub = 1000;
        let h = dt / nsub as f64;
        let j = self.j;
        for _ in 0..nsub {
            let (q, qdd) = if j.wn > 0.0 {
                (
                    self.q,
                    j.wn * j.wn * (q_cmd - self.q) - 2.0 * j.zeta * j.wn * self.qd,
                )
            } else {
                (q_cmd, 0.0)
            };
            let acc = (self.n.area_a_m2 * self.pa - self.n.area_b_m2 * self.pb + self.f_ext
                - j.b * self.v)
                / j.m;
            let dpa = j.beta_plant / j.v * (q - self.n.area_a_m2 * self.v);
            self.x += self.v * h;
            self.v += acc * h;
            self.pa += dpa * h;
            self.q += self.qd * h;
            self.qd += qdd * h;
        }
    }
}

/// The real controller, `observer = "paper_output"` with the paper's gains
/// and `tau2`, at the period `dt`, on `LinPlant` for 6 s after a 2 mm step
/// of the reference at 0.5 s: the largest |error| over the last second [m].
fn real_controller_late_error(wn: f64, dt: f64, tau2: f64) -> f64 {
    let n = PlantNominal {
        mass_eq_kg: 10_000.0,
        tank_pressure_pa: 0.0,
        ..PlantNominal::default()
    };
    let x0 = 0.2;
    let j = Joint {
        m: n.mass_eq_kg,
        a: n.area_a_m2,
        v: n.volume_a_m3(x0),
        b: n.viscous_n_s_per_m,
        beta_plant: n.bulk_modulus_pa,
        beta_model: n.bulk_modulus_pa,
        wn,
        zeta: 0.7,
    };
    let f_ext = -30_000.0;
    let (_, paper) = Variant::from_name("c1-output", &C1Params::default()).unwrap();
    let p = C1Params {
        fuzzy_enabled: false,
        tau2_s: tau2,
        observer_substeps: (dt / 1e-4).round() as usize,
        ..paper
    };
    let mut c = C1Controller::new(&p, &n, dt, Variant::C1).unwrap();
    let mut plant = LinPlant {
        j,
        n: n.clone(),
        x: x0,
        v: 0.0,
        pa: (-f_ext + n.area_b_m2 * 0.15e6) / n.area_a_m2,
        pb: 0.15e6,
        q: 0.0,
        qd: 0.0,
        f_ext,
        ps: 16e6,
    };
    let reference = |t: f64| Reference {
        position_m: x0 + if t >= 0.5 { 2e-3 } else { 0.0 },
        ..Reference::default()
    };
    let sensors = SensorParams {
        position_noise_m: 0.0,
        pressure_noise_pa: 0.0,
        ..SensorParams::default()
    };
    let log = run(&mut c, &mut plant, &sensors, 0, &reference, 6.0, dt);
    log.iter()
        .filter(|k| k.t >= 5.0)
        .map(|k| (k.x - k.r.position_m).abs())
        .fold(0.0, f64::max)
}

/// The linear model predicts the real controller: on a plant that is that
/// model (the paper's static valve, the modulus known), the real position-only
/// C1 settles where the model's spectral radius is below 1 (a 5 ms period
/// and tau2 = 10 ms) and runs away where it is above (the paper's 10 ms and
/// tau2 = 0.05 s).
#[test]
fn linear_model_of_c1_output_predicts_the_real_controller() {
    let n = PlantNominal {
        mass_eq_kg: 10_000.0,
        ..PlantNominal::default()
    };
    let j = Joint {
        m: n.mass_eq_kg,
        a: n.area_a_m2,
        v: n.volume_a_m3(0.2),
        b: n.viscous_n_s_per_m,
        beta_plant: n.bulk_modulus_pa,
        beta_model: n.bulk_modulus_pa,
        wn: 0.0,
        zeta: 0.7,
    };
    for (dt, tau2, stable) in [(0.005, 0.01, true), (0.01, 0.05, false)] {
        let law = Law {
            tau2,
            nsub: (dt / 1e-4_f64).round() as usize,
            ..Law::paper(&j, dt, 0)
        };
        let (phi, _) = closed_loop(&j, &law);
        let (rho, w) = spectral_radius(&phi);
        let late = real_controller_late_error(0.0, dt, tau2);
        println!(
            "static valve, {:.0} ms, tau2 {:.0} ms: spectral radius {rho:.4} at {:.2} Hz; real controller, largest error over 5-6 s after a 2 mm step: {:.3} mm",
            dt * 1e3,
            tau2 * 1e3,
            w / (2.0 * std::f64::consts::PI * dt),
            late * 1e3
        );
        if stable {
            assert!(rho < 1.0, "predicted unstable: {rho}");
            assert!(late < 0.2e-3, "real controller did not settle: {late}");
        } else {
            assert!(rho > 1.0, "predicted stable: {rho}");
            assert!(late > 1e-3, "real controller settled: {late}");
        }
    }
}

/// The twin's boom and arm (their nominal at the paper's start pose, the
/// plant's modulus with its entrained air at the holding pressure): the unit
/// reading of h, the observer's Routh margin, and the closed loop's spectral
/// radius under the paper's assumptions and the twin's facts one at a time.
/// The bucket cannot even be built with the paper's gains (h k3 > k1 k2).
#[test]
fn c1_output_on_the_twins_joints_eigenvalues_and_noise() {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios/paper/flat-ground.toml");
    let loaded = load_scenario(&path, &[], Some("c1")).unwrap();
    let model = load_model(&loaded.mjcf_path).unwrap();
    let mut twin = Twin::new(&model, &loaded.scenario, "c1", "flat-ground").unwrap();
    // The state the first step leaves: the initial equilibrium's pressures.
    twin.step().unwrap();
    let sample = twin.sample().clone();
    // The paper's printed h = 1e5 with its printed k: A0 is not Hurwitz
    // (h k3 = 2.2e10 against k1 k2 = 9.6e5), whatever the units.
    let k = Vector3::new(101.0, 9501.0, 2.2e5);
    let paper_h = imstwin::control::kfilter::lyapunov_certificate(
        &imstwin::control::kfilter::a0_matrix(&k, 1e5),
    );
    println!("the paper's h = 1e5 with its k: {paper_h:?}");
    assert!(paper_h.is_err());
    let mut unstable = 0;
    for (k, joint) in twin.joints().iter().enumerate() {
        let n = nominal_for_joint(twin.data(), twin.data(), &loaded.scenario, joint).unwrap();
        let js = &sample.joints[k];
        // The load chamber at the start pose: the one holding the higher force.
        let (a, v, p_hold) = if n.area_a_m2 * js.p_a_pa >= n.area_b_m2 * js.p_b_pa {
            (n.area_a_m2, n.volume_a_m3(js.x_m), js.p_a_pa)
        } else {
            (-n.area_b_m2, n.volume_b_m3(js.x_m), js.p_b_pa)
        };
        let h = a / n.mass_eq_kg * 1e6;
        let routh = 101.0 * 9501.0 / (h.abs() * 2.2e5);
        println!(
            "{}: m = {:.0} kg, load chamber {}, h = a/m = {h:.3} m/s^2 per MPa (x1 [m], x3 [MPa]); Routh k1 k2 / (h k3) = {routh:.2}; h in x3 [Pa]: {:.3e}, in x1 [mm]: {:.1}",
            joint.name,
            n.mass_eq_kg,
            if a > 0.0 { "A" } else { "B" },
            h * 1e-6,
            h * 1e3
        );

        if routh <= 1.0 {
            // Not Hurwitz: the controller refuses it, with the Routh numbers.
            let e = C1Controller::named("c1-output", &C1Params::default(), &n, 0.01)
                .expect_err("refused");
            let msg = e.to_string();
            println!("{}: refused: {msg}", joint.name);
            assert!(
                msg.contains("Routh") && msg.contains("paper_output"),
                "{msg}"
            );
            continue;
        }
        let base = Joint {
            m: n.mass_eq_kg,
            a,
            v,
            b: n.viscous_n_s_per_m,
            beta_plant: n.bulk_modulus_pa,
            beta_model: n.bulk_modulus_pa,
            wn: 0.0,
            zeta: 0.7,
        };
        let spool = Joint {
            wn: 2.0 * std::f64::consts::PI * 25.0,
            ..base
        };
        let air = Joint {
            beta_plant: n.bulk_modulus_at(p_hold),
            ..spool
        };
        let cases = [
            (
                "paper's assumptions: static valve, beta known, 10 ms, no latency",
                base,
                0,
            ),
            ("+ the 4WREE's 25 Hz spool", spool, 0),
            ("+ the air's modulus at the holding pressure", air, 0),
            ("+ one tick of sensor latency (the rig's)", air, 1),
        ];
        let sigma = 0.5e-3 / 3f64.sqrt();
        let (nv, np) = observer_noise(&Law::paper(&base, 0.01, 0), sigma);
        println!(
            "{}: the rig's position noise (+-0.5 mm uniform, sigma {:.2} mm) alone puts {:.1} mm/s rms into x2_hat and {:.2} MPa rms into x3_hat",
            joint.name,
            sigma * 1e3,
            nv * 1e3,
            np
        );
        for dt in [0.005, 0.002, 0.001] {
            let law = Law {
                nsub: (dt / 1e-4_f64).round() as usize,
                ..Law::paper(&base, dt, 0)
            };
            let (rho, w) = spectral_radius(&closed_loop(&base, &law).0);
            println!(
                "{}: paper's assumptions at a {:.0} ms period: spectral radius {rho:.5} at {:.2} Hz (growth {:.2} 1/s)",
                joint.name,
                dt * 1e3,
                w / (2.0 * std::f64::consts::PI * dt),
                rho.ln() / dt
            );
        }
        for (what, j, lat) in cases {
            let law = Law::paper(&j, 0.01, lat);
            let (phi, g) = closed_loop(&j, &law);
            let (rho, w) = spectral_radius(&phi);
            let mut line = format!(
                "{}: {what}: spectral radius {rho:.4} at {:.2} Hz",
                joint.name,
                w / (2.0 * std::f64::consts::PI * 0.01)
            );
            if rho < 1.0 {
                // Noise: the rig's +-0.5 mm read as uniform, sigma = 0.29 mm.
                let dim = phi.nrows();
                let row = |idx: &[usize]| {
                    let mut r = DVector::zeros(dim);
                    for i in idx {
                        r[*i] = 1.0;
                    }
                    r
                };
                let rms = noise_rms(
                    &phi,
                    &g,
                    &[row(&[NP + 2, NP + 5, NP + 8]), row(&[2]), row(&[0])],
                    0.5e-3 / 3f64.sqrt(),
                );
                line += &format!(
                    "; under the rig's position noise: x3_hat {:.3} MPa rms, true pressure {:.3} MPa rms, piston {:.3} mm rms",
                    rms[0],
                    rms[1],
                    rms[2] * 1e3
                );
            }
            println!("{line}");
            if rho > 1.0 {
                unstable += 1;
            }
        }
    }
    // The sampled loop is unstable on both joints the paper's Table 1
    // reports (boom, arm), under the paper's own assumptions already and with
    // each of the twin's facts added (spool, air, latency): 2 x 4 cases.
    assert_eq!(unstable, 8);
}
