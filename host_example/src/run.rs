//! One mission end to end: planner + simulated rover + a [`CoverageRanker`], with a log for
//! pictures and summaries, and the true-terrain evaluation used by the comparisons.
//!
//! After each observation the rover's true elevations within the instrument's r1 go to the
//! ranker as a terrain patch. Comparisons score the executed set on the true terrain with a
//! fresh engine, so every strategy is judged by the same yardstick.

use covrank_component::engine::CoverageEngine;

use crate::contract::{EngineConfig, Event, Grid, ObsId, ObsState, Point2};
use crate::in_process::{InProcessRanker, refused_build};
use crate::plan::{Projection, Step};
use crate::planner::{Planner, PlannerConfig, PlannerError, PlannerStats};
use crate::ranker::CoverageRanker;
use crate::ranker::RankerError;
use crate::rover::{Outcome, SimRover, Surprises};
use crate::site::Site;

/// What the rover did, one entry per executed activity.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ExecutedActivity {
    /// "traverse", "observe" or "charge"
    pub kind: &'static str,
    /// observation id for "observe"
    pub id: Option<ObsId>,
    /// start, s
    pub start_s: f64,
    /// end, s
    pub end_s: f64,
    /// how it ended
    pub outcome: Outcome,
}

/// The ranker's scores over time.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ScoreSample {
    /// mission time, s
    pub time_s: f64,
    /// score(E)
    pub executed_score: f64,
    /// score(P)
    pub pending_score: f64,
    /// battery, Wh
    pub energy_wh: f64,
    /// data stored, Mbit
    pub data_mbit: f64,
}

/// Coverage matrices and the plan at one moment (the paper's Fig. 9 pair).
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// mission time, s
    pub time_s: f64,
    /// E
    pub executed: Grid<f32>,
    /// P
    pub pending: Grid<f32>,
    /// rover position
    pub position: Point2,
    /// positions of the planned observations in order
    pub planned_path: Vec<Point2>,
    /// observation ids by state at that moment
    pub states: Vec<(ObsId, ObsState)>,
}

/// Everything a mission produced.
#[derive(Debug)]
pub struct MissionLog {
    /// executed activities in order
    pub activities: Vec<ExecutedActivity>,
    /// scores after each activity
    pub samples: Vec<ScoreSample>,
    /// the rover's path
    pub path: Vec<Point2>,
    /// measured battery (t, Wh)
    pub energy: Vec<(f64, f64)>,
    /// measured data (t, Mbit)
    pub data: Vec<(f64, f64)>,
    /// the first accepted plan's projection (for the timeline picture)
    pub initial_projection: Projection,
    /// the first plan's steps
    pub initial_plan: Vec<Step>,
    /// the matrices mid-mission
    pub mid: Option<Snapshot>,
    /// the matrices at the end (before the plan is closed)
    pub last: Option<Snapshot>,
    /// planner counters and latencies
    pub stats: PlannerStats,
    /// final states of every observation
    pub final_states: Vec<(ObsId, ObsState)>,
    /// executed observation ids, in order
    pub executed: Vec<ObsId>,
    /// metres driven
    pub distance_m: f64,
    /// lowest battery, Wh
    pub min_energy_wh: f64,
    /// mission time used, s
    pub end_time_s: f64,
    /// data stored at the end, Mbit
    pub data_mbit: f64,
    /// the ranker's final score(E) (on the terrain as learnt)
    pub executed_score: f64,
    /// how many terrain patches were sent
    pub terrain_patches: u64,
    /// the planner's final solar scale estimate
    pub solar_scale: f64,
    /// the dust event the rover met (from, to, factor)
    pub dust: Option<(f64, f64, f64)>,
    /// every acknowledged state change, in order
    pub history: Vec<(ObsId, Option<ObsState>)>,
}

fn snapshot(planner: &Planner, ranker: &mut dyn CoverageRanker, time_s: f64, position: Point2) -> Option<Snapshot> {
    let executed = ranker.executed_matrix().ok()?;
    let pending = ranker.pending_matrix().ok()?;
    let planned_path = planner
        .plan()
        .observations()
        .filter_map(|(_, id)| planner.candidates().get(&id).map(|c| c.position()))
        .collect();
    Some(Snapshot {
        time_s,
        executed,
        pending,
        position,
        planned_path,
        states: planner.states().iter().map(|(i, s)| (*i, *s)).collect(),
    })
}

