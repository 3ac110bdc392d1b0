//! The identity of a result: what produced it. Every metrics file, sweep
//! line and sweep summary carries one; `sweep merge` refuses shards whose
//! identities differ and `compare` refuses to pair runs that are not the
//! same experiment, naming the field that differs.
//!
//! The scenario is identified by its content, not its file: the SHA-256 of
//! the resolved scenario (the file with its overrides merged onto the
//! defaults, the controllers' nominal model resolved), so a comment or the
//! order of keys does not change it and any value that changes the run
//! does. The controller and the seed are fields of their own (a comparison
//! varies the first, a sweep the second) and are left out of that hash.
//! The model is the SHA-256 of the MJCF, every file it includes and the
//! assets they name.

use crate::scenario::LoadedScenario;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// What produced a result (module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identity {
    /// The scenario's name (its file's stem).
    pub scenario: String,
    /// SHA-256 of the resolved scenario without `controller.kind` and `seed`.
    pub scenario_sha256: String,
    /// SHA-256 of the MJCF, its includes and assets.
    pub model_sha256: String,
    pub controller: String,
    /// The scenario's seed (of a sweep: the sweep's seed; a run's own seed
    /// is its line's `seed`).
    pub seed: u64,
    /// Simulated time asked for [s].
    pub duration_s: f64,
    /// The `--set` overrides, as given.
    pub overrides: Vec<String>,
    pub imstwin_version: String,
    /// A sweep run's index, for a sweep line.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run: Option<usize>,
}

impl Identity {
    /// The identity of a run of `loaded` as it is now (after `--controller`).
    pub fn of(loaded: &LoadedScenario) -> Identity {
        let sc = &loaded.scenario;
        Identity {
            scenario: loaded.stem(),
            scenario_sha256: scenario_sha256(sc),
            model_sha256: model_sha256(&loaded.mjcf_path),
            controller: sc.controller.kind.clone(),
            seed: sc.seed,
            duration_s: sc.duration,
            overrides: loaded.overrides.clone(),
            imstwin_version: env!("CARGO_PKG_VERSION").to_string(),
            run: None,
        }
    }

    /// The first field in which `self` differs from `other`, with both
    /// values (`self`'s first), or `None` when they are the same
    /// experiment. The run index is not compared. Overrides spelled
    /// differently that resolve to the same scenario are the same.
    pub fn mismatch(&self, other: &Identity) -> Option<String> {
        self.mismatch_except(other, false)
    }

    /// As [`Identity::mismatch`], the controller not compared (a
    /// comparison of controllers on one experiment).
    pub fn mismatch_but_controller(&self, other: &Identity) -> Option<String> {
        self.mismatch_except(other, true)
    }

    fn mismatch_except(&self, o: &Identity, skip_controller: bool) -> Option<String> {
        let differ =
            |field: &str, a: String, b: String| Some(format!("{field} is {a} here, {b} there"));
        if self.imstwin_version != o.imstwin_version {
            return differ(
                "imstwin_version",
                self.imstwin_version.clone(),
                o.imstwin_version.clone(),
            );
        }
        if self.scenario != o.scenario {
            return differ("scenario", self.scenario.clone(), o.scenario.clone());
        }
        if !skip_controller && self.controller != o.controller {
            return differ("controller", self.controller.clone(), o.controller.clone());
        }
        if self.seed != o.seed {
            return differ("seed", self.seed.to_string(), o.seed.to_string());
        }
        if self.duration_s != o.duration_s {
            return differ(
                "duration_s",
                self.duration_s.to_string(),
                o.duration_s.to_string(),
            );
        }
        if self.scenario_sha256 != o.scenario_sha256 {
            if self.overrides != o.overrides {
                return differ(
                    "overrides",
                    format!("{:?}", self.overrides),
                    format!("{:?}", o.overrides),
                );
            }
            return differ(
                "scenario_sha256 (the scenario file's values changed)",
                self.scenario_sha256.clone(),
                o.scenario_sha256.clone(),
            );
        }
        if self.model_sha256 != o.model_sha256 {
            return differ(
                "model_sha256 (the MJCF or a file it includes changed)",
                self.model_sha256.clone(),
                o.model_sha256.clone(),
            );
        }
        None
    }
}

fn hex(d: impl AsRef<[u8]>) -> String {
    d.as_ref().iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of the resolved scenario as JSON (object keys sorted), without
/// `controller.kind` and `seed`.
pub fn scenario_sha256(sc: &crate::scenario::Scenario) -> String {
    let mut v = serde_json::to_value(sc).unwrap_or(serde_json::Value::Null);
    if let Some(o) = v.as_object_mut() {
        o.remove("seed");
        if let Some(c) = o.get_mut("controller").and_then(|c| c.as_object_mut()) {
            c.remove("kind");
        }
    }
    hex(Sha256::digest(serde_json::to_vec(&v).unwrap_or_default()))
}

/// The model's files with their size and modification time, the key of
/// the hash cache.
type ModelKey = Vec<(PathBuf, u64, i64, i64)>;

static MODEL_HASHES: Mutex<BTreeMap<PathBuf, (ModelKey, String)>> = Mutex::new(BTreeMap::new());

/// SHA-256 over the MJCF at `mjcf`, its includes and assets: each file's
/// name, length and bytes, in the order MuJoCo reads them. Cached per file
/// list, sizes and modification times (a sweep asks once per run).
/// `unreadable:<why>` when the files cannot be listed or read.
pub fn model_sha256(mjcf: &Path) -> String {
    use std::os::unix::fs::MetadataExt;
    let files = match crate::mujoco::lean::model_files(mjcf) {
        Ok(f) => f,
        Err(e) => return format!("unreadable: {e}"),
    };
    let key: ModelKey = files
        .iter()
        .map(|(_, p)| {
            let m = std::fs::metadata(p).ok();
            (
                p.clone(),
                m.as_ref().map_or(0, |m| m.len()),
                m.as_ref().map_or(0, |m| m.mtime()),
                m.as_ref().map_or(0, |m| m.mtime_nsec()),
            )
        })
        .collect();
    let canon = crate::input::canonical(mjcf);
    if let Ok(cache) = MODEL_HASHES.lock() {
        if let Some((k, h)) = cache.get(&canon) {
            if *k == key {
                return h.clone();
            }
        }
    }
    let mut h = Sha256::new();
    for (_, p) in &files {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        h.update(name.as_bytes());
        let mut f = match std::fs::File::open(p) {
            Ok(f) => f,
            Err(e) => return format!("unreadable: {}: {e}", p.display()),
        };
        let len = f.metadata().map(|m| m.len()).unwrap_or(0);
        h.update(len.to_le_bytes());
        if let Err(e) = std::io::copy(&mut std::io::Read::take(&mut f, len), &mut h) {
            return format!("unreadable: {}: {e}", p.display());
        }
    }
    let out = hex(h.finalize());
    if let Ok(mut cache) = MODEL_HASHES.lock() {
        cache.insert(canon, (key, out.clone()));
    }
    out
}
