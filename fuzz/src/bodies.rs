//! The bodies of the fuzz targets: each feeds one parser arbitrary bytes through its in-memory
//! entry point and checks what it returns. A parser may refuse anything; it may not panic, abort
//! or return a grid that breaks its own promises. `fuzz/fuzz_targets/*` run them under libFuzzer;
//! the workspace test `tests/fuzz_corpus.rs` runs them over the seeds on stable.

use covrank_component::engine::grid::Grid;
use covrank_component::engine::scenario::Scenario;
use covrank_component::engine::terrain::geotiff::read_geotiff_bytes;
use covrank_component::engine::terrain::{DemLimits, read_ascii_grid_bytes, read_raw_f32_bytes};

/// A small cell limit, so a claim the parsers accept costs little memory and time per input.
pub const LIMITS: DemLimits = DemLimits { max_cells: 1 << 20 };

/// What every accepted grid promises: within the limit, a usable geometry, no infinite sample
/// (unknown cells are NaN).
fn check_grid(grid: &Grid<f32>) {
    let g = grid.geometry();
    assert!(g.len() <= LIMITS.max_cells && g.len() == grid.data().len());
    assert!(g.cell_size.is_finite() && g.cell_size > 0.0);
    assert!(g.origin_x.is_finite() && g.origin_y.is_finite());
    assert!(grid.data().iter().all(|v| !v.is_infinite()));
}

/// A GeoTIFF file.
pub fn geotiff(data: &[u8]) {
    if let Ok(grid) = read_geotiff_bytes(data, &LIMITS) {
        check_grid(&grid);
    }
}

/// An ESRI ASCII grid file.
pub fn ascii_grid(data: &[u8]) {
    if let Ok(grid) = read_ascii_grid_bytes(data, &LIMITS) {
        check_grid(&grid);
    }
}

/// A raw DEM: the sidecar's JSON, a NUL byte, then the `.f32` data (no NUL: all sidecar).
pub fn raw_sidecar(data: &[u8]) {
    let (sidecar, samples) = match data.iter().position(|&b| b == 0) {
        Some(at) => (&data[..at], &data[at + 1..]),
        None => (data, &[][..]),
    };
    if let Ok(grid) = read_raw_f32_bytes(sidecar, samples, &LIMITS) {
        check_grid(&grid);
        assert_eq!(grid.data().len() * 4, samples.len());
    }
}

/// A scenario file, as TOML and as JSON; an accepted one also has its instruments checked.
pub fn scenario(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    for s in [Scenario::from_toml_str(text), Scenario::from_json_str(text)].into_iter().flatten() {
        let _ = s.instruments();
    }
}

// ---------------------------------------------------------------------------------------------
// The service's decoders: what a host sends (the edge) and what a restart reads (journal,
// snapshot). Whatever they accept is applied to a small engine, which must answer it (refusing
// is fine) without panicking.

use std::sync::OnceLock;

use covrank_component::engine::math::Point2;
use covrank_component::service::adapter::{CoverageEngine, Event, ObservationSpec, RankingEngine};
use covrank_component::service::edge::{EdgeContext, decode_event, decode_grid, decode_request};
use covrank_component::service::journal::{self, Entry};
use covrank_component::service::snapshot::{self, DurableEngine};
use covrank_ipc_types as wire;
use zerocopy::FromBytes;

/// The site the service decoders are fuzzed against: 24 x 24 cells of 0.5 m, two instruments,
/// three observations (one of them scheduled).
pub const FUZZ_SITE: &str = r#"
terrain = { dem = "synthetic:craters?seed=3&size=24&cell=0.5", downsample = 1, height_frame = "z_up" }
priority = { default = 0.7, regions = [{ x_min = 0.0, y_min = 0.0, x_max = 6.0, y_max = 6.0, weight = 0.3 }] }
instrument = [
  { name = "navcam", mast_height = 1.5, fov_deg = 360.0, r0 = 0.6, r1 = 3.0, q1 = 0.5, r2 = 5.0, q_spread = 0.2 },
  { name = "pancam", mast_height = 1.5, fov_deg = 16.0, r0 = 1.0, r1 = 6.0, q1 = 0.5, r2 = 9.0, q_spread = 0.2 },
]
observation = [
  { id = 1, instrument = "navcam", x = 4.0, y = 4.0 },
  { id = 2, instrument = "pancam", x = 8.0, y = 6.0, azimuth_deg = 45.0 },
  { id = 3, instrument = "navcam", x = 9.0, y = 9.0 },
]
"#;

