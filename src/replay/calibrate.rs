//! `imstwin calibrate LOG --map MAP.toml --fit FIT.toml --out FRAGMENT.toml`:
//! the plant parameters FIT.toml names, fitted within their bounds by
//! minimising the replay's weighted error over the chosen signals.
//!
//! Objective: the residuals `(simulated - measured) / noise` of every
//! chosen signal on every log row from `from_s` on, summed in squares (the
//! maximum-likelihood objective for white Gaussian sensor noise). Optimiser:
//! Levenberg-Marquardt (the `levenberg-marquardt` crate, a port of
//! MINPACK's lmder) on internal coordinates that keep every parameter
//! inside its bounds (`p = lo + (hi - lo)(1 + sin z)/2`, MINUIT's
//! transform), with a forward-difference Jacobian whose columns are
//! simulated in parallel (rayon). Uncertainty: from the Jacobian J at the
//! optimum in the parameters' own units, the Newey-West sandwich
//! `(J^T J)^-1 Omega (J^T J)^-1`, Omega the Bartlett-weighted covariance of
//! the scores `r_t J_t` over the lags where the residuals of a signal stay
//! correlated (a model error, an initial-state error are not white noise;
//! `s^2 (J^T J)^-1` would be over-confident by that factor).
//!
//! ```toml
//! signals = ["*.stroke", "*.p_a", "*.p_b"]   # glob per dotted part; default all
//! from_s = 0.0
//! max_simulations = 300
//!
//! [[parameter]]
//! key = "machine.fluid.oil_bulk_modulus_pa"
//! min = 0.8e9
//! max = 2.5e9
//!
//! [[parameter]]                             # one factor on several keys
//! name = "seal_coulomb"
//! keys = ["machine.boom.cylinder.friction.coulomb_n", "machine.arm.cylinder.friction.coulomb_n"]
//! min = 0.5
//! max = 2.0
//! ```

use super::command::{fits, read_inputs};
use super::drive::{Replayer, Simulated};
use super::fit::{noises, pairs, SignalFit};
use crate::app;
use crate::error::{Error, Result};
use crate::output::{check_distinct, OutputLock};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// One `[[parameter]]` of FIT.toml.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamSpec {
    /// A scenario key (dotted, as `--set` names it): the value is fitted.
    #[serde(default)]
    pub key: Option<String>,
    /// Several keys scaled by one fitted factor (named `name`).
    #[serde(default)]
    pub keys: Option<Vec<String>>,
    #[serde(default)]
    pub name: Option<String>,
    /// Bounds of the value (or of the factor).
    pub min: f64,
    pub max: f64,
    /// Where the fit starts (default: the scenario's value, or factor 1).
    #[serde(default)]
    pub start: Option<f64>,
}

/// FIT.toml.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitFile {
    /// The compared signals the objective uses (`boom.stroke`, `*.p_a`, `*`).
    #[serde(default = "all_signals")]
    pub signals: Vec<String>,
    /// Rows before this replay time are left out [s].
    #[serde(default)]
    pub from_s: f64,
    /// Most simulations in all (the Jacobians' included).
    #[serde(default = "default_budget")]
    pub max_simulations: usize,
    /// Worker threads (default: every core).
    #[serde(default)]
    pub jobs: Option<usize>,
    /// Forward-difference step, as a fraction of each parameter's bound range.
    #[serde(default = "default_step")]
    pub step: f64,
    /// Stop when a step changes the cost or the parameters by less than
    /// this fraction.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    pub parameter: Vec<ParamSpec>,
}

fn all_signals() -> Vec<String> {
    vec!["*".into()]
}
fn default_budget() -> usize {
    300
}
fn default_step() -> f64 {
    2e-3
}
fn default_tolerance() -> f64 {
    1e-4
}

/// A fitted parameter, resolved against the scenario.
#[derive(Debug, Clone)]
pub struct Param {
    pub name: String,
    pub keys: Vec<String>,
    /// The keys' scenario values (a factor multiplies them).
    pub base: Vec<f64>,
    pub factor: bool,
    pub lo: f64,
    pub hi: f64,
    pub start: f64,
}

