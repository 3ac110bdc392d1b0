//! `run` and `compare` from Python: the CLI's step loop with built-in or
//! Python controllers.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use imstwin::app;
use imstwin::control::{
    sanitize_command, Command, JointController, Measurement as RsMeasurement,
    Reference as RsReference, Telemetry,
};
use imstwin::error::Error;
use imstwin::mujoco::Model;
use imstwin::registry::Setup;
use imstwin::run::{
    check_compare_outputs, compare_outputs, lock_compare_outputs, run_scenario, CompareEntry,
    CompareOptions, CompareOutcome, Controllers, Machine, RunOptions, RunOutcome, StopFlag,
};
use imstwin::scenario::LoadedScenario;
use imstwin::sim::machine::joint_names;
use imstwin::sim::ControllerFactory;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::{
    check_output, json_to_py, load, telemetry_from_dict, to_py_err, Measurement, Reference,
};

/// The first Python exception of a run (later ones are dropped), its text
/// for the metrics, and the flag that stops the run's step loop at its next
/// step.
#[derive(Clone)]
struct Failure {
    err: Arc<Mutex<Option<(PyErr, String)>>>,
    stop: StopFlag,
    controller: String,
}

impl Failure {
    /// The failure slot of controller `controller`; `stop`, a stop flag
    /// shared with other runs (else its own).
    fn new(controller: &str, stop: Option<StopFlag>) -> Self {
        Failure {
            err: Arc::new(Mutex::new(None)),
            stop: stop.unwrap_or_else(|| Arc::new(AtomicBool::new(false))),
            controller: controller.to_string(),
        }
    }
    /// Whether this controller raised (not another sharing the flag).
    fn failed_here(&self) -> bool {
        self.err.lock().unwrap_or_else(|p| p.into_inner()).is_some()
    }
    fn set(&self, py: Python<'_>, e: PyErr, context: &str) {
        let text = format!(
            "the Python controller {} raised in {context}: {}",
            self.controller,
            exception_text(py, &e)
        );
        self.set_text(e, text);
    }
    /// Store `e` with its text for the metrics (the first one only) and
    /// stop the run.
    fn set_text(&self, e: PyErr, text: String) {
        let mut slot = self.err.lock().unwrap_or_else(|p| p.into_inner());
        if slot.is_none() {
            *slot = Some((e, text));
        }
        self.stop.store(true, Ordering::Relaxed);
    }
    fn take(&self) -> Option<PyErr> {
        self.err
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .take()
            .map(|(e, _)| e)
    }
    fn message(&self) -> Option<String> {
        self.err
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .as_ref()
            .map(|(_, t)| t.clone())
    }
    fn failed(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// `TypeName: message` of a Python exception.
fn exception_text(py: Python<'_>, e: &PyErr) -> String {
    let ty = e
        .get_type(py)
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "Exception".into());
    format!("{ty}: {}", e.value(py))
}

/// One joint's controller in Python: `obj.tick(joint, measurement,
/// reference) -> (u_a, u_b)` or `(u_a, u_b, telemetry)` at each control tick.
struct PyJointController {
    obj: Py<PyAny>,
    joint: Py<PyAny>,
    joint_name: String,
    failure: Failure,
    telemetry: Telemetry,
}

impl PyJointController {
    fn tick(
        &self,
        py: Python<'_>,
        m: &RsMeasurement,
        r: &RsReference,
    ) -> PyResult<(Command, Option<Telemetry>)> {
        // Ctrl-C in a long run: KeyboardInterrupt ends it like any exception.
        py.check_signals()?;
        let out = self.obj.bind(py).call_method1(
            pyo3::intern!(py, "tick"),
            (
                self.joint.bind(py),
                Py::new(py, Measurement::from(m))?,
                Py::new(py, Reference::from(r))?,
            ),
        )?;
        if let Ok((u_a, u_b)) = out.extract::<(f64, f64)>() {
            return Ok((Command { u_a, u_b }, None));
        }
        if let Ok((u_a, u_b, d)) = out.extract::<(f64, f64, Bound<'_, PyDict>)>() {
            let tel = telemetry_from_dict(&d, &self.joint_name)?;
            return Ok((Command { u_a, u_b }, Some(tel)));
        }
        Err(PyValueError::new_err(format!(
            "tick() of joint {} must return (u_a, u_b), two floats in [-1, 1], or (u_a, u_b, telemetry_dict); it returned {}",
            self.joint_name,
            out.repr().map(|s| s.to_string()).unwrap_or_default()
        )))
    }
}

impl JointController for PyJointController {
    fn update(&mut self, m: &RsMeasurement, r: &RsReference) -> Command {
        if self.failure.failed() {
            // The run stops at its next step: valves closed until then.
            return Command::default();
        }
        Python::attach(|py| match self.tick(py, m, r) {
            Ok((c, tel)) => {
                if let Some(t) = tel {
                    self.telemetry = t;
                }
                sanitize_command(c)
            }
            Err(e) => {
                let context = format!("tick() of joint {} at t = {} s", self.joint_name, m.t);
                self.failure.set(py, e, &context);
                Command::default()
            }
        })
    }
    fn telemetry(&self) -> Telemetry {
        self.telemetry
    }
    fn funnel_violations(&self) -> u64 {
        self.telemetry.funnel_violations
    }
    fn name(&self) -> &'static str {
        "python"
    }
}

