//! `sweep`: Monte-Carlo runs over the scenario's `[sweep]` distributions on
//! all cores, shardable across machines (`--shard K/N`), streamed one
//! flushed JSON line per finished run, and `sweep merge` to join shards into
//! exactly the unsharded sweep's lines and summary.

use crate::app::{
    check_model, command_line, load_physics_model, load_scenario, run_loaded, RunOptions, StopFlag,
};
use crate::error::{Error, Result};
use crate::identity::Identity;
use crate::output::Inputs;
use crate::output::{self, partial_path, AtomicFile};
use crate::scenario::{LoadedScenario, Scenario};
use crate::sim::{Metrics, Named};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom, Write};

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Most runs one sweep may ask for. A line is about 3 kB of JSON, so 10^7
/// runs are ~30 GB of output and ~240 MB of line index at the end: beyond
/// that, shard the sweep.
pub const MAX_RUNS: usize = 10_000_000;

/// Most worker threads per core (`--jobs`): a run is CPU-bound, so more
/// threads than cores only add memory (a MuJoCo model data each).
pub const MAX_JOBS_PER_CORE: usize = 4;

fn cores() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

pub struct SweepArgs {
    pub scenario: PathBuf,
    pub runs: usize,
    pub jobs: Option<usize>,
    pub shard: Option<String>,
    /// Replay only this run index.
    pub only: Option<usize>,
    pub out: PathBuf,
    pub controller: Option<String>,
    pub set: Vec<String>,
    pub stop: StopFlag,
}

/// The parameters drawn for one sweep run beyond its machine. The machine
/// itself is drawn from the run's seed by `[machine] build = "as-built"`
/// within `[machine.tolerances]` (each run another machine; recorded in the
/// line's `metrics.machine`); `build = "datasheet"` sweeps the datasheet
/// machine.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Draw {
    pub payload_kg: f64,
    pub noise_scale: f64,
}

/// One JSON line of a sweep.
#[derive(Debug, Clone, Serialize)]
pub struct SweepLine {
    pub run: usize,
    pub seed: u64,
    pub params: Draw,
    pub metrics: Metrics,
}

/// SplitMix64 of (seed, index): independent, reproducible per-run seeds.
pub fn run_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed
        ^ (index as u64)
            .wrapping_add(1)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Draw run `index`'s parameters and apply them to a copy of the scenario:
/// its seed (and with it the as-built machine and the sensor noise), the
/// payload and the noise scale. The controllers' model
/// (`[controller.nominal]`) was frozen from the datasheet values when the
/// scenario was loaded and does not move.
pub fn draw(base: &Scenario, index: usize) -> (Scenario, u64, Draw) {
    let seed = run_seed(base.seed, index);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let w = &base.sweep;
    let mut uniform = |lo: f64, hi: f64| {
        if hi > lo {
            rng.random_range(lo..hi)
        } else {
            lo
        }
    };
    let d = Draw {
        payload_kg: uniform(w.payload_kg[0], w.payload_kg[1]),
        noise_scale: uniform(w.noise_scale[0], w.noise_scale[1]),
    };
    let mut s = base.clone();
    s.seed = seed;
    if w.payload_kg[1] > 0.0 {
        s.payload.mass_kg = d.payload_kg;
    }
    s.sensors.position_noise_m *= d.noise_scale;
    s.sensors.pressure_noise_pa *= d.noise_scale;
    (s, seed, d)
}

/// Parse `K/N` (1-based K).
pub fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || {
        Error::Usage(format!(
            "--shard {s}: expected K/N with 1 <= K <= N, e.g. 2/8"
        ))
    };
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let k: usize = k.trim().parse().map_err(|_| bad())?;
    let n: usize = n.trim().parse().map_err(|_| bad())?;
    if n == 0 || k == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