impl Param {
    /// The `--set` overrides for value `v`.
    pub fn sets(&self, v: f64) -> Vec<String> {
        if self.factor {
            self.keys
                .iter()
                .zip(&self.base)
                .map(|(k, b)| format!("{k}={:?}", b * v))
                .collect()
        } else {
            vec![format!("{}={v:?}", self.keys[0])]
        }
    }
    fn p_of_z(&self, z: f64) -> f64 {
        self.lo + (self.hi - self.lo) * 0.5 * (1.0 + z.sin())
    }
    fn dp_dz(&self, z: f64) -> f64 {
        (self.hi - self.lo) * 0.5 * z.cos()
    }
    fn z_of_p(&self, p: f64) -> f64 {
        let range = self.hi - self.lo;
        // Nudged off the bound: the transform's slope is zero there.
        let p = p.clamp(self.lo + 1e-3 * range, self.hi - 1e-3 * range);
        (2.0 * (p - self.lo) / range - 1.0).asin()
    }
}

fn fit_error(path: &Path, key: &str, message: impl std::fmt::Display) -> Error {
    Error::Inconsistent {
        file: path.display().to_string(),
        message: format!("key `{key}`: {message}"),
    }
}

/// Read FIT.toml and resolve its parameters against `rep`'s scenario.
pub fn load_fit(path: &Path, rep: &Replayer) -> Result<(FitFile, Vec<Param>, Vec<usize>)> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::Inconsistent {
        file: path.display().to_string(),
        message: format!("cannot read: {e}"),
    })?;
    let de = toml::de::Deserializer::parse(&text).map_err(|e| Error::Inconsistent {
        file: path.display().to_string(),
        message: e.to_string().trim_end().to_string(),
    })?;
    let fit: FitFile = serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        fit_error(path, &key, e.into_inner().message().trim_end())
    })?;
    if fit.parameter.is_empty() {
        return Err(fit_error(
            path,
            "parameter",
            "no [[parameter]]: name at least one",
        ));
    }
    for (k, v, ok, allowed) in [
        (
            "from_s",
            fit.from_s,
            fit.from_s >= 0.0 && fit.from_s < rep.log.span_s(),
            format!("[0, {}) s (the log's span)", rep.log.span_s()),
        ),
        (
            "step",
            fit.step,
            fit.step > 0.0 && fit.step <= 0.1,
            "(0, 0.1]".to_string(),
        ),
        (
            "tolerance",
            fit.tolerance,
            fit.tolerance > 0.0 && fit.tolerance < 1.0,
            "(0, 1)".to_string(),
        ),
    ] {
        if !ok {
            return Err(fit_error(path, k, format!("= {v}: allowed {allowed}")));
        }
    }
    if fit.max_simulations < 2 * (fit.parameter.len() + 1) {
        return Err(fit_error(
            path,
            "max_simulations",
            format!(
                "= {}: allowed >= {} (two Jacobians of {} parameters)",
                fit.max_simulations,
                2 * (fit.parameter.len() + 1),
                fit.parameter.len()
            ),
        ));
    }
    if let Some(j) = fit.jobs {
        if !(1..=256).contains(&j) {
            return Err(fit_error(path, "jobs", format!("= {j}: allowed [1, 256]")));
        }
    }
    // The scenario's values of the keys (after the map's overrides).
    let loaded = rep.scenario(&[])?;
    let table = crate::scenario::to_table(&loaded.scenario, &loaded.path.display().to_string())?;
    let value_of = |key: &str, at: &str| -> Result<f64> {
        let mut node = toml::Value::Table(table.clone());
        for part in key.split('.') {
            node = match node {
                toml::Value::Table(mut t) => t.remove(part).ok_or_else(|| {
                    fit_error(path, at, format!("{key:?} is not a key of the scenario (no {part:?}; `imstwin check` lists none, docs/scenarios.md lists them all)"))
                })?,
                _ => return Err(fit_error(path, at, format!("{key:?}: {part:?} is below a value, not a table"))),
            };
        }
        match node {
            toml::Value::Float(f) => Ok(f),
            toml::Value::Integer(i) => Ok(i as f64),
            other => Err(fit_error(
                path,
                at,
                format!(
                    "{key:?} is a {} in the scenario; only numbers can be fitted",
                    other.type_str()
                ),
            )),
        }
    };
    let mut params: Vec<Param> = Vec::new();
    for (i, p) in fit.parameter.iter().enumerate() {
        let at = format!("parameter[{i}]");
        if !(p.min.is_finite() && p.max.is_finite() && p.min < p.max) {
            return Err(fit_error(
                path,
                &format!("{at}.max"),
                format!("bounds [{}, {}]: need finite min < max", p.min, p.max),
            ));
        }
        let (name, keys, factor) =
            match (&p.key, &p.keys) {
                (Some(k), None) => (
                    p.name.clone().unwrap_or_else(|| k.clone()),
                    vec![k.clone()],
                    false,
                ),
                (None, Some(ks)) if !ks.is_empty() => (
                    p.name.clone().ok_or_else(|| {
                        fit_error(
                            path,
                            &format!("{at}.name"),
                            "a factor on several keys needs a name",
                        )
                    })?,
                    ks.clone(),
                    true,
                ),
                _ => return Err(fit_error(
                    path,
                    &at,
                    "give `key` (one value) or `keys` and `name` (one factor on several values)",
                )),
            };
        let base = keys
            .iter()
            .map(|k| value_of(k, &format!("{at}.key")))
            .collect::<Result<Vec<_>>>()?;
        let start = p.start.unwrap_or(if factor { 1.0 } else { base[0] });
        if !(p.min..=p.max).contains(&start) {
            return Err(fit_error(
                path,
                &format!("{at}.start"),
                format!(
                    "{name}: the start {start} is outside the bounds [{}, {}]",
                    p.min, p.max
                ),
            ));
        }
        if params
            .iter()
            .any(|q| q.keys.iter().any(|k| keys.contains(k)))
        {
            return Err(fit_error(
                path,
                &at,
                format!("{name}: a key is fitted twice"),
            ));
        }
        params.push(Param {
            name,
            keys,
            base,
            factor,
            lo: p.min,
            hi: p.max,
            start,
        });
    }
    // Every bound must give a valid scenario (checked at both ends).
    for p in &params {
        for v in [p.lo, p.hi] {
            rep.scenario(&p.sets(v)).map_err(|e| {
                fit_error(
                    path,
                    &p.name,
                    format!("the bound {v} makes the scenario invalid: {e}"),
                )
            })?;
        }
    }
    let chosen = choose_signals(path, rep, &fit.signals)?;
    Ok((fit, params, chosen))
}

