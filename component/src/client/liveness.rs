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

use super::{Client, ClientConfig, ClientError};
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

impl Client {
    /// Runs iceoryx2's stale-resource cleanup (after a service crash).
    pub fn cleanup_dead_nodes(&self) {
        let _ = self.node.try_cleanup_dead_nodes();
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
    pub(super) fn check_alive(&mut self) -> Result<(), ClientError> {
        if self.service_gone {
            return Err(ClientError::ServiceGone);
        }
        if self.liveness.due() {
            self.probe_now()?;
        }
        Ok(())
    }

    pub(super) fn probe_now(&mut self) -> Result<(), ClientError> {
        match self.liveness.probe(self.node.config(), &self._services.descriptor) {
            Probe::Alive => Ok(()),
            Probe::Gone => {
                self.mark_gone("no live process publishes its descriptor");
                Err(ClientError::ServiceGone)
            }
        }
    }

    pub(super) fn mark_gone(&mut self, why: &str) {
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