/// The summary of a sweep (or of one shard), computed from its lines file.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SweepSummary {
    /// What produced the sweep (the same for every shard of it): `sweep
    /// merge` refuses shards whose identities differ.
    pub identity: Option<Identity>,
    /// The scenario's name (file stem).
    pub scenario: String,
    /// `--runs`: the size of the whole sweep.
    pub runs_total: usize,
    /// `"K/N"` for one shard, null for a whole (or merged) sweep.
    pub shard: Option<String>,
    /// Lines written.
    pub runs: usize,
    pub failed_runs: usize,
    pub interrupted: bool,
    /// No line was written (an interrupted shard): the statistics below
    /// are null, not zeros.
    #[serde(default)]
    pub empty: bool,
    /// Fraction of runs with at least one funnel violation on any joint
    /// (null when empty).
    pub funnel_violation_rate: Option<f64>,
    /// `JOINT_mae_deg` per actuated joint, in the machine's order.
    pub joints: Named<Option<Stats>>,
    pub pump_kj: Option<Stats>,
    /// Wall time [s] (of a merge: the sum over its shards).
    pub wall_s: f64,
}

/// What the summary and the merge need from a line.
#[derive(Deserialize)]
struct LineView {
    run: usize,
    seed: u64,
    metrics: MetricsView,
}
#[derive(Deserialize)]
struct MetricsView {
    joints: Named<JointView>,
    energy: EnergyView,
    failure: Option<String>,
    #[serde(default)]
    identity: Option<Identity>,
}
#[derive(Deserialize)]
struct JointView {
    mae_deg: f64,
    funnel_violations: u64,
}
#[derive(Deserialize)]
struct EnergyView {
    pump_j: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct Stats {
    pub mean: f64,
    pub p50: f64,
    pub p95: f64,
    pub worst: f64,
    pub worst_run: usize,
}

/// The statistics of `values`, `None` for none (never invented zeros).
fn stats(values: &[(usize, f64)]) -> Option<Stats> {
    if values.is_empty() {
        return None;
    }
    let mut v: Vec<(usize, f64)> = values.to_vec();
    v.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    let pct = |p: f64| v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)].1;
    let last = v[v.len() - 1];
    Some(Stats {
        mean: v.iter().map(|x| x.1).sum::<f64>() / v.len() as f64,
        p50: pct(0.5),
        p95: pct(0.95),
        worst: last.1,
        worst_run: last.0,
    })
}

/// One line's run index, parsed.
fn parse_line(path: &Path, n: usize, text: &str) -> Result<LineView> {
    serde_json::from_str(text).map_err(|e| {
        Error::Usage(format!(
            "{}: line {}: not a sweep line: {e}",
            path.display(),
            n + 1
        ))
    })
}

/// The statistics of lines files (sorted or not: the statistics do not
/// depend on the order), streamed. The same function serves `sweep` (its
/// stream of finished runs) and `sweep merge` (the shards), so a merge's
/// summary is the unsharded sweep's.
fn summarize_files(paths: &[&Path], head: SummaryHead) -> Result<SweepSummary> {
    // Per joint (the lines' joints, in their order) its MAE of each run.
    let mut mae: Vec<(String, Vec<(usize, f64)>)> = Vec::new();
    let mut pump = Vec::new();
    let (mut runs, mut failed, mut violated) = (0, 0, 0);
    for path in paths {
        crate::input::for_each_line::<Error>(path, |n, l, _| {
            let v = parse_line(path, n, l)?;
            runs += 1;
            failed += usize::from(v.metrics.failure.is_some());
            violated += usize::from(v.metrics.joints.values().any(|j| j.funnel_violations > 0));
            for j in v.metrics.joints.keys() {
                if !mae.iter().any(|(name, _)| name == j) {
                    mae.push((j.clone(), Vec::new()));
                }
            }
            for (j, values) in &mut mae {
                let m = v.metrics.joints.get(j).map_or(f64::NAN, |x| x.mae_deg);
                values.push((v.run, m));
            }
            pump.push((v.run, v.metrics.energy.pump_j / 1e3));
            Ok(())
        })?;
    }
    let joints = mae
        .iter()
        .map(|(j, values)| (format!("{j}_mae_deg"), stats(values)))
        .collect();
    Ok(SweepSummary {
        identity: head.identity,
        scenario: head.scenario,
        runs_total: head.runs_total,
        shard: head.shard,
        runs,
        failed_runs: failed,
        interrupted: head.interrupted,
        empty: runs == 0,
        funnel_violation_rate: (runs > 0).then(|| violated as f64 / runs as f64),
        joints,
        pump_kj: stats(&pump),
        wall_s: head.wall_s,
    })
}

