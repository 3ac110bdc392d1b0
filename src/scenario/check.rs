//! Range checks that name the key, the value and the allowed range.

use super::ScenarioError;

/// Collects validation failures; [`Check::finish`] reports them.
pub struct Check {
    file: String,
    errors: Vec<ScenarioError>,
    /// The keys the file and the overrides set (dotted), when known.
    user_keys: Vec<String>,
}

impl Check {
    pub fn new(file: &str) -> Self {
        Check {
            file: file.to_string(),
            errors: Vec::new(),
            user_keys: Vec::new(),
        }
    }

    /// The keys the user wrote (the file's and the overrides' leaves): a
    /// failure of one of them is reported before failures of keys derived
    /// from them (the controllers' nominal model copies the plant), and a
    /// derived key's failure names the key it comes from.
    pub fn set_user_keys(&mut self, keys: Vec<String>) {
        self.user_keys = keys;
    }

    /// Record a failure of `key` with `value` and the allowed range in words.
    /// A long decimal value (1e300 written out) is shown in exponent form.
    pub fn fail(&mut self, key: &str, value: impl std::fmt::Display, allowed: impl Into<String>) {
        self.errors.push(ScenarioError::Range {
            file: self.file.clone(),
            key: key.to_string(),
            value: crate::numbers::shown_text(&value.to_string()),
            allowed: allowed.into(),
        });
    }

    /// Whether the user wrote `key` (or the array or table holding it).
    fn user_set(&self, key: &str) -> bool {
        let base = key.split('[').next().unwrap_or(key);
        self.user_keys.iter().any(|u| {
            base == u || base.starts_with(&format!("{u}.")) || u.starts_with(&format!("{base}."))
        })
    }

    /// `value` must be finite and in `[lo, hi]`.
    pub fn range(&mut self, key: &str, value: f64, lo: f64, hi: f64) {
        if !(value.is_finite() && value >= lo && value <= hi) {
            let (lo, hi) = (shown(lo), shown(hi));
            self.fail(key, value, format!("allowed range is [{lo}, {hi}]"));
        }
    }

    /// `value` must be finite and > 0 (and at most `hi`).
    pub fn positive(&mut self, key: &str, value: f64, hi: f64) {
        if !(value.is_finite() && value > 0.0 && value <= hi) {
            let hi = shown(hi);
            self.fail(key, value, format!("allowed range is (0, {hi}]"));
        }
    }

    /// `value` must be finite and >= 0 (and at most `hi`).
    pub fn non_negative(&mut self, key: &str, value: f64, hi: f64) {
        if !(value.is_finite() && value >= 0.0 && value <= hi) {
            let hi = shown(hi);
            self.fail(key, value, format!("allowed range is [0, {hi}]"));
        }
    }

    /// A relation between keys that does not hold.
    pub fn require(
        &mut self,
        ok: bool,
        key: &str,
        value: impl std::fmt::Display,
        allowed: impl Into<String>,
    ) {
        if !ok {
            self.fail(key, value, allowed);
        }
    }

    pub fn is_ok(&self) -> bool {
        self.errors.is_empty()
    }

    /// The first failure (the others are usually consequences of it), with
    /// a count of the rest. A failure of a key the user wrote comes before
    /// one of a key they did not write; a derived key (the controllers'
    /// nominal copy of the plant) says which plant key it was taken from.
    pub fn finish(mut self) -> Result<(), ScenarioError> {
        if self.errors.is_empty() {
            return Ok(());
        }
        if !self.user_keys.is_empty() {
            let key_of = |e: &ScenarioError| match e {
                ScenarioError::Range { key, .. } => key.clone(),
                _ => String::new(),
            };
            let mut errors = std::mem::take(&mut self.errors);
            // Stable: the order of the checks stays within each group.
            errors.sort_by_key(|e| !self.user_set(&key_of(e)));
            self.errors = errors;
        }
        let more = self.errors.len() - 1;
        let mut first = self.errors.remove(0);
        if let ScenarioError::Range { key, allowed, .. } = &mut first {
            if !self.user_keys.is_empty() && !self.user_set(key) {
                if let Some(src) = derived_from(key) {
                    allowed.push_str(&format!(
                        " (not in the file: the controllers' nominal model copies it from {src}; \
                         set {key} to believe another value)"
                    ));
                }
            }
            if more > 0 {
                allowed.push_str(&format!(" ({more} more problem(s) after this one)"));
            }
        }
        Err(first)
    }
}

fn shown(v: f64) -> String {
    crate::numbers::shown(v)
}

/// The plant key a key of `[controller.nominal]` is copied from when the
/// file does not set it (`Scenario::freeze_nominal`).
fn derived_from(key: &str) -> Option<String> {
    let rest = key.strip_prefix("controller.nominal.")?;
    let shared = match rest {
        "bulk_modulus_pa" => Some("machine.fluid (its oil and hose moduli and air)".to_string()),
        "air_fraction" | "polytropic_index" => Some(format!("machine.fluid.{rest}")),
        "tank_pressure_pa" => Some("machine.tank_pressure_pa".into()),
        "supply_pressure_pa" => Some("[supply]".into()),
        _ => None,
    };
    if shared.is_some() {
        return shared;
    }
    let (joint, k) = rest.rsplit_once('.')?;
    let plant = match k {
        "bore_m" | "rod_m" | "dead_volume_a_m3" | "dead_volume_b_m3" => format!("cylinder.{k}"),
        "rated_flow_a_lpm" | "rated_flow_b_lpm" => "valve.rated_flow_lpm".into(),
        "rated_pressure_drop_pa" | "spool_frequency_hz" => format!("valve.{k}"),
        "viscous_n_s_per_m" | "coulomb_n" | "coulomb_per_pa" => format!("cylinder.friction.{k}"),
        _ => return None,
    };
    Some(format!("machine.{joint}.{plant}"))
}
