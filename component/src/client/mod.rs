//! The Rust host handle of a covrank service: it links `covrank-ipc-types` and the shared
//! [`crate::transport`] only (the `client` feature builds neither the engine nor the
//! service).
//!
//! A [`Client`] connects in one of two [`Role`]s. A controlling host ([`Role::Control`]) claims
//! the instance (a second one is refused with [`ClientError::Claimed`], naming the prefix and the
//! holder), sends observation events, grids and requests (each with the next sequence number of
//! one counter, and its host id), and receives its own answers (never another host's), rankings
//! and the coverage grids. A monitor ([`Role::Monitor`]) only receives. Both read the service's
//! [`Descriptor`](wire::Descriptor) (versions, geometry, instrument catalogue by name).
//!
//! The client keeps the host's view of E and P current from the full grids and changed windows
//! the service publishes, and hands out read-only views of it ([`Client::executed_coverage`]). A
//! view that missed a window asks the service for the full grids again.
//!
//! Waiting is blocking with a timeout on the `wake/host` listener ([`WaitMode::Sleep`]) or busy
//! polling ([`WaitMode::Spin`]). Grids are written straight into the loaned shared memory.
//! Nothing is lost silently: a sequence gap the service saw is flagged in its answer, an answer
//! overwritten before the host read it is a [`ClientError::AnswerLost`], a refused request is a
//! [`ClientError::Refused`] with its code, and a restarted service shows a new epoch
//! ([`Client::epoch_changed`]; call [`Client::resync`]).
#![forbid(unsafe_code)]

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use covrank_ipc_types::{self as wire, ErrorCode, EventKind, GridKind, GridScope, RequestKind, ServiceNames, Window};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::transport::{self, Services, Side, TransportError, ipc_err};
use liveness::{Liveness, Probe};

mod liveness;

/// Errors of the client.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ClientError {
    /// Setting up or using iceoryx2 failed (also: bad instance prefix, no service, another wire
    /// version).
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// Nothing arrived in time.
    #[error("timed out after {0:?} waiting for {1}")]
    Timeout(Duration, &'static str),
    /// The service was not connected, or its buffer was full: the message was not delivered.
    #[error("message {sequence} was not delivered (no service connected or its buffer is full)")]
    NotDelivered {
        /// the sequence number that was used
        sequence: u64,
    },
    /// The answer to this sequence number was overwritten before it was read (later answers exist).
    #[error("the answer to message {0} was lost (answers buffer overflowed)")]
    AnswerLost(u64),
    /// The grid does not fit the service's working grid.
    #[error("grid of {len} values does not fit: {reason}")]
    BadGrid {
        /// values given
        len: usize,
        /// why
        reason: &'static str,
    },
    /// The service is gone: its process died or stopped (noticed by the client itself within
    /// [`ClientConfig::liveness_interval`]). Every call returns this until
    /// [`Client::reconnect`].
    #[error("the covrank service is gone (its process died or stopped); reconnect once it is back")]
    ServiceGone,
    /// Another host controls the instance.
    #[error(
        "covrank instance {instance:?} is controlled by host {holder:#018x}; connect as a monitor, or claim it once that host has released it"
    )]
    Claimed {
        /// the instance prefix
        instance: String,
        /// the controlling host's id
        holder: u64,
    },
    /// The service refused the message (nothing changed).
    #[error("the service refused message {sequence}: {code} (field {field:?})")]
    Refused {
        /// the sequence number of the message
        sequence: u64,
        /// why
        code: ErrorCode,
        /// the field at fault
        field: String,
    },
    /// The sequence counter reached `u64::MAX` (refused by the service; reconnect).
    #[error("the sequence counter is exhausted")]
    SequenceExhausted,
    /// A monitor cannot send.
    #[error("a monitor is read-only")]
    ReadOnly,
    /// The descriptor lists no instrument of this name.
    #[error("the service has no instrument {0:?}")]
    UnknownInstrument(String),
}

/// How the client waits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitMode {
    /// Block on the `wake/host` listener (the default).
    #[default]
    Sleep,
    /// Busy-poll the subscribers (benchmarks).
    Spin,
}

