//! `imstwin rig-log SCENARIO --out LOG.csv|LOG.parquet --map-out MAP.toml`:
//! what a rig's logger records of a run, one row per control tick: the
//! valve commands the controller gave, its sensors' readings (noise,
//! quantisation and I/O latency as `[sensors]` says), the reference it was
//! given, the supply pressure it read. With `--set` the log's machine may
//! differ from the scenario (a machine built to tolerance): the map written
//! beside it names the scenario without those overrides, so that a
//! calibration starts from the scenario's (datasheet) values.

use crate::app::{self, StopFlag};
use crate::control::NoiseShape;
use crate::error::{Error, Result};
use crate::output::{check_distinct, OutputLock};
use crate::run::{Products, Run, Sink, SinkOutput};
use crate::sim::{Metrics, Twin};
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;

pub struct RigLogArgs {
    pub scenario: PathBuf,
    pub out: PathBuf,
    pub map_out: Option<PathBuf>,
    pub controller: Option<String>,
    pub set: Vec<String>,
    /// The map's `twin.initial_average_s` (the log starts at rest for it).
    pub initial_average_s: f64,
    pub stop: StopFlag,
}

/// The columns of a rig log, one value per tick.
struct Columns {
    names: Vec<String>,
    values: Vec<Vec<f64>>,
}

impl Columns {
    fn push_row(&mut self, row: &[f64]) {
        for (c, v) in self.values.iter_mut().zip(row) {
            c.push(*v);
        }
    }
}

/// The rig's logger as a sink of the run: one row per control tick.
struct RowSink {
    cols: Columns,
    row: Vec<f64>,
}

impl Sink for RowSink {
    fn name(&self) -> &'static str {
        "rig log"
    }

    fn step(&mut self, twin: &Twin) -> Result<()> {
        let s = twin.sample();
        if !s.control_tick {
            return Ok(());
        }
        let row = &mut self.row;
        row.clear();
        row.push(s.t_s);
        for js in &s.joints {
            let m = &js.measurement;
            row.extend([
                js.command.u_a,
                js.command.u_b,
                m.position_m * 1e3,
                m.p_a_pa * 1e-6,
                m.p_b_pa * 1e-6,
                js.controller_reference.position_m * 1e3,
            ]);
        }
        row.push(
            s.joints
                .first()
                .map_or(f64::NAN, |j| j.measurement.p_s_pa * 1e-6),
        );
        self.cols.push_row(row);
        Ok(())
    }

    fn finish(&mut self, _metrics: &Metrics, _products: &Products) -> Result<SinkOutput> {
        Ok(SinkOutput::None)
    }
}

/// `to` relative to the folder `from` (both made absolute), for a map
/// that names its scenario wherever the two are moved together.
fn relative(to: &Path, from: &Path) -> PathBuf {
    let to = crate::output::canonical(to);
    let from = crate::output::canonical(from);
    let a: Vec<Component> = to.components().collect();
    let b: Vec<Component> = from.components().collect();
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut p = PathBuf::new();
    for _ in common..b.len() {
        p.push("..");
    }
    for c in &a[common..] {
        p.push(c.as_os_str());
    }
    p
}

pub fn rig_log(a: &RigLogArgs) -> Result<()> {
    let loaded = app::load_scenario(&a.scenario, &a.set, a.controller.as_deref())?;
    let ext = a
        .out
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    if ext != "csv" && ext != "parquet" {
        return Err(Error::Usage(format!(
            "--out {}: the log's name must end in .csv or .parquet",
            a.out.display()
        )));
    }
    if !(0.0..=60.0).contains(&a.initial_average_s) {
        return Err(Error::Usage(format!(
            "--initial-average {}: allowed [0, 60] s",
            a.initial_average_s
        )));
    }
    let mut outputs: Vec<(&str, &Path)> = vec![("--out", a.out.as_path())];
    if let Some(m) = &a.map_out {
        outputs.push(("--map-out", m.as_path()));
    }
    check_distinct(
        &[("scenario", &loaded.path), ("MJCF", &loaded.mjcf_path)],
        &outputs,
    )?;
    let physics = app::load_physics_model(&loaded.mjcf_path)?;
    let cmd = app::command_line();
    let _locks = outputs
        .iter()
        .map(|(_, p)| OutputLock::acquire(p, &cmd))
        .collect::<Result<Vec<_>>>()?;
    let sc = &loaded.scenario;
    let file = loaded.path.display().to_string();
    let twin = Twin::new(&physics, sc, &sc.controller.kind, &file)
        .map_err(|e| app::model_error(&loaded.mjcf_path, e))?;
    let names: Vec<String> = twin.joints().iter().map(|j| j.name.clone()).collect();
    let mut cols = Columns {
        names: vec!["t_s".into()],
        values: Vec::new(),
    };
    for j in &names {
        for f in [
            "u_a",
            "u_b",
            "stroke_mm",
            "p_a_mpa",
            "p_b_mpa",
            "reference_mm",
        ] {
            cols.names.push(format!("{j}_{f}"));
        }
    }
    cols.names.push("p_s_mpa".into());
    cols.values = vec![Vec::new(); cols.names.len()];
    let mut rows = RowSink {
        row: Vec::with_capacity(cols.names.len()),
        cols,
    };
    let mut run = Run::start(
        twin,
        vec![Box::new(&mut rows)],
        &loaded.stem(),
        Some(&a.stop),
        None,
    );
    run.to_end();
    let outcome = run.finish();
    // A log cut short is not a rig's log: nothing is written.
    if let Some(e) = outcome.stopped {
        return Err(e);
    }
    let cols = rows.cols;
    match ext.as_str() {
        "csv" => write_csv(&a.out, &cols)?,
        _ => write_parquet(&a.out, &cols)?,
    }
    if let Some(m) = &a.map_out {
        let text = map_text(a, &loaded, &names, m);
        crate::output::write_atomic(m, text.as_bytes())?;
    }
    crate::output::print(&format!(
        "wrote {} ({} rows, {} columns){}\n",
        a.out.display(),
        cols.values[0].len(),
        cols.names.len(),
        a.map_out
            .as_ref()
            .map(|m| format!(" and {}", m.display()))
            .unwrap_or_default()
    ))
}