fn glob(pattern: &str, name: &str) -> bool {
    let (p, n): (Vec<&str>, Vec<&str>) = (pattern.split('.').collect(), name.split('.').collect());
    pattern == "*" || (p.len() == n.len() && p.iter().zip(&n).all(|(a, b)| *a == "*" || a == b))
}

fn choose_signals(path: &Path, rep: &Replayer, patterns: &[String]) -> Result<Vec<usize>> {
    let names: Vec<&str> = rep
        .compared
        .iter()
        .map(|c| c.signal.name.as_str())
        .collect();
    for p in patterns {
        if !names.iter().any(|n| glob(p, n)) {
            return Err(fit_error(
                path,
                "signals",
                format!(
                    "{p:?} matches none of the map's signals ({})",
                    names.join(", ")
                ),
            ));
        }
    }
    Ok((0..names.len())
        .filter(|&k| patterns.iter().any(|p| glob(p, names[k])))
        .collect())
}

/// The residual vector of one simulation: weighted errors of the chosen
/// signals; a simulation that stopped early gets [`FAILED_RESIDUAL`] on the
/// rows it did not reach.
pub const FAILED_RESIDUAL: f64 = 1e3;

/// Simulations so far and the best point seen, (cost, p).
type Budget = (usize, Option<(f64, Vec<f64>)>);

struct Objective<'a, 'm> {
    rep: &'a Replayer<'m>,
    params: &'a [Param],
    chosen: &'a [usize],
    weights: Vec<f64>,
    from_s: f64,
    step: f64,
    pool: rayon::ThreadPool,
    budget: usize,
    state: Mutex<Budget>,
    trace: Mutex<Vec<(usize, f64, Vec<f64>)>>,
}

impl Objective<'_, '_> {
    fn sets(&self, p: &[f64]) -> Vec<String> {
        // The fitted values are the machine's own: no as-built draw on top
        // (it would move each by its tolerance, and the fit would report
        // the value that compensates the draw, not the machine's).
        std::iter::once("machine.build=datasheet".to_string())
            .chain(self.params.iter().zip(p).flat_map(|(q, &v)| q.sets(v)))
            .collect()
    }

    fn residuals_of(&self, sim: &Simulated) -> Vec<f64> {
        let mut r = Vec::new();
        for (&k, &w) in self.chosen.iter().zip(&self.weights) {
            let p = pairs(self.rep, sim, &self.rep.compared[k], self.from_s);
            r.extend(p.measured.iter().zip(&p.simulated).map(|(m, s)| {
                let e = (s - m) / w;
                if e.is_finite() {
                    e
                } else {
                    FAILED_RESIDUAL
                }
            }));
        }
        r
    }

    /// Simulate at `p` (counted against the budget): None past the budget.
    fn evaluate(&self, p: &[f64]) -> Option<Result<Vec<f64>>> {
        {
            let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
            if s.0 >= self.budget {
                return None;
            }
            s.0 += 1;
        }
        Some(
            self.rep
                .run(&self.sets(p))
                .map(|sim| self.residuals_of(&sim)),
        )
    }

