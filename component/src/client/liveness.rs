//! Noticing a service that is gone without the host's help.
//!
//! iceoryx2 tells a dead process from a live one by a file lock its node holds (released by the
//! kernel when the process dies, however it dies), but nothing is cleaned up or reported until
//! somebody looks. The client looks itself: at most every [`ClientConfig::liveness_interval`]
//! (checked on every call with one clock read, so a busy sender pays nothing measurable), it
//! finds the node of the `descriptor` stream's publisher (the service is its only publisher) and
//! asks iceoryx2 for that node's state. A probe reads the instance's node directory: tens of
//! microseconds, so at the default 100 ms interval it costs well under 0.1 % of a core.
//!
//! [`ClientConfig::liveness_interval`]: super::ClientConfig::liveness_interval

use std::time::{Duration, Instant};

use covrank_ipc_types as wire;
use iceoryx2::node::NodeState;
use iceoryx2::prelude::*;

use crate::transport::Stream;

/// What a probe found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Probe {
    /// a live node publishes the descriptor
    Alive,
    /// no live node does: the service died or stopped
    Gone,
}

/// When the service was last looked at, and how often to look.
#[derive(Debug)]
pub(crate) struct Liveness {
    interval: Duration,
    last: Instant,
}

impl Liveness {
    pub(crate) fn new(interval: Duration) -> Self {
        Self { interval, last: Instant::now() }
    }

    /// The longest a wait may block before the next probe is due.
    pub(crate) fn interval(&self) -> Duration {
        self.interval
    }

    /// True when a probe is due (one clock read).
    pub(crate) fn due(&self) -> bool {
        self.last.elapsed() >= self.interval
    }

    /// Looks at the service now: alive when a node that publishes `descriptor` is alive (or
    /// cannot be judged: a node of another user, a node being set up).
    pub(crate) fn probe(&mut self, config: &Config, descriptor: &Stream<wire::Descriptor>) -> Probe {
        self.last = Instant::now();
        let mut nodes = Vec::with_capacity(1);
        descriptor.dynamic_config().list_publishers(|p| {
            nodes.push(p.node_id);
            CallbackProgression::Continue
        });
        let alive = nodes.into_iter().any(|id| match Node::<ipc::Service>::state_of(config, id) {
            Ok(Some(NodeState::Dead(_))) | Ok(None) => false,
            Ok(Some(_)) => true,
            Err(e) => {
                tracing::debug!(error = ?e, "node state not readable; taken as alive");
                true
            }
        });
        if alive { Probe::Alive } else { Probe::Gone }
    }
}
