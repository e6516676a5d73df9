//! The coverage-ranking service: the engine behind iceoryx2 publish-subscribe and event services
//! (no request-response, so the contract can later cross hosts on iceoryx2's link). The contract
//! itself (streams, control, changed windows) is documented in `covrank_ipc_types`.
//!
//! One event loop per service: it sleeps on a WaitSet attached to the `wake/service` listener
//! (with a housekeeping tick), or spins, or spins for a while then sleeps ([`Mode`]). Each wake it
//! drains the `events`, `grids` and `requests` streams: messages of the controlling host in its
//! sequence order, everything else (claims, messages of hosts not in control) at once. Every
//! message is validated at the edge ([`edge`]) into engine types, applied, and answered,
//! addressed to its host: each applied event or grid by its ranking (top K requested, bottom K
//! pending, scores, upper bound, suggested add and shed, the epoch; flagged
//! [`RANKING_FLAG_ANSWER`](covrank_ipc_types::RANKING_FLAG_ANSWER), one send instead of two),
//! everything else by an [`Answer`]. Each answer (and ranking) is held back until the next
//! message is handled or the batch ends. At the end of a batch it publishes, per matrix that
//! changed, the full grid when it is due (the change larger than [`ServiceConfig::window_cells`],
//! after a patch, whose effect may reach anywhere, after a claim or a resync, on
//! [`WAKE_RESEND`](covrank_ipc_types::WAKE_RESEND) and at [`ServiceConfig::keyframe_interval`]);
//! then it sends the ranking of the batch's last message (filled in right after the engine
//! applied it) carrying the changed windows (the union of the blocks of the observations whose
//! events changed a matrix), or a ranking that answers nothing and carries them followed by the
//! answer, and notifies the hosts. So a host that has a message's answer has its ranking and
//! coverage too, in one sample.
//! The housekeeping tick runs `update_connections` (so late subscribers get the history),
//! `try_cleanup_dead_nodes` (stale resources of a dead host) and releases the claim of a
//! controlling host whose node is gone.
//!
//! Host data never panics the service: every refusal is an error answer naming the field, and the
//! state is unchanged. Adds beyond the configured capacity are refused ([`limits`]). With a state
//! directory the service journals what it applies and restores it on restart ([`durable`]).
//!
//! # Shared memory needed (`/dev/shm`)
//!
//! A publisher's data segment holds max_subscribers x (subscriber buffer + borrowed) + history +
//! loaned samples of its largest slice. With `cells` = working-grid rows x cols, `s` = 2 + the
//! monitors (4 by default) and `w` = `window_cells`:
//!
//! | stream | samples | bytes |
//! |---|---|---|
//! | `grids` (controlling host's publisher) | 1 x (2 + 1) + 1 loaned | 16 x cells |
//! | `coverage/executed`, `coverage/pending` | s x (1 + 1) + 1 history + 1 loaned, each | 2 x 4 x (2 s + 2) x cells |
//! | `rankings` | s x (4 + 2) + 1 + 2, each (2 K or all observations) x 24 B + 2 x 4 x w | 8 x (6 s + 3) x w + < 1 MB for K = 32 |
//! | `descriptor`, `events`, `answers`, `requests` | fixed messages | < 1 MB |
//!
//! About 96 x cells + 216 x w bytes by default (w = min(65 536, cells)): 39 MB for a 512 x 512
//! working grid, 417 MB for 2048 x 2048 (measured: 35 MB and 350 MB before a host attaches and
//! creates its `grids` publisher; iceoryx2 maps it all, pages are touched as samples are used).
//! A container's default 64 MB /dev/shm is too small for large grids (iceoryx2 then fails with
//! SIGBUS on first touch): give it room (`--shm-size`), fewer monitors, or downsample the DEM.
//!
//! [`Answer`]: covrank_ipc_types::Answer

pub mod adapter;
mod control;
mod coverage;
pub mod durable;
pub mod edge;
pub mod journal;
pub mod limits;
pub mod snapshot;
mod spare;

use std::cell::Cell;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use covrank_ipc_types::{self as wire, ErrorCode, RequestKind, ServiceNames};
use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::waitset::WaitSetRunResult;

use crate::transport::{self, Services, Side, TransportError, ipc_err};
use adapter::{Event, ObsId, RankingEngine, Rejection};
use coverage::{Dirty, DueWindow};
use durable::Durable;
pub use durable::{Restored, StateConfig};
use edge::EdgeContext;
use journal::{Entry, EventRecord};
use limits::Limits;
use limits::ranking_slice_limit;
use snapshot::DurableEngine;
use spare::Spares;

/// Errors that stop the service (start-up or transport failures; host data never does).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServiceError {
    /// Setting up iceoryx2 failed (bad prefix, another wire version, an iceoryx2 error).
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The engine's instrument catalogue does not fit the descriptor's fixed capacity.
    #[error("the instrument catalogue does not fit the descriptor: {0}")]
    Catalogue(String),
    /// The state directory cannot be read or written, or belongs to another site.
    #[error("service state: {0}")]
    State(String),
    /// A configured size is above its cap.
    #[error("{0}")]
    Limit(String),
}

