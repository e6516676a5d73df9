//! The engine's public vocabulary: what a host tells it ([`Event`], [`ObservationSpec`]) and
//! what it reports besides the rankings ([`StateCounts`], [`WorkCounters`], [`EngineSnapshot`]).

use super::grid::{Grid, GridPatch};
use super::lifecycle::ObsState;
use super::math::{Point2, Real};
use super::overlay::Overlay;
use super::ranking::RankEntry;

/// Observation id (host-chosen, unique).
pub type ObsId = u32;
/// Index into the engine's instrument list.
pub type InstrumentId = u16;

/// A new observation.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationSpec {
    /// unique id
    pub id: ObsId,
    /// index into [`super::CoverageEngine::instruments`]
    pub instrument: InstrumentId,
    /// map frame (x east, y north), metres
    pub position: Point2,
    /// FOV centre, degrees clockwise from north
    pub azimuth_deg: Real,
    /// > 0 and finite; 1.0 when the host gives none
    pub cost: Real,
}

/// What the host tells the engine.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// new observation, state requested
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
    /// any state but executed -> gone
    Withdraw(ObsId),
    /// new working-grid elevations (NaN allowed = unknown; infinities refused)
    TerrainPatch(GridPatch<f32>),
    /// new weights, each in [0, 1]
    PriorityPatch(GridPatch<f32>),
}

/// Cumulative work done by incremental updates (for benchmarks and tests: the work of an event
/// must not grow with the number of observations at constant overlap density).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WorkCounters {
    /// contributions computed in full (a sum over the whole block)
    pub full_rescores: u64,
    /// contributions moved by a delta over an intersection
    pub delta_rescores: u64,
    /// cells read by those computations
    pub cells: u64,
}

/// Number of observations per state.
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

impl StateCounts {
    /// The count of observations in state `s`.
    fn of_mut(&mut self, s: ObsState) -> &mut usize {
        match s {
            ObsState::Requested => &mut self.requested,
            ObsState::Pending => &mut self.pending,
            ObsState::Committed => &mut self.committed,
            ObsState::Executed => &mut self.executed,
        }
    }

    /// One more observation in state `s`.
    pub(crate) fn enter(&mut self, s: ObsState) {
        *self.of_mut(s) += 1;
    }

    /// One observation fewer in state `s`.
    pub(crate) fn leave(&mut self, s: ObsState) {
        *self.of_mut(s) -= 1;
    }
}

/// A comparable picture of the whole engine state (for tests and debugging). Equality compares
/// grids bit for bit, so unknown (NaN) terrain cells compare equal to themselves.
#[derive(Debug, Clone)]
pub struct EngineSnapshot {
    /// terrain
    pub terrain: Grid<f32>,
    /// priority
    pub priority: Grid<f32>,
    /// E
    pub executed: Grid<f32>,
    /// P
    pub pending: Grid<f32>,
    /// score(E)
    pub executed_score: f64,
    /// score(P)
    pub pending_score: f64,
    /// (spec, state, contribution, overlay), by id
    pub observations: Vec<(ObservationSpec, ObsState, f64, Overlay)>,
    /// requested ranking
    pub requested: Vec<RankEntry>,
    /// pending ranking
    pub pending_ranking: Vec<RankEntry>,
}

pub(crate) fn same_bits(a: &Grid<f32>, b: &Grid<f32>) -> bool {
    a.geometry() == b.geometry() && a.data().iter().zip(b.data()).all(|(x, y)| x.to_bits() == y.to_bits())
}

impl PartialEq for EngineSnapshot {
    fn eq(&self, o: &Self) -> bool {
        same_bits(&self.terrain, &o.terrain)
            && same_bits(&self.priority, &o.priority)
            && same_bits(&self.executed, &o.executed)
            && same_bits(&self.pending, &o.pending)
            && self.executed_score.to_bits() == o.executed_score.to_bits()
            && self.pending_score.to_bits() == o.pending_score.to_bits()
            && self.observations == o.observations
            && self.requested == o.requested
            && self.pending_ranking == o.pending_ranking
    }
}
