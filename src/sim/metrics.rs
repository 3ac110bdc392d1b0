//! The metrics JSON: the contract other tools read (see the scenarios
//! issue and `docs/metrics.md`), and the accumulators behind it.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Running statistics of a tracking error signal e(t), sampled every
/// physics step of length `dt`.
#[derive(Debug, Clone, Default)]
pub struct ErrorStats {
    n: u64,
    sum: f64,
    sum_abs: f64,
    sum_sq: f64,
    itae: f64,
    max_abs: f64,
}

impl ErrorStats {
    /// Add sample `e` at time `t` [s] over an interval `dt` [s].
    pub fn add(&mut self, t: f64, e: f64, dt: f64) {
        self.n += 1;
        self.sum += e;
        self.sum_abs += e.abs();
        self.sum_sq += e * e;
        self.itae += t * e.abs() * dt;
        self.max_abs = self.max_abs.max(e.abs());
    }
    /// Mean absolute error.
    pub fn mae(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.sum_abs / self.n as f64
        }
    }
    /// Standard deviation of the error (population).
    pub fn std(&self) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        let n = self.n as f64;
        let mean = self.sum / n;
        (self.sum_sq / n - mean * mean).max(0.0).sqrt()
    }
    /// Standard deviation of the absolute error |e| (population): the
    /// reading of the paper's "STD" that its own Table 1 allows (a STD about
    /// the mean below the MAE needs a mean error of at least
    /// sqrt(MAE^2 - STD^2), docs/reproduction.md "Which STD").
    pub fn std_abs(&self) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        let n = self.n as f64;
        let mae = self.sum_abs / n;
        (self.sum_sq / n - mae * mae).max(0.0).sqrt()
    }
    /// Mean of the signed error (measured or true minus reference).
    pub fn mean(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.sum / self.n as f64
        }
    }
    /// Integral of time times absolute error [unit s].
    pub fn itae(&self) -> f64 {
        self.itae
    }
    pub fn max_abs(&self) -> f64 {
        self.max_abs
    }
    pub fn count(&self) -> u64 {
        self.n
    }
}

/// Running mean of a signal over the samples where it counts.
#[derive(Debug, Clone, Default)]
pub struct Mean {
    n: u64,
    sum: f64,
}

impl Mean {
    pub fn add(&mut self, v: f64) {
        self.n += 1;
        self.sum += v;
    }
    pub fn get(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.sum / self.n as f64
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SimMetrics {
    pub physics_dt: f64,
    pub control_dt: f64,
    pub hydraulic_substep: f64,
}

/// Tracking of one joint, from the true joint angle against the reference.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct JointMetrics {
    pub mae_deg: f64,
    pub std_deg: f64,
    pub itae_deg_s: f64,
    pub max_abs_deg: f64,
    pub funnel_violations: u64,
    /// The same figures from the measured (noisy) piston position, as the
    /// controller saw them, converted to joint angle.
    pub measured_mae_deg: f64,
    pub measured_max_abs_deg: f64,
    #[serde(default)] // stats: measured STD and ITAE, saturated time and violations during it
    pub measured_std_deg: f64,
    #[serde(default)] // stats:
    pub measured_itae_deg_s: f64,
    #[serde(default)] // stats:
    pub saturated_time_s: f64,
    #[serde(default)] // stats:
    pub saturated_violations: u64,
    /// Tracking in piston coordinates [mm] (true position).
    pub mae_mm: f64,
    /// Standard deviation of |e| of the true and the measured error [deg]
    /// (the paper's STD as its Table 1 reads, docs/reproduction.md).
    #[serde(default)]
    pub std_abs_deg: f64,
    #[serde(default)]
    pub measured_std_abs_deg: f64,
    /// C1: control ticks with the error outside the funnel as relaxed, the
    /// one its barrier acted on (`funnel_violations` counts against the
    /// prescribed F(t) before any relaxation).
    #[serde(default)]
    pub relaxed_funnel_violations: u64,
    /// C1: time with the funnel relaxed [s] and the largest relaxation R
    /// added to F(t) [mm of piston travel].
    #[serde(default)]
    pub relaxed_time_s: f64,
    #[serde(default)]
    pub max_funnel_relaxation_mm: f64,
    /// Control ticks at which the true piston error (the twin's, not the
    /// controller's) lay outside the prescribed funnel `[-delta_lo F(t),
    /// delta_hi F(t)]`; 0 for controllers without a funnel.
    #[serde(default)]
    pub true_funnel_violations: u64,
    /// Mean of the signed error, true - reference [deg], and the measured
    /// one, measured - reference [deg] (docs/mcap.md, "Sign convention"):
    /// positive when the joint sat on average beyond its reference.
    #[serde(default)]
    pub mean_error_deg: f64,
    #[serde(default)]
    pub measured_mean_error_deg: f64,
}

/// One cylinder's pressures and energy.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ActuatorMetrics {
    /// Mean gauge pressure of the chamber being emptied while the cylinder
    /// drives its load (|v| > 2 mm/s and pressure force along v) [MPa].
    pub avg_return_pressure_mpa: f64,
    /// Mean gauge pressure of the rod chamber (B) over the whole run, every
    /// physics step [MPa]: the paper's Table 2 ("the rod cavity pressure
    /// ... in the whole operation cycle").
    #[serde(default)]
    pub avg_rod_pressure_mpa: f64,
    /// Mean gauge pressure of the chamber being emptied whenever the piston
    /// moves, overrunning phases included (there it holds the load) [MPa].
    pub avg_outlet_pressure_mpa: f64,
    /// Highest gauge pressure of either chamber [MPa].
    pub peak_pressure_mpa: f64,
    /// Lowest absolute pressure of either chamber [MPa] (cavitation check).
    pub min_abs_pressure_mpa: f64,
    pub throttle_loss_j: f64,
    /// Throttle loss on the return (meter-out) edges [J].
    pub return_throttle_loss_j: f64,
    /// Hydraulic work on the piston, (A_A p_A - A_B p_B) v [J].
    pub useful_work_j: f64,
    pub friction_loss_j: f64,
    pub leakage_loss_j: f64,
}