struct SummaryHead {
    identity: Option<Identity>,
    scenario: String,
    runs_total: usize,
    shard: Option<String>,
    interrupted: bool,
    wall_s: f64,
}

/// `S.summary.json` beside `S.jsonl`.
pub fn summary_path(out: &Path) -> PathBuf {
    out.with_extension("summary.json")
}

/// One line of a lines file: (run, file, byte offset, length with its
/// newline).
type LineAt = (usize, usize, u64, usize);

/// Write the lines `index` points at in `sources` (each `(run, source,
/// offset, length)`), sorted by run, into `dest` through the output layer.
fn write_sorted(sources: &[&Path], index: &mut [LineAt], dest: &Path) -> Result<()> {
    index.sort_by_key(|x| x.0);
    let mut files = sources
        .iter()
        .map(|p| std::fs::File::open(p).map_err(|e| Error::output(p, e)))
        .collect::<Result<Vec<_>>>()?;
    let mut tmp = dest.as_os_str().to_os_string();
    tmp.push(".sorting");
    let mut out = AtomicFile::create_via(dest, Path::new(&tmp))?;
    let tmp = out.partial().to_path_buf();
    let mut w = std::io::BufWriter::new(out.file());
    let mut buf = Vec::new();
    for &(_, src, off, len) in index.iter() {
        buf.resize(len, 0);
        let f = &mut files[src];
        f.seek(SeekFrom::Start(off))
            .and_then(|_| f.read_exact(&mut buf))
            .map_err(|e| Error::output(sources[src], e))?;
        if buf.last() != Some(&b'\n') {
            buf.push(b'\n');
        }
        w.write_all(&buf).map_err(|e| Error::output(&tmp, e))?;
    }
    w.flush().map_err(|e| Error::output(&tmp, e))?;
    drop(w);
    out.commit()?;
    Ok(())
}

/// Check `--runs`, `--jobs`, `--shard` and `--run`; the run indices of this
/// process (lazily: `--runs` may be large).
fn plan(a: &SweepArgs) -> Result<(usize, usize, usize)> {
    let (k, n) = match &a.shard {
        Some(s) => parse_shard(s)?,
        None => (1, 1),
    };
    if a.runs == 0 || a.runs > MAX_RUNS {
        return Err(Error::Usage(format!(
            "--runs {}: allowed range is [1, {MAX_RUNS}] (one JSON line of ~3 kB per run; shard larger sweeps)",
            a.runs
        )));
    }
    if n > a.runs {
        return Err(Error::Usage(format!(
            "--shard {k}/{n}: at most one shard per run: N is at most --runs = {} (a shard of no run would write nothing)",
            a.runs
        )));
    }
    if let Some(i) = a.only {
        if i >= a.runs {
            return Err(Error::Usage(format!(
                "--run {i}: allowed range is [0, {}]",
                a.runs - 1
            )));
        }
        if a.shard.is_some() {
            return Err(Error::Usage("--run and --shard exclude each other".into()));
        }
    }
    let max_jobs = MAX_JOBS_PER_CORE * cores();
    let jobs = a.jobs.unwrap_or_else(cores);
    if jobs == 0 || jobs > max_jobs {
        return Err(Error::Usage(format!(
            "--jobs {jobs}: allowed range is [1, {max_jobs}] ({MAX_JOBS_PER_CORE} per core on this machine's {} cores; default: all cores)",
            cores()
        )));
    }
    Ok((k, n, jobs))
}