/// A run's progress reported to a Python callable `progress(controller,
/// t_s, duration_s)`: from the first joint's control ticks, at most once
/// per 1 % of the duration. An exception in it ends the run as a Python
/// controller's does (its text in the metrics' `failure`, then raised).
pub(crate) struct Progress {
    cb: Py<PyAny>,
    name: String,
    duration_s: f64,
    next_s: f64,
    failure: Failure,
}

impl Progress {
    fn new(cb: &Py<PyAny>, py: Python<'_>, name: &str, duration_s: f64, failure: &Failure) -> Self {
        Progress {
            cb: cb.clone_ref(py),
            name: name.to_string(),
            duration_s,
            next_s: 0.0,
            failure: failure.clone(),
        }
    }
    /// At a control tick at `t_s`: the callback when 1 % more has passed.
    fn tick(&mut self, t_s: f64) {
        if t_s + 1e-9 < self.next_s || self.failure.failed() {
            return;
        }
        self.next_s = t_s + 0.01 * self.duration_s;
        Python::attach(|py| self.call(py, t_s));
    }
    /// The callback at `t_s` (with the GIL).
    fn call(&self, py: Python<'_>, t_s: f64) {
        if let Err(e) = self
            .cb
            .call1(py, (self.name.as_str(), t_s, self.duration_s))
        {
            let text = format!(
                "the progress callback raised at t = {t_s} s: {}",
                exception_text(py, &e)
            );
            self.failure.set_text(e, text);
        }
    }
}

/// A joint's controller with the run's progress reported from its ticks
/// (the first joint's only); everything else is the controller's own.
struct WithProgress {
    inner: Box<dyn JointController>,
    progress: Option<Progress>,
}

impl JointController for WithProgress {
    fn update(&mut self, m: &RsMeasurement, r: &RsReference) -> Command {
        let c = self.inner.update(m, r);
        if let Some(p) = &mut self.progress {
            p.tick(m.t);
        }
        c
    }
    fn telemetry(&self) -> Telemetry {
        self.inner.telemetry()
    }
    fn funnel_violations(&self) -> u64 {
        self.inner.funnel_violations()
    }
    fn name(&self) -> &'static str {
        self.inner.name()
    }
}

/// The factory of one run's controllers: the built-in kind's (the
/// registry's) or the Python object's, the first joint's wrapped to report
/// progress when there is a callback.
fn factory<'a>(
    ctl: &'a Ctl,
    kind: &'a str,
    failure: &'a Failure,
    mut progress: Option<Progress>,
) -> impl FnMut(&Setup) -> Result<Box<dyn JointController>, String> + 'a {
    move |s: &Setup| {
        let c = match ctl {
            Ctl::Builtin => imstwin::registry::build(kind, s)?,
            Ctl::Object(obj) => Python::attach(|py| reset(py, obj, s, failure))?,
        };
        Ok(match progress.take() {
            Some(p) => Box::new(WithProgress {
                inner: c,
                progress: Some(p),
            }),
            None => c,
        })
    }
}