/// The hydraulic energy ledger [J]: `pump = useful_work + throttle_loss +
/// relief_loss + makeup_loss + leakage_loss + stored_change - transport +
/// cavitation` (docs/hydraulics.md, "Energy ledger"); every term is here, so
/// the balance can be recomputed from the file.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EnergyMetrics {
    pub pump_j: f64,
    pub useful_work_j: f64,
    /// Edge throttling, all edges and the return line.
    pub throttle_loss_j: f64,
    /// Supply relief plus the port reliefs.
    pub relief_loss_j: f64,
    /// Piston seals plus the pump's internal leakage.
    pub leakage_loss_j: f64,
    pub stored_change_j: f64,
    /// Anti-cavitation make-up throttling from the tank line.
    #[serde(default)]
    pub makeup_loss_j: f64,
    /// Compression energy carried in and out with the displaced volume.
    #[serde(default)]
    pub transport_j: f64,
    /// Energy removed by the cavitation clamp.
    #[serde(default)]
    pub cavitation_j: f64,
    /// Shares of the totals above: the return line's of `throttle_loss_j`,
    /// the supply's and the port reliefs' of `relief_loss_j`, the pump's of
    /// `leakage_loss_j`; the seals' friction inside `useful_work_j`.
    #[serde(default)]
    pub return_line_loss_j: f64,
    #[serde(default)]
    pub supply_relief_loss_j: f64,
    #[serde(default)]
    pub port_relief_loss_j: f64,
    #[serde(default)]
    pub pump_leakage_loss_j: f64,
    #[serde(default)]
    pub friction_loss_j: f64,
    /// (pump - right-hand side) / max(|pump|, |useful_work|, 1 J).
    pub balance_error: f64,
    /// Time-mean supply pressure over the run [MPa] (the pump's outlet, or
    /// the constant source's pressure): a load-following supply draws less.
    #[serde(default)]
    pub supply_mean_pressure_mpa: f64,
    /// Time the pump's flow was saturated and the demands were shared [s]
    /// (0 for the constant source, which has no flow limit).
    #[serde(default)]
    pub supply_saturated_s: f64,
    /// Hydraulic efficiency: work on the pistons / pump energy [-].
    #[serde(default)]
    pub efficiency: f64,
}

