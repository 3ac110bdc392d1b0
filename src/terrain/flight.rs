//! Soil in the air: what pours over the bucket's rim falls ballistically
//! (no drag: a clod of 1-10 cm falling 1-2 m reaches a few m/s, where air
//! drag is a few per cent of its weight) and lands on the terrain below.
//! Poured soil is gathered into parcels of [`POUR_PERIOD_S`], each launched
//! from its mass-weighted rim position and velocity; a fixed ring of
//! parcels holds what is in flight (no allocation after construction).
#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` also rejects NaN, on purpose

/// Soil poured over this long is launched as one parcel [s]: 10 ms at a
/// pour of 1-3 m/s over the rim spreads a parcel's landing by 1-3 cm,
/// under a cell.
pub const POUR_PERIOD_S: f64 = 0.01;
/// Parcels that can be in flight at once: a fall of up to 2.5 s at one
/// parcel per 10 ms.
pub const CAPACITY: usize = 256;

/// One parcel: mass [kg], landing point (x, y) [m] and time [s].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Parcel {
    pub mass_kg: f64,
    pub x: f64,
    pub y: f64,
    pub t_land: f64,
}

/// The soil being poured now, not yet launched.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Pour {
    mass_kg: f64,
    /// Mass-weighted sums of position and velocity.
    pos: [f64; 3],
    vel: [f64; 3],
    t0: f64,
}

#[derive(Debug, Clone)]
pub struct Flight {
    ring: Vec<Parcel>,
    head: usize,
    len: usize,
    pour: Pour,
    /// Mass of the parcels in the ring [kg] (kept as they come and go).
    ring_kg: f64,
}

impl Default for Flight {
    fn default() -> Self {
        Flight {
            ring: vec![Parcel::default(); CAPACITY],
            head: 0,
            len: 0,
            pour: Pour::default(),
            ring_kg: 0.0,
        }
    }
}

