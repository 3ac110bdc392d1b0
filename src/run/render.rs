//! The render worker as a sink: the scenario's snapshots drawn off the
//! step loop's thread, from copies of the state, with the 3-D scene's
//! overlay; the pictures go to the other sinks at the end.

use super::model_error;
use super::sink::{Products, Sink, SinkOutput};
use crate::error::{Error, Result};
use crate::log::LogLevel;
use crate::mujoco::render::{CylinderGlyph, Overlay, RenderSpec, RenderWorker};
use crate::mujoco::{Model, ObjKind};
use crate::scenario::{LoadedScenario, Scenario};
use crate::sim::discover_joints;
use crate::sim::{Metrics, SceneSetup, Twin};
use std::path::Path;

/// Renders the scenario's snapshots ([`RenderWorker`]).
pub struct RenderSink {
    spec: Option<RenderSpec>,
    /// Snapshot times [s], in order, and the next one due.
    shots: Vec<f64>,
    next: usize,
    scene: Option<SceneSetup>,
    worker: Option<RenderWorker>,
}

impl RenderSink {
    /// The snapshots of `loaded` drawn with the full model `full`. A size
    /// beyond the model's offscreen buffer is bad input.
    pub fn new(full: &Model, loaded: &LoadedScenario) -> Result<RenderSink> {
        let sc = &loaded.scenario;
        let (ow, oh) = full.offscreen_size();
        let (w, h) = (sc.snapshots.width, sc.snapshots.height);
        if w == 0 || h == 0 || w > ow || h > oh {
            return Err(Error::Inconsistent {
                file: loaded.path.display().to_string(),
                message: format!(
                    "snapshots.width/height = {w}x{h}: allowed 1x1 .. {ow}x{oh}, the model's offscreen \
                     buffer (<visual><global offwidth offheight> in the MJCF)"
                ),
            });
        }
        let mut shots = sc.snapshots.times.clone();
        shots.sort_by(f64::total_cmp);
        Ok(RenderSink {
            spec: Some(RenderSpec {
                mjcf: loaded.mjcf_path.clone(),
                width: w,
                height: h,
                camera: Some(sc.snapshots.camera.clone()),
                cylinders: cylinder_glyphs(full, &loaded.mjcf_path, sc)
                    .map_err(|e| model_error(&loaded.mjcf_path, e))?,
            }),
            shots,
            next: 0,
            scene: None,
            worker: None,
        })
    }
}

/// Barrel/rod glyphs for the cylinders of the machine's actuated joints
/// (`mjcf` names the model in messages).
pub fn cylinder_glyphs(
    model: &Model,
    mjcf: &Path,
    scenario: &Scenario,
) -> Result<Vec<CylinderGlyph>> {
    let mut out = Vec::new();
    for ids in discover_joints(model, &mjcf.display().to_string())? {
        let name = model.name(ObjKind::Joint, ids.joint);
        let [retracted, extended] = model.tendon_range()[ids.tendon];
        let c = &scenario.machine.actuator(&name)?.cylinder;
        out.push(CylinderGlyph {
            barrel_site: ids.barrel_site,
            rod_site: ids.rod_site,
            barrel_radius: c.bore_m / 2.0 + 0.012,
            rod_radius: c.rod_m / 2.0,
            barrel_length: retracted - 0.06,
            rod_length: extended - retracted + 0.08,
        });
    }
    Ok(out)
}

impl Sink for RenderSink {
    fn name(&self) -> &'static str {
        "render worker"
    }

    fn needs_scene(&self) -> bool {
        true
    }

    fn start(&mut self, _twin: &Twin, scene: Option<&SceneSetup>) -> Result<()> {
        self.scene = scene.cloned();
        if let Some(spec) = self.spec.take() {
            // The worker loads the model and makes its GL context at once.
            self.worker = Some(RenderWorker::spawn(spec)?);
        }
        Ok(())
    }

    fn step(&mut self, twin: &Twin) -> Result<()> {
        let t = twin.time();
        while self.next < self.shots.len() && t + 1e-9 >= self.shots[self.next] {
            self.next += 1;
            let overlay = match &self.scene {
                Some(s) => crate::sim::sample::render_overlay(s, twin.sample()),
                None => Overlay::default(),
            };
            if let Some(w) = &self.worker {
                w.submit_with(twin.data().pose(), overlay)?; // returns at once
            }
        }
        Ok(())
    }

    fn collect(&mut self, t_end: f64, products: &mut Products) -> Result<()> {
        let Some(worker) = self.worker.take() else {
            return Ok(());
        };
        // The wait for the last pictures is not in the run's wall time.
        let (frames, totals) = worker.finish()?;
        products.notes.push((
            t_end,
            LogLevel::Info,
            format!(
                "snapshots: {} rendered off the step loop in {:.3} s (+{:.3} s context setup)",
                totals.frames, totals.render_s, totals.setup_s
            ),
        ));
        products.pictures.extend(frames);
        Ok(())
    }

    fn finish(&mut self, _metrics: &Metrics, _products: &Products) -> Result<SinkOutput> {
        Ok(SinkOutput::None)
    }

    fn abandon(&mut self) -> SinkOutput {
        self.worker = None;
        SinkOutput::None
    }
}
