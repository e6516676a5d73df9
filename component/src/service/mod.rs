//! The coverage-ranking service: the engine behind iceoryx2 publish-subscribe and event services
//! (no request-response, so the contract can later cross hosts on iceoryx2's link).
//!
//! One event loop per service: it sleeps on a WaitSet attached to the `wake/service` listener
//! (with a housekeeping tick), or spins, or spins for a while then sleeps ([`Mode`]). Each wake it
//! drains the `events`, `grids` and `requests` streams in host sequence order, validates every
//! message at the edge ([`edge`]) into engine types, applies it, answers it ([`Answer`]), and after
//! each applied message publishes a ranking (top K requested, bottom K pending, scores, upper
//! bound, suggested add and shed, the epoch). At the end of a batch that could change E or P
//! (anything but adds and commits) it publishes the executed and pending coverage matrices with a new version;
//! then it notifies the host.
//! The housekeeping tick runs `update_connections` (so late subscribers get the history) and
//! `try_cleanup_dead_nodes` (stale resources of a dead host).
//!
//! Host data never panics the service: every refusal is an error answer naming the field, and the
//! state is unchanged.
//!
//! # Shared memory needed (`/dev/shm`)
//!
//! A publisher's data segment holds max_subscribers x (subscriber buffer + borrowed) + history +
//! loaned samples of its largest slice. With `cells` = working-grid rows x cols:
//!
//! | stream | samples | bytes |
//! |---|---|---|
//! | `grids` (host publisher) | 1 x (2 + 1) + 1 loaned | 16 x cells |
//! | `coverage/executed`, `coverage/pending` | 2 x (1 + 1) + 1 history + 1 loaned, each | 2 x 24 x cells |
//! | `rankings` | 2 x (4 + 1) + 1 + 2, of (2 K or all observations) x 24 B | < 1 MB for K = 32 |
//! | `events`, `answers`, `requests` | fixed 48-byte messages | < 64 KB |
//!
//! About 64 x cells bytes in all: 16.8 MB for a 512 x 512 working grid, 64 MB for 1000 x 1000.
//! A container's default 64 MB /dev/shm is too small for that (iceoryx2 then fails with SIGBUS on
//! first touch): give it room (`--shm-size`) or downsample the DEM.
//!
//! [`Answer`]: covrank_ipc_types::Answer

pub mod adapter;
pub mod edge;
pub mod ports;

use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use covrank_ipc_types::{self as wire, InstanceNameError, ServiceNames};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::waitset::WaitSetRunResult;

use adapter::{ObsId, RankingEngine, Rejection};
use edge::{EdgeContext, RequestKind};

/// Errors that stop the service (start-up or transport failures; host data never does).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServiceError {
    /// The instance prefix is not a valid name.
    #[error("bad instance prefix: {0}")]
    Instance(#[from] InstanceNameError),
    /// A service of the instance exists with other message types: its other side was built
    /// against another version of the wire contract (the version is part of every type name).
    #[error(
        "{context}: the other side speaks another wire version than this build's {wire_version} (rebuild both against one covrank-ipc-types)"
    )]
    WireMismatch {
        /// which service
        context: &'static str,
        /// this build's [`covrank_ipc_types::WIRE_VERSION`]
        wire_version: u32,
    },
    /// An iceoryx2 call failed.
    #[error("iceoryx2 {context}: {message}")]
    Ipc {
        /// what was being done
        context: &'static str,
        /// the iceoryx2 error
        message: String,
    },
}

/// How the event loop waits for the next message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Busy-poll the subscribers: lowest latency, costs a core. Benchmarks only.
    Spin,
    /// Busy-poll for [`ServiceConfig::spin_window`] after the last message, then sleep.
    SpinSleep,
    /// Sleep on the WaitSet until the host notifies (the default; tests use it).
    #[default]
    Sleep,
}

