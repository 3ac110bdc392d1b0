//! `sweep`: Monte-Carlo runs over the scenario's `[sweep]` distributions on
//! all cores, shardable across machines (`--shard K/N`), streamed one
//! flushed JSON line per finished run, and `sweep merge` to join shards into
//! exactly the unsharded sweep's lines and summary.

use crate::app::{
    check_model, command_line, load_physics_model, load_scenario, run_loaded, RunOptions, StopFlag,
};
use crate::error::{Error, Result};
use crate::output::{self, check_distinct, partial_path, AtomicFile, OutputLock};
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
    /// Fraction of runs with at least one funnel violation on any joint.
    pub funnel_violation_rate: f64,
    /// `JOINT_mae_deg` per actuated joint, in the machine's order.
    pub joints: Named<Stats>,
    pub pump_kj: Stats,
    /// Wall time [s] (of a merge: the sum over its shards).
    pub wall_s: f64,
}

/// What the summary needs from a line.
#[derive(Deserialize)]
struct LineView {
    run: usize,
    metrics: MetricsView,
}
#[derive(Deserialize)]
struct MetricsView {
    joints: Named<JointView>,
    energy: EnergyView,
    failure: Option<String>,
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

fn stats(values: &[(usize, f64)]) -> Stats {
    if values.is_empty() {
        return Stats::default();
    }
    let mut v: Vec<(usize, f64)> = values.to_vec();
    v.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    let pct = |p: f64| v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)].1;
    let last = v[v.len() - 1];
    Stats {
        mean: v.iter().map(|x| x.1).sum::<f64>() / v.len() as f64,
        p50: pct(0.5),
        p95: pct(0.95),
        worst: last.1,
        worst_run: last.0,
    }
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

/// The statistics of a lines file (sorted or not: the statistics do not
/// depend on the order). The same function serves `sweep` and `sweep merge`,
/// so a merge's summary is the unsharded sweep's.
fn summarize_file(path: &Path, head: SummaryHead) -> Result<SweepSummary> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::output(path, e))?;
    // Per joint (the lines' joints, in their order) its MAE of each run.
    let mut mae: Vec<(String, Vec<(usize, f64)>)> = Vec::new();
    let mut pump = Vec::new();
    let (mut runs, mut failed, mut violated) = (0, 0, 0);
    for (n, l) in text.lines().enumerate() {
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
    }
    let joints = mae
        .iter()
        .map(|(j, values)| (format!("{j}_mae_deg"), stats(values)))
        .collect();
    Ok(SweepSummary {
        scenario: head.scenario,
        runs_total: head.runs_total,
        shard: head.shard,
        runs,
        failed_runs: failed,
        interrupted: head.interrupted,
        funnel_violation_rate: if runs == 0 {
            0.0
        } else {
            violated as f64 / runs as f64
        },
        joints,
        pump_kj: stats(&pump),
        wall_s: head.wall_s,
    })
}

