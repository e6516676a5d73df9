//! A controlling host that loses nothing when a durable service restarts.
//!
//! A service started with a state directory journals every message it applies before it
//! answers it, and after a restart announces a new epoch, flags its descriptor
//! [`DESCRIPTOR_FLAG_AWAITING_ACK`](wire::DESCRIPTOR_FLAG_AWAITING_ACK) and refuses the
//! controller's messages ([`ErrorCode::EpochUnacknowledged`]) until the controller acknowledges
//! the epoch ([`wire::REQUEST_ACK_EPOCH`], sequence number 0). The answer to the
//! acknowledgement names, in `expected_sequence`, the first sequence number the service has not
//! applied.
//!
//! [`RecoveringClient`] keeps every message it sends until its answer arrives. [`RecoveringClient::recover`]
//! then, after the restart:
//!
//! 1. takes the answers that arrived before the crash (those messages are done);
//! 2. waits for the new epoch's descriptor and acknowledges it;
//! 3. forgets the kept messages below `expected_sequence`: the service applied them (or refused
//!    them) before the crash, only their answers were lost;
//! 4. sends the kept messages from `expected_sequence` on again, in order and under their
//!    original sequence numbers, and waits for each answer.
//!
//! So every message is applied exactly once: a message is journaled before it is answered,
//! so one that was answered is never sent again; one that was not is sent again only if the
//! journal does not hold it. The host's own counter carries on where it was.
//!
//! The client uses only the public [`Client`] API, so a host may do the same by hand (or from C,
//! on the wire).

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use covrank_ipc_types::{self as wire, ErrorCode, GridKind, GridScope, RequestKind, Window};

use super::{Client, ClientError, Ranking};

/// A message as the host sent it (kept until answered).
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// an observation event (its sequence number and host id are the client's)
    Event(wire::ObservationEvent),
    /// a terrain or priority grid
    Grid {
        /// terrain or priority
        kind: GridKind,
        /// full grid or patch
        scope: GridScope,
        /// the cells
        window: Window,
        /// row-major values of `window`
        values: Vec<f32>,
    },
    /// a request (full ranking, resync, descriptor)
    Request(RequestKind),
}

/// What [`RecoveringClient::recover`] did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Recovery {
    /// the new epoch
    pub epoch: u64,
    /// the first sequence number the restarted service had not applied
    pub expected_sequence: u64,
    /// kept messages whose answers arrived before the crash
    pub answered_before: Vec<u64>,
    /// kept messages the service had handled but whose answers were lost
    pub handled_unanswered: Vec<u64>,
    /// kept messages sent again, with their answers
    pub resent: Vec<wire::Answer>,
}

/// A controlling [`Client`] that keeps its unanswered messages and resends them after a durable
/// service restarted (see the module docs).
#[derive(Debug)]
pub struct RecoveringClient {
    client: Client,
    kept: BTreeMap<u64, Message>,
}

impl RecoveringClient {
    /// Wraps a connected controlling client.
    pub fn new(client: Client) -> Self {
        Self { client, kept: BTreeMap::new() }
    }

    /// The client (for everything that is not a message to keep).
    pub fn client(&mut self) -> &mut Client {
        &mut self.client
    }

    /// The sequence numbers of the messages kept (sent, not answered).
    pub fn unanswered(&self) -> Vec<u64> {
        self.kept.keys().copied().collect()
    }

    fn dispatch(&mut self, msg: &Message) -> Result<u64, ClientError> {
        match msg {
            Message::Event(e) => self.client.send_event(*e),
            Message::Grid { kind, scope, window, values } => self.client.send_grid(*kind, *scope, *window, values),
            Message::Request(kind) => self.client.request(*kind),
        }
    }

    /// Sends a message and keeps it until its answer arrives; returns its sequence number. A
    /// message that was not delivered is kept too (it goes out again on [`Self::recover`]).
    pub fn send(&mut self, msg: Message) -> Result<u64, ClientError> {
        let sequence = self.client.next_sequence();
        let result = self.dispatch(&msg);
        if self.client.next_sequence() != sequence {
            self.kept.insert(sequence, msg);
        }
        result
    }

    /// Waits for the answer to `sequence` (the message is then no longer kept).
    pub fn wait_answer(&mut self, sequence: u64, timeout: Duration) -> Result<wire::Answer, ClientError> {
        let answer = self.client.wait_answer(sequence, timeout)?;
        self.kept.remove(&sequence);
        Ok(answer)
    }

    /// Sends, waits for the answer and, when applied, for the ranking after it.
    pub fn call(
        &mut self,
        msg: Message,
        timeout: Duration,
    ) -> Result<(wire::Answer, Option<Arc<Ranking>>), ClientError> {
        let sequence = self.send(msg)?;
        let answer = self.wait_answer(sequence, timeout)?;
        if answer.code != wire::OK {
            return Ok((answer, None));
        }
        let ranking = self.client.wait_ranking(sequence, false, timeout)?;
        Ok((answer, Some(ranking)))
    }

