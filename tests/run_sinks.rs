//! The run's promise (docs/data-safety.md): a run that starts finishes its
//! outputs and returns its metrics, whichever of its sinks fails and when.
//! Each kind of sink (the MCAP recorder, the trace, the render worker, the
//! progress bar) is made to fail at each phase (start, a step, the last
//! sample, the end), by a wrapper that returns an error instead of calling
//! it, and where the real part can be broken (an MCAP path that cannot be
//! created, a render worker whose MJCF is gone) it is broken for real. The
//! other sinks' outputs must be complete and the metrics those of a run
//! without sinks, bit for bit, marked `failure` only for the MCAP.

mod common;

use imstwin::app::{load_model, load_physics_model, load_scenario};
use imstwin::error::Error;
use imstwin::log::Trace;
use imstwin::run::{
    build_twin, Controllers, Machine, Products, ProgressSink, RecorderSink, RenderSink, Run,
    RunOutcome, Sink, SinkOutput, TraceSink, MCAP_SINK,
};
use imstwin::scenario::LoadedScenario;
use imstwin::sim::{Metrics, Sample, SceneSetup, Twin};
use std::path::{Path, PathBuf};

/// Where a wrapped sink fails.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    Start,
    /// At this step (1-based).
    Step(u64),
    Last,
    Collect,
    Finish,
}

const PHASES: [Phase; 5] = [
    Phase::Start,
    Phase::Step(100),
    Phase::Last,
    Phase::Collect,
    Phase::Finish,
];

/// `inner`, failing at `at` with an injected error.
struct Faulty<S> {
    inner: S,
    at: Phase,
    steps: u64,
}

fn injected() -> Error {
    Error::Output {
        path: "(injected)".into(),
        message: "injected failure".into(),
    }
}

impl<S: Sink> Sink for Faulty<S> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn needs_scene(&self) -> bool {
        self.inner.needs_scene()
    }
    fn start(&mut self, twin: &Twin, scene: Option<&SceneSetup>) -> Result<(), Error> {
        if self.at == Phase::Start {
            return Err(injected());
        }
        self.inner.start(twin, scene)
    }
    fn step(&mut self, twin: &Twin) -> Result<(), Error> {
        self.steps += 1;
        if self.at == Phase::Step(self.steps) {
            return Err(injected());
        }
        self.inner.step(twin)
    }
    fn last(&mut self, sample: &Sample) -> Result<(), Error> {
        if self.at == Phase::Last {
            return Err(injected());
        }
        self.inner.last(sample)
    }
    fn collect(&mut self, t_end: f64, products: &mut Products) -> Result<(), Error> {
        if self.at == Phase::Collect {
            return Err(injected());
        }
        self.inner.collect(t_end, products)
    }
    fn finish(&mut self, metrics: &Metrics, products: &Products) -> Result<SinkOutput, Error> {
        if self.at == Phase::Finish {
            return Err(injected());
        }
        self.inner.finish(metrics, products)
    }
    fn abandon(&mut self) -> SinkOutput {
        self.inner.abandon()
    }
    fn failure_mark(&self) -> Option<&'static str> {
        self.inner.failure_mark()
    }
}

fn faulty<S: Sink>(inner: S, at: Phase) -> Faulty<S> {
    Faulty {
        inner,
        at,
        steps: 0,
    }
}

/// The test's scenario: 0.4 s of flat ground, one snapshot at 0.2 s.
struct Setup {
    loaded: LoadedScenario,
    full: imstwin::mujoco::Model,
    lean: imstwin::mujoco::Model,
}

fn setup() -> Setup {
    let set = [
        "duration=0.4".to_string(),
        "snapshots.times=[0.2]".to_string(),
        "snapshots.width=160".to_string(),
        "snapshots.height=120".to_string(),
    ];
    let loaded = load_scenario(&common::scenario("flat-ground.toml"), &set, None).unwrap();
    let full = load_model(&loaded.mjcf_path).unwrap();
    let lean = load_physics_model(&loaded.mjcf_path).unwrap();
    Setup { loaded, full, lean }
}

impl Setup {
    fn machine(&self) -> Machine<'_> {
        Machine {
            physics: &self.lean,
            full: &self.full,
        }
    }

    fn run(&self, sinks: Vec<Box<dyn Sink + '_>>) -> RunOutcome {
        let twin = build_twin(&self.machine(), &self.loaded, &mut Controllers::Registry).unwrap();
        let mut run = Run::start(twin, sinks, &self.loaded.stem(), None, None);
        run.to_end();
        run.finish()
    }

    fn recorder(&self, dest: &Path) -> RecorderSink {
        RecorderSink::new(dest, &self.loaded, Some(&self.full), "test")
    }

    fn render(&self) -> RenderSink {
        RenderSink::new(&self.full, &self.loaded).unwrap()
    }
}

