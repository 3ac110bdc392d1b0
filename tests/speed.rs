//! Speed work that must not change results (issue 14): contact gating
//! (MuJoCo's collision stage skipped when no geom pair can touch) is bit for
//! bit MuJoCo's own stage, with and without contact; every shipped scenario
//! gives the same metrics gated and ungated; logged runs that step the lean
//! model give the full model's metrics and its URDF geometry.

use imstwin::app::{load_model, load_physics_model, load_scenario, machine_info_for_logs};
use imstwin::mujoco::{Data, Model};
use imstwin::sim::{CylinderMap, JointIds, Twin};
use std::path::{Path, PathBuf};

const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/mjcf/scene.xml");

/// Holding forces of the front at its pose plus `extra_n` per cylinder.
fn holding_ctrl(d: &mut Data<'_>, extra_n: [f64; 3]) -> [f64; 3] {
    d.forward().unwrap();
    let m = d.model();
    let mut out = [0.0; 3];
    for (j, name) in ["boom", "arm", "bucket"].iter().enumerate() {
        let ids = JointIds::find(m, name).unwrap();
        let map = CylinderMap::build(m, &ids, 181).unwrap();
        out[ids.actuator] = map.holding_force_n(d, &ids) + extra_n[j];
    }
    out
}

/// Step the lean model gated and ungated side by side; returns whether
/// every step was bitwise equal, the most contacts seen, and the gated
/// data's (calls, skipped).
fn gated_pair(extra_n: [f64; 3], steps: usize) -> (bool, usize, (u64, u64)) {
    let lean = Model::load_physics(SCENE).unwrap();
    let mut on = Data::with_private_model(&lean).unwrap();
    let mut off = Data::with_private_model(&lean).unwrap();
    off.set_contact_gating(false);
    let ctrl = holding_ctrl(&mut on, extra_n);
    holding_ctrl(&mut off, extra_n);
    let mut bitwise = true;
    let mut contacts = 0;
    for k in 0..steps {
        // A slow swing on top, so every joint moves.
        let s = (k as f64 * 1e-3 * 3.0).sin();
        for (i, c) in ctrl.iter().enumerate() {
            on.ctrl_mut()[i] = c * (1.0 + 0.02 * s);
            off.ctrl_mut()[i] = c * (1.0 + 0.02 * s);
        }
        // The twin's way (step1, forces, step2) and mj_step, alternately.
        if k % 2 == 0 {
            on.step1().unwrap();
            off.step1().unwrap();
            on.step2().unwrap();
            off.step2().unwrap();
        } else {
            on.step().unwrap();
            off.step().unwrap();
        }
        assert_eq!(on.ncon(), off.ncon(), "contacts differ at step {k}");
        contacts = contacts.max(off.ncon());
        let same = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
        bitwise &= same(on.qpos(), off.qpos()) && same(on.qvel(), off.qvel());
    }
    assert_eq!(
        off.contact_gating_counts().unwrap().1,
        0,
        "gating off skips nothing"
    );
    (bitwise, contacts, on.contact_gating_counts().unwrap())
}

#[test]
fn contact_gating_is_bitwise_mujoco_with_and_without_contact() {
    // Boom pulled down 20 kN under holding: the bucket starts 5 cm above
    // the floor (gated), hits it and stays on it (MuJoCo's stage, contacts).
    let (bitwise, contacts, (calls, skipped)) = gated_pair([-20000.0, 0.0, 0.0], 1500);
    eprintln!("down: {contacts} contacts at most, {skipped} of {calls} contact stages skipped");
    assert!(contacts > 0, "this motion must touch the floor");
    assert!(bitwise, "gated and ungated steps differ");
    assert!(
        skipped > 0,
        "the bucket starts clear of the floor: some stages are skipped"
    );
    assert!(skipped < calls, "in contact the stage must run");
    // Boom pushed up 3 kN: clear of the floor throughout (holding_ctrl ran
    // mj_forward, so even the first stage has poses to bound from).
    let (bitwise, contacts, (calls, skipped)) = gated_pair([3000.0, 0.0, 0.0], 1500);
    eprintln!("up: {contacts} contacts, {skipped} of {calls} skipped");
    assert_eq!(contacts, 0);
    assert!(bitwise);
    assert_eq!(
        skipped, calls,
        "nothing near the floor: every stage skipped"
    );
}

#[test]
fn a_shared_model_is_never_gated() {
    let lean = Model::load_physics(SCENE).unwrap();
    let mut d = Data::new(&lean).unwrap();
    d.forward().unwrap();
    d.step().unwrap();
    assert_eq!(d.contact_gating_counts(), None);
    assert!(lean.contacts_enabled(), "the model's own flag is untouched");
    // A gated private model reads back its flag unchanged after a step.
    let mut p = Data::with_private_model(&lean).unwrap();
    p.forward().unwrap();
    p.step().unwrap();
    assert_eq!(p.contact_gating_counts(), Some((1, 1)));
    assert!(
        p.model().contacts_enabled(),
        "the gate restores the flag at once"
    );
}