/// `obj.reset(joint, nominal)` for the joint of `s`, then its controller.
fn reset(
    py: Python<'_>,
    obj: &Py<PyAny>,
    s: &Setup,
    failure: &Failure,
) -> Result<Box<dyn JointController>, String> {
    let call = || -> PyResult<Box<dyn JointController>> {
        let nominal = nominal_dict(py, s)?;
        let joint = pyo3::types::PyString::new(py, s.joint).into_any().unbind();
        obj.bind(py).call_method1(
            "reset",
            PyTuple::new(py, [joint.bind(py), nominal.bind(py)])?,
        )?;
        Ok(Box::new(PyJointController {
            obj: obj.clone_ref(py),
            joint,
            joint_name: s.joint.to_string(),
            failure: failure.clone(),
            telemetry: Telemetry::default(),
        }))
    };
    call().map_err(|e| {
        let text = e.to_string();
        failure.set(py, e, &format!("reset() of joint {}", s.joint));
        format!("reset() raised {text}")
    })
}

/// The controller's nominal model of the joint of `s` (`PlantNominal`'s
/// keys) plus `dt_s`, the control period [s], as a dict.
pub(crate) fn nominal_dict(py: Python<'_>, s: &Setup) -> PyResult<Py<PyAny>> {
    let mut nominal =
        serde_json::to_value(s.nominal).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    nominal["dt_s"] = serde_json::json!(s.dt_s);
    json_to_py(py, &nominal.to_string())
}

/// The controller of one run: a built-in name, or a Python object (named).
enum Ctl {
    Builtin,
    Object(Py<PyAny>),
}

/// Check `controller` (a built-in name or an object with reset and tick)
/// and load the scenario for it.
fn prepare(
    path: Option<PathBuf>,
    text: Option<String>,
    name: &str,
    controller: &Bound<'_, PyAny>,
    controller_name: &str,
    overrides: &[String],
) -> PyResult<(LoadedScenario, Ctl)> {
    let builtin: Option<String> = controller.extract().ok();
    let mut loaded = load(path, text, name, overrides, builtin.as_deref()).map_err(to_py_err)?;
    let ctl = match builtin {
        Some(_) => Ctl::Builtin,
        None => {
            for m in ["reset", "tick"] {
                if !controller.hasattr(m)? {
                    return Err(PyValueError::new_err(format!(
                        "controller: a built-in name ({}) or an object with reset(joint, nominal) and tick(joint, measurement, reference); {} has no {m}()",
                        imstwin::registry::CONTROLLERS.join(", "),
                        controller.repr()?
                    )));
                }
            }
            loaded.scenario.controller.kind = controller_name.to_string();
            Ctl::Object(controller.clone().unbind())
        }
    };
    Ok((loaded, ctl))
}

/// The outcome of one run, or the library's error.
type Ran = Result<RunOutcome, Error>;

/// The full model (the URDF's geometry, the pictures), checked against the
/// scenario, and the lean one the twin steps (the CLI's way: the same
/// metrics, bit for bit, tests/speed.rs).
fn load_models(loaded: &LoadedScenario) -> Result<(Model, Model), Error> {
    let model = app::load_model(&loaded.mjcf_path)?;
    app::check_model(&model, loaded)?;
    let lean = app::load_physics_model(&loaded.mjcf_path)?;
    Ok((model, lean))
}

/// One run through the library's run (`imstwin::run::run_scenario`, the
/// lean model stepping), the GIL released, and the Python exception of its
/// controller if one raised (then the run stopped early, its MCAP finished
/// and its metrics marked failed; an exception in `reset` fails the build:
/// no outcome). A numerical failure is in the metrics.
fn run_one(
    py: Python<'_>,
    loaded: &LoadedScenario,
    ctl: &Ctl,
    out: Option<&Path>,
    command_line: &str,
    trace: bool,
    progress: Option<&Py<PyAny>>,
) -> (Ran, Option<PyErr>) {
    let kind = loaded.scenario.controller.kind.clone();
    let failure = Failure::new(&kind, None);
    let stop = failure.stop.clone();
    let prog = progress.map(|cb| Progress::new(cb, py, &kind, loaded.scenario.duration, &failure));
    let result = py.detach(|| {
        let (model, lean) = load_models(loaded)?;
        let opts = RunOptions {
            mcap: out,
            progress: false,
            stop: Some(&stop),
            command_line: command_line.to_string(),
            trace,
            snapshots: true,
            log: Default::default(),
            realtime: false,
        };
        let machine = Machine {
            physics: &lean,
            full: &model,
        };
        let outcome = match (ctl, prog) {
            (Ctl::Builtin, None) => run_scenario(&machine, loaded, &opts, Controllers::Registry),
            (_, prog) => {
                let mut make = factory(ctl, &kind, &failure, prog);
                run_scenario(
                    &machine,
                    loaded,
                    &opts,
                    Controllers::Factory {
                        make: &mut make,
                        failure: &|| failure.message(),
                    },
                )
            }
        }?;
        outcome.print_warnings();
        Ok::<_, Error>(outcome)
    });
    (result, failure.take())
}

