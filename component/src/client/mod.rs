//! The Rust host handle of a covrank service.
//!
//! A [`Client`] sends observation events, grids and requests (each with the next host sequence
//! number, one counter for all three), and receives answers, rankings and the shared coverage
//! grids. Waiting is blocking with a timeout on the `wake/host` listener ([`WaitMode::Sleep`]) or
//! busy polling ([`WaitMode::Spin`]). Grids are written straight into the loaned shared memory.
//!
//! Nothing is lost silently: a sequence gap the service saw is flagged in its answer
//! ([`Answer::flags`]), an answer overwritten before the host read it is an
//! [`ClientError::AnswerLost`], and a restarted service shows a new epoch
//! ([`Client::epoch_changed`]; call [`Client::resync`]).
//!
//! [`Answer::flags`]: covrank_ipc_types::Answer::flags

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use covrank_ipc_types::{self as wire, ServiceNames};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

use crate::engine::grid::CellWindow;
use crate::service::ports;

/// Errors of the client.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ClientError {
    /// Setting up or using iceoryx2 failed (also: bad instance prefix).
    #[error("{0}")]
    Service(#[from] crate::service::ServiceError),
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
    /// The grid does not fit the service's working grid or the window is empty.
    #[error("grid of {len} values does not fit: {reason}")]
    BadGrid {
        /// values given
        len: usize,
        /// why
        reason: &'static str,
    },
    /// Nothing arrived in time and the service's notifier died meanwhile (the service process is
    /// gone; a restarted one announces a new epoch).
    #[error("the service is gone (its notifier died) and nothing arrived in time")]
    ServiceGone,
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

/// Client settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientConfig {
    /// instance prefix of the service
    pub instance: String,
    /// waiting strategy
    pub wait: WaitMode,
    /// notify the service after each send (a spinning service does not need it)
    pub notify_service: bool,
    /// how long [`Client::connect`] waits for the service
    pub connect_timeout: Duration,
    /// let iceoryx2 install SIGINT/SIGTERM handlers in this process
    pub handle_signals: bool,
}

impl ClientConfig {
    /// Defaults: sleep, notify, 10 s connect timeout, signals left to the host.
    pub fn new(instance: &str) -> Self {
        Self {
            instance: instance.to_owned(),
            wait: WaitMode::Sleep,
            notify_service: true,
            connect_timeout: Duration::from_secs(10),
            handle_signals: false,
        }
    }
}

/// A received ranking (copied out of shared memory; small).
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

/// The host handle.
pub struct Client {
    config: ClientConfig,
    next_sequence: u64,
    epoch: u64,
    epoch_changed: bool,
    service_gone: bool,
    rows: usize,
    cols: usize,
    cell_size: f64,
    grid_version: u64,
    answers_buffer: VecDeque<wire::Answer>,
    latest_ranking: Option<Ranking>,
    rankings_missed: u64,
    executed_latest: Option<Sample<ipc::Service, [f32], wire::CoverageHeader>>,
    pending_latest: Option<Sample<ipc::Service, [f32], wire::CoverageHeader>>,
    events: Publisher<ipc::Service, wire::ObservationEvent, ()>,
    grids: Publisher<ipc::Service, [f32], wire::GridHeader>,
    requests: Publisher<ipc::Service, wire::Request, ()>,
    answers: Subscriber<ipc::Service, wire::Answer, ()>,
    rankings: Subscriber<ipc::Service, [wire::RankEntry], wire::RankingHeader>,
    executed: Subscriber<ipc::Service, [f32], wire::CoverageHeader>,
    pending: Subscriber<ipc::Service, [f32], wire::CoverageHeader>,
    notifier: Notifier<ipc::Service>,
    listener: Listener<ipc::Service>,
    _services: ports::Services,
    node: Node<ipc::Service>,
}

impl core::fmt::Debug for Client {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Client")
            .field("instance", &self.config.instance)
            .field("epoch", &self.epoch)
            .field("next_sequence", &self.next_sequence)
            .finish_non_exhaustive()
    }
}

