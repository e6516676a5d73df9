//! Sending: sequence numbers, observation events, requests and grids written straight into the
//! loaned shared memory.

use covrank_ipc_types::{self as wire, EventKind, GridKind, GridScope, RequestKind, Window};
use iceoryx2::prelude::*;

use super::{Client, ClientError, Observation, Role};
use crate::transport::ipc_err;

impl Client {
    pub(super) fn take_sequence(&mut self) -> Result<u64, ClientError> {
        if self.config.role == Role::Monitor {
            return Err(ClientError::ReadOnly);
        }
        self.check_alive()?;
        let s = self.next_sequence;
        if s == u64::MAX {
            return Err(ClientError::SequenceExhausted);
        }
        self.next_sequence = s + 1;
        Ok(s)
    }

    pub(super) fn after_send(
        &mut self,
        delivered: Result<usize, impl core::fmt::Debug>,
        sequence: u64,
    ) -> Result<u64, ClientError> {
        match delivered {
            Ok(0) => {
                // nobody took it: a service that is gone says so rather than "not delivered"
                self.probe_now()?;
                Err(ClientError::NotDelivered { sequence })
            }
            Ok(_) => {
                if self.config.notify_service {
                    let _ = self.ports.notifier.notify();
                }
                Ok(sequence)
            }
            Err(e) => Err(ipc_err("send")(e).into()),
        }
    }

    /// Sends an observation event as given, except for its sequence number and host id, which
    /// the client assigns. Returns the sequence number.
    pub fn send_event(&mut self, mut event: wire::ObservationEvent) -> Result<u64, ClientError> {
        event.sequence = self.take_sequence()?;
        event.host = self.host;
        let publisher = self.ports.events.as_ref().ok_or(ClientError::ReadOnly)?;
        let r = match self.ports.spare_event.take() {
            Some(mut sample) => {
                *sample.payload_mut() = event;
                sample.send()
            }
            None => publisher.send_copy(event),
        };
        // the next event's sample is loaned while the service works on this one (the loan
        // reclaims the samples the service returned: off the path from an event to its answer)
        self.ports.spare_event = publisher.loan().ok();
        self.after_send(r, event.sequence)
    }

    pub(super) fn id_event(&mut self, kind: EventKind, id: u32) -> Result<u64, ClientError> {
        self.send_event(wire::ObservationEvent { kind: kind.code(), id, ..Default::default() })
    }

    /// A new observation (state requested).
    pub fn add(&mut self, o: &Observation) -> Result<u64, ClientError> {
        self.send_event(wire::ObservationEvent {
            sequence: 0,
            host: 0,
            x: o.x,
            y: o.y,
            azimuth_deg: o.azimuth_deg,
            cost: o.cost,
            id: o.id,
            kind: wire::EVENT_ADD,
            instrument: o.instrument,
        })
    }

    /// requested -> pending
    pub fn schedule(&mut self, id: u32) -> Result<u64, ClientError> {
        self.id_event(EventKind::Schedule, id)
    }

    /// pending -> requested
    pub fn unschedule(&mut self, id: u32) -> Result<u64, ClientError> {
        self.id_event(EventKind::Unschedule, id)
    }

    /// pending -> committed
    pub fn commit(&mut self, id: u32) -> Result<u64, ClientError> {
        self.id_event(EventKind::Commit, id)
    }

    /// committed -> executed
    pub fn execute(&mut self, id: u32) -> Result<u64, ClientError> {
        self.id_event(EventKind::Execute, id)
    }

    /// committed -> requested
    pub fn rescind(&mut self, id: u32) -> Result<u64, ClientError> {
        self.id_event(EventKind::Rescind, id)
    }

    /// any state but executed -> gone
    pub fn withdraw(&mut self, id: u32) -> Result<u64, ClientError> {
        self.id_event(EventKind::Withdraw, id)
    }

    /// Sends a request; returns its sequence number.
    pub fn request(&mut self, kind: RequestKind) -> Result<u64, ClientError> {
        self.send_request(kind.code())
    }

    /// Sends a request of any integer kind (the service refuses unknown ones); returns its
    /// sequence number.
    pub fn send_request(&mut self, kind: u16) -> Result<u64, ClientError> {
        let sequence = self.take_sequence()?;
        let publisher = self.ports.requests.as_ref().ok_or(ClientError::ReadOnly)?;
        let r = publisher.send_copy(wire::Request { sequence, host: self.host, kind, _pad: [0; 6] });
        self.after_send(r, sequence)
    }

    pub(super) fn grid_header(&self, kind: GridKind, scope: GridScope, window: Window) -> wire::GridHeader {
        wire::GridHeader {
            sequence: 0,
            host: self.host,
            version: 0,
            cell_size: self.descriptor.cell_size,
            row0: window.row0,
            col0: window.col0,
            rows: window.rows,
            cols: window.cols,
            kind: kind.code(),
            scope: scope.code(),
            _pad: 0,
        }
    }

    /// Sends a grid whose `window.cells()` values are produced by `value(i)` (row-major index)
    /// and written straight into the loaned shared memory, no intermediate buffer.
    pub fn send_grid_with(
        &mut self,
        kind: GridKind,
        scope: GridScope,
        window: Window,
        value: impl FnMut(usize) -> f32,
    ) -> Result<u64, ClientError> {
        let header = self.grid_header(kind, scope, window);
        let len = window.cells();
        self.loan_grid(header, len, |sample| sample.write_from_fn(value))
    }

    /// Sends `values` (row-major, `window.cells()` of them) for the working-grid cells of
    /// `window`, copied once straight into the loaned shared memory.
    pub fn send_grid(
        &mut self,
        kind: GridKind,
        scope: GridScope,
        window: Window,
        values: &[f32],
    ) -> Result<u64, ClientError> {
        let header = self.grid_header(kind, scope, window);
        self.send_grid_raw(header, values)
    }

    /// Sends `values` under `header` as given (kind, scope and length not checked: the service
    /// validates them). Sequence, host and version are assigned by the client.
    pub fn send_grid_raw(&mut self, header: wire::GridHeader, values: &[f32]) -> Result<u64, ClientError> {
        self.loan_grid(header, values.len(), |sample| sample.write_from_slice(values))
    }

    pub(super) fn loan_grid(
        &mut self,
        mut header: wire::GridHeader,
        len: usize,
        fill: impl FnOnce(
            iceoryx2::sample_mut_uninit::SampleMutUninit<ipc::Service, [core::mem::MaybeUninit<f32>], wire::GridHeader>,
        ) -> iceoryx2::sample_mut::SampleMut<ipc::Service, [f32], wire::GridHeader>,
    ) -> Result<u64, ClientError> {
        let (rows, cols, _) = self.grid_shape();
        if len > rows * cols {
            return Err(ClientError::BadGrid { len, reason: "more values than the working grid has" });
        }
        header.sequence = self.take_sequence()?;
        header.host = self.host;
        self.grid_version += 1;
        header.version = self.grid_version;
        let publisher = self.ports.grids.as_ref().ok_or(ClientError::ReadOnly)?;
        let mut sample = publisher.loan_slice_uninit(len).map_err(ipc_err("grid loan"))?;
        *sample.user_header_mut() = header;
        let r = fill(sample).send();
        self.after_send(r, header.sequence)
    }
}