/// Service settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ServiceConfig {
    /// instance prefix (service names and /dev/shm files derive from it)
    pub instance: String,
    /// waiting strategy
    pub mode: Mode,
    /// K: requested and pending entries in each ranking (also the k of the upper bound)
    pub top_k: usize,
    /// housekeeping period
    pub tick: Duration,
    /// how long [`Mode::SpinSleep`] spins after the last message
    pub spin_window: Duration,
    /// notify the host after publishing (a host that spins does not need it)
    pub notify_host: bool,
    /// let iceoryx2 handle SIGINT/SIGTERM (the loop then returns cleanly)
    pub handle_signals: bool,
}

impl ServiceConfig {
    /// Defaults for an instance: sleep mode, K = 32, 100 ms tick, 1 ms spin window.
    pub fn new(instance: &str) -> Self {
        Self {
            instance: instance.to_owned(),
            mode: Mode::Sleep,
            top_k: 32,
            tick: Duration::from_millis(100),
            spin_window: Duration::from_millis(1),
            notify_host: true,
            handle_signals: true,
        }
    }
}

/// Why the event loop returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    /// SIGINT or SIGTERM
    TerminationRequest,
    /// the stop flag was raised (in-process use)
    Requested,
}

/// A message taken from a host stream, waiting for its turn in sequence order.
enum Incoming {
    Event(wire::ObservationEvent),
    Grid(Sample<ipc::Service, [f32], wire::GridHeader>),
    Request(wire::Request),
}

impl Incoming {
    fn sequence(&self) -> u64 {
        match self {
            Incoming::Event(e) => e.sequence,
            Incoming::Grid(s) => s.user_header().sequence,
            Incoming::Request(r) => r.sequence,
        }
    }
}

/// Everything but the listener (which the WaitSet borrows while the core is mutated).
struct Core<E> {
    engine: E,
    config: ServiceConfig,
    epoch: u64,
    edge: EdgeContext,
    events: Subscriber<ipc::Service, wire::ObservationEvent, ()>,
    grids: Subscriber<ipc::Service, [f32], wire::GridHeader>,
    requests: Subscriber<ipc::Service, wire::Request, ()>,
    answers: Publisher<ipc::Service, wire::Answer, ()>,
    rankings: Publisher<ipc::Service, [wire::RankEntry], wire::RankingHeader>,
    executed: Publisher<ipc::Service, [f32], wire::CoverageHeader>,
    pending: Publisher<ipc::Service, [f32], wire::CoverageHeader>,
    notifier: Notifier<ipc::Service>,
    heads: [Option<Incoming>; 3],
    next_expected: Option<u64>,
    last_sequence: u64,
    ranking_number: u64,
    /// the versions of E and P last published (`None`: publish again, at start and on resync)
    published: [Option<u64>; 2],
    suggestion: (Option<ObsId>, Option<ObsId>),
    /// counts host messages handled (for tests and logs)
    handled: u64,
    _services: ports::Services,
}

/// A running service instance: owns the engine and the iceoryx2 ports.
pub struct CoverageService<E: RankingEngine> {
    core: Core<E>,
    listener: Listener<ipc::Service>,
    node: Node<ipc::Service>,
}

impl<E: RankingEngine> core::fmt::Debug for CoverageService<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("CoverageService")
            .field("instance", &self.core.config.instance)
            .field("epoch", &self.core.epoch)
            .finish_non_exhaustive()
    }
}

/// A fresh service epoch: wall-clock nanoseconds mixed with the process id (never 0).
pub fn new_epoch() -> u64 {
    let nanos = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
    (nanos ^ u64::from(std::process::id()).rotate_left(48)).max(1)
}