impl Client {
    /// Connects to the service of `config.instance`: opens the services, waits for the published
    /// coverage grid (geometry and epoch), then resynchronises (sequence baseline).
    pub fn connect(config: ClientConfig) -> Result<Self, ClientError> {
        let names = ServiceNames::new(&config.instance).map_err(crate::service::ServiceError::from)?;
        let ipc_config = ports::config_for(&names)?;
        let node = NodeBuilder::new()
            .config(&ipc_config)
            .name(&NodeName::new("covrank-host").map_err(ports::ipc_err("node name"))?)
            .signal_handling_mode(if config.handle_signals {
                SignalHandlingMode::HandleTerminationRequests
            } else {
                SignalHandlingMode::Disabled
            })
            .create::<ipc::Service>()
            .map_err(ports::ipc_err("node"))?;
        let services = ports::open(&node, &names)?;
        let executed =
            services.executed.subscriber_builder().create().map_err(ports::ipc_err("executed subscriber"))?;
        let pending = services.pending.subscriber_builder().create().map_err(ports::ipc_err("pending subscriber"))?;
        let listener = services.wake_host.listener_builder().create().map_err(ports::ipc_err("host listener"))?;
        // The coverage grids carry the working-grid geometry and the epoch (history 1).
        let deadline = Instant::now() + config.connect_timeout;
        let first = loop {
            match executed.receive() {
                Ok(Some(s)) => break s,
                Ok(None) => {}
                Err(e) => return Err(ports::ipc_err("executed receive")(e).into()),
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(ClientError::Timeout(config.connect_timeout, "the service's coverage grid"));
            }
            let _ = listener.timed_wait(|_| {}, (deadline - now).min(Duration::from_millis(20)));
        };
        let h = *first.user_header();
        let (rows, cols) = (h.rows as usize, h.cols as usize);
        let grids = services
            .grids
            .publisher_builder()
            .max_loaned_samples(1)
            .initial_max_slice_len(rows * cols)
            .allocation_strategy(AllocationStrategy::Static)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(ports::ipc_err("grids publisher"))?;
        let mut client = Self {
            next_sequence: 1,
            epoch: h.epoch,
            epoch_changed: false,
            service_gone: false,
            rows,
            cols,
            cell_size: h.cell_size,
            grid_version: 0,
            answers_buffer: VecDeque::new(),
            latest_ranking: None,
            rankings_missed: 0,
            executed_latest: Some(first),
            pending_latest: None,
            events: services
                .events
                .publisher_builder()
                .max_loaned_samples(1)
                .backpressure_strategy(BackpressureStrategy::DiscardData)
                .create()
                .map_err(ports::ipc_err("events publisher"))?,
            grids,
            requests: services
                .requests
                .publisher_builder()
                .max_loaned_samples(1)
                .backpressure_strategy(BackpressureStrategy::DiscardData)
                .create()
                .map_err(ports::ipc_err("requests publisher"))?,
            answers: services.answers.subscriber_builder().create().map_err(ports::ipc_err("answers subscriber"))?,
            rankings: services.rankings.subscriber_builder().create().map_err(ports::ipc_err("rankings subscriber"))?,
            executed,
            pending,
            notifier: services
                .wake_service
                .notifier_builder()
                .default_event_id(ports::WAKE_DATA)
                .create()
                .map_err(ports::ipc_err("service notifier"))?,
            listener,
            _services: services,
            node,
            config,
        };
        let timeout = client.config.connect_timeout;
        let seq = client.send_request(wire::REQUEST_RESYNC)?;
        client.wait_answer(seq, timeout)?;
        client.epoch_changed = false;
        Ok(client)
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
        (self.rows, self.cols, self.cell_size)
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

    fn take_sequence(&mut self) -> u64 {
        let s = self.next_sequence;
        self.next_sequence += 1;
        s
    }

    fn after_send(&self, delivered: Result<usize, impl core::fmt::Debug>, sequence: u64) -> Result<u64, ClientError> {
        match delivered {
            Ok(0) => Err(ClientError::NotDelivered { sequence }),
            Ok(_) => {
                if self.config.notify_service {
                    let _ = self.notifier.notify();
                }
                Ok(sequence)
            }
            Err(e) => Err(ports::ipc_err("send")(e).into()),
        }
    }

    /// Sends an observation event as given, except for its sequence number, which the client
    /// assigns. Returns that sequence number.
    pub fn send_event(&mut self, mut event: wire::ObservationEvent) -> Result<u64, ClientError> {
        event.sequence = self.take_sequence();
        let r = self.events.send_copy(event);
        self.after_send(r, event.sequence)
    }

    fn id_event(&mut self, kind: u16, id: u32) -> Result<u64, ClientError> {
        self.send_event(wire::ObservationEvent { kind, id, ..Default::default() })
    }

    /// A new observation (state requested); `cost` 0 means 1.0.
    pub fn add(
        &mut self,
        id: u32,
        instrument: u16,
        x: f64,
        y: f64,
        azimuth_deg: f64,
        cost: f64,
    ) -> Result<u64, ClientError> {
        self.send_event(wire::ObservationEvent {
            sequence: 0,
            x,
            y,
            azimuth_deg,
            cost,
            id,
            kind: wire::EVENT_ADD,
            instrument,
        })
    }
    /// requested -> pending
    pub fn schedule(&mut self, id: u32) -> Result<u64, ClientError> {
        self.id_event(wire::EVENT_SCHEDULE, id)
    }
    /// pending -> requested
    pub fn unschedule(&mut self, id: u32) -> Result<u64, ClientError> {
        self.id_event(wire::EVENT_UNSCHEDULE, id)
    }
    /// pending -> committed
    pub fn commit(&mut self, id: u32) -> Result<u64, ClientError> {
        self.id_event(wire::EVENT_COMMIT, id)
    }
    /// committed -> executed
    pub fn execute(&mut self, id: u32) -> Result<u64, ClientError> {
        self.id_event(wire::EVENT_EXECUTE, id)
    }
    /// committed -> requested
    pub fn rescind(&mut self, id: u32) -> Result<u64, ClientError> {
        self.id_event(wire::EVENT_RESCIND, id)
    }
    /// any state but executed -> gone
    pub fn withdraw(&mut self, id: u32) -> Result<u64, ClientError> {
        self.id_event(wire::EVENT_WITHDRAW, id)
    }

    /// Sends a request (`REQUEST_*`); returns its sequence number.
    pub fn send_request(&mut self, kind: u16) -> Result<u64, ClientError> {
        let sequence = self.take_sequence();
        let r = self.requests.send_copy(wire::Request { sequence, kind, _pad: [0; 6] });
        self.after_send(r, sequence)
    }

    /// Sends a grid whose `len` values are produced by `value(i)` (row-major index) and written
    /// straight into the loaned shared memory, no intermediate buffer. The header's sequence
    /// number and version are assigned by the client. `len` is normally `rows * cols` of the
    /// header; the service refuses any other length.
    pub fn send_grid_with(
        &mut self,
        mut header: wire::GridHeader,
        len: usize,
        value: impl FnMut(usize) -> f32,
    ) -> Result<u64, ClientError> {
        if len > self.rows * self.cols {
            return Err(ClientError::BadGrid { len, reason: "more values than the working grid has" });
        }
        header.sequence = self.take_sequence();
        self.grid_version += 1;
        header.version = self.grid_version;
        let mut sample = self.grids.loan_slice_uninit(len).map_err(ports::ipc_err("grid loan"))?;
        *sample.user_header_mut() = header;
        let r = sample.write_from_fn(value).send();
        self.after_send(r, header.sequence)
    }

    /// Sends `values` (row-major, `window.rows * window.cols` of them) for the working-grid
    /// cells of `window`, copied once straight into the loaned shared memory. `kind` is
    /// `GRID_TERRAIN` or `GRID_PRIORITY`; `scope` `GRID_FULL` (window = whole grid) or `GRID_PATCH`.
    pub fn send_grid(&mut self, kind: u16, scope: u16, window: CellWindow, values: &[f32]) -> Result<u64, ClientError> {
        let n = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
        let header = wire::GridHeader {
            sequence: 0,
            version: 0,
            cell_size: self.cell_size,
            row0: n(window.row0),
            col0: n(window.col0),
            rows: n(window.rows),
            cols: n(window.cols),
            kind,
            scope,
            _pad: 0,
        };
        self.send_grid_raw(header, values)
    }

    /// Sends `values` under `header` as given (length not checked against the header: the service
    /// validates it). Sequence and version are assigned by the client.
    pub fn send_grid_raw(&mut self, mut header: wire::GridHeader, values: &[f32]) -> Result<u64, ClientError> {
        if values.len() > self.rows * self.cols {
            return Err(ClientError::BadGrid { len: values.len(), reason: "more values than the working grid has" });
        }
        header.sequence = self.take_sequence();
        self.grid_version += 1;
        header.version = self.grid_version;
        let mut sample = self.grids.loan_slice_uninit(values.len()).map_err(ports::ipc_err("grid loan"))?;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_slice(values);
        let r = sample.send();
        self.after_send(r, header.sequence)
    }

    // ---- receiving

    fn note_epoch(&mut self, epoch: u64) {
        if epoch != self.epoch {
            tracing::warn!(old = self.epoch, new = epoch, "service epoch changed");
            self.epoch = epoch;
            self.epoch_changed = true;
            self.service_gone = false;
        }
    }

    fn pump(&mut self) -> Result<(), ClientError> {
        loop {
            match self.answers.receive() {
                Ok(Some(s)) => {
                    let a = *s.payload();
                    self.note_epoch(a.epoch);
                    self.answers_buffer.push_back(a);
                }
                Ok(None) => break,
                Err(e) => return Err(ports::ipc_err("answers receive")(e).into()),
            }
        }
        loop {
            match self.rankings.receive() {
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
                Err(e) => return Err(ports::ipc_err("rankings receive")(e).into()),
            }
        }
        Ok(())
    }

    fn wait_step(&mut self, deadline: Instant) -> Result<bool, ClientError> {
        let now = Instant::now();
        if now >= deadline {
            if self.service_gone {
                return Err(ClientError::ServiceGone);
            }
            return Ok(false);
        }
        match self.config.wait {
            WaitMode::Spin => core::hint::spin_loop(),
            WaitMode::Sleep => {
                let mut dead = false;
                let _ = self.listener.timed_wait(
                    |ev| {
                        if ev.id == ports::WAKE_DEAD {
                            dead = true;
                        }
                    },
                    deadline - now,
                );
                if dead {
                    // Keep waiting: a restarted service may answer before the timeout; the host
                    // can check `service_gone()` and the error says what happened.
                    tracing::warn!("the service's notifier died");
                    self.service_gone = true;
                }
            }
        }
        Ok(true)
    }

    /// Waits for the answer to message `sequence`.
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

    /// Waits for a ranking that reflects message `sequence` (its `last_sequence` >= `sequence`);
    /// with `full`, only a full ranking counts.
    pub fn wait_ranking(&mut self, sequence: u64, full: bool, timeout: Duration) -> Result<Ranking, ClientError> {
        let deadline = Instant::now() + timeout;
        loop {
            self.pump()?;
            if let Some(r) = &self.latest_ranking
                && r.header.last_sequence >= sequence
                && r.header.epoch == self.epoch
                && (!full || r.header.flags & wire::RANKING_FLAG_FULL != 0)
            {
                return Ok(r.clone());
            }
            if !self.wait_step(deadline)? {
                return Err(ClientError::Timeout(timeout, "a ranking"));
            }
        }
    }

    /// The latest ranking received so far (after draining what arrived).
    pub fn latest_ranking(&mut self) -> Result<Option<Ranking>, ClientError> {
        self.pump()?;
        Ok(self.latest_ranking.clone())
    }

    /// Sends message via `send`, waits for its answer, and when it was applied waits for the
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

    /// Requests and waits for the full ranking.
    pub fn full_ranking(&mut self, timeout: Duration) -> Result<Ranking, ClientError> {
        let seq = self.send_request(wire::REQUEST_FULL_RANKING)?;
        let answer = self.wait_answer(seq, timeout)?;
        if answer.code != wire::OK {
            return Err(ClientError::Timeout(timeout, "a full ranking (request refused)"));
        }
        self.wait_ranking(seq, true, timeout)
    }

    /// Resynchronises after a new epoch: new sequence baseline, full ranking, fresh coverage.
    pub fn resync(&mut self, timeout: Duration) -> Result<Ranking, ClientError> {
        let seq = self.send_request(wire::REQUEST_RESYNC)?;
        self.wait_answer(seq, timeout)?;
        self.epoch_changed = false;
        self.wait_ranking(seq, true, timeout)
    }

    /// The latest executed coverage E (zero-copy view while borrowed).
    pub fn executed_coverage(&mut self) -> Result<Option<CoverageView<'_>>, ClientError> {
        self.coverage(wire::MATRIX_EXECUTED)
    }

