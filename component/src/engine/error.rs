//! The engine's errors: [`BuildError`] for [`super::CoverageEngine::new`] and [`EventError`]
//! for [`super::CoverageEngine::apply`], each variant naming the input field at fault, both
//! with a fieldless [`EngineErrorKind`] whose discriminants are the stable wire error codes.

use super::grid::CellWindow;
use super::lifecycle::ObsState;
use super::math::Real;

/// Stable error codes (they travel on the wire; never renumber).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u16)]
#[non_exhaustive]
pub enum EngineErrorKind {
    /// an observation with this id exists already
    DuplicateId = 1,
    /// no observation has this id
    UnknownId = 2,
    /// the lifecycle does not allow this event in the observation's state
    InvalidTransition = 3,
    /// the instrument index names no instrument
    UnknownInstrument = 4,
    /// a value that must be finite is NaN or infinite
    NonFinite = 5,
    /// a position lies outside the working grid
    OutsideGrid = 6,
    /// a patch does not lie inside the working grid
    PatchOutside = 7,
    /// a patch's value count does not match its size
    PatchLength = 8,
    /// a priority weight lies outside [0, 1] (or is NaN)
    PriorityOutOfRange = 9,
    /// a cost is not > 0
    BadCost = 10,
    /// the observer stands on an unknown (NaN) cell
    UnknownGround = 11,
    /// anything else (construction problems, capacity)
    Other = 99,
}

impl EngineErrorKind {
    /// The wire code.
    pub const fn code(self) -> u16 {
        self as u16
    }
}

/// Why an event was refused ([`super::CoverageEngine::apply`]). On error nothing changed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EventError {
    /// `Add` with an id that exists.
    #[error("observation {id} exists already")]
    DuplicateId {
        /// the id
        id: u32,
    },
    /// An event names an id that does not exist.
    #[error("no observation has id {id}")]
    UnknownId {
        /// the id
        id: u32,
    },
    /// The lifecycle forbids the event in the current state.
    #[error("observation {id} is {state}: {event} is not allowed")]
    InvalidTransition {
        /// the id
        id: u32,
        /// its current state
        state: ObsState,
        /// the refused event
        event: &'static str,
    },
    /// The instrument index is out of range.
    #[error("instrument {instrument} does not exist (the engine has {count})")]
    UnknownInstrument {
        /// the index given
        instrument: u16,
        /// number of instruments
        count: usize,
    },
    /// A value that must be finite is not.
    #[error("{field} = {value} is not a finite number")]
    NonFinite {
        /// the field
        field: &'static str,
        /// its value
        value: Real,
    },
    /// The position is outside the working grid.
    #[error("position ({x}, {y}) is outside the working grid")]
    OutsideGrid {
        /// "x" or "y": the coordinate that leaves the grid
        field: &'static str,
        /// x, metres
        x: Real,
        /// y, metres
        y: Real,
    },
    /// A patch lies (partly) outside the grid, or is empty.
    #[error("patch {window:?} does not lie inside the {rows} x {cols} working grid")]
    PatchOutside {
        /// "row0", "col0", "rows" or "cols"
        field: &'static str,
        /// the patch's window
        window: CellWindow,
        /// grid rows
        rows: usize,
        /// grid cols
        cols: usize,
    },
    /// A patch holds the wrong number of values.
    #[error("patch of {rows} x {cols} needs {expected} values, got {actual}")]
    PatchLength {
        /// patch rows
        rows: usize,
        /// patch cols
        cols: usize,
        /// rows * cols
        expected: usize,
        /// given
        actual: usize,
    },
    /// A priority weight is outside [0, 1] or NaN.
    #[error("priority weight {value} at index {index} is outside [0, 1]")]
    PriorityOutOfRange {
        /// row-major index in the patch or grid
        index: usize,
        /// the value
        value: f32,
    },
    /// A cost is zero or negative.
    #[error("cost {cost} must be > 0")]
    BadCost {
        /// the value
        cost: Real,
    },
    /// The observer stands on an unknown cell.
    #[error("the terrain under ({x}, {y}) is unknown (NaN)")]
    UnknownGround {
        /// x, metres
        x: Real,
        /// y, metres
        y: Real,
    },
    /// The engine holds as many observations as its slot numbers allow.
    #[error("id: more than {limit} observations")]
    TooManyObservations {
        /// the most observations an engine holds
        limit: u32,
    },
    /// A patch window the grid refused for another reason.
    #[error("window: {reason}")]
    BadWindow {
        /// what is wrong
        reason: String,
    },
}

impl EventError {
    /// The stable kind (wire code).
    pub fn kind(&self) -> EngineErrorKind {
        match self {
            EventError::DuplicateId { .. } => EngineErrorKind::DuplicateId,
            EventError::UnknownId { .. } => EngineErrorKind::UnknownId,
            EventError::InvalidTransition { .. } => EngineErrorKind::InvalidTransition,
            EventError::UnknownInstrument { .. } => EngineErrorKind::UnknownInstrument,
            EventError::NonFinite { .. } => EngineErrorKind::NonFinite,
            EventError::OutsideGrid { .. } => EngineErrorKind::OutsideGrid,
            EventError::PatchOutside { .. } => EngineErrorKind::PatchOutside,
            EventError::PatchLength { .. } => EngineErrorKind::PatchLength,
            EventError::PriorityOutOfRange { .. } => EngineErrorKind::PriorityOutOfRange,
            EventError::BadCost { .. } => EngineErrorKind::BadCost,
            EventError::UnknownGround { .. } => EngineErrorKind::UnknownGround,
            EventError::TooManyObservations { .. } | EventError::BadWindow { .. } => EngineErrorKind::Other,
        }
    }