/// Run one sweep run.
fn one_run(
    model: &crate::mujoco::Model,
    loaded: &LoadedScenario,
    identity: &Identity,
    i: usize,
    stop: &StopFlag,
) -> Result<Option<SweepLine>> {
    let file = loaded.path.display().to_string();
    let (scenario, seed, params) = draw(&loaded.scenario, i);
    let mut check = crate::scenario::Check::new(&file);
    scenario.validate(&mut check);
    check.finish()?;
    let run = LoadedScenario {
        scenario,
        ..loaded.clone()
    };
    let mut out = run_loaded(
        model,
        &run,
        &RunOptions {
            mcap: None,
            progress: false,
            stop: Some(stop),
            command_line: String::new(),
            trace: false,
            snapshots: false,
            log: Default::default(),
            realtime: false,
        },
    )?;
    if out.metrics.interrupted {
        return Ok(None);
    }
    // The sweep's identity (its scenario before the draw, its seed) and
    // the run's index: what produced this line.
    out.metrics.identity = Some(Identity {
        run: Some(i),
        ..identity.clone()
    });
    Ok(Some(SweepLine {
        run: i,
        seed,
        params,
        metrics: out.metrics,
    }))
}

pub fn sweep(a: &SweepArgs) -> Result<()> {
    let (k, n, jobs) = plan(a)?;
    let loaded = load_scenario(&a.scenario, &a.set, a.controller.as_deref())?;
    let inputs = Inputs::of_run(&loaded)?;
    let identity = Identity::of(&loaded);
    // A device or FIFO as --out gets the lines; the summary has no folder
    // beside it to go to and is printed only.
    let through = output::classify("--out", &a.out)?.is_through();
    let summary_out = summary_path(&a.out);
    // The lean physics model (no MCAP, no pictures in a sweep): the same
    // metrics as the full model, tests/speed.rs.
    let model = load_physics_model(&loaded.mjcf_path)?;
    let mut no_shots = loaded.clone();
    no_shots.scenario.snapshots.times.clear();
    check_model(&model, &no_shots)?;
    // Bad input in the draws fails before any work: check the first one.
    let first = a.only.unwrap_or(k - 1);
    if first < a.runs {
        let (scenario, _, _) = draw(&loaded.scenario, first);
        let mut check = crate::scenario::Check::new(&loaded.path.display().to_string());
        scenario.validate(&mut check);
        check.finish()?;
    }
    // Open and check every output before the work.
    let cmd = command_line();
    let mut outputs: Vec<(&str, &Path)> = vec![("--out", &a.out)];
    if !through {
        outputs.push(("its summary", &summary_out));
    }
    let _plan = output::plan(&inputs, &outputs, &cmd)?;
    // The lines are streamed beside --out (or, for a device or FIFO, into
    // a temporary file) and sorted into it at the end.
    let sorted_dest = output::Destination::new(&a.out)?;
    let stream_path = if through {
        sorted_dest.partial().to_path_buf()
    } else {
        partial_path(&a.out)
    };
    drop(sorted_dest);
    let mut stream =
        std::fs::File::create(&stream_path).map_err(|e| Error::output(&stream_path, e))?;
    if !through {
        let summary_file = AtomicFile::create(&summary_out)?;
        drop(summary_file); // writable (removed again); written at the end
    }

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| Error::Usage(format!("--jobs {jobs}: {e}")))?;
    let t0 = Instant::now();
    let abort = AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::channel::<Result<Option<SweepLine>>>();
    let runs = a.runs;
    let only = a.only;
    let mut index: Vec<LineAt> = Vec::new();
    let mut offset = 0_u64;
    let mut first_error: Option<Error> = None;
    let mut in_flight_lost = false;
    std::thread::scope(|scope| {
        let (model, loaded, abort, stop, identity) = (&model, &loaded, &abort, &a.stop, &identity);
        scope.spawn(move || {
            use rayon::prelude::*;
            pool.install(|| {
                let work = |i: usize| {
                    if abort.load(Ordering::Relaxed) || stop.load(Ordering::Relaxed) {
                        let _ = tx.send(Ok(None));
                        return;
                    }
                    let _ = tx.send(one_run(model, loaded, identity, i, stop));
                };
                match only {
                    Some(i) => work(i),
                    None => (0..runs)
                        .into_par_iter()
                        .with_max_len(1)
                        .filter(|i| i % n == k - 1)
                        .for_each(work),
                }
            });
        });
        for r in rx {
            match r {
                Ok(Some(line)) => {
                    if first_error.is_some() {
                        continue;
                    }
                    let mut text = match serde_json::to_string(&line) {
                        Ok(t) => t,
                        Err(e) => {
                            first_error = Some(Error::output(&stream_path, e));
                            abort.store(true, Ordering::Relaxed);
                            continue;
                        }
                    };
                    text.push('\n');
                    // One write and a flush per line: a killed sweep keeps
                    // every line written before the kill.
                    match stream
                        .write_all(text.as_bytes())
                        .and_then(|_| stream.flush())
                    {
                        Ok(()) => {
                            index.push((line.run, 0, offset, text.len()));
                            offset += text.len() as u64;
                        }
                        Err(e) => {
                            first_error = Some(Error::output(&stream_path, e));
                            abort.store(true, Ordering::Relaxed);
                        }
                    }
                }
                Ok(None) => in_flight_lost = true,
                Err(e) => {
                    first_error.get_or_insert(e);
                    abort.store(true, Ordering::Relaxed);
                }
            }
        }
    });
    let wall = t0.elapsed().as_secs_f64();
    drop(stream);
    if let Some(e) = first_error {
        match output::keep_partial(&stream_path) {
            Some(p) => output::eprint(&format!(
                "imstwin: the sweep stopped; the {} runs finished before the error are in {}\n",
                index.len(),
                p.display()
            )),
            None => output::eprint("imstwin: the sweep stopped before any run was written\n"),
        }
        return Err(e);
    }
    let interrupted = in_flight_lost || a.stop.load(Ordering::Relaxed);
    let expected = match only {
        Some(_) => 1,
        None => shard_len(runs, k, n),
    };
    let summary = summarize_files(
        &[&stream_path],
        SummaryHead {
            identity: Some(identity.clone()),
            scenario: loaded.stem(),
            runs_total: runs,
            shard: (a.shard.is_some()).then(|| format!("{k}/{n}")),
            interrupted,
            wall_s: wall,
        },
    )?;
    write_sorted(&[&stream_path], &mut index, &a.out)?;
    let _ = std::fs::remove_file(&stream_path);
    let text =
        serde_json::to_string_pretty(&summary).map_err(|e| Error::output(&summary_out, e))?;
    let empty = if summary.empty {
        "the summary is empty: no run finished\n"
    } else {
        ""
    };
    if through {
        output::print(&format!(
            "{text}\n{empty}wrote {} ({} runs); the summary is printed only (--out is {})\n",
            a.out.display(),
            index.len(),
            crate::input::kind_of(
                &std::fs::metadata(&a.out)
                    .map_err(|e| Error::output(&a.out, e))?
                    .file_type()
            )
        ))?;
    } else {
        output::write_json(&summary_out, &summary)?;
        output::print(&format!(
            "{text}\n{empty}wrote {} ({} runs) and {}\n",
            a.out.display(),
            index.len(),
            summary_out.display()
        ))?;
    }
    if interrupted {
        return Err(Error::SweepInterrupted {
            finished: index.len(),
            total: expected,
            out: a.out.display().to_string(),
        });
    }
    if summary.runs > 0 && summary.failed_runs == summary.runs {
        return Err(Error::Sweep(format!(
            "every run of the sweep failed ({} of {}); see \"failure\" in {}",
            summary.failed_runs,
            summary.runs,
            a.out.display()
        )));
    }
    Ok(())
}