/// The mechanical energy ledger [J]: cylinder work = friction + change of
/// kinetic and potential energy + external work + joint damping +
/// end-stop work.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct MechanicalMetrics {
    /// Work of the cylinders' pressure forces on the pins as MuJoCo moved
    /// them, (A_A p_A - A_B p_B) times the step-mean pin velocity [J].
    pub cylinder_work_j: f64,
    pub friction_loss_j: f64,
    pub kinetic_change_j: f64,
    pub potential_change_j: f64,
    /// Work done by the arm on the environment (soil) [J].
    pub external_work_j: f64,
    /// Pin friction (MuJoCo joint damping) [J].
    pub joint_damping_loss_j: f64,
    /// Work absorbed by the cylinder end stops (tendon limits) and contacts.
    pub end_stop_work_j: f64,
    /// Energy brought in by payload mass entering the bucket [J].
    pub payload_energy_j: f64,
    /// The same work as the hydraulic ledger books it (`p dV` with the
    /// sub-steps' mid pressures and the chambers' displacement):
    /// `energy.useful_work_j` [J].
    pub hydraulic_work_j: f64,
    /// (hydraulic_work - cylinder_work) / max of both: the energy error of
    /// the hydraulic-mechanical split (staggered coupling: the pressure's
    /// curvature inside a step and the half step at each end of the run).
    pub coupling_error: f64,
    /// Residual of `cylinder_work = friction + kinetic + potential +
    /// external + joint_damping + end_stop - payload` over the largest of
    /// |cylinder_work|, |potential_change|, |friction_loss| and 1 J.
    pub balance_error: f64,
}

/// One dig-carry-dump cycle (from the first cut with an empty bucket to
/// the next such cut, or the end of the run).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CycleMetrics {
    /// When the cycle began [s] and how long it took [s].
    pub start_s: f64,
    pub time_s: f64,
    /// Soil the bucket removed from the terrain, as bank volume [m^3]
    /// (mass / bank density) and mass [kg].
    pub dug_volume_m3: f64,
    pub dug_mass_kg: f64,
    /// Most soil in the bucket in the cycle [kg].
    pub payload_kg: f64,
    /// Payload (loose volume) over the rated heaped capacity [-].
    pub fill_factor: f64,
    /// The most soil the full bucket pushed ahead of it instead of taking
    /// (the heap in front of the edge) [kg].
    pub spill_kg: f64,
    /// Soil poured out of the bucket [kg].
    pub dumped_kg: f64,
    /// Pump energy over the cycle [J] and per tonne of payload [kJ/t].
    pub pump_energy_j: f64,
    pub energy_per_tonne_kj_t: f64,
}

/// Sums over the cycles.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct WorkTotals {
    pub cycles: usize,
    pub dug_volume_m3: f64,
    pub dug_mass_kg: f64,
    /// Sum of the cycles' payloads [kg].
    pub payload_kg: f64,
    pub mean_fill_factor: f64,
    pub spill_kg: f64,
    pub dumped_kg: f64,
    pub mean_cycle_time_s: f64,
    /// Pump energy over the whole run [J], per tonne of payload [kJ/t].
    pub pump_energy_j: f64,
    pub energy_per_tonne_kj_t: f64,
}

/// The soil's mass ledger at the end and its closure.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct MassMetrics {
    #[serde(flatten)]
    pub ledger: crate::terrain::MassLedger,
    /// (terrain + bucket + heap + air - initial) / moved [-].
    pub balance_error: f64,
}

/// The work done on the soil (runs with `soil.enabled`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct WorkMetrics {
    pub soil_class: String,
    pub bank_density_kg_m3: f64,
    pub loose_density_kg_m3: f64,
    /// The bucket's struck and heaped capacity (ISO 7451 / SAE J296) from
    /// its geometry in the MJCF [m^3].
    pub struck_capacity_m3: f64,
    pub heaped_capacity_m3: f64,
    pub cycles: Vec<CycleMetrics>,
    pub total: WorkTotals,
    /// The surface against `soil.target` at the end (grading), if given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<crate::terrain::Deviation>,
    pub mass: MassMetrics,
    /// Work the soil's resistance took out of the bucket [J].
    pub soil_work_j: f64,
}

/// Everything one run reports.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Metrics {
    pub scenario: String,
    pub controller: String,
    pub seed: u64,
    pub duration_s: f64,
    pub sim: SimMetrics,
    /// By joint name, in the machine's order (the MJCF's actuated joints).
    pub joints: Named<JointMetrics>,
    /// By cylinder (actuator) name, in the same order.
    pub actuators: Named<ActuatorMetrics>,
    pub energy: EnergyMetrics,
    pub mechanical: MechanicalMetrics,
    pub wall_s: f64,
    pub realtime_factor: f64,
    /// Set when the run was stopped by a signal before `duration`.
    pub interrupted: bool,
    /// Set when the run stopped on a numerical failure (what, where, when).
    pub failure: Option<String>,
    pub imstwin_version: String,
    /// The machine the run simulated: `build` ("as-built" or "datasheet"),
    /// the seed of the draw and every drawn value (docs/as-built.md).
    #[serde(default)]
    pub machine: crate::scenario::MachineDraw,
    /// What produced the run (scenario content, model, controller, seed,
    /// overrides, version); set by the command that ran it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identity: Option<crate::identity::Identity>,
    /// The work done on the soil; absent without soil.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub work: Option<WorkMetrics>,
}

