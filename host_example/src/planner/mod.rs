//! A CASPER-like continuous planner driven by a [`CoverageRanker`] (paper section III, Fig. 2).
//!
//! Each planning cycle first processes updates (the rover's measured state replaces the
//! projection's start; a solar input below the prediction lowers the predicted curve), then
//! iterates: project the plan; if it has conflicts, repair the first one, else improve the plan.
//!
//! * Improve: schedule the requested observation the ranker ranks highest (`Schedule`), appended
//!   without a traverse, which raises a position conflict.
//! * Repair a position conflict: add traverses, re-ordering the uncommitted observations by a
//!   travelling-salesman heuristic (nearest neighbour + 2-opt); inside the executive's committed
//!   prefix, insert the missing traverse only.
//! * Repair an energy conflict: add a charge activity before it when the sun can refill the
//!   deficit, else shed an observation.
//! * Repair a time or data conflict: shed the pending observation the ranker ranks lowest
//!   (`Unschedule`), or, when only a committed one can fix it, `Rescind` it (Fig. 3).
//!
//! Observations shed in a cycle are not re-added in the same cycle (the probabilistic pick of the
//! paper serves the same end: not getting stuck on an observation that cannot fit); after
//! [`MAX_FAILED_ADDS`] improve attempts in a row that a repair undid, the cycle stops improving.
//! The baseline [`Strategy`]s use the same loop with other choice rules, so comparisons differ
//! only in which observation is added or shed.
//!
//! * **Energy repair.** A charge goes before the draining step when the predicted sun can refill
//!   the deficit within [`MAX_CHARGE_S`]; otherwise an observation at or before the step (or the
//!   one the draining traverse leads to) is shed. Shedding is an `Unschedule` of the pending
//!   candidate the pick rule chooses from the ranking (`pick`); only when nothing uncommitted can
//!   fix the conflict is a committed one rescinded.
//! * **Commit point.** The next observation is committed when the executive is handed the first
//!   step leading to it (its traverse); the executive owns the steps up to it (the "frozen"
//!   prefix), which repairs do not re-order.
//! * **Process updates.** The planner learns a solar scale from the measured battery against its
//!   own prediction and assumes the shortfall relaxes back to the nominal curve with the time
//!   constant [`SOLAR_MEMORY_S`].

//!
//! * `mod.rs`: the planner's state, its book of observation states and the Fig. 2 loop;
//! * `repair`: the conflict repairs (traverses, charges, shedding, rescinding);
//! * `pick`: the strategies and pick rules that choose what to add or shed.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::contract::{Event, ObsId, ObsState};
use crate::mission::{Candidate, MissionConfig};
use crate::plan::{Plan, Projection, RoverState, Step};
use crate::ranker::{CoverageRanker, RankerError};

mod pick;
mod repair;
#[cfg(test)]
mod tests;

pub use pick::{PickRule, Strategy};

/// How long a measured solar shortfall is assumed to persist, s.
pub const SOLAR_MEMORY_S: f64 = 3600.0;
/// Longest charge activity the repair adds, s (the planner re-plans after each activity anyway).
pub const MAX_CHARGE_S: f64 = 1200.0;
/// Improve attempts in a row whose observation was shed again before the plan was accepted,
/// after which the cycle stops improving.
pub const MAX_FAILED_ADDS: usize = 8;

/// Planner knobs.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerConfig {
    /// choice rule
    pub strategy: Strategy,
    /// top or probabilistic pick (coverage strategy)
    pub pick: PickRule,
    /// seed of the planner's own random choices
    pub seed: u64,
    /// repair/improve iterations per cycle
    pub max_iterations: usize,
    /// learn the solar input from measurements (process updates on resource timelines)
    pub adapt_solar: bool,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self { strategy: Strategy::Coverage, pick: PickRule::Top, seed: 1, max_iterations: 400, adapt_solar: true }
    }
}

/// Counters of what the planner did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct PlannerStats {
    /// events sent to the ranker
    pub events_sent: u64,
    /// events the ranker refused
    pub events_refused: u64,
    /// planning cycles run
    pub cycles: u64,
    /// repair/improve iterations
    pub iterations: u64,
    /// observations scheduled (improve)
    pub scheduled: u64,
    /// observations shed (repair)
    pub shed: u64,
    /// committed observations rescinded
    pub rescinded: u64,
    /// observations executed
    pub executed: u64,
    /// traverse repairs (TSP re-orderings and inserted traverses)
    pub traverse_repairs: u64,
    /// charge activities added
    pub charges_added: u64,
    /// event -> ranking latencies, microseconds
    #[serde(skip)]
    pub latencies_us: Vec<f64>,
}

/// Errors of the planner: only the ranker can fail it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlannerError {
    /// The ranker refused an event the planner's bookkeeping says is valid, or the transport
    /// failed.
    #[error("the ranker failed on {event}: {source}")]
    Ranker {
        /// the event, abbreviated
        event: String,
        /// why
        source: RankerError,
    },
}

