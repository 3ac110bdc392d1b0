//! How far the twin is from a log, per signal: RMSE, NRMSE (RMSE over the
//! measured range), R², the mean error, the worst error and when, and the
//! RMSE against the sensor's noise.

use super::drive::{Compared, Replayer, Simulated};
use serde::Serialize;

/// The measured and simulated values of one signal on the log's rows
/// where it was measured (SI).
#[derive(Debug, Clone, Default)]
pub struct Pairs {
    /// Twin time of the row [s].
    pub t: Vec<f64>,
    pub measured: Vec<f64>,
    /// The twin at the row's time minus the signal's latency.
    pub simulated: Vec<f64>,
}

/// The pairs of `c` on the rows with `t >= from_s` (NaN where the twin
/// stopped early).
pub fn pairs(rep: &Replayer, sim: &Simulated, c: &Compared, from_s: f64) -> Pairs {
    let mut p = Pairs::default();
    let lat = c.signal.latency_s();
    for (i, &m) in c.signal.values.iter().enumerate() {
        let t = rep.log.t[i];
        if !m.is_finite() || t < from_s {
            continue;
        }
        p.t.push(t);
        p.measured.push(m);
        p.simulated.push(sim.at(&c.series, t - lat));
    }
    p
}

/// Robust estimate of a white sensor noise's standard deviation from a
/// signal sampled much faster than it moves: `1.4826 median|d2| / sqrt(6)`
/// of the second differences (a smooth motion adds `a dt^2`, small at
/// 100 Hz), falling back on the first differences; None for a constant.
pub fn estimate_noise(values: &[f64]) -> Option<f64> {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    let median_abs = |mut d: Vec<f64>| -> f64 {
        d.iter_mut().for_each(|x| *x = x.abs());
        d.sort_by(f64::total_cmp);
        d.get(d.len() / 2).copied().unwrap_or(0.0)
    };
    let d2: Vec<f64> = v.windows(3).map(|w| w[2] - 2.0 * w[1] + w[0]).collect();
    let s = 1.4826 * median_abs(d2) / 6f64.sqrt();
    if s > 0.0 {
        return Some(s);
    }
    let d1: Vec<f64> = v.windows(2).map(|w| w[1] - w[0]).collect();
    let s = 1.4826 * median_abs(d1) / 2f64.sqrt();
    (s > 0.0).then_some(s)
}

/// The fit of one signal, in the report unit of its quantity.
#[derive(Debug, Clone, Serialize)]
pub struct SignalFit {
    /// `boom.stroke`, `arm.p_a`, `supply.pressure`.
    pub signal: String,
    /// The log's column.
    pub column: String,
    /// mm, deg or MPa.
    pub unit: String,
    /// Rows compared.
    pub n: usize,
    pub rmse: f64,
    /// RMSE over the measured range (max - min).
    pub nrmse: f64,
    /// 1 - SS_res / SS_tot.
    pub r2: f64,
    /// Mean of simulated - measured.
    pub bias: f64,
    /// Largest |simulated - measured| and the log time it happened at [s].
    pub max_abs_error: f64,
    pub max_error_at_s: f64,
    /// The sensor's noise (the map's, or estimated from the log).
    pub noise: f64,
    pub noise_estimated: bool,
    pub rmse_over_noise: f64,
}

/// The fit of `c` from its pairs; `t0_log` turns twin time into log time.
pub fn fit_signal(
    c: &Compared,
    p: &Pairs,
    noise_si: f64,
    estimated: bool,
    t0_log: f64,
) -> SignalFit {
    let q = c.signal.quantity();
    let r = |si: f64| q.to_report(si);
    let n = p.t.len();
    let (mut ss_res, mut sum_e, mut worst, mut worst_t) = (0.0, 0.0, -1.0, f64::NAN);
    let mut n_ok = 0usize;
    for i in 0..n {
        let e = p.simulated[i] - p.measured[i];
        let e = if e.is_finite() { e } else { f64::INFINITY };
        if e.is_finite() {
            ss_res += e * e;
            sum_e += e;
            n_ok += 1;
        }
        if e.abs() > worst {
            worst = e.abs();
            worst_t = p.t[i] + t0_log;
        }
    }
    let incomplete = n_ok < n;
    let mean_m = p.measured.iter().sum::<f64>() / n.max(1) as f64;
    let ss_tot: f64 = p.measured.iter().map(|m| (m - mean_m).powi(2)).sum();
    let (lo, hi) = p
        .measured
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &m| {
            (a.min(m), b.max(m))
        });
    let rmse_si = if incomplete || n == 0 {
        f64::INFINITY
    } else {
        (ss_res / n as f64).sqrt()
    };
    let range = hi - lo;
    let scale = |si: f64| r(si) - r(0.0);
    SignalFit {
        signal: c.signal.name.clone(),
        column: c.signal.spec.column.column.clone(),
        unit: q.report_unit().to_string(),
        n,
        rmse: scale(rmse_si),
        nrmse: if range > 0.0 {
            rmse_si / range
        } else {
            f64::NAN
        },
        r2: if ss_tot > 0.0 && !incomplete {
            1.0 - ss_res / ss_tot
        } else {
            f64::NAN
        },
        bias: if n > 0 {
            scale(sum_e / n as f64)
        } else {
            f64::NAN
        },
        max_abs_error: scale(worst.max(0.0)),
        max_error_at_s: worst_t,
        noise: scale(noise_si),
        noise_estimated: estimated,
        rmse_over_noise: rmse_si / noise_si,
    }
}

/// The noise of each compared signal: the map's, or estimated (then
/// `true`); a constant signal gets 1e-3 of its unit's report scale.
pub fn noises(rep: &Replayer) -> Vec<(f64, bool)> {
    rep.compared
        .iter()
        .map(|c| match c.signal.spec.noise_si() {
            Some(n) => (n, false),
            None => {
                let floor = match c.signal.quantity() {
                    super::units::Quantity::Pressure => 1e3,
                    super::units::Quantity::Angle => 1e-5,
                    _ => 1e-6,
                };
                (
                    estimate_noise(&c.signal.values)
                        .unwrap_or(floor)
                        .max(floor * 1e-3),
                    true,
                )
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Gaussian noise of known sigma on a slow sine: the estimate is within
    /// 10 % (n = 5000; the MAD estimator's standard error is ~1.6 %).
    #[test]
    fn the_noise_estimate_finds_a_white_noise_under_a_slow_motion() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let sigma = 0.3e-3;
        let v: Vec<f64> = (0..5000)
            .map(|i| {
                let t = i as f64 * 0.01;
                let z: f64 = StandardNormal.sample(&mut rng);
                0.1 * (0.5 * t).sin() + sigma * z
            })
            .collect();
        let s = estimate_noise(&v).unwrap();
        assert!((s / sigma - 1.0).abs() < 0.1, "{s} vs {sigma}");
        assert!(estimate_noise(&[1.0; 10]).is_none());
    }
}