/// What a client is to the instance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Role {
    /// Claims the instance: sends events, grids and requests (one host at a time).
    #[default]
    Control,
    /// Receives the descriptor, rankings and coverage only (up to the service's `max_monitors`).
    Monitor,
}

/// Client settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientConfig {
    /// instance prefix of the service
    pub instance: String,
    /// controlling host or monitor
    pub role: Role,
    /// this host's id (non-zero, unique among the instance's hosts); 0 picks a fresh one
    pub host_id: u64,
    /// waiting strategy
    pub wait: WaitMode,
    /// notify the service after each send (a spinning service does not need it)
    pub notify_service: bool,
    /// how long [`Client::connect`] waits for the service
    pub connect_timeout: Duration,
    /// let iceoryx2 install SIGINT/SIGTERM handlers in this process
    pub handle_signals: bool,
    /// how often the client checks that the service's process is alive (the bound of noticing
    /// a dead service, see [`ClientError::ServiceGone`])
    pub liveness_interval: Duration,
}

impl ClientConfig {
    /// Defaults: controlling host, fresh id, sleep, notify, 10 s connect timeout, signals left
    /// to the host, a liveness check every 100 ms.
    pub fn new(instance: &str) -> Self {
        Self {
            instance: instance.to_owned(),
            role: Role::Control,
            host_id: 0,
            wait: WaitMode::Sleep,
            notify_service: true,
            connect_timeout: Duration::from_secs(10),
            handle_signals: false,
            liveness_interval: Duration::from_millis(100),
        }
    }

    /// Defaults for a monitor.
    pub fn monitor(instance: &str) -> Self {
        Self { role: Role::Monitor, ..Self::new(instance) }
    }
}

/// A new observation (state requested).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Observation {
    /// observation id (unique among live observations)
    pub id: u32,
    /// instrument index ([`Client::instrument`] looks it up by name)
    pub instrument: u16,
    /// map x (east), metres
    pub x: f64,
    /// map y (north), metres
    pub y: f64,
    /// centre of the field of view, degrees clockwise from north
    pub azimuth_deg: f64,
    /// cost (> 0); 0 means 1.0
    pub cost: f64,
}

/// A received ranking (copied out of shared memory; O(top-K)).
#[derive(Debug, Clone, PartialEq)]
pub struct Ranking {
    /// scores, counts, suggestions, sequence and epoch
    pub header: wire::RankingHeader,
    /// requested observations, highest contribution first
    pub requested: Vec<wire::RankEntry>,
    /// pending observations, lowest contribution first
    pub pending: Vec<wire::RankEntry>,
}

impl Ranking {
    /// The suggested observation to add, if any.
    pub fn suggested_add(&self) -> Option<u32> {
        (self.header.flags & wire::RANKING_FLAG_HAS_ADD != 0).then_some(self.header.suggested_add)
    }
    /// The suggested observation to shed, if any.
    pub fn suggested_shed(&self) -> Option<u32> {
        (self.header.flags & wire::RANKING_FLAG_HAS_SHED != 0).then_some(self.header.suggested_shed)
    }
}

/// The host's copy of one coverage matrix.
#[derive(Debug, Default)]
struct MatrixView {
    /// the state of the view (window fields = the whole grid), `None` before the first full grid
    header: Option<wire::CoverageHeader>,
    values: Vec<f32>,
}

impl MatrixView {
    fn version(&self, epoch: u64) -> Option<u64> {
        self.header.filter(|h| h.epoch == epoch).map(|h| h.version)
    }
}

/// The ports of a host. Controlling hosts hold the publishers and the answers subscriber.
struct HostPorts {
    descriptor: Subscriber<ipc::Service, wire::Descriptor, ()>,
    rankings: Subscriber<ipc::Service, [wire::RankEntry], wire::RankingHeader>,
    keyframes: [Subscriber<ipc::Service, [f32], wire::CoverageHeader>; 2],
    windows: Subscriber<ipc::Service, [f32], wire::CoverageHeader>,
    answers: Option<Subscriber<ipc::Service, wire::Answer, ()>>,
    requests: Option<Publisher<ipc::Service, wire::Request, ()>>,
    events: Option<Publisher<ipc::Service, wire::ObservationEvent, ()>>,
    grids: Option<Publisher<ipc::Service, [f32], wire::GridHeader>>,
    notifier: Notifier<ipc::Service>,
    listener: Listener<ipc::Service>,
}

