//! The ranking sample loaned ahead. After a batch the service loans a ranking of the length it
//! sent last (ranked entries and the changed windows' values) and writes it once (so its cache
//! lines are the service core's, not the host's that read the chunk last); the next batch's
//! ranking of that length is written into it, so the loan (the publisher reclaiming the chunks
//! hosts returned) and the first touch of the chunk happen between batches instead of between
//! an event and its answer. A ranking of another length is loaned when needed.

use covrank_ipc_types as wire;

use super::{Ports, RankingSample};

/// The ranking sample loaned ahead and the length to loan next.
#[derive(Default)]
pub(super) struct Spares {
    ranking: Option<RankingSample>,
    ranking_len: usize,
}

impl Spares {
    /// The ranking sample loaned ahead when it has `len` elements (another one is given back);
    /// `len` is what the next one will have.
    pub(super) fn ranking(&mut self, len: usize) -> Option<RankingSample> {
        self.ranking_len = len;
        self.ranking.take().filter(|s| s.payload().len() == len)
    }

    /// Gives the ranking sample back (before a full ranking, which may need a larger segment).
    pub(super) fn release_ranking(&mut self) {
        self.ranking = None;
    }

    /// Loans what is missing (after a batch, off the path from an event to its answer).
    pub(super) fn refill(&mut self, ports: &Ports) {
        if self.ranking.is_none() && self.ranking_len > 0 {
            self.ranking = ports
                .rankings
                .loan_slice_uninit(self.ranking_len)
                .ok()
                .map(|s| s.write_from_fn(|_| wire::RankEntry::default()));
        }
    }
}
