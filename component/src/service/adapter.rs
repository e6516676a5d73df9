//! The engine surface the service needs, as one small trait, so the event loop, the edge
//! validation and the tests do not depend on more of the engine than they use.
//!
//! [`RankingEngine`] mirrors the façade of [`CoverageEngine`]; its errors arrive as a
//! [`Rejection`] (wire code + offending field), which is all the answer needs. The in-crate tests
//! implement it with a tiny single-cell engine to test the transport alone.

use covrank_ipc_types::ErrorCode;

use crate::engine::{CellWindow, Grid, GridGeometry};
pub use crate::engine::{
    CoverageEngine, EngineErrorKind, Event, Instrument, InstrumentId, ObsId, ObsState, ObservationSpec, RankEntry,
    StateCounts,
};

/// The wire code of an engine error kind: the one mapping, exhaustive, so a new engine kind does
/// not compile until it has a code.
pub const fn wire_code(kind: EngineErrorKind) -> ErrorCode {
    match kind {
        EngineErrorKind::DuplicateId => ErrorCode::DuplicateId,
        EngineErrorKind::UnknownId => ErrorCode::UnknownId,
        EngineErrorKind::InvalidTransition => ErrorCode::InvalidTransition,
        EngineErrorKind::UnknownInstrument => ErrorCode::UnknownInstrument,
        EngineErrorKind::NonFinite => ErrorCode::NonFinite,
        EngineErrorKind::OutsideGrid => ErrorCode::OutsideGrid,
        EngineErrorKind::PatchOutside => ErrorCode::PatchOutside,
        EngineErrorKind::PatchLength => ErrorCode::PatchLength,
        EngineErrorKind::PriorityOutOfRange => ErrorCode::PriorityOutOfRange,
        EngineErrorKind::BadCost => ErrorCode::BadCost,
        EngineErrorKind::UnknownGround => ErrorCode::UnknownGround,
        EngineErrorKind::Other => ErrorCode::Other,
    }
}

/// Why the engine refused an event (nothing changed).
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    /// wire error code
    pub code: ErrorCode,
    /// the offending input field ("id", "x", "values", ...)
    pub field: &'static str,
    /// human-readable reason, for the log
    pub message: String,
}

/// What the service asks of an engine. Implemented by the real `CoverageEngine`.
pub trait RankingEngine {
    /// Applies one event atomically: on `Err` nothing changed.
    fn apply(&mut self, event: &Event) -> Result<(), Rejection>;
    /// After an observation event applied: for E and for P, a window holding every cell of it
    /// the event changed (at most its observation's block, a withdrawn one's as it was); `None`
    /// after a patch (it may change them anywhere).
    fn last_event_windows(&self) -> [Option<CellWindow>; 2];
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
    /// The first `k` of each ranking (requested, then pending), each given to `put`; returns
    /// how many are requested.
    fn ranked_entries(&self, k: usize, mut put: impl FnMut(RankEntry)) -> usize {
        let requested = self.requested_ranking().take(k).map(&mut put).count();
        self.pending_ranking().take(k).for_each(put);
        requested
    }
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
    /// the instrument catalogue (valid indices are `0..len`)
    fn instruments(&self) -> &[Instrument];
    /// the block of observation `id` (where its events can change E and P), if it is live
    fn block(&self, id: ObsId) -> Option<CellWindow>;
    /// observations per state
    fn counts(&self) -> StateCounts;
    /// the ids of the live observations
    fn live_ids(&self) -> Vec<ObsId>;
}

impl RankingEngine for CoverageEngine {
    fn apply(&mut self, event: &Event) -> Result<(), Rejection> {
        CoverageEngine::apply(self, event).map_err(|e| Rejection {
            code: wire_code(e.kind()),
            field: e.field(),
            message: e.to_string(),
        })
    }
    fn executed_score(&self) -> f64 {
        CoverageEngine::executed_score(self)
    }
    fn last_event_windows(&self) -> [Option<CellWindow>; 2] {
        CoverageEngine::last_event_windows(self)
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
    fn ranked_entries(&self, k: usize, put: impl FnMut(RankEntry)) -> usize {
        CoverageEngine::ranked_entries(self, k, put)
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
    fn instruments(&self) -> &[Instrument] {
        CoverageEngine::instruments(self)
    }
    fn block(&self, id: ObsId) -> Option<CellWindow> {
        self.overlay(id).map(|o| o.window)
    }
    fn counts(&self) -> StateCounts {
        CoverageEngine::counts(self)
    }
    fn live_ids(&self) -> Vec<ObsId> {
        self.observations().into_iter().map(|(s, _)| s.id).collect()
    }
}
