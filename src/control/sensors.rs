//! Reproducible sensor model: Gaussian or uniform noise, optional
//! quantisation, sample-and-hold, an I/O latency, one ChaCha stream per
//! joint.
//!
//! Signal chain per channel: true value -> + noise -> quantised (ADC step)
//! -> sampled on the sample grid -> delivered to the controller `latency_s`
//! later (the newest sample taken at or before `t - latency_s`; before the
//! first such sample, the first one). The rig (Li & Qi 2025): cable position
//! sensors +-0.5 mm, pressure transducers +-0.07 MPa, dSPACE at 10 ms with
//! a dS-2004 16-bit A/D board; docs/hydraulics.md, "Sensors".
//!
//! The rig's data sheet gives noise as a `+-` band (position +-0.5 mm,
//! pressure +-0.07 MPa). [`NoiseShape::Gaussian3Sigma`] (the default) reads the
//! band as 3 sigma of a Gaussian (so 99.7 % of samples fall inside it);
//! [`NoiseShape::Uniform`] draws uniformly inside the band.
//!
//! The stream of joint `j` is `ChaCha8Rng::seed_from_u64(seed)` with
//! `set_stream(j)`: the samples of one joint do not depend on how often or in
//! which order the other joints were sampled.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal, Uniform};
use serde::{Deserialize, Serialize};

use super::error::{check, join_key};
use super::{ConfigError, Measurement};

/// How a `+-` noise band is turned into a distribution.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum NoiseShape {
    /// Gaussian with sigma = band / 3.
    #[default]
    Gaussian3Sigma,
    /// Uniform on [-band, band].
    Uniform,
}

/// Sensor configuration (key `sensors`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorParams {
    /// Master seed [-]; each joint gets its own stream.
    pub seed: u64,
    /// Noise distribution for every channel.
    pub noise_shape: NoiseShape,
    /// Position noise band [m] (rig: 0.5e-3, cable sensor).
    pub position_noise_m: f64,
    /// Pressure noise band [Pa] (rig: 0.07e6), chambers and supply.
    pub pressure_noise_pa: f64,
    /// Position quantisation step [m]; 0 = none (typical 1e-5).
    pub position_quantum_m: f64,
    /// Pressure quantisation step [Pa]; 0 = none (typical 1e3).
    pub pressure_quantum_pa: f64,
    /// Sample period [s]; 0 = sample at every call (rig: 0.01, the control period).
    pub sample_period_s: f64,
    /// I/O latency between sampling and the controller seeing the sample
    /// [s], in [0, 0.1]. Default 0 (none); the shipped scenarios use the
    /// rig's one dSPACE period, 0.01 (sampled at tick k, used at tick k+1).
    pub latency_s: f64,
}

impl Default for SensorParams {
    fn default() -> Self {
        Self {
            seed: 1,
            noise_shape: NoiseShape::Gaussian3Sigma,
            position_noise_m: 0.5e-3,
            pressure_noise_pa: 0.07e6,
            position_quantum_m: 0.0,
            pressure_quantum_pa: 0.0,
            sample_period_s: 0.0,
            latency_s: 0.0,
        }
    }
}

impl SensorParams {
    pub const PREFIX: &'static str = "sensors";

    pub fn validate(&self) -> Result<(), ConfigError> {
        self.validate_at(Self::PREFIX)
    }

    pub fn validate_at(&self, p: &str) -> Result<(), ConfigError> {
        check(
            p,
            "position_noise_m",
            self.position_noise_m,
            self.position_noise_m >= 0.0 && self.position_noise_m < 0.1,
            "in [0, 0.1)",
        )?;
        check(
            p,
            "pressure_noise_pa",
            self.pressure_noise_pa,
            self.pressure_noise_pa >= 0.0 && self.pressure_noise_pa < 1.0e7,
            "in [0, 1e7)",
        )?;
        check(
            p,
            "position_quantum_m",
            self.position_quantum_m,
            self.position_quantum_m >= 0.0 && self.position_quantum_m < 0.01,
            "in [0, 0.01)",
        )?;
        check(
            p,
            "pressure_quantum_pa",
            self.pressure_quantum_pa,
            self.pressure_quantum_pa >= 0.0 && self.pressure_quantum_pa < 1.0e6,
            "in [0, 1e6)",
        )?;
        check(
            p,
            "sample_period_s",
            self.sample_period_s,
            self.sample_period_s >= 0.0 && self.sample_period_s <= 1.0,
            "in [0, 1]",
        )?;
        check(
            p,
            "latency_s",
            self.latency_s,
            self.latency_s >= 0.0 && self.latency_s <= 0.1,
            "in [0, 0.1]",
        )?;
        let _ = join_key(p, "seed");
        Ok(())
    }
}

