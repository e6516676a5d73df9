//! The iceoryx2 side of the contract that the service and the client share: node set-up, the
//! services of an instance with their QoS (from `covrank_ipc_types`), port builders, the errors,
//! and the /dev/shm housekeeping of an instance.
//!
//! The service *creates* the services (`open_or_create` with the contract's QoS, so a restarted
//! service reattaches to services its hosts still hold); hosts only *open* them, so a host never
//! decides the QoS and a host that starts first waits for the service instead of creating
//! services the service could not open. Nothing here is `unsafe`.
//!
//! # Files and permissions
//!
//! iceoryx2 keeps an instance's shared memory in `/dev/shm` (POSIX `shm_open`: the directory
//! cannot be chosen), every file named `covrank_<instance>_…`, and its node, service and socket
//! files under a root directory (`/tmp/iceoryx2/` by default; [`IPC_ROOT_ENV`] chooses another,
//! e.g. a directory only the deployment's user can enter). Every file is owner-only (0600, the
//! root directory 0750), except the one iceoryx2 makes world-writable on purpose: the
//! `….global_mgmt` counter it reads to make node ids. [`node`] refuses to start on a counter that
//! belongs to another user (whoever could write it could stop every node of the prefix from
//! starting), makes it owner-only once the node exists, and removes it when the last node of the
//! instance goes ([`InstanceNode`]), so a clean stop leaves nothing behind. Hosts and the service
//! of an instance therefore run as one user.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path as StdPath, PathBuf};

use covrank_ipc_types::{self as wire, InstanceNameError, ServiceNames};
use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::node::NodeCreationFailure;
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
    /// Another covrank service serves the instance already (it holds the host streams).
    #[error("another covrank service already serves prefix {instance:?} (stop it first, or serve another prefix)")]
    AlreadyServed {
        /// the instance prefix
        instance: String,
    },
    /// A file or directory of the instance belongs to another user or is not accessible.
    #[error("{context}: permission denied on {path}: {reason}")]
    Permission {
        /// what was being done
        context: &'static str,
        /// the file or directory at fault
        path: String,
        /// who owns it, what is missing, what to do
        reason: String,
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

/// Environment variable: the directory of the instance's iceoryx2 node, service and socket files
/// (iceoryx2's root path; default `/tmp/iceoryx2/`). Hosts and the service must agree on it.
pub const IPC_ROOT_ENV: &str = "COVRANK_IPC_ROOT";

/// An iceoryx2 config whose global prefix is the instance's (so /dev/shm files start with
/// `covrank_<instance>_`), under the root directory of [`IPC_ROOT_ENV`] when it is set.
pub fn config_for(names: &ServiceNames) -> Result<Config, TransportError> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(names.global_prefix.as_bytes()).map_err(ipc_err("global prefix"))?;
    config.defaults.publish_subscribe.subscriber_expired_connection_buffer = wire::EXPIRED_CONNECTION_BUFFER;
    if let Some(root) = std::env::var_os(IPC_ROOT_ENV).filter(|r| !r.is_empty()) {
        let mut root = root.into_encoded_bytes();
        if root.last() != Some(&b'/') {
            root.push(b'/');
        }
        let path = Path::new(&root).map_err(ipc_err("COVRANK_IPC_ROOT (an absolute directory path)"))?;
        config.global.set_root_path(&path);
    }
    Ok(config)
}

/// The uid this process runs as (the owner of its `/proc/self`).
fn own_uid() -> Option<u32> {
    std::fs::metadata("/proc/self").ok().map(|m| m.uid())
}

/// The `/dev/shm` node-id counter files of an instance (`….global_mgmt`).
fn mgmt_files(names: &ServiceNames) -> Vec<PathBuf> {
    let start = &names.global_prefix;
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .filter(|e| {
                    let n = e.file_name();
                    let n = n.to_string_lossy();
                    n.starts_with(start.as_str()) && n.ends_with(".global_mgmt")
                })
                .map(|e| e.path())
                .collect()
        })
        .unwrap_or_default()
}

/// Refuses counter files of another user; makes ours owner-only.
fn guard_mgmt_files(names: &ServiceNames) -> Result<(), TransportError> {
    let Some(uid) = own_uid() else { return Ok(()) };
    for path in mgmt_files(names) {
        let Ok(meta) = std::fs::symlink_metadata(&path) else { continue };
        if meta.uid() != uid || !meta.file_type().is_file() {
            return Err(TransportError::Permission {
                context: "node",
                path: path.display().to_string(),
                reason: format!(
                    "iceoryx2's node-id counter of prefix {:?} belongs to uid {}, not to this user (uid {uid}): another user holds the prefix; remove the file (as its owner or root) or serve another prefix",
                    names.instance,
                    meta.uid()
                ),
            });
        }
        if meta.permissions().mode() & 0o077 != 0 {
            let _ = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600));
        }
    }
    Ok(())
}

/// What was denied and where, when a node could not be created or a service not opened: the
/// first file or directory of the instance that belongs to another user.
pub fn diagnose_permissions(names: &ServiceNames, context: &'static str) -> Option<TransportError> {
    let uid = own_uid()?;
    let config = config_for(names).ok()?;
    let root = StdPath::new(std::str::from_utf8(config.global.root_path().as_bytes()).ok()?).to_path_buf();
    let mut candidates = vec![root.clone(), root.join("nodes"), root.join("services")];
    candidates.extend(shm_files(&names.instance).into_iter().map(|n| StdPath::new("/dev/shm").join(n)));
    for path in candidates {
        let Ok(meta) = std::fs::symlink_metadata(&path) else { continue };
        if meta.uid() != uid {
            return Some(TransportError::Permission {
                context,
                path: path.display().to_string(),
                reason: format!(
                    "it belongs to uid {} (mode {:o}), this process runs as uid {uid}: the service and its hosts must run as one user, or set {IPC_ROOT_ENV} to a directory of this user",
                    meta.uid(),
                    meta.permissions().mode() & 0o7777
                ),
            });
        }
    }
    None
}

