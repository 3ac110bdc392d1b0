//! The Python extension `imstwin._core`: one run of the twin from Python,
//! with a built-in controller or a Python object as each joint's controller.
//!
//! The step loop stays in Rust (`app::run_loaded_with`, the same function
//! the CLI's `run` calls); a Python controller crosses into Python only for
//! its `reset` (once per joint) and `tick` (once per joint and control
//! period), holding the GIL only for that call.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use imstwin::app::{self, RunOptions, StopFlag};
use imstwin::control::registry::Setup;
use imstwin::control::{
    sanitize_command, Command, JointController, Measurement as RsMeasurement,
    Reference as RsReference, Telemetry,
};
use imstwin::error::Error;
use imstwin::scenario::{self, LoadedScenario};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

/// What the sensors give a controller at a control tick: sampled, held,
/// delayed and noisy exactly as a built-in controller sees it.
#[pyclass(frozen, get_all, module = "imstwin")]
#[derive(Clone, Copy)]
struct Measurement {
    /// Time of the tick [s].
    t: f64,
    /// Piston position x_p in [0, stroke] [m].
    position_m: f64,
    /// Chamber A (cap side) pressure, gauge [Pa].
    p_a_pa: f64,
    /// Chamber B (rod side) pressure, gauge [Pa].
    p_b_pa: f64,
    /// Supply pressure, gauge [Pa].
    p_s_pa: f64,
}

#[pymethods]
impl Measurement {
    fn __repr__(&self) -> String {
        format!(
            "Measurement(t={}, position_m={}, p_a_pa={}, p_b_pa={}, p_s_pa={})",
            self.t, self.position_m, self.p_a_pa, self.p_b_pa, self.p_s_pa
        )
    }
}

/// The reference of one joint in piston coordinates at a control tick.
#[pyclass(frozen, get_all, module = "imstwin")]
#[derive(Clone, Copy)]
struct Reference {
    /// Piston position [m].
    position_m: f64,
    /// Piston velocity [m/s].
    velocity_m_s: f64,
    /// Piston acceleration [m/s^2].
    accel_m_s2: f64,
}

#[pymethods]
impl Reference {
    fn __repr__(&self) -> String {
        format!(
            "Reference(position_m={}, velocity_m_s={}, accel_m_s2={})",
            self.position_m, self.velocity_m_s, self.accel_m_s2
        )
    }
}

/// The first Python exception of a run (later ones are dropped) and the
/// flag that stops the run's step loop at its next step.
#[derive(Clone)]
struct Failure {
    err: Arc<Mutex<Option<PyErr>>>,
    stop: StopFlag,
}