    fn note(&self, p: &[f64], r: &[f64]) -> f64 {
        let cost: f64 = r.iter().map(|x| x * x).sum();
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        if s.1.as_ref().is_none_or(|(c, _)| cost < *c) {
            s.1 = Some((cost, p.to_vec()));
        }
        let n = s.0;
        drop(s);
        self.trace
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push((n, cost, p.to_vec()));
        cost
    }

    /// Forward-difference Jacobian in the parameters' own units at `p`
    /// (with `r0` there), columns in parallel; None past the budget.
    fn jacobian_p(&self, p: &[f64], r0: &[f64]) -> Option<Result<Vec<Vec<f64>>>> {
        let cols: Vec<Option<Result<Vec<f64>>>> = self.pool.install(|| {
            (0..p.len())
                .into_par_iter()
                .map(|k| {
                    let q = &self.params[k];
                    let mut h = self.step * (q.hi - q.lo);
                    if p[k] + h > q.hi {
                        h = -h;
                    }
                    let mut pk = p.to_vec();
                    pk[k] += h;
                    self.evaluate(&pk)
                        .map(|r| r.map(|r| r.iter().zip(r0).map(|(a, b)| (a - b) / h).collect()))
                })
                .collect()
        });
        cols.into_iter().collect::<Option<Result<Vec<_>>>>()
    }
}

type DVec = nalgebra_lm::DVector<f64>;
type DMat = nalgebra_lm::DMatrix<f64>;

/// The problem as levenberg-marquardt sees it, on internal coordinates z.
struct Lm<'o, 'a, 'm> {
    obj: &'o Objective<'a, 'm>,
    z: DVec,
    r: Option<Vec<f64>>,
    error: Option<Error>,
}

impl Lm<'_, '_, '_> {
    fn p(&self) -> Vec<f64> {
        self.obj
            .params
            .iter()
            .zip(self.z.iter())
            .map(|(q, &z)| q.p_of_z(z))
            .collect()
    }
}

impl levenberg_marquardt::LeastSquaresProblem<f64, nalgebra_lm::Dyn, nalgebra_lm::Dyn>
    for Lm<'_, '_, '_>
{
    type ResidualStorage = nalgebra_lm::VecStorage<f64, nalgebra_lm::Dyn, nalgebra_lm::U1>;
    type JacobianStorage = nalgebra_lm::VecStorage<f64, nalgebra_lm::Dyn, nalgebra_lm::Dyn>;
    type ParameterStorage = nalgebra_lm::VecStorage<f64, nalgebra_lm::Dyn, nalgebra_lm::U1>;

    fn set_params(&mut self, z: &DVec) {
        self.z.copy_from(z);
        let p = self.p();
        self.r = match self.obj.evaluate(&p) {
            Some(Ok(r)) => {
                let cost = self.obj.note(&p, &r);
                crate::output::eprint(&format!(
                    "calibrate: simulation {:>4}: cost {cost:.6e} at {}\n",
                    self.obj.state.lock().map(|s| s.0).unwrap_or(0),
                    fmt_params(self.obj.params, &p)
                ));
                Some(r)
            }
            Some(Err(e)) => {
                self.error.get_or_insert(e);
                None
            }
            None => None,
        };
    }

    fn params(&self) -> DVec {
        self.z.clone()
    }

    fn residuals(&self) -> Option<DVec> {
        self.r.as_ref().map(|r| DVec::from_column_slice(r))
    }

    fn jacobian(&self) -> Option<DMat> {
        let r0 = self.r.as_ref()?;
        let p = self.p();
        let cols = match self.obj.jacobian_p(&p, r0)? {
            Ok(c) => c,
            Err(_) => return None,
        };
        let m = r0.len();
        let mut j = DMat::zeros(m, p.len());
        for (k, col) in cols.iter().enumerate() {
            let s = self.obj.params[k].dp_dz(self.z[k]);
            for (i, v) in col.iter().enumerate() {
                j[(i, k)] = v * s;
            }
        }
        Some(j)
    }
}

fn fmt_params(params: &[Param], p: &[f64]) -> String {
    params
        .iter()
        .zip(p)
        .map(|(q, v)| format!("{} = {}", q.name, fmt_num(*v)))
        .collect::<Vec<_>>()
        .join(", ")
}

fn fmt_num(v: f64) -> String {
    if v != 0.0 && (v.abs() >= 1e5 || v.abs() < 1e-3) {
        format!("{v:.5e}")
    } else {
        format!("{v:.6}")
    }
}

