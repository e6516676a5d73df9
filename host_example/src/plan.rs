//! The plan and its timelines (CASPER's state and resource projections).
//!
//! A [`Plan`] is an ordered list of [`Step`]s (traverse, observe, charge). Projected from the
//! rover's current [`RoverState`] it becomes time-tagged [`Activity`]s and timelines of position,
//! energy (battery with solar input and loads, clamped at capacity), data volume and time; where a
//! timeline breaks a constraint the projection reports a [`Conflict`]. A plan with no conflict is
//! "accepted": its battery never falls below the reserve, its data never exceeds the capacity,
//! it ends before the mission does, and the rover is where each observation needs it.
//!
//! Timelines are projected from the rover's measured state. The battery is integrated in steps
//! of [`ENERGY_STEP_S`] under the solar day curve of [`crate::mission`] and the loads, clamped
//! at capacity. A conflict is a missing traverse, the battery drained below the reserve by a
//! step, the data store overflowing, or a step ending after the mission.

use std::collections::BTreeMap;

use crate::contract::{ObsId, Point2};
use crate::mission::{Candidate, MissionConfig};

/// Two positions closer than this (metres) are the same place.
pub const POSITION_TOLERANCE_M: f64 = 0.05;
/// Time step of the energy timeline, s.
pub const ENERGY_STEP_S: f64 = 30.0;

/// One plan step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// drive in a straight line to `to`
    Traverse {
        /// destination, map frame
        to: Point2,
    },
    /// take observation `id` (the rover must be at its position)
    Observe {
        /// observation
        id: ObsId,
    },
    /// stay put (charging from the solar array) for a while
    Charge {
        /// how long, s
        duration_s: f64,
    },
}

/// The rover's measured (or projected) state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoverState {
    /// mission time, s
    pub time_s: f64,
    /// position, map frame
    pub position: Point2,
    /// battery charge, Wh
    pub energy_wh: f64,
    /// data stored, Mbit
    pub data_mbit: f64,
}

/// A plan step placed in time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Activity {
    /// index into [`Plan::steps`]
    pub step: usize,
    /// the step
    pub kind: Step,
    /// start time, s
    pub start_s: f64,
    /// end time, s
    pub end_s: f64,
    /// battery at the end, Wh
    pub energy_end_wh: f64,
    /// lowest battery during the activity, Wh
    pub energy_min_wh: f64,
    /// data stored at the end, Mbit
    pub data_end_mbit: f64,
}

/// A constraint broken by the projected plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Conflict {
    /// observation `id` at `step` is not where the rover will be (a traverse is missing)
    Position {
        /// step index
        step: usize,
        /// observation
        id: ObsId,
    },
    /// the battery falls below the reserve during `step`
    Energy {
        /// step index
        step: usize,
        /// lowest level, Wh
        level_wh: f64,
    },
    /// the data store overflows at `step`
    Data {
        /// step index
        step: usize,
        /// level, Mbit
        level_mbit: f64,
    },
    /// `step` ends after the mission
    Time {
        /// step index
        step: usize,
        /// its end, s
        end_s: f64,
    },
    /// the plan names an observation the planner does not know
    Unknown {
        /// step index
        step: usize,
        /// observation
        id: ObsId,
    },
}

impl Conflict {
    /// The step the conflict is at.
    pub fn step(&self) -> usize {
        match *self {
            Conflict::Position { step, .. }
            | Conflict::Energy { step, .. }
            | Conflict::Data { step, .. }
            | Conflict::Time { step, .. }
            | Conflict::Unknown { step, .. } => step,
        }
    }
}

/// The timelines of a projected plan.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Projection {
    /// the steps in time
    pub activities: Vec<Activity>,
    /// battery samples (time s, Wh), every [`ENERGY_STEP_S`] at most
    pub energy: Vec<(f64, f64)>,
    /// every constraint the plan breaks, in step order
    pub conflicts: Vec<Conflict>,
    /// the state after the last step
    pub end: Option<RoverState>,
}

impl Projection {
    /// True when the plan breaks nothing.
    pub fn is_accepted(&self) -> bool {
        self.conflicts.is_empty()
    }
}

/// Integrates the battery over `duration_s` from `e0` at `t0` under a constant load, a solar
/// input `solar(t)` and the capacity clamp. Calls `sample(t, e)` at every step end. Returns
/// (energy at the end, lowest energy, time of the lowest energy).
pub fn integrate_energy(
    e0: f64,
    t0: f64,
    duration_s: f64,
    load_w: f64,
    capacity_wh: f64,
    solar: &dyn Fn(f64) -> f64,
    mut sample: impl FnMut(f64, f64),
) -> (f64, f64, f64) {
    let mut e = e0;
    let (mut e_min, mut t_min) = (e0, t0);
    let steps = (duration_s / ENERGY_STEP_S).ceil().max(1.0) as usize;
    let dt = duration_s / steps as f64;
    for k in 0..steps {
        let t = t0 + k as f64 * dt;
        // midpoint rule for the solar input
        let net = solar(t + dt / 2.0) - load_w;
        e = (e + net * dt / 3600.0).min(capacity_wh);
        if e < e_min {
            e_min = e;
            t_min = t + dt;
        }
        sample(t + dt, e);
    }
    (e, e_min, t_min)
}