/// A fresh engine on [`FUZZ_SITE`] (built per input, so that an input's events cannot leak into
/// the next one's; the site's terrain, priority and instruments are read once).
pub fn fuzz_engine() -> CoverageEngine {
    use covrank_component::engine::Threads;
    use covrank_component::engine::instrument::Instrument;
    /// The fuzz site, read once: the scenario and its terrain, priority and instruments.
    type Site = (Scenario, Grid<f32>, Grid<f32>, Vec<Instrument>);
    static SITE: OnceLock<Site> = OnceLock::new();
    let (scenario, terrain, priority, instruments) = SITE.get_or_init(|| {
        let scenario = Scenario::from_toml_str(FUZZ_SITE).unwrap_or_else(|e| panic!("the fuzz site parses: {e}"));
        let terrain = scenario.load_terrain().unwrap_or_else(|e| panic!("the fuzz terrain: {e}"));
        let priority = scenario.load_priority(terrain.geometry()).unwrap_or_else(|e| panic!("the fuzz priority: {e}"));
        let instruments = scenario.instruments().unwrap_or_else(|e| panic!("the fuzz instruments: {e}"));
        (scenario, terrain, priority, instruments)
    });
    let mut engine = CoverageEngine::new(terrain.clone(), priority.clone(), instruments.clone(), Default::default())
        .unwrap_or_else(|e| panic!("the fuzz site builds: {e}"))
        .with_threads(Threads::SERIAL);
    let mut events: Vec<Event> = scenario
        .observation
        .iter()
        .map(|o| {
            Event::Add(ObservationSpec {
                id: o.id,
                instrument: engine.instrument_id(&o.instrument).unwrap_or_else(|| panic!("{} is known", o.instrument)),
                position: Point2::new(o.x, o.y),
                azimuth_deg: o.azimuth_deg,
                cost: o.cost,
            })
        })
        .collect();
    events.push(Event::Schedule(3));
    if let Err(e) = engine.apply_batch(&events) {
        panic!("the fuzz site's observations apply: {e:?}");
    }
    engine
}

/// What the service's edge knows of `engine`.
pub fn context(engine: &CoverageEngine) -> EdgeContext {
    EdgeContext { geometry: *RankingEngine::geometry(engine), instruments: RankingEngine::instruments(engine).len() }
}

/// An event the edge accepted: the engine answers it, and its scores stay finite.
fn apply_accepted(engine: &mut CoverageEngine, event: &Event) {
    if RankingEngine::apply(engine, event).is_ok() {
        let (e, p) = (engine.executed_score(), engine.pending_score());
        assert!(e.is_finite() && p.is_finite(), "scores {e} / {p} after {event:?}");
    }
}

/// The edge's observation-event and request decoders: an `ObservationEvent` (56 bytes), then a
/// `Request` (24 bytes); each decoded value that passes is applied.
pub fn wire_event(data: &[u8]) {
    let mut engine = fuzz_engine();
    let ctx = context(&engine);
    let Ok((ev, rest)) = wire::ObservationEvent::read_from_prefix(data) else { return };
    if let Ok(event) = decode_event(&ev, &ctx) {
        if let Event::Add(s) = &event {
            assert!(s.position.x.is_finite() && s.position.y.is_finite() && s.azimuth_deg.is_finite());
            assert!(s.cost.is_finite() && s.cost > 0.0, "cost {}", s.cost);
            assert!(usize::from(s.instrument) < ctx.instruments);
        }
        apply_accepted(&mut engine, &event);
    }
    if let Ok((r, _)) = wire::Request::read_from_prefix(rest) {
        let _ = decode_request(&r);
    }
}

/// A grid sample's values: the bytes after its header as little-endian `f32`s (a last partial
/// value dropped).
pub fn grid_values(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
}

/// The edge's grid decoder: a `GridHeader` (56 bytes), then little-endian `f32` values.
pub fn wire_grid(data: &[u8]) {
    let mut engine = fuzz_engine();
    let ctx = context(&engine);
    let Ok((h, rest)) = wire::GridHeader::read_from_prefix(data) else { return };
    let values = grid_values(rest);
    let Ok(event) = decode_grid(&h, &values, &ctx) else { return };
    let g = ctx.geometry;
    match &event {
        Event::TerrainPatch(p) | Event::PriorityPatch(p) => {
            let w = p.window;
            assert!(w.rows > 0 && w.cols > 0 && w.row0 + w.rows <= g.rows && w.col0 + w.cols <= g.cols, "{w:?}");
            assert_eq!(p.values.len(), w.rows * w.cols);
            if matches!(event, Event::PriorityPatch(_)) {
                assert!(p.values.iter().all(|v| (0.0..=1.0).contains(v)));
            } else {
                assert!(p.values.iter().all(|v| !v.is_infinite()));
            }
        }
        other => panic!("a grid decoded into {other:?}"),
    }
    apply_accepted(&mut engine, &event);
}

/// The journal reader: `data` as a segment file (framed records, possibly torn), and `data` as
/// one record's payload; every applied event decoded is replayed.
pub fn journal(data: &[u8]) {
    let (entries, valid) = journal::parse(data);
    assert!(valid <= data.len());
    let mut engine = fuzz_engine();
    for entry in entries.iter().chain(journal::decode_record(data).as_ref()) {
        if let Entry::Applied { event, .. } = entry
            && let Some(event) = event.event()
        {
            apply_accepted(&mut engine, &event);
        }
    }
}

/// The snapshot reader: `data` as a snapshot file and as its payload; a decoded snapshot is
/// rebuilt on the fuzz site (a rebuild may refuse it, never panic).
pub fn snapshot(data: &[u8]) {
    let engine = fuzz_engine();
    for snap in [snapshot::decode(data), snapshot::decode_payload(data)].into_iter().flatten() {
        if let Ok(rebuilt) = engine.rebuild(&snap.engine, snap.seed) {
            assert!(rebuilt.executed_score().is_finite() && rebuilt.pending_score().is_finite());
        }
    }
}