/// Windows held while the view waits for the one before them (or a full grid).
const MAX_HELD_WINDOWS: usize = 64;

/// The host handle.
pub struct Client {
    config: ClientConfig,
    host: u64,
    next_sequence: u64,
    epoch: u64,
    epoch_changed: bool,
    service_gone: bool,
    descriptor: wire::Descriptor,
    grid_version: u64,
    answers_buffer: VecDeque<wire::Answer>,
    latest_ranking: Option<Ranking>,
    rankings_missed: u64,
    views: [MatrixView; 2],
    held: Vec<(wire::CoverageHeader, Vec<f32>)>,
    resend_asked: Option<Instant>,
    liveness: Liveness,
    ports: HostPorts,
    _services: Services,
    node: transport::InstanceNode,
}

impl core::fmt::Debug for Client {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Client")
            .field("instance", &self.config.instance)
            .field("role", &self.config.role)
            .field("host", &self.host)
            .field("epoch", &self.epoch)
            .field("next_sequence", &self.next_sequence)
            .finish_non_exhaustive()
    }
}

/// A fresh host id: wall-clock nanoseconds, the process id and a per-process counter (never 0).
pub fn new_host_id() -> u64 {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    (nanos ^ u64::from(std::process::id()).rotate_left(40) ^ n).max(1)
}

/// Opens every service of the instance, waiting until `deadline` for the service to create them.
fn open_services(node: &Node<ipc::Service>, names: &ServiceNames, deadline: Instant) -> Result<Services, ClientError> {
    loop {
        match Services::new(node, names, Side::Host) {
            Ok(s) => return Ok(s),
            Err(TransportError::NoService { .. }) if Instant::now() < deadline => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => return Err(e.into()),
        }
    }
}

impl Client {
    /// Connects to the service of `config.instance`: opens its services (waiting for them until
    /// the connect timeout), reads the descriptor and, as a controlling host, claims the instance
    /// (its sequence baseline; the service then republishes the full ranking and both grids).
    pub fn connect(config: ClientConfig) -> Result<Self, ClientError> {
        Self::connect_from(config, 1)
    }

    /// [`Client::connect`] whose first message (the claim) carries `first_sequence`.
    fn connect_from(config: ClientConfig, first_sequence: u64) -> Result<Self, ClientError> {
        let names = ServiceNames::new(&config.instance).map_err(TransportError::from)?;
        let node = transport::node(&names, "covrank-host", config.handle_signals)?;
        let deadline = Instant::now() + config.connect_timeout;
        let services = open_services(&node, &names, deadline)?;
        let s = &services;
        let sub = "subscriber";
        let control = config.role == Role::Control;
        let ports = HostPorts {
            descriptor: s.descriptor.subscriber_builder().create().map_err(ipc_err(sub))?,
            rankings: s.rankings.subscriber_builder().create().map_err(ipc_err(sub))?,
            keyframes: [
                s.executed.subscriber_builder().create().map_err(ipc_err(sub))?,
                s.pending.subscriber_builder().create().map_err(ipc_err(sub))?,
            ],
            windows: s.windows.subscriber_builder().create().map_err(ipc_err(sub))?,
            answers: control.then(|| s.answers.subscriber_builder().create().map_err(ipc_err(sub))).transpose()?,
            requests: control.then(|| transport::publisher(&s.requests, "requests publisher")).transpose()?,
            events: None,
            grids: None,
            notifier: s
                .wake_service
                .notifier_builder()
                .default_event_id(transport::WAKE_DATA)
                .create()
                .map_err(ipc_err("service notifier"))?,
            listener: s.wake_host.listener_builder().create().map_err(ipc_err("host listener"))?,
        };
        // The descriptor (history 1) carries the geometry, the catalogue and the epoch.
        let descriptor = loop {
            match ports.descriptor.receive() {
                Ok(Some(d)) => break *d.payload(),
                Ok(None) => {}
                Err(e) => return Err(ipc_err("descriptor receive")(e).into()),
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(ClientError::Timeout(config.connect_timeout, "the service's descriptor"));
            }
            // history reaches a new subscriber on the service's next tick
            let _ = ports.listener.timed_wait(|_| {}, (deadline - now).min(Duration::from_millis(20)));
        };
        let host = if config.host_id == wire::NO_HOST { new_host_id() } else { config.host_id };
        let mut client = Self {
            host,
            next_sequence: first_sequence,
            epoch: descriptor.epoch,
            epoch_changed: false,
            service_gone: false,
            descriptor,
            grid_version: 0,
            answers_buffer: VecDeque::new(),
            latest_ranking: None,
            rankings_missed: 0,
            views: [MatrixView::default(), MatrixView::default()],
            held: Vec::new(),
            resend_asked: None,
            liveness: Liveness::new(config.liveness_interval),
            ports,
            _services: services,
            node,
            config,
        };
        if control {
            let timeout = client.config.connect_timeout;
            client.claim(timeout)?;
            let cells = client.descriptor.rows as usize * client.descriptor.cols as usize;
            let s = &client._services;
            client.ports.events = Some(transport::publisher(&s.events, "events publisher")?);
            client.ports.grids = Some(transport::slice_publisher(&s.grids, cells, false, 1, "grids publisher")?);
        }
        Ok(client)
    }