/// The metrics without the wall clock and the failure mark, as JSON.
fn plain(m: &Metrics) -> String {
    let mut m = m.without_wall_clock();
    m.failure = None;
    serde_json::to_string(&m).unwrap()
}

/// The topics of a finished MCAP and how many messages each has, and the
/// texts on /log.
fn read_mcap(path: &Path) -> (std::collections::BTreeMap<String, usize>, Vec<String>) {
    let bytes = std::fs::read(path).unwrap();
    let mut topics = std::collections::BTreeMap::new();
    let mut logs = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        *topics.entry(m.channel.topic.clone()).or_insert(0) += 1;
        if m.channel.topic == "/log" {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            logs.push(v["message"].as_str().unwrap_or_default().to_string());
        }
    }
    (topics, logs)
}

/// A run with every sink, none failing: the reference.
struct Clean {
    metrics: String,
    topics: std::collections::BTreeMap<String, usize>,
    trace: Trace,
}

/// The clean run, with the render worker or without.
fn clean(s: &Setup, dir: &Path, render: bool) -> Clean {
    let dest = dir.join("clean.mcap");
    let mut sinks: Vec<Box<dyn Sink>> = vec![Box::new(s.recorder(&dest))];
    if render {
        sinks.push(Box::new(s.render()));
    }
    sinks.push(Box::new(TraceSink::default()));
    sinks.push(Box::new(ProgressSink::hidden(0.4)));
    let o = s.run(sinks);
    assert!(o.write_error.is_none() && o.failures.is_empty() && o.warnings.is_empty());
    assert!(o.metrics.failure.is_none(), "{:?}", o.metrics.failure);
    let (topics, _) = read_mcap(&dest);
    assert_eq!(topics.contains_key("/snapshot"), render, "{topics:?}");
    // No sinks at all: the same metrics.
    let bare = s.run(Vec::new());
    assert_eq!(plain(&bare.metrics), plain(&o.metrics));
    Clean {
        metrics: plain(&o.metrics),
        topics,
        trace: o.trace.unwrap(),
    }
}

fn same_trace(a: &Trace, b: &Trace) {
    assert_eq!(a.t, b.t);
    assert_eq!(a.p_s_mpa, b.p_s_mpa);
    assert_eq!(a.joints.len(), b.joints.len());
    for (x, y) in a.joints.iter().zip(&b.joints) {
        assert_eq!(x.q_deg, y.q_deg);
    }
}

