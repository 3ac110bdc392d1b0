//! Hot parts of the step loop, timed in isolation (`cargo bench`): one
//! hydraulic `advance` of the three-cylinder circuit over a 1 ms physics
//! step, one C1 controller tick, the soil (terrain and cutting,
//! `terrain::Soil::step`) replayed over the dig cycle's bucket poses with
//! its heap allocations counted, and bare `mj_step` of the full model, the
//! lean physics model (`Model::load_physics`), the lean model with its
//! contact stage gated (skipped when no pair can touch, as the twin runs it)
//! and with contacts off, each holding the front still at home. Prints ns per call;
//! the full-twin figures come from `imstwin bench`.

use imstwin::control::{
    C1Controller, C1Params, JointController, Measurement, PlantNominal, Reference,
};
use imstwin::hydraulics::{ActuatorParams, Circuit, CircuitParams, CylinderParams, ValveParams};
use imstwin::mujoco::{Data, Model, ObjKind};
use std::alloc::{GlobalAlloc, Layout, System};
use std::hint::black_box;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// The system allocator, counting allocations (the soil's step must make
/// none).
struct Counting;
static ALLOCS: AtomicU64 = AtomicU64::new(0);
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(p, l, n) }
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

/// The dig cycle run once, recording the time and bucket pose of each
/// step; then the soil replayed over them from its state at t = 0: ns per
/// physics step (best of five) and the allocations inside the replay.
fn soil_replay() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/dig-cycle.toml");
    let loaded = imstwin::scenario::load(std::path::Path::new(path), &[]).expect("dig cycle");
    let model = Model::load_physics(&loaded.mjcf_path).expect("lean model");
    let sc = &loaded.scenario;
    let mut twin = imstwin::sim::Twin::new(&model, sc, "c1", path).expect("twin");
    let soil0 = twin.soil().cloned().expect("the dig cycle has soil");
    let steps = (sc.duration / sc.sim.physics_dt).round() as usize;
    let mut poses = Vec::with_capacity(steps);
    for _ in 0..steps {
        twin.step().expect("step");
        poses.push(twin.soil_pose().expect("soil pose"));
    }
    let dt = sc.sim.physics_dt;
    let mut best = f64::INFINITY;
    let mut allocs = 0;
    for _ in 0..5 {
        let mut soil = soil0.clone();
        let a0 = ALLOCS.load(Ordering::Relaxed);
        let t0 = Instant::now();
        for (t, pose) in &poses {
            black_box(soil.step(*t, dt, pose));
        }
        best = best.min(t0.elapsed().as_secs_f64());
        allocs = ALLOCS.load(Ordering::Relaxed) - a0;
        assert_eq!(
            soil.bucket_kg().to_bits(),
            twin.soil().unwrap().bucket_kg().to_bits(),
            "the replay left another soil than the run"
        );
    }
    println!(
        "{:<40} {:>10.1} ns/step ({} steps of the dig cycle, {} allocations in the replay)",
        "soil: terrain + cutting, dig cycle",
        best / steps as f64 * 1e9,
        steps,
        allocs
    );
}

fn time(name: &str, iters: u64, mut f: impl FnMut(u64)) {
    // Warm up, then the best of five batches.
    for i in 0..iters / 10 {
        f(i);
    }
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t0 = Instant::now();
        for i in 0..iters {
            f(i);
        }
        best = best.min(t0.elapsed().as_secs_f64() / iters as f64);
    }
    println!("{name:<40} {:>10.1} ns/call", best * 1e9);
}

fn main() {
    soil_replay();
    let mut params = CircuitParams::default();
    for (name, bore, rod) in [
        ("boom_cyl", 0.110, 0.060),
        ("arm_cyl", 0.095, 0.055),
        ("bucket_cyl", 0.085, 0.050),
    ] {
        params.actuators.push(ActuatorParams {
            name: name.into(),
            cylinder: CylinderParams {
                bore_m: bore,
                rod_m: rod,
                ..CylinderParams::default()
            },
            valve: ValveParams::default(),
        });
    }
    let mut circuit = Circuit::new(&params).expect("valid circuit");
    let mut forces = [0.0; 3];
    for j in 0..3 {
        circuit.set_position(j, 0.4);
        circuit.set_holding_pressures(j, 20e3, 0.5e6);
        circuit.set_command(j, 0.3, -0.3);
    }
    time("hydraulics: advance 1 ms, 3 cylinders", 200_000, |i| {
        let v = 0.05 * ((i % 1000) as f64 * 6e-3).sin();
        circuit.advance(1e-3, &[0.4, 0.4, 0.4], &[v, -v, v], &mut forces);
        black_box(&forces);
    });

    let nominal = PlantNominal::default();
    let mut c1 = C1Controller::c1(&C1Params::default(), &nominal, 0.01).expect("valid gains");
    time("control: C1 tick (observer + law + valves)", 100_000, |i| {
        let t = i as f64 * 0.01;
        let m = Measurement {
            t,
            position_m: 0.25 + 0.01 * (t * 0.5).sin(),
            p_a_pa: 8e6,
            p_b_pa: 0.3e6,
            p_s_pa: 16e6,
        };
        let r = Reference {
            position_m: 0.25 + 0.01 * (t * 0.5).sin(),
            velocity_m_s: 0.005 * (t * 0.5).cos(),
            accel_m_s2: 0.0,
        };
        black_box(c1.update(&m, &r));
    });

    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/mjcf/scene.xml");
    let full = Model::load(scene).expect("full model");
    let lean = Model::load_physics(scene).expect("lean model");
    for (name, model, contacts, gating) in [
        ("mujoco: bare mj_step, full model", &full, true, false),
        ("mujoco: bare mj_step, lean model", &lean, true, false),
        (
            "mujoco: bare mj_step, lean, gated contacts",
            &lean,
            true,
            true,
        ),
        (
            "mujoco: bare mj_step, lean, contacts off",
            &lean,
            false,
            false,
        ),
    ] {
        let mut d = Data::with_private_model(model).expect("data");
        d.set_contacts_enabled(contacts).expect("private model");
        // Contact gating (on by default for a private model) off unless asked.
        d.set_contact_gating(gating);
        d.forward().expect("forward");
        // Gravity-balancing cylinder forces: the same work as a twin holding.
        for j in ["boom", "arm", "bucket"] {
            let m = d.model();
            let t = m.id(ObjKind::Tendon, &format!("{j}_cyl")).expect("tendon");
            let a = m
                .id(ObjKind::Actuator, &format!("{j}_cyl"))
                .expect("actuator");
            let dof = m.jnt_dofadr()[m.id(ObjKind::Joint, j).expect("joint")] as usize;
            let f = d.qfrc_bias()[dof] / d.ten_moment(t)[dof];
            d.ctrl_mut()[a] = f;
        }
        time(name, 20_000, |_| {
            d.step().expect("step");
        });
    }
}
