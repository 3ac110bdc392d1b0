//! The MCAP recorder as a sink: the run's log, written to `NAME.partial`
//! and renamed onto `NAME` once finished (for a device or FIFO, kept in a
//! temporary file and copied in: the output layer decides, `output.rs`),
//! its message count read back from the finished data. In the encoding its
//! [`LogOptions`] say, every message also to their live view; with a live
//! view and no file, the same messages go to the live view only.

use super::sink::{Products, Sink, SinkOutput};
use crate::description::BodyInfo;
use crate::error::{Error, Result};
use crate::log::recorder::{LogOptions, LIVE_ONLY};
use crate::log::{LogLevel, Recorder};
use crate::mujoco::render::Frame;
use crate::mujoco::Model;
use crate::output::{self, Destination};
use crate::scenario::LoadedScenario;
use crate::sim::machine::bodies_from_model;
use crate::sim::{MachineInfo, Metrics, Sample, SceneSetup, Twin};
use std::path::{Path, PathBuf};

/// The name of the MCAP recorder's sink (its failures are the run's
/// `write_error`).
pub const MCAP_SINK: &str = "MCAP";

/// The name of the sink of a log that goes to a live view only.
pub const LIVE_SINK: &str = "live view";

/// Writes the run's MCAP ([`Recorder`]), with the 3-D scene, the pictures
/// and log lines of the other sinks, and the metrics at the end.
pub struct RecorderSink {
    /// The MCAP; `None`: the live view only.
    dest: Option<PathBuf>,
    /// Where the data goes until it is complete (made at the start).
    destination: Option<Destination>,
    partial: PathBuf,
    loaded: LoadedScenario,
    /// The bodies of the full model when the twin steps the lean one: the
    /// URDF's geometry comes from them.
    full_bodies: Option<Vec<BodyInfo>>,
    command_line: String,
    options: LogOptions,
    recorder: Option<Recorder>,
}

impl RecorderSink {
    /// The MCAP of `loaded`'s run at `dest`; `full`, the full model of the
    /// MJCF when the twin steps its lean model.
    pub fn new(
        dest: &Path,
        loaded: &LoadedScenario,
        full: Option<&Model>,
        command_line: &str,
    ) -> RecorderSink {
        RecorderSink {
            dest: Some(dest.to_path_buf()),
            destination: None,
            partial: output::partial_path(dest),
            loaded: loaded.clone(),
            full_bodies: full.map(|m| bodies_from_model(m, &Default::default())),
            command_line: command_line.to_string(),
            options: LogOptions::default(),
            recorder: None,
        }
    }

    /// The log of `loaded`'s run to the live view of `options` only, no
    /// file (`options.live` must be set for it to go anywhere).
    pub fn live_only(
        loaded: &LoadedScenario,
        full: Option<&Model>,
        command_line: &str,
        options: LogOptions,
    ) -> RecorderSink {
        RecorderSink {
            dest: None,
            destination: None,
            partial: PathBuf::from(LIVE_ONLY),
            loaded: loaded.clone(),
            full_bodies: full.map(|m| bodies_from_model(m, &Default::default())),
            command_line: command_line.to_string(),
            options,
            recorder: None,
        }
    }

    /// Written as `options` say (encoding, live view) instead of JSON.
    pub fn with_options(mut self, options: LogOptions) -> RecorderSink {
        self.options = options;
        self
    }

    fn err(&self, e: crate::log::LogError) -> Error {
        Error::output(&self.partial, e)
    }

    fn recorder(&mut self) -> Result<&mut Recorder> {
        match self.recorder.as_mut() {
            Some(r) => Ok(r),
            None => Err(Error::output(&self.partial, "the log was not started")),
        }
    }
}

/// The twin's [`MachineInfo`] with the geometry of the URDF from `full`
/// (the twin may step the lean model, which lacks the visual geoms);
/// bodies, joints, limits and masses stay the twin's, which are `full`'s
/// when the two have the same physics.
pub fn machine_info_for_logs(twin: &Twin, full: &Model) -> MachineInfo {
    with_geometry(twin, &bodies_from_model(full, &Default::default()))
}

fn with_geometry(twin: &Twin, full_bodies: &[BodyInfo]) -> MachineInfo {
    let mut info = twin.machine_info().clone();
    for (b, f) in info.bodies.iter_mut().zip(full_bodies) {
        b.geoms.clone_from(&f.geoms);
    }
    info
}

