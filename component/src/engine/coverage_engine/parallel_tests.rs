//! The parallel paths against the serial one, bit for bit: random event sequences applied in
//! batches by engines on 1, 2 and 3 threads (every bulk path forced onto the workers) and one
//! event at a time by [`CoverageEngine::apply`] reach the same state to the bit (matrices,
//! scores, overlays, contributions, rankings, suggestions) and refuse the same event.

use std::collections::BTreeMap;

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::engine::grid::{CellWindow, GridPatch};
use crate::engine::math::Point2;
use crate::engine::ranking::{RankBy, ShedMode};
use crate::engine::terrain::synthetic::SyntheticSite;

fn instruments() -> Vec<Instrument> {
    vec![Instrument::navcam(), Instrument::pancam(), Instrument::hazcam(), Instrument::navcam_frame()]
}

/// The engines compared: one event at a time, batches on the serial path, batches on 2 and 3
/// threads with every bulk path on the workers (no minimum amount of work), in segments of the
/// default size and in segments of 1 and 3 adds (boundaries everywhere in a short batch).
fn engines(terrain: &Grid<f32>, priority: &Grid<f32>, config: EngineConfig) -> Vec<CoverageEngine> {
    let make = |threads: usize, segment: usize| {
        let mut e = CoverageEngine::new(terrain.clone(), priority.clone(), instruments(), config)
            .expect("engine")
            .with_threads(Threads::count(threads));
        e.parallel_from = (0, 0);
        e.segment_adds = segment;
        e
    };
    let default = batch::SEGMENT_ADDS;
    vec![make(1, default), make(1, default), make(2, default), make(3, default), make(2, 1), make(3, 3)]
}

/// A random window of the grid, at most `max` cells a side.
fn window(g: &GridGeometry, rng: &mut ChaCha8Rng, max: usize) -> CellWindow {
    let rows = rng.random_range(1..=max.min(g.rows));
    let cols = rng.random_range(1..=max.min(g.cols));
    CellWindow { row0: rng.random_range(0..=g.rows - rows), col0: rng.random_range(0..=g.cols - cols), rows, cols }
}

/// A batch of events, mostly valid for the engine's states (`states`, updated as if every
/// event applied), some refused (duplicate ids, positions off the grid, unknown instruments,
/// wrong transitions).
fn batch(
    g: &GridGeometry,
    states: &mut BTreeMap<ObsId, ObsState>,
    next_id: &mut ObsId,
    rng: &mut ChaCha8Rng,
) -> Vec<Event> {
    let len = rng.random_range(1..40);
    let mut events = Vec::with_capacity(len);
    let with = |states: &BTreeMap<ObsId, ObsState>, st: ObsState, rng: &mut ChaCha8Rng, next_id: ObsId| {
        let ids: Vec<ObsId> = states.iter().filter(|(_, s)| **s == st).map(|(id, _)| *id).collect();
        if ids.is_empty() || rng.random::<f64>() < 0.03 {
            // a wrong or unknown id, refused
            rng.random_range(0..next_id + 2)
        } else {
            ids[rng.random_range(0..ids.len())]
        }
    };
    let (w, h) = (g.cols as Real * g.cell_size, g.rows as Real * g.cell_size);
    for _ in 0..len {
        let u: f64 = rng.random();
        let event = if u < 0.45 {
            let duplicate = rng.random::<f64>() < 0.04 && !states.is_empty();
            let id = if duplicate { *states.keys().next().unwrap_or(&0) } else { *next_id };
            let off = rng.random::<f64>() < 0.03;
            let x = g.origin_x + if off { w + 1.0 } else { rng.random::<f64>() * w };
            let y = g.origin_y - rng.random::<f64>() * h;
            let instrument =
                if rng.random::<f64>() < 0.03 { 9 } else { rng.random_range(0..instruments().len() as u16) };
            let spec = ObservationSpec {
                id,
                instrument,
                position: Point2::new(x, y),
                azimuth_deg: rng.random_range(-10.0..370.0),
                cost: rng.random_range(0.5..3.0),
            };
            if !duplicate {
                *next_id += 1;
                states.insert(id, ObsState::Requested);
            }
            Event::Add(spec)
        } else if u < 0.62 {
            let id = with(states, ObsState::Requested, rng, *next_id);
            states.insert(id, ObsState::Pending);
            Event::Schedule(id)
        } else if u < 0.67 {
            let id = with(states, ObsState::Pending, rng, *next_id);
            states.insert(id, ObsState::Requested);
            Event::Unschedule(id)
        } else if u < 0.74 {
            let id = with(states, ObsState::Pending, rng, *next_id);
            states.insert(id, ObsState::Committed);
            Event::Commit(id)
        } else if u < 0.81 {
            let id = with(states, ObsState::Committed, rng, *next_id);
            states.insert(id, ObsState::Executed);
            Event::Execute(id)
        } else if u < 0.84 {
            let id = with(states, ObsState::Committed, rng, *next_id);
            states.insert(id, ObsState::Requested);
            Event::Rescind(id)
        } else if u < 0.88 {
            let id = with(states, ObsState::Requested, rng, *next_id);
            states.remove(&id);
            Event::Withdraw(id)
        } else if u < 0.94 {
            let window = window(g, rng, 14);
            let nan = rng.random::<f64>() < 0.2;
            let values = (0..window.len())
                .map(|_| if nan && rng.random::<f64>() < 0.1 { f32::NAN } else { rng.random_range(-1.0..2.5) })
                .collect();
            Event::TerrainPatch(GridPatch { window, values })
        } else {
            let window = window(g, rng, 30);
            let bad = rng.random::<f64>() < 0.05;
            let values = (0..window.len()).map(|_| if bad { 1.5 } else { rng.random::<f32>() }).collect();
            Event::PriorityPatch(GridPatch { window, values })
        };
        events.push(event);
    }
    events
}