/// How the event loop waits for the next message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Busy-poll the subscribers: lowest latency, costs a core. Benchmarks only.
    Spin,
    /// Busy-poll for [`ServiceConfig::spin_window`] after the last message, then sleep.
    SpinSleep,
    /// Sleep on the WaitSet until a host notifies (the default; tests use it).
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
    /// notify the hosts after publishing (hosts that spin do not need it)
    pub notify_host: bool,
    /// let iceoryx2 handle SIGINT/SIGTERM (the loop then returns cleanly)
    pub handle_signals: bool,
    /// read-only monitors the service streams take besides the controlling hosts
    pub max_monitors: usize,
    /// largest changed window (cells) sent as a window; a larger change goes as a full grid
    pub window_cells: usize,
    /// a changed matrix is also published in full at least this often (`ZERO`: only on demand)
    pub keyframe_interval: Duration,
    /// cells of such a keyframe written per idle round of the loop: a message that arrives
    /// while one is being written waits for one step, not for the whole grid
    pub keyframe_step_cells: usize,
    /// the state directory (journal and snapshots; `None`: nothing survives a restart)
    pub state: Option<StateConfig>,
    /// cap on live observations (an add beyond it is refused with `ERR_CAPACITY`)
    pub max_observations: usize,
    /// memory budget of the live observations by the estimate of [`limits`], bytes
    pub max_state_bytes: usize,
}

