//! The engine contract the host codes against (the engine's vocabulary, whose semantics the
//! engine's module docs state): observation ids and specs, lifecycle states, events, ranking
//! entries and grids, re-exported from `covrank_component::engine` so the host names them in
//! one place.

pub use covrank_component::engine::{
    CellWindow, EngineConfig, Event, Grid, GridGeometry, GridPatch, InstrumentId, ObsId, ObsState, ObservationSpec,
    Point2, RankBy, RankEntry, Real, ShedMode,
};
