//! The `#[repr(C)]` wire messages (events, grids, requests, answers, rankings, coverage) and their
//! flags, with the layout asserts the C test checks from C.

use crate::*;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// One lifecycle event of an observation, host -> service (`events` stream).
///
/// For every kind but [`EVENT_ADD`] only `sequence`, `host`, `kind` and `id` are read; the pose,
/// cost and instrument are ignored (send zeros).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[type_name("covrank::v5::ObservationEvent")]
pub struct ObservationEvent {
    /// host sequence number (one counter over events, grids and requests)
    pub sequence: u64,
    /// the sending host's id (non-zero)
    pub host: u64,
    /// observer position, map frame x (east), metres
    pub x: f64,
    /// observer position, map frame y (north), metres
    pub y: f64,
    /// centre of the field of view, degrees clockwise from north
    pub azimuth_deg: f64,
    /// cost of the observation (> 0, finite); 0 means "not given" and becomes 1.0
    pub cost: f64,
    /// observation id (unique among live observations)
    pub id: u32,
    /// one of the `EVENT_*` codes ([`EventKind`])
    pub kind: u16,
    /// index into the service's instrument catalogue ([`Descriptor::instruments`])
    pub instrument: u16,
}

/// A rectangle of working-grid cells: rows `row0 .. row0 + rows`, columns `col0 .. col0 + cols`
/// (not a wire type: the headers carry the four numbers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Window {
    /// first row
    pub row0: u32,
    /// first column
    pub col0: u32,
    /// number of rows
    pub rows: u32,
    /// number of columns
    pub cols: u32,
}

impl Window {
    /// The whole grid of `rows` x `cols` cells.
    pub const fn full(rows: u32, cols: u32) -> Self {
        Self { row0: 0, col0: 0, rows, cols }
    }

    /// Number of cells.
    pub const fn cells(&self) -> usize {
        self.rows as usize * self.cols as usize
    }
}

/// User header of a `[f32]` grid sample, host -> service (`grids` stream). The slice holds
/// `rows * cols` row-major values (row 0 north) for working-grid rows `row0 .. row0 + rows` and
/// columns `col0 .. col0 + cols`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[type_name("covrank::v5::GridHeader")]
pub struct GridHeader {
    /// host sequence number
    pub sequence: u64,
    /// the sending host's id
    pub host: u64,
    /// the host's version of this grid (echoed in logs; the service keeps its own versions)
    pub version: u64,
    /// cell size the host assumes, metres; 0 = not checked, otherwise must equal the working grid's
    pub cell_size: f64,
    /// first row
    pub row0: u32,
    /// first column
    pub col0: u32,
    /// number of rows
    pub rows: u32,
    /// number of columns
    pub cols: u32,
    /// [`GRID_TERRAIN`] or [`GRID_PRIORITY`] ([`GridKind`])
    pub kind: u16,
    /// [`GRID_FULL`] or [`GRID_PATCH`] ([`GridScope`])
    pub scope: u16,
    /// explicit padding, send 0
    pub _pad: u32,
}

/// A request, host -> service (`requests` stream). Sequenced like events.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[type_name("covrank::v5::Request")]
pub struct Request {
    /// host sequence number
    pub sequence: u64,
    /// the sending host's id
    pub host: u64,
    /// one of the `REQUEST_*` codes ([`RequestKind`])
    pub kind: u16,
    /// explicit padding, send 0
    pub _pad: [u8; 6],
}

/// [`Answer::flags`]: sequence numbers were skipped before this message: the host's messages
/// `expected_sequence .. sequence` never reached the service (the message itself was handled).
pub const ANSWER_FLAG_SEQUENCE_GAP: u16 = 1;

/// Bytes of [`Answer::field_name`].
pub const FIELD_NAME_LEN: usize = 16;

/// The answer to one host message, service -> hosts (`answers` stream).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[type_name("covrank::v5::Answer")]
pub struct Answer {
    /// the host sequence number of the message answered
    pub sequence: u64,
    /// the host this answer is for (the sender of the message): other hosts ignore it
    pub host: u64,
    /// the service epoch (see [`RankingHeader::epoch`])
    pub epoch: u64,
    /// the sequence number the service expected; differs from `sequence` on a gap or a stale number
    pub expected_sequence: u64,
    /// the host in control after this message (0: none); names the holder of a refused claim
    pub holder: u64,
    /// [`OK`] or an `ERR_*` code ([`ErrorCode`]); on an error nothing changed
    pub code: u16,
    /// the offending field, a `FIELD_*` code
    pub field: u16,
    /// `ANSWER_FLAG_*` bits
    pub flags: u16,
    /// explicit padding
    pub _pad: u16,
    /// the offending field's name, NUL-padded ASCII (also for names without a code)
    pub field_name: [u8; FIELD_NAME_LEN],
}

