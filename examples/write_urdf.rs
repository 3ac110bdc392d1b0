//! Writes the URDF that the MCAP's `/robot_description` carries, built from
//! an MJCF scene: `cargo run --release --example write_urdf -- mjcf/scene.xml out.urdf`.
//! (Joint effort and velocity limits need the hydraulics, so a run's MCAP
//! has them and this file writes 0.)

use std::collections::BTreeMap;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [mjcf, out] = args.as_slice() else {
        eprintln!("usage: write_urdf MJCF OUT.urdf");
        std::process::exit(2);
    };
    let model = imstwin::mujoco::Model::from_xml(mjcf)?;
    let bodies = imstwin::sim::machine::bodies_from_model(&model, &BTreeMap::new());
    let urdf = imstwin::log::urdf::urdf_from_bodies("excavator", &bodies)?;
    std::fs::write(out, urdf)?;
    Ok(())
}