/// What must be equal bit for bit: the snapshot (matrices and scores by bits, overlays, states,
/// rankings), every contribution's bits and the upper bounds' bits.
fn same(a: &CoverageEngine, b: &CoverageEngine) -> Result<(), String> {
    if a.snapshot() != b.snapshot() {
        return Err("snapshots differ".into());
    }
    let bits = |e: &CoverageEngine| -> Vec<(ObsId, u64)> {
        e.requested_ranking().chain(e.pending_ranking()).map(|r| (r.id, r.contribution.to_bits())).collect()
    };
    if bits(a) != bits(b) {
        return Err("contributions differ in their bits".into());
    }
    for k in [1, 5, 50] {
        if a.upper_bound(k).to_bits() != b.upper_bound(k).to_bits() {
            return Err(format!("upper bounds for k = {k} differ"));
        }
    }
    Ok(())
}

fn run(spec: &str, config: EngineConfig, seed: u64, batches: usize) -> Result<(), TestCaseError> {
    let site = SyntheticSite::parse(spec).expect("spec");
    let terrain = site.generate_on(&Workers::serial());
    let g = *terrain.geometry();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let priority = Grid::from_vec(g, (0..g.len()).map(|_| rng.random::<f32>()).collect()).expect("sized");
    let mut es = engines(&terrain, &priority, config);
    let mut next_id = 0;
    for step in 0..batches {
        let mut states: BTreeMap<ObsId, ObsState> = es[0].observations().into_iter().map(|(o, s)| (o.id, s)).collect();
        let events = batch(&g, &mut states, &mut next_id, &mut rng);
        // one event at a time, stopping at the first refusal
        let one_by_one = events.iter().position(|e| es[0].apply(e).is_err());
        for (i, e) in es.iter_mut().enumerate().skip(1) {
            let refused = e.apply_batch(&events).err().map(|b| b.index);
            prop_assert_eq!(refused, one_by_one, "engine {} on batch {}: {:?}", i, step, events);
        }
        for (i, e) in es.iter().enumerate().skip(1) {
            if let Err(m) = same(&es[0], e) {
                return Err(TestCaseError::fail(format!("engine {i} after batch {step}: {m}")));
            }
        }
        let picks: Vec<_> = es.iter_mut().map(|e| (e.suggest_add(), e.suggest_shed())).collect();
        prop_assert!(picks.windows(2).all(|w| w[0] == w[1]), "suggestions differ: {:?}", picks);
    }
    Ok(())
}

