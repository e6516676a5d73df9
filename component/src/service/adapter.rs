//! The engine surface the service needs, as one small trait, so the event loop, the edge
//! validation and the tests do not depend on more of the engine than they use.
//!
//! [`RankingEngine`] mirrors the façade of `engine_api.md`; its errors arrive as a [`Rejection`]
//! (wire code + offending field), which is all the answer needs. The in-crate tests implement it
//! with a tiny single-cell engine to test the transport alone.

pub use crate::engine::{
    CoverageEngine, Event, InstrumentId, ObsId, ObsState, ObservationSpec, RankEntry, StateCounts,
};
use crate::engine::{Grid, GridGeometry};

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
    /// E's version: moves on exactly when E changes ([`CoverageEngine::executed_version`])
    fn executed_version(&self) -> u64;
    /// P's version, likewise
    fn pending_version(&self) -> u64;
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

impl RankingEngine for CoverageEngine {
    fn apply(&mut self, event: &Event) -> Result<(), Rejection> {
        CoverageEngine::apply(self, event).map_err(|e| Rejection {
            code: e.kind() as u16,
            field: e.field(),
            message: e.to_string(),
        })
    }
    fn executed_score(&self) -> f64 {
        CoverageEngine::executed_score(self)
    }
    fn executed_version(&self) -> u64 {
        CoverageEngine::executed_version(self)
    }
    fn pending_version(&self) -> u64 {
        CoverageEngine::pending_version(self)
    }
    fn pending_score(&self) -> f64 {
        CoverageEngine::pending_score(self)
    }
    fn requested_ranking(&self) -> impl Iterator<Item = RankEntry> + '_ {
        CoverageEngine::requested_ranking(self)
    }
    fn pending_ranking(&self) -> impl Iterator<Item = RankEntry> + '_ {
        CoverageEngine::pending_ranking(self)
    }
    fn upper_bound(&self, k: usize) -> f64 {
        CoverageEngine::upper_bound(self, k)
    }
    fn suggest_add(&mut self) -> Option<ObsId> {
        CoverageEngine::suggest_add(self)
    }
    fn suggest_shed(&mut self) -> Option<ObsId> {
        CoverageEngine::suggest_shed(self)
    }
    fn executed_matrix(&self) -> &Grid<f32> {
        CoverageEngine::executed_matrix(self)
    }
    fn pending_matrix(&self) -> &Grid<f32> {
        CoverageEngine::pending_matrix(self)
    }
    fn geometry(&self) -> &GridGeometry {
        CoverageEngine::geometry(self)
    }
    fn instrument_count(&self) -> usize {
        self.instruments().len()
    }
    fn counts(&self) -> StateCounts {
        CoverageEngine::counts(self)
    }
}