    /// Claims the instance (also a resynchronisation when this host holds it already).
    fn claim(&mut self, timeout: Duration) -> Result<u64, ClientError> {
        let seq = self.send_request(wire::REQUEST_CLAIM)?;
        let answer = self.wait_answer(seq, timeout)?;
        if answer.code == wire::ERR_CLAIMED {
            return Err(ClientError::Claimed { instance: self.config.instance.clone(), holder: answer.holder });
        }
        Self::accepted(&answer)?;
        self.epoch_changed = false;
        Ok(seq)
    }

    /// `Ok` for an applied message, [`ClientError::Refused`] with its code otherwise.
    pub fn accepted(answer: &wire::Answer) -> Result<(), ClientError> {
        if answer.code == wire::OK {
            return Ok(());
        }
        Err(ClientError::Refused {
            sequence: answer.sequence,
            code: ErrorCode::try_from(answer.code).unwrap_or(ErrorCode::Other),
            field: answer.field_name_str().to_owned(),
        })
    }

    /// This host's id (in every message it sends and every answer it takes).
    pub fn host_id(&self) -> u64 {
        self.host
    }

    /// Controlling host or monitor.
    pub fn role(&self) -> Role {
        self.config.role
    }

    /// The service's descriptor (latest received).
    pub fn descriptor(&self) -> &wire::Descriptor {
        &self.descriptor
    }

    /// The index of the instrument called `name` in the service's catalogue.
    pub fn instrument(&self, name: &str) -> Result<u16, ClientError> {
        self.descriptor.instrument_index(name).ok_or_else(|| ClientError::UnknownInstrument(name.to_owned()))
    }

    /// The service epoch last seen.
    pub fn epoch(&self) -> u64 {
        self.epoch
    }

    /// True once a message from a different epoch arrived (the service restarted); cleared by
    /// [`Client::resync`].
    pub fn epoch_changed(&self) -> bool {
        self.epoch_changed
    }

    /// Working-grid size (rows, cols) and cell size.
    pub fn grid_shape(&self) -> (usize, usize, f64) {
        (self.descriptor.rows as usize, self.descriptor.cols as usize, self.descriptor.cell_size)
    }

    /// The whole working grid as a window.
    pub fn full_window(&self) -> Window {
        Window::full(self.descriptor.rows, self.descriptor.cols)
    }

    /// Rankings that were overwritten before this client read them.
    pub fn rankings_missed(&self) -> u64 {
        self.rankings_missed
    }

    /// The sequence number the next message will carry.
    pub fn next_sequence(&self) -> u64 {
        self.next_sequence
    }

    /// Sets the next sequence number (a host that persists its counter, or tests of the service's
    /// gap and stale-number handling).
    pub fn set_next_sequence(&mut self, next: u64) {
        self.next_sequence = next;
    }

