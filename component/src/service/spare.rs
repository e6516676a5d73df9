//! Samples loaned ahead. After a batch the service loans a ranking and a window sample of the
//! lengths it sent last and writes them once (so their cache lines are the service core's, not
//! the host's that read the chunk last); the next batch's ranking and window of those lengths
//! are written into them, so the loan (the publisher reclaiming the chunks hosts returned) and
//! the first touch of the chunk happen between batches instead of between an event and its
//! answer. A sample of another length is loaned when needed, as before.

use covrank_ipc_types as wire;
use iceoryx2::prelude::*;
use iceoryx2::sample_mut::SampleMut;

use super::{Ports, RankingSample};

/// A loaned changed-window sample.
pub(super) type WindowSample = SampleMut<ipc::Service, [f32], wire::CoverageHeader>;

/// The samples loaned ahead and the lengths to loan next.
#[derive(Default)]
pub(super) struct Spares {
    ranking: Option<RankingSample>,
    window: Option<WindowSample>,
    ranking_len: usize,
    window_len: usize,
}

impl Spares {
    /// The ranking sample loaned ahead when it has `len` entries (another one is given back);
    /// `len` is what the next one will have.
    pub(super) fn ranking(&mut self, len: usize) -> Option<RankingSample> {
        self.ranking_len = len;
        self.ranking.take().filter(|s| s.payload().len() == len)
    }

    /// The window sample loaned ahead when it has `len` cells (another one is given back).
    pub(super) fn window(&mut self, len: usize) -> Option<WindowSample> {
        self.window_len = len;
        self.window.take().filter(|s| s.payload().len() == len)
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
        if self.window.is_none() && self.window_len > 0 {
            self.window = ports.windows.loan_slice_uninit(self.window_len).ok().map(|s| s.write_from_fn(|_| 0.0));
        }
    }
}
