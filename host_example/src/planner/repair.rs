//! The repairs of the Fig. 2 loop: a position conflict gets traverses (a re-ordered tour of
//! the uncommitted observations, or one inserted traverse inside the executive's prefix), an
//! energy conflict a charge when the sun can refill the deficit, and otherwise an observation
//! is shed (or, when only a committed one can fix it, rescinded).

use super::{MAX_CHARGE_S, Planner, PlannerError};
use crate::contract::{Event, ObsId, Point2};
use crate::plan::{Conflict, POSITION_TOLERANCE_M, Projection, Step};
use crate::ranker::CoverageRanker;
use crate::tsp;

impl Planner {
    /// The position the rover will have after the executive's committed prefix.
    pub(super) fn frozen_end_position(&self) -> Point2 {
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

    pub(super) fn uncommitted_obs(&self, up_to_step: Option<usize>) -> Vec<ObsId> {
        self.plan
            .observations()
            .filter(|(i, _)| *i >= self.plan.frozen && up_to_step.is_none_or(|s| *i <= s))
            .map(|(_, id)| id)
            .collect()
    }

    fn committed_obs(&self, up_to_step: usize) -> Vec<ObsId> {
        self.plan.observations().filter(|(i, _)| *i < self.plan.frozen && *i <= up_to_step).map(|(_, id)| id).collect()
    }

    pub(super) fn repair(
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
}