/// How many of `0..runs` fall in shard K of N.
fn shard_len(runs: usize, k: usize, n: usize) -> usize {
    if runs < k {
        0
    } else {
        (runs - k) / n + 1
    }
}

/// `sweep merge PARTS... --out S.jsonl`: the shards' lines in run order and
/// their summary, exactly as the unsharded sweep writes them (wall times
/// apart). Refuses shards of different sweeps (the identity of every
/// shard and of every line, naming the field that differs), overlapping
/// or missing shards, and interrupted or truncated shards. The shards are
/// streamed: memory holds one line and a 32-byte index entry per run.
pub fn merge(parts: &[PathBuf], out: &Path) -> Result<()> {
    if parts.is_empty() {
        return Err(Error::Usage(
            "sweep merge: give the shards' .jsonl files".into(),
        ));
    }
    let out_summary = summary_path(out);
    let mut inputs = Inputs::new();
    for p in parts {
        inputs.add(&format!("shard {}", p.display()), p);
        inputs.add(
            &format!("shard summary {}", summary_path(p).display()),
            &summary_path(p),
        );
    }
    let through = output::classify("--out", out)?.is_through();
    let mut heads = Vec::new();
    for p in parts {
        let sp = summary_path(p);
        let text = crate::input::read_text(&sp, crate::input::MAX_TEXT_BYTES).map_err(|e| {
            Error::Usage(format!("{e} (the shard's summary, beside {})", p.display()))
        })?;
        let s: SweepSummary = serde_json::from_str(&text)
            .map_err(|e| Error::Usage(format!("{}: not a sweep summary: {e}", sp.display())))?;
        let (k, n) = match &s.shard {
            Some(x) => {
                parse_shard(x).map_err(|e| Error::Usage(format!("{}: {e}", sp.display())))?
            }
            None => (1, 1),
        };
        if s.runs_total == 0 || s.runs_total > MAX_RUNS || n > s.runs_total {
            return Err(Error::Usage(format!(
                "{}: shard {k}/{n} of {} runs: a sweep has 1 to {MAX_RUNS} runs and at most one shard per run",
                sp.display(),
                s.runs_total
            )));
        }
        if s.interrupted {
            return Err(Error::Usage(format!(
                "{}: shard {k}/{n} was interrupted ({} runs written); run it again",
                p.display(),
                s.runs
            )));
        }
        let Some(identity) = s.identity.clone() else {
            return Err(Error::Usage(format!(
                "{}: the shard's summary has no identity (what produced it): run the shard again",
                sp.display()
            )));
        };
        heads.push((p, s, identity, k, n));
    }
    let (p0, s0, id0, _, n0) = &heads[0];
    for (p, s, id, k, n) in &heads {
        if let Some(m) = id.mismatch(id0) {
            return Err(Error::Usage(format!(
                "{}: shard {k}/{n} is not of the same sweep as {}: {m}",
                p.display(),
                p0.display()
            )));
        }
        if *n != *n0 || s.runs_total != s0.runs_total || s.scenario != s0.scenario {
            return Err(Error::Usage(format!(
                "{}: shard {k}/{n} of {} runs of {} does not belong with {} (shard of {} runs of {} in {} parts)",
                p.display(),
                s.runs_total,
                s.scenario,
                p0.display(),
                s0.runs_total,
                s0.scenario,
                n0
            )));
        }
    }
    let mut by_k: BTreeMap<usize, &PathBuf> = BTreeMap::new();
    for (p, _, _, k, n) in &heads {
        if let Some(other) = by_k.insert(*k, p) {
            return Err(Error::Usage(format!(
                "overlapping shards: {} and {} are both shard {k}/{n}",
                other.display(),
                p.display()
            )));
        }
    }
    if by_k.len() < *n0 {
        // At most 10 named: the count says the rest.
        let missing = *n0 - by_k.len();
        let named: Vec<String> = (1..=*n0)
            .filter(|k| !by_k.contains_key(k))
            .take(10)
            .map(|k| format!("{k}/{n0}"))
            .collect();
        let more = if missing > named.len() {
            format!(" and {} more", missing - named.len())
        } else {
            String::new()
        };
        return Err(Error::Usage(format!(
            "missing shard(s) {}{more}: a merge needs all {n0} shards ({} given)",
            named.join(", "),
            by_k.len()
        )));
    }
    let runs_total = s0.runs_total;
    let cmd = command_line();
    let mut outputs: Vec<(&str, &Path)> = vec![("--out", out)];
    if !through {
        outputs.push(("its summary", &out_summary));
    }
    let _plan = output::plan(&inputs, &outputs, &cmd)?;
    // Every line, checked against its shard and its identity, indexed.
    let mut index: Vec<LineAt> = Vec::new();
    for (src, (p, _, id, k, n)) in heads.iter().enumerate() {
        let mut count = 0;
        let mut offset = 0_u64;
        crate::input::for_each_line::<Error>(p, |no, l, len| {
            let v = parse_line(p, no, l)?;
            if v.run >= runs_total || v.run % n != k - 1 {
                return Err(Error::Usage(format!(
                    "{}: line {}: run {} does not belong to shard {k}/{n} of {runs_total} runs",
                    p.display(),
                    no + 1,
                    v.run
                )));
            }
            let line_id = v.metrics.identity.as_ref();
            let mismatch = match line_id {
                None => Some("it has no identity".to_string()),
                Some(li) if li.run != Some(v.run) => {
                    Some(format!("its identity is of run {:?}", li.run))
                }
                Some(li) => li.mismatch(id),
            };
            if let Some(m) = mismatch.or_else(|| {
                (v.seed != run_seed(id.seed, v.run)).then(|| {
                    format!(
                        "its seed {} is not run {}'s of seed {}",
                        v.seed, v.run, id.seed
                    )
                })
            }) {
                return Err(Error::Usage(format!(
                    "{}: line {} (run {}) is not a line of this sweep: {m}",
                    p.display(),
                    no + 1,
                    v.run
                )));
            }
            index.push((v.run, src, offset, len as usize));
            offset += len;
            count += 1;
            Ok(())
        })?;
        if count != shard_len(runs_total, *k, *n) {
            return Err(Error::Usage(format!(
                "{}: shard {k}/{n} has {count} lines, expected {} (truncated?)",
                p.display(),
                shard_len(runs_total, *k, *n)
            )));
        }
    }
    index.sort_by_key(|x| x.0);
    for w in index.windows(2) {
        if w[0].0 == w[1].0 {
            return Err(Error::Usage(format!(
                "run {} appears twice among the shards",
                w[0].0
            )));
        }
    }
    let sources: Vec<&Path> = heads.iter().map(|h| h.0.as_path()).collect();
    let summary = summarize_files(
        &sources,
        SummaryHead {
            identity: Some(id0.clone()),
            scenario: s0.scenario.clone(),
            runs_total,
            shard: None,
            interrupted: false,
            wall_s: heads.iter().map(|h| h.1.wall_s).sum(),
        },
    )?;
    write_sorted(&sources, &mut index, out)?;
    if !through {
        output::write_json(&out_summary, &summary)?;
    }
    output::print(&format!(
        "merged {} shards: {} ({} runs){}\n",
        heads.len(),
        out.display(),
        index.len(),
        if through {
            String::new()
        } else {
            format!(" and {}", out_summary.display())
        }
    ))
}
