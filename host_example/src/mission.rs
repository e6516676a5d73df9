//! Mission resources: battery, solar input over the day, data volume, drive and idle power, and
//! the resource needs of each candidate observation.
//!
//! The nominal solar input is a sinusoidal day, P = peak sin(pi (t - sunrise) / daylight) during
//! daylight and 0 at night; the planner scales it by what it learns from the measured battery.

use crate::contract::{ObsId, ObservationSpec, Point2};

/// Mission parameters (the scenario's optional `[mission]` table, plus host-only knobs).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MissionConfig {
    /// battery capacity, Wh
    pub battery_wh: f64,
    /// state of charge at the start, fraction of capacity
    pub initial_charge: f64,
    /// an accepted plan keeps the battery at or above this fraction of capacity
    pub reserve_fraction: f64,
    /// solar array output at local noon, W
    pub solar_peak_w: f64,
    /// length of a day, s (sunrise at a quarter, sunset at three quarters of it)
    pub day_length_s: f64,
    /// local time of day at mission start, s after midnight
    pub start_time_of_day_s: f64,
    /// on-board data storage available for the mission, Mbit
    pub data_capacity_mbit: f64,
    /// drive speed, m/s
    pub drive_speed_mps: f64,
    /// extra power while driving, W
    pub drive_power_w: f64,
    /// power drawn at all times (avionics, heaters), W
    pub idle_power_w: f64,
    /// start position x, m
    pub start_x: f64,
    /// start position y, m
    pub start_y: f64,
    /// mission length, s
    pub duration_s: f64,
}

impl Default for MissionConfig {
    fn default() -> Self {
        Self {
            battery_wh: 400.0,
            initial_charge: 0.35,
            reserve_fraction: 0.2,
            solar_peak_w: 100.0,
            day_length_s: 86_400.0,
            start_time_of_day_s: 10.0 * 3600.0,
            data_capacity_mbit: 2500.0,
            drive_speed_mps: 0.05,
            drive_power_w: 90.0,
            idle_power_w: 25.0,
            start_x: 0.0,
            start_y: 0.0,
            duration_s: 4.0 * 3600.0,
        }
    }
}

impl MissionConfig {
    /// The start position.
    pub fn start(&self) -> Point2 {
        Point2::new(self.start_x, self.start_y)
    }
    /// The battery reserve an accepted plan respects, Wh.
    pub fn reserve_wh(&self) -> f64 {
        self.reserve_fraction * self.battery_wh
    }
    /// Nominal solar power at mission time `t` seconds: a sinusoidal day curve, zero at night.
    pub fn solar_w(&self, t: f64) -> f64 {
        let tod = (self.start_time_of_day_s + t).rem_euclid(self.day_length_s);
        let phase = (tod - self.day_length_s / 4.0) / (self.day_length_s / 2.0);
        if (0.0..=1.0).contains(&phase) { self.solar_peak_w * (std::f64::consts::PI * phase).sin() } else { 0.0 }
    }
    /// Drive time over `distance` metres, s.
    pub fn drive_time_s(&self, distance: f64) -> f64 {
        distance / self.drive_speed_mps
    }
}

/// What an observation needs besides being at its position.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObsNeeds {
    /// time to take it, s
    pub duration_s: f64,
    /// energy on top of the idle load, Wh
    pub energy_wh: f64,
    /// data produced, Mbit
    pub data_mbit: f64,
}

impl ObsNeeds {
    /// Extra power while observing, W.
    pub fn power_w(&self) -> f64 {
        if self.duration_s > 0.0 { self.energy_wh * 3600.0 / self.duration_s } else { 0.0 }
    }
}

/// A candidate observation of the mission: the engine's spec plus host-side data.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// what the ranker is told
    pub spec: ObservationSpec,
    /// instrument name (for reports)
    pub instrument: String,
    /// resources needed
    pub needs: ObsNeeds,
    /// the scientists' priority of this observation in [0, 1] (used by the priority baseline)
    pub science_priority: f64,
}

impl Candidate {
    /// Observation id.
    pub fn id(&self) -> ObsId {
        self.spec.id
    }
    /// Where the rover must stand.
    pub fn position(&self) -> Point2 {
        self.spec.position
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solar_curve_peaks_at_noon_and_is_dark_at_night() {
        let m = MissionConfig { start_time_of_day_s: 0.0, ..MissionConfig::default() };
        assert!((m.solar_w(12.0 * 3600.0) - m.solar_peak_w).abs() < 1e-9);
        assert_eq!(m.solar_w(3.0 * 3600.0), 0.0);
        assert_eq!(m.solar_w(21.0 * 3600.0), 0.0);
        assert!(m.solar_w(9.0 * 3600.0) > 0.0 && m.solar_w(9.0 * 3600.0) < m.solar_peak_w);
        assert!((m.solar_w(9.0 * 3600.0) - m.solar_w(15.0 * 3600.0)).abs() < 1e-9);
    }
}
