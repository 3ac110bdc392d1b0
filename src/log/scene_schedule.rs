//! When `/scene` (the soil bed, its cut and the payload) is written: when
//! what it draws changed by a drawn millimetre, at most [`SCENE_HZ`].

use super::foxglove::{SceneUpdate, Timestamp};
use super::messages::ns;
use super::scene::{round_scene_with, work_scene};
use crate::sim::disturbance::{payload_box_m, SoilCut};
use crate::sim::{Sample, SceneSetup};

/// Rate cap of `/scene` [Hz]: written when the soil or the payload changed
/// by a drawn millimetre, at most this often (the cut and the payload ramp
/// change them every step; 10 Hz is smooth for a bucket at < 1 m/s).
pub const SCENE_HZ: f64 = 10.0;

/// What decides whether `/scene` is written.
pub(super) struct SceneSchedule {
    setup: SceneSetup,
    /// The last `/scene` written, to write it again only when it changed.
    last_scene: Option<SceneUpdate>,
    /// Soil cut and payload of the last `/scene` built (written or found
    /// the same as `last_scene`): the same inputs draw the same scene, so
    /// it is not built again.
    last_inputs: Option<(Option<SoilCut>, f64)>,
    /// When the next `/scene` may be written [s].
    next_t: f64,
    /// How the file's encoding rounds a drawn number
    /// ([`crate::log::encode::rounder`]).
    round: fn(f64, u32) -> f64,
}

impl SceneSchedule {
    pub(super) fn new(setup: SceneSetup, round: fn(f64, u32) -> f64) -> SceneSchedule {
        SceneSchedule {
            setup,
            last_scene: None,
            last_inputs: None,
            next_t: 0.0,
            round,
        }
    }

    /// `/scene` at the sample's time if it is due and changed since the
    /// last one written (then the next is due [`SCENE_HZ`] later).
    pub(super) fn due(&mut self, s: &Sample) -> Option<SceneUpdate> {
        if s.t_s + 1e-9 < self.next_t {
            return None;
        }
        if let Some((cut, kg)) = &self.last_inputs {
            if *kg == s.payload_kg && *cut == s.soil_cut {
                return None;
            }
        }
        let timestamp = Timestamp::from_ns(ns(s.t_s));
        let soil = self
            .setup
            .soil_uncut
            .as_ref()
            .map(|uncut| s.soil_cut.as_ref().unwrap_or(uncut).drawing());
        let size = payload_box_m(
            s.payload_kg,
            self.setup.soil_density_kg_m3,
            self.setup.payload_box_m,
        );
        let mut msg = work_scene(timestamp, soil.as_ref(), size);
        round_scene_with(&mut msg, self.round);
        match &mut self.last_inputs {
            Some((cut, kg)) => {
                cut.clone_from(&s.soil_cut);
                *kg = s.payload_kg;
            }
            None => self.last_inputs = Some((s.soil_cut.clone(), s.payload_kg)),
        }
        let same = self
            .last_scene
            .as_ref()
            .is_some_and(|last| same_drawing(last, &msg));
        if same {
            return None;
        }
        self.last_scene = Some(msg.clone());
        self.next_t = s.t_s + 1.0 / SCENE_HZ;
        Some(msg)
    }
}

/// Two scenes draw the same (timestamps aside).
fn same_drawing(a: &SceneUpdate, b: &SceneUpdate) -> bool {
    let strip = |u: &SceneUpdate| {
        let mut u = u.clone();
        for e in &mut u.entities {
            e.timestamp = Timestamp::default();
        }
        for d in &mut u.deletions {
            d.timestamp = Timestamp::default();
        }
        u
    };
    strip(a) == strip(b)
}