    fn take_sequence(&mut self) -> Result<u64, ClientError> {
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

    fn after_send(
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
        let r = publisher.send_copy(event);
        self.after_send(r, event.sequence)
    }

    fn id_event(&mut self, kind: EventKind, id: u32) -> Result<u64, ClientError> {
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

    fn grid_header(&self, kind: GridKind, scope: GridScope, window: Window) -> wire::GridHeader {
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

    fn loan_grid(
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

    // ---- receiving

    fn note_epoch(&mut self, epoch: u64) {
        if epoch != self.epoch {
            tracing::warn!(old = self.epoch, new = epoch, "service epoch changed");
            self.epoch = epoch;
            self.epoch_changed = true;
            self.held.clear();
        }
    }

    fn pump(&mut self) -> Result<(), ClientError> {
        self.check_alive()?;
        loop {
            match self.ports.descriptor.receive() {
                Ok(Some(s)) => {
                    let d = *s.payload();
                    self.note_epoch(d.epoch);
                    self.descriptor = d;
                }
                Ok(None) => break,
                Err(e) => return Err(ipc_err("descriptor receive")(e).into()),
            }
        }
        while let Some(answers) = &self.ports.answers {
            match answers.receive() {
                Ok(Some(s)) => {
                    let a = *s.payload();
                    drop(s);
                    if a.host == self.host {
                        self.note_epoch(a.epoch);
                        self.answers_buffer.push_back(a);
                    }
                }
                Ok(None) => break,
                Err(e) => return Err(ipc_err("answers receive")(e).into()),
            }
        }
        loop {
            match self.ports.rankings.receive() {
                Ok(Some(s)) => {
                    let header = *s.user_header();
                    self.note_epoch(header.epoch);
                    if let Some(prev) = &self.latest_ranking
                        && prev.header.epoch == header.epoch
                        && header.ranking_number > prev.header.ranking_number + 1
                    {
                        self.rankings_missed += header.ranking_number - prev.header.ranking_number - 1;
                    }
                    let entries = s.payload();
                    let nr = (header.n_requested as usize).min(entries.len());
                    let np = (header.n_pending as usize).min(entries.len() - nr);
                    self.latest_ranking = Some(Ranking {
                        header,
                        requested: entries[..nr].to_vec(),
                        pending: entries[nr..nr + np].to_vec(),
                    });
                }
                Ok(None) => break,
                Err(e) => return Err(ipc_err("rankings receive")(e).into()),
            }
        }
        self.pump_coverage()
    }

    fn pump_coverage(&mut self) -> Result<(), ClientError> {
        for i in 0..2 {
            loop {
                let sample = match self.ports.keyframes[i].receive() {
                    Ok(Some(s)) => s,
                    Ok(None) => break,
                    Err(e) => return Err(ipc_err("coverage receive")(e).into()),
                };
                let h = *sample.user_header();
                self.note_epoch(h.epoch);
                let view = &mut self.views[i];
                if h.epoch == self.epoch
                    && h.is_full()
                    && h.window().cells() == sample.payload().len()
                    && view.version(self.epoch).is_none_or(|v| h.version >= v)
                {
                    view.values.clear();
                    view.values.extend_from_slice(sample.payload());
                    view.header = Some(h);
                }
            }
        }
        loop {
            let sample = match self.ports.windows.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => return Err(ipc_err("coverage window receive")(e).into()),
            };
            let h = *sample.user_header();
            self.note_epoch(h.epoch);
            let Ok(m) = wire::Matrix::try_from(h.matrix) else { continue };
            let i = usize::from(m == wire::Matrix::Pending);
            let w = h.window();
            let fits = w.cells() == sample.payload().len()
                && (w.row0 as usize + w.rows as usize) <= h.rows as usize
                && (w.col0 as usize + w.cols as usize) <= h.cols as usize;
            if h.epoch != self.epoch || !fits {
                continue;
            }
            match self.views[i].version(self.epoch) {
                Some(v) if v == h.base_version => apply_window(&mut self.views[i], &h, sample.payload()),
                Some(v) if v >= h.version => {}
                _ => {
                    if self.held.len() == MAX_HELD_WINDOWS {
                        self.held.remove(0);
                    }
                    self.held.push((h, sample.payload().to_vec()));
                }
            }
        }
        // windows that arrived before the sample they build on
        loop {
            let epoch = self.epoch;
            let views = &self.views;
            let Some(k) = self.held.iter().position(|(h, _)| {
                let i = usize::from(h.matrix == wire::MATRIX_PENDING);
                views[i].version(epoch) == Some(h.base_version)
            }) else {
                break;
            };
            let (h, values) = self.held.swap_remove(k);
            let i = usize::from(h.matrix == wire::MATRIX_PENDING);
            apply_window(&mut self.views[i], &h, &values);
        }
        let views = &self.views;
        let epoch = self.epoch;
        self.held.retain(|(h, _)| {
            let i = usize::from(h.matrix == wire::MATRIX_PENDING);
            views[i].version(epoch).is_none_or(|v| v < h.version)
        });
        if !self.held.is_empty() {
            self.ask_resend();
        }
        Ok(())
    }

    /// Asks the service for the descriptor and both full grids (at most every 50 ms).
    fn ask_resend(&mut self) {
        if self.resend_asked.is_none_or(|t| t.elapsed() >= Duration::from_millis(50)) {
            self.resend_asked = Some(Instant::now());
            tracing::debug!("coverage view behind: asking for full grids");
            let _ = self.ports.notifier.notify_with_custom_event_id(transport::WAKE_RESEND);
        }
    }

    fn wait_step(&mut self, deadline: Instant) -> Result<bool, ClientError> {
        self.check_alive()?;
        let now = Instant::now();
        if now >= deadline {
            return Ok(false);
        }
        match self.config.wait {
            WaitMode::Spin => core::hint::spin_loop(),
            WaitMode::Sleep => {
                let mut dead = false;
                let _ = self.ports.listener.timed_wait(
                    |ev| {
                        if ev.id == transport::WAKE_DEAD {
                            dead = true;
                        }
                    },
                    (deadline - now).min(self.liveness.interval()),
                );
                if dead {
                    self.mark_gone("its notifier died");
                    return Err(ClientError::ServiceGone);
                }
            }
        }
        Ok(true)
    }

    /// Waits for this host's answer to message `sequence`.
    pub fn wait_answer(&mut self, sequence: u64, timeout: Duration) -> Result<wire::Answer, ClientError> {
        let deadline = Instant::now() + timeout;
        loop {
            self.pump()?;
            while let Some(a) = self.answers_buffer.front().copied() {
                if a.sequence < sequence {
                    self.answers_buffer.pop_front();
                } else if a.sequence == sequence {
                    self.answers_buffer.pop_front();
                    return Ok(a);
                } else {
                    return Err(ClientError::AnswerLost(sequence));
                }
            }
            if !self.wait_step(deadline)? {
                return Err(ClientError::Timeout(timeout, "an answer"));
            }
        }
    }

    /// Waits for a ranking that reflects this host's message `sequence` (its `last_sequence` >=
    /// `sequence` under this host's control); with `full`, only a full ranking counts. A monitor
    /// takes any ranking of the current epoch whose `last_sequence` >= `sequence`.
    pub fn wait_ranking(&mut self, sequence: u64, full: bool, timeout: Duration) -> Result<Ranking, ClientError> {
        let deadline = Instant::now() + timeout;
        let control = self.config.role == Role::Control;
        loop {
            self.pump()?;
            if let Some(r) = &self.latest_ranking
                && r.header.last_sequence >= sequence
                && r.header.epoch == self.epoch
                && (!control || r.header.host == self.host || sequence == 0)
                && (!full || r.header.flags & wire::RANKING_FLAG_FULL != 0)
            {
                return Ok(r.clone());
            }
            if !self.wait_step(deadline)? {
                return Err(ClientError::Timeout(timeout, "a ranking"));
            }
        }
    }

    /// Waits for a ranking newer than the one numbered `after` (or of another epoch); `None` when
    /// none arrived within `timeout` (a monitor's loop).
    pub fn next_ranking(
        &mut self,
        after: Option<(u64, u64)>,
        timeout: Duration,
    ) -> Result<Option<Ranking>, ClientError> {
        let deadline = Instant::now() + timeout;
        loop {
            self.pump()?;
            if let Some(r) = &self.latest_ranking
                && after.is_none_or(|(epoch, n)| r.header.epoch != epoch || r.header.ranking_number > n)
            {
                return Ok(Some(r.clone()));
            }
            if !self.wait_step(deadline)? {
                return Ok(None);
            }
        }
    }

    /// The latest ranking received so far (after draining what arrived).
    pub fn latest_ranking(&mut self) -> Result<Option<Ranking>, ClientError> {
        self.pump()?;
        Ok(self.latest_ranking.clone())
    }

    /// Sends a message via `send`, waits for its answer, and when it was applied waits for the
    /// ranking after it. Returns the answer and (if applied) the ranking.
    pub fn call(
        &mut self,
        send: impl FnOnce(&mut Self) -> Result<u64, ClientError>,
        timeout: Duration,
    ) -> Result<(wire::Answer, Option<Ranking>), ClientError> {
        let seq = send(self)?;
        let answer = self.wait_answer(seq, timeout)?;
        if answer.code != wire::OK {
            return Ok((answer, None));
        }
        let ranking = self.wait_ranking(seq, false, timeout)?;
        Ok((answer, Some(ranking)))
    }

    /// [`Client::call`], with a refusal as [`ClientError::Refused`].
    pub fn apply(
        &mut self,
        send: impl FnOnce(&mut Self) -> Result<u64, ClientError>,
        timeout: Duration,
    ) -> Result<Ranking, ClientError> {
        let (answer, ranking) = self.call(send, timeout)?;
        Self::accepted(&answer)?;
        ranking.ok_or(ClientError::Timeout(timeout, "a ranking"))
    }

    /// Requests and waits for the full ranking.
    pub fn full_ranking(&mut self, timeout: Duration) -> Result<Ranking, ClientError> {
        let seq = self.request(RequestKind::FullRanking)?;
        Self::accepted(&self.wait_answer(seq, timeout)?)?;
        self.wait_ranking(seq, true, timeout)
    }

    /// Resynchronises after a new epoch: claims the instance again (a restarted service knows no
    /// controller), new sequence baseline, full ranking, fresh coverage.
    pub fn resync(&mut self, timeout: Duration) -> Result<Ranking, ClientError> {
        let seq = self.claim(timeout)?;
        self.wait_ranking(seq, true, timeout)
    }

    /// Gives up control (the instance is free for another host); a dropped controlling client
    /// releases too.
    pub fn release(&mut self, timeout: Duration) -> Result<(), ClientError> {
        let seq = self.request(RequestKind::Release)?;
        Self::accepted(&self.wait_answer(seq, timeout)?)
    }

    /// The host's view of the executed coverage E (read-only, kept current by [`Client`]'s waits
    /// and by this call).
    pub fn executed_coverage(&mut self) -> Result<Option<CoverageView<'_>>, ClientError> {
        self.coverage(0)
    }

    /// The host's view of the pending coverage P.
    pub fn pending_coverage(&mut self) -> Result<Option<CoverageView<'_>>, ClientError> {
        self.coverage(1)
    }

    fn coverage(&mut self, i: usize) -> Result<Option<CoverageView<'_>>, ClientError> {
        self.pump()?;
        let view = &self.views[i];
        Ok(view
            .header
            .as_ref()
            .filter(|h| h.epoch == self.epoch)
            .map(|header| CoverageView { header, values: &view.values }))
    }