/// An iceoryx2 node of an instance. Dropping it drops the node and then, when it was the
/// instance's last node, removes the instance's node-id counter from `/dev/shm`.
pub struct InstanceNode {
    node: Option<Node<ipc::Service>>,
    names: ServiceNames,
}

impl core::fmt::Debug for InstanceNode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("InstanceNode").field("instance", &self.names.instance).finish_non_exhaustive()
    }
}

impl core::ops::Deref for InstanceNode {
    type Target = Node<ipc::Service>;
    fn deref(&self) -> &Self::Target {
        // Some from `node` until `drop`
        self.node.as_ref().unwrap_or_else(|| unreachable!("an InstanceNode holds its node until dropped"))
    }
}

impl Drop for InstanceNode {
    fn drop(&mut self) {
        let Some(node) = self.node.take() else { return };
        let config = node.config().clone();
        drop(node);
        let mut others = false;
        let listed = Node::<ipc::Service>::list(&config, |state| {
            others = !matches!(state, NodeState::Dead(_));
            if others { CallbackProgression::Stop } else { CallbackProgression::Continue }
        });
        if listed.is_ok() && !others {
            for path in mgmt_files(&self.names) {
                let _ = std::fs::remove_file(path);
            }
        }
    }
}

/// A node of the instance; `handle_signals` lets iceoryx2 install SIGINT/SIGTERM handlers.
/// Refuses a node-id counter of another user and leaves ours owner-only (see the module's
/// "Files and permissions").
pub fn node(names: &ServiceNames, name: &str, handle_signals: bool) -> Result<InstanceNode, TransportError> {
    guard_mgmt_files(names)?;
    let node = NodeBuilder::new()
        .config(&config_for(names)?)
        .name(&NodeName::new(name).map_err(ipc_err("node name"))?)
        .signal_handling_mode(signal_mode(handle_signals))
        .create::<ipc::Service>()
        .map_err(|e| match e {
            NodeCreationFailure::InsufficientPermissions
            | NodeCreationFailure::InternalError
            | NodeCreationFailure::UnableToGenerateUniqueNodeId => {
                diagnose_permissions(names, "node").unwrap_or_else(|| ipc_err("node")(e))
            }
            e => ipc_err("node")(e),
        })?;
    guard_mgmt_files(names)?;
    Ok(InstanceNode { node: Some(node), names: names.clone() })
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
    borrowed: usize,
}

const fn to_service(buffer: usize) -> StreamQos {
    StreamQos { to_service: true, history: 0, buffer, borrowed: wire::MAX_BORROWED_SAMPLES }
}

const fn to_hosts(buffer: usize, history: usize) -> StreamQos {
    StreamQos { to_service: false, history, buffer, borrowed: wire::MAX_BORROWED_SAMPLES }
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
                    .subscriber_max_borrowed_samples(qos.borrowed)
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
                PublishSubscribeOpenError::InsufficientPermissions | PublishSubscribeOpenError::InternalFailure => {
                    diagnose_permissions($names, $context).unwrap_or_else(|| ipc_err($context)(e))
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
    /// hosts notify the service
    pub wake_service: ev_factory::PortFactory<ipc::Service>,
    /// the service notifies the hosts
    pub wake_host: ev_factory::PortFactory<ipc::Service>,
}

impl Services {
    /// Opens (host) or creates (service) every service of the instance. The service side first
    /// cleans up what dead processes left (a crashed service's ports would otherwise keep its
    /// successor out) and refuses an instance another live service serves.
    pub fn new(node: &Node<ipc::Service>, names: &ServiceNames, side: Side) -> Result<Self, TransportError> {
        use iceoryx2::service::port_factory::PortFactory as _;
        let n = names;
        if matches!(side, Side::Service { .. }) {
            let _ = node.try_cleanup_dead_nodes();
        }
        // events first: a peer of another wire version is named as such before anything else
        let events = pubsub!(
            node,
            n,
            &n.events,
            wire::ObservationEvent,
            (),
            to_service(wire::EVENT_BUFFER),
            side,
            "events service"
        )?;
        if matches!(side, Side::Service { .. }) && events.dynamic_config().number_of_subscribers() > 0 {
            return Err(TransportError::AlreadyServed { instance: n.instance.clone() });
        }
        Ok(Self {
            events,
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
                StreamQos {
                    borrowed: wire::RANKING_BORROWED_SAMPLES,
                    ..to_hosts(wire::RANKING_BUFFER, wire::RANKING_HISTORY)
                },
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

/// Stops a service process of `instance` gracefully: SIGTERM (a clean stop removes what it made),
/// then SIGKILL if it has not exited after 5 s, then removes the instance's /dev/shm files (a
/// killed service leaves them behind).
pub fn stop_service_process(child: &mut std::process::Child, instance: &str) {
    let _ = std::process::Command::new("kill").arg("-TERM").arg(child.id().to_string()).status();
    let start = std::time::Instant::now();
    while start.elapsed() < std::time::Duration::from_secs(5) {
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let _ = child.kill();
    let _ = child.wait();
    remove_shm_files(instance);
}