/// One fitted parameter as reported.
#[derive(Debug, Clone, Serialize)]
pub struct Estimate {
    pub name: String,
    pub keys: Vec<String>,
    /// A factor on the keys' scenario values (else the value itself).
    pub factor: bool,
    pub start: f64,
    pub value: f64,
    /// One standard deviation (inflated for correlated residuals) and
    /// relative to the value.
    pub std: f64,
    pub rel_std: f64,
    pub min: f64,
    pub max: f64,
    /// False with a reason when the log cannot pin the parameter down.
    pub identifiable: bool,
    pub warning: Option<String>,
}

/// What `calibrate` reports (calibrate.json).
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationReport {
    pub log: String,
    pub map: String,
    pub fit: String,
    pub signals: Vec<String>,
    pub residuals: usize,
    pub parameters: Vec<Estimate>,
    /// Correlations of the estimates, in the parameters' order.
    pub correlation: Vec<Vec<f64>>,
    /// Sum of squared weighted residuals at the start and at the optimum.
    pub cost_start: f64,
    pub cost: f64,
    /// RMS weighted residual at the optimum (1 = the errors are the
    /// sensors' noise).
    pub rms_weighted_residual: f64,
    /// The covariance is the Newey-West sandwich over this many rows of
    /// lag (the residuals' autocorrelation falls below 0.05 there); its
    /// variances are on average this factor times the white-noise ones.
    pub hac_lag_rows: usize,
    pub correlation_inflation: f64,
    pub simulations: usize,
    pub wall_s: f64,
    pub termination: String,
    pub before: Vec<SignalFit>,
    pub after: Vec<SignalFit>,
    /// The calibrated values as `--set` overrides.
    pub set: Vec<String>,
    pub fragment: String,
}

pub struct CalibrateArgs {
    pub log: PathBuf,
    pub map: PathBuf,
    pub fit: PathBuf,
    /// The scenario fragment to write.
    pub out: PathBuf,
    /// calibrate.json.
    pub report: Option<PathBuf>,
    pub set: Vec<String>,
}

pub fn calibrate(a: &CalibrateArgs) -> Result<()> {
    let (map, log, mjcf) = read_inputs(&a.log, &a.map, &a.set)?;
    let scenario_path = map.scenario_path.clone();
    let mut outputs: Vec<(&str, &Path)> = vec![("--out", a.out.as_path())];
    if let Some(r) = &a.report {
        outputs.push(("--report", r.as_path()));
    }
    check_distinct(
        &[
            ("log", a.log.as_path()),
            ("map", a.map.as_path()),
            ("fit", a.fit.as_path()),
            ("scenario", scenario_path.as_path()),
            ("MJCF", mjcf.as_path()),
        ],
        &outputs,
    )?;
    let physics = app::load_physics_model(&mjcf)?;
    let mut map = map;
    map.file.twin.set.extend(a.set.iter().cloned());
    let rep = Replayer::new(map, log, &physics)?;
    let (fit, params, chosen) = load_fit(&a.fit, &rep)?;
    let cmd = app::command_line();
    let _locks = outputs
        .iter()
        .map(|(_, p)| OutputLock::acquire(p, &cmd))
        .collect::<Result<Vec<_>>>()?;
    let report = run_calibration(&rep, &fit, &params, &chosen, a)?;
    crate::output::print(&summary(&report, &params))?;
    Ok(())
}

