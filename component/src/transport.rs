//! The iceoryx2 side of the contract that the service and the client share: node set-up, the
//! services of an instance with their QoS (from `covrank_ipc_types`), port builders, the errors,
//! and the /dev/shm housekeeping of an instance.
//!
//! The service *creates* the services (`open_or_create` with the contract's QoS, so a restarted
//! service reattaches to services its hosts still hold); hosts only *open* them, so a host never
//! decides the QoS and a host that starts first waits for the service instead of creating
//! services the service could not open. Nothing here is `unsafe`.

use covrank_ipc_types::{self as wire, InstanceNameError, ServiceNames};
use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventOpenError;
use iceoryx2::service::builder::publish_subscribe::{PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError};
use iceoryx2::service::port_factory::{event as ev_factory, publish_subscribe as ps_factory};

/// Event id a side notifies after publishing data ([`wire::WAKE_DATA`]).
pub const WAKE_DATA: EventId = EventId::new(wire::WAKE_DATA);
/// Event id iceoryx2 emits when the other side's notifier died ([`wire::WAKE_DEAD`]).
pub const WAKE_DEAD: EventId = EventId::new(wire::WAKE_DEAD);
/// Event id a host notifies to have the descriptor and the full grids again ([`wire::WAKE_RESEND`]).
pub const WAKE_RESEND: EventId = EventId::new(wire::WAKE_RESEND);

/// Errors of setting up or using the transport.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TransportError {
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
    /// No service serves the instance (yet).
    #[error("no covrank service serves prefix {instance:?} ({context} does not exist)")]
    NoService {
        /// the instance prefix
        instance: String,
        /// which service was missing
        context: &'static str,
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

/// Turns any iceoryx2 error into a [`TransportError`] with context.
pub fn ipc_err<E: core::fmt::Debug>(context: &'static str) -> impl FnOnce(E) -> TransportError {
    move |e| TransportError::Ipc { context, message: format!("{e:?}") }
}

/// An iceoryx2 config whose global prefix is the instance's (so /dev/shm files start with
/// `covrank_<instance>_`).
pub fn config_for(names: &ServiceNames) -> Result<Config, TransportError> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(names.global_prefix.as_bytes()).map_err(ipc_err("global prefix"))?;
    config.defaults.publish_subscribe.subscriber_expired_connection_buffer = wire::EXPIRED_CONNECTION_BUFFER;
    Ok(config)
}

/// A node of the instance; `handle_signals` lets iceoryx2 install SIGINT/SIGTERM handlers.
pub fn node(names: &ServiceNames, name: &str, handle_signals: bool) -> Result<Node<ipc::Service>, TransportError> {
    NodeBuilder::new()
        .config(&config_for(names)?)
        .name(&NodeName::new(name).map_err(ipc_err("node name"))?)
        .signal_handling_mode(signal_mode(handle_signals))
        .create::<ipc::Service>()
        .map_err(ipc_err("node"))
}

/// The iceoryx2 signal handling for `handle_signals`.
pub fn signal_mode(handle_signals: bool) -> SignalHandlingMode {
    if handle_signals { SignalHandlingMode::HandleTerminationRequests } else { SignalHandlingMode::Disabled }
}

/// Who opens the services: the service creates them with its limits, hosts open them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// `open_or_create` with the contract's QoS for `max_monitors` monitors
    Service {
        /// monitors besides the [`wire::HOST_SLOTS`]
        max_monitors: usize,
    },
    /// `open` only (the service must exist)
    Host,
}

/// QoS of one publish-subscribe service.
#[derive(Debug, Clone, Copy)]
struct StreamQos {
    to_service: bool,
    history: usize,
    buffer: usize,
}

const fn to_service(buffer: usize) -> StreamQos {
    StreamQos { to_service: true, history: 0, buffer }
}

const fn to_hosts(buffer: usize, history: usize) -> StreamQos {
    StreamQos { to_service: false, history, buffer }
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(ipc_err("service name"))
}