    /// The latest pending coverage P (zero-copy view while borrowed).
    pub fn pending_coverage(&mut self) -> Result<Option<CoverageView<'_>>, ClientError> {
        self.coverage(wire::MATRIX_PENDING)
    }

    fn coverage(&mut self, matrix: u16) -> Result<Option<CoverageView<'_>>, ClientError> {
        let (sub, slot) = if matrix == wire::MATRIX_EXECUTED {
            (&self.executed, &mut self.executed_latest)
        } else {
            (&self.pending, &mut self.pending_latest)
        };
        // One borrowed sample per subscriber: release the held one only when a newer one waits.
        while sub.has_samples().map_err(ports::ipc_err("coverage poll"))? {
            *slot = None;
            match sub.receive() {
                Ok(Some(s)) => *slot = Some(s),
                Ok(None) => break,
                Err(e) => return Err(ports::ipc_err("coverage receive")(e).into()),
            }
        }
        Ok(slot.as_ref().map(|sample| CoverageView { sample }))
    }

    /// Waits until the coverage grids belong to the ranking `header` or a later one: E at least
    /// at its `executed_version` and P at least at its `pending_version`, both of its epoch.
    pub fn wait_coverage(&mut self, header: &wire::RankingHeader, timeout: Duration) -> Result<(), ClientError> {
        let deadline = Instant::now() + timeout;
        loop {
            let e = self.executed_coverage()?.map(|c| (c.header().version, c.header().epoch));
            let p = self.pending_coverage()?.map(|c| (c.header().version, c.header().epoch));
            if let (Some(e), Some(p)) = (e, p)
                && e.0 >= header.executed_version
                && p.0 >= header.pending_version
                && e.1 == header.epoch
                && p.1 == header.epoch
            {
                return Ok(());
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

    /// True once the service's death was observed.
    pub fn service_gone(&self) -> bool {
        self.service_gone
    }
}

/// A borrowed view of a coverage matrix in shared memory.
#[derive(Debug)]
pub struct CoverageView<'a> {
    sample: &'a Sample<ipc::Service, [f32], wire::CoverageHeader>,
}

impl CoverageView<'_> {
    /// Version, geometry, score, epoch.
    pub fn header(&self) -> &wire::CoverageHeader {
        self.sample.user_header()
    }
    /// Row-major values of the working grid.
    pub fn values(&self) -> &[f32] {
        self.sample.payload()
    }
}
