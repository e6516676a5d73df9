use super::*;
use crate::contract::{EngineConfig, Grid, GridGeometry, ObservationSpec, Point2, ShedMode};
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
    let cands = vec![cand(1, 25.0, 25.0, 300.0, 2.0), cand(2, 10.0, 10.0, 300.0, 2.0), cand(3, 18.0, 18.0, 300.0, 2.0)];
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