/// The one builder chain of every publish-subscribe service of an instance (a macro: iceoryx2
/// opens fixed-size and slice payloads through separate `impl`s).
macro_rules! pubsub {
    ($node:expr, $names:expr, $name:expr, $payload:ty, $header:ty, $qos:expr, $side:expr, $context:literal) => {{
        let qos: StreamQos = $qos;
        let builder =
            $node.service_builder(&service_name($name)?).publish_subscribe::<$payload>().user_header::<$header>();
        let mismatch = || TransportError::WireMismatch { context: $context, wire_version: wire::WIRE_VERSION };
        match $side {
            Side::Service { max_monitors } => {
                let (publishers, subscribers) =
                    if qos.to_service { (wire::HOST_SLOTS, 1) } else { (1, wire::host_subscribers(max_monitors)) };
                builder
                    .max_publishers(publishers)
                    .max_subscribers(subscribers)
                    .max_nodes(wire::max_nodes(max_monitors))
                    .history_size(qos.history)
                    .subscriber_max_buffer_size(qos.buffer)
                    .subscriber_max_borrowed_samples(wire::MAX_BORROWED_SAMPLES)
                    .enable_safe_overflow(!qos.to_service)
                    .open_or_create()
                    .map_err(|e| match e {
                        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                            PublishSubscribeOpenError::IncompatibleTypes,
                        ) => mismatch(),
                        e => ipc_err($context)(e),
                    })
            }
            Side::Host => builder.open().map_err(|e| match e {
                PublishSubscribeOpenError::IncompatibleTypes => mismatch(),
                PublishSubscribeOpenError::DoesNotExist => {
                    TransportError::NoService { instance: $names.instance.clone(), context: $context }
                }
                e => ipc_err($context)(e),
            }),
        }
    }};
}

fn wake(
    node: &Node<ipc::Service>,
    names: &ServiceNames,
    name: &str,
    side: Side,
    context: &'static str,
) -> Result<ev_factory::PortFactory<ipc::Service>, TransportError> {
    let builder = node.service_builder(&service_name(name)?).event();
    match side {
        Side::Service { max_monitors } => builder
            .max_notifiers(wire::host_subscribers(max_monitors) + 1)
            .max_listeners(wire::host_subscribers(max_monitors) + 1)
            .max_nodes(wire::max_nodes(max_monitors))
            .event_id_max_value(wire::WAKE_MAX_EVENT_ID)
            .notifier_dead_event(WAKE_DEAD)
            .open_or_create()
            .map_err(ipc_err(context)),
        Side::Host => builder.open().map_err(|e| match e {
            EventOpenError::DoesNotExist => TransportError::NoService { instance: names.instance.clone(), context },
            e => ipc_err(context)(e),
        }),
    }
}

/// A publish-subscribe port factory of an instance.
pub type Stream<P, H = ()> = ps_factory::PortFactory<ipc::Service, P, H>;

/// The port factories of every service of an instance.
#[derive(Debug)]
pub struct Services {
    /// service -> hosts descriptor
    pub descriptor: Stream<wire::Descriptor>,
    /// host -> service observation events
    pub events: Stream<wire::ObservationEvent>,
    /// host -> service grids
    pub grids: Stream<[f32], wire::GridHeader>,
    /// host -> service requests
    pub requests: Stream<wire::Request>,
    /// service -> hosts answers
    pub answers: Stream<wire::Answer>,
    /// service -> hosts rankings
    pub rankings: Stream<[wire::RankEntry], wire::RankingHeader>,
    /// service -> hosts full executed coverage
    pub executed: Stream<[f32], wire::CoverageHeader>,
    /// service -> hosts full pending coverage
    pub pending: Stream<[f32], wire::CoverageHeader>,
    /// service -> hosts changed windows of both matrices
    pub windows: Stream<[f32], wire::CoverageHeader>,
    /// hosts notify the service
    pub wake_service: ev_factory::PortFactory<ipc::Service>,
    /// the service notifies the hosts
    pub wake_host: ev_factory::PortFactory<ipc::Service>,
}

