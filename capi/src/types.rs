//! The C-visible types: the option and result constants, the `#[repr(C)]` argument and
//! status structs, and the opaque client and grid-loan handles.

use covrank_component::client::{Client, GridLoan, Ranking};
use covrank_ipc_types as wire;
use std::sync::Arc;

/// [`covrank_connect_options::role`]: claims the instance (sends events, grids and requests).
pub const COVRANK_ROLE_CONTROL: u32 = 0;
/// [`covrank_connect_options::role`]: a read-only monitor.
pub const COVRANK_ROLE_MONITOR: u32 = 1;
/// [`covrank_connect_options::wait`]: block on the service's wake-up event (the default).
pub const COVRANK_WAIT_SLEEP: u32 = 0;
/// [`covrank_connect_options::wait`]: busy-poll (lowest latency; burns a core).
pub const COVRANK_WAIT_SPIN: u32 = 1;
/// `covrank_client_ranking_entries`: the requested observations, highest contribution first.
pub const COVRANK_LIST_REQUESTED: u32 = 0;
/// `covrank_client_ranking_entries`: the pending observations, lowest contribution first.
pub const COVRANK_LIST_PENDING: u32 = 1;

/// How to connect. Fill it with `covrank_connect_options_init`, then change fields.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct covrank_connect_options {
    /// `COVRANK_ROLE_CONTROL` (default) or `COVRANK_ROLE_MONITOR`
    pub role: u32,
    /// `COVRANK_WAIT_SLEEP` (default) or `COVRANK_WAIT_SPIN`
    pub wait: u32,
    /// this host's id (non-zero, unique among the instance's hosts); 0 (default) picks a fresh one
    pub host_id: u64,
    /// how long connecting waits for the service, in milliseconds (default 10 000)
    pub connect_timeout_ms: u32,
    /// 1 (default): wake the service after each send; 0 for a spinning service
    pub notify_service: u8,
    /// 1: let iceoryx2 install SIGINT/SIGTERM handlers in this process; 0 (default): leave
    /// signals to the host
    pub handle_signals: u8,
    /// zero
    pub _pad: [u8; 2],
}

/// A new observation (state requested).
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct covrank_observation {
    /// map x (east), metres
    pub x: f64,
    /// map y (north), metres
    pub y: f64,
    /// centre of the field of view, degrees clockwise from north
    pub azimuth_deg: f64,
    /// cost (> 0); 0 means 1.0
    pub cost: f64,
    /// observation id (unique among live observations)
    pub id: u32,
    /// instrument index (`covrank_client_instrument` looks it up by name)
    pub instrument: u16,
    /// zero
    pub _pad: u16,
}

/// A rectangle of working-grid cells: rows `row0 .. row0 + rows`, columns `col0 .. col0 + cols`.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct covrank_window {
    /// first row
    pub row0: u32,
    /// first column
    pub col0: u32,
    /// number of rows
    pub rows: u32,
    /// number of columns
    pub cols: u32,
}

/// What a client knows about itself and the service.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct covrank_client_status {
    /// this host's id (in every message it sends)
    pub host_id: u64,
    /// the service epoch last seen
    pub epoch: u64,
    /// the sequence number the next message will carry
    pub next_sequence: u64,
    /// rankings overwritten before this client read them
    pub rankings_missed: u64,
    /// `COVRANK_ROLE_CONTROL` or `COVRANK_ROLE_MONITOR`
    pub role: u32,
    /// 1 once a message of another epoch arrived (the service restarted: resync)
    pub epoch_changed: u8,
    /// 1 once the service's death was observed
    pub service_gone: u8,
    /// zero
    pub _pad: [u8; 2],
}

/// A read-only view of the host's copy of a coverage matrix, valid until
/// `covrank_coverage_release` (no copy: `values` points into the client).
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct covrank_coverage_view {
    /// version, geometry, score, epoch and last sequence (its window is the whole grid)
    pub header: wire::CoverageHeader,
    /// `len` row-major values (`header.rows * header.cols`)
    pub values: *const f32,
    /// number of values
    pub len: usize,
}

/// A connected host (opaque). Created by `covrank_client_connect`, destroyed by
/// `covrank_client_free`.
#[allow(non_camel_case_types)]
#[derive(Debug)]
pub struct covrank_client {
    pub(crate) client: Client,
    /// the ranking of the last wait
    pub(crate) ranking: Option<Arc<Ranking>>,
    /// acquired coverage views, [executed, pending]
    pub(crate) held: [bool; 2],
}

/// A loaned grid in shared memory (opaque). Created by `covrank_client_loan_grid`, consumed by
/// `covrank_grid_loan_send` or `covrank_grid_loan_discard`.
#[allow(non_camel_case_types)]
#[derive(Debug)]
pub struct covrank_grid_loan {
    pub(crate) loan: GridLoan,
}
