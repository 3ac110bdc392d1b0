//! The Python extension `imstwin._core`: runs of the twin from Python, with
//! a built-in controller or a Python object as each joint's controller
//! (`run.rs`), and the step API of an outside agent (`sim.rs`).
//!
//! The step loop stays in Rust (`app::run_loaded_with`, the same function
//! the CLI's `run` calls); a Python controller crosses into Python only for
//! its `reset` (once per joint) and `tick` (once per joint and control
//! period), holding the GIL only for that call. `SimCore` stops the step
//! loop at each control tick (`Twin::begin_tick` / `Twin::apply_commands`)
//! and hands the sensors to Python.

mod data;
mod run;
mod sim;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use imstwin::control::{Measurement as RsMeasurement, Reference as RsReference, Telemetry};
use imstwin::error::Error;
use imstwin::scenario::LoadedScenario;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyInt};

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
    #[new]
    fn new(t: f64, position_m: f64, p_a_pa: f64, p_b_pa: f64, p_s_pa: f64) -> Self {
        Measurement {
            t,
            position_m,
            p_a_pa,
            p_b_pa,
            p_s_pa,
        }
    }
    fn __repr__(&self) -> String {
        format!(
            "Measurement(t={}, position_m={}, p_a_pa={}, p_b_pa={}, p_s_pa={})",
            self.t, self.position_m, self.p_a_pa, self.p_b_pa, self.p_s_pa
        )
    }
    fn __eq__(&self, other: &Self) -> bool {
        (
            self.t,
            self.position_m,
            self.p_a_pa,
            self.p_b_pa,
            self.p_s_pa,
        ) == (
            other.t,
            other.position_m,
            other.p_a_pa,
            other.p_b_pa,
            other.p_s_pa,
        )
    }
}

impl From<&RsMeasurement> for Measurement {
    fn from(m: &RsMeasurement) -> Self {
        Measurement {
            t: m.t,
            position_m: m.position_m,
            p_a_pa: m.p_a_pa,
            p_b_pa: m.p_b_pa,
            p_s_pa: m.p_s_pa,
        }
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
    #[new]
    fn new(position_m: f64, velocity_m_s: f64, accel_m_s2: f64) -> Self {
        Reference {
            position_m,
            velocity_m_s,
            accel_m_s2,
        }
    }
    fn __repr__(&self) -> String {
        format!(
            "Reference(position_m={}, velocity_m_s={}, accel_m_s2={})",
            self.position_m, self.velocity_m_s, self.accel_m_s2
        )
    }
    fn __eq__(&self, other: &Self) -> bool {
        (self.position_m, self.velocity_m_s, self.accel_m_s2)
            == (other.position_m, other.velocity_m_s, other.accel_m_s2)
    }
}

impl From<&RsReference> for Reference {
    fn from(r: &RsReference) -> Self {
        Reference {
            position_m: r.position_m,
            velocity_m_s: r.velocity_m_s,
            accel_m_s2: r.accel_m_s2,
        }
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
        (Some(p), _) => imstwin::app::load_scenario(&p, overrides, controller),
        (None, Some(text)) => {
            let cwd = std::env::current_dir().map_err(|e| Error::Usage(e.to_string()))?;
            let path = cwd.join(format!("{name}.toml"));
            imstwin::app::load_scenario_text(&text, &path, &cwd, overrides, controller)
        }
        (None, None) => Err(Error::Usage("give a scenario path or dict".into())),
    }
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

/// An output path must not be an input of the run.
fn check_output(out: &Path, loaded: &LoadedScenario, what: &str) -> PyResult<()> {
    for input in [&loaded.path, &loaded.mjcf_path] {
        if same_file(out, input) {
            return Err(PyValueError::new_err(format!(
                "{what} {}: that is an input of the run ({})",
                out.display(),
                input.display()
            )));
        }
    }
    Ok(())
}

/// The telemetry fields with their defaults, as JSON (floats stay floats,
/// counters and modes are integers).
fn telemetry_fields() -> &'static serde_json::Map<String, serde_json::Value> {
    static FIELDS: OnceLock<serde_json::Map<String, serde_json::Value>> = OnceLock::new();
    FIELDS.get_or_init(|| match serde_json::to_value(Telemetry::default()) {
        Ok(serde_json::Value::Object(m)) => m,
        _ => serde_json::Map::new(),
    })
}

/// A Python controller's telemetry dict (keys of `Telemetry`, SI units in
/// the names; missing keys are 0) as the Rust struct the logs write.
fn telemetry_from_dict(d: &Bound<'_, PyDict>, joint: &str) -> PyResult<Telemetry> {
    let fields = telemetry_fields();
    let mut map = fields.clone();
    for (k, v) in d.iter() {
        let key: String = k.extract().map_err(|_| {
            PyValueError::new_err(format!("telemetry of joint {joint}: keys are strings"))
        })?;
        let Some(default) = fields.get(&key) else {
            let mut names: Vec<&str> = fields.keys().map(String::as_str).collect();
            names.sort_unstable();
            return Err(PyValueError::new_err(format!(
                "telemetry of joint {joint}: unknown key '{key}'; allowed: {}",
                names.join(", ")
            )));
        };
        let bad = |what: &str| {
            PyValueError::new_err(format!(
                "telemetry of joint {joint}: '{key}' = {}: {what}",
                v.repr().map(|r| r.to_string()).unwrap_or_default()
            ))
        };
        let value = if default.is_f64() {
            let x: f64 = v.extract().map_err(|_| bad("a finite float"))?;
            if v.is_instance_of::<PyBool>() || !x.is_finite() {
                return Err(bad("a finite float"));
            }
            serde_json::json!(x)
        } else {
            if !v.is_instance_of::<PyInt>() || v.is_instance_of::<PyBool>() {
                return Err(bad("an integer"));
            }
            let n: i64 = v.extract().map_err(|_| bad("an integer"))?;
            serde_json::json!(n)
        };
        map.insert(key, value);
    }
    serde_json::from_value(serde_json::Value::Object(map))
        .map_err(|e| PyValueError::new_err(format!("telemetry of joint {joint}: {e}")))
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
    imstwin::registry::CONTROLLERS.to_vec()
}

/// The telemetry keys a Python controller may report, sorted.
#[pyfunction]
fn telemetry_keys() -> Vec<String> {
    let mut k: Vec<String> = telemetry_fields().keys().cloned().collect();
    k.sort_unstable();
    k
}

/// A shipped file (`scenarios/flat-ground.toml`, `mjcf/scene.xml`) as the
/// CLI finds it: `$IMSTWIN_HOME`, the current folder, ... (ValueError
/// listing the places tried).
#[pyfunction]
fn find_shipped(rel: &str) -> PyResult<PathBuf> {
    imstwin::app::find_shipped(rel).map_err(to_py_err)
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
    m.add_class::<sim::SimCore>()?;
    m.add_function(wrap_pyfunction!(run::run_json, m)?)?;
    m.add_function(wrap_pyfunction!(run::compare_json, m)?)?;
    m.add_function(wrap_pyfunction!(controllers, m)?)?;
    m.add_function(wrap_pyfunction!(telemetry_keys, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_json, m)?)?;
    m.add_function(wrap_pyfunction!(table_markdown, m)?)?;
    m.add_function(wrap_pyfunction!(find_shipped, m)?)?;
    m.add_function(wrap_pyfunction!(data::export_files, m)?)?;
    m.add_function(wrap_pyfunction!(data::mcap_tables, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