/// Standard deviation of a reading with a `+-band` noise read as
/// `shape`, quantised to `quantum`.
pub fn sensor_sigma(shape: NoiseShape, band: f64, quantum: f64) -> f64 {
    let s = match shape {
        NoiseShape::Gaussian3Sigma => band / 3.0,
        NoiseShape::Uniform => band / 3f64.sqrt(),
    };
    (s * s + quantum * quantum / 12.0).sqrt()
}

fn map_text(
    a: &RigLogArgs,
    loaded: &crate::scenario::LoadedScenario,
    joints: &[String],
    map: &Path,
) -> String {
    let sc = &loaded.scenario;
    let se = &sc.sensors;
    let map_dir = map
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let log_rel = relative(&a.out, map_dir);
    let sc_rel = relative(&loaded.path, map_dir);
    let x_sigma = sensor_sigma(se.noise_shape, se.position_noise_m, se.position_quantum_m) * 1e3;
    let p_sigma = sensor_sigma(se.noise_shape, se.pressure_noise_pa, se.pressure_quantum_pa) * 1e-6;
    let lat = se.latency_s;
    let mut s = format!(
        "# The map of {} (written by `imstwin rig-log {}`{}).\n\
         # One row per control tick: the valve commands, the sensors' readings\n\
         # (noise {:?}, latency {lat} s), the reference; the twin below is the\n\
         # scenario as written (any --set of the log's machine is not repeated here),\n\
         # on the machine its values state (no as-built draw: the rig's own\n\
         # tolerances are what a calibration finds).\n\n\
         [log]\ntime = {{ column = \"t_s\", unit = \"s\" }}\n\n\
         [twin]\nscenario = {:?}\ncontroller = \"open-loop\"\npose = \"log\"\npressures = \"log\"\ninitial_average_s = {}\nset = [\"machine.build=datasheet\"]\n",
        log_rel.display(),
        a.scenario.display(),
        if a.set.is_empty() { String::new() } else { format!(" with {} overrides", a.set.len()) },
        se.noise_shape,
        sc_rel.display().to_string(),
        a.initial_average_s,
    );
    for j in joints {
        s += &format!(
            "\n[joints.{j}]\n\
             u_a = {{ column = \"{j}_u_a\" }}\n\
             u_b = {{ column = \"{j}_u_b\" }}\n\
             stroke = {{ column = \"{j}_stroke_mm\", unit = \"mm\", latency_s = {lat}, noise = {x_sigma:.6} }}\n\
             p_a = {{ column = \"{j}_p_a_mpa\", unit = \"MPa\", latency_s = {lat}, noise = {p_sigma:.6} }}\n\
             p_b = {{ column = \"{j}_p_b_mpa\", unit = \"MPa\", latency_s = {lat}, noise = {p_sigma:.6} }}\n\
             reference = {{ column = \"{j}_reference_mm\", unit = \"mm\" }}\n"
        );
    }
    s += &format!(
        "\n[supply]\npressure = {{ column = \"p_s_mpa\", unit = \"MPa\", latency_s = {lat}, noise = {p_sigma:.6} }}\n"
    );
    s
}

fn write_csv(path: &Path, c: &Columns) -> Result<()> {
    let mut text = c.names.join(",");
    text.push('\n');
    let n = c.values[0].len();
    for i in 0..n {
        let line: Vec<String> = c.values.iter().map(|v| format!("{}", v[i])).collect();
        text += &line.join(",");
        text.push('\n');
    }
    crate::output::write_atomic(path, text.as_bytes())
}

fn write_parquet(path: &Path, c: &Columns) -> Result<()> {
    use arrow_array::{ArrayRef, Float64Array, RecordBatch};
    use arrow_schema::{DataType, Field, Schema};
    use parquet::arrow::ArrowWriter;
    let fields: Vec<Field> = c
        .names
        .iter()
        .map(|n| Field::new(n, DataType::Float64, false))
        .collect();
    let arrays: Vec<ArrayRef> = c
        .values
        .iter()
        .map(|v| Arc::new(Float64Array::from(v.clone())) as ArrayRef)
        .collect();
    let batch = RecordBatch::try_new(Arc::new(Schema::new(fields)), arrays)
        .map_err(|e| Error::output(path, e))?;
    let mut f = crate::output::AtomicFile::create(path)?;
    let partial = f.partial().to_path_buf();
    {
        let file = f
            .file()
            .try_clone()
            .map_err(|e| Error::output(&partial, e))?;
        let mut w = ArrowWriter::try_new(file, batch.schema(), None)
            .map_err(|e| Error::output(&partial, e))?;
        w.write(&batch).map_err(|e| Error::output(&partial, e))?;
        w.close().map_err(|e| Error::output(&partial, e))?;
    }
    f.commit().map(|_| ())
}
