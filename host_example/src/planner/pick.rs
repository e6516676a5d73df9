//! What to add and what to shed: the strategies (the coverage preference and the baselines)
//! and how the coverage strategy turns a ranking into one pick.
//!
//! The coverage planner's default, [`PickRule::PerTime`], picks by contribution per second of
//! mission time: the service's c(o, P) over the observation's duration plus the drive time its
//! insertion adds, and to shed c(o, E) over its duration plus the drive its removal saves. That
//! is the coverage preference combined with CASPER's traverse-distance preference. The other
//! rules are kept for comparison: [`PickRule::Top`] (highest contribution),
//! [`PickRule::Probabilistic`] (the engine's suggested add, the bottom entry to shed) and
//! [`PickRule::Paper`] (the engine's suggestions for both, the paper's rule). The deterministic
//! picks cover more than the paper's rule (compare `covrank demo --compare --pick <rule>` runs
//! over the same seeds): even a targeted random shed undoes good additions when CASPER repairs
//! as often as it does here.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::{Planner, PlannerError};
use crate::contract::{Event, ObsId, ObsState, Point2};
use crate::plan::Step;
use crate::ranker::CoverageRanker;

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
    /// (a random shed undoes good additions under frequent repairs; see the module docs)
    Paper,
    /// the service's contribution per second of mission time the observation costs (its
    /// duration plus the extra drive to insert it, or the drive saved by removing it): the
    /// coverage preference combined with CASPER's traverse-distance preference
    PerTime,
}

impl Planner {
    pub(super) fn pick_shed(&mut self, ranker: &dyn CoverageRanker, cands: &[ObsId]) -> ObsId {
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
    pub(super) fn improve(&mut self, ranker: &mut dyn CoverageRanker) -> Result<bool, PlannerError> {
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
