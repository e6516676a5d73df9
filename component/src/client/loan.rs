//! Grids a host fills in place: [`Client::grid_loan`] loans a slice of the grids stream's shared
//! memory, the host writes the values straight into it ([`GridLoan::values_mut`]), and
//! [`Client::send_loan`] publishes it (or dropping the loan discards it; nothing is sent).
//!
//! This is the same zero-copy path as [`Client::send_grid_with`], for hosts that cannot hand the
//! client a closure (a C host writing through a pointer). The loan owns its sample and does not
//! borrow the client, so a foreign handle can hold it between calls; it remembers the client that
//! loaned it and only that client sends it. The sequence number is taken when the loan is sent,
//! so a discarded loan leaves no gap in the host's sequence. The values start as NaN (unknown
//! terrain; an unfilled priority cell is refused by the service), never as stale shared memory.
//!
//! The other way round, [`Client::coverage_view`] lends the host's copy of a coverage matrix as
//! it is, without receiving first: a foreign host holding one view (a pointer into it) can take
//! the other without the first changing under it.

use covrank_ipc_types::{self as wire, GridKind, GridScope, Window};
use iceoryx2::prelude::*;
use iceoryx2::sample_mut::SampleMut;

use super::{Client, ClientError};
use crate::transport::ipc_err;

/// A loaned grid in the grids stream's shared memory, filled by the host and sent by the client
/// that loaned it.
pub struct GridLoan {
    sample: SampleMut<ipc::Service, [f32], wire::GridHeader>,
    /// the loaning client's host id (also in the header)
    host: u64,
}

impl core::fmt::Debug for GridLoan {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let h = self.sample.user_header();
        f.debug_struct("GridLoan")
            .field("host", &self.host)
            .field("kind", &h.kind)
            .field("scope", &h.scope)
            .field("window", &Window { row0: h.row0, col0: h.col0, rows: h.rows, cols: h.cols })
            .finish_non_exhaustive()
    }
}

impl GridLoan {
    /// The window's values, row-major (`window.cells()` of them), in shared memory.
    pub fn values_mut(&mut self) -> &mut [f32] {
        self.sample.payload_mut()
    }

    /// The values as written so far.
    pub fn values(&self) -> &[f32] {
        self.sample.payload()
    }

    /// The header the grid will carry (sequence and version are set when it is sent).
    pub fn header(&self) -> &wire::GridHeader {
        self.sample.user_header()
    }

    /// The host id of the client that loaned it.
    pub fn host(&self) -> u64 {
        self.host
    }
}

impl Client {
    /// Loans shared memory for a grid of `window` (kind and scope as in [`Client::send_grid`]),
    /// its values set to NaN. Only a controlling host loans; one loan at a time (a second is an
    /// iceoryx2 error until the first is sent or dropped).
    pub fn grid_loan(&mut self, kind: GridKind, scope: GridScope, window: Window) -> Result<GridLoan, ClientError> {
        let len = window.cells();
        let (rows, cols, _) = self.grid_shape();
        if len > rows * cols {
            return Err(ClientError::BadGrid { len, reason: "more values than the working grid has" });
        }
        let header = self.grid_header(kind, scope, window);
        let publisher = self.ports.grids.as_ref().ok_or(ClientError::ReadOnly)?;
        let mut sample = publisher.loan_slice_uninit(len).map_err(ipc_err("grid loan"))?;
        *sample.user_header_mut() = header;
        Ok(GridLoan { sample: sample.write_from_fn(|_| f32::NAN), host: self.host })
    }

    /// Sends a grid loaned by this client; returns its sequence number. A loan of another client
    /// is refused ([`ClientError::BadGrid`]) and dropped.
    pub fn send_loan(&mut self, loan: GridLoan) -> Result<u64, ClientError> {
        let mut sample = loan.sample;
        if loan.host != self.host {
            return Err(ClientError::BadGrid { len: sample.payload().len(), reason: "loaned by another client" });
        }
        let sequence = self.take_sequence()?;
        self.grid_version += 1;
        let header = sample.user_header_mut();
        header.sequence = sequence;
        header.version = self.grid_version;
        let r = sample.send();
        self.after_send(r, sequence)
    }
}
