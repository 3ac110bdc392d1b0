//! The controller list: one table from a kind's name to its constructor.
//! `CONTROLLERS` (the names a scenario's `controller.kind` or `--controller`
//! may give) derives from it, so a new controller is its own file plus one
//! line in [`REGISTRY`].

use crate::control::{
    C1Controller, ControlError, JointController, Measurement, OpenLoopController, PidController,
    PlantNominal, Reference,
};
use crate::scenario::{ControllerConfig, JointParams, Joints, LoadedScenario, ScenarioError};

/// What a constructor gets for one joint.
pub struct Setup<'a> {
    /// The joint's name in the MJCF (and the key of its gains).
    pub joint: &'a str,
    /// The scenario's `[controller]` table (gains of every kind).
    pub config: &'a ControllerConfig,
    /// The controller's own model of the plant.
    pub nominal: &'a PlantNominal,
    /// Control period [s].
    pub dt_s: f64,
    /// The first (noise-free) measurement and reference, for the checks a
    /// controller makes on its initial state.
    pub first: &'a Measurement,
    pub reference: &'a Reference,
}

type Build = fn(&Setup) -> Result<Box<dyn JointController>, String>;

/// One controller kind.
pub struct Entry {
    pub name: &'static str,
    pub build: Build,
}

/// Every controller kind, in the order the tools list them.
pub const REGISTRY: &[Entry] = &[
    Entry {
        name: "c1",
        build: |s| c1_variant("c1", s),
    },
    Entry {
        name: "c2",
        build: |s| c1_variant("c2", s),
    },
    Entry {
        name: "c2-literal",
        build: |s| c1_variant("c2-literal", s),
    },
    Entry {
        name: "c2-matched",
        build: |s| c1_variant("c2-matched", s),
    },
    Entry {
        name: "c1-no-rp",
        build: |s| c1_variant("c1-no-rp", s),
    },
    Entry {
        name: "c1-no-fls",
        build: |s| c1_variant("c1-no-fls", s),
    },
    Entry {
        name: "c1-output",
        build: |s| c1_variant("c1-output", s),
    },
    Entry {
        name: "pid",
        build: |s| {
            boxed(PidController::new(
                &gains(&s.config.pid, s.joint)?,
                s.nominal,
                s.dt_s,
            ))
        },
    },
    Entry {
        name: "open-loop",
        build: |s| {
            boxed(OpenLoopController::new(&gains(
                &s.config.open_loop,
                s.joint,
            )?))
        },
    },
];

/// The names of [`REGISTRY`], in its order.
pub const CONTROLLERS: [&str; REGISTRY.len()] = {
    let mut names = [""; REGISTRY.len()];
    let mut i = 0;
    while i < REGISTRY.len() {
        names[i] = REGISTRY[i].name;
        i += 1;
    }
    names
};

/// `controller.kind` of a loaded scenario must name a kind of
/// [`REGISTRY`] (the scenario layer below does not know the kinds).
pub fn check_kind(loaded: &LoadedScenario) -> Result<(), ScenarioError> {
    let kind = &loaded.scenario.controller.kind;
    if CONTROLLERS.contains(&kind.as_str()) {
        return Ok(());
    }
    Err(ScenarioError::Range {
        file: loaded.path.display().to_string(),
        key: "controller.kind".into(),
        value: format!("\"{kind}\""),
        allowed: format!("allowed: {}", CONTROLLERS.join(", ")),
    })
}

/// C1 or one of its variants and ablations ([`crate::control::Variant::NAMES`]) on
/// the joint's C1 table, checked against its first measurement.
fn c1_variant(name: &str, s: &Setup) -> Result<Box<dyn JointController>, String> {
    let p = gains(&s.config.c1, s.joint)?;
    let c = C1Controller::named(name, &p, s.nominal, s.dt_s).map_err(|e| e.to_string())?;
    c.check_initial(s.first, s.reference)
        .map_err(|e| e.to_string())?;
    Ok(Box::new(c))
}

fn boxed<C: JointController + 'static>(
    c: Result<C, ControlError>,
) -> Result<Box<dyn JointController>, String> {
    c.map(|c| Box::new(c) as Box<dyn JointController>)
        .map_err(|e| e.to_string())
}

/// The gains of `joint` in a per-joint table of the scenario (merged onto
/// that joint's defaults); the one place that maps a joint name onto the
/// scenario's tables of controller gains.
fn gains<T: JointParams>(table: &Joints<T>, joint: &str) -> Result<T, String> {
    table.joint(joint).map_err(|e| e.to_string())
}

/// The controller of `kind` for `setup.joint`. The error names the kind, the
/// joint and the allowed kinds (`controller.KIND.JOINT: ...`).
pub fn build(kind: &str, setup: &Setup) -> Result<Box<dyn JointController>, String> {
    let entry = REGISTRY.iter().find(|e| e.name == kind).ok_or_else(|| {
        format!(
            "unknown controller \"{kind}\"; allowed: {}",
            CONTROLLERS.join(", ")
        )
    })?;
    (entry.build)(setup).map_err(|e| format!("controller.{kind}.{}: {e}", setup.joint))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_builds_and_unknown_kinds_are_named() {
        let config = ControllerConfig::default();
        let nominal = PlantNominal::default();
        let first = Measurement {
            position_m: 0.2,
            p_a_pa: 5e6,
            p_b_pa: 1e6,
            p_s_pa: 16e6,
            ..Measurement::default()
        };
        let reference = Reference {
            position_m: 0.2,
            ..Reference::default()
        };
        let setup = Setup {
            joint: "boom",
            config: &config,
            nominal: &nominal,
            dt_s: 0.01,
            first: &first,
            reference: &reference,
        };
        for kind in CONTROLLERS {
            assert!(build(kind, &setup).is_ok(), "{kind}");
        }
        let e = build("lqr", &setup).err().unwrap();
        assert!(e.contains("lqr") && e.contains("open-loop"), "{e}");
        let swing = Setup {
            joint: "swing",
            ..setup
        };
        let e = build("pid", &swing).err().unwrap();
        assert!(
            e.contains("controller.pid.swing") && e.contains("joint `swing`"),
            "{e}"
        );
    }
}
