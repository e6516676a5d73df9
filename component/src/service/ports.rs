//! The iceoryx2 services of one instance, opened with identical QoS by the service and the client
//! (`open_or_create` on both sides, so either may start first and a restarted service reattaches).
//!
//! QoS is sized tightly; the shared-memory budget is in the [module docs](super).

use covrank_ipc_types::{self as wire, ServiceNames};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError};
use iceoryx2::service::port_factory::{event as ev_factory, publish_subscribe as ps_factory};

use super::ServiceError;

/// Event id a side sends after publishing data.
pub const WAKE_DATA: EventId = EventId::new(1);
/// Event id iceoryx2 emits when the other side's notifier died (set as `notifier_dead_event`).
pub const WAKE_DEAD: EventId = EventId::new(2);

/// Pending events the service buffers per host (`events` stream).
pub const EVENT_BUFFER: usize = 256;
/// Grids the service buffers (`grids` stream); each holds up to the working-grid size.
pub const GRID_BUFFER: usize = 2;
/// Requests the service buffers.
pub const REQUEST_BUFFER: usize = 16;
/// Answers a host buffers before the oldest is overwritten.
pub const ANSWER_BUFFER: usize = 256;
/// Rankings a host buffers before the oldest is overwritten (the latest is what matters).
pub const RANKING_BUFFER: usize = 4;
/// Nodes per service: the service, a host, a restarting host or service, a viewer.
pub const MAX_NODES: usize = 4;

/// Turns any iceoryx2 error into a [`ServiceError`] with context.
pub fn ipc_err<E: core::fmt::Debug>(context: &'static str) -> impl FnOnce(E) -> ServiceError {
    move |e| ServiceError::Ipc { context, message: format!("{e:?}") }
}

/// An iceoryx2 config whose global prefix is the instance's (so /dev/shm files start with
/// `covrank_<instance>_`).
pub fn config_for(names: &ServiceNames) -> Result<Config, ServiceError> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(names.global_prefix.as_bytes()).map_err(ipc_err("global prefix"))?;
    Ok(config)
}

/// Turns a publish-subscribe open error into a [`ServiceError`]: a service whose payload or
/// header type names differ was opened by a build of another wire version
/// ([`wire::WIRE_VERSION`] is part of every type name), which is named as such.
fn open_err(context: &'static str) -> impl FnOnce(PublishSubscribeOpenOrCreateError) -> ServiceError {
    move |e| match e {
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(PublishSubscribeOpenError::IncompatibleTypes) => {
            ServiceError::WireMismatch { context, wire_version: wire::WIRE_VERSION }
        }
        e => ipc_err(context)(e),
    }
}

fn service_name(name: &str) -> Result<ServiceName, ServiceError> {
    ServiceName::new(name).map_err(ipc_err("service name"))
}

/// The port factories of every service of an instance.
#[derive(Debug)]
pub struct Services {
    /// host -> service observation events
    pub events: ps_factory::PortFactory<ipc::Service, wire::ObservationEvent, ()>,
    /// host -> service grids
    pub grids: ps_factory::PortFactory<ipc::Service, [f32], wire::GridHeader>,
    /// host -> service requests
    pub requests: ps_factory::PortFactory<ipc::Service, wire::Request, ()>,
    /// service -> host answers
    pub answers: ps_factory::PortFactory<ipc::Service, wire::Answer, ()>,
    /// service -> host rankings
    pub rankings: ps_factory::PortFactory<ipc::Service, [wire::RankEntry], wire::RankingHeader>,
    /// service -> host executed coverage
    pub executed: ps_factory::PortFactory<ipc::Service, [f32], wire::CoverageHeader>,
    /// service -> host pending coverage
    pub pending: ps_factory::PortFactory<ipc::Service, [f32], wire::CoverageHeader>,
    /// host notifies the service
    pub wake_service: ev_factory::PortFactory<ipc::Service>,
    /// service notifies the host
    pub wake_host: ev_factory::PortFactory<ipc::Service>,
}

/// Opens (or creates) every service of the instance with the covrank QoS.
pub fn open(node: &Node<ipc::Service>, names: &ServiceNames) -> Result<Services, ServiceError> {
    let events = node
        .service_builder(&service_name(&names.events)?)
        .publish_subscribe::<wire::ObservationEvent>()
        .max_publishers(2)
        .max_subscribers(1)
        .max_nodes(MAX_NODES)
        .history_size(0)
        .subscriber_max_buffer_size(EVENT_BUFFER)
        .subscriber_max_borrowed_samples(1)
        .enable_safe_overflow(false)
        .open_or_create()
        .map_err(open_err("events service"))?;
    let grids = node
        .service_builder(&service_name(&names.grids)?)
        .publish_subscribe::<[f32]>()
        .user_header::<wire::GridHeader>()
        .max_publishers(2)
        .max_subscribers(1)
        .max_nodes(MAX_NODES)
        .history_size(0)
        .subscriber_max_buffer_size(GRID_BUFFER)
        .subscriber_max_borrowed_samples(1)
        .enable_safe_overflow(false)
        .open_or_create()
        .map_err(open_err("grids service"))?;
    let requests = node
        .service_builder(&service_name(&names.requests)?)
        .publish_subscribe::<wire::Request>()
        .max_publishers(2)
        .max_subscribers(1)
        .max_nodes(MAX_NODES)
        .history_size(0)
        .subscriber_max_buffer_size(REQUEST_BUFFER)
        .subscriber_max_borrowed_samples(1)
        .enable_safe_overflow(false)
        .open_or_create()
        .map_err(open_err("requests service"))?;
    let answers = node
        .service_builder(&service_name(&names.answers)?)
        .publish_subscribe::<wire::Answer>()
        .max_publishers(1)
        .max_subscribers(2)
        .max_nodes(MAX_NODES)
        .history_size(0)
        .subscriber_max_buffer_size(ANSWER_BUFFER)
        .subscriber_max_borrowed_samples(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(open_err("answers service"))?;
    let rankings = node
        .service_builder(&service_name(&names.rankings)?)
        .publish_subscribe::<[wire::RankEntry]>()
        .user_header::<wire::RankingHeader>()
        .max_publishers(1)
        .max_subscribers(2)
        .max_nodes(MAX_NODES)
        .history_size(1)
        .subscriber_max_buffer_size(RANKING_BUFFER)
        .subscriber_max_borrowed_samples(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(open_err("rankings service"))?;
    let coverage = |name: &str| {
        node.service_builder(&service_name(name)?)
            .publish_subscribe::<[f32]>()
            .user_header::<wire::CoverageHeader>()
            .max_publishers(1)
            .max_subscribers(2)
            .max_nodes(MAX_NODES)
            .history_size(1)
            .subscriber_max_buffer_size(1)
            .subscriber_max_borrowed_samples(1)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(open_err("coverage service"))
    };
    let executed = coverage(&names.executed)?;
    let pending = coverage(&names.pending)?;
    let wake = |name: &str, notifiers: usize, listeners: usize| {
        node.service_builder(&service_name(name)?)
            .event()
            .max_notifiers(notifiers)
            .max_listeners(listeners)
            .max_nodes(MAX_NODES)
            .event_id_max_value(4)
            .notifier_dead_event(WAKE_DEAD)
            .open_or_create()
            .map_err(ipc_err("event service"))
    };
    let wake_service = wake(&names.wake_service, 2, 1)?;
    let wake_host = wake(&names.wake_host, 1, 2)?;
    Ok(Services { events, grids, requests, answers, rankings, executed, pending, wake_service, wake_host })
}
