//! The engine: the algorithms of the paper, pure Rust, no I/O beyond reading input files and
//! never iceoryx2 (the service wraps it).
//!
//! * [`grid`]: row-major grids with map-frame geometry, patches.
//! * [`terrain`]: DEM readers (GeoTIFF, ESRI ASCII, raw `.f32` + `.json`), height frame,
//!   downsampling, the synthetic site generator.
//! * [`visibility`]: line of sight, the R3 definition and the production algorithm.
//! * [`instrument`], [`priority`], [`overlay`], [`coverage`]: the observation model and the
//!   coverage matrices; [`coverage_engine`]: the façade ([`CoverageEngine`]) with incremental
//!   updates over a [`spatial_index`]; [`event`]: what a host tells it and what it reports;
//!   [`error`]: why it refuses; [`lifecycle`], [`ranking`] and [`rank_index`]: states, keys
//!   and the ordered rankings; [`oracle`]: the from-scratch recomputation; [`optimum`]: greedy
//!   and exact selection; [`scenario`]: the scenario file; [`parallel`]: the thread count of
//!   the bulk work (bit-identical on any count).
#![forbid(unsafe_code)]

pub mod grid;
pub mod math;
pub mod terrain;
pub mod visibility;

pub mod coverage;
pub mod coverage_engine;
pub mod error;
pub mod event;
pub mod instrument;
pub mod lifecycle;
pub mod optimum;
pub mod oracle;
pub mod overlay;
pub mod parallel;
pub mod prefetch;
pub mod priority;
pub mod rank_index;
pub mod ranking;
pub mod scenario;
pub mod spatial_index;

pub use coverage_engine::{BatchError, CoverageEngine, EngineViewshed};
pub use error::{BuildError, EngineErrorKind, EventError};
pub use event::{EngineSnapshot, Event, InstrumentId, ObsId, ObservationSpec, StateCounts, WorkCounters};
pub use grid::{CellWindow, Grid, GridGeometry, GridPatch};
pub use instrument::{FieldOfView, Instrument, InstrumentSpec, Knot, QualityProfile};
pub use lifecycle::ObsState;
pub use math::{Point2, Real};
pub use parallel::{Threads, Workers};
pub use ranking::{EngineConfig, RankBy, RankEntry, ShedMode};
pub use scenario::{Scenario, ScenarioError};