/// An in-process ranker for `site` over `terrain` (the a priori map for planning, the truth for
/// evaluation), keeping `top_k` entries per ranking in its view.
pub fn in_process_ranker(
    site: &Site,
    terrain: &Grid<f32>,
    config: EngineConfig,
    top_k: usize,
) -> Result<InProcessRanker, RankerError> {
    let mut instruments = Vec::with_capacity(site.instruments.len());
    for m in &site.instruments {
        instruments.push(m.to_engine().map_err(|e| RankerError::Rejected {
            code: 4,
            field: "instrument".into(),
            message: e.to_string(),
        })?);
    }
    let engine = CoverageEngine::new(terrain.clone(), site.priority.clone(), instruments, config)
        .map_err(|e| refused_build(&e))?;
    Ok(InProcessRanker::new(engine, top_k, 8))
}

/// Runs the mission of `site` with `ranker` (which must start from `site.a_priori` and
/// `site.priority`) until the mission time is spent or nothing more can be done.
pub fn run_mission(
    ranker: &mut dyn CoverageRanker,
    site: &Site,
    config: PlannerConfig,
    surprises: Surprises,
) -> Result<MissionLog, PlannerError> {
    let mission = site.mission.clone();
    let mut planner = Planner::new(mission.clone(), site.candidates.clone(), config);
    let dust = surprises.dust;
    let mut rover = SimRover::new(site.truth.clone(), mission.clone(), surprises);
    let mut known = site.a_priori.clone();
    planner.register(ranker)?;
    let mut activities = Vec::new();
    let mut samples = Vec::new();
    let mut initial: Option<(Projection, Vec<Step>)> = None;
    let mut mid = None;
    let mut executed = Vec::new();
    let mut patches = 0u64;
    let sample = |rover: &SimRover, ranker: &dyn CoverageRanker| {
        let s = rover.state();
        ScoreSample {
            time_s: s.time_s,
            executed_score: ranker.view().executed_score,
            pending_score: ranker.view().pending_score,
            energy_wh: s.energy_wh,
            data_mbit: s.data_mbit,
        }
    };
    loop {
        planner.update_state(rover.state());
        let now = rover.state().time_s;
        if now >= mission.duration_s - 1.0 {
            break;
        }
        planner.plan_cycle(ranker)?;
        if initial.is_none() {
            initial = Some((planner.project(), planner.plan().steps.clone()));
            samples.push(sample(&rover, ranker));
        }
        if mid.is_none() && now >= mission.duration_s / 2.0 {
            mid = snapshot(&planner, ranker, now, rover.state().position);
        }
        let Some(step) = planner.next_step(ranker)? else {
            // nothing fits: wait in the sun for a while, unless waiting cannot help
            let net = rover.actual_solar_w(now) - mission.idle_power_w;
            if net <= 0.0 || rover.state().energy_wh >= mission.battery_wh - 1.0 {
                break;
            }
            let d = 900.0f64.min(mission.duration_s - now);
            let outcome = rover.charge(d);
            activities.push(ExecutedActivity {
                kind: "charge",
                id: None,
                start_s: now,
                end_s: rover.state().time_s,
                outcome,
            });
            continue;
        };
        let (kind, id, outcome) = match step {
            Step::Traverse { to } => ("traverse", None, rover.drive(to)),
            Step::Charge { duration_s } => ("charge", None, rover.charge(duration_s)),
            Step::Observe { id } => {
                let c = planner.candidates()[&id].clone();
                let outcome = rover.observe(&c);
                if outcome == Outcome::Completed {
                    planner.observation_executed(ranker, id)?;
                    executed.push(id);
                    // what the rover saw corrects the map: true elevations within r1
                    let r1 = site.instruments.get(c.spec.instrument as usize).map_or(6.0, |i| i.r1);
                    if let Some(patch) = rover.terrain_patch(&known, &c.position(), r1) {
                        known.write_patch(&patch).ok();
                        planner.send(ranker, Event::TerrainPatch(patch))?;
                        patches += 1;
                    }
                } else {
                    planner.observation_failed(ranker, id)?;
                }
                ("observe", Some(id), outcome)
            }
        };
        activities.push(ExecutedActivity { kind, id, start_s: now, end_s: rover.state().time_s, outcome });
        samples.push(sample(&rover, ranker));
        if outcome == Outcome::AbortedMissionEnd {
            break;
        }
    }
    let end = rover.state();
    let last = snapshot(&planner, ranker, end.time_s, end.position);
    planner.close(ranker)?;
    samples.push(sample(&rover, ranker));
    let (initial_projection, initial_plan) = initial.unwrap_or_default();
    Ok(MissionLog {
        activities,
        samples,
        path: rover.path.clone(),
        energy: rover.energy_log.clone(),
        data: rover.data_log.clone(),
        initial_projection,
        initial_plan,
        mid,
        last,
        final_states: planner.states().iter().map(|(i, s)| (*i, *s)).collect(),
        executed,
        distance_m: rover.distance_m,
        min_energy_wh: rover.min_energy_wh,
        end_time_s: end.time_s,
        data_mbit: end.data_mbit,
        executed_score: ranker.view().executed_score,
        terrain_patches: patches,
        solar_scale: planner.solar_scale(),
        dust,
        history: planner.history().to_vec(),
        stats: planner.stats().clone(),
    })
}

