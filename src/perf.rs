//! Speed and scale: `bench` (the full twin against bare `mj_step` of the
//! same model) and `sweep` (Monte-Carlo runs over all cores, shardable).

use crate::app::{load_model, load_physics_model, load_scenario, run_loaded, RunOptions, StopFlag};
use crate::error::{Error, Result};
use crate::mujoco::Data;
use crate::scenario::{LoadedScenario, Scenario, JOINTS};
use crate::sim::{CylinderMap, JointIds, Metrics};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What `bench --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub scenario: String,
    pub simulated_s: f64,
    pub physics_dt: f64,
    pub repetitions: usize,
    /// Simulated seconds per wall second, full twin, logging off (best of reps).
    pub realtime_factor: f64,
    /// Wall time of one full twin step [us].
    pub step_us: f64,
    /// Wall time of one bare `mj_step` of the same model at the same step [us]
    /// (the lean physics model the twin steps).
    pub bare_mj_step_us: f64,
    /// Bare `mj_step` of the full model (visual geoms included) [us].
    pub bare_mj_step_us_full: f64,
    /// step_us - bare_mj_step_us: the twin's own share (hydraulics, control,
    /// bookkeeping) [us].
    pub twin_share_us: f64,
    /// The run with MCAP logging and the scenario's snapshots (the README's
    /// main command), simulated s per wall s of the step loop; the render
    /// worker's time is reported apart.
    pub realtime_factor_rendered: f64,
    /// Wall time of that whole run, waiting for the last picture included [s].
    pub rendered_run_wall_s: f64,
    /// step_us / bare_mj_step_us.
    pub overhead_ratio: f64,
    /// The same run with full MCAP logging.
    pub realtime_factor_logged: f64,
    pub step_us_logged: f64,
    pub mcap_bytes: u64,
    /// Peak resident memory [MB] (VmHWM) after the runs, before any render.
    pub peak_rss_mb_no_render: f64,
    /// One snapshot PNG: the first (OSMesa/llvmpipe context included) and a
    /// later one [ms].
    pub snapshot_first_ms: f64,
    pub snapshot_ms: f64,
    /// Peak resident memory of this process [MB] (VmHWM), rendering included
    /// (llvmpipe's context is ~90 MB, once).
    pub peak_rss_mb: f64,
    pub machine: String,
}

fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|v| v.parse::<f64>().ok())
            })
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(0.0)
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    format!("{cpu}, {cores} cores")
}

pub fn bench(scenario: Option<PathBuf>, reps: usize, json: bool) -> Result<()> {
    let path = scenario.unwrap_or_else(|| {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/flat-ground.toml")
    });
    let loaded = load_scenario(&path, &[], None)?;
    let model = load_model(&loaded.mjcf_path)?;
    let lean = load_physics_model(&loaded.mjcf_path)?; // lean model
    let sc = &loaded.scenario;
    let steps = (sc.duration / sc.sim.physics_dt).round() as u64;
    if reps == 0 {
        return Err(Error::Usage("--reps 0: allowed range is [1, ...)".into()));
    }
    let quiet = |mcap| RunOptions {
        mcap,
        progress: false,
        stop: None,
        command_line: "imstwin bench".into(),
        trace: false,
        snapshots: false,
    };

    // Full twin, logging off.
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t0 = Instant::now();
        let out = run_loaded(&lean, &loaded, &quiet(None))?; // lean model
        if let Some(e) = out.stopped {
            return Err(e);
        }
        best = best.min(t0.elapsed().as_secs_f64());
    }
    let step_us = best / steps as f64 * 1e6;

    // Bare mj_step of the same model and step, holding the arm with
    // constant gravity-balancing forces so it does the same kind of work.
    // lean model: both models, bare.
    let bare_us_of = |model: &crate::mujoco::Model| -> Result<f64> {
        let mut bare_best = f64::INFINITY;
        for _ in 0..reps {
            let mut d = Data::with_private_model(model)?;
            {
                let pm = d.private_model_mut()?;
                pm.set_timestep(sc.sim.physics_dt);
            }
            d.forward()?;
            let ids: Vec<JointIds> = JOINTS
                .iter()
                .map(|j| JointIds::find(d.model(), j))
                .collect::<std::result::Result<_, _>>()?;
            for id in &ids {
                // four-bar: the holding force through the chain (the bucket
                // tendon spans the side link, not the bucket hinge).
                let f = CylinderMap::build(d.model(), id, 181)?.holding_force_n(&d, id);
                d.ctrl_mut()[id.actuator] = f;
            }
            let t0 = Instant::now();
            for _ in 0..steps {
                d.step()?;
            }
            bare_best = bare_best.min(t0.elapsed().as_secs_f64());
        }
        Ok(bare_best / steps as f64 * 1e6)
    };
    let bare_us = bare_us_of(&lean)?;
    let bare_us_full = bare_us_of(&model)?;

    // With full MCAP logging (every channel; the snapshots are timed apart,
    // since a render costs the same whatever the run's length).
    let tmp = std::env::temp_dir().join(format!("imstwin-bench-{}.mcap", std::process::id()));
    let mut logged_best = f64::INFINITY;
    for _ in 0..reps {
        let t0 = Instant::now();
        let out = run_loaded(&model, &loaded, &quiet(Some(&tmp)))?;
        if let Some(e) = out.stopped {
            return Err(e);
        }
        logged_best = logged_best.min(t0.elapsed().as_secs_f64());
    }
    let mcap_bytes = std::fs::metadata(&tmp).map(|m| m.len()).unwrap_or(0);
    let _ = std::fs::remove_file(&tmp);
    let peak_rss_mb_no_render = peak_rss_mb();

    // render worker: the README's main command (MCAP and snapshots), once.
    let (realtime_factor_rendered, rendered_run_wall_s) = {
        let t0 = Instant::now();
        let mut opts = quiet(Some(&tmp));
        opts.snapshots = true;
        let out = run_loaded(&model, &loaded, &opts)?;
        let _ = std::fs::remove_file(&tmp);
        if let Some(e) = out.stopped {
            return Err(e);
        }
        (out.metrics.realtime_factor, t0.elapsed().as_secs_f64())
    };

    // One snapshot: the first (context creation included) and the next.
    let (snapshot_first_ms, snapshot_ms) = {
        let glyphs = crate::app::cylinder_glyphs(&model, sc)?;
        let t0 = Instant::now();
        let mut r =
            crate::mujoco::render::Renderer::new(&model, sc.snapshots.width, sc.snapshots.height)?;
        let mut d = Data::new(&model)?;
        d.forward()?;
        r.render(&mut d, Some(&sc.snapshots.camera), &glyphs)?
            .encode_png()?;
        let first = t0.elapsed().as_secs_f64() * 1e3;
        let t1 = Instant::now();
        r.render(&mut d, Some(&sc.snapshots.camera), &glyphs)?
            .encode_png()?;
        (first, t1.elapsed().as_secs_f64() * 1e3)
    };

    let report = BenchReport {
        scenario: path.display().to_string(),
        simulated_s: sc.duration,
        physics_dt: sc.sim.physics_dt,
        repetitions: reps,
        realtime_factor: sc.duration / best,
        step_us,
        bare_mj_step_us: bare_us,
        bare_mj_step_us_full: bare_us_full,
        twin_share_us: step_us - bare_us,
        realtime_factor_rendered,
        rendered_run_wall_s,
        overhead_ratio: step_us / bare_us,
        realtime_factor_logged: sc.duration / logged_best,
        step_us_logged: logged_best / steps as f64 * 1e6,
        mcap_bytes,
        peak_rss_mb_no_render,
        snapshot_first_ms,
        snapshot_ms,
        peak_rss_mb: peak_rss_mb(),
        machine: machine(),
    };
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).map_err(|e| Error::Usage(e.to_string()))?
        );
    } else {
        println!(
            "{}: {:.0}x real time ({:.2} us/step), bare mj_step {:.2} us/step (full model {:.2}), \
             overhead ratio {:.2}, logged {:.0}x real time, with snapshots {:.0}x ({:.2} s wall), \
             peak RSS {:.1} MB ({:.1} MB before rendering) ({})",
            report.scenario,
            report.realtime_factor,
            report.step_us,
            report.bare_mj_step_us,
            report.bare_mj_step_us_full,
            report.overhead_ratio,
            report.realtime_factor_logged,
            report.realtime_factor_rendered,
            report.rendered_run_wall_s,
            report.peak_rss_mb,
            report.peak_rss_mb_no_render,
            report.machine
        );
    }
    Ok(())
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

/// The parameters drawn for one sweep run.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Draw {
    pub payload_kg: f64,
    pub bulk_modulus_scale: f64,
    pub friction_scale: f64,
    pub valve_gain_scale: f64,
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

/// Draw run `index`'s parameters and apply them to a copy of the scenario.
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
        bulk_modulus_scale: uniform(1.0 - w.bulk_modulus_rel, 1.0 + w.bulk_modulus_rel),
        friction_scale: uniform(1.0 - w.friction_rel, 1.0 + w.friction_rel),
        valve_gain_scale: uniform(1.0 - w.valve_gain_rel, 1.0 + w.valve_gain_rel),
        noise_scale: uniform(w.noise_scale[0], w.noise_scale[1]),
    };
    let mut s = base.clone();
    s.seed = seed;
    if w.payload_kg[1] > 0.0 {
        s.payload.mass_kg = d.payload_kg;
    }
    s.machine.fluid.oil_bulk_modulus_pa *= d.bulk_modulus_scale;
    // The plant only: the controllers' model ([controller.nominal]) was
    // frozen from the unperturbed scenario when it was loaded.
    for a in s.machine.joints.values_mut() {
        a.cylinder.friction.viscous_n_s_per_m *= d.friction_scale;
        a.cylinder.friction.coulomb_n *= d.friction_scale;
        a.cylinder.friction.coulomb_per_pa *= d.friction_scale;
        a.valve.rated_flow_lpm *= d.valve_gain_scale;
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

/// Summary statistics of the lines of a sweep.
#[derive(Debug, Clone, Serialize)]
pub struct SweepSummary {
    pub runs: usize,
    pub failed_runs: usize,
    pub interrupted: bool,
    /// Fraction of runs with at least one funnel violation on any joint.
    pub funnel_violation_rate: f64,
    pub joints: std::collections::BTreeMap<String, Stats>,
    pub pump_kj: Stats,
    pub wall_s: f64,
}

#[derive(Debug, Clone, Serialize, Default)]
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
    v.sort_by(|a, b| a.1.total_cmp(&b.1));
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

pub fn summarize(lines: &[SweepLine], wall_s: f64, interrupted: bool) -> SweepSummary {
    let mut joints = std::collections::BTreeMap::new();
    for j in JOINTS {
        let v: Vec<(usize, f64)> = lines
            .iter()
            .map(|l| (l.run, l.metrics.joints[j].mae_deg))
            .collect();
        joints.insert(format!("{j}_mae_deg"), stats(&v));
    }
    let violated = lines
        .iter()
        .filter(|l| l.metrics.joints.values().any(|j| j.funnel_violations > 0))
        .count();
    SweepSummary {
        runs: lines.len(),
        failed_runs: lines.iter().filter(|l| l.metrics.failure.is_some()).count(),
        interrupted,
        funnel_violation_rate: if lines.is_empty() {
            0.0
        } else {
            violated as f64 / lines.len() as f64
        },
        joints,
        pump_kj: stats(
            &lines
                .iter()
                .map(|l| (l.run, l.metrics.energy.pump_j / 1e3))
                .collect::<Vec<_>>(),
        ),
        wall_s,
    }
}

/// Run the sweep's runs for this shard (or the one `only` run).
pub fn sweep_lines(
    model: &crate::mujoco::Model,
    loaded: &LoadedScenario,
    a: &SweepArgs,
) -> Result<(Vec<SweepLine>, bool)> {
    let (k, n) = match &a.shard {
        Some(s) => parse_shard(s)?,
        None => (1, 1),
    };
    if a.runs == 0 {
        return Err(Error::Usage("--runs must be at least 1".into()));
    }
    let indices: Vec<usize> = match a.only {
        Some(i) if i >= a.runs => {
            return Err(Error::Usage(format!(
                "--run {i}: allowed range is [0, {}]",
                a.runs - 1
            )))
        }
        Some(i) => vec![i],
        None => (0..a.runs).filter(|i| i % n == k - 1).collect(),
    };
    // Validate one draw up front so bad input fails before any work.
    let file = loaded.path.display().to_string();
    if a.jobs == Some(0) {
        return Err(Error::Usage(
            "--jobs 0: allowed range is [1, ...) (default: all cores)".into(),
        ));
    }
    let jobs = a
        .jobs
        .unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        })
        .max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| Error::Usage(format!("--jobs {jobs}: {e}")))?;
    use rayon::prelude::*;
    let results: Vec<Result<Option<SweepLine>>> = pool.install(|| {
        indices
            .par_iter()
            .map(|&i| {
                if a.stop.load(std::sync::atomic::Ordering::Relaxed) {
                    return Ok(None);
                }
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
                        stop: Some(&a.stop),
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
            })
            .collect()
    });
    let mut lines = Vec::new();
    let mut interrupted = false;
    for r in results {
        match r? {
            Some(l) => lines.push(l),
            None => interrupted = true,
        }
    }
    lines.sort_by_key(|l| l.run);
    Ok((lines, interrupted))
}

pub fn sweep(a: &SweepArgs) -> Result<()> {
    let loaded = load_scenario(&a.scenario, &a.set, a.controller.as_deref())?;
    let model = load_physics_model(&loaded.mjcf_path)?; // lean model: sweeps write no MCAP
    let t0 = Instant::now();
    let (lines, interrupted) = sweep_lines(&model, &loaded, a)?;
    let wall = t0.elapsed().as_secs_f64();
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::output(dir, e))?;
    }
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&a.out).map_err(|e| Error::output(&a.out, e))?,
    );
    for l in &lines {
        let text = serde_json::to_string(l).map_err(|e| Error::output(&a.out, e))?;
        writeln!(f, "{text}").map_err(|e| Error::output(&a.out, e))?;
    }
    f.flush().map_err(|e| Error::output(&a.out, e))?;
    let summary = summarize(&lines, wall, interrupted);
    let summary_path = a.out.with_extension("summary.json");
    std::fs::write(
        &summary_path,
        serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n",
    )
    .map_err(|e| Error::output(&summary_path, e))?;
    println!(
        "{}",
        serde_json::to_string_pretty(&summary).unwrap_or_default()
    );
    println!(
        "wrote {} ({} runs) and {}",
        a.out.display(),
        lines.len(),
        summary_path.display()
    );
    if interrupted {
        return Err(Error::Interrupted { time: 0.0 });
    }
    Ok(())
}
