//! Bad input, one test each: the engine answers with a specific error (kind and field) and its
//! state is unchanged (a full snapshot compared before and after).

mod engine_support;

use covrank_component::engine::lifecycle::Transition;
use covrank_component::engine::{
    CellWindow, CoverageEngine, EngineErrorKind, Event, EventError, Grid, GridPatch, ObservationSpec,
};
use engine_support::{config, instruments, random_terrain, spec};

/// An engine with one observation in every state (ids 1..=4: requested, pending, committed,
/// executed) on a 24 x 24 grid (12 m x 12 m).
fn engine() -> CoverageEngine {
    let t = random_terrain(24, 24, 5, 0.0);
    let p = Grid::filled(*t.geometry(), 0.8f32);
    let mut e = CoverageEngine::new(t, p, instruments(), config()).expect("engine");
    for (id, x, y) in [(1, 4.0, 4.0), (2, 6.0, 6.0), (3, 8.0, 6.0), (4, 6.0, 8.0)] {
        e.apply(&Event::Add(spec(id, 0, x, y, 0.0, 1.0))).expect("add");
    }
    for ev in [
        Event::Schedule(2),
        Event::Schedule(3),
        Event::Commit(3),
        Event::Schedule(4),
        Event::Commit(4),
        Event::Execute(4),
    ] {
        e.apply(&ev).expect("lifecycle");
    }
    e
}

/// Applies `ev`, expects an error of `kind` naming `field`, and checks nothing changed.
fn refused(ev: Event, kind: EngineErrorKind, field: &str) -> EventError {
    let mut e = engine();
    let before = e.snapshot();
    let err = e.apply(&ev).expect_err("must be refused");
    assert_eq!(err.kind(), kind, "{err}");
    assert_eq!(err.field(), field, "{err}");
    assert!(e.snapshot() == before, "state changed after {err}");
    assert!(!err.to_string().is_empty());
    err
}

fn add(f: impl FnOnce(&mut ObservationSpec)) -> Event {
    let mut s = spec(9, 0, 5.0, 5.0, 0.0, 1.0);
    f(&mut s);
    Event::Add(s)
}

#[test]
fn the_fixture_is_as_described() {
    let e = engine();
    let c = e.counts();
    assert_eq!((c.requested, c.pending, c.committed, c.executed), (1, 1, 1, 1));
    assert!(e.executed_score() > 0.0 && e.pending_score() > e.executed_score());
}

#[test]
fn duplicate_id() {
    refused(add(|s| s.id = 2), EngineErrorKind::DuplicateId, "id");
}

#[test]
fn unknown_id() {
    refused(Event::Schedule(77), EngineErrorKind::UnknownId, "id");
}

#[test]
fn unknown_instrument() {
    refused(add(|s| s.instrument = 3), EngineErrorKind::UnknownInstrument, "instrument");
}

#[test]
fn position_outside_the_grid() {
    refused(add(|s| s.position.x = 12.5), EngineErrorKind::OutsideGrid, "x");
    refused(add(|s| s.position.y = -0.1), EngineErrorKind::OutsideGrid, "y");
}

#[test]
fn nan_position() {
    refused(add(|s| s.position.x = f64::NAN), EngineErrorKind::NonFinite, "x");
    refused(add(|s| s.position.y = f64::INFINITY), EngineErrorKind::NonFinite, "y");
}

#[test]
fn nan_azimuth() {
    refused(add(|s| s.azimuth_deg = f64::NAN), EngineErrorKind::NonFinite, "azimuth_deg");
}

#[test]
fn nan_or_non_positive_cost() {
    refused(add(|s| s.cost = f64::NAN), EngineErrorKind::NonFinite, "cost");
    refused(add(|s| s.cost = 0.0), EngineErrorKind::BadCost, "cost");
    refused(add(|s| s.cost = -2.0), EngineErrorKind::BadCost, "cost");
}

#[test]
fn observer_on_unknown_ground() {
    let mut e = engine();
    let w = CellWindow { row0: 0, col0: 0, rows: 2, cols: 2 };
    e.apply(&Event::TerrainPatch(GridPatch { window: w, values: vec![f32::NAN; 4] })).expect("NaN terrain is allowed");
    let before = e.snapshot();
    let err = e.apply(&Event::Add(spec(9, 0, 0.3, 11.7, 0.0, 1.0))).expect_err("no ground");
    assert_eq!(err.kind(), EngineErrorKind::UnknownGround);
    assert!(e.snapshot() == before);
}

