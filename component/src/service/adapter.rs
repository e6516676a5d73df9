//! The engine surface the service needs, as one small trait, so the event loop, the edge
//! validation and the tests do not depend on more of the engine than they use.
//!
//! [`RankingEngine`] mirrors the façade of `engine_api.md`; its errors arrive as a [`Rejection`]
//! (wire code + offending field), which is all the answer needs.

use crate::engine::grid::{Grid, GridGeometry};

pub use contract::*;

/// Why the engine refused an event (nothing changed).
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    /// wire error code (`covrank_ipc_types::ERR_*`; engine kinds keep their discriminants)
    pub code: u16,
    /// the offending input field ("id", "x", "values", ...)
    pub field: &'static str,
    /// human-readable reason, for the log
    pub message: String,
}

/// What the service asks of an engine. Implemented by the real `CoverageEngine`.
pub trait RankingEngine {
    /// Applies one event atomically: on `Err` nothing changed.
    fn apply(&mut self, event: &Event) -> Result<(), Rejection>;
    /// score(E)
    fn executed_score(&self) -> f64;
    /// score(P)
    fn pending_score(&self) -> f64;
    /// Requested observations, best first.
    fn requested_ranking(&self) -> impl Iterator<Item = RankEntry> + '_;
    /// Pending observations, first to shed first.
    fn pending_ranking(&self) -> impl Iterator<Item = RankEntry> + '_;
    /// pending score + the k largest requested contributions
    fn upper_bound(&self, k: usize) -> f64;
    /// seeded probabilistic pick to add
    fn suggest_add(&mut self) -> Option<ObsId>;
    /// seeded probabilistic pick to shed
    fn suggest_shed(&mut self) -> Option<ObsId>;
    /// executed coverage E
    fn executed_matrix(&self) -> &Grid<f32>;
    /// pending coverage P
    fn pending_matrix(&self) -> &Grid<f32>;
    /// working-grid geometry
    fn geometry(&self) -> &GridGeometry;
    /// number of instruments (valid indices are `0..n`)
    fn instrument_count(&self) -> usize;
    /// observations per state
    fn counts(&self) -> StateCounts;
}

/// Stand-ins for the engine façade types of `engine_api.md`, replaced by re-exports of
/// `crate::engine` once the engine lands.
mod contract {
    use crate::engine::grid::GridPatch;
    use crate::engine::math::{Point2, Real};

    /// Observation id.
    pub type ObsId = u32;
    /// Index into the engine's instrument list.
    pub type InstrumentId = u16;

    /// A new observation.
    #[derive(Debug, Clone, PartialEq)]
    pub struct ObservationSpec {
        /// id
        pub id: ObsId,
        /// instrument index
        pub instrument: InstrumentId,
        /// map-frame position
        pub position: Point2,
        /// FOV centre, degrees clockwise from north
        pub azimuth_deg: Real,
        /// cost, > 0
        pub cost: Real,
    }

    /// Lifecycle state.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    #[repr(u8)]
    pub enum ObsState {
        /// requested
        Requested = 0,
        /// pending
        Pending = 1,
        /// committed
        Committed = 2,
        /// executed
        Executed = 3,
    }

    /// An engine event.
    #[derive(Debug, Clone, PartialEq)]
    pub enum Event {
        /// new observation
        Add(ObservationSpec),
        /// requested -> pending
        Schedule(ObsId),
        /// pending -> requested
        Unschedule(ObsId),
        /// pending -> committed
        Commit(ObsId),
        /// committed -> executed
        Execute(ObsId),
        /// committed -> requested
        Rescind(ObsId),
        /// any but executed -> gone
        Withdraw(ObsId),
        /// new elevations
        TerrainPatch(GridPatch<f32>),
        /// new priority weights
        PriorityPatch(GridPatch<f32>),
    }

    /// One ranked observation.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct RankEntry {
        /// id
        pub id: ObsId,
        /// contribution
        pub contribution: f64,
        /// state
        pub state: ObsState,
        /// cost
        pub cost: f64,
    }

    /// Observations per state.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
    pub struct StateCounts {
        /// requested
        pub requested: usize,
        /// pending
        pub pending: usize,
        /// committed
        pub committed: usize,
        /// executed
        pub executed: usize,
    }
}