impl Sink for RecorderSink {
    fn name(&self) -> &'static str {
        match self.dest {
            Some(_) => MCAP_SINK,
            None => LIVE_SINK,
        }
    }

    fn needs_scene(&self) -> bool {
        true
    }

    fn start(&mut self, twin: &Twin, scene: Option<&SceneSetup>) -> Result<()> {
        let info = match &self.full_bodies {
            Some(bodies) => with_geometry(twin, bodies),
            None => twin.machine_info().clone(),
        };
        if let Some(dest) = &self.dest {
            let destination = Destination::new(dest)?;
            self.partial = destination.partial().to_path_buf();
            self.destination = Some(destination);
        }
        let file = self.dest.is_some().then_some(self.partial.as_path());
        let mut r = Recorder::create_with_options(
            file,
            &info,
            &self.loaded,
            &self.loaded.scenario.controller.kind,
            &self.command_line,
            &self.options,
        )
        .map_err(|e| self.err(e))?;
        if let Some(s) = scene {
            if let Err(e) = r.set_scene(s.clone()) {
                self.recorder = Some(r);
                return Err(self.err(e));
            }
        }
        self.recorder = Some(r);
        Ok(())
    }

    fn step(&mut self, twin: &Twin) -> Result<()> {
        let r = self.recorder()?.record(twin.sample());
        r.map_err(|e| self.err(e))
    }

    fn last(&mut self, sample: &Sample) -> Result<()> {
        let r = self.recorder()?.record(sample);
        r.map_err(|e| self.err(e))
    }

    fn finish(&mut self, metrics: &Metrics, products: &Products) -> Result<SinkOutput> {
        let Some(mut r) = self.recorder.take() else {
            return Err(Error::output(&self.partial, "the log was not started"));
        };
        let written = (|| {
            // The pictures and the other sinks' lines in time order (a
            // picture before a line of the same instant: the render
            // worker's summary follows its pictures), so /log is in time
            // order.
            for item in in_time_order(&products.pictures, &products.notes) {
                match item {
                    Product::Picture(f) => match &f.png {
                        Ok(png) => r.snapshot(f.time, png.clone())?,
                        Err(e) => {
                            r.log(f.time, LogLevel::Warning, &format!("snapshot failed: {e}"))?
                        }
                    },
                    Product::Note(t, level, text) => r.log(t, level, text)?,
                }
            }
            r.finish(metrics.duration_s, metrics).map(|_| ())
        })();
        written.map_err(|e| self.err(e))?;
        if self.dest.is_none() {
            return Ok(SinkOutput::None);
        }
        let messages = mcap_message_count(&self.partial);
        let Some(destination) = self.destination.take() else {
            return Err(Error::output(&self.partial, "the log was not started"));
        };
        let path = destination.commit()?;
        Ok(SinkOutput::Mcap { path, messages })
    }

    fn abandon(&mut self) -> SinkOutput {
        // Dropping the recorder finishes what it can of the file.
        self.recorder = None;
        if self.dest.is_none() {
            return SinkOutput::None;
        }
        SinkOutput::McapPartial {
            path: output::keep_partial(&self.partial),
        }
    }

    fn failure_mark(&self) -> Option<&'static str> {
        // A live view's failure loses no data of the run.
        self.dest.as_ref().map(|_| "writing the MCAP failed")
    }
}

/// A picture or a log line of the other sinks.
enum Product<'a> {
    Picture(&'a Frame),
    Note(f64, LogLevel, &'a str),
}

/// `pictures` (in time order) and `notes` merged in time order, a picture
/// before a note of the same instant; notes of one instant in the order
/// they were made.
fn in_time_order<'a>(
    pictures: &'a [Frame],
    notes: &'a [(f64, LogLevel, String)],
) -> Vec<Product<'a>> {
    let mut notes: Vec<&(f64, LogLevel, String)> = notes.iter().collect();
    notes.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut pictures: Vec<&Frame> = pictures.iter().collect();
    pictures.sort_by(|a, b| a.time.total_cmp(&b.time));
    let (mut p, mut n) = (
        pictures.into_iter().peekable(),
        notes.into_iter().peekable(),
    );
    let mut out = Vec::new();
    loop {
        let picture_first = match (p.peek(), n.peek()) {
            (Some(f), Some(note)) => f.time <= note.0,
            (Some(_), None) => true,
            (None, Some(_)) => false,
            (None, None) => break,
        };
        if picture_first {
            out.extend(p.next().map(Product::Picture));
        } else {
            out.extend(n.next().map(|(t, l, s)| Product::Note(*t, *l, s.as_str())));
        }
    }
    out
}

/// The number of messages in a finished MCAP, from its statistics record.
pub fn mcap_message_count(path: &Path) -> Result<u64> {
    let bytes = crate::input::read(path, crate::input::MAX_MCAP_BYTES)
        .map_err(|e| Error::output(path, e))?;
    let summary = mcap::Summary::read(&bytes)
        .map_err(|e| Error::output(path, e))?
        .and_then(|s| s.stats)
        .ok_or_else(|| Error::output(path, "the finished MCAP has no statistics record"))?;
    Ok(summary.message_count)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(time: f64) -> Frame {
        Frame {
            time,
            png: Ok(Vec::new()),
            render_s: 0.0,
        }
    }

    #[test]
    fn pictures_and_notes_go_to_the_log_in_time_order() {
        let pictures = [frame(1.0), frame(3.0)];
        let notes = [
            (3.0, LogLevel::Info, "summary".to_string()),
            (0.0, LogLevel::Warning, "start".to_string()),
            (2.0, LogLevel::Info, "middle".to_string()),
            (3.0, LogLevel::Info, "after the summary".to_string()),
        ];
        let order: Vec<String> = in_time_order(&pictures, &notes)
            .into_iter()
            .map(|p| match p {
                Product::Picture(f) => format!("picture {}", f.time),
                Product::Note(t, _, s) => format!("{s} {t}"),
            })
            .collect();
        assert_eq!(
            order,
            [
                "start 0",
                "picture 1",
                "middle 2",
                "picture 3",
                "summary 3",
                "after the summary 3"
            ]
        );
    }
}
