//! Reproducible sensor model: Gaussian or uniform noise, optional
//! quantisation, sample-and-hold, one ChaCha stream per joint.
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

    /// Measurement at time `t`: a fresh sample when the sample period has
    /// elapsed (or at every call if it is 0), else the held one with `t` updated.
    pub fn sample(&mut self, t: f64, truth: &TrueSignals) -> Measurement {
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
        let mut m = self.held.unwrap_or_default();
        m.t = t;
        m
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
