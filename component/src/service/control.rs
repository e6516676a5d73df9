//! Control of the instance: a host's claim (granted when nobody controls the instance, the
//! claimant already does, or the controller's node is gone), its release, and the restored
//! controller's acknowledgement of a new epoch. What is journalled and restored about the claim
//! is in [`durable`](super::durable).

use covrank_ipc_types::{self as wire, ErrorCode};
use iceoryx2::identifiers::UniquePublisherId;

use super::adapter::RankingEngine;
use super::journal::Entry;
use super::{Core, Holder, Incoming};
use crate::transport;

impl<E: RankingEngine> Core<E> {
    /// A claim: granted when nobody controls the instance, the claimant already does, or the
    /// controller's node is gone; the claim's number becomes the claimant's baseline.
    pub(super) fn claim(&mut self, msg: &Incoming, r: wire::Request, publisher: UniquePublisherId) {
        self.flush_answer(); // before the holder changes and a full ranking goes out
        self.handled += 1;
        if r.host == wire::NO_HOST {
            return self.refuse(msg, ErrorCode::BadHost, "host");
        }
        if r.sequence == u64::MAX {
            return self.refuse(msg, ErrorCode::SequenceExhausted, "sequence");
        }
        if let Some(h) = self.holder
            && h.host != r.host
        {
            // the controller may have died since the last tick: look before refusing
            let _ = self.node.try_cleanup_dead_nodes();
            let alive = match &h.publisher {
                Some(p) => transport::has_publisher(&self.services.requests, p),
                None => !self.restored_claim_lapsed(),
            };
            if alive {
                return self.refuse(msg, ErrorCode::Claimed, "host");
            }
            tracing::warn!(holder = h.host, claimant = r.host, "the controlling host's node is gone");
        }
        let previous = self.holder.replace(Holder { host: r.host, publisher: Some(publisher) });
        let _ = self.acknowledge(r.host);
        // messages a previous controller left queued are not the new one's
        for i in 0..3 {
            if let Some(h) = self.heads[i].take_if(|h| h.msg.host() != r.host) {
                self.refuse(&h.msg, ErrorCode::NotController, "host");
            }
        }
        self.next_expected = Some(r.sequence + 1);
        self.last_sequence = r.sequence;
        if !self.journal(|| Entry::Claim { host: r.host, sequence: r.sequence }) {
            return;
        }
        if previous.is_none_or(|p| p.host != r.host) {
            tracing::info!(host = r.host, "host in control");
        }
        self.publish_descriptor();
        self.publish_ranking(true);
        self.published = [None, None];
        let answer = self.answer_for(msg);
        self.defer_answer(answer);
        self.after_message();
    }

    /// Gives up the claim (a released instance, or a controller whose node died).
    pub(super) fn release(&mut self) {
        if let Some(h) = self.holder.take() {
            tracing::info!(host = h.host, "control released");
            self.next_expected = None;
            let _ = self.acknowledge(h.host);
            self.journal(|| Entry::Release);
            self.publish_descriptor();
        }
    }

    /// The restored controller acknowledges the epoch (sequence number 0, never sequenced): the
    /// answer's `expected_sequence` is the first number not applied; then the full ranking and
    /// grids go out again.
    pub(super) fn ack(&mut self, msg: &Incoming, publisher: UniquePublisherId) {
        self.flush_answer(); // before the holder changes and a full ranking goes out
        self.handled += 1;
        let host = msg.host();
        if !self.acknowledge(host) {
            let code = if host == wire::NO_HOST { ErrorCode::BadHost } else { ErrorCode::NotController };
            return self.refuse(msg, code, "host");
        }
        if let Some(h) = self.holder.as_mut() {
            h.publisher = Some(publisher);
        }
        tracing::info!(host, next = ?self.next_expected, "epoch acknowledged");
        let mut answer = self.answer_for(msg);
        answer.expected_sequence = self.next_expected.unwrap_or(0);
        self.publish_descriptor();
        self.publish_ranking(true);
        self.published = [None, None];
        self.defer_answer(answer);
    }
}