    /// The offending input field ("id", "instrument", "x", "y", "azimuth_deg", "cost", "row0",
    /// "col0", "rows", "cols", "values", ...).
    pub fn field(&self) -> &'static str {
        match self {
            EventError::DuplicateId { .. } | EventError::UnknownId { .. } | EventError::InvalidTransition { .. } => {
                "id"
            }
            EventError::UnknownInstrument { .. } => "instrument",
            EventError::NonFinite { field, .. } => field,
            EventError::OutsideGrid { field, .. } => field,
            EventError::PatchOutside { field, .. } => field,
            EventError::PatchLength { .. } | EventError::PriorityOutOfRange { .. } => "values",
            EventError::BadCost { .. } => "cost",
            EventError::UnknownGround { .. } => "x",
            EventError::TooManyObservations { .. } => "id",
            EventError::BadWindow { .. } => "window",
        }
    }
}

/// Why [`super::CoverageEngine::new`] refused its inputs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BuildError {
    /// The priority grid's size or cell differs from the terrain's.
    #[error(
        "priority: priority grid is {rows} x {cols} (cell {cell}) but the terrain is {terrain_rows} x {terrain_cols} (cell {terrain_cell})"
    )]
    PriorityGeometry {
        /// priority rows
        rows: usize,
        /// priority cols
        cols: usize,
        /// priority cell size, metres
        cell: Real,
        /// terrain rows
        terrain_rows: usize,
        /// terrain cols
        terrain_cols: usize,
        /// terrain cell size, metres
        terrain_cell: Real,
    },
    /// A priority weight is outside [0, 1] or NaN.
    #[error("priority weight {value} at index {index} is outside [0, 1]")]
    PriorityOutOfRange {
        /// row-major index in the grid
        index: usize,
        /// the value
        value: f32,
    },
    /// A terrain post is infinite (NaN is allowed: unknown).
    #[error("terrain = {value} is not a finite number")]
    InfiniteTerrain {
        /// the value
        value: Real,
    },
    /// The grid has more rows or columns than a block bound holds (`u32`).
    #[error("terrain: the grid is {rows} x {cols}; at most {} rows and columns", u32::MAX)]
    GridTooLarge {
        /// rows
        rows: usize,
        /// cols
        cols: usize,
    },
    /// More instruments than an instrument id holds.
    #[error("instrument: more than 65536 instruments")]
    TooManyInstruments,
    /// Two instruments have the same name.
    #[error("instrument: instrument name {name:?} appears twice")]
    DuplicateInstrument {
        /// the name
        name: String,
    },
    /// An instrument with a negative or non-finite mast or target height, or a field of view
    /// outside (0, 360] degrees.
    #[error("instrument: instrument {name:?} has a bad mast height, target height or fov")]
    BadInstrument {
        /// the name
        name: String,
    },
}

impl BuildError {
    /// The stable kind (wire code).
    pub fn kind(&self) -> EngineErrorKind {
        match self {
            BuildError::PriorityOutOfRange { .. } => EngineErrorKind::PriorityOutOfRange,
            BuildError::InfiniteTerrain { .. } => EngineErrorKind::NonFinite,
            _ => EngineErrorKind::Other,
        }
    }

    /// The input at fault ("priority", "values" for a weight, "terrain" or "instrument").
    pub fn field(&self) -> &'static str {
        match self {
            BuildError::PriorityGeometry { .. } => "priority",
            BuildError::PriorityOutOfRange { .. } => "values",
            BuildError::InfiniteTerrain { .. } | BuildError::GridTooLarge { .. } => "terrain",
            BuildError::TooManyInstruments
            | BuildError::DuplicateInstrument { .. }
            | BuildError::BadInstrument { .. } => "instrument",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_keep_their_wire_codes() {
        let codes = [
            (EngineErrorKind::DuplicateId, 1),
            (EngineErrorKind::UnknownId, 2),
            (EngineErrorKind::InvalidTransition, 3),
            (EngineErrorKind::UnknownInstrument, 4),
            (EngineErrorKind::NonFinite, 5),
            (EngineErrorKind::OutsideGrid, 6),
            (EngineErrorKind::PatchOutside, 7),
            (EngineErrorKind::PatchLength, 8),
            (EngineErrorKind::PriorityOutOfRange, 9),
            (EngineErrorKind::BadCost, 10),
            (EngineErrorKind::UnknownGround, 11),
            (EngineErrorKind::Other, 99),
        ];
        for (k, c) in codes {
            assert_eq!(k.code(), c);
        }
        assert_eq!(EventError::BadCost { cost: -1.0 }.field(), "cost");
        assert_eq!(EventError::NonFinite { field: "azimuth_deg", value: f64::NAN }.field(), "azimuth_deg");
    }
}
