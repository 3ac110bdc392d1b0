//! The decimated in-memory trace as a sink (compare's plots).

use super::sink::{Products, Sink, SinkOutput};
use crate::error::Result;
use crate::log::Trace;
use crate::sim::{Metrics, Sample, Twin};

/// Keeps a [`Trace`] of the run.
#[derive(Default)]
pub struct TraceSink {
    trace: Trace,
}

impl Sink for TraceSink {
    fn name(&self) -> &'static str {
        "trace"
    }

    fn start(&mut self, twin: &Twin, _scene: Option<&crate::sim::SceneSetup>) -> Result<()> {
        let info = twin.machine_info();
        self.trace = Trace::new(info.joint_names.clone(), info.cylinder_names.clone());
        Ok(())
    }

    fn step(&mut self, twin: &Twin) -> Result<()> {
        self.trace.record(twin.sample());
        Ok(())
    }

    fn last(&mut self, sample: &Sample) -> Result<()> {
        self.trace.record(sample);
        Ok(())
    }

    fn finish(&mut self, _metrics: &Metrics, _products: &Products) -> Result<SinkOutput> {
        Ok(SinkOutput::Trace(std::mem::take(&mut self.trace)))
    }
}
