//! Range checks that name the key, the value and the allowed range.

use super::ScenarioError;

/// Collects validation failures; [`Check::finish`] reports them.
pub struct Check {
    file: String,
    errors: Vec<ScenarioError>,
}

impl Check {
    pub fn new(file: &str) -> Self {
        Check {
            file: file.to_string(),
            errors: Vec::new(),
        }
    }

    /// Record a failure of `key` with `value` and the allowed range in words.
    pub fn fail(&mut self, key: &str, value: impl std::fmt::Display, allowed: impl Into<String>) {
        self.errors.push(ScenarioError::Range {
            file: self.file.clone(),
            key: key.to_string(),
            value: value.to_string(),
            allowed: allowed.into(),
        });
    }

    /// `value` must be finite and in `[lo, hi]`.
    pub fn range(&mut self, key: &str, value: f64, lo: f64, hi: f64) {
        if !(value.is_finite() && value >= lo && value <= hi) {
            self.fail(key, value, format!("allowed range is [{lo}, {hi}]"));
        }
    }

    /// `value` must be finite and > 0 (and at most `hi`).
    pub fn positive(&mut self, key: &str, value: f64, hi: f64) {
        if !(value.is_finite() && value > 0.0 && value <= hi) {
            self.fail(key, value, format!("allowed range is (0, {hi}]"));
        }
    }

    /// `value` must be finite and >= 0 (and at most `hi`).
    pub fn non_negative(&mut self, key: &str, value: f64, hi: f64) {
        if !(value.is_finite() && value >= 0.0 && value <= hi) {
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
    /// a count of the rest.
    pub fn finish(mut self) -> Result<(), ScenarioError> {
        if self.errors.is_empty() {
            return Ok(());
        }
        let more = self.errors.len() - 1;
        let mut first = self.errors.remove(0);
        if more > 0 {
            if let ScenarioError::Range { allowed, .. } = &mut first {
                allowed.push_str(&format!(" ({more} more problem(s) after this one)"));
            }
        }
        Err(first)
    }
}