impl<E: RankingEngine> CoverageService<E> {
    /// Creates the node, the services and the ports, and publishes the initial coverage grids
    /// and ranking (so a host that connects learns the geometry and the epoch).
    pub fn new(engine: E, config: ServiceConfig) -> Result<Self, ServiceError> {
        let names = ServiceNames::new(&config.instance)?;
        let ipc_config = ports::config_for(&names)?;
        let signals = if config.handle_signals {
            SignalHandlingMode::HandleTerminationRequests
        } else {
            SignalHandlingMode::Disabled
        };
        let node = NodeBuilder::new()
            .config(&ipc_config)
            .name(&NodeName::new("covrank-service").map_err(ports::ipc_err("node name"))?)
            .signal_handling_mode(signals)
            .create::<ipc::Service>()
            .map_err(ports::ipc_err("node"))?;
        let services = ports::open(&node, &names)?;
        let cells = engine.geometry().len();
        let top_k = config.top_k.max(1);
        let core = Core {
            edge: EdgeContext { geometry: *engine.geometry(), instruments: engine.instrument_count() },
            events: services.events.subscriber_builder().create().map_err(ports::ipc_err("events subscriber"))?,
            grids: services.grids.subscriber_builder().create().map_err(ports::ipc_err("grids subscriber"))?,
            requests: services.requests.subscriber_builder().create().map_err(ports::ipc_err("requests subscriber"))?,
            answers: services
                .answers
                .publisher_builder()
                .max_loaned_samples(1)
                .create()
                .map_err(ports::ipc_err("answers publisher"))?,
            rankings: services
                .rankings
                .publisher_builder()
                .max_loaned_samples(2)
                .initial_max_slice_len((2 * top_k).max(256))
                .allocation_strategy(AllocationStrategy::PowerOfTwo)
                .create()
                .map_err(ports::ipc_err("rankings publisher"))?,
            executed: services
                .executed
                .publisher_builder()
                .max_loaned_samples(1)
                .initial_max_slice_len(cells)
                .allocation_strategy(AllocationStrategy::Static)
                .create()
                .map_err(ports::ipc_err("executed publisher"))?,
            pending: services
                .pending
                .publisher_builder()
                .max_loaned_samples(1)
                .initial_max_slice_len(cells)
                .allocation_strategy(AllocationStrategy::Static)
                .create()
                .map_err(ports::ipc_err("pending publisher"))?,
            notifier: services
                .wake_host
                .notifier_builder()
                .default_event_id(ports::WAKE_DATA)
                .create()
                .map_err(ports::ipc_err("host notifier"))?,
            heads: [None, None, None],
            next_expected: None,
            last_sequence: 0,
            ranking_number: 0,
            published: [None, None],
            suggestion: (None, None),
            handled: 0,
            epoch: new_epoch(),
            engine,
            config: ServiceConfig { top_k, ..config },
            _services: services,
        };
        let listener =
            core._services.wake_service.listener_builder().create().map_err(ports::ipc_err("service listener"))?;
        let mut service = Self { core, listener, node };
        service.core.refresh_suggestions();
        service.core.publish_ranking(false);
        service.core.publish_coverage();
        service.core.notify();
        tracing::info!(instance = %service.core.config.instance, epoch = service.core.epoch, cells, "covrank service up");
        Ok(service)
    }

    /// The service epoch announced in every answer, ranking and coverage grid.
    pub fn epoch(&self) -> u64 {
        self.core.epoch
    }

    /// The engine (read-only).
    pub fn engine(&self) -> &E {
        &self.core.engine
    }