/// One run. `controller` is a built-in name (str) or a Python object with
/// `reset(joint, nominal)` and `tick(joint, measurement, reference)`, then
/// named `controller_name`. Returns the metrics as JSON text.
#[pyfunction]
#[pyo3(signature = (path, text, name, controller, controller_name, overrides, out, command_line, trace=false, progress=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn run_json(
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
    progress: Option<Py<PyAny>>,
) -> PyResult<String> {
    let (loaded, ctl) = prepare(path, text, &name, &controller, &controller_name, &overrides)?;
    if let Some(p) = &out {
        check_output(p, &loaded, "out")?;
    }
    let (ran, raised) = run_one(
        py,
        &loaded,
        &ctl,
        out.as_deref(),
        &command_line,
        trace,
        progress.as_ref(),
    );
    // A Python exception first: in reset (the build failed) or in a tick.
    if let Some(e) = raised {
        return Err(e);
    }
    let outcome = ran.map_err(to_py_err)?;
    // The last report: the simulated time reached.
    if let Some(cb) = &progress {
        cb.call1(
            py,
            (
                controller_name.as_str(),
                outcome.metrics.duration_s,
                loaded.scenario.duration,
            ),
        )?;
    }
    let mut value = serde_json::json!({ "metrics": outcome.metrics });
    if let Some(tr) = &outcome.trace {
        value["trace"] = trace_json(tr);
    }
    serde_json::to_string(&value).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// compare: each controller (`(controller, name)` pairs, built-in names or
/// Python objects) on the scenario through the library's compare
/// (`imstwin::run::compare`, the CLI's); with `out_dir`, its files:
/// `NAME.mcap`, `metrics.json` (after every run), `table.md` and the PNG
/// plots. Returns {name: metrics} as JSON. Unlike the CLI, a numerical
/// failure of one controller does not stop the comparison (its metrics
/// carry `failure`); a Python exception does, after the files of the runs
/// so far are written, and is re-raised.
#[pyfunction]
#[pyo3(signature = (path, text, name, controllers, overrides, out_dir, command_line, progress=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn compare_json(
    py: Python<'_>,
    path: Option<PathBuf>,
    text: Option<String>,
    name: String,
    controllers: Vec<(Bound<'_, PyAny>, String)>,
    overrides: Vec<String>,
    out_dir: Option<PathBuf>,
    command_line: String,
    progress: Option<Py<PyAny>>,
) -> PyResult<String> {
    let names: Vec<&str> = controllers.iter().map(|(_, n)| n.as_str()).collect();
    if names.is_empty() {
        return Err(PyValueError::new_err(
            "--controllers: give at least one controller",
        ));
    }
    for (i, c) in names.iter().enumerate() {
        if names[..i].contains(c) {
            return Err(PyValueError::new_err(format!(
                "--controllers {}: {c} is named twice (each controller runs once and writes {c}.mcap)",
                names.join(",")
            )));
        }
    }
    // Every controller and the scenario checked before anything runs.
    let mut runs = Vec::new();
    for (c, n) in &controllers {
        runs.push((
            n.clone(),
            prepare(path.clone(), text.clone(), &name, c, n, &overrides)?,
        ));
    }
    // One stop flag for the comparison: a Python exception ends it.
    let stop: StopFlag = Arc::new(AtomicBool::new(false));
    let failures: Vec<Failure> = runs
        .iter()
        .map(|(n, _)| Failure::new(n, Some(stop.clone())))
        .collect();
    let with_progress = progress.is_some();
    let progs: Vec<Option<Progress>> = runs
        .iter()
        .zip(&failures)
        .map(|((n, (loaded, _)), f)| {
            progress
                .as_ref()
                .map(|cb| Progress::new(cb, py, n, loaded.scenario.duration, f))
        })
        .collect();
    let result = py.detach(|| -> Result<CompareOutcome, Error> {
        let loaded0 = &runs[0].1 .0;
        if let Some(dir) = &out_dir {
            let outs = compare_outputs(dir, &names, &[], 1, "out_dir");
            check_compare_outputs(dir, loaded0, &outs, "out_dir")?;
        }
        let (model, lean) = load_models(loaded0)?;
        let _locks = match &out_dir {
            Some(dir) => {
                let joints = joint_names(&model, &runs[0].1 .0.mjcf_path)?;
                let outs = compare_outputs(dir, &names, &joints, 1, "out_dir");
                check_compare_outputs(dir, &runs[0].1 .0, &outs, "out_dir")?;
                Some(lock_compare_outputs(
                    dir,
                    &runs[0].1 .0,
                    &outs,
                    &command_line,
                )?)
            }
            None => None,
        };
        // Built-in controllers through the registry, unless a progress
        // callback wraps them; Python objects through their factory.
        let mut makers: Vec<Box<ControllerFactory<'_>>> = Vec::new();
        let mut messages: Vec<Box<dyn Fn() -> Option<String> + Sync + '_>> = Vec::new();
        for ((_, (loaded, ctl)), (f, p)) in runs.iter().zip(failures.iter().zip(progs)) {
            if matches!(ctl, Ctl::Object(_)) || p.is_some() {
                makers.push(Box::new(factory(
                    ctl,
                    &loaded.scenario.controller.kind,
                    f,
                    p,
                )));
                messages.push(Box::new(move || f.message()));
            }
        }
        let mut makers = makers.iter_mut();
        let mut messages = messages.iter();
        let entries = runs
            .iter()
            .map(|(n, (loaded, ctl))| CompareEntry {
                name: n.clone(),
                loaded: loaded.clone(),
                controllers: match ctl {
                    Ctl::Builtin if !with_progress => Controllers::Registry,
                    _ => Controllers::Factory {
                        make: &mut **makers.next().expect("one factory per wrapped controller"),
                        failure: &**messages.next().expect("one message per wrapped controller"),
                    },
                },
            })
            .collect();
        imstwin::run::compare(
            &Machine {
                physics: &lean,
                full: &model,
            },
            entries,
            &CompareOptions {
                encoding: Default::default(),
                out_dir: out_dir.as_deref(),
                seeds: 1,
                progress: false,
                stop: Some(&stop),
                command_line: command_line.clone(),
                stop_at_failure: false,
            },
            &mut |n, o, _| {
                o.print_warnings();
                if let Some(cb) = &progress {
                    // The last report of each run: the simulated time reached.
                    let d = runs
                        .iter()
                        .find(|(r, _)| r == n)
                        .map_or(o.metrics.duration_s, |(_, (l, _))| l.scenario.duration);
                    let i = runs.iter().position(|(r, _)| r == n).unwrap_or(0);
                    let f = &failures[i];
                    Python::attach(|py| {
                        if let Err(e) = cb.call1(py, (n, o.metrics.duration_s, d)) {
                            let text = format!(
                                "the progress callback raised at the end of {n}: {}",
                                exception_text(py, &e)
                            );
                            f.set_text(e, text);
                        }
                    });
                }
                Ok(!failures.iter().any(Failure::failed_here))
            },
        )
    });
    // A Python exception first (it also ends a run's build: reset).
    if let Some(e) = failures.iter().find_map(Failure::take) {
        return Err(e);
    }
    let outcome = result.map_err(to_py_err)?;
    serde_json::to_string(&outcome.metrics).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// The decimated trace (50 Hz, compare's plots' data) as
/// `{"t_s", "p_s_mpa", "joints": {name: {...}}}`. NaN (no return pressure)
/// becomes null in JSON; the Python side turns it back into NaN.
fn trace_json(tr: &imstwin::log::Trace) -> serde_json::Value {
    let mut joints = serde_json::Map::new();
    for (name, j) in tr.names.iter().zip(&tr.joints) {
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