/// The true signals a sensor samples.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrueSignals {
    pub position_m: f64,
    pub p_a_pa: f64,
    pub p_b_pa: f64,
    pub p_s_pa: f64,
}

/// The sensors of one joint: position, both chamber pressures, supply pressure.
#[derive(Clone, Debug)]
pub struct JointSensors {
    params: SensorParams,
    rng: ChaCha8Rng,
    held: Option<Measurement>,
    next_sample_t: f64,
    /// Samples taken but not yet delivered (oldest first), with the one in
    /// delivery at the front.
    pipeline: std::collections::VecDeque<Measurement>,
}

impl JointSensors {
    /// Sensors of joint `joint_index` (stream `joint_index` of `params.seed`).
    pub fn new(params: &SensorParams, joint_index: u64) -> Result<Self, ConfigError> {
        params.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
        rng.set_stream(joint_index);
        Ok(Self {
            params: params.clone(),
            rng,
            held: None,
            next_sample_t: f64::NEG_INFINITY,
            pipeline: std::collections::VecDeque::new(),
        })
    }

    /// One noise draw for a band `band` (see [`NoiseShape`]).
    fn noise(&mut self, band: f64) -> f64 {
        if band <= 0.0 {
            return 0.0;
        }
        match self.params.noise_shape {
            NoiseShape::Gaussian3Sigma => {
                let z: f64 = StandardNormal.sample(&mut self.rng);
                z * band / 3.0
            }
            NoiseShape::Uniform => {
                // Uniform::new only fails for an empty or non-finite range, excluded above.
                match Uniform::new_inclusive(-band, band) {
                    Ok(u) => u.sample(&mut self.rng),
                    Err(_) => 0.0,
                }
            }
        }
    }

    fn quantise(v: f64, q: f64) -> f64 {
        if q > 0.0 {
            (v / q).round() * q
        } else {
            v
        }
    }

    /// Measurement the controller sees at time `t`: the newest sample taken
    /// at or before `t - latency_s` (see the module doc), with `t` set to the
    /// delivery time. Samples are taken when the sample period has elapsed
    /// (or at every call if it is 0).
    pub fn sample(&mut self, t: f64, truth: &TrueSignals) -> Measurement {
        let fresh = self.acquire(t, truth);
        if self.params.latency_s <= 0.0 {
            return fresh;
        }
        if self.pipeline.back().map(|m| m.t) != Some(fresh.t) || self.pipeline.is_empty() {
            self.pipeline.push_back(fresh);
        }
        let due = t - self.params.latency_s + 1e-9;
        while self.pipeline.len() > 1 && self.pipeline[1].t <= due {
            self.pipeline.pop_front();
        }
        let mut m = self.pipeline[0];
        m.t = t;
        m
    }

    /// The sample-and-hold output at `t` (fresh if due), stamped with the
    /// time it was taken.
    fn acquire(&mut self, t: f64, truth: &TrueSignals) -> Measurement {
        let due = self.held.is_none()
            || self.params.sample_period_s <= 0.0
            || t + 1e-12 >= self.next_sample_t;
        if due {
            let (pq, xq) = (
                self.params.pressure_quantum_pa,
                self.params.position_quantum_m,
            );
            let (pn, xn) = (self.params.pressure_noise_pa, self.params.position_noise_m);
            // Fixed draw order per sample: x, p_a, p_b, p_s.
            let x = Self::quantise(truth.position_m + self.noise(xn), xq);
            let pa = Self::quantise(truth.p_a_pa + self.noise(pn), pq);
            let pb = Self::quantise(truth.p_b_pa + self.noise(pn), pq);
            let ps = Self::quantise(truth.p_s_pa + self.noise(pn), pq);
            self.held = Some(Measurement {
                t,
                position_m: x,
                p_a_pa: pa,
                p_b_pa: pb,
                p_s_pa: ps,
            });
            if self.params.sample_period_s > 0.0 {
                // Keep a fixed sampling grid even if calls jitter.
                self.next_sample_t = if self.next_sample_t.is_finite() {
                    let mut n = self.next_sample_t;
                    while n <= t + 1e-12 {
                        n += self.params.sample_period_s;
                    }
                    n
                } else {
                    t + self.params.sample_period_s
                };
            }
        }
        let m = self.held.unwrap_or_default();
        if self.params.latency_s <= 0.0 {
            Measurement { t, ..m }
        } else {
            m
        }
    }
}

/// The sensors of every joint, built from one master seed.
#[derive(Clone, Debug)]
pub struct SensorBank {
    pub joints: Vec<JointSensors>,
}