    /// Waits until the host's views of E and P belong to the ranking `header` or a later one: E
    /// at least at its `executed_version` and P at least at its `pending_version`, both of its
    /// epoch.
    pub fn wait_coverage(&mut self, header: &wire::RankingHeader, timeout: Duration) -> Result<(), ClientError> {
        let deadline = Instant::now() + timeout;
        loop {
            self.pump()?;
            let e = self.views[0].version(header.epoch);
            let p = self.views[1].version(header.epoch);
            if e.is_some_and(|v| v >= header.executed_version) && p.is_some_and(|v| v >= header.pending_version) {
                return Ok(());
            }
            if e.is_none() || p.is_none() {
                self.ask_resend();
            }
            if !self.wait_step(deadline)? {
                return Err(ClientError::Timeout(timeout, "coverage grids"));
            }
        }
    }

    /// Runs iceoryx2's stale-resource cleanup (after a service crash).
    pub fn cleanup_dead_nodes(&self) {
        let _ = self.node.try_cleanup_dead_nodes();
    }

    /// True once SIGINT or SIGTERM arrived (with [`ClientConfig::handle_signals`]).
    pub fn termination_requested(&self) -> bool {
        self.node.wait(Duration::ZERO).is_err()
    }

    /// True once the service was found gone (every call then returns
    /// [`ClientError::ServiceGone`] until [`Client::reconnect`]).
    pub fn service_gone(&self) -> bool {
        self.service_gone
    }

