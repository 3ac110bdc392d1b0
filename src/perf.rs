//! Speed: `bench`, the full twin against bare `mj_step` of the same model.
//! (The sweep is in `sweep.rs`; both build on the run helpers in `app.rs`,
//! which import neither.)

use crate::app::{
    find_shipped, load_model, load_physics_model, load_scenario, run_loaded, RunOptions, StopFlag,
};
use crate::error::{Error, Result};
use crate::mujoco::Data;
use crate::output;
use crate::scenario::JOINTS;
use crate::sim::{CylinderMap, JointIds};
use serde::Serialize;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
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

pub fn bench(scenario: Option<PathBuf>, reps: usize, json: bool, stop: StopFlag) -> Result<()> {
    let path = match scenario {
        Some(p) => p,
        None => find_shipped("scenarios/flat-ground.toml")?,
    };
    // SIGINT/SIGTERM end the bench between (and inside) its measurements;
    // nothing is printed for an unfinished bench.
    let check_stop = || -> Result<()> {
        if stop.load(Ordering::Relaxed) {
            Err(Error::Stopped(
                "bench stopped before its figures were complete; nothing printed".into(),
            ))
        } else {
            Ok(())
        }
    };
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
        stop: Some(&stop),
        command_line: "imstwin bench".into(),
        trace: false,
        snapshots: false,
    };

    // Full twin, logging off.
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t0 = Instant::now();
        check_stop()?;
        let out = run_loaded(&lean, &loaded, &quiet(None))?; // lean model
        check_stop()?;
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
            check_stop()?;
            let t0 = Instant::now();
            for k in 0..steps {
                if k % 4096 == 0 {
                    check_stop()?;
                }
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
        check_stop()?;
        let out = run_loaded(&model, &loaded, &quiet(Some(&tmp)));
        let out = match out {
            Ok(o) => o,
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                return Err(e);
            }
        };
        if let Some(e) = out.stopped.or(out.write_error) {
            let _ = std::fs::remove_file(&tmp);
            let _ = std::fs::remove_file(output::partial_path(&tmp));
            check_stop()?;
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

    check_stop()?;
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
    check_stop()?;
    if json {
        output::print(&format!(
            "{}\n",
            serde_json::to_string_pretty(&report).map_err(|e| Error::Usage(e.to_string()))?
        ))?;
    } else {
        output::print(&format!(
            "{}: {:.0}x real time ({:.2} us/step), bare mj_step {:.2} us/step (full model {:.2}), \
             overhead ratio {:.2}, logged {:.0}x real time, with snapshots {:.0}x ({:.2} s wall), \
             peak RSS {:.1} MB ({:.1} MB before rendering) ({})\n",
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
        ))?;
    }
    Ok(())
}