/// Fit, analyse and write the fragment (and the report).
pub fn run_calibration(
    rep: &Replayer,
    fit: &FitFile,
    params: &[Param],
    chosen: &[usize],
    a: &CalibrateArgs,
) -> Result<CalibrationReport> {
    let started = std::time::Instant::now();
    let noise = noises(rep);
    let weights: Vec<f64> = chosen.iter().map(|&k| noise[k].0).collect();
    let jobs = fit
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| Error::Usage(format!("jobs {jobs}: {e}")))?;
    let obj = Objective {
        rep,
        params,
        chosen,
        weights,
        from_s: fit.from_s,
        step: fit.step,
        pool,
        budget: fit.max_simulations,
        state: Mutex::new((0, None)),
        trace: Mutex::new(Vec::new()),
    };
    let p0: Vec<f64> = params.iter().map(|q| q.start).collect();
    let sim0 = rep.run(&obj.sets(&p0))?;
    let r0 = obj.residuals_of(&sim0);
    let cost_start: f64 = r0.iter().map(|x| x * x).sum();
    let z0 = DVec::from_iterator(
        params.len(),
        params.iter().zip(&p0).map(|(q, &p)| q.z_of_p(p)),
    );
    // The start's residuals are r0 (the problem reads them before any set_params).
    let problem = Lm {
        obj: &obj,
        z: z0.clone(),
        r: Some(r0.clone()),
        error: None,
    };
    let lm = levenberg_marquardt::LevenbergMarquardt::new()
        .with_ftol(fit.tolerance)
        .with_xtol(fit.tolerance)
        .with_gtol(1e-10)
        .with_patience(fit.max_simulations.div_ceil(params.len() + 1).max(2));
    let (problem, lm_report) = lm.minimize(problem);
    if let Some(e) = problem.error {
        return Err(e);
    }
    let sims = obj.state.lock().map(|s| s.0).unwrap_or(0);
    let termination = match &lm_report.termination {
        levenberg_marquardt::TerminationReason::User(_) if sims >= fit.max_simulations => {
            format!(
                "stopped at max_simulations = {} (the best point so far is kept)",
                fit.max_simulations
            )
        }
        other => format!("{other:?}"),
    };
    let best = obj.state.lock().ok().and_then(|s| s.1.clone());
    let p_star = match best {
        Some((c, p)) if c <= cost_start => p,
        _ => p0.clone(),
    };
    // The analysis at the optimum (outside the budget).
    let unlimited = Objective {
        budget: usize::MAX,
        state: Mutex::new((0, None)),
        trace: Mutex::new(Vec::new()),
        pool: rayon::ThreadPoolBuilder::new()
            .num_threads(jobs)
            .build()
            .map_err(|e| Error::Usage(format!("jobs {jobs}: {e}")))?,
        weights: obj.weights.clone(),
        ..obj
    };
    let sim_star = rep.run(&unlimited.sets(&p_star))?;
    let r_star = unlimited.residuals_of(&sim_star);
    let cost: f64 = r_star.iter().map(|x| x * x).sum();
    let j = unlimited.jacobian_p(&p_star, &r_star).expect("no budget")?;
    let segments: Vec<usize> = chosen
        .iter()
        .map(|&k| pairs(rep, &sim_star, &rep.compared[k], fit.from_s).t.len())
        .collect();
    let analysis = analyse(params, &p_star, &r_star, &j, &segments);
    let (_, before) = fits(rep, &sim0, fit.from_s);
    let (_, after) = fits(rep, &sim_star, fit.from_s);
    let set: Vec<String> = unlimited.sets(&p_star);
    let report = CalibrationReport {
        log: a.log.display().to_string(),
        map: a.map.display().to_string(),
        fit: a.fit.display().to_string(),
        signals: chosen
            .iter()
            .map(|&k| rep.compared[k].signal.name.clone())
            .collect(),
        residuals: r_star.len(),
        parameters: analysis.estimates,
        correlation: analysis.correlation,
        cost_start,
        cost,
        rms_weighted_residual: (cost / r_star.len().max(1) as f64).sqrt(),
        hac_lag_rows: analysis.lag,
        correlation_inflation: analysis.inflation,
        simulations: sims + 1,
        wall_s: started.elapsed().as_secs_f64(),
        termination,
        before,
        after,
        set,
        fragment: a.out.display().to_string(),
    };
    crate::output::write_atomic(&a.out, fragment(&report, params).as_bytes())?;
    if let Some(p) = &a.report {
        crate::output::write_json(p, &report)?;
    }
    Ok(report)
}

struct Analysis {
    estimates: Vec<Estimate>,
    correlation: Vec<Vec<f64>>,
    /// Mean of the sandwich variance over the white-noise one.
    inflation: f64,
    /// The Newey-West window [rows].
    lag: usize,
}