    /// Checks now (not waiting for the next due check) that the service's process is alive.
    pub fn check_service(&mut self) -> Result<(), ClientError> {
        if self.service_gone {
            return Err(ClientError::ServiceGone);
        }
        self.probe_now()
    }

    /// [`ClientError::ServiceGone`] once the service is gone; probes when a check is due (one
    /// clock read otherwise).
    fn check_alive(&mut self) -> Result<(), ClientError> {
        if self.service_gone {
            return Err(ClientError::ServiceGone);
        }
        if self.liveness.due() {
            self.probe_now()?;
        }
        Ok(())
    }

    fn probe_now(&mut self) -> Result<(), ClientError> {
        match self.liveness.probe(self.node.config(), &self._services.descriptor) {
            Probe::Alive => Ok(()),
            Probe::Gone => {
                self.mark_gone("no live process publishes its descriptor");
                Err(ClientError::ServiceGone)
            }
        }
    }

    fn mark_gone(&mut self, why: &str) {
        if !self.service_gone {
            tracing::warn!(instance = %self.config.instance, why, "the covrank service is gone");
            self.service_gone = true;
            // free what the dead process left (its ports in the services this host holds)
            let _ = self.node.try_cleanup_dead_nodes();
        }
    }

    /// Connects anew to the instance (after [`ClientError::ServiceGone`], or at any time): new
    /// ports, the same host id and role, the sequence counter continued, the instance claimed
    /// again by a controlling host. Waits up to the connect timeout for the service; on error
    /// this client is unchanged. A restarted service shows its new [`Client::epoch`].
    pub fn reconnect(&mut self) -> Result<(), ClientError> {
        let config = ClientConfig { host_id: self.host, ..self.config.clone() };
        let fresh = Self::connect_from(config, self.next_sequence)?;
        let mut old = core::mem::replace(self, fresh);
        // the old handle must not release the claim the new one holds
        old.service_gone = true;
        Ok(())
    }
}