impl SensorBank {
    pub fn new(params: &SensorParams, n_joints: usize) -> Result<Self, ConfigError> {
        let joints = (0..n_joints)
            .map(|j| JointSensors::new(params, j as u64))
            .collect::<Result<_, _>>()?;
        Ok(Self { joints })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth_at(t: f64) -> TrueSignals {
        TrueSignals {
            position_m: 0.1 + 0.01 * t,
            p_a_pa: 5e6 + 1e6 * t,
            p_b_pa: 0.2e6,
            p_s_pa: 16e6,
        }
    }

    /// A ramp seen through a 10 ms sample period and a 10 ms latency: at a
    /// tick `t` the controller sees the ramp's value at `t - 10 ms` exactly
    /// (noise off), and the first sample before the pipeline fills.
    #[test]
    fn latency_delays_the_measured_signal_by_whole_samples() {
        let p = SensorParams {
            position_noise_m: 0.0,
            pressure_noise_pa: 0.0,
            sample_period_s: 0.01,
            latency_s: 0.01,
            ..SensorParams::default()
        };
        let mut s = JointSensors::new(&p, 0).unwrap();
        for k in 0..50 {
            let t = k as f64 * 0.01;
            let m = s.sample(t, &truth_at(t));
            let seen = (t - 0.01).max(0.0);
            assert!(
                (m.position_m - truth_at(seen).position_m).abs() < 1e-12,
                "t {t}: {} vs {}",
                m.position_m,
                truth_at(seen).position_m
            );
            assert!((m.p_a_pa - truth_at(seen).p_a_pa).abs() < 1e-6);
            assert_eq!(m.t, t);
        }
        // Called every 1 ms with a 25 ms latency and 10 ms sampling: the value
        // is the newest 10 ms sample at or before t - 25 ms.
        let p = SensorParams {
            latency_s: 0.025,
            ..p
        };
        let mut s = JointSensors::new(&p, 0).unwrap();
        for k in 0..200 {
            let t = k as f64 * 1e-3;
            let m = s.sample(t, &truth_at(t));
            let due = t - 0.025;
            let seen = if due < 0.0 {
                0.0
            } else {
                ((due + 1e-9) / 0.01).floor() * 0.01
            };
            assert!(
                (m.position_m - truth_at(seen).position_m).abs() < 1e-12,
                "t {t}: seen {seen}"
            );
        }
    }

    /// The measured error's distribution: Gaussian 3-sigma puts 68.3 / 95.4 /
    /// 99.73 % of the samples within 1/2/3 sigma = band/3, 2 band/3, band;
    /// uniform fills [-band, band] evenly (10 bins, 10 % each) and never
    /// leaves it. Binomial standard errors at n = 40 000 are <= 0.25 %.
    #[test]
    fn measured_noise_follows_the_documented_distribution() {
        let n = 40_000;
        for shape in [NoiseShape::Gaussian3Sigma, NoiseShape::Uniform] {
            let p = SensorParams {
                noise_shape: shape,
                latency_s: 0.01,
                sample_period_s: 0.01,
                ..SensorParams::default()
            };
            let band = p.pressure_noise_pa;
            let mut s = JointSensors::new(&p, 2).unwrap();
            let truth = truth_at(0.0);
            let e: Vec<f64> = (0..n)
                .map(|k| s.sample(k as f64 * 0.01, &truth).p_a_pa - truth.p_a_pa)
                .collect();
            let frac = |lim: f64| e.iter().filter(|x| x.abs() <= lim).count() as f64 / n as f64;
            match shape {
                NoiseShape::Gaussian3Sigma => {
                    for (k, expect) in [(1.0, 0.6827), (2.0, 0.9545), (3.0, 0.9973)] {
                        let f = frac(k * band / 3.0);
                        assert!((f - expect).abs() < 0.01, "{k} sigma: {f} vs {expect}");
                    }
                }
                NoiseShape::Uniform => {
                    assert!(e.iter().all(|x| x.abs() <= band));
                    let mut bins = [0usize; 10];
                    for x in &e {
                        let b = (((x + band) / (2.0 * band)) * 10.0).floor() as usize;
                        bins[b.min(9)] += 1;
                    }
                    for b in bins {
                        let f = b as f64 / n as f64;
                        assert!((f - 0.1).abs() < 0.01, "bin {f}");
                    }
                }
            }
        }
    }

    /// Quantisation: every measured value is a whole number of steps.
    #[test]
    fn quantised_values_sit_on_the_adc_grid() {
        let p = SensorParams {
            position_quantum_m: 1.0 / 65536.0,
            pressure_quantum_pa: 40e6 / 65536.0,
            ..SensorParams::default()
        };
        let mut s = JointSensors::new(&p, 0).unwrap();
        for k in 0..100 {
            let m = s.sample(k as f64 * 0.01, &truth_at(0.3));
            let r = m.position_m / p.position_quantum_m;
            assert!((r - r.round()).abs() < 1e-6);
            let r = m.p_a_pa / p.pressure_quantum_pa;
            assert!((r - r.round()).abs() < 1e-6);
        }
    }
}
