//! The commands behind the CLI (kept out of main.rs so tests can call them).

use crate::error::{Error, Result};
use crate::mujoco::render::{CylinderGlyph, Renderer};
use crate::mujoco::{Data, Model, ObjKind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Set by SIGINT/SIGTERM; runs check it every step.
pub type StopFlag = Arc<AtomicBool>;

/// Install SIGINT/SIGTERM handlers that set the returned flag.
pub fn install_signal_handlers() -> StopFlag {
    let flag: StopFlag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    // A second handler cannot be installed (tests call this repeatedly):
    // then the flag simply never trips.
    let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
    flag
}

/// The shipped scene, relative to the crate (for the no-scenario snapshot).
pub fn default_scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("mjcf/scene.xml")
}

pub struct SnapshotArgs {
    pub scenario: Option<PathBuf>,
    pub out: PathBuf,
    pub width: u32,
    pub height: u32,
    pub time: Option<f64>,
    pub camera: String,
    pub controller: Option<String>,
    pub set: Vec<String>,
}

fn load_model(path: &Path) -> Result<Model> {
    Model::from_xml(path).map_err(|source| Error::Model {
        file: path.display().to_string(),
        source,
    })
}

/// Barrel/rod glyphs for the three cylinders: bore and rod [m] per joint.
pub fn cylinder_glyphs(model: &Model, sizes: &[(f64, f64); 3]) -> Result<Vec<CylinderGlyph>> {
    let mut out = Vec::new();
    for (j, name) in ["boom", "arm", "bucket"].iter().enumerate() {
        let cyl = format!("{name}_cyl");
        let t = model.id(ObjKind::Tendon, &cyl)?;
        let [retracted, extended] = model.tendon_range()[t];
        let stroke = extended - retracted;
        let (bore, rod) = sizes[j];
        out.push(CylinderGlyph {
            barrel_site: model.id(ObjKind::Site, &format!("{cyl}_barrel"))?,
            rod_site: model.id(ObjKind::Site, &format!("{cyl}_rod"))?,
            barrel_radius: bore / 2.0 + 0.012,
            rod_radius: rod / 2.0,
            barrel_length: retracted - 0.06,
            rod_length: stroke + 0.08,
        });
    }
    Ok(out)
}

pub fn snapshot(a: &SnapshotArgs) -> Result<()> {
    if a.scenario.is_none() && (a.time.is_some() || !a.set.is_empty() || a.controller.is_some()) {
        return Err(Error::Usage("--time, --set and --controller need a scenario".into()));
    }
    let scene = default_scene();
    let model = load_model(&scene)?;
    let mut data = Data::new(&model)?;
    data.forward()?;
    let glyphs = cylinder_glyphs(&model, &[(0.110, 0.060), (0.095, 0.055), (0.085, 0.050)])?;
    let mut r = Renderer::new(&model, a.width, a.height)?;
    let img = r.render(&mut data, Some(&a.camera), &glyphs)?;
    img.write_png(&a.out).map_err(|e| Error::output(&a.out, e))?;
    println!("wrote {} ({}x{})", a.out.display(), a.width, a.height);
    Ok(())
}