    /// Runs the event loop until SIGINT/SIGTERM (when signals are handled) or until `stop`
    /// returns true (checked at least every tick).
    pub fn run(self, stop: impl Fn() -> bool) -> Result<Stop, ServiceError> {
        let Self { mut core, listener, node } = self;
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(if core.config.handle_signals {
                SignalHandlingMode::HandleTerminationRequests
            } else {
                SignalHandlingMode::Disabled
            })
            .create::<ipc::Service>()
            .map_err(ports::ipc_err("waitset"))?;
        let guard = waitset.attach_notification(&listener).map_err(ports::ipc_err("waitset attach"))?;
        let drain_listener = || {
            // Drain every pending notification, or the WaitSet wakes again at once.
            let _ = listener.try_wait(|_| {});
        };
        let tick = core.config.tick;
        let mut last_tick = Instant::now();
        let mut last_activity = Instant::now();
        let mut ticks: u64 = 0;
        loop {
            let sleep = match core.config.mode {
                Mode::Sleep => true,
                Mode::Spin => false,
                Mode::SpinSleep => last_activity.elapsed() >= core.config.spin_window,
            };
            if sleep {
                let result = waitset.wait_and_process_once_with_timeout(
                    |id| {
                        if id.has_event_from(&guard) {
                            drain_listener();
                        }
                        CallbackProgression::Continue
                    },
                    tick,
                );
                match result {
                    Ok(WaitSetRunResult::TerminationRequest) => return Ok(Stop::TerminationRequest),
                    Ok(_) => {}
                    Err(e) => return Err(ports::ipc_err("waitset wait")(e)),
                }
            }
            let n = core.drain();
            if n > 0 {
                last_activity = Instant::now();
                if !sleep {
                    drain_listener();
                }
            } else if !sleep {
                core::hint::spin_loop();
            }
            if last_tick.elapsed() >= tick {
                last_tick = Instant::now();
                ticks += 1;
                core.housekeeping(&node, ticks);
                if !sleep {
                    drain_listener();
                    if core.config.handle_signals && node.wait(Duration::ZERO).is_err() {
                        return Ok(Stop::TerminationRequest);
                    }
                }
                if stop() {
                    return Ok(Stop::Requested);
                }
            }
        }
    }
}

impl<E: RankingEngine> Core<E> {
    fn receive(&mut self, stream: usize) {
        if self.heads[stream].is_some() {
            return;
        }
        let got = match stream {
            0 => self.events.receive().map(|s| s.map(|s| Incoming::Event(*s.payload()))).map_err(|e| format!("{e:?}")),
            1 => self.grids.receive().map(|s| s.map(Incoming::Grid)).map_err(|e| format!("{e:?}")),
            _ => self
                .requests
                .receive()
                .map(|s| s.map(|s| Incoming::Request(*s.payload())))
                .map_err(|e| format!("{e:?}")),
        };
        match got {
            Ok(next) => self.heads[stream] = next,
            Err(e) => tracing::warn!(stream, error = %e, "receive failed"),
        }
    }

    /// The stream whose head has the smallest sequence number.
    fn earliest(&self) -> Option<usize> {
        (0..3).filter_map(|i| self.heads[i].as_ref().map(|m| (m.sequence(), i))).min().map(|(_, i)| i)
    }

    /// Handles every message available, in host sequence order. Returns how many.
    fn drain(&mut self) -> usize {
        let mut n = 0;
        loop {
            for s in 0..3 {
                self.receive(s);
            }
            if self.earliest().is_none() {
                break;
            }
            // The host sent every smaller sequence number before the earliest head we hold, so
            // polling the empty streams once more now sees them: the order is exact.
            for s in 0..3 {
                self.receive(s);
            }
            let Some(i) = self.earliest() else { break };
            let Some(msg) = self.heads[i].take() else { break };
            self.handle(msg);
            n += 1;
        }
        if n > 0 {
            self.publish_coverage();
            self.notify();
        }
        n
    }