/// Duration and extra load of a step starting at `at`, or `None` for an unknown observation.
pub fn step_cost(
    step: &Step,
    at: &Point2,
    mission: &MissionConfig,
    candidates: &BTreeMap<ObsId, Candidate>,
) -> Option<(f64, f64)> {
    Some(match *step {
        Step::Traverse { to } => (mission.drive_time_s((to - at).norm()), mission.drive_power_w),
        Step::Observe { id } => {
            let c = candidates.get(&id)?;
            (c.needs.duration_s, c.needs.power_w())
        }
        Step::Charge { duration_s } => (duration_s, 0.0),
    })
}

/// A plan: steps in execution order. The first `frozen` steps are handed to the executive (they
/// end with the committed observation) and are not reordered by repairs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Plan {
    /// the steps
    pub steps: Vec<Step>,
    /// how many leading steps the executive owns
    pub frozen: usize,
}

impl Plan {
    /// Observations in the plan, in order, with their step index.
    pub fn observations(&self) -> impl Iterator<Item = (usize, ObsId)> + '_ {
        self.steps.iter().enumerate().filter_map(|(i, s)| match s {
            Step::Observe { id } => Some((i, *id)),
            _ => None,
        })
    }

    /// Does the plan contain observation `id`?
    pub fn contains(&self, id: ObsId) -> bool {
        self.observations().any(|(_, o)| o == id)
    }

    /// Removes observation `id` (and the traverse right before it, which now leads nowhere).
    /// Returns false when it is not in the plan.
    pub fn remove_observation(&mut self, id: ObsId) -> bool {
        let Some(i) = self.steps.iter().position(|s| *s == Step::Observe { id }) else {
            return false;
        };
        self.steps.remove(i);
        if i < self.frozen {
            self.frozen -= 1;
        }
        if i > 0 && matches!(self.steps[i - 1], Step::Traverse { .. }) {
            self.steps.remove(i - 1);
            if i - 1 < self.frozen {
                self.frozen -= 1;
            }
        }
        true
    }

    /// Projects the plan from `state`: activities, the energy timeline and every conflict.
    /// `solar` is the predicted solar input at mission time t.
    pub fn project(
        &self,
        state: &RoverState,
        mission: &MissionConfig,
        candidates: &BTreeMap<ObsId, Candidate>,
        solar: &dyn Fn(f64) -> f64,
    ) -> Projection {
        let mut out = Projection { energy: vec![(state.time_s, state.energy_wh)], ..Projection::default() };
        let mut s = *state;
        let reserve = mission.reserve_wh();
        let mut energy_conflict_reported = false;
        for (i, step) in self.steps.iter().enumerate() {
            if let Step::Observe { id } = step {
                match candidates.get(id) {
                    None => {
                        out.conflicts.push(Conflict::Unknown { step: i, id: *id });
                        continue;
                    }
                    Some(c) if (c.position() - s.position).norm() > POSITION_TOLERANCE_M => {
                        out.conflicts.push(Conflict::Position { step: i, id: *id });
                        // project on as if the rover were there, so later conflicts still show
                        s.position = c.position();
                    }
                    Some(_) => {}
                }
            }
            let Some((duration, extra)) = step_cost(step, &s.position, mission, candidates) else { continue };
            let start = s.time_s;
            let e_start = s.energy_wh;
            let energy = &mut out.energy;
            let (e_end, e_min, _) = integrate_energy(
                s.energy_wh,
                start,
                duration,
                mission.idle_power_w + extra,
                mission.battery_wh,
                solar,
                |t, e| energy.push((t, e)),
            );
            s.time_s = start + duration;
            s.energy_wh = e_end;
            match step {
                Step::Traverse { to } => s.position = *to,
                Step::Observe { id } => s.data_mbit += candidates.get(id).map_or(0.0, |c| c.needs.data_mbit),
                Step::Charge { .. } => {}
            }
            out.activities.push(Activity {
                step: i,
                kind: *step,
                start_s: start,
                end_s: s.time_s,
                energy_end_wh: e_end,
                energy_min_wh: e_min,
                data_end_mbit: s.data_mbit,
            });
            // a step that drains the battery below the reserve (a charge that starts below it and
            // only gains is fine; only the first energy conflict is reported, later ones follow)
            if e_min < reserve - 1e-9 && e_min < e_start - 1e-9 && !energy_conflict_reported {
                out.conflicts.push(Conflict::Energy { step: i, level_wh: e_min });
                energy_conflict_reported = true;
            }
            if s.data_mbit > mission.data_capacity_mbit + 1e-9 {
                out.conflicts.push(Conflict::Data { step: i, level_mbit: s.data_mbit });
            }
            if s.time_s > mission.duration_s + 1e-9 {
                out.conflicts.push(Conflict::Time { step: i, end_s: s.time_s });
            }
        }
        out.end = Some(s);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contract::ObservationSpec;
    use crate::mission::ObsNeeds;

    pub(crate) fn candidate(id: ObsId, x: f64, y: f64, needs: ObsNeeds) -> Candidate {
        Candidate {
            spec: ObservationSpec { id, instrument: 0, position: Point2::new(x, y), azimuth_deg: 0.0, cost: 1.0 },
            instrument: "navcam".into(),
            needs,
            science_priority: 0.5,
        }
    }

    fn needs(duration_s: f64, energy_wh: f64, data_mbit: f64) -> ObsNeeds {
        ObsNeeds { duration_s, energy_wh, data_mbit }
    }

    fn start(m: &MissionConfig) -> RoverState {
        RoverState { time_s: 0.0, position: m.start(), energy_wh: m.battery_wh * m.initial_charge, data_mbit: 0.0 }
    }

    #[test]
    fn energy_integration_matches_a_constant_balance_and_clamps() {
        let (e, lo, _) = integrate_energy(100.0, 0.0, 3600.0, 50.0, 400.0, &|_| 20.0, |_, _| {});
        assert!((e - 70.0).abs() < 1e-9 && (lo - 70.0).abs() < 1e-9);
        let (e, lo, _) = integrate_energy(390.0, 0.0, 3600.0, 0.0, 400.0, &|_| 100.0, |_, _| {});
        assert_eq!(e, 400.0);
        assert_eq!(lo, 390.0);
    }

    #[test]
    fn conflicts_are_detected() {
        let m = MissionConfig { duration_s: 1000.0, data_capacity_mbit: 100.0, ..MissionConfig::default() };
        let mut cands = BTreeMap::new();
        cands.insert(1, candidate(1, 5.0, 0.0, needs(100.0, 1.0, 60.0)));
        cands.insert(2, candidate(2, 5.0, 0.0, needs(100.0, 1.0, 60.0)));
        cands.insert(3, candidate(3, 0.0, 0.0, needs(2000.0, 1.0, 0.0)));
        let solar = |t| m.solar_w(t);
        // missing traverse
        let plan = Plan { steps: vec![Step::Observe { id: 1 }], frozen: 0 };
        let p = plan.project(&start(&m), &m, &cands, &solar);
        assert_eq!(p.conflicts, vec![Conflict::Position { step: 0, id: 1 }]);
        // with the traverse: accepted
        let plan =
            Plan { steps: vec![Step::Traverse { to: Point2::new(5.0, 0.0) }, Step::Observe { id: 1 }], frozen: 0 };
        assert!(plan.project(&start(&m), &m, &cands, &solar).is_accepted());
        // data overflow on the second observation
        let mut plan2 = plan.clone();
        plan2.steps.push(Step::Observe { id: 2 });
        let p = plan2.project(&start(&m), &m, &cands, &solar);
        assert!(matches!(p.conflicts.as_slice(), [Conflict::Data { step: 2, .. }]));
        // too long
        let plan3 = Plan { steps: vec![Step::Observe { id: 3 }], frozen: 0 };
        let p = plan3.project(&start(&m), &m, &cands, &solar);
        assert!(matches!(p.conflicts.as_slice(), [Conflict::Time { step: 0, .. }]));
        // energy: a hungry observation in the dark
        cands.insert(4, candidate(4, 0.0, 0.0, needs(600.0, 200.0, 0.0)));
        let plan4 = Plan { steps: vec![Step::Observe { id: 4 }], frozen: 0 };
        let p = plan4.project(&start(&m), &m, &cands, &|_| 0.0);
        assert!(matches!(p.conflicts.as_slice(), [Conflict::Energy { step: 0, .. }]));
        // unknown observation
        let plan5 = Plan { steps: vec![Step::Observe { id: 99 }], frozen: 0 };
        assert_eq!(
            plan5.project(&start(&m), &m, &cands, &solar).conflicts,
            vec![Conflict::Unknown { step: 0, id: 99 }]
        );
    }

    #[test]
    fn removing_an_observation_takes_its_traverse() {
        let mut plan = Plan {
            steps: vec![
                Step::Traverse { to: Point2::new(1.0, 0.0) },
                Step::Observe { id: 1 },
                Step::Traverse { to: Point2::new(2.0, 0.0) },
                Step::Observe { id: 2 },
            ],
            frozen: 2,
        };
        assert!(plan.remove_observation(2));
        assert_eq!(plan.steps.len(), 2);
        assert_eq!(plan.frozen, 2);
        assert!(plan.remove_observation(1));
        assert!(plan.steps.is_empty());
        assert_eq!(plan.frozen, 0);
        assert!(!plan.remove_observation(1));
    }
}
