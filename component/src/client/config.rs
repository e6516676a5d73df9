//! The client's settings, errors and the values it hands out (observations, rankings, host ids).

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use covrank_ipc_types::{self as wire, ErrorCode};

use crate::transport::TransportError;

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
    /// [`Client::reconnect`](super::Client::reconnect).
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
    /// how long [`Client::connect`](super::Client::connect) waits for the service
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

pub use crate::observation::Observation;

/// A received ranking (copied out of shared memory; O(top-K)). The client hands it out as an
/// [`Arc`](std::sync::Arc) it shares with its own latest ranking: taking one copies nothing, and
/// the client writes the next ranking into the same buffers once no one else holds it.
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

/// A fresh host id: wall-clock nanoseconds, the process id and a per-process counter (never 0).
pub fn new_host_id() -> u64 {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    (nanos ^ u64::from(std::process::id()).rotate_left(40) ^ n).max(1)
}