/// Covariance, correlations and identifiability at the optimum `p` with
/// residuals `r` and Jacobian columns `j` (in the parameters' units).
fn analyse(params: &[Param], p: &[f64], r: &[f64], j: &[Vec<f64>], segments: &[usize]) -> Analysis {
    let n = p.len();
    let m = r.len();
    let cost: f64 = r.iter().map(|x| x * x).sum();
    let dof = m.saturating_sub(n).max(1) as f64;
    let s2 = cost / dof;
    // J in units scaled by the bound ranges (well conditioned), then back.
    let range: Vec<f64> = params.iter().map(|q| q.hi - q.lo).collect();
    let js = |t: usize, a: usize| j[a][t] * range[a];
    let mut jtj = nalgebra::DMatrix::<f64>::zeros(n, n);
    for a in 0..n {
        for b in 0..=a {
            let v: f64 = (0..m).map(|t| js(t, a) * js(t, b)).sum();
            jtj[(a, b)] = v;
            jtj[(b, a)] = v;
        }
    }
    let col_norm: Vec<f64> = (0..n).map(|a| jtj[(a, a)].sqrt()).collect();
    let max_norm = col_norm.iter().cloned().fold(0.0, f64::max);
    let svd = jtj.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let inv = svd
        .pseudo_inverse(smax * 1e-12)
        .unwrap_or_else(|_| nalgebra::DMatrix::zeros(n, n));
    // The residuals' autocorrelation within each signal: the lag where it
    // falls below 0.05 sets the Newey-West window.
    let bounds: Vec<(usize, usize)> = segments
        .iter()
        .scan(0, |at, &len| {
            let b = (*at, *at + len);
            *at += len;
            Some(b)
        })
        .collect();
    let shortest = segments.iter().copied().min().unwrap_or(0);
    let max_lag = (shortest / 4).min(500);
    let rho = |l: usize| -> f64 {
        let num: f64 = bounds
            .iter()
            .map(|&(a, b)| (a + l..b).map(|t| r[t] * r[t - l]).sum::<f64>())
            .sum();
        if cost > 0.0 {
            num / cost
        } else {
            0.0
        }
    };
    let lag = (1..=max_lag).find(|&l| rho(l) < 0.05).unwrap_or(max_lag);
    // Newey-West (Bartlett-weighted) sandwich: (J^T J)^-1 Omega (J^T J)^-1,
    // Omega = sum over lags of the scores' covariance within each signal.
    let mut omega = nalgebra::DMatrix::<f64>::zeros(n, n);
    let score = |t: usize| -> Vec<f64> { (0..n).map(|a| r[t] * js(t, a)).collect() };
    let scores: Vec<Vec<f64>> = (0..m).map(score).collect();
    for &(a0, b0) in &bounds {
        for l in 0..=lag {
            let w = if l == 0 {
                1.0
            } else {
                1.0 - l as f64 / (lag as f64 + 1.0)
            };
            for t in (a0 + l)..b0 {
                let (g, h) = (&scores[t], &scores[t - l]);
                for a in 0..n {
                    for b in 0..n {
                        let v = g[a] * h[b];
                        omega[(a, b)] += if l == 0 { w * v } else { w * (v + h[a] * g[b]) };
                    }
                }
            }
        }
    }
    // Small-sample correction m / (m - n), as for s^2.
    let cov = &inv * omega * &inv * (m as f64 / dof);
    let white = &inv * s2;
    let inflation = (0..n)
        .map(|a| {
            if white[(a, a)] > 0.0 {
                cov[(a, a)] / white[(a, a)]
            } else {
                1.0
            }
        })
        .sum::<f64>()
        / n.max(1) as f64;
    let std: Vec<f64> = (0..n)
        .map(|a| cov[(a, a)].max(0.0).sqrt() * range[a])
        .collect();
    let correlation: Vec<Vec<f64>> = (0..n)
        .map(|a| {
            (0..n)
                .map(|b| {
                    let d = (cov[(a, a)] * cov[(b, b)]).sqrt();
                    if d > 0.0 {
                        cov[(a, b)] / d
                    } else {
                        f64::NAN
                    }
                })
                .collect()
        })
        .collect();
    let estimates = (0..n)
        .map(|a| {
            let q = &params[a];
            let mut warning = None;
            let near = 1e-3 * range[a];
            if col_norm[a] <= 1e-6 * max_norm.max(1e-300) {
                warning = Some(format!(
                    "not identifiable: the log does not depend on it (moving it across its bounds changes the weighted residual norm by {:.3e}, against {:.3e} for the most visible parameter)",
                    col_norm[a], max_norm
                ));
            } else if std[a] > 0.5 * p[a].abs().max(1e-300) || std[a] > 0.5 * range[a] {
                warning = Some(format!(
                    "not identifiable: its uncertainty ({}) is as large as the value; the log does not excite it enough",
                    fmt_num(std[a])
                ));
            } else if let Some((b, c)) = (0..n)
                .filter(|&b| b != a)
                .map(|b| (b, correlation[a][b]))
                .filter(|(_, c)| c.abs() > 0.98)
                .max_by(|x, y| x.1.abs().total_cmp(&y.1.abs()))
            {
                warning = Some(format!(
                    "poorly identifiable: correlated with {} (rho = {c:.3}); the log pins down only a combination of the two",
                    params[b].name
                ));
            } else if p[a] - q.lo < near || q.hi - p[a] < near {
                warning = Some("at its bound: the optimum may lie beyond it (widen the bounds)".into());
            }
            Estimate {
                name: q.name.clone(),
                keys: q.keys.clone(),
                factor: q.factor,
                start: q.start,
                value: p[a],
                std: std[a],
                rel_std: std[a] / p[a].abs(),
                min: q.lo,
                max: q.hi,
                identifiable: warning.as_deref().is_none_or(|w| !w.starts_with("not identifiable")),
                warning,
            }
        })
        .collect();
    Analysis {
        estimates,
        correlation,
        inflation,
        lag,
    }
}