#[test]
fn a_failing_mcap_recorder_leaves_the_other_outputs_and_marked_metrics() {
    let s = setup();
    let dir = common::temp_dir("sinks-mcap");
    let c = clean(&s, &dir, false);
    for at in PHASES {
        let dest = dir.join(format!("{at:?}.mcap"));
        let o = s.run(vec![
            Box::new(faulty(s.recorder(&dest), at)),
            Box::new(TraceSink::default()),
            Box::new(ProgressSink::hidden(0.4)),
        ]);
        assert_eq!(plain(&o.metrics), c.metrics, "{at:?}");
        let e = o
            .write_error
            .as_ref()
            .expect("the MCAP failure is the run's write error");
        assert!(e.to_string().contains("injected failure"), "{at:?}: {e}");
        let f = o.metrics.failure.as_deref().unwrap_or_default();
        assert!(
            f.starts_with("writing the MCAP failed: ") && f.contains("injected failure"),
            "{at:?}: {f}"
        );
        assert!(o.failures.is_empty(), "{at:?}: {:?}", o.failures);
        same_trace(o.trace.as_ref().unwrap(), &c.trace);
        assert!(
            !dest.exists(),
            "{at:?}: a failed MCAP is not renamed onto its name"
        );
        // What was written is left as NAME.partial, a finished MCAP.
        match at {
            Phase::Start => assert!(o.mcap_partial.is_none(), "{at:?}"),
            _ => {
                let p = o.mcap_partial.clone().expect("the partial MCAP");
                let (topics, _) = read_mcap(&p);
                assert!(topics.contains_key("/tf"), "{at:?}: {topics:?}");
            }
        }
    }
    // For real: the MCAP cannot be created (its folder's place is a file;
    // a folder that does not exist is made by the output layer).
    std::fs::write(dir.join("not-a-folder"), b"a file").unwrap();
    let o = s.run(vec![
        Box::new(s.recorder(&dir.join("not-a-folder/run.mcap"))),
        Box::new(TraceSink::default()),
    ]);
    assert_eq!(plain(&o.metrics), c.metrics);
    assert!(o.write_error.is_some() && o.metrics.failure.is_some());
    same_trace(o.trace.as_ref().unwrap(), &c.trace);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_failing_trace_render_worker_or_progress_bar_leaves_the_mcap_and_the_metrics() {
    let s = setup();
    let dir = common::temp_dir("sinks-other");
    // The pictures cost a GL context per run: the render worker runs only
    // where it is the one failing.
    let with_render = clean(&s, &dir, true);
    let without = clean(&s, &dir, false);
    for kind in ["trace", "render worker", "progress bar"] {
        let c = if kind == "render worker" {
            &with_render
        } else {
            &without
        };
        for at in PHASES {
            let dest = dir.join(format!("{}-{at:?}.mcap", kind.replace(' ', "_")));
            let wrap = |k: &str, sink: Box<dyn Sink + 'static>| -> Box<dyn Sink> {
                if k == kind {
                    Box::new(faulty(sink, at))
                } else {
                    sink
                }
            };
            let mut sinks = vec![Box::new(s.recorder(&dest)) as Box<dyn Sink>];
            if kind == "render worker" {
                sinks.push(wrap(kind, Box::new(s.render())));
            }
            sinks.push(wrap("trace", Box::<TraceSink>::default()));
            sinks.push(wrap("progress bar", Box::new(ProgressSink::hidden(0.4))));
            let o = s.run(sinks);
            let what = format!("{kind} failing at {at:?}");
            // Only the MCAP marks the metrics.
            assert_eq!(plain(&o.metrics), c.metrics, "{what}");
            assert!(
                o.metrics.failure.is_none(),
                "{what}: {:?}",
                o.metrics.failure
            );
            assert!(o.write_error.is_none(), "{what}: {:?}", o.write_error);
            assert_eq!(o.failures.len(), 1, "{what}: {:?}", o.failures);
            assert_eq!(o.failures[0].sink, kind);
            assert!(o.failures[0].mark.is_none());
            // The MCAP is finished, with every topic of the clean run, and
            // says which sink failed (unless the failure came at the end,
            // after the MCAP, fed first, was finished).
            let (topics, logs) = read_mcap(&dest);
            let lost_pictures = kind == "render worker" && at != Phase::Finish;
            for (topic, n) in &c.topics {
                match topic.as_str() {
                    "/snapshot" if lost_pictures => assert!(!topics.contains_key(topic), "{what}"),
                    "/log" => {}
                    _ => assert_eq!(topics.get(topic), Some(n), "{what}: {topic}"),
                }
            }
            let said = logs
                .iter()
                .any(|l| l.starts_with(&format!("the {kind} failed: ")));
            assert_eq!(said, at != Phase::Finish, "{what}: {logs:?}");
            // The trace is whole unless it failed (then there is none).
            match (kind, o.trace.as_ref()) {
                ("trace", None) => {}
                ("trace", Some(_)) => panic!("{what}: a trace"),
                (_, Some(t)) => same_trace(t, &c.trace),
                (_, None) => panic!("{what}: no trace"),
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_render_worker_that_cannot_load_its_model_leaves_a_warning_and_the_rest() {
    let s = setup();
    let dir = common::temp_dir("sinks-render");
    let c = clean(&s, &dir, false);
    let mut gone = s.loaded.clone();
    gone.mjcf_path = dir.join("no-such-scene.xml");
    let render = RenderSink::new(&s.full, &gone).unwrap();
    let dest = dir.join("run.mcap");
    let o = s.run(vec![
        Box::new(s.recorder(&dest)),
        Box::new(render),
        Box::new(TraceSink::default()),
    ]);
    assert_eq!(plain(&o.metrics), c.metrics);
    assert!(o.metrics.failure.is_none() && o.write_error.is_none() && o.failures.is_empty());
    assert_eq!(o.warnings.len(), 1, "{:?}", o.warnings);
    assert!(
        o.warnings[0].starts_with("1 of 1 snapshots failed"),
        "{:?}",
        o.warnings
    );
    let (topics, logs) = read_mcap(&dest);
    assert!(!topics.contains_key("/snapshot"));
    assert!(
        logs.iter().any(|l| l.starts_with("snapshot failed: ")),
        "{logs:?}"
    );
    same_trace(o.trace.as_ref().unwrap(), &c.trace);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A sink whose finished MCAP's message count cannot be read back.
struct Uncounted(PathBuf);

impl Sink for Uncounted {
    fn name(&self) -> &'static str {
        MCAP_SINK
    }
    fn step(&mut self, _twin: &Twin) -> Result<(), Error> {
        Ok(())
    }
    fn finish(&mut self, _m: &Metrics, _p: &Products) -> Result<SinkOutput, Error> {
        Ok(SinkOutput::Mcap {
            path: self.0.clone(),
            messages: imstwin::run::mcap_message_count(&self.0),
        })
    }
}

#[test]
fn an_mcap_whose_count_cannot_be_read_back_is_a_warning_not_a_lost_run() {
    let s = setup();
    let dir = common::temp_dir("sinks-count");
    let c = clean(&s, &dir, false);
    let o = s.run(vec![
        Box::new(Uncounted(dir.join("not-written.mcap"))),
        Box::new(TraceSink::default()),
    ]);
    assert_eq!(plain(&o.metrics), c.metrics);
    assert!(o.metrics.failure.is_none() && o.write_error.is_none());
    assert_eq!(o.warnings.len(), 1, "{:?}", o.warnings);
    assert!(o.warnings[0].contains("message count"), "{:?}", o.warnings);
    same_trace(o.trace.as_ref().unwrap(), &c.trace);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The replay (`imstwin replay`, docs/calibration.md) runs on the same
/// `Run`: its MCAP recorder failing at any phase leaves the replayed
/// signals and the metrics those of a replay without an MCAP, bit for bit,
/// the metrics marked; for real, on the command line, an MCAP that cannot
/// be made still leaves fit.json, fit.md, the plots and metrics.json
/// (the failure named; a folder where the file goes is bad input, exit 2).
#[test]
fn a_failing_mcap_recorder_of_a_replay_leaves_its_signals_fit_and_metrics() {
    use imstwin::replay::command::read_inputs;
    use imstwin::replay::drive::Replayer;
    let mcap = common::run_to_mcap("sinks-replay", "flat-ground.toml", "0.3", "[]");
    let dir = mcap.parent().unwrap().to_path_buf();
    let map = common::root().join("scenarios/calibration/twin-mcap.map.toml");
    let (map_file, log, mjcf) = read_inputs(&mcap, &map, &[]).unwrap();
    let lean = load_physics_model(&mjcf).unwrap();
    let full = load_model(&mjcf).unwrap();
    let rep = Replayer::new(map_file, log, &lean).unwrap();
    let loaded = rep.scenario(&[]).unwrap();
    let (clean_sim, clean) = rep.replay_with(&loaded, rep.twin(&loaded).unwrap(), Vec::new(), None);
    assert!(clean.stopped.is_none() && clean_sim.failure.is_none());
    assert!(clean_sim.t.len() > 250, "{} samples", clean_sim.t.len());
    for at in PHASES {
        let dest = dir.join(format!("replay-{at:?}.mcap"));
        let recorder = RecorderSink::new(&dest, &loaded, Some(&full), "test");
        let (sim, o) = rep.replay_with(
            &loaded,
            rep.twin(&loaded).unwrap(),
            vec![Box::new(faulty(recorder, at))],
            None,
        );
        assert_eq!(sim.t, clean_sim.t, "{at:?}");
        assert_eq!(sim.x, clean_sim.x, "{at:?}");
        assert_eq!(sim.p_a, clean_sim.p_a, "{at:?}");
        assert_eq!(sim.p_s, clean_sim.p_s, "{at:?}");
        assert!(sim.failure.is_none(), "{at:?}: {:?}", sim.failure);
        assert_eq!(plain(&o.metrics), plain(&clean.metrics), "{at:?}");
        let e = o
            .write_error
            .as_ref()
            .expect("the MCAP failure is the write error");
        assert!(e.to_string().contains("injected failure"), "{at:?}: {e}");
        let f = o.metrics.failure.as_deref().unwrap_or_default();
        assert!(f.starts_with("writing the MCAP failed: "), "{at:?}: {f}");
        assert!(!dest.exists(), "{at:?}");
    }
    // The command: the twin's MCAP's place in the output folder is taken
    // by a folder, so the recorder fails at its start.
    let out = dir.join("replay-out");
    std::fs::create_dir_all(out.join("replay.twin.mcap")).unwrap();
    let (code, stdout, stderr) = common::run_cli(&[
        "replay",
        mcap.to_str().unwrap(),
        "--map",
        map.to_str().unwrap(),
        "--out-dir",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stdout}\n{stderr}");
    assert!(
        stderr.contains("writing the MCAP failed") && stderr.contains("metrics.json"),
        "{stderr}"
    );
    assert!(!out.join("replay.mcap").exists());
    for f in ["fit.json", "fit.md", "overlay_boom.png", "metrics.json"] {
        assert!(out.join(f).is_file(), "{f} missing: {stderr}");
    }
    let m: Metrics =
        serde_json::from_slice(&std::fs::read(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(plain(&m), plain(&clean.metrics));
    assert!(m.failure.unwrap().starts_with("writing the MCAP failed: "));
    let fit: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("fit.json")).unwrap()).unwrap();
    assert!(fit["failure"].is_null() && fit["signals"].as_array().unwrap().len() > 3);
    let _ = std::fs::remove_dir_all(&dir);
}