impl Failure {
    fn new() -> Self {
        Failure {
            err: Arc::new(Mutex::new(None)),
            stop: Arc::new(AtomicBool::new(false)),
        }
    }
    fn set(&self, e: PyErr) {
        let mut slot = self.err.lock().unwrap_or_else(|p| p.into_inner());
        if slot.is_none() {
            *slot = Some(e);
        }
        self.stop.store(true, Ordering::Relaxed);
    }
    fn take(&self) -> Option<PyErr> {
        self.err.lock().unwrap_or_else(|p| p.into_inner()).take()
    }
    fn failed(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// One joint's controller in Python: `obj.tick(joint, measurement,
/// reference) -> (u_a, u_b)` at each control tick.
struct PyJointController {
    obj: Py<PyAny>,
    joint: Py<PyAny>,
    failure: Failure,
}

impl PyJointController {
    fn tick(&self, py: Python<'_>, m: &RsMeasurement, r: &RsReference) -> PyResult<Command> {
        // Ctrl-C in a long run: KeyboardInterrupt ends it like any exception.
        py.check_signals()?;
        let m = Measurement {
            t: m.t,
            position_m: m.position_m,
            p_a_pa: m.p_a_pa,
            p_b_pa: m.p_b_pa,
            p_s_pa: m.p_s_pa,
        };
        let r = Reference {
            position_m: r.position_m,
            velocity_m_s: r.velocity_m_s,
            accel_m_s2: r.accel_m_s2,
        };
        let out = self.obj.bind(py).call_method1(
            pyo3::intern!(py, "tick"),
            (self.joint.bind(py), Py::new(py, m)?, Py::new(py, r)?),
        )?;
        let (u_a, u_b): (f64, f64) = out.extract().map_err(|_| {
            PyValueError::new_err(format!(
                "tick() of joint {} must return (u_a, u_b), two floats in [-1, 1]; it returned {}",
                self.joint,
                out.repr().map(|s| s.to_string()).unwrap_or_default()
            ))
        })?;
        Ok(Command { u_a, u_b })
    }
}

impl JointController for PyJointController {
    fn update(&mut self, m: &RsMeasurement, r: &RsReference) -> Command {
        if self.failure.failed() {
            // The run stops at its next step: valves closed until then.
            return Command::default();
        }
        match Python::attach(|py| self.tick(py, m, r)) {
            Ok(c) => sanitize_command(c),
            Err(e) => {
                self.failure.set(e);
                Command::default()
            }
        }
    }
    fn telemetry(&self) -> Telemetry {
        Telemetry::default()
    }
    fn funnel_violations(&self) -> u64 {
        0
    }
    fn name(&self) -> &'static str {
        "python"
    }
}

/// `json.loads(text)`.
fn json_to_py(py: Python<'_>, text: &str) -> PyResult<Py<PyAny>> {
    Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
}

fn to_py_err(e: Error) -> PyErr {
    // Input errors (the CLI's exit code 2) are ValueError with its message.
    if e.exit_code() == 2 {
        PyValueError::new_err(e.to_string())
    } else {
        PyRuntimeError::new_err(e.to_string())
    }
}

/// The scenario from a path, or from TOML text (a dict serialized by the
/// Python side) named `<cwd>/NAME.toml`, so a relative `machine.mjcf`
/// resolves against the current directory.
fn load(
    path: Option<PathBuf>,
    text: Option<String>,
    name: &str,
    overrides: &[String],
    controller: Option<&str>,
) -> Result<LoadedScenario, Error> {
    match (path, text) {
        (Some(p), _) => app::load_scenario(&p, overrides, controller),
        (None, Some(text)) => {
            let cwd = std::env::current_dir().map_err(|e| Error::Usage(e.to_string()))?;
            let path = cwd.join(format!("{name}.toml"));
            let file = path.display().to_string();
            let sc = scenario::parse(&text, &file, overrides)?;
            let mjcf_path = if sc.machine.mjcf.is_absolute() {
                sc.machine.mjcf.clone()
            } else {
                cwd.join(&sc.machine.mjcf)
            };
            let mut loaded = LoadedScenario {
                scenario: sc,
                path,
                text,
                overrides: overrides.to_vec(),
                mjcf_path,
            };
            if let Some(c) = controller {
                if !scenario::CONTROLLERS.contains(&c) {
                    return Err(Error::Usage(format!(
                        "--controller {c}: allowed: {}",
                        scenario::CONTROLLERS.join(", ")
                    )));
                }
                loaded.scenario.controller.kind = c.to_string();
            }
            Ok(loaded)
        }
        (None, None) => Err(Error::Usage("give a scenario path or dict".into())),
    }
}

/// One run. `controller` is a built-in name (str) or a Python object with
/// `reset(joint, nominal)` and `tick(joint, measurement, reference)`, then
/// named `name`. Returns the metrics as JSON text.
#[pyfunction]
#[pyo3(signature = (path, text, name, controller, controller_name, overrides, out, command_line, trace=false))]
#[allow(clippy::too_many_arguments)]
fn run_json(
    py: Python<'_>,
    path: Option<PathBuf>,
    text: Option<String>,
    name: String,
    controller: Bound<'_, PyAny>,
    controller_name: String,
    overrides: Vec<String>,
    out: Option<PathBuf>,
    command_line: String,
    trace: bool,
) -> PyResult<String> {
    let builtin: Option<String> = controller.extract().ok();
    let mut loaded = load(path, text, &name, &overrides, builtin.as_deref()).map_err(to_py_err)?;
    if let Some(p) = &out {
        for input in [&loaded.path, &loaded.mjcf_path] {
            if same_file(p, input) {
                return Err(PyValueError::new_err(format!(
                    "out {}: that is an input of the run ({})",
                    p.display(),
                    input.display()
                )));
            }
        }
    }
    let failure = Failure::new();
    let object: Option<Py<PyAny>> = match builtin {
        Some(_) => None,
        None => {
            for m in ["reset", "tick"] {
                if !controller.hasattr(m)? {
                    return Err(PyValueError::new_err(format!(
                        "controller: a built-in name ({}) or an object with reset(joint, nominal) and tick(joint, measurement, reference); {} has no {m}()",
                        scenario::CONTROLLERS.join(", "),
                        controller.repr()?
                    )));
                }
            }
            loaded.scenario.controller.kind = controller_name;
            Some(controller.unbind())
        }
    };
    let stop = failure.stop.clone();
    let result = py.detach(|| {
        let model = app::load_model(&loaded.mjcf_path)?;
        app::check_model(&model, &loaded)?;
        let names: Vec<String> =
            imstwin::sim::actuated_joints(&model, &loaded.mjcf_path.display().to_string())?
                .into_iter()
                .map(|j| j.name)
                .collect();
        let opts = RunOptions {
            mcap: out.as_deref(),
            progress: false,
            stop: Some(&stop),
            command_line,
            trace,
            snapshots: true,
        };
        let outcome = match &object {
            None => app::run_loaded(&model, &loaded, &opts),
            Some(obj) => {
                let f = failure.clone();
                app::run_loaded_with(&model, &loaded, &opts, &mut |s: &Setup| {
                    Python::attach(|py| reset(py, obj, s, &f))
                })
            }
        }?;
        Ok((outcome, names))
    });
    // A Python exception first: in reset (the build failed) or in a tick
    // (the run stopped early, its MCAP finished and marked interrupted).
    if let Some(e) = failure.take() {
        return Err(e);
    }
    let (outcome, names) = result.map_err(to_py_err)?;
    let mut value = serde_json::json!({ "metrics": outcome.metrics });
    if let Some(tr) = &outcome.trace {
        value["trace"] = trace_json(tr, &names);
    }
    serde_json::to_string(&value).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// The decimated trace (50 Hz, compare's plots' data) as
/// `{"t_s", "p_s_mpa", "joints": {name: {...}}}`. NaN (no return pressure)
/// becomes null in JSON; the Python side turns it back into NaN.
fn trace_json(tr: &imstwin::log::Trace, names: &[String]) -> serde_json::Value {
    let mut joints = serde_json::Map::new();
    for (name, j) in names.iter().zip(&tr.joints) {
        joints.insert(
            name.clone(),
            serde_json::json!({
                "q_ref_deg": j.q_ref_deg,
                "q_deg": j.q_deg,
                "error_mm": j.error_mm,
                "funnel_upper_mm": j.funnel_upper_mm,
                "funnel_lower_mm": j.funnel_lower_mm,
                "p_a_mpa": j.p_a_mpa,
                "p_b_mpa": j.p_b_mpa,
                "p_return_mpa": j.p_return_mpa,
            }),
        );
    }
    serde_json::json!({ "t_s": tr.t, "p_s_mpa": tr.p_s_mpa, "joints": joints })
}

/// `obj.reset(joint, nominal)` for the joint of `s`, then its controller.
fn reset(
    py: Python<'_>,
    obj: &Py<PyAny>,
    s: &Setup,
    failure: &Failure,
) -> Result<Box<dyn JointController>, String> {
    let call = || -> PyResult<Box<dyn JointController>> {
        let mut nominal =
            serde_json::to_value(s.nominal).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        nominal["dt_s"] = serde_json::json!(s.dt_s);
        let nominal = json_to_py(py, &nominal.to_string())?;
        let joint = pyo3::types::PyString::new(py, s.joint).into_any().unbind();
        obj.bind(py).call_method1(
            "reset",
            PyTuple::new(py, [joint.bind(py), nominal.bind(py)])?,
        )?;
        Ok(Box::new(PyJointController {
            obj: obj.clone_ref(py),
            joint,
            failure: failure.clone(),
        }))
    };
    call().map_err(|e| {
        let text = e.to_string();
        failure.set(e);
        format!("reset() raised {text}")
    })
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

/// The scenario as imstwin resolves it (defaults merged, overrides applied,
/// validated), as JSON text.
#[pyfunction]
#[pyo3(signature = (path, text, name, overrides))]
fn scenario_json(
    path: Option<PathBuf>,
    text: Option<String>,
    name: String,
    overrides: Vec<String>,
) -> PyResult<String> {
    let loaded = load(path, text, &name, &overrides, None).map_err(to_py_err)?;
    serde_json::to_string(&loaded.scenario).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// `controller.kind` names the built-in controllers accept, in order.
#[pyfunction]
fn controllers() -> Vec<&'static str> {
    scenario::CONTROLLERS.to_vec()
}

/// The per-controller table (Markdown) compare writes, from
/// {controller: metrics JSON}.
#[pyfunction]
fn table_markdown(metrics_json: &str) -> PyResult<String> {
    let all: std::collections::BTreeMap<String, imstwin::sim::Metrics> =
        serde_json::from_str(metrics_json).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(imstwin::log::report::table_markdown(&all))
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Measurement>()?;
    m.add_class::<Reference>()?;
    m.add_function(wrap_pyfunction!(run_json, m)?)?;
    m.add_function(wrap_pyfunction!(controllers, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_json, m)?)?;
    m.add_function(wrap_pyfunction!(table_markdown, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