/// Text up to the first NUL (empty when not valid UTF-8).
pub(crate) fn c_str(bytes: &[u8]) -> &str {
    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
    core::str::from_utf8(&bytes[..end]).unwrap_or("")
}

/// Writes `text` NUL-padded into `out`, truncated to `out.len()` bytes at a character boundary.
pub(crate) fn write_c_str(out: &mut [u8], text: &str) {
    out.fill(0);
    let mut n = text.len().min(out.len());
    while !text.is_char_boundary(n) {
        n -= 1;
    }
    out[..n].copy_from_slice(&text.as_bytes()[..n]);
}

impl Answer {
    /// The field name as text (up to the first NUL; empty when not valid UTF-8).
    pub fn field_name_str(&self) -> &str {
        c_str(&self.field_name)
    }

    /// Writes `name` (truncated to [`FIELD_NAME_LEN`] bytes) and its code.
    pub fn set_field(&mut self, name: &str) {
        self.field = field_code(name);
        write_c_str(&mut self.field_name, name);
    }

    /// The typed code (`Err` for a code this build does not know).
    pub fn error_code(&self) -> Result<ErrorCode, UnknownCode> {
        ErrorCode::try_from(self.code)
    }
}

/// One ranked observation.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[type_name("covrank::v5::RankEntry")]
pub struct RankEntry {
    /// c(o, P) for a requested observation, c(o, E) (or the removal loss) for a pending one
    pub contribution: f64,
    /// the observation's cost
    pub cost: f64,
    /// observation id
    pub id: u32,
    /// a `STATE_*` code ([`WireState`])
    pub state: u8,
    /// explicit padding
    pub _pad: [u8; 3],
}

/// [`RankingHeader::flags`]: the slice holds every requested and pending observation.
pub const RANKING_FLAG_FULL: u32 = 1;
/// [`RankingHeader::flags`]: `suggested_add` holds an id.
pub const RANKING_FLAG_HAS_ADD: u32 = 2;
/// [`RankingHeader::flags`]: `suggested_shed` holds an id.
pub const RANKING_FLAG_HAS_SHED: u32 = 4;
/// [`RankingHeader::flags`]: this ranking is also the answer [`OK`] (no flags, `expected_sequence`
/// = `sequence`, `holder` = `host`) to message `last_sequence` of host `host`, an applied event
/// or grid; no [`Answer`] for that message follows on `answers`. It also answers every earlier
/// message of `host` that got no [`Answer`]: those were applied too (the service answers in
/// sequence order, and a refused, gapped or request message is answered on `answers`).
pub const RANKING_FLAG_ANSWER: u32 = 8;
/// [`RankingHeader::flags`]: the ranking carries a changed window of E (`windows[0]`).
pub const RANKING_FLAG_WINDOW_EXECUTED: u32 = 16;
/// [`RankingHeader::flags`]: the ranking carries a changed window of P (`windows[1]`).
pub const RANKING_FLAG_WINDOW_PENDING: u32 = 32;
/// The id written when there is no suggestion (check the flags, ids may take any value).
pub const NO_ID: u32 = 0xFFFF_FFFF;
/// The host id that names no host (no controller).
pub const NO_HOST: u64 = 0;

/// `f32` coverage values one [`RankEntry`] of a ranking's slice holds after the ranked entries.
/// (`sizeof(RankEntry) / sizeof(float)`; its values start at the element's first byte).
pub const VALUES_PER_ENTRY: usize = 6;

/// Slice elements after the ranked entries that hold `cells` coverage values.
pub const fn window_entries(cells: usize) -> usize {
    cells.div_ceil(VALUES_PER_ENTRY)
}

/// A changed window of a coverage matrix, carried by a ranking ([`RankingHeader::windows`]):
/// rows `row0 .. row0 + rows` and columns `col0 .. col0 + cols` of the working grid changed from
/// `base_version` to `version`; every other cell is unchanged. Its `rows * cols` row-major `f32`
/// values lie in the ranking's slice after the ranked entries (see [`window_values`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[type_name("covrank::v5::CoverageWindow")]
pub struct CoverageWindow {
    /// the matrix's version the window applies to: a view at exactly this version takes it
    pub base_version: u64,
    /// the matrix's version after the window
    pub version: u64,
    /// score of the matrix at `version` (sum of all its values)
    pub score: f64,
    /// first row
    pub row0: u32,
    /// first column
    pub col0: u32,
    /// number of rows
    pub rows: u32,
    /// number of columns
    pub cols: u32,
    /// index of the window's first value among the `f32` values that follow the ranked entries
    /// (the slice's elements from `n_requested + n_pending` on, read as `f32`)
    pub value_offset: u32,
    /// explicit padding
    pub _pad: u32,
}