impl ServiceConfig {
    /// Defaults for an instance: sleep mode, K = 32, 100 ms tick, 1 ms spin window, 2 monitors,
    /// 65 536-cell windows, a full grid every second at most, written 65 536 cells (256 KiB) a
    /// step.
    pub fn new(instance: &str) -> Self {
        Self {
            instance: instance.to_owned(),
            mode: Mode::Sleep,
            top_k: 32,
            tick: Duration::from_millis(100),
            spin_window: Duration::from_millis(1),
            notify_host: true,
            handle_signals: true,
            max_monitors: wire::DEFAULT_MAX_MONITORS,
            window_cells: wire::DEFAULT_WINDOW_CELLS,
            keyframe_interval: Duration::from_secs(1),
            keyframe_step_cells: 1 << 16,
            state: None,
            max_observations: limits::DEFAULT_MAX_OBSERVATIONS,
            max_state_bytes: limits::DEFAULT_MAX_STATE_BYTES,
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

/// A message taken from a host stream.
enum Incoming {
    Event(wire::ObservationEvent),
    Grid(Sample<ipc::Service, [f32], wire::GridHeader>),
    Request(wire::Request, UniquePublisherId),
}

impl Incoming {
    fn sequence(&self) -> u64 {
        match self {
            Incoming::Event(e) => e.sequence,
            Incoming::Grid(s) => s.user_header().sequence,
            Incoming::Request(r, _) => r.sequence,
        }
    }
    fn host(&self) -> u64 {
        match self {
            Incoming::Event(e) => e.host,
            Incoming::Grid(s) => s.user_header().host,
            Incoming::Request(r, _) => r.host,
        }
    }
}

/// The host in control: its id and the publisher its claim came from (to notice its death;
/// `None` for a claim restored from the state directory until the host acknowledges the epoch).
#[derive(Debug, Clone, Copy)]
struct Holder {
    host: u64,
    publisher: Option<UniquePublisherId>,
}

/// The ports the service owns.
struct Ports {
    events: Subscriber<ipc::Service, wire::ObservationEvent, ()>,
    grids: Subscriber<ipc::Service, [f32], wire::GridHeader>,
    requests: Subscriber<ipc::Service, wire::Request, ()>,
    descriptor: Publisher<ipc::Service, wire::Descriptor, ()>,
    answers: Publisher<ipc::Service, wire::Answer, ()>,
    rankings: Publisher<ipc::Service, [wire::RankEntry], wire::RankingHeader>,
    /// full E, full P
    keyframes: [Publisher<ipc::Service, [f32], wire::CoverageHeader>; 2],
    notifier: Notifier<ipc::Service>,
}

impl Ports {
    fn new(s: &Services, cells: usize, top_k: usize, window_cells: usize) -> Result<Self, TransportError> {
        let sub = "subscriber";
        Ok(Self {
            events: s.events.subscriber_builder().create().map_err(ipc_err(sub))?,
            grids: s.grids.subscriber_builder().create().map_err(ipc_err(sub))?,
            requests: s.requests.subscriber_builder().create().map_err(ipc_err(sub))?,
            descriptor: transport::publisher(&s.descriptor, "descriptor publisher")?,
            answers: transport::publisher(&s.answers, "answers publisher")?,
            // top K of each kind and a changed window of each matrix (a full ranking grows it)
            rankings: transport::slice_publisher(
                &s.rankings,
                ranking_slice_limit(top_k, window_cells),
                true,
                2,
                "rankings publisher",
            )?,
            keyframes: [
                transport::slice_publisher(&s.executed, cells, false, 1, "executed publisher")?,
                transport::slice_publisher(&s.pending, cells, false, 1, "pending publisher")?,
            ],
            notifier: s
                .wake_host
                .notifier_builder()
                .default_event_id(transport::WAKE_DATA)
                .create()
                .map_err(ipc_err("host notifier"))?,
        })
    }
}

/// A loaned ranking, filled in and ready to send.
type RankingSample = SampleMut<ipc::Service, [wire::RankEntry], wire::RankingHeader>;

/// The answer held back until the batch's coverage is out, with the ranking of an applied
/// message (which then carries the answer when it is [`OK`](wire::OK) without flags).
/// The controlling host's next message on a stream, and when it was taken off the stream.
struct Head {
    msg: Incoming,
    taken: Instant,
}

struct Deferred {
    answer: wire::Answer,
    /// the header of the message's ranking, when it has one (an applied event or grid): filled
    /// in right after the engine applied it, its ranked entries waiting in [`Core::scratch`]
    /// (no other ranking is filled before this one is sent); loaned and sent after the batch's
    /// full grids, carrying the changed windows when it is the batch's last
    ranking: Option<wire::RankingHeader>,
    /// when the message was taken off its stream, and the engine's nanoseconds on it so far
    /// (the ranking's [`service_ns`](wire::RankingHeader::service_ns) and
    /// [`engine_ns`](wire::RankingHeader::engine_ns))
    timing: Option<(Instant, u64)>,
}

/// Everything but the listener (which the WaitSet borrows while the core is mutated).
struct Core<E> {
    // (loaned samples first: fields drop in order, before the publishers they came from)
    /// the answer to the last message handled (and, for an applied event or grid, its ranking),
    /// sent after the batch's coverage
    deferred: Option<Deferred>,
    /// a ranking sample loaned ahead
    spares: Spares,
    engine: E,
    config: ServiceConfig,
    epoch: u64,
    edge: EdgeContext,
    ports: Ports,
    services: Services,
    node: transport::InstanceNode,
    /// the next message of the controlling host per stream (events, grids, requests)
    heads: [Option<Head>; 3],
    /// the engine's nanoseconds on the message being handled (apply, suggestions, ranking)
    engine_clock: u64,
    holder: Option<Holder>,
    next_expected: Option<u64>,
    last_sequence: u64,
    ranking_number: u64,
    /// the version each matrix's published view is at (`None`: publish in full)
    published: [Option<u64>; 2],
    /// the version of each matrix's last full grid, and when the last full grids went out
    keyframe_version: [Option<u64>; 2],
    last_keyframe: Instant,
    /// interval keyframes being written between messages
    keyframe_copies: [Option<coverage::KeyframeCopy>; 2],
    dirty: [Dirty; 2],
    /// changed windows the next ranking carries (set at the end of a batch)
    due_windows: [Option<DueWindow>; 2],
    descriptor: wire::Descriptor,
    scratch: Vec<wire::RankEntry>,
    suggestion: (Option<ObsId>, Option<ObsId>),
    /// counts host messages handled (for tests and logs)
    handled: u64,
    /// a round of the event loop found nothing since the last batch: the host waits for each
    /// answer, and the next batch ends after its first message (see [`Core::drain`])
    idle_since_batch: bool,
    /// added to the engine's versions when published (they keep increasing across rebuilds)
    version_offset: [u64; 2],
    limits: Limits,
    durable: Option<Durable<E>>,
}

/// A running service instance: owns the engine and the iceoryx2 ports.
pub struct CoverageService<E: RankingEngine> {
    core: Core<E>,
    listener: Listener<ipc::Service>,
    restored: Restored,
}

impl<E: RankingEngine> core::fmt::Debug for CoverageService<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("CoverageService")
            .field("instance", &self.core.config.instance)
            .field("epoch", &self.core.epoch)
            .finish_non_exhaustive()
    }
}

/// Messages handled in one round of the event loop before it looks at signals and ticks again (a
/// host that floods the service cannot keep it from stopping).
const DRAIN_LIMIT: usize = 256;

/// Empty rounds of a spinning event loop between two looks at the clock (a round takes well
/// under a microsecond: the ticks and signal checks below are seen within microseconds).
const IDLE_CLOCK_ROUNDS: u32 = 16;

/// How often a spinning event loop looks for a termination request.
const SIGNAL_CHECK: Duration = Duration::from_millis(10);

/// How often a spinning event loop that handles messages reads the hosts' notifications (an idle
/// one reads them at each tick). Reading them is a system call of about a microsecond, taken
/// between a ranking and the host's next message: at 1 ms it delayed every other answer to a
/// host whose events take half a millisecond each.
const LISTENER_CHECK: Duration = Duration::from_millis(10);

/// A fresh service epoch: wall-clock nanoseconds mixed with the process id (never 0).
pub fn new_epoch() -> u64 {
    let nanos = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
    (nanos ^ u64::from(std::process::id()).rotate_left(48)).max(1)
}

/// Reads every pending notification of the hosts (or a WaitSet attached to `listener` wakes
/// again at once); true when one of them asked for a resend ([`transport::WAKE_RESEND`]).
fn take_notifications(listener: &Listener<ipc::Service>) -> bool {
    let mut resend = false;
    let _ = listener.try_wait(|id| resend |= id.id == transport::WAKE_RESEND);
    resend
}

/// Nanoseconds since `t` (saturating).
fn elapsed_ns(t: Instant) -> u64 {
    u64::try_from(t.elapsed().as_nanos()).unwrap_or(u64::MAX)
}

/// The seeded suggestions to add and to shed, drawn once per applied message (and after a
/// restore or rebuild), so they depend only on the event sequence.
fn draw_suggestions<E: RankingEngine>(engine: &mut E) -> (Option<ObsId>, Option<ObsId>) {
    (engine.suggest_add(), engine.suggest_shed())
}

fn c32(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

impl<E: DurableEngine> CoverageService<E> {
    /// [`CoverageService::new`], with the state directory of `config.state` when given: the
    /// state is restored from it first ([`durable`]).
    pub fn open(engine: E, config: ServiceConfig) -> Result<Self, ServiceError> {
        let durable = config.state.clone().map(|s| Durable::new(&engine, s));
        Self::start(engine, config, durable)
    }
}

impl<E: RankingEngine> CoverageService<E> {
    /// Creates the node, the services and the ports, and publishes the descriptor, the initial
    /// coverage grids and ranking (a host that attaches learns the descriptor and grids from
    /// history, and asks for a ranking).
    /// A state directory needs [`CoverageService::open`].
    pub fn new(engine: E, config: ServiceConfig) -> Result<Self, ServiceError> {
        if config.state.is_some() {
            return Err(ServiceError::State("this engine cannot keep a state directory".into()));
        }
        Self::start(engine, config, None)
    }

    fn start(engine: E, config: ServiceConfig, durable: Option<Durable<E>>) -> Result<Self, ServiceError> {
        limits::check_top_k(config.top_k, config.window_cells, config.max_monitors).map_err(ServiceError::Limit)?;
        let names = ServiceNames::new(&config.instance).map_err(TransportError::from)?;
        if config.handle_signals {
            // iceoryx2 installs its SIGINT/SIGTERM handler at the first look for a termination
            // request: look before anything of the instance exists, so that a request during
            // start-up (a host may already hold the first ranking) stops the loop cleanly
            // instead of killing the process and leaving its files behind
            let _ = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
        }
        let node = transport::node(&names, "covrank-service", config.handle_signals)?;
        let services = Services::new(&node, &names, Side::Service { max_monitors: config.max_monitors })?;
        let cells = engine.geometry().len();
        let top_k = config.top_k.max(1);
        let config = ServiceConfig { top_k, window_cells: config.window_cells.clamp(1, cells), ..config };
        let epoch = new_epoch();
        let descriptor = edge::descriptor(&engine, &config, epoch).map_err(ServiceError::Catalogue)?;
        let ports = Ports::new(&services, cells, top_k, config.window_cells)?;
        let listener = services.wake_service.listener_builder().create().map_err(ipc_err("service listener"))?;
        let core = Core {
            edge: EdgeContext { geometry: *engine.geometry(), instruments: engine.instruments().len() },
            ports,
            services,
            node,
            heads: [None, None, None],
            engine_clock: 0,
            holder: None,
            next_expected: None,
            last_sequence: 0,
            ranking_number: 0,
            published: [None, None],
            keyframe_version: [None, None],
            last_keyframe: Instant::now(),
            keyframe_copies: [None, None],
            dirty: [Dirty::Clean; 2],
            due_windows: [None, None],
            descriptor,
            scratch: Vec::with_capacity(2 * top_k),
            deferred: None,
            spares: Spares::new(ranking_slice_limit(top_k, config.window_cells)),
            suggestion: (None, None),
            handled: 0,
            idle_since_batch: false,
            version_offset: [0, 0],
            limits: Limits::new(config.max_observations, config.max_state_bytes, &engine),
            durable,
            epoch,
            engine,
            config,
        };
        let mut service = Self { core, listener, restored: Restored::default() };
        service.restored = service.core.recover()?;
        service.core.limits.reset(&service.core.engine);
        service.core.publish_descriptor();
        service.core.publish_ranking(false);
        service.core.publish_coverage();
        service.core.publish_due_windows();
        service.core.notify();
        service.core.spares.refill(&service.core.ports);
        tracing::info!(instance = %service.core.config.instance, epoch, cells, "covrank service up");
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

    /// What the start restored from the state directory (all zero without one).
    pub fn restored(&self) -> Restored {
        self.restored
    }

    /// Runs the event loop until SIGINT/SIGTERM (when signals are handled) or until `stop`
    /// returns true (checked at least every tick).
    pub fn run(self, stop: impl Fn() -> bool) -> Result<Stop, ServiceError> {
        let Self { mut core, listener, .. } = self;
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(transport::signal_mode(core.config.handle_signals))
            .create::<ipc::Service>()
            .map_err(ipc_err("waitset"))?;
        let guard = waitset.attach_notification(&listener).map_err(ipc_err("waitset attach"))?;
        let resend = Cell::new(false);
        let drain_listener = || {
            if take_notifications(&listener) {
                resend.set(true);
            }
        };
        let tick = core.config.tick;
        let mut last_tick = Instant::now();
        let mut last_activity = Instant::now();
        let mut last_signal_check = Instant::now();
        let mut last_listener_check = Instant::now();
        // messages were left for the next round: look at the WaitSet (signals) without sleeping
        let mut backlog = false;
        let mut ticks: u64 = 0;
        let mut idle_rounds: u32 = 0;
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
                    if backlog || core.keyframe_copying() { Duration::ZERO } else { tick },
                );
                match result {
                    Ok(WaitSetRunResult::TerminationRequest) => return Ok(Stop::TerminationRequest),
                    Ok(_) => {}
                    Err(e) => return Err(ipc_err("waitset wait")(e).into()),
                }
            }
            let n = core.drain();
            backlog = n >= DRAIN_LIMIT;
            if let Some(why) = core.durable_failure() {
                return Err(ServiceError::State(why.to_owned()));
            }
            if n == 0 && core.keyframe_copying() {
                core.keyframe_step();
            }
            // a spinning loop's empty rounds read the clock every IDLE_CLOCK_ROUNDS (its poll
            // period is what a host waits for); every other round once
            if n == 0 && !sleep {
                idle_rounds = idle_rounds.wrapping_add(1);
                if !idle_rounds.is_multiple_of(IDLE_CLOCK_ROUNDS) {
                    core::hint::spin_loop();
                    continue;
                }
            }
            let now = Instant::now();
            if n > 0 {
                last_activity = now;
                // the hosts' notifications (a resend request among them) are read at most every
                // LISTENER_CHECK while spinning: reading them is a system call
                if !sleep && now - last_listener_check >= LISTENER_CHECK {
                    last_listener_check = now;
                    drain_listener();
                }
            } else if !sleep {
                core::hint::spin_loop();
            }
            if resend.replace(false) {
                core.resend();
            }
            // a spinning loop looks for SIGINT/SIGTERM every 10 ms (a sleeping one is woken by it)
            if !sleep && core.config.handle_signals && now - last_signal_check >= SIGNAL_CHECK {
                last_signal_check = now;
                if core.node.wait(Duration::ZERO).is_err() {
                    return Ok(Stop::TerminationRequest);
                }
            }
            if now - last_tick >= tick {
                last_tick = now;
                ticks += 1;
                core.housekeeping(ticks);
                if !sleep {
                    drain_listener();
                }
                if stop() {
                    return Ok(Stop::Requested);
                }
            }
        }
    }
}

