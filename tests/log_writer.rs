//! The MCAP writer thread (issue 14): what it writes is what the inline
//! writer writes, record for record (same messages, order, sequence
//! numbers, chunks, attachments, summary), and its failures behave as the
//! inline writer's do: a full disk reaches the caller as the same error
//! soon after, a panic on the thread is an error and not a hang, and a
//! recorder dropped while the step loop unwinds leaves a finished file.

mod common;

use imstwin::app::{load_model, load_scenario};
use imstwin::log::foxglove::{SceneUpdate, Timestamp};
use imstwin::log::recorder::{WRITER_BATCH, WRITER_QUEUE};
use imstwin::log::scene::{round_scene, work_scene};
use imstwin::log::scene_schedule::SCENE_HZ;
use imstwin::log::{LogLevel, McapSink, Recorder, WriteMode};
use imstwin::mujoco::Model;
use imstwin::scenario::LoadedScenario;
use imstwin::sim::disturbance::payload_box_m;
use imstwin::sim::{Sample, Twin};
use std::io::{Cursor, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

const MODES: [WriteMode; 2] = [WriteMode::Inline, WriteMode::Thread];

/// A scenario, its model and a twin on it.
struct Run {
    loaded: LoadedScenario,
    model: Model,
}

impl Run {
    fn new(name: &str) -> Run {
        let loaded = load_scenario(&common::scenario(name), &[], None).unwrap();
        let model = load_model(&loaded.mjcf_path).unwrap();
        Run { loaded, model }
    }

    fn twin(&self) -> Twin {
        let sc = &self.loaded.scenario;
        Twin::new(&self.model, sc, &sc.controller.kind, "test").unwrap()
    }

    /// `steps` samples of a fresh twin (the same for every call).
    fn samples(&self, steps: usize) -> Vec<Sample> {
        let mut twin = self.twin();
        (0..steps)
            .map(|_| {
                twin.step().unwrap();
                twin.sample().clone()
            })
            .collect()
    }
}

/// Every record of an MCAP as text, the two wall-clock fields (metadata
/// `wall_clock_start_utc`, an attachment's create time) and the CRCs over
/// them (data end, summary) blanked.
fn records(bytes: &[u8]) -> Vec<String> {
    use mcap::records::Record;
    let reader = mcap::read::LinearReader::new_with_options(
        bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    )
    .unwrap();
    let mut out = Vec::new();
    for r in reader {
        let r = match r {
            Ok(r) => r,
            Err(_) => break,
        };
        let text = match r {
            Record::Metadata(mut m) => {
                let clock = m.metadata.remove("wall_clock_start_utc");
                assert!(clock.is_some(), "the metadata has its wall clock");
                format!("{:?}", Record::Metadata(m))
            }
            Record::Attachment {
                mut header, data, ..
            } => {
                header.create_time = 0;
                format!("Attachment {header:?} {data:?}")
            }
            Record::AttachmentIndex(mut a) => {
                a.create_time = 0;
                format!("{:?}", Record::AttachmentIndex(a))
            }
            Record::DataEnd(_) => "DataEnd".to_string(),
            Record::Footer(mut f) => {
                f.summary_crc = 0;
                format!("{:?}", Record::Footer(f))
            }
            r => format!("{r:?}"),
        };
        out.push(text);
    }
    out
}

/// The messages of an MCAP: (topic, sequence, log time, data).
fn messages(bytes: &[u8]) -> Vec<(String, u32, u64, Vec<u8>)> {
    let Ok(stream) =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
    else {
        return Vec::new();
    };
    stream
        .map_while(|m| m.ok())
        .map(|m| {
            (
                m.channel.topic.clone(),
                m.sequence,
                m.log_time,
                m.data.into_owned(),
            )
        })
        .collect()
}

/// A sink in memory; fails like a full disk past `limit` bytes, or panics
/// there (once; later writes fail) when `panic` is set.
#[derive(Clone)]
struct MemSink {
    data: Arc<Mutex<Cursor<Vec<u8>>>>,
    limit: u64,
    panic: bool,
    panicked: Arc<Mutex<bool>>,
}

impl MemSink {
    fn new(limit: u64, panic: bool) -> MemSink {
        MemSink {
            data: Arc::new(Mutex::new(Cursor::new(Vec::new()))),
            limit,
            panic,
            panicked: Arc::new(Mutex::new(false)),
        }
    }
    fn bytes(&self) -> Vec<u8> {
        self.data.lock().unwrap().get_ref().clone()
    }
}

impl Write for MemSink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let mut c = self.data.lock().unwrap_or_else(|p| p.into_inner());
        if c.position() + buf.len() as u64 > self.limit {
            let mut once = self.panicked.lock().unwrap_or_else(|p| p.into_inner());
            if self.panic && !*once {
                *once = true;
                drop(once);
                drop(c);
                panic!("the test sink panics past {} bytes", self.limit);
            }
            return Err(std::io::Error::from_raw_os_error(28)); // ENOSPC
        }
        c.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}
