//! The progress bar as a sink: simulated milliseconds on stderr.

use super::sink::{Products, Sink, SinkOutput};
use crate::error::Result;
use crate::sim::{Metrics, Sample, Twin};
use std::io::IsTerminal;

/// Steps between two updates of the bar.
const EVERY: u64 = 500;

/// A progress bar over the scenario's duration.
pub struct ProgressSink {
    bar: Option<indicatif::ProgressBar>,
}

impl ProgressSink {
    /// A bar for a run of `duration_s`, when stderr is a terminal.
    pub fn on_terminal(duration_s: f64) -> Option<ProgressSink> {
        if !std::io::stderr().is_terminal() {
            return None;
        }
        Some(Self::with_bar(indicatif::ProgressBar::new(
            (duration_s * 1000.0) as u64,
        )))
    }

    /// A bar drawn nowhere (it updates as on a terminal).
    pub fn hidden(duration_s: f64) -> ProgressSink {
        let bar = indicatif::ProgressBar::hidden();
        bar.set_length((duration_s * 1000.0) as u64);
        Self::with_bar(bar)
    }

    fn with_bar(bar: indicatif::ProgressBar) -> ProgressSink {
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} ms simulated  {elapsed} [{eta}]",
        ) {
            bar.set_style(style);
        }
        ProgressSink { bar: Some(bar) }
    }

    fn clear(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }
}

impl Sink for ProgressSink {
    fn name(&self) -> &'static str {
        "progress bar"
    }

    fn step(&mut self, twin: &Twin) -> Result<()> {
        if let Some(b) = &self.bar {
            if (twin.step_index() - 1).is_multiple_of(EVERY) {
                b.set_position((twin.time() * 1000.0) as u64);
            }
        }
        Ok(())
    }

    fn last(&mut self, _sample: &Sample) -> Result<()> {
        self.clear();
        Ok(())
    }

    fn collect(&mut self, _t_end: f64, _products: &mut Products) -> Result<()> {
        self.clear();
        Ok(())
    }

    fn finish(&mut self, _metrics: &Metrics, _products: &Products) -> Result<SinkOutput> {
        Ok(SinkOutput::None)
    }

    fn abandon(&mut self) -> SinkOutput {
        self.clear();
        SinkOutput::None
    }
}