impl<E: RankingEngine> Core<E> {
    fn holder_host(&self) -> u64 {
        self.holder.map_or(wire::NO_HOST, |h| h.host)
    }

    fn answer_for(&self, msg: &Incoming) -> wire::Answer {
        let sequence = msg.sequence();
        wire::Answer {
            sequence,
            host: msg.host(),
            epoch: self.epoch,
            expected_sequence: sequence,
            holder: self.holder_host(),
            ..Default::default()
        }
    }

    fn refuse(&mut self, msg: &Incoming, code: ErrorCode, field: &str) {
        let mut answer = self.answer_for(msg);
        answer.code = code.code();
        answer.set_field(field);
        tracing::info!(host = answer.host, sequence = answer.sequence, code = code.name(), "message refused");
        self.send_answer(&answer);
    }

    /// Takes the next message of `stream` that belongs to the controller's ordered stream into
    /// its head; claims and messages of other hosts are handled as they come.
    fn receive(&mut self, stream: usize) -> usize {
        let mut handled = 0;
        while self.heads[stream].is_none() {
            let got = match stream {
                0 => self.ports.events.receive().map(|s| s.map(|s| Incoming::Event(*s.payload()))),
                1 => self.ports.grids.receive().map(|s| s.map(Incoming::Grid)),
                _ => self
                    .ports
                    .requests
                    .receive()
                    .map(|s| s.map(|s| Incoming::Request(*s.payload(), s.header().publisher_id()))),
            };
            let msg = match got {
                Ok(Some(msg)) => msg,
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(stream, error = ?e, "receive failed");
                    break;
                }
            };
            if let Incoming::Request(r, publisher) = &msg
                && r.kind == wire::REQUEST_CLAIM
            {
                self.claim(&msg, *r, *publisher);
                handled += 1;
            } else if let Incoming::Request(r, publisher) = &msg
                && r.kind == wire::REQUEST_ACK_EPOCH
            {
                self.ack(&msg, *publisher);
                handled += 1;
            } else if self.awaiting_ack() && self.holder.is_some_and(|h| h.host == msg.host()) {
                self.handled += 1;
                let mut answer = self.answer_for(&msg);
                answer.expected_sequence = self.next_expected.unwrap_or(0);
                answer.code = wire::ERR_EPOCH_UNACKNOWLEDGED;
                answer.set_field("sequence");
                self.send_answer(&answer);
                handled += 1;
            } else if self.holder.is_none_or(|h| h.host != msg.host()) {
                self.handled += 1;
                let code = if msg.host() == wire::NO_HOST { ErrorCode::BadHost } else { ErrorCode::NotController };
                self.refuse(&msg, code, "host");
                handled += 1;
            } else {
                self.heads[stream] = Some(Head { msg, taken: Instant::now() });
            }
        }
        handled
    }

    /// The stream whose head has the smallest sequence number.
    fn earliest(&self) -> Option<usize> {
        (0..3).filter_map(|i| self.heads[i].as_ref().map(|h| (h.msg.sequence(), i))).min().map(|(_, i)| i)
    }

    /// Handles the messages available (up to [`DRAIN_LIMIT`]), the controller's in its sequence
    /// order. Returns how many. (Kept out of line: profiles count a batch's work under its name.)
    ///
    /// A batch looks for more messages after each one it handled only when messages queue up:
    /// when this round of the event loop came right after the last batch, with no empty round
    /// between them (a host sending ahead of its answers, or a sleeping loop woken). A host that
    /// waits for each answer leaves empty rounds between its messages: its message is answered
    /// without one more look at an empty stream, and a host that then starts sending ahead has
    /// its messages batched from the next round on.
    #[inline(never)]
    fn drain(&mut self) -> usize {
        let queued = !self.idle_since_batch;
        let mut n = 0;
        loop {
            let first_look = n == 0;
            n += self.receive(0);
            // the controller's next event, first of a batch, needs no look at the other streams
            // first (nothing can come before it); they are read after it
            let next_event = first_look
                && self.heads[0].is_some()
                && self.heads[0].as_ref().map(|h| h.msg.sequence()) == self.next_expected;
            // after a message, no next event ends the batch: its ranking and coverage go out now,
            // and the other streams are read in the next round (what they hold comes later in
            // the order, or from other hosts)
            if !first_look && self.heads.iter().all(Option::is_none) {
                break;
            }
            if !next_event {
                for s in 1..3 {
                    n += self.receive(s);
                }
            }
            let Some(first) = self.earliest() else { break };
            // The host sent every smaller sequence number before the earliest head we hold, so
            // polling the empty streams once more now sees them: the order is exact. A head that
            // carries the expected number needs no second look (nothing can come before it).
            let next = self.heads[first].as_ref().map(|h| h.msg.sequence());
            if next.is_none() || next != self.next_expected {
                for s in 0..3 {
                    n += self.receive(s);
                }
            }
            let Some(i) = self.earliest() else { break };
            let Some(Head { msg, taken }) = self.heads[i].take() else { break };
            self.handle(msg, taken);
            n += 1;
            if n >= DRAIN_LIMIT {
                break; // back to the loop (signals, ticks) before the rest
            }
            if !queued {
                break; // (the next message comes after this one's answer)
            }
        }
        if n > 0 {
            self.end_batch();
            self.notify();
            self.spares.refill(&self.ports);
        }
        self.idle_since_batch = n == 0;
        n
    }

    /// A message of the controlling host, in its sequence order, taken off its stream at `taken`.
    fn handle(&mut self, msg: Incoming, taken: Instant) {
        // what is held back goes first: rankings leave in the order of their numbers
        self.flush_answer();
        self.engine_clock = 0;
        let sequence = msg.sequence();
        let is_resync = matches!(&msg, Incoming::Request(r, _) if r.kind == wire::REQUEST_RESYNC);
        let mut answer = self.answer_for(&msg);
        answer.expected_sequence = self.next_expected.unwrap_or(sequence);
        let span = tracing::debug_span!("message", sequence, epoch = self.epoch);
        let _enter = span.enter();
        self.handled += 1;
        if sequence == u64::MAX {
            return self.refuse(&msg, ErrorCode::SequenceExhausted, "sequence");
        }
        match self.next_expected {
            Some(expected) if !is_resync && sequence < expected => {
                tracing::warn!(sequence, expected, "stale sequence number refused");
                answer.code = wire::ERR_STALE_SEQUENCE;
                answer.set_field("sequence");
                return self.send_answer(&answer);
            }
            Some(expected) if !is_resync && sequence > expected => {
                answer.flags |= wire::ANSWER_FLAG_SEQUENCE_GAP;
                tracing::warn!(sequence, expected, missed = sequence - expected, "sequence gap");
            }
            _ => {}
        }
        self.next_expected = Some(sequence + 1);
        self.last_sequence = sequence;
        let result = match msg {
            Incoming::Event(ev) => {
                tracing::debug!(kind = ev.kind, id = ev.id, "event");
                edge::decode_event(&ev, &self.edge).and_then(|e| self.apply_checked(e)).map(Some)
            }
            Incoming::Grid(sample) => {
                let h = *sample.user_header();
                tracing::debug!(kind = h.kind, scope = h.scope, rows = h.rows, cols = h.cols, "grid");
                let decoded = edge::decode_grid(&h, sample.payload(), &self.edge);
                drop(sample);
                decoded.and_then(|e| self.apply_checked(e)).map(Some)
            }
            Incoming::Request(r, _) => edge::decode_request(&r).map(|kind| {
                tracing::debug!(?kind, "request");
                match kind {
                    RequestKind::FullRanking => self.publish_ranking(true),
                    RequestKind::Resync | RequestKind::Claim => {
                        self.publish_ranking(true);
                        self.published = [None, None];
                    }
                    RequestKind::Descriptor => self.publish_descriptor(),
                    RequestKind::Release => self.release(),
                    RequestKind::AckEpoch => {} // handled on receipt (never sequenced)
                }
                None
            }),
        };
        let entry = || match &result {
            Ok(Some((event, _))) => Entry::Applied { sequence, event: EventRecord::of(event) },
            _ => Entry::Passed { sequence },
        };
        if !self.journal(entry) {
            return; // the service stops; a restart recovers what was journaled
        }
        let mut ranking = None;
        let mut timing = None;
        match result {
            Ok(Some((_, header))) => {
                ranking = Some(header);
                timing = Some((taken, self.engine_clock));
            }
            Ok(None) => {}
            Err(Rejection { code, field, message }) => {
                answer.code = code.code();
                answer.set_field(field);
                tracing::info!(code = code.name(), field, %message, "message refused");
            }
        }
        answer.holder = self.holder_host();
        self.deferred = Some(Deferred { answer, ranking, timing });
        self.after_message();
    }

    /// Applies an event within the limits; returns it when applied (for the journal) with the
    /// header of the ranking of the state after it (its entries in `scratch`).
    fn apply_checked(&mut self, event: Event) -> Result<(Event, wire::RankingHeader), Rejection> {
        self.limits.check(&event, &self.engine)?;
        // (the ranking is filled in right after the engine, whose rankings are then in cache, in
        // the same stretch of the engine's clock)
        let header = self.apply_then(&event, |core| core.fill_entries(false))?;
        self.limits.note(&event, &self.engine);
        Ok((event, header))
    }

    /// Applies an engine event and draws the seeded suggestions after it (a journaled event
    /// replayed), as [`Core::apply_then`].
    fn apply(&mut self, event: &Event) -> Result<(), Rejection> {
        self.apply_then(event, |_| ())
    }

    /// Applies an engine event, draws the seeded suggestions after it, then runs `after` (all of
    /// it on the engine's clock), and notes where E and P may have changed: an observation event
    /// changes them only inside a window of that observation's block (the engine says which);
    /// a patch may change them anywhere.
    fn apply_then<R>(&mut self, event: &Event, after: impl FnOnce(&mut Self) -> R) -> Result<R, Rejection> {
        let versions = self.versions();
        let r = self.on_engine_clock(|core| {
            core.engine.apply(event)?;
            core.suggestion = draw_suggestions(&mut core.engine);
            Ok::<_, Rejection>(after(core))
        })?;
        let windows = self.engine.last_event_windows();
        let after = self.versions();
        for i in 0..2 {
            if after[i] != versions[i] {
                self.dirty[i].add(windows[i]);
            }
        }
        Ok(r)
    }

    fn refresh_suggestions(&mut self) {
        self.on_engine_clock(|core| core.suggestion = draw_suggestions(&mut core.engine));
    }

    /// `f(self)`, its nanoseconds added to the engine's clock.
    fn on_engine_clock<R>(&mut self, f: impl FnOnce(&mut Self) -> R) -> R {
        let started = Instant::now();
        let r = f(self);
        self.engine_clock += elapsed_ns(started);
        r
    }

    /// Sends an answer now (after the one held back, so answers keep their order).
    fn send_answer(&mut self, answer: &wire::Answer) {
        self.flush_answer();
        self.put_answer(answer);
    }

    /// Holds an answer back until the batch's coverage is out (or the next answer is sent).
    fn defer_answer(&mut self, answer: wire::Answer) {
        self.flush_answer();
        self.deferred = Some(Deferred { answer, ranking: None, timing: None });
    }

    /// Sends the answer held back, if any: an applied message's ranking carries its answer
    /// ([`wire::RANKING_FLAG_ANSWER`]) when that is a plain [`OK`](wire::OK); any other answer,
    /// or one whose ranking was not sent, goes on `answers` after the ranking.
    fn flush_answer(&mut self) {
        let Some(Deferred { answer, ranking, timing }) = self.deferred.take() else { return };
        let ranking = ranking.and_then(|header| self.loan_ranking(header, false));
        let mut folded = false;
        if let Some(mut sample) = ranking {
            let fold = answer.code == wire::OK && answer.flags == 0 && answer.host == sample.user_header().host;
            let header = sample.user_header_mut();
            if fold {
                header.flags |= wire::RANKING_FLAG_ANSWER;
            }
            if let Some((taken, engine_ns)) = timing {
                header.engine_ns = engine_ns;
                header.service_ns = elapsed_ns(taken).max(header.engine_ns);
            }
            folded = self.send_ranking(sample) && fold;
        }
        if !folded {
            self.put_answer(&answer);
        }
    }

    fn put_answer(&mut self, answer: &wire::Answer) {
        if let Err(e) = self.ports.answers.send_copy(*answer) {
            tracing::warn!(error = ?e, sequence = answer.sequence, "answer not sent");
        }
    }

    fn notify(&self) {
        if self.config.notify_host
            && let Err(e) = self.ports.notifier.notify()
        {
            tracing::warn!(error = ?e, "host notification failed");
        }
    }

    fn publish_descriptor(&mut self) {
        self.descriptor.controller = self.holder_host();
        self.descriptor.flags = self.descriptor_flags();
        if let Err(e) = self.ports.descriptor.send_copy(self.descriptor) {
            tracing::warn!(error = ?e, "descriptor not sent");
        }
    }

    /// The descriptor, both full grids and the full ranking again (a monitor attached, or a host
    /// whose view fell behind asked). The ranking is full so that it also serves a host waiting
    /// for the full ranking it requested just before.
    fn resend(&mut self) {
        self.publish_descriptor();
        self.published = [None, None];
        self.publish_coverage();
        self.flush_answer();
        self.publish_ranking(true);
        self.notify();
    }

    /// The end of a batch: the full grids due, then the answer to its last message (its ranking
    /// carrying the changed windows; a ranking that answers nothing carries them when that
    /// answer is not a ranking).
    fn end_batch(&mut self) {
        self.publish_coverage();
        if !self.answer_has_ranking() {
            self.publish_due_windows();
        }
        self.flush_answer();
    }

    /// Does the answer held back come with a ranking (which will carry the due windows)?
    fn answer_has_ranking(&self) -> bool {
        self.deferred.as_ref().is_some_and(|d| d.ranking.is_some())
    }

    /// The due windows will not go out (their ranking was not loaned): those matrices go out in
    /// full next; the others stay as published.
    fn drop_due_windows(&mut self) {
        for i in 0..2 {
            if self.due_windows[i].take().is_some() {
                self.published[i] = None;
            }
        }
    }

    /// Sends a ranking now when changed windows wait for one.
    fn publish_due_windows(&mut self) {
        if self.windows_due() {
            self.publish_ranking(false);
        }
    }

    /// Sends a ranking; a ranking not sent takes the windows it carried back (their matrices go
    /// out in full next). True when sent.
    fn send_ranking(&mut self, sample: RankingSample) -> bool {
        let flags = sample.user_header().flags;
        match sample.send() {
            Ok(_) => true,
            Err(e) => {
                tracing::warn!(error = ?e, "ranking not sent");
                self.ranking_not_sent(flags);
                false
            }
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
        wire::RankingHeader {
            epoch: self.epoch,
            host: self.holder_host(),
            last_sequence: self.last_sequence,
            ranking_number: self.ranking_number,
            executed_version: self.versions()[0],
            pending_version: self.versions()[1],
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
            service_ns: 0,
            engine_ns: 0,
            windows: Default::default(),
        }
    }

    /// Publishes a ranking: top K requested and bottom K pending, or everything when `full`.
    fn publish_ranking(&mut self, full: bool) {
        if let Some(sample) = self.ranking_sample(full) {
            self.send_ranking(sample);
        }
    }

    /// The next ranking, loaned and filled in (`None` when the loan failed).
    fn ranking_sample(&mut self, full: bool) -> Option<RankingSample> {
        let header = self.fill_ranking(full);
        self.loan_ranking(header, full)
    }

    /// The next ranking's header, its ranked entries in `scratch` (the engine's part, timed).
    fn fill_ranking(&mut self, full: bool) -> wire::RankingHeader {
        self.on_engine_clock(|core| core.fill_entries(full))
    }

    /// The next ranking's header, its ranked entries in `scratch` (over the entries of a
    /// ranking held back: callers send that one first).
    fn fill_entries(&mut self, full: bool) -> wire::RankingHeader {
        debug_assert!(!self.answer_has_ranking(), "a held-back ranking's entries are in scratch");
        self.ranking_number += 1;
        let k = if full { usize::MAX } else { self.config.top_k };
        let mut header = self.ranking_header(full);
        let scratch = &mut self.scratch;
        scratch.clear();
        let n_req = self.engine.ranked_entries(k, |e| scratch.push(edge::wire_entry(&e)));
        header.n_requested = c32(n_req);
        header.n_pending = c32(self.scratch.len() - n_req);
        header
    }

    /// Loans the ranking of `header` with the entries in `scratch` and the due changed windows
    /// after them (`None` when the loan failed: the windows then go out in full next).
    fn loan_ranking(&mut self, mut header: wire::RankingHeader, full: bool) -> Option<RankingSample> {
        let n = self.scratch.len();
        let len = n + self.due_window_entries();
        let spare = if full {
            self.spares.release_ranking();
            None
        } else {
            self.spares.ranking(len)
        };
        let mut sample = match spare {
            Some(s) => s,
            None => match self.ports.rankings.loan_slice_uninit(len) {
                Ok(s) => s.write_from_fn(|_| wire::RankEntry::default()),
                Err(e) => {
                    tracing::warn!(error = ?e, "ranking not published");
                    self.drop_due_windows();
                    return None;
                }
            },
        };
        let payload = sample.payload_mut();
        payload[..n].copy_from_slice(&self.scratch);
        self.attach_windows(&mut header, payload);
        *sample.user_header_mut() = header;
        Some(sample)
    }

    fn housekeeping(&mut self, ticks: u64) {
        for (name, r) in [
            ("descriptor", self.ports.descriptor.update_connections()),
            ("answers", self.ports.answers.update_connections()),
            ("rankings", self.ports.rankings.update_connections()),
            ("executed", self.ports.keyframes[0].update_connections()),
            ("pending", self.ports.keyframes[1].update_connections()),
        ] {
            if let Err(e) = r {
                tracing::warn!(publisher = name, error = ?e, "update_connections failed");
            }
        }
        if ticks.is_multiple_of(10) {
            let state = self.node.try_cleanup_dead_nodes();
            tracing::trace!(?state, "dead node cleanup");
            // a controller whose node died (its ports were cleaned up) frees the instance
            if let Some(h) = self.holder
                && h.publisher
                    .map_or(self.restored_claim_lapsed(), |p| !transport::has_publisher(&self.services.requests, &p))
            {
                tracing::warn!(host = h.host, "the controlling host's node is gone");
                self.release();
                self.notify();
            }
        }
        self.keyframe_tick();
    }
}

#[cfg(test)]
mod tests;