impl Metrics {
    /// The metrics with the wall-clock fields zeroed (for reproducibility
    /// comparisons).
    pub fn without_wall_clock(&self) -> Metrics {
        Metrics {
            wall_s: 0.0,
            realtime_factor: 0.0,
            ..self.clone()
        }
    }
}

/// Values by name, kept in the order they were inserted (the machine's
/// order of its joints); written as a JSON object in that order and read
/// back in the order of the text.
#[derive(Debug, Clone, PartialEq)]
pub struct Named<T>(Vec<(String, T)>);

impl<T> Default for Named<T> {
    fn default() -> Self {
        Named(Vec::new())
    }
}

impl<T> Named<T> {
    pub fn new() -> Self {
        Self::default()
    }
    /// Set `name`'s value (in place if it has one, else at the end).
    pub fn insert(&mut self, name: String, value: T) {
        match self.0.iter_mut().find(|(n, _)| *n == name) {
            Some(slot) => slot.1 = value,
            None => self.0.push((name, value)),
        }
    }
    pub fn get(&self, name: &str) -> Option<&T> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }
    pub fn contains_key(&self, name: &str) -> bool {
        self.get(name).is_some()
    }
    /// `(name, value)` in order.
    pub fn iter(&self) -> impl Iterator<Item = (&String, &T)> {
        self.0.iter().map(|(n, v)| (n, v))
    }
    pub fn keys(&self) -> impl Iterator<Item = &String> {
        self.0.iter().map(|(n, _)| n)
    }
    pub fn values(&self) -> impl Iterator<Item = &T> {
        self.0.iter().map(|(_, v)| v)
    }
    pub fn len(&self) -> usize {
        self.0.len()
    }
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl<T> std::ops::Index<&str> for Named<T> {
    type Output = T;
    fn index(&self, name: &str) -> &T {
        self.get(name)
            .unwrap_or_else(|| panic!("no entry named `{name}`"))
    }
}

impl<T> std::ops::Index<&String> for Named<T> {
    type Output = T;
    fn index(&self, name: &String) -> &T {
        &self[name.as_str()]
    }
}

impl<T> FromIterator<(String, T)> for Named<T> {
    fn from_iter<I: IntoIterator<Item = (String, T)>>(iter: I) -> Self {
        let mut m = Named::new();
        for (n, v) in iter {
            m.insert(n, v);
        }
        m
    }
}

impl<'a, T> IntoIterator for &'a Named<T> {
    type Item = (&'a String, &'a T);
    type IntoIter = std::iter::Map<
        std::slice::Iter<'a, (String, T)>,
        fn(&'a (String, T)) -> (&'a String, &'a T),
    >;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter().map(|(n, v)| (n, v))
    }
}

impl<T: Serialize> Serialize for Named<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (n, v) in &self.0 {
            m.serialize_entry(n, v)?;
        }
        m.end()
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Named<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T>(std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for V<T> {
            type Value = Named<T>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a map of names to values")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut a: A,
            ) -> Result<Named<T>, A::Error> {
                let mut m = Named::new();
                while let Some((k, v)) = a.next_entry::<String, T>()? {
                    if m.contains_key(&k) {
                        return Err(serde::de::Error::custom(format!("`{k}` is given twice")));
                    }
                    m.0.push((k, v));
                }
                Ok(m)
            }
        }
        d.deserialize_map(V(std::marker::PhantomData))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hand-computed figures for a short synthetic trace.
    #[test]
    fn error_stats_by_hand() {
        let mut s = ErrorStats::default();
        // e = [1, -1, 2, 0] at t = [0, 1, 2, 3], dt = 1
        for (t, e) in [(0.0, 1.0), (1.0, -1.0), (2.0, 2.0), (3.0, 0.0)] {
            s.add(t, e, 1.0);
        }
        assert_eq!(s.mae(), 1.0); // (1+1+2+0)/4
        assert_eq!(s.mean(), 0.5); // (1-1+2+0)/4: the sign kept
                                   // mean 0.5; mean of squares 6/4 = 1.5; var = 1.5 - 0.25 = 1.25
        assert!((s.std() - 1.25f64.sqrt()).abs() < 1e-15);
        assert_eq!(s.itae(), 0.0 * 1.0 + 1.0 * 1.0 + 2.0 * 2.0 + 3.0 * 0.0);
        assert_eq!(s.max_abs(), 2.0);
    }
}
