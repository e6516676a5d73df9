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
//! paper serves the same end: not getting stuck on an observation that cannot fit). The baseline
//! [`Strategy`]s use the same loop with other choice rules, so comparisons differ only in which
//! observation is added or shed.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::contract::{Event, ObsId, ObsState, Point2};
use crate::mission::{Candidate, MissionConfig};
use crate::plan::{Conflict, POSITION_TOLERANCE_M, Plan, Projection, RoverState, Step};
use crate::ranker::{CoverageRanker, RankerError};
use crate::tsp;

/// How long a measured solar shortfall is assumed to persist, s.
pub const SOLAR_MEMORY_S: f64 = 3600.0;
/// Longest charge activity the repair adds, s (the planner re-plans after each activity anyway).
pub const MAX_CHARGE_S: f64 = 1200.0;
/// Improve attempts in a row whose observation was shed again before the plan was accepted,
/// after which the cycle stops improving.
pub const MAX_FAILED_ADDS: usize = 8;

/// The lower-case name of a state ("requested", "pending", "committed", "executed").
pub fn state_name(s: ObsState) -> &'static str {
    match s {
        ObsState::Requested => "requested",
        ObsState::Pending => "pending",
        ObsState::Committed => "committed",
        ObsState::Executed => "executed",
    }
}

/// Is `from -> to` a transition of Fig. 3 (`None` = not yet added / withdrawn)?
pub fn legal_transition(from: Option<ObsState>, to: Option<ObsState>) -> bool {
    use ObsState::*;
    matches!(
        (from, to),
        (None, Some(Requested))
            | (Some(Requested), Some(Pending))
            | (Some(Pending), Some(Requested))
            | (Some(Pending), Some(Committed))
            | (Some(Committed), Some(Executed))
            | (Some(Committed), Some(Requested))
            | (Some(Requested | Pending | Committed), None)
    )
}

/// Which observation to add or shed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Strategy {
    /// the coverage preference: the ranker's highest c(o, P) to add, lowest c(o, E) to shed
    Coverage,
    /// baseline: the scientists' per-observation priority only
    Priority,
    /// baseline: the observation that lengthens the drive least (nearest first)
    Nearest,
    /// baseline: uniformly random
    Random,
}

impl Strategy {
    /// All strategies, coverage first.
    pub const ALL: [Strategy; 4] = [Strategy::Coverage, Strategy::Priority, Strategy::Nearest, Strategy::Random];
    /// Name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Coverage => "coverage",
            Strategy::Priority => "priority",
            Strategy::Nearest => "nearest",
            Strategy::Random => "random",
        }
    }
}