impl Seek for MemSink {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        self.data.lock().unwrap_or_else(|p| p.into_inner()).seek(to)
    }
}
impl McapSink for MemSink {
    fn sync(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn recorder(
    run: &Run,
    twin: &Twin,
    sink: Option<MemSink>,
    path: &Path,
    mode: WriteMode,
) -> Recorder {
    let r = match sink {
        Some(s) => Recorder::with_sink(
            Box::new(s),
            path,
            twin.machine_info(),
            &run.loaded,
            "c1",
            "test",
            mode,
        ),
        None => Recorder::create_with(path, twin.machine_info(), &run.loaded, "c1", "test", mode),
    };
    r.unwrap()
}

/// A whole dig cycle (soil, cut, payload: `/scene` changes), snapshots and
/// log lines in between, written inline and through the thread.
#[test]
fn the_writer_thread_writes_what_the_inline_writer_writes_record_for_record() {
    let run = Run::new("dig-cycle.toml");
    let steps =
        (run.loaded.scenario.duration / run.loaded.scenario.sim.physics_dt).round() as usize;
    let samples = run.samples(steps);
    let twin = run.twin();
    let setup = twin.scene_setup().unwrap();
    let dir = common::temp_dir("writer-same");
    let metrics = twin.metrics("dig-cycle", 1.0);
    let mut files = Vec::new();
    for mode in MODES {
        let path = dir.join(format!("{mode:?}.mcap"));
        let mut r = recorder(&run, &twin, None, &path, mode);
        assert_eq!(r.mode(), Some(mode));
        r.set_scene(setup.clone()).unwrap();
        for (k, s) in samples.iter().enumerate() {
            r.record(s).unwrap();
            if k % 4000 == 1234 {
                r.log(s.t_s, LogLevel::Warning, &format!("a line at step {k}"))
                    .unwrap();
                // A picture of 300 kB: more than a chunk's worth of queue.
                let png: Vec<u8> = (0..300_000).map(|i| (i * 7 + k) as u8).collect();
                r.snapshot(s.t_s, png).unwrap();
            }
        }
        r.log(17.1, LogLevel::Info, "after the loop").unwrap();
        r.finish(17.1, &metrics).unwrap();
        files.push(std::fs::read(&path).unwrap());
    }
    let (inline, thread) = (records(&files[0]), records(&files[1]));
    let chunks = inline.iter().filter(|r| r.starts_with("Chunk")).count();
    assert!(chunks >= 4, "{chunks} chunks: the test needs several");
    assert!(inline.iter().any(|r| r.starts_with("Footer")));
    assert_eq!(inline.len(), thread.len());
    for (k, (a, b)) in inline.iter().zip(&thread).enumerate() {
        assert!(
            a == b,
            "record {k} differs:\ninline {a:.300}\nthread {b:.300}"
        );
    }
    // The same messages, read back, with consecutive sequence numbers.
    let m = messages(&files[1]);
    assert_eq!(m, messages(&files[0]));
    let mut next = std::collections::BTreeMap::<String, u32>::new();
    for (topic, seq, _, _) in &m {
        let n = next.entry(topic.clone()).or_default();
        assert_eq!(*seq, *n, "{topic}");
        *n += 1;
    }

    // `/scene` as the recorder decided it before the writer thread (built
    // at every due sample, written when it draws differently), computed
    // here independently of the recorder's shortcut.
    let strip = |u: &SceneUpdate| {
        let mut u = u.clone();
        for e in &mut u.entities {
            e.timestamp = Timestamp::default();
        }
        for d in &mut u.deletions {
            d.timestamp = Timestamp::default();
        }
        u
    };
    let ns = |t: f64| (t.max(0.0) * 1e9).round() as u64;
    let (mut expected, mut last, mut next_t) = (Vec::new(), None::<SceneUpdate>, 0.0);
    for s in &samples {
        if s.t_s + 1e-9 < next_t {
            continue;
        }
        let soil = setup
            .soil_uncut
            .as_ref()
            .map(|u| s.soil_cut.as_ref().unwrap_or(u).drawing());
        let size = payload_box_m(s.payload_kg, setup.soil_density_kg_m3, setup.payload_box_m);
        let mut msg = work_scene(Timestamp::from_ns(ns(s.t_s)), soil.as_ref(), size);
        round_scene(&mut msg);
        if last.as_ref().is_some_and(|l| strip(l) == strip(&msg)) {
            continue;
        }
        expected.push((ns(s.t_s), serde_json::to_vec(&msg).unwrap()));
        last = Some(msg);
        next_t = s.t_s + 1.0 / SCENE_HZ;
    }
    let scene: Vec<(u64, Vec<u8>)> = m
        .iter()
        .filter(|x| x.0 == "/scene")
        .map(|x| (x.2, x.3.clone()))
        .collect();
    assert!(scene.len() > 20, "{} /scene messages", scene.len());
    assert_eq!(scene.len(), expected.len());
    assert!(
        scene == expected,
        "/scene differs from the per-sample decision"
    );
}

/// Record `samples` until a call fails; the index of the failing sample
/// and the error's text.
fn record_until_error(r: &mut Recorder, samples: &[Sample]) -> Option<(usize, String)> {
    for (k, s) in samples.iter().enumerate() {
        if let Err(e) = r.record(s) {
            return Some((k, e.to_string()));
        }
    }
    None
}

/// A disk that fills up during the run: the thread's error is the inline
/// writer's (file, what was written, the cause), it reaches the caller
/// within the queue's length of samples, every later call fails, and what
/// reached the disk reads back the same messages as the inline writer's.
#[test]
fn a_full_disk_on_the_writer_thread_is_the_inline_error_soon_after() {
    let run = Run::new("flat-ground.toml");
    let samples = run.samples(12_000);
    let twin = run.twin();
    let path = PathBuf::from("/fault/run.mcap");
    for limit in [150_000_u64, 700_000] {
        let mut seen = Vec::new();
        for mode in MODES {
            let sink = MemSink::new(limit, false);
            let mut r = recorder(&run, &twin, Some(sink.clone()), &path, mode);
            r.set_scene(twin.scene_setup().unwrap()).unwrap();
            let (k, err) = record_until_error(&mut r, &samples)
                .unwrap_or_else(|| panic!("{mode:?}, limit {limit}: no error"));
            assert!(
                err.contains("/fault/run.mcap") && err.contains("No space left"),
                "{mode:?}: {err}"
            );
            // Every later call fails, naming the file.
            let again = r.record(&samples[k + 1]).unwrap_err().to_string();
            assert!(again.contains("/fault/run.mcap"), "{again}");
            assert!(r.log(1.0, LogLevel::Info, "x").is_err());
            drop(r);
            let bytes = sink.bytes();
            assert!(bytes.len() as u64 <= limit);
            seen.push((k, err, messages(&bytes)));
        }
        let (inline, thread) = (&seen[0], &seen[1]);
        println!(
            "limit {limit}: inline failed at sample {}, thread at {}; {} messages recovered; {}",
            inline.0,
            thread.0,
            thread.2.len(),
            thread.1
        );
        assert_eq!(thread.1, inline.1, "the same error");
        // At least one command per 10 samples (100 Hz signals at 1 ms): the
        // thread is at most the queue, the batch it works on and the batch
        // pending on the sender's side behind.
        assert!(
            inline.0 <= thread.0
                && thread.0 <= inline.0 + (WRITER_QUEUE + 2 * WRITER_BATCH + 2) * 10,
            "inline at {}, thread at {}",
            inline.0,
            thread.0
        );
        assert!(
            thread.0 + 1000 < samples.len(),
            "the error came during the run, not at its end"
        );
        assert!(!thread.2.is_empty() || limit < 200_000);
        assert!(thread.2 == inline.2, "the same messages reached the disk");
    }
}

/// A panic on the writer thread (here: in the sink) becomes an error of
/// the next calls and of `finish`; nothing hangs.
#[test]
fn a_panic_on_the_writer_thread_is_an_error_not_a_hang() {
    let run = Run::new("flat-ground.toml");
    let samples = run.samples(12_000);
    let twin = run.twin();
    let sink = MemSink::new(400_000, true);
    let path = PathBuf::from("/fault/panic.mcap");
    let mut r = recorder(&run, &twin, Some(sink.clone()), &path, WriteMode::Thread);
    let (k, err) = record_until_error(&mut r, &samples).expect("an error");
    assert!(
        err.contains("/fault/panic.mcap") && err.contains("panicked") && err.contains("test sink"),
        "{err}"
    );
    assert!(k + 1000 < samples.len(), "during the run: at sample {k}");
    let err = r
        .finish(12.0, &twin.metrics("flat", 1.0))
        .unwrap_err()
        .to_string();
    assert!(err.contains("/fault/panic.mcap"), "{err}");
    // What was written before the panic reads back.
    let recovered = messages(&sink.bytes()).len();
    assert!(recovered > 1000, "{recovered} messages recovered");
}

/// A panic in the step loop drops the recorder while it unwinds: the
/// queue is written, the file finished (summary, footer) and the thread
/// joined, as the inline writer's drop does.
#[test]
fn a_recorder_dropped_while_the_loop_unwinds_finishes_the_file() {
    let run = Run::new("flat-ground.toml");
    let samples = run.samples(5_000);
    let twin = run.twin();
    let dir = common::temp_dir("writer-drop");
    let mut files = Vec::new();
    for mode in MODES {
        let path = dir.join(format!("{mode:?}.mcap"));
        let mut r = recorder(&run, &twin, None, &path, mode);
        let unwound = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            for s in &samples {
                r.record(s).unwrap();
            }
            let _keep = r;
            panic!("the step loop fails");
        }));
        assert!(unwound.is_err());
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes)
            .unwrap()
            .expect("a finished MCAP (summary and footer)");
        assert!(summary.stats.unwrap().message_count > 5000 / 10 * 9);
        files.push(bytes);
    }
    assert_eq!(records(&files[0]), records(&files[1]));
}