/// The continuous planner.
#[derive(Debug)]
pub struct Planner {
    mission: MissionConfig,
    config: PlannerConfig,
    candidates: BTreeMap<ObsId, Candidate>,
    states: BTreeMap<ObsId, ObsState>,
    plan: Plan,
    state: RoverState,
    rng: ChaCha8Rng,
    tabu: BTreeSet<ObsId>,
    last_added: Option<ObsId>,
    failed_adds: usize,
    solar_scale: f64,
    last_prediction: Option<(RoverState, f64)>,
    stats: PlannerStats,
    history: Vec<(ObsId, Option<ObsState>)>,
}

fn short(e: &Event) -> String {
    match e {
        Event::TerrainPatch(p) => format!("TerrainPatch({:?})", p.window),
        Event::PriorityPatch(p) => format!("PriorityPatch({:?})", p.window),
        Event::Add(s) => format!("Add({})", s.id),
        other => format!("{other:?}"),
    }
}

impl Planner {
    /// A planner for `candidates` under `mission`.
    pub fn new(mission: MissionConfig, candidates: Vec<Candidate>, config: PlannerConfig) -> Self {
        let state = RoverState {
            time_s: 0.0,
            position: mission.start(),
            energy_wh: mission.battery_wh * mission.initial_charge,
            data_mbit: 0.0,
        };
        let rng = ChaCha8Rng::seed_from_u64(config.seed);
        Self {
            candidates: candidates.into_iter().map(|c| (c.id(), c)).collect(),
            states: BTreeMap::new(),
            plan: Plan::default(),
            state,
            rng,
            tabu: BTreeSet::new(),
            last_added: None,
            failed_adds: 0,
            solar_scale: 1.0,
            last_prediction: None,
            stats: PlannerStats::default(),
            history: Vec::new(),
            mission,
            config,
        }
    }

    /// The mission.
    pub fn mission(&self) -> &MissionConfig {
        &self.mission
    }

    /// The candidates by id.
    pub fn candidates(&self) -> &BTreeMap<ObsId, Candidate> {
        &self.candidates
    }

    /// The planner's book of observation states (as acknowledged by the ranker).
    pub fn states(&self) -> &BTreeMap<ObsId, ObsState> {
        &self.states
    }

    /// The current plan.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// Every acknowledged state change in order (`None`: withdrawn).
    pub fn history(&self) -> &[(ObsId, Option<ObsState>)] {
        &self.history
    }

    /// What the planner did so far.
    pub fn stats(&self) -> &PlannerStats {
        &self.stats
    }

    /// The predicted solar input at mission time t: the nominal curve times the learnt scale,
    /// which relaxes back to 1 with the time constant [`SOLAR_MEMORY_S`] (a dust episode is
    /// assumed to persist for about that long).
    pub fn predicted_solar_w(&self, t: f64) -> f64 {
        let ahead = (t - self.state.time_s).max(0.0);
        let scale = 1.0 - (1.0 - self.solar_scale) * (-ahead / SOLAR_MEMORY_S).exp();
        self.mission.solar_w(t) * scale
    }

    /// The learnt solar scale (1 = as predicted).
    pub fn solar_scale(&self) -> f64 {
        self.solar_scale
    }

    /// Projects the current plan from the latest rover state.
    pub fn project(&self) -> Projection {
        let solar = |t: f64| self.predicted_solar_w(t);
        self.plan.project(&self.state, &self.mission, &self.candidates, &solar)
    }

    /// Sends one event, timing the round trip; on success updates the book.
    pub fn send(&mut self, ranker: &mut dyn CoverageRanker, event: Event) -> Result<(), PlannerError> {
        let t0 = Instant::now();
        let r = ranker.send(&event);
        self.stats.latencies_us.push(t0.elapsed().as_secs_f64() * 1e6);
        self.stats.events_sent += 1;
        if let Err(source) = r {
            self.stats.events_refused += 1;
            return Err(PlannerError::Ranker { event: short(&event), source });
        }
        let change = match event {
            Event::Add(spec) => Some((spec.id, Some(ObsState::Requested))),
            Event::Schedule(id) => Some((id, Some(ObsState::Pending))),
            Event::Unschedule(id) | Event::Rescind(id) => Some((id, Some(ObsState::Requested))),
            Event::Commit(id) => Some((id, Some(ObsState::Committed))),
            Event::Execute(id) => Some((id, Some(ObsState::Executed))),
            Event::Withdraw(id) => Some((id, None)),
            Event::TerrainPatch(_) | Event::PriorityPatch(_) => None,
        };
        if let Some((id, st)) = change {
            match st {
                Some(st) => self.states.insert(id, st),
                None => self.states.remove(&id),
            };
            self.history.push((id, st));
        }
        Ok(())
    }

