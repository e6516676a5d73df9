//! The incremental property itself: a schedule re-scores exactly the requested observations
//! whose blocks overlap the scheduled one, however many observations the site holds.

mod engine_support;

use covrank_component::engine::instrument::Instrument;
use covrank_component::engine::{CoverageEngine, EngineConfig, Event, Grid, GridGeometry, ObsState};
use engine_support::spec;

/// n observations on a flat site of n x 40 m^2 (constant density), 1 m cells.
fn site(n: usize) -> CoverageEngine {
    let side = (n as f64 * 40.0).sqrt();
    let cells = (side + 20.0).ceil() as usize;
    let g = GridGeometry::new(cells, cells, 1.0, 0.0, cells as f64).expect("valid");
    let mut e = CoverageEngine::new(
        Grid::filled(g, 0.0),
        Grid::filled(g, 1.0),
        vec![Instrument::navcam()],
        EngineConfig::default(),
    )
    .expect("engine");
    let mut s = 0x1234_5678_u64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    for id in 0..n as u32 {
        e.apply(&Event::Add(spec(id, 0, 10.0 + next() * side, 10.0 + next() * side, 0.0, 1.0))).expect("add");
    }
    e
}

fn overlapping_requested(e: &CoverageEngine, id: u32) -> u64 {
    let w = e.overlay(id).expect("exists").window;
    e.observations()
        .iter()
        .filter(|(o, s)| {
            o.id != id && *s == ObsState::Requested && e.overlay(o.id).expect("exists").window.overlaps(&w)
        })
        .count() as u64
}

#[test]
fn schedule_work_is_the_overlap_not_the_site() {
    let mut per_event = Vec::new();
    for n in [100usize, 2_000] {
        let mut e = site(n);
        let (mut work, mut expected) = (0u64, 0u64);
        for id in (0..n as u32).step_by(n / 20) {
            let bound = overlapping_requested(&e, id);
            let before = e.work();
            e.apply(&Event::Schedule(id)).expect("schedule");
            let after = e.work();
            let touched = (after.delta_rescores - before.delta_rescores) + (after.full_rescores - before.full_rescores);
            // Every overlapping requested observation at most once, plus the scheduled one.
            assert!(touched <= bound + 1, "n = {n}: {touched} re-scores for {bound} overlapping");
            work += touched;
            expected += bound + 1;
            e.apply(&Event::Unschedule(id)).expect("unschedule");
        }
        per_event.push(work as f64 / 20.0);
        assert!(work * 2 >= expected / 2, "most overlapping observations really change: {work} of {expected}");
    }
    // Same density: the per-event work may differ by edge effects, not by the count (x20).
    let ratio = per_event[1] / per_event[0];
    assert!((0.5..2.0).contains(&ratio), "work per schedule {per_event:?}");
}