impl Flight {
    /// Mass in the air and in the pour [kg].
    pub fn mass_kg(&self) -> f64 {
        if self.len == 0 {
            return self.pour.mass_kg;
        }
        self.pour.mass_kg + self.ring_kg
    }
    /// The same summed parcel by parcel (the running total's check).
    pub fn mass_summed_kg(&self) -> f64 {
        self.pour.mass_kg + self.parcels().map(|p| p.mass_kg).sum::<f64>()
    }
    /// Parcels in flight.
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0 && self.pour.mass_kg == 0.0
    }
    /// The parcels in flight, oldest first (for drawing).
    pub fn parcels(&self) -> impl Iterator<Item = &Parcel> + '_ {
        (0..self.len).map(move |k| &self.ring[(self.head + k) % CAPACITY])
    }

    /// Add `mass_kg` poured at time `t` from `pos` moving at `vel`.
    pub fn pour(&mut self, t: f64, mass_kg: f64, pos: [f64; 3], vel: [f64; 3]) {
        if !(mass_kg > 0.0) {
            return;
        }
        let p = &mut self.pour;
        if p.mass_kg == 0.0 {
            p.t0 = t;
        }
        p.mass_kg += mass_kg;
        for k in 0..3 {
            p.pos[k] += mass_kg * pos[k];
            p.vel[k] += mass_kg * vel[k];
        }
    }

    /// Launch the pour if it has gathered for [`POUR_PERIOD_S`] (or
    /// `force`): it lands where its fall meets `surface(x, y)` (two
    /// passes: the surface under the launch point, then under the first
    /// landing estimate).
    pub fn launch(&mut self, t: f64, g: f64, force: bool, surface: impl Fn(f64, f64) -> f64) {
        let p = self.pour;
        if p.mass_kg == 0.0 || (!force && t - p.t0 < POUR_PERIOD_S - 1e-12) {
            return;
        }
        let m = p.mass_kg;
        let pos = p.pos.map(|v| v / m);
        let vel = p.vel.map(|v| v / m);
        let fall = |z_ground: f64| {
            // z0 + vz t - g t^2 / 2 = z_ground, the later root.
            let h = pos[2] - z_ground;
            if h <= 0.0 {
                return 0.0;
            }
            (vel[2] + (vel[2] * vel[2] + 2.0 * g * h).sqrt()) / g
        };
        let mut tf = fall(surface(pos[0], pos[1]));
        for _ in 0..2 {
            tf = fall(surface(pos[0] + vel[0] * tf, pos[1] + vel[1] * tf));
        }
        let parcel = Parcel {
            mass_kg: m,
            x: pos[0] + vel[0] * tf,
            y: pos[1] + vel[1] * tf,
            t_land: t + tf,
        };
        if self.len == CAPACITY {
            // Full (a fall longer than the ring covers): join the newest.
            let k = (self.head + self.len - 1) % CAPACITY;
            let last = &mut self.ring[k];
            let total = last.mass_kg + m;
            last.x = (last.x * last.mass_kg + parcel.x * m) / total;
            last.y = (last.y * last.mass_kg + parcel.y * m) / total;
            last.t_land = last.t_land.max(parcel.t_land);
            last.mass_kg = total;
        } else {
            let k = (self.head + self.len) % CAPACITY;
            self.ring[k] = parcel;
            self.len += 1;
        }
        self.ring_kg += m;
        self.pour = Pour::default();
    }

    /// The oldest parcel if it has landed by `t` (removed).
    pub fn landed(&mut self, t: f64) -> Option<Parcel> {
        if self.len == 0 {
            return None;
        }
        // Parcels are launched in time order; a later launch may land
        // earlier (a lower rim), so look at every one.
        for k in 0..self.len {
            let idx = (self.head + k) % CAPACITY;
            if self.ring[idx].t_land <= t {
                let p = self.ring[idx];
                // Move the head's parcel into the hole, then drop the head.
                self.ring[idx] = self.ring[self.head];
                self.head = (self.head + 1) % CAPACITY;
                self.len -= 1;
                self.ring_kg = if self.len == 0 {
                    0.0
                } else {
                    self.ring_kg - p.mass_kg
                };
                return Some(p);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_parcel_falls_ballistically_and_keeps_its_mass() {
        let mut f = Flight::default();
        let g = 9.81;
        f.pour(0.0, 2.0, [1.0, 0.0, 2.0], [0.5, 0.0, 0.0]);
        f.pour(0.005, 2.0, [1.0, 0.0, 2.0], [0.5, 0.0, 0.0]);
        f.launch(0.005, g, false, |_, _| 0.0);
        assert_eq!(f.len(), 0, "not yet gathered for a period");
        f.launch(0.01, g, false, |_, _| 0.0);
        assert_eq!(f.len(), 1);
        assert!((f.mass_kg() - 4.0).abs() < 1e-15);
        let tf = (2.0 * 2.0 / g).sqrt();
        assert!(f.landed(0.01 + tf - 1e-6).is_none());
        let p = f.landed(0.01 + tf + 1e-6).unwrap();
        assert!((p.x - (1.0 + 0.5 * tf)).abs() < 1e-12);
        assert_eq!(p.mass_kg, 4.0);
        assert!(f.is_empty());
    }

    #[test]
    fn a_full_ring_joins_parcels_without_losing_mass() {
        let mut f = Flight::default();
        for k in 0..(CAPACITY + 10) {
            let t = k as f64 * 0.01;
            f.pour(t, 1.0, [0.0, 0.0, 100.0], [0.0; 3]);
            f.launch(t, 9.81, true, |_, _| 0.0);
        }
        assert_eq!(f.len(), CAPACITY);
        assert!((f.mass_kg() - (CAPACITY + 10) as f64).abs() < 1e-9);
        assert!((f.mass_summed_kg() - f.mass_kg()).abs() < 1e-9);
    }
}
