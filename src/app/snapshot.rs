//! `imstwin snapshot`: a PNG of the machine at home or at a time of a scenario.

use super::{
    camera_names, command_line, cylinder_glyphs, default_scene, load_model, load_scenario,
    model_error, StopFlag,
};
use crate::error::{Error, Result};
use crate::mujoco::render::Renderer;
use crate::mujoco::{Data, ObjKind};
use crate::output;
use crate::output::Inputs;
use crate::run::{build_twin, Controllers, Machine, Run};
use crate::scenario::Scenario;
use std::path::PathBuf;
use std::sync::atomic::Ordering;

pub struct SnapshotArgs {
    pub scenario: Option<PathBuf>,
    pub out: PathBuf,
    pub width: u32,
    pub height: u32,
    pub time: Option<f64>,
    pub camera: String,
    pub controller: Option<String>,
    pub set: Vec<String>,
    pub stop: StopFlag,
}

pub fn snapshot(a: &SnapshotArgs) -> Result<()> {
    let (loaded, mjcf) = match &a.scenario {
        Some(p) => {
            let loaded = load_scenario(p, &a.set, a.controller.as_deref())?;
            let mjcf = loaded.mjcf_path.clone();
            (Some(loaded), mjcf)
        }
        None => {
            if a.time.is_some() || !a.set.is_empty() || a.controller.is_some() {
                return Err(Error::Usage(
                    "--time, --set and --controller need a scenario".into(),
                ));
            }
            (None, default_scene()?)
        }
    };
    let inputs = match &loaded {
        Some(l) => Inputs::of_run(l)?,
        None => {
            let mut i = Inputs::new();
            i.add_model(&mjcf)?;
            i
        }
    };
    output::classify("--out", &a.out)?;
    let model = load_model(&mjcf)?;
    let default_sc;
    let sc = match &loaded {
        Some(l) => &l.scenario,
        None => {
            default_sc = Scenario::minimal();
            &default_sc
        }
    };
    if model.id(ObjKind::Camera, &a.camera).is_err() {
        return Err(Error::Usage(format!(
            "--camera {}: the model {} has no camera of that name (it has: {})",
            a.camera,
            mjcf.display(),
            camera_names(&model)
        )));
    }
    let (max_w, max_h) = model.offscreen_size();
    if a.width == 0 || a.height == 0 || a.width > max_w || a.height > max_h {
        return Err(Error::Usage(format!(
            "--width {} --height {}: image size {}x{} must be between 1x1 and the model's offscreen buffer {max_w}x{max_h} (offwidth/offheight in {})",
            a.width,
            a.height,
            a.width,
            a.height,
            mjcf.display()
        )));
    }
    if let (Some(l), Some(t)) = (&loaded, a.time) {
        if !(0.0..=l.scenario.duration).contains(&t) {
            return Err(Error::Usage(format!(
                "--time {t}: allowed range is [0, {}] (the scenario's duration)",
                l.scenario.duration
            )));
        }
    }
    let glyphs = cylinder_glyphs(&model, &mjcf, sc).map_err(|e| model_error(&mjcf, e))?;
    let _plan = output::plan(&inputs, &[("--out", &a.out)], &command_line())?;
    let stopped = |t: f64| {
        Error::Stopped(format!(
            "snapshot stopped at t = {t:.3} s of {} s; {} was not written",
            a.time.unwrap_or(0.0),
            a.out.display()
        ))
    };
    let interrupted = |t: f64| -> Result<()> {
        if a.stop.load(Ordering::Relaxed) {
            Err(stopped(t))
        } else {
            Ok(())
        }
    };
    let mut renderer = Renderer::new(&model, a.width, a.height)?;
    interrupted(0.0)?;
    let img = match (&loaded, a.time) {
        (Some(l), t) => {
            let t = t.unwrap_or(0.0);
            let machine = Machine::one(&model);
            let twin = build_twin(&machine, l, &mut Controllers::Registry)?;
            let mut run = Run::start(twin, Vec::new(), &l.stem(), Some(&a.stop), None);
            match run.advance_to(t) {
                Err(Error::Interrupted { time }) => return Err(stopped(time)),
                r => r?,
            }
            // The twin's state drawn on a data of the full model.
            let twin = run.twin();
            let overlay = crate::sim::sample::render_overlay(&twin.scene_setup()?, twin.sample());
            let mut data = Data::new(&model)?;
            data.set_pose(&twin.data().pose())?;
            data.forward()?;
            renderer.render_with(&mut data, Some(&a.camera), &glyphs, &overlay)?
        }
        (None, _) => {
            let mut data = Data::new(&model)?;
            data.forward()?;
            renderer.render(&mut data, Some(&a.camera), &glyphs)?
        }
    };
    interrupted(a.time.unwrap_or(0.0))?;
    let png = img.encode_png()?;
    output::write_atomic(&a.out, &png)?;
    output::print(&format!(
        "wrote {} ({}x{})\n",
        a.out.display(),
        a.width,
        a.height
    ))
}