    fn handle(&mut self, msg: Incoming) {
        let sequence = msg.sequence();
        let is_resync = matches!(&msg, Incoming::Request(r) if r.kind == wire::REQUEST_RESYNC);
        let mut answer = wire::Answer {
            sequence,
            epoch: self.epoch,
            expected_sequence: self.next_expected.unwrap_or(sequence),
            ..Default::default()
        };
        let span = tracing::debug_span!("message", sequence, epoch = self.epoch);
        let _enter = span.enter();
        self.handled += 1;
        match self.next_expected {
            Some(expected) if !is_resync && sequence < expected => {
                answer.code = wire::ERR_STALE_SEQUENCE;
                answer.set_field("sequence");
                tracing::warn!(sequence, expected, "stale sequence number refused");
                self.send_answer(&answer);
                return;
            }
            Some(expected) if !is_resync && sequence > expected => {
                answer.flags |= wire::ANSWER_FLAG_SEQUENCE_GAP;
                tracing::warn!(sequence, expected, missed = sequence - expected, "sequence gap");
            }
            _ => {}
        }
        self.next_expected = Some(sequence.saturating_add(1));
        self.last_sequence = sequence;
        let result = match msg {
            Incoming::Event(ev) => {
                tracing::debug!(kind = ev.kind, id = ev.id, "event");
                edge::decode_event(&ev, &self.edge).and_then(|e| self.engine.apply(&e)).map(|()| true)
            }
            Incoming::Grid(sample) => {
                let h = *sample.user_header();
                tracing::debug!(kind = h.kind, scope = h.scope, rows = h.rows, cols = h.cols, "grid");
                let decoded = edge::decode_grid(&h, sample.payload(), &self.edge);
                drop(sample);
                decoded.and_then(|e| self.engine.apply(&e)).map(|()| true)
            }
            Incoming::Request(r) => edge::decode_request(&r).map(|kind| {
                tracing::debug!(?kind, "request");
                match kind {
                    RequestKind::FullRanking => self.publish_ranking(true),
                    RequestKind::Resync => {
                        self.publish_ranking(true);
                        self.published = [None, None];
                    }
                }
                false
            }),
        };
        match result {
            Ok(true) => {
                self.refresh_suggestions();
                self.publish_ranking(false);
            }
            Ok(false) => {}
            Err(Rejection { code, field, message }) => {
                answer.code = code;
                answer.set_field(field);
                tracing::info!(code, field, %message, "message refused");
            }
        }
        self.send_answer(&answer);
    }

    fn refresh_suggestions(&mut self) {
        self.suggestion = (self.engine.suggest_add(), self.engine.suggest_shed());
    }

    fn send_answer(&mut self, answer: &wire::Answer) {
        if let Err(e) = self.answers.send_copy(*answer) {
            tracing::warn!(error = ?e, sequence = answer.sequence, "answer not sent");
        }
    }

    fn notify(&self) {
        if self.config.notify_host
            && let Err(e) = self.notifier.notify()
        {
            tracing::warn!(error = ?e, "host notification failed");
        }
    }

    fn ranking_header(&self, full: bool) -> wire::RankingHeader {
        let counts = self.engine.counts();
        let (add, shed) = self.suggestion;
        let mut flags = if full { wire::RANKING_FLAG_FULL } else { 0 };
        if add.is_some() {
            flags |= wire::RANKING_FLAG_HAS_ADD;
        }
        if shed.is_some() {
            flags |= wire::RANKING_FLAG_HAS_SHED;
        }
        let c32 = |n: usize| u32::try_from(n).unwrap_or(u32::MAX);
        wire::RankingHeader {
            epoch: self.epoch,
            last_sequence: self.last_sequence,
            ranking_number: self.ranking_number,
            executed_version: self.engine.executed_version(),
            pending_version: self.engine.pending_version(),
            executed_score: self.engine.executed_score(),
            pending_score: self.engine.pending_score(),
            upper_bound: self.engine.upper_bound(self.config.top_k),
            suggested_add: add.unwrap_or(wire::NO_ID),
            suggested_shed: shed.unwrap_or(wire::NO_ID),
            requested: c32(counts.requested),
            pending: c32(counts.pending),
            committed: c32(counts.committed),
            executed: c32(counts.executed),
            n_requested: 0,
            n_pending: 0,
            upper_bound_k: c32(self.config.top_k),
            flags,
        }
    }

