//! The one interface the planner sees: [`CoverageRanker`].
//!
//! A ranker takes the host's events (observation added, scheduled, committed, executed, ...,
//! terrain and priority patches) and keeps the latest [`RankingView`]: the scores of the executed
//! and pending coverage matrices, the requested observations best first, the pending ones worst
//! first, the service's probabilistic suggestions and an upper bound. The same planner runs over
//! the in-process engine (comparison runs, tests) and over the iceoryx2 service (the demo).
//!
//! This is the one seam: the planner sends an [`Event`], reads the latest [`RankingView`] and
//! reads E and P, nothing else. [`crate::in_process::InProcessRanker`] wraps a
//! `CoverageEngine`; [`crate::ipc::IpcRanker`] implements the same trait over the client, so the
//! comparisons (in process) and the demo (over the service) run the very same planner code.

use crate::contract::{Event, Grid, GridGeometry, ObsId, ObsState, RankEntry};

/// Why an event was not applied. On any error the ranker's state is unchanged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RankerError {
    /// The engine refused the event (unknown id, invalid transition, bad patch, ...).
    #[error("event refused: {message} (error code {code}, field {field:?})")]
    Rejected {
        /// the stable wire error code (`EngineErrorKind` discriminant)
        code: u16,
        /// the offending input field
        field: String,
        /// a human-readable reason
        message: String,
    },
    /// The transport to the service failed (service gone, timeout, ...).
    #[error("transport to the coverage service failed: {0}")]
    Transport(String),
}

/// The latest answer of the ranker, valid after the last successful [`CoverageRanker::send`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RankingView {
    /// how many events have been applied (the last applied sequence number)
    pub applied: u64,
    /// score(E): coverage of the executed observations
    pub executed_score: f64,
    /// score(P): coverage of executed + pending + committed observations
    pub pending_score: f64,
    /// pending_score + the k largest requested contributions (k fixed by the ranker)
    pub upper_bound: f64,
    /// the service's probabilistic pick of a requested observation to add
    pub suggested_add: Option<ObsId>,
    /// the service's probabilistic pick of a pending observation to shed
    pub suggested_shed: Option<ObsId>,
    /// requested observations by c(o, P), highest first (possibly only the top K)
    pub requested: Vec<RankEntry>,
    /// pending (uncommitted) observations by c(o, E), lowest first (possibly only the bottom K)
    pub pending: Vec<RankEntry>,
}

impl RankingView {
    /// The requested entry of `id`, if it is in the (possibly truncated) list.
    pub fn requested_entry(&self, id: ObsId) -> Option<&RankEntry> {
        self.requested.iter().find(|e| e.id == id)
    }
    /// The pending entry of `id`, if it is in the (possibly truncated) list.
    pub fn pending_entry(&self, id: ObsId) -> Option<&RankEntry> {
        self.pending.iter().find(|e| e.id == id)
    }
}

/// A coverage-ranking service as the planner sees it.
pub trait CoverageRanker {
    /// A short name for reports ("in-process", "iceoryx2").
    fn name(&self) -> &'static str;
    /// Sends one event and waits until its answer (and the ranking that follows it) arrived.
    fn send(&mut self, event: &Event) -> Result<(), RankerError>;
    /// The ranking after the last applied event.
    fn view(&self) -> &RankingView;
    /// The working grid (terrain patches are given in its rows and columns).
    fn geometry(&self) -> GridGeometry;
    /// A copy of the executed coverage matrix E.
    fn executed_matrix(&mut self) -> Result<Grid<f32>, RankerError>;
    /// A copy of the pending coverage matrix P.
    fn pending_matrix(&mut self) -> Result<Grid<f32>, RankerError>;
    /// The ranker's idea of an observation's state, when it can tell (`None`: unknown id or not
    /// answerable over this transport).
    fn state(&self, id: ObsId) -> Option<ObsState>;
}