/// The coverage the executed observations really achieved: `truth_ranker` must be a fresh ranker
/// over the true terrain; each executed observation is added, scheduled, committed and executed,
/// and score(E) returned.
pub fn true_coverage(
    truth_ranker: &mut dyn CoverageRanker,
    site: &Site,
    executed: &[ObsId],
) -> Result<f64, PlannerError> {
    let mut p = Planner::new(site.mission.clone(), site.candidates.clone(), PlannerConfig::default());
    for id in executed {
        if let Some(c) = site.candidates.iter().find(|c| c.id() == *id) {
            p.send(truth_ranker, Event::Add(c.spec.clone()))?;
            for e in [Event::Schedule(*id), Event::Commit(*id), Event::Execute(*id)] {
                p.send(truth_ranker, e)?;
            }
        }
    }
    Ok(truth_ranker.view().executed_score)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::site::{SiteSize, builtin};

    fn ranker_on(site: &Site, terrain: &Grid<f32>) -> InProcessRanker {
        in_process_ranker(site, terrain, EngineConfig { seed: 5, ..EngineConfig::default() }, 64).expect("ranker")
    }

    #[test]
    fn a_quick_mission_respects_its_resources_and_ends_in_legal_states() {
        let site = builtin(3, SiteSize::Quick);
        let mut ranker = ranker_on(&site, &site.a_priori);
        let log = run_mission(&mut ranker, &site, PlannerConfig::default(), Surprises::default()).expect("mission");
        eprintln!(
            "executed {:?} score {} distance {} min energy {} end {} data {}",
            log.executed, log.executed_score, log.distance_m, log.min_energy_wh, log.end_time_s, log.data_mbit
        );
        assert!(!log.executed.is_empty());
        assert!(log.min_energy_wh >= 0.0);
        assert!(log.end_time_s <= site.mission.duration_s + 1e-6);
        assert!(log.data_mbit <= site.mission.data_capacity_mbit + 1e-6);
        let mut now = std::collections::BTreeMap::new();
        for (id, to) in &log.history {
            let from = now.get(id).copied().flatten();
            assert!(covrank_component::engine::lifecycle::allows(from, *to), "{id}: {from:?} -> {to:?}");
            now.insert(*id, *to);
        }
        for (id, s) in &log.final_states {
            assert!(matches!(s, ObsState::Executed | ObsState::Requested), "{id} ended {s:?}");
            assert_eq!(ranker.state(*id), Some(*s));
        }
        let mut truth = ranker_on(&site, &site.truth);
        let t = true_coverage(&mut truth, &site, &log.executed).expect("evaluation");
        assert!(t > 0.0);
        // coverage rises over the run (a terrain patch may lower it a little where rocks now occlude)
        let (first, last) = (log.samples[0], log.samples[log.samples.len() - 1]);
        assert_eq!(first.executed_score, 0.0);
        assert!(last.executed_score > 0.0);
        assert!(log.terrain_patches as usize == log.executed.len());
    }
}
