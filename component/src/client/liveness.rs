//! Noticing a service that is gone without the host's help.
//!
//! iceoryx2 tells a dead process from a live one by a file lock its node holds (released by the
//! kernel when the process dies, however it dies), but nothing is cleaned up or reported until
//! somebody looks. The client looks itself: at most every [`ClientConfig::liveness_interval`]
//! (checked on every call with one clock read, so a busy sender pays nothing measurable), it
//! finds the node of the `descriptor` stream's publisher (the service is its only publisher) and
//! tests that node's monitor lock, the way iceoryx2's `Node::list` does for every node (that
//! call also reads every node's details: about 0.7 ms a probe in a release build, where this one
//! opens one file).
//!
//! [`ClientConfig::liveness_interval`]: super::ClientConfig::liveness_interval

use std::time::{Duration, Instant};

use covrank_ipc_types as wire;
use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::prelude::*;
use iceoryx2_cal::monitoring::{Monitoring, MonitoringBuilder, MonitoringMonitor, State};
use iceoryx2_cal::named_concept::{NamedConceptBuilder, NamedConceptConfiguration, NamedConceptMgmt};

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

/// The state of the node `id` from its file-lock monitor (iceoryx2's node monitoring, with the
/// configuration its `Node` uses: the node directory under the root path, the instance prefix,
/// the monitor suffix); `None` when it cannot be judged (another user's node, an I/O error).
fn node_state(config: &Config, id: &UniqueNodeId) -> Option<State> {
    type Ipc = <ipc::Service as iceoryx2::service::Service>::Monitoring;
    let monitoring = <Ipc as NamedConceptMgmt>::Configuration::default()
        .prefix(&config.global.prefix)
        .suffix(&config.global.node.monitor_suffix)
        .path_hint(&config.global.node_dir());
    let name = FileName::new(id.value().to_string().as_bytes()).ok()?;
    match <Ipc as Monitoring>::Builder::new(&name).config(&monitoring).monitor() {
        Ok(monitor) => monitor.state().ok(),
        Err(e) => {
            tracing::debug!(error = ?e, "node monitor not readable; taken as alive");
            None
        }
    }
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
        let alive = nodes.into_iter().any(|id| match node_state(config, &id) {
            Some(State::Alive) | None => true,
            Some(State::Dead | State::DoesNotExist) => false,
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