#[test]
fn patch_outside_the_grid() {
    let p = |row0, col0, rows, cols| GridPatch {
        window: CellWindow { row0, col0, rows, cols },
        values: vec![0.0; rows * cols],
    };
    refused(Event::TerrainPatch(p(24, 0, 1, 1)), EngineErrorKind::PatchOutside, "row0");
    refused(Event::TerrainPatch(p(20, 0, 5, 1)), EngineErrorKind::PatchOutside, "rows");
    refused(Event::PriorityPatch(p(0, 30, 1, 1)), EngineErrorKind::PatchOutside, "col0");
    refused(Event::PriorityPatch(p(0, 20, 1, 5)), EngineErrorKind::PatchOutside, "cols");
    refused(Event::TerrainPatch(p(0, 0, 0, 3)), EngineErrorKind::PatchOutside, "rows");
}

#[test]
fn patch_of_wrong_size() {
    let w = CellWindow { row0: 1, col0: 1, rows: 3, cols: 3 };
    refused(Event::TerrainPatch(GridPatch { window: w, values: vec![1.0; 8] }), EngineErrorKind::PatchLength, "values");
    refused(
        Event::PriorityPatch(GridPatch { window: w, values: vec![1.0; 10] }),
        EngineErrorKind::PatchLength,
        "values",
    );
}

#[test]
fn infinite_terrain_patch() {
    let w = CellWindow { row0: 1, col0: 1, rows: 1, cols: 2 };
    let ev = Event::TerrainPatch(GridPatch { window: w, values: vec![1.0, f32::INFINITY] });
    refused(ev, EngineErrorKind::NonFinite, "values");
}

#[test]
fn nan_priority_patch() {
    let w = CellWindow { row0: 1, col0: 1, rows: 1, cols: 2 };
    let err = refused(
        Event::PriorityPatch(GridPatch { window: w, values: vec![0.5, f32::NAN] }),
        EngineErrorKind::PriorityOutOfRange,
        "values",
    );
    assert!(matches!(err, EventError::PriorityOutOfRange { index: 1, .. }));
}

#[test]
fn priority_outside_the_unit_interval() {
    let w = CellWindow { row0: 1, col0: 1, rows: 1, cols: 2 };
    refused(
        Event::PriorityPatch(GridPatch { window: w, values: vec![1.01, 0.5] }),
        EngineErrorKind::PriorityOutOfRange,
        "values",
    );
    refused(
        Event::PriorityPatch(GridPatch { window: w, values: vec![0.5, -0.01] }),
        EngineErrorKind::PriorityOutOfRange,
        "values",
    );
    let t = random_terrain(8, 8, 1, 0.0);
    let p = Grid::filled(*t.geometry(), 1.5f32);
    let err = CoverageEngine::new(t, p, instruments(), config()).expect_err("priority 1.5");
    assert_eq!(err.kind(), EngineErrorKind::PriorityOutOfRange);
}

#[test]
fn invalid_transitions() {
    use Transition::*;
    // requested = 1, pending = 2, committed = 3, executed = 4 (which allows none)
    let not_allowed: [(u32, &[Transition]); 4] = [
        (1, &[Unschedule, Commit, Execute, Rescind]),
        (2, &[Schedule, Execute, Rescind]),
        (3, &[Schedule, Unschedule, Commit]),
        (4, &Transition::ALL),
    ];
    for (id, transitions) in not_allowed {
        for t in transitions {
            refused(t.event(id), EngineErrorKind::InvalidTransition, "id");
        }
    }
}

#[test]
fn construction_refuses_mismatched_grids_and_instruments() {
    let t = random_terrain(8, 8, 1, 0.0);
    let small = Grid::filled(*random_terrain(8, 7, 1, 0.0).geometry(), 1.0f32);
    assert_eq!(CoverageEngine::new(t.clone(), small, instruments(), config()).expect_err("size").field(), "priority");
    let mut twice = instruments();
    twice.push(twice[0].clone());
    let p = Grid::filled(*t.geometry(), 1.0f32);
    assert_eq!(CoverageEngine::new(t, p, twice, config()).expect_err("duplicate name").field(), "instrument");
}