/// The scenario fragment: the calibrated keys as TOML tables, each with its
/// uncertainty in a comment, and the same as `--set` lines in the header.
pub fn fragment(r: &CalibrationReport, params: &[Param]) -> String {
    let mut s = format!(
        "# Calibrated by imstwin {} from the log {} (map {}, fit {}):\n\
         # {} residuals of {}; weighted cost {:.6e} -> {:.6e}; {} simulations, {:.1} s.\n\
         # Uncertainties are one standard deviation (Newey-West sandwich from the Jacobian at\n\
         # the optimum, {} rows of lag; x{:.2} the white-noise variance); the report has the correlations.\n\
         # Use it with `include = [\"{}\"]` in a scenario, or as overrides:\n",
        env!("CARGO_PKG_VERSION"),
        r.log,
        r.map,
        r.fit,
        r.residuals,
        r.signals.join(", "),
        r.cost_start,
        r.cost,
        r.simulations,
        r.wall_s,
        r.hac_lag_rows,
        r.correlation_inflation,
        Path::new(&r.fragment).file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
    );
    for line in &r.set {
        s += &format!("#   --set {line}\n");
    }
    for e in &r.parameters {
        if let Some(w) = &e.warning {
            s += &format!("# WARNING {}: {w}\n", e.name);
        }
    }
    // Group the keys by their table.
    let mut tables: std::collections::BTreeMap<String, Vec<(String, String)>> = Default::default();
    for (q, e) in params.iter().zip(&r.parameters) {
        for (k, b) in q.keys.iter().zip(&q.base) {
            let v = if q.factor { b * e.value } else { e.value };
            let std = if q.factor { b * e.std } else { e.std };
            let (table, leaf) = k.rsplit_once('.').unwrap_or(("", k.as_str()));
            let comment = if q.factor {
                format!(
                    "{} x {} ± {}",
                    fmt_num(*b),
                    fmt_num(e.value),
                    fmt_num(e.std)
                )
            } else {
                format!("± {} ({:.2} %)", fmt_num(std), 100.0 * e.rel_std)
            };
            tables.entry(table.to_string()).or_default().push((
                leaf.to_string(),
                format!("{leaf} = {v:?}  # {}: {comment}", q.name),
            ));
        }
    }
    for (t, lines) in tables {
        if !t.is_empty() {
            s += &format!("\n[{t}]\n");
        }
        for (_, l) in lines {
            s += &l;
            s += "\n";
        }
    }
    s
}

/// The summary printed: the estimates, the fit before and after.
pub fn summary(r: &CalibrationReport, params: &[Param]) -> String {
    let mut s = format!(
        "calibration on {} ({} residuals; {} simulations in {:.1} s; {})\n",
        r.log, r.residuals, r.simulations, r.wall_s, r.termination
    );
    s += &format!(
        "weighted cost {:.6e} -> {:.6e} (RMS weighted residual {:.3}; Newey-West covariance over {} rows, x{:.2} the white-noise variance)\n",
        r.cost_start, r.cost, r.rms_weighted_residual, r.hac_lag_rows, r.correlation_inflation
    );
    s += "parameter                         start          estimate       ± std          rel.std\n";
    for (e, _) in r.parameters.iter().zip(params) {
        s += &format!(
            "{:<32} {:>14} {:>14} {:>14} {:>8.2} %\n",
            e.name,
            fmt_num(e.start),
            fmt_num(e.value),
            fmt_num(e.std),
            100.0 * e.rel_std
        );
        if let Some(w) = &e.warning {
            s += &format!("  WARNING: {w}\n");
        }
    }
    if r.parameters.len() > 1 {
        s += "correlations:\n";
        for (a, row) in r.correlation.iter().enumerate() {
            s += &format!(
                "  {:<30} {}\n",
                r.parameters[a].name,
                row.iter()
                    .map(|c| format!("{c:>6.2}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            );
        }
    }
    s += "signal              RMSE before   RMSE after  unit\n";
    for (b, f) in r.before.iter().zip(&r.after) {
        s += &format!(
            "{:<18} {:>12.4} {:>12.4}  {}\n",
            b.signal, b.rmse, f.rmse, b.unit
        );
    }
    s += &format!("wrote {}\n", r.fragment);
    s
}