struct SummaryHead {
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

/// Write the lines of `stream` (in completion order, each `(run, offset,
/// length)` in `index`) sorted by run into `dest`, atomically.
fn write_sorted(stream: &Path, index: &mut [(usize, u64, usize)], dest: &Path) -> Result<()> {
    index.sort_by_key(|x| x.0);
    let mut src = std::fs::File::open(stream).map_err(|e| Error::output(stream, e))?;
    let mut tmp = dest.as_os_str().to_os_string();
    tmp.push(".sorting");
    let mut out = AtomicFile::create_via(dest, Path::new(&tmp))?;
    let tmp = out.partial().to_path_buf();
    let mut w = std::io::BufWriter::new(out.file());
    let mut buf = Vec::new();
    for &(_, off, len) in index.iter() {
        buf.resize(len, 0);
        src.seek(SeekFrom::Start(off))
            .and_then(|_| src.read_exact(&mut buf))
            .map_err(|e| Error::output(stream, e))?;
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
    let out = run_loaded(
        model,
        &run,
        &RunOptions {
            mcap: None,
            progress: false,
            stop: Some(stop),
            command_line: String::new(),
            trace: false,
            snapshots: false,
        },
    )?;
    if out.metrics.interrupted {
        return Ok(None);
    }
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
    let summary_out = summary_path(&a.out);
    check_distinct(
        &[("scenario", &loaded.path), ("MJCF", &loaded.mjcf_path)],
        &[("--out", &a.out), ("its summary", &summary_out)],
    )?;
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
    let _locks = [
        OutputLock::acquire(&a.out, &cmd)?,
        OutputLock::acquire(&summary_out, &cmd)?,
    ];
    let stream_path = partial_path(&a.out);
    let mut stream =
        std::fs::File::create(&stream_path).map_err(|e| Error::output(&stream_path, e))?;
    let summary_file = AtomicFile::create(&summary_out)?;
    drop(summary_file); // writable; written (again, atomically) at the end
    let _ = std::fs::remove_file(partial_path(&summary_out));

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| Error::Usage(format!("--jobs {jobs}: {e}")))?;
    let t0 = Instant::now();
    let abort = AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::channel::<Result<Option<SweepLine>>>();
    let runs = a.runs;
    let only = a.only;
    let mut index: Vec<(usize, u64, usize)> = Vec::new();
    let mut offset = 0_u64;
    let mut first_error: Option<Error> = None;
    let mut in_flight_lost = false;
    std::thread::scope(|scope| {
        let (model, loaded, abort, stop) = (&model, &loaded, &abort, &a.stop);
        scope.spawn(move || {
            use rayon::prelude::*;
            pool.install(|| {
                let work = |i: usize| {
                    if abort.load(Ordering::Relaxed) || stop.load(Ordering::Relaxed) {
                        let _ = tx.send(Ok(None));
                        return;
                    }
                    let _ = tx.send(one_run(model, loaded, i, stop));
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
                            index.push((line.run, offset, text.len()));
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
        output::eprint(&format!(
            "imstwin: the sweep stopped; the {} runs finished before the error are in {}\n",
            index.len(),
            stream_path.display()
        ));
        return Err(e);
    }
    let interrupted = in_flight_lost || a.stop.load(Ordering::Relaxed);
    write_sorted(&stream_path, &mut index, &a.out)?;
    let _ = std::fs::remove_file(&stream_path);
    let expected = match only {
        Some(_) => 1,
        None => shard_len(runs, k, n),
    };
    let summary = summarize_file(
        &a.out,
        SummaryHead {
            scenario: loaded.stem(),
            runs_total: runs,
            shard: (a.shard.is_some()).then(|| format!("{k}/{n}")),
            interrupted,
            wall_s: wall,
        },
    )?;
    output::write_json(&summary_out, &summary)?;
    let text =
        serde_json::to_string_pretty(&summary).map_err(|e| Error::output(&summary_out, e))?;
    output::print(&format!(
        "{text}\nwrote {} ({} runs) and {}\n",
        a.out.display(),
        index.len(),
        summary_out.display()
    ))?;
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
/// apart). Refuses shards of different sweeps, overlapping or missing
/// shards, and interrupted or truncated shards.
pub fn merge(parts: &[PathBuf], out: &Path) -> Result<()> {
    if parts.is_empty() {
        return Err(Error::Usage(
            "sweep merge: give the shards' .jsonl files".into(),
        ));
    }
    let out_summary = summary_path(out);
    let mut inputs: Vec<(String, PathBuf)> = Vec::new();
    for p in parts {
        inputs.push((format!("shard {}", p.display()), p.clone()));
        inputs.push((
            format!("shard summary {}", summary_path(p).display()),
            summary_path(p),
        ));
    }
    let ins: Vec<(&str, &Path)> = inputs
        .iter()
        .map(|(w, p)| (w.as_str(), p.as_path()))
        .collect();
    check_distinct(&ins, &[("--out", out), ("its summary", &out_summary)])?;
    let mut heads = Vec::new();
    for p in parts {
        let sp = summary_path(p);
        let text = std::fs::read_to_string(&sp).map_err(|e| {
            Error::Usage(format!(
                "{}: cannot read the shard's summary: {e}",
                sp.display()
            ))
        })?;
        let s: SweepSummary = serde_json::from_str(&text)
            .map_err(|e| Error::Usage(format!("{}: not a sweep summary: {e}", sp.display())))?;
        let (k, n) = match &s.shard {
            Some(x) => parse_shard(x)?,
            None => (1, 1),
        };
        if s.interrupted {
            return Err(Error::Usage(format!(
                "{}: shard {k}/{n} was interrupted ({} runs written); run it again",
                p.display(),
                s.runs
            )));
        }
        heads.push((p, s, k, n));
    }
    let (_, s0, _, n0) = &heads[0];
    for (p, s, k, n) in &heads {
        if *n != *n0 || s.runs_total != s0.runs_total || s.scenario != s0.scenario {
            return Err(Error::Usage(format!(
                "{}: shard {k}/{n} of {} runs of {} does not belong with {} (shard of {} runs of {} in {} parts)",
                p.display(),
                s.runs_total,
                s.scenario,
                heads[0].0.display(),
                s0.runs_total,
                s0.scenario,
                n0
            )));
        }
    }
    let mut by_k: BTreeMap<usize, &PathBuf> = BTreeMap::new();
    for (p, _, k, n) in &heads {
        if let Some(other) = by_k.insert(*k, p) {
            return Err(Error::Usage(format!(
                "overlapping shards: {} and {} are both shard {k}/{n}",
                other.display(),
                p.display()
            )));
        }
    }
    let missing: Vec<String> = (1..=*n0)
        .filter(|k| !by_k.contains_key(k))
        .map(|k| format!("{k}/{n0}"))
        .collect();
    if !missing.is_empty() {
        return Err(Error::Usage(format!(
            "missing shard(s) {}: a merge needs all {n0} shards",
            missing.join(", ")
        )));
    }
    let runs_total = s0.runs_total;
    let cmd = command_line();
    let _locks = [
        OutputLock::acquire(out, &cmd)?,
        OutputLock::acquire(&out_summary, &cmd)?,
    ];
    // Every line, checked against its shard, then written in run order.
    let mut lines: Vec<(usize, String)> = Vec::with_capacity(runs_total.min(MAX_RUNS));
    for (p, _, k, n) in &heads {
        let text = std::fs::read_to_string(p)
            .map_err(|e| Error::Usage(format!("{}: cannot read: {e}", p.display())))?;
        let mut count = 0;
        for (no, l) in text.lines().enumerate() {
            let v = parse_line(p, no, l)?;
            if v.run >= runs_total || v.run % n != k - 1 {
                return Err(Error::Usage(format!(
                    "{}: line {}: run {} does not belong to shard {k}/{n} of {runs_total} runs",
                    p.display(),
                    no + 1,
                    v.run
                )));
            }
            count += 1;
            lines.push((v.run, l.to_string()));
        }
        if count != shard_len(runs_total, *k, *n) {
            return Err(Error::Usage(format!(
                "{}: shard {k}/{n} has {count} lines, expected {} (truncated?)",
                p.display(),
                shard_len(runs_total, *k, *n)
            )));
        }
    }
    lines.sort_by_key(|x| x.0);
    for w in lines.windows(2) {
        if w[0].0 == w[1].0 {
            return Err(Error::Usage(format!(
                "run {} appears twice among the shards",
                w[0].0
            )));
        }
    }
    let mut f = AtomicFile::create(out)?;
    let tmp = f.partial().to_path_buf();
    {
        let mut w = std::io::BufWriter::new(f.file());
        for (_, l) in &lines {
            w.write_all(l.as_bytes())
                .and_then(|_| w.write_all(b"\n"))
                .map_err(|e| Error::output(&tmp, e))?;
        }
        w.flush().map_err(|e| Error::output(&tmp, e))?;
    }
    f.commit()?;
    let summary = summarize_file(
        out,
        SummaryHead {
            scenario: s0.scenario.clone(),
            runs_total,
            shard: None,
            interrupted: false,
            wall_s: heads.iter().map(|h| h.1.wall_s).sum(),
        },
    )?;
    output::write_json(&out_summary, &summary)?;
    output::print(&format!(
        "merged {} shards: {} ({} runs) and {}\n",
        heads.len(),
        out.display(),
        lines.len(),
        out_summary.display()
    ))
}
