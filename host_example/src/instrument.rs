//! Host-side instrument models: what the planner and the simulated rover need to know about an
//! instrument (range, field of view, mast height) and the quality profile the ranker scores with.

use covrank_component::engine::instrument::InstrumentError;
use covrank_component::engine::{Instrument, InstrumentSpec};

use crate::contract::Real;

/// An instrument: mast height, field of view and the paper's quality profile of distance d
/// (0 for d <= r0, 1 at r0 falling linearly to q1 at r1, then q_spread at r1 falling to 0 at r2).
#[derive(Debug, Clone, PartialEq)]
pub struct InstrumentModel {
    /// name the engine knows it by ("navcam", "pancam", "mini_tes")
    pub name: String,
    /// eye height above the terrain, metres
    pub mast_height: Real,
    /// azimuth width of the field of view, degrees (360 = panorama)
    pub fov_deg: Real,
    /// rover body radius: no coverage within
    pub r0: Real,
    /// end of the primary range
    pub r1: Real,
    /// quality at r1
    pub q1: Real,
    /// end of the "spreading out" band
    pub r2: Real,
    /// quality just beyond r1
    pub q_spread: Real,
}

impl InstrumentModel {
    /// Coverage quality at distance `d` metres (before visibility, FOV and priority).
    pub fn quality(&self, d: Real) -> Real {
        if d <= self.r0 || d > self.r2 {
            0.0
        } else if d <= self.r1 {
            1.0 + (self.q1 - 1.0) * (d - self.r0) / (self.r1 - self.r0).max(1e-9)
        } else {
            self.q_spread * (1.0 - (d - self.r1) / (self.r2 - self.r1).max(1e-9))
        }
    }

    /// The engine's instrument with the same geometry and profile.
    pub fn to_engine(&self) -> Result<Instrument, InstrumentError> {
        InstrumentSpec {
            name: self.name.clone(),
            mast_height: self.mast_height,
            target_height: 0.0,
            fov_deg: self.fov_deg,
            min_elevation_deg: None,
            max_elevation_deg: None,
            r0: Some(self.r0),
            r1: Some(self.r1),
            q1: Some(self.q1),
            r2: Some(self.r2),
            q_spread: Some(self.q_spread),
            knots: None,
        }
        .build()
    }

    /// A MER-like Navcam panorama (360 deg mosaic from the mast).
    pub fn navcam_panorama() -> Self {
        Self {
            name: "navcam".into(),
            mast_height: 1.5,
            fov_deg: 360.0,
            r0: 0.6,
            r1: 6.0,
            q1: 0.5,
            r2: 9.0,
            q_spread: 0.2,
        }
    }

    /// A MER-like Pancam pointing (16 deg, long range).
    pub fn pancam() -> Self {
        Self {
            name: "pancam".into(),
            mast_height: 1.5,
            fov_deg: 16.0,
            r0: 0.6,
            r1: 15.0,
            q1: 0.6,
            r2: 20.0,
            q_spread: 0.3,
        }
    }

    /// A Mini-TES pointing (20 deg, medium range).
    pub fn mini_tes() -> Self {
        Self {
            name: "mini_tes".into(),
            mast_height: 1.5,
            fov_deg: 20.0,
            r0: 0.6,
            r1: 10.0,
            q1: 0.5,
            r2: 14.0,
            q_spread: 0.2,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quality_profile_follows_the_paper() {
        let n = InstrumentModel::navcam_panorama();
        assert_eq!(n.quality(0.5), 0.0);
        assert!((n.quality(0.6 + 1e-9) - 1.0).abs() < 1e-6);
        assert!((n.quality(6.0) - 0.5).abs() < 1e-9);
        assert!((n.quality(6.0 + 1e-9) - 0.2).abs() < 1e-6);
        assert!((n.quality(7.5) - 0.1).abs() < 1e-9);
        assert_eq!(n.quality(9.5), 0.0);
    }

    #[test]
    fn engine_instruments_have_the_same_profile() {
        for m in [InstrumentModel::navcam_panorama(), InstrumentModel::pancam(), InstrumentModel::mini_tes()] {
            let e = m.to_engine().expect("valid instrument");
            for k in 0..200 {
                let d = k as f64 * 0.1 + 0.05;
                assert!((e.profile.quality(d) - m.quality(d)).abs() < 1e-9, "{} at {d}", m.name);
            }
            assert_eq!(e.fov.width_deg, m.fov_deg);
        }
    }
}