    /// Tells the ranker about every candidate (`Add`, state requested).
    pub fn register(&mut self, ranker: &mut dyn CoverageRanker) -> Result<(), PlannerError> {
        let specs: Vec<_> = self.candidates.values().map(|c| c.spec.clone()).collect();
        for s in specs {
            self.send(ranker, Event::Add(s))?;
        }
        Ok(())
    }

    /// Process updates: the rover's measured state. When solar adaptation is on, the measured
    /// battery is compared with what the plan predicted for this moment and the predicted solar
    /// curve is scaled accordingly.
    pub fn update_state(&mut self, measured: RoverState) {
        if self.config.adapt_solar
            && let Some((prev, predicted_e)) = self.last_prediction.take()
        {
            let dt = measured.time_s - prev.time_s;
            let nominal: f64 = self.mission.solar_w(prev.time_s + dt / 2.0) * self.solar_scale;
            if dt > 60.0 && nominal > 5.0 && measured.energy_wh < self.mission.battery_wh - 1.0 {
                // predicted_e assumed the current scale; the shortfall is solar the array did not give
                let shortfall_w = (predicted_e - measured.energy_wh) * 3600.0 / dt;
                let observed = (nominal - shortfall_w).max(0.0);
                let ratio = (observed / (nominal / self.solar_scale)).clamp(0.2, 1.2);
                self.solar_scale = 0.5 * self.solar_scale + 0.5 * ratio;
            }
        }
        self.state = measured;
    }

    /// One planning cycle (Fig. 2): repair conflicts or improve until the plan is conflict-free
    /// and nothing more fits, or the iteration budget is spent. Always ends with an accepted plan
    /// (shedding as needed).
    pub fn plan_cycle(&mut self, ranker: &mut dyn CoverageRanker) -> Result<(), PlannerError> {
        self.stats.cycles += 1;
        self.tabu.clear();
        self.last_added = None;
        self.failed_adds = 0;
        // charges are re-derived every cycle
        let frozen = self.plan.frozen;
        let mut k = 0;
        self.plan.steps.retain(|s| {
            k += 1;
            k <= frozen || !matches!(s, Step::Charge { .. })
        });
        let mut i = 0;
        while i < self.config.max_iterations {
            i += 1;
            self.stats.iterations += 1;
            let p = self.project();
            if let Some(c) = p.conflicts.first().copied() {
                self.repair(ranker, c, &p, true)?;
            } else {
                // the last addition survived repair: the plan is better
                if self.last_added.take().is_some() {
                    self.failed_adds = 0;
                }
                if self.failed_adds >= MAX_FAILED_ADDS || !self.improve(ranker)? {
                    break;
                }
            }
        }
        // budget spent: shed until accepted
        for _ in 0..10_000 {
            let p = self.project();
            let Some(c) = p.conflicts.first().copied() else { break };
            self.repair(ranker, c, &p, false)?;
        }
        let p = self.project();
        self.last_prediction = p.activities.first().map(|a| (self.state, a.energy_end_wh));
        Ok(())
    }

    /// Hands the next step to the executive. Before the traverse towards the next observation
    /// starts, that observation is committed (`Commit`, Fig. 3: "as it nears time for execution").
    pub fn next_step(&mut self, ranker: &mut dyn CoverageRanker) -> Result<Option<Step>, PlannerError> {
        if self.plan.steps.is_empty() {
            return Ok(None);
        }
        if self.plan.frozen == 0 {
            let first_obs = self.plan.observations().next();
            match first_obs {
                Some((i, id)) => {
                    self.send(ranker, Event::Commit(id))?;
                    self.plan.frozen = i + 1;
                }
                None => self.plan.frozen = self.plan.steps.len(),
            }
        }
        self.plan.frozen -= 1;
        Ok(Some(self.plan.steps.remove(0)))
    }

    /// The executive took observation `id`.
    pub fn observation_executed(&mut self, ranker: &mut dyn CoverageRanker, id: ObsId) -> Result<(), PlannerError> {
        self.send(ranker, Event::Execute(id))?;
        self.stats.executed += 1;
        Ok(())
    }

    /// The executive could not take observation `id` (aborted): it goes back to requested.
    pub fn observation_failed(&mut self, ranker: &mut dyn CoverageRanker, id: ObsId) -> Result<(), PlannerError> {
        self.send(ranker, Event::Rescind(id))?;
        self.stats.rescinded += 1;
        Ok(())
    }

    /// End of mission: pending observations are unscheduled and committed ones rescinded, so
    /// every observation ends executed or requested.
    pub fn close(&mut self, ranker: &mut dyn CoverageRanker) -> Result<(), PlannerError> {
        let open: Vec<(ObsId, ObsState)> = self
            .states
            .iter()
            .filter(|(_, s)| matches!(s, ObsState::Pending | ObsState::Committed))
            .map(|(i, s)| (*i, *s))
            .collect();
        for (id, s) in open {
            let e = if s == ObsState::Pending { Event::Unschedule(id) } else { Event::Rescind(id) };
            self.send(ranker, e)?;
        }
        self.plan = Plan::default();
        Ok(())
    }
}
