//! The integer codes of the wire and their typed enums (each declared once, by `wire_code!`), and
//! the field codes of answers.

#[cfg(doc)]
use crate::*;

// ---------------------------------------------------------------------------------------------
// Typed codes: the wire carries integers, these enums are what they mean

/// A wire integer that names no variant of a typed code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnknownCode {
    /// which code (`"event kind"`, `"grid scope"`, ...)
    pub what: &'static str,
    /// the integer received
    pub code: u32,
}

impl core::fmt::Display for UnknownCode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "unknown {} {}", self.what, self.code)
    }
}

impl std::error::Error for UnknownCode {}

/// One wire constant of a typed code, as the C header spells it (without the `COVRANK_` prefix).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CodeConstant {
    /// the constant's name (`EVENT_ADD`)
    pub name: &'static str,
    /// its value
    pub code: u32,
    /// its doc comment, one entry per line
    pub doc: &'static [&'static str],
}

/// Declares a typed code from one list of variants: each variant's wire constant (a `pub const`
/// with the variant's doc comment) and a `#[repr]` enum whose discriminants are those constants,
/// with `TryFrom<repr>`, `code()`, `name()`, `ALL` and `CONSTANTS`.
macro_rules! wire_code {
    ($(#[$meta:meta])* $name:ident: $repr:ty, $what:literal {
        $($(#[doc = $doc:literal])* $variant:ident = $code:ident = $value:literal => $text:literal,)*
    }) => {
        $(
            $(#[doc = $doc])*
            pub const $code: $repr = $value;
        )*

        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr($repr)]
        pub enum $name {
            $(#[doc = concat!("[`", stringify!($code), "`]")] $variant = $code,)*
        }

        impl $name {
            /// Every variant, in code order.
            pub const ALL: &'static [$name] = &[$($name::$variant,)*];

            /// The wire constant of every variant, in code order (the C header's `#define`s).
            pub const CONSTANTS: &'static [CodeConstant] =
                &[$(CodeConstant { name: stringify!($code), code: $value, doc: &[$($doc),*] },)*];

            /// The wire integer.
            pub const fn code(self) -> $repr {
                self as $repr
            }

            /// The name hosts and logs use.
            pub const fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $text,)*
                }
            }
        }

        impl TryFrom<$repr> for $name {
            type Error = UnknownCode;
            fn try_from(code: $repr) -> Result<Self, UnknownCode> {
                match code {
                    $($code => Ok($name::$variant),)*
                    _ => Err(UnknownCode { what: $what, code: u32::from(code) }),
                }
            }
        }

        impl From<$name> for $repr {
            fn from(v: $name) -> $repr {
                v as $repr
            }
        }

        impl core::fmt::Display for $name {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

// ---------------------------------------------------------------------------------------------
// Observation events

wire_code! {
    /// [`ObservationEvent::kind`], typed.
    EventKind: u16, "event kind" {
        /// [`ObservationEvent::kind`]: a new observation (state requested). Uses every field.
        Add = EVENT_ADD = 1 => "add",
        /// requested -> pending. Uses `id`.
        Schedule = EVENT_SCHEDULE = 2 => "schedule",
        /// pending -> requested. Uses `id`.
        Unschedule = EVENT_UNSCHEDULE = 3 => "unschedule",
        /// pending -> committed. Uses `id`.
        Commit = EVENT_COMMIT = 4 => "commit",
        /// committed -> executed. Uses `id`.
        Execute = EVENT_EXECUTE = 5 => "execute",
        /// committed -> requested. Uses `id`.
        Rescind = EVENT_RESCIND = 6 => "rescind",
        /// any state but executed -> gone. Uses `id`.
        Withdraw = EVENT_WITHDRAW = 7 => "withdraw",
    }
}

// ---------------------------------------------------------------------------------------------
// Grids

wire_code! {
    /// [`GridHeader::kind`], typed.
    GridKind: u16, "grid kind" {
        /// [`GridHeader::kind`]: working-grid elevations (metres, z up, NaN = unknown).
        Terrain = GRID_TERRAIN = 1 => "terrain",
        /// [`GridHeader::kind`]: priority weights, each in [0, 1].
        Priority = GRID_PRIORITY = 2 => "priority",
    }
}

wire_code! {
    /// [`GridHeader::scope`], typed.
    GridScope: u16, "grid scope" {
        /// [`GridHeader::scope`]: the whole working grid (`row0 = col0 = 0`, rows x cols of the grid).
        Full = GRID_FULL = 0 => "full",
        /// [`GridHeader::scope`]: a rectangle of the working grid.
        Patch = GRID_PATCH = 1 => "patch",
    }
}

// ---------------------------------------------------------------------------------------------
// Requests

wire_code! {
    /// [`Request::kind`], typed.
    RequestKind: u16, "request kind" {
        /// [`Request::kind`]: publish the full ranking (every requested and pending observation).
        FullRanking = REQUEST_FULL_RANKING = 1 => "full_ranking",
        /// [`Request::kind`]: resynchronise: this request's sequence number becomes the new baseline (no
        /// gap is reported for it), then the service republishes the full ranking and both coverage grids.
        /// The controlling host sends it when it sees a new service epoch.
        Resync = REQUEST_RESYNC = 2 => "resync",
        /// [`Request::kind`]: take control of the instance (see the crate docs); the sequence number
        /// becomes the baseline, as for a resync.
        Claim = REQUEST_CLAIM = 3 => "claim",
        /// [`Request::kind`]: publish the descriptor again.
        Descriptor = REQUEST_DESCRIPTOR = 4 => "descriptor",
        /// [`Request::kind`]: give up control (the instance is free for the next claim).
        Release = REQUEST_RELEASE = 5 => "release",
        /// [`Request::kind`]: the controlling host acknowledges the epoch of a service that restarted
        /// from its state directory ([`DESCRIPTOR_FLAG_AWAITING_ACK`]). Sent with sequence number 0 (it
        /// is outside the host's numbering and consumes none); the answer's `expected_sequence` is the
        /// first sequence number the service has not applied: the host resends its messages from there,
        /// under their original numbers. Until then every other message of that host is refused with
        /// [`ERR_EPOCH_UNACKNOWLEDGED`].
        AckEpoch = REQUEST_ACK_EPOCH = 6 => "ack_epoch",
    }
}

// ---------------------------------------------------------------------------------------------
// Answers and error codes

wire_code! {
    /// [`Answer::code`], typed.
    ErrorCode: u16, "error code" {
        /// [`Answer::code`]: applied.
        Ok = OK = 0 => "ok",
        /// An `EVENT_ADD` with an id that is already live (engine `DuplicateId`).
        DuplicateId = ERR_DUPLICATE_ID = 1 => "duplicate_id",
        /// No live observation has this id (engine `UnknownId`).
        UnknownId = ERR_UNKNOWN_ID = 2 => "unknown_id",
        /// The event is not allowed in the observation's current state (engine `InvalidTransition`).
        InvalidTransition = ERR_INVALID_TRANSITION = 3 => "invalid_transition",
        /// The instrument index is not in the service's catalogue (engine `UnknownInstrument`).
        UnknownInstrument = ERR_UNKNOWN_INSTRUMENT = 4 => "unknown_instrument",
        /// A NaN or infinite number (engine `NonFinite`).
        NonFinite = ERR_NON_FINITE = 5 => "non_finite",
        /// The position lies outside the working grid (engine `OutsideGrid`).
        OutsideGrid = ERR_OUTSIDE_GRID = 6 => "outside_grid",
        /// The patch does not lie inside the working grid (engine `PatchOutside`).
        PatchOutside = ERR_PATCH_OUTSIDE = 7 => "patch_outside",
        /// The patch holds the wrong number of values (engine `PatchLength`).
        PatchLength = ERR_PATCH_LENGTH = 8 => "patch_length",
        /// A priority weight outside [0, 1] (engine `PriorityOutOfRange`).
        PriorityOutOfRange = ERR_PRIORITY_OUT_OF_RANGE = 9 => "priority_out_of_range",
        /// The cost is not positive and finite (engine `BadCost`).
        BadCost = ERR_BAD_COST = 10 => "bad_cost",
        /// The observer stands on an unknown (NaN) terrain cell (engine `UnknownGround`).
        UnknownGround = ERR_UNKNOWN_GROUND = 11 => "unknown_ground",
        /// Another engine error (engine `Other`).
        Other = ERR_OTHER = 99 => "other",
        /// Wire only: an `EVENT_*`, `GRID_*` or `REQUEST_*` code the service does not know.
        UnknownKind = ERR_UNKNOWN_KIND = 100 => "unknown_kind",
        /// Wire only: the slice length does not equal `rows * cols` of its header.
        BadSliceLength = ERR_BAD_SLICE_LENGTH = 101 => "bad_slice_length",
        /// Wire only: the sequence number is not above the last one applied (replayed or stale).
        StaleSequence = ERR_STALE_SEQUENCE = 102 => "stale_sequence",
        /// Wire only: a full grid whose size or cell size differs from the working grid.
        BadGeometry = ERR_BAD_GEOMETRY = 103 => "bad_geometry",
        /// Wire only: a `GRID_*` scope code the service does not know.
        UnknownScope = ERR_UNKNOWN_SCOPE = 104 => "unknown_scope",
        /// Wire only: the service could not receive or decode the sample (an iceoryx2 error).
        Transport = ERR_TRANSPORT = 105 => "transport",
        /// Wire only: a claim while another host controls the instance ([`Answer::holder`] names it).
        Claimed = ERR_CLAIMED = 106 => "claimed",
        /// Wire only: a message from a host that does not control the instance (claim first);
        /// [`Answer::holder`] names the controller (0: none).
        NotController = ERR_NOT_CONTROLLER = 107 => "not_controller",
        /// Wire only: the sequence number `u64::MAX` (a counter must never wrap).
        SequenceExhausted = ERR_SEQUENCE_EXHAUSTED = 108 => "sequence_exhausted",
        /// Wire only: the host id 0 (reserved for "no host").
        BadHost = ERR_BAD_HOST = 109 => "bad_host",
        /// Wire only: an `EVENT_ADD` beyond the service's capacity: its cap of live observations or its
        /// memory budget (the answer's field is `id`; the log names the cap); nothing changed.
        Capacity = ERR_CAPACITY = 110 => "capacity",
        /// Wire only: the service restarted from its state directory and waits for the controlling host
        /// to acknowledge its epoch ([`REQUEST_ACK_EPOCH`]); `expected_sequence` is the first sequence
        /// number it has not applied. Nothing changed.
        EpochUnacknowledged = ERR_EPOCH_UNACKNOWLEDGED = 111 => "epoch_unacknowledged",
    }
}

/// [`Answer::field`]: no particular field.
pub const FIELD_NONE: u16 = 0;
/// the message's `kind`
pub const FIELD_KIND: u16 = 1;
/// `id`
pub const FIELD_ID: u16 = 2;
/// `instrument`
pub const FIELD_INSTRUMENT: u16 = 3;
/// `x`
pub const FIELD_X: u16 = 4;
/// `y`
pub const FIELD_Y: u16 = 5;
/// `azimuth_deg`
pub const FIELD_AZIMUTH_DEG: u16 = 6;
/// `cost`
pub const FIELD_COST: u16 = 7;
/// `sequence`
pub const FIELD_SEQUENCE: u16 = 8;
/// `scope` of a grid header
pub const FIELD_SCOPE: u16 = 9;
/// `rows`
pub const FIELD_ROWS: u16 = 10;
/// `cols`
pub const FIELD_COLS: u16 = 11;
/// `row0`
pub const FIELD_ROW0: u16 = 12;
/// `col0`
pub const FIELD_COL0: u16 = 13;
/// the slice values
pub const FIELD_VALUES: u16 = 14;
/// `cell_size` of a grid header
pub const FIELD_CELL_SIZE: u16 = 15;
/// `host`
pub const FIELD_HOST: u16 = 16;
/// a field without its own code (see [`Answer::field_name`])
pub const FIELD_OTHER: u16 = 99;

/// Field names and their codes, in code order.
pub const FIELD_NAMES: [(&str, u16); 17] = [
    ("", FIELD_NONE),
    ("kind", FIELD_KIND),
    ("id", FIELD_ID),
    ("instrument", FIELD_INSTRUMENT),
    ("x", FIELD_X),
    ("y", FIELD_Y),
    ("azimuth_deg", FIELD_AZIMUTH_DEG),
    ("cost", FIELD_COST),
    ("sequence", FIELD_SEQUENCE),
    ("scope", FIELD_SCOPE),
    ("rows", FIELD_ROWS),
    ("cols", FIELD_COLS),
    ("row0", FIELD_ROW0),
    ("col0", FIELD_COL0),
    ("values", FIELD_VALUES),
    ("cell_size", FIELD_CELL_SIZE),
    ("host", FIELD_HOST),
];

/// The code of a field name ([`FIELD_OTHER`] for a name without its own code).
pub fn field_code(name: &str) -> u16 {
    FIELD_NAMES.iter().find(|(n, _)| *n == name).map_or(FIELD_OTHER, |(_, c)| *c)
}

// ---------------------------------------------------------------------------------------------
// Rankings

wire_code! {
    /// [`RankEntry::state`], typed.
    WireState: u8, "state" {
        /// [`RankEntry::state`]: requested (in the requested ranking).
        Requested = STATE_REQUESTED = 0 => "requested",
        /// [`RankEntry::state`]: pending.
        Pending = STATE_PENDING = 1 => "pending",
        /// [`RankEntry::state`]: committed.
        Committed = STATE_COMMITTED = 2 => "committed",
        /// [`RankEntry::state`]: executed.
        Executed = STATE_EXECUTED = 3 => "executed",
    }
}

// ---------------------------------------------------------------------------------------------
// Coverage grids

wire_code! {
    /// [`CoverageHeader::matrix`], typed.
    Matrix: u16, "matrix" {
        /// [`CoverageHeader::matrix`]: executed coverage E.
        Executed = MATRIX_EXECUTED = 1 => "executed",
        /// [`CoverageHeader::matrix`]: pending coverage P.
        Pending = MATRIX_PENDING = 2 => "pending",
    }
}
