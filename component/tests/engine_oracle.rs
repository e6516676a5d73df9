//! Property tests: after any random sequence of events the incremental engine equals the
//! from-scratch oracle (matrices exactly; scores, contributions, rankings and upper bounds to
//! 1e-4 relative); contributions are never negative; a refused event changes nothing; the
//! pending score never drops on a schedule. Narrow instruments, azimuths around north and
//! positions on the grid edges exercise the cropped field-of-view blocks against the oracle's
//! full-disc overlays.

mod engine_support;

use covrank_component::engine::coverage_engine::EngineViewshed;
use covrank_component::engine::instrument::{Instrument, InstrumentSpec};
use covrank_component::engine::oracle::{check_engine, recompute_engine};
use covrank_component::engine::visibility::ReferenceR3;
use covrank_component::engine::{
    CellWindow, CoverageEngine, EngineConfig, Event, Grid, GridPatch, ObsState, RankBy, ShedMode,
};
use engine_support::{instruments, random_terrain, real_terrain, spec};
use proptest::prelude::*;

#[derive(Debug, Clone)]
enum Op {
    Add { id: u32, instrument: u16, fx: f64, fy: f64, az: f64, cost: f64 },
    Schedule(u32),
    Unschedule(u32),
    Commit(u32),
    Execute(u32),
    Rescind(u32),
    Withdraw(u32),
    Terrain { fr: f64, fc: f64, h: usize, w: usize, base: f32, seed: u64, nan: bool },
    Priority { fr: f64, fc: f64, h: usize, w: usize, seed: u64 },
}

const IDS: u32 = 14;

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        4 => (0..IDS, 0u16..5, frac(), frac(), azimuth(), 0.5..3.0f64)
            .prop_map(|(id, instrument, fx, fy, az, cost)| Op::Add { id, instrument, fx, fy, az, cost }),
        3 => any::<u32>().prop_map(Op::Schedule),
        1 => any::<u32>().prop_map(Op::Unschedule),
        2 => any::<u32>().prop_map(Op::Commit),
        2 => any::<u32>().prop_map(Op::Execute),
        1 => any::<u32>().prop_map(Op::Rescind),
        1 => any::<u32>().prop_map(Op::Withdraw),
        1 => (0.0..1.0f64, 0.0..1.0f64, 1usize..8, 1usize..8, -1.0..2.0f32, any::<u64>(), any::<bool>())
            .prop_map(|(fr, fc, h, w, base, seed, nan)| Op::Terrain { fr, fc, h, w, base, seed, nan }),
        1 => (0.0..1.0f64, 0.0..1.0f64, 1usize..12, 1usize..12, any::<u64>())
            .prop_map(|(fr, fc, h, w, seed)| Op::Priority { fr, fc, h, w, seed }),
    ]
}

/// A position along one side of the grid: anywhere, or hugging either edge (clipped blocks).
fn frac() -> impl Strategy<Value = f64> {
    prop_oneof![3 => 0.0..1.0f64, 1 => 0.0..0.04f64, 1 => 0.96..1.0f64]
}

/// An azimuth: anywhere, near north from both sides (sectors straddling 0/360, also given as
/// negative or above 360), or exactly on a compass axis.
fn azimuth() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => 0.0..360.0f64,
        1 => 355.0..365.0f64,
        1 => -5.0..5.0f64,
        1 => prop_oneof![Just(0.0), Just(90.0), Just(180.0), Just(270.0), Just(360.0)],
    ]
}

/// The shared test instruments plus two narrow ones whose field-of-view block is much smaller
/// than their r2 disc's window: a 16-degree pancam-like camera with a long range, and a
/// 6-degree one whose rover-body zero region (r0) is large enough to shrink the block.
fn test_instruments() -> Vec<Instrument> {
    let mk = |name: &str, fov: f64, r: [f64; 5]| {
        InstrumentSpec::with_paper_profile(name, 1.5, fov, r).build().expect("valid test instrument")
    };
    let mut v = instruments();
    v.push(mk("pancam16", 16.0, [0.5, 5.0, 0.5, 8.0, 0.2]));
    v.push(mk("pencil6", 6.0, [2.5, 4.0, 0.6, 6.0, 0.3]));
    v
}

fn config() -> impl Strategy<Value = EngineConfig> {
    (any::<bool>(), any::<bool>(), any::<u64>()).prop_map(|(removal, per_cost, seed)| EngineConfig {
        shed_mode: if removal { ShedMode::RemovalLoss } else { ShedMode::Contribution },
        rank_by: if per_cost { RankBy::PerUnitCost } else { RankBy::Contribution },
        seed,
    })
}