fn shipped_scenarios() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut out = Vec::new();
    for dir in [root.clone(), root.join("paper")] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                out.push(p);
            }
        }
    }
    out.sort();
    assert!(out.len() >= 4, "shipped scenarios: {out:?}");
    out
}

fn twin_metrics(model: &Model, path: &Path, gating: bool) -> (String, (u64, u64)) {
    let loaded = load_scenario(path, &[], None).unwrap();
    let sc = &loaded.scenario;
    let mut twin = Twin::new(model, sc, &sc.controller.kind, &path.display().to_string()).unwrap();
    twin.data_mut().set_contact_gating(gating);
    let steps = (sc.duration / sc.sim.physics_dt).round() as u64;
    for _ in 0..steps {
        twin.step().unwrap();
    }
    let m = twin.metrics(&loaded.stem(), 0.0);
    (
        serde_json::to_string(&m.without_wall_clock()).unwrap(),
        twin.data().contact_gating_counts().unwrap(),
    )
}

/// Every shipped scenario, whole, on the lean model: the metrics with the
/// contact stage gated are those with MuJoCo's stage every step, bit for bit.
#[test]
fn shipped_scenarios_give_the_same_metrics_gated_and_ungated() {
    for path in shipped_scenarios() {
        // Each scenario on its own machine's lean model.
        let mjcf = load_scenario(&path, &[], None).unwrap().mjcf_path;
        let lean = load_physics_model(&mjcf).unwrap();
        let (gated, (calls, skipped)) = twin_metrics(&lean, &path, true);
        let (ungated, _) = twin_metrics(&lean, &path, false);
        eprintln!(
            "{}: {skipped} of {calls} contact stages skipped",
            path.display()
        );
        assert_eq!(gated, ungated, "{}: metrics differ", path.display());
    }
}

/// A logged run steps the lean model; the log describes the full machine:
/// the machine info (URDF bodies, geoms, limits) is the one a twin on the
/// full model gives, and the metrics are the full model's.
#[test]
fn logged_runs_on_the_lean_model_describe_the_full_machine() {
    use imstwin::app::{run_loaded, RunOptions};
    use imstwin::run::{run_scenario, Controllers, Machine};
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/flat-ground.toml");
    let set = ["duration=2.0".to_string(), "snapshots.times=[]".to_string()];
    let loaded = load_scenario(&path, &set, None).unwrap();
    let full = load_model(&loaded.mjcf_path).unwrap();
    let lean = load_physics_model(&loaded.mjcf_path).unwrap();
    let sc = &loaded.scenario;
    let file = loaded.path.display().to_string();
    let on_full = Twin::new(&full, sc, &sc.controller.kind, &file).unwrap();
    let on_lean = Twin::new(&lean, sc, &sc.controller.kind, &file).unwrap();
    let geoms =
        |i: &imstwin::sim::MachineInfo| i.bodies.iter().map(|b| b.geoms.len()).sum::<usize>();
    assert!(
        geoms(on_lean.machine_info()) < geoms(on_full.machine_info()),
        "the lean model lacks the visual geoms"
    );
    assert_eq!(
        format!("{:?}", machine_info_for_logs(&on_lean, &full)),
        format!("{:?}", on_full.machine_info()),
        "the log's machine is the full model's"
    );
    let dir = std::env::temp_dir().join(format!("imstwin-speed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (a_path, b_path) = (dir.join("full.mcap"), dir.join("lean.mcap"));
    fn opts(p: &Path) -> RunOptions<'_> {
        RunOptions {
            mcap: Some(p),
            progress: false,
            stop: None,
            command_line: String::new(),
            trace: false,
            snapshots: false,
            log: Default::default(),
            realtime: false,
        }
    }
    let a = run_loaded(&full, &loaded, &opts(&a_path)).unwrap();
    let machine = Machine {
        physics: &lean,
        full: &full,
    };
    let b = run_scenario(&machine, &loaded, &opts(&b_path), Controllers::Registry).unwrap();
    assert!(a.write_error.is_none() && b.write_error.is_none());
    let json = |m: &imstwin::sim::Metrics| serde_json::to_string(&m.without_wall_clock()).unwrap();
    assert_eq!(json(&a.metrics), json(&b.metrics), "metrics differ");
    assert_eq!(a.mcap_messages, b.mcap_messages);
    let _ = std::fs::remove_dir_all(&dir);
}