    /// Sends `msg` under the sequence number `sequence` (a resend), then carries on the counter.
    fn send_as(&mut self, sequence: u64, msg: &Message) -> Result<u64, ClientError> {
        let next = self.client.next_sequence();
        self.client.set_next_sequence(sequence);
        let result = self.dispatch(msg);
        self.client.set_next_sequence(next.max(sequence + 1));
        result
    }

    /// After a durable service restarted: acknowledges its epoch and resends what it did not
    /// apply (module docs). Waits up to `timeout` for the new epoch and for each answer.
    pub fn recover(&mut self, timeout: Duration) -> Result<Recovery, ClientError> {
        let deadline = Instant::now() + timeout;
        let old_epoch = self.client.epoch();
        let mut out = Recovery::default();
        // 1. answers that arrived before the crash
        for sequence in self.unanswered() {
            match self.client.wait_answer(sequence, Duration::ZERO) {
                Ok(_) => {
                    self.kept.remove(&sequence);
                    out.answered_before.push(sequence);
                }
                Err(ClientError::AnswerLost(_) | ClientError::Timeout(..) | ClientError::ServiceGone) => {}
                Err(e) => return Err(e),
            }
        }
        // 2. the new epoch, flagged durable, with this host as the restored controller; a client
        //    that found its service gone connects anew (fresh ports that follow the restarted
        //    service's node) until the restarted service is there
        loop {
            let _ = self.client.latest_ranking(); // receives, and notices a dead service
            let gone = self.client.service_gone();
            let d = *self.client.descriptor();
            if !gone {
                if d.flags & wire::DESCRIPTOR_FLAG_AWAITING_ACK != 0 && d.controller == self.client.host_id() {
                    break;
                }
                if d.epoch != old_epoch && d.flags & wire::DESCRIPTOR_FLAG_DURABLE == 0 {
                    return Err(ClientError::Refused {
                        sequence: 0,
                        code: ErrorCode::Other,
                        field: "the restarted service keeps no state directory: resync instead".into(),
                    });
                }
            }
            if Instant::now() >= deadline {
                return Err(ClientError::Timeout(timeout, "a restarted durable service"));
            }
            self.client.cleanup_dead_nodes();
            if gone {
                if let Err(e) = self.client.reconnect() {
                    // the restarted service may not be up yet: try again until the deadline
                    tracing::debug!(error = %e, "reconnecting to the restarted service");
                    std::thread::sleep(Duration::from_millis(10));
                }
            } else {
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        out.epoch = self.client.descriptor().epoch;
        // the answers of the old epoch are done with: the acknowledgement's is the next one
        let _ = self.client.wait_answer(u64::MAX - 1, Duration::ZERO);
        let answer = self.acknowledge(deadline, timeout)?;
        out.expected_sequence = answer.expected_sequence;
        // 3. handled before the crash; 4. sent again
        let expected = answer.expected_sequence;
        let later = self.kept.split_off(&expected);
        out.handled_unanswered = self.kept.keys().copied().collect();
        self.kept = later;
        for (sequence, msg) in self.kept.clone() {
            self.send_as(sequence, &msg)?;
            let left = deadline.saturating_duration_since(Instant::now()).max(Duration::from_millis(1));
            out.resent.push(self.wait_answer(sequence, left)?);
        }
        tracing::info!(
            epoch = out.epoch,
            expected = out.expected_sequence,
            resent = out.resent.len(),
            lost_answers = out.handled_unanswered.len(),
            "recovered after a service restart"
        );
        Ok(out)
    }

    /// Sends the acknowledgement (sequence number 0) and waits for its answer; sends it again
    /// every 200 ms while none came (it is idempotent; a restarted service's ports may take a
    /// moment to connect).
    fn acknowledge(&mut self, deadline: Instant, timeout: Duration) -> Result<wire::Answer, ClientError> {
        loop {
            let next = self.client.next_sequence();
            self.client.set_next_sequence(0);
            let sent = self.client.request(RequestKind::AckEpoch);
            self.client.set_next_sequence(next);
            match sent {
                Ok(_) | Err(ClientError::NotDelivered { .. }) => {}
                Err(e) => return Err(e),
            }
            let left = deadline.saturating_duration_since(Instant::now()).min(Duration::from_millis(200));
            match self.client.wait_answer(0, left.max(Duration::from_millis(1))) {
                Ok(a) => {
                    Client::accepted(&a)?;
                    // what the restarted service had not applied is answered in its epoch
                    self.client.ranking_answer_floor = self.client.ranking_answer_floor.max(a.expected_sequence);
                    return Ok(a);
                }
                Err(ClientError::Timeout(..) | ClientError::ServiceGone | ClientError::AnswerLost(_)) => {}
                Err(e) => return Err(e),
            }
            if Instant::now() >= deadline {
                return Err(ClientError::Timeout(timeout, "the epoch acknowledgement"));
            }
            self.client.cleanup_dead_nodes();
        }
    }
}
