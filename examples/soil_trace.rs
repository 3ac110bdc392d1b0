// Temporary: prints the soil state over a run (not committed).
use imstwin::app::{load_physics_model, load_scenario};
use imstwin::sim::Twin;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let set: Vec<String> = args[2..].to_vec();
    let loaded = load_scenario(std::path::Path::new(&args[1]), &set, None).unwrap();
    let model = load_physics_model(&loaded.mjcf_path).unwrap();
    let sc = &loaded.scenario;
    let mut twin = Twin::new(&model, sc, &sc.controller.kind, "x").unwrap();
    let steps = (sc.duration / sc.sim.physics_dt).round() as u64;
    for k in 0..steps {
        twin.step().unwrap();
        if k % 100 == 0 {
            let s = twin.sample();
            let so = s.soil.unwrap();
            let ed = twin.soil().unwrap().edge();
            let e: Vec<String> = s
                .joints
                .iter()
                .map(|j| format!("{:6.1}", (j.q_rad - j.q_ref_rad).to_degrees()))
                .collect();
            let q: Vec<String> = s
                .joints
                .iter()
                .map(|j| format!("{:6.1}", j.q_ref_rad.to_degrees()))
                .collect();
            print!(
                "err {} ref {} ps {:4.1} ",
                e.join(" "),
                q.join(" "),
                s.supply.pressure_pa / 1e6
            );
            println!("t {:5.2} tip ({:5.2} {:6.3}) d {:5.3} rake {:5.1} beta {:5.1} P {:7.0} F ({:7.0} {:7.0}) bucket {:6.1} heap {:5.1} air {:5.1} cut {:6.3}",
                s.t_s, s.tip_m[0], s.tip_m[2], so.depth_m, so.rake_deg, so.beta_deg, ed.p_n, so.force_n[0], so.force_n[2], so.bucket_kg, so.heap_kg, so.in_air_kg, so.cut_kg);
        }
    }
    let g = twin.soil().unwrap().grid();
    for (name, y) in [("centre", 0.0), ("y=0.3", 0.3), ("y=0.45", 0.45)] {
        let j = g.row(y);
        let row: Vec<String> = (0..g.nx)
            .filter(|i| i % 2 == 0)
            .map(|i| format!("{:5.2}", g.surface(g.idx(i, j))))
            .collect();
        eprintln!(
            "{name}: x from {:.2} step {:.2}: {}",
            g.xc(0),
            2.0 * g.h,
            row.join(" ")
        );
    }
    let m = twin.metrics("x", 1.0);
    println!("{}", serde_json::to_string_pretty(&m.work).unwrap());
}