fn config() -> impl Strategy<Value = EngineConfig> {
    (any::<bool>(), any::<bool>(), any::<u64>()).prop_map(|(removal, per_cost, seed)| EngineConfig {
        shed_mode: if removal { ShedMode::RemovalLoss } else { ShedMode::Contribution },
        rank_by: if per_cost { RankBy::PerUnitCost } else { RankBy::Contribution },
        seed,
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn batches_on_any_thread_count_equal_events_one_by_one(
        site_seed in any::<u64>(),
        size in 24usize..72,
        cell in prop_oneof![Just(0.25), Just(0.5), Just(1.0)],
        config in config(),
        seed in any::<u64>(),
        batches in 2usize..6,
    ) {
        run(&format!("synthetic:craters?seed={site_seed}&size={size}&cell={cell}"), config, seed, batches)?;
    }
}

#[test]
fn a_large_batch_and_large_patches_agree() {
    // Many observations in one batch, patches touching hundreds of them.
    let terrain = SyntheticSite::parse("synthetic:craters?seed=5&size=160&cell=0.5").expect("spec").generate();
    let g = *terrain.geometry();
    let priority = Grid::filled(g, 1.0f32);
    let mut es = engines(&terrain, &priority, EngineConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut events: Vec<Event> = (0..1500)
        .map(|id| {
            let position = Point2::new(rng.random::<f64>() * 80.0, rng.random::<f64>() * 80.0);
            Event::Add(ObservationSpec { id, instrument: 0, position, azimuth_deg: 0.0, cost: 1.0 })
        })
        .collect();
    events.extend((0..1500).step_by(3).map(Event::Schedule));
    let window = CellWindow { row0: 30, col0: 40, rows: 60, cols: 70 };
    events.push(Event::TerrainPatch(GridPatch { window, values: vec![0.5; window.len()] }));
    events.push(Event::PriorityPatch(GridPatch { window, values: vec![0.25; window.len()] }));
    events.extend((0..1500).step_by(7).map(Event::Withdraw));
    for e in &events {
        // withdrawing a planned one is allowed too: every event applies
        es[0].apply(e).expect("applies");
    }
    for e in es.iter_mut().skip(1) {
        e.apply_batch(&events).expect("applies");
    }
    for (i, e) in es.iter().enumerate().skip(1) {
        same(&es[0], e).unwrap_or_else(|m| panic!("engine {i}: {m}"));
    }
}

#[test]
fn a_scenario_builds_the_same_engine_on_any_thread_count() {
    use crate::engine::scenario::Scenario;
    let mut toml = String::from("[terrain]\ndem = \"synthetic:craters?seed=3&size=120&cell=0.5\"\n");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let states = ["requested", "pending", "committed", "executed"];
    let names = ["navcam", "pancam", "hazcam"];
    for id in 0..300 {
        let (x, y) = (rng.random::<f64>() * 60.0, rng.random::<f64>() * 60.0);
        let state = states[rng.random_range(0..states.len())];
        let ins = names[rng.random_range(0..names.len())];
        let az = rng.random_range(0.0..360.0);
        toml.push_str(&format!(
            "[[observation]]\nid = {id}\ninstrument = \"{ins}\"\nx = {x}\ny = {y}\nazimuth_deg = {az}\nstate = \"{state}\"\n"
        ));
    }
    let s = Scenario::from_toml_str(&toml).expect("parses");
    let config = EngineConfig::default();
    let serial = s.build_with(&config, Threads::SERIAL).expect("builds");
    for threads in [2, 3] {
        let parallel = s.build_with(&config, Threads::count(threads)).expect("builds");
        assert_eq!(parallel.workers().threads(), threads);
        same(&serial, &parallel).unwrap_or_else(|m| panic!("{threads} threads: {m}"));
    }
    assert_eq!(
        serial.counts().requested + serial.counts().pending + serial.counts().committed + serial.counts().executed,
        300
    );
}

#[test]
fn pipelined_builds_agree_for_any_segment_size_and_thread_count() {
    // A build as a scenario's or the scale bench's (adds, a share of them scheduled right
    // after), with a patch of each kind and withdrawals inside, cut into segments of many
    // sizes (a segment of one add, boundaries between an add and its schedule, one segment for
    // all) on 2 to 4 threads and on the global pool, against the events applied one by one.
    let terrain = SyntheticSite::parse("synthetic:craters?seed=9&size=120&cell=0.5").expect("spec").generate();
    let g = *terrain.geometry();
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let priority = Grid::from_vec(g, (0..g.len()).map(|_| rng.random::<f32>()).collect()).expect("sized");
    let mut events = Vec::new();
    for id in 0..700u32 {
        let position = Point2::new(rng.random::<f64>() * 60.0, rng.random::<f64>() * 60.0);
        let instrument = rng.random_range(0..instruments().len() as u16);
        let azimuth_deg = rng.random_range(0.0..360.0);
        events.push(Event::Add(ObservationSpec { id, instrument, position, azimuth_deg, cost: 1.0 }));
        if rng.random::<f64>() < 0.3 {
            events.push(Event::Schedule(id));
        }
        if id == 300 {
            let window = CellWindow { row0: 20, col0: 30, rows: 40, cols: 25 };
            events.push(Event::TerrainPatch(GridPatch { window, values: vec![0.75; window.len()] }));
        }
        if id == 450 {
            events.extend((0..300).step_by(11).map(Event::Withdraw));
            let window = CellWindow { row0: 50, col0: 10, rows: 30, cols: 60 };
            events.push(Event::PriorityPatch(GridPatch { window, values: vec![0.5; window.len()] }));
        }
    }
    let one_by_one = {
        let mut e = CoverageEngine::new(terrain.clone(), priority.clone(), instruments(), EngineConfig::default())
            .expect("engine")
            .with_threads(Threads::SERIAL);
        for ev in &events {
            e.apply(ev).expect("applies");
        }
        e
    };
    // 0: every core, in rayon's global pool (the calling thread is not one of its workers)
    for threads in [0, 2, 3, 4] {
        for segment in [1, 2, 7, 100, batch::SEGMENT_ADDS, 10_000] {
            let mut e = CoverageEngine::new(terrain.clone(), priority.clone(), instruments(), EngineConfig::default())
                .expect("engine")
                .with_threads(Threads::count(threads));
            e.segment_adds = segment;
            e.apply_batch(&events).expect("applies");
            same(&one_by_one, &e).unwrap_or_else(|m| panic!("{threads} threads, segments of {segment}: {m}"));
        }
    }
}

#[test]
fn a_refusal_in_a_later_segment_stops_there() {
    // The refused event lies in the third segment of four: the events before it stay applied
    // (those of the segments before and of its own), it and the ones after change nothing,
    // though the next segment's overlays were computed already.
    let terrain = SyntheticSite::parse("synthetic:craters?seed=4&size=64&cell=0.5").expect("spec").generate();
    let g = *terrain.geometry();
    let priority = Grid::filled(g, 1.0f32);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut events: Vec<Event> = (0..40u32)
        .map(|id| {
            let position = Point2::new(rng.random::<f64>() * 32.0, rng.random::<f64>() * 32.0);
            Event::Add(ObservationSpec { id, instrument: 0, position, azimuth_deg: 0.0, cost: 1.0 })
        })
        .collect();
    // a duplicate id among the adds of the third segment of 10
    events.insert(25, events[3].clone());
    let mut serial =
        CoverageEngine::new(terrain.clone(), priority.clone(), instruments(), EngineConfig::default()).expect("engine");
    for e in &events[..25] {
        serial.apply(e).expect("applies");
    }
    for threads in [2, 3] {
        let mut e = CoverageEngine::new(terrain.clone(), priority.clone(), instruments(), EngineConfig::default())
            .expect("engine")
            .with_threads(Threads::count(threads));
        e.segment_adds = 10;
        let refused = e.apply_batch(&events).expect_err("a duplicate id");
        assert_eq!(refused.index, 25);
        assert!(matches!(refused.reason, EventError::DuplicateId { id: 3 }), "{:?}", refused.reason);
        same(&serial, &e).unwrap_or_else(|m| panic!("{threads} threads: {m}"));
    }
}