/// How the coverage strategy turns a ranking into one pick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PickRule {
    /// the top (bottom) entry
    Top,
    /// add: the service's probabilistic suggestion (the paper's rule); shed: the bottom entry
    Probabilistic,
    /// the paper's rule for both: the service's probabilistic suggestions to add and to shed
    /// (measured: shedding at random undoes the additions; see ARCHITECTURE.md)
    Paper,
    /// the service's contribution per second of mission time the observation costs (its
    /// duration plus the extra drive to insert it, or the drive saved by removing it): the
    /// coverage preference combined with CASPER's traverse-distance preference
    PerTime,
}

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

    /// The position the rover will have after the executive's committed prefix.
    fn frozen_end_position(&self) -> Point2 {
        let mut at = self.state.position;
        for s in &self.plan.steps[..self.plan.frozen] {
            match s {
                Step::Traverse { to } => at = *to,
                Step::Observe { id } => {
                    if let Some(c) = self.candidates.get(id) {
                        at = c.position();
                    }
                }
                Step::Charge { .. } => {}
            }
        }
        at
    }

    /// Re-orders the uncommitted observations by nearest neighbour + 2-opt and rebuilds their
    /// traverses (charges are dropped; the repair adds them back where still needed).
    fn retour(&mut self) {
        let start = self.frozen_end_position();
        let ids: Vec<ObsId> = self.plan.steps[self.plan.frozen..]
            .iter()
            .filter_map(|s| if let Step::Observe { id } = s { Some(*id) } else { None })
            .collect();
        let pts: Vec<Point2> = ids.iter().map(|id| self.candidates.get(id).map_or(start, |c| c.position())).collect();
        let order = tsp::plan_tour(&start, &pts);
        self.plan.steps.truncate(self.plan.frozen);
        let mut at = start;
        for k in order {
            if (pts[k] - at).norm() > POSITION_TOLERANCE_M {
                self.plan.steps.push(Step::Traverse { to: pts[k] });
            }
            self.plan.steps.push(Step::Observe { id: ids[k] });
            at = pts[k];
        }
        self.stats.traverse_repairs += 1;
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

    fn uncommitted_obs(&self, up_to_step: Option<usize>) -> Vec<ObsId> {
        self.plan
            .observations()
            .filter(|(i, _)| *i >= self.plan.frozen && up_to_step.is_none_or(|s| *i <= s))
            .map(|(_, id)| id)
            .collect()
    }

    fn committed_obs(&self, up_to_step: usize) -> Vec<ObsId> {
        self.plan.observations().filter(|(i, _)| *i < self.plan.frozen && *i <= up_to_step).map(|(_, id)| id).collect()
    }

    fn repair(
        &mut self,
        ranker: &mut dyn CoverageRanker,
        conflict: Conflict,
        proj: &Projection,
        allow_charge: bool,
    ) -> Result<(), PlannerError> {
        match conflict {
            Conflict::Unknown { id, .. } => {
                self.plan.remove_observation(id);
            }
            Conflict::Position { step, id } => {
                if step < self.plan.frozen {
                    // inside the executive's prefix: add the missing traverse only
                    let to = self.candidates.get(&id).map_or(self.state.position, |c| c.position());
                    self.plan.steps.insert(step, Step::Traverse { to });
                    self.plan.frozen += 1;
                    self.stats.traverse_repairs += 1;
                } else {
                    self.retour();
                }
            }
            Conflict::Energy { step, level_wh } => {
                if allow_charge && self.try_add_charge(step, level_wh, proj) {
                    return Ok(());
                }
                // a traverse or charge that drains the battery is there for the observation
                // after it: that one is a candidate too
                let upto = self.plan.steps[step..]
                    .iter()
                    .position(|s| matches!(s, Step::Observe { .. }))
                    .map_or(step, |k| step + k);
                let cands = self.uncommitted_obs(Some(upto));
                if cands.is_empty() {
                    self.rescind_one(ranker, upto)?;
                } else {
                    self.shed(ranker, &cands)?;
                }
            }
            Conflict::Time { step, .. } | Conflict::Data { step, .. } => {
                let cands = self.uncommitted_obs(None);
                if cands.is_empty() {
                    self.rescind_one(ranker, step)?;
                } else {
                    self.shed(ranker, &cands)?;
                }
            }
        }
        Ok(())
    }

    /// Adds a charge before `step` if the predicted sun can cover the deficit; true on success.
    fn try_add_charge(&mut self, step: usize, level_wh: f64, proj: &Projection) -> bool {
        // do not stack charges: one charge before a step at most
        if step > 0 && matches!(self.plan.steps[step - 1], Step::Charge { .. }) {
            return false;
        }
        let start = proj.activities.iter().find(|a| a.step == step).map_or(self.state.time_s, |a| a.start_s);
        let deficit = self.mission.reserve_wh() - level_wh + 0.02 * self.mission.battery_wh;
        let net = self.predicted_solar_w(start) - self.mission.idle_power_w;
        if net < 5.0 {
            return false;
        }
        let duration = (((deficit * 3600.0 / net) / 60.0).ceil() * 60.0).min(MAX_CHARGE_S);
        if start + duration > self.mission.duration_s {
            return false;
        }
        self.plan.steps.insert(step, Step::Charge { duration_s: duration });
        if step < self.plan.frozen {
            self.plan.frozen += 1;
        }
        self.stats.charges_added += 1;
        true
    }

    fn rescind_one(&mut self, ranker: &mut dyn CoverageRanker, step: usize) -> Result<(), PlannerError> {
        let committed = self.committed_obs(step);
        if let Some(&id) = committed.last() {
            self.send(ranker, Event::Rescind(id))?;
            self.plan.remove_observation(id);
            self.tabu.insert(id);
            self.stats.rescinded += 1;
        } else {
            // a conflict no observation causes (e.g. a charge or a traverse alone): drop the step
            if step < self.plan.steps.len() {
                self.plan.steps.remove(step);
                if step < self.plan.frozen {
                    self.plan.frozen -= 1;
                }
            }
        }
        Ok(())
    }

    fn shed(&mut self, ranker: &mut dyn CoverageRanker, cands: &[ObsId]) -> Result<(), PlannerError> {
        let id = self.pick_shed(ranker, cands);
        self.send(ranker, Event::Unschedule(id))?;
        self.plan.remove_observation(id);
        self.tabu.insert(id);
        self.stats.shed += 1;
        if self.last_added == Some(id) {
            self.last_added = None;
            self.failed_adds += 1;
        }
        Ok(())
    }

    fn pick_shed(&mut self, ranker: &dyn CoverageRanker, cands: &[ObsId]) -> ObsId {
        let last = cands[cands.len() - 1];
        match self.config.strategy {
            Strategy::Coverage => {
                let v = ranker.view();
                if self.config.pick == PickRule::Paper
                    && let Some(s) = v.suggested_shed
                    && cands.contains(&s)
                {
                    return s;
                }
                let entries: Vec<_> = v.pending.iter().filter(|e| cands.contains(&e.id)).collect();
                match self.config.pick {
                    PickRule::Top | PickRule::Probabilistic => entries.first().map_or(last, |e| e.id),
                    PickRule::PerTime => entries
                        .iter()
                        .map(|e| {
                            let c = &self.candidates[&e.id];
                            let drive = self.mission.drive_time_s(self.removal_saving(e.id));
                            (e.id, e.contribution / (c.needs.duration_s + drive).max(1.0))
                        })
                        .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
                        .map_or(last, |(id, _)| id),
                    PickRule::Paper => {
                        let max = entries.iter().map(|e| e.contribution).fold(0.0, f64::max);
                        let w: Vec<f64> = entries.iter().map(|e| max - e.contribution + 0.05 * max + 1e-9).collect();
                        weighted(&mut self.rng, &w).map_or(last, |k| entries[k].id)
                    }
                }
            }
            Strategy::Priority => *cands
                .iter()
                .min_by(|a, b| self.candidates[a].science_priority.total_cmp(&self.candidates[b].science_priority))
                .unwrap_or(&last),
            Strategy::Nearest => {
                // the observation whose removal saves the most drive
                let saving = |id: &ObsId| self.removal_saving(*id);
                *cands.iter().max_by(|a, b| saving(a).total_cmp(&saving(b))).unwrap_or(&last)
            }
            Strategy::Random => cands[self.rng.random_range(0..cands.len())],
        }
    }

    fn removal_saving(&self, id: ObsId) -> f64 {
        let mut prev = self.frozen_end_position();
        let obs: Vec<ObsId> = self.uncommitted_obs(None);
        let start = prev;
        let pos = |id: &ObsId| self.candidates.get(id).map_or(start, |c| c.position());
        for (k, o) in obs.iter().enumerate() {
            if *o == id {
                let here = pos(o);
                return match obs.get(k + 1) {
                    Some(n) => (here - prev).norm() + (pos(n) - here).norm() - (pos(n) - prev).norm(),
                    None => (here - prev).norm(),
                };
            }
            prev = pos(o);
        }
        0.0
    }

    fn insertion_cost(&self, p: &Point2) -> f64 {
        let mut best = f64::INFINITY;
        let mut prev = self.frozen_end_position();
        let obs = self.uncommitted_obs(None);
        for o in &obs {
            let here = self.candidates[o].position();
            best = best.min((p - prev).norm() + (here - p).norm() - (here - prev).norm());
            prev = here;
        }
        best.min((p - prev).norm())
    }

    fn eligible(&self, id: ObsId) -> bool {
        !self.tabu.contains(&id)
            && self.states.get(&id) == Some(&ObsState::Requested)
            && !self.plan.contains(id)
            && self.candidates.contains_key(&id)
    }

    /// Improve: schedule one more observation. False when nothing is left to add.
    fn improve(&mut self, ranker: &mut dyn CoverageRanker) -> Result<bool, PlannerError> {
        let Some(id) = self.pick_add(ranker) else { return Ok(false) };
        self.send(ranker, Event::Schedule(id))?;
        self.plan.steps.push(Step::Observe { id });
        self.stats.scheduled += 1;
        self.last_added = Some(id);
        Ok(true)
    }

    fn pick_add(&mut self, ranker: &dyn CoverageRanker) -> Option<ObsId> {
        let eligible: Vec<ObsId> = self.candidates.keys().copied().filter(|&id| self.eligible(id)).collect();
        if eligible.is_empty() {
            return None;
        }
        match self.config.strategy {
            Strategy::Coverage => {
                let v = ranker.view();
                // observations that add no coverage are not worth resources
                let entries: Vec<_> =
                    v.requested.iter().filter(|e| e.contribution > 1e-6 && self.eligible(e.id)).collect();
                if matches!(self.config.pick, PickRule::Probabilistic | PickRule::Paper)
                    && let Some(s) = v.suggested_add
                    && entries.iter().any(|e| e.id == s)
                {
                    return Some(s);
                }
                match self.config.pick {
                    PickRule::Top => entries.first().map(|e| e.id),
                    PickRule::Probabilistic | PickRule::Paper => {
                        let w: Vec<f64> = entries.iter().map(|e| e.contribution).collect();
                        weighted(&mut self.rng, &w).map(|k| entries[k].id)
                    }
                    PickRule::PerTime => entries
                        .iter()
                        .map(|e| {
                            let c = &self.candidates[&e.id];
                            let drive = self.mission.drive_time_s(self.insertion_cost(&c.position()));
                            (e.id, e.contribution / (c.needs.duration_s + drive).max(1.0))
                        })
                        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
                        .map(|(id, _)| id),
                }
            }
            Strategy::Priority => eligible.iter().copied().max_by(|a, b| {
                self.candidates[a].science_priority.total_cmp(&self.candidates[b].science_priority).then(b.cmp(a))
            }),
            Strategy::Nearest => eligible.iter().copied().min_by(|a, b| {
                let ca = self.insertion_cost(&self.candidates[a].position());
                let cb = self.insertion_cost(&self.candidates[b].position());
                ca.total_cmp(&cb).then(a.cmp(b))
            }),
            Strategy::Random => Some(eligible[self.rng.random_range(0..eligible.len())]),
        }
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

/// Index picked with probability proportional to `w` (non-positive weights never picked unless
/// all are; then the first).
fn weighted(rng: &mut ChaCha8Rng, w: &[f64]) -> Option<usize> {
    if w.is_empty() {
        return None;
    }
    let total: f64 = w.iter().map(|x| x.max(0.0)).sum();
    if total <= 0.0 {
        return Some(0);
    }
    let mut x = rng.random::<f64>() * total;
    for (k, wi) in w.iter().enumerate() {
        let wi = wi.max(0.0);
        if x < wi {
            return Some(k);
        }
        x -= wi;
    }
    Some(w.len() - 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contract::{EngineConfig, Grid, GridGeometry, ObservationSpec, ShedMode};
    use crate::in_process::InProcessRanker;
    use crate::instrument::InstrumentModel;
    use crate::mission::ObsNeeds;
    use covrank_component::engine::CoverageEngine;

    /// A flat 40 m x 40 m site with uniform priority and one panorama instrument.
    fn ranker_with(config: EngineConfig) -> InProcessRanker {
        let g = GridGeometry::new(80, 80, 0.5, 0.0, 40.0).expect("geometry");
        let engine = CoverageEngine::new(
            Grid::filled(g, 0.0),
            Grid::filled(g, 1.0),
            vec![InstrumentModel::navcam_panorama().to_engine().expect("instrument")],
            config,
        )
        .expect("engine");
        InProcessRanker::new(engine, 64, 8)
    }

    fn ranker() -> InProcessRanker {
        ranker_with(EngineConfig::default())
    }

    fn cand(id: ObsId, x: f64, y: f64, duration_s: f64, energy_wh: f64) -> Candidate {
        Candidate {
            spec: ObservationSpec { id, instrument: 0, position: Point2::new(x, y), azimuth_deg: 0.0, cost: 1.0 },
            instrument: "navcam".into(),
            needs: ObsNeeds { duration_s, energy_wh, data_mbit: 10.0 },
            science_priority: 0.5,
        }
    }

    fn mission() -> MissionConfig {
        MissionConfig { start_x: 2.0, start_y: 2.0, duration_s: 3600.0, ..MissionConfig::default() }
    }

    fn planner(m: MissionConfig, cands: Vec<Candidate>, strategy: Strategy, r: &mut InProcessRanker) -> Planner {
        let cfg = PlannerConfig { strategy, pick: PickRule::Top, ..PlannerConfig::default() };
        let mut p = Planner::new(m, cands, cfg);
        p.register(r).expect("registered");
        p
    }

    #[test]
    fn improve_then_traverse_repair_gives_an_accepted_toured_plan() {
        let mut r = ranker();
        let cands =
            vec![cand(1, 25.0, 25.0, 300.0, 2.0), cand(2, 10.0, 10.0, 300.0, 2.0), cand(3, 18.0, 18.0, 300.0, 2.0)];
        let mut p = planner(mission(), cands, Strategy::Coverage, &mut r);
        p.plan_cycle(&mut r).expect("cycle");
        let proj = p.project();
        assert!(proj.is_accepted(), "{:?}", proj.conflicts);
        // all three fit; the tour visits them along the diagonal, nearest first
        let order: Vec<ObsId> = p.plan().observations().map(|(_, id)| id).collect();
        assert_eq!(order, vec![2, 3, 1]);
        assert!(matches!(p.plan().steps[0], Step::Traverse { .. }));
        assert!(p.stats().traverse_repairs > 0);
        for id in [1, 2, 3] {
            assert_eq!(r.state(id), Some(ObsState::Pending));
        }
    }

    #[test]
    fn a_time_conflict_sheds_the_lowest_ranked_observation() {
        // ranked by removal loss: of an overlapping pair, either can go at little loss (under the
        // paper's c(o, E) all three would tie while nothing is executed)
        let mut r = ranker_with(EngineConfig { shed_mode: ShedMode::RemovalLoss, ..EngineConfig::default() });
        // 2 and 3 overlap heavily (3 m apart), 1 stands alone: only two fit in the mission
        let cands =
            vec![cand(1, 28.0, 28.0, 1000.0, 1.0), cand(2, 10.0, 10.0, 1000.0, 1.0), cand(3, 10.0, 13.0, 1000.0, 1.0)];
        let m = MissionConfig { duration_s: 2800.0, drive_speed_mps: 1.0, ..mission() };
        let mut p = planner(m, cands, Strategy::Coverage, &mut r);
        p.plan_cycle(&mut r).expect("cycle");
        assert!(p.project().is_accepted());
        let mut kept: Vec<ObsId> = p.plan().observations().map(|(_, id)| id).collect();
        kept.sort();
        // keeping the overlapping pair would cover much less than one of them plus the loner
        assert!(kept.len() == 2 && kept.contains(&1), "kept {kept:?}");
        assert!(p.stats().shed >= 1);
    }

    #[test]
    fn energy_conflicts_are_repaired_by_charging_in_the_sun_and_by_shedding_in_the_dark() {
        let cands = || vec![cand(1, 4.0, 2.0, 600.0, 35.0), cand(2, 6.0, 2.0, 600.0, 35.0)];
        // battery at 100 Wh, reserve 80: the two need 70 Wh plus idle, the morning sun ~86 W
        let m = MissionConfig { initial_charge: 0.25, duration_s: 6.0 * 3600.0, ..mission() };
        let mut r = ranker();
        let mut p = planner(m.clone(), cands(), Strategy::Coverage, &mut r);
        p.plan_cycle(&mut r).expect("cycle");
        let proj = p.project();
        assert!(proj.is_accepted());
        assert!(p.plan().steps.iter().any(|s| matches!(s, Step::Charge { .. })), "{:?}", p.plan().steps);
        assert_eq!(p.plan().observations().count(), 2);
        // every accepted plan keeps the battery at or above the reserve (so above zero)
        assert!(proj.energy.iter().all(|&(_, e)| e >= m.reserve_wh() - 1e-6));
        // at night there is nothing to charge from: an observation is shed instead
        let night = MissionConfig { start_time_of_day_s: 0.0, ..m };
        let mut r = ranker();
        let mut p = planner(night.clone(), cands(), Strategy::Coverage, &mut r);
        p.plan_cycle(&mut r).expect("cycle");
        let proj = p.project();
        assert!(proj.is_accepted());
        assert!(p.plan().observations().count() < 2);
        assert!(!p.plan().steps.iter().any(|s| matches!(s, Step::Charge { .. })));
        assert!(proj.energy.iter().all(|&(_, e)| e >= night.reserve_wh() - 1e-6));
    }

    #[test]
    fn accepted_plans_never_drain_the_battery_on_random_missions() {
        use rand::{Rng, SeedableRng};
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for trial in 0..12 {
            let n = rng.random_range(3..12);
            let cands: Vec<Candidate> = (0..n)
                .map(|i| {
                    cand(
                        i as ObsId + 1,
                        rng.random_range(1.0..29.0),
                        rng.random_range(1.0..29.0),
                        rng.random_range(100.0..1500.0),
                        rng.random_range(1.0..80.0),
                    )
                })
                .collect();
            let m = MissionConfig {
                initial_charge: rng.random_range(0.2..0.9),
                start_time_of_day_s: rng.random_range(0.0..86_400.0),
                duration_s: rng.random_range(1800.0..14_400.0),
                ..mission()
            };
            let strategy = Strategy::ALL[trial % 4];
            let mut r = ranker();
            let mut p = planner(m.clone(), cands, strategy, &mut r);
            p.plan_cycle(&mut r).expect("cycle");
            let proj = p.project();
            assert!(proj.is_accepted(), "trial {trial}: {:?}", proj.conflicts);
            let start = m.battery_wh * m.initial_charge;
            let floor = m.reserve_wh().min(start);
            assert!(proj.energy.iter().all(|&(_, e)| e >= floor - 1e-6 && e >= 0.0), "trial {trial}");
            assert!(proj.end.is_none_or(|s| s.time_s <= m.duration_s + 1e-6));
            // the ranker agrees with the planner's book
            for (id, s) in p.states() {
                assert_eq!(r.state(*id), Some(*s));
            }
        }
    }

    #[test]
    fn an_energy_conflict_on_a_traverse_sheds_the_observation_it_leads_to() {
        // regression: the repair used to drop the traverse, the traverse repair re-added it, ...
        let mut r = ranker();
        let m = MissionConfig { start_time_of_day_s: 0.0, ..mission() };
        let mut p = planner(m.clone(), vec![cand(1, 30.0, 30.0, 300.0, 5.0)], Strategy::Coverage, &mut r);
        p.update_state(RoverState { energy_wh: m.reserve_wh() - 5.0, ..p.state });
        p.plan_cycle(&mut r).expect("cycle");
        assert!(p.project().is_accepted());
        assert!(p.plan().steps.is_empty(), "{:?}", p.plan().steps);
        assert!(p.stats().iterations < 50, "{} iterations", p.stats().iterations);
        assert_eq!(r.state(1), Some(ObsState::Requested));
    }

    #[test]
    fn a_committed_observation_is_rescinded_when_the_battery_falls_short() {
        let mut r = ranker();
        let m = MissionConfig { initial_charge: 0.6, start_time_of_day_s: 0.0, ..mission() };
        let mut p = planner(m.clone(), vec![cand(1, 2.0, 2.0, 600.0, 60.0)], Strategy::Coverage, &mut r);
        p.plan_cycle(&mut r).expect("cycle");
        // the observation is at the start: its first step is the observation itself, committed
        assert_eq!(p.next_step(&mut r).expect("step"), Some(Step::Observe { id: 1 }));
        // put it back at the front as if the executive had not started it yet
        p.plan.steps.insert(0, Step::Observe { id: 1 });
        p.plan.frozen = 1;
        assert_eq!(r.state(1), Some(ObsState::Committed));
        // the battery turns out much lower than predicted: the committed observation cannot run
        p.update_state(RoverState { energy_wh: 85.0, ..p.state });
        p.plan_cycle(&mut r).expect("cycle");
        assert_eq!(r.state(1), Some(ObsState::Requested));
        assert_eq!(p.stats().rescinded, 1);
        assert!(p.project().is_accepted());
    }
}
