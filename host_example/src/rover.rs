//! A simulated rover (the executive): drives, spends energy, takes observations, and reports what
//! it saw. Its world differs from the planner's: the true terrain has rocks the a priori map
//! lacks, the sun may give less than predicted (dust), observations may overrun and drives slip.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::contract::{Grid, GridPatch, Point2};
use crate::mission::{Candidate, MissionConfig};
use crate::plan::{ENERGY_STEP_S, RoverState};

/// Ways the world differs from the plan's model.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Surprises {
    /// (from s, to s, factor): the solar input is `factor` times the prediction in that interval
    pub dust: Option<(f64, f64, f64)>,
    /// probability that an observation overruns
    pub overrun_probability: f64,
    /// duration and energy factor of an overrun
    pub overrun_factor: f64,
    /// drive time is multiplied by a factor drawn in [1, 1 + slip]
    pub slip: f64,
    /// seed of the surprises
    pub seed: u64,
}

impl Default for Surprises {
    fn default() -> Self {
        Self { dust: Some((3600.0, 9000.0, 0.35)), overrun_probability: 0.2, overrun_factor: 1.5, slip: 0.1, seed: 7 }
    }
}

impl Surprises {
    /// A world exactly as predicted.
    pub fn none() -> Self {
        Self { dust: None, overrun_probability: 0.0, overrun_factor: 1.0, slip: 0.0, seed: 0 }
    }
}

/// How an activity ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Outcome {
    /// as planned (perhaps late)
    Completed,
    /// stopped: the battery reached the rover's hard floor
    AbortedLowBattery,
    /// stopped: the mission ended
    AbortedMissionEnd,
}

/// The simulated rover.
#[derive(Debug)]
pub struct SimRover {
    truth: Grid<f32>,
    mission: MissionConfig,
    surprises: Surprises,
    rng: ChaCha8Rng,
    state: RoverState,
    /// every position the rover passed through
    pub path: Vec<Point2>,
    /// measured battery (t, Wh)
    pub energy_log: Vec<(f64, f64)>,
    /// measured data (t, Mbit)
    pub data_log: Vec<(f64, f64)>,
    /// lowest battery seen, Wh
    pub min_energy_wh: f64,
    /// metres driven
    pub distance_m: f64,
}

impl SimRover {
    /// A rover at the mission's start on `truth`.
    pub fn new(truth: Grid<f32>, mission: MissionConfig, surprises: Surprises) -> Self {
        let state = RoverState {
            time_s: 0.0,
            position: mission.start(),
            energy_wh: mission.battery_wh * mission.initial_charge,
            data_mbit: 0.0,
        };
        Self {
            truth,
            rng: ChaCha8Rng::seed_from_u64(surprises.seed),
            path: vec![state.position],
            energy_log: vec![(0.0, state.energy_wh)],
            data_log: vec![(0.0, 0.0)],
            min_energy_wh: state.energy_wh,
            distance_m: 0.0,
            state,
            mission,
            surprises,
        }
    }

    /// What the rover measures now.
    pub fn state(&self) -> RoverState {
        self.state
    }

    /// The battery level below which the rover stops any activity, Wh (5 % of capacity).
    pub fn hard_floor_wh(&self) -> f64 {
        0.05 * self.mission.battery_wh
    }

    /// The solar input the array really gives at mission time t.
    pub fn actual_solar_w(&self, t: f64) -> f64 {
        let f = match self.surprises.dust {
            Some((a, b, f)) if t >= a && t < b => f,
            _ => 1.0,
        };
        self.mission.solar_w(t) * f
    }

    /// Runs an activity of `duration` s with `extra_w` load, moving from `from` to `to` linearly.
    fn run(&mut self, duration: f64, extra_w: f64, motion: Option<(Point2, Point2)>) -> (Outcome, f64) {
        let steps = (duration / ENERGY_STEP_S).ceil().max(1.0) as usize;
        let dt = duration / steps as f64;
        let load = self.mission.idle_power_w + extra_w;
        for k in 0..steps {
            if self.state.time_s + dt > self.mission.duration_s + 1e-9 {
                return (Outcome::AbortedMissionEnd, k as f64 / steps as f64);
            }
            let net = self.actual_solar_w(self.state.time_s + dt / 2.0) - load;
            let e = (self.state.energy_wh + net * dt / 3600.0).min(self.mission.battery_wh);
            if e < self.hard_floor_wh() {
                return (Outcome::AbortedLowBattery, k as f64 / steps as f64);
            }
            self.state.energy_wh = e;
            self.state.time_s += dt;
            self.min_energy_wh = self.min_energy_wh.min(e);
            if let Some((a, b)) = motion {
                let p = a + (b - a) * ((k + 1) as f64 / steps as f64);
                self.distance_m += (p - self.state.position).norm();
                self.state.position = p;
                self.path.push(p);
            }
            self.energy_log.push((self.state.time_s, e));
        }
        (Outcome::Completed, 1.0)
    }

    /// Drives to `to` (slipping a little).
    pub fn drive(&mut self, to: Point2) -> Outcome {
        let from = self.state.position;
        let slip = 1.0 + self.rng.random_range(0.0..=self.surprises.slip.max(0.0));
        let t = self.mission.drive_time_s((to - from).norm()) * slip;
        self.run(t, self.mission.drive_power_w, Some((from, to))).0
    }

    /// Stays put for `duration` s (charging when the sun allows).
    pub fn charge(&mut self, duration: f64) -> Outcome {
        self.run(duration, 0.0, None).0
    }

    /// Takes observation `c` (perhaps overrunning). Data is stored only when it completes.
    pub fn observe(&mut self, c: &Candidate) -> Outcome {
        let f = if self.rng.random::<f64>() < self.surprises.overrun_probability {
            self.surprises.overrun_factor
        } else {
            1.0
        };
        let out = self.run(c.needs.duration_s * f, c.needs.power_w(), None).0;
        if out == Outcome::Completed {
            self.state.data_mbit += c.needs.data_mbit;
            self.data_log.push((self.state.time_s, self.state.data_mbit));
        }
        out
    }

    /// What the rover learnt about the terrain at `at`: the true elevations of the cells within
    /// `radius` metres, as a patch over `known` (cells of the window beyond the radius keep their
    /// known values). `None` when no cell is in range.
    pub fn terrain_patch(&self, known: &Grid<f32>, at: &Point2, radius: f64) -> Option<GridPatch<f32>> {
        let g = known.geometry();
        let w = g.window_within(at, radius)?;
        let mut values = Vec::with_capacity(w.len());
        for r in w.row0..w.row_end() {
            for c in w.col0..w.col_end() {
                let inside = (g.cell_center(r, c) - at).norm() <= radius;
                values.push(if inside { self.truth.at(r, c) } else { known.at(r, c) });
            }
        }
        Some(GridPatch { window: w, values })
    }
}