    /// Publishes a ranking: top K requested and bottom K pending, or everything when `full`.
    /// Entries are written straight into the loaned sample.
    fn publish_ranking(&mut self, full: bool) {
        self.ranking_number += 1;
        let counts = self.engine.counts();
        let k = if full { usize::MAX } else { self.config.top_k };
        let (want_req, want_pend) = (counts.requested.min(k), counts.pending.min(k));
        let mut header = self.ranking_header(full);
        let mut sample = match self.rankings.loan_slice_uninit(want_req + want_pend) {
            Ok(s) => s,
            Err(e) => {
                tracing::warn!(error = ?e, "ranking not published");
                return;
            }
        };
        let slots = sample.payload_mut();
        let (req_slots, pend_slots) = slots.split_at_mut(want_req);
        let mut n_req = 0;
        for (slot, e) in req_slots.iter_mut().zip(self.engine.requested_ranking()) {
            slot.write(edge::wire_entry(&e));
            n_req += 1;
        }
        let mut n_pend = 0;
        for (slot, e) in pend_slots.iter_mut().zip(self.engine.pending_ranking()) {
            slot.write(edge::wire_entry(&e));
            n_pend += 1;
        }
        // Counts and iterators agree in a correct engine; if not, keep the slice initialised and
        // say in the header how many entries are real.
        for slot in req_slots.iter_mut().skip(n_req) {
            slot.write(wire::RankEntry { id: wire::NO_ID, ..Default::default() });
        }
        for slot in pend_slots.iter_mut().skip(n_pend) {
            slot.write(wire::RankEntry { id: wire::NO_ID, ..Default::default() });
        }
        if n_req != want_req {
            // entries after n_req are padding; the pending ones start at want_req
            tracing::warn!(n_req, want_req, "engine counts and requested ranking disagree");
        }
        header.n_requested = u32::try_from(want_req).unwrap_or(u32::MAX);
        header.n_pending = u32::try_from(want_pend).unwrap_or(u32::MAX);
        *sample.user_header_mut() = header;
        // SAFETY: every element of the loaned slice was written above (the real entries, then
        // padding entries for any slot the iterators did not fill).
        let sample = unsafe { sample.assume_init() };
        if let Err(e) = sample.send() {
            tracing::warn!(error = ?e, "ranking not sent");
        }
    }

    /// Publishes each of E and P whose version moved since it was last published (or every one
    /// after a resync request or at start): one memcpy of the grid into the loan. A schedule
    /// copies P only, an execute E only, an add or a commit neither.
    fn publish_coverage(&mut self) {
        let g = *self.engine.geometry();
        let c32 = |n: usize| u32::try_from(n).unwrap_or(u32::MAX);
        for (i, which) in [wire::MATRIX_EXECUTED, wire::MATRIX_PENDING].into_iter().enumerate() {
            let (publisher, grid, score, version) = if which == wire::MATRIX_EXECUTED {
                (
                    &self.executed,
                    self.engine.executed_matrix(),
                    self.engine.executed_score(),
                    self.engine.executed_version(),
                )
            } else {
                (
                    &self.pending,
                    self.engine.pending_matrix(),
                    self.engine.pending_score(),
                    self.engine.pending_version(),
                )
            };
            if self.published[i] == Some(version) {
                continue;
            }
            let mut sample = match publisher.loan_slice_uninit(grid.data().len()) {
                Ok(s) => s,
                Err(e) => {
                    tracing::warn!(error = ?e, matrix = which, "coverage not published");
                    continue;
                }
            };
            *sample.user_header_mut() = wire::CoverageHeader {
                epoch: self.epoch,
                version,
                last_sequence: self.last_sequence,
                score,
                cell_size: g.cell_size,
                origin_x: g.origin_x,
                origin_y: g.origin_y,
                rows: c32(g.rows),
                cols: c32(g.cols),
                matrix: which,
                _pad: [0; 6],
            };
            match sample.write_from_slice(grid.data()).send() {
                Ok(_) => self.published[i] = Some(version),
                Err(e) => tracing::warn!(error = ?e, matrix = which, "coverage not sent"),
            }
        }
    }

    fn housekeeping(&mut self, node: &Node<ipc::Service>, ticks: u64) {
        for (name, r) in [
            ("answers", self.answers.update_connections()),
            ("rankings", self.rankings.update_connections()),
            ("executed", self.executed.update_connections()),
            ("pending", self.pending.update_connections()),
        ] {
            if let Err(e) = r {
                tracing::warn!(publisher = name, error = ?e, "update_connections failed");
            }
        }
        if ticks.is_multiple_of(10) {
            let state = node.try_cleanup_dead_nodes();
            tracing::trace!(?state, "dead node cleanup");
        }
    }
}

#[cfg(test)]
mod tests;
