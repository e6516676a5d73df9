//! The descriptor a service publishes, with its instrument catalogue and their limits.

use crate::messages::{c_str, write_c_str};
use crate::*;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

// ---------------------------------------------------------------------------------------------
// The descriptor

/// Instruments the descriptor can list; a service with more refuses to start.
pub const MAX_INSTRUMENTS: usize = 32;
/// Knots of a quality profile the descriptor can carry (the paper's profile takes 4); a service
/// with an instrument of more refuses to start.
pub const MAX_KNOTS: usize = 8;
/// Bytes of an instrument name (UTF-8, NUL-padded; a longer name refuses the start).
pub const INSTRUMENT_NAME_LEN: usize = 32;
/// Bytes of [`Descriptor::crate_version`].
pub const CRATE_VERSION_LEN: usize = 16;

/// [`Descriptor::height_frame`]: terrain heights on the wire are z up (every grid the service
/// takes and publishes is in the working grid's z-up frame; a z-down DEM was converted at load).
pub const HEIGHT_FRAME_Z_UP: u16 = 0;
/// [`Descriptor::height_frame`]: z down (reserved; never sent by this version).
pub const HEIGHT_FRAME_Z_DOWN: u16 = 1;

/// [`Descriptor::flags`]: the service keeps its state in a state directory (journal and
/// snapshots): a restart loses no applied message and announces the last one applied.
pub const DESCRIPTOR_FLAG_DURABLE: u16 = 1;
/// [`Descriptor::flags`]: the service restarted from its state directory and refuses the
/// controlling host's messages ([`ERR_EPOCH_UNACKNOWLEDGED`]) until that host (the descriptor's
/// `controller`) acknowledges the epoch with [`REQUEST_ACK_EPOCH`].
pub const DESCRIPTOR_FLAG_AWAITING_ACK: u16 = 2;

/// [`InstrumentInfo::flags`]: `min_elevation_deg` is a limit.
pub const INSTRUMENT_FLAG_MIN_ELEVATION: u16 = 1;
/// [`InstrumentInfo::flags`]: `max_elevation_deg` is a limit.
pub const INSTRUMENT_FLAG_MAX_ELEVATION: u16 = 2;

/// A point of a piecewise-linear quality profile.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[type_name("covrank::v5::ProfileKnot")]
pub struct ProfileKnot {
    /// horizontal distance from the observer, metres
    pub distance: f64,
    /// coverage quality in [0, 1]
    pub quality: f64,
}

/// One instrument of the catalogue: everything the engine uses of it.
///
/// The quality profile is 0 for d <= the first knot's distance and beyond the last knot; on each
/// segment (d_i, d_{i+1}] it is linear from q_i to q_{i+1} (the paper's r0, r1, q1, r2, q_spread
/// are the knots (r0, 1), (r1, q1), (r1, q_spread), (r2, 0)).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[type_name("covrank::v5::InstrumentInfo")]
pub struct InstrumentInfo {
    /// name, UTF-8, NUL-padded
    pub name: [u8; INSTRUMENT_NAME_LEN],
    /// eye height above the terrain under the observation point, metres
    pub mast_height: f64,
    /// height above each target cell that must be seen, metres
    pub target_height: f64,
    /// azimuth width of the field of view, degrees (360: panorama)
    pub fov_deg: f64,
    /// lowest elevation angle seen, degrees (when [`INSTRUMENT_FLAG_MIN_ELEVATION`])
    pub min_elevation_deg: f64,
    /// highest elevation angle seen, degrees (when [`INSTRUMENT_FLAG_MAX_ELEVATION`])
    pub max_elevation_deg: f64,
    /// the index events name it by ([`ObservationEvent::instrument`])
    pub index: u16,
    /// knots used in `knots`
    pub knot_count: u16,
    /// `INSTRUMENT_FLAG_*` bits
    pub flags: u16,
    /// explicit padding
    pub _pad: u16,
    /// the quality profile, `knot_count` knots by distance
    pub knots: [ProfileKnot; MAX_KNOTS],
}