impl CoverageWindow {
    /// The window's rectangle.
    pub const fn window(&self) -> Window {
        Window { row0: self.row0, col0: self.col0, rows: self.rows, cols: self.cols }
    }
}

/// User header of a ranking, service -> hosts (`rankings` stream). The `[RankEntry]` slice holds
/// first `n_requested` requested entries (highest contribution first), then `n_pending` pending
/// entries (lowest first): O(top-K), never O(observations), unless [`RANKING_FLAG_FULL`]. After
/// them, when the flags say so, come the values of the changed coverage windows it carries
/// ([`Self::windows`], [`window_values`]), as `f32` in the slice's remaining elements
/// ([`VALUES_PER_ENTRY`] to an element). The slice may end in unused elements: its contents are
/// what the header says.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[type_name("covrank::v5::RankingHeader")]
pub struct RankingHeader {
    /// service epoch: new for every service start (time and process id); a host that sees it change
    /// resynchronises
    pub epoch: u64,
    /// the controlling host whose counter `last_sequence` belongs to (0: none)
    pub host: u64,
    /// the last sequence number of `host` applied (or refused) before this ranking
    pub last_sequence: u64,
    /// counts rankings of this epoch, from 1
    pub ranking_number: u64,
    /// version of E this ranking belongs to: the host's view of E at this
    /// [`CoverageHeader::version`] (or a later one) shows E as it is after
    /// [`Self::last_sequence`]. It moves on only when E changes (an execute, a terrain or
    /// priority patch under executed overlays)
    pub executed_version: u64,
    /// version of P this ranking belongs to, as [`Self::executed_version`] is E's. It moves on
    /// only when P changes (a schedule, or a planned observation leaving the plan, that moves a
    /// cell; patches under planned or executed overlays); an add, a commit or an execute leave
    /// it (an executed observation was in P already)
    pub pending_version: u64,
    /// score(E)
    pub executed_score: f64,
    /// score(P)
    pub pending_score: f64,
    /// pending score + the `upper_bound_k` largest requested contributions
    pub upper_bound: f64,
    /// suggested observation to add (seeded probabilistic pick), see `RANKING_FLAG_HAS_ADD`
    pub suggested_add: u32,
    /// suggested observation to shed, see `RANKING_FLAG_HAS_SHED`
    pub suggested_shed: u32,
    /// number of requested observations
    pub requested: u32,
    /// number of pending observations
    pub pending: u32,
    /// number of committed observations
    pub committed: u32,
    /// number of executed observations
    pub executed: u32,
    /// requested entries at the start of the slice
    pub n_requested: u32,
    /// pending entries after them
    pub n_pending: u32,
    /// k of `upper_bound`
    pub upper_bound_k: u32,
    /// `RANKING_FLAG_*` bits
    pub flags: u32,
    /// Diagnostic for hosts: nanoseconds (the service's monotonic clock) from taking the message
    /// `last_sequence` off its stream to this ranking being ready to send, when this ranking is
    /// the one that message's applied event or grid is answered by; 0 on every other ranking.
    /// It covers validation, the engine's work, the journal, the batch's coverage publication
    /// and filling in this ranking; a host's round trip minus it is the transport's and the
    /// host's own part.
    pub service_ns: u64,
    /// Diagnostic for hosts: the engine's part of [`Self::service_ns`] (applying the event or
    /// grid, the suggestions, reading the ranked entries, scores and upper bound), nanoseconds;
    /// 0 when `service_ns` is.
    pub engine_ns: u64,
    /// The changed windows of E (`[0]`, flag [`RANKING_FLAG_WINDOW_EXECUTED`]) and P (`[1]`,
    /// flag [`RANKING_FLAG_WINDOW_PENDING`]) since the coverage published before; all zero
    /// when the flag is not set.
    pub windows: [CoverageWindow; 2],
}

impl RankingHeader {
    /// Ranked entries at the start of the slice (`n_requested + n_pending`).
    pub const fn entry_count(&self) -> usize {
        self.n_requested as usize + self.n_pending as usize
    }

    /// The changed window of `matrix` this ranking carries, if any.
    pub fn window(&self, matrix: Matrix) -> Option<&CoverageWindow> {
        let (flag, i) = match matrix {
            Matrix::Executed => (RANKING_FLAG_WINDOW_EXECUTED, 0),
            Matrix::Pending => (RANKING_FLAG_WINDOW_PENDING, 1),
        };
        (self.flags & flag != 0).then_some(&self.windows[i])
    }
}