impl Services {
    /// Opens (host) or creates (service) every service of the instance.
    pub fn new(node: &Node<ipc::Service>, names: &ServiceNames, side: Side) -> Result<Self, TransportError> {
        let n = names;
        Ok(Self {
            // events first: a peer of another wire version is named as such before anything else
            events: pubsub!(
                node,
                n,
                &n.events,
                wire::ObservationEvent,
                (),
                to_service(wire::EVENT_BUFFER),
                side,
                "events service"
            )?,
            descriptor: pubsub!(
                node,
                n,
                &n.descriptor,
                wire::Descriptor,
                (),
                to_hosts(wire::DESCRIPTOR_BUFFER, 1),
                side,
                "descriptor"
            )?,
            grids: pubsub!(
                node,
                n,
                &n.grids,
                [f32],
                wire::GridHeader,
                to_service(wire::GRID_BUFFER),
                side,
                "grids service"
            )?,
            requests: pubsub!(
                node,
                n,
                &n.requests,
                wire::Request,
                (),
                to_service(wire::REQUEST_BUFFER),
                side,
                "requests service"
            )?,
            answers: pubsub!(
                node,
                n,
                &n.answers,
                wire::Answer,
                (),
                to_hosts(wire::ANSWER_BUFFER, 0),
                side,
                "answers service"
            )?,
            rankings: pubsub!(
                node,
                n,
                &n.rankings,
                [wire::RankEntry],
                wire::RankingHeader,
                to_hosts(wire::RANKING_BUFFER, 1),
                side,
                "rankings service"
            )?,
            executed: pubsub!(
                node,
                n,
                &n.executed,
                [f32],
                wire::CoverageHeader,
                to_hosts(wire::KEYFRAME_BUFFER, 1),
                side,
                "executed coverage"
            )?,
            pending: pubsub!(
                node,
                n,
                &n.pending,
                [f32],
                wire::CoverageHeader,
                to_hosts(wire::KEYFRAME_BUFFER, 1),
                side,
                "pending coverage"
            )?,
            windows: pubsub!(
                node,
                n,
                &n.windows,
                [f32],
                wire::CoverageHeader,
                to_hosts(wire::WINDOW_BUFFER, 0),
                side,
                "coverage windows"
            )?,
            wake_service: wake(node, n, &n.wake_service, side, "service wake event")?,
            wake_host: wake(node, n, &n.wake_host, side, "host wake event")?,
        })
    }
}

/// A publisher of fixed-size messages: one loan at a time, `DiscardData` (a full buffer is "not
/// delivered", never a blocked sender).
pub fn publisher<P: core::fmt::Debug + ZeroCopySend + 'static>(
    stream: &Stream<P>,
    context: &'static str,
) -> Result<Publisher<ipc::Service, P, ()>, TransportError> {
    stream
        .publisher_builder()
        .max_loaned_samples(1)
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(ipc_err(context))
}

/// A publisher of slices of up to `max_len` elements (`Static`: a larger loan fails instead of
/// reallocating the segment; `PowerOfTwo` when `grow`), `loaned` loans at a time, `DiscardData`.
pub fn slice_publisher<T: core::fmt::Debug + ZeroCopySend + 'static, H: core::fmt::Debug + ZeroCopySend + 'static>(
    stream: &Stream<[T], H>,
    max_len: usize,
    grow: bool,
    loaned: usize,
    context: &'static str,
) -> Result<Publisher<ipc::Service, [T], H>, TransportError> {
    stream
        .publisher_builder()
        .max_loaned_samples(loaned)
        .initial_max_slice_len(max_len.max(1))
        .allocation_strategy(if grow { AllocationStrategy::PowerOfTwo } else { AllocationStrategy::Static })
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(ipc_err(context))
}

/// Is the publisher `id` still connected to `stream`? (False once iceoryx2 removed the ports of
/// a dead node, after `try_cleanup_dead_nodes`.)
pub fn has_publisher(stream: &Stream<wire::Request>, id: &UniquePublisherId) -> bool {
    use iceoryx2::service::port_factory::PortFactory as _;
    let mut found = false;
    stream.dynamic_config().list_publishers(|p| {
        found = p.publisher_id == *id;
        if found { CallbackProgression::Stop } else { CallbackProgression::Continue }
    });
    found
}

/// The /dev/shm files of an instance (iceoryx2 names them after the global prefix).
pub fn shm_files(instance: &str) -> Vec<String> {
    let start = format!("{}{instance}{}", wire::GLOBAL_PREFIX_HEAD, wire::GLOBAL_PREFIX_TAIL);
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&start))
                .collect()
        })
        .unwrap_or_default()
}

/// Removes every /dev/shm file of an instance (after every process of it has exited: iceoryx2
/// leaves a small management file per prefix).
pub fn remove_shm_files(instance: &str) {
    for name in shm_files(instance) {
        let _ = std::fs::remove_file(std::path::Path::new("/dev/shm").join(name));
    }
}