impl InstrumentInfo {
    /// The name as text.
    pub fn name_str(&self) -> &str {
        c_str(&self.name)
    }

    /// Sets the name; `false` (name unchanged) when it does not fit [`INSTRUMENT_NAME_LEN`] - 1 bytes.
    pub fn set_name(&mut self, name: &str) -> bool {
        if name.len() >= INSTRUMENT_NAME_LEN {
            return false;
        }
        write_c_str(&mut self.name, name);
        true
    }

    /// The profile's knots.
    pub fn knots(&self) -> &[ProfileKnot] {
        &self.knots[..usize::from(self.knot_count).min(MAX_KNOTS)]
    }
}

/// What a host needs to know about a running service, service -> hosts (`descriptor` stream,
/// history 1, so a host that attaches late gets it). Published when the service starts, when
/// control changes, on [`REQUEST_DESCRIPTOR`] and on [`WAKE_RESEND`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, FromBytes, IntoBytes, KnownLayout, Immutable)]
#[type_name("covrank::v5::Descriptor")]
pub struct Descriptor {
    /// [`WIRE_VERSION`] of the service
    pub wire_version: u32,
    /// instruments in `instruments`
    pub instrument_count: u32,
    /// the service's crate version (`0.1.0`), NUL-padded
    pub crate_version: [u8; CRATE_VERSION_LEN],
    /// service epoch
    pub epoch: u64,
    /// the host in control (0: none)
    pub controller: u64,
    /// working-grid cell size, metres
    pub cell_size: f64,
    /// x of the working grid's top-left corner, metres
    pub origin_x: f64,
    /// y of the working grid's top-left corner, metres
    pub origin_y: f64,
    /// working-grid rows
    pub rows: u32,
    /// working-grid columns
    pub cols: u32,
    /// K of every ranking (requested and pending entries, k of the upper bound)
    pub top_k: u32,
    /// monitors the service streams take besides the [`HOST_SLOTS`]
    pub max_monitors: u32,
    /// [`EVENT_BUFFER`]
    pub event_buffer: u32,
    /// [`GRID_BUFFER`]
    pub grid_buffer: u32,
    /// [`REQUEST_BUFFER`]
    pub request_buffer: u32,
    /// [`ANSWER_BUFFER`]
    pub answer_buffer: u32,
    /// [`RANKING_BUFFER`]
    pub ranking_buffer: u32,
    /// largest changed window (cells) a ranking carries, per matrix; a larger change goes as a
    /// full grid
    pub window_cells: u32,
    /// a changed matrix is published in full at least this often, milliseconds (0: never)
    pub keyframe_interval_ms: u32,
    /// [`HEIGHT_FRAME_Z_UP`]
    pub height_frame: u16,
    /// `DESCRIPTOR_FLAG_*` bits
    pub flags: u16,
    /// the instrument catalogue, `instrument_count` entries by index
    pub instruments: [InstrumentInfo; MAX_INSTRUMENTS],
}

impl Descriptor {
    /// The crate version as text.
    pub fn crate_version_str(&self) -> &str {
        c_str(&self.crate_version)
    }

    /// Sets the crate version (truncated to [`CRATE_VERSION_LEN`] bytes).
    pub fn set_crate_version(&mut self, version: &str) {
        write_c_str(&mut self.crate_version, version);
    }

    /// The catalogue's instruments.
    pub fn instruments(&self) -> &[InstrumentInfo] {
        let n = usize::try_from(self.instrument_count).map_or(MAX_INSTRUMENTS, |n| n.min(MAX_INSTRUMENTS));
        &self.instruments[..n]
    }

    /// The index of the instrument called `name`.
    pub fn instrument_index(&self, name: &str) -> Option<u16> {
        self.instruments().iter().find(|i| i.name_str() == name).map(|i| i.index)
    }
}
