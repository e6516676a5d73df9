//! The Rust host handle of a covrank service: it links `covrank-ipc-types` and the shared
//! [`crate::transport`] only (the `client` feature builds neither the engine nor the
//! service).
//!
//! A [`Client`] connects in one of two [`Role`]s. A controlling host ([`Role::Control`]) claims
//! the instance (a second one is refused with [`ClientError::Claimed`], naming the prefix and the
//! holder), sends observation events, grids and requests (each with the next sequence number of
//! one counter, and its host id), and receives its own answers (never another host's: an
//! applied event's is its ranking, flagged [`RANKING_FLAG_ANSWER`](wire::RANKING_FLAG_ANSWER);
//! the rest come on `answers`), rankings and the coverage grids. A monitor ([`Role::Monitor`]) only receives. Both read the service's
//! [`Descriptor`](wire::Descriptor) (versions, geometry, instrument catalogue by name).
//!
//! The client keeps the host's view of E and P current from the full grids and the changed
//! windows the rankings carry, and hands out read-only views of it ([`Client::executed_coverage`]). A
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
use std::sync::Arc;
use std::time::{Duration, Instant};

use covrank_ipc_types::{self as wire, ErrorCode, ServiceNames, Window};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample_mut::SampleMut;

use crate::transport::{self, Services, Side, TransportError, ipc_err};
use coverage::MatrixView;
use liveness::Liveness;

mod config;
mod coverage;
mod liveness;
mod loan;
mod send;
mod wait;
pub use loan::GridLoan;
pub mod recovery;

pub use config::{ClientConfig, ClientError, Observation, Ranking, Role, WaitMode, new_host_id};
pub use coverage::CoverageView;

/// The ports of a host. Controlling hosts hold the publishers and the answers subscriber.
struct HostPorts {
    /// an event sample loaned after the last send, for the next one (first: it drops before
    /// its publisher)
    spare_event: Option<SampleMut<ipc::Service, wire::ObservationEvent, ()>>,
    descriptor: Subscriber<ipc::Service, wire::Descriptor, ()>,
    rankings: Subscriber<ipc::Service, [wire::RankEntry], wire::RankingHeader>,
    keyframes: [Subscriber<ipc::Service, [f32], wire::CoverageHeader>; 2],
    answers: Option<Subscriber<ipc::Service, wire::Answer, ()>>,
    requests: Option<Publisher<ipc::Service, wire::Request, ()>>,
    events: Option<Publisher<ipc::Service, wire::ObservationEvent, ()>>,
    grids: Option<Publisher<ipc::Service, [f32], wire::GridHeader>>,
    notifier: Notifier<ipc::Service>,
    listener: Listener<ipc::Service>,
}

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
    /// (epoch, sequence) of the latest ranking that answered this host ([`wire::RANKING_FLAG_ANSWER`])
    answered_by_ranking: Option<(u64, u64)>,
    /// messages below this number are not taken as applied from a ranking (their answer was
    /// consumed, or a gap skipped them, or they precede the claim or the acknowledged epoch, or
    /// their refusal may have been lost in a full `answers` buffer)
    ranking_answer_floor: u64,
    latest_ranking: Option<Arc<Ranking>>,
    rankings_missed: u64,
    views: [MatrixView; 2],
    held: Vec<coverage::HeldWindow>,
    resend_asked: Option<Instant>,
    /// spinning wait rounds so far (the clock is read every few: [`Client::wait_step`])
    spins: u32,
    /// the next pump is a spinning wait's round between two looks at the clock: it polls the
    /// streams that answer (answers, rankings) and leaves the descriptor and the full grids
    /// for the rounds that look at the clock (or for a ranking whose windows need a full grid)
    light_pump: bool,
    liveness: Liveness,
    /// the latest ranking's sample while its windows' values wait to be written into the views
    /// (before `ports`: a sample goes before the subscriber it came from)
    kept: Option<coverage::KeptRanking>,
    /// per view (E, P): a full grid newer than the view, held until the pump's rankings have
    /// moved the views (before `ports`, like `kept`)
    arrived_full: [Option<coverage::FullSample>; 2],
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
    pub(super) fn connect_from(config: ClientConfig, first_sequence: u64) -> Result<Self, ClientError> {
        let names = ServiceNames::new(&config.instance).map_err(TransportError::from)?;
        let node = transport::node(&names, "covrank-host", config.handle_signals)?;
        let deadline = Instant::now() + config.connect_timeout;
        let services = open_services(&node, &names, deadline)?;
        let s = &services;
        let sub = "subscriber";
        let control = config.role == Role::Control;
        let ports = HostPorts {
            spare_event: None,
            descriptor: s.descriptor.subscriber_builder().create().map_err(ipc_err(sub))?,
            rankings: s.rankings.subscriber_builder().create().map_err(ipc_err(sub))?,
            keyframes: [
                s.executed.subscriber_builder().create().map_err(ipc_err(sub))?,
                s.pending.subscriber_builder().create().map_err(ipc_err(sub))?,
            ],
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
            answered_by_ranking: None,
            ranking_answer_floor: 0,
            latest_ranking: None,
            rankings_missed: 0,
            views: [MatrixView::default(), MatrixView::default()],
            held: Vec::new(),
            resend_asked: None,
            spins: 0,
            light_pump: false,
            kept: None,
            arrived_full: [None, None],
            liveness: Liveness::new(config.liveness_interval),
            ports,
            _services: services,
            node,
            config,
        };
        let mut claimed = false;
        if control {
            // a durable service restarted with this host's claim restored waits for the host to
            // acknowledge its epoch (client::recovery); claiming again would skip that
            let restored = descriptor.flags & wire::DESCRIPTOR_FLAG_AWAITING_ACK != 0 && descriptor.controller == host;
            if !restored {
                let timeout = client.config.connect_timeout;
                client.claim(timeout)?;
                claimed = true;
            }
            let cells = client.descriptor.rows as usize * client.descriptor.cols as usize;
            let s = &client._services;
            client.ports.events = Some(transport::publisher(&s.events, "events publisher")?);
            client.ports.grids = Some(transport::slice_publisher(&s.grids, cells, false, 1, "grids publisher")?);
        }
        if !claimed {
            // `rankings` keeps no history: a host that does not claim asks for a ranking
            client.ask_resend();
        }
        Ok(client)
    }

    /// Claims the instance (also a resynchronisation when this host holds it already).
    pub(super) fn claim(&mut self, timeout: Duration) -> Result<u64, ClientError> {
        let seq = self.send_request(wire::REQUEST_CLAIM)?;
        let answer = self.wait_answer(seq, timeout)?;
        if answer.code == wire::ERR_CLAIMED {
            return Err(ClientError::Claimed { instance: self.config.instance.clone(), holder: answer.holder });
        }
        Self::accepted(&answer)?;
        self.epoch_changed = false;
        // a ranking answers for the messages from the claim on only: what the host sent before
        // (to a service that has since restarted) may never have been applied
        self.ranking_answer_floor = self.ranking_answer_floor.max(seq);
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

    /// True once SIGINT or SIGTERM arrived (with [`ClientConfig::handle_signals`]).
    pub fn termination_requested(&self) -> bool {
        self.node.wait(Duration::ZERO).is_err()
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