/// `IMSTWIN_MCAP_WRITER` picks the mode; another value is refused by name
/// (the run goes on without its log, exit 1, as any log failure).
#[test]
fn the_writer_mode_setting_is_checked() {
    let dir = common::temp_dir("writer-env");
    let sc = common::scenario("flat-ground.toml");
    let mut written = Vec::new();
    // A bad value is bad input: exit 2 before any work (no summary, no file).
    for (value, code) in [("inline", 0), ("thread", 0), ("", 0), ("threads", 2)] {
        let out = dir.join(format!("run-{value}.mcap"));
        let o = common::imstwin()
            .env("IMSTWIN_MCAP_WRITER", value)
            .args(["run", sc.to_str().unwrap(), "--quiet", "--out"])
            .arg(&out)
            .args(["--set", "duration=1.0", "--set", "snapshots.times=[]"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{value}: {err}");
        if code == 0 {
            written.push(messages(&std::fs::read(&out).unwrap()));
        } else {
            assert!(
                err.contains("IMSTWIN_MCAP_WRITER=threads") && err.contains("inline"),
                "{err}"
            );
            assert!(o.stdout.is_empty(), "the run went ahead");
            assert!(!out.exists());
        }
    }
    // The same messages, apart from the command line and the closing
    // metrics (wall time) that are not messages: /log's first line names
    // the scenario only.
    assert_eq!(written[0], written[1]);
    assert_eq!(written[1], written[2]);
}

/// The Python Sim keeps a recorder in its state behind a mutex: it must
/// stay `Send` with its thread.
#[test]
fn a_recorder_can_move_between_threads() {
    fn send<T: Send>() {}
    send::<Recorder>();
}