fn rnd(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed | 1;
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn window(g: &covrank_component::engine::GridGeometry, fr: f64, fc: f64, h: usize, w: usize) -> CellWindow {
    let row0 = ((fr * g.rows as f64) as usize).min(g.rows - 1);
    let col0 = ((fc * g.cols as f64) as usize).min(g.cols - 1);
    CellWindow { row0, col0, rows: h.min(g.rows - row0), cols: w.min(g.cols - col0) }
}

/// Mostly an observation in the state the event needs (so sequences reach every state), one
/// time in eight any observation (often an invalid transition), one in sixteen a raw id.
fn pick(engine: &CoverageEngine, p: u32, want: Option<ObsState>) -> u32 {
    if p.is_multiple_of(16) {
        return p / 16 % IDS;
    }
    let all = engine.observations();
    let fitting: Vec<u32> =
        all.iter().filter(|(_, s)| p % 8 == 1 || want.is_none_or(|w| *s == w)).map(|(o, _)| o.id).collect();
    if fitting.is_empty() { p % IDS } else { fitting[(p as usize / 16) % fitting.len()] }
}

fn to_event(engine: &CoverageEngine, op: &Op) -> Event {
    let g = *engine.geometry();
    match *op {
        Op::Add { id, instrument, fx, fy, az, cost } => {
            let x = g.origin_x + fx * g.cols as f64 * g.cell_size;
            let y = g.origin_y - fy * g.rows as f64 * g.cell_size;
            Event::Add(spec(id, instrument, x, y, az, cost))
        }
        Op::Schedule(p) => Event::Schedule(pick(engine, p, Some(ObsState::Requested))),
        Op::Unschedule(p) => Event::Unschedule(pick(engine, p, Some(ObsState::Pending))),
        Op::Commit(p) => Event::Commit(pick(engine, p, Some(ObsState::Pending))),
        Op::Execute(p) => Event::Execute(pick(engine, p, Some(ObsState::Committed))),
        Op::Rescind(p) => Event::Rescind(pick(engine, p, Some(ObsState::Committed))),
        Op::Withdraw(p) => Event::Withdraw(pick(engine, p, None)),
        Op::Terrain { fr, fc, h, w, base, seed, nan } => {
            let window = window(&g, fr, fc, h, w);
            let mut r = rnd(seed);
            let values = (0..window.len())
                .map(|_| if nan && r() < 0.2 { f32::NAN } else { base + (2.0 * r()) as f32 })
                .collect();
            Event::TerrainPatch(GridPatch { window, values })
        }
        Op::Priority { fr, fc, h, w, seed } => {
            let window = window(&g, fr, fc, h, w);
            let mut r = rnd(seed);
            Event::PriorityPatch(GridPatch { window, values: (0..window.len()).map(|_| r() as f32).collect() })
        }
    }
}

/// The engine and the oracle both see with R3, whose answer for a cell does not depend on the
/// window asked for: the engine asks only for its field-of-view blocks, the oracle for whole r2
/// discs, so equality cell by cell proves the cropping exact. (The sweep's error bound is a
/// tolerance on rugged terrain, so its rare disagreements with R3 can depend on the window; it
/// is compared with R3 in the visibility conformance tests.)
fn run(terrain: Grid<f32>, config: EngineConfig, ops: &[Op]) -> Result<(), TestCaseError> {
    let g = *terrain.geometry();
    let priority = Grid::filled(g, 1.0f32);
    let mut engine = CoverageEngine::new(terrain, priority, test_instruments(), config)
        .expect("engine")
        .with_viewshed(EngineViewshed::Reference(ReferenceR3::new()));
    let mut vs = ReferenceR3::new();
    for (step, op) in ops.iter().enumerate() {
        let event = to_event(&engine, op);
        let before = engine.snapshot();
        match engine.apply(&event) {
            Ok(()) => {
                if let Event::Schedule(_) = event {
                    prop_assert!(
                        engine.pending_score() >= before.pending_score - 1e-9,
                        "pending score dropped on a schedule: {} -> {}",
                        before.pending_score,
                        engine.pending_score()
                    );
                }
            }
            Err(e) => {
                prop_assert!(engine.snapshot() == before, "refused event {event:?} ({e}) changed the state");
            }
        }
        let oracle = recompute_engine(&mut vs, &engine);
        if let Err(msg) = check_engine(&engine, &oracle, 1e-4) {
            return Err(TestCaseError::fail(format!("after step {step} ({event:?}): {msg}")));
        }
        for entry in engine.requested_ranking().chain(engine.pending_ranking()) {
            prop_assert!(entry.contribution >= 0.0);
        }
        // Suggestions name ranked observations.
        if let Some(id) = engine.suggest_add() {
            prop_assert_eq!(engine.state(id), Some(ObsState::Requested));
        } else {
            prop_assert_eq!(engine.counts().requested, 0);
        }
        if let Some(id) = engine.suggest_shed() {
            prop_assert_eq!(engine.state(id), Some(ObsState::Pending));
        } else {
            prop_assert_eq!(engine.counts().pending, 0);
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn incremental_equals_from_scratch_on_random_terrain(
        seed in any::<u64>(),
        rows in 16usize..30,
        cols in 16usize..30,
        nan in prop_oneof![Just(0.0), Just(0.03)],
        config in config(),
        ops in proptest::collection::vec(op(), 10..45),
    ) {
        run(random_terrain(rows, cols, seed, nan), config, &ops)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]

    #[test]
    fn incremental_equals_from_scratch_on_real_terrain(
        which in 0usize..3,
        config in config(),
        ops in proptest::collection::vec(op(), 10..40),
    ) {
        // Rover-scale reinterpretations (0.5 m cells, heights scaled alike) of the shared DEMs.
        let terrain = match which {
            0 => real_terrain("volcano_maungawhau_10m", 0.5, 40, 40),
            1 => real_terrain("bci_bei_elev_5m", 0.5, 40, 48),
            _ => real_terrain("jacksboro_tm_90m_330x330", 0.5, 40, 40),
        };
        run(terrain, config, &ops)?;
    }
}