/// The values (`rows * cols`, row-major) of the changed window of `matrix` that the ranking
/// `header` with slice `slice` carries; `None` when it carries none or the slice is too short.
pub fn window_values<'a>(header: &RankingHeader, slice: &'a [RankEntry], matrix: Matrix) -> Option<&'a [f32]> {
    let w = header.window(matrix)?;
    let bytes = slice.get(header.entry_count()..)?.as_bytes();
    let start = (w.value_offset as usize).checked_mul(4)?;
    let end = w.window().cells().checked_mul(4)?.checked_add(start)?;
    <[f32]>::ref_from_bytes(bytes.get(start..end)?).ok()
}

/// The values of a window in a ranking's slice, to be written (the service's side of
/// [`window_values`]; `None` when the slice is too short).
pub fn window_values_mut<'a>(
    header: &RankingHeader,
    slice: &'a mut [RankEntry],
    matrix: Matrix,
) -> Option<&'a mut [f32]> {
    let w = *header.window(matrix)?;
    let bytes = slice.get_mut(header.entry_count()..)?.as_mut_bytes();
    let start = (w.value_offset as usize).checked_mul(4)?;
    let end = w.window().cells().checked_mul(4)?.checked_add(start)?;
    <[f32]>::mut_from_bytes(bytes.get_mut(start..end)?).ok()
}

/// [`CoverageHeader::flags`]: the slice is the whole grid (a keyframe; `base_version` is 0 and
/// the window is the grid).
pub const COVERAGE_FLAG_FULL: u16 = 1;

/// User header of a full coverage matrix, service -> hosts (`coverage/executed`,
/// `coverage/pending`, history 1; changed windows travel inside rankings, [`CoverageWindow`]).
/// The `[f32]` slice holds `win_rows * win_cols` row-major values of working-grid rows
/// `row0 .. row0 + win_rows` and columns `col0 .. col0 + win_cols` (today always the whole grid,
/// flag [`COVERAGE_FLAG_FULL`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[type_name("covrank::v5::CoverageHeader")]
pub struct CoverageHeader {
    /// service epoch
    pub epoch: u64,
    /// the matrix's version after this sample ([`RankingHeader::executed_version`] or
    /// [`RankingHeader::pending_version`])
    pub version: u64,
    /// 0 for a full grid (a host's view keeps here the version its window came from)
    pub base_version: u64,
    /// the controlling host's last sequence number applied before this sample
    pub last_sequence: u64,
    /// score of the matrix at `version` (sum of all its values)
    pub score: f64,
    /// working-grid cell size, metres
    pub cell_size: f64,
    /// x of the top-left corner, metres
    pub origin_x: f64,
    /// y of the top-left corner, metres
    pub origin_y: f64,
    /// working-grid rows
    pub rows: u32,
    /// working-grid columns
    pub cols: u32,
    /// first row of the window
    pub row0: u32,
    /// first column of the window
    pub col0: u32,
    /// rows of the window
    pub win_rows: u32,
    /// columns of the window
    pub win_cols: u32,
    /// [`MATRIX_EXECUTED`] or [`MATRIX_PENDING`] ([`Matrix`])
    pub matrix: u16,
    /// `COVERAGE_FLAG_*` bits
    pub flags: u16,
    /// explicit padding
    pub _pad: u32,
}

impl CoverageHeader {
    /// The window the slice covers.
    pub const fn window(&self) -> Window {
        Window { row0: self.row0, col0: self.col0, rows: self.win_rows, cols: self.win_cols }
    }

    /// Is this a full grid?
    pub const fn is_full(&self) -> bool {
        self.flags & COVERAGE_FLAG_FULL != 0
    }
}

// ---------------------------------------------------------------------------------------------
// Layout asserts (the C test checks the same numbers from C)

const _: () = {
    use core::mem::{align_of, size_of};
    assert!(size_of::<ObservationEvent>() == 56 && align_of::<ObservationEvent>() == 8);
    assert!(size_of::<GridHeader>() == 56 && align_of::<GridHeader>() == 8);
    assert!(size_of::<Request>() == 24 && align_of::<Request>() == 8);
    assert!(size_of::<Answer>() == 64 && align_of::<Answer>() == 8);
    assert!(size_of::<RankEntry>() == 24 && align_of::<RankEntry>() == 8);
    assert!(VALUES_PER_ENTRY * size_of::<f32>() == size_of::<RankEntry>());
    assert!(size_of::<CoverageWindow>() == 48 && align_of::<CoverageWindow>() == 8);
    assert!(size_of::<RankingHeader>() == 224 && align_of::<RankingHeader>() == 8);
    assert!(size_of::<CoverageHeader>() == 96 && align_of::<CoverageHeader>() == 8);
    assert!(size_of::<ProfileKnot>() == 16 && align_of::<ProfileKnot>() == 8);
    assert!(size_of::<InstrumentInfo>() == 208 && align_of::<InstrumentInfo>() == 8);
    assert!(size_of::<Descriptor>() == 112 + 208 * MAX_INSTRUMENTS && align_of::<Descriptor>() == 8);
};