impl Drop for Client {
    fn drop(&mut self) {
        // best effort: a controller that leaves frees the instance at once (a dead one is noticed
        // by the service when iceoryx2 cleans its node up)
        if self.config.role == Role::Control
            && !self.service_gone
            && self.ports.events.is_some()
            && let Ok(seq) = self.take_sequence()
            && let Some(p) = &self.ports.requests
        {
            let r = p.send_copy(wire::Request {
                sequence: seq,
                host: self.host,
                kind: wire::REQUEST_RELEASE,
                _pad: [0; 6],
            });
            let _ = self.after_send(r, seq);
        }
    }
}

/// Writes a changed window into a view and moves it to the window's version.
fn apply_window(view: &mut MatrixView, h: &wire::CoverageHeader, values: &[f32]) {
    let Some(state) = view.header.as_mut() else { return };
    if (state.rows, state.cols) != (h.rows, h.cols) || view.values.len() != h.rows as usize * h.cols as usize {
        return;
    }
    let cols = state.cols as usize;
    let w = h.window();
    let (r0, c0, wc) = (w.row0 as usize, w.col0 as usize, w.cols as usize);
    if wc > 0 {
        for (r, src) in values.chunks_exact(wc).enumerate() {
            let start = (r0 + r) * cols + c0;
            view.values[start..start + wc].copy_from_slice(src);
        }
    }
    state.version = h.version;
    state.score = h.score;
    state.last_sequence = h.last_sequence;
}

/// A read-only view of the host's copy of a coverage matrix.
#[derive(Debug, Clone, Copy)]
pub struct CoverageView<'a> {
    header: &'a wire::CoverageHeader,
    values: &'a [f32],
}

impl CoverageView<'_> {
    /// Version, geometry, score, epoch and last sequence of the view (its window is the grid).
    pub fn header(&self) -> &wire::CoverageHeader {
        self.header
    }
    /// Row-major values of the working grid.
    pub fn values(&self) -> &[f32] {
        self.values
    }
}
