//! Realtime pacing as a sink: after each step the run waits until the wall
//! clock has caught up with the twin's time (one simulated second per
//! second), for watching a run live. It only slows the run down: a run
//! slower than real time goes at its own pace.

use super::sink::{Products, Sink, SinkOutput};
use crate::error::Result;
use crate::sim::{Metrics, SceneSetup, Twin};
use std::time::{Duration, Instant};

/// How far the twin may run ahead of the wall clock before the step loop
/// waits [s]: a millisecond, a step of the default physics rate (waits
/// shorter than that cost more than they pace).
pub const REALTIME_SLACK_S: f64 = 1e-3;

/// Holds the step loop to the wall clock.
#[derive(Default)]
pub struct RealtimeSink {
    /// The wall clock at the twin's time `t0_s`.
    started: Option<(Instant, f64)>,
}

impl Sink for RealtimeSink {
    fn name(&self) -> &'static str {
        "realtime pacing"
    }

    fn start(&mut self, twin: &Twin, _scene: Option<&SceneSetup>) -> Result<()> {
        self.started = Some((Instant::now(), twin.time()));
        Ok(())
    }

    fn step(&mut self, twin: &Twin) -> Result<()> {
        let (wall0, t0) = *self.started.get_or_insert((Instant::now(), twin.time()));
        let ahead = (twin.time() - t0) - wall0.elapsed().as_secs_f64();
        if ahead > REALTIME_SLACK_S {
            std::thread::sleep(Duration::from_secs_f64(ahead));
        }
        Ok(())
    }

    fn finish(&mut self, _metrics: &Metrics, _products: &Products) -> Result<SinkOutput> {
        Ok(SinkOutput::None)
    }
}
