//! The engine contract the host codes against (`engine_api.md`): observation ids and specs,
//! lifecycle states, events and ranking entries.
//!
//! Until the engine façade lands this module mirrors its types one for one; afterwards it only
//! re-exports them, so nothing else in the host changes.

pub use covrank_component::engine::grid::{CellWindow, Grid, GridGeometry, GridPatch};
pub use covrank_component::engine::math::{Point2, Real};

/// Observation id, unique per engine.
pub type ObsId = u32;
/// Index into the engine's instrument list.
pub type InstrumentId = u16;

/// An observation as the engine sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationSpec {
    /// unique id
    pub id: ObsId,
    /// which instrument
    pub instrument: InstrumentId,
    /// map frame, metres
    pub position: Point2,
    /// FOV centre, clockwise from north
    pub azimuth_deg: Real,
    /// > 0 and finite; 1.0 when the host gives none
    pub cost: Real,
}

/// The lifecycle of Fig. 3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum ObsState {
    /// known, not in the plan
    Requested = 0,
    /// in the plan
    Pending = 1,
    /// handed to the executive
    Committed = 2,
    /// done
    Executed = 3,
}

/// Host -> engine events.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// new observation, state Requested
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
    /// new working-grid elevations (NaN = unknown)
    TerrainPatch(GridPatch<f32>),
    /// new weights in [0, 1]
    PriorityPatch(GridPatch<f32>),
}

/// One ranked observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RankEntry {
    /// observation
    pub id: ObsId,
    /// c(o, P) for requested, c(o, E) (or removal loss) for pending
    pub contribution: f64,
    /// its state
    pub state: ObsState,
    /// its cost
    pub cost: f64,
}
